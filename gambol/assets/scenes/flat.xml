<!-- gambol scene: a flat floor and a light. The character is attached at the origin by gambol.sim.World.
     Collision bits: 1 = static world, 2 = character, 4 = props (see characters/humanoid/humanoid.xml). -->
<mujoco model="flat">
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <asset>
    <texture name="scene_sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.1 0.15 0.25"
             width="256" height="256"/>
    <texture name="scene_grid" type="2d" builtin="checker" rgb1="0.32 0.36 0.40" rgb2="0.26 0.29 0.33"
             width="256" height="256" mark="edge" markrgb="0.5 0.5 0.5"/>
    <material name="scene_floor" texture="scene_grid" texrepeat="10 10" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="2 -2 5" dir="-0.4 0.4 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="30 30 0.1" material="scene_floor" contype="1" conaffinity="6"
          condim="3" friction="1.0 0.02 0.002"/>
  </worldbody>
</mujoco>

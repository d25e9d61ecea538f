<!-- gambol scene props: a small Box and a Ball to pick up.
     A flat floor and a light. The character is attached at the origin by gambol.sim.World.
     Collision bits: 1 = static world, 2 = character, 4 = props (see characters/humanoid/humanoid.xml). -->
<mujoco model="props">
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <default>
    <default class="prop">
      <geom contype="4" conaffinity="7" condim="3" friction="0.9 0.02 0.002" rgba="0.9 0.45 0.1 1"/>
    </default>
    <default class="static">
      <geom contype="1" conaffinity="6" condim="3" rgba="0.6 0.6 0.65 1"/>
    </default>
    <default class="rim">
      <geom type="capsule" size="0.012" contype="1" conaffinity="6" condim="3" rgba="0.9 0.3 0.05 1"/>
    </default>
  </default>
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
  
    <!-- Things to pick up from the floor in front of the character. -->
    <body name="Box" pos="0.45 -0.14 0.05" childclass="prop">
      <freejoint name="box_free"/>
      <geom name="box" type="box" size="0.05 0.05 0.05" mass="0.4" rgba="0.2 0.6 0.3 1"/>
    </body>
    <body name="Ball" pos="0.45 0.35 0.10" childclass="prop">
      <freejoint name="ball_free"/>
      <geom name="ball" type="sphere" size="0.10" mass="0.5"/>
    </body>
  </worldbody>
</mujoco>

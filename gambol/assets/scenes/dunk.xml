<!-- gambol scene dunk: a basketball hoop (body Rim) and a Ball for the paper's dunk (appendix A).
     A flat floor and a light. The character is attached at the origin by gambol.sim.World.
     Collision bits: 1 = static world, 2 = character, 4 = props (see characters/humanoid/humanoid.xml). -->
<mujoco model="dunk">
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
    <material name="scene_floor" texture="scene_grid" texrepeat="60 60" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="2 -2 5" dir="-0.4 0.4 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="30 30 0.1" material="scene_floor" contype="1" conaffinity="6"
          condim="3" friction="1.0 0.02 0.002"/>
  
    <!-- Basketball hoop, scaled to the 1.70 m character: ring (radius 0.23 m) at 2.20 m, 0.65 m in front of the
         start position. The Rim body holds only the ring, so isColliding("Ball", "Rim") means the ring. -->
    <body name="Rim" pos="0.65 0 2.20" childclass="rim">
      <geom name="rim_0" class="rim" fromto="0.2300 0.0000 0 0.2125 0.0880 0"/>
      <geom name="rim_1" class="rim" fromto="0.2125 0.0880 0 0.1626 0.1626 0"/>
      <geom name="rim_2" class="rim" fromto="0.1626 0.1626 0 0.0880 0.2125 0"/>
      <geom name="rim_3" class="rim" fromto="0.0880 0.2125 0 0.0000 0.2300 0"/>
      <geom name="rim_4" class="rim" fromto="0.0000 0.2300 0 -0.0880 0.2125 0"/>
      <geom name="rim_5" class="rim" fromto="-0.0880 0.2125 0 -0.1626 0.1626 0"/>
      <geom name="rim_6" class="rim" fromto="-0.1626 0.1626 0 -0.2125 0.0880 0"/>
      <geom name="rim_7" class="rim" fromto="-0.2125 0.0880 0 -0.2300 0.0000 0"/>
      <geom name="rim_8" class="rim" fromto="-0.2300 0.0000 0 -0.2125 -0.0880 0"/>
      <geom name="rim_9" class="rim" fromto="-0.2125 -0.0880 0 -0.1626 -0.1626 0"/>
      <geom name="rim_10" class="rim" fromto="-0.1626 -0.1626 0 -0.0880 -0.2125 0"/>
      <geom name="rim_11" class="rim" fromto="-0.0880 -0.2125 0 0.0000 -0.2300 0"/>
      <geom name="rim_12" class="rim" fromto="0.0000 -0.2300 0 0.0880 -0.2125 0"/>
      <geom name="rim_13" class="rim" fromto="0.0880 -0.2125 0 0.1626 -0.1626 0"/>
      <geom name="rim_14" class="rim" fromto="0.1626 -0.1626 0 0.2125 -0.0880 0"/>
      <geom name="rim_15" class="rim" fromto="0.2125 -0.0880 0 0.2300 0.0000 0"/>
      <!-- Region below the ring: a ball whose centre enters it has gone through the hoop (`score` event). -->
      <site name="score_zone" type="box" pos="0 0 -0.30" size="0.15 0.15 0.12" group="5" rgba="0 1 0 0.2"/>
      <site name="rim_center" pos="0 0 0" size="0.02" group="5"/>
    </body>
    <body name="Backboard" pos="1.02 0 2.45" childclass="static">
      <geom name="backboard" type="box" size="0.015 0.6 0.4" rgba="0.95 0.95 0.95 0.9"/>
      <geom name="bracket" type="box" pos="-0.07 0 -0.25" size="0.06 0.04 0.01"/>
    </body>
    <!-- The pole stands aside, 0.95 m to the left of the line to the hoop, so a walk from the start passes
         under the ring and the backboard (lowest point 2.05 m) instead of into the pole. -->
    <body name="Pole" pos="1.30 0.95 0" childclass="static">
      <geom name="pole" type="cylinder" fromto="0 0 0 0 0 2.65" size="0.06"/>
      <geom name="pole_arm" type="capsule" fromto="0 0 2.55 -0.25 -0.60 2.55" size="0.035"/>
    </body>
    <!-- The ball rests on a pedestal just outside the right palm of the Stand pose, so attachLink("RightArm",
         "Ball") at the start palms it where it is. -->
    <body name="Pedestal" pos="0.17 -0.44 0" childclass="static">
      <geom name="pedestal" type="box" pos="0 0 0.345" size="0.08 0.08 0.345"/>
    </body>
    <body name="Ball" pos="0.17 -0.44 0.811" childclass="prop">
      <freejoint name="ball_free"/>
      <geom name="ball" type="sphere" size="0.12" mass="0.6" solref="0.01 0.35"/>
    </body>
  </worldbody>
  <custom>
    <text name="gambol_sensor_score" data="kind=region body=Ball site=score_zone event=score"/>
  </custom>
</mujoco>

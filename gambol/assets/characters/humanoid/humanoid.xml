<!--
  gambol humanoid: a human-proportioned character written for gambol (1.70 m, 70.6 kg).
  Frame: x forward, y left, z up. At qpos0 it stands straight at the origin facing +x, arms hanging,
  soles on z = 0, pelvis origin at z = 0.97.

  Sign conventions (right-hand rule about each joint axis; the axes are chosen so that the same sign means the
  same anatomical motion on both sides):
    *_y on waist/neck: + bends forward (flexion)       waist_x, neck_x: + leans/tilts to the character's left
    waist_z: + twists the chest to the left            shoulder_y, hip_y: + flexion (limb forward / up)
    shoulder_x, hip_x: + abduction (limb out sideways)  shoulder_z, hip_z: + external (outward) rotation
    elbow, knee: + flexion (0 = straight)              ankle_y: + dorsiflexion (toes up)
    ankle_x: + inversion (sole turns toward the midline)
  Mirroring a pose: right_* <-> left_* with the same sign; waist_x, waist_z, neck_x change sign.

  Collision bits (contype / conaffinity), a pair collides if (type_a & aff_b) or (type_b & aff_a):
    1 = static world (floor, hoop), 2 = character, 4 = props, 8 = spare (dormant geoms),
    16 / 32 = right / left lower leg (so the shins and feet of the two legs do not pass through each other).
  The character never collides with itself otherwise. The ski feet are compiled with contype 8 and
  conaffinity 0: in the collision tree, colliding with nothing until a modifier switches them on.
-->
<mujoco model="gambol_humanoid">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="humanoid">
      <joint type="hinge" armature="0.02" damping="0.2" limited="true"/>
      <geom type="capsule" contype="2" conaffinity="5" condim="3" friction="1.0 0.02 0.002"
            rgba="0.85 0.72 0.60 1"/>
      <site size="0.02" group="4" rgba="1 0.2 0.2 0.6"/>
      <general gaintype="fixed" biastype="affine" gainprm="0" biasprm="0 0 0" ctrllimited="false"
               forcelimited="true"/>
      <default class="big_joint">
        <joint armature="0.05"/>
      </default>
      <default class="right_lower_leg">
        <geom contype="18" conaffinity="37"/>
      </default>
      <default class="left_lower_leg">
        <geom contype="34" conaffinity="21"/>
      </default>
      <default class="foot">
        <geom type="box" rgba="0.25 0.25 0.30 1"/>
      </default>
      <default class="ski">
        <geom type="box" contype="8" conaffinity="0" mass="0" group="3" rgba="0.9 0.5 0.1 0.8"/>
      </default>
      <default class="cloth">
        <geom rgba="0.20 0.35 0.60 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="Pelvis" pos="0 0 0.97" childclass="humanoid">
      <freejoint name="root"/>
      <geom name="pelvis" class="cloth" fromto="0 -0.08 -0.03 0 0.08 -0.03" size="0.10" mass="10"/>
      <site name="pelvis_site" pos="0 0 0"/>

      <body name="Torso" pos="0 0 0.10">
        <joint name="waist_y" axis="0 1 0" range="-30 90" class="big_joint"/>
        <joint name="waist_x" axis="-1 0 0" range="-35 35" class="big_joint"/>
        <joint name="waist_z" axis="0 0 1" range="-45 45" class="big_joint"/>
        <geom name="abdomen" class="cloth" fromto="0 0 0.02 0 0 0.14" size="0.11" mass="9"/>
        <geom name="chest" class="cloth" fromto="0 -0.07 0.27 0 0.07 0.27" size="0.13" mass="15"/>
        <site name="torso_site" pos="0.05 0 0.25"/>

        <body name="Head" pos="0 0 0.40">
          <joint name="neck_y" axis="0 1 0" range="-45 60"/>
          <joint name="neck_x" axis="-1 0 0" range="-40 40"/>
          <geom name="head" type="sphere" pos="0.01 0 0.13" size="0.10" mass="5"/>
          <site name="head_site" pos="0.01 0 0.13"/>
        </body>

        <body name="RightArm" pos="0 -0.19 0.35">
          <joint name="right_shoulder_y" axis="0 -1 0" range="-60 180"/>
          <joint name="right_shoulder_x" axis="-1 0 0" range="-30 170"/>
          <joint name="right_shoulder_z" axis="0 0 -1" range="-90 90"/>
          <geom name="right_upper_arm" fromto="0 0 -0.02 0 0 -0.27" size="0.045" mass="2.0"/>
          <body name="RightForearm" pos="0 0 -0.30">
            <joint name="right_elbow" axis="0 -1 0" range="0 150"/>
            <geom name="right_forearm" fromto="0 0 -0.02 0 0 -0.23" size="0.04" mass="1.3"/>
            <body name="RightHand" pos="0 0 -0.25">
              <geom name="right_hand" fromto="0 0 -0.02 0 0 -0.08" size="0.04" mass="0.5"/>
              <site name="right_hand_site" pos="0 0 -0.06"/>
            </body>
          </body>
        </body>

        <body name="LeftArm" pos="0 0.19 0.35">
          <joint name="left_shoulder_y" axis="0 -1 0" range="-60 180"/>
          <joint name="left_shoulder_x" axis="1 0 0" range="-30 170"/>
          <joint name="left_shoulder_z" axis="0 0 1" range="-90 90"/>
          <geom name="left_upper_arm" fromto="0 0 -0.02 0 0 -0.27" size="0.045" mass="2.0"/>
          <body name="LeftForearm" pos="0 0 -0.30">
            <joint name="left_elbow" axis="0 -1 0" range="0 150"/>
            <geom name="left_forearm" fromto="0 0 -0.02 0 0 -0.23" size="0.04" mass="1.3"/>
            <body name="LeftHand" pos="0 0 -0.25">
              <geom name="left_hand" fromto="0 0 -0.02 0 0 -0.08" size="0.04" mass="0.5"/>
              <site name="left_hand_site" pos="0 0 -0.06"/>
            </body>
          </body>
        </body>
      </body>

      <body name="RightThigh" pos="0 -0.09 -0.06">
        <joint name="right_hip_y" axis="0 -1 0" range="-30 120" class="big_joint"/>
        <joint name="right_hip_x" axis="-1 0 0" range="-30 60" class="big_joint"/>
        <joint name="right_hip_z" axis="0 0 -1" range="-40 45" class="big_joint"/>
        <geom name="right_thigh" class="cloth" fromto="0 0 -0.03 0 0 -0.36" size="0.07" mass="7.5"/>
        <body name="RightShin" pos="0 0 -0.41">
          <joint name="right_knee" axis="0 1 0" range="0 150" class="big_joint"/>
          <geom name="right_shin" class="right_lower_leg" fromto="0 0 -0.03 0 0 -0.35" size="0.05" mass="3.5"/>
          <body name="RightFoot" pos="0 0 -0.42">
            <joint name="right_ankle_y" axis="0 -1 0" range="-50 30"/>
            <joint name="right_ankle_x" axis="1 0 0" range="-25 30"/>
            <geom name="right_foot" class="foot" contype="18" conaffinity="37" pos="0.05 0 -0.05"
                  size="0.12 0.05 0.03" mass="1.0"/>
            <geom name="right_ski" class="ski" pos="0.05 0 -0.069" size="0.45 0.05 0.01"/>
            <site name="right_foot_site" pos="0.05 0 -0.08"/>
            <site name="right_toe_site" pos="0.17 0 -0.08"/>
            <site name="right_heel_site" pos="-0.07 0 -0.08"/>
          </body>
        </body>
      </body>

      <body name="LeftThigh" pos="0 0.09 -0.06">
        <joint name="left_hip_y" axis="0 -1 0" range="-30 120" class="big_joint"/>
        <joint name="left_hip_x" axis="1 0 0" range="-30 60" class="big_joint"/>
        <joint name="left_hip_z" axis="0 0 1" range="-40 45" class="big_joint"/>
        <geom name="left_thigh" class="cloth" fromto="0 0 -0.03 0 0 -0.36" size="0.07" mass="7.5"/>
        <body name="LeftShin" pos="0 0 -0.41">
          <joint name="left_knee" axis="0 1 0" range="0 150" class="big_joint"/>
          <geom name="left_shin" class="left_lower_leg" fromto="0 0 -0.03 0 0 -0.35" size="0.05" mass="3.5"/>
          <body name="LeftFoot" pos="0 0 -0.42">
            <joint name="left_ankle_y" axis="0 -1 0" range="-50 30"/>
            <joint name="left_ankle_x" axis="-1 0 0" range="-25 30"/>
            <geom name="left_foot" class="foot" contype="34" conaffinity="21" pos="0.05 0 -0.05"
                  size="0.12 0.05 0.03" mass="1.0"/>
            <geom name="left_ski" class="ski" pos="0.05 0 -0.069" size="0.45 0.05 0.01"/>
            <site name="left_foot_site" pos="0.05 0 -0.08"/>
            <site name="left_toe_site" pos="0.17 0 -0.08"/>
            <site name="left_heel_site" pos="-0.07 0 -0.08"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- One PD actuator per hinge. gainprm/biasprm are written at run time by gambol.sim.World:
       force = kp*(ctrl - q) - kv*qdot (+ feed-forward in biasprm[0]), clamped to forcerange (the torque limit). -->
  <actuator>
    <general name="pd_waist_y" class="humanoid" joint="waist_y" forcerange="-300 300"/>
    <general name="pd_waist_x" class="humanoid" joint="waist_x" forcerange="-300 300"/>
    <general name="pd_waist_z" class="humanoid" joint="waist_z" forcerange="-200 200"/>
    <general name="pd_neck_y" class="humanoid" joint="neck_y" forcerange="-50 50"/>
    <general name="pd_neck_x" class="humanoid" joint="neck_x" forcerange="-50 50"/>
    <general name="pd_right_shoulder_y" class="humanoid" joint="right_shoulder_y" forcerange="-120 120"/>
    <general name="pd_right_shoulder_x" class="humanoid" joint="right_shoulder_x" forcerange="-120 120"/>
    <general name="pd_right_shoulder_z" class="humanoid" joint="right_shoulder_z" forcerange="-80 80"/>
    <general name="pd_right_elbow" class="humanoid" joint="right_elbow" forcerange="-80 80"/>
    <general name="pd_left_shoulder_y" class="humanoid" joint="left_shoulder_y" forcerange="-120 120"/>
    <general name="pd_left_shoulder_x" class="humanoid" joint="left_shoulder_x" forcerange="-120 120"/>
    <general name="pd_left_shoulder_z" class="humanoid" joint="left_shoulder_z" forcerange="-80 80"/>
    <general name="pd_left_elbow" class="humanoid" joint="left_elbow" forcerange="-80 80"/>
    <general name="pd_right_hip_y" class="humanoid" joint="right_hip_y" forcerange="-400 400"/>
    <general name="pd_right_hip_x" class="humanoid" joint="right_hip_x" forcerange="-400 400"/>
    <general name="pd_right_hip_z" class="humanoid" joint="right_hip_z" forcerange="-200 200"/>
    <general name="pd_right_knee" class="humanoid" joint="right_knee" forcerange="-400 400"/>
    <general name="pd_right_ankle_y" class="humanoid" joint="right_ankle_y" forcerange="-300 300"/>
    <general name="pd_right_ankle_x" class="humanoid" joint="right_ankle_x" forcerange="-200 200"/>
    <general name="pd_left_hip_y" class="humanoid" joint="left_hip_y" forcerange="-400 400"/>
    <general name="pd_left_hip_x" class="humanoid" joint="left_hip_x" forcerange="-400 400"/>
    <general name="pd_left_hip_z" class="humanoid" joint="left_hip_z" forcerange="-200 200"/>
    <general name="pd_left_knee" class="humanoid" joint="left_knee" forcerange="-400 400"/>
    <general name="pd_left_ankle_y" class="humanoid" joint="left_ankle_y" forcerange="-300 300"/>
    <general name="pd_left_ankle_x" class="humanoid" joint="left_ankle_x" forcerange="-200 200"/>
  </actuator>
</mujoco>

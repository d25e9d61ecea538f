# dm_control's suite/humanoid.xml (Apache-2.0), read from the installed dm_control package (pip install
# dm_control), never copied. 21 hinges, root `torso` (free joint), capsule feet; its own motors are weak
# (20 N m ankles): gambol adds a PD actuator per hinge with the gains and torque limits below.
name: dm_humanoid
mjcf: {package: dm_control, path: suite/humanoid.xml}
root: torso
initial_pose: Stand
settle: 1.0
poses: poses

defaults: {ks: 200, kd: 20, torque: 150}

joints:
  abdomen_z:       {ks: 300, kd: 30, torque: 150, limb: spine}
  abdomen_y:       {ks: 500, kd: 50, torque: 200, limb: spine}
  abdomen_x:       {ks: 500, kd: 50, torque: 200, limb: spine}
  right_hip_x:     {ks: 600, kd: 50, torque: 300, limb: right_leg}
  right_hip_z:     {ks: 300, kd: 30, torque: 150, limb: right_leg}
  right_hip_y:     {ks: 600, kd: 50, torque: 300, limb: right_leg}
  right_knee:      {ks: 600, kd: 50, torque: 300, limb: right_leg}
  right_ankle_y:   {ks: 600, kd: 50, torque: 200, limb: right_leg}
  right_ankle_x:   {ks: 300, kd: 30, torque: 150, limb: right_leg}
  left_hip_x:      {ks: 600, kd: 50, torque: 300, limb: left_leg}
  left_hip_z:      {ks: 300, kd: 30, torque: 150, limb: left_leg}
  left_hip_y:      {ks: 600, kd: 50, torque: 300, limb: left_leg}
  left_knee:       {ks: 600, kd: 50, torque: 300, limb: left_leg}
  left_ankle_y:    {ks: 600, kd: 50, torque: 200, limb: left_leg}
  left_ankle_x:    {ks: 300, kd: 30, torque: 150, limb: left_leg}
  right_shoulder1: {ks: 100, kd: 10, torque: 60, limb: right_arm}
  right_shoulder2: {ks: 100, kd: 10, torque: 60, limb: right_arm}
  right_elbow:     {ks: 60,  kd: 6,  torque: 40, limb: right_arm}
  left_shoulder1:  {ks: 100, kd: 10, torque: 60, limb: left_arm}
  left_shoulder2:  {ks: 100, kd: 10, torque: 60, limb: left_arm}
  left_elbow:      {ks: 60,  kd: 6,  torque: 40, limb: left_arm}

link_aliases:
  RightArm: right_hand
  LeftArm: left_hand
  RightLeg: right_foot
  LeftLeg: left_foot

effectors:
  right_hand: {site: right_hand, link: right_hand, chain: [right_shoulder1, right_shoulder2, right_elbow]}
  left_hand:  {site: left_hand, link: left_hand, chain: [left_shoulder1, left_shoulder2, left_elbow]}

# Mirror map: right_* <-> left_*. Where the file's left axis is not the mirror image of the right one (the
# ankles' x, both shoulder joints) and for the sideways spine joints the angle changes sign (checked in
# tests/test_sim_roles.py: mirrored angles put the hands and feet at mirrored places).
mirror:
  swap: [[right_, left_]]
  negate: [abdomen_x, abdomen_z, right_ankle_x, left_ankle_x, right_shoulder1, left_shoulder1, right_shoulder2,
           left_shoulder2]

feet: [right_foot, left_foot]
hands: [right_hand, left_hand]

# Roles (gambol.sim.roles): what controllers call the parts, in this file's names. A leading `-` says the
# joint turns against the anatomical motion the role names (this model's knees flex negative).
roles:
  forward: +x
  up: +z
  bodies: {pelvis: pelvis, torso: torso, head: head, right_hand: right_hand, left_hand: left_hand,
           right_foot: right_foot, left_foot: left_foot, right_thigh: right_thigh, left_thigh: left_thigh,
           right_shin: right_shin, left_shin: left_shin, right_upper_arm: right_upper_arm,
           left_upper_arm: left_upper_arm, right_forearm: right_lower_arm, left_forearm: left_lower_arm}
  sites: {right_hand: right_hand, left_hand: left_hand}
  chains:
    right_leg: {hip_flexion: -right_hip_y, hip_abduction: -right_hip_x, hip_rotation: -right_hip_z,
                knee_flexion: -right_knee, ankle_flexion: -right_ankle_y, ankle_inversion: right_ankle_x}
    left_leg:  {hip_flexion: -left_hip_y, hip_abduction: -left_hip_x, hip_rotation: -left_hip_z,
                knee_flexion: -left_knee, ankle_flexion: -left_ankle_y, ankle_inversion: -left_ankle_x}
    spine: {flexion: -abdomen_y, lateral: abdomen_x, rotation: -abdomen_z}

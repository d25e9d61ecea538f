# gambol humanoid: per-joint control defaults and character metadata, read by gambol.sim.World.
# Gains: tau = ks*(theta_d - theta) - kd*dtheta with ks = ks_joint * ks_global * ks_pose (paper eq. 2-3).
# kd is NOT scaled with ks_global*ks_pose (kd_scaling: none), as in the paper's eq. 3, so a higher ks_pose
# both speeds the response and lowers the damping ratio; `kd_scaling: sqrt` keeps the damping ratio instead.
name: humanoid
mjcf: humanoid.xml
root: Pelvis
standing_height: 0.966      # pelvis height (m) standing in Stand after settling; checked by test_sim_character
initial_pose: Stand         # applied at load and held until a layer drives the joints
settle: 1.5                 # s of physics at load so the character starts at rest in its PD equilibrium
poses: poses                # folder of pose files, relative to this file
kd_scaling: none            # none | sqrt

defaults: {ks: 300, kd: 30, torque: 200}

# ks N m/rad, kd N m s/rad, torque N m (actuator forcerange). Ankles: 2 x 900 > m*g*h = 70.6*9.81*0.98 ~ 680.
joints:
  waist_y:          {ks: 700, kd: 70, torque: 300, limb: spine}
  waist_x:          {ks: 700, kd: 70, torque: 300, limb: spine}
  waist_z:          {ks: 400, kd: 40, torque: 200, limb: spine}
  neck_y:           {ks: 80,  kd: 8,  torque: 50,  limb: neck}
  neck_x:           {ks: 80,  kd: 8,  torque: 50,  limb: neck}
  right_shoulder_y: {ks: 150, kd: 12, torque: 120, limb: right_arm}
  right_shoulder_x: {ks: 150, kd: 12, torque: 120, limb: right_arm}
  right_shoulder_z: {ks: 80,  kd: 8,  torque: 80,  limb: right_arm}
  right_elbow:      {ks: 80,  kd: 8,  torque: 80,  limb: right_arm}
  left_shoulder_y:  {ks: 150, kd: 12, torque: 120, limb: left_arm}
  left_shoulder_x:  {ks: 150, kd: 12, torque: 120, limb: left_arm}
  left_shoulder_z:  {ks: 80,  kd: 8,  torque: 80,  limb: left_arm}
  left_elbow:       {ks: 80,  kd: 8,  torque: 80,  limb: left_arm}
  right_hip_y:      {ks: 800, kd: 70, torque: 400, limb: right_leg}
  right_hip_x:      {ks: 800, kd: 70, torque: 400, limb: right_leg}
  right_hip_z:      {ks: 300, kd: 30, torque: 200, limb: right_leg}
  right_knee:       {ks: 800, kd: 70, torque: 400, limb: right_leg}
  right_ankle_y:    {ks: 900, kd: 80, torque: 300, limb: right_leg}
  right_ankle_x:    {ks: 500, kd: 50, torque: 200, limb: right_leg}
  left_hip_y:       {ks: 800, kd: 70, torque: 400, limb: left_leg}
  left_hip_x:       {ks: 800, kd: 70, torque: 400, limb: left_leg}
  left_hip_z:       {ks: 300, kd: 30, torque: 200, limb: left_leg}
  left_knee:        {ks: 800, kd: 70, torque: 400, limb: left_leg}
  left_ankle_y:     {ks: 900, kd: 80, torque: 300, limb: left_leg}
  left_ankle_x:     {ks: 500, kd: 50, torque: 200, limb: left_leg}

# Names a script may use for a link: attachLink("RightArm", "Ball") palms the ball with the right hand.
link_aliases:
  RightArm: RightHand
  LeftArm: LeftHand
  RightLeg: RightFoot
  LeftLeg: LeftFoot

# End effectors for IK (setIKTarget): the site that should reach the target and the joints that move it.
effectors:
  right_hand: {site: right_hand_site, link: RightHand,
               chain: [right_shoulder_y, right_shoulder_x, right_shoulder_z, right_elbow]}
  left_hand:  {site: left_hand_site, link: LeftHand,
               chain: [left_shoulder_y, left_shoulder_x, left_shoulder_z, left_elbow]}
  right_foot: {site: right_foot_site, link: RightFoot, chain: [right_hip_y, right_hip_x, right_hip_z, right_knee]}
  left_foot:  {site: left_foot_site, link: LeftFoot, chain: [left_hip_y, left_hip_x, left_hip_z, left_knee]}
  head:       {site: head_site, link: Head, chain: [waist_y, waist_x, waist_z, neck_y, neck_x]}

# Mirror map: swap the side prefixes (same sign: the axes are mirrored), negate the sideways central joints.
mirror:
  swap: [[right_, left_]]
  negate: [waist_x, waist_z, neck_x]

# Roles (gambol.sim.roles, docs/character.md): what controllers, helpers and scripts call the parts of this
# character. The joints' signs already are anatomical (+ = flexion, abduction, outward rotation), so no `-`.
roles:
  forward: +x
  up: +z
  bodies: {pelvis: Pelvis, torso: Torso, head: Head, right_hand: RightHand, left_hand: LeftHand,
           right_foot: RightFoot, left_foot: LeftFoot, right_thigh: RightThigh, left_thigh: LeftThigh,
           right_shin: RightShin, left_shin: LeftShin, right_upper_arm: RightArm, left_upper_arm: LeftArm,
           right_forearm: RightForearm, left_forearm: LeftForearm}
  sites: {right_hand: right_hand_site, left_hand: left_hand_site, right_foot: right_foot_site,
          left_foot: left_foot_site, head: head_site}
  chains:
    right_leg: {hip_flexion: right_hip_y, hip_abduction: right_hip_x, hip_rotation: right_hip_z,
                knee_flexion: right_knee, ankle_flexion: right_ankle_y, ankle_inversion: right_ankle_x}
    left_leg:  {hip_flexion: left_hip_y, hip_abduction: left_hip_x, hip_rotation: left_hip_z,
                knee_flexion: left_knee, ankle_flexion: left_ankle_y, ankle_inversion: left_ankle_x}
    right_arm: {shoulder_flexion: right_shoulder_y, shoulder_abduction: right_shoulder_x,
                shoulder_rotation: right_shoulder_z, elbow_flexion: right_elbow}
    left_arm:  {shoulder_flexion: left_shoulder_y, shoulder_abduction: left_shoulder_x,
                shoulder_rotation: left_shoulder_z, elbow_flexion: left_elbow}
    spine: {flexion: waist_y, lateral: waist_x, rotation: waist_z}
    neck: {flexion: neck_y, lateral: neck_x}

feet: [RightFoot, LeftFoot]
hands: [RightHand, LeftHand]
# Dormant long "ski" feet (contype 8, conaffinity 0, no mass) for gambol.sim.modifiers.
skis: {RightFoot: right_ski, LeftFoot: left_ski}
# Collision bits used by the shipped character (see the header of humanoid.xml).
collision: {world: 1, character: 2, props: 4, spare: 8}

# Exponential joint-limit springs (paper eq. 4), applied each physics substep once a joint is past its limit:
# tau = -sign * (kse * (exp(min(kse2*|d|, exp_clip)) - 1)) - kde*dtheta, d = distance past the limit (rad).
# MuJoCo's hard limits are widened by margin_deg so the spring acts first (the hard limit is a backstop).
limit_springs: {kse: 10.0, kse2: 10.0, kde: 2.0, exp_clip: 4.0, margin_deg: 25.0}

# When no layer drives a joint it holds its last applied target with these multipliers of ks_joint and kd_joint.
hold: {gain: 1.0, damping: 1.0}
# Seconds over which a joint blends back to the layer below when its layer lapses or releases it.
handback_blend: 0.2

# dm_control's suite/humanoid_CMU.xml (Apache-2.0; the CMU mocap skeleton), read from the installed
# dm_control package, never copied. 56 hinges, root `root` (free joint; the file turns it upright with
# euler 90 0 0, so its own frame is y up, z forward: it faces world -y). Joints not listed below get gains
# derived from the masses (docs/character.md); torque limits from the file's own motors unless set here.
name: dm_cmu
mjcf: {package: dm_control, path: suite/humanoid_CMU.xml}
root: root
initial_pose: Stand
settle: 1.0
poses: poses

joints:
  lfemurrx:    {ks: 700, kd: 60, torque: 300, limb: left_leg}
  lfemurry:    {ks: 400, kd: 40, torque: 200, limb: left_leg}
  lfemurrz:    {ks: 500, kd: 50, torque: 250, limb: left_leg}
  ltibiarx:    {ks: 700, kd: 60, torque: 300, limb: left_leg}
  lfootrx:     {ks: 700, kd: 60, torque: 250, limb: left_leg}
  lfootrz:     {ks: 300, kd: 30, torque: 150, limb: left_leg}
  ltoesrx:     {ks: 100, kd: 10, torque: 60, limb: left_leg}
  rfemurrx:    {ks: 700, kd: 60, torque: 300, limb: right_leg}
  rfemurry:    {ks: 400, kd: 40, torque: 200, limb: right_leg}
  rfemurrz:    {ks: 500, kd: 50, torque: 250, limb: right_leg}
  rtibiarx:    {ks: 700, kd: 60, torque: 300, limb: right_leg}
  rfootrx:     {ks: 700, kd: 60, torque: 250, limb: right_leg}
  rfootrz:     {ks: 300, kd: 30, torque: 150, limb: right_leg}
  rtoesrx:     {ks: 100, kd: 10, torque: 60, limb: right_leg}
  lowerbackrx: {ks: 600, kd: 60, torque: 300, limb: spine}
  lowerbackry: {ks: 400, kd: 40, torque: 200, limb: spine}
  lowerbackrz: {ks: 600, kd: 60, torque: 300, limb: spine}
  upperbackrx: {ks: 600, kd: 60, torque: 300, limb: spine}
  upperbackry: {ks: 400, kd: 40, torque: 200, limb: spine}
  upperbackrz: {ks: 600, kd: 60, torque: 300, limb: spine}
  thoraxrx:    {ks: 600, kd: 60, torque: 300, limb: spine}
  thoraxry:    {ks: 400, kd: 40, torque: 200, limb: spine}
  thoraxrz:    {ks: 600, kd: 60, torque: 300, limb: spine}

link_aliases:
  RightArm: rhand
  LeftArm: lhand
  RightLeg: rfoot
  LeftLeg: lfoot

mirror:
  map: {}
  swap: [[r, l]]

feet: [rfoot, lfoot]
hands: [rhand, lhand]

roles:
  forward: +z
  up: +y
  bodies: {pelvis: root, torso: thorax, head: head, right_hand: rhand, left_hand: lhand, right_foot: rfoot,
           left_foot: lfoot, right_thigh: rfemur, left_thigh: lfemur, right_shin: rtibia, left_shin: ltibia,
           right_upper_arm: rhumerus, left_upper_arm: lhumerus, right_forearm: rradius, left_forearm: lradius}
  chains:
    right_leg: {hip_flexion: -rfemurrx, hip_abduction: -rfemurrz, knee_flexion: rtibiarx, ankle_flexion: -rfootrx}
    left_leg:  {hip_flexion: -lfemurrx, hip_abduction: lfemurrz, knee_flexion: ltibiarx, ankle_flexion: -lfootrx}

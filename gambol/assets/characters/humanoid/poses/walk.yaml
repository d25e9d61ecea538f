# Walk keyframes (SIMBICON-like four-state cycle; meant for the planar modifier and a sequencer that switches
# WalkA -> WalkB on a timer, WalkB -> WalkC on swing-foot contact, and so on). WalkC/WalkD mirror WalkA/WalkB.

WalkA:
  doc: right leg swings forward (knee lifted), left leg stance
  base: Stand
  pose_gain: 1.0
  joints:
    right_hip_y: 40
    right_knee: 55
    right_ankle_y: 10
    left_hip_y: -8
    left_knee: 5
    left_ankle_y: 0
    waist_y: 5
    right_shoulder_y: -15
    left_shoulder_y: 20

WalkB:
  doc: right leg reaches for the ground, left leg pushes off
  base: Stand
  joints:
    right_hip_y: 25
    right_knee: 5
    right_ankle_y: 5
    left_hip_y: -15
    left_knee: 20
    left_ankle_y: -15
    waist_y: 5
    right_shoulder_y: -10
    left_shoulder_y: 15

WalkC:
  doc: left leg swings forward (mirror of WalkA)
  mirror_of: WalkA

WalkD:
  doc: left leg reaches for the ground (mirror of WalkB)
  mirror_of: WalkB

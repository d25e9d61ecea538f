# Keyframes of the sparring demo (launch/spar.yaml, gambol/assets/sequences/spar.yaml, controllers/guard.py):
# red's jab, straight punch and low front kick thrown at a partner 0.75 m in front, blue's guard. The kick is
# low (hip 40 deg) and short so that red stays on one foot in 3D without planar mode (the library Kick falls).

Jab:
  doc: left lead jab at the chest (the hand crosses to the middle), right hand on guard, chest turned right
  base: Stand
  pose_gain: 1.5
  joints:
    waist_z: -25
    left_shoulder_y: 85
    left_shoulder_x: -20
    left_shoulder_z: 0
    left_elbow: 5
    right_shoulder_y: 45
    right_shoulder_x: 10
    right_elbow: 120

Cross:
  doc: right straight punch at chest height (like Punch, a little lower), left hand on guard
  base: Punch
  joints:
    right_shoulder_y: 80

LowKick:
  doc: right low front kick (hip 40 deg, knee almost straight); the left leg carries, trunk back, arms out
  base: Stand
  pose_gain: 2.0
  joints:
    right_hip_y: 40
    right_knee: 12
    right_ankle_y: -15
    left_hip_y: 0
    left_knee: 14
    left_ankle_y: 6
    left_hip_x: 3
    waist_y: -10
    right_shoulder_x: 40
    left_shoulder_x: 40

Guard:
  doc: both forearms up in front of chest and face (a boxer's cover), knees braced; arms only
  base: Stand
  joints:
    right_shoulder_y: 70
    right_shoulder_x: -15
    right_shoulder_z: -55
    right_elbow: 115
    left_shoulder_y: 70
    left_shoulder_x: -15
    left_shoulder_z: -55
    left_elbow: 115

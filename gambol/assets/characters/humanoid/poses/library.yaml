# Pose library of the gambol humanoid. Angles in degrees. Signs (see ../humanoid.xml header):
#   hip_y, shoulder_y, waist_y, neck_y: + forward flexion     knee, elbow: + flexion (0 = straight)
#   ankle_y: + toes up            shoulder_x, hip_x: + out sideways      shoulder_z, hip_z: + outward rotation
#   waist_x, neck_x: + lean left   waist_z: + chest turns left            ankle_x: + sole turns inward
# Foot flat on the ground: ankle_y = lean - hip_y + knee (lean = forward tilt of the pelvis).
# Joints a pose does not list are left to lower layers (or held). `base:` copies another pose first.

Stand:
  doc: quiet standing, knees soft, body slightly forward over the feet; holds on PD alone
  joints:
    waist_y: 0
    waist_x: 0
    waist_z: 0
    neck_y: 0
    neck_x: 0
    right_hip_y: 4
    right_hip_x: 0
    right_hip_z: 0
    right_knee: 8
    right_ankle_y: 5.5
    right_ankle_x: 0
    left_hip_y: 4
    left_hip_x: 0
    left_hip_z: 0
    left_knee: 8
    left_ankle_y: 5.5
    left_ankle_x: 0
    right_shoulder_y: 4
    right_shoulder_x: 8
    right_shoulder_z: 0
    right_elbow: 12
    left_shoulder_y: 4
    left_shoulder_x: 8
    left_shoulder_z: 0
    left_elbow: 12

Crouch:
  doc: deep crouch (before a jump, to pick something up); torso forward to keep the COM over the feet
  base: Stand
  joints:
    waist_y: 50
    right_hip_y: 60
    right_knee: 90
    right_ankle_y: 30
    left_hip_y: 60
    left_knee: 90
    left_ankle_y: 30
    right_shoulder_y: 60
    left_shoulder_y: 60
    right_elbow: 20
    left_elbow: 20

ArmsUp:
  doc: block - forearms vertical in front of face and chest, knees braced
  base: Stand
  pose_gain: 1.5
  joints:
    right_shoulder_y: 70
    right_shoulder_x: 12
    right_elbow: 115
    left_shoulder_y: 70
    left_shoulder_x: 12
    left_elbow: 115
    neck_y: 10
    right_knee: 15
    left_knee: 15
    right_hip_y: 8
    left_hip_y: 8
    right_ankle_y: 7.5
    left_ankle_y: 7.5

PrepareDunk:
  doc: ball held high in the right hand, left arm up, ready to reach for the rim
  base: Stand
  joints:
    right_shoulder_y: 155
    right_shoulder_x: 10
    right_elbow: 25
    left_shoulder_y: 120
    left_shoulder_x: 15
    left_elbow: 20
    neck_y: -15
    waist_y: -5

Jump:
  doc: take-off extension - legs straight, toes pointed, arms up; meant with a high pose_gain from Crouch
  base: Stand
  pose_gain: 2.0
  joints:
    waist_y: 0
    right_hip_y: 0
    right_knee: 0
    right_ankle_y: -40
    left_hip_y: 0
    left_knee: 0
    left_ankle_y: -40
    right_shoulder_y: 160
    left_shoulder_y: 140
    right_elbow: 15
    left_elbow: 15

Landing:
  doc: absorb a landing - knees and hips bent, arms forward and out for balance
  base: Stand
  pose_gain: 1.2
  joints:
    waist_y: 20
    right_hip_y: 40
    right_knee: 60
    right_ankle_y: 23
    left_hip_y: 40
    left_knee: 60
    left_ankle_y: 23
    right_shoulder_y: 45
    right_shoulder_x: 30
    left_shoulder_y: 45
    left_shoulder_x: 30
    right_elbow: 20
    left_elbow: 20

Punch:
  doc: right straight punch, chest turned left, left hand on guard
  base: Stand
  pose_gain: 2.0
  joints:
    waist_z: 25
    right_shoulder_y: 88
    right_shoulder_x: 5
    right_shoulder_z: 0
    right_elbow: 4
    left_shoulder_y: 45
    left_shoulder_x: 10
    left_elbow: 120
    right_knee: 12
    left_knee: 12
    right_ankle_y: 6.5
    left_ankle_y: 6.5

LeftPunch:
  doc: the mirror image of Punch
  mirror_of: Punch

Kick:
  doc: right front kick; the left leg carries the body, arms out for balance
  base: Stand
  pose_gain: 2.0
  joints:
    right_hip_y: 75
    right_knee: 10
    right_ankle_y: -20
    left_hip_y: 0
    left_knee: 10
    left_ankle_y: 4
    left_hip_x: 3
    waist_y: -12
    right_shoulder_x: 45
    left_shoulder_x: 45
    right_shoulder_y: 10
    left_shoulder_y: 10

LeftKick:
  doc: the mirror image of Kick
  mirror_of: Kick

LeanBack:
  doc: lean backwards from the waist; knees bend and hips push forward to keep the COM over the feet
  base: Stand
  joints:
    waist_y: -28
    neck_y: -20
    right_hip_y: -8
    left_hip_y: -8
    right_knee: 25
    left_knee: 25
    right_ankle_y: 25
    left_ankle_y: 25
    right_shoulder_y: -25
    left_shoulder_y: -25
    right_shoulder_x: 20
    left_shoulder_x: 20

Reach:
  doc: right arm reaches forward at chest height, torso follows a little
  base: Stand
  joints:
    waist_y: 15
    right_shoulder_y: 85
    right_shoulder_x: 0
    right_elbow: 0
    left_shoulder_y: -10
    right_hip_y: 0
    left_hip_y: 0
    right_ankle_y: 4
    left_ankle_y: 4

PickUp:
  doc: reach down to an object on the floor in front of the feet
  base: Crouch
  joints:
    waist_y: 60
    right_shoulder_y: 70
    left_shoulder_y: 70
    right_elbow: 5
    left_elbow: 5
    neck_y: -20

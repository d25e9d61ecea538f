# Keyframes of the section-6 moves (gambol/assets/sequences/moves.yaml): kick chamber, a small hop, and
# reaching down to the Box of the `props` scene. BoxReach was authored with inverse kinematics (World.solve_ik,
# pelvis pitched 60 deg forward, hips back so the COM stays over the feet, the right hand at the Box 0.45 m in
# front of the feet) and rounded; the pelvis stays at about 0.78 m, above the 60 % fall line.

KickChamber:
  doc: right knee drawn up before a front kick; arms out for balance
  base: Stand
  joints:
    right_hip_y: 60
    right_knee: 80
    right_ankle_y: -10
    waist_y: -5
    left_knee: 10
    left_ankle_y: 8
    right_shoulder_x: 30
    left_shoulder_x: 30

LeftKickChamber:
  doc: the mirror image of KickChamber
  mirror_of: KickChamber

HopCrouch:
  doc: knees and hips bent, torso forward over the feet, arms back; before a hop
  base: Stand
  joints:
    right_hip_y: 35
    left_hip_y: 35
    right_knee: 55
    left_knee: 55
    right_ankle_y: 20
    left_ankle_y: 20
    waist_y: 20
    right_shoulder_y: -30
    left_shoulder_y: -30

HopPush:
  doc: fast extension of hips, knees and ankles (toes pushing), arms swing forward; the take-off of a hop
  base: Stand
  pose_gain: 1.5
  joints:
    right_hip_y: 0
    left_hip_y: 0
    right_knee: 0
    left_knee: 0
    right_ankle_y: -17
    left_ankle_y: -17
    waist_y: 0
    right_shoulder_y: 60
    left_shoulder_y: 60

HopAir:
  doc: legs a little bent and ready to land, arms forward
  base: Stand
  joints:
    right_hip_y: 10
    left_hip_y: 10
    right_knee: 25
    left_knee: 25
    right_ankle_y: 8
    left_ankle_y: 8
    waist_y: 5
    right_shoulder_y: 30
    left_shoulder_y: 30

BoxReach:
  doc: bow down and reach the floor in front of the right foot with the right hand
  base: Stand
  joints:
    right_hip_y: 110
    left_hip_y: 110
    right_knee: 65
    left_knee: 65
    right_ankle_y: 15
    left_ankle_y: 15
    waist_y: 60
    neck_y: -30
    right_shoulder_y: 123
    right_shoulder_x: -3
    right_shoulder_z: -8
    right_elbow: 35

BoxLift:
  doc: standing again, the right forearm up holding something in the hand
  base: Stand
  joints:
    right_shoulder_y: 40
    right_elbow: 90

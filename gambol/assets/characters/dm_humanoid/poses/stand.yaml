# Poses of dm_control's humanoid, by role (gambol.sim.roles): right_knee_flexion is -right_knee, etc.
Stand:
  doc: upright, knees a little bent, arms as the file has them
  joints:
    right_hip_flexion: 8
    left_hip_flexion: 8
    right_knee_flexion: 16
    left_knee_flexion: 16
    right_ankle_flexion: 8
    left_ankle_flexion: 8
Crouch:
  doc: knees bent, hips back, heels down
  base: Stand
  joints:
    right_hip_flexion: 50
    left_hip_flexion: 50
    right_knee_flexion: 80
    left_knee_flexion: 80
    right_ankle_flexion: 30
    left_ankle_flexion: 30
    spine_flexion: 20

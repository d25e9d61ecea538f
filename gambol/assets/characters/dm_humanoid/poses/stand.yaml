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
  doc: knees bent, soles flat (ankle = knee - hip), a little forward lean; holds on PD alone (deeper falls)
  base: Stand
  joints:
    right_hip_flexion: 30
    left_hip_flexion: 30
    right_knee_flexion: 60
    left_knee_flexion: 60
    right_ankle_flexion: 30
    left_ankle_flexion: 30
    spine_flexion: 10

# Poses of dm_control's CMU humanoid, by role (gambol.sim.roles) where the file maps one.
# At qpos0 the file's legs are spread 20 deg and its soles are tilted toes-down: Stand brings the feet in
# (hip_abduction -18), levels the soles (ankle_flexion = 10 + knee - hip) and bends the knees so the COM is
# over the middle of the feet (it stands only on its toes and the front of its sole capsules otherwise).
Stand:
  doc: upright, feet under the hips and flat, knees bent
  joints:
    right_hip_abduction: -18
    left_hip_abduction: -18
    right_hip_flexion: 5
    left_hip_flexion: 5
    right_knee_flexion: 30
    left_knee_flexion: 30
    right_ankle_flexion: 35
    left_ankle_flexion: 35

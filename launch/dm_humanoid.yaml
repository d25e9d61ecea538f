# dm_control's suite/humanoid.xml (read from the installed dm_control package) with its shipped character
# file (gambol/assets/characters/dm_humanoid): it stands in Stand, and the balance controller - found by role,
# the ankle strategy on this character (docs/character.md) - takes a 60 N x 0.2 s torso push that topples it
# on PD alone.
#   gambol launch dm_humanoid --headless --lockstep --report out.json
name: dm_humanoid
description: dm_control's humanoid stands by role-mapped balance and takes a 60 N push at t = 2 s.
duration: 6
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      character: dm_humanoid
      initial_pose: Stand
      seed: 0
      pushes:
        - {t: 2.0, body: torso, force: [60, 0, 0], duration: 0.2}
      claims:
        balance: ["*_hip_*", "*_knee", "*_ankle_*"]
  - id: balance
    node: balance
    params:
      character: dm_humanoid
      activation: both

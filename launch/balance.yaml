# Standing balance on the reactive layer (gambol.reactive.balance, docs/reactive.md): COM over the support
# by ankle and hip strategies, and a capture-point step when a push is too big for them.
#   gambol launch balance --headless --lockstep --report out.json
#   gambol launch balance --headless --lockstep --set 'sim.pushes=[{t: 2, body: Torso, force: [0, -150, 0], duration: 0.2}]'
# The sim only lets `balance` drive the joints it claims (sim.claims); launch/balance_cpp.yaml runs the C++
# port of the same controller with the same params.
# A killed or crashed balance node is survived (docs/reactive.md "Restart and hot standby"): a replica,
# balance_standby, runs beside it and the sim takes its targets once balance's lapse; balance is respawned.
name: balance
description: The humanoid stands with the balance controller and takes a 150 N x 0.2 s push at t = 2 s.
duration: 6
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      initial_pose: Stand
      seed: 0
      pushes:
        - {t: 2.0, body: Torso, force: [150, 0, 0], duration: 0.2}
      claims:
        balance: ["*_hip_*", "*_knee", "*_ankle_*", "waist_*"]
  - id: balance
    node: balance
    params:
      activation: both          # automatic (sensor conditions) and interactive (commands, actions)
      expiry: 0.1               # targets lapse 0.1 s after their stamp: a dead node hands back to the hold
      stepping: true
    respawn: {policy: on-failure, max_retries: 5, backoff_s: 0.2}   # a crashed controller comes back
    standby: 1                  # balance_standby runs beside it; its targets take over when balance's lapse

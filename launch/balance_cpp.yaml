# Standing balance on the reactive layer, by the C++ port of gambol.reactive.balance (cpp/nodes/balance/,
# docs/cpp.md "C++ balance"): the same params, claims and outputs as the Python node, tick for tick.
# This file is launch/balance.yaml with one line changed: `node: balance` -> `exec: cpp/build/bin/gambol_balance`.
#   python3 cpp/tools/build.py        # once: builds cpp/build/bin/gambol_balance
#   gambol launch balance_cpp --headless --lockstep --report out.json
#   gambol launch balance_cpp --headless --lockstep --set 'sim.pushes=[{t: 2, body: Torso, force: [0, -150, 0], duration: 0.2}]'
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
    exec: cpp/build/bin/gambol_balance
    params:
      activation: both          # automatic (sensor conditions) and interactive (commands, actions)
      expiry: 0.1               # targets lapse 0.1 s after their stamp: a dead node hands back to the hold
      stepping: true
    respawn: {policy: on-failure, max_retries: 5, backoff_s: 0.2}   # a crashed controller comes back
    standby: 1                  # balance_standby runs beside it; its targets take over when balance's lapse

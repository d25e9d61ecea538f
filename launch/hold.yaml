# The sim and one trivial Python controller that holds `Stand` on the script layer (benchmarks, tests).
name: hold
description: The sim and one trivial Python controller holding the Stand pose (benchmarks, tests).
duration: 5
nodes:
  - id: sim
    node: sim
    params: {scene: flat, initial_pose: Stand}
  - id: hold
    node: hold
    params: {pose: Stand, layer: script, expiry: 0.3}

# The sim and one trivial Python controller that holds `Stand` on the script layer (benchmarks, tests).
name: hold
duration: 5
nodes:
  - id: sim
    node: sim
    params: {scene: flat, initial_pose: Stand}
  - id: hold
    node: hold
    params: {pose: Stand, layer: script, expiry: 0.3}

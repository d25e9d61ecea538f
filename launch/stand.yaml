# The character stands on PD alone from the `Stand` pose (paper section 3): no controller at all.
name: stand
description: The humanoid holds the Stand pose with PD control inside the physics loop.
duration: 10
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      initial_pose: Stand
      seed: 0

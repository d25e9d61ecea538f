# The tutorial's controller in a graph (docs/controllers.md): the sim holds Stand, Nod nods the head on top.
#   gambol launch nod --headless --lockstep --duration 5 --report out.json
name: nod
description: The humanoid stands on PD alone and nods its head (gambol/examples/nod.py).
duration: 5
nodes:
  - id: sim
    node: sim
    params: {scene: flat, initial_pose: Stand, seed: 0}
  - id: nod
    node: gambol.examples.nod
    params: {amplitude_deg: 15.0, frequency: 0.5}

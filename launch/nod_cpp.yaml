# launch/nod.yaml with the C++ port of the controller (cpp/nodes/nod/): one line changed.
#   python3 cpp/tools/build.py        # once: builds cpp/build/bin/gambol_nod
name: nod
description: The humanoid stands on PD alone and nods its head (the C++ port, cpp/nodes/nod/nod.cpp).
duration: 5
nodes:
  - id: sim
    node: sim
    params: {scene: flat, initial_pose: Stand, seed: 0}
  - id: nod
    exec: cpp/build/bin/gambol_nod
    params: {amplitude_deg: 15.0, frequency: 0.5, engage_blend: 0.0}

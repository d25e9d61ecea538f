# A walk in 3D, no planar mode: the sequencer runs gambol/assets/sequences/walk3d.yaml (walk2d's SIMBICON cycle
# plus sideways foot placement, pelvis roll and heading control; docs/sequences.md). The left stick steers it in
# play; here a turn can be scheduled from the command line only through a script, so it walks straight.
# Try: gambol launch walk3d --headless --lockstep --report walk3d.json
#      --set 'sim.pushes=[{t: 10, body: Torso, force: [150, 0, 0], duration: 0.2}]'
name: walk3d
description: A SIMBICON-style walk in 3D from keyframed poses, balancing sideways and holding its heading.
duration: 30
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      initial_pose: Stand
      seed: 0
  - id: sequencer
    node: sequencer
    ends_graph: true
    params:
      sequences: [walk3d]
      start: walk3d
      scene: flat

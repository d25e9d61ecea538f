# Paper section 6: a 2D walk cycle from keyframed poses. The sequencer runs gambol/assets/sequences/walk2d.yaml
# (SIMBICON-style: timed swing, then wait for the swing foot's contact; balance feedback on the swing hip,
# the stance hip keeps the pelvis upright) and switches planar mode on from the sequence.
# Try: gambol launch walk2d --headless --lockstep --report walk.json
#      --set 'sim.pushes=[{t: 10, body: Torso, force: [300, 0, 0], duration: 0.2}]'
name: walk2d
description: A SIMBICON-style 2D walk from keyframed poses, in planar mode, switching on foot contact.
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
    ends_graph: true          # a sequencer that fails (a bad sequence file) ends the run at once
    params:
      sequences: [walk2d]
      start: walk
      scene: flat

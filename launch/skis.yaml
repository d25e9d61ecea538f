# Paper figure 4: the same forward push on the torso with normal feet and with long ski-like feet (a geometry
# modifier switched from the sequence gambol/assets/sequences/skis.yaml, which restores the normal feet later).
#   gambol launch skis --headless --lockstep --report skis.json
#   gambol launch skis --headless --lockstep --report feet.json --set 'sequencer.flags={skis: false}'
# 250 N x 0.2 s at t = 2 s: the normal feet fall, the skis stand (numbers in docs/sequences.md).
name: skis
description: A forward push survived on ski feet that normal feet fall to; feet restored from the sequence.
duration: 8
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      initial_pose: Stand
      seed: 0
      pushes:
        - {t: 2.0, body: Torso, force: [250, 0, 0], duration: 0.2}
  - id: sequencer
    node: sequencer
    ends_graph: true
    params:
      sequences: [skis]
      start: skis
      scene: flat
      flags: {skis: true}

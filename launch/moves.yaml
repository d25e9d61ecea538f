# Paper section 6: punch, kick, lean back, pick up the Box (an attachment to the right hand) and a hop, one
# after the other (gambol/assets/sequences/moves.yaml with the flag chain on). Kick and hop run in planar mode,
# switched on and off by their sequences. The sequencer's report (node_reports.sequencer) has each state's
# key-joint tracking and the lowest root height; docs/sequences.md has the measured numbers.
name: moves
description: Punch, kick, lean back, pick up and hop from pose sequences, without falling.
duration: 21
nodes:
  - id: sim
    node: sim
    params:
      scene: props
      initial_pose: Stand
      seed: 0
  - id: sequencer
    node: sequencer
    ends_graph: true
    params:
      sequences: [moves]
      start: punch
      scene: props
      flags: {chain: true}

# Paper figure 3: a ball thrown at the chest; the character raises its hands to block (sequence
# gambol/assets/sequences/block.yaml). The root-force cut is a flag of the sequence:
#   gambol launch block --headless --lockstep --report with_cut.json
#   gambol launch block --headless --lockstep --report without.json --set 'sequencer.flags={cut_forces: false}'
# With the cut the character stays up; without it the same throw knocks it over (docs/sequences.md).
# The throw: a 4 kg ball (the scene's 1 kg ball, mass_scale 4: a medicine ball) pushed off its pedestal 2.5 m away
# at t = 1 s to about 8 m/s toward the chest (force x duration = momentum: 640 N x 0.05 s = 32 kg m/s).
name: block
description: Block a thrown ball with the hands; cut the root forces on impact (paper figure 3).
duration: 4
nodes:
  - id: sim
    node: sim
    params:
      scene: block
      initial_pose: Stand
      seed: 0
      modifiers:
        - {op: mass_scale, body: Ball, args: {scale: 4}}
      pushes:
        - {t: 1.0, body: Ball, force: [-640, 0, 167], duration: 0.05}
  - id: sequencer
    node: sequencer
    ends_graph: true
    params:
      sequences: [block]
      start: block
      scene: block
      flags: {cut_forces: true}

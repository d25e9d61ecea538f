# Paper figure 3: a ball thrown at the chest; the character raises its hands to block it. With the flag
# cut_forces on, entering the block arms a root-force cut: from the ball's first contact, the forces that
# reach the Pelvis are cut for a short time (the upper body still shows the impact) and the character stays
# up; with it off, the same throw knocks the character over. The throw itself is a push on the Ball from the
# sim's `pushes` param (launch/block.yaml). Measured numbers: docs/sequences.md.
doc: block a thrown ball (paper figure 3)
flags:
  cut_forces: true
sensors:
  ball_coming: {kind: near, a: Ball, b: Torso, distance: 2.4}   # the ball starts 2.5 m away
sequences:
  block:
    start: Guard
    states:
      Guard:
        doc: stand and watch the ball
        pose: Stand
        key: [right_knee]
        transitions:
          - {sensor: ball_coming, to: Block}
      Block:
        doc: forearms up in front of chest and face; arm the root-force cut
        pose: BlockBall
        blend: 0.12
        key: [right_shoulder_y, left_shoulder_y, right_elbow, left_elbow]
        enter:
          - physics: cut_forces
            body: Pelvis
            args: {duration: 0.4, mode: hold, on_impact: {by: Ball, min_force: 20}}
            if: cut_forces
        transitions:
          - {contact: {a: Ball, b: skeleton, phase: begin}, to: Impact}
          - {after: 3.0, to: Recover}
      Impact:
        doc: the ball hit; hold the block for 2 s (measured from here)
        pose: BlockBall
        key: [right_shoulder_y, right_elbow]
        transitions:
          - {after: 2.0, to: Recover}
      Recover:
        pose: Stand
        blend: 0.5
        stop: true

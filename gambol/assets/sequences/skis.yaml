# Paper figure 4: change the collision geometry while the simulation runs. Long ski-like feet enlarge the
# support polygon, so a forward push the normal feet fall to is survived; afterwards the sequence restores
# the normal feet and the character goes on standing. With the flag skis off the same sequence runs on
# normal feet (the comparison run). The push comes from the sim's `pushes` param (launch/skis.yaml).
doc: ski feet against a forward push (paper figure 4)
flags:
  skis: true
sequences:
  skis:
    start: Settle
    states:
      Settle:
        pose: Stand
        transitions:
          - {after: 0.5, to: OnSkis}
      OnSkis:
        doc: long feet on (when the flag says so); wait for the push
        pose: Stand
        enter:
          - {physics: geometry, args: {variant: ski, blend: 0.2}, if: skis}
        transitions:
          - {after: 4.0, to: Restore}
      Restore:
        doc: normal feet back, from the sequence
        pose: Stand
        enter:
          - {physics: geometry, args: {variant: normal, blend: 0.3}, if: skis}
        transitions:
          - {after: 3.0, to: Standing}
      Standing:
        pose: Stand
        stop: true

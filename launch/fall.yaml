# Push beyond balance -> protective fall -> get up -> balance again (gambol.reactive.chain, docs/reactive.md).
# One node runs the three stages so only one drives the reactive layer at a time.
#   gambol launch fall --headless --lockstep --report out.json
#   gambol launch fall --headless --lockstep --set 'sim.pushes=[{t: 2, body: Torso, force: [0, -500, 0], duration: 0.2}]'
# The get-up bends physics where an animator would (a helper force on the pelvis and head while it lifts and
# rises: PhysicsCommand push, reported as help in the events and in node_reports.reactive).
name: fall
description: A 500 N sideways push knocks the humanoid over; it falls protectively, gets up and balances.
duration: 14
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      initial_pose: Stand
      seed: 0
      pushes:
        - {t: 2.0, body: Torso, force: [0, 500, 0], duration: 0.2}
  - id: reactive
    node: fall
    params:
      stages: [balance, fall, getup]
    respawn: {policy: on-failure, max_retries: 5, backoff_s: 0.2}   # back in its stage at once (docs/reactive.md)

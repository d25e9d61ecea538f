# Two characters in one world (docs/multi.md): red, 0.75 m in front of blue and facing it, throws a jab, a
# straight right and a low front kick from a pose sequence (gambol/assets/sequences/spar.yaml). Blue covers up
# when it is hit (controllers/guard.py reads the impact sensor: who hit which body, force, impulse) and takes
# the hits on its reactive layer: the chain sleeps until the first hit, then balances; beaten, it falls
# protectively and gets up; red's chain only catches red if its own moves throw it over. Every node is bound to one
# character (`character:`); its topics are that character's (`red/state`, `blue/targets`, ...).
#   gambol launch spar --headless --lockstep --report out.json
# Pads: launch/spar_play.yaml.
name: spar
description: Two humanoids spar; red punches and kicks from a sequence, blue blocks and balances (reactive layer).
duration: 16
# a lockstep participant that does not answer within lockstep_timeout_s is left out of that tick (and the run is
# then no longer reproducible): five Python nodes on a busy 2-core machine can take seconds for one tick
lockstep_timeout_s: 30
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      initial_pose: Stand
      seed: 0
      lockstep_timeout_s: 30    # the sim's own wait for the acks (the top-level key: the nodes' barrier waits)
      characters:
        - {id: red, pos: [0.0, 0.0], heading_deg: 0}
        - id: blue
          pos: [0.75, 0.0]
          heading_deg: 180
          claims: {blue_guard: ["*_shoulder_*", "*_elbow"]}     # the cover drives the arms only
  - id: red_combo
    node: sequencer
    character: red
    params:
      sequences: [spar]
      start: combo
  - id: red_reactive
    node: fall
    character: red
    params:
      stages: [balance, fall, getup]
      start_on: fall            # the combo keeps the legs; the chain only catches a fall and gets red up
      # the animator's hand is on here (docs/reactive.md section 4): with the unassisted defaults neither stood
      # at 16 s (in process: blue's half squat next to red timed out; red, on its back, fell again)
      getup: {assist: true, flatten_s: 1.0}
  - id: blue_guard
    node: scripts
    character: blue
    params:
      controllers:
        - {file: guard.py, class: Guard}
  - id: blue_reactive
    node: fall
    character: blue
    params:
      stages: [balance, fall, getup]
      start_on: impact          # asleep until red first hits blue, then balance (docs/multi.md)
      getup: {assist: true, flatten_s: 1.0}     # as red's

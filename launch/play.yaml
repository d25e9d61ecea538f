# Drive the character live with a gamepad (paper section 6): keyframe poses, sequences, scripts and
# reactive control layered on one simulated character; start toggles interactive <-> autonomous.
#   gambol launch play                       # window + pad (keyboard in the input window without a pad)
#   gambol launch play --headless            # no window; runs until Ctrl-C (or --duration S)
#   gambol launch play --set input.replay=demo --duration 3 --headless   # a recorded pad session
# The pad layout (docs/play.md, docs/img/pad.png) comes from gambol/assets/input/default.yaml.
name: play
description: The humanoid in the dunk scene, driven live from a gamepad through the director.
nodes:
  - id: sim
    node: sim
    params:
      scene: dunk                 # a hoop (Rim), a Ball on a Pedestal: the DunkController has its props
      initial_pose: Stand
      control_rate: 200           # 5 ms control ticks: pad-to-target latency (gambol bench input)
      physics_rate: 1000
      seed: 0
  - id: input
    node: input
    ends_graph: true              # a bad mapping ends the graph (file:line in the log and the report)
    params:
      mapping: default            # gambol/assets/input/default.yaml
      backends: [sdl, hid, keyboard]
      rate: 500                   # polls per second (realtime); lockstep polls once per state
  - id: director
    node: director
    params:
      scene: dunk
      mode: interactive
      autonomous: {script: JumpToDunk}    # start: the character runs up to the hoop by itself
      pose_layer: interactive
      pose_hold: 1.5
      reactive: [fall]            # RB toggles it, guide selects it (gambol/assets/input/default.yaml)
      reactive_selected: fall
      reactive_on: false
  - id: sequencer
    node: sequencer
    params:
      sequences: [walk3d, walk2d, block, skis]   # pad x selects `walk3d` (gambol/assets/sequences)
      active: false               # nothing runs until selected
      select_from_actions: false  # selections come from the director (it holds the mode)
      scene: dunk
  - id: scripts
    node: scripts
    params:
      select_from_actions: false
      library:                    # started when selected (pad y, or the director in autonomous mode)
        - {file: dunk.py, class: DunkController}
        - {file: jump.py, class: JumpToDunk}
  - id: fall
    node: fall                    # reactive layer: balance -> protective fall -> get up (docs/reactive.md)
    params:
      stages: [balance, fall, getup]
      activation: interactive     # off at start so scripts (the dunk) own the legs; RB switches it on
      active: false
    respawn: {policy: on-failure, max_retries: 5, backoff_s: 0.2}   # a crashed chain comes back
  - id: viewer
    node: viewer
    gui: true                     # skipped with --headless; without a display it says so and goes on

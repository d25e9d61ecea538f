# The sparring pair driven from two gamepads (docs/multi.md, docs/play.md): the first pad plugged in drives
# red, the second blue (`pad:` of each input node: plug order; a pad unplugged and plugged in again keeps its
# character). Each character has its own input node, director, sequencer and reactive chain, all bound to it
# (`character:`), so a pad's poses, sequences (x: the spar combo), pushes and reactive toggles reach only its
# character. Blue keeps its guard script (it covers up when hit).
#   gambol launch spar_play
#   gambol launch spar_play --headless --lockstep --duration 10 --set red_input.replay=demo   # no pads: a session
name: spar_play
description: Two humanoids sparring, each driven from its own gamepad (first pad red, second blue).
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      initial_pose: Stand
      seed: 0
      characters:
        - {id: red, pos: [0.0, 0.0], heading_deg: 0}
        - id: blue
          pos: [0.75, 0.0]
          heading_deg: 180
          claims: {blue_guard: ["*_shoulder_*", "*_elbow"]}
  - id: red_input
    node: input
    character: red
    params: {mapping: default, backends: [sdl, hid], pad: 0}
  - id: red_director
    node: director
    character: red
    params:
      mode: interactive
      pose_layer: interactive
      sequencer: red_sequencer
      scripts: red_scripts
      reactive: [red_reactive]
      reactive_selected: red_reactive
      reactive_on: true
  - id: red_sequencer
    node: sequencer
    character: red
    params: {sequences: [spar], active: false, select_from_actions: false}
  - id: red_reactive
    node: fall
    character: red
    params: {stages: [balance, fall, getup], activation: interactive, active: true,
             getup: {assist: true, flatten_s: 1.0}}   # as launch/spar.yaml: two characters get up with the assist
  - id: blue_input
    node: input
    character: blue
    params: {mapping: default, backends: [sdl, hid], pad: 1}
  - id: blue_director
    node: director
    character: blue
    params:
      mode: interactive
      pose_layer: interactive
      sequencer: blue_sequencer
      scripts: blue_guard
      reactive: [blue_reactive]
      reactive_selected: blue_reactive
      reactive_on: true
  - id: blue_sequencer
    node: sequencer
    character: blue
    params: {sequences: [spar], active: false, select_from_actions: false}
  - id: blue_guard
    node: scripts
    character: blue
    params:
      controllers:
        - {file: guard.py, class: Guard}
  - id: blue_reactive
    node: fall
    character: blue
    params: {stages: [balance, fall, getup], activation: interactive, active: true,
             getup: {assist: true, flatten_s: 1.0}}   # as launch/spar.yaml: two characters get up with the assist
  - id: viewer
    node: viewer
    gui: true                     # skipped with --headless; both characters, an overlay and a colour each
    params:
      characters: [{id: red}, {id: blue}]

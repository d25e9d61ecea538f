# gambol default gamepad mapping (SDL GameController names: an Xbox, PlayStation or Switch pad
# all report a/b/x/y by position: a = bottom, b = right, x = left, y = top; see docs/input.md).
version: 1

conditioning:
  stick_deadzone: 0.12        # radial, fraction of full deflection
  trigger_deadzone: 0.05
  axis_deadzone: 0.05         # other axes (pads without a standard mapping)
  curve: {type: expo, k: 0.3} # finer control near the centre
  sticky: []                  # buttons that latch (press on, press again off)

defaults:
  epsilon: 0.01               # stick actions are re-published when they move more than this
  refresh: 0.25               # and re-sent every 0.25 s while held, so receivers' expiry never lapses
  threshold: 0.5              # a trigger used as a button is down beyond half travel

bindings:
  # selecting what drives the character
  - {button: a, action: select_pose, args: {pose: Punch}}
  - {button: b, action: select_pose, args: {pose: Kick}}
  - {button: x, action: select_sequence, args: {sequence: walk3d}}
  - {button: y, action: select_script, args: {controller: DunkController}}
  - {button: guide, action: select_reactive, args: {controller: balance}}
  # chords: hold the left shoulder for other poses on the face buttons
  - {button: a, while: leftshoulder, action: select_pose, args: {pose: Jump}}
  - {button: b, while: leftshoulder, action: select_pose, args: {pose: LeanBack}}
  - {button: x, while: leftshoulder, action: select_pose, args: {pose: PickUp}}
  - {button: y, while: leftshoulder, action: select_pose, args: {pose: Stand}}
  # modes and modified physics
  - {button: start, action: toggle_mode}
  - {button: back, action: reset}
  - {button: rightshoulder, action: toggle_reactive}
  - {button: leftstick, action: toggle_planar}
  - {button: rightstick, action: toggle_skis}
  - {button: misc1, action: toggle_force_cut}
  - {button: dpdown, while: leftshoulder, action: toggle_force_cut}
  # pushes (newtons, world frame; the character faces +x)
  - {button: dpup, action: push, args: {direction: forward, force: 150, duration: 0.2}}
  - {button: dpdown, action: push, args: {direction: back, force: 150, duration: 0.2}}
  - {button: dpleft, action: push, args: {direction: left, force: 150, duration: 0.2}}
  - {button: dpright, action: push, args: {direction: right, force: 150, duration: 0.2}}
  # sticks: x = right, y = up/forward (+1)
  - {stick: left, action: steer, args: {max_speed: 0.8, max_turn: 1.0}}
  - {stick: right, action: lean}
  - {stick: right, while: lefttrigger, action: ik_target, args: {hand: left}}
  - {stick: right, while: righttrigger, action: ik_target, args: {hand: right}}

# keyboard fallback: the same virtual pad, driven by keys (pygame key names)
keyboard:
  buttons:
    a: space
    b: b
    x: x
    y: y
    start: return
    back: backspace
    guide: g
    leftshoulder: q
    rightshoulder: e
    leftstick: p
    rightstick: k
    misc1: c
    dpup: i
    dpdown: m
    dpleft: j
    dpright: l
  axes:
    leftx: [a, d]
    lefty: [w, s]          # SDL convention: -1 is up
    rightx: [left, right]
    righty: [up, down]
    lefttrigger: z
    righttrigger: v

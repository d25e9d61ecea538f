# gambol input session (see gambol/input/session.py)
format: gambol-input-session
version: 1
devices:
- id: 0
  name: Virtual Controller
  guid: ff0013db5669727475616c2043007601
  layout: controller
  axes: [leftx, lefty, rightx, righty, lefttrigger, righttrigger]
  buttons: [a, b, x, y, back, guide, start, leftstick, rightstick, leftshoulder, rightshoulder, dpup, dpdown, dpleft, dpright,
    misc1, paddle1, paddle2, paddle3, paddle4, touchpad]
  hats: 0
entries:
- [0.004, 0, plug, 0, 0]
- [0.2, 0, button, 0, 1]
- [0.3, 0, button, 0, 0]
- [0.5, 0, button, 6, 1]
- [0.58, 0, button, 6, 0]
- [0.84, 0, axis, 2, 0.1000091555528428]
- [0.88, 0, axis, 2, 0.1999877925962096]
- [0.92, 0, axis, 2, 0.2999969481490524]
- [0.96, 0, axis, 2, 0.4000061037018952]
- [1.0, 0, axis, 2, 0.500015259254738]
- [1.04, 0, axis, 2, 0.5999938962981048]
- [1.08, 0, axis, 2, 0.7000030518509476]
- [1.12, 0, axis, 2, 0.8000122074037904]
- [1.2, 0, axis, 3, -0.500015259254738]
- [1.4, 0, axis, 2, 0.0]
- [1.4, 0, axis, 3, 0.0]
- [1.6, 0, button, 10, 1]
- [1.7, 0, unplug, 0, 0]
- [2.1, 0, plug, 0, 0]
- [2.3, 0, button, 1, 1]
- [2.36, 0, button, 1, 0]

# A 2D walk cycle from keyframed poses (paper section 6), SIMBICON style: in planar mode, four states, the
# swing written for the right leg and mirrored for the left. A swing is timed (0.3 s), then the leg reaches
# until the swing foot touches the ground (waiting for the contact matters: switching on the timer alone
# loses the gait). Balance: the swing hip aims the thigh at theta_d = theta_d0 + cd*d + cv*v (world frame,
# d and v: COM position and velocity relative to the stance ankle); the stance hip holds the pelvis upright
# (4 deg forward lean: the lean sets the walking speed). Measured numbers: docs/sequences.md.
doc: SIMBICON-style 2D walk
flags:
  planar: true            # switch planar mode on when the walk starts (off: the sim's `modifiers` param does it)
sequences:
  walk:
    doc: walk forward until told otherwise
    start: Ready
    # The left stick (the `steer` command) sets the speed through the lean: speed +0.8 (stick full forward
    # with the default mapping) leans 8 deg, -0.8 leans 0 deg. Measured: docs/sequences.md.
    steer: {lean_per_speed: 5, lean_range: [-4, 8]}
    enter:
      - {physics: planar, args: {on: true}, if: planar}
    defaults:
      blend: 0
    states:
      Ready:
        pose: Stand
        blend: 0.2
        transitions:
          - {after: 0.5, to: RightSwing}
      RightSwing:
        pose: Walk2dSwing
        feedback: &right_feedback
          - balance: {joint: right_hip_y, ref: LeftFoot, cd: 0.5, cv: 0.2, range: [-30, 50]}
          - upright: {joint: left_hip_y, pitch: 4, kp: 800, kd: 100, joint_kd: 10, max_torque: 300}
        transitions:
          - {after: 0.3, to: RightStrike}
      RightStrike:
        pose: Walk2dStrike
        feedback: *right_feedback
        transitions:
          - {contact: {a: RightFoot, b: ground, min_force: 30, phase: touching}, to: LeftSwing}
      LeftSwing:
        mirror_of: RightSwing
      LeftStrike:
        mirror_of: RightStrike
    transitions:
      - {command: stop, sequence: stand}
  stand:
    doc: stop walking and stand in the Stand pose (planar mode stays on)
    states:
      Halt:
        pose: Stand
        blend: 0.4
        stop: true

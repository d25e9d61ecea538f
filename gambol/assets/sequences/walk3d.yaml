# A walk in 3D (no planar mode): walk2d's SIMBICON cycle and poses, with the sideways plane and the heading
# controlled too. Per stance: the stance hip holds the pelvis pitch (hip_y), roll (hip_x) and heading (hip_z),
# the stance ankle rolls the COM back over the foot (ankle_x: cd 0.3, cv 0.3); the swing hip places the foot
# forward (hip_y: cd 0.5, cv 0.2 on the COM ahead of the stance ankle) and sideways (hip_x: cd 0.5, cv 0.5 on
# the COM beside it, at most 25 deg out so the foot still reaches the ground); a banded second hip_x term swings
# it out the other way, a counterweight, when a push carries the COM out over the stance foot (where no crossover
# step can catch it). The heading goal is where the body faces when the walk
# starts; the left stick's turn moves it, and a trim learned from where the body actually travels (track)
# cancels the gait's sideways drift. A quicker step: when the COM moves faster than 0.35 m/s toward the swing
# side (a sideways push), the swing ends after 0.1 s instead of 0.3 s (the undisturbed walk never gets there).
# Measured numbers: docs/sequences.md.
doc: SIMBICON-style walk in 3D, steerable
sensors:
  # the COM moving fast toward the swing side (a sideways push or a stumble): end the swing early, so the
  # swing foot lands under the falling body instead of hovering while it tips (mirrored: right_ <-> left_)
  right_quick_out: {kind: com_velocity, axis: left, below: -0.35}
  left_quick_out: {kind: com_velocity, axis: left, above: 0.35}
sequences:
  walk3d:
    doc: walk forward in 3D; the left stick sets speed (lean) and turns (heading)
    start: Ready
    steer: {lean_per_speed: 5, lean_range: [-4, 8], turn_rate: 20}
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
          - balance: {joint: right_hip_x, ref: LeftFoot, cd: -0.5, cv: -0.5, axis: left, frame: joint, range: [-30, 25]}
          # the counterweight (issue 18 item 4): the COM heading out over the stance foot's outer edge (a push
          # toward the stance side; no crossover step) swings the free leg out the other way instead of toward
          # the COM. The band's top is above the undisturbed walk's highest offset 2d + 0.6v (-5.20 deg in 60 s,
          # both swings), so unpushed it never acts: the walk and its lockstep state_hash are unchanged
          - balance: {joint: right_hip_x, ref: LeftFoot, cd: 2.0, cv: 0.6, axis: left, frame: joint, range: [-30, 25], band: [-180, -5.05]}
          - upright: {joint: left_hip_y, pitch: 4, kp: 800, kd: 100, joint_kd: 10, max_torque: 300}
          - upright: {joint: left_hip_x, axis: roll, roll: 0, kp: 1200, kd: 120, joint_kd: 10, max_torque: 360}
          - balance: {joint: left_ankle_x, ref: LeftFoot, cd: 0.3, cv: 0.3, axis: left, frame: joint, range: [-20, 20]}
          - upright: {joint: left_hip_z, axis: yaw, track: 0.5, kp: 300, kd: 30, joint_kd: 5, max_torque: 120}
        transitions:
          - {after: 0.3, to: RightStrike}
          - {after: 0.1, sensor: right_quick_out, level: true, to: RightStrike}   # a quicker step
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
      - {command: stop, sequence: stand3d}
  stand3d:
    doc: stop walking and stand in the Stand pose
    states:
      Halt:
        pose: Stand
        blend: 0.4
        stop: true

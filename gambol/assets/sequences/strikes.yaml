# The moves book's punch and kick (gambol/assets/sequences/moves.yaml), for scenes without its Box: the
# playground (launch/play.yaml) loads this book, and its attract mode plays both. Keep them in step with
# moves.yaml. The kick switches planar mode on while it runs (one-legged in 3D the library Kick pose falls,
# with or without the reactive chain under it) and off again; between moves the ankles settle the character.
doc: punch and kick (the moves book's, without the Box), for the playground
sequences:
  punch:
    doc: a right straight punch and back to guard
    start: Ready
    defaults:
      feedback: &ankles
        - balance: {joint: left_ankle_y, ref: [LeftFoot, RightFoot], cd: -1.5, cv: -0.5, frame: joint}
        - balance: {joint: right_ankle_y, ref: [LeftFoot, RightFoot], cd: -1.5, cv: -0.5, frame: joint}
    states:
      Ready:
        pose: Stand
        transitions:
          - {after: 0.5, to: Punch}
      Punch:
        pose: Punch
        blend: 0.15
        key: [right_shoulder_y, right_elbow, waist_z]
        transitions:
          - {after: 0.6, to: Recover}
      Recover:
        pose: Stand
        blend: 0.4
        transitions:
          - {after: 1.2, to: Done}
      Done:
        pose: Stand
        stop: true

  kick:
    doc: a left front kick in planar mode (the left leg, so the Box on the right stays where it is)
    start: Ready
    enter:
      - {physics: planar, args: {on: true}}
    exit:
      - {physics: planar, args: {on: false}}
    defaults:
      feedback:
        - balance: {joint: right_ankle_y, ref: RightFoot, cd: -1.5, cv: -0.5, frame: joint}
        - upright: {joint: right_hip_y, pitch: 0, kp: 800, kd: 100}
    states:
      Ready:
        pose: Stand
        feedback: *ankles
        transitions:
          - {after: 0.8, to: Chamber}
      Chamber:
        pose: LeftKickChamber
        blend: 0.4
        transitions:
          - {after: 0.6, to: Kick}
      Kick:
        pose: LeftKick
        blend: 0.15
        key: [left_hip_y, left_knee]
        transitions:
          - {after: 0.6, to: Retract}
      Retract:
        pose: LeftKickChamber
        blend: 0.3
        transitions:
          - {after: 0.5, to: Down}
      Down:
        pose: Stand
        blend: 0.6
        feedback: *ankles
        transitions:
          - {after: 2.0, to: Done}
      Done:
        pose: Stand
        feedback: *ankles
        stop: true

# Paper section 6: punches, kicks, hops, leaning backwards and picking up objects, each a sequence of its own
# (select one at run time: ControllerCommand{op: select, name: kick} or the action select_sequence), and, with
# the flag `chain` on, one after the other (launch/moves.yaml): punch, kick, lean back, pick up, then the hop
# with the Box in hand (the hop lands about 0.3 m behind where it took off, out of reach of the Box: so last). Punch, lean back and pick up run in 3D; kick
# and hop switch planar mode on while they run (a 2D character cannot fall sideways; paper section 4) and off
# again. Between moves an ankle strategy (balance feedback on both ankles) settles the character. The states
# name their key joints: the report says how close each got to its pose.
doc: punch, kick, hop, lean back, pick up (paper section 6)
flags:
  chain: false        # true: each move selects the next one when it is done
sensors:
  right_foot_loaded: {kind: foot_loaded, body: RightFoot, force: 10}
  hand_at_box: {kind: near, a: RightHand, b: Box, distance: 0.16}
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
          - {after: 1.2, sequence: kick, if: chain}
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
          - {after: 2.0, sequence: lean_back, if: chain}
          - {after: 2.0, to: Done}
      Done:
        pose: Stand
        feedback: *ankles
        stop: true

  hop:
    doc: a small two-footed hop in place, in planar mode
    start: Ready
    enter:
      - {physics: planar, args: {on: true}}
    exit:
      - {physics: planar, args: {on: false}}
    defaults:
      feedback: *ankles
    states:
      Ready:
        pose: Stand
        transitions:
          - {after: 0.8, to: Crouch}
      Crouch:
        pose: HopCrouch
        blend: 0.4
        transitions:
          - {after: 0.7, to: Push}
      Push:
        pose: HopPush
        blend: 0.05
        feedback: []
        key: [right_knee, left_knee]
        transitions:
          - {after: 0.1, sensor: right_foot_loaded, active: false, to: Air}
          - {after: 0.4, to: Air}
      Air:
        pose: HopAir
        blend: 0.1
        feedback:
          - balance: {joint: left_hip_y, ref: [LeftFoot, RightFoot], cd: 0.5, cv: 0.3}
          - balance: {joint: right_hip_y, ref: [LeftFoot, RightFoot], cd: 0.5, cv: 0.3}
        transitions:
          - {after: 0.05, contact: {a: RightFoot, b: ground, phase: touching}, to: Land}
          - {after: 1.0, to: Land}
      Land:
        pose: Landing
        blend: 0.1
        feedback: &landing
          - balance: {joint: left_ankle_y, ref: [LeftFoot, RightFoot], cd: -2.0, cv: -1.25, frame: joint}
          - balance: {joint: right_ankle_y, ref: [LeftFoot, RightFoot], cd: -2.0, cv: -1.25, frame: joint}
        transitions:
          - {after: 0.8, to: Up}
      Up:
        pose: Stand
        blend: 0.8
        feedback: *landing
        transitions:
          - {after: 2.0, to: Done}
      Done:
        pose: Stand
        stop: true

  lean_back:
    doc: lean backwards from the waist and come back
    start: Ready
    defaults:
      feedback: *ankles
    states:
      Ready:
        pose: Stand
        transitions:
          - {after: 0.5, to: Lean}
      Lean:
        pose: LeanBack
        blend: 0.8
        key: [waist_y, neck_y]
        transitions:
          - {after: 1.5, to: Back}
      Back:
        pose: Stand
        blend: 0.8
        transitions:
          - {after: 1.5, sequence: pick_up, if: chain}
          - {after: 1.5, to: Done}
      Done:
        pose: Stand
        stop: true

  pick_up:
    doc: bow down, take the Box in the right hand (an attachment) and stand up with it
    start: Ready
    defaults:
      feedback: *ankles
    states:
      Ready:
        pose: Stand
        transitions:
          - {after: 0.5, to: Reach}
      Reach:
        pose: BoxReach
        blend: 1.5
        key: [right_shoulder_y, waist_y]
        transitions:
          - {sensor: hand_at_box, to: Grab}
          - {after: 4.0, to: Missed}
      Grab:
        pose: BoxReach
        enter:
          - {attach: {link: RightHand, obj: Box}}
        transitions:
          - {after: 0.3, to: Lift}
      Lift:
        pose: BoxLift
        blend: 1.5
        key: [right_elbow]
        transitions:
          - {after: 2.5, sequence: hop, if: chain}
          - {after: 2.5, to: Holding}
      Holding:
        pose: BoxLift
        stop: true
      Missed:
        doc: the hand never came near the Box; stand up empty-handed
        pose: Stand
        blend: 1.0
        stop: true

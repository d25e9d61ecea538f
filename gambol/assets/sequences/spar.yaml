# The sparring demo's combination (launch/spar.yaml): red, 0.75 m in front of blue and facing it, throws a
# jab, a straight right and a low front kick, each followed by a return to the guard stance, then stops. The
# ankles balance between the moves; during the kick the left (stance) ankle and hip keep the body over the foot
# (the kick runs in 3D, without planar mode: the partner's hits push red out of any plane).
doc: red's jab, cross and low kick at a partner in front (launch/spar.yaml)
sequences:
  combo:
    doc: jab, cross, low kick, each back to the stance
    start: Ready
    defaults:
      feedback: &ankles
        - balance: {joint: left_ankle_y, ref: [LeftFoot, RightFoot], cd: -1.5, cv: -0.5, frame: joint}
        - balance: {joint: right_ankle_y, ref: [LeftFoot, RightFoot], cd: -1.5, cv: -0.5, frame: joint}
    states:
      Ready:
        pose: Stand
        transitions:
          - {after: 1.0, to: Jab}
      Jab:
        pose: Jab
        blend: 0.12
        key: [left_shoulder_y, left_elbow]
        transitions:
          - {after: 0.3, to: JabBack}
      JabBack:
        pose: Stand
        blend: 0.25
        transitions:
          - {after: 1.4, to: Cross}
      Cross:
        pose: Cross
        blend: 0.15
        key: [right_shoulder_y, right_elbow, waist_z]
        transitions:
          - {after: 0.5, to: CrossBack}
      CrossBack:
        pose: Stand
        blend: 0.4
        transitions:
          - {after: 1.6, to: Kick}
      Kick:
        pose: LowKick
        blend: 0.2
        key: [right_hip_y, right_knee]
        feedback:
          - balance: {joint: left_ankle_y, ref: LeftFoot, cd: -1.5, cv: -0.5, frame: joint}
          - upright: {joint: left_hip_y, pitch: 0, kp: 800, kd: 100}
        transitions:
          - {after: 0.45, to: KickBack}
      KickBack:
        pose: Stand
        blend: 0.4
        transitions:
          - {after: 2.0, to: Done}
      Done:
        pose: Stand
        stop: true

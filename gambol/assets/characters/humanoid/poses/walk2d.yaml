# Keyframes of the SIMBICON-style 2D walk (gambol/assets/sequences/walk2d.yaml), written for the right leg
# swinging and the left leg carrying the body; the Left* poses are their mirror images.
# In the walk the swing hip angle is a world-frame thigh angle (balance feedback adds to it) and the stance
# hip is driven by the upright feedback, so those two values here are only starting points.

Walk2dSwing:
  doc: right leg swings forward, knee lifted; left leg straight under the body
  base: Stand
  joints:
    waist_y: 0
    right_hip_y: 30
    right_knee: 63
    right_ankle_y: 20
    left_knee: 3
    left_ankle_y: 3
    right_shoulder_y: -15
    left_shoulder_y: 15

Walk2dStrike:
  doc: right leg straightens and reaches for the ground; left leg still carries the body
  base: Stand
  joints:
    waist_y: 0
    right_hip_y: 5
    right_knee: 3
    right_ankle_y: 8
    left_knee: 6
    left_ankle_y: 3
    right_shoulder_y: -15
    left_shoulder_y: 15

Walk2dSwingLeft:
  doc: the mirror image of Walk2dSwing (left leg swings)
  mirror_of: Walk2dSwing

Walk2dStrikeLeft:
  doc: the mirror image of Walk2dStrike
  mirror_of: Walk2dStrike

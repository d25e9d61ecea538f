# The block of paper figure 3 (gambol/assets/sequences/block.yaml): like ArmsUp, but the upper arms turned in so
# both forearms stand side by side in front of the chest and face: a ball thrown at the chest meets the forearms
# (measured: the ball of launch/block.yaml touches only LeftForearm and RightForearm).

BlockBall:
  doc: forearms up and together in front of chest and face, knees braced
  base: ArmsUp
  joints:
    right_shoulder_y: 80
    right_shoulder_x: -20
    right_shoulder_z: -60
    right_elbow: 110
    left_shoulder_y: 80
    left_shoulder_x: -20
    left_shoulder_z: -60
    left_elbow: 110

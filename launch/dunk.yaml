# The paper's dunk (figure 1, appendix A). controllers/jump.py palms the ball, crouches and jumps toward the
# hoop under reduced gravity; near the top of the jump it hands over to the paper's DunkController
# (controllers/dunk.py, pasted as is), which palms the ball toward the rim by IK, releases it when the ball
# or the arm touches the rim and sets the Landing pose; jump.py then lands the character and stands it up.
# A region sensor under the ring (scene dunk, site score_zone) fires `score` when the ball drops through.
name: dunk
description: Jump toward the hoop, then the paper's DunkController dunks the ball; `score` when it goes in.
duration: 8
nodes:
  - id: sim
    node: sim
    params:
      scene: dunk
      initial_pose: Stand
      seed: 0
  - id: scripts
    node: scripts
    params:
      controllers:
        - {file: controllers/jump.py, class: JumpToDunk, character: humanoid}
      library:
        - {file: controllers/dunk.py, class: DunkController, character: humanoid}
      ik_rate: 3.0      # setIKTarget moves toward the rim at most 3 rad/s per joint: a reach, not a jerk

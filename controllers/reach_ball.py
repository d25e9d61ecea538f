"""A small example: look at the ball and put the right palm over it, keeping balance.

    gambol launch launch/dunk.yaml --set 'scripts.controllers=[{file: reach_ball.py}]'
"""

import numpy as np

from gambol.scripting.helpers import keep_com_over_feet, look_at, reach_toward


class ReachForBall:
    above = 0.2         # m above the ball's centre the palm ends (hovering: the hand's tip is 0.1 m past the palm)

    def start(self):
        skeleton.setTargetPose("Stand")
        self.t0 = getTime()
        self.away = getPosition("right_hand_site") + np.array([0.0, 0.06, 0.05])

    def step(self):
        t = getTime() - self.t0
        ball = getPosition("Ball")
        look_at(skeleton, ball, turn_waist=False)   # a turning chest would swing the arm into the ball
        if t < 0.2:                      # the hand starts beside the ball: move off its side first,
            goal = self.away
        elif t < 0.5:                    # straight up beside it,
            goal = np.array([self.away[0], self.away[1], ball[2] + 0.35])
        elif t < 0.8:                    # over it, then down: the ball is not knocked off its stand
            goal = ball + [0.0, 0.0, self.above + 0.2]
        else:
            goal = ball + [0.0, 0.0, self.above]
        self.left = reach_toward(skeleton, goal)
        keep_com_over_feet(skeleton)

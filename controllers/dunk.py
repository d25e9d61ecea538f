# The dunk controller of the paper's Appendix A, pasted as is (SPEC.md section 1). The script host injects
# `skeleton`, `getPosition` and `isColliding`; launch/dunk.yaml runs it after the jump (controllers/jump.py).


class DunkController:
    def start(self):
        skeleton.setTargetPose("PrepareDunk")
        skeleton.attachLink("RightArm", "Ball")

    def step(self):
        # As long as we have the ball, continue to attempt the basket.
        if skeleton.isLinkAttached("RightArm", "Ball"):
            rimPos = getPosition("Rim")
            skeleton.setIKTarget(rimPos)
            # When the ball or the arm touches the rim, the dunk attempt is finished,
            # so release ball and try to land.
            if isColliding("Ball", "Rim") or isColliding(skeleton, "Rim"):
                skeleton.detachLink("RightArm", "Ball")
                skeleton.setTargetPose("Landing")

# ruff: noqa: F821  (the host injects the API globals)
"""The run-up to the paper's dunk: palm the ball, crouch, jump toward the hoop, then hand over to the
DunkController of appendix A (controllers/dunk.py) near the top of the jump, as the paper says its script
"runs after the character has jumped toward the goal". After the landing it restores gravity.

Modified physics, as the paper allows: gravity is scaled down from the take-off to the landing
(`gravity`) so a 1.70 m character gets its hand well above a 2.20 m rim, and the character is kept in its
sagittal plane (`planar`) while it jumps.
"""

import math

import numpy as np

from gambol.scripting.helpers import crouch, keep_com_over_feet, place_feet_under_com


class JumpToDunk:
    # tunables (a launch file may override them: controllers: [{..., params: {gravity: 0.4}}])
    hover = 0.10            # m above the ball's top where the palm starts coming down
    reach_crouch = 0.3      # knee bend while palming the ball (0 standing .. 1 the library Crouch)
    grab_speed = 0.3        # m/s the palm comes down onto the ball
    grab_timeout = 2.0      # s: give up (error event) if the ball was not palmed by then
    raise_time = 0.3        # s to lift the palmed ball off its stand
    lift_time = 0.8         # s to bring the ball up and crouch
    crouch_angles = {"hip_y": 50.0, "knee": 70.0, "ankle_y": 30.0}   # degrees, both legs
    crouch_com_ahead = 0.0  # m: where the crouch holds the COM, ahead of the middle of the feet
    crouch_cv = 0.6         # velocity gain of the balance loop while crouched (damps the sway)
    settle_offset = 0.03    # m: the take-off waits (up to 1.5 s) until the crouched COM is this close to
    settle_speed = 0.04     # its place and this still (m/s)
    lean_deg = 10.0         # torso lean in the crouch (the extension then pushes toward the hoop)
    carry_shoulder_deg = 180.0   # right shoulder flexion while the ball is carried up
    takeoff_angles = {"hip_y": 0.0, "knee": 0.0, "ankle_y": -40.0}
    takeoff_gain = 2.0      # ks_pose of the take-off extension
    gravity = 0.22          # gravity scale from the take-off to the landing
    planar = True           # keep the character in its sagittal plane while it jumps
    apex_speed = 0.3        # m/s: the dunk controller starts when the COM rises slower than this
    landing_lead = 0.05     # m the feet land ahead of the centre of mass
    landing_knee = 30.0     # degrees of knee bend the legs reach for the ground with
    hang_time = 0.25        # s the root hangs still after the release (0: not)
    hang_release = 0.1      # s over which the hang lets go
    landing_hold = 0.0      # s the root is held against the landing impact (0: not)
    landing_release = 0.2   # s over which that hold lets go
    landing_gain = 1.0      # ks_pose of the legs for `soft_time` s after the touchdown
    soft_time = 0.3
    absorb_time = 0.15      # s to blend into the landing crouch after the touchdown
    upright_gain = 1.0      # hip offset per radian of root tilt while landing and standing up
    restore_on_release = False   # True: normal gravity as soon as the ball is released
    clear_time = 0.35       # s the dunking arm is held up after the release, to clear the rim
    cut_time = 0.6          # s the rim's forces on the character do not move its root after the release
    restore_after = 0.6     # s after the landing when gravity goes back to normal
    stand_time = 0.8        # s to rise from the landing crouch to Stand
    planar_off_after = 0.0  # s after standing up when the character goes back to 3D (0: stays planar)
    dunk = "DunkController"

    def start(self):
        self.phase = "reach"
        self.t_phase = getTime()
        skeleton.setTargetPose("Stand")

    def goto(self, phase):
        self.phase = phase
        self.t_phase = getTime()
        self.entering = True
        emitEvent("jump_phase", phase=phase)

    def legs(self, angles, blend, gain=1.0):
        q = {}
        for side in ("right_", "left_"):
            for joint, value in angles.items():
                q[side + joint] = math.radians(value)
        skeleton.setJointAngles(q, blend=blend)

    def step(self):
        t = getTime() - self.t_phase
        entering, self.entering = getattr(self, "entering", True), False
        if self.phase == "reach":
            # up beside the ball first (not through it), then over its top, then down onto it
            ball = getPosition("Ball")
            palm = getPosition("right_hand_site")
            if not hasattr(self, "lift_point"):
                self.lift_point = np.array([palm[0], palm[1] + 0.08, ball[2] + 0.35])
                crouch(skeleton, self.reach_crouch, blend=0.6)     # bend the knees: a straight arm palms the top
            if t < 0.4:
                skeleton.setIKTarget(self.lift_point)
                return
            if t < 0.8:
                skeleton.setIKTarget(ball + np.array([0.0, 0.0, 0.12 + 0.06 + self.hover]))
                return
            height = max(-0.03, self.hover - self.grab_speed * (t - 0.8))
            skeleton.setIKTarget(ball + np.array([0.0, 0.0, 0.12 + 0.06 + height]))
            if isColliding("RightHand", "Ball") and palm[2] > ball[2] + 0.1:
                skeleton.attachLink("RightArm", "Ball")
                self.raise_point = palm + np.array([0.05, 0.08, 0.25])
                self.goto("raise")
            elif t > self.grab_timeout:
                emitEvent("error", message="JumpToDunk: could not palm the ball", palm=list(palm), ball=list(ball))
                self.goto("failed")
        elif self.phase == "raise":
            # lift the ball off its stand before the body goes down (else the stand pushes the character)
            skeleton.setIKTarget(self.raise_point)
            if t >= self.raise_time:
                self.goto("lift")
        elif self.phase == "lift":
            if entering:
                if self.planar:
                    setPlanar(True)
                skeleton.setTargetPose("PrepareDunk", blend=self.lift_time * 0.7)
                # the ball straight overhead, so it rises past the rim instead of under it
                skeleton.setJointAngle("right_shoulder_y", math.radians(self.carry_shoulder_deg),
                                       blend=self.lift_time * 0.7)
                self.legs(self.crouch_angles, blend=self.lift_time * 0.7)
                skeleton.setJointAngle("waist_y", math.radians(self.lean_deg), blend=self.lift_time * 0.7)
            d = keep_com_over_feet(skeleton, target=(self.crouch_com_ahead, 0.0), cv=self.crouch_cv)
            # jump from the same place every time: COM where it should be and still
            settled = abs(float(d[0])) < self.settle_offset and \
                float(np.linalg.norm(skeleton.getCOMVelocity()[:2])) < self.settle_speed
            if t >= self.lift_time and (settled or t >= self.lift_time + 1.5):
                skeleton.clearJointOffsets()
                setGravity(self.gravity)
                skeleton.setJointAngle("waist_y", 0.0)
                self.legs(self.takeoff_angles, blend=0.0)
                skeleton.setGain("*_hip_y", ks=None)
                skeleton.setPoseGain(self.takeoff_gain)
                self.goto("takeoff")
        elif self.phase == "takeoff":
            if not skeleton.isOnGround():
                self.goto("air")
        elif self.phase == "air":
            if skeleton.getCOMVelocity()[2] < self.apex_speed:
                skeleton.releaseJoints()
                skeleton.resetGains()
                # the dunk controller runs under this one: its targets rule until this one sets joints again
                selectController(self.dunk, keep=True, below=True)
                self.goto("dunk")
        elif self.phase == "dunk":
            if entering:
                self.released = False
                if self.cut_time > 0:
                    # as in the paper's figure 3: when the rim hits the ball or the arm, its push does not
                    # get to the root (the arm still shows the hit), so the dunk does not tip the jumper over
                    cutForces("Pelvis", duration=self.cut_time, mode="impulse", on_impact={"by": "Rim", "min_force": 1.0})
            if not self.released and not skeleton.isLinkAttached("RightArm", "Ball"):
                self.t_release = t
                self.arm_back = False
                # the dunk controller let go: the arm may still brush the rim on the way down; as in the
                # paper's figure 3, the rim's pushes on the arm do not get to tip the root over
                self.released = True
                if self.hang_time > 0:
                    # hang on the rim for a moment (the root is held still: cut_forces mode hold), which also
                    # takes out the spin the dunk gave the body, so it drops and lands straight
                    cutForces("Pelvis", duration=self.hang_time, mode="hold", release=self.hang_release)
                if self.restore_on_release:
                    setGravity(1.0)
            if self.released:
                # on the way down, keep the feet coming down under the centre of mass
                # with the trunk kept straight over the hips (no pike: that would tip the pelvis back)
                skeleton.setJointAngle("waist_y", 0.0, blend=0.1)
                place_feet_under_com(skeleton, lead=self.landing_lead, knee_deg=self.landing_knee)
                # and get the dunking arm up and out of the ring before the body drops past the rim
                if t - self.t_release < self.clear_time:
                    skeleton.setJointAngles({"right_shoulder_y": math.radians(175.0), "right_elbow": 0.0,
                                             "right_shoulder_x": math.radians(10.0)})
                elif not self.arm_back:
                    self.arm_back = True
                    skeleton.releaseJoints(["right_shoulder_*", "right_elbow"])
            if t > 0.1 and skeleton.isOnGround():
                self.goto("landed")
        elif self.phase == "landed":
            if entering:
                if self.landing_hold > 0:
                    # the paper's figure 3 again: the landing impact does not get to bounce or tip the root
                    cutForces("Pelvis", duration=self.landing_hold, mode="hold", release=self.landing_release)
                # hold the dunk controller's landing crouch (this controller ranks above it), the arms in
                # front (the ball's stand is beside the character)
                skeleton.setTargetPose("Landing", blend=self.absorb_time)
                skeleton.setPoseGain(self.landing_gain)     # soft legs take the impact instead of bouncing
                skeleton.setJointAngles({"right_shoulder_x": math.radians(10.0), "left_shoulder_x": math.radians(10.0)},
                                        blend=0.1)
            if t >= self.soft_time:
                skeleton.setPoseGain(1.0)
            # the hips stop the trunk tipping, the ankles bring the COM over the feet
            keep_com_over_feet(skeleton, upright_gain=self.upright_gain)
            if t >= max(self.restore_after, self.absorb_time + 0.3):
                # the dunk is over: take the character back from the dunk controller and stand up
                setGravity(1.0)
                stopController(self.dunk)
                skeleton.setTargetPose("Stand", blend=self.stand_time)
                self.goto("stand")
        elif self.phase == "stand":
            keep_com_over_feet(skeleton, upright_gain=self.upright_gain)
            if self.planar_off_after > 0 and t >= self.planar_off_after and self.planar:
                setPlanar(False)
                self.planar = False

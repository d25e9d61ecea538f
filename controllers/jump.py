"""The run-up and the aftermath of the paper's dunk (launch/dunk.yaml).

The paper's DunkController (controllers/dunk.py, appendix A) "runs after the character has jumped toward
the goal". This controller does the rest, with the same script API and the expert helpers:

1. reach: palm the Ball on its stand (IK: up beside it, over its top, down onto it) and attach it;
2. raise: lift it off the stand; lift: ball overhead, crouch, balance the crouch (keep_com_over_feet);
3. takeoff: extend the legs; air: near the top of the jump hand over to the DunkController, which ranks
   under this controller (its targets rule until this one sets joints again);
4. dunk: the DunkController palms the ball toward the rim by IK, releases it on contact and sets the
   Landing pose; this controller then clears the arm out of the ring and brings the feet under the
   centre of mass (place_feet_under_com) for the landing;
5. landed: soft legs, the Landing crouch, balance; then normal gravity and up to Stand.

Modified physics, as the paper allows (section 4):
- gravity is scaled down from the take-off to the landing (`gravity`) so a 1.70 m character gets its
  hand well above a 2.20 m rim;
- the character is kept in its sagittal plane (`planar`);
- when the rim hits the ball or the arm its push does not get to the root (cut_forces, impulse mode);
- after the release the root "hangs on the rim" for `hang_time` s (cut_forces, hold mode), which also
  takes out the spin the dunk gave the body, so it drops and lands straight.
"""

import math

import numpy as np

from gambol.scripting.helpers import crouch, keep_com_over_feet, place_feet_under_com


class JumpToDunk:
    # tunables (a launch file may override them: controllers: [{..., params: {gravity: 0.4}}])
    hover = 0.10            # m above the ball's top where the palm starts coming down
    reach_crouch = 0.3      # knee bend while palming the ball (0 standing .. 1 the library Crouch)
    reach_times = (0.1, 0.3, 0.55)   # s: hand off the ball's side, up beside it, over its top; then down
    grab_speed = 0.4        # m/s the palm comes down onto the ball
    grab_timeout = 2.0      # s: give up (error event) if the ball was not palmed by then
    raise_time = 0.3        # s to lift the palmed ball off its stand
    lift_time = 0.8         # s to bring the ball up and crouch
    crouch_angles = {"hip_y": 40.0, "knee": 65.0, "ankle_y": 30.0}   # degrees, both legs
    lean_deg = 0.0          # torso lean in the crouch
    carry_shoulder_deg = 180.0   # right shoulder flexion while the ball is carried up: straight overhead
    crouch_com_ahead = 0.06 # m: where the crouch holds the COM, ahead of the middle of the feet
    crouch_cv = 0.6         # velocity gain of the crouch's balance loop (damps the sway)
    settle_offset = 0.03    # m: the take-off waits (up to 1.5 s) until the crouched COM is this close to
    settle_speed = 0.04     # its place and this still (m/s): the jump starts the same way every time
    takeoff_angles = {"hip_y": -10.0, "knee": 0.0, "ankle_y": -40.0}
    takeoff_gain = 2.0      # ks_pose of the take-off extension
    gravity = 0.5           # gravity scale from the take-off to the landing
    planar = True           # keep the character in its sagittal plane
    apex_speed = 1.0        # m/s: the dunk controller starts once the COM rises slower than this
    cut_time = 0.6          # s the rim's hits on the ball or arm do not move the root (0: not)
    hang_time = 0.25        # s the root hangs still after the release (0: not)
    hang_release = 0.1      # s over which the hang lets go
    clear_time = 0.35       # s the dunking arm is held up after the release, to clear the ring
    landing_lead = -0.05    # m the ankles land ahead of the centre of mass (negative: behind)
    landing_knee = 30.0     # degrees of knee bend the legs reach for the ground with
    landing_gain = 0.5      # ks_pose for `soft_time` s after the touchdown: soft legs do not bounce
    soft_time = 0.3
    absorb_time = 0.15      # s to blend into the Landing crouch after the touchdown
    upright_gain = 2.0      # hip offset per radian of root tilt while landing and standing up
    restore_after = 0.6     # s after the touchdown when gravity goes back to normal and the rise starts
    stand_time = 0.8        # s to rise from the landing crouch to Stand
    planar_off_after = 0.0  # s after the rise when the character goes back to 3D (0: it stays planar)
    dunk = "DunkController"

    def start(self):
        self.phase = "reach"
        self.t_phase = getTime()
        self.entering = False
        skeleton.setTargetPose("Stand")

    def goto(self, phase):
        self.phase = phase
        self.t_phase = getTime()
        self.entering = True
        emitEvent("jump_phase", phase=phase)

    def legs(self, angles, blend):
        skeleton.setJointAngles({side + joint: math.radians(value) for side in ("right_", "left_")
                                 for joint, value in angles.items()}, blend=blend)

    def step(self):
        t = getTime() - self.t_phase
        entering, self.entering = self.entering, False
        getattr(self, "phase_" + self.phase)(t, entering)

    # ---- the phases ------------------------------------------------------------------------------------
    def phase_reach(self, t, entering):
        # away from the ball's side first, then up beside it (not through it), over its top, down onto it
        ball = getPosition("Ball")
        palm = getPosition("right_hand_site")
        if not hasattr(self, "lift_point"):
            self.clear_point = palm + np.array([0.0, 0.06, 0.0])
            self.lift_point = np.array([palm[0], palm[1] + 0.08, ball[2] + 0.35])
            crouch(skeleton, self.reach_crouch, blend=0.6)
        t_clear, t_up, t_over = self.reach_times
        if t < t_clear:
            skeleton.setIKTarget(self.clear_point)
            return
        if t < t_up:
            skeleton.setIKTarget(self.lift_point)
            return
        if t < t_over:
            skeleton.setIKTarget(ball + np.array([0.0, 0.0, 0.12 + 0.06 + self.hover]))
            return
        height = max(-0.03, self.hover - self.grab_speed * (t - t_over))
        skeleton.setIKTarget(ball + np.array([0.0, 0.0, 0.12 + 0.06 + height]))
        if isColliding("RightHand", "Ball") and palm[2] > ball[2] + 0.1:
            skeleton.attachLink("RightArm", "Ball")
            self.raise_point = palm + np.array([0.05, 0.08, 0.25])
            self.goto("raise")
        elif t > self.grab_timeout:
            emitEvent("error", message="JumpToDunk: could not palm the ball", palm=list(palm), ball=list(ball))
            self.goto("failed")

    def phase_failed(self, t, entering):
        pass

    def phase_raise(self, t, entering):
        # lift the ball off its stand before the body goes down (else the stand pushes the character)
        skeleton.setIKTarget(self.raise_point)
        if t >= self.raise_time:
            self.goto("lift")

    def phase_lift(self, t, entering):
        blend = self.lift_time * 0.7
        if entering:
            if self.planar:
                setPlanar(True)
            skeleton.setTargetPose("PrepareDunk", blend=blend)
            # the ball straight overhead, so it rises past the rim instead of under it
            skeleton.setJointAngle("right_shoulder_y", math.radians(self.carry_shoulder_deg), blend=blend)
            self.legs(self.crouch_angles, blend=blend)
            skeleton.setJointAngle("waist_y", math.radians(self.lean_deg), blend=blend)
        d = keep_com_over_feet(skeleton, target=(self.crouch_com_ahead, 0.0), cv=self.crouch_cv)
        settled = abs(float(d[0])) < self.settle_offset and \
            float(np.linalg.norm(skeleton.getCOMVelocity()[:2])) < self.settle_speed
        if t >= self.lift_time and (settled or t >= self.lift_time + 1.5):
            skeleton.clearJointOffsets()
            setGravity(self.gravity)
            skeleton.setJointAngle("waist_y", 0.0)
            self.legs(self.takeoff_angles, blend=0.0)
            skeleton.setPoseGain(self.takeoff_gain)
            self.goto("takeoff")

    def phase_takeoff(self, t, entering):
        if not skeleton.isOnGround():
            self.goto("air")

    def phase_air(self, t, entering):
        if skeleton.getCOMVelocity()[2] < self.apex_speed:
            skeleton.releaseJoints()
            skeleton.resetGains()
            # the paper's controller takes over; it ranks under this one, so its targets rule until this
            # controller sets joints again
            selectController(self.dunk, keep=True, below=True)
            self.goto("dunk")

    def phase_dunk(self, t, entering):
        if entering:
            self.released = False
            if self.cut_time > 0:
                # paper figure 3: when the rim hits the ball or the arm, its push does not get to the root
                cutForces("Pelvis", duration=self.cut_time, mode="impulse", on_impact={"by": "Rim", "min_force": 1.0})
        if not self.released and not skeleton.isLinkAttached("RightArm", "Ball"):
            # the dunk controller let go (and set its Landing pose)
            self.released = True
            self.t_release = t
            self.arm_back = False
            if self.hang_time > 0:
                cutForces("Pelvis", duration=self.hang_time, mode="hold", release=self.hang_release)
        if self.released:
            # the trunk straight over the hips (a pike would tip the pelvis back) and the feet coming down
            # under the centre of mass
            skeleton.setJointAngle("waist_y", 0.0, blend=0.1)
            place_feet_under_com(skeleton, lead=self.landing_lead, knee_deg=self.landing_knee)
            # the dunking arm up and out of the ring before the body drops past the rim
            if t - self.t_release < self.clear_time:
                skeleton.setJointAngles({"right_shoulder_y": math.radians(175.0), "right_elbow": 0.0,
                                         "right_shoulder_x": math.radians(10.0)})
            elif not self.arm_back:
                self.arm_back = True
                skeleton.releaseJoints(["right_shoulder_*", "right_elbow"])
        if t > 0.1 and skeleton.isOnGround():
            self.goto("landed")

    def phase_landed(self, t, entering):
        if entering:
            # the Landing crouch with soft legs, the arms in front (the ball's stand is beside the character)
            skeleton.setTargetPose("Landing", blend=self.absorb_time)
            skeleton.setPoseGain(self.landing_gain)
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

    def phase_stand(self, t, entering):
        keep_com_over_feet(skeleton, upright_gain=self.upright_gain)
        if self.planar_off_after > 0 and t >= self.planar_off_after and self.planar:
            setPlanar(False)
            self.planar = False

"""Blue's cover in the sparring demo (launch/spar.yaml): a script that reads the impact sensor.

When another character hits this one (`skeleton.impactedBy()`: the sim's `impact` events, who hit which body
with what force and impulse), both forearms come up in front of chest and face (the `Guard` pose's arms, on the
script layer) and stay up `hold` seconds after the last hit; then the arms are released to the layers below.
Every hit it saw is an event `guard {what: hit, body, by, by_character, force, impulse}`. The legs are left to
the reactive layer (balance, protective fall, get up) and the hold pose.
"""

ARMS = ["right_shoulder_y", "right_shoulder_x", "right_shoulder_z", "right_elbow",
        "left_shoulder_y", "left_shoulder_x", "left_shoulder_z", "left_elbow"]


class Guard:
    hold = 2.0          # s the guard stays up after the last hit
    min_force = 20.0    # N: a touch below this is not a hit
    blend = 0.15        # s to bring the arms up

    def start(self):
        self.up_until = -1.0
        self.raised = False
        self.hits = 0
        guard = skeleton.getPoseAngles("Guard")
        self.arms = {j: guard[j] for j in ARMS}

    def step(self):
        now = getTime()
        for hit in skeleton.impactedBy(min_force=self.min_force):
            self.hits += 1
            emitEvent("guard", what="hit", body=hit["body"], by=hit["by"], by_character=hit["by_character"],
                      force=hit["force"], impulse=hit["impulse"], hit_t=hit["t"])
            self.up_until = now + self.hold
        if now < self.up_until and not self.raised:
            skeleton.setJointAngles(self.arms, blend=self.blend)
            self.raised = True
            emitEvent("guard", what="up")
        elif now >= self.up_until and self.raised:
            skeleton.releaseJoints(ARMS)
            self.raised = False
            emitEvent("guard", what="down")

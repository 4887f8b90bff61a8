"""Row (h1) of `millsim bench`: a Python controller with no work per call.

It holds G(q) of its first measurement, as the bench's Rust twin (h0) does, so the two rows
differ only by the cost of calling Python: the copies into ``m``, the call, reading the answer.
"""


class Hold:
    def reset(self, robot):
        self.robot = robot
        self.torque = None

    def update(self, m):
        if self.torque is None:
            self.torque = self.robot.gravity(m.q)
        return self.torque

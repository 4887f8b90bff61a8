"""The paper's two controllers written in Python against millsim's controller interface.

Run one from the command line (from the repository, so that ``examples`` imports)::

    millsim run --controller python:examples.python_controller:Idpd --duration 0.5

or from Python::

    import millsim
    from examples.python_controller import IdpdHc
    millsim.run(controller=IdpdHc(), overrides={"timing.duration_s": 0.5})

The loop calls ``reset(robot)`` once before the first step and ``update(m)`` once per control
period; the torque returned is held until the next call. ``m``'s arrays are refilled at every
call: copy what you keep. The contract: docs/controllers.md.
"""

import numpy as np


class Idpd:
    """Inverse dynamics plus PD with the empirical cutting load, eqs. (2)-(3):
    ``U = M(q) u + psi(q, q') + G(q) + Q_hat``, ``u = q''_d + K_D e' + K_P e``.
    The built-in ``idpd`` computes the same sums (test: equal metrics to 1e-9)."""

    def reset(self, robot):
        self.robot = robot
        self.kp = robot.gains.kp
        self.kd = robot.gains.kd
        self.q_hat = np.zeros(robot.n)

    def pd_acceleration(self, m):
        # eq. (3), in the built-in's order of operations: q''_d + K_D e' + K_P e.
        d = m.desired
        return d.qdd + self.kd * (d.qd - m.qd) + self.kp * (d.q - m.q)

    def update(self, m):
        u = self.pd_acceleration(m)
        self.q_hat = self.robot.empirical_load(m)
        return self.robot.rnea(m.q, m.qd, u) + self.q_hat

    def load_estimate(self):
        return self.q_hat


class IdpdHc(Idpd):
    """IDPD whose load is reconstructed from the previous step's joint sensors, eqs.
    (10)-(11): ``Q_{k-1} = U_{k-1} - (M q''_{k-1} + psi + G)`` at the previous state,
    ``R_c = J_E(q_{k-1})^{-T} Q_{k-1}``, compensated now as ``Q_hat = J_E(q_k)^T R_c``. The
    first step, with no previous one, uses the empirical load."""

    def update(self, m):
        u = self.pd_acceleration(m)
        last = m.last
        if last is None:
            self.q_hat = self.robot.empirical_load(m)
        else:
            q_previous = last.torque - self.robot.rnea(last.q, last.qd, last.qdd)
            jacobian_previous = self.robot.tool_jacobian(last.q)
            r_c = np.linalg.solve(jacobian_previous.T, q_previous)
            self.q_hat = self.robot.tool_jacobian(m.q).T @ r_c
        return self.robot.rnea(m.q, m.qd, u) + self.q_hat


class Pd:
    """A plain PD with gravity compensation, ``U = G(q) + K_P e + K_D e'`` (joint units:
    the gains of the scenario times the diagonal of M at the start). Reports no load
    estimate: the log holds none and says so."""

    def reset(self, robot):
        self.robot = robot
        self.kp = robot.gains.kp
        self.kd = robot.gains.kd
        self.inertia = None

    def update(self, m):
        if self.inertia is None:
            self.inertia = np.diag(self.robot.mass_matrix(m.q)).copy()
        d = m.desired
        e, e_dot = d.q - m.q, d.qd - m.qd
        return self.robot.gravity(m.q) + self.inertia * (self.kp * e + self.kd * e_dot)

//! The joint reference q_d, q'_d, q''_d as a table on a uniform time grid, sampled at any
//! time by quintic Hermite interpolation.
//!
//! Between nodes t_i and t_{i+1} = t_i + h each joint follows the quintic that matches q,
//! q' and q'' at both nodes:
//!
//! ```text
//! q(tau) = c0 + c1 tau + ... + c5 tau^5,   tau = (t - t_i) / h
//! c0 = q_i,  c1 = h q'_i,  c2 = h^2 q''_i / 2,  with D = q_{i+1} - q_i:
//! c3 =  10 D - 6 h q'_i - 4 h q'_{i+1} - 3/2 h^2 q''_i + 1/2 h^2 q''_{i+1}
//! c4 = -15 D + 8 h q'_i + 7 h q'_{i+1} + 3/2 h^2 q''_i -     h^2 q''_{i+1}
//! c5 =   6 D - 3 h q'_i - 3 h q'_{i+1} - 1/2 h^2 q''_i + 1/2 h^2 q''_{i+1}
//! ```
//!
//! so the sampled q_d, q'_d, q''_d are continuous across nodes, q'_d and q''_d are the exact
//! derivatives of the sampled q_d, and at the nodes all three are the inverse kinematics'
//! values. The interpolation error is `O(h^6 q^(6))`; on the Table 1 path with 100 nodes per
//! second it is below 1e-12 rad (the tests bound the tool-pose error it causes).
//!
//! Sampling is O(1) (the grid is uniform) and allocates nothing: this is what the lockstep
//! loop calls once per control step.

use super::ik::Joints;

/// One node of the table: the inverse kinematics at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSample {
    /// t, s.
    pub time: f64,
    /// q_d, rad.
    pub q: Joints,
    /// q'_d, rad/s.
    pub qd: Joints,
    /// q''_d, rad/s^2.
    pub qdd: Joints,
}

/// q_d, q'_d, q''_d at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointReference {
    pub q: Joints,
    pub qd: Joints,
    pub qdd: Joints,
}

/// The table. Constant after construction.
#[derive(Clone, Debug, PartialEq)]
pub struct JointTrajectory {
    step: f64,
    samples: Vec<JointSample>,
}

impl JointTrajectory {
    /// A table from nodes at `t_i = i * step` (at least two nodes, `step > 0`); `None`
    /// otherwise.
    pub fn new(step: f64, samples: Vec<JointSample>) -> Option<Self> {
        if samples.len() < 2 || !(step.is_finite() && step > 0.0) {
            return None;
        }
        Some(Self { step, samples })
    }

    /// Time between nodes, s.
    pub fn step(&self) -> f64 {
        self.step
    }

    pub fn samples(&self) -> &[JointSample] {
        &self.samples
    }

    /// Time of the last node, s.
    pub fn duration(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.time)
    }

    /// q_d, q'_d, q''_d at `t` (s). Before the first node and after the last the arm rests
    /// at the end configuration with zero rates (the path starts and ends at rest, so this
    /// continues it smoothly); a NaN time gives the start.
    pub fn sample(&self, t: f64) -> JointReference {
        let (first, last) = (&self.samples[0], &self.samples[self.samples.len() - 1]);
        if t.is_nan() || t < first.time {
            return JointReference {
                q: first.q,
                qd: Joints::zeros(),
                qdd: Joints::zeros(),
            };
        }
        if t > last.time {
            return JointReference {
                q: last.q,
                qd: Joints::zeros(),
                qdd: Joints::zeros(),
            };
        }
        let index = ((t / self.step) as usize).min(self.samples.len() - 2);
        let (a, b) = (&self.samples[index], &self.samples[index + 1]);
        let h = b.time - a.time;
        let tau = (t - a.time) / h;
        let mut out = JointReference {
            q: Joints::zeros(),
            qd: Joints::zeros(),
            qdd: Joints::zeros(),
        };
        for j in 0..6 {
            let d = b.q[j] - a.q[j];
            let (v0, v1) = (h * a.qd[j], h * b.qd[j]);
            let (a0, a1) = (h * h * a.qdd[j], h * h * b.qdd[j]);
            let c0 = a.q[j];
            let c1 = v0;
            let c2 = 0.5 * a0;
            let c3 = 10.0 * d - 6.0 * v0 - 4.0 * v1 - 1.5 * a0 + 0.5 * a1;
            let c4 = -15.0 * d + 8.0 * v0 + 7.0 * v1 + 1.5 * a0 - a1;
            let c5 = 6.0 * d - 3.0 * v0 - 3.0 * v1 - 0.5 * a0 + 0.5 * a1;
            out.q[j] = c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))));
            out.qd[j] =
                (c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5)))) / h;
            out.qdd[j] =
                (2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5))) / (h * h);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hermite_reproduces_a_quintic_and_the_nodes() {
        // A quintic in t is reproduced exactly (to rounding) by the interpolation.
        let f = |t: f64| 0.3 + t * (0.2 + t * (-0.1 + t * (0.05 + t * (0.01 - 0.002 * t))));
        let df = |t: f64| 0.2 + t * (-0.2 + t * (0.15 + t * (0.04 - 0.01 * t)));
        let ddf = |t: f64| -0.2 + t * (0.3 + t * (0.12 - 0.04 * t));
        let step = 0.25;
        let samples: Vec<JointSample> = (0..=8)
            .map(|i| {
                let t = i as f64 * step;
                JointSample {
                    time: t,
                    q: Joints::repeat(f(t)),
                    qd: Joints::repeat(df(t)),
                    qdd: Joints::repeat(ddf(t)),
                }
            })
            .collect();
        let table = JointTrajectory::new(step, samples).unwrap();
        for i in 0..=200 {
            let t = 2.0 * i as f64 / 200.0;
            let r = table.sample(t);
            // Values of order 1; Horner with 6 terms: 1e-14 covers the rounding.
            assert!((r.q[0] - f(t)).abs() < 1e-14, "t = {t}");
            assert!((r.qd[3] - df(t)).abs() < 1e-13, "t = {t}");
            assert!((r.qdd[5] - ddf(t)).abs() < 1e-12, "t = {t}");
        }
        // Outside: at rest at the ends.
        let before = table.sample(-1.0);
        assert_eq!(before.q[0], f(0.0));
        assert_eq!(before.qd, Joints::zeros());
        let after = table.sample(5.0);
        assert_eq!(after.q[0], f(2.0));
    }
}

//! IDPD-DOB: IDPD whose load estimate is a generalized-momentum disturbance observer (De
//! Luca's residual), which needs q and q' but no measured q''.
//!
//! With `p = M(q) q'` and eq. (1), `p' = U - Q - (psi - M' q') - G`. The residual
//! `r = K_O (p - p(0) - int (U - psi + M' q' - G - r) dt)` obeys `r' = K_O (Q - r)`: a
//! first-order lag of time constant 1 / K_O behind the true load, whatever the load is.
//!
//! In discrete time, between two updates T apart (the control period), the integral is
//! taken exactly as the plant's semi-implicit Euler step makes it:
//! `p_k - p_{k-1} - (M_k - M_{k-1}) q'_k = M_{k-1} (q'_k - q'_{k-1})`, so the observer is
//!
//! `r_k = r_{k-1} + K_O [T (U_{k-1} - psi_{k-1} - G_{k-1} - r_{k-1}) - M_{k-1} (q'_k - q'_{k-1})]`
//!
//! evaluated with one RNEA pass at the previous update's configuration (the momentum change
//! `M_{k-1} (q'_k - q'_{k-1})` and `T (psi + G)` together). Against the plant it converges
//! as `r_k - Q = (1 - K_O T)^k (r_0 - Q)` for a constant load (stable for `K_O T < 1`).
//! The bracket over T is the load of eq. (10) with `q'' = (q'_k - q'_{k-1}) / T`: the
//! observer is IDPD-HC's measurement passed through the first-order low-pass `K_O T`. It
//! trades IDPD-HC's one-step delay for the lag 1 / K_O and attenuates what differentiating
//! noisy velocities amplifies. With a control period of several plant steps, psi and G are
//! held at the previous update over the period (first order in T).
//!
//! The first update starts the observer at the empirical estimate. The load is compensated
//! in joint space, `U = M u + psi + G + r`; the wrench it means, `W = -J_E^{-T} r`, is what
//! the log and the metrics see.

use super::reconstruct::wrench_of_load;
use super::split_law::{generalized_load, SplitLaw};
use super::{ControlError, Controller, Desired, Gains, LoadEstimate, Measurement};
use crate::cutting::CuttingModel;
use crate::dynamics::rnea::{rnea_at_transforms, RneaTerms};
use crate::model::RobotModel;

/// Default K_O, 1/s: a time constant of 1 ms, an eighth of the tooth period.
pub const DEFAULT_DOB_GAIN: f64 = 1000.0;

/// The previous update, as the observer needs it.
struct Previous {
    time: f64,
    q: Vec<f64>,
    qd: Vec<f64>,
    torque: Vec<f64>,
}

pub struct IdpdDob {
    law: SplitLaw,
    gain: f64,
    /// r: the observed load, the paper's Q (N*m).
    residual: Vec<f64>,
    previous: Option<Previous>,
    /// (q'_k - q'_{k-1}) / T, the acceleration the RNEA pass takes.
    rate: Vec<f64>,
}

impl IdpdDob {
    /// `gain`: K_O, 1/s. The robot must have six degrees of freedom (the logged wrench
    /// inverts the 6 x 6 J_E).
    pub fn new(
        model: RobotModel,
        gains: Gains,
        cutting: CuttingModel,
        gain: f64,
    ) -> Result<Self, ControlError> {
        let n = model.dof_count();
        if !(gain.is_finite() && gain > 0.0) {
            return Err(ControlError::BadGain {
                name: "K_O",
                index: 0,
                value: gain,
            });
        }
        Ok(Self {
            law: SplitLaw::six_dof(model, gains, cutting, "idpd-dob")?,
            gain,
            residual: vec![0.0; n],
            previous: None,
            rate: vec![0.0; n],
        })
    }

    /// r, the observed generalized load (the paper's Q), N*m.
    pub fn observed_load(&self) -> &[f64] {
        &self.residual
    }
}

impl Controller for IdpdDob {
    fn name(&self) -> &str {
        "idpd-dob"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        let n = self.residual.len();
        match &self.previous {
            Some(previous) => {
                let period = measurement.time - previous.time;
                for i in 0..n {
                    self.rate[i] = (measurement.qd[i] - previous.qd[i]) / period;
                }
                // T (psi + G) + M (q'_k - q'_{k-1}) at the previous update: one RNEA pass.
                self.law.set_configuration(&previous.q);
                let terms = RneaTerms {
                    gravity: self.law.model.gravity,
                    tool_wrench: None,
                };
                rnea_at_transforms(
                    &self.law.model,
                    &mut self.law.dynamics,
                    &previous.qd,
                    &self.rate,
                    &terms,
                );
                let step = self.gain * period;
                for i in 0..n {
                    let measured = previous.torque[i] - self.law.dynamics.tau[i];
                    self.residual[i] += step * (measured - self.residual[i]);
                }
                self.law.set_configuration(measurement.q);
            }
            None => {
                self.law.set_configuration(measurement.q);
                let wrench = self.law.empirical_wrench(measurement.time, desired);
                generalized_load(&self.law.jacobian, &wrench, &mut self.residual);
            }
        }
        let wrench = wrench_of_load(&self.law, &self.residual, measurement.time, "idpd-dob")?;
        self.law.torque_with_generalized_load(
            measurement,
            desired,
            &self.residual,
            wrench,
            self.previous.is_some(),
            torque,
        );
        match self.previous.as_mut() {
            Some(previous) => {
                previous.time = measurement.time;
                previous.q.copy_from_slice(measurement.q);
                previous.qd.copy_from_slice(measurement.qd);
                previous.torque.copy_from_slice(torque);
            }
            None => {
                self.previous = Some(Previous {
                    time: measurement.time,
                    q: measurement.q.to_vec(),
                    qd: measurement.qd.to_vec(),
                    torque: torque.to_vec(),
                })
            }
        }
        Ok(())
    }

    fn load_estimate(&self) -> Option<&LoadEstimate> {
        Some(self.law.estimate())
    }
}

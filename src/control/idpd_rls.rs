//! IDPD-RLS: IDPD whose empirical model learns its six Table 2 coefficients online, by
//! recursive least squares on the wrench IDPD-HC reconstructs (eqs. 10-11).
//!
//! The mechanistic model is linear in its coefficients ([`CuttingModel::regressor`]): with the
//! controller's case `k0` as the unit, the load in the feed frame at time t is
//! `y(t) = Phi(t) s`, `Phi` the 4 x 6 regressor (Fx, Fy, Fz, Mz of each coefficient alone) and
//! `s` the coefficients relative to `k0` (1 = the controller's case). Each update:
//!
//! 1. reconstruct the previous step's wrench on the tool and turn it into that step's feed
//!    frame, `y = (F_x, F_y, F_z, (2 / D) M_z)` (the torque over the tool radius, so the
//!    four rows have the unit and size of a force and weigh alike);
//! 2. one RLS update per row with the regressor of the previous step's spindle angle:
//!    `K = P phi / (lambda + phi^T P phi)`, `s += K (y_i - phi^T s)`, `P = (P - K phi^T P) / lambda`
//!    (lambda, the forgetting factor, applied once per step);
//! 3. compensate the empirical load of the identified coefficients `k0 * s` at the current
//!    time and measured pose, as IDPD does.
//!
//! The moments Mx, My of the reconstruction are not used: the model has none. The first
//! update is IDPD's with `k0`. The identified coefficients are logged every step
//! (`Control.identified_coefficients`).

use super::reconstruct::Reconstruction;
use super::split_law::SplitLaw;
use super::{ControlError, Controller, Desired, Gains, LoadEstimate, Measurement};
use crate::cutting::CuttingModel;
use crate::model::process::CuttingCoefficients;
use crate::model::RobotModel;

/// Default forgetting factor: none (the coefficients of a cut are constant).
pub const DEFAULT_RLS_FORGETTING: f64 = 1.0;
/// The largest magnitude of a coefficient relative to the controller's case that the
/// identification accepts. Table 2's two cases differ by up to a factor 10 (Kac: 1118.9 vs
/// 112 N/mm^2), so 20 keeps every real case reachable while stopping the estimate from
/// running away when the reconstructed wrench holds what the model cannot explain
/// (friction, model error). The sign is left free: a bound at zero stalls the fit (the
/// axial pair Kac, Kae is barely excited over the first steps, and a clamped estimate
/// keeps the covariance it shrank).
pub const RLS_MAX_RELATIVE: f64 = 20.0;

/// Default initial covariance of the relative coefficients: about 100% prior spread.
pub const DEFAULT_RLS_COVARIANCE: f64 = 1.0;

pub struct IdpdRls {
    law: SplitLaw,
    /// The controller's case: the unit of the relative coefficients.
    unit: CuttingCoefficients,
    /// The controller's cutting model, for the regressor.
    cutting: CuttingModel,
    forgetting: f64,
    /// s, relative to `unit`.
    relative: [f64; 6],
    covariance: [[f64; 6]; 6],
    /// `unit * s` (Ktc, Krc, Kac in N/m^2, Kte, Kre, Kae in N/m).
    identified: [f64; 6],
    reconstruction: Reconstruction,
    /// 2 / D, 1/m.
    moment_weight: f64,
}

impl IdpdRls {
    /// `cutting`: the controller's empirical model, whose coefficients are the start and the
    /// unit. The robot must have six degrees of freedom.
    pub fn new(
        model: RobotModel,
        gains: Gains,
        cutting: CuttingModel,
        forgetting: f64,
        initial_covariance: f64,
    ) -> Result<Self, ControlError> {
        let n = model.dof_count();
        for (name, value, ok) in [
            ("lambda", forgetting, forgetting > 0.0 && forgetting <= 1.0),
            (
                "P_0",
                initial_covariance,
                initial_covariance.is_finite() && initial_covariance > 0.0,
            ),
        ] {
            if !ok {
                return Err(ControlError::BadGain {
                    name,
                    index: 0,
                    value,
                });
            }
        }
        let unit = *cutting.coefficients();
        let mut covariance = [[0.0; 6]; 6];
        for (i, row) in covariance.iter_mut().enumerate() {
            row[i] = initial_covariance;
        }
        let moment_weight = 2.0 / cutting.diameter();
        Ok(Self {
            law: SplitLaw::six_dof(model, gains, cutting.clone(), "idpd-rls")?,
            identified: unit.as_array(),
            unit,
            cutting,
            forgetting,
            relative: [1.0; 6],
            covariance,
            reconstruction: Reconstruction::new("idpd-rls", n),
            moment_weight,
        })
    }

    /// One scalar RLS update with regressor row `phi` and measurement `y`, forgetting
    /// `lambda`.
    fn learn(&mut self, phi: &[f64; 6], y: f64, lambda: f64) {
        let p = &self.covariance;
        let p_phi: [f64; 6] = std::array::from_fn(|i| (0..6).map(|j| p[i][j] * phi[j]).sum());
        let denominator = lambda + (0..6).map(|i| phi[i] * p_phi[i]).sum::<f64>();
        if !(denominator.is_finite() && denominator > 0.0) {
            return;
        }
        let gain: [f64; 6] = std::array::from_fn(|i| p_phi[i] / denominator);
        let prediction: f64 = (0..6).map(|i| phi[i] * self.relative[i]).sum();
        for (s, k) in self.relative.iter_mut().zip(&gain) {
            // A guard, not a constraint of the fit: |s| stays within RLS_MAX_RELATIVE.
            *s = (*s + k * (y - prediction)).clamp(-RLS_MAX_RELATIVE, RLS_MAX_RELATIVE);
        }
        // P = (P - K (P phi)^T) / lambda: P is symmetric, so phi^T P = (P phi)^T.
        for (row, k) in self.covariance.iter_mut().zip(&gain) {
            for (p, p_phi_j) in row.iter_mut().zip(&p_phi) {
                *p = (*p - k * p_phi_j) / lambda;
            }
        }
    }
}

impl Controller for IdpdRls {
    fn name(&self) -> &str {
        "idpd-rls"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        let measured = self
            .reconstruction
            .previous_wrench(&mut self.law, measurement)?;
        let learned = match (measured, measurement.last_step) {
            // Nothing to learn from a step without cutting: its regressor describes a cut.
            (Some(wrench), Some(last)) if last.cutting => {
                // The previous step's feed frame, at the configuration just set (q_{k-1}).
                let world_from_feed = self.law.world_from_tool() * last.feed_in_tool;
                let force = world_from_feed.inverse_transform_vector(&wrench.force);
                let moment = world_from_feed.inverse_transform_vector(&wrench.moment);
                let measured = [force.x, force.y, force.z, self.moment_weight * moment.z];
                let regressor = self.cutting.regressor(last.time, &self.unit);
                for (row, y) in measured.iter().enumerate() {
                    let phi: [f64; 6] = std::array::from_fn(|j| {
                        let load = regressor[j].as_array();
                        if row == 3 {
                            self.moment_weight * load[3]
                        } else {
                            load[row]
                        }
                    });
                    let lambda = if row == 0 { self.forgetting } else { 1.0 };
                    self.learn(&phi, *y, lambda);
                }
                let unit = self.unit.as_array();
                self.identified = std::array::from_fn(|j| unit[j] * self.relative[j]);
                self.law
                    .set_cutting(CuttingCoefficients::from_array(self.identified));
                true
            }
            _ => false,
        };
        self.law.set_configuration(measurement.q);
        let wrench = self.law.empirical_wrench(measurement.time, desired);
        self.law
            .torque(measurement, desired, wrench, learned, torque);
        Ok(())
    }

    fn load_estimate(&self) -> Option<&LoadEstimate> {
        Some(self.law.estimate())
    }

    fn reconstructed_load(&self) -> Option<&[f64]> {
        self.reconstruction.reported(&self.law)
    }

    fn identified_coefficients(&self) -> Option<&[f64]> {
        Some(&self.identified)
    }
}

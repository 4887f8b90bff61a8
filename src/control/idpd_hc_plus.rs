//! IDPD-HC+: the empirical model predicts how the load changes over the step, the
//! measurement corrects its bias.
//!
//! `W_hat_k = W_emp(t_k, q_k) + (W_rec(k-1) - W_emp(t_{k-1}, q_{k-1}))`
//!
//! with `W_rec(k-1)` IDPD-HC's reconstruction of the previous step (eqs. 10-11) and `W_emp`
//! the controller's empirical model (its own coefficients) at the measured tool pose. IDPD-HC
//! is this with the empirical change left out (`W_hat_k = W_rec(k-1)`): its error is the
//! whole change of the load over one step; here it is only the change of the model's error.
//! With a model whose coefficients are a constant factor off, that is the factor's share of
//! the change. The first step is the empirical estimate alone.

use super::reconstruct::Reconstruction;
use super::split_law::SplitLaw;
use super::{ControlError, Controller, Desired, Gains, LoadEstimate, Measurement};
use crate::cutting::CuttingModel;
use crate::model::RobotModel;

pub struct IdpdHcPlus {
    law: SplitLaw,
    /// Q_{k-1} of eq. (10), the paper's sign.
    reconstruction: Reconstruction,
}

impl IdpdHcPlus {
    /// The robot must have six degrees of freedom (eq. 11 inverts the 6 x 6 J_E).
    pub fn new(
        model: RobotModel,
        gains: Gains,
        cutting: CuttingModel,
    ) -> Result<Self, ControlError> {
        let n = model.dof_count();
        Ok(Self {
            law: SplitLaw::six_dof(model, gains, cutting, "idpd-hc-plus")?,
            reconstruction: Reconstruction::new("idpd-hc-plus", n),
        })
    }
}

impl Controller for IdpdHcPlus {
    fn name(&self) -> &str {
        "idpd-hc-plus"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        // The residual of the previous step: measured minus modelled, both at q_{k-1}.
        let measured = self
            .reconstruction
            .previous_wrench(&mut self.law, measurement)?;
        let residual = match (measured, measurement.last_step) {
            (Some(measured), Some(last)) => {
                let previous = Desired {
                    feed_in_tool: last.feed_in_tool,
                    cutting: last.cutting,
                    ..*desired
                };
                let modelled = self.law.empirical_wrench(last.time, &previous);
                Some(measured - modelled)
            }
            _ => None,
        };
        self.law.set_configuration(measurement.q);
        let empirical = self.law.empirical_wrench(measurement.time, desired);
        let wrench = match &residual {
            Some(residual) => empirical + *residual,
            None => empirical,
        };
        self.law
            .torque(measurement, desired, wrench, residual.is_some(), torque);
        Ok(())
    }

    fn load_estimate(&self) -> Option<&LoadEstimate> {
        Some(self.law.estimate())
    }

    fn reconstructed_load(&self) -> Option<&[f64]> {
        self.reconstruction.reported(&self.law)
    }
}

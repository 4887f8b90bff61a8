//! IDPD-HC: IDPD whose load estimate is reconstructed from the previous step's joint
//! sensors (eqs. 10-11), the empirical estimate serving only the first step.
//!
//! `Q_{k-1} = U_{k-1} - (M(q_{k-1}) q''_{k-1} + psi(q_{k-1}, q'_{k-1}) + G(q_{k-1}))` (eq. 10)
//! `R_c = J_E(q_{k-1})^{-T} Q_{k-1}` (eq. 11), the load as a wrench; the controller then
//! compensates it at the current configuration, `Q_hat_k = J_E(q_k)^T R_c`. In our sign
//! convention the wrench on the tool is `W = -R_c`, and `Q = -J^T W`.

use super::reconstruct::Reconstruction;
use super::split_law::SplitLaw;
use super::{ControlError, Controller, Desired, Gains, LoadEstimate, Measurement};
use crate::cutting::CuttingModel;
use crate::model::RobotModel;

pub struct IdpdHc {
    law: SplitLaw,
    /// Q_{k-1} of eq. (10), the paper's sign.
    reconstruction: Reconstruction,
}

impl IdpdHc {
    /// `cutting`: the empirical model used on the first step only. The robot must have six
    /// degrees of freedom (eq. 11 inverts the 6 x 6 J_E).
    pub fn new(
        model: RobotModel,
        gains: Gains,
        cutting: CuttingModel,
    ) -> Result<Self, ControlError> {
        let n = model.dof_count();
        Ok(Self {
            law: SplitLaw::six_dof(model, gains, cutting, "idpd-hc")?,
            reconstruction: Reconstruction::new("idpd-hc", n),
        })
    }
}

impl Controller for IdpdHc {
    fn name(&self) -> &str {
        "idpd-hc"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        let reconstructed = self
            .reconstruction
            .previous_wrench(&mut self.law, measurement)?;
        self.law.set_configuration(measurement.q);
        let wrench = match reconstructed {
            Some(wrench) => wrench,
            None => self.law.empirical_wrench(measurement.time, desired),
        };
        self.law.torque(
            measurement,
            desired,
            wrench,
            reconstructed.is_some(),
            torque,
        );
        Ok(())
    }

    fn load_estimate(&self) -> Option<&LoadEstimate> {
        Some(self.law.estimate())
    }

    fn reconstructed_load(&self) -> Option<&[f64]> {
        self.reconstruction.reported(&self.law)
    }
}

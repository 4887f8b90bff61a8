//! IDPD: inverse dynamics plus PD with the empirical cutting-load estimate (eqs. 2-3).

use super::split_law::SplitLaw;
use super::{ControlError, Controller, Desired, Gains, LoadEstimate, Measurement};
use crate::cutting::CuttingModel;
use crate::model::RobotModel;

pub struct Idpd {
    law: SplitLaw,
}

impl Idpd {
    /// `cutting`: the controller's empirical model (its own coefficients).
    pub fn new(
        model: RobotModel,
        gains: Gains,
        cutting: CuttingModel,
    ) -> Result<Self, ControlError> {
        Ok(Self {
            law: SplitLaw::new(model, gains, cutting)?,
        })
    }
}

impl Controller for Idpd {
    fn name(&self) -> &str {
        "idpd"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        // The empirical estimate at the measured tool pose (our FK of the measured q).
        self.law.set_configuration(measurement.q);
        let wrench = self.law.empirical_wrench(measurement.time, desired);
        self.law.torque(measurement, desired, wrench, false, torque);
        Ok(())
    }

    fn load_estimate(&self) -> Option<&LoadEstimate> {
        Some(self.law.estimate())
    }
}

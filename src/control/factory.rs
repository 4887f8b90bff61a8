//! Controllers by name: the one place that knows every controller type, so a new one is
//! added here and in nothing else (the loop calls them through [`Controller`]).

use super::{ControlError, Controller, Gains, Idpd, IdpdHc};
use crate::cutting::CuttingModel;
use crate::model::RobotModel;

/// The names `millsim run --controller` accepts, in `compare`'s order.
pub const CONTROLLER_NAMES: [&str; 2] = ["idpd", "idpd-hc"];

/// Builds a controller; `cutting` is its empirical load model.
pub fn controller_by_name(
    name: &str,
    model: RobotModel,
    gains: Gains,
    cutting: CuttingModel,
) -> Result<Box<dyn Controller>, ControlError> {
    match name {
        "idpd" => Ok(Box::new(Idpd::new(model, gains, cutting)?)),
        "idpd-hc" => Ok(Box::new(IdpdHc::new(model, gains, cutting)?)),
        other => Err(ControlError::UnknownController {
            name: other.to_string(),
            known: CONTROLLER_NAMES.join(", "),
        }),
    }
}

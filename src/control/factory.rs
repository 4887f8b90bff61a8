//! Controllers by name: the one place that knows every controller type, so a new one is
//! added here and in nothing else (the loop calls them through [`Controller`]).

use super::extension::{ControllerContext, ControllerSpec};
use super::idpd_dob::DEFAULT_DOB_GAIN;
use super::idpd_rls::{DEFAULT_RLS_COVARIANCE, DEFAULT_RLS_FORGETTING};
use super::{ControlError, Controller, Gains, Idpd, IdpdDob, IdpdHc, IdpdHcPlus, IdpdRls};
use crate::cutting::CuttingModel;
use crate::model::RobotModel;
use crate::scenario::ControllerSection;

/// The names `millsim run --controller` accepts, in the order of the docs: the paper's two,
/// then the estimators beyond it.
pub const CONTROLLER_NAMES: [&str; 5] = ["idpd", "idpd-hc", "idpd-hc-plus", "idpd-dob", "idpd-rls"];

/// The controllers `compare` runs unless told.
pub const DEFAULT_COMPARISON: [&str; 2] = ["idpd", "idpd-hc"];

/// Builds a controller; `cutting` is its empirical load model, `tuning` the scenario's
/// `[controller]` section (the estimators' own keys).
pub fn controller_by_name(
    name: &str,
    model: RobotModel,
    gains: Gains,
    cutting: CuttingModel,
    tuning: &ControllerSection,
) -> Result<Box<dyn Controller>, ControlError> {
    match name {
        "idpd" => Ok(Box::new(Idpd::new(model, gains, cutting)?)),
        "idpd-hc" => Ok(Box::new(IdpdHc::new(model, gains, cutting)?)),
        "idpd-hc-plus" => Ok(Box::new(IdpdHcPlus::new(model, gains, cutting)?)),
        "idpd-dob" => Ok(Box::new(IdpdDob::new(
            model,
            gains,
            cutting,
            tuning.dob_gain_per_s.unwrap_or(DEFAULT_DOB_GAIN),
        )?)),
        "idpd-rls" => Ok(Box::new(IdpdRls::new(
            model,
            gains,
            cutting,
            tuning.rls_forgetting.unwrap_or(DEFAULT_RLS_FORGETTING),
            tuning
                .rls_initial_covariance
                .unwrap_or(DEFAULT_RLS_COVARIANCE),
        )?)),
        other => Err(ControlError::UnknownController {
            name: other.to_string(),
            known: CONTROLLER_NAMES.join(", "),
        }),
    }
}

/// Builds the controller a name stands for ([`ControllerSpec`]): a built-in, a Python class,
/// or a plug-in library.
pub fn build_controller(
    spec: &ControllerSpec,
    context: ControllerContext,
) -> Result<Box<dyn Controller>, ControlError> {
    match spec {
        ControllerSpec::Builtin(name) => controller_by_name(
            name,
            context.model,
            context.gains,
            context.cutting,
            &context.tuning,
        ),
        ControllerSpec::Python { module, class } => {
            super::python::load_class(module, class, context)
        }
        ControllerSpec::Plugin { path } => super::plugin::load_plugin(path, context),
    }
}

/// Whether the controller a name stands for can be loaded (its module and class, its
/// library and interface version), without building it: checked before a run writes
/// anything.
pub fn check_loadable(spec: &ControllerSpec) -> Result<(), ControlError> {
    match spec {
        ControllerSpec::Builtin(_) => Ok(()),
        ControllerSpec::Python { module, class } => super::python::check_class(module, class),
        ControllerSpec::Plugin { path } => super::plugin::check_plugin(path),
    }
}

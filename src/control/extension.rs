//! A controller of one's own in the closed loop: what it is built from
//! ([`ControllerContext`]), how a caller hands one to the run API ([`ControllerFactory`]),
//! and the controller names of the command line that load one ([`ControllerSpec`]:
//! `python:MODULE:CLASS`, `plugin:PATH`).

use super::{ControlError, Controller, Gains, CONTROLLER_NAMES};
use crate::cutting::CuttingModel;
use crate::model::RobotModel;
use crate::scenario::ControllerSection;
use std::path::PathBuf;

/// What a controller is built from: everything the controller side of the run knows, none
/// of the plant's truth.
#[derive(Clone, Debug)]
pub struct ControllerContext {
    /// The controller's robot model (the nominal one; the plant may differ by the scenario's
    /// mismatch). Its tool frame, `model.tool()`, is where the tool Jacobian and pose are
    /// taken.
    pub model: RobotModel,
    /// The scenario's gains, eq. (5).
    pub gains: Gains,
    /// The plant's step, s.
    pub plant_dt_s: f64,
    /// Plant steps per control period: `update` runs every this many steps.
    pub control_period_steps: u32,
    /// The controller's empirical cutting model (the scenario's controller case and
    /// coefficient scale): what IDPD compensates.
    pub cutting: CuttingModel,
    /// The scenario's `[controller]` section (the built-in estimators' own keys).
    pub tuning: ControllerSection,
}

impl ControllerContext {
    /// The control period, s.
    pub fn control_period_s(&self) -> f64 {
        self.plant_dt_s * f64::from(self.control_period_steps.max(1))
    }
}

/// Builds a controller for one run. A factory rather than a built controller, because the
/// context (the model of the scenario's robot, its gains, the control period) exists only
/// once the request's scenario is resolved, and each run of a request (each sweep point)
/// gets a fresh controller.
pub trait ControllerFactory: Send + Sync {
    fn build(&self, context: ControllerContext) -> Result<Box<dyn Controller>, ControlError>;
}

impl<F> ControllerFactory for F
where
    F: Fn(ControllerContext) -> Result<Box<dyn Controller>, ControlError> + Send + Sync,
{
    fn build(&self, context: ControllerContext) -> Result<Box<dyn Controller>, ControlError> {
        self(context)
    }
}

/// A controller as the command line and sweep specs name it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ControllerSpec {
    /// One of [`CONTROLLER_NAMES`].
    Builtin(&'static str),
    /// `python:MODULE:CLASS`: the class is imported from `MODULE` (the current directory
    /// and `PYTHONPATH` searched) and instantiated without arguments.
    Python { module: String, class: String },
    /// `plugin:PATH`: a shared library implementing `include/millsim_controller.h`.
    Plugin { path: PathBuf },
}

impl ControllerSpec {
    /// Parses a controller name; the error names the forms accepted.
    pub fn parse(text: &str) -> Result<Self, ControlError> {
        if let Some(name) = CONTROLLER_NAMES.iter().find(|n| **n == text) {
            return Ok(ControllerSpec::Builtin(name));
        }
        let unknown = |why: &str| ControlError::UnknownController {
            name: text.to_string(),
            known: format!(
                "{}, python:MODULE:CLASS, plugin:PATH.so{why}",
                CONTROLLER_NAMES.join(", ")
            ),
        };
        if let Some(rest) = text.strip_prefix("python:") {
            let Some((module, class)) = rest.rsplit_once(':') else {
                return Err(unknown(
                    "; give the module and the class: python:my_controllers:MyIdpd",
                ));
            };
            let dotted = |s: &str| {
                !s.is_empty()
                    && s.split('.').all(|part| {
                        part.chars()
                            .next()
                            .is_some_and(|c| c.is_alphabetic() || c == '_')
                            && part.chars().all(|c| c.is_alphanumeric() || c == '_')
                    })
            };
            if !dotted(module) || !dotted(class) {
                return Err(unknown(
                    "; MODULE and CLASS must be Python names (a dotted module, a class)",
                ));
            }
            return Ok(ControllerSpec::Python {
                module: module.into(),
                class: class.into(),
            });
        }
        if let Some(path) = text.strip_prefix("plugin:") {
            if path.is_empty() {
                return Err(unknown(
                    "; give the library's path: plugin:./libmy_controller.so",
                ));
            }
            return Ok(ControllerSpec::Plugin { path: path.into() });
        }
        Err(unknown(""))
    }

    /// The stem of the run's files (`DIR/<stem>.mcap`): the name itself for a built-in,
    /// `python-MODULE-CLASS` and `plugin-<library stem>` otherwise (no `:` or `/`).
    pub fn file_stem(&self) -> String {
        match self {
            ControllerSpec::Builtin(name) => (*name).to_string(),
            ControllerSpec::Python { module, class } => format!("python-{module}-{class}"),
            ControllerSpec::Plugin { path } => format!(
                "plugin-{}",
                path.file_stem()
                    .map_or_else(|| "library".into(), |s| s.to_string_lossy().into_owned())
            ),
        }
    }
}

/// Whether `name` is acceptable as the name of a caller's own controller: it keys the
/// run's files and metrics, so it must be a plain file stem and not shadow a built-in, or
/// name a Python class as the command line does (`python:MODULE:CLASS`, a Python object's).
pub fn check_custom_name(name: &str) -> Result<(), ControlError> {
    if matches!(
        ControllerSpec::parse(name),
        Ok(ControllerSpec::Python { .. })
    ) {
        return Ok(());
    }
    let plain = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !name.starts_with('.');
    if !plain || CONTROLLER_NAMES.contains(&name) {
        return Err(ControlError::BadCustomName {
            name: name.to_string(),
            builtins: CONTROLLER_NAMES.join(", "),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_names_parse_into_the_three_kinds_and_bad_ones_say_the_forms() {
        assert_eq!(
            ControllerSpec::parse("idpd-hc").unwrap(),
            ControllerSpec::Builtin("idpd-hc")
        );
        let python = ControllerSpec::parse("python:examples.python_controller:Idpd").unwrap();
        assert_eq!(
            python,
            ControllerSpec::Python {
                module: "examples.python_controller".into(),
                class: "Idpd".into()
            }
        );
        assert_eq!(python.file_stem(), "python-examples.python_controller-Idpd");
        let plugin = ControllerSpec::parse("plugin:/tmp/x/libpd.so").unwrap();
        assert_eq!(plugin.file_stem(), "plugin-libpd");
        for bad in [
            "idpd-x",
            "python:nomodule",
            "python:a b:C",
            "python::C",
            "plugin:",
        ] {
            let message = ControllerSpec::parse(bad).unwrap_err().to_string();
            assert!(message.contains(bad), "{message}");
            assert!(message.contains("python:MODULE:CLASS"), "{message}");
        }
    }

    #[test]
    fn a_custom_name_must_be_a_plain_stem_and_not_a_builtin() {
        assert!(check_custom_name("my-pd_2.0").is_ok());
        for bad in ["", "idpd", "a/b", "a:b", ".hidden"] {
            assert!(check_custom_name(bad).is_err(), "{bad}");
        }
    }
}

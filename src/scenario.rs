//! The closed-loop scenario as data (`models/paper_scenario.toml`): durations, steps, the
//! Table 2 cases of plant and controller, initial offset, gains. Loaded, overridden from the
//! command line, then validated as a whole; every refusal names the key and the value.

use crate::control::Gains;
use crate::model::ModelError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub scenario: ScenarioSection,
    pub timing: TimingSection,
    pub start: StartSection,
    pub plant: PlantSection,
    pub controller: ControllerSection,
    /// Directory `scenario.model` is relative to (the scenario file's; not serialised, so a
    /// metrics file stays valid on another checkout).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSection {
    pub name: String,
    /// The robot file, relative to the scenario file (see [`Scenario::model_path`]).
    pub model: PathBuf,
}

#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TimingSection {
    pub duration_s: f64,
    pub plant_dt_s: f64,
    pub control_period_steps: u32,
    pub transient_s: f64,
}

#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StartSection {
    pub initial_offset_rad: Vec<f64>,
}

#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    pub cutting_case: u32,
}

#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    pub cutting_case: u32,
    pub kp_per_s2: Vec<f64>,
    pub kd_per_s: Vec<f64>,
}

/// The built-in scenario: the paper's.
pub const DEFAULT_SCENARIO: &str =
    concat!(env!("CARGO_MANIFEST_DIR"), "/models/paper_scenario.toml");

/// Longest run accepted, in plant steps (a guard against a typo like `duration_s = 5e6`).
pub const MAX_STEPS: f64 = 1e8;

impl Scenario {
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let path_text = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path_text.clone(),
            source,
        })?;
        let mut scenario: Scenario = toml::from_str(&text).map_err(|e| ModelError::Syntax {
            path: path_text.clone(),
            message: e.to_string(),
        })?;
        scenario.base_dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        scenario.validate(&path_text)?;
        Ok(scenario)
    }

    /// Checks every field; `origin` names where the values came from (file or flags).
    pub fn validate(&self, origin: &str) -> Result<(), ModelError> {
        let bad = |key: &str, value: String, reason: &str| ModelError::BadValue {
            path: origin.to_string(),
            key: key.to_string(),
            value,
            reason: reason.to_string(),
        };
        let t = &self.timing;
        for (key, value) in [
            ("timing.duration_s", t.duration_s),
            ("timing.plant_dt_s", t.plant_dt_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(bad(
                    key,
                    value.to_string(),
                    "must be a positive number of seconds",
                ));
            }
        }
        if !(t.transient_s.is_finite() && t.transient_s >= 0.0 && t.transient_s < t.duration_s) {
            return Err(bad(
                "timing.transient_s",
                t.transient_s.to_string(),
                "must be zero or positive and shorter than timing.duration_s",
            ));
        }
        if t.plant_dt_s > 1e-2 {
            return Err(bad(
                "timing.plant_dt_s",
                t.plant_dt_s.to_string(),
                "is longer than 10 ms: the 130 Hz tooth passing would not be resolved",
            ));
        }
        if t.duration_s / t.plant_dt_s > MAX_STEPS {
            return Err(bad(
                "timing.duration_s",
                t.duration_s.to_string(),
                &format!(
                    "gives more than {MAX_STEPS:e} plant steps at plant_dt_s = {}",
                    t.plant_dt_s
                ),
            ));
        }
        if t.control_period_steps == 0 {
            return Err(bad(
                "timing.control_period_steps",
                "0".into(),
                "must be at least 1",
            ));
        }
        if let Some(v) = self
            .start
            .initial_offset_rad
            .iter()
            .find(|v| !v.is_finite())
        {
            return Err(bad(
                "start.initial_offset_rad",
                format!("{v}"),
                "must be finite numbers",
            ));
        }
        let c = &self.controller;
        for (key, values) in [
            ("controller.kp_per_s2", &c.kp_per_s2),
            ("controller.kd_per_s", &c.kd_per_s),
        ] {
            if let Some(v) = values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(bad(
                    key,
                    format!("{v}"),
                    "gains must be positive finite numbers",
                ));
            }
        }
        if c.kp_per_s2.len() != c.kd_per_s.len()
            || c.kp_per_s2.len() != self.start.initial_offset_rad.len()
        {
            return Err(bad(
                "controller.kp_per_s2",
                format!("{} values", c.kp_per_s2.len()),
                &format!(
                    "kp_per_s2, kd_per_s and start.initial_offset_rad need one value per joint (they have {}, {}, {})",
                    c.kp_per_s2.len(),
                    c.kd_per_s.len(),
                    self.start.initial_offset_rad.len()
                ),
            ));
        }
        Ok(())
    }

    /// The robot file: `scenario.model` resolved against [`Scenario::base_dir`].
    pub fn model_path(&self) -> PathBuf {
        self.base_dir.join(&self.scenario.model)
    }

    pub fn gains(&self) -> Gains {
        Gains {
            kp: self.controller.kp_per_s2.clone(),
            kd: self.controller.kd_per_s.clone(),
        }
    }

    /// Number of plant steps of the run.
    pub fn steps(&self) -> usize {
        (self.timing.duration_s / self.timing.plant_dt_s).round() as usize
    }
}

//! The closed-loop scenario as data (`models/paper_scenario.toml`): durations, steps, the
//! Table 2 cases of plant and controller, initial offset, gains; and, when present, the joint
//! sensors (`[sensing]`), how the plant differs from the controllers' model (the mismatch
//! keys of `[plant]`) and the tuning of the estimators beyond the paper (`[controller]`).
//! Loaded, overridden from the command line ([`overrides`]: `--set KEY=VALUE`), then
//! validated as a whole; every refusal names the key and the value.
//!
//! Every key added after the paper's scenario is optional and left out of the serialised
//! scenario when absent, so a scenario without them writes the same `metrics.json` and log
//! attachments as before they existed.

pub mod overrides;
pub mod plant;
pub mod sensing;

pub use crate::model::PerJoint;
pub use plant::{PlantSection, PlantSpec};
pub use sensing::{SensingSection, SensingSpec};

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
    /// The joint sensors; absent: ideal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensing: Option<SensingSection>,
    /// The arm from a URDF or xacro file; absent: the robot file's own (Table 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotSection>,
    /// Where the workpiece stands; absent: the robot file's placement (Table 1), or for a
    /// `[robot]` arm a placement found for it (`crate::path::placement`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub workpiece: Option<WorkpieceSection>,
    /// The cut beyond the robot file's `[process]`: regeneration; absent: the nominal chip.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub process: Option<ScenarioProcessSection>,
    /// A part program in place of the robot file's spiral; absent: the spiral.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<ScenarioPathSection>,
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

/// `[robot]`: a 6-axis arm described by a URDF (or xacro) file, milling with the process,
/// tool and path of the robot file (`scenario.model`) mounted at `tool_link`.
#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// The URDF (`.urdf`) or xacro (`.xacro`, `.urdf.xacro`) file, relative to the scenario
    /// file (a path given on the command line: to the current directory). Required; a
    /// default (empty) only so that other `robot.*` keys can be set before it (a sweep's
    /// `[set]` before its grid of files), the validation refuses it empty.
    #[serde(default)]
    pub file: PathBuf,
    /// The link the spindle is fixed to; default: the deepest link of the file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_link: Option<String>,
    /// The tool tip in the tool link's frame, mm; default `[0, 0, L]`, L the tool's overall
    /// length (`tool.overall_length_mm`): the end mill along the link's +z.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_tip_mm: Option<Vec<f64>>,
    /// The tool frame E's orientation in the tool link's frame, fixed-axis roll, pitch, yaw
    /// (as URDF's `rpy`), degrees; default `[180, 0, 0]`: z_E along the link's -z, from the
    /// tip back into the spindle, as the Table 1 tool frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_rpy_deg: Option<Vec<f64>>,
    /// Directories searched for `$(find PKG)` of a xacro file (a folder named PKG in one of
    /// them), relative like `file`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub package_path: Option<Vec<PathBuf>>,
    /// `xacro:arg` values of a xacro file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub xacro_args: Option<std::collections::BTreeMap<String, String>>,
}

/// `[path]`: a part program (G-code, RS-274 subset: `crate::path::gcode`) in the workpiece
/// frame (origin at the top face centre, axes along the base's), timed with these limits.
#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioPathSection {
    /// The program (`.nc`, `.ngc`, `.gcode`, `.tap`, ...), relative like `robot.file`.
    pub file: PathBuf,
    /// Speed of rapids (G0), mm/s; default 250 (`MotionLimits::default`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rapid_feed_mm_per_s: Option<f64>,
    /// Largest tool acceleration along the path, m/s^2; default 2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_acceleration_m_per_s2: Option<f64>,
    /// Largest tool jerk along the path, m/s^3; default 50.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_jerk_m_per_s3: Option<f64>,
}

/// `[process]` of a scenario: how the plant's cut departs from the nominal chip.
#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioProcessSection {
    /// The chip of each tooth is the nominal feed plus the tool tip's deviation from the path
    /// now against one tooth period ago (`crate::cutting::regeneration`): the plant can
    /// chatter. Default false: the nominal chip `c sin(phi)`.
    #[serde(default)]
    pub regenerative: bool,
    /// The axial depth of cut a, mm, in place of the robot file's `process.axial_depth_mm`
    /// (plant and controllers alike).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axial_depth_mm: Option<f64>,
    /// The spindle speed n, rpm, in place of the robot file's cutting speed (v_c = pi D n; a
    /// part program's `S` wins over it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spindle_rpm: Option<f64>,
}

impl Scenario {
    /// True when the plant's chip is regenerative (`[process] regenerative = true`).
    pub fn regenerative(&self) -> bool {
        self.process.as_ref().is_some_and(|p| p.regenerative)
    }
}

/// `[workpiece]`: the placement of the robot file's workpiece (its size stays).
#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WorkpieceSection {
    /// Centre of the workpiece's top face in the robot's base frame, mm.
    pub top_face_center_mm: Vec<f64>,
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
pub struct ControllerSection {
    pub cutting_case: u32,
    pub kp_per_s2: Vec<f64>,
    pub kd_per_s: Vec<f64>,
    /// `idpd-dob`: the observer gain K_O, 1/s (its time constant is 1 / K_O).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dob_gain_per_s: Option<f64>,
    /// `idpd-rls`: the forgetting factor lambda in (0, 1] (1: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rls_forgetting: Option<f64>,
    /// `idpd-rls`: the initial covariance of the relative coefficients (their prior spread,
    /// squared: 1 trusts the controller's case to about 100%).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rls_initial_covariance: Option<f64>,
    /// Every coefficient of the controllers' empirical cutting model (the controller case)
    /// times this factor: a coefficient error of known size (1: none; absent: 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coefficient_scale: Option<f64>,
}

/// The diagonal gains of eq. (5).
#[derive(Clone, Debug, PartialEq)]
pub struct Gains {
    /// k_P,i, 1/s^2.
    pub kp: Vec<f64>,
    /// k_D,i, 1/s.
    pub kd: Vec<f64>,
}

impl Gains {
    /// The paper's gains: K_P = diag(22500 x4, 16900 x2), K_D = diag(300 x4, 260 x2) —
    /// critically damped pairs (300 = 2 sqrt(22500), 260 = 2 sqrt(16900)).
    pub fn paper() -> Self {
        Self {
            kp: vec![22500.0, 22500.0, 22500.0, 22500.0, 16900.0, 16900.0],
            kd: vec![300.0, 300.0, 300.0, 300.0, 260.0, 260.0],
        }
    }
}

/// Longest run accepted, in plant steps (a guard against a typo like `duration_s = 5e6`).
pub const MAX_STEPS: f64 = 1e8;

impl Scenario {
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let path_text = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::ScenarioIo {
            path: path_text.clone(),
            source,
        })?;
        Self::parse(&text, &path_text, path.parent().unwrap_or(Path::new(".")))
    }

    /// A scenario file's text, parsed and validated; `path` labels the messages, `base_dir`
    /// is where its relative paths start.
    pub fn parse(text: &str, path: &str, base_dir: &Path) -> Result<Self, ModelError> {
        let mut scenario: Scenario = toml::from_str(text).map_err(|e| ModelError::Syntax {
            path: path.to_string(),
            message: crate::model::toml_error(&e, text),
        })?;
        scenario.base_dir = base_dir.to_path_buf();
        scenario.validate(path)?;
        Ok(scenario)
    }

    /// Checks every field; `origin` names where the values came from (file or flags). The
    /// sections that build runtime parts are checked by resolving them as their users do
    /// (`sensing::resolve`, `PlantSection::resolve`), so that what passes here builds.
    pub fn validate(&self, origin: &str) -> Result<(), ModelError> {
        let bad = |key: &str, value: String, reason: &str| ModelError::BadValue {
            path: origin.to_string(),
            key: key.to_string(),
            value,
            reason: reason.to_string(),
        };
        if let Some(reason) = crate::output::directory_name_refusal(&self.scenario.name) {
            return Err(bad(
                "scenario.name",
                format!("{:?}", self.scenario.name),
                reason,
            ));
        }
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
            // Named by the one whose length differs from the other two.
            let (kp, kd, offset) = (
                c.kp_per_s2.len(),
                c.kd_per_s.len(),
                self.start.initial_offset_rad.len(),
            );
            let (key, len) = if kp == kd {
                ("start.initial_offset_rad", offset)
            } else if kp == offset {
                ("controller.kd_per_s", kd)
            } else {
                ("controller.kp_per_s2", kp)
            };
            return Err(bad(
                key,
                format!("{len} values"),
                &format!(
                    "kp_per_s2, kd_per_s and start.initial_offset_rad need one value per joint (they have {}, {}, {})",
                    c.kp_per_s2.len(),
                    c.kd_per_s.len(),
                    self.start.initial_offset_rad.len()
                ),
            ));
        }
        let n = self.start.initial_offset_rad.len();
        sensing::resolve(self.sensing.as_ref(), n, t.plant_dt_s, origin)?;
        self.plant.resolve(n, t.plant_dt_s, origin)?;
        if let Some(gain) = c.dob_gain_per_s {
            if !(gain.is_finite() && gain > 0.0 && gain * t.plant_dt_s < 1.0) {
                return Err(bad(
                    "controller.dob_gain_per_s",
                    gain.to_string(),
                    &format!(
                        "must be positive and below 1 / plant_dt_s = {} 1/s (the discrete observer is stable for K_O h < 1)",
                        1.0 / t.plant_dt_s
                    ),
                ));
            }
        }
        if let Some(lambda) = c.rls_forgetting {
            if !(lambda > 0.0 && lambda <= 1.0) {
                return Err(bad(
                    "controller.rls_forgetting",
                    lambda.to_string(),
                    "must be in (0, 1] (1: no forgetting)",
                ));
            }
        }
        if let Some(scale) = c.coefficient_scale {
            if !(scale.is_finite() && scale > 0.0) {
                return Err(bad(
                    "controller.coefficient_scale",
                    scale.to_string(),
                    "must be a positive finite factor (1: the controller case's coefficients as they are)",
                ));
            }
        }
        self.validate_robot(origin)?;
        if let Some(p0) = c.rls_initial_covariance {
            if !(p0.is_finite() && p0 > 0.0) {
                return Err(bad(
                    "controller.rls_initial_covariance",
                    p0.to_string(),
                    "must be a positive finite number",
                ));
            }
        }
        Ok(())
    }

    /// `[robot]`, `[workpiece]` and `plant.torque_limits`.
    fn validate_robot(&self, origin: &str) -> Result<(), ModelError> {
        let bad = |key: &str, value: String, reason: &str| ModelError::BadValue {
            path: origin.to_string(),
            key: key.to_string(),
            value,
            reason: reason.to_string(),
        };
        let finite3 = |key: &str, values: &[f64]| -> Result<(), ModelError> {
            if values.len() != 3 || values.iter().any(|v| !v.is_finite()) {
                return Err(bad(
                    key,
                    format!("{values:?}"),
                    "needs three finite numbers [x, y, z]",
                ));
            }
            Ok(())
        };
        if let Some(limits) = &self.plant.torque_limits {
            if limits != "urdf" && limits != "none" {
                return Err(bad(
                    "plant.torque_limits",
                    format!("{limits:?}"),
                    "must be \"urdf\" (motors saturate at the URDF effort) or \"none\"",
                ));
            }
            if limits == "urdf" && self.robot.is_none() {
                return Err(bad(
                    "plant.torque_limits",
                    format!("{limits:?}"),
                    "needs a URDF robot ([robot] file): the robot file states no effort limits",
                ));
            }
        }
        if let Some(w) = &self.workpiece {
            finite3("workpiece.top_face_center_mm", &w.top_face_center_mm)?;
        }
        if let Some(p) = &self.process {
            for (key, value) in [
                ("process.axial_depth_mm", p.axial_depth_mm),
                ("process.spindle_rpm", p.spindle_rpm),
            ] {
                if let Some(v) = value.filter(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err(bad(key, v.to_string(), "must be a positive finite number"));
                }
            }
        }
        if let Some(p) = &self.path {
            for (key, value) in [
                ("path.rapid_feed_mm_per_s", p.rapid_feed_mm_per_s),
                (
                    "path.max_acceleration_m_per_s2",
                    p.max_acceleration_m_per_s2,
                ),
                ("path.max_jerk_m_per_s3", p.max_jerk_m_per_s3),
            ] {
                if let Some(v) = value.filter(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err(bad(key, v.to_string(), "must be a positive finite number"));
                }
            }
        }
        let Some(robot) = &self.robot else {
            return Ok(());
        };
        let name = robot.file.to_string_lossy();
        if name.is_empty() {
            return Err(bad(
                "robot.file",
                "(missing)".into(),
                "[robot] needs the URDF or xacro file of the arm (robot.file or --robot)",
            ));
        }
        if !(name.ends_with(".urdf") || name.ends_with(".xacro") || name.ends_with(".xml")) {
            return Err(bad(
                "robot.file",
                format!("{name:?}"),
                "must be a URDF (.urdf, .xml) or xacro (.xacro, .urdf.xacro) file; the DH robot \
                 file goes in scenario.model",
            ));
        }
        if let Some(tip) = &robot.tool_tip_mm {
            finite3("robot.tool_tip_mm", tip)?;
        }
        if let Some(rpy) = &robot.tool_rpy_deg {
            finite3("robot.tool_rpy_deg", rpy)?;
        }
        if robot.tool_link.as_deref() == Some("") {
            return Err(bad("robot.tool_link", "\"\"".into(), "must name a link"));
        }
        if !self.plant.is_nominal() {
            return Err(bad(
                "plant",
                "mismatch keys".into(),
                "apply to the robot file's arm only: with a [robot] URDF the plant is the URDF \
                 as MuJoCo reads it; remove the plant's mismatch keys",
            ));
        }
        Ok(())
    }

    /// The URDF or xacro file of `[robot]`, resolved against [`Scenario::base_dir`].
    pub fn robot_path(&self) -> Option<PathBuf> {
        self.robot.as_ref().map(|r| self.base_dir.join(&r.file))
    }

    /// The part program of `[path]`, resolved against [`Scenario::base_dir`].
    pub fn program_path(&self) -> Option<PathBuf> {
        self.path.as_ref().map(|p| self.base_dir.join(&p.file))
    }

    /// The timing limits of `[path]` (defaults where a key is absent).
    pub fn motion_limits(&self) -> crate::path::gcode::MotionLimits {
        let mut limits = crate::path::gcode::MotionLimits::default();
        if let Some(p) = &self.path {
            if let Some(v) = p.rapid_feed_mm_per_s {
                limits.rapid_feed_m_per_s = v * 1e-3;
            }
            if let Some(v) = p.max_acceleration_m_per_s2 {
                limits.max_acceleration_m_per_s2 = v;
            }
            if let Some(v) = p.max_jerk_m_per_s3 {
                limits.max_jerk_m_per_s3 = v;
            }
        }
        limits
    }

    /// Whether the plant's motors saturate at the URDF effort limits (`plant.torque_limits`).
    pub fn saturates_at_effort_limits(&self) -> bool {
        self.plant.torque_limits.as_deref() == Some("urdf")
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

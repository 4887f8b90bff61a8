//! The MuJoCo plant, reached through MuJoCo's Python bindings in an embedded CPython.
//!
//! This is the only module that touches pyo3. Everything it returns is plain Rust
//! (nalgebra types, `String`s), and every number comes from MuJoCo itself
//! (`python/millsim_plant.py`: `mj_inverse`, `mj_fullM`, `mj_jac`, `mj_applyFT`), so the rest
//! of millsim can compare its own dynamics against it:
//!
//! `tau = M(q) qdd + c(q, qd) + g(q)` (eq. 1 without the load), with
//! [`Evaluation::qfrc_inverse`] = `tau`, [`Evaluation::mass_matrix`] = `M`,
//! [`Evaluation::bias`] = `c + g`, [`Evaluation::gravity`] = `g`, and
//! [`Evaluation::wrench_qfrc`] = `J^T [f; t]` (eq. 10: the generalized force of a wrench at the
//! tool point, i.e. `Q` of eq. 1 for the cutting wrench `R_c`).
//!
//! For a controller in lockstep, [`MujocoPlant::begin_step`] / [`MujocoPlant::finish_step`]
//! split MuJoCo's step around it (`stepping.rs`: `mj_step1`, sensors, controller, `ctrl` and
//! the tool wrench, `mj_step2`), with [`MujocoPlant::reset`], [`MujocoPlant::set_timestep`]
//! and divergence reported as [`PlantError::Diverged`]. [`MujocoPlant::set_bridge`] chooses
//! who calls MuJoCo's step functions: Python ([`Bridge::Python`], the reference) or Rust
//! through MuJoCo's C entry points in the library the Python package loaded
//! ([`Bridge::Direct`], `direct.rs`, no Python call per step); the results are identical.
//!
//! The interpreter is started once per process as the project venv ([`python_env`]); a
//! missing or mismatched venv gives a [`PlantError`] that names `python/setup.sh`.
//!
//! Do not call into this module from inside a `Python::attach` closure held elsewhere: the
//! first call starts the interpreter under a lock.

mod convert;
mod direct;
mod model;
mod pinocchio;
mod python_env;
mod stepper;
mod stepping;

use std::path::PathBuf;

use nalgebra::{DMatrix, DVector, Isometry3, Matrix6xX, Vector3};
use pyo3::{PyErr, Python};

pub use self::direct::{
    check_abi, mujoco_library_path, set_profiling_timer, CHECKED_MUJOCO_VERSION,
    CHECKED_MUJOCO_VERSION_STRING,
};
pub use self::model::{MujocoModel, DEFAULT_TOOL_SITE};
pub use self::pinocchio::{pinocchio_available, pinocchio_loads, pinocchio_reference};
pub use self::python_env::{
    python_env, run_in_host_interpreter, venv_path, PythonEnv, DEFAULT_VENV,
};
pub use self::stepper::{PlantSensors, MUJOCO_MAX_VALUE};
pub use self::stepping::MujocoPlant;

/// How the stepping API reaches MuJoCo ([`MujocoPlant::set_bridge`]). Both step the same
/// `mjModel` / `mjData`, compiled and owned by the Python package, with bitwise-identical
/// results; they differ in who calls MuJoCo's step functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Bridge {
    /// `mujoco.mj_step1` / `mujoco.mj_step2` called through the embedded interpreter each
    /// step: the reference, and the fallback when the direct bridge refuses the library.
    #[default]
    Python,
    /// MuJoCo's C entry points called from Rust in the library the Python package loaded
    /// (`direct.rs`): no Python call per step.
    Direct,
}

impl Bridge {
    /// The names `--bridge` accepts.
    pub const NAMES: [&'static str; 2] = ["python", "direct"];

    pub fn name(self) -> &'static str {
        match self {
            Bridge::Python => "python",
            Bridge::Direct => "direct",
        }
    }
}

impl std::fmt::Display for Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Bridge {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text {
            "python" => Ok(Bridge::Python),
            "direct" => Ok(Bridge::Direct),
            other => Err(format!(
                "unknown bridge '{other}' (known: {})",
                Bridge::NAMES.join(", ")
            )),
        }
    }
}

/// What the plant of a URDF robot adds to MuJoCo's import of the file
/// ([`MujocoPlant::load_urdf_plant`]).
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfPlantMount {
    /// The body (URDF link) the tool is fixed to.
    pub tool_link: String,
    /// The tool site ([`DEFAULT_TOOL_SITE`]) in that body's frame: position (m) and
    /// orientation (w, x, y, z).
    pub site_pos: [f64; 3],
    pub site_quat: [f64; 4],
    /// The moving joints in the controllers' dof order: one motor each, gear 1.
    pub joints: Vec<String>,
    /// Whether each motor saturates at its joint's URDF effort (`plant.torque_limits`).
    pub torque_limits: bool,
    /// s.
    pub timestep: f64,
    /// m/s^2, world frame.
    pub gravity: [f64; 3],
    /// Visual-only boxes of the workcell.
    pub scene: Vec<SceneBox>,
    /// Where the mounted spec is written as MJCF (MuJoCo writes 6 significant digits: a
    /// record to read, not the plant).
    pub record: PathBuf,
}

/// A box of the scene: name, centre (m), orientation (w, x, y, z), half extents (m), colour.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneBox {
    pub name: String,
    pub pos: [f64; 3],
    pub quat: [f64; 4],
    pub half_size: [f64; 3],
    pub rgba: [f64; 4],
}

/// The URDF text of a xacro file, expanded by the `xacro` package in the embedded interpreter
/// (`python/millsim_xacro.py`): `$(find PKG)` resolved in `package_path`, `args` the
/// `xacro:arg` values. A failure is [`PlantError::MujocoRefused`]-like: one line.
pub fn expand_xacro(
    path: &std::path::Path,
    package_path: &[PathBuf],
    args: &std::collections::BTreeMap<String, String>,
) -> Result<String, PlantError> {
    python_env()?;
    Python::attach(|py| {
        use pyo3::types::{PyAnyMethods, PyDictMethods};
        let module = py
            .import("millsim_xacro")
            .map_err(|e| PlantError::ModuleImport {
                module: "millsim_xacro".into(),
                message: PlantError::python_message(py, &e),
                fix: "python/setup.sh (it installs xacro from python/requirements.txt)".into(),
            })?;
        let dict = pyo3::types::PyDict::new(py);
        for (k, v) in args {
            dict.set_item(k, v)
                .map_err(|e| PlantError::python(py, "passing the xacro args", e))?;
        }
        let dirs: Vec<String> = package_path
            .iter()
            .map(|p| p.to_string_lossy().into_owned())
            .collect();
        let text = module
            .getattr("expand")
            .and_then(|f| f.call1((path.to_string_lossy().into_owned(), dirs, dict)))
            .map_err(|e| match PlantError::refusal(py, &e) {
                Some(message) => PlantError::Xacro {
                    path: path.to_path_buf(),
                    message,
                },
                None => PlantError::python(py, "expanding the xacro file", e),
            })?;
        text.extract::<String>().map_err(|e| PlantError::Output {
            key: "millsim_xacro.expand".into(),
            detail: e.to_string(),
        })
    })
}

/// Model file formats the plant loads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelFormat {
    Mjcf,
    Urdf,
}

impl std::fmt::Display for ModelFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ModelFormat::Mjcf => "MJCF",
            ModelFormat::Urdf => "URDF",
        })
    }
}

/// Errors at the plant boundary (Python environment, MuJoCo, Pinocchio).
///
/// `Clone` so that the outcome of the one-time interpreter start can be returned to every
/// caller; Python exceptions are kept as their formatted text.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PlantError {
    #[error("no Python venv at {} (no bin/python or pyvenv.cfg): run python/setup.sh (or set MILLSIM_VENV to an existing venv)", venv.display())]
    VenvMissing { venv: PathBuf },

    #[error("CPython could not start as the venv {}: {message}; rebuild the venv with python/setup.sh", venv.display())]
    InterpreterInit { venv: PathBuf, message: String },

    #[error("the embedded interpreter runs with sys.prefix = {} instead of the venv {}: run python/setup.sh, and do not set PYTHONHOME", prefix.display(), venv.display())]
    NotInVenv { venv: PathBuf, prefix: PathBuf },

    #[error("libpython {} does not match the venv's base installation {}: {detail}; run python/setup.sh (it rebuilds the venv from /usr/bin/python3.11, the interpreter pyo3 links) and rebuild with PYO3_PYTHON=/usr/bin/python3.11", libpython.display(), base_prefix.display())]
    LibpythonMismatch {
        libpython: PathBuf,
        base_prefix: PathBuf,
        detail: String,
    },

    #[error("Python start-up check failed: {check}: found {found}; fix: {fix}")]
    Guard {
        check: String,
        found: String,
        fix: String,
    },

    #[error("cannot import Python module '{module}': {message}; fix: run {fix}")]
    ModuleImport {
        module: String,
        message: String,
        fix: String,
    },

    #[error(
        "the venv has mujoco {found}, python/requirements.txt pins {pinned}: run python/setup.sh"
    )]
    MujocoVersion { found: String, pinned: String },

    #[error("{format} model file {} not found", path.display())]
    ModelFileMissing { path: PathBuf, format: ModelFormat },

    /// The adapter could not read the file (not UTF-8, not a URDF, ...); a model that MuJoCo's
    /// compiler refuses is [`PlantError::MujocoRefused`].
    #[error("MuJoCo could not load the {format} file {}: {message}", path.display())]
    Load {
        path: PathBuf,
        format: ModelFormat,
        message: String,
    },

    /// MuJoCo's compiler refused the model; `message` is one line naming the element
    /// (`millsim_plant.mujoco_refusal`).
    #[error("{}: MuJoCo refused the model: {message}", path.display())]
    MujocoRefused {
        path: PathBuf,
        format: ModelFormat,
        message: String,
    },

    /// xacro could not expand the file (a missing package, a bad argument); one line.
    #[error("{}: {message}", path.display())]
    Xacro { path: PathBuf, message: String },

    /// Pinocchio could not build the URDF, or its model does not line up with MuJoCo's
    /// (a link or joint missing, a joint of more than one dof); one line naming the element.
    #[error("{}: Pinocchio refused the model: {message}", urdf.display())]
    PinocchioRefused { urdf: PathBuf, message: String },

    #[error("{what} has {got} entries, the plant model needs {expected}")]
    Dimension {
        what: &'static str,
        expected: usize,
        got: usize,
    },

    #[error("the plant model has no body named '{name}'; bodies: {}", known.join(", "))]
    UnknownBody { name: String, known: Vec<String> },

    #[error("the plant model has no site named '{name}'; sites: {}", if known.is_empty() { "(none)".to_owned() } else { known.join(", ") })]
    UnknownSite { name: String, known: Vec<String> },

    #[error("Pinocchio reference: joint '{joint}' of {} is {kind}, which the reference does not map", urdf.display())]
    UnsupportedJoint {
        urdf: PathBuf,
        joint: String,
        kind: String,
    },

    #[error("Python raised while {during}: {message}")]
    Python { during: String, message: String },

    #[error("the plant adapter returned an unexpected '{key}': {detail}")]
    Output { key: String, detail: String },

    #[error("{what} {value}: must be {requirement}")]
    InvalidInput {
        what: &'static str,
        value: String,
        requirement: &'static str,
    },

    /// The plant's state stopped being a valid simulation in the step that started at
    /// `time` (step index `step`); the plant steps again only after `reset`.
    #[error("the plant diverged in the step from t = {time} s (step {step}): {detail}; reset the plant before stepping again")]
    Diverged {
        time: f64,
        step: u64,
        detail: String,
    },

    /// MuJoCo called `mju_error`; the Python bindings raised `mujoco.FatalError` instead of
    /// letting MuJoCo's default handler exit the process.
    #[error("MuJoCo failed (mju_error) while {during}: {message}; reset the plant before stepping again")]
    MujocoFatal { during: String, message: String },

    #[error("stepping out of order: {detail}")]
    StepSequence { detail: &'static str },

    /// The direct bridge refuses a MuJoCo release it was not checked against.
    #[error("the direct MuJoCo bridge was checked against MuJoCo {checked_string} (mj_version() = {checked}), but {} is MuJoCo {found_string} (mj_version() = {found}): its structures and log handler may differ; use --bridge python (Bridge::Python), or re-check src/plant/direct.rs and src/plant/mj_guard.c against that release's headers and update CHECKED_MUJOCO_VERSION", library.display())]
    MujocoAbi {
        library: PathBuf,
        found: i32,
        found_string: String,
        checked: i32,
        checked_string: &'static str,
    },

    #[error(
        "the direct MuJoCo bridge is unavailable: {detail}; use --bridge python (Bridge::Python)"
    )]
    DirectBridge { detail: String },
}

/// Set (to anything but empty) to append the Python traceback to the message of a Python
/// exception; without it messages are one line, with no file and line of the adapters.
pub const PYTHON_TRACEBACK_VAR: &str = "MILLSIM_PYTHON_TRACEBACK";

/// The Python exception class (module, name) whose message is one line naming the element
/// of a model that MuJoCo or Pinocchio refused (`python/millsim_refusal.py`).
const REFUSAL_CLASS: (&str, &str) = ("millsim_refusal", "ModelRefused");

/// The text's non-empty lines, trimmed, joined by "; ": an error message is one line.
fn one_line(text: &str) -> String {
    text.lines()
        .map(str::trim)
        .filter(|line| !line.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

impl PlantError {
    /// The message of a `ModelRefused` exception, or `None` for any other exception.
    fn refusal(py: Python<'_>, err: &PyErr) -> Option<String> {
        use pyo3::types::{PyAnyMethods, PyStringMethods, PyTypeMethods};
        let class = err.get_type(py);
        let (module, name) = (class.module().ok()?, class.name().ok()?);
        if (module.to_string().as_str(), name.to_string().as_str()) != REFUSAL_CLASS {
            return None;
        }
        let text = err.value(py).str().ok()?;
        Some(one_line(&text.to_string_lossy()))
    }

    /// A Python exception as one line, `Type: message`; the traceback follows on further
    /// lines only when [`PYTHON_TRACEBACK_VAR`] is set (file and line numbers of the adapters
    /// help whoever debugs them, not the user of a model).
    fn python_message(py: Python<'_>, err: &PyErr) -> String {
        use pyo3::types::{PyAnyMethods, PyStringMethods, PyTypeMethods};
        let wanted = std::env::var_os(PYTHON_TRACEBACK_VAR).is_some_and(|v| !v.is_empty());
        let traceback = err.traceback(py).filter(|_| wanted).and_then(|tb| {
            let module = py.import("traceback").ok()?;
            let lines = module
                .getattr("format_tb")
                .ok()?
                .call1((tb,))
                .ok()?
                .extract::<Vec<String>>()
                .ok()?;
            Some(lines.concat())
        });
        let head = err
            .value(py)
            .str()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let kind = err
            .get_type(py)
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "Exception".into());
        let head = one_line(&head);
        match traceback {
            Some(tb) if !tb.is_empty() => format!("{kind}: {head}\n{tb}"),
            _ => format!("{kind}: {head}"),
        }
    }

    fn python(py: Python<'_>, during: impl Into<String>, err: PyErr) -> Self {
        PlantError::Python {
            during: during.into(),
            message: Self::python_message(py, &err),
        }
    }
}

/// A point fixed on a body, where the Jacobian is taken and a wrench is applied.
#[derive(Debug, Clone, PartialEq)]
pub struct ToolPoint {
    /// Name of the MuJoCo body (for a URDF: the link name).
    pub body_name: String,
    /// The point in the body's frame (m).
    pub point_in_body: [f64; 3],
}

/// A site's attachment: the body it moves with and its pose in that body's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SiteFrame {
    pub body_name: String,
    /// `body_T_site` (MuJoCo `site_pos`, `site_quat`).
    pub body_from_site: Isometry3<f64>,
}

impl SiteFrame {
    /// The site origin as a tool point (for the Jacobian and the wrench).
    pub fn tool_point(&self) -> ToolPoint {
        let p = self.body_from_site.translation.vector;
        ToolPoint {
            body_name: self.body_name.clone(),
            point_in_body: [p.x, p.y, p.z],
        }
    }
}

/// MuJoCo joint types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointType {
    Hinge,
    Slide,
    Ball,
    Free,
}

/// Sizes and names of a loaded plant model.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantInfo {
    /// Number of generalized coordinates.
    pub nq: usize,
    /// Number of degrees of freedom.
    pub nv: usize,
    /// Number of actuators.
    pub nu: usize,
    /// Bodies in MuJoCo body id order, the world excluded: `body_names[i]` has id `i + 1`.
    pub body_names: Vec<String>,
    /// Parent of each body as an index into `body_names`; `None` for a child of the world.
    pub body_parents: Vec<Option<usize>>,
    /// Joints that have a dof, ordered by their first dof.
    pub joint_names: Vec<String>,
    pub joint_types: Vec<JointType>,
    /// Body of each joint, as an index into `body_names`.
    pub joint_bodies: Vec<usize>,
    pub site_names: Vec<String>,
    /// `opt.timestep` (s).
    pub timestep: f64,
    /// `opt.gravity` (m/s^2, world frame).
    pub gravity: Vector3<f64>,
    /// `opt.integrator` as MuJoCo names it in lower case (`euler`, `rk4`, ...).
    pub integrator: String,
    /// `mj_versionString()`.
    pub mujoco_version: String,
}

/// MuJoCo's dynamics and kinematics at one state `(q, qd, qdd)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// `tau = M qdd + c + g` (`qfrc_inverse` of `mj_inverse`; passive and constraint forces
    /// included unless the model was reduced with [`MujocoPlant::make_rigid_body`]).
    pub qfrc_inverse: DVector<f64>,
    /// `M(q)`, nv x nv (`mj_fullM`).
    pub mass_matrix: DMatrix<f64>,
    /// `c(q, qd) + g(q)` (`qfrc_bias`).
    pub bias: DVector<f64>,
    /// `g(q)` (`qfrc_bias` at `qd = 0`).
    pub gravity: DVector<f64>,
    /// `world_T_body` for every body of [`PlantInfo::body_names`], same order.
    pub world_from_body: Vec<Isometry3<f64>>,
    /// The tool point in the world frame.
    pub point_world: Vector3<f64>,
    /// `J` at the tool point, 6 x nv: rows 0..3 linear, rows 3..6 angular, world frame.
    pub jacobian: Matrix6xX<f64>,
    /// `J^T [f; t]`: the generalized force of the wrench (force at the tool point, torque
    /// about it), both in the world frame (`mj_applyFT`).
    pub wrench_qfrc: DVector<f64>,
}

#[cfg(test)]
mod tests {
    use super::one_line;

    #[test]
    fn one_line_joins_the_non_empty_lines() {
        assert_eq!(
            one_line("Error: no mass\nElement name 'arm', id 2\n\n"),
            "Error: no mass; Element name 'arm', id 2"
        );
        assert_eq!(one_line("  single  "), "single");
        assert_eq!(one_line(""), "");
    }
}

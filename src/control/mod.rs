//! Joint-space controllers of the paper, behind one interface the lockstep loop calls.
//!
//! All compute the split control law of eqs. (2)-(3):
//!
//! `U = M(q) u + psi(q, q') + G(q) + Q_hat`,  `u = q''_d + K_D e' + K_P e`,  `e = q_d - q`
//!
//! and differ in the load estimate `Q_hat`:
//! - [`Idpd`]: the empirical cutting model with the controller's coefficients, at the
//!   measured tool pose (`Q_hat = -J_E^T W_hat`, W_hat the wrench on the tool);
//! - [`IdpdHc`]: eqs. (10)-(11): the load reconstructed from the previous step's measured
//!   q, q', q'' and applied U, `Q = U - (M q'' + psi + G)`, turned into a wrench
//!   `R_c = J_E^{-T} Q` and applied through the current Jacobian; the first step falls back to
//!   the empirical estimate;
//! - beyond the paper: [`IdpdHcPlus`] (the empirical change over the step plus the measured
//!   bias), [`IdpdDob`] (a generalized-momentum disturbance observer), [`IdpdRls`] (the
//!   empirical model with its coefficients identified online by recursive least squares).
//!
//! A controller sees [`Measurement`]s only, never the plant's truth. With the exact model and
//! load, eq. (9) holds per joint: `e'' + k_D e' + k_P e = 0`.

pub mod extension;
pub mod factory;
pub mod idpd;
pub mod idpd_dob;
pub mod idpd_hc;
pub mod idpd_hc_plus;
pub mod idpd_rls;
pub mod plugin;
pub mod python;
pub mod reconstruct;
pub mod services;
pub mod split_law;

pub use extension::{ControllerContext, ControllerFactory, ControllerSpec};
pub use factory::{build_controller, controller_by_name, CONTROLLER_NAMES};
pub use idpd::Idpd;
pub use idpd_dob::IdpdDob;
pub use idpd_hc::IdpdHc;
pub use idpd_hc_plus::IdpdHcPlus;
pub use idpd_rls::IdpdRls;

use crate::spatial::Wrench;
use nalgebra::UnitQuaternion;

pub use crate::scenario::Gains;

/// The joint sensors' reading of the previous plant step.
#[derive(Clone, Debug, PartialEq)]
pub struct LastStep {
    /// Time at the start of the previous step, s.
    pub time: f64,
    /// The feed frame in the tool frame the path prescribed for the previous step.
    pub feed_in_tool: UnitQuaternion<f64>,
    /// Whether the path had the tool cutting during the previous step.
    pub cutting: bool,
    /// q at the start of the previous step, rad.
    pub q: Vec<f64>,
    /// q' at the start of the previous step, rad/s.
    pub qd: Vec<f64>,
    /// q'' that the previous step produced, rad/s^2.
    pub qdd: Vec<f64>,
    /// The joint torques applied during the previous step, N*m.
    pub torque: Vec<f64>,
}

/// What the controller is given at a control instant.
#[derive(Clone, Copy, Debug)]
pub struct Measurement<'a> {
    /// s
    pub time: f64,
    pub q: &'a [f64],
    pub qd: &'a [f64],
    /// `None` on the very first step.
    pub last_step: Option<&'a LastStep>,
}

/// The desired joint trajectory at the control instant, and the feed direction the path
/// prescribes (which the empirical load model needs).
#[derive(Clone, Copy, Debug)]
pub struct Desired<'a> {
    pub q: &'a [f64],
    pub qd: &'a [f64],
    pub qdd: &'a [f64],
    /// R_EF: the feed frame F in the tool frame E (a rotation about z_E).
    pub feed_in_tool: UnitQuaternion<f64>,
    /// Whether the path has the tool cutting now (always on the spiral; on a part program's
    /// feed moves inside the stock): the empirical load is zero otherwise.
    pub cutting: bool,
}

/// How the controller estimated the cutting load in its last update.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadEstimate {
    /// The wrench on the tool (at the tip, world axes) the controller compensates.
    pub wrench: Wrench,
    /// Its generalized force as the paper's Q (eq. 1): `Q = -J_E^T W`.
    pub generalized: Vec<f64>,
    /// True when the estimate came from the previous step's measurements (IDPD-HC), false
    /// for the empirical model.
    pub reconstructed: bool,
}

impl LoadEstimate {
    /// What the log and the metrics hold for a controller that reports no estimate: NaN
    /// (never a number that could be read as one).
    pub fn not_reported(n: usize) -> Self {
        let nan = nalgebra::Vector3::repeat(f64::NAN);
        Self {
            wrench: Wrench {
                force: nan,
                moment: nan,
            },
            generalized: vec![f64::NAN; n],
            reconstructed: false,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ControlError {
    #[error("controller '{controller}': the tool Jacobian is singular at t = {time} s (smallest |pivot| {pivot:e}): J^-T cannot reconstruct the cutting wrench")]
    SingularJacobian {
        controller: String,
        time: f64,
        pivot: f64,
    },
    #[error("controller '{controller}' needs a {expected}-DOF robot, the model has {got}")]
    Dimension {
        controller: String,
        expected: usize,
        got: usize,
    },
    #[error("unknown controller '{name}' (known: {known})")]
    UnknownController { name: String, known: String },
    /// A controller of the user's (Python, a plug-in, a Rust type outside the crate) failed:
    /// `message` is its own words (a Python exception's text, the plug-in's status).
    #[error("controller '{controller}': {message}")]
    Failed { controller: String, message: String },
    #[error("'{name}' cannot name a controller of one's own: use letters, digits, '-', '_' and '.', and not a built-in's name ({builtins})")]
    BadCustomName { name: String, builtins: String },
    /// A plug-in library built against another version of `include/millsim_controller.h`.
    #[error("plugin {path} implements interface version {got}, millsim needs {expected}: rebuild it against include/millsim_controller.h")]
    PluginVersion {
        path: String,
        got: u32,
        expected: u32,
    },
    #[error("gain {name}[{index}] = {value}: gains must be positive finite numbers")]
    BadGain {
        name: &'static str,
        index: usize,
        value: f64,
    },
}

/// A controller the lockstep loop calls: one update per control period. This is the
/// extension point for a controller of one's own (docs/controllers.md): implement it, and
/// hand the run a [`ControllerFactory`] that builds it from the run's [`ControllerContext`]
/// (`RunRequest::with_controller`).
///
/// Timing: `update` is called at plant steps 0, p, 2p, ... (p = `control_period_steps`),
/// and the torque it writes is held by the plant until the next call.
pub trait Controller {
    /// `idpd`, `idpd-hc`, ...: a label for messages. The key of the run in logs and
    /// metrics is the name the run was asked for.
    fn name(&self) -> &str;
    /// Computes U into `torque` (length n).
    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError>;
    /// The load estimate of the last update; `None` for a controller that does not report
    /// one (the log then holds none and says so in its metadata; the metrics' wrench errors
    /// are null).
    fn load_estimate(&self) -> Option<&LoadEstimate> {
        None
    }
    /// For a controller that reconstructs the load from the previous step (IDPD-HC): the
    /// generalized load `Q_{k-1}` of eq. (10) found in the last update, for the loop's
    /// self-check against what the plant applied. `None` otherwise or on the first step.
    fn reconstructed_load(&self) -> Option<&[f64]> {
        None
    }
    /// For a controller that identifies the cutting coefficients (`idpd-rls`): its current
    /// estimate, Ktc, Krc, Kac (N/m^2), Kte, Kre, Kae (N/m). `None` otherwise.
    fn identified_coefficients(&self) -> Option<&[f64]> {
        None
    }
}

/// `u = q''_d + K_D e' + K_P e` (eq. 3), written to `u`.
pub fn pd_acceleration(gains: &Gains, measurement: &Measurement, desired: &Desired, u: &mut [f64]) {
    for (i, u_i) in u.iter_mut().enumerate() {
        let e = desired.q[i] - measurement.q[i];
        let e_dot = desired.qd[i] - measurement.qd[i];
        *u_i = desired.qdd[i] + gains.kd[i] * e_dot + gains.kp[i] * e;
    }
}

pub(crate) fn check_gains(gains: &Gains, dof: usize) -> Result<(), ControlError> {
    for (name, values) in [("K_P", &gains.kp), ("K_D", &gains.kd)] {
        if values.len() != dof {
            return Err(ControlError::Dimension {
                controller: "gains".into(),
                expected: dof,
                got: values.len(),
            });
        }
        if let Some((index, &value)) = values
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v > 0.0))
        {
            return Err(ControlError::BadGain { name, index, value });
        }
    }
    Ok(())
}

//! The trajectory twin: our own forward dynamics ([`forward_dynamics`]) integrated with
//! MuJoCo's semi-implicit Euler beside the MuJoCo plant, under the same torques and tool-tip
//! wrench, from the same state:
//!
//! `q''_k = M(q_k)^{-1} (U_k - psi(q_k, q'_k) - G(q_k) + J_E(q_k)^T W_k)`   (eq. 1)
//! `q'_{k+1} = q'_k + h q''_k`,  `q_{k+1} = q_k + h q'_{k+1}`.
//!
//! Two differences are measured at every step k (MuJoCo's state after k steps against
//! ours), as `max_i |ours_i - mujoco_i|`:
//!
//! - **one step** (re-synchronised): our step from MuJoCo's state `k - 1` with `U_{k-1}`,
//!   `W_{k-1}`. It isolates the accelerations of the two codes at the same state:
//!   `dq'_k = h (q''_ours - q''_mujoco)`, reported as the relative acceleration disagreement
//!   `|dq'_k| / (h max(|q''|_inf, 1 rad/s^2))`. Bound [`OneStepBound`]: the floor
//!   [`ONE_STEP_REL_BOUND`], raised with the condition number of `M` on robots whose mass
//!   matrix is worse conditioned than the Table 1 arm's.
//! - **free running**: the twin integrated from the start state alone. Each step adds one
//!   step's disagreement, and the open-loop dynamics carry the earlier ones on: the twin
//!   replays the torques of a controller that acted on MuJoCo's state, so no feedback pulls
//!   it back, and a gravity-loaded arm under fixed torques is unstable about its path
//!   (inverted-pendulum modes, growth rate `lambda ~ sqrt(g / l)`: about 9 1/s on the Table
//!   1 arm along the paper's path). Bound [`FreeBound`]. Over about 4 s the open loop has
//!   amplified rounding (1e-16) to O(1): a trajectory comparison is meaningful for a second
//!   or two ([`INFORMATIVE_Q_BOUND`]), the one-step check for any length. The free-running
//!   comparison therefore ends where its bound passes that horizon (said in the report):
//!   beyond it the linearisation behind the bound no longer describes the difference, and
//!   on robots with light links (`lambda` up to hundreds of 1/s) the open-loop twin
//!   overflows within a second. The one-step check goes on to the last step.
//!
//! The comparison is of rigid-body dynamics: the plant must be reduced to it
//! ([`crate::plant::MujocoPlant::make_rigid_body`]: no joint damping, friction loss,
//! armature or limits), as our dynamics has none of those terms.

use crate::dynamics::{forward_dynamics, mass_matrix, Dynamics, ForwardDynamics, ForwardError};
use crate::lockstep::{StepRecord, StepSink};
use crate::model::RobotModel;
use crate::spatial::Wrench;
use nalgebra::DMatrix;
use serde::Serialize;

/// Floor of the one-step bound ([`OneStepBound`]), relative to `max(|q''|_inf, 1 rad/s^2)`:
/// the two codes agree on `M`, `J` and the bias forces to ~1e-13 relative
/// (tests/crosscheck_mujoco.rs) and the solve with `M` amplifies that by at most its
/// condition number (1.2e3 on the Table 1 arm along the paper's path), so 1e-10, the same
/// bound as MuJoCo's `qacc` against ours in tests/plant_stepping.rs. A wrong sign, frame or
/// term is O(1e-1).
pub const ONE_STEP_REL_BOUND: f64 = 1e-10;

/// `C` of [`OneStepBound`]: the one-step disagreement is rounding in each code's `M`, bias
/// and `J` amplified by the solve with `M`, by at most `cond(M)`, so it is bounded by a
/// multiple of `eps cond(M)`. Measured (docs/twin_and_diff.md): on the 14 robots of
/// example-robot-data whose `cond(M)` exceeds 1e4 (up to 8.2e6, pr2) the one-step
/// disagreement stayed within 0.56 `eps cond(M)`, on the others within the floor (at most
/// 1.5e-11); on tests/fixtures/light_finger.urdf (`cond(M)` 2.9e7) within 2.1
/// `eps cond(M)`. 100 leaves a factor 50 above the worst, and keeps the floor in force
/// wherever `cond(M) < 4.5e3`: the paper's twin (Table 1 arm, `cond(M)` 1.2e3) is judged
/// by 1e-10 at every step, as before. (`1e-13 / eps` ~ 450, the worst relative disagreement
/// of any term in the plain cross-check, would raise that twin's bound to 1.2e-10.)
pub const CONDITION_FACTOR: f64 = 100.0;

/// Largest one-step bound that still tells a correct model from a wrong one: a wrong sign,
/// frame or term disagrees by O(1e-1), so 1e-3 keeps a factor 100. A mass matrix so badly
/// conditioned that the bound would exceed it (`cond(M)` > 4.5e10 with
/// [`CONDITION_FACTOR`], or singular, or NaN) is refused.
pub const ONE_STEP_INFORMATIVE_BOUND: f64 = 1e-3;

/// Floor of the acceleration scale, rad/s^2 (or m/s^2): near rest `q''` may pass through 0.
pub const ACCELERATION_FLOOR: f64 = 1.0;

/// Bound of the one-step relative acceleration disagreement at a state whose mass matrix
/// has condition number `cond(M)` (2-norm: the ratio of its extreme eigenvalues):
///
/// `bound = max(floor, C eps cond(M))`,
///
/// `cond(M)` evaluated by our CRBA at MuJoCo's state with the growth rate (every
/// [`FreeBound::rate_every_steps`] steps) and held in between, like the rate.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct OneStepBound {
    /// [`ONE_STEP_REL_BOUND`].
    pub floor: f64,
    /// `C`: [`CONDITION_FACTOR`].
    pub condition_factor: f64,
}

impl Default for OneStepBound {
    fn default() -> Self {
        Self {
            floor: ONE_STEP_REL_BOUND,
            condition_factor: CONDITION_FACTOR,
        }
    }
}

impl OneStepBound {
    /// The bound at a mass matrix of condition number `condition` (NaN for a NaN one).
    pub fn at(&self, condition: f64) -> f64 {
        if condition.is_nan() {
            return f64::NAN;
        }
        self.floor
            .max(self.condition_factor * f64::EPSILON * condition)
    }
}

/// The 2-norm condition number of a symmetric mass matrix, the ratio of its largest to its
/// smallest eigenvalue; infinite when the smallest is not positive (not positive definite
/// to double precision), NaN for a matrix with a NaN entry, 1 for the empty matrix.
pub fn condition_number(mass: &DMatrix<f64>) -> f64 {
    if mass.is_empty() {
        return 1.0;
    }
    if mass.iter().any(|v| !v.is_finite()) {
        return f64::NAN;
    }
    let eigenvalues = mass.clone().symmetric_eigenvalues();
    let (lo, hi) = eigenvalues
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), e| {
            (lo.min(*e), hi.max(*e))
        });
    if lo > 0.0 {
        hi / lo
    } else {
        f64::INFINITY
    }
}

/// Why the comparison cannot go on. Each names the robot, the step and what to fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TwinError {
    /// Nothing moves: no dynamics to integrate.
    #[error(
        "robot '{robot}' has no moving joint (0 degrees of freedom): the trajectory twin has no \
         dynamics to integrate; `millsim crosscheck` without --trajectory compares its poses"
    )]
    NoMovingJoint { robot: String },
    /// Our dynamics has no answer at MuJoCo's state, or at the free twin's within the
    /// horizon where it follows MuJoCo's.
    #[error("at step {step} ({which}): {source}")]
    Dynamics {
        step: u64,
        which: &'static str,
        source: Box<ForwardError>,
    },
    /// `M` at MuJoCo's state is too badly conditioned for the one-step check to detect a
    /// wrong model.
    #[error(
        "robot '{robot}': at step {step} the mass matrix (our CRBA at MuJoCo's state) has \
         condition number {condition:e}, so the one-step bound would be {bound:e}, above \
         {limit:e} where a wrong term no longer shows; check the links' <inertial> (a tiny \
         inertia on a moving link beside heavy ones)"
    )]
    IllConditioned {
        robot: String,
        step: u64,
        condition: f64,
        bound: f64,
        limit: f64,
    },
}

/// Bound of the free-running difference, step by step (a discrete Gronwall bound):
///
/// `B'_k = B'_{k-1} g_k + 2 d'_k + 4 eps (|q'_k|_inf + h |q''|_inf)`,
/// `B_k  = B_{k-1} + h B'_k + 2 d_k + 4 eps (|q_k|_inf + h |q'_k|_inf)`,
/// `g_k = exp(h margin lambda_{k-1})`,
///
/// for `|dq'_k| <= B'_k` and `|dq_k| <= B_k` (the second follows from the first, as
/// `q_k = q_{k-1} + h q'_k` on both sides). `d'_k`, `d_k` are the one-step differences of
/// step k (what the two codes' accelerations disagree by at the same state, each within
/// [`OneStepBound`]): every step injects that much, and the open-loop dynamics carry
/// the earlier injections on at most at the rate `lambda`, the largest real part of the
/// eigenvalues of the linearisation at MuJoCo's state ([`open_loop_growth_rate`], evaluated
/// every `rate_every_steps` steps and held in between). The factor 2 on the injections: the
/// free twin rounds at its own, slightly different state, errors of the same size as the
/// one-step ones but not the same numbers; the 4 ulps cover steps whose one-step difference
/// happens to be exactly zero.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct FreeBound {
    /// Factor on the linearisation's growth rate: the eigenvalues of a time-varying system
    /// do not bound its growth exactly, and the rate is held between evaluations.
    pub growth_margin: f64,
    pub rate_every_steps: u64,
}

/// The factor on the measured one-step injections and the ulps added per step (see
/// [`FreeBound`]).
pub const INJECTION_FACTOR: f64 = 2.0;
pub const ROUNDING_ULPS: f64 = 4.0;

/// Default [`FreeBound::growth_margin`]: the eigenvalues of a time-varying linearisation
/// bound its growth only approximately, and the rate is held for `rate_every_steps`. On the
/// paper's path (`lambda` 9.0 to 9.2 1/s on average over 0.1 s windows) the difference grew
/// at up to 1.27 x `lambda` in one window (where it rises out of the rounding floor) and at
/// 1.04 x `lambda` from 0.3 s to 0.9 s; 1.5 covers that with room.
pub const DEFAULT_GROWTH_MARGIN: f64 = 1.5;
/// Default [`FreeBound::rate_every_steps`]: 10 ms at the paper's 0.1 ms step, short against
/// the path's 1/w ~ 0.1 s of change.
pub const DEFAULT_RATE_EVERY_STEPS: u64 = 100;

impl Default for FreeBound {
    fn default() -> Self {
        Self {
            growth_margin: DEFAULT_GROWTH_MARGIN,
            rate_every_steps: DEFAULT_RATE_EVERY_STEPS,
        }
    }
}

/// Largest free-running bound on `|dq|` (rad or m) that still says something: beyond it the
/// linearisation behind [`FreeBound`] no longer describes the difference, and the open loop
/// has amplified rounding past what a comparison of trajectories resolves (the one-step check
/// still applies). On the paper's path (the Table 1 arm, `lambda` ~9 1/s, the bound growing
/// at 1.5 `lambda`) it is passed at step 14 440 (1.44 s), where the free-running comparison
/// ends.
pub const INFORMATIVE_Q_BOUND: f64 = 1e-6;

/// Our side: the state and the forward-dynamics workspace.
#[derive(Clone, Debug)]
pub struct Twin {
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    work: ForwardDynamics,
}

impl Twin {
    pub fn new(model: &RobotModel) -> Self {
        let n = model.dof_count();
        Self {
            q: vec![0.0; n],
            qd: vec![0.0; n],
            work: ForwardDynamics::new(model),
        }
    }

    pub fn set_state(&mut self, q: &[f64], qd: &[f64]) {
        self.q.copy_from_slice(q);
        self.qd.copy_from_slice(qd);
    }

    /// One semi-implicit Euler step of `h` seconds under `tau` and `wrench`; returns `q''`.
    pub fn step(
        &mut self,
        model: &RobotModel,
        h: f64,
        tau: &[f64],
        wrench: &Wrench,
    ) -> Result<&[f64], ForwardError> {
        let qdd = forward_dynamics(model, &mut self.work, &self.q, &self.qd, tau, Some(wrench))?;
        for ((q, qd), a) in self.q.iter_mut().zip(self.qd.iter_mut()).zip(qdd) {
            *qd += h * a;
            *q += h * *qd;
        }
        Ok(self.work.qdd.as_slice())
    }
}

/// The fastest growth rate of a small state difference under fixed torques and wrench at
/// `(q, q')`, 1/s: the largest real part of the eigenvalues of the open-loop linearisation
/// `d/dt (dq, dq') = [[0, I], [dq''/dq, dq''/dq']] (dq, dq')`, its blocks by central
/// differences of our forward dynamics (step 1e-6: truncation ~1e-12, rounding
/// ~1e-16 |q''| / 1e-6 = 1e-10 relative, far below what the rate needs). 0 for a robot
/// without a moving joint (nothing grows).
pub fn open_loop_growth_rate(
    model: &RobotModel,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
    wrench: &Wrench,
) -> Result<f64, ForwardError> {
    const STEP: f64 = 1e-6;
    let n = model.dof_count();
    if n == 0 {
        // nalgebra's Schur decomposition indexes out of bounds on a 0 x 0 matrix.
        return Ok(0.0);
    }
    let mut work = ForwardDynamics::new(model);
    let mut a = nalgebra::DMatrix::<f64>::zeros(2 * n, 2 * n);
    for i in 0..n {
        a[(i, n + i)] = 1.0;
    }
    let (mut qp, mut qdp) = (q.to_vec(), qd.to_vec());
    for j in 0..2 * n {
        let mut column = [vec![0.0; n], vec![0.0; n]];
        for (side, sign) in [(0, 1.0), (1, -1.0)] {
            qp.copy_from_slice(q);
            qdp.copy_from_slice(qd);
            if j < n {
                qp[j] += sign * STEP;
            } else {
                qdp[j - n] += sign * STEP;
            }
            column[side].copy_from_slice(forward_dynamics(
                model,
                &mut work,
                &qp,
                &qdp,
                tau,
                Some(wrench),
            )?);
        }
        for i in 0..n {
            a[(n + i, j)] = (column[0][i] - column[1][i]) / (2.0 * STEP);
        }
    }
    Ok(a.complex_eigenvalues()
        .iter()
        .fold(0.0f64, |m, e| m.max(e.re)))
}

/// The free-running figures of one step (absent once the free-running comparison ended).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FreeDiff {
    /// `max_i |q_ours - q_mujoco|`, rad (m); `|q'...|`, rad/s (m/s).
    pub q_diff: f64,
    pub qd_diff: f64,
    /// Their bounds at this step.
    pub q_bound: f64,
    pub qd_bound: f64,
}

/// One point of the reported series: the differences after `step` steps.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TwinPoint {
    pub step: u64,
    pub time_s: f64,
    /// Free running (the keys `q_diff`, `qd_diff`, `q_bound`, `qd_bound`; absent after the
    /// free-running comparison ended, [`TwinReport::free_running_stop`]).
    #[serde(flatten)]
    pub free: Option<FreeDiff>,
    /// One step: the relative acceleration disagreement, and its bound.
    pub one_step_rel: f64,
    pub one_step_rel_bound: f64,
    /// `cond(M)` and the open-loop growth rate `lambda` (1/s) in force.
    pub mass_matrix_condition: f64,
    pub growth_rate_per_s: f64,
}

/// The comparison's result.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TwinReport {
    pub robot: String,
    /// What drove both sides (the paper's IDPD-HC run, or the excitation of any robot).
    pub drive: String,
    pub steps: u64,
    pub dt_s: f64,
    pub mujoco_version: String,
    pub one_step_bound: OneStepBound,
    pub free_bound: FreeBound,
    /// The largest one-step bound used (`max(floor, C eps cond(M))`), and its step.
    pub one_step_rel_bound_max: f64,
    pub one_step_rel_bound_max_step: u64,
    /// The largest `cond(M)` met (our CRBA at MuJoCo's states), and its step.
    pub mass_matrix_condition_max: f64,
    pub mass_matrix_condition_max_step: u64,
    /// The largest open-loop growth rate `lambda` met, 1/s, and its step.
    pub growth_rate_max_per_s: f64,
    pub growth_rate_max_step: u64,
    /// Worst one-step relative acceleration disagreement, and its step.
    pub one_step_rel_max: f64,
    pub one_step_rel_max_step: u64,
    /// Worst ratio of the one-step disagreement to its bound at that step (<= 1 passes).
    pub one_step_ratio_max: f64,
    pub one_step_ratio_max_step: u64,
    /// Worst free-running differences and their steps.
    pub q_diff_max: f64,
    pub q_diff_max_step: u64,
    pub qd_diff_max: f64,
    pub qd_diff_max_step: u64,
    /// Worst ratio of a free-running difference to its bound (<= 1 passes), and its step.
    pub worst_bound_ratio: f64,
    pub worst_bound_ratio_step: u64,
    /// The last step whose free-running bound on `|dq|` is within [`INFORMATIVE_Q_BOUND`]
    /// (the comparison of trajectories says little beyond it).
    pub informative_until_step: u64,
    /// Where and why the free-running comparison ended before the last step (its bound on
    /// `|dq|` passed [`INFORMATIVE_Q_BOUND`]), one line; `None` when it ran to the end.
    pub free_running_stop: Option<String>,
    /// At the last step.
    pub last: Option<TwinPoint>,
    /// The first step where a bound was exceeded, if any.
    pub first_failure: Option<TwinPoint>,
    /// About `series_points` evenly spaced points, the last included.
    pub series: Vec<TwinPoint>,
    pub pass: bool,
}

/// What the comparison holds between steps.
#[derive(Clone, Debug)]
struct Previous {
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    wrench: Wrench,
    /// `lambda`, `cond(M)` and the one-step bound in force during that step.
    growth_rate: f64,
    condition: f64,
    one_step_bound: f64,
}

/// The twin beside a plant: fed MuJoCo's state and the inputs of every step, in order
/// ([`TwinComparison::observe`]), it integrates our side and records the differences.
#[derive(Debug)]
pub struct TwinComparison<'m> {
    model: &'m RobotModel,
    h: f64,
    bound: FreeBound,
    one_step_bound: OneStepBound,
    free: Twin,
    /// `false` once the free-running comparison has ended (past the informative horizon).
    free_running: bool,
    one_step: Twin,
    /// CRBA's workspace for `cond(M)`.
    condition_work: Dynamics,
    previous: Option<Previous>,
    /// The bounds `B'_k`, `B_k` of [`FreeBound`] so far, and the `lambda`, `cond(M)` and
    /// one-step bound in force.
    qd_bound: f64,
    q_bound: f64,
    growth_rate: f64,
    condition: f64,
    one_step_rel_bound: f64,
    every: u64,
    report: TwinReport,
}

impl<'m> TwinComparison<'m> {
    /// A comparison of `steps` steps of `h` seconds (the series keeps about `points`).
    pub fn new(
        model: &'m RobotModel,
        h: f64,
        steps: u64,
        points: u64,
        drive: &str,
        mujoco_version: &str,
    ) -> Self {
        let bound = FreeBound::default();
        let one_step_bound = OneStepBound::default();
        Self {
            model,
            h,
            bound,
            one_step_bound,
            free: Twin::new(model),
            free_running: true,
            one_step: Twin::new(model),
            condition_work: Dynamics::new(model),
            previous: None,
            qd_bound: 0.0,
            q_bound: 0.0,
            growth_rate: 0.0,
            condition: 1.0,
            one_step_rel_bound: one_step_bound.floor,
            every: steps.div_ceil(points.max(1)).max(1),
            report: TwinReport {
                robot: model.name.clone(),
                drive: drive.to_string(),
                steps: 0,
                dt_s: h,
                mujoco_version: mujoco_version.to_string(),
                one_step_bound,
                free_bound: bound,
                one_step_rel_bound_max: one_step_bound.floor,
                one_step_rel_bound_max_step: 0,
                mass_matrix_condition_max: 0.0,
                mass_matrix_condition_max_step: 0,
                growth_rate_max_per_s: 0.0,
                growth_rate_max_step: 0,
                one_step_rel_max: 0.0,
                one_step_rel_max_step: 0,
                one_step_ratio_max: 0.0,
                one_step_ratio_max_step: 0,
                q_diff_max: 0.0,
                q_diff_max_step: 0,
                qd_diff_max: 0.0,
                qd_diff_max_step: 0,
                worst_bound_ratio: 0.0,
                worst_bound_ratio_step: 0,
                informative_until_step: 0,
                free_running_stop: None,
                last: None,
                first_failure: None,
                series: Vec::new(),
                pass: true,
            },
        }
    }

    /// Step `step` of the plant: MuJoCo's state at its start (`q`, `q'`, after `step` steps)
    /// and the torques and tip wrench (on the robot, at the tool frame, world axes) it applies
    /// during the step. Steps must come in order from 0.
    pub fn observe(
        &mut self,
        step: u64,
        q: &[f64],
        qd: &[f64],
        tau: &[f64],
        wrench: &Wrench,
    ) -> Result<(), TwinError> {
        if self.model.dof_count() == 0 {
            return Err(TwinError::NoMovingJoint {
                robot: self.model.name.clone(),
            });
        }
        if step % self.bound.rate_every_steps == 0 {
            self.evaluate_rate_and_condition(step, q, qd, tau, wrench)?;
        }
        match self.previous.take() {
            None => self.free.set_state(q, qd),
            Some(previous) => {
                let point = self.compare(step, &previous, q, qd)?;
                self.record(point);
                self.previous = Some(previous);
            }
        }
        // This step, for the next one's comparison (buffers made on the first step, reused).
        let n = q.len();
        let previous = self.previous.get_or_insert_with(|| Previous {
            q: vec![0.0; n],
            qd: vec![0.0; n],
            tau: vec![0.0; n],
            wrench: Wrench::default(),
            growth_rate: 0.0,
            condition: 0.0,
            one_step_bound: 0.0,
        });
        previous.q.copy_from_slice(q);
        previous.qd.copy_from_slice(qd);
        previous.tau.copy_from_slice(tau);
        previous.wrench = *wrench;
        previous.growth_rate = self.growth_rate;
        previous.condition = self.condition;
        previous.one_step_bound = self.one_step_rel_bound;
        self.step_free(step, tau, wrench)
    }

    /// `lambda` and `cond(M)` at MuJoCo's state, held for the next `rate_every_steps` steps.
    fn evaluate_rate_and_condition(
        &mut self,
        step: u64,
        q: &[f64],
        qd: &[f64],
        tau: &[f64],
        wrench: &Wrench,
    ) -> Result<(), TwinError> {
        let at_mujoco = |source| TwinError::Dynamics {
            step,
            which: "MuJoCo's state",
            source: Box::new(source),
        };
        self.growth_rate =
            open_loop_growth_rate(self.model, q, qd, tau, wrench).map_err(at_mujoco)?;
        if self.growth_rate > self.report.growth_rate_max_per_s {
            self.report.growth_rate_max_per_s = self.growth_rate;
            self.report.growth_rate_max_step = step;
        }
        self.condition = condition_number(mass_matrix(self.model, &mut self.condition_work, q));
        self.one_step_rel_bound = self.one_step_bound.at(self.condition);
        // NaN is refused too.
        let informative = self.one_step_rel_bound <= ONE_STEP_INFORMATIVE_BOUND;
        if !informative {
            return Err(TwinError::IllConditioned {
                robot: self.model.name.clone(),
                step,
                condition: self.condition,
                bound: self.one_step_rel_bound,
                limit: ONE_STEP_INFORMATIVE_BOUND,
            });
        }
        let r = &mut self.report;
        if self.condition > r.mass_matrix_condition_max {
            r.mass_matrix_condition_max = self.condition;
            r.mass_matrix_condition_max_step = step;
        }
        if self.one_step_rel_bound > r.one_step_rel_bound_max {
            r.one_step_rel_bound_max = self.one_step_rel_bound;
            r.one_step_rel_bound_max_step = step;
        }
        Ok(())
    }

    /// The one-step twin from MuJoCo's previous state against MuJoCo's state `(q, q')` after
    /// step `step`, the free-running bounds carried on, and the free twin compared.
    fn compare(
        &mut self,
        step: u64,
        previous: &Previous,
        q: &[f64],
        qd: &[f64],
    ) -> Result<TwinPoint, TwinError> {
        self.one_step.set_state(&previous.q, &previous.qd);
        let qdd = self
            .one_step
            .step(self.model, self.h, &previous.tau, &previous.wrench)
            .map_err(|source| TwinError::Dynamics {
                step: step - 1,
                which: "MuJoCo's state",
                source: Box::new(source),
            })?;
        let scale = qdd.iter().fold(ACCELERATION_FLOOR, |m, a| m.max(a.abs()));
        let injected_qd = max_diff(&self.one_step.qd, qd);
        let injected_q = max_diff(&self.one_step.q, q);
        let one_step_rel = injected_qd / (self.h * scale);
        // The bounds, carried on by the rate of the step just taken (evaluated at its
        // start or before), plus this step's injection.
        let growth = (self.h * self.bound.growth_margin * previous.growth_rate).exp();
        let ulps = |x: &[f64], dx: f64| {
            ROUNDING_ULPS * f64::EPSILON * (x.iter().fold(0.0f64, |m, v| m.max(v.abs())) + dx)
        };
        let qd_abs = qd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        self.qd_bound =
            self.qd_bound * growth + INJECTION_FACTOR * injected_qd + ulps(qd, self.h * scale);
        // dq_k = dq_{k-1} + h dq'_k + rounding: B' already carries the growth.
        self.q_bound = self.q_bound
            + self.h * self.qd_bound
            + INJECTION_FACTOR * injected_q
            + ulps(q, self.h * qd_abs);
        // The free-running twin, compared after as many steps as the plant while its bound
        // says something.
        if self.free_running && self.q_bound > INFORMATIVE_Q_BOUND {
            self.free_running = false;
            self.report.free_running_stop = Some(format!(
                "the free-running comparison ended at step {step}, where its bound on |dq| \
                 passed {INFORMATIVE_Q_BOUND:e} (the open loop, lambda up to {:.1} 1/s, has \
                 amplified rounding past what a comparison of trajectories resolves)",
                self.report.growth_rate_max_per_s
            ));
        }
        let free = self.free_running.then(|| FreeDiff {
            q_diff: max_diff(&self.free.q, q),
            qd_diff: max_diff(&self.free.qd, qd),
            q_bound: self.q_bound,
            qd_bound: self.qd_bound,
        });
        Ok(TwinPoint {
            step,
            time_s: step as f64 * self.h,
            free,
            one_step_rel,
            one_step_rel_bound: previous.one_step_bound,
            mass_matrix_condition: previous.condition,
            growth_rate_per_s: previous.growth_rate,
        })
    }

    /// The free twin's step `step`, while it is compared. It stays within
    /// [`INFORMATIVE_Q_BOUND`] of MuJoCo's state, so its dynamics failing is an error (a
    /// non-finite state fails the comparison at the next step).
    fn step_free(&mut self, step: u64, tau: &[f64], wrench: &Wrench) -> Result<(), TwinError> {
        if !self.free_running {
            return Ok(());
        }
        self.free
            .step(self.model, self.h, tau, wrench)
            .map(|_| ())
            .map_err(|source| TwinError::Dynamics {
                step,
                which: "the free-running twin's state",
                source: Box::new(source),
            })
    }

    fn record(&mut self, point: TwinPoint) {
        let r = &mut self.report;
        r.steps = point.step;
        let one_step_ratio = point.one_step_rel / point.one_step_rel_bound;
        if point.one_step_rel > r.one_step_rel_max || point.one_step_rel.is_nan() {
            r.one_step_rel_max = point.one_step_rel;
            r.one_step_rel_max_step = point.step;
        }
        if one_step_ratio > r.one_step_ratio_max || one_step_ratio.is_nan() {
            r.one_step_ratio_max = one_step_ratio;
            r.one_step_ratio_max_step = point.step;
        }
        // NaN fails too.
        let mut within = point.one_step_rel <= point.one_step_rel_bound;
        if let Some(free) = &point.free {
            if free.q_bound <= INFORMATIVE_Q_BOUND {
                r.informative_until_step = point.step;
            }
            if free.q_diff > r.q_diff_max || free.q_diff.is_nan() {
                r.q_diff_max = free.q_diff;
                r.q_diff_max_step = point.step;
            }
            if free.qd_diff > r.qd_diff_max || free.qd_diff.is_nan() {
                r.qd_diff_max = free.qd_diff;
                r.qd_diff_max_step = point.step;
            }
            let ratio = (free.q_diff / free.q_bound).max(free.qd_diff / free.qd_bound);
            if ratio > r.worst_bound_ratio || ratio.is_nan() {
                r.worst_bound_ratio = ratio;
                r.worst_bound_ratio_step = point.step;
            }
            within = within && free.q_diff <= free.q_bound && free.qd_diff <= free.qd_bound;
        }
        if !within && r.first_failure.is_none() {
            r.first_failure = Some(point.clone());
            r.pass = false;
        }
        if point.step % self.every == 0 {
            r.series.push(point.clone());
        }
        r.last = Some(point);
    }

    /// The report (the last step joins the series).
    pub fn finish(mut self) -> TwinReport {
        if let Some(last) = self.report.last.clone() {
            if self.report.series.last() != Some(&last) {
                self.report.series.push(last);
            }
        }
        if self.report.last.is_none() {
            self.report.pass = false;
        }
        self.report
    }
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| {
        let d = (x - y).abs();
        if d.is_nan() {
            f64::NAN
        } else {
            m.max(d)
        }
    })
}

/// The comparison as a sink of the lockstep loop: each record's true state, torques and
/// wrench go to [`TwinComparison::observe`].
pub struct TwinSink<'m> {
    pub comparison: TwinComparison<'m>,
}

impl StepSink for TwinSink<'_> {
    fn record(&mut self, step: &StepRecord) -> Result<(), crate::Error> {
        self.comparison
            .observe(
                step.step as u64,
                step.q,
                step.qd,
                step.torque,
                step.true_wrench,
            )
            .map_err(crate::Error::from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::urdf_import;
    use nalgebra::Vector3;

    fn fixture(name: &str) -> RobotModel {
        let path = std::path::Path::new(env!("MILLSIM_SOURCE_DIR"))
            .join("tests/fixtures")
            .join(name);
        urdf_import::load(&path, None)
            .unwrap_or_else(|e| panic!("{e}"))
            .model
    }

    #[test]
    fn condition_number_of_a_mass_matrix() {
        let m = DMatrix::from_row_slice(2, 2, &[4.0, 0.0, 0.0, 0.5]);
        assert!((condition_number(&m) - 8.0).abs() < 1e-14);
        assert_eq!(condition_number(&DMatrix::zeros(0, 0)), 1.0);
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert_eq!(condition_number(&singular), f64::INFINITY);
        let nan = DMatrix::from_row_slice(1, 1, &[f64::NAN]);
        assert!(condition_number(&nan).is_nan());
    }

    #[test]
    fn one_step_bound_is_the_floor_until_the_condition_raises_it() {
        let bound = OneStepBound::default();
        assert_eq!(bound.at(1.0), ONE_STEP_REL_BOUND);
        // The Table 1 arm on the paper's path.
        assert_eq!(bound.at(1.2e3), ONE_STEP_REL_BOUND);
        let raised = bound.at(1e7);
        assert_eq!(raised, CONDITION_FACTOR * f64::EPSILON * 1e7);
        assert!(raised > ONE_STEP_REL_BOUND && raised < ONE_STEP_INFORMATIVE_BOUND);
        assert!(bound.at(f64::NAN).is_nan());
        assert_eq!(bound.at(f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn a_robot_without_a_moving_joint_is_an_error_not_a_panic() {
        let model = fixture("fixed_only.urdf");
        assert_eq!(model.dof_count(), 0);
        let none = Wrench {
            force: Vector3::zeros(),
            moment: Vector3::zeros(),
        };
        assert_eq!(open_loop_growth_rate(&model, &[], &[], &[], &none), Ok(0.0));
        let mut comparison = TwinComparison::new(&model, 1e-4, 10, 10, "test", "");
        let error = comparison.observe(0, &[], &[], &[], &none).unwrap_err();
        assert!(matches!(error, TwinError::NoMovingJoint { .. }), "{error}");
        assert!(error.to_string().contains("'fixed_only'"), "{error}");
    }
}

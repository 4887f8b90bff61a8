//! Lockstep stepping of the plant: MuJoCo's split step with a Rust controller in the seam.
//!
//! One control period is
//!
//! 1. [`MujocoPlant::begin_step`]: `mj_step1` (position and velocity stages at the current
//!    state `(q, q')`), then the sensors: `time`, `q`, `q'`, the tool pose, and `q''` of the
//!    previous step;
//! 2. the controller computes `U` from the sensors;
//! 3. [`MujocoPlant::finish_step`]`(U, W_E)`: sets `ctrl = U` and the wrench `W_E` acting on
//!    the robot at the tool site, runs `mj_step2` (actuation, acceleration, integration), and
//!    checks the new state.
//!
//! With MuJoCo's `Euler` integrator and no joint damping the step is semi-implicit Euler,
//!
//! `q''_k = M(q_k)^{-1} (U_k - psi(q_k, q'_k) - G(q_k) + J_E(q_k)^T W_E)`   (eq. 1, `Q = -J_E^T W_E`)
//! `q'_{k+1} = q'_k + h q''_k`,  `q_{k+1} = q_k + h q'_{k+1}`,
//!
//! and MuJoCo leaves `q''_k` in `qacc` after the step: [`PlantSensors::qdd_last`] is exactly
//! the acceleration that produced the last step (what IDPD-HC's eq. 10 needs). With joint
//! damping the Euler integrator integrates `(M + h D)^{-1} ...` instead and `qacc` keeps the
//! explicit value; the plant then reports `(q'_{k+1} - q'_k) / h`, the acceleration the step
//! applied (friction loss acts through the constraint solver, whose force `qacc` includes).
//!
//! The wrench is applied through `xfrc_applied` of the site's body, which MuJoCo applies at
//! that body's centre of mass `xipos`: the moment is moved there,
//! `n_com = n_tip + (p_tip - p_com) x f`, with both points of the current step (after
//! `mj_step1`), and the body's row is written every step because MuJoCo keeps applied
//! forces from one step to the next.
//!
//! Per step the Rust side allocates nothing: numpy views that alias `mjData` (from
//! `millsim_plant.stepping_views`) are held as Python buffers, whose memory is copied into
//! and out of preallocated vectors. Who runs `mj_step1` and `mj_step2` is the plant's
//! [`Bridge`]: with [`Bridge::Python`] they are the only Python calls of a step (plus reading
//! `data.time`); with [`Bridge::Direct`] Rust calls MuJoCo's C entry points on the same
//! `mjModel` / `mjData` (`direct.rs`) and a step makes no Python call at all. Both bridges
//! share everything else here, so their trajectories are bitwise identical.
//!
//! Divergence: MuJoCo resets the state silently (`mj_resetData`, then it carries on) when
//! `qpos`, `qvel` or `qacc` holds a NaN or a value above `mjMAXVAL` = 1e10, and ignores a
//! bad `ctrl` for the step. Every such event, and any non-finite or out-of-range value in
//! the new state, is a [`PlantError::Diverged`] naming the time and step it started from;
//! after it, and after a MuJoCo fatal error, the plant refuses to step until
//! [`MujocoPlant::reset`].

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use pyo3::buffer::{Element, PyBuffer};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use pyo3::{intern, PyErr};

use super::convert::field;
use super::direct::DirectCalls;
use super::mujoco::{check_len, MujocoPlant};
use super::{Bridge, PlantError};
use crate::spatial::Wrench;

/// The site the stepping API uses unless [`MujocoPlant::set_tool_site`] names another: the
/// tool frame E of an MJCF emitted by `millsim emit` (`crate::emit::TOOL_TIP`).
pub const DEFAULT_TOOL_SITE: &str = "tool_tip";

/// MuJoCo's `mjMAXVAL` (`mjtype.h`): its check functions treat a larger magnitude in `qpos`,
/// `qvel`, `qacc` or `ctrl` as divergence.
pub const MUJOCO_MAX_VALUE: f64 = 1e10;

/// What the plant's sensors read at the start of a step (after `mj_step1`), MuJoCo's dof
/// order ([`super::PlantInfo::joint_names`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantSensors {
    /// MuJoCo's `time` at the start of the step (s).
    pub time: f64,
    /// Steps completed since the last [`MujocoPlant::reset`] (or the load): the index of
    /// the step about to be taken.
    pub step: u64,
    /// `q` (`qpos`, rad).
    pub q: Vec<f64>,
    /// `q'` (`qvel`, rad/s).
    pub qd: Vec<f64>,
    /// `q''` of the previous step, rad/s^2: the acceleration that produced it (`qacc` after
    /// it with Euler and no joint damping; `(q'_{k+1} - q'_k) / h` with implicit damping). Zeros when `step == 0`.
    pub qdd_last: Vec<f64>,
    /// `world_T_tool`: the tool site's pose (`site_xpos`, `site_xmat`) at `q`.
    pub world_from_tool: Isometry3<f64>,
}

/// Where the split step stands.
#[derive(Debug)]
enum Phase {
    /// `begin_step` is next.
    Ready,
    /// `mj_step1` ran at the current state; `finish_step` is next.
    Begun,
    /// The plant diverged or MuJoCo failed: only `reset` helps.
    Failed(PlantError),
}

/// A numpy view into `mjData`, held as a Python buffer: the export keeps the array (and so
/// the `MjData`) alive and its memory in place, so the pointer taken once stays valid while
/// the view lives. MuJoCo never reallocates `mjData` arrays.
struct View<T: Element> {
    /// Keeps the export alive; the memory is reached through `data`.
    _buffer: PyBuffer<T>,
    /// The first element of the writable buffer.
    data: *mut T,
    len: usize,
    /// Bytes from one element to the next: the element size for a contiguous view, more for
    /// a field of a struct array (`warning.number` of `mjWarningStat[]`).
    stride: usize,
}

// SAFETY: the buffer is an mjData array owned by the plant's MjData, which only the plant
// touches, through `&mut self` (or `&self` for reads).
unsafe impl<T: Element> Send for View<T> {}

impl<T: Element + Copy> View<T> {
    fn new(views: &Bound<'_, PyAny>, name: &'static str, len: usize) -> Result<Self, PlantError> {
        let object = views.get_item(name).map_err(|e| PlantError::Output {
            key: name.to_owned(),
            detail: format!("missing ({e})"),
        })?;
        let buffer = PyBuffer::<T>::get(&object).map_err(|e| PlantError::Output {
            key: name.to_owned(),
            detail: format!("not a buffer of the expected element type ({e})"),
        })?;
        if buffer.item_count() != len {
            return Err(PlantError::Output {
                key: name.to_owned(),
                detail: format!("{} entries, expected {len}", buffer.item_count()),
            });
        }
        let size = std::mem::size_of::<T>();
        let stride = if buffer.is_c_contiguous() {
            Some(size)
        } else {
            // A 1-D view with a positive stride that keeps elements apart and aligned.
            match buffer.strides() {
                [stride] => usize::try_from(*stride)
                    .ok()
                    .filter(|s| *s >= size && *s % std::mem::align_of::<T>() == 0),
                _ => None,
            }
        };
        let Some(stride) = stride.filter(|_| !buffer.readonly()) else {
            return Err(PlantError::Output {
                key: name.to_owned(),
                detail: format!(
                    "not a writable 1-D view into mjData (shape {:?}, strides {:?})",
                    buffer.shape(),
                    buffer.strides()
                ),
            });
        };
        Ok(Self {
            data: buffer.buf_ptr().cast::<T>(),
            _buffer: buffer,
            len,
            stride,
        })
    }

    fn contiguous(&self) -> bool {
        self.stride == std::mem::size_of::<T>()
    }

    /// Copies the view into `into` (the view's length).
    fn read(&self, into: &mut [T]) {
        debug_assert_eq!(into.len(), self.len);
        let n = self.len.min(into.len());
        if self.contiguous() {
            // SAFETY: `data` points to `len` initialised elements (see the type's docs);
            // `into` is Rust memory, so the two do not overlap. MuJoCo writes them only inside
            // the step calls this plant makes, never during a copy.
            unsafe { std::ptr::copy_nonoverlapping(self.data, into.as_mut_ptr(), n) }
        } else {
            for (i, value) in into.iter_mut().enumerate().take(n) {
                // SAFETY: element i lies i strides past the first, inside the buffer; the
                // stride keeps it aligned (checked in `new`).
                *value = unsafe { self.data.byte_add(i * self.stride).read() };
            }
        }
    }

    /// Copies `from` (the view's length) into the view.
    fn write(&self, from: &[T]) {
        debug_assert_eq!(from.len(), self.len);
        let n = self.len.min(from.len());
        if self.contiguous() {
            // SAFETY: as in `read`, and the buffer is writable.
            unsafe { std::ptr::copy_nonoverlapping(from.as_ptr(), self.data, n) }
        } else {
            for (i, value) in from.iter().enumerate().take(n) {
                // SAFETY: as in `read`.
                unsafe { self.data.byte_add(i * self.stride).write(*value) }
            }
        }
    }
}

/// The stepping workspace of one plant: views into its `mjData`, the step functions, and
/// preallocated buffers.
pub(super) struct Stepper {
    site: String,
    /// `mujoco.mj_step1`, `mujoco.mj_step2` and their arguments `(model, data)`.
    step1: Py<PyAny>,
    step2: Py<PyAny>,
    args: Py<PyTuple>,
    data: Py<PyAny>,
    /// The C entry points when the plant's bridge is [`Bridge::Direct`]; `None` for Python.
    pub(super) direct: Option<DirectCalls>,
    qpos: View<f64>,
    qvel: View<f64>,
    qacc: View<f64>,
    ctrl: View<f64>,
    site_xpos: View<f64>,
    site_xmat: View<f64>,
    body_xipos: View<f64>,
    body_xfrc_applied: View<f64>,
    warning_number: View<i32>,
    warning_lastinfo: View<i32>,
    /// `xaxis`, `xanchor` (njnt x 3).
    joint_xaxis: View<f64>,
    joint_xanchor: View<f64>,
    /// `(joint id, is a hinge)` of every dof when every dof is a hinge or slide joint's
    /// own (what [`MujocoPlant::tool_wrench_generalized_force`] handles); `None` otherwise.
    dof_joints: Option<Vec<(usize, bool)>>,
    /// True when MuJoCo's Euler step integrates joint damping implicitly: `qacc` is then not
    /// the acceleration that moved the state, and `qdd_last` is `(q'_{k+1} - q'_k) / h`.
    qacc_from_velocity_change: bool,
    /// q' at the start of the step begun (for that difference).
    qd_before: Vec<f64>,
    /// `(mjtWarning index, name)` of the warnings that mean divergence.
    divergence_warnings: Vec<(usize, String)>,
    /// `(mjtWarning index, name)` of every other warning (a full contact buffer, a bad
    /// inertia, ...): counted, reported after the run.
    other_warnings: Vec<(usize, String)>,
    /// Simulated time of the step at which MuJoCo first raised a warning that is not a
    /// divergence (a full contact buffer, a bad inertia, ...), since the last reset.
    other_warning_since: Option<f64>,
    /// Joint of each dof, when every joint has exactly one (hinges and slides).
    dof_names: Option<Vec<String>>,
    actuator_names: Vec<String>,
    nu: usize,
    sensors: PlantSensors,
    phase: Phase,
    // Scratch, reused every step.
    warnings: Vec<i32>,
    site_pos: [f64; 3],
    site_mat: [f64; 9],
    com: [f64; 3],
    /// Joint axes and anchors of the step begun (njnt x 3, row-major).
    axes: Vec<f64>,
    anchors: Vec<f64>,
}

impl Stepper {
    fn new(plant: &MujocoPlant, py: Python<'_>) -> Result<Self, PlantError> {
        let info = &plant.info;
        if info.integrator == "rk4" {
            return Err(PlantError::InvalidInput {
                what: "integrator",
                value: info.integrator.clone(),
                requirement: "Euler, implicit or implicitfast: mj_step1/mj_step2 cannot run RK4 (mj_step2 would silently integrate with Euler)",
            });
        }
        if !info.site_names.iter().any(|s| s == &plant.tool_site) {
            return Err(PlantError::UnknownSite {
                name: plant.tool_site.clone(),
                known: info.site_names.clone(),
            });
        }
        let adapter = plant.adapter.bind(py);
        let (model, data) = (plant.model.bind(py), plant.data.bind(py));
        // MuJoCo's default log handler writes every warning into MUJOCO_LOG.TXT in the
        // current directory; divergence warnings arrive here as errors instead.
        adapter
            .getattr("quiet_log")
            .and_then(|f| f.call0())
            .map_err(|e| PlantError::python(py, "configuring MuJoCo's log", e))?;
        let views = adapter
            .getattr("stepping_views")
            .and_then(|f| f.call1((model, data, plant.tool_site.as_str())))
            .map_err(|e| PlantError::python(py, "preparing the stepping views", e))?;
        let (nq, nv) = (info.nq, info.nv);
        let actuator_names: Vec<String> = field(&views, "actuator_names")?;
        let nu = actuator_names.len();
        let divergence: std::collections::BTreeMap<String, usize> =
            field(&views, "divergence_warnings")?;
        let mut divergence_warnings: Vec<(usize, String)> = divergence
            .into_iter()
            .map(|(name, index)| (index, name))
            .collect();
        divergence_warnings.sort();
        let warning_count = py
            .import("mujoco")
            .and_then(|m| {
                m.getattr("mjtWarning")?
                    .getattr("mjNWARNING")?
                    .extract::<usize>()
            })
            .map_err(|e| PlantError::python(py, "reading mjNWARNING", e))?;
        if let Some((index, name)) = divergence_warnings
            .iter()
            .find(|(i, _)| *i >= warning_count)
        {
            return Err(PlantError::Output {
                key: "divergence_warnings".into(),
                detail: format!("{name} = {index} is not below mjNWARNING = {warning_count}"),
            });
        }
        let warning_names: Vec<String> = field(&views, "warning_names")?;
        let other_warnings: Vec<(usize, String)> = warning_names
            .into_iter()
            .enumerate()
            // Within the counters read (mjNWARNING of them), so indexing them cannot fail.
            .filter(|(i, _)| *i < warning_count && !divergence_warnings.iter().any(|(d, _)| d == i))
            .collect();
        let step = |name: &str| -> Result<Py<PyAny>, PlantError> {
            Ok(views
                .get_item(name)
                .map_err(|e| PlantError::Output {
                    key: name.to_owned(),
                    detail: format!("missing ({e})"),
                })?
                .unbind())
        };
        let qacc_from_velocity_change: bool = field(&views, "implicit_damping")?;
        let dof_names =
            (nq == nv && info.joint_names.len() == nv).then(|| info.joint_names.clone());
        let njnt: usize = field(&views, "njnt")?;
        let dof_joint_ids: Vec<usize> = field(&views, "dof_joint_ids")?;
        let dof_joint_types: Vec<String> = field(&views, "dof_joint_types")?;
        let one_dof_each = {
            let mut ids = dof_joint_ids.clone();
            ids.sort_unstable();
            ids.dedup();
            ids.len() == dof_joint_ids.len() && ids.iter().all(|id| *id < njnt)
        };
        let dof_joints = (one_dof_each
            && dof_joint_types.iter().all(|t| t == "hinge" || t == "slide"))
        .then(|| {
            dof_joint_ids
                .iter()
                .zip(&dof_joint_types)
                .map(|(id, kind)| (*id, kind == "hinge"))
                .collect()
        });
        let direct = match plant.bridge {
            Bridge::Python => None,
            Bridge::Direct => Some(DirectCalls::new(py, model, data)?),
        };
        let mut stepper = Stepper {
            site: plant.tool_site.clone(),
            step1: step("step1")?,
            step2: step("step2")?,
            args: PyTuple::new(py, [model, data])
                .map_err(|e| PlantError::python(py, "building the step arguments", e))?
                .unbind(),
            data: data.clone().unbind(),
            direct,
            qpos: View::new(&views, "qpos", nq)?,
            qvel: View::new(&views, "qvel", nv)?,
            qacc: View::new(&views, "qacc", nv)?,
            ctrl: View::new(&views, "ctrl", nu)?,
            site_xpos: View::new(&views, "site_xpos", 3)?,
            site_xmat: View::new(&views, "site_xmat", 9)?,
            body_xipos: View::new(&views, "body_xipos", 3)?,
            body_xfrc_applied: View::new(&views, "body_xfrc_applied", 6)?,
            warning_number: View::new(&views, "warning_number", warning_count)?,
            warning_lastinfo: View::new(&views, "warning_lastinfo", warning_count)?,
            joint_xaxis: View::new(&views, "joint_xaxis", 3 * njnt)?,
            joint_xanchor: View::new(&views, "joint_xanchor", 3 * njnt)?,
            dof_joints,
            qacc_from_velocity_change,
            qd_before: vec![0.0; nv],
            other_warnings,
            divergence_warnings,
            other_warning_since: None,
            dof_names,
            actuator_names,
            nu,
            sensors: PlantSensors {
                time: 0.0,
                step: 0,
                q: vec![0.0; nq],
                qd: vec![0.0; nv],
                qdd_last: vec![0.0; nv],
                world_from_tool: Isometry3::identity(),
            },
            phase: Phase::Ready,
            warnings: vec![0; warning_count],
            site_pos: [0.0; 3],
            site_mat: [0.0; 9],
            com: [0.0; 3],
            axes: vec![0.0; 3 * njnt],
            anchors: vec![0.0; 3 * njnt],
        };
        stepper.sync_state(py)?;
        Ok(stepper)
    }

    /// Sensors from `mjData` as it stands: time, q, q', and the tool pose (valid when the
    /// position stage has run, as after `mj_forward` or `mj_step1`).
    fn sync_state(&mut self, py: Python<'_>) -> Result<(), PlantError> {
        self.qpos.read(&mut self.sensors.q);
        self.qvel.read(&mut self.sensors.qd);
        self.sensors.time = self.read_time(py)?;
        self.read_tool();
        Ok(())
    }

    fn read_time(&self, py: Python<'_>) -> Result<f64, PlantError> {
        self.data
            .bind(py)
            .getattr(intern!(py, "time"))
            .and_then(|t| t.extract::<f64>())
            .map_err(|e| PlantError::python(py, "reading data.time", e))
    }

    /// The tool pose and the centre of mass of its body, at the current position stage.
    fn read_tool(&mut self) {
        self.site_xpos.read(&mut self.site_pos);
        self.site_xmat.read(&mut self.site_mat);
        self.body_xipos.read(&mut self.com);
        if self.dof_joints.is_some() {
            self.joint_xaxis.read(&mut self.axes);
            self.joint_xanchor.read(&mut self.anchors);
        }
        let m = &self.site_mat;
        // site_xmat is row-major; Matrix3::new takes its arguments row by row.
        let rotation = Rotation3::from_matrix_unchecked(Matrix3::new(
            m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8],
        ));
        self.sensors.world_from_tool = Isometry3::from_parts(
            Translation3::from(Vector3::from(self.site_pos)),
            UnitQuaternion::from_rotation_matrix(&rotation),
        );
    }

    fn dof_label(&self, index: usize) -> String {
        match self.dof_names.as_ref().and_then(|names| names.get(index)) {
            Some(name) => format!("dof {index} ({name})"),
            None => format!("dof {index}"),
        }
    }

    fn diverged(&mut self, detail: String) -> PlantError {
        let error = PlantError::Diverged {
            time: self.sensors.time,
            step: self.sensors.step,
            detail,
        };
        self.phase = Phase::Failed(error.clone());
        error
    }

    /// Something other than stepping moved `mjData` (e.g. [`MujocoPlant::evaluate`]): the
    /// sensors no longer describe it, so stepping waits for a reset.
    pub(super) fn state_overwritten(&mut self, by: &'static str) {
        self.phase = Phase::Failed(PlantError::StepSequence { detail: by });
    }

    fn failed(&mut self, error: PlantError) -> PlantError {
        self.phase = Phase::Failed(error.clone());
        error
    }

    /// The divergence warnings MuJoCo raised since the last reset, as text; `None` if none.
    /// `mj_resetData` zeroes every counter, so any non-zero count is new.
    fn raised_warnings(&mut self, ctrl: Option<&[f64]>) -> Option<String> {
        self.warning_number.read(&mut self.warnings);
        if self.other_warning_since.is_none()
            && self
                .other_warnings
                .iter()
                .any(|(i, _)| self.warnings[*i] > 0)
        {
            self.other_warning_since = Some(self.sensors.time);
        }
        if self
            .divergence_warnings
            .iter()
            .all(|(i, _)| self.warnings[*i] == 0)
        {
            return None;
        }
        // Error path from here on: allocation is fine.
        let mut lastinfo = vec![0; self.warnings.len()];
        self.warning_lastinfo.read(&mut lastinfo);
        let mut parts = Vec::new();
        for (index, name) in &self.divergence_warnings {
            if self.warnings[*index] == 0 {
                continue;
            }
            let at = usize::try_from(lastinfo[*index]).unwrap_or(0);
            let what = match name.as_str() {
                "mjWARN_BADCTRL" => {
                    let actuator = self
                        .actuator_names
                        .get(at)
                        .map_or_else(|| format!("actuator {at}"), |n| format!("actuator {at} ({n})"));
                    let value = ctrl
                        .and_then(|c| c.get(at))
                        .map_or_else(String::new, |v| format!(" = {v:e}"));
                    format!("ctrl of {actuator}{value} is NaN or above {MUJOCO_MAX_VALUE:e}: MuJoCo applied no actuator force in this step")
                }
                "mjWARN_BADQACC" => format!("qacc at {} is NaN or above {MUJOCO_MAX_VALUE:e}: MuJoCo reset the state (mj_resetData) and integrated from there", self.dof_label(at)),
                "mjWARN_BADQVEL" => format!("qvel at {} is NaN or above {MUJOCO_MAX_VALUE:e}: MuJoCo reset the state (mj_resetData)", self.dof_label(at)),
                "mjWARN_BADQPOS" => format!("qpos[{at}] is NaN or above {MUJOCO_MAX_VALUE:e}: MuJoCo reset the state (mj_resetData)"),
                other => format!("{other} at index {at}"),
            };
            parts.push(format!("{name}: {what}"));
        }
        Some(parts.join("; "))
    }

    /// The warnings other than divergence that MuJoCo raised since the last reset, with
    /// their counts and the time of the first (`None` if none).
    pub(super) fn raised_other_warnings(&mut self) -> Option<String> {
        let since = self.other_warning_since?;
        self.warning_number.read(&mut self.warnings);
        let raised: Vec<String> = self
            .other_warnings
            .iter()
            .filter(|(i, _)| self.warnings[*i] > 0)
            .map(|(i, name)| format!("{name} {} times", self.warnings[*i]))
            .collect();
        Some(format!("{} from t = {since:.6} s", raised.join(", ")))
    }

    /// The first entry of the new state that is not finite or beyond `mjMAXVAL`.
    fn bad_state(&self) -> Option<String> {
        let bad = |x: f64| !x.is_finite() || x.abs() > MUJOCO_MAX_VALUE;
        let s = &self.sensors;
        if let Some((i, v)) = s.q.iter().enumerate().find(|(_, v)| bad(**v)) {
            return Some(format!("qpos[{i}] = {v:e} after the step"));
        }
        for (what, values) in [("qvel", &s.qd), ("qacc", &s.qdd_last)] {
            if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| bad(**v)) {
                return Some(format!(
                    "{what} at {} = {v:e} after the step",
                    self.dof_label(i)
                ));
            }
        }
        None
    }

    /// `mj_step1`, through the bridge.
    fn step1(&mut self) -> Result<(), PlantError> {
        let result = match self.direct.as_mut() {
            Some(direct) => direct.step1().map_err(|message| PlantError::MujocoFatal {
                during: "running mj_step1".into(),
                message,
            }),
            None => Python::attach(|py| {
                self.step1
                    .bind(py)
                    .call1(self.args.bind(py))
                    .map(drop)
                    .map_err(|e| mujoco_error(py, "running mj_step1", e))
            }),
        };
        result.map_err(|e| self.failed(e))
    }

    /// `mj_step2`, through the bridge; MuJoCo's `time` after it.
    fn step2(&mut self) -> Result<f64, PlantError> {
        let result =
            match self.direct.as_mut() {
                Some(direct) => direct.step2().map(|()| direct.time()).map_err(|message| {
                    PlantError::MujocoFatal {
                        during: "running mj_step2".into(),
                        message,
                    }
                }),
                None => Python::attach(|py| {
                    self.step2
                        .bind(py)
                        .call1(self.args.bind(py))
                        .map_err(|e| mujoco_error(py, "running mj_step2", e))?;
                    self.read_time(py)
                }),
            };
        result.map_err(|e| self.failed(e))
    }

    fn begin(&mut self) -> Result<(), PlantError> {
        if let Phase::Failed(error) = &self.phase {
            return Err(error.clone());
        }
        self.step1()?;
        // mj_step1 checks qpos and qvel first and resets the state if they are bad.
        if let Some(detail) = self.raised_warnings(None) {
            return Err(self.diverged(detail));
        }
        self.read_tool();
        self.phase = Phase::Begun;
        Ok(())
    }

    fn finish(
        &mut self,
        ctrl: &[f64],
        tip_wrench: &Wrench,
        timestep: f64,
    ) -> Result<(), PlantError> {
        match &self.phase {
            Phase::Failed(error) => return Err(error.clone()),
            Phase::Ready => {
                return Err(PlantError::StepSequence {
                    detail:
                        "finish_step without begin_step: every step is begin_step, then finish_step",
                })
            }
            Phase::Begun => {}
        }
        check_len("ctrl", ctrl, self.nu)?;
        // A non-finite input is the controller's divergence: refuse it before MuJoCo would
        // ignore it (ctrl) or reset the state (wrench), so the plant keeps the last good state.
        if let Some((i, v)) = ctrl.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            let name = self.actuator_names.get(i).cloned().unwrap_or_default();
            return Err(self.diverged(format!(
                "ctrl[{i}] ({name}) = {v}: not applied, the plant was not stepped"
            )));
        }
        let (f, n_tip) = (tip_wrench.force, tip_wrench.moment);
        if let Some(v) = f.iter().chain(n_tip.iter()).find(|v| !v.is_finite()) {
            return Err(self.diverged(format!(
                "tool wrench (force {:?}, moment {:?}) holds {v}: not applied, the plant was not stepped",
                f.as_slice(),
                n_tip.as_slice()
            )));
        }
        // xfrc_applied acts at the body's centre of mass: move the moment there from the tip,
        // both points at this step's position stage (mj_step1).
        let p_tip = Vector3::from(self.site_pos);
        let p_com = Vector3::from(self.com);
        let n_com = n_tip + (p_tip - p_com).cross(&f);
        let xfrc = [f.x, f.y, f.z, n_com.x, n_com.y, n_com.z];
        self.ctrl.write(ctrl);
        self.body_xfrc_applied.write(&xfrc);
        let time = self.step2()?;
        if let Some(detail) = self.raised_warnings(Some(ctrl)) {
            return Err(self.diverged(detail));
        }
        if self.qacc_from_velocity_change {
            self.qd_before.copy_from_slice(&self.sensors.qd);
        }
        self.qpos.read(&mut self.sensors.q);
        self.qvel.read(&mut self.sensors.qd);
        if self.qacc_from_velocity_change {
            // q'_{k+1} = q'_k + h a_k: the acceleration the step applied, to the rounding of
            // the difference (eps |q'| / h).
            for ((a, v1), v0) in self
                .sensors
                .qdd_last
                .iter_mut()
                .zip(&self.sensors.qd)
                .zip(&self.qd_before)
            {
                *a = (v1 - v0) / timestep;
            }
        } else {
            self.qacc.read(&mut self.sensors.qdd_last);
        }
        if let Some(detail) = self.bad_state() {
            return Err(self.diverged(detail));
        }
        self.sensors.time = time;
        self.sensors.step += 1;
        self.phase = Phase::Ready;
        Ok(())
    }
}

/// A Python exception from a MuJoCo call: [`PlantError::MujocoFatal`] for
/// `mujoco.FatalError` (MuJoCo called `mju_error`; the bindings turn that into an exception
/// instead of letting the default handler exit the process), [`PlantError::Python`] otherwise.
pub(super) fn mujoco_error(py: Python<'_>, during: &str, err: PyErr) -> PlantError {
    let fatal = py
        .import("mujoco")
        .and_then(|m| m.getattr("FatalError"))
        .is_ok_and(|fatal| err.get_type(py).is_subclass(&fatal).unwrap_or(false));
    if fatal {
        PlantError::MujocoFatal {
            during: during.to_owned(),
            message: err.value(py).to_string(),
        }
    } else {
        PlantError::python(py, during, err)
    }
}

impl MujocoPlant {
    /// The stepping workspace, made on first use.
    fn stepper(&mut self) -> Result<&mut Stepper, PlantError> {
        if self.stepper.is_none() {
            let stepper = Python::attach(|py| Stepper::new(self, py))?;
            self.stepper = Some(stepper);
        }
        self.stepper.as_mut().ok_or(PlantError::StepSequence {
            detail: "the stepping workspace could not be made",
        })
    }

    /// Chooses who calls MuJoCo's step functions, from the next step on (the state, the step
    /// count and any pending error are kept). [`Bridge::Direct`] opens the library the Python
    /// package loaded and checks it first: [`PlantError::MujocoAbi`] for a MuJoCo release the
    /// bridge was not checked against, [`PlantError::DirectBridge`] when the library cannot
    /// be reached or a global MuJoCo callback is set. On an error the bridge is unchanged.
    pub fn set_bridge(&mut self, bridge: Bridge) -> Result<(), PlantError> {
        let direct = match bridge {
            Bridge::Python => None,
            Bridge::Direct => Some(Python::attach(|py| {
                DirectCalls::new(py, self.model.bind(py), self.data.bind(py))
            })?),
        };
        if let Some(stepper) = self.stepper.as_mut() {
            stepper.direct = direct;
        }
        self.bridge = bridge;
        Ok(())
    }

    /// Who calls MuJoCo's step functions (default [`Bridge::Python`]).
    pub fn bridge(&self) -> Bridge {
        self.bridge
    }

    /// Runs MuJoCo's `mj_step` `steps` times on the plant as it stands, through the C entry
    /// point in one guarded loop, and nothing else: no ctrl, no wrench, no sensors, no checks.
    /// The floor a lockstep step is measured against (`millsim bench`). With
    /// `profiling_timer` the timer callback that `import mujoco` installs (`mjcb_time`) is put
    /// back and the loop runs attached to the interpreter; without it the timer is off, as for
    /// every direct step. Moves the state: a stepping plant must be
    /// [`MujocoPlant::reset`] before its next step.
    pub fn run_bare_steps(
        &mut self,
        steps: usize,
        profiling_timer: bool,
    ) -> Result<(), PlantError> {
        let mut calls =
            Python::attach(|py| DirectCalls::new(py, self.model.bind(py), self.data.bind(py)))?;
        if let Some(stepper) = self.stepper.as_mut() {
            stepper.state_overwritten(
                "run_bare_steps() moved the plant's state: reset() the plant before stepping again",
            );
        }
        let library = calls.library();
        let result = if profiling_timer {
            Python::attach(|_| {
                library.set_profiling_timer(true);
                calls.steps(steps)
            })
        } else {
            library.set_profiling_timer(false);
            calls.steps(steps)
        };
        result.map_err(|message| PlantError::MujocoFatal {
            during: "running mj_step".into(),
            message,
        })
    }

    /// The site where the stepping API reads the tool pose and applies the tool wrench
    /// (default [`DEFAULT_TOOL_SITE`]). Takes effect from the next step; the step count and
    /// state are kept.
    pub fn set_tool_site(&mut self, name: &str) -> Result<(), PlantError> {
        if !self.info.site_names.iter().any(|s| s == name) {
            return Err(PlantError::UnknownSite {
                name: name.to_owned(),
                known: self.info.site_names.clone(),
            });
        }
        if self.tool_site != name {
            self.tool_site = name.to_owned();
            if let Some(old) = self.stepper.take() {
                let mut stepper = Python::attach(|py| Stepper::new(self, py))?;
                stepper.sensors.step = old.sensors.step;
                stepper.sensors.qdd_last = old.sensors.qdd_last;
                stepper.phase = old.phase;
                self.stepper = Some(stepper);
            }
        }
        Ok(())
    }

    /// The tool site of the stepping API.
    pub fn tool_site(&self) -> &str {
        self.stepper.as_ref().map_or(&self.tool_site, |s| &s.site)
    }

    /// `opt.timestep = dt` (s), from the next step on; `dt` must be finite and positive.
    pub fn set_timestep(&mut self, dt: f64) -> Result<(), PlantError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PlantError::InvalidInput {
                what: "timestep",
                value: format!("{dt} s"),
                requirement: "a finite positive number of seconds",
            });
        }
        Python::attach(|py| {
            self.adapter
                .bind(py)
                .getattr("set_timestep")
                .and_then(|f| f.call1((self.model.bind(py), dt)))
                .map_err(|e| PlantError::python(py, "setting opt.timestep", e))
                .map(drop)
        })?;
        self.info.timestep = dt;
        Ok(())
    }

    /// `opt.gravity = gravity` (m/s^2, world frame), from the next step on.
    pub fn set_gravity(&mut self, gravity: Vector3<f64>) -> Result<(), PlantError> {
        if gravity.iter().any(|g| !g.is_finite()) {
            return Err(PlantError::InvalidInput {
                what: "gravity",
                value: format!("{:?} m/s^2", gravity.as_slice()),
                requirement: "finite components",
            });
        }
        Python::attach(|py| {
            self.adapter
                .bind(py)
                .getattr("set_gravity")
                .and_then(|f| f.call1((self.model.bind(py), [gravity.x, gravity.y, gravity.z])))
                .map_err(|e| PlantError::python(py, "setting opt.gravity", e))
                .map(drop)
        })?;
        self.info.gravity = gravity;
        Ok(())
    }

    /// Puts the plant at `(q, q')` with time 0 and step 0: `mj_resetData` (which also clears
    /// `ctrl`, applied forces, warnings and solver state), `qpos = q`, `qvel = q'`,
    /// `mj_forward`. Clears a divergence. [`PlantSensors::qdd_last`] becomes zeros.
    pub fn reset(&mut self, q: &[f64], qd: &[f64]) -> Result<(), PlantError> {
        check_len("q", q, self.info.nq)?;
        check_len("qd", qd, self.info.nv)?;
        Python::attach(|py| {
            self.adapter
                .bind(py)
                .getattr("reset")
                .and_then(|f| {
                    f.call1((
                        self.model.bind(py),
                        self.data.bind(py),
                        q.to_vec(),
                        qd.to_vec(),
                    ))
                })
                .map_err(|e| mujoco_error(py, "resetting the plant", e))
                .map(drop)
        })?;
        let stepper = self.stepper()?;
        if let Some(direct) = &stepper.direct {
            direct.library().check_callbacks()?;
        }
        Python::attach(|py| {
            stepper.sensors.step = 0;
            stepper.sensors.qdd_last.fill(0.0);
            stepper.other_warning_since = None;
            stepper.phase = Phase::Ready;
            stepper.sync_state(py)
        })
    }

    /// The warnings other than divergence MuJoCo raised since the last reset (a full
    /// contact or constraint buffer, a bad inertia, ...): their names and counts and the time
    /// of the first, for the run to report (MuJoCo's own console print is off); `None` if
    /// none.
    pub fn other_warnings(&mut self) -> Option<String> {
        self.stepper.as_mut()?.raised_other_warnings()
    }

    /// The first half of a step: `mj_step1` at the current state, then the sensors.
    ///
    /// Errors: [`PlantError::Diverged`] when MuJoCo found `qpos` or `qvel` bad (and reset
    /// the state); [`PlantError::MujocoFatal`] when MuJoCo failed; the stored error again
    /// while the plant awaits [`MujocoPlant::reset`]. Calling it twice re-runs `mj_step1`
    /// at the same state.
    pub fn begin_step(&mut self) -> Result<&PlantSensors, PlantError> {
        let stepper = self.stepper()?;
        stepper.begin()?;
        Ok(&stepper.sensors)
    }

    /// The second half of a step: `ctrl = ctrl` (one entry per actuator, MuJoCo's order),
    /// the wrench `tip_wrench` (force, and moment about the tool site, world axes, acting on
    /// the robot) applied at the tool site, then `mj_step2`, then the new state is checked.
    ///
    /// Errors: [`PlantError::StepSequence`] without a [`MujocoPlant::begin_step`] first;
    /// [`PlantError::Dimension`] for a `ctrl` of the wrong length; [`PlantError::Diverged`]
    /// for a non-finite input (the plant is then not stepped), a divergence warning of
    /// MuJoCo, or a new state with a NaN or a magnitude above [`MUJOCO_MAX_VALUE`];
    /// [`PlantError::MujocoFatal`] when MuJoCo failed.
    pub fn finish_step(&mut self, ctrl: &[f64], tip_wrench: &Wrench) -> Result<(), PlantError> {
        let timestep = self.info.timestep;
        self.stepper()?.finish(ctrl, tip_wrench, timestep)
    }

    /// `J_E^T W` for a wrench `W` on the robot at the tool site (force, and moment about the
    /// site, world axes) at the state of the step begun: the generalized force MuJoCo applies
    /// for it, from MuJoCo's own joint axes and anchors (`xaxis`, `xanchor`) and tool site, per
    /// dof, `u . (n + (p_site - a) x f)` for a hinge and `u . f` for a slide (MuJoCo's dof
    /// order; the paper's load is `Q = -J_E^T W`). No allocation.
    ///
    /// Errors: [`PlantError::StepSequence`] unless a step has begun;
    /// [`PlantError::Dimension`] for an `out` of the wrong length;
    /// [`PlantError::InvalidInput`] when a dof is not a hinge's or a slide's.
    pub fn tool_wrench_generalized_force(
        &self,
        wrench: &Wrench,
        out: &mut [f64],
    ) -> Result<(), PlantError> {
        let Some(stepper) = self.stepper.as_ref() else {
            return Err(PlantError::StepSequence {
                detail: "tool_wrench_generalized_force before begin_step",
            });
        };
        if !matches!(stepper.phase, Phase::Begun) {
            return Err(PlantError::StepSequence {
                detail: "tool_wrench_generalized_force needs the step begun (begin_step, not yet finish_step)",
            });
        }
        let Some(dof_joints) = stepper.dof_joints.as_ref() else {
            return Err(PlantError::InvalidInput {
                what: "joint types",
                value: "a ball or free joint".into(),
                requirement:
                    "one hinge or slide joint per dof for the tool wrench's generalized force",
            });
        };
        if out.len() != dof_joints.len() {
            return Err(PlantError::Dimension {
                what: "generalized force",
                expected: dof_joints.len(),
                got: out.len(),
            });
        }
        let (f, n) = (wrench.force, wrench.moment);
        let p = Vector3::from(stepper.site_pos);
        for (value, (joint, hinge)) in out.iter_mut().zip(dof_joints) {
            let row = 3 * joint;
            let u = Vector3::new(
                stepper.axes[row],
                stepper.axes[row + 1],
                stepper.axes[row + 2],
            );
            *value = if *hinge {
                let a = Vector3::new(
                    stepper.anchors[row],
                    stepper.anchors[row + 1],
                    stepper.anchors[row + 2],
                );
                u.dot(&(n + (p - a).cross(&f)))
            } else {
                u.dot(&f)
            };
        }
        Ok(())
    }

    /// The sensors as of the last [`MujocoPlant::begin_step`], [`MujocoPlant::finish_step`]
    /// (state after the step; the tool pose is refreshed by the next `begin_step`) or
    /// [`MujocoPlant::reset`]; `None` before the plant has stepped or been reset.
    pub fn sensors(&self) -> Option<&PlantSensors> {
        self.stepper.as_ref().map(|s| &s.sensors)
    }

    /// Steps completed since the last reset (or the load).
    pub fn step_count(&self) -> u64 {
        self.stepper.as_ref().map_or(0, |s| s.sensors.step)
    }

    /// MuJoCo's `time` (s) as of the last step or reset (0 before either).
    pub fn time(&self) -> f64 {
        self.stepper.as_ref().map_or(0.0, |s| s.sensors.time)
    }
}

#[cfg(test)]
mod tests {
    //! MuJoCo's fatal errors through the stepping API. Needs the project venv
    //! (`python/setup.sh`), like `tests/plant_stepping.rs`; it lives here because it reaches
    //! into the plant's MjModel to provoke `mju_error`.

    use super::*;

    fn table1_plant() -> MujocoPlant {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("models/table1_milling_robot.xml");
        MujocoPlant::load_mjcf(&path).unwrap_or_else(|e| panic!("{e}"))
    }

    fn set_joint_type(plant: &MujocoPlant, joint_type: i32) {
        Python::attach(|py| {
            plant
                .model
                .bind(py)
                .getattr("jnt_type")
                .and_then(|types| types.set_item(0, joint_type))
                .unwrap_or_else(|e| panic!("{e}"));
        });
    }

    #[test]
    fn the_default_tool_site_is_the_emitted_one() {
        assert_eq!(DEFAULT_TOOL_SITE, crate::emit::TOOL_TIP);
    }

    #[test]
    fn a_mujoco_fatal_error_is_an_error_not_an_exit() {
        // The Python bindings turn mju_error into mujoco.FatalError; the direct bridge's
        // guard (mj_guard.c) turns it into the same error, without a longjmp through Rust.
        for bridge in [Bridge::Python, Bridge::Direct] {
            fatal_error_case(bridge);
        }
    }

    fn fatal_error_case(bridge: Bridge) {
        let mut plant = table1_plant();
        plant.set_bridge(bridge).unwrap();
        let q = [0.1; 6];
        plant.reset(&q, &[0.0; 6]).unwrap();
        plant.begin_step().unwrap();
        plant.finish_step(&[0.0; 6], &Wrench::default()).unwrap();
        // An unknown joint type makes mj_kinematics call mju_error ("unknown joint type"):
        // MuJoCo's default handler would exit the process; the bindings raise FatalError.
        set_joint_type(&plant, 9);
        let err = plant.begin_step().map(|_| ()).unwrap_err();
        assert!(
            matches!(&err, PlantError::MujocoFatal { during, message }
                if during == "running mj_step1" && message.contains("joint type")),
            "{bridge} bridge: {err}"
        );
        // The plant stays failed until reset.
        set_joint_type(&plant, 3); // mjJNT_HINGE
        let again = plant.begin_step().map(|_| ()).unwrap_err();
        assert_eq!(again.to_string(), err.to_string());
        plant.reset(&q, &[0.0; 6]).unwrap();
        plant.begin_step().unwrap();
        plant.finish_step(&[0.0; 6], &Wrench::default()).unwrap();
        assert_eq!(plant.step_count(), 1);
    }
}

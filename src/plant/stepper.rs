//! The stepping workspace of one plant ([`Stepper`]): numpy views that alias `mjData`, the
//! step functions of the plant's bridge, the split step's phase, the checks for divergence
//! and MuJoCo's warnings, and preallocated buffers (what `super::stepping` describes).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use pyo3::buffer::{Element, PyBuffer};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::convert::field;
use super::direct::DirectCalls;
use super::model::{check_len, mujoco_error, MujocoModel};
use super::{Bridge, PlantError};
use crate::spatial::Wrench;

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
    /// The workspace of `model`'s data, reading the tool at `site`, stepped by `bridge`.
    pub(super) fn new(
        model: &MujocoModel,
        site: &str,
        bridge: Bridge,
        py: Python<'_>,
    ) -> Result<Self, PlantError> {
        let info = model.info();
        if info.integrator == "rk4" {
            return Err(PlantError::InvalidInput {
                what: "integrator",
                value: info.integrator.clone(),
                requirement: "Euler, implicit or implicitfast: mj_step1/mj_step2 cannot run RK4 (mj_step2 would silently integrate with Euler)",
            });
        }
        if !info.site_names.iter().any(|s| s == site) {
            return Err(PlantError::UnknownSite {
                name: site.to_owned(),
                known: info.site_names.clone(),
            });
        }
        let (adapter, model, data) = model.handles(py);
        // MuJoCo's default log handler writes every warning into MUJOCO_LOG.TXT in the
        // current directory; divergence warnings arrive here as errors instead.
        adapter
            .getattr("quiet_log")
            .and_then(|f| f.call0())
            .map_err(|e| PlantError::python(py, "configuring MuJoCo's log", e))?;
        let views = adapter
            .getattr("stepping_views")
            .and_then(|f| f.call1((model, data, site)))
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
        let direct = match bridge {
            Bridge::Python => None,
            Bridge::Direct => Some(DirectCalls::new(py, model, data)?),
        };
        let mut stepper = Stepper {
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

    /// The sensors as last read.
    pub(super) fn sensors(&self) -> &PlantSensors {
        &self.sensors
    }

    /// Takes over the step count, the last acceleration and the phase of the workspace it
    /// replaces (another tool site on the same data).
    pub(super) fn carry_over(&mut self, old: Stepper) {
        self.sensors.step = old.sensors.step;
        self.sensors.qdd_last = old.sensors.qdd_last;
        self.phase = old.phase;
    }

    /// After the data was reset: step 0, no previous acceleration, no warning, ready; the
    /// sensors read from the new state. Checks again that no global MuJoCo callback was set
    /// (the direct bridge refuses to step with one).
    pub(super) fn restart(&mut self) -> Result<(), PlantError> {
        if let Some(direct) = &self.direct {
            direct.library().check_callbacks()?;
        }
        self.sensors.step = 0;
        self.sensors.qdd_last.fill(0.0);
        self.other_warning_since = None;
        self.phase = Phase::Ready;
        Python::attach(|py| self.sync_state(py))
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

    /// `J_E^T W` at the state of the step begun ([`super::MujocoPlant::tool_wrench_generalized_force`]).
    pub(super) fn tool_wrench_generalized_force(
        &self,
        wrench: &Wrench,
        out: &mut [f64],
    ) -> Result<(), PlantError> {
        if !matches!(self.phase, Phase::Begun) {
            return Err(PlantError::StepSequence {
                detail: "tool_wrench_generalized_force needs the step begun (begin_step, not yet finish_step)",
            });
        }
        let Some(dof_joints) = self.dof_joints.as_ref() else {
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
        let p = Vector3::from(self.site_pos);
        for (value, (joint, hinge)) in out.iter_mut().zip(dof_joints) {
            let row = 3 * joint;
            let u = Vector3::new(self.axes[row], self.axes[row + 1], self.axes[row + 2]);
            *value = if *hinge {
                let a = Vector3::new(
                    self.anchors[row],
                    self.anchors[row + 1],
                    self.anchors[row + 2],
                );
                u.dot(&(n + (p - a).cross(&f)))
            } else {
                u.dot(&f)
            };
        }
        Ok(())
    }

    pub(super) fn begin(&mut self) -> Result<(), PlantError> {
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

    pub(super) fn finish(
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

//! [`MujocoModel`]: a MuJoCo model and its data, owned by the embedded interpreter and driven
//! through `python/millsim_plant.py`: loading, the model's sizes and names, evaluation of the
//! dynamics at a given state (M, bias, Jacobians, `mj_inverse`), and the setters.
//!
//! The lower of the plant's two layers: it knows nothing of stepping. The stepping plant
//! (`super::stepping::MujocoPlant`) owns one and reaches it only through accessors that tell
//! its stepper when the state or the model moved under it.

use std::path::{Path, PathBuf};

use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::convert::{self, field};
use super::direct::DirectCalls;
use super::{
    python_env, Evaluation, JointType, ModelFormat, PlantError, PlantInfo, SiteFrame, ToolPoint,
    UrdfPlantMount,
};
use nalgebra::Vector3;

/// The site the stepping API uses unless `MujocoPlant::set_tool_site` names another: the
/// tool frame E of an MJCF emitted by `millsim emit` (`crate::emit::TOOL_TIP`).
pub const DEFAULT_TOOL_SITE: &str = "tool_tip";

/// Name of the Python adapter module (in [`crate::resources::python_dir`]).
const ADAPTER: &str = "millsim_plant";

/// A compiled MuJoCo model (`MjModel`) with its workspace (`MjData`).
///
/// The Python objects live as long as this value; nothing else in the process touches them.
pub struct MujocoModel {
    adapter: Py<PyModule>,
    model: Py<PyAny>,
    data: Py<PyAny>,
    info: PlantInfo,
    source: PathBuf,
}

impl std::fmt::Debug for MujocoModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoModel")
            .field("source", &self.source)
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

fn import_adapter<'py>(py: Python<'py>, module: &str) -> Result<Bound<'py, PyModule>, PlantError> {
    py.import(module).map_err(|e| PlantError::ModuleImport {
        module: module.to_owned(),
        message: PlantError::python_message(py, &e),
        fix: "python/setup.sh (and check python/ is complete)".into(),
    })
}

impl MujocoModel {
    /// Compiles an MJCF file as it is (`mujoco.MjModel.from_xml_path`).
    pub fn load_mjcf(path: &Path) -> Result<Self, PlantError> {
        Self::load(path, ModelFormat::Mjcf)
    }

    /// Compiles a URDF file with MuJoCo's own URDF parser, after removing every `<visual>`
    /// and `<collision>` element (meshes are not needed for the dynamics and usually cannot
    /// be resolved) and with `fusestatic="false"`, so every URDF link is a body of the same
    /// name. Joint damping, friction and limits are imported as MuJoCo does: see
    /// [`MujocoPlant::make_rigid_body`].
    pub fn load_urdf(path: &Path) -> Result<Self, PlantError> {
        Self::load(path, ModelFormat::Urdf)
    }

    /// The closed-loop plant of a URDF robot: the URDF compiled by MuJoCo's own URDF parser
    /// (geometry dropped, every link a body), with the tool site, one motor per joint and the
    /// scene mounted on it through `mujoco.MjSpec` (`millsim_plant.load_urdf_plant`). The
    /// model is the compiled spec; `mount.record` receives it as MJCF, for reading only.
    pub fn load_urdf_plant(path: &Path, mount: &UrdfPlantMount) -> Result<Self, PlantError> {
        let mut plant = Self::load_by(path, ModelFormat::Urdf, "load_urdf_plant", |py| {
            let dict = pyo3::types::PyDict::new(py);
            dict.set_item("tool_link", &mount.tool_link)?;
            dict.set_item("site_name", DEFAULT_TOOL_SITE)?;
            dict.set_item("site_pos", mount.site_pos.to_vec())?;
            dict.set_item("site_quat", mount.site_quat.to_vec())?;
            dict.set_item("joints", mount.joints.clone())?;
            dict.set_item("torque_limits", mount.torque_limits)?;
            dict.set_item("timestep", mount.timestep)?;
            dict.set_item("gravity", mount.gravity.to_vec())?;
            let scene = pyo3::types::PyList::empty(py);
            for b in &mount.scene {
                let item = pyo3::types::PyDict::new(py);
                item.set_item("name", &b.name)?;
                item.set_item("pos", b.pos.to_vec())?;
                item.set_item("quat", b.quat.to_vec())?;
                item.set_item("size", b.half_size.to_vec())?;
                item.set_item("rgba", b.rgba.to_vec())?;
                scene.append(item)?;
            }
            dict.set_item("scene", scene)?;
            dict.set_item("record", mount.record.to_string_lossy().into_owned())?;
            Ok(dict.into_any())
        })?;
        plant.source = mount.record.clone();
        Ok(plant)
    }

    fn load(path: &Path, format: ModelFormat) -> Result<Self, PlantError> {
        let loader = match format {
            ModelFormat::Mjcf => "load_mjcf",
            ModelFormat::Urdf => "load_urdf",
        };
        Self::load_by(path, format, loader, |py| Ok(py.None().into_bound(py)))
    }

    /// Calls `loader(path)` of the adapter, or `loader(path, extra)` when `extra` gives
    /// something other than `None`.
    fn load_by(
        path: &Path,
        format: ModelFormat,
        loader: &str,
        extra: impl for<'py> FnOnce(Python<'py>) -> PyResult<Bound<'py, PyAny>>,
    ) -> Result<Self, PlantError> {
        if !path.is_file() {
            return Err(PlantError::ModelFileMissing {
                path: path.to_path_buf(),
                format,
            });
        }
        python_env()?;
        Python::attach(|py| {
            let adapter = import_adapter(py, ADAPTER)?;
            let path_text = path.to_string_lossy().into_owned();
            let extra = extra(py).map_err(|e| PlantError::python(py, loader, e))?;
            let loaded = adapter
                .getattr(loader)
                .and_then(|f| {
                    if extra.is_none() {
                        f.call1((path_text,))
                    } else {
                        f.call1((path_text, extra))
                    }
                })
                .map_err(|e| match PlantError::refusal(py, &e) {
                    Some(message) => PlantError::MujocoRefused {
                        path: path.to_path_buf(),
                        format,
                        message,
                    },
                    None => PlantError::Load {
                        path: path.to_path_buf(),
                        format,
                        message: PlantError::python_message(py, &e),
                    },
                })?;
            let loaded = loaded
                .cast_into::<PyTuple>()
                .map_err(|e| PlantError::Output {
                    key: loader.to_owned(),
                    detail: e.to_string(),
                })?;
            let (model, data) = (
                loaded
                    .get_item(0)
                    .map_err(|e| PlantError::python(py, loader, e))?,
                loaded
                    .get_item(1)
                    .map_err(|e| PlantError::python(py, loader, e))?,
            );
            let info = read_info(py, &adapter, &model)?;
            Ok(MujocoModel {
                adapter: adapter.unbind(),
                model: model.unbind(),
                data: data.unbind(),
                info,
                source: path.to_path_buf(),
            })
        })
    }

    /// Sizes and names of the model.
    pub fn info(&self) -> &PlantInfo {
        &self.info
    }

    /// The adapter module, the `MjModel` and the `MjData` (for the stepping layer's views
    /// and calls).
    pub(super) fn handles<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        &Bound<'py, PyModule>,
        &Bound<'py, PyAny>,
        &Bound<'py, PyAny>,
    ) {
        (
            self.adapter.bind(py),
            self.model.bind(py),
            self.data.bind(py),
        )
    }

    /// MuJoCo's C entry points on this very `mjModel` / `mjData` (`direct.rs`).
    pub(super) fn direct_calls(&self) -> Result<DirectCalls, PlantError> {
        Python::attach(|py| DirectCalls::new(py, self.model.bind(py), self.data.bind(py)))
    }

    /// The file the model was loaded from.
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// Reduces the model, in place, to rigid-body dynamics (`millsim_plant.make_rigid_body`):
    /// joint damping, friction loss, armature, springs, gravity compensation, joint limits,
    /// contacts and other constraints, fluid forces removed; Euler integrator.
    /// Needed before comparing `qfrc_inverse` with a rigid-body RNEA (`mj_inverse` otherwise
    /// adds passive and limit forces).
    pub fn make_rigid_body(&mut self) -> Result<(), PlantError> {
        Python::attach(|py| {
            let adapter = self.adapter.bind(py);
            adapter
                .getattr("make_rigid_body")
                .and_then(|f| f.call1((self.model.bind(py),)))
                .map_err(|e| {
                    PlantError::python(py, "reducing the model to rigid-body dynamics", e)
                })?;
            self.info = read_info(py, adapter, self.model.bind(py))?;
            Ok(())
        })
    }

    /// The body a site is attached to and its pose in that body.
    pub fn site_frame(&self, name: &str) -> Result<SiteFrame, PlantError> {
        if !self.info.site_names.iter().any(|s| s == name) {
            return Err(PlantError::UnknownSite {
                name: name.to_owned(),
                known: self.info.site_names.clone(),
            });
        }
        Python::attach(|py| {
            let frame = self
                .adapter
                .bind(py)
                .getattr("site_frame")
                .and_then(|f| f.call1((self.model.bind(py), self.data.bind(py), name)))
                .map_err(|e| PlantError::python(py, format!("reading site '{name}'"), e))?;
            Ok(SiteFrame {
                body_name: field(&frame, "body_name")?,
                body_from_site: convert::isometry(field(&frame, "pos")?, field(&frame, "quat")?),
            })
        })
    }

    /// MuJoCo's dynamics and kinematics at `(q, qd, qdd)`, with the Jacobian at `tool` and the
    /// generalized force of the wrench (`force_world` at the tool point, `torque_world` about
    /// it, both in the world frame). Leaves the data at that state.
    pub fn evaluate(
        &mut self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        tool: &ToolPoint,
        force_world: [f64; 3],
        torque_world: [f64; 3],
    ) -> Result<Evaluation, PlantError> {
        let (nq, nv) = (self.info.nq, self.info.nv);
        check_len("q", q, nq)?;
        check_len("qd", qd, nv)?;
        check_len("qdd", qdd, nv)?;
        if !self.info.body_names.iter().any(|b| b == &tool.body_name) {
            return Err(PlantError::UnknownBody {
                name: tool.body_name.clone(),
                known: self.info.body_names.clone(),
            });
        }
        Python::attach(|py| {
            let args = (
                self.model.bind(py),
                self.data.bind(py),
                q.to_vec(),
                qd.to_vec(),
                qdd.to_vec(),
                tool.body_name.as_str(),
                tool.point_in_body,
                force_world,
                torque_world,
            );
            let result = self
                .adapter
                .bind(py)
                .getattr("evaluate")
                .and_then(|f| f.call1(args))
                .map_err(|e| PlantError::python(py, "evaluating the MuJoCo model", e))?;
            convert::evaluation(&result, nv, self.info.body_names.len())
        })
    }

    /// `opt.timestep = dt` (s); `dt` must be finite and positive.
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

    /// `opt.gravity = gravity` (m/s^2, world frame).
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

    /// The data at `(q, q')` with time 0: `mj_resetData` (which also clears `ctrl`, applied
    /// forces, warnings and solver state), `qpos = q`, `qvel = q'`, `mj_forward`.
    pub fn reset_state(&mut self, q: &[f64], qd: &[f64]) -> Result<(), PlantError> {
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
        })
    }

    /// Runs MuJoCo's `mj_step` `steps` times on the data as it stands, through the C entry
    /// point in one guarded loop, and nothing else: no ctrl, no wrench, no sensors, no checks.
    /// With `profiling_timer` the timer callback that `import mujoco` installs (`mjcb_time`)
    /// is put back and the loop runs attached to the interpreter; without it the timer is off,
    /// as for every direct step.
    pub fn run_bare_steps(
        &mut self,
        steps: usize,
        profiling_timer: bool,
    ) -> Result<(), PlantError> {
        let mut calls = self.direct_calls()?;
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
}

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

pub(super) fn check_len(
    what: &'static str,
    values: &[f64],
    expected: usize,
) -> Result<(), PlantError> {
    if values.len() == expected {
        Ok(())
    } else {
        Err(PlantError::Dimension {
            what,
            expected,
            got: values.len(),
        })
    }
}

fn joint_type(name: &str) -> Result<JointType, PlantError> {
    match name {
        "hinge" => Ok(JointType::Hinge),
        "slide" => Ok(JointType::Slide),
        "ball" => Ok(JointType::Ball),
        "free" => Ok(JointType::Free),
        other => Err(PlantError::Output {
            key: "joint_types".into(),
            detail: format!("unknown joint type '{other}'"),
        }),
    }
}

fn read_info(
    py: Python<'_>,
    adapter: &Bound<'_, PyModule>,
    model: &Bound<'_, PyAny>,
) -> Result<PlantInfo, PlantError> {
    let info = adapter
        .getattr("info")
        .and_then(|f| f.call1((model,)))
        .map_err(|e| PlantError::python(py, "reading the model's sizes and names", e))?;
    let body_names: Vec<String> = field(&info, "body_names")?;
    // Ids count the world as 0; indices into body_names are id - 1.
    let index = |id: i64, key: &str| -> Result<Option<usize>, PlantError> {
        match id {
            0 => Ok(None),
            id if id > 0 && (id as usize) <= body_names.len() => Ok(Some(id as usize - 1)),
            id => Err(PlantError::Output {
                key: key.to_owned(),
                detail: format!("body id {id} out of range"),
            }),
        }
    };
    let body_parents = field::<Vec<i64>>(&info, "body_parent_ids")?
        .into_iter()
        .map(|id| index(id, "body_parent_ids"))
        .collect::<Result<Vec<_>, _>>()?;
    let joint_bodies = field::<Vec<i64>>(&info, "joint_body_ids")?
        .into_iter()
        .map(|id| {
            index(id, "joint_body_ids")?.ok_or_else(|| PlantError::Output {
                key: "joint_body_ids".into(),
                detail: "a joint on the world body".into(),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let joint_types = field::<Vec<String>>(&info, "joint_types")?
        .iter()
        .map(|t| joint_type(t))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(PlantInfo {
        nq: field(&info, "nq")?,
        nv: field(&info, "nv")?,
        nu: field(&info, "nu")?,
        body_parents,
        joint_names: field(&info, "joint_names")?,
        joint_types,
        joint_bodies,
        site_names: field(&info, "site_names")?,
        timestep: field(&info, "timestep")?,
        gravity: convert::vector3(&info, "gravity")?,
        integrator: field(&info, "integrator")?,
        mujoco_version: field(&info, "mujoco_version")?,
        body_names,
    })
}

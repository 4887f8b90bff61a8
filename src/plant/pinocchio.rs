//! Pinocchio as an independent reference on the same URDF (`python/pinocchio_ref.py`).
//! Test-only packages: `python/setup.sh --test`.

use std::path::Path;
use std::sync::OnceLock;

use pyo3::prelude::*;

use super::model::check_len;
use super::{convert, python_env, Evaluation, JointType, PlantError, PlantInfo, ToolPoint};

const REFERENCE: &str = "pinocchio_ref";

/// Whether the venv starts and has Pinocchio (`import pinocchio_ref` succeeds). Cached.
pub fn pinocchio_available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE
        .get_or_init(|| python_env().is_ok() && Python::attach(|py| py.import(REFERENCE).is_ok()))
}

/// Whether Pinocchio builds a model from `urdf`: its number of dofs, or
/// [`PlantError::PinocchioRefused`] with urdfdom's reason.
pub fn pinocchio_loads(urdf: &Path) -> Result<usize, PlantError> {
    python_env()?;
    Python::attach(|py| {
        let reference = py.import(REFERENCE).map_err(|e| PlantError::ModuleImport {
            module: REFERENCE.into(),
            message: PlantError::python_message(py, &e),
            fix: "python/setup.sh --test".into(),
        })?;
        let nv = reference
            .getattr("check_loads")
            .and_then(|f| f.call1((urdf.to_string_lossy().into_owned(),)))
            .map_err(|e| match PlantError::refusal(py, &e) {
                Some(message) => PlantError::PinocchioRefused {
                    urdf: urdf.to_path_buf(),
                    message,
                },
                None => {
                    PlantError::python(py, format!("loading {} with Pinocchio", urdf.display()), e)
                }
            })?;
        nv.extract::<usize>()
            .map_err(|e| PlantError::python(py, "reading Pinocchio's nv".to_string(), e))
    })
}

/// Pinocchio's evaluation of `urdf` at MuJoCo's state, laid out like the MuJoCo plant
/// described by `layout` (the [`PlantInfo`] of `MujocoPlant::load_urdf(urdf)`): joints mapped
/// by name, one angle per joint, bodies (URDF links) in `layout.body_names` order, gravity
/// `layout.gravity`. Rigid-body dynamics only: compare with a plant reduced by
/// `MujocoPlant::make_rigid_body`.
///
/// Rotations may come back as the opposite quaternion of MuJoCo's: compare rotations, not
/// quaternion components.
#[allow(clippy::too_many_arguments)]
pub fn pinocchio_reference(
    urdf: &Path,
    layout: &PlantInfo,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    tool: &ToolPoint,
    force_world: [f64; 3],
    torque_world: [f64; 3],
) -> Result<Evaluation, PlantError> {
    for (joint, kind) in layout.joint_names.iter().zip(&layout.joint_types) {
        if !matches!(kind, JointType::Hinge | JointType::Slide) {
            return Err(PlantError::UnsupportedJoint {
                urdf: urdf.to_path_buf(),
                joint: joint.clone(),
                kind: format!("{kind:?}"),
            });
        }
    }
    check_len("q", q, layout.nq)?;
    check_len("qd", qd, layout.nv)?;
    check_len("qdd", qdd, layout.nv)?;
    python_env()?;
    Python::attach(|py| {
        let reference = py.import(REFERENCE).map_err(|e| PlantError::ModuleImport {
            module: REFERENCE.into(),
            message: PlantError::python_message(py, &e),
            fix: "python/setup.sh --test".into(),
        })?;
        let g = layout.gravity;
        let args = (
            urdf.to_string_lossy().into_owned(),
            layout.joint_names.clone(),
            q.to_vec(),
            qd.to_vec(),
            qdd.to_vec(),
            layout.body_names.clone(),
            tool.body_name.as_str(),
            tool.point_in_body,
            force_world,
            torque_world,
            [g.x, g.y, g.z],
        );
        let result = reference
            .getattr("evaluate_urdf")
            .and_then(|f| f.call1(args))
            .map_err(|e| match PlantError::refusal(py, &e) {
                Some(message) => PlantError::PinocchioRefused {
                    urdf: urdf.to_path_buf(),
                    message,
                },
                None => PlantError::python(
                    py,
                    format!("evaluating {} with Pinocchio", urdf.display()),
                    e,
                ),
            })?;
        convert::evaluation(&result, layout.nv, layout.body_names.len())
    })
}

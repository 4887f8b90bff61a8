//! The independent references of the cross-check: MuJoCo (the plant) and Pinocchio, both
//! through [`crate::plant`], their results mapped into our dof order by joint name.

use super::sampling::Sample;
use crate::model::RobotModel;
use crate::plant::{pinocchio_reference, Evaluation, MujocoPlant, PlantInfo, ToolPoint};
use nalgebra::{DMatrix, Isometry3};
use std::collections::HashMap;
use std::path::PathBuf;

/// A reference's evaluation of one sample, in our dof order; bodies in the reference's
/// order (look them up with [`Reference::body_index`]).
pub struct ReferenceSample {
    pub body_poses: Vec<Isometry3<f64>>,
    pub tool_pose: Isometry3<f64>,
    pub jacobian: DMatrix<f64>,
    pub mass_matrix: DMatrix<f64>,
    pub bias: Vec<f64>,
    pub gravity: Vec<f64>,
    pub coriolis: Vec<f64>,
    pub inverse: Vec<f64>,
    pub inverse_with_wrench: Vec<f64>,
}

pub trait Reference {
    fn name(&self) -> &str;
    /// Index of a body (URDF link) of ours in the reference's body list, by name.
    fn body_index(&self, name: &str) -> Option<usize>;
    fn evaluate(&mut self, sample: &Sample) -> Result<ReferenceSample, crate::Error>;
}

/// How the reference's joints and bodies line up with ours.
struct Layout {
    /// `dof_in_reference[k]`: the reference's dof index of our dof k.
    dof_in_reference: Vec<usize>,
    bodies: HashMap<String, usize>,
    tool: ToolPoint,
    /// Pose of the tool frame E in the tool body (the MJCF site pose; identity for a URDF
    /// link).
    body_from_tool: Isometry3<f64>,
    tool_body: usize,
}

impl Layout {
    fn new(
        model: &RobotModel,
        info: &PlantInfo,
        tool: ToolPoint,
        body_from_tool: Isometry3<f64>,
        reference: &str,
    ) -> Result<Self, crate::Error> {
        if info.nq != info.nv || info.nv != model.dof_count() {
            return Err(crate::Error::CheckFailed(format!(
                "{reference} has nq = {}, nv = {} but our model has {} degrees of freedom: the files describe different robots",
                info.nq,
                info.nv,
                model.dof_count()
            )));
        }
        let dof_in_reference = model
            .dof_joint_names()
            .iter()
            .map(|name| {
                info.joint_names.iter().position(|j| j == name).ok_or_else(|| {
                    crate::Error::CheckFailed(format!(
                        "joint '{name}' of our model is not a joint of {reference} (its joints: {})",
                        info.joint_names.join(", ")
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let bodies: HashMap<String, usize> = info
            .body_names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.clone(), i))
            .collect();
        let tool_body = *bodies.get(&tool.body_name).ok_or_else(|| {
            crate::Error::CheckFailed(format!(
                "tool body '{}' is not a body of {reference}",
                tool.body_name
            ))
        })?;
        Ok(Self {
            dof_in_reference,
            bodies,
            tool,
            body_from_tool,
            tool_body,
        })
    }

    fn to_reference_order(&self, ours: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; ours.len()];
        for (k, &r) in self.dof_in_reference.iter().enumerate() {
            out[r] = ours[k];
        }
        out
    }

    fn to_our_order(&self, theirs: &[f64]) -> Vec<f64> {
        self.dof_in_reference.iter().map(|&r| theirs[r]).collect()
    }

    fn sample(&self, e: Evaluation) -> ReferenceSample {
        let n = self.dof_in_reference.len();
        let map = &self.dof_in_reference;
        let mass_matrix = DMatrix::from_fn(n, n, |a, b| e.mass_matrix[(map[a], map[b])]);
        let jacobian = DMatrix::from_fn(6, n, |row, k| e.jacobian[(row, map[k])]);
        let bias = self.to_our_order(e.bias.as_slice());
        let gravity = self.to_our_order(e.gravity.as_slice());
        let coriolis = bias.iter().zip(&gravity).map(|(b, g)| b - g).collect();
        let inverse = self.to_our_order(e.qfrc_inverse.as_slice());
        let wrench = self.to_our_order(e.wrench_qfrc.as_slice());
        // U = qfrc_inverse - J^T W: the motors must also balance the wrench on the tool.
        let inverse_with_wrench = inverse.iter().zip(&wrench).map(|(u, w)| u - w).collect();
        ReferenceSample {
            tool_pose: e.world_from_body[self.tool_body] * self.body_from_tool,
            body_poses: e.world_from_body,
            jacobian,
            mass_matrix,
            bias,
            gravity,
            coriolis,
            inverse,
            inverse_with_wrench,
        }
    }
}

/// MuJoCo on a model reduced to rigid-body dynamics (no damping, friction, armature or
/// joint limits: `mj_inverse` would add them).
pub struct MujocoReference {
    plant: MujocoPlant,
    layout: Layout,
}

impl MujocoReference {
    /// `tool_site`: the MJCF site at frame E; `None` for a URDF, where E is the tool link's
    /// origin.
    pub fn new(
        model: &RobotModel,
        mut plant: MujocoPlant,
        tool_site: Option<&str>,
    ) -> Result<Self, crate::Error> {
        plant.make_rigid_body()?;
        let (tool, body_from_tool) = match tool_site {
            Some(site) => {
                let frame = plant.site_frame(site)?;
                (frame.tool_point(), frame.body_from_site)
            }
            None => (
                ToolPoint {
                    body_name: model.bodies[model.tool().body].name.clone(),
                    point_in_body: model.tool().body_from_frame.translation.vector.into(),
                },
                model.tool().body_from_frame,
            ),
        };
        let layout = Layout::new(model, plant.info(), tool, body_from_tool, "MuJoCo")?;
        let gravity = plant.info().gravity;
        if (gravity - model.gravity).norm() > 0.0 {
            return Err(crate::Error::CheckFailed(format!(
                "MuJoCo's gravity {:?} differs from the model's {:?}",
                gravity.as_slice(),
                model.gravity.as_slice()
            )));
        }
        Ok(Self { plant, layout })
    }

    pub fn info(&self) -> &PlantInfo {
        self.plant.info()
    }
}

impl Reference for MujocoReference {
    fn name(&self) -> &str {
        "mujoco"
    }

    fn body_index(&self, name: &str) -> Option<usize> {
        self.layout.bodies.get(name).copied()
    }

    fn evaluate(&mut self, sample: &Sample) -> Result<ReferenceSample, crate::Error> {
        let l = &self.layout;
        let e = self.plant.evaluate(
            &l.to_reference_order(&sample.q),
            &l.to_reference_order(&sample.qd),
            &l.to_reference_order(&sample.qdd),
            &l.tool,
            sample.tool_force,
            sample.tool_moment,
        )?;
        Ok(l.sample(e))
    }
}

/// Pinocchio on a URDF, laid out like MuJoCo's import of the same file.
pub struct PinocchioReference {
    urdf: PathBuf,
    info: PlantInfo,
    layout: Layout,
}

impl PinocchioReference {
    /// `urdf_layout`: the [`PlantInfo`] of `MujocoPlant::load_urdf(urdf)` (names and order).
    pub fn new(
        model: &RobotModel,
        urdf: PathBuf,
        urdf_layout: PlantInfo,
    ) -> Result<Self, crate::Error> {
        let tool = model.tool();
        let tool_body = &model.bodies[tool.body].name;
        let point = ToolPoint {
            body_name: tool_body.clone(),
            point_in_body: tool.body_from_frame.translation.vector.into(),
        };
        let layout = Layout::new(
            model,
            &urdf_layout,
            point,
            tool.body_from_frame,
            "Pinocchio",
        )?;
        Ok(Self {
            urdf,
            info: urdf_layout,
            layout,
        })
    }
}

impl Reference for PinocchioReference {
    fn name(&self) -> &str {
        "pinocchio"
    }

    fn body_index(&self, name: &str) -> Option<usize> {
        self.layout.bodies.get(name).copied()
    }

    fn evaluate(&mut self, sample: &Sample) -> Result<ReferenceSample, crate::Error> {
        let l = &self.layout;
        let e = pinocchio_reference(
            &self.urdf,
            &self.info,
            &l.to_reference_order(&sample.q),
            &l.to_reference_order(&sample.qd),
            &l.to_reference_order(&sample.qdd),
            &l.tool,
            sample.tool_force,
            sample.tool_moment,
        )?;
        Ok(l.sample(e))
    }
}

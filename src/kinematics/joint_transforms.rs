//! Each body's pose relative to its parent at one configuration, the form the body-frame
//! recursive algorithms ([`crate::dynamics::rnea()`]) work in, and composed from it the
//! world pose of every body as rotation matrix and origin (what the tool Jacobian needs).
//!
//! `parent_from_body[i] = parent_from_joint[i] * joint_motion(q_i)`,
//! `world_from_body[i] = world_from_body[parent] * parent_from_body[i]`: one sine and cosine
//! per joint and matrix products. [`super::forward_kinematics`] gives the same world poses
//! as isometries (quaternions) for the rest of the crate.

use crate::model::{JointKind, RobotModel};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Preallocated workspace: the constant joint frames of a model (as matrices, converted once)
/// and the relative poses at the configuration last filled.
#[derive(Clone, Debug)]
pub struct JointTransforms {
    /// `parent_R_joint` of every body.
    joint_rotation: Vec<Matrix3<f64>>,
    /// `parent_R_body` at the configuration filled: the columns are the body's axes in the
    /// parent's (or the world's) axes.
    pub rotation: Vec<Matrix3<f64>>,
    /// The body origin in the parent's coordinates, m.
    pub translation: Vec<Vector3<f64>>,
    /// `world_R_body` at the configuration filled.
    pub world_rotation: Vec<Matrix3<f64>>,
    /// The body origin in world coordinates, m.
    pub world_origin: Vec<Vector3<f64>>,
}

impl JointTransforms {
    pub fn new(model: &RobotModel) -> Self {
        let joint_rotation: Vec<Matrix3<f64>> = model
            .bodies
            .iter()
            .map(|body| {
                body.parent_from_joint
                    .rotation
                    .to_rotation_matrix()
                    .into_inner()
            })
            .collect();
        let translation = model
            .bodies
            .iter()
            .map(|body| body.parent_from_joint.translation.vector)
            .collect();
        let bodies = model.bodies.len();
        Self {
            rotation: joint_rotation.clone(),
            joint_rotation,
            translation,
            world_rotation: vec![Matrix3::identity(); bodies],
            world_origin: vec![Vector3::zeros(); bodies],
        }
    }

    /// Fills the relative and world poses at `q` (length `model.dof_count()`). The
    /// workspace must have been made for `model`.
    pub fn fill(&mut self, model: &RobotModel, q: &[f64]) {
        debug_assert_eq!(q.len(), model.dof_count());
        debug_assert_eq!(self.rotation.len(), model.bodies.len());
        for (i, body) in model.bodies.iter().enumerate() {
            let fixed = &self.joint_rotation[i];
            let position = body.dof.map_or(0.0, |dof| q[dof]);
            match &body.joint.kind {
                JointKind::Revolute { axis, .. } => {
                    self.rotation[i] = if axis.into_inner() == Vector3::z() {
                        // The DH case: R_joint * Rz(q) turns the first two columns only.
                        let (s, c) = position.sin_cos();
                        let (x, y) = (fixed.column(0), fixed.column(1));
                        let mut rotation = *fixed;
                        rotation.set_column(0, &(x * c + y * s));
                        rotation.set_column(1, &(y * c - x * s));
                        rotation
                    } else {
                        fixed * Rotation3::from_axis_angle(axis, position).into_inner()
                    };
                }
                JointKind::Prismatic { axis, .. } => {
                    self.translation[i] = body.parent_from_joint.translation.vector
                        + fixed * (axis.into_inner() * position);
                }
                JointKind::Fixed => {}
            }
            // Parents come first, so theirs are already in place.
            (self.world_rotation[i], self.world_origin[i]) = match body.parent {
                Some(p) => (
                    self.world_rotation[p] * self.rotation[i],
                    self.world_origin[p] + self.world_rotation[p] * self.translation[i],
                ),
                None => (self.rotation[i], self.translation[i]),
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{
        forward_kinematics, frame_jacobian, frame_jacobian_from_transforms, Kinematics,
    };
    use crate::model::robot_file;
    use nalgebra::DMatrix;
    use std::path::Path;

    #[test]
    fn relative_poses_compose_to_the_forward_kinematics() {
        let root = Path::new(env!("MILLSIM_SOURCE_DIR"));
        let model = robot_file::load(&root.join("models/table1_robot.toml"))
            .unwrap()
            .robot;
        let q = [0.3, -1.1, 0.7, 2.0, -0.4, 1.3];
        let mut transforms = JointTransforms::new(&model);
        transforms.fill(&model, &q);
        let mut kinematics = Kinematics::new(&model);
        forward_kinematics(&model, &q, &mut kinematics);
        let mut rotation = Matrix3::identity();
        let mut origin = Vector3::zeros();
        for (i, pose) in kinematics.world_from_body.iter().enumerate() {
            // A chain: each body's parent is the one before.
            origin += rotation * transforms.translation[i];
            rotation *= transforms.rotation[i];
            let expected = pose.rotation.to_rotation_matrix().into_inner();
            // Products of six rotations and offsets of ~1 m: rounding ~1e-15; 1e-14 leaves
            // room and catches any wrong sign or axis (errors of order 1).
            assert!((rotation - expected).amax() < 1e-14, "body {i}");
            assert!(
                (origin - pose.translation.vector).amax() < 1e-14,
                "body {i}"
            );
            assert!((transforms.world_rotation[i] - expected).amax() < 1e-14);
            assert!((transforms.world_origin[i] - pose.translation.vector).amax() < 1e-14);
        }
        // The tool Jacobian from either: columns of O(1) m and 1, the same rounding bound.
        let tool = model.tool();
        let expected = frame_jacobian(&model, &kinematics, tool);
        let mut jacobian = DMatrix::zeros(6, 6);
        frame_jacobian_from_transforms(&model, &transforms, tool, &mut jacobian);
        assert!((jacobian - &expected).amax() < 1e-14, "{expected}");
    }
}

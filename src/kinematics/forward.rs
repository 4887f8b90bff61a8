//! Forward kinematics: `world_from_body[i] = world_from_body[parent] * parent_from_joint *
//! joint_motion(q_i)`, one pass from the root outwards.

use super::Kinematics;
use crate::model::{Frame, JointKind, RobotModel};
use crate::spatial::{stack, Motion};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Fills `kinematics` with the pose and joint axis of every body at configuration `q`
/// (length `model.dof_count()`).
pub fn forward_kinematics(model: &RobotModel, q: &[f64], kinematics: &mut Kinematics) {
    debug_assert_eq!(q.len(), model.dof_count());
    for (i, body) in model.bodies.iter().enumerate() {
        let world_from_parent = match body.parent {
            Some(parent) => kinematics.world_from_body[parent],
            None => Isometry3::identity(),
        };
        let world_from_joint = world_from_parent * body.parent_from_joint;
        let position = body.dof.map_or(0.0, |dof| q[dof]);
        let (joint_motion, axis) = match &body.joint.kind {
            JointKind::Revolute { axis, .. } => (
                Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(axis, position),
                ),
                Some(axis),
            ),
            JointKind::Prismatic { axis, .. } => (
                Isometry3::from_parts(
                    Translation3::from(axis.into_inner() * position),
                    UnitQuaternion::identity(),
                ),
                Some(axis),
            ),
            JointKind::Fixed => (Isometry3::identity(), None),
        };
        let world_from_body = world_from_joint * joint_motion;
        kinematics.world_from_body[i] = world_from_body;
        // The joint axis is fixed in both the joint frame and the body frame, and passes
        // through the body origin.
        kinematics.joint_motion_axis[i] = match (&body.joint.kind, axis) {
            (JointKind::Revolute { .. }, Some(axis)) => {
                let u = world_from_body.rotation * axis.into_inner();
                let p = world_from_body.translation.vector;
                stack(&u, &p.cross(&u))
            }
            (JointKind::Prismatic { .. }, Some(axis)) => stack(
                &Vector3::zeros(),
                &(world_from_body.rotation * axis.into_inner()),
            ),
            _ => Motion::zeros(),
        };
    }
}

/// World pose of a named frame, from a filled workspace.
pub fn frame_pose(kinematics: &Kinematics, frame: &Frame) -> Isometry3<f64> {
    kinematics.world_from_body[frame.body] * frame.body_from_frame
}

/// Dof indices that move `body`, from the body up to the root.
pub fn supporting_dofs(
    model: &RobotModel,
    body: usize,
) -> impl Iterator<Item = (usize, usize)> + '_ {
    std::iter::successors(Some(body), move |&b| model.bodies[b].parent)
        .filter_map(move |b| model.bodies[b].dof.map(|dof| (b, dof)))
}

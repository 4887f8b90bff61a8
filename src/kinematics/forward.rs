//! Forward kinematics: `world_from_body[i] = world_from_body[parent] * parent_from_joint *
//! joint_motion(q_i)`, one pass from the root outwards.

use super::Kinematics;
use crate::model::{Frame, JointKind, RobotModel};
use crate::spatial::{stack, Motion};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Fills `kinematics` with the pose and joint axis of every body at configuration `q`
/// (length `model.dof_count()`).
pub fn forward_kinematics(model: &RobotModel, q: &[f64], kinematics: &mut Kinematics) {
    debug_assert_eq!(q.len(), model.dof_count());
    kinematics.touch();
    let poses = &mut kinematics.world_from_body;
    let axes = &mut kinematics.joint_motion_axis;
    for (i, body) in model.bodies.iter().enumerate() {
        // world_T_joint = world_T_parent * parent_T_joint.
        let world_from_joint = match body.parent {
            Some(parent) => poses[parent] * body.parent_from_joint,
            None => body.parent_from_joint,
        };
        let position = body.dof.map_or(0.0, |dof| q[dof]);
        // The joint motion, and the joint axis as a motion vector about the world origin (the
        // axis is fixed in both the joint frame and the body frame and passes through the body
        // origin). The same operations as `world_T_joint * joint_motion(q)`, less the work on
        // zeros, so the results are bitwise those of the plain product.
        let (world_from_body, axis) = match &body.joint.kind {
            JointKind::Revolute { axis, .. } => {
                let r = world_from_joint.rotation;
                let rotation = if axis.into_inner() == Vector3::z() {
                    // The DH case: r * (cos(q/2), 0, 0, sin(q/2)) written out. The general
                    // product only adds zero terms to these, so the bits are the same.
                    let (s, c) = (0.5 * position).sin_cos();
                    let (w, x, y, z) = (r.w, r.i, r.j, r.k);
                    UnitQuaternion::new_unchecked(Quaternion::new(
                        w * c - z * s,
                        x * c + y * s,
                        y * c - x * s,
                        z * c + w * s,
                    ))
                } else {
                    r * UnitQuaternion::from_axis_angle(axis, position)
                };
                // A pure rotation: the body origin is the joint frame's (the general isometry
                // product would rotate a zero translation).
                let pose = Isometry3::from_parts(world_from_joint.translation, rotation);
                let u = rotation * axis.into_inner();
                let origin = world_from_joint.translation.vector;
                (pose, stack(&u, &origin.cross(&u)))
            }
            JointKind::Prismatic { axis, .. } => {
                let r = world_from_joint.rotation;
                let pose = Isometry3::from_parts(
                    Translation3::from(
                        world_from_joint.translation.vector + r * (axis.into_inner() * position),
                    ),
                    r,
                );
                (pose, stack(&Vector3::zeros(), &(r * axis.into_inner())))
            }
            JointKind::Fixed => (world_from_joint, Motion::zeros()),
        };
        poses[i] = world_from_body;
        axes[i] = axis;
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

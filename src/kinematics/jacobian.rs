//! Geometric Jacobian of a point frame and the drift term `J'(q, q') q'`.
//!
//! Rows are `[linear velocity of the frame origin; angular velocity]`, world axes (the layout
//! of MuJoCo's `jacp`/`jacr` stacked, and of Pinocchio's LOCAL_WORLD_ALIGNED): the twist
//! of frame F is `[v_F; omega] = J(q) q'`.

use super::forward::supporting_dofs;
use super::{frame_pose, JointTransforms, Kinematics};
use crate::model::{Frame, JointKind, RobotModel};
use crate::spatial::{angular, linear_at_point, stack, Motion};
use nalgebra::{DMatrix, Vector6};

/// The 6 x n Jacobian of `frame` at a filled workspace.
pub fn frame_jacobian(model: &RobotModel, kinematics: &Kinematics, frame: &Frame) -> DMatrix<f64> {
    let mut jacobian = DMatrix::zeros(6, model.dof_count());
    frame_jacobian_into(model, kinematics, frame, &mut jacobian);
    jacobian
}

/// [`frame_jacobian`] into a preallocated 6 x n matrix (no allocation).
pub fn frame_jacobian_into(
    model: &RobotModel,
    kinematics: &Kinematics,
    frame: &Frame,
    jacobian: &mut DMatrix<f64>,
) {
    debug_assert_eq!(jacobian.nrows(), 6);
    let point = frame_pose(kinematics, frame).translation.vector;
    // Column-major storage: column `dof` is entries 6 dof .. 6 dof + 6.
    let entries = jacobian.as_mut_slice();
    entries.fill(0.0);
    for (body, dof) in supporting_dofs(model, frame.body) {
        let axis = &kinematics.joint_motion_axis[body];
        let linear = linear_at_point(axis, &point);
        if let Some(column) = entries.get_mut(6 * dof..6 * dof + 6) {
            column[..3].copy_from_slice(linear.as_slice());
            column[3..].copy_from_slice(&[axis[0], axis[1], axis[2]]);
        }
    }
}

/// [`frame_jacobian_into`] from filled joint transforms (their world poses) instead of a
/// forward-kinematics workspace: the controllers' path, which needs the transforms for RNEA
/// anyway.
pub fn frame_jacobian_from_transforms(
    model: &RobotModel,
    transforms: &JointTransforms,
    frame: &Frame,
    jacobian: &mut DMatrix<f64>,
) {
    debug_assert_eq!(jacobian.nrows(), 6);
    let point = transforms.world_origin[frame.body]
        + transforms.world_rotation[frame.body] * frame.body_from_frame.translation.vector;
    let entries = jacobian.as_mut_slice();
    entries.fill(0.0);
    for (body, dof) in supporting_dofs(model, frame.body) {
        let Some(column) = entries.get_mut(6 * dof..6 * dof + 6) else {
            continue;
        };
        let rotation = &transforms.world_rotation[body];
        match &model.bodies[body].joint.kind {
            JointKind::Revolute { axis, .. } => {
                // The joint axis passes through the body origin: v = u x (p - o).
                let u = rotation * axis.into_inner();
                let linear = u.cross(&(point - transforms.world_origin[body]));
                column[..3].copy_from_slice(linear.as_slice());
                column[3..].copy_from_slice(u.as_slice());
            }
            JointKind::Prismatic { axis, .. } => {
                column[..3].copy_from_slice((rotation * axis.into_inner()).as_slice());
            }
            JointKind::Fixed => {}
        }
    }
}

/// `J'(q, q') q'` of `frame`: the classical acceleration `[a_F; alpha]` of the frame origin
/// when q'' = 0 and gravity is off. `velocities` and `accelerations` are body motions from
/// [`super::body_motions`] with `qdd = 0` and zero root acceleration.
///
/// The spatial acceleration `[alpha; a_o]` is not the classical one: the origin point's
/// classical acceleration is `a_o + alpha x p + omega x v_p` (Featherstone §2.11).
pub fn frame_jacobian_dot_times_qd(
    kinematics: &Kinematics,
    frame: &Frame,
    velocities: &[Motion],
    accelerations: &[Motion],
) -> Vector6<f64> {
    let point = frame_pose(kinematics, frame).translation.vector;
    let v = &velocities[frame.body];
    let a = &accelerations[frame.body];
    let v_point = linear_at_point(v, &point);
    let classical = linear_at_point(a, &point) + angular(v).cross(&v_point);
    stack(&classical, &angular(a))
}

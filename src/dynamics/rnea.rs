//! Recursive Newton–Euler inverse dynamics (Featherstone, RBDA §5.3, in world coordinates).

use super::Dynamics;
use crate::kinematics::{body_motions, forward_kinematics};
use crate::model::RobotModel;
use crate::spatial::{cross_force, stack, Motion, Wrench};
use nalgebra::Vector3;

/// What [`rnea`] includes besides `M q''` and the velocity terms.
#[derive(Clone, Copy, Debug)]
pub struct RneaTerms<'a> {
    /// Gravitational acceleration of the world (m/s^2), or zero.
    pub gravity: Vector3<f64>,
    /// External wrench acting on the robot at the tool frame E (see the module docs).
    pub tool_wrench: Option<&'a Wrench>,
}

/// `U = M(q) q'' + psi(q, q') + G(q) - J_E^T W_E`, written to `data.tau` and returned.
/// Gravity is the model's; `tool_wrench` is `W_E` (on the robot, at E, world axes).
pub fn rnea<'d>(
    model: &RobotModel,
    data: &'d mut Dynamics,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    tool_wrench: Option<&Wrench>,
) -> &'d [f64] {
    let terms = RneaTerms {
        gravity: model.gravity,
        tool_wrench,
    };
    forward_kinematics(model, q, &mut data.kinematics);
    rnea_at_kinematics(model, data, qd, qdd, &terms);
    data.tau.as_slice()
}

/// RNEA on a workspace whose kinematics are already filled for the wanted q.
pub fn rnea_at_kinematics(
    model: &RobotModel,
    data: &mut Dynamics,
    qd: &[f64],
    qdd: &[f64],
    terms: &RneaTerms,
) {
    // Forward pass: body velocities and accelerations; gravity enters as an upward
    // acceleration of the world, so every body feels it through its inertia.
    let root_acceleration = stack(&Vector3::zeros(), &(-terms.gravity));
    body_motions(
        model,
        &data.kinematics,
        qd,
        qdd,
        &root_acceleration,
        &mut data.velocities,
        &mut data.accelerations,
    );
    // Net force on each body: f_i = I_i a_i + v_i x* I_i v_i, minus external forces.
    data.body_inertias(model);
    for i in 0..model.bodies.len() {
        let inertia = &data.body_inertias[i];
        let v: &Motion = &data.velocities[i];
        data.joint_forces[i] =
            inertia.apply(&data.accelerations[i]) + cross_force(v, &inertia.apply(v));
    }
    if let Some(wrench) = terms.tool_wrench {
        let tool = model.tool();
        let point = (data.kinematics.world_from_body[tool.body] * tool.body_from_frame)
            .translation
            .vector;
        data.joint_forces[tool.body] -= wrench.at_origin(&point);
    }
    // Backward pass: accumulate each subtree's force into its parent, and project onto the
    // joint axis: tau_i = S_i^T f_i.
    for i in (0..model.bodies.len()).rev() {
        let body = &model.bodies[i];
        if let Some(dof) = body.dof {
            data.tau[dof] = data.kinematics.joint_motion_axis[i].dot(&data.joint_forces[i]);
        }
        if let Some(parent) = body.parent {
            let child = data.joint_forces[i];
            data.joint_forces[parent] += child;
        }
    }
}

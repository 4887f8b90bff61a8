//! Recursive Newton–Euler inverse dynamics in body coordinates (Luh, Walker and Paul 1980;
//! Craig, *Introduction to Robotics*, §6.5), on any kinematic tree.
//!
//! Each body's quantities live in its own frame, where its inertia is constant: no inertia
//! is turned into other axes (the world-frame form spends most of its time there), and a
//! joint step costs two rotations of 3-vectors. Outward, body by body:
//!
//! - `w_i = R^T w_p + s q'`, `w'_i = R^T w'_p + (R^T w_p) x s q' + s q''` (revolute, axis s),
//! - `a_i = R^T (a_p + w'_p x p + w_p x (w_p x p))` (+ `2 w_i x s q' + s q''`, prismatic),
//! - `F_i = m (a_i + w'_i x c + w_i x (w_i x c))`, `N_i = I_c w'_i + w_i x I_c w_i + c x F_i`,
//!
//! with `R`, `p` the body's rotation and origin in its parent's frame, `c` its centre of
//! mass; gravity enters as an upward acceleration of the world, `a_world = -g`. Inward:
//! `f_p += R f_i`, `n_p += R n_i + p x R f_i`, and `tau_i = s . n_i` (revolute) or `s . f_i`.

use super::Dynamics;
use crate::model::{JointKind, RobotModel};
use crate::spatial::Wrench;
use nalgebra::Vector3;

/// What [`rnea`] includes besides `M q''` and the velocity terms.
#[derive(Clone, Copy, Debug)]
pub struct RneaTerms<'a> {
    /// Gravitational acceleration of the world (m/s^2), or zero.
    pub gravity: Vector3<f64>,
    /// External wrench acting on the robot at the tool frame E (see the module docs).
    pub tool_wrench: Option<&'a Wrench>,
}

/// A joint's motion subspace in its body's frame, as RNEA uses it (the DH case, a hinge about
/// z, written out).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointMotion {
    RevoluteZ,
    Revolute(Vector3<f64>),
    Prismatic(Vector3<f64>),
    Fixed,
}

impl JointMotion {
    pub fn of(kind: &JointKind) -> Self {
        match kind {
            JointKind::Revolute { axis, .. } if axis.into_inner() == Vector3::z() => {
                Self::RevoluteZ
            }
            JointKind::Revolute { axis, .. } => Self::Revolute(axis.into_inner()),
            JointKind::Prismatic { axis, .. } => Self::Prismatic(axis.into_inner()),
            JointKind::Fixed => Self::Fixed,
        }
    }
}

/// One body's motion and the force its joint transmits, in the body's own frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct BodyState {
    /// Angular velocity, rad/s.
    pub angular_velocity: Vector3<f64>,
    /// Angular acceleration, rad/s^2.
    pub angular_acceleration: Vector3<f64>,
    /// Linear acceleration of the body origin (gravity included as `-g`), m/s^2.
    pub linear_acceleration: Vector3<f64>,
    /// Force the parent exerts on the body through the joint, N.
    pub force: Vector3<f64>,
    /// Its moment about the body origin, N*m.
    pub moment: Vector3<f64>,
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
    data.joint_transforms.fill(model, q);
    rnea_at_transforms(model, data, qd, qdd, &terms);
    data.tau.as_slice()
}

/// RNEA on a workspace whose joint transforms (`data.joint_transforms`) are already filled
/// for the wanted q.
pub fn rnea_at_transforms(
    model: &RobotModel,
    data: &mut Dynamics,
    qd: &[f64],
    qdd: &[f64],
    terms: &RneaTerms,
) {
    let transforms = &data.joint_transforms;
    let states = &mut data.body_states;
    for (i, body) in model.bodies.iter().enumerate() {
        let (rotation, offset) = (&transforms.rotation[i], &transforms.translation[i]);
        // The parent's motion carried to this origin, then into this body's axes (the world
        // is at rest, accelerating upward at -g).
        let (mut w, mut dw, mut a) = match body.parent {
            Some(p) => {
                let parent = &states[p];
                let (w_p, dw_p) = (&parent.angular_velocity, &parent.angular_acceleration);
                let a_origin =
                    parent.linear_acceleration + dw_p.cross(offset) + w_p.cross(&w_p.cross(offset));
                (
                    rotation.tr_mul(w_p),
                    rotation.tr_mul(dw_p),
                    rotation.tr_mul(&a_origin),
                )
            }
            None => (
                Vector3::zeros(),
                Vector3::zeros(),
                rotation.tr_mul(&-terms.gravity),
            ),
        };
        if let Some(dof) = body.dof {
            let (rate, accel) = (qd[dof], qdd[dof]);
            match data.joint_motions[i] {
                JointMotion::RevoluteZ => {
                    // w x (0, 0, q') and (0, 0, q'') written out.
                    dw.x += w.y * rate;
                    dw.y -= w.x * rate;
                    dw.z += accel;
                    w.z += rate;
                }
                JointMotion::Revolute(axis) => {
                    let rate = axis * rate;
                    dw += w.cross(&rate) + axis * accel;
                    w += rate;
                }
                JointMotion::Prismatic(axis) => {
                    let rate = axis * rate;
                    a += 2.0 * w.cross(&rate) + axis * accel;
                }
                JointMotion::Fixed => {}
            }
        }
        let inertia = &body.inertia;
        let c = &inertia.com;
        let force = inertia.mass * (a + dw.cross(c) + w.cross(&w.cross(c)));
        let spin = inertia.inertia_about_com * w;
        let moment = inertia.inertia_about_com * dw + w.cross(&spin) + c.cross(&force);
        states[i] = BodyState {
            angular_velocity: w,
            angular_acceleration: dw,
            linear_acceleration: a,
            force,
            moment,
        };
    }
    if let Some(wrench) = terms.tool_wrench {
        // The wrench acts on the robot: the joints need that much less.
        let tool = model.tool();
        let body_from_world = transforms.world_rotation[tool.body].transpose();
        let force = body_from_world * wrench.force;
        let moment =
            body_from_world * wrench.moment + tool.body_from_frame.translation.vector.cross(&force);
        states[tool.body].force -= force;
        states[tool.body].moment -= moment;
    }
    for (i, body) in model.bodies.iter().enumerate().rev() {
        let (force, moment) = (states[i].force, states[i].moment);
        if let Some(dof) = body.dof {
            data.tau[dof] = match data.joint_motions[i] {
                JointMotion::RevoluteZ => moment.z,
                JointMotion::Revolute(axis) => axis.dot(&moment),
                JointMotion::Prismatic(axis) => axis.dot(&force),
                JointMotion::Fixed => 0.0,
            };
        }
        if let Some(parent) = body.parent {
            let rotation = &transforms.rotation[i];
            let force = rotation * force;
            let moment = rotation * moment + transforms.translation[i].cross(&force);
            states[parent].force += force;
            states[parent].moment += moment;
        }
    }
}

//! The velocity and gravity terms of eq. (1), each from RNEA with the other terms off:
//! `psi(q, q') = RNEA(q, q', 0)` with gravity off, `G(q) = RNEA(q, 0, 0)` with gravity on.

use super::rnea::{rnea_at_transforms, RneaTerms};
use super::Dynamics;
use crate::model::RobotModel;
use nalgebra::Vector3;

/// `psi(q, q')`: Coriolis and centrifugal generalized forces, written to `data.tau`.
pub fn bias_forces<'d>(
    model: &RobotModel,
    data: &'d mut Dynamics,
    q: &[f64],
    qd: &[f64],
) -> &'d [f64] {
    data.joint_transforms.fill(model, q);
    let zeros = std::mem::take(&mut data.zeros);
    let terms = RneaTerms {
        gravity: Vector3::zeros(),
        tool_wrench: None,
    };
    rnea_at_transforms(model, data, qd, &zeros, &terms);
    data.zeros = zeros;
    data.tau.as_slice()
}

/// `G(q)`: gravity generalized forces, written to `data.tau`.
pub fn gravity_forces<'d>(model: &RobotModel, data: &'d mut Dynamics, q: &[f64]) -> &'d [f64] {
    data.joint_transforms.fill(model, q);
    let zeros = std::mem::take(&mut data.zeros);
    let terms = RneaTerms {
        gravity: model.gravity,
        tool_wrench: None,
    };
    rnea_at_transforms(model, data, &zeros, &zeros, &terms);
    data.zeros = zeros;
    data.tau.as_slice()
}

//! Spatial velocities and accelerations of every body (the forward pass of RNEA):
//!
//! `v_i = v_parent + S_i q'_i`,
//! `a_i = a_parent + S_i q''_i + v_i x S_i q'_i`  (world-frame Plücker vectors, where
//! `S'_i = v_i x S_i` because S_i is fixed in body i).

use super::Kinematics;
use crate::model::RobotModel;
use crate::spatial::{cross_motion, Motion};

/// Fills `velocities[i]` and `accelerations[i]` for every body. `root_acceleration` is the
/// spatial acceleration of the world: `[0; -g]` to include gravity (the Luh–Walker–Paul
/// trick), zero otherwise.
pub fn body_motions(
    model: &RobotModel,
    kinematics: &Kinematics,
    qd: &[f64],
    qdd: &[f64],
    root_acceleration: &Motion,
    velocities: &mut [Motion],
    accelerations: &mut [Motion],
) {
    for (i, body) in model.bodies.iter().enumerate() {
        let (v_parent, a_parent) = match body.parent {
            Some(parent) => (velocities[parent], accelerations[parent]),
            None => (Motion::zeros(), *root_acceleration),
        };
        match body.dof {
            Some(dof) => {
                let axis = &kinematics.joint_motion_axis[i];
                let joint_velocity = axis * qd[dof];
                let v = v_parent + joint_velocity;
                velocities[i] = v;
                accelerations[i] = a_parent + axis * qdd[dof] + cross_motion(&v, &joint_velocity);
            }
            None => {
                velocities[i] = v_parent;
                accelerations[i] = a_parent;
            }
        }
    }
}

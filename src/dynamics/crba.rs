//! Mass matrix by the composite-rigid-body algorithm (Featherstone, RBDA §6.2), in world
//! coordinates: with every quantity about the world origin, the composite inertia of a
//! subtree is a plain sum and `F = I^c_i S_i` needs no transform on its way to the root.

use super::Dynamics;
use crate::kinematics::forward_kinematics;
use crate::model::RobotModel;
use nalgebra::DMatrix;

/// `M(q)`, written to `data.mass_matrix` (symmetric, both triangles filled) and returned.
pub fn mass_matrix<'d>(model: &RobotModel, data: &'d mut Dynamics, q: &[f64]) -> &'d DMatrix<f64> {
    forward_kinematics(model, q, &mut data.kinematics);
    mass_matrix_at_kinematics(model, data);
    &data.mass_matrix
}

/// CRBA on a workspace whose kinematics are already filled for the wanted q.
pub fn mass_matrix_at_kinematics(model: &RobotModel, data: &mut Dynamics) {
    data.body_inertias(model);
    data.inertias.copy_from_slice(&data.body_inertias);
    let kinematics = &data.kinematics;
    // Composite inertias: children before parents.
    for i in (0..model.bodies.len()).rev() {
        if let Some(parent) = model.bodies[i].parent {
            let child = data.inertias[i];
            data.inertias[parent] += child;
        }
    }
    data.mass_matrix.fill(0.0);
    for (i, body) in model.bodies.iter().enumerate() {
        let Some(dof_i) = body.dof else { continue };
        let force = data.inertias[i].apply(&kinematics.joint_motion_axis[i]);
        // M_ij = S_j^T I^c_i S_i for every dof j on the path from body i to the root.
        let mut ancestor = Some(i);
        while let Some(j) = ancestor {
            if let Some(dof_j) = model.bodies[j].dof {
                let value = kinematics.joint_motion_axis[j].dot(&force);
                data.mass_matrix[(dof_i, dof_j)] = value;
                data.mass_matrix[(dof_j, dof_i)] = value;
            }
            ancestor = model.bodies[j].parent;
        }
    }
}

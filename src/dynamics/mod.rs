//! Rigid-body dynamics of a [`RobotModel`](crate::model::RobotModel) in the form of the
//! paper's eq. (1):
//!
//! `M(q) q'' + psi(q, q') + G(q) + Q = U`,  `Q = -J_E^T W_E`
//!
//! where `W_E` is the external wrench acting **on** the robot at the tool frame E (force, and
//! moment about E, world axes). The paper writes `Q = J_E^T R_c` with `R_c` the cutting load
//! the robot carries, i.e. `R_c = -W_E`; [`rnea()`] takes `W_E`, so
//! `rnea(q, q', q'', W_E) = rnea(q, q', q'', 0) - J_E^T W_E`.
//!
//! - [`rnea()`] (`rnea.rs`): inverse dynamics `U` by the recursive Newton–Euler algorithm.
//! - [`mass_matrix`] (`crba.rs`): `M(q)` by the composite-rigid-body algorithm.
//! - [`bias_forces`], [`gravity_forces`] (`terms.rs`): `psi(q, q')` (Coriolis and
//!   centrifugal, gravity off) and `G(q)`, as eq. (1) separates them.
//! - [`forward_dynamics`] (`forward.rs`): `q''` for given `U` and `W_E`, CRBA and a Cholesky
//!   solve.

pub mod crba;
pub mod forward;
pub mod rnea;
pub mod terms;

use crate::kinematics::{JointTransforms, Kinematics};
use crate::model::RobotModel;
use crate::spatial::WorldInertia;
use nalgebra::{DMatrix, DVector};

pub use crba::mass_matrix;
pub use forward::{forward_dynamics, ForwardDynamics, ForwardError};
pub use rnea::rnea;
pub use terms::{bias_forces, gravity_forces};

/// Preallocated workspace of the dynamics algorithms: one per model, reused every call so
/// the per-step path allocates nothing.
#[derive(Clone, Debug)]
pub struct Dynamics {
    /// World poses (CRBA works in world coordinates).
    pub kinematics: Kinematics,
    /// Poses relative to the parent (RNEA works in body coordinates).
    pub joint_transforms: JointTransforms,
    /// RNEA's per-body motions and joint forces, body axes.
    pub body_states: Vec<rnea::BodyState>,
    /// Each body's joint motion, from the model.
    joint_motions: Vec<rnea::JointMotion>,
    /// Spatial inertia about the world origin (CRBA: composite inertia of the subtree).
    pub inertias: Vec<WorldInertia>,
    /// Each body's own spatial inertia about the world origin at the poses of `kinematics`
    /// generation `body_inertias_of` ([`Dynamics::body_inertias`]).
    body_inertias: Vec<WorldInertia>,
    body_inertias_of: u64,
    /// Output of [`rnea()`] and the terms: generalized forces, length n.
    pub tau: DVector<f64>,
    /// Output of [`mass_matrix`]: n x n.
    pub mass_matrix: DMatrix<f64>,
    /// Scratch zeros of length n (q' = 0 or q'' = 0 arguments).
    zeros: Vec<f64>,
}

impl Dynamics {
    /// Each body's spatial inertia at the poses the workspace's kinematics hold, computed
    /// once per fill of the kinematics.
    pub fn body_inertias(&mut self, model: &RobotModel) -> &[WorldInertia] {
        let generation = self.kinematics.generation;
        if self.body_inertias_of != generation || generation == 0 {
            for ((inertia, body), pose) in self
                .body_inertias
                .iter_mut()
                .zip(&model.bodies)
                .zip(&self.kinematics.world_from_body)
            {
                *inertia = WorldInertia::of_body(&body.inertia, pose);
            }
            self.body_inertias_of = generation;
        }
        &self.body_inertias
    }

    pub fn new(model: &RobotModel) -> Self {
        let bodies = model.bodies.len();
        let n = model.dof_count();
        Self {
            kinematics: Kinematics::new(model),
            joint_transforms: JointTransforms::new(model),
            body_states: vec![rnea::BodyState::default(); bodies],
            joint_motions: model
                .bodies
                .iter()
                .map(|b| rnea::JointMotion::of(&b.joint.kind))
                .collect(),
            inertias: vec![WorldInertia::zeros(); bodies],
            body_inertias: vec![WorldInertia::zeros(); bodies],
            body_inertias_of: 0,
            tau: DVector::zeros(n),
            mass_matrix: DMatrix::zeros(n, n),
            zeros: vec![0.0; n],
        }
    }
}

//! Kinematics of a [`RobotModel`](crate::model::RobotModel): poses of every body and
//! named frame ([`forward`]), each body's pose relative to its parent
//! ([`joint_transforms`]), body velocities and accelerations ([`motion`]), and frame
//! Jacobians with the term `J'(q, q') q'` ([`jacobian`]).
//!
//! Model versus workspace: the model is constant; [`Kinematics`] is a preallocated
//! workspace that [`forward::forward_kinematics`] fills for one configuration and that the
//! other algorithms read.

pub mod forward;
pub mod jacobian;
pub mod joint_transforms;
pub mod motion;

use crate::model::RobotModel;
use crate::spatial::Motion;
use nalgebra::Isometry3;

pub use forward::{forward_kinematics, frame_pose};
pub use jacobian::{
    frame_jacobian, frame_jacobian_dot_times_qd, frame_jacobian_from_transforms,
    frame_jacobian_into,
};
pub use joint_transforms::JointTransforms;
pub use motion::body_motions;

/// Workspace filled by [`forward_kinematics`] for one configuration q.
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// Pose of every body frame in the world.
    pub world_from_body: Vec<Isometry3<f64>>,
    /// Motion subspace S_i of each body's joint as a spatial motion vector about the world
    /// origin, world axes (zero for a fixed joint): body i moves with `S_i q'_i` relative to
    /// its parent.
    pub joint_motion_axis: Vec<Motion>,
    /// A process-wide unique number of the fill ([`forward_kinematics`] draws a new one each
    /// call; 0 before the first): what holds results derived from these poses (the dynamics'
    /// body inertias) compares it to know they still apply. Code that edits the poses by hand
    /// must call [`Kinematics::touch`].
    pub generation: u64,
}

impl Kinematics {
    pub fn new(model: &RobotModel) -> Self {
        let n = model.bodies.len();
        Self {
            world_from_body: vec![Isometry3::identity(); n],
            joint_motion_axis: vec![Motion::zeros(); n],
            generation: 0,
        }
    }

    /// Marks the poses as changed: a new [`Kinematics::generation`].
    pub fn touch(&mut self) {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        self.generation = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
}

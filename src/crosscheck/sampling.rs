//! Seeded random states and tip wrenches for the cross-check.
//!
//! Ranges: q uniform within a joint's limits, or in [-pi, pi] for an unlimited revolute joint
//! ([-0.5, 0.5] m for an unlimited prismatic one); q' in [-2, 2] rad/s; q'' in [-10, 10]
//! rad/s^2; tip force in [-1000, 1000] N and moment in [-100, 100] N*m per axis (a few times
//! the cutting loads of Table 2, so the wrench term is not lost next to gravity).

use crate::model::{JointKind, RobotModel};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One state and one wrench acting on the robot at the tool frame (world axes).
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub qdd: Vec<f64>,
    pub tool_force: [f64; 3],
    pub tool_moment: [f64; 3],
}

/// `count` samples from the generator seeded with `seed` (ChaCha8: the same on every
/// platform and release of the crate).
pub fn samples(model: &RobotModel, count: usize, seed: u64) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let ranges: Vec<(f64, f64)> = model
        .bodies
        .iter()
        .filter(|b| b.dof.is_some())
        .map(|b| match &b.joint.kind {
            JointKind::Revolute {
                limits_rad: Some(l),
                ..
            } => *l,
            JointKind::Prismatic {
                limits_m: Some(l), ..
            } => *l,
            JointKind::Prismatic { limits_m: None, .. } => (-0.5, 0.5),
            _ => (-std::f64::consts::PI, std::f64::consts::PI),
        })
        .collect();
    let n = model.dof_count();
    let mut uniform = |low: f64, high: f64| rng.random_range(low..high);
    (0..count)
        .map(|_| Sample {
            q: ranges.iter().map(|&(lo, hi)| uniform(lo, hi)).collect(),
            qd: (0..n).map(|_| uniform(-2.0, 2.0)).collect(),
            qdd: (0..n).map(|_| uniform(-10.0, 10.0)).collect(),
            tool_force: [0; 3].map(|_| uniform(-1000.0, 1000.0)),
            tool_moment: [0; 3].map(|_| uniform(-100.0, 100.0)),
        })
        .collect()
}

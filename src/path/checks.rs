//! What [`super::plan`] checks along the path and reports:
//!
//! - **reach**: every point within the arm's reach, the sum of its link lengths from joint
//!   1's origin (`|t|` of every joint placement and of the tool frame); a point beyond it is
//!   refused before any Newton iteration, naming `workpiece.top_face_center_mm`;
//! - **convergence**: Newton's method reaches every sample to 1e-12 m and 1e-12 rad, or the
//!   path is refused as unreachable there;
//! - **conditioning**: the smallest singular value of the scaled Jacobian
//!   `Js = diag(1/L, 1/L, 1/L, 1, 1, 1) J` stays at or above `path.singular_value_margin`;
//! - **branch**: every sample has the branch signs of the seed;
//! - **joint limits**, where the model has them;
//!
//! and the figures a person wants: peak joint speed and acceleration per joint, the tool's
//! peak heading rate, the length and the duration.

use super::ik::{Branch, Joints};
use super::PathPlace;
use crate::model::RobotModel;
use nalgebra::Vector3;

/// The reach bound of a serial arm: joint 1's origin (the base of the chain) and the sum of
/// the distances between consecutive joint origins and from the last to the tool frame, m.
/// No configuration puts the tool farther than this from that origin.
pub fn arm_reach(model: &RobotModel) -> (Vector3<f64>, f64) {
    let origin = model
        .bodies
        .first()
        .map_or(Vector3::zeros(), |b| b.parent_from_joint.translation.vector);
    let links: f64 = model
        .bodies
        .iter()
        .skip(1)
        .map(|b| b.parent_from_joint.translation.vector.norm())
        .sum();
    (
        origin,
        links + model.tool().body_from_frame.translation.vector.norm(),
    )
}

/// A value and where along the path it occurs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Located {
    pub value: f64,
    pub place: PathPlace,
}

/// The checks' figures over all samples of a path (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct PathReport {
    /// Number of table nodes (IK solutions).
    pub samples: usize,
    /// Time between nodes, s.
    pub step: f64,
    /// Arc length of the spiral, m.
    pub length: f64,
    /// From start to stop, s.
    pub duration: f64,
    pub turns: f64,
    /// The branch every sample is on.
    pub branch: Branch,
    /// Newton iterations from the seed to the first point.
    pub seed_iterations: usize,
    /// Most Newton iterations of a warm-started sample.
    pub max_iterations: usize,
    /// Largest |p_d - FK(q_d)| over the samples, m.
    pub max_position_residual: f64,
    /// Largest angle of R_d FK(q_d)^T over the samples, rad.
    pub max_orientation_residual: f64,
    /// Smallest sigma_min(Js) over the samples.
    pub sigma_min: Located,
    pub singular_value_margin: f64,
    /// L, m.
    pub characteristic_length: f64,
    /// Per joint, largest |q'_d|, rad/s.
    pub peak_qd: [Located; 6],
    /// Per joint, largest |q''_d|, rad/s^2.
    pub peak_qdd: [Located; 6],
    /// Per joint, the range of q_d, rad.
    pub q_min: Joints,
    pub q_max: Joints,
    /// Largest |psi_E'|: the tool frame's rotation rate about its axis, rad/s (zero for a
    /// fixed heading).
    pub peak_heading_rate: Located,
    /// Largest |psi_E''|, rad/s^2.
    pub peak_heading_acceleration: Located,
    /// Largest |psi'| = |kappa s'|: how fast the feed direction turns, rad/s (in E too, for a
    /// fixed heading: the cutting force turns with it).
    pub peak_feed_turn_rate: Located,
    /// Largest |psi''| = |kappa s'' + kappa' s'^2|, rad/s^2.
    pub peak_feed_turn_acceleration: Located,
    /// Largest distance of a path point from joint 1's origin, and the reach bound, m.
    pub farthest: f64,
    pub reach: f64,
    /// Smallest |indicator| over the samples (shoulder m, elbow and wrist dimensionless).
    pub min_shoulder: f64,
    pub min_elbow: f64,
    pub min_wrist: f64,
}

/// Running maxima and minima while the samples are computed.
#[derive(Clone, Debug)]
pub(crate) struct Accumulator {
    pub max_iterations: usize,
    pub max_position_residual: f64,
    pub max_orientation_residual: f64,
    pub sigma_min: Option<Located>,
    pub peak_qd: [Option<Located>; 6],
    pub peak_qdd: [Option<Located>; 6],
    pub q_min: Joints,
    pub q_max: Joints,
    pub peak_heading_rate: Option<Located>,
    pub peak_heading_acceleration: Option<Located>,
    pub peak_feed_turn_rate: Option<Located>,
    pub peak_feed_turn_acceleration: Option<Located>,
    pub farthest: f64,
    pub min_shoulder: f64,
    pub min_elbow: f64,
    pub min_wrist: f64,
}

fn keep_max(slot: &mut Option<Located>, value: f64, place: PathPlace) {
    if slot.is_none_or(|l| value > l.value) {
        *slot = Some(Located { value, place });
    }
}

impl Accumulator {
    pub fn new() -> Self {
        Self {
            max_iterations: 0,
            max_position_residual: 0.0,
            max_orientation_residual: 0.0,
            sigma_min: None,
            peak_qd: [None; 6],
            peak_qdd: [None; 6],
            q_min: Joints::repeat(f64::INFINITY),
            q_max: Joints::repeat(f64::NEG_INFINITY),
            peak_heading_rate: None,
            peak_heading_acceleration: None,
            peak_feed_turn_rate: None,
            peak_feed_turn_acceleration: None,
            farthest: 0.0,
            min_shoulder: f64::INFINITY,
            min_elbow: f64::INFINITY,
            min_wrist: f64::INFINITY,
        }
    }

    pub fn sigma(&mut self, sigma: f64, place: PathPlace) {
        if self.sigma_min.is_none_or(|l| sigma < l.value) {
            self.sigma_min = Some(Located {
                value: sigma,
                place,
            });
        }
    }

    pub fn joints(&mut self, q: &Joints, qd: &Joints, qdd: &Joints, place: PathPlace) {
        for j in 0..6 {
            keep_max(&mut self.peak_qd[j], qd[j].abs(), place);
            keep_max(&mut self.peak_qdd[j], qdd[j].abs(), place);
        }
        self.q_min = self.q_min.inf(q);
        self.q_max = self.q_max.sup(q);
    }

    /// psi_E', psi_E'' of the tool and psi', psi'' of the feed direction.
    pub fn heading(&mut self, tool: (f64, f64), feed: (f64, f64), place: PathPlace) {
        keep_max(&mut self.peak_heading_rate, tool.0.abs(), place);
        keep_max(&mut self.peak_heading_acceleration, tool.1.abs(), place);
        keep_max(&mut self.peak_feed_turn_rate, feed.0.abs(), place);
        keep_max(&mut self.peak_feed_turn_acceleration, feed.1.abs(), place);
    }

    /// The report; `None` if no sample was recorded.
    #[allow(clippy::too_many_arguments)]
    pub fn finish(
        self,
        samples: usize,
        step: f64,
        length: f64,
        duration: f64,
        turns: f64,
        branch: Branch,
        seed_iterations: usize,
        singular_value_margin: f64,
        characteristic_length: f64,
        reach: f64,
    ) -> Option<PathReport> {
        let all = |peaks: [Option<Located>; 6]| -> Option<[Located; 6]> {
            let mut out = [peaks[0]?; 6];
            for (o, p) in out.iter_mut().zip(peaks) {
                *o = p?;
            }
            Some(out)
        };
        Some(PathReport {
            samples,
            step,
            length,
            duration,
            turns,
            branch,
            seed_iterations,
            max_iterations: self.max_iterations,
            max_position_residual: self.max_position_residual,
            max_orientation_residual: self.max_orientation_residual,
            sigma_min: self.sigma_min?,
            singular_value_margin,
            characteristic_length,
            peak_qd: all(self.peak_qd)?,
            peak_qdd: all(self.peak_qdd)?,
            q_min: self.q_min,
            q_max: self.q_max,
            peak_heading_rate: self.peak_heading_rate?,
            peak_heading_acceleration: self.peak_heading_acceleration?,
            peak_feed_turn_rate: self.peak_feed_turn_rate?,
            peak_feed_turn_acceleration: self.peak_feed_turn_acceleration?,
            farthest: self.farthest,
            reach,
            min_shoulder: self.min_shoulder,
            min_elbow: self.min_elbow,
            min_wrist: self.min_wrist,
        })
    }
}

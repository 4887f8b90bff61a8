//! The desired motion of the tool frame E along the path: pose, twist and acceleration as
//! pure functions of time.
//!
//! Orientation (the choice of this harness): the tool axis z_E is the face normal, +z of
//! the world (the spindle above the tip); x_E is the feed direction, the curve's tangent T;
//! y_E = z_E x x_E is the curve's left normal N. E then coincides with the feed frame F of
//! [`crate::cutting`], so the cutting wrench computed there acts in E unchanged. Since x_E
//! follows the tangent, E turns about z_E at the heading rate:
//!
//! ```text
//! world_from_tool = (p(s), Rz(psi(s)))
//! twist        [v; omega]  = [s' T;  kappa s' z]
//! acceleration [a; alpha]  = [s'' T + kappa s'^2 N;  (kappa s'' + kappa' s'^2) z]
//! ```
//!
//! (classical acceleration of the origin of E, world axes: the layout of
//! [`crate::kinematics::frame_jacobian`] and `J' q'`).

use super::curve::{CurvePoint, Spiral};
use super::timing::{PathProgress, SpeedRamp};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

/// The desired state of the tool frame E at one time, world frame, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolReference {
    /// t, s.
    pub time: f64,
    /// s, s', s''.
    pub progress: PathProgress,
    /// The curve at s.
    pub curve: CurvePoint,
    /// x_d: pose of E.
    pub world_from_tool: Isometry3<f64>,
    /// x'_d = [v; omega] of E (m/s, rad/s).
    pub twist: Vector6<f64>,
    /// x''_d = [a; alpha] of E (m/s^2, rad/s^2).
    pub acceleration: Vector6<f64>,
}

impl ToolReference {
    /// psi' = kappa s': the rate at which the feed direction (and E) turns, rad/s.
    pub fn heading_rate(&self) -> f64 {
        self.twist[5]
    }
}

/// The spiral travelled with a speed ramp. Sampling is allocation-free and costs one
/// Newton inversion of the arc length (a few square roots and `asinh`s).
#[derive(Clone, Debug, PartialEq)]
pub struct ToolTrajectory {
    pub curve: Spiral,
    pub timing: SpeedRamp,
}

impl ToolTrajectory {
    pub fn duration(&self) -> f64 {
        self.timing.duration()
    }

    /// x_d, x'_d, x''_d at time `t` (s; at rest at the ends outside [0, T]).
    pub fn at(&self, t: f64) -> ToolReference {
        let progress = self.timing.at(t);
        let curve = self.curve.at(progress.s);
        let (sd, sdd) = (progress.speed, progress.acceleration);
        let z = Vector3::z();
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), curve.heading);
        let world_from_tool =
            Isometry3::from_parts(Translation3::from(curve.position), rotation);
        let v = curve.tangent * sd;
        let omega = z * (curve.curvature * sd);
        let a = curve.tangent * sdd + curve.normal * (curve.curvature * sd * sd);
        let alpha = z * (curve.curvature * sdd + curve.curvature_rate * sd * sd);
        ToolReference {
            time: t,
            progress,
            curve,
            world_from_tool,
            twist: Vector6::new(v.x, v.y, v.z, omega.x, omega.y, omega.z),
            acceleration: Vector6::new(a.x, a.y, a.z, alpha.x, alpha.y, alpha.z),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::curve::Turn;

    #[test]
    fn twist_and_acceleration_are_derivatives_of_the_pose() {
        let curve = Spiral::new(
            Vector3::new(1.2966, -0.136, 0.762),
            0.025,
            0.015,
            0.0022,
            0.0,
            Turn::Clockwise,
        )
        .unwrap();
        let timing = SpeedRamp::new(curve.length(), 6.7e-3, 1.0, 1.0).unwrap();
        let path = ToolTrajectory { curve, timing };
        // Central differences, h = 1e-4 s: the pose moves ~7e-7 m per step; truncation
        // h^2 |x'''| ~ 1e-8 * 1e-2 and rounding 1e-16 * 1.3 / 1e-4 ~ 1e-12: 1e-9 tolerance on
        // velocities (~7e-3 m/s, 0.4 rad/s) and 1e-7 on accelerations.
        let h = 1e-4;
        for i in 0..=200 {
            let t = path.duration() * i as f64 / 200.0;
            let (a, c, z) = (path.at(t - h), path.at(t), path.at(t + h));
            let dp = (z.world_from_tool.translation.vector - a.world_from_tool.translation.vector)
                / (2.0 * h);
            let dr = (z.world_from_tool.rotation * a.world_from_tool.rotation.inverse())
                .scaled_axis()
                / (2.0 * h);
            assert!((dp - c.twist.fixed_rows::<3>(0)).norm() < 1e-9, "t = {t}");
            assert!((dr - c.twist.fixed_rows::<3>(3)).norm() < 1e-9, "t = {t}");
            let dtwist = (z.twist - a.twist) / (2.0 * h);
            assert!((dtwist - c.acceleration).norm() < 1e-7, "t = {t}");
        }
    }
}

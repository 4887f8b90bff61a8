//! The desired motion of the tool frame E along the path: pose, twist and acceleration as
//! pure functions of time.
//!
//! Orientation: the tool axis z_E is the face normal, +z of the world (the spindle above the
//! tip). About that axis the model file chooses ([`ToolHeading`], `path.tool_heading`):
//!
//! - **feed**: x_E along the feed direction, the curve's tangent T, and y_E = z_E x x_E the
//!   curve's left normal N. E is then the feed frame F of [`crate::cutting`], and E turns
//!   about z_E at the heading rate of the curve:
//!
//!   ```text
//!   world_from_tool = (p(s), Rz(psi(s)))
//!   twist        [v; omega]  = [s' T;  kappa s' z]
//!   acceleration [a; alpha]  = [s'' T + kappa s'^2 N;  (kappa s'' + kappa' s'^2) z]
//!   ```
//!
//! - **fixed**: x_E keeps a constant heading psi_E, so E only translates
//!   (`omega = alpha = 0`) and the feed frame turns in E about z_E by `psi(s) - psi_E`
//!   ([`ToolReference::feed_frame_in_tool`], for [`crate::cutting::wrench`]).
//!
//! Accelerations are the classical acceleration of the origin of E, world axes: the layout
//! of [`crate::kinematics::frame_jacobian`] and `J' q'`.

use super::curve::{CurvePoint, Spiral};
use super::program_path::ProgramPath;
use super::timing::{PathProgress, SpeedRamp};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

/// How the tool frame E turns about its axis along the path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ToolHeading {
    /// x_E along the feed direction (the tangent): E is the feed frame.
    Feed,
    /// x_E at this constant heading, rad from +x of the world.
    Fixed(f64),
}

/// The desired state of the tool frame E at one time, world frame, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolReference {
    /// t, s.
    pub time: f64,
    /// s, s', s''.
    pub progress: PathProgress,
    /// The curve at s; `curve.tangent` is the feed direction (world), `curve.heading` its
    /// angle psi.
    pub curve: CurvePoint,
    /// psi_E: the heading of x_E, rad (= `curve.heading` for [`ToolHeading::Feed`]).
    pub tool_heading: f64,
    /// x_d: pose of E.
    pub world_from_tool: Isometry3<f64>,
    /// x'_d = [v; omega] of E (m/s, rad/s).
    pub twist: Vector6<f64>,
    /// x''_d = [a; alpha] of E (m/s^2, rad/s^2).
    pub acceleration: Vector6<f64>,
    /// Whether the tool cuts (the spiral: always; a part program: on feed moves in the stock).
    pub cutting: bool,
    /// The part program's line (its `N` number, or the file line); `None` on the spiral.
    pub line: Option<u32>,
}

impl ToolReference {
    /// psi_E': the rate at which E turns about its axis, rad/s (zero for a fixed heading).
    pub fn heading_rate(&self) -> f64 {
        self.twist[5]
    }

    /// psi' = kappa s': the rate at which the feed direction turns, rad/s.
    pub fn feed_turn_rate(&self) -> f64 {
        self.curve.curvature * self.progress.speed
    }

    /// R_WF: the feed frame F in the world, `Rz(psi)` (z_F = z_E = +z).
    pub fn world_from_feed(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.curve.heading)
    }

    /// R_EF: the feed frame F in the tool frame E, a rotation about z_E by
    /// `psi - psi_E` (the identity for [`ToolHeading::Feed`]).
    pub fn feed_frame_in_tool(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.curve.heading - self.tool_heading)
    }
}

/// The desired tool motion: the robot file's spiral, or a part program.
#[derive(Clone, Debug, PartialEq)]
pub enum ToolTrajectory {
    Spiral(SpiralTrajectory),
    Program(Box<ProgramPath>),
}

impl ToolTrajectory {
    pub fn duration(&self) -> f64 {
        match self {
            ToolTrajectory::Spiral(s) => s.duration(),
            ToolTrajectory::Program(p) => p.duration(),
        }
    }

    /// Length of the path, m.
    pub fn length(&self) -> f64 {
        match self {
            ToolTrajectory::Spiral(s) => s.curve.length(),
            ToolTrajectory::Program(p) => p.length(),
        }
    }

    /// Turns of the spiral (0 for a program).
    pub fn turns(&self) -> f64 {
        match self {
            ToolTrajectory::Spiral(s) => s.curve.turns(),
            ToolTrajectory::Program(_) => 0.0,
        }
    }

    /// x_d, x'_d, x''_d at time `t` (s; at rest at the ends outside [0, T]).
    pub fn at(&self, t: f64) -> ToolReference {
        match self {
            ToolTrajectory::Spiral(s) => s.at(t),
            ToolTrajectory::Program(p) => {
                let point = p.at(t);
                ToolReference {
                    time: t,
                    progress: point.progress,
                    curve: point.curve,
                    tool_heading: p.tool_heading,
                    world_from_tool: point.world_from_tool,
                    twist: point.twist,
                    acceleration: point.acceleration,
                    cutting: point.cutting,
                    line: Some(point.line),
                }
            }
        }
    }
}

/// The spiral travelled with a speed ramp. Sampling is allocation-free and costs one
/// Newton inversion of the arc length (two square roots and two logarithms).
#[derive(Clone, Debug, PartialEq)]
pub struct SpiralTrajectory {
    pub curve: Spiral,
    pub timing: SpeedRamp,
    pub heading: ToolHeading,
}

impl SpiralTrajectory {
    pub fn duration(&self) -> f64 {
        self.timing.duration()
    }

    /// x_d, x'_d, x''_d at time `t` (s; at rest at the ends outside [0, T]).
    pub fn at(&self, t: f64) -> ToolReference {
        let progress = self.timing.at(t);
        let curve = self.curve.at(progress.s);
        let (sd, sdd) = (progress.speed, progress.acceleration);
        let z = Vector3::z();
        let v = curve.tangent * sd;
        let a = curve.tangent * sdd + curve.normal * (curve.curvature * sd * sd);
        let (tool_heading, omega, alpha) = match self.heading {
            ToolHeading::Feed => (
                curve.heading,
                z * (curve.curvature * sd),
                z * (curve.curvature * sdd + curve.curvature_rate * sd * sd),
            ),
            ToolHeading::Fixed(psi) => (psi, Vector3::zeros(), Vector3::zeros()),
        };
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), tool_heading);
        let world_from_tool = Isometry3::from_parts(Translation3::from(curve.position), rotation);
        ToolReference {
            time: t,
            progress,
            curve,
            tool_heading,
            world_from_tool,
            twist: Vector6::new(v.x, v.y, v.z, omega.x, omega.y, omega.z),
            acceleration: Vector6::new(a.x, a.y, a.z, alpha.x, alpha.y, alpha.z),
            cutting: true,
            line: None,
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
        for heading in [ToolHeading::Feed, ToolHeading::Fixed(0.3)] {
            let path = SpiralTrajectory {
                curve: curve.clone(),
                timing: timing.clone(),
                heading,
            };
            // Central differences, h = 1e-4 s; truncation h^2/6 |x'''|, rounding ~1e-16 * 1.3 m / h
            // = 1e-12. On the ramps s''' <= 60 v_r / T^2 * 0.0962 = 0.039 m/s^3 and kappa <= 1/r
            // = 67 1/m, so |v''| < 0.06 m/s^3 (bound 1e-10 m/s) and |omega''| ~ kappa s''' < 2.6
            // rad/s^3 (bound 4.3e-9 rad/s); one derivative higher, s'''' <= 60 v_r / T^3 = 0.4
            // m/s^4 gives 7e-10 m/s^2 and 4.5e-8 rad/s^2. Tolerances: 1e-9 m/s, 2e-8 rad/s,
            // 2e-7 for the accelerations.
            let h = 1e-4;
            for i in 0..=200 {
                let t = path.duration() * i as f64 / 200.0;
                let (a, c, z) = (path.at(t - h), path.at(t), path.at(t + h));
                let dp = (z.world_from_tool.translation.vector
                    - a.world_from_tool.translation.vector)
                    / (2.0 * h);
                let dr = (z.world_from_tool.rotation * a.world_from_tool.rotation.inverse())
                    .scaled_axis()
                    / (2.0 * h);
                assert!((dp - c.twist.fixed_rows::<3>(0)).norm() < 1e-9, "t = {t}");
                assert!((dr - c.twist.fixed_rows::<3>(3)).norm() < 2e-8, "t = {t}");
                let dtwist = (z.twist - a.twist) / (2.0 * h);
                assert!((dtwist - c.acceleration).norm() < 2e-7, "t = {t}");
                // The feed frame in E has x along the tangent.
                let feed_x = c.world_from_tool.rotation * (c.feed_frame_in_tool() * Vector3::x());
                // Two rotations of a unit vector: a few roundings of 1.1e-16.
                assert!((feed_x - c.curve.tangent).norm() < 1e-14);
            }
        }
    }
}

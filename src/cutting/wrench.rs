//! The cutting wrench in other frames. The load of [`crate::cutting::force`] is given in the
//! feed frame F about the tool tip; the feed frame shares its origin (the tip) and its z axis
//! (the tool axis) with the tool frame E, and is turned about that axis so that `x_F` is the
//! feed direction.
//!
//! ```text
//! f_X = R_XF f_F,   m_X(tip) = R_XF m_F                    (axes of X, still about the tip)
//! m_X(origin of X) = R_XF m_F + p_X(tip) x (R_XF f_F)      (moved to X's origin)
//! ```
//!
//! These are pure functions: the caller passes `R_XF` (or the pose `X_T_F`) for X = E (the
//! tool frame) or X = the base (world) frame. MuJoCo applies a wrench at a body's centre of
//! mass, so a bridge either moves it there with [`Wrench::moved_to`] or uses `mj_applyFT`
//! at the tip with [`wrench_about_tip`].

use super::{CuttingLoad, ProcessError};
use crate::spatial::Wrench;
use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};

impl CuttingLoad {
    /// The load as a wrench in F about the tip: `(Fx, Fy, Fz)`, `(0, 0, Mz)`.
    pub fn wrench_in_feed_frame(&self) -> Wrench {
        Wrench {
            force: Vector3::new(self.fx, self.fy, self.fz),
            moment: Vector3::new(0.0, 0.0, self.mz),
        }
    }
}

/// The load in the axes of frame X, still about the tool tip. `x_from_feed` is `R_XF`, the
/// orientation of the feed frame in X (X = E: [`feed_frame_in_tool`]; X = base:
/// `R_base_E * R_EF`, or [`feed_frame`] with the tool orientation in the base).
pub fn wrench_about_tip(x_from_feed: &UnitQuaternion<f64>, load: &CuttingLoad) -> Wrench {
    let w = load.wrench_in_feed_frame();
    Wrench {
        force: x_from_feed * w.force,
        moment: x_from_feed * w.moment,
    }
}

/// The load in frame X about X's origin. `x_from_feed` is the pose of F in X: its rotation is
/// `R_XF`, its translation is the tool tip in X.
pub fn wrench_about_origin(x_from_feed: &Isometry3<f64>, load: &CuttingLoad) -> Wrench {
    let about_tip = wrench_about_tip(&x_from_feed.rotation, load);
    about_tip.moved_to(&x_from_feed.translation.vector, &Vector3::zeros())
}

/// The feed frame in frame X, from the tool frame's orientation in X (`R_XE`) and the feed
/// direction in X: `z_F = z_E`, `x_F` = the feed direction's part across the tool axis,
/// normalised, `y_F = z_F x x_F`. The feed's axial part (plunging) does not turn the frame.
pub fn feed_frame(
    x_from_tool: &UnitQuaternion<f64>,
    feed_direction: &Vector3<f64>,
) -> Result<UnitQuaternion<f64>, ProcessError> {
    let z = x_from_tool * Vector3::z();
    let across = feed_direction - z * z.dot(feed_direction);
    let norm = across.norm();
    // A feed within 1e-9 (relative) of the axis leaves x_F undefined.
    if !norm.is_finite() || norm <= 1e-9 * feed_direction.norm() || norm == 0.0 {
        return Err(ProcessError::FeedAlongToolAxis {
            direction: [feed_direction.x, feed_direction.y, feed_direction.z],
        });
    }
    let x = across / norm;
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Ok(UnitQuaternion::from_rotation_matrix(&rotation))
}

/// The feed frame in the tool frame E (`R_EF`), from the feed direction in E.
pub fn feed_frame_in_tool(
    feed_direction_in_tool: &Vector3<f64>,
) -> Result<UnitQuaternion<f64>, ProcessError> {
    feed_frame(&UnitQuaternion::identity(), feed_direction_in_tool)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    fn load() -> CuttingLoad {
        CuttingLoad {
            fx: 100.0,
            fy: 200.0,
            fz: 80.0,
            mz: 1.0,
        }
    }

    #[test]
    fn feed_along_tool_y_turns_by_90_degrees() {
        // Feed along +y_E: x_F = y_E, y_F = z_E x y_E = -x_E. Rounding: 1e-15.
        let r = feed_frame_in_tool(&Vector3::y()).unwrap();
        assert!((r * Vector3::x() - Vector3::y()).norm() < 1e-15);
        assert!((r * Vector3::y() + Vector3::x()).norm() < 1e-15);
        assert!((r * Vector3::z() - Vector3::z()).norm() < 1e-15);
        let w = wrench_about_tip(&r, &load());
        assert!((w.force - Vector3::new(-200.0, 100.0, 80.0)).norm() < 1e-12);
        assert!((w.moment - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-15);
    }

    #[test]
    fn axial_part_of_the_feed_is_ignored() {
        let a = feed_frame_in_tool(&Vector3::new(1.0, 0.0, 0.0)).unwrap();
        let b = feed_frame_in_tool(&Vector3::new(2.0, 0.0, -5.0)).unwrap();
        assert!(a.angle_to(&b) < 1e-15);
        assert!(a.angle() < 1e-15);
        assert!(feed_frame_in_tool(&Vector3::new(0.0, 0.0, 1.0)).is_err());
        assert!(feed_frame_in_tool(&Vector3::new(f64::NAN, 0.0, 1.0)).is_err());
    }

    #[test]
    fn base_frame_chain_matches_direct_construction() {
        // Tool frame turned by pi about x_base (z_E = -z_base), feed along +x_base: built
        // directly in the base or as R_base_E * R_EF with the feed written in E, the frames
        // agree.
        let base_from_tool =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let feed_base = Vector3::new(1.0, 0.0, 0.0);
        let direct = feed_frame(&base_from_tool, &feed_base).unwrap();
        let chained =
            base_from_tool * feed_frame_in_tool(&(base_from_tool.inverse() * feed_base)).unwrap();
        assert!(direct.angle_to(&chained) < 1e-12);
        // F in the base is (x, -y, -z): the axial force (toward the spindle) and Mz point
        // along -z_base.
        let w = wrench_about_tip(&direct, &load());
        assert!((w.force - Vector3::new(100.0, -200.0, -80.0)).norm() < 1e-12);
        assert!((w.moment - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    }

    #[test]
    fn moving_the_reference_point() {
        // Tip at (0, 0, 0.5) m in X with F = E = X axes: about X's origin the force
        // (100, 200, 80) N adds p x f = (0, 0, 0.5) x (100, 200, 80) = (-100, 50, 0) N*m.
        let pose =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.5), UnitQuaternion::identity());
        let w = wrench_about_origin(&pose, &load());
        assert!((w.moment - Vector3::new(-100.0, 50.0, 1.0)).norm() < 1e-12);
        // And back: moving to the tip again recovers (0, 0, Mz).
        let back = w.moved_to(&Vector3::zeros(), &Vector3::new(0.0, 0.0, 0.5));
        assert!((back.moment - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
    }
}

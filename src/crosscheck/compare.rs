//! Error accumulation for the cross-check rows.

use nalgebra::UnitQuaternion;

/// Worst absolute and relative error of one quantity over the samples seen.
#[derive(Clone, Debug, Default)]
pub struct Accumulator {
    pub max_abs: f64,
    pub max_rel: f64,
    pub count: usize,
}

impl Accumulator {
    /// One sample of a vector-valued quantity: `abs = max |a - b|`, `rel = abs / scale` with
    /// `scale = max(term_scale, max |b|)`. `term_scale` is the magnitude of the terms the
    /// quantity is made of (see [`super::TermScales`]), so that a reference that is exactly
    /// zero by cancellation or symmetry is still judged on the scale of its terms. With a
    /// zero scale (nothing to be made of) only an exact agreement passes. A NaN anywhere
    /// makes both errors infinite, so it fails.
    pub fn add_vectors(&mut self, ours: &[f64], reference: &[f64], term_scale: f64) {
        let mut abs: f64 = if ours.len() == reference.len() {
            0.0
        } else {
            f64::INFINITY
        };
        let mut scale = if term_scale.is_nan() {
            f64::INFINITY
        } else {
            term_scale.max(0.0)
        };
        for (a, b) in ours.iter().zip(reference) {
            let difference = (a - b).abs();
            abs = if difference.is_nan() {
                f64::INFINITY
            } else {
                abs.max(difference)
            };
            scale = scale.max(b.abs());
        }
        let rel = if abs == 0.0 {
            0.0
        } else if scale > 0.0 && scale.is_finite() {
            abs / scale
        } else {
            f64::INFINITY
        };
        self.record(abs, rel);
    }

    /// One sample of an orientation error, already an angle (rad): relative to 1 rad.
    pub fn add_angle(&mut self, angle: f64) {
        let angle = if angle.is_nan() { f64::INFINITY } else { angle };
        self.record(angle, angle);
    }

    fn record(&mut self, abs: f64, rel: f64) {
        self.max_abs = self.max_abs.max(abs);
        self.max_rel = self.max_rel.max(rel);
        self.count += 1;
    }
}

/// Angle (rad) of the rotation between two orientations; insensitive to the sign of the
/// quaternions.
pub fn rotation_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    // 2 atan2(|v|, |w|) of the relative quaternion: accurate for tiny angles, unlike acos.
    let relative = a * b.inverse();
    let q = relative.quaternion();
    2.0 * q.imag().norm().atan2(q.w.abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_error_uses_reference_scale_and_nan_fails() {
        let mut acc = Accumulator::default();
        acc.add_vectors(&[1.0, 2.0 + 2e-12], &[1.0, 2.0], 0.0);
        assert!((acc.max_abs - 2e-12).abs() < 1e-15);
        assert!((acc.max_rel - 1e-12).abs() < 1e-15);
        acc.add_vectors(&[f64::NAN], &[1.0], 0.0);
        assert!(acc.max_rel.is_infinite());
        assert_eq!(acc.count, 2);
    }

    #[test]
    fn zero_reference_is_judged_on_the_term_scale() {
        // iris.urdf's bias: exactly zero in the reference, 1e-37 in ours, terms of 1e-4.
        let mut acc = Accumulator::default();
        acc.add_vectors(&[3.7e-37, 0.0], &[0.0, 0.0], 1e-4);
        assert!(acc.max_rel < 1e-32, "{}", acc.max_rel);
        // The same error against a zero scale: only exact agreement passes.
        let mut acc = Accumulator::default();
        acc.add_vectors(&[0.0], &[0.0], 0.0);
        assert_eq!(acc.max_rel, 0.0);
        acc.add_vectors(&[3.7e-37], &[0.0], 0.0);
        assert!(acc.max_rel.is_infinite());
    }

    #[test]
    fn small_rotation_angle_is_accurate() {
        let a = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0);
        let b = a * UnitQuaternion::from_euler_angles(1e-12, 0.0, 0.0);
        let angle = rotation_angle(&a, &b);
        assert!((angle - 1e-12).abs() < 1e-16, "{angle}");
        // Opposite quaternion, same rotation.
        let negated = UnitQuaternion::new_unchecked(-a.into_inner());
        assert!(rotation_angle(&a, &negated) < 1e-15);
    }
}

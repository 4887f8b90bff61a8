//! Arc geometry from G2/G3 words: centre, radius and swept angle from the
//! I/J/K centre offset or from the R radius.

use nalgebra::Vector3;
use std::f64::consts::TAU;

/// Absolute part of the end-radius tolerance (m): 0.002 mm, as LinuxCNC.
/// CAM posts print 3 decimals in mm (rounding ≤ 0.0005 mm per coordinate,
/// so up to ~0.0014 mm on a radius) or 4 in inch (≤ 0.00005 in per
/// coordinate, ~0.0018 mm on a radius); 0.002 mm accepts that rounding and
/// nothing a machinist would call a different arc.
pub(super) const ARC_ABS_TOLERANCE: f64 = 0.002e-3;
/// Relative part (of the start radius): 1e-6, which only matters above a
/// 2 m radius, where printed digits run out before the absolute figure.
pub(super) const ARC_REL_TOLERANCE: f64 = 1e-6;
/// Radii below 1 µm are treated as zero: no milling arc is that small and
/// the direction of such a centre offset is rounding noise.
pub(super) const MIN_RADIUS: f64 = 1e-6;
/// R arcs whose chord is below 1 nm have "end == start": the centre is then
/// undefined.
const MIN_CHORD: f64 = 1e-9;

/// How the centre is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum CentreSpec {
    /// I/J/K offset from the start point (m), in the plane.
    Offset(Vector3<f64>),
    /// R (m): positive for the shorter arc, negative for the longer.
    Radius(f64),
}

/// Why an arc is refused (the parser adds the location).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum ArcProblem {
    ZeroRadius,
    EndNotOnCircle {
        r_start: f64,
        r_end: f64,
        tolerance: f64,
    },
    RFullCircle,
    RadiusTooSmall {
        radius: f64,
        half_chord: f64,
    },
}

/// A valid arc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ArcGeometry {
    /// Centre at the start point's height along the normal.
    pub centre: Vector3<f64>,
    pub radius: f64,
    /// In (0, 2π].
    pub sweep: f64,
}

/// The end-radius tolerance for a start radius `r` (m).
pub(super) fn tolerance(r: f64) -> f64 {
    ARC_ABS_TOLERANCE.max(ARC_REL_TOLERANCE * r)
}

/// Builds the arc from `start` to `end` about the unit plane `normal`,
/// clockwise when seen from the positive end of the normal if `clockwise`.
/// Motion of `end` along the normal makes a helix and is not checked here.
///
/// With I/J/K the end radius may differ from the start radius within
/// [`tolerance`]; the centre is then moved to the nearest point of the
/// chord's perpendicular bisector, so that the arc passes exactly through
/// both points (the shift is at most about the radius mismatch).
pub(super) fn build_arc(
    normal: Vector3<f64>,
    clockwise: bool,
    start: Vector3<f64>,
    end: Vector3<f64>,
    spec: CentreSpec,
) -> Result<ArcGeometry, ArcProblem> {
    let flat = |v: Vector3<f64>| v - normal * normal.dot(&v);
    let axis = if clockwise { -normal } else { normal };
    let chord = flat(end - start);
    let chord_len = chord.norm();
    // Centre relative to the start point, in the plane.
    let centre_rel = match spec {
        CentreSpec::Offset(offset) => {
            let c = flat(offset);
            let r_start = c.norm();
            if !(r_start >= MIN_RADIUS) {
                return Err(ArcProblem::ZeroRadius);
            }
            let r_end = (chord - c).norm();
            let tol = tolerance(r_start);
            if !((r_end - r_start).abs() <= tol) {
                return Err(ArcProblem::EndNotOnCircle {
                    r_start,
                    r_end,
                    tolerance: tol,
                });
            }
            match chord.try_normalize(0.0) {
                Some(dir) if chord_len > 0.0 => c + dir * (chord_len / 2.0 - c.dot(&dir)),
                _ => c,
            }
        }
        CentreSpec::Radius(r) => {
            let radius = r.abs();
            if !(radius >= MIN_RADIUS) {
                return Err(ArcProblem::ZeroRadius);
            }
            if !(chord_len >= MIN_CHORD) {
                return Err(ArcProblem::RFullCircle);
            }
            let half = chord_len / 2.0;
            if radius < half && half - radius > tolerance(radius) {
                return Err(ArcProblem::RadiusTooSmall {
                    radius,
                    half_chord: half,
                });
            }
            let height = (radius * radius - half * half).max(0.0).sqrt();
            let dir = chord / chord_len;
            // Travelling counter-clockwise about `axis`, the centre of the
            // shorter arc lies to the left of the chord.
            let left = axis.cross(&dir);
            let side = if r > 0.0 { 1.0 } else { -1.0 };
            dir * half + left * (height * side)
        }
    };
    let r0 = -centre_rel;
    let r1 = chord - centre_rel;
    let mut sweep = axis.dot(&r0.cross(&r1)).atan2(r0.dot(&r1));
    if sweep <= 0.0 {
        sweep += TAU;
    }
    let radius = r0.norm();
    if !(radius >= MIN_RADIUS && sweep.is_finite()) {
        return Err(ArcProblem::ZeroRadius);
    }
    Ok(ArcGeometry {
        centre: start + centre_rel,
        radius,
        sweep,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    // Tolerances 1e-12: double-precision geometry on values of order 1.

    #[test]
    fn offsets_both_directions() {
        let z = Vector3::z();
        let ccw = build_arc(
            z,
            false,
            v(1., 0., 0.),
            v(0., 1., 0.),
            CentreSpec::Offset(v(-1., 0., 0.)),
        )
        .unwrap();
        assert!((ccw.sweep - FRAC_PI_2).abs() < 1e-12);
        assert!((ccw.centre - Vector3::zeros()).norm() < 1e-12);
        let cw = build_arc(
            z,
            true,
            v(1., 0., 0.),
            v(0., 1., 0.),
            CentreSpec::Offset(v(-1., 0., 0.)),
        )
        .unwrap();
        assert!((cw.sweep - 3.0 * FRAC_PI_2).abs() < 1e-12);
        let full = build_arc(
            z,
            true,
            v(1., 0., 0.),
            v(1., 0., 0.),
            CentreSpec::Offset(v(-1., 0., 0.)),
        )
        .unwrap();
        assert!((full.sweep - TAU).abs() < 1e-12);
    }

    #[test]
    fn radius_form_short_and_long() {
        let z = Vector3::z();
        let (a, b) = (v(1., 0., 0.), v(0., 1., 0.));
        let short = build_arc(z, false, a, b, CentreSpec::Radius(1.0)).unwrap();
        assert!((short.sweep - FRAC_PI_2).abs() < 1e-12);
        assert!(short.centre.norm() < 1e-12);
        let long = build_arc(z, false, a, b, CentreSpec::Radius(-1.0)).unwrap();
        assert!((long.sweep - 3.0 * FRAC_PI_2).abs() < 1e-12);
        assert!((long.centre - v(1., 1., 0.)).norm() < 1e-12);
        let cw_short = build_arc(z, true, a, b, CentreSpec::Radius(1.0)).unwrap();
        assert!((cw_short.centre - v(1., 1., 0.)).norm() < 1e-12);
        assert!((cw_short.sweep - FRAC_PI_2).abs() < 1e-12);
        let half = build_arc(
            z,
            false,
            v(1., 0., 0.),
            v(-1., 0., 0.),
            CentreSpec::Radius(1.0),
        )
        .unwrap();
        assert!((half.sweep - PI).abs() < 1e-9);
    }

    #[test]
    fn other_planes_follow_linuxcnc_directions() {
        // G18 (normal +Y): clockwise from +X goes towards +Z.
        let g18 = build_arc(
            Vector3::y(),
            true,
            v(1., 0., 0.),
            v(0., 0., 1.),
            CentreSpec::Offset(v(-1., 0., 0.)),
        )
        .unwrap();
        assert!((g18.sweep - FRAC_PI_2).abs() < 1e-12);
        // G19 (normal +X): clockwise from +Y goes towards -Z.
        let g19 = build_arc(
            Vector3::x(),
            true,
            v(0., 1., 0.),
            v(0., 0., -1.),
            CentreSpec::Offset(v(0., -1., 0.)),
        )
        .unwrap();
        assert!((g19.sweep - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn refusals() {
        let z = Vector3::z();
        let (a, b) = (v(0.01, 0., 0.), v(0., 0.01, 0.));
        assert_eq!(
            build_arc(z, false, a, b, CentreSpec::Offset(Vector3::zeros())),
            Err(ArcProblem::ZeroRadius)
        );
        assert!(matches!(
            build_arc(
                z,
                false,
                a,
                v(0., 0.0101, 0.),
                CentreSpec::Offset(v(-0.01, 0., 0.))
            ),
            Err(ArcProblem::EndNotOnCircle { .. })
        ));
        // 1 µm off is within the 2 µm tolerance; the centre is adjusted.
        let near = build_arc(
            z,
            false,
            a,
            v(0., 0.010001, 0.),
            CentreSpec::Offset(v(-0.01, 0., 0.)),
        )
        .unwrap();
        assert!((near.radius - (near.centre - v(0., 0.010001, 0.)).norm()).abs() < 1e-15);
        assert_eq!(
            build_arc(z, false, a, a, CentreSpec::Radius(0.01)),
            Err(ArcProblem::RFullCircle)
        );
        assert!(matches!(
            build_arc(z, false, a, b, CentreSpec::Radius(0.005)),
            Err(ArcProblem::RadiusTooSmall { .. })
        ));
        assert_eq!(
            build_arc(z, false, a, b, CentreSpec::Radius(0.0)),
            Err(ArcProblem::ZeroRadius)
        );
    }
}

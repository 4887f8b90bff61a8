//! The forming curve: an inward Archimedean spiral on a horizontal plane, parametrised by
//! arc length s.
//!
//! With `b = pitch / (2 pi)` and the winding angle `u >= 0` (how far the curve has turned
//! from its start), the radius and the polar angle about the centre are
//!
//! ```text
//! r(u) = r_start - b u,        phi(u) = phi_start + sigma u     (sigma = +1 counterclockwise)
//! p(u) = centre + r (cos phi, sin phi, 0)
//! ```
//!
//! so each turn moves the curve inward by one pitch. Its arc length is closed-form in
//! `rho = r / b`: `ds = b sqrt(1 + rho^2) d(-rho)`, so `s = b (F(rho_start) - F(rho))`
//! with `F(rho) = (rho sqrt(1 + rho^2) + asinh rho) / 2`; [`Spiral::at`] inverts it by
//! Newton's method (monotone, two iterations from a close start, no allocation).
//!
//! Along s, with `h = sqrt(r^2 + b^2)`:
//!
//! ```text
//! heading    psi(s)  = phi + sigma (pi/2 + atan(b / r))          tangent T = (cos psi, sin psi, 0)
//! curvature  kappa   = dpsi/ds = sigma (r^2 + 2 b^2) / h^3       (signed, + turning left)
//! its rate   dkappa/ds = sigma b r (r^2 + 4 b^2) / h^6
//! ```
//!
//! The curvature grows toward the centre (`~ 1/r` for `r >> b`), which is why the spiral
//! stops at an end radius: at the feed velocity v_r the heading turns at `v_r kappa`.

use super::PathError;
use nalgebra::Vector3;
use std::f64::consts::{FRAC_PI_2, TAU};

/// Sense of travel, seen from above (from +z of the world looking down).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Turn {
    Clockwise,
    Counterclockwise,
}

impl Turn {
    /// sigma: +1 counterclockwise, -1 clockwise.
    pub fn sign(self) -> f64 {
        match self {
            Turn::Counterclockwise => 1.0,
            Turn::Clockwise => -1.0,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Turn::Clockwise => "clockwise",
            Turn::Counterclockwise => "counterclockwise",
        }
    }
}

/// The geometry of the curve at one arc length, world frame, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    /// Arc length from the start, m.
    pub arc_length: f64,
    /// Distance from the spiral's centre, m.
    pub radius: f64,
    /// The point, m.
    pub position: Vector3<f64>,
    /// Unit tangent in the direction of travel (horizontal).
    pub tangent: Vector3<f64>,
    /// Unit normal `z x T`, to the left of the travel (horizontal).
    pub normal: Vector3<f64>,
    /// psi: angle of the tangent from +x of the world, rad, continuous along the curve
    /// (not wrapped).
    pub heading: f64,
    /// kappa = dpsi/ds, 1/m, signed (+ turning left, counterclockwise).
    pub curvature: f64,
    /// dkappa/ds, 1/m^2.
    pub curvature_rate: f64,
}

/// An inward Archimedean spiral (see the module docs). Constant after construction.
#[derive(Clone, Debug, PartialEq)]
pub struct Spiral {
    centre: Vector3<f64>,
    start_radius: f64,
    end_radius: f64,
    pitch: f64,
    start_angle: f64,
    turn: Turn,
    /// b = pitch / (2 pi), m.
    b: f64,
    rho_start: f64,
    rho_end: f64,
    f_start: f64,
    length: f64,
}

/// `F(rho) = (rho sqrt(1 + rho^2) + asinh rho) / 2`, the arc length of `r = b u` from the
/// pole in units of b, and its slope `F'(rho) = sqrt(1 + rho^2)`.
///
/// Both share the one square root: for `rho >= 1`, `asinh rho = ln(rho + sqrt(1 + rho^2))`
/// (the argument is at least 2.4, so the logarithm keeps full relative precision), which
/// costs half of the library's `asinh` (a `log1p` and a square root of its own). Below 1
/// the library's `asinh` keeps its accuracy near zero.
fn arc_function_and_slope(rho: f64) -> (f64, f64) {
    let root = (1.0 + rho * rho).sqrt();
    let asinh = if rho >= 1.0 {
        (rho + root).ln()
    } else {
        rho.asinh()
    };
    (0.5 * (rho * root + asinh), root)
}

fn arc_function(rho: f64) -> f64 {
    arc_function_and_slope(rho).0
}

impl Spiral {
    /// A spiral from `start_radius` inward to `end_radius` (both > 0, start > end), one
    /// `pitch` (> 0) per turn, starting at polar angle `start_angle` (rad, from +x of the
    /// world) about `centre` (m, world; the curve lies in the plane z = centre.z).
    pub fn new(
        centre: Vector3<f64>,
        start_radius: f64,
        end_radius: f64,
        pitch: f64,
        start_angle: f64,
        turn: Turn,
    ) -> Result<Self, PathError> {
        let check = |name: &'static str, value: f64, ok: bool, reason: &'static str| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(PathError::Parameter {
                    name,
                    value,
                    reason,
                })
            }
        };
        for (name, value) in [
            ("centre.x", centre.x),
            ("centre.y", centre.y),
            ("centre.z", centre.z),
        ] {
            check(name, value, true, "must be a finite number")?;
        }
        check("pitch", pitch, pitch > 0.0, "must be positive")?;
        check(
            "end_radius",
            end_radius,
            end_radius > 0.0,
            "must be positive",
        )?;
        check(
            "start_radius",
            start_radius,
            start_radius > end_radius,
            "must be larger than the end radius (the spiral runs inward)",
        )?;
        check("start_angle", start_angle, true, "must be a finite number")?;
        let b = pitch / TAU;
        let rho_start = start_radius / b;
        let rho_end = end_radius / b;
        let f_start = arc_function(rho_start);
        let length = b * (f_start - arc_function(rho_end));
        Ok(Self {
            centre,
            start_radius,
            end_radius,
            pitch,
            start_angle,
            turn,
            b,
            rho_start,
            rho_end,
            f_start,
            length,
        })
    }

    /// Total arc length, m.
    pub fn length(&self) -> f64 {
        self.length
    }

    pub fn centre(&self) -> Vector3<f64> {
        self.centre
    }

    pub fn start_radius(&self) -> f64 {
        self.start_radius
    }

    pub fn end_radius(&self) -> f64 {
        self.end_radius
    }

    pub fn pitch(&self) -> f64 {
        self.pitch
    }

    pub fn turn(&self) -> Turn {
        self.turn
    }

    /// Number of turns from start to end.
    pub fn turns(&self) -> f64 {
        (self.start_radius - self.end_radius) / self.pitch
    }

    /// `rho = r / b` at arc length s (clamped to [0, length]): the root of
    /// `b (F(rho_start) - F(rho)) = s`. F is increasing and convex, so Newton's method
    /// converges monotonically once right of the root, and one step from any point lands
    /// there.
    ///
    /// The start uses `F(rho) = rho^2 / 2 + ln(2 rho) / 2 + 1/4 + O(1 / rho^2)`: matched at
    /// rho_start, `rho^2 = rho_start^2 - 2 s / b + ln(rho_start / rho)`. The first guess
    /// drops the logarithm (off by ~ln(rho_start / rho) / (2 rho)); putting it back with the
    /// first guess inside leaves at most 5e-8 relative for Table 1's spiral (rho 43 to 71;
    /// measured), so one Newton step reaches rounding (quadratic convergence) and a second
    /// confirms it.
    fn rho_at(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, self.length);
        let target = self.f_start - s / self.b;
        let coarse = (self.rho_start * self.rho_start - 2.0 * s / self.b).max(0.0);
        let guess = if coarse > 1.0 {
            coarse + 0.5 * (self.rho_start * self.rho_start / coarse).ln()
        } else {
            coarse
        };
        let mut rho = guess.sqrt().max(self.rho_end);
        for _ in 0..60 {
            let (value, slope) = arc_function_and_slope(rho);
            let step = (value - target) / slope;
            rho -= step;
            if step.abs() <= 4.0 * f64::EPSILON * rho.max(1.0) {
                break;
            }
        }
        rho.clamp(self.rho_end, self.rho_start)
    }

    /// The curve at arc length `s` (m, clamped to [0, length]).
    pub fn at(&self, s: f64) -> CurvePoint {
        let sigma = self.turn.sign();
        let b = self.b;
        let rho = self.rho_at(s);
        let r = b * rho;
        let u = self.rho_start - rho;
        let phi = self.start_angle + sigma * u;
        // atan(b / r) = atan(1 / rho): the tangent leans inward by this angle from the
        // circle's direction.
        let heading = phi + sigma * (FRAC_PI_2 + (1.0 / rho).atan());
        let (sin_psi, cos_psi) = heading.sin_cos();
        let (sin_phi, cos_phi) = phi.sin_cos();
        let h2 = r * r + b * b;
        let h = h2.sqrt();
        CurvePoint {
            arc_length: s.clamp(0.0, self.length),
            radius: r,
            position: self.centre + Vector3::new(r * cos_phi, r * sin_phi, 0.0),
            tangent: Vector3::new(cos_psi, sin_psi, 0.0),
            normal: Vector3::new(-sin_psi, cos_psi, 0.0),
            heading,
            curvature: sigma * (r * r + 2.0 * b * b) / (h2 * h),
            curvature_rate: sigma * b * r * (r * r + 4.0 * b * b) / (h2 * h2 * h2),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spiral(turn: Turn) -> Spiral {
        Spiral::new(
            Vector3::new(1.3, -0.136, 0.762),
            0.025,
            0.015,
            0.0022,
            0.4,
            turn,
        )
        .unwrap()
    }

    #[test]
    fn arc_length_inverse_is_exact() {
        // Numerically integrate |dp/du| = sqrt(r^2 + b^2) over u by Simpson's rule and compare
        // the total with the closed form; Simpson with 20000 panels on a smooth integrand of
        // this size is exact to ~1e-15 m.
        let sp = spiral(Turn::Clockwise);
        let b = sp.b;
        let u_end = sp.rho_start - sp.rho_end;
        let n = 20_000;
        let du = u_end / n as f64;
        let f = |u: f64| ((sp.start_radius - b * u).powi(2) + b * b).sqrt();
        let mut sum = f(0.0) + f(u_end);
        for i in 1..n {
            sum += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * du);
        }
        let length = sum * du / 3.0;
        assert!(
            (length - sp.length()).abs() < 1e-12,
            "{length} vs {}",
            sp.length()
        );
        // Newton returns the start and the end radius at s = 0 and s = length.
        assert!((sp.at(0.0).radius - 0.025).abs() < 1e-17);
        assert!((sp.at(sp.length()).radius - 0.015).abs() < 1e-16);
    }

    #[test]
    fn the_shared_root_form_of_asinh_is_the_librarys() {
        // ln(rho + sqrt(1 + rho^2)) against the library's asinh over the range the spirals
        // use (and the switch at 1): F differs by a few roundings, so 4 ulp relative.
        for i in 0..=4000 {
            let rho = 1.0 + 0.05 * i as f64;
            let (value, slope) = arc_function_and_slope(rho);
            let reference = 0.5 * (rho * (1.0 + rho * rho).sqrt() + rho.asinh());
            assert!(
                (value - reference).abs() <= 4.0 * f64::EPSILON * reference,
                "rho = {rho}: {value} vs {reference}"
            );
            assert_eq!(slope, (1.0 + rho * rho).sqrt());
        }
    }

    #[test]
    fn the_inverse_arc_length_is_exact_inside() {
        // b (F(rho_start) - F(rho(s))) = s: F' = sqrt(1 + rho^2) ~ 70 turns a rounding of rho
        // (~1e-14) into ~1e-12 of F, times b = 3.5e-4 m: ~4e-16 m; bound 1e-14 m. Both
        // senses of travel, from the start radius to the end; the start alone (no Newton
        // step, up to 5e-8 relative in rho) misses by up to 3.2e-8 m (measured).
        for turn in [Turn::Clockwise, Turn::Counterclockwise] {
            let sp = spiral(turn);
            for i in 0..=997 {
                let s = sp.length() * i as f64 / 997.0;
                let rho = sp.rho_at(s);
                let back = sp.b * (sp.f_start - arc_function(rho));
                assert!((back - s).abs() < 1e-14, "s = {s}: {back}");
            }
        }
    }

    #[test]
    fn tangent_and_curvature_match_finite_differences() {
        // Central differences with step 1e-6 m: truncation ~h^2 |p'''| ~ 1e-12 * 1/r^2
        // ~ 4e-9 relative, rounding ~1e-16 * 1.3 m / 1e-6 m ~ 1e-10. Tolerance 1e-7.
        for turn in [Turn::Clockwise, Turn::Counterclockwise] {
            let sp = spiral(turn);
            let h = 1e-6;
            for i in 1..40 {
                let s = sp.length() * i as f64 / 40.0;
                let c = sp.at(s);
                let (a, z) = (sp.at(s - h), sp.at(s + h));
                let tangent = (z.position - a.position) / (2.0 * h);
                assert!((tangent - c.tangent).norm() < 1e-7, "{turn:?} s = {s}");
                let curvature = (z.heading - a.heading) / (2.0 * h);
                assert!((curvature - c.curvature).abs() < 1e-7 * c.curvature.abs());
                let rate = (z.curvature - a.curvature) / (2.0 * h);
                assert!((rate - c.curvature_rate).abs() < 1e-5 * c.curvature_rate.abs());
                // d^2 p / ds^2 = kappa N.
                let second = (z.position - 2.0 * c.position + a.position) / (h * h);
                assert!((second - c.curvature * c.normal).norm() < 1e-3 * c.curvature.abs());
            }
        }
    }

    #[test]
    fn clockwise_spiral_turns_right_and_inward() {
        let sp = spiral(Turn::Clockwise);
        let p = sp.at(0.3 * sp.length());
        assert!(p.curvature < 0.0);
        // Radius shrinks by one pitch per turn: after a full turn of the polar angle.
        let turns = sp.turns();
        assert!((turns - (0.025 - 0.015) / 0.0022).abs() < 1e-12);
        // The centre lies to the right of the travel.
        let to_centre = sp.centre() - p.position;
        assert!(to_centre.dot(&p.normal) < 0.0);
    }

    #[test]
    fn bad_parameters_are_refused() {
        let c = Vector3::zeros();
        assert!(Spiral::new(c, 0.01, 0.02, 0.002, 0.0, Turn::Clockwise).is_err());
        assert!(Spiral::new(c, 0.03, 0.0, 0.002, 0.0, Turn::Clockwise).is_err());
        assert!(Spiral::new(c, 0.03, 0.01, f64::NAN, 0.0, Turn::Clockwise).is_err());
        assert!(Spiral::new(c, 0.03, 0.01, -0.002, 0.0, Turn::Clockwise).is_err());
    }
}

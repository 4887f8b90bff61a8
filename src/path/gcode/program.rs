//! The parsed geometry: a list of moves in program coordinates (metres).

use nalgebra::Vector3;

/// Spindle state (M3, M4, M5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Spindle {
    #[default]
    Off,
    Clockwise,
    CounterClockwise,
}

/// The shape of a move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MoveKind {
    /// G0: straight line at the rapid feed.
    Rapid,
    /// G1: straight line at the programmed feed.
    Linear,
    /// G2/G3: circular arc in the selected plane, possibly helical (a linear
    /// motion along the plane normal proportional to the swept angle).
    Arc {
        /// Centre, at the start point's height along the normal (m).
        centre: Vector3<f64>,
        /// Unit plane normal (+Z for G17, +Y for G18, +X for G19).
        normal: Vector3<f64>,
        /// Seen from the positive end of `normal` (G2).
        clockwise: bool,
        /// Radius (m).
        radius: f64,
        /// Swept angle (rad), in (0, 2π].
        sweep_rad: f64,
    },
}

/// One motion of the program.
#[derive(Debug, Clone, PartialEq)]
pub struct Move {
    pub kind: MoveKind,
    /// Start point (m, program coordinates): the previous move's end.
    pub start: Vector3<f64>,
    /// End point (m, program coordinates).
    pub end: Vector3<f64>,
    /// Programmed feed (m/s); `None` for rapids.
    pub feed_m_per_s: Option<f64>,
    /// Last programmed spindle speed (rpm), if any.
    pub spindle_rpm: Option<f64>,
    pub spindle: Spindle,
    /// The line's `N` number if it has one, else `file_line`.
    pub label: u32,
    /// 1-based line number in the file.
    pub file_line: u32,
}

/// A point on a move's path at arc length `s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// Position (m).
    pub position: Vector3<f64>,
    /// Unit tangent in the direction of travel (zero only for a degenerate,
    /// zero-length move built by hand).
    pub tangent: Vector3<f64>,
    /// Curvature (1/m), 0 on lines.
    pub curvature: f64,
    /// Unit principal normal (towards the centre of curvature), zero on lines.
    pub normal: Vector3<f64>,
}

/// The parsed program.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    /// Moves in order; zero-length moves are dropped.
    pub moves: Vec<Move>,
    /// One line per ignored word, naming `file:line:column` and the word.
    pub warnings: Vec<String>,
    /// Tool position before the first move (m): the end point of the first
    /// motion line, which must give X, Y and Z (see the module doc).
    pub start: Vector3<f64>,
    /// The file name given to the parser (used in later messages).
    pub file: String,
}

/// Removes from `v` its component along the unit vector `n`.
fn in_plane(v: Vector3<f64>, n: &Vector3<f64>) -> Vector3<f64> {
    v - n * n.dot(&v)
}

impl Move {
    /// True for G0 moves.
    pub fn is_rapid(&self) -> bool {
        matches!(self.kind, MoveKind::Rapid)
    }

    /// Motion along the arc normal from start to end (m), 0 for lines.
    fn rise(&self) -> f64 {
        match self.kind {
            MoveKind::Arc { normal, .. } => normal.dot(&(self.end - self.start)),
            _ => 0.0,
        }
    }

    /// Path length (m). For a helical arc: sqrt((r·sweep)² + rise²).
    pub fn length(&self) -> f64 {
        match self.kind {
            MoveKind::Rapid | MoveKind::Linear => (self.end - self.start).norm(),
            MoveKind::Arc {
                radius, sweep_rad, ..
            } => (radius * sweep_rad).hypot(self.rise()),
        }
    }

    /// Position, tangent and curvature at arc length `s` from the start;
    /// `s` is clamped to `[0, length]` (NaN counts as 0). At `s = length` the
    /// position is exactly `end`.
    pub fn point_at(&self, s: f64) -> PathPoint {
        let length = self.length();
        let s = if s > 0.0 { s.min(length) } else { 0.0 };
        let zero = Vector3::zeros();
        if !(length > 0.0 && length.is_finite()) {
            return PathPoint {
                position: self.start,
                tangent: zero,
                curvature: 0.0,
                normal: zero,
            };
        }
        let fraction = s / length;
        match self.kind {
            MoveKind::Rapid | MoveKind::Linear => {
                let chord = self.end - self.start;
                PathPoint {
                    position: if s >= length {
                        self.end
                    } else {
                        self.start + chord * fraction
                    },
                    tangent: chord / length,
                    curvature: 0.0,
                    normal: zero,
                }
            }
            MoveKind::Arc {
                centre,
                normal,
                clockwise,
                sweep_rad,
                ..
            } => {
                let axis = if clockwise { -normal } else { normal };
                let r0 = in_plane(self.start - centre, &normal);
                let r90 = axis.cross(&r0);
                let phi = sweep_rad * fraction;
                let (sin, cos) = phi.sin_cos();
                let radial = r0 * cos + r90 * sin;
                let rise = self.rise();
                let position = if s >= length {
                    self.end
                } else {
                    centre + radial + normal * (rise * fraction)
                };
                let rate = sweep_rad / length; // dφ/ds
                let tangent = (r90 * cos - r0 * sin) * rate + normal * (rise / length);
                let tangent = tangent.try_normalize(0.0).unwrap_or(zero);
                let radius = r0.norm();
                let inward = if radius > 0.0 { -radial / radius } else { zero };
                PathPoint {
                    position,
                    tangent,
                    curvature: radius * rate * rate,
                    normal: inward,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arc(clockwise: bool, rise: f64) -> Move {
        // Quarter circle of radius 2 around the origin in XY, from +X.
        let end = if clockwise {
            Vector3::new(0.0, -2.0, rise)
        } else {
            Vector3::new(0.0, 2.0, rise)
        };
        Move {
            kind: MoveKind::Arc {
                centre: Vector3::zeros(),
                normal: Vector3::z(),
                clockwise,
                radius: 2.0,
                sweep_rad: std::f64::consts::FRAC_PI_2,
            },
            start: Vector3::new(2.0, 0.0, 0.0),
            end,
            feed_m_per_s: Some(0.01),
            spindle_rpm: None,
            spindle: Spindle::Off,
            label: 1,
            file_line: 1,
        }
    }

    #[test]
    fn arc_points_tangent_curvature() {
        // Tolerances 1e-12: plain double-precision trigonometry on values ~1.
        let m = arc(false, 0.0);
        let pi = std::f64::consts::PI;
        assert!((m.length() - pi).abs() < 1e-12);
        let mid = m.point_at(pi / 2.0);
        let h = 2f64.sqrt();
        assert!((mid.position - Vector3::new(h, h, 0.0)).norm() < 1e-12);
        assert!((mid.tangent - Vector3::new(-1.0, 1.0, 0.0) / h).norm() < 1e-12);
        assert!((mid.curvature - 0.5).abs() < 1e-12);
        assert!((mid.normal + mid.position / 2.0).norm() < 1e-12);
        assert_eq!(m.point_at(1e9).position, m.end);
        assert_eq!(m.point_at(f64::NAN).position, m.start);

        let cw = arc(true, 0.0);
        let q = cw.point_at(cw.length() / 2.0);
        assert!((q.position - Vector3::new(h, -h, 0.0)).norm() < 1e-12);

        // Helix: length sqrt((rθ)² + rise²), curvature r/(r² + c²), c = rise/θ.
        let hel = arc(false, 1.0);
        let theta = pi / 2.0;
        assert!((hel.length() - (2.0 * theta).hypot(1.0)).abs() < 1e-12);
        let c = 1.0 / theta;
        let p = hel.point_at(0.3);
        assert!((p.curvature - 2.0 / (4.0 + c * c)).abs() < 1e-12);
        assert!((p.tangent.norm() - 1.0).abs() < 1e-12);
        // The tangent matches a central difference of positions (step 1e-6,
        // truncation error ~ κ·h² ≈ 1e-13, rounding ~ 1e-16/1e-6 = 1e-10).
        let d = 1e-6;
        let fd = (hel.point_at(0.3 + d).position - hel.point_at(0.3 - d).position) / (2.0 * d);
        assert!((fd - p.tangent).norm() < 1e-8);
    }

    #[test]
    fn degenerate_move_does_not_panic() {
        let mut m = arc(false, 0.0);
        m.kind = MoveKind::Linear;
        m.end = m.start;
        let p = m.point_at(0.5);
        assert_eq!(p.position, m.start);
        assert_eq!(p.tangent, Vector3::zeros());
    }
}

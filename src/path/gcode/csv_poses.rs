//! Tool poses from a CSV table `t,x,y,z[,i,j,k]`, interpolated C2.
//!
//! Interpolation: a natural cubic spline through the positions, one per
//! coordinate. It is C2 (position, velocity and acceleration continuous),
//! passes exactly through every row, needs no derivative estimates (a
//! quintic Hermite would need finite-difference velocities and
//! accelerations, which amplify the noise of measured or rounded data) and
//! is the smoothest (least integrated squared acceleration) C2 interpolant.
//! Costs: the ends have zero acceleration ("natural"), and each row
//! influences its neighbours (decaying by ~1/3.7 per row). Solving is O(n)
//! (tridiagonal system, Thomas algorithm, stable since the system is
//! diagonally dominant). The tool axis, if given, is interpolated linearly
//! and re-normalised (C0: the axis is orientation, not a motion with
//! limits here). Outside the table's time range the pose is held: position
//! of the first/last row, zero velocity and acceleration.

use nalgebra::Vector3;

use super::error::{one_based, one_line, GcodeError, Location};

/// One pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    pub time: f64,
    /// m, m/s, m/s².
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
    /// Unit tool axis, if the table has one.
    pub axis: Option<Vector3<f64>>,
}

/// A parsed pose table with its spline.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseTable {
    times: Vec<f64>,
    positions: Vec<Vector3<f64>>,
    /// Second derivatives of the spline at the rows (m/s²).
    second: Vec<Vector3<f64>>,
    axes: Option<Vec<Vector3<f64>>>,
}

/// Accepted header names per column (case-insensitive).
const NAMES: [&[&str]; 7] = [
    &["t", "t_s"],
    &["x", "x_mm"],
    &["y", "y_mm"],
    &["z", "z_mm"],
    &["i"],
    &["j"],
    &["k"],
];

/// The fastest step between two rows, m/s: a G-code feed's bound, 1 000 000 mm/min.
const MAX_ROW_SPEED_M_PER_S: f64 = 1e6 * 1e-3 / 60.0;

/// Reads a pose table: a header naming the columns (`t,x,y,z` or
/// `t,x,y,z,i,j,k`; `t_s`, `x_mm`, ... also accepted), then one row per
/// pose: t in s, x y z in mm, i j k the tool axis (normalised here; it must
/// not be zero). Times strictly increasing, all values finite, no step between
/// rows faster than [`MAX_ROW_SPEED_M_PER_S`]. Blank lines and lines starting
/// with `#` are skipped.
pub fn parse_pose_csv(text: &str, file: &str) -> Result<PoseTable, GcodeError> {
    // Spreadsheets save CSV with a byte-order mark before the header.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut columns = 0usize;
    let mut times = Vec::new();
    let mut positions = Vec::new();
    let mut axes = Vec::new();
    let mut last_line = 1;
    for (index, raw) in text.split('\n').enumerate() {
        let line_no = one_based(index);
        if !raw.trim().is_empty() {
            last_line = line_no; // end-of-file errors name the last non-blank line
        }
        let raw = raw.strip_suffix('\r').unwrap_or(raw);
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        // Fields with their 1-based character columns.
        let mut fields = Vec::new();
        let mut column = 0usize;
        for field in raw.split(',') {
            let lead = field.chars().take_while(|c| c.is_whitespace()).count();
            fields.push((field.trim(), one_based(column + lead)));
            column += field.chars().count() + 1;
        }
        let at = |col: u32| Location::new(file, line_no, col);
        if columns == 0 {
            let header_error = |col, reason| GcodeError::CsvHeader {
                at: at(col),
                text: one_line(trimmed),
                reason,
            };
            if fields.len() != 4 && fields.len() != 7 {
                return Err(header_error(1, "expected 4 or 7 named columns"));
            }
            for ((name, col), allowed) in fields.iter().zip(NAMES) {
                if !allowed.iter().any(|a| a.eq_ignore_ascii_case(name)) {
                    return Err(header_error(
                        *col,
                        "unexpected column name (a header line is required)",
                    ));
                }
            }
            columns = fields.len();
            continue;
        }
        if fields.len() != columns {
            return Err(GcodeError::CsvValue {
                at: at(1),
                text: one_line(trimmed),
                reason: if columns == 4 {
                    "expected 4 values t,x,y,z"
                } else {
                    "expected 7 values t,x,y,z,i,j,k"
                },
            });
        }
        let mut values = [0.0f64; 7];
        for ((text, col), slot) in fields.iter().zip(values.iter_mut()) {
            let value_error = |reason| GcodeError::CsvValue {
                at: at(*col),
                text: one_line(text),
                reason,
            };
            let v: f64 = text.parse().map_err(|_| value_error("not a number"))?;
            if !v.is_finite() {
                return Err(value_error("not a finite number"));
            }
            *slot = v;
        }
        let [t, x, y, z, i, j, k] = values;
        let t_col = fields.first().map_or(1, |f| f.1);
        if let Some(&previous) = times.last() {
            if !(t > previous) {
                return Err(GcodeError::CsvTimeOrder {
                    at: at(t_col),
                    text: one_line(fields.first().map_or("", |f| f.0)),
                    previous,
                });
            }
        }
        let position = Vector3::new(x, y, z) * 1e-3;
        if let (Some(&t0), Some(p0)) = (times.last(), positions.last()) {
            // The bound of a G-code feed (1 000 000 mm/min): rows closer in time than the
            // tool can travel would make the spline swing far outside the part.
            let step: Vector3<f64> = position - p0;
            let speed = step.norm() / (t - t0);
            if speed > MAX_ROW_SPEED_M_PER_S {
                return Err(GcodeError::CsvValue {
                    at: at(t_col),
                    text: one_line(trimmed),
                    reason: "the step from the previous row is faster than 1000000 mm/min \
                             (16.7 m/s): times too close together, or positions in the \
                             wrong unit (the table is in mm and s)",
                });
            }
        }
        times.push(t);
        positions.push(position);
        if columns == 7 {
            let axis_col = fields.get(4).map_or(1, |f| f.1);
            match Vector3::new(i, j, k).try_normalize(1e-9) {
                Some(axis) => axes.push(axis),
                None => {
                    return Err(GcodeError::CsvValue {
                        at: at(axis_col),
                        text: one_line(trimmed),
                        reason: "the tool axis i,j,k is zero",
                    });
                }
            }
        }
    }
    let eof = Location::new(file, last_line, 1);
    if columns == 0 {
        return Err(GcodeError::CsvHeader {
            at: eof,
            text: String::new(),
            reason: "the file is empty",
        });
    }
    if times.is_empty() {
        return Err(GcodeError::CsvValue {
            at: eof,
            text: String::new(),
            reason: "the table has no rows",
        });
    }
    if times.len() < 2 {
        return Err(GcodeError::CsvValue {
            at: eof,
            text: String::new(),
            reason: "the table has one row: a path needs at least two (a start and an end)",
        });
    }
    let second = natural_spline(&times, &positions);
    if !second.iter().all(|m| m.iter().all(|c| c.is_finite())) {
        return Err(GcodeError::CsvValue {
            at: eof,
            text: String::new(),
            reason: "values too extreme for the spline (times too close for the positions)",
        });
    }
    Ok(PoseTable {
        times,
        positions,
        second,
        axes: (columns == 7).then_some(axes),
    })
}

/// Second derivatives of the natural cubic spline through (t, y): M₀ = Mₙ = 0
/// and hᵢ₋₁Mᵢ₋₁ + 2(hᵢ₋₁+hᵢ)Mᵢ + hᵢMᵢ₊₁ = 6((yᵢ₊₁−yᵢ)/hᵢ − (yᵢ−yᵢ₋₁)/hᵢ₋₁).
fn natural_spline(t: &[f64], y: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let n = t.len();
    let mut m = vec![Vector3::zeros(); n];
    if n < 3 {
        return m;
    }
    // Forward sweep over the interior rows: c' (super-diagonal) and d'.
    let mut c_prime = Vec::with_capacity(n);
    let mut d_prime: Vec<Vector3<f64>> = Vec::with_capacity(n);
    let knots = t.windows(3).zip(y.windows(3));
    for (tw, yw) in knots {
        let (&[t0, t1, t2], &[y0, y1, y2]) = (tw, yw) else {
            continue;
        };
        let (h0, h1) = (t1 - t0, t2 - t1);
        let rhs = ((y2 - y1) / h1 - (y1 - y0) / h0) * 6.0;
        let (c_prev, d_prev) = match (c_prime.last(), d_prime.last()) {
            (Some(&c), Some(&d)) => (c, d),
            _ => (0.0, Vector3::zeros()),
        };
        let denom = 2.0 * (h0 + h1) - h0 * c_prev;
        c_prime.push(h1 / denom);
        d_prime.push((rhs - d_prev * h0) / denom);
    }
    // Back substitution into m[1..n-1].
    let mut next = Vector3::zeros();
    for ((slot, c), d) in m
        .iter_mut()
        .skip(1)
        .take(n - 2)
        .rev()
        .zip(c_prime.iter().rev())
        .zip(d_prime.iter().rev())
    {
        next = d - next * *c;
        *slot = next;
    }
    m
}

impl PoseTable {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// The rows' times (s), strictly increasing.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The rows' positions (m).
    pub fn positions(&self) -> &[Vector3<f64>] {
        &self.positions
    }

    /// The rows' unit tool axes, when the table has them.
    pub fn axes(&self) -> Option<&[Vector3<f64>]> {
        self.axes.as_deref()
    }

    /// First and last time (s).
    pub fn time_range(&self) -> (f64, f64) {
        (
            self.times.first().copied().unwrap_or(0.0),
            self.times.last().copied().unwrap_or(0.0),
        )
    }

    /// The pose at time `t` (s); held outside the table's range.
    pub fn at(&self, t: f64) -> PoseSample {
        let zero = Vector3::zeros();
        let (t_first, t_last) = self.time_range();
        let hold = |row: usize| PoseSample {
            time: t,
            position: self.positions.get(row).copied().unwrap_or(zero),
            velocity: zero,
            acceleration: zero,
            axis: self.axes.as_ref().and_then(|a| a.get(row).copied()),
        };
        if !(t > t_first) {
            return hold(0);
        }
        if t >= t_last {
            return hold(self.len().saturating_sub(1));
        }
        let i = self.times.partition_point(|&x| x <= t).saturating_sub(1);
        let row = |k: usize| {
            Some((
                *self.times.get(k)?,
                *self.positions.get(k)?,
                *self.second.get(k)?,
            ))
        };
        let (Some((t0, y0, m0)), Some((t1, y1, m1))) = (row(i), row(i + 1)) else {
            return hold(0);
        };
        let h = t1 - t0;
        let (a, b) = (t1 - t, t - t0);
        let c0 = y0 / h - m0 * (h / 6.0);
        let c1 = y1 / h - m1 * (h / 6.0);
        let position =
            m0 * (a * a * a / (6.0 * h)) + m1 * (b * b * b / (6.0 * h)) + c0 * a + c1 * b;
        let velocity = m1 * (b * b / (2.0 * h)) - m0 * (a * a / (2.0 * h)) + c1 - c0;
        let acceleration = m0 * (a / h) + m1 * (b / h);
        let axis = self.axes.as_ref().and_then(|axes| {
            let (p, q) = (axes.get(i)?, axes.get(i + 1)?);
            (p * (a / h) + q * (b / h))
                .try_normalize(1e-12)
                .or(Some(*p))
        });
        PoseSample {
            time: t,
            position,
            velocity,
            acceleration,
            axis,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_byte_order_mark_is_skipped_and_one_row_is_no_path() {
        let text = "t,x,y,z\n0,0,0,0\n1,10,0,0\n";
        let marked = parse_pose_csv(&format!("\u{feff}{text}"), "p.csv").unwrap();
        assert_eq!(marked.len(), 2);
        let fast = parse_pose_csv("t,x,y,z\n0,0,0,0\n1e-12,1,0,0\n", "fast.csv").unwrap_err();
        assert!(fast.to_string().contains("fast.csv:3:1"), "{fast}");
        assert!(fast.to_string().contains("1000000 mm/min"), "{fast}");
        let one = parse_pose_csv("t,x,y,z\n0,0,0,0\n", "one.csv").unwrap_err();
        let message = one.to_string();
        assert!(message.contains("one.csv"), "{message}");
        assert!(message.contains("at least two"), "{message}");
    }

    #[test]
    fn good_table_interpolates_c2() {
        let text = "# poses\nt,x,y,z,i,j,k\n0,0,0,0,0,0,1\n1,10,0,5,0,0,2\n2.5,20,10,5,0,1,1\n\n3,25,10,0,1,0,0\n";
        let table = parse_pose_csv(text, "p.csv").unwrap();
        assert_eq!(table.len(), 4);
        // Exact at the rows (up to rounding: 1e-15 m on values ~0.01 m).
        assert!((table.at(1.0).position - Vector3::new(0.01, 0.0, 0.005)).norm() < 1e-15);
        assert!((table.at(2.5).position - Vector3::new(0.02, 0.01, 0.005)).norm() < 1e-15);
        // Natural ends: zero acceleration at the first and last row.
        assert!(table.at(1e-12).acceleration.norm() < 1e-9);
        // C2 at an interior knot: both sides within 1e-6 of each other
        // (the step 1e-9 s times the largest jerk here, ~0.1 m/s³, is 1e-10).
        for knot in [1.0, 2.5] {
            let (l, r) = (table.at(knot - 1e-9), table.at(knot + 1e-9));
            assert!((l.velocity - r.velocity).norm() < 1e-6);
            assert!((l.acceleration - r.acceleration).norm() < 1e-6);
        }
        // Velocity is the derivative of position (central difference, step
        // 1e-5 s: truncation ~ jerk·h²/6 ≈ 1e-11, rounding ~ 1e-17/1e-5).
        let d = 1e-5;
        let fd = (table.at(1.7 + d).position - table.at(1.7 - d).position) / (2.0 * d);
        assert!((fd - table.at(1.7).velocity).norm() < 1e-9);
        let axis = table.at(0.5).axis.unwrap();
        assert!((axis.norm() - 1.0).abs() < 1e-12);
        assert_eq!(table.at(-5.0).velocity, Vector3::zeros());
        assert_eq!(table.at(99.0).position, table.at(3.0).position);
    }

    #[test]
    fn linear_data_stays_linear() {
        // A natural spline reproduces straight-line motion exactly.
        let text = "t_s,x_mm,y_mm,z_mm\n0,0,0,0\n1,2,0,0\n3,6,0,0\n3.5,7,0,0\n";
        let table = parse_pose_csv(text, "l.csv").unwrap();
        for t in [0.3, 1.5, 3.2] {
            let s = table.at(t);
            assert!((s.position.x - 0.002 * t).abs() < 1e-15);
            assert!((s.velocity.x - 0.002).abs() < 1e-14);
            assert!(s.acceleration.norm() < 1e-12);
            assert!(s.axis.is_none());
        }
    }

    #[test]
    fn malformed_tables() {
        let cases: &[(&str, &str, &str)] = &[
            ("", "CsvHeader", "f.csv:1:1"),
            ("0,0,0,0\n", "CsvHeader", "f.csv:1:1"),
            ("t,x,y\n", "CsvHeader", "f.csv:1:1"),
            ("t,x,q,z\n0,0,0,0\n", "CsvHeader", "f.csv:1:5"),
            ("t,x,y,z\n", "CsvValue", "f.csv:1:1"),
            ("t,x,y,z\n0,0,0\n", "CsvValue", "f.csv:2:1"),
            ("t,x,y,z\n0,0,abc,0\n", "CsvValue", "f.csv:2:5"),
            ("t,x,y,z\n0,0,NaN,0\n", "CsvValue", "f.csv:2:5"),
            ("t,x,y,z\n0,0,0,inf\n", "CsvValue", "f.csv:2:7"),
            ("t,x,y,z\n1,0,0,0\n1,0,0,0\n", "CsvTimeOrder", "f.csv:3:1"),
            (
                "t,x,y,z\n1,0,0,0\n 0.5,0,0,0\n",
                "CsvTimeOrder",
                "f.csv:3:2",
            ),
            ("t,x,y,z,i,j,k\n0,0,0,0,0,0,0\n", "CsvValue", "f.csv:2:9"),
        ];
        for (text, kind, place) in cases {
            let err = parse_pose_csv(text, "f.csv").expect_err(text);
            let name = format!("{err:?}");
            assert!(name.starts_with(kind), "{text:?}: {name}");
            let shown = err.to_string();
            assert!(shown.contains(place), "{text:?}: {shown}");
            assert!(!shown.contains('\n'), "{shown}");
        }
    }
}

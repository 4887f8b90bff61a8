//! Fixed-step sampling of a timed program to CSV.

use std::fmt::Write;

use super::schedule::TimedProgram;

/// At most this many rows are written; a smaller `dt` is raised to fit
/// (10 million rows is ~400 MB of text, more than any consumer wants).
pub const MAX_SAMPLE_ROWS: f64 = 1e7;

/// Samples every `dt` seconds from 0, plus a last row at the end time.
/// Header `t_s,x_mm,y_mm,z_mm,line`; positions in mm (program frame) with
/// 6 decimals (1 nm), time with 6 decimals (1 µs), `line` the move's label.
/// A `dt` that is not a positive finite number writes only the two end
/// rows.
pub fn sample_csv(timed: &TimedProgram, dt: f64) -> String {
    let duration = timed.duration();
    let mut out = String::from("t_s,x_mm,y_mm,z_mm,line\n");
    let mut row = |t: f64| {
        let s = timed.at(t);
        let p = s.position * 1000.0;
        // Writing to a String cannot fail.
        let _ = writeln!(out, "{:.6},{:.6},{:.6},{:.6},{}", t, p.x, p.y, p.z, s.label);
    };
    let dt = if dt > 0.0 && dt.is_finite() {
        dt.max(duration / MAX_SAMPLE_ROWS)
    } else {
        f64::INFINITY
    };
    row(0.0);
    let mut k = 1.0f64;
    loop {
        let t = k * dt;
        // Stop within 1 ns of the end: the end row follows anyway.
        if !(t < duration - 1e-9) {
            break;
        }
        row(t);
        k += 1.0;
    }
    row(duration);
    out
}

#[cfg(test)]
mod tests {
    use super::super::{parse_program, plan_program, MotionLimits};
    use super::*;

    #[test]
    fn csv_rows() {
        let p = parse_program("G0 X0 Y0 Z0\nN7 G1 X10 F600\n", "s.nc").unwrap();
        let timed = plan_program(&p, &MotionLimits::default()).unwrap();
        let csv = sample_csv(&timed, 0.1);
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("t_s,x_mm,y_mm,z_mm,line"));
        let rows: Vec<&str> = lines.collect();
        // 10 mm at 10 mm/s plus the S-curve ramps: a bit over 1 s.
        let expected = (timed.duration() / 0.1).ceil() as usize + 1;
        assert_eq!(rows.len(), expected);
        assert_eq!(rows.first(), Some(&"0.000000,0.000000,0.000000,0.000000,7"));
        assert!(rows
            .last()
            .is_some_and(|r| r.ends_with(",10.000000,0.000000,0.000000,7")));
        // Bad dt: the two end rows only.
        assert_eq!(sample_csv(&timed, f64::NAN).lines().count(), 3);
        assert_eq!(sample_csv(&timed, -1.0).lines().count(), 3);
    }
}

//! Planner tests on the acceptance program and on edge cases.

use nalgebra::Vector3;

use super::parse_tests::ACCEPTANCE;
use super::{parse_program, plan_program, GcodeError, MotionLimits, MoveKind, TimedProgram};

fn acceptance() -> TimedProgram {
    let p = parse_program(ACCEPTANCE, "acc.nc").unwrap();
    plan_program(&p, &MotionLimits::default()).unwrap()
}

/// Sample times every `dt` over the whole program.
fn times(timed: &TimedProgram, dt: f64) -> impl Iterator<Item = f64> {
    let n = (timed.duration() / dt).ceil() as usize;
    (0..=n).map(move |k| k as f64 * dt)
}

#[test]
fn arc_samples_lie_on_their_circle() {
    let timed = acceptance();
    let mut checked = 0;
    for t in times(&timed, 1e-3) {
        let s = timed.at(t);
        let mv = &timed.moves()[s.move_index];
        if let MoveKind::Arc { centre, radius, .. } = mv.kind {
            // 1e-9 m: the acceptance figure is 1 µm; the rotation keeps the
            // radius to ~1e-17 m, so any real error would show far above.
            let r = (s.position - centre).norm();
            assert!((r - radius).abs() < 1e-9, "t {t}: r {r} vs {radius}");
            checked += 1;
        }
    }
    assert!(checked > 1000);
}

#[test]
fn straight_moves_cruise_at_the_feed() {
    let timed = acceptance();
    // N50, N70, N110, N120 are long lines (30-50 mm, ≥ 1.5 s at their feed);
    // the ramps take < 0.05 s. In their middle half the speed is the feed:
    // 1e-9 relative (only rounding in evaluating the cruise polynomial).
    for index in [1, 3, 7, 8] {
        let mv = &timed.moves()[index];
        let feed = mv.feed_m_per_s.unwrap();
        let timing = timed.move_timing(index).unwrap();
        assert_eq!(timing.peak_speed, feed, "N{}", mv.label);
        let (t0, t1) = (timing.start_time, timing.end_time);
        for k in 0..=100 {
            let t = t0 + (t1 - t0) * (0.25 + 0.5 * k as f64 / 100.0);
            let speed = timed.at(t).velocity.norm();
            assert!(
                (speed - feed).abs() <= 1e-9 * feed,
                "N{} t {t}: {speed} vs {feed}",
                mv.label
            );
        }
    }
    // Corners are exact stops, tangent junctions keep the feed.
    let t = timed.timings();
    assert_eq!(t[0].exit_speed, 0.0, "plunge into the X line is a corner");
    assert_eq!(t[1].exit_speed, 1.2 / 60.0, "N50 into the tangent arc N60");
    assert_eq!(t[2].exit_speed, 1.2 / 60.0, "N60 into the tangent line N70");
    assert_eq!(t[3].exit_speed, 0.0, "N70 into N80 is a 90° corner");
    assert_eq!(
        t[8].exit_speed,
        40.0 * 0.0254 / 60.0,
        "N120 into tangent N130"
    );
    assert_eq!(t[0].entry_speed, 0.0);
    assert_eq!(t[10].exit_speed, 0.0);
}

#[test]
fn limits_hold_by_finite_differences() {
    let limits = MotionLimits::default();
    let timed = acceptance();
    let (a_max, j_max) = (limits.max_acceleration_m_per_s2, limits.max_jerk_m_per_s3);
    let speed = |t: f64| timed.at(t).velocity.norm();
    let h = 1e-3;
    let mut t = -0.01;
    while t < timed.duration() + 0.01 {
        let s = timed.at(t);
        // Reported values: the tangential and centripetal parts are within
        // the limit by construction; 1e-9 relative covers rounding.
        assert!(
            s.acceleration.norm() <= a_max * (1.0 + 1e-9),
            "t {t}: |a| {}",
            s.acceleration.norm()
        );
        // Second difference of the speed = a weighted mean (non-negative
        // B-spline weights over [t-h, t+h]) of the path jerk, valid because
        // the speed is C1 everywhere (every junction is at zero tangential
        // acceleration). So it is bounded by the jerk limit; rounding adds
        // ~4·1e-16·0.25 m/s / h² = 1e-10 m/s³, hence the 1e-6 margin.
        let jerk = (speed(t + h) - 2.0 * speed(t) + speed(t - h)) / (h * h);
        assert!(jerk.abs() <= j_max + 1e-6, "t {t}: jerk {jerk}");
        // Central difference of the speed: the mean of the tangential
        // acceleration over [t-h, t+h] (rounding ~1e-13 m/s²).
        let accel = (speed(t + h) - speed(t - h)) / (2.0 * h);
        assert!(accel.abs() <= a_max + 1e-6, "t {t}: accel {accel}");
        // Velocity difference quotient = mean of the acceleration vector, so
        // its norm is within the limit too (the program's smooth junctions
        // are exactly tangent, so the velocity has no direction jumps).
        let dv = (timed.at(t + h).velocity - timed.at(t - h).velocity) / (2.0 * h);
        assert!(
            dv.norm() <= a_max * (1.0 + 1e-6),
            "t {t}: |dv/dt| {}",
            dv.norm()
        );
        t += 0.37e-3; // not a multiple of anything in the program
    }
}

#[test]
fn reported_derivatives_match_finite_differences() {
    let timed = acceptance();
    let boundaries: Vec<f64> = timed.timings().iter().map(|m| m.start_time).collect();
    let h = 1e-5;
    for t in times(&timed, 2.3e-3) {
        // Skip samples within 2h of a move boundary: the centripetal
        // acceleration steps there where a line meets an arc.
        if boundaries.iter().any(|b| (t - b).abs() < 2.0 * h) || t < h || t > timed.duration() - h {
            continue;
        }
        let s = timed.at(t);
        let (before, after) = (timed.at(t - h), timed.at(t + h));
        // Central differences: truncation ≤ h²/6 · |d³p/dt³| (≤ 1e-9 here)
        // or, across a jerk switch inside [t-h, t+h], ≤ h·j = 5e-4 m/s² for
        // the acceleration and h²·a ≈ 2e-10 m/s for the velocity; rounding
        // ≤ 1e-16 · 0.1 m / h = 1e-12 m/s.
        let v_fd = (after.position - before.position) / (2.0 * h);
        assert!(
            (v_fd - s.velocity).norm() < 1e-8,
            "t {t}: v {v_fd:?} vs {:?}",
            s.velocity
        );
        let a_fd = (after.velocity - before.velocity) / (2.0 * h);
        assert!(
            (a_fd - s.acceleration).norm() < 1e-3,
            "t {t}: a {a_fd:?} vs {:?}",
            s.acceleration
        );
        let speed = s.velocity.norm();
        if speed > 0.0 {
            assert!((s.velocity / speed - s.tangent).norm() < 1e-9);
        }
    }
}

#[test]
fn continuous_across_moves_and_at_rest_at_the_ends() {
    let timed = acceptance();
    let moves = timed.moves();
    for (k, pair) in timed.timings().windows(2).enumerate() {
        assert_eq!(pair[0].end_time, pair[1].start_time);
        assert_eq!(moves[k].end, moves[k + 1].start);
        let t = pair[0].end_time;
        // 1e-12 m: a point on the move's end is the exact `end` vector, the
        // neighbour samples are 1e-9 s away at ≤ 0.25 m/s.
        assert!((timed.at(t).position - moves[k + 1].start).norm() < 1e-12);
        let jump = (timed.at(t + 1e-9).position - timed.at(t - 1e-9).position).norm();
        assert!(jump < 1e-9, "move {k}: {jump}");
    }
    let first = timed.at(-1.0);
    assert_eq!(first.position, Vector3::new(0.0, 0.0, 0.01));
    assert_eq!(first.velocity, Vector3::zeros());
    assert_eq!(first.tangent, Vector3::new(0.0, 0.0, -1.0));
    let last = timed.at(timed.duration() + 1.0);
    assert_eq!(last.position, moves[10].end);
    assert_eq!(last.velocity, Vector3::zeros());
    assert_eq!(last.acceleration, Vector3::zeros());
    assert!(last.rapid && last.label == 140 && last.move_index == 10);
    assert_eq!(timed.at(f64::NAN).position, first.position);
    // Total time exceeds the time at the programmed feeds.
    let limits = MotionLimits::default();
    let ideal: f64 = moves
        .iter()
        .map(|m| m.length() / m.feed_m_per_s.unwrap_or(limits.rapid_feed_m_per_s))
        .sum();
    assert!(timed.duration() > ideal, "{} vs {ideal}", timed.duration());
    // The move index never decreases and the labels follow it.
    let mut last_index = 0;
    for t in times(&timed, 0.01) {
        let s = timed.at(t);
        assert!(s.move_index >= last_index);
        last_index = s.move_index;
        assert_eq!(s.label, moves[s.move_index].label);
    }
}

#[test]
fn short_and_long_moves() {
    let limits = MotionLimits::default();
    // 0.001 mm at F6000: far too short to reach 0.1 m/s.
    let short = parse_program("G0 X0 Y0 Z0\nG1 X0.001 F6000\n", "s.nc").unwrap();
    let timed = plan_program(&short, &limits).unwrap();
    let timing = timed.move_timing(0).unwrap();
    assert!(timing.peak_speed < 0.1 && timing.peak_speed > 0.0);
    assert!((timed.at(timed.duration()).position.x - 1e-6).abs() < 1e-15);
    // A 1 m rapid reaches the rapid feed; a feed above it is capped.
    let long = parse_program("G0 X0 Y0 Z0\nX1000\nG1 X0 F99999\n", "l.nc").unwrap();
    let timed = plan_program(&long, &limits).unwrap();
    assert_eq!(timed.move_timing(0).unwrap().peak_speed, 0.25);
    assert_eq!(timed.move_timing(1).unwrap().speed_cap, 0.25);
    // Reversal is a corner: exact stop.
    assert_eq!(timed.move_timing(0).unwrap().exit_speed, 0.0);
}

#[test]
fn small_arc_speed_is_capped_by_centripetal_acceleration() {
    let limits = MotionLimits::default();
    // r = 1 mm at F6000 (0.1 m/s): v²/r would be 10 m/s².
    let p = parse_program("G0 X0 Y0 Z0\nG2 I1 F6000\n", "a.nc").unwrap();
    let timed = plan_program(&p, &limits).unwrap();
    let cap = timed.move_timing(0).unwrap().speed_cap;
    assert!((cap * cap / 1e-3 - 2.0 / 2f64.sqrt()).abs() < 1e-9);
    for k in 0..1000 {
        let s = timed.at(timed.duration() * k as f64 / 1000.0);
        assert!(s.acceleration.norm() <= 2.0 * (1.0 + 1e-9));
        assert!((s.curvature - 1e3).abs() < 1e-6);
    }
}

#[test]
fn limits_are_validated() {
    let good = MotionLimits::default();
    assert!(good.validate().is_ok());
    let fields = [
        "rapid_feed_m_per_s",
        "max_acceleration_m_per_s2",
        "max_jerk_m_per_s3",
        "corner_tolerance_rad",
    ];
    for (n, name) in fields.iter().enumerate() {
        for bad in [f64::NAN, -1.0, 0.0, f64::INFINITY] {
            let mut l = good;
            let slot = match n {
                0 => &mut l.rapid_feed_m_per_s,
                1 => &mut l.max_acceleration_m_per_s2,
                2 => &mut l.max_jerk_m_per_s3,
                _ => &mut l.corner_tolerance_rad,
            };
            *slot = bad;
            match l.validate() {
                Err(e @ GcodeError::InvalidLimit { field, .. }) => {
                    assert_eq!(field, *name);
                    assert!(e.to_string().contains(name));
                }
                other => panic!("{name} = {bad}: {other:?}"),
            }
            let p = parse_program("G0 X0 Y0 Z0\nX1\n", "v.nc").unwrap();
            assert!(plan_program(&p, &l).is_err());
        }
    }
    let mut wide = good;
    wide.corner_tolerance_rad = 2.0;
    assert!(wide.validate().is_err());
}

#[test]
fn hand_made_programs_are_refused_not_panicking() {
    let mut p = parse_program("G0 X0 Y0 Z0\nG1 X1 F100\n", "h.nc").unwrap();
    p.moves[0].feed_m_per_s = None;
    assert!(matches!(
        plan_program(&p, &MotionLimits::default()),
        Err(GcodeError::Planning { .. })
    ));
    p.moves[0].end.x = f64::NAN;
    assert!(plan_program(&p, &MotionLimits::default()).is_err());
    p.moves.clear();
    assert!(matches!(
        plan_program(&p, &MotionLimits::default()),
        Err(GcodeError::EmptyProgram { .. })
    ));
}

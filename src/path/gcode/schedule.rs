//! Timing: turns a [`Program`] into a jerk-limited trajectory.

use nalgebra::Vector3;

use super::error::{GcodeError, Location};
use super::program::{Move, Program, Spindle};
use super::scurve::{plan_move, reachable_speed, Piece};

/// Machine limits used to time a program.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    /// Speed of G0 moves, and the most any move may go (m/s).
    pub rapid_feed_m_per_s: f64,
    /// Limit on the path acceleration (m/s²); on arcs the tangential and
    /// centripetal parts together stay within it.
    pub max_acceleration_m_per_s2: f64,
    /// Limit on the path jerk (m/s³), the rate of change of the tangential
    /// acceleration.
    pub max_jerk_m_per_s3: f64,
    /// Junctions whose direction changes by at most this much (rad) keep
    /// their speed; sharper ones are exact stops.
    pub corner_tolerance_rad: f64,
}

impl Default for MotionLimits {
    /// Stated choices for an industrial robot milling in a workcell, not
    /// measured values: 0.25 m/s rapid (a cautious speed near fixtures and
    /// people behind guarding), 2 m/s² (well inside what a 6-axis arm does
    /// while carrying a spindle), 50 m/s³ (reaches 2 m/s² in 40 ms, smooth
    /// enough not to excite the arm's structure), 0.01 rad corner tolerance
    /// (absorbs the tangent mismatch of CAM output rounded to 0.001 mm on
    /// short segments; keeps the velocity jump at a junction below 1 % of
    /// the speed).
    fn default() -> Self {
        Self {
            rapid_feed_m_per_s: 0.25,
            max_acceleration_m_per_s2: 2.0,
            max_jerk_m_per_s3: 50.0,
            corner_tolerance_rad: 0.01,
        }
    }
}

impl MotionLimits {
    /// Refuses NaN, infinite, zero and negative limits, naming the field.
    /// The corner tolerance must also be at most π/2: a junction sharper
    /// than that reverses direction and cannot keep its speed.
    pub fn validate(&self) -> Result<(), GcodeError> {
        let positive = "finite and greater than zero";
        let fields = [
            (
                "rapid_feed_m_per_s",
                self.rapid_feed_m_per_s,
                f64::INFINITY,
                positive,
            ),
            (
                "max_acceleration_m_per_s2",
                self.max_acceleration_m_per_s2,
                f64::INFINITY,
                positive,
            ),
            (
                "max_jerk_m_per_s3",
                self.max_jerk_m_per_s3,
                f64::INFINITY,
                positive,
            ),
            (
                "corner_tolerance_rad",
                self.corner_tolerance_rad,
                std::f64::consts::FRAC_PI_2,
                "greater than zero and at most pi/2",
            ),
        ];
        for (field, value, max, rule) in fields {
            if !(value > 0.0 && value.is_finite() && value <= max) {
                return Err(GcodeError::InvalidLimit { field, value, rule });
            }
        }
        Ok(())
    }
}

/// Share of the acceleration limit that the centripetal part may use on an
/// arc: 1/√2 leaves at least 1/√2 of the limit for the tangential part,
/// and the two together never exceed the limit.
const CENTRIPETAL_SHARE: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// Times of one move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveTiming {
    pub start_time: f64,
    pub end_time: f64,
    /// Speeds (m/s) at the start, the highest, and at the end.
    pub entry_speed: f64,
    pub peak_speed: f64,
    pub exit_speed: f64,
    /// The speed cap of the move: its feed (or the rapid feed), at most the
    /// rapid feed, and on arcs at most the centripetal limit.
    pub speed_cap: f64,
}

/// A piece of constant path jerk, in absolute time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    move_index: usize,
    t0: f64,
    piece: Piece,
}

/// A timed program: where the tool is at every instant.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedProgram {
    moves: Vec<Move>,
    timings: Vec<MoveTiming>,
    segments: Vec<Segment>,
    duration: f64,
}

/// The state of the tool at one instant (SI units, program frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProgramSample {
    pub time: f64,
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    /// Includes the centripetal part on arcs.
    pub acceleration: Vector3<f64>,
    /// Unit direction of travel; at rest, the tangent of the current move.
    pub tangent: Vector3<f64>,
    /// 1/m, 0 on lines.
    pub curvature: f64,
    /// Arc length travelled along the current move, m.
    pub distance_in_move: f64,
    /// Path speed s' (m/s) and path acceleration s'' (m/s^2, tangential).
    pub speed: f64,
    pub tangential_acceleration: f64,
    pub move_index: usize,
    pub label: u32,
    pub file_line: u32,
    pub rapid: bool,
    pub spindle_rpm: Option<f64>,
    pub spindle: Spindle,
}

/// Per-move planning inputs.
struct MoveLimits {
    length: f64,
    cap: f64,
    accel: f64,
}

fn planning_error(program: &Program, mv: &Move, reason: &'static str) -> GcodeError {
    GcodeError::Planning {
        at: Location::new(&program.file, mv.file_line, 1),
        text: format!("N{}", mv.label),
        reason,
    }
}

fn move_limits(
    program: &Program,
    mv: &Move,
    limits: &MotionLimits,
) -> Result<MoveLimits, GcodeError> {
    let finite = |v: &Vector3<f64>| v.iter().all(|c| c.is_finite());
    if !(finite(&mv.start) && finite(&mv.end)) {
        return Err(planning_error(program, mv, "non-finite coordinates"));
    }
    let length = mv.length();
    if !(length > 0.0 && length.is_finite()) {
        return Err(planning_error(program, mv, "the move has no length"));
    }
    let feed = match mv.feed_m_per_s {
        _ if mv.is_rapid() => limits.rapid_feed_m_per_s,
        Some(f) if f > 0.0 && f.is_finite() => f,
        _ => {
            return Err(planning_error(
                program,
                mv,
                "feed move without a positive feed",
            ))
        }
    };
    let a = limits.max_acceleration_m_per_s2;
    let mut cap = feed.min(limits.rapid_feed_m_per_s);
    let curvature = mv.point_at(0.0).curvature;
    if !(curvature.is_finite() && curvature >= 0.0) {
        return Err(planning_error(program, mv, "degenerate arc"));
    }
    let mut accel = a;
    if curvature > 0.0 {
        cap = cap.min((a * CENTRIPETAL_SHARE / curvature).sqrt());
        let centripetal = cap * cap * curvature;
        accel = (a * a - centripetal * centripetal).max(0.0).sqrt();
    }
    if !(cap > 0.0 && accel > 0.0) {
        return Err(planning_error(program, mv, "speed limit is zero"));
    }
    Ok(MoveLimits { length, cap, accel })
}

/// Times a program: every move at its feed, jerk-limited S-curve speed
/// changes, exact stops at corners and at both ends (see the module doc).
pub fn plan_program(program: &Program, limits: &MotionLimits) -> Result<TimedProgram, GcodeError> {
    limits.validate()?;
    if program.moves.is_empty() {
        return Err(GcodeError::EmptyProgram {
            at: Location::new(&program.file, 1, 1),
            detail: "",
        });
    }
    let per_move = program
        .moves
        .iter()
        .map(|mv| move_limits(program, mv, limits))
        .collect::<Result<Vec<_>, _>>()?;
    let j = limits.max_jerk_m_per_s3;

    // Junction speeds: junction k is the start of move k (k = n: the end).
    let mut junction = vec![0.0; per_move.len() + 1];
    for (k, pair) in program.moves.windows(2).enumerate() {
        let (Some(a), Some(b), Some(la), Some(lb)) = (
            pair.first(),
            pair.get(1),
            per_move.get(k),
            per_move.get(k + 1),
        ) else {
            continue;
        };
        let out_dir = a.point_at(f64::INFINITY).tangent;
        let in_dir = b.point_at(0.0).tangent;
        let angle = out_dir.dot(&in_dir).clamp(-1.0, 1.0).acos();
        if let Some(v) = junction.get_mut(k + 1) {
            *v = if angle <= limits.corner_tolerance_rad {
                la.cap.min(lb.cap)
            } else {
                0.0
            };
        }
    }
    // Forward pass (acceleration reach), then backward (deceleration).
    for (k, m) in per_move.iter().enumerate() {
        let from = junction.get(k).copied().unwrap_or(0.0);
        if let Some(v) = junction.get_mut(k + 1) {
            *v = v.min(reachable_speed(from, m.length, m.cap, m.accel, j));
        }
    }
    for (k, m) in per_move.iter().enumerate().rev() {
        let from = junction.get(k + 1).copied().unwrap_or(0.0);
        if let Some(v) = junction.get_mut(k) {
            *v = v.min(reachable_speed(from, m.length, m.cap, m.accel, j));
        }
    }

    let mut segments = Vec::with_capacity(per_move.len().saturating_mul(7));
    let mut timings = Vec::with_capacity(per_move.len());
    let mut pieces = Vec::with_capacity(7);
    let mut t = 0.0;
    for (k, (m, mv)) in per_move.iter().zip(&program.moves).enumerate() {
        let v0 = junction.get(k).copied().unwrap_or(0.0);
        let v1 = junction.get(k + 1).copied().unwrap_or(0.0);
        pieces.clear();
        let profile = plan_move(&mut pieces, v0, v1, m.cap, m.length, m.accel, j);
        let start_time = t;
        for piece in &pieces {
            segments.push(Segment {
                move_index: k,
                t0: t,
                piece: *piece,
            });
            t += piece.duration;
        }
        if !(t.is_finite() && t > start_time) {
            return Err(planning_error(
                program,
                mv,
                "its duration is not finite (feed too small?)",
            ));
        }
        timings.push(MoveTiming {
            start_time,
            end_time: t,
            entry_speed: v0,
            peak_speed: profile.peak,
            exit_speed: v1,
            speed_cap: m.cap,
        });
    }
    Ok(TimedProgram {
        moves: program.moves.clone(),
        timings,
        segments,
        duration: t,
    })
}

impl TimedProgram {
    /// Total time (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The moves, in order.
    pub fn moves(&self) -> &[Move] {
        &self.moves
    }

    /// Start/end times and speeds of every move, in order.
    pub fn timings(&self) -> &[MoveTiming] {
        &self.timings
    }

    /// Start/end times and speeds of move `index`.
    pub fn move_timing(&self, index: usize) -> Option<&MoveTiming> {
        self.timings.get(index)
    }

    /// The tool state at time `t` (s). Before 0 (or NaN) and after the
    /// duration the tool is at rest at the start / end. Allocation-free,
    /// O(log n) in the number of moves.
    pub fn at(&self, t: f64) -> ProgramSample {
        let last = self.segments.last();
        // (segment, time within it, at rest?)
        let found = if t > 0.0 && t < self.duration {
            let index = self.segments.partition_point(|s| s.t0 <= t);
            index
                .checked_sub(1)
                .and_then(|i| self.segments.get(i))
                .map(|s| (s, t - s.t0, false))
        } else if t >= self.duration {
            last.map(|s| (s, s.piece.duration, true))
        } else {
            self.segments.first().map(|s| (s, 0.0, true))
        };
        let time = if t.is_nan() { 0.0 } else { t };
        let Some((segment, tau, rest)) = found else {
            return self.empty_sample(time);
        };
        let Some(mv) = self.moves.get(segment.move_index) else {
            return self.empty_sample(time);
        };
        let tau = tau.max(0.0).min(segment.piece.duration);
        let (s, v, a) = segment.piece.state(tau);
        let (s, v, a) = if rest {
            (s, 0.0, 0.0)
        } else {
            (s, v.max(0.0), a)
        };
        let point = mv.point_at(s);
        ProgramSample {
            time,
            position: point.position,
            velocity: point.tangent * v,
            acceleration: point.tangent * a + point.normal * (v * v * point.curvature),
            tangent: point.tangent,
            curvature: point.curvature,
            distance_in_move: s,
            speed: v,
            tangential_acceleration: a,
            move_index: segment.move_index,
            label: mv.label,
            file_line: mv.file_line,
            rapid: mv.is_rapid(),
            spindle_rpm: mv.spindle_rpm,
            spindle: mv.spindle,
        }
    }

    /// Only reachable for a hand-made empty TimedProgram (not constructible
    /// outside this module); keeps `at` total.
    fn empty_sample(&self, time: f64) -> ProgramSample {
        let zero = Vector3::zeros();
        ProgramSample {
            time,
            position: zero,
            velocity: zero,
            acceleration: zero,
            tangent: zero,
            curvature: 0.0,
            distance_in_move: 0.0,
            speed: 0.0,
            tangential_acceleration: 0.0,
            move_index: 0,
            label: 0,
            file_line: 0,
            rapid: false,
            spindle_rpm: None,
            spindle: Spindle::Off,
        }
    }
}

//! One-dimensional jerk-limited ("S-curve") speed profiles along a path.
//!
//! A speed change from `va` to `vb` is made of up to three constant-jerk
//! pieces: jerk ±j until the acceleration reaches ±a, constant acceleration,
//! jerk ∓j back to zero acceleration. If the change is too small to reach
//! `a` (|vb − va| < a²/j) the middle piece is absent and the peak
//! acceleration is sqrt(|Δv|·j). The acceleration is symmetric in time, so
//! the distance covered is (va + vb)/2 · duration.
//!
//! A move's profile is: change from the entry speed to the peak speed,
//! cruise, change to the exit speed. The peak is the cruise cap if the move
//! is long enough, else the highest speed whose two changes fit in the move
//! (found by bisection: the distance is increasing in the peak speed).

/// A piece of constant jerk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Piece {
    pub duration: f64,
    /// Path position, speed and acceleration at the start of the piece.
    pub s0: f64,
    pub v0: f64,
    pub a0: f64,
    pub jerk: f64,
}

impl Piece {
    /// (s, v, a) after `tau` seconds in this piece.
    pub fn state(&self, tau: f64) -> (f64, f64, f64) {
        let t2 = tau * tau;
        (
            self.s0 + self.v0 * tau + self.a0 * t2 / 2.0 + self.jerk * t2 * tau / 6.0,
            self.v0 + self.a0 * tau + self.jerk * t2 / 2.0,
            self.a0 + self.jerk * tau,
        )
    }
}

/// Jerk-phase and constant-acceleration durations of a speed change of
/// `dv >= 0` with limits `a`, `j` (> 0).
fn change_phases(dv: f64, a: f64, j: f64) -> (f64, f64) {
    if dv >= a * a / j {
        (a / j, (dv / a - a / j).max(0.0))
    } else {
        ((dv / j).sqrt(), 0.0)
    }
}

/// Duration of a jerk-limited speed change between `va` and `vb`.
pub(super) fn change_time(va: f64, vb: f64, a: f64, j: f64) -> f64 {
    let (t1, t2) = change_phases((vb - va).abs(), a, j);
    2.0 * t1 + t2
}

/// Distance covered by a jerk-limited speed change between `va` and `vb`
/// (the same in both directions: the profile is time-reversible).
pub(super) fn change_distance(va: f64, vb: f64, a: f64, j: f64) -> f64 {
    (va + vb) / 2.0 * change_time(va, vb, a, j)
}

/// Bisection for the largest `v` in `[lo, hi]` with `fits(v)`, assuming
/// `fits` is monotone (true below, false above) and `fits(lo)`; returns a
/// value for which `fits` holds (or `lo`).
fn largest_fitting(lo: f64, hi: f64, fits: impl Fn(f64) -> bool) -> f64 {
    if fits(hi) {
        return hi;
    }
    let (mut lo, mut hi) = (lo, hi);
    for _ in 0..200 {
        let mid = lo + (hi - lo) / 2.0;
        if mid <= lo || mid >= hi {
            break;
        }
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Highest speed (≤ `cap`) reachable from `v_from` within `length`.
pub(super) fn reachable_speed(v_from: f64, length: f64, cap: f64, a: f64, j: f64) -> f64 {
    if v_from >= cap {
        return cap;
    }
    largest_fitting(v_from, cap, |v| change_distance(v_from, v, a, j) <= length)
}

/// Appends the pieces of a speed change from `va` to `vb` starting at path
/// position `s0`.
fn push_change(out: &mut Vec<Piece>, s0: f64, va: f64, vb: f64, a: f64, j: f64) {
    let dv = vb - va;
    if !(dv.abs() > 0.0) {
        return;
    }
    let sign = dv.signum();
    let (t1, t2) = change_phases(dv.abs(), a, j);
    let mut state = (s0, va, 0.0);
    for (duration, jerk) in [(t1, sign * j), (t2, 0.0), (t1, -sign * j)] {
        if duration > 0.0 {
            let piece = Piece {
                duration,
                s0: state.0,
                v0: state.1,
                a0: state.2,
                jerk,
            };
            state = piece.state(duration);
            out.push(piece);
        }
    }
}

/// Speeds of one planned move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MoveProfile {
    pub peak: f64,
    pub duration: f64,
}

/// Appends the pieces of a move of `length` from entry speed `v0` to exit
/// speed `v1` (both ≤ `cap` and mutually reachable within `length`), with
/// cruise cap `cap`, acceleration limit `a` and jerk limit `j` (all > 0).
/// The pieces' durations add up to the returned duration; their distances
/// add up to `length` (up to rounding).
pub(super) fn plan_move(
    out: &mut Vec<Piece>,
    v0: f64,
    v1: f64,
    cap: f64,
    length: f64,
    a: f64,
    j: f64,
) -> MoveProfile {
    let both = |vp: f64| change_distance(v0, vp, a, j) + change_distance(vp, v1, a, j);
    let floor = v0.max(v1);
    let peak = if floor >= cap {
        cap
    } else {
        largest_fitting(floor, cap, |vp| both(vp) <= length)
    };
    let d_up = change_distance(v0, peak, a, j);
    let d_down = change_distance(peak, v1, a, j);
    let cruise = (length - d_up - d_down).max(0.0);
    let first = out.len();
    push_change(out, 0.0, v0, peak, a, j);
    if cruise > 0.0 && peak > 0.0 {
        out.push(Piece {
            duration: cruise / peak,
            s0: d_up,
            v0: peak,
            a0: 0.0,
            jerk: 0.0,
        });
    }
    push_change(out, d_up + cruise, peak, v1, a, j);
    let duration = out.iter().skip(first).map(|p| p.duration).sum();
    MoveProfile { peak, duration }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Checks one profile: continuity of s, v, a between pieces, end state,
    /// limits. Tolerances: 1e-9 relative to the scale of each quantity;
    /// the pieces are closed-form polynomials, so only rounding (1e-16
    /// relative per operation, a few dozen operations) and the bisection
    /// (converged to the last bit) contribute.
    fn check(v0: f64, v1: f64, cap: f64, length: f64, a: f64, j: f64) {
        let mut out = Vec::new();
        let p = plan_move(&mut out, v0, v1, cap, length, a, j);
        let tol_v = 1e-9 * cap;
        let tol_a = 1e-9 * a;
        let mut state = (0.0, v0, 0.0);
        for piece in &out {
            assert!(
                (piece.s0 - state.0).abs() <= 1e-9 * length,
                "s jump {piece:?} {state:?}"
            );
            assert!((piece.v0 - state.1).abs() <= tol_v, "v jump");
            assert!((piece.a0 - state.2).abs() <= tol_a, "a jump");
            assert!(piece.jerk.abs() <= j * (1.0 + 1e-12));
            assert!(piece.duration > 0.0);
            state = piece.state(piece.duration);
            assert!(
                state.1 <= cap + tol_v && state.1 >= -tol_v,
                "speed out of range"
            );
            assert!(state.2.abs() <= a + tol_a, "acceleration out of range");
        }
        assert!(
            (state.0 - length).abs() <= 1e-9 * length,
            "end {} vs {length}",
            state.0
        );
        assert!((state.1 - v1).abs() <= tol_v, "exit speed");
        assert!(state.2.abs() <= tol_a, "exit acceleration");
        let total: f64 = out.iter().map(|q| q.duration).sum();
        assert!((total - p.duration).abs() <= 1e-12 * total);
        assert!(p.peak <= cap && p.peak >= v0.max(v1));
    }

    #[test]
    fn profiles_for_many_cases() {
        let (a, j) = (2.0, 50.0);
        // Long and short moves, rest to rest, equal and unequal junction
        // speeds, changes above and below a²/j = 0.08 m/s.
        for &length in &[1e-9, 1e-6, 1e-4, 1e-3, 0.01, 0.1, 1.0, 10.0] {
            for &cap in &[0.001, 0.02, 0.1, 0.25, 1.0] {
                for &(f0, f1) in &[(0.0, 0.0), (1.0, 1.0), (0.5, 0.0), (0.0, 0.7), (0.3, 0.9)] {
                    // Make the junction speeds feasible as the planner does.
                    let v0 = f0 * cap;
                    let v1 = reachable_speed(v0, length, f1 * cap, a, j);
                    let v0 = v0.min(reachable_speed(v1, length, cap, a, j));
                    check(v0, v1, cap, length, a, j);
                }
            }
        }
    }

    #[test]
    fn long_move_reaches_cap_short_move_does_not() {
        let mut out = Vec::new();
        assert_eq!(plan_move(&mut out, 0.0, 0.0, 0.1, 1.0, 2.0, 50.0).peak, 0.1);
        let short = plan_move(&mut out, 0.0, 0.0, 0.1, 1e-4, 2.0, 50.0);
        assert!(short.peak < 0.1);
        // Rest-to-rest with triangular acceleration: distance = 2·vp·sqrt(vp/j).
        let vp = short.peak;
        assert!((2.0 * vp * (vp / 50.0).sqrt() - 1e-4).abs() < 1e-15);
        assert_eq!(change_distance(0.2, 0.2, 2.0, 50.0), 0.0);
    }
}

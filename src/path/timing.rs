//! The path parameter s(t): from rest up to the feed velocity v_r, a cruise at v_r, and back
//! to rest, with the speed following a quintic "smootherstep" on each ramp:
//!
//! ```text
//! ramp up, u = t / T_up in [0, 1]:
//!   s'(t)  = v_r (10 u^3 - 15 u^4 + 6 u^5)
//!   s(t)   = v_r T_up (5/2 u^4 - 3 u^5 + u^6)          (covers v_r T_up / 2)
//!   s''(t) = (v_r / T_up) 30 u^2 (1 - u)^2
//!   s'''(t)= (v_r / T_up^2) 60 u (1 - u) (1 - 2 u)
//! cruise: s' = v_r; ramp down: the mirror image, ending at s = L at t = T.
//! ```
//!
//! s', s'' and s''' are continuous everywhere (s'' and s''' vanish at both ends of a ramp),
//! so the tool's acceleration, and with it q''_d, never jumps; the first discontinuity is in
//! s'''' at the four ramp ends. Before t = 0 the tool rests at s = 0, after t = T at s = L.

use super::PathError;

/// s, s', s'' at one time.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PathProgress {
    /// s, m.
    pub s: f64,
    /// s', m/s.
    pub speed: f64,
    /// s'', m/s^2.
    pub acceleration: f64,
}

/// The speed profile of a path of known length. Constant after construction.
#[derive(Clone, Debug, PartialEq)]
pub struct SpeedRamp {
    length: f64,
    feed_velocity: f64,
    ramp_up: f64,
    ramp_down: f64,
    cruise: f64,
}

/// `(10 u^3 - 15 u^4 + 6 u^5, its integral, its derivative)` at u in [0, 1].
fn smootherstep(u: f64) -> (f64, f64, f64) {
    let u2 = u * u;
    let u3 = u2 * u;
    let value = u3 * (10.0 + u * (-15.0 + 6.0 * u));
    let integral = u2 * u2 * (2.5 + u * (-3.0 + u));
    let derivative = 30.0 * u2 * (1.0 - u) * (1.0 - u);
    (value, integral, derivative)
}

impl SpeedRamp {
    /// A profile over `length` (m, > 0) at `feed_velocity` (m/s, > 0) with ramps of
    /// `ramp_up` and `ramp_down` seconds (> 0: a zero ramp would make s'' jump). The ramps
    /// cover `v_r (T_up + T_down) / 2`, which must not exceed the length.
    pub fn new(
        length: f64,
        feed_velocity: f64,
        ramp_up: f64,
        ramp_down: f64,
    ) -> Result<Self, PathError> {
        for (name, value) in [
            ("length", length),
            ("feed_velocity", feed_velocity),
            ("ramp_up", ramp_up),
            ("ramp_down", ramp_down),
        ] {
            if !value.is_finite() || value <= 0.0 {
                return Err(PathError::Parameter {
                    name,
                    value,
                    reason: "must be a positive finite number",
                });
            }
        }
        let ramps = feed_velocity * (ramp_up + ramp_down) / 2.0;
        if ramps > length {
            return Err(PathError::RampsTooLong {
                length_m: length,
                ramp_length_m: ramps,
            });
        }
        Ok(Self {
            length,
            feed_velocity,
            ramp_up,
            ramp_down,
            cruise: (length - ramps) / feed_velocity,
        })
    }

    /// T: from the start of the ramp up to the end of the ramp down, s.
    pub fn duration(&self) -> f64 {
        self.ramp_up + self.cruise + self.ramp_down
    }

    pub fn length(&self) -> f64 {
        self.length
    }

    pub fn feed_velocity(&self) -> f64 {
        self.feed_velocity
    }

    pub fn ramp_up(&self) -> f64 {
        self.ramp_up
    }

    pub fn ramp_down(&self) -> f64 {
        self.ramp_down
    }

    /// Times at which s'''' jumps (the ends of the ramps), s.
    pub fn breakpoints(&self) -> [f64; 4] {
        [
            0.0,
            self.ramp_up,
            self.ramp_up + self.cruise,
            self.duration(),
        ]
    }

    /// s, s', s'' at time `t` (s; any value: at rest outside [0, T]).
    pub fn at(&self, t: f64) -> PathProgress {
        let v = self.feed_velocity;
        let up_end = self.ramp_up;
        let down_start = self.ramp_up + self.cruise;
        let end = self.duration();
        if t <= 0.0 {
            PathProgress::default()
        } else if t < up_end {
            let (value, integral, derivative) = smootherstep(t / self.ramp_up);
            PathProgress {
                s: v * self.ramp_up * integral,
                speed: v * value,
                acceleration: v / self.ramp_up * derivative,
            }
        } else if t <= down_start {
            PathProgress {
                s: v * (self.ramp_up / 2.0 + (t - up_end)),
                speed: v,
                acceleration: 0.0,
            }
        } else if t < end {
            // Mirror image of the ramp up, in the time left w = (T - t) / T_down.
            let (value, integral, derivative) = smootherstep((end - t) / self.ramp_down);
            PathProgress {
                s: self.length - v * self.ramp_down * integral,
                speed: v * value,
                acceleration: -v / self.ramp_down * derivative,
            }
        } else {
            PathProgress {
                s: self.length,
                speed: 0.0,
                acceleration: 0.0,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_is_continuous_and_consistent() {
        let ramp = SpeedRamp::new(0.5, 6.7e-3, 1.0, 2.0).unwrap();
        // Central differences, step 1e-5 s: s''' <= 60 v / (4 sqrt(3)... ) ~ 0.1 m/s^3, so
        // the truncation of s' is ~1e-12 m/s, rounding ~1e-16 * 0.5 / 1e-5 = 5e-12 m/s.
        let h = 1e-5;
        let n = 4000;
        for i in 0..=n {
            let t = -0.5 + (ramp.duration() + 1.0) * i as f64 / n as f64;
            let (a, c, z) = (ramp.at(t - h), ramp.at(t), ramp.at(t + h));
            assert!(((z.s - a.s) / (2.0 * h) - c.speed).abs() < 1e-10, "t = {t}");
            assert!(
                ((z.speed - a.speed) / (2.0 * h) - c.acceleration).abs() < 1e-9,
                "t = {t}"
            );
        }
        // The ends: at rest, at s = 0 and s = L, and cruising at v_r in between.
        let end = ramp.at(ramp.duration());
        assert_eq!(end.s, 0.5);
        assert!((ramp.at(ramp.duration() - 1e-12).s - 0.5).abs() < 1e-15);
        assert_eq!(ramp.at(1.5).speed, 6.7e-3);
        // Values meet at the ramp ends (continuity of s, s', s''): over 2e-12 s, s moves by
        // at most v_r * 2e-12 = 1.3e-14 m, s' by s'' * 2e-12 (s'' = 0 there), and s'' by
        // s''' * 2e-12 (also 0); rounding of s ~ 1e-16 * 0.5 m.
        for t in ramp.breakpoints() {
            let (a, z) = (ramp.at(t - 1e-12), ramp.at(t + 1e-12));
            assert!((a.s - z.s).abs() < 2e-14 + 1e-16);
            assert!((a.speed - z.speed).abs() < 1e-15);
            assert!((a.acceleration - z.acceleration).abs() < 1e-14);
        }
    }

    #[test]
    fn ramps_longer_than_the_path_are_refused() {
        assert!(matches!(
            SpeedRamp::new(1e-3, 6.7e-3, 1.0, 1.0),
            Err(PathError::RampsTooLong { .. })
        ));
        assert!(SpeedRamp::new(0.5, 6.7e-3, 0.0, 1.0).is_err());
        assert!(SpeedRamp::new(0.5, f64::NAN, 1.0, 1.0).is_err());
    }
}

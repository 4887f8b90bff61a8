//! Process timing: spindle speed from the cutting speed, the spindle angle as a function of
//! time, and the feed per tooth the chip thickness uses.
//!
//! ```text
//! n     = v_c / (pi D)         rev/s   (= 1000 v_c / (pi D) rpm with v_c in m/min, D in mm)
//! Omega = 2 pi n               rad/s
//! phi(t) = phi_0 + Omega t     spindle angle of tooth 0 at the tip
//! c     = S_z                  chip_feed_from = "feed_per_tooth_mm"
//! c     = v_r / (Z n)          chip_feed_from = "feed_velocity_mm_per_s"
//! ```
//!
//! For Table 1 (v_c = 61.14 m/min, D = 10 mm, Z = 4): n = 1946.1 rpm, the tooth-passing
//! frequency is Z n = 129.7 Hz, and S_z Z n = 12.97 mm/s against v_r = 6.7 mm/s: the table is
//! not self-consistent, so the model file says which of the two the chip uses.

use crate::model::process::{ChipFeedSource, MillingProcess};
use std::f64::consts::{PI, TAU};

/// Spindle speed, rev/min, from the cutting speed (m/s) at diameter `diameter` (m).
pub fn spindle_speed_rpm(cutting_speed: f64, diameter: f64) -> f64 {
    60.0 * cutting_speed / (PI * diameter)
}

/// Feed per tooth, m, that a feed velocity (m/s) gives with `teeth` teeth at `rpm`.
pub fn feed_per_tooth_from_feed_velocity(feed_velocity: f64, teeth: usize, rpm: f64) -> f64 {
    feed_velocity / (teeth as f64 * rpm / 60.0)
}

/// The feed per tooth c of the chip thickness h = c sin(phi), m, as `chip_feed_from` selects.
pub fn chip_feed_per_tooth(process: &MillingProcess) -> f64 {
    match process.chip_feed_from {
        ChipFeedSource::FeedPerTooth => process.feed_per_tooth,
        ChipFeedSource::FeedVelocity => feed_per_tooth_from_feed_velocity(
            process.feed_velocity,
            process.tool.teeth,
            spindle_speed_rpm(process.cutting_speed, process.tool.diameter),
        ),
    }
}

/// The spindle turning at constant speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpindleTiming {
    /// Omega, rad/s (positive: the direction of rotation of the immersion angle).
    pub rate: f64,
    /// phi_0, the spindle angle at t = 0, rad.
    pub angle_at_start: f64,
    /// Z, for the tooth period.
    pub teeth: usize,
}

impl SpindleTiming {
    pub fn from_process(process: &MillingProcess) -> Self {
        let rpm = spindle_speed_rpm(process.cutting_speed, process.tool.diameter);
        Self {
            rate: rpm / 60.0 * TAU,
            angle_at_start: process.spindle_angle_at_start,
            teeth: process.tool.teeth,
        }
    }

    /// n, rev/min.
    pub fn speed_rpm(&self) -> f64 {
        self.rate / TAU * 60.0
    }

    /// phi(t) = phi_0 + Omega t, rad, not wrapped (the force wraps it).
    pub fn angle_at(&self, time: f64) -> f64 {
        self.angle_at_start + self.rate * time
    }

    /// Time of one revolution, s.
    pub fn revolution_period(&self) -> f64 {
        TAU / self.rate
    }

    /// Time between two teeth, s.
    pub fn tooth_period(&self) -> f64 {
        self.revolution_period() / self.teeth as f64
    }

    /// Z n, Hz.
    pub fn tooth_passing_frequency(&self) -> f64 {
        1.0 / self.tooth_period()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::process::load_process;

    fn table1() -> MillingProcess {
        let path = concat!(env!("MILLSIM_SOURCE_DIR"), "/models/table1_robot.toml");
        load_process(std::path::Path::new(path)).unwrap()
    }

    #[test]
    fn table1_spindle_speed() {
        let timing = SpindleTiming::from_process(&table1());
        // n = 1000 * 61.14 / (pi * 10) = 1946.1466 rpm; 1e-9 relative is rounding.
        let n = 1000.0 * 61.14 / (PI * 10.0);
        assert!((timing.speed_rpm() - n).abs() < 1e-9 * n);
        assert!((timing.speed_rpm() - 1946.15).abs() < 0.01);
        assert!((timing.tooth_passing_frequency() - 129.74).abs() < 0.01);
    }

    #[test]
    fn angle_advances_one_revolution_per_period() {
        let timing = SpindleTiming {
            angle_at_start: 0.3,
            ..SpindleTiming::from_process(&table1())
        };
        let t = timing.revolution_period();
        assert!((timing.angle_at(t) - 0.3 - TAU).abs() < 1e-12);
        assert_eq!(timing.angle_at(0.0), 0.3);
    }

    #[test]
    fn chip_feed_follows_the_choice() {
        let mut p = table1();
        assert_eq!(chip_feed_per_tooth(&p), 0.1e-3);
        p.chip_feed_from = ChipFeedSource::FeedVelocity;
        // c = 6.7 mm/s / (4 * 1946.15 / 60 /s) = 0.05164 mm.
        let c = chip_feed_per_tooth(&p);
        assert!((c - 0.051640e-3).abs() < 1e-9, "{c}");
        // And S_z Z n = 12.97 mm/s, the inconsistency the model file records.
        let rpm = spindle_speed_rpm(p.cutting_speed, p.tool.diameter);
        assert!((p.feed_per_tooth * 4.0 * rpm / 60.0 - 12.974e-3).abs() < 1e-6);
    }
}

//! The regenerative part of the chip in a run: how far the tool tip has moved, against the
//! path, since the previous tooth cut the surface it cuts now.
//!
//! The nominal chip `c sin(phi)` already holds the path's own advance of one feed per tooth,
//! so what regenerates is the tip's deviation from the path, `e = p_actual - p_desired`
//! (world axes): `delta = e(t) - e(t - tau)`, tau the tooth period. The loop records e at
//! every plant step; e(t - tau) is interpolated linearly between the two steps around it
//! (tau is rarely a whole number of steps: 77.1 at the paper's 1946 rpm and 0.1 ms). Before
//! one tooth period has passed, the first deviation stands for the surface the run starts
//! on. Runout is not modelled: every tooth follows the same circle.

use nalgebra::{UnitQuaternion, Vector3};
use std::collections::VecDeque;

/// The tip's deviation over the last tooth period, at a fixed plant step.
#[derive(Clone, Debug)]
pub struct Regeneration {
    /// tau / dt, plant steps.
    lag_steps: f64,
    /// The last `floor(lag) + 2` deviations, newest last.
    history: VecDeque<Vector3<f64>>,
    capacity: usize,
}

impl Regeneration {
    /// For tooth period `tooth_period_s` and plant step `plant_dt_s` (both positive, finite).
    pub fn new(tooth_period_s: f64, plant_dt_s: f64) -> Self {
        let lag_steps = tooth_period_s / plant_dt_s;
        let capacity = lag_steps.floor() as usize + 2;
        Self {
            lag_steps,
            history: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    /// Records this step's deviation `e` (m, world) and returns `e(t) - e(t - tau)` in the
    /// feed frame `world_from_feed` (x along the feed, y across it; the axial part does not
    /// change the chip).
    pub fn advance(
        &mut self,
        deviation: Vector3<f64>,
        world_from_feed: &UnitQuaternion<f64>,
    ) -> [f64; 2] {
        if self.history.len() == self.capacity {
            self.history.pop_front();
        }
        self.history.push_back(deviation);
        let delta = deviation - self.delayed();
        let in_feed = world_from_feed.inverse_transform_vector(&delta);
        [in_feed.x, in_feed.y]
    }

    /// e(t - tau): between the samples `floor(lag)` and `floor(lag) + 1` steps back, or the
    /// oldest one while the history is shorter.
    fn delayed(&self) -> Vector3<f64> {
        let newest = self.history.len() - 1;
        let whole = self.lag_steps.floor() as usize;
        let weight = self.lag_steps - whole as f64;
        if whole + 1 > newest {
            return self.history[0];
        }
        let (near, far) = (
            self.history[newest - whole],
            self.history[newest - whole - 1],
        );
        near * (1.0 - weight) + far * weight
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deviation growing linearly, e = v t along x: delta = v tau exactly once one tooth
    /// period has passed (linear interpolation is exact on a line), and v t before (the
    /// first sample, at t = 0, stands for the surface).
    #[test]
    fn the_delay_is_one_tooth_period_interpolated_between_steps() {
        let (tau, dt, v) = (7.71e-3, 1e-4, 0.02);
        let mut regeneration = Regeneration::new(tau, dt);
        let feed = UnitQuaternion::identity();
        for step in 0..300 {
            let t = step as f64 * dt;
            let [dx, dy] = regeneration.advance(Vector3::new(v * t, 0.0, 0.0), &feed);
            let expected = if t >= tau { v * tau } else { v * t };
            assert!(
                (dx - expected).abs() < 1e-15,
                "step {step}: {dx} vs {expected}"
            );
            assert_eq!(dy, 0.0);
        }
    }

    /// The difference is read in the feed frame: a feed frame turned by 90 degrees about z
    /// sees a world-x displacement as -y.
    #[test]
    fn the_difference_is_in_the_feed_frame() {
        let mut regeneration = Regeneration::new(2e-4, 1e-4);
        let turned =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        regeneration.advance(Vector3::zeros(), &turned);
        regeneration.advance(Vector3::zeros(), &turned);
        let [dx, dy] = regeneration.advance(Vector3::new(1e-6, 0.0, 3e-6), &turned);
        assert!(dx.abs() < 1e-21 && (dy + 1e-6).abs() < 1e-21, "{dx} {dy}");
    }
}

//! The regenerative cutting force on a tool of straight teeth: the chip of each tooth is the
//! nominal feed plus the tip's displacement now against where it was when the previous tooth
//! passed, along the tooth's direction; a tooth whose chip is not positive (out of the
//! material, or jumped out by the vibration) cuts nothing.
//!
//! Geometry and signs of [`super::cut`] and [`crate::cutting`] (feed frame, x along the feed):
//!
//! ```text
//! h_j = c sin(phi_j) + (r(t) - r(t - tau)) . (sin phi_j, cos phi_j)     (clipped at 0)
//! F  += a h_j [ Kt (-cos phi_j, sin phi_j) - Kn (sin phi_j, cos phi_j) ]
//! ```
//!
//! Its linearization about h > 0 is `-a H(phi_j) (r(t) - r(t - tau))`, the force SDM and
//! ZOA analyse (test below).

use super::cut::StabilityCut;
use nalgebra::Vector2;
use std::f64::consts::TAU;

/// The force on the tool (N, feed frame x and y) at spindle angle `spindle_angle` (rad, tooth
/// 0 at this angle) for axial depth `depth_m`, feed per tooth `feed_per_tooth_m` and the
/// regenerative displacement `delta = r(t) - r(t - tau)` (m).
pub fn regenerative_force(
    cut: &StabilityCut,
    depth_m: f64,
    feed_per_tooth_m: f64,
    spindle_angle: f64,
    delta: Vector2<f64>,
) -> Vector2<f64> {
    let (start, exit) = cut.engagement();
    let pitch = TAU / cut.teeth as f64;
    let mut force = Vector2::zeros();
    for j in 0..cut.teeth {
        let phi = (spindle_angle + j as f64 * pitch).rem_euclid(TAU);
        if phi < start || phi > exit {
            continue;
        }
        let (s, c) = phi.sin_cos();
        let chip = feed_per_tooth_m * s + delta.x * s + delta.y * c;
        if chip <= 0.0 {
            continue;
        }
        let load = depth_m * chip;
        force.x += load * (-cut.kt * c - cut.kn * s);
        force.y += load * (cut.kt * s - cut.kn * c);
    }
    force
}

/// The tip's displacement at a fixed step, kept long enough to look one tooth period back
/// (linear interpolation between the steps that bracket `t - tau`; before the first sample,
/// the first).
#[derive(Clone, Debug)]
pub struct TipHistory {
    step: f64,
    samples: Vec<Vector2<f64>>,
}

impl TipHistory {
    pub fn new(step_s: f64) -> Self {
        Self {
            step: step_s,
            samples: Vec::new(),
        }
    }

    /// Appends the displacement at time `len() * step`.
    pub fn push(&mut self, r: Vector2<f64>) {
        self.samples.push(r);
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// The samples, the first at time 0.
    pub fn samples(&self) -> &[Vector2<f64>] {
        &self.samples
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// r at time `t` (s), interpolated; `t` before 0 gives the first sample.
    pub fn at(&self, t: f64) -> Vector2<f64> {
        let Some(first) = self.samples.first() else {
            return Vector2::zeros();
        };
        let x = t / self.step;
        if x <= 0.0 {
            return *first;
        }
        let i = x.floor() as usize;
        if i + 1 >= self.samples.len() {
            return *self.samples.last().unwrap_or(first);
        }
        let w = x - i as f64;
        self.samples[i] * (1.0 - w) + self.samples[i + 1] * w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chatter::cut::{directional, Milling};

    fn cut() -> StabilityCut {
        StabilityCut {
            teeth: 3,
            kt: 6e8,
            kn: 2e8,
            radial_immersion: 0.6,
            milling: Milling::Up,
        }
    }

    /// Where every engaged chip stays positive the force is affine in delta, and its part in
    /// delta is -a sum_j H(phi_j) delta, to rounding.
    #[test]
    fn the_dynamic_part_is_the_directional_matrix_of_the_stability_analysis() {
        let c = cut();
        let (a, feed) = (2e-3, 1e-4);
        let delta = Vector2::new(3e-7, -2e-7);
        let (start, exit) = c.engagement();
        for angle in [0.3, 1.1, 2.0, 4.0, 5.5] {
            let nominal = regenerative_force(&c, a, feed, angle, Vector2::zeros());
            let perturbed = regenerative_force(&c, a, feed, angle, delta);
            let mut expected = Vector2::zeros();
            for j in 0..c.teeth {
                let phi = (angle + j as f64 * TAU / 3.0).rem_euclid(TAU);
                // Chips far from zero: the clip cannot act at this delta.
                if phi >= start && phi <= exit && feed * phi.sin() > 1e-5 * feed {
                    expected -= directional(c.kt, c.kn, phi) * delta * a;
                }
            }
            let got = perturbed - nominal;
            assert!(
                (got - expected).norm() < 1e-9 * nominal.norm().max(1.0),
                "angle {angle}: {got} vs {expected}"
            );
        }
    }

    /// A tooth the vibration lifts out of the cut cuts nothing; the nominal force (no
    /// vibration) of a slot tooth at 90 degrees is (-Kn, Kt) a c.
    #[test]
    fn a_tooth_out_of_the_material_cuts_nothing() {
        let slot = StabilityCut {
            teeth: 1,
            radial_immersion: 1.0,
            milling: Milling::Down,
            ..cut()
        };
        let (a, c) = (1e-3, 1e-4);
        let f = regenerative_force(&slot, a, c, std::f64::consts::FRAC_PI_2, Vector2::zeros());
        assert!((f - Vector2::new(-slot.kn, slot.kt) * a * c).norm() < 1e-9);
        // The tip now 2c behind where it was along the tooth: no chip, no force.
        let lifted = regenerative_force(
            &slot,
            a,
            c,
            std::f64::consts::FRAC_PI_2,
            Vector2::new(-2.0 * c, 0.0),
        );
        assert_eq!(lifted, Vector2::zeros());
    }

    /// The run's regenerative load (`crate::cutting::force`, helical and sliced, edge forces)
    /// reduces to this force for straight teeth without edge coefficients: two codes, one
    /// written for the stability analysis and one for the plant, agree to rounding, chips
    /// clipped or not.
    #[test]
    fn the_plants_regenerative_load_is_this_force_for_straight_teeth() {
        use crate::cutting::engagement::{Cutter, CutterSpec};
        use crate::cutting::force::regenerative_cutting_load;
        use crate::model::process::{CuttingCoefficients, MillingMode};
        let c = cut();
        let (a, feed, diameter) = (2e-3, 1e-4, 0.02);
        let cutter = Cutter::new(CutterSpec {
            diameter,
            teeth: c.teeth as usize,
            helix_angle: 0.0,
            axial_depth: a,
            axial_slices: 1,
            radial_width: c.radial_immersion * diameter,
            mode: MillingMode::Up,
            feed_per_tooth: feed,
        })
        .unwrap();
        let k = CuttingCoefficients::from_array([c.kt, c.kn, 0.0, 0.0, 0.0, 0.0]);
        for (i, delta) in [[0.0, 0.0], [3e-5, -2e-5], [-1.5e-4, 0.5e-4]]
            .into_iter()
            .enumerate()
        {
            for step in 0..200 {
                let angle = 0.0317 * step as f64 + 0.1 * i as f64;
                let plant = regenerative_cutting_load(&cutter, &k, angle, delta);
                let analysis =
                    regenerative_force(&c, a, feed, angle, Vector2::new(delta[0], delta[1]));
                let scale = analysis.norm().max(1.0);
                assert!(
                    (plant.fx - analysis.x).abs() < 1e-12 * scale
                        && (plant.fy - analysis.y).abs() < 1e-12 * scale,
                    "angle {angle}, delta {delta:?}: ({}, {}) vs {analysis}",
                    plant.fx,
                    plant.fy
                );
            }
        }
    }

    #[test]
    fn the_history_interpolates_between_steps() {
        let mut h = TipHistory::new(0.5);
        h.push(Vector2::new(0.0, 1.0));
        h.push(Vector2::new(2.0, 3.0));
        h.push(Vector2::new(4.0, 5.0));
        assert_eq!(h.at(0.25), Vector2::new(1.0, 2.0));
        assert_eq!(h.at(0.75), Vector2::new(3.0, 4.0));
        assert_eq!(h.at(-1.0), Vector2::new(0.0, 1.0));
        assert_eq!(h.at(9.0), Vector2::new(4.0, 5.0));
    }
}

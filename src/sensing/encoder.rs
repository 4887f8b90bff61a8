//! An incremental encoder on the motor side of each joint, with optional position noise.
//!
//! The motor turns `gear_ratio` times the joint; the encoder counts `counts_per_rev` per motor
//! revolution, so the joint is read on the grid `r = 2 pi / (counts_per_rev * gear_ratio)`.
//! The count is the nearest one (a mid-tread quantizer, `q_meas = r round((q + n) / r)`,
//! `|q_meas - q - n| <= r / 2`): a real counter truncates, which is the same grid shifted by
//! half a count, i.e. another choice of the encoder's zero. The noise `n ~ N(0, noise_rad^2)`
//! acts before the quantizer (jitter of the shaft or the signal), so a measurement always
//! lies on the grid. With `counts_per_rev = inf` the position is read unquantized.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub struct Encoder {
    /// Joint-side resolution r per joint, rad; 0 for an unquantized reading.
    resolution: Vec<f64>,
    noise_rad: f64,
    rng: ChaCha8Rng,
    /// The second Box-Muller deviate, kept for the next draw.
    spare: Option<f64>,
}

impl Encoder {
    /// `counts_per_rev` and `gear_ratio` per joint, already validated (positive; counts may
    /// be infinite).
    pub fn new(counts_per_rev: &[f64], gear_ratio: &[f64], noise_rad: f64, seed: u64) -> Self {
        let resolution = counts_per_rev
            .iter()
            .zip(gear_ratio)
            .map(|(counts, gear)| {
                if counts.is_infinite() {
                    0.0
                } else {
                    std::f64::consts::TAU / (counts * gear)
                }
            })
            .collect();
        Self {
            resolution,
            noise_rad,
            rng: ChaCha8Rng::seed_from_u64(seed),
            spare: None,
        }
    }

    /// The joint-side resolution of each joint, rad (0: unquantized).
    pub fn resolution(&self) -> &[f64] {
        &self.resolution
    }

    /// The reading of the true positions `q` into `measured`.
    pub fn read(&mut self, q: &[f64], measured: &mut [f64]) {
        for i in 0..q.len() {
            let noisy = if self.noise_rad > 0.0 {
                q[i] + self.noise_rad * self.standard_normal()
            } else {
                q[i]
            };
            measured[i] = quantize(noisy, self.resolution[i]);
        }
    }

    /// A standard normal deviate (Box-Muller on two uniforms in (0, 1]).
    fn standard_normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = 1.0 - self.rng.random::<f64>(); // (0, 1]: ln is finite
        let u2 = self.rng.random::<f64>();
        let radius = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(radius * s);
        radius * c
    }
}

/// `r round(x / r)`; `x` itself for `r = 0`.
pub fn quantize(x: f64, resolution: f64) -> f64 {
    if resolution > 0.0 {
        resolution * (x / resolution).round()
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_lie_on_the_grid_within_half_a_count() {
        let counts = [1_048_576.0, 4096.0];
        let gear = [100.0, 1.0];
        let mut encoder = Encoder::new(&counts, &gear, 0.0, 1);
        let r = encoder.resolution().to_vec();
        assert_eq!(r[0], std::f64::consts::TAU / 104_857_600.0);
        let mut measured = [0.0; 2];
        for k in 0..1000 {
            let q = [0.3 + 1e-7 * k as f64, -1.2 + 3e-4 * k as f64];
            encoder.read(&q, &mut measured);
            for i in 0..2 {
                let counts = measured[i] / r[i];
                // The count is an integer up to the rounding of r * n (|n| < 1e7 here).
                assert!((counts - counts.round()).abs() < 1e-6, "{counts}");
                assert!((measured[i] - q[i]).abs() <= 0.5 * r[i] * (1.0 + 1e-9));
            }
        }
    }

    #[test]
    fn noise_is_seeded_and_has_the_stated_spread() {
        let mut a = Encoder::new(&[f64::INFINITY], &[1.0], 1e-3, 7);
        let mut b = Encoder::new(&[f64::INFINITY], &[1.0], 1e-3, 7);
        let (mut sum, mut sum_sq, n) = (0.0, 0.0, 100_000);
        let (mut x, mut y) = ([0.0], [0.0]);
        for _ in 0..n {
            a.read(&[0.0], &mut x);
            b.read(&[0.0], &mut y);
            assert_eq!(x[0].to_bits(), y[0].to_bits());
            sum += x[0];
            sum_sq += x[0] * x[0];
        }
        let mean = sum / n as f64;
        let std = (sum_sq / n as f64 - mean * mean).sqrt();
        // Sampling error of the standard deviation: sigma / sqrt(2 n) = 2.2e-6, 5 of them.
        assert!((std - 1e-3).abs() < 1.2e-5, "{std}");
        assert!(mean.abs() < 1.6e-5, "{mean}"); // 5 sigma / sqrt(n)
    }
}

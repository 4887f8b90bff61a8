//! Velocity and acceleration from sampled positions, one joint at a time.
//!
//! With plant step h and measured positions y_k:
//! - **difference**: `v_k = (y_k - y_{k-1}) / h`, `a_{k-1} = (v_k - v_{k-1}) / h`. On exact
//!   positions of MuJoCo's semi-implicit Euler step (`q'_{k+1} = q'_k + h q''_k`,
//!   `q_{k+1} = q_k + h q'_{k+1}`) these are the plant's q'_k and the q''_{k-1} that moved it,
//!   exactly up to rounding (the rounding of y is amplified by 1/h and 1/h^2). As estimates
//!   of a smooth signal they lag by h/2 (velocity) and h (acceleration, which is the
//!   previous step's by construction: what eq. (10) asks for).
//! - **lowpass**: the difference through a second-order Butterworth low-pass at cutoff f_c
//!   (bilinear transform with the cutoff prewarped): adds a group delay of
//!   `sqrt(2) / (2 pi f_c)` at low frequency (0.45 ms at 500 Hz) and attenuates the
//!   quantization steps above f_c by 40 dB per decade.
//! - **kalman**: a constant-acceleration Kalman filter (state q, q', q''; white jerk of
//!   spectral density `jerk_psd`; measurement variance `r^2 / 12 + sigma^2`, the uniform
//!   quantization error plus the noise): it follows a constant-acceleration motion without
//!   lag; its bandwidth, about `(jerk_psd / R)^(1/6)` rad/s for R the variance times h,
//!   sets how fast a change of acceleration is followed.

/// A second-order Butterworth low-pass, direct form I.
#[derive(Clone, Debug)]
pub struct Lowpass {
    b: [f64; 3],
    a: [f64; 2],
    x: [f64; 2],
    y: [f64; 2],
}

impl Lowpass {
    /// Cutoff `cutoff_hz` at sample period `h` (needs `cutoff_hz < 1 / (2 h)`).
    pub fn new(cutoff_hz: f64, h: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff_hz * h).tan();
        let sqrt2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + sqrt2 * k + k * k);
        let b0 = k * k * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - sqrt2 * k + k * k) * norm],
            x: [0.0; 2],
            y: [0.0; 2],
        }
    }

    /// Starts the filter at rest at `value` (input and output constant).
    pub fn reset(&mut self, value: f64) {
        self.x = [value; 2];
        self.y = [value; 2];
    }

    pub fn filter(&mut self, input: f64) -> f64 {
        let output = self.b[0] * input + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [input, self.x[0]];
        self.y = [output, self.y[0]];
        output
    }
}

/// A constant-acceleration Kalman filter of one joint: state (q, q', q'').
#[derive(Clone, Debug)]
pub struct Kalman {
    h: f64,
    /// Discrete process covariance of the white jerk.
    process: [[f64; 3]; 3],
    measurement_variance: f64,
    state: [f64; 3],
    covariance: [[f64; 3]; 3],
}

impl Kalman {
    pub fn new(h: f64, jerk_psd: f64, measurement_variance: f64) -> Self {
        let (h2, h3) = (h * h, h * h * h);
        let (h4, h5) = (h3 * h, h3 * h2);
        let s = jerk_psd;
        Self {
            h,
            // Q = s [[h^5/20, h^4/8, h^3/6], [h^4/8, h^3/3, h^2/2], [h^3/6, h^2/2, h]]
            process: [
                [s * h5 / 20.0, s * h4 / 8.0, s * h3 / 6.0],
                [s * h4 / 8.0, s * h3 / 3.0, s * h2 / 2.0],
                [s * h3 / 6.0, s * h2 / 2.0, s * h],
            ],
            // A floor keeps the gain finite for an exact, unquantized reading.
            measurement_variance: measurement_variance.max(1e-30),
            state: [0.0; 3],
            covariance: [[0.0; 3]; 3],
        }
    }

    /// Starts at position `q`, velocity `qd`, zero acceleration, with the covariance of one
    /// measurement on the position and of a step of jerk on the rates.
    pub fn reset(&mut self, q: f64, qd: f64) {
        self.state = [q, qd, 0.0];
        self.covariance = self.process;
        self.covariance[0][0] += self.measurement_variance;
    }

    /// Predicts one step and corrects with the measured position; returns (q', q'').
    pub fn update(&mut self, measured: f64) -> (f64, f64) {
        let h = self.h;
        let [q, v, a] = self.state;
        let x = [q + h * v + 0.5 * h * h * a, v + h * a, a];
        // P = F P F^T + Q, F = [[1, h, h^2/2], [0, 1, h], [0, 0, 1]].
        let f = [[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]];
        let p = &self.covariance;
        let mut fp = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                fp[i][j] = (0..3).map(|k| f[i][k] * p[k][j]).sum();
            }
        }
        let mut predicted = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                predicted[i][j] =
                    (0..3).map(|k| fp[i][k] * f[j][k]).sum::<f64>() + self.process[i][j];
            }
        }
        // H = [1, 0, 0]: S = P00 + R, K = P[:, 0] / S.
        let innovation = measured - x[0];
        let s = predicted[0][0] + self.measurement_variance;
        let gain = [
            predicted[0][0] / s,
            predicted[1][0] / s,
            predicted[2][0] / s,
        ];
        for i in 0..3 {
            self.state[i] = x[i] + gain[i] * innovation;
        }
        // P = (I - K H) P.
        let first_row = predicted[0];
        for ((row, predicted_row), k) in self.covariance.iter_mut().zip(&predicted).zip(gain) {
            for ((p, predicted_ij), p0j) in row.iter_mut().zip(predicted_row).zip(first_row) {
                *p = predicted_ij - k * p0j;
            }
        }
        (self.state[1], self.state[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lowpass_has_unit_gain_and_the_stated_delay() {
        let (h, fc) = (1e-4, 500.0);
        let mut filter = Lowpass::new(fc, h);
        filter.reset(0.0);
        // A ramp x = t comes out as t - tau once the transient has died out.
        let mut out = 0.0;
        let steps = 20_000;
        for k in 0..steps {
            out = filter.filter(k as f64 * h);
        }
        let delay = (steps - 1) as f64 * h - out;
        let expected = std::f64::consts::SQRT_2 / (std::f64::consts::TAU * fc);
        // The bilinear transform shifts the delay by O((pi f_c h)^2) = 2.5% at f_c h = 0.05.
        assert!(
            (delay / expected - 1.0).abs() < 0.03,
            "{delay} vs {expected}"
        );
        filter.reset(3.0);
        assert!((filter.filter(3.0) - 3.0).abs() < 1e-14);
    }

    #[test]
    fn the_kalman_filter_follows_a_constant_acceleration_without_lag() {
        let h = 1e-4;
        let mut kf = Kalman::new(h, 1e3, 1e-14);
        let (q0, v0, a0) = (0.5, 0.1, 2.0);
        kf.reset(q0, v0);
        let mut estimate = (0.0, 0.0);
        for k in 1..=20_000 {
            let t = k as f64 * h;
            estimate = kf.update(q0 + v0 * t + 0.5 * a0 * t * t);
        }
        let t = 20_000.0 * h;
        assert!((estimate.0 - (v0 + a0 * t)).abs() < 1e-6, "{estimate:?}");
        assert!((estimate.1 - a0).abs() < 1e-3, "{estimate:?}");
    }
}

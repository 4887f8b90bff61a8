//! Chatter in a run with a regenerative chip: what the tool tip's vibration shows.
//!
//! The signal is the tip's deviation from the path in the feed frame (x along the feed, y
//! across it, m), one sample per plant step after the transient. From it:
//! - the spectrum (Hann window, zero-padded FFT) of both components, and its largest peak
//!   away from the tooth-passing frequency and its harmonics (a forced vibration sits on
//!   those; regenerative chatter does not, except a flip exactly at half of them), and above
//!   the path's slow tracking drift (10 Hz);
//! - the growth per tooth period of that peak: its amplitude in the spectrum of the
//!   record's last quarter against the first, per tooth period between them (a periodic
//!   forced vibration, the path's slow drift, and the start's decaying transients of other
//!   modes do not enter it);
//! - the surface left behind: the tip's deviation along the tooth's direction at the
//!   instant a tooth passes the finishing angle (the exit in down milling, the entry in up
//!   milling), positive into the material, once per tooth.

use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// The growth per tooth period above which the verdict is chatter. Not 1: the growth of a
/// vibration that neither grows nor decays, measured over a 1 s record of the chatter
/// scenario (`models/chatter_scenario.toml`, IDPD-HC at 2 to 3 mm), scattered by up to
/// 0.008 either side of 1; over the last three quarters of the record (about 100 tooth
/// periods) 1.01 is an amplitude grown 2.7 times.
pub const CHATTER_GROWTH: f64 = 1.01;

/// The chatter metrics of one run (in `metrics.json` and the log's `outcome` metadata).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ChatterMetrics {
    /// Z n, Hz.
    pub tooth_passing_hz: f64,
    /// The largest peak of the tip's spectrum away from the tooth-passing harmonics, Hz;
    /// `None` when the window is shorter than 8 tooth periods.
    pub chatter_frequency_hz: Option<f64>,
    /// That peak's amplitude, mm.
    pub chatter_amplitude_mm: f64,
    /// The largest tooth-passing harmonic's amplitude (the forced vibration), mm.
    pub forced_amplitude_mm: f64,
    /// Per tooth period, the growth of the chatter peak (> 1: growing);
    /// `None` under 8 tooth periods.
    pub growth_per_tooth: Option<f64>,
    /// max |surface deviation| at the finishing angle, mm.
    pub surface_error_mm: f64,
    /// Its peak to valley, mm.
    pub surface_waviness_mm: f64,
    /// The verdict: the peak grows (`growth_per_tooth` > [`CHATTER_GROWTH`]) or the chatter peak
    /// outweighs the forced vibration (a saturated limit cycle, where teeth leave the cut,
    /// grows no more).
    pub chatter: bool,
}

/// The spectrum the metrics and the vibration plot read.
#[derive(Clone, Debug, PartialEq)]
pub struct Spectrum {
    /// Bin spacing, Hz.
    pub resolution_hz: f64,
    /// Amplitude per bin (the combined x and y amplitude of a sinusoid at that bin), m.
    pub amplitude_m: Vec<f64>,
}

impl Spectrum {
    pub fn frequency_hz(&self, bin: usize) -> f64 {
        bin as f64 * self.resolution_hz
    }
}

/// The tip's deviation after the transient, kept for the analysis.
#[derive(Clone, Debug)]
pub struct VibrationRecord {
    pub plant_dt_s: f64,
    pub tooth_period_s: f64,
    /// The time of the first sample, s.
    pub start_s: f64,
    /// Feed-frame deviation per step, m.
    pub deviation_m: Vec<[f64; 2]>,
    /// Per step, the spindle angle of tooth 0, rad.
    pub spindle_angle: Vec<f64>,
    /// The finishing angle phi_f, rad, and the pitch 2 pi / Z.
    pub finishing_angle: f64,
    pub pitch: f64,
}

/// Samples kept at most (2^21: 210 s at 0.1 ms); older ones are dropped from the front.
pub const MAX_SAMPLES: usize = 1 << 21;

impl VibrationRecord {
    /// The metrics of the record (see the module's text).
    pub fn metrics(&self) -> ChatterMetrics {
        let tooth_passing_hz = 1.0 / self.tooth_period_s;
        let periods = self.deviation_m.len() as f64 * self.plant_dt_s / self.tooth_period_s;
        let enough = periods >= 8.0;
        let spectrum = self.spectrum();
        let record_s = self.deviation_m.len() as f64 * self.plant_dt_s;
        let (chatter_peak, forced_peak) = self.peaks(&spectrum, record_s);
        let chatter_frequency_hz = chatter_peak
            .filter(|_| enough)
            .map(|(bin, _)| spectrum.frequency_hz(bin));
        let growth_per_tooth = chatter_frequency_hz.and_then(|f| self.growth_per_tooth(f));
        let surface = self.surface_deviation();
        let (low, high) = surface
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(*v), h.max(*v))
            });
        let chatter_amplitude = chatter_peak.map_or(0.0, |(_, a)| a);
        ChatterMetrics {
            tooth_passing_hz,
            chatter_frequency_hz,
            chatter_amplitude_mm: 1e3 * chatter_amplitude,
            forced_amplitude_mm: 1e3 * forced_peak,
            growth_per_tooth,
            surface_error_mm: 1e3 * surface.iter().fold(0.0f64, |m, v| m.max(v.abs())),
            surface_waviness_mm: if surface.is_empty() {
                0.0
            } else {
                1e3 * (high - low)
            },
            chatter: growth_per_tooth.is_some_and(|g| g > CHATTER_GROWTH)
                || (enough && chatter_amplitude > forced_peak),
        }
    }

    /// The largest peak off the harmonics (bin, amplitude) and the largest harmonic's
    /// amplitude. Off: further than max(3 / T, 8% of the tooth frequency) from every
    /// harmonic (the Hann window's main lobe is 2 / T wide either side, T the record's
    /// length; a slow modulation of the forced vibration, the feed turning along the path,
    /// puts sidebands a few Hz from each harmonic) and above the path's slow drift (10 Hz,
    /// or 8 / T: the drift's leakage; a robot mode under that is not looked at).
    fn peaks(&self, spectrum: &Spectrum, record_s: f64) -> (Option<(usize, f64)>, f64) {
        let tooth_passing_hz = 1.0 / self.tooth_period_s;
        let clear_hz = (3.0 / record_s)
            .max(0.08 * tooth_passing_hz)
            .max(2.0 * spectrum.resolution_hz);
        let drift_hz = (8.0 / record_s).max(10.0);
        let (mut chatter_peak, mut forced_peak) = (None::<(usize, f64)>, 0.0f64);
        for (bin, &a) in spectrum.amplitude_m.iter().enumerate().skip(1) {
            let f = spectrum.frequency_hz(bin);
            let harmonic = (f / tooth_passing_hz).round();
            if harmonic >= 1.0 && (f - harmonic * tooth_passing_hz).abs() <= clear_hz {
                forced_peak = forced_peak.max(a);
            } else if f > drift_hz && chatter_peak.is_none_or(|(_, best)| a > best) {
                chatter_peak = Some((bin, a));
            }
        }
        (chatter_peak, forced_peak)
    }

    /// The amplitude spectrum of the whole record ([`spectrum_of`]).
    pub fn spectrum(&self) -> Spectrum {
        spectrum_of(&self.deviation_m, self.plant_dt_s)
    }

    /// The growth per tooth period of the vibration at `frequency_hz`: its amplitude in the
    /// spectrum of the record's last quarter against the first, to the power one over the
    /// tooth periods between the quarters' centres. `None` under 8 tooth periods a quarter.
    fn growth_per_tooth(&self, frequency_hz: f64) -> Option<f64> {
        let n = self.deviation_m.len();
        let quarter = n / 4;
        let quarter_s = quarter as f64 * self.plant_dt_s;
        if quarter_s < 8.0 * self.tooth_period_s {
            return None;
        }
        // Within the main lobe of a quarter's window, 2 / T_quarter.
        let width_hz = 2.0 / quarter_s;
        let amplitude = |samples: &[[f64; 2]]| {
            let s = spectrum_of(samples, self.plant_dt_s);
            s.amplitude_m
                .iter()
                .enumerate()
                .filter(|(bin, _)| (s.frequency_hz(*bin) - frequency_hz).abs() <= width_hz)
                .map(|(_, a)| *a)
                .fold(0.0f64, f64::max)
        };
        let (first, last) = (
            amplitude(&self.deviation_m[..quarter]),
            amplitude(&self.deviation_m[n - quarter..]),
        );
        if first == 0.0 {
            return None;
        }
        let apart = (n - quarter) as f64 * self.plant_dt_s / self.tooth_period_s;
        Some((last / first).powf(1.0 / apart))
    }

    /// Per tooth passing the finishing angle: the deviation along the tooth's direction
    /// (sin phi_f, cos phi_f), m (between steps: the step where the angle is crossed).
    fn surface_deviation(&self) -> Vec<f64> {
        let (s, c) = self.finishing_angle.sin_cos();
        let phase = |angle: f64| (angle - self.finishing_angle).rem_euclid(self.pitch);
        self.spindle_angle
            .windows(2)
            .zip(self.deviation_m.iter().skip(1))
            .filter(|(w, _)| phase(w[1]) < phase(w[0]))
            .map(|(_, d)| d[0] * s + d[1] * c)
            .collect()
    }
}

/// The amplitude spectrum of `samples` (both components) at step `dt` (s), Hann-windowed,
/// the mean removed, zero-padded to a power of two.
pub fn spectrum_of(samples: &[[f64; 2]], dt: f64) -> Spectrum {
    let n = samples.len();
    if n < 2 {
        return Spectrum {
            resolution_hz: 0.0,
            amplitude_m: Vec::new(),
        };
    }
    let size = n.next_power_of_two();
    let window: Vec<f64> = (0..n)
        .map(|k| 0.5 - 0.5 * (TAU * k as f64 / (n - 1) as f64).cos())
        .collect();
    let window_sum: f64 = window.iter().sum();
    // A sinusoid of amplitude A gives |X| = A sum(w) / 2 at its bin.
    let scale = 2.0 / window_sum;
    let mut power = vec![0.0; size / 2 + 1];
    for component in 0..2 {
        let mean = samples.iter().map(|d| d[component]).sum::<f64>() / n as f64;
        let mut re = vec![0.0; size];
        let mut im = vec![0.0; size];
        for k in 0..n {
            re[k] = (samples[k][component] - mean) * window[k];
        }
        fft(&mut re, &mut im);
        for (bin, p) in power.iter_mut().enumerate() {
            *p += (re[bin] * scale).powi(2) + (im[bin] * scale).powi(2);
        }
    }
    Spectrum {
        resolution_hz: 1.0 / (size as f64 * dt),
        amplitude_m: power.into_iter().map(f64::sqrt).collect(),
    }
}

/// In-place iterative radix-2 FFT (`re.len()` a power of two), X_k = sum x_n e^{-2 pi i k n / N}.
pub fn fft(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    debug_assert!(n.is_power_of_two() && im.len() == n);
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let angle = -TAU / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (ws, wc) = (angle * k as f64).sin_cos();
                let (a, b) = (start + k, start + k + len / 2);
                let (tr, ti) = (re[b] * wc - im[b] * ws, re[b] * ws + im[b] * wc);
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
            }
        }
        len <<= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fft_is_the_direct_dft() {
        let n = 64;
        let x: Vec<f64> = (0..n).map(|k| ((k * 7 % 11) as f64 - 5.0) * 0.3).collect();
        let (mut re, mut im) = (x.clone(), vec![0.0; n]);
        fft(&mut re, &mut im);
        for k in 0..n {
            let (mut sr, mut si) = (0.0, 0.0);
            for (m, v) in x.iter().enumerate() {
                let a = -TAU * (k * m) as f64 / n as f64;
                sr += v * a.cos();
                si += v * a.sin();
            }
            // Sums of 64 terms of O(1): rounding ~1e-14.
            assert!(
                (re[k] - sr).abs() < 1e-12 && (im[k] - si).abs() < 1e-12,
                "bin {k}"
            );
        }
    }

    /// A record made of a forced vibration at the tooth-passing harmonics, a growing or
    /// decaying sinusoid at 417 Hz, and the finishing angle passed once per tooth.
    fn record(growth_per_s: f64, chatter_amplitude: f64) -> VibrationRecord {
        let (dt, tau, teeth) = (1e-4, 1.0 / 130.0, 4);
        let omega = TAU / (tau * teeth as f64);
        let n = 10_000;
        let deviation_m = (0..n)
            .map(|k| {
                let t = k as f64 * dt;
                let forced = 2e-6 * (TAU * 130.0 * t).sin() + 1e-6 * (TAU * 260.0 * t).cos();
                let chatter =
                    chatter_amplitude * (growth_per_s * t).exp() * (TAU * 417.0 * t).sin();
                [forced + chatter, 0.5 * forced]
            })
            .collect();
        VibrationRecord {
            plant_dt_s: dt,
            tooth_period_s: tau,
            start_s: 0.0,
            deviation_m,
            spindle_angle: (0..n).map(|k| omega * k as f64 * dt).collect(),
            finishing_angle: std::f64::consts::PI,
            pitch: TAU / teeth as f64,
        }
    }

    #[test]
    fn a_growing_vibration_off_the_harmonics_is_chatter_at_its_frequency() {
        // e^{10 t}: per tooth period e^{10 tau} = 1.080.
        let m = record(10.0, 1e-9).metrics();
        let f = m.chatter_frequency_hz.unwrap();
        // Bin spacing 1 / (16384 dt) = 0.61 Hz.
        assert!((f - 417.0).abs() < 1.0, "{f}");
        let g = m.growth_per_tooth.unwrap();
        assert!((g - (10.0f64 / 130.0).exp()).abs() < 0.01, "{g}");
        assert!(m.chatter);
        // The forced part: 2 um at 130 Hz in x, 1 um in y: sqrt(2^2 + 1^2) um.
        assert!(
            (m.forced_amplitude_mm - 1e-3 * 5f64.sqrt()).abs() < 0.05e-3,
            "{m:?}"
        );
    }

    #[test]
    fn a_decaying_one_is_not() {
        let m = record(-20.0, 1e-7).metrics();
        assert!(m.growth_per_tooth.unwrap() < 1.0);
        assert!(!m.chatter, "{m:?}");
        // The surface: once per tooth (130 per second, 1 s), the deviation along the
        // tooth at phi = pi, (0, -1): -y.
        assert!(m.surface_error_mm > 0.0 && m.surface_error_mm <= 1e-3 * 1.5 + 1e-9);
    }
}

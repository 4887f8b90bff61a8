//! The scenario's `[sensing]` section: how the joint sensors read the plant. Absent, or
//! `mode = "ideal"`, the controllers read MuJoCo's exact q, q', q''. Resolved (defaults
//! filled in, every value checked) into a [`SensingSpec`], from which
//! `crate::sensing::JointSensing::new` builds the sensors without a failure left to report.

use crate::model::{ModelError, PerJoint};
use serde::{Deserialize, Serialize};

/// What the joint sensors are.
#[derive(Deserialize, Serialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum SensingMode {
    /// The plant's exact state (MuJoCo's qpos, qvel and the step's acceleration).
    #[default]
    Ideal,
    /// Encoder counts on the motor side, differentiated by an estimator.
    Encoder,
}

/// How q' or q'' is estimated from the measured positions.
#[derive(Deserialize, Serialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// Backward difference of the previous stage (positions for q', the q' estimate for q'').
    Difference,
    /// The backward difference through a second-order Butterworth low-pass at
    /// `lowpass_cutoff_hz`.
    Lowpass,
    /// A constant-acceleration Kalman filter on the measured positions (one per joint).
    Kalman,
}

impl EstimatorKind {
    pub const NAMES: [&'static str; 3] = ["difference", "lowpass", "kalman"];
}

/// `[sensing]` as written. Every key but `mode` is optional; the encoder keys are refused
/// in ideal mode (they would be ignored).
#[derive(Deserialize, Serialize, Debug, Clone, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct SensingSection {
    #[serde(default)]
    pub mode: SensingMode,
    /// Encoder counts per motor revolution, one value or one per joint; `inf` reads the
    /// position unquantized. Default 2^20.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counts_per_rev: Option<PerJoint>,
    /// Motor revolutions per joint revolution (the encoder sits on the motor): joint
    /// resolution `2 pi / (counts_per_rev * gear_ratio)`. Default 1 (a joint-side encoder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gear_ratio: Option<PerJoint>,
    /// Standard deviation of white Gaussian noise on the joint position before the
    /// quantizer, rad. Default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_rad: Option<f64>,
    /// Seed of the noise (ChaCha8): the same seed gives the same run bit for bit. Default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Measurement latency in plant steps: at step k the controller reads the sample of
    /// step k - delay_steps. Default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_steps: Option<u32>,
    /// Default `difference`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_estimate: Option<EstimatorKind>,
    /// Default `difference`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acceleration_estimate: Option<EstimatorKind>,
    /// Cutoff of the low-pass estimators, Hz (below the Nyquist frequency 1 / (2 dt)).
    /// Default 500 Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lowpass_cutoff_hz: Option<f64>,
    /// Kalman filter: spectral density of the white jerk that drives its
    /// constant-acceleration model, rad^2/s^5. Default 1e3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kalman_jerk_psd: Option<f64>,
}

/// Defaults of the encoder keys.
pub const DEFAULT_COUNTS_PER_REV: f64 = 1_048_576.0; // 2^20
pub const DEFAULT_LOWPASS_CUTOFF_HZ: f64 = 500.0;
pub const DEFAULT_KALMAN_JERK_PSD: f64 = 1e3;

impl SensingSection {
    /// The keys written in encoder-only positions, for the ideal-mode refusal.
    fn encoder_keys_set(&self) -> Vec<&'static str> {
        let mut keys = Vec::new();
        let set = [
            ("counts_per_rev", self.counts_per_rev.is_some()),
            ("gear_ratio", self.gear_ratio.is_some()),
            ("noise_rad", self.noise_rad.is_some()),
            ("seed", self.seed.is_some()),
            ("delay_steps", self.delay_steps.is_some()),
            ("velocity_estimate", self.velocity_estimate.is_some()),
            (
                "acceleration_estimate",
                self.acceleration_estimate.is_some(),
            ),
            ("lowpass_cutoff_hz", self.lowpass_cutoff_hz.is_some()),
            ("kalman_jerk_psd", self.kalman_jerk_psd.is_some()),
        ];
        for (key, is_set) in set {
            if is_set {
                keys.push(key);
            }
        }
        keys
    }
}

/// The joint sensors, resolved: what `crate::sensing::JointSensing` is built from.
#[derive(Debug, Clone, PartialEq)]
pub enum SensingSpec {
    /// The plant's exact state.
    Ideal,
    Encoder(EncoderSpec),
}

/// An encoder chain with every default filled in and every value checked.
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderSpec {
    /// Counts per motor revolution, per joint (positive; `inf`: unquantized).
    pub counts_per_rev: Vec<f64>,
    /// Motor revolutions per joint revolution, per joint (positive, finite).
    pub gear_ratio: Vec<f64>,
    /// Standard deviation of the position noise, rad (zero or positive, finite).
    pub noise_rad: f64,
    pub seed: u64,
    /// At most [`MAX_DELAY_STEPS`].
    pub delay_steps: usize,
    pub velocity_estimate: EstimatorKind,
    pub acceleration_estimate: EstimatorKind,
    /// Below the Nyquist frequency where a low-pass estimator uses it.
    pub lowpass_cutoff_hz: f64,
    pub kalman_jerk_psd: f64,
}

/// The longest measurement latency accepted, plant steps.
pub const MAX_DELAY_STEPS: u32 = 10_000;

/// `[sensing]` (`None`: absent, ideal) for `dof` joints at plant step `h` (s), resolved;
/// `origin` names where the values came from. Every refusal names its `sensing.*` key.
pub fn resolve(
    section: Option<&SensingSection>,
    dof: usize,
    h: f64,
    origin: &str,
) -> Result<SensingSpec, ModelError> {
    let bad = |key: &str, value: String, reason: &str| ModelError::BadValue {
        path: origin.to_string(),
        key: format!("sensing.{key}"),
        value,
        reason: reason.to_string(),
    };
    let Some(section) = section else {
        return Ok(SensingSpec::Ideal);
    };
    if section.mode == SensingMode::Ideal {
        if let Some(ignored) = section.encoder_keys_set().first() {
            return Err(bad(
                ignored,
                "set".into(),
                "applies to sensing.mode = \"encoder\" only (ideal sensing reads the exact state): set the mode or remove the key",
            ));
        }
        return Ok(SensingSpec::Ideal);
    }
    let counts_per_rev = match &section.counts_per_rev {
        Some(v) => v.values("sensing.counts_per_rev", dof, origin)?,
        None => vec![DEFAULT_COUNTS_PER_REV; dof],
    };
    // An encoder counts whole steps per revolution.
    if let Some(c) = counts_per_rev
        .iter()
        .find(|c| c.is_nan() || **c < 1.0 || (c.is_finite() && c.fract() != 0.0))
    {
        return Err(bad(
            "counts_per_rev",
            c.to_string(),
            "must be a whole number of counts per revolution, at least 1 (inf for an \
             unquantized reading)",
        ));
    }
    let gear_ratio = match &section.gear_ratio {
        Some(v) => v.values("sensing.gear_ratio", dof, origin)?,
        None => vec![1.0; dof],
    };
    if let Some(g) = gear_ratio.iter().find(|g| !(g.is_finite() && **g > 0.0)) {
        return Err(bad(
            "gear_ratio",
            g.to_string(),
            "must be a positive finite ratio of motor to joint revolutions",
        ));
    }
    let noise_rad = section.noise_rad.unwrap_or(0.0);
    if !(noise_rad.is_finite() && noise_rad >= 0.0) {
        return Err(bad(
            "noise_rad",
            noise_rad.to_string(),
            "must be zero or a positive finite standard deviation, rad",
        ));
    }
    let velocity_estimate = section
        .velocity_estimate
        .unwrap_or(EstimatorKind::Difference);
    let acceleration_estimate = section
        .acceleration_estimate
        .unwrap_or(EstimatorKind::Difference);
    let lowpass_cutoff_hz = section
        .lowpass_cutoff_hz
        .unwrap_or(DEFAULT_LOWPASS_CUTOFF_HZ);
    let nyquist = 0.5 / h;
    let uses_lowpass = [velocity_estimate, acceleration_estimate].contains(&EstimatorKind::Lowpass);
    let check_cutoff = uses_lowpass || section.lowpass_cutoff_hz.is_some();
    if check_cutoff
        && !(lowpass_cutoff_hz.is_finite()
            && lowpass_cutoff_hz > 0.0
            && lowpass_cutoff_hz < nyquist)
    {
        return Err(bad(
            "lowpass_cutoff_hz",
            lowpass_cutoff_hz.to_string(),
            &format!("must be positive and below the Nyquist frequency 1 / (2 plant_dt_s) = {nyquist} Hz"),
        ));
    }
    let kalman_jerk_psd = section.kalman_jerk_psd.unwrap_or(DEFAULT_KALMAN_JERK_PSD);
    if !(kalman_jerk_psd.is_finite() && kalman_jerk_psd > 0.0) {
        return Err(bad(
            "kalman_jerk_psd",
            kalman_jerk_psd.to_string(),
            "must be a positive finite spectral density, rad^2/s^5",
        ));
    }
    let delay_steps = section.delay_steps.unwrap_or(0);
    if delay_steps > MAX_DELAY_STEPS {
        return Err(bad(
            "delay_steps",
            delay_steps.to_string(),
            &format!("must be at most {MAX_DELAY_STEPS} plant steps"),
        ));
    }
    Ok(SensingSpec::Encoder(EncoderSpec {
        counts_per_rev,
        gear_ratio,
        noise_rad,
        seed: section.seed.unwrap_or(0),
        delay_steps: delay_steps as usize,
        velocity_estimate,
        acceleration_estimate,
        lowpass_cutoff_hz,
        kalman_jerk_psd,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encoder_section() -> SensingSection {
        SensingSection {
            mode: SensingMode::Encoder,
            counts_per_rev: Some(PerJoint::One(f64::INFINITY)),
            ..Default::default()
        }
    }

    #[test]
    fn bad_values_are_refused_by_key() {
        type Change = fn(&mut SensingSection);
        let cases: [(Change, &str); 5] = [
            (
                |s| s.counts_per_rev = Some(PerJoint::One(0.0)),
                "sensing.counts_per_rev",
            ),
            (
                |s| s.gear_ratio = Some(PerJoint::One(-2.0)),
                "sensing.gear_ratio",
            ),
            (|s| s.noise_rad = Some(f64::NAN), "sensing.noise_rad"),
            (
                |s| s.lowpass_cutoff_hz = Some(6000.0),
                "sensing.lowpass_cutoff_hz",
            ),
            (|s| s.delay_steps = Some(10_001), "sensing.delay_steps"),
        ];
        for (change, key) in cases {
            let mut section = encoder_section();
            change(&mut section);
            let error = resolve(Some(&section), 6, 1e-4, "s.toml")
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(error.contains(key), "{key}: {error}");
        }
    }

    #[test]
    fn encoder_keys_in_ideal_mode_are_refused() {
        let section = SensingSection {
            noise_rad: Some(1e-6),
            ..Default::default()
        };
        let error = resolve(Some(&section), 6, 1e-4, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(error.contains("sensing.noise_rad"), "{error}");
        assert_eq!(
            resolve(None, 6, 1e-4, "s.toml").unwrap(),
            SensingSpec::Ideal
        );
    }

    #[test]
    fn defaults_are_filled_in() {
        let SensingSpec::Encoder(spec) = resolve(
            Some(&SensingSection {
                mode: SensingMode::Encoder,
                ..Default::default()
            }),
            2,
            1e-4,
            "s.toml",
        )
        .unwrap() else {
            panic!("an encoder section resolves to an encoder");
        };
        assert_eq!(spec.counts_per_rev, vec![DEFAULT_COUNTS_PER_REV; 2]);
        assert_eq!(spec.gear_ratio, vec![1.0; 2]);
        assert_eq!(spec.delay_steps, 0);
        assert_eq!(spec.velocity_estimate, EstimatorKind::Difference);
        assert_eq!(spec.lowpass_cutoff_hz, DEFAULT_LOWPASS_CUTOFF_HZ);
    }
}

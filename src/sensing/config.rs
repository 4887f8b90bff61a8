//! The scenario's `[sensing]` section: how the joint sensors read the plant. Absent, or
//! `mode = "ideal"`, the controllers read MuJoCo's exact q, q', q''.

use crate::scenario::PerJoint;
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
    pub(crate) fn encoder_keys_set(&self) -> Vec<&'static str> {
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

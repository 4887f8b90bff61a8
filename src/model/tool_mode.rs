//! A mode of the tool (spindle, holder and end mill) at its tip, in one direction across
//! the tool axis: a mass-spring-damper of its own, given by its natural frequency, damping
//! ratio and static stiffness. Data of the tool, shared by the plant (slide joints between
//! the flange and the tip, `crate::emit::mjcf`) and the stability analysis
//! (`crate::chatter`).

use nalgebra::Complex;
use std::f64::consts::TAU;

/// A mode that cannot be: the text it came from and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("'{text}': {detail}")]
pub struct ToolModeError {
    pub text: String,
    pub detail: String,
}

/// A direction normal to the tool axis: in the stability analysis an axis of the feed frame
/// of [`crate::cutting`]; in the plant (`[plant] tool_modes`) an axis of the tool frame E
/// (feed: x_E, normal: y_E), which is the feed frame wherever the path keeps x_E along the
/// feed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// x: along the feed.
    Feed,
    /// y: normal to the feed, in the workpiece's plane.
    Normal,
}

impl Direction {
    /// 0 for feed (x), 1 for normal (y).
    pub fn index(self) -> usize {
        match self {
            Direction::Feed => 0,
            Direction::Normal => 1,
        }
    }
}

/// One mode of the tool at its tip.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ToolMode {
    pub direction: Direction,
    /// f_n, Hz.
    pub natural_frequency_hz: f64,
    /// zeta, dimensionless (0 < zeta < 1).
    pub damping_ratio: f64,
    /// k, N/m: the static stiffness of this mode at the tip.
    pub stiffness_n_per_m: f64,
}

impl ToolMode {
    /// omega_n = 2 pi f_n, rad/s.
    pub fn natural_frequency(&self) -> f64 {
        TAU * self.natural_frequency_hz
    }

    /// m = k / omega_n^2, kg.
    pub fn modal_mass(&self) -> f64 {
        self.stiffness_n_per_m / self.natural_frequency().powi(2)
    }

    /// The receptance of the mode at angular frequency `omega` (rad/s), m/N:
    /// 1 / (k - m omega^2 + i c omega) with c = 2 zeta sqrt(k m).
    pub fn receptance(&self, omega: f64) -> Complex<f64> {
        let wn = self.natural_frequency();
        let m = self.modal_mass();
        let denominator = Complex::new(
            m * (wn * wn - omega * omega),
            2.0 * self.damping_ratio * wn * m * omega,
        );
        Complex::new(1.0, 0.0) / denominator
    }

    /// Parses `DIRECTION:FN_HZ:ZETA:K_N_PER_M` (`feed:922:0.011:1.34e6`).
    pub fn parse(text: &str) -> Result<Self, ToolModeError> {
        let bad = |detail: String| ToolModeError {
            text: text.to_string(),
            detail,
        };
        let fields: Vec<&str> = text.split(':').collect();
        let [direction, frequency, damping, stiffness] = fields[..] else {
            return Err(bad(format!(
                "{} fields, expected 4: DIRECTION:FN_HZ:ZETA:K_N_PER_M",
                fields.len()
            )));
        };
        let direction = match direction.trim() {
            "feed" | "x" => Direction::Feed,
            "normal" | "y" => Direction::Normal,
            other => {
                return Err(bad(format!(
                    "direction '{other}' is neither 'feed' nor 'normal'"
                )))
            }
        };
        let number = |what: &str, field: &str| -> Result<f64, ToolModeError> {
            field
                .trim()
                .parse::<f64>()
                .map_err(|_| bad(format!("{what} '{field}' is not a number")))
        };
        let mode = ToolMode {
            direction,
            natural_frequency_hz: number("FN_HZ", frequency)?,
            damping_ratio: number("ZETA", damping)?,
            stiffness_n_per_m: number("K_N_PER_M", stiffness)?,
        };
        mode.validate().map_err(|e| bad(e.detail))?;
        Ok(mode)
    }

    /// Finite and positive frequency and stiffness, 0 < zeta < 1.
    pub fn validate(&self) -> Result<(), ToolModeError> {
        let bad = |detail: String| ToolModeError {
            text: format!(
                "{:?}:{}:{}:{}",
                self.direction,
                self.natural_frequency_hz,
                self.damping_ratio,
                self.stiffness_n_per_m
            )
            .to_lowercase(),
            detail,
        };
        if !(self.natural_frequency_hz.is_finite() && self.natural_frequency_hz > 0.0) {
            return Err(bad(format!(
                "FN_HZ = {} must be a positive number of Hz",
                self.natural_frequency_hz
            )));
        }
        if !(self.damping_ratio.is_finite() && self.damping_ratio > 0.0 && self.damping_ratio < 1.0)
        {
            return Err(bad(format!(
                "ZETA = {} must lie in (0, 1): an undamped mode has no stability boundary",
                self.damping_ratio
            )));
        }
        if !(self.stiffness_n_per_m.is_finite() && self.stiffness_n_per_m > 0.0) {
            return Err(bad(format!(
                "K_N_PER_M = {} must be a positive stiffness in N/m",
                self.stiffness_n_per_m
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mode_parses_and_its_receptance_is_static_and_resonant_where_it_should_be() {
        let mode = ToolMode::parse("feed:922:0.011:1.34e6").unwrap();
        assert_eq!(mode.direction, Direction::Feed);
        let k = 1.34e6;
        // Static: 1/k exactly (imaginary part zero at omega = 0).
        let g0 = mode.receptance(0.0);
        assert!((g0.re - 1.0 / k).abs() < 1e-18 && g0.im == 0.0);
        // At resonance: -i / (2 zeta k).
        let g = mode.receptance(mode.natural_frequency());
        let expected = -1.0 / (2.0 * 0.011 * k);
        assert!((g.im - expected).abs() < 1e-12 * expected.abs(), "{g}");
        assert!(g.re.abs() < 1e-12 * expected.abs());
    }

    #[test]
    fn a_bad_mode_names_its_field() {
        for (text, needle) in [
            ("feed:922:0.011", "4"),
            ("axial:922:0.011:1e6", "'axial'"),
            ("feed:-1:0.011:1e6", "FN_HZ"),
            ("feed:922:NaN:1e6", "ZETA"),
            ("feed:922:0:1e6", "ZETA"),
            ("normal:922:0.01:abc", "'abc'"),
            ("normal:922:0.01:-5", "K_N_PER_M"),
        ] {
            let error = ToolMode::parse(text).unwrap_err().to_string();
            assert!(error.contains(needle), "{text}: {error}");
        }
    }
}

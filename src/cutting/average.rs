//! Closed-form average forces of the mechanistic model over one revolution (Altintas,
//! *Manufacturing Automation*, ch. 2, "average cutting forces"): the test reference for the
//! numerical sum in [`crate::cutting::force`]. It shares nothing with that code but the
//! coefficients and the entry and exit angles.
//!
//! For a straight-flute cutter each of the Z teeth is in cut over phi_st..phi_ex once per
//! revolution, so the mean is `Z / (2 pi)` times the integral of one tooth's force over its
//! engagement (with a = axial depth, c = feed per tooth, `[f]` = f(phi_ex) - f(phi_st)):
//!
//! ```text
//! Fx_avg = (Z a / 2 pi) [ (c/4) (Ktc cos 2phi - Krc (2phi - sin 2phi)) - Kte sin phi + Kre cos phi ]
//! Fy_avg = (Z a / 2 pi) [ (c/4) (Ktc (2phi - sin 2phi) + Krc cos 2phi) - Kte cos phi - Kre sin phi ]
//! Fz_avg = (Z a / 2 pi) [ -Kac c cos phi + Kae phi ]
//! Mz_avg = (D/2) (Z a / 2 pi) [ -Ktc c cos phi + Kte phi ]
//! ```
//!
//! A helix shifts each axial element by its lag angle without changing its integral over a
//! revolution, so the same means hold for a helical tool.

use super::force::CuttingLoad;
use crate::model::process::CuttingCoefficients;
use std::f64::consts::TAU;

/// What the averages depend on, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AverageInputs {
    pub teeth: usize,
    /// D, m (only for Mz).
    pub diameter: f64,
    /// a, m.
    pub axial_depth: f64,
    /// c, m.
    pub feed_per_tooth: f64,
    /// phi_st, rad.
    pub entry: f64,
    /// phi_ex, rad.
    pub exit: f64,
}

/// The mean load on the tool over a revolution, in the feed frame (same signs as
/// [`CuttingLoad`]).
pub fn average_load(inputs: &AverageInputs, k: &CuttingCoefficients) -> CuttingLoad {
    let c = inputs.feed_per_tooth;
    let scale = inputs.teeth as f64 * inputs.axial_depth / TAU;
    let fx = |p: f64| {
        0.25 * c * (k.ktc * (2.0 * p).cos() - k.krc * (2.0 * p - (2.0 * p).sin())) - k.kte * p.sin()
            + k.kre * p.cos()
    };
    let fy = |p: f64| {
        0.25 * c * (k.ktc * (2.0 * p - (2.0 * p).sin()) + k.krc * (2.0 * p).cos())
            - k.kte * p.cos()
            - k.kre * p.sin()
    };
    let fz = |p: f64| -k.kac * c * p.cos() + k.kae * p;
    let ft = |p: f64| -k.ktc * c * p.cos() + k.kte * p;
    let between = |f: &dyn Fn(f64) -> f64| f(inputs.exit) - f(inputs.entry);
    CuttingLoad {
        fx: scale * between(&fx),
        fy: scale * between(&fy),
        fz: scale * between(&fz),
        mz: 0.5 * inputs.diameter * scale * between(&ft),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn k() -> CuttingCoefficients {
        CuttingCoefficients {
            ktc: 1844.4e6,
            krc: 513.2e6,
            kac: 1118.9e6,
            kte: 24e3,
            kre: 43e3,
            kae: -3e3,
        }
    }

    #[test]
    fn full_slot_by_hand() {
        // Full slot (0..pi): Fx_avg = (Z a / 2pi)(-Krc c pi / 2 - 2 Kre),
        // Fy_avg = (Z a / 2pi)(Ktc c pi / 2 + 2 Kte), Fz_avg = (Z a / 2pi)(2 Kac c + Kae pi),
        // Mz_avg = (D/2)(Z a / 2pi)(2 Ktc c + Kte pi). Rounding only: 1e-9 N.
        let inputs = AverageInputs {
            teeth: 4,
            diameter: 10e-3,
            axial_depth: 3e-3,
            feed_per_tooth: 0.1e-3,
            entry: 0.0,
            exit: PI,
        };
        let k = k();
        let (c, s) = (inputs.feed_per_tooth, 4.0 * inputs.axial_depth / TAU);
        let got = average_load(&inputs, &k);
        assert!((got.fx - s * (-k.krc * c * PI / 2.0 - 2.0 * k.kre)).abs() < 1e-9);
        assert!((got.fy - s * (k.ktc * c * PI / 2.0 + 2.0 * k.kte)).abs() < 1e-9);
        assert!((got.fz - s * (2.0 * k.kac * c + k.kae * PI)).abs() < 1e-9);
        assert!((got.mz - 5e-3 * s * (2.0 * k.ktc * c + k.kte * PI)).abs() < 1e-12);
    }

    #[test]
    fn table1_values() {
        // Down milling, B/D = 0.22, case 1: values from the expressions above evaluated
        // independently (by hand in Python); printed to 0.1 mN, so 1e-4 N.
        let span = 0.56f64.acos();
        let inputs = AverageInputs {
            teeth: 4,
            diameter: 10e-3,
            axial_depth: 3e-3,
            feed_per_tooth: 0.1e-3,
            entry: PI - span,
            exit: PI,
        };
        let got = average_load(&inputs, &k());
        assert!((got.fx - 97.6206).abs() < 1e-4, "{got:?}");
        assert!((got.fy - 212.1028).abs() < 1e-4);
        assert!((got.fz - 88.4310).abs() < 1e-4);
        assert!((got.mz - 0.9987).abs() < 1e-4);
    }
}

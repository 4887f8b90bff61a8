//! Where the teeth cut: the immersion interval of a tooth (entry and exit angles) from the
//! radial width and the milling mode, and the cutter geometry the force evaluation needs,
//! precomputed once.
//!
//! With the immersion angle phi counted from `+y_F` in the direction of rotation (see
//! [`crate::cutting`]), a tooth is in cut while `phi_st <= phi <= phi_ex`:
//!
//! ```text
//! up milling:    phi_st = 0,                       phi_ex = arccos(1 - 2B/D)
//! down milling:  phi_st = pi - arccos(1 - 2B/D),   phi_ex = pi
//! ```

use super::{timing, ProcessError};
use crate::model::process::{MillingMode, MillingProcess};
use std::f64::consts::{PI, TAU};

/// Entry and exit immersion angles `(phi_st, phi_ex)`, rad, for radial width `radial_width`
/// on a tool of diameter `diameter` (same unit), `0 < radial_width <= diameter`.
pub fn immersion_angles(mode: MillingMode, radial_width: f64, diameter: f64) -> (f64, f64) {
    // The engaged arc spans arccos(1 - 2B/D) from the side where the material is.
    let span = (1.0 - 2.0 * radial_width / diameter)
        .clamp(-1.0, 1.0)
        .acos();
    match mode {
        MillingMode::Up => (0.0, span),
        MillingMode::Down => (PI - span, PI),
    }
}

/// The numbers that define a cutter in cut, SI. Build it from a loaded process with
/// [`CutterSpec::from_process`] or by hand.
#[derive(Clone, Debug, PartialEq)]
pub struct CutterSpec {
    /// D, m.
    pub diameter: f64,
    /// Z.
    pub teeth: usize,
    /// beta, rad (0: straight flutes).
    pub helix_angle: f64,
    /// a, m.
    pub axial_depth: f64,
    /// Slices of the axial depth for a helical tool (ignored for a straight one).
    pub axial_slices: usize,
    /// B, m.
    pub radial_width: f64,
    pub mode: MillingMode,
    /// c, the feed per tooth of the chip thickness h = c sin(phi), m.
    pub feed_per_tooth: f64,
}

impl CutterSpec {
    /// The spec of a loaded process, with the chip feed its `chip_feed_from` selects.
    pub fn from_process(process: &MillingProcess) -> Self {
        Self {
            diameter: process.tool.diameter,
            teeth: process.tool.teeth,
            helix_angle: process.helix_angle,
            axial_depth: process.axial_depth,
            axial_slices: process.axial_slices,
            radial_width: process.radial_width,
            mode: process.mode,
            feed_per_tooth: timing::chip_feed_per_tooth(process),
        }
    }
}

/// A validated cutter with what the force evaluation needs precomputed. Immutable; the
/// force at a spindle angle is [`crate::cutting::cutting_load`].
#[derive(Clone, Debug, PartialEq)]
pub struct Cutter {
    pub(super) spec: CutterSpec,
    /// D/2, m.
    pub(super) radius: f64,
    /// Tooth pitch 2 pi / Z, rad.
    pub(super) pitch: f64,
    /// k_beta = 2 tan(beta) / D: lag angle per unit height, rad/m.
    pub(super) lag_per_height: f64,
    /// Slices actually used: 1 for straight flutes (every slice would be the same).
    pub(super) slices: usize,
    /// a / slices, m.
    pub(super) slice_height: f64,
    pub(super) entry: f64,
    pub(super) exit: f64,
    /// Lag between neighbouring slices, k_beta a / slices, rad.
    pub(super) slice_lag: f64,
    /// (sin, cos) of `k * slice_lag` for every slice k: the force turns a tooth's angle by
    /// a table entry instead of calling sin_cos per slice.
    pub(super) slice_lag_trig: Vec<(f64, f64)>,
    /// (sin, cos) of the tooth pitch.
    pub(super) pitch_trig: (f64, f64),
    /// Turns the immersion angle can pass 0 along the flute in cut: ceil(lag / 2 pi).
    pub(super) wraps: usize,
}

impl Cutter {
    /// Checks the spec and precomputes the geometry. A bad number is a
    /// [`ProcessError::BadParameter`] naming the field.
    pub fn new(spec: CutterSpec) -> Result<Self, ProcessError> {
        let bad = |name: &'static str, value: f64, reason: &str| ProcessError::BadParameter {
            name,
            value,
            reason: reason.to_string(),
        };
        let positive = |name: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(bad(name, value, "must be a positive finite number"))
            }
        };
        positive("diameter", spec.diameter)?;
        positive("axial_depth", spec.axial_depth)?;
        positive("radial_width", spec.radial_width)?;
        positive("feed_per_tooth", spec.feed_per_tooth)?;
        if spec.teeth == 0 {
            return Err(bad("teeth", 0.0, "a cutter needs at least one tooth"));
        }
        if spec.radial_width > spec.diameter {
            return Err(bad(
                "radial_width",
                spec.radial_width,
                &format!("wider than the diameter {}", spec.diameter),
            ));
        }
        if !(spec.helix_angle.is_finite() && (0.0..75f64.to_radians()).contains(&spec.helix_angle))
        {
            return Err(bad(
                "helix_angle",
                spec.helix_angle,
                "must be from 0 up to, not including, 75 degrees",
            ));
        }
        if spec.axial_slices == 0 {
            return Err(bad("axial_slices", 0.0, "at least one slice is needed"));
        }
        let lag_per_height = 2.0 * spec.helix_angle.tan() / spec.diameter;
        let slices = if lag_per_height == 0.0 {
            1
        } else {
            spec.axial_slices
        };
        let (entry, exit) = immersion_angles(spec.mode, spec.radial_width, spec.diameter);
        let slice_height = spec.axial_depth / slices as f64;
        let slice_lag = lag_per_height * slice_height;
        let pitch = TAU / spec.teeth as f64;
        Ok(Self {
            radius: 0.5 * spec.diameter,
            pitch,
            lag_per_height,
            slices,
            slice_height,
            entry,
            exit,
            slice_lag,
            slice_lag_trig: (0..slices)
                .map(|k| (k as f64 * slice_lag).sin_cos())
                .collect(),
            pitch_trig: pitch.sin_cos(),
            wraps: (lag_per_height * spec.axial_depth / TAU).ceil() as usize,
            spec,
        })
    }

    pub fn from_process(process: &MillingProcess) -> Result<Self, ProcessError> {
        Self::new(CutterSpec::from_process(process))
    }

    pub fn spec(&self) -> &CutterSpec {
        &self.spec
    }

    /// phi_st, rad.
    pub fn entry_angle(&self) -> f64 {
        self.entry
    }

    /// phi_ex, rad.
    pub fn exit_angle(&self) -> f64 {
        self.exit
    }

    /// Lag of the top of the cut behind the tip, k_beta a, rad.
    pub fn lag_across_cut(&self) -> f64 {
        self.lag_per_height * self.spec.axial_depth
    }

    /// Axial slices the force sums over (1 for straight flutes).
    pub fn slices(&self) -> usize {
        self.slices
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> CutterSpec {
        CutterSpec {
            diameter: 10e-3,
            teeth: 4,
            helix_angle: 30f64.to_radians(),
            axial_depth: 3e-3,
            axial_slices: 20,
            radial_width: 2.2e-3,
            mode: MillingMode::Down,
            feed_per_tooth: 0.1e-3,
        }
    }

    #[test]
    fn immersion_of_half_and_full_slot() {
        // Exact geometric cases: arccos(0) = pi/2, arccos(-1) = pi; 1e-15 is rounding.
        let (s, e) = immersion_angles(MillingMode::Up, 5.0, 10.0);
        assert!(s == 0.0 && (e - PI / 2.0).abs() < 1e-15);
        let (s, e) = immersion_angles(MillingMode::Down, 5.0, 10.0);
        assert!((s - PI / 2.0).abs() < 1e-15 && e == PI);
        let (s, e) = immersion_angles(MillingMode::Up, 10.0, 10.0);
        assert!(s == 0.0 && (e - PI).abs() < 1e-15);
        let (s, e) = immersion_angles(MillingMode::Down, 10.0, 10.0);
        assert!(s.abs() < 1e-15 && e == PI);
    }

    #[test]
    fn table1_immersion() {
        // B/D = 0.22: the engaged arc is arccos(0.56) = 55.94 deg.
        let (s, e) = immersion_angles(MillingMode::Down, 2.2, 10.0);
        assert!((e - s - 0.56f64.acos()).abs() < 1e-15);
        assert!(((e - s).to_degrees() - 55.94).abs() < 0.01);
    }

    #[test]
    fn straight_flutes_use_one_slice() {
        let cutter = Cutter::new(CutterSpec {
            helix_angle: 0.0,
            ..spec()
        })
        .unwrap();
        assert_eq!(cutter.slices(), 1);
        assert_eq!(Cutter::new(spec()).unwrap().slices(), 20);
    }

    #[test]
    fn bad_spec_names_the_parameter() {
        let name = |s: CutterSpec| match Cutter::new(s) {
            Err(ProcessError::BadParameter { name, .. }) => name,
            other => panic!("expected BadParameter, got {other:?}"),
        };
        assert_eq!(name(CutterSpec { teeth: 0, ..spec() }), "teeth");
        assert_eq!(
            name(CutterSpec {
                radial_width: 11e-3,
                ..spec()
            }),
            "radial_width"
        );
        assert_eq!(
            name(CutterSpec {
                axial_depth: -3e-3,
                ..spec()
            }),
            "axial_depth"
        );
        assert_eq!(
            name(CutterSpec {
                feed_per_tooth: f64::NAN,
                ..spec()
            }),
            "feed_per_tooth"
        );
        assert_eq!(
            name(CutterSpec {
                diameter: 0.0,
                ..spec()
            }),
            "diameter"
        );
    }
}

//! The cutting load on the tool at one spindle angle: the mechanistic model summed over the
//! teeth and the axial slices in cut (frames and signs: [`crate::cutting`]).
//!
//! For tooth j and the slice centred at height z (midpoint rule, `z = (s + 1/2) a / N`):
//!
//! ```text
//! phi_j(z) = phi + j 2 pi / Z - k_beta z             (wrapped to [0, 2 pi))
//! in cut    if phi_st <= phi_j(z) <= phi_ex
//! h         = c sin(phi_j)
//! dFt = (Ktc h + Kte) dz,  dFr = (Krc h + Kre) dz,  dFa = (Kac h + Kae) dz
//! Fx += -dFt cos(phi_j) - dFr sin(phi_j)
//! Fy += +dFt sin(phi_j) - dFr cos(phi_j)
//! Fz += dFa
//! Mz += (D/2) dFt
//! ```
//!
//! With regeneration ([`regenerative_cutting_load`]) the chip also carries the tool's
//! displacement since the previous tooth, `h += dx sin(phi_j) + dy cos(phi_j)`, and a slice
//! with `h <= 0` cuts nothing.
//!
//! A straight-flute tool (k_beta = 0) is evaluated with one slice of height a, which is exact.
//! Cost: one `rem_euclid`, Z * N additions and comparisons, and one `sin_cos` per run of
//! consecutive slices in cut (the rest follow by rotation); no allocation.

use super::engagement::Cutter;
use crate::model::process::CuttingCoefficients;
use std::f64::consts::TAU;

/// The cutting wrench on the tool in the feed frame F, about the tool tip (Mx = My = 0).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CuttingLoad {
    /// Feed component, N.
    pub fx: f64,
    /// Normal component, N.
    pub fy: f64,
    /// Axial component (toward the spindle), N.
    pub fz: f64,
    /// Torque about +z_F, N*m; positive, it opposes the rotation.
    pub mz: f64,
}

impl CuttingLoad {
    pub fn as_array(&self) -> [f64; 4] {
        [self.fx, self.fy, self.fz, self.mz]
    }
}

/// The load on the tool at spindle angle `spindle_angle` (rad, any value: it is wrapped).
pub fn cutting_load(
    cutter: &Cutter,
    coefficients: &CuttingCoefficients,
    spindle_angle: f64,
) -> CuttingLoad {
    let c = cutter.spec.feed_per_tooth;
    // h = c sin(phi): never negative in the engaged arc, so every slice in it cuts.
    load_with_chip(cutter, coefficients, spindle_angle, |sin, _| Some(c * sin))
}

/// The load with a regenerative chip: the tool has moved by `delta = (dx, dy)` (m, feed frame)
/// against where it was when the previous tooth passed (one tooth period ago), so each slice's
/// chip is `h = c sin(phi) + dx sin(phi) + dy cos(phi)`, and a slice whose chip is not
/// positive (out of the material, or left by the vibration) cuts nothing, edge forces
/// included. The tool is taken as translating rigidly along its flutes (no tilt). With
/// `delta = 0` this is [`cutting_load`] but for slices at exactly `h = 0`.
pub fn regenerative_cutting_load(
    cutter: &Cutter,
    coefficients: &CuttingCoefficients,
    spindle_angle: f64,
    delta: [f64; 2],
) -> CuttingLoad {
    let [dx, dy] = delta;
    // h = c sin + dx sin + dy cos, the feed and the displacement along x folded.
    let along_feed = cutter.spec.feed_per_tooth + dx;
    load_with_chip(cutter, coefficients, spindle_angle, |sin, cos| {
        let h = along_feed * sin + dy * cos;
        (h > 0.0).then_some(h)
    })
}

/// The sum over teeth and slices in the engaged arc, each slice's chip from `chip(sin(phi),
/// cos(phi))` (`None`: the slice cuts nothing).
#[inline(always)]
fn load_with_chip(
    cutter: &Cutter,
    coefficients: &CuttingCoefficients,
    spindle_angle: f64,
    chip: impl Fn(f64, f64) -> Option<f64>,
) -> CuttingLoad {
    let k = coefficients;
    let dz = cutter.slice_height;
    let step = cutter.slice_lag;
    let base = spindle_angle.rem_euclid(TAU);
    let mut load = CuttingLoad::default();
    let mut tangential_sum = 0.0;
    // (sin, cos) of the current tooth's first slice; the next tooth's is one pitch on.
    let (mut sin_first, mut cos_first) = (base - 0.5 * step).sin_cos();
    let (sin_pitch, cos_pitch) = cutter.pitch_trig;
    for tooth in 0..cutter.spec.teeth {
        // phi_j(z) of the first slice (at its mid-height), in [0, 2 pi); slice k lags it by
        // k steps, so down the flute phi may pass 0 (`wraps` times at most): the slices in
        // cut are one run per turn.
        let first = (base + tooth as f64 * cutter.pitch - 0.5 * step).rem_euclid(TAU);
        for turn in 0..=cutter.wraps {
            let top = first + turn as f64 * TAU;
            let (start, end) = slices_in_cut(cutter, top, step);
            if start >= end {
                continue;
            }
            // sin(a - b) = sin a cos b - cos a sin b, cos(a - b) = cos a cos b + sin a sin b.
            let (sin_lag, cos_lag) = cutter.slice_lag_trig[start];
            let mut sin = sin_first * cos_lag - cos_first * sin_lag;
            let mut cos = cos_first * cos_lag + sin_first * sin_lag;
            let (sin_step, cos_step) = cutter.slice_lag_trig.get(1).copied().unwrap_or((0.0, 1.0));
            for _ in start..end {
                if let Some(h) = chip(sin, cos) {
                    let d_ft = (k.ktc * h + k.kte) * dz; // dFt = (Ktc h + Kte) dz
                    let d_fr = (k.krc * h + k.kre) * dz; // dFr = (Krc h + Kre) dz
                    let d_fa = (k.kac * h + k.kae) * dz; // dFa = (Kac h + Kae) dz
                    load.fx += -d_ft * cos - d_fr * sin;
                    load.fy += d_ft * sin - d_fr * cos;
                    load.fz += d_fa;
                    tangential_sum += d_ft;
                }
                (sin, cos) = (
                    sin * cos_step - cos * sin_step,
                    cos * cos_step + sin * sin_step,
                );
            }
        }
        (sin_first, cos_first) = (
            sin_first * cos_pitch + cos_first * sin_pitch,
            cos_first * cos_pitch - sin_first * sin_pitch,
        );
    }
    load.mz = cutter.radius * tangential_sum;
    load
}

/// The slices `start..end` whose immersion angle `top - k step` lies in the engaged arc
/// `[entry, exit]` (the whole flute, or none, for a straight one: `step = 0`).
fn slices_in_cut(cutter: &Cutter, top: f64, step: f64) -> (usize, usize) {
    let (entry, exit, slices) = (cutter.entry, cutter.exit, cutter.slices);
    if step <= 0.0 {
        let engaged = (entry..=exit).contains(&top);
        return (0, if engaged { slices } else { 0 });
    }
    // k >= (top - exit) / step and k <= (top - entry) / step; `as` truncates toward zero
    // (and saturates), which is floor for the non-negative values that matter here.
    let low = (top - exit) / step;
    let high = (top - entry) / step;
    if high < 0.0 {
        return (0, 0);
    }
    let start = if low <= 0.0 {
        0
    } else {
        let whole = low as usize;
        whole + usize::from((whole as f64) < low)
    };
    let end = (high as usize).saturating_add(1).min(slices);
    (start, end.max(start))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cutting::average::{average_load, AverageInputs};
    use crate::cutting::engagement::CutterSpec;
    use crate::model::process::{load_process, MillingMode, MillingProcess};
    use std::f64::consts::PI;

    fn table1() -> MillingProcess {
        let path = concat!(env!("MILLSIM_SOURCE_DIR"), "/models/table1_robot.toml");
        load_process(std::path::Path::new(path)).unwrap()
    }

    fn cutter(mode: MillingMode, helix_deg: f64) -> Cutter {
        let p = table1();
        Cutter::new(CutterSpec {
            mode,
            helix_angle: helix_deg.to_radians(),
            ..CutterSpec::from_process(&p)
        })
        .unwrap()
    }

    /// Mean over one revolution of K samples at phi_k = phi_0 + 2 pi k / K.
    fn sampled_mean(
        cutter: &Cutter,
        k: &CuttingCoefficients,
        start: f64,
        samples: usize,
    ) -> [f64; 4] {
        let mut sum = [0.0; 4];
        for i in 0..samples {
            let load = cutting_load(cutter, k, start + TAU * i as f64 / samples as f64);
            for (s, v) in sum.iter_mut().zip(load.as_array()) {
                *s += v;
            }
        }
        sum.map(|s| s / samples as f64)
    }

    /// The sum of the slice forces written plainly: every tooth and slice, its own
    /// sin_cos, wrapped with rem_euclid.
    fn slice_by_slice(cutter: &Cutter, k: &CuttingCoefficients, spindle_angle: f64) -> [f64; 4] {
        let spec = cutter.spec();
        let (dz, c) = (cutter.slice_height, spec.feed_per_tooth);
        let step = cutter.lag_per_height * dz;
        let mut sum = [0.0; 4];
        for tooth in 0..spec.teeth {
            for slice in 0..cutter.slices() {
                let phi = (spindle_angle + tooth as f64 * cutter.pitch
                    - (slice as f64 + 0.5) * step)
                    .rem_euclid(TAU);
                if phi < cutter.entry_angle() || phi > cutter.exit_angle() {
                    continue;
                }
                let (sin, cos) = phi.sin_cos();
                let h = c * sin;
                let (d_ft, d_fr, d_fa) = (
                    (k.ktc * h + k.kte) * dz,
                    (k.krc * h + k.kre) * dz,
                    (k.kac * h + k.kae) * dz,
                );
                sum[0] += -d_ft * cos - d_fr * sin;
                sum[1] += d_ft * sin - d_fr * cos;
                sum[2] += d_fa;
                sum[3] += cutter.radius * d_ft;
            }
        }
        sum
    }

    #[test]
    fn the_fast_sum_is_the_slice_by_slice_sum() {
        // Table 1's cutter, and a long helical flute whose immersion angle passes 0 twice
        // along the cut (lag 2 tan(60 deg) 40 mm / 10 mm = 13.9 rad). The fast sum turns the
        // angles by table entries; the plain one calls sin_cos per slice: they differ by the
        // rounding of a few products of O(1) terms, ~1e-15 of the force.
        let p = table1();
        let k = p.cases[0].coefficients;
        let long = Cutter::new(CutterSpec {
            helix_angle: 60f64.to_radians(),
            axial_depth: 0.04,
            axial_slices: 200,
            ..CutterSpec::from_process(&p)
        })
        .unwrap();
        assert!(long.wraps >= 2);
        for cutter in [
            cutter(MillingMode::Down, 30.0),
            cutter(MillingMode::Up, 30.0),
            long,
        ] {
            for i in 0..500 {
                let angle = -3.0 + 0.0371 * i as f64;
                let fast = cutting_load(&cutter, &k, angle).as_array();
                let plain = slice_by_slice(&cutter, &k, angle);
                let scale = plain.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                for (a, b) in fast.iter().zip(&plain) {
                    assert!(
                        (a - b).abs() < 1e-12 * scale,
                        "angle {angle}: {fast:?} vs {plain:?}"
                    );
                }
            }
        }
    }

    /// Without displacement the regenerative chip is the nominal one: the same load, bit for
    /// bit, wherever no slice sits at exactly h = 0 (Table 1's helical cutter, both modes).
    #[test]
    fn the_regenerative_load_without_displacement_is_the_nominal_load() {
        let k = table1().case(1).unwrap().coefficients;
        for cutter in [
            cutter(MillingMode::Down, 30.0),
            cutter(MillingMode::Up, 30.0),
        ] {
            for i in 0..400 {
                let angle = 0.0123 + 0.0157 * i as f64;
                assert_eq!(
                    regenerative_cutting_load(&cutter, &k, angle, [0.0, 0.0]),
                    cutting_load(&cutter, &k, angle),
                    "angle {angle}"
                );
            }
        }
    }

    fn reference(cutter: &Cutter, k: &CuttingCoefficients) -> [f64; 4] {
        let spec = cutter.spec();
        average_load(
            &AverageInputs {
                teeth: spec.teeth,
                diameter: spec.diameter,
                axial_depth: spec.axial_depth,
                feed_per_tooth: spec.feed_per_tooth,
                entry: cutter.entry_angle(),
                exit: cutter.exit_angle(),
            },
            k,
        )
        .as_array()
    }

    #[test]
    fn single_tooth_at_full_immersion_point() {
        // Full slot, straight flutes, one tooth at phi = pi/2 (facing the feed): the chip
        // is c, Fx = -Fr (the radial force pushes the tool back against the feed),
        // Fy = +Ft, Fz = Fa, Mz = (D/2) Ft.
        let p = table1();
        let spec = CutterSpec {
            teeth: 1,
            helix_angle: 0.0,
            radial_width: p.tool.diameter,
            mode: MillingMode::Up,
            ..CutterSpec::from_process(&p)
        };
        let cutter = Cutter::new(spec.clone()).unwrap();
        let k = p.case(1).unwrap().coefficients;
        let load = cutting_load(&cutter, &k, PI / 2.0);
        let (a, c) = (spec.axial_depth, spec.feed_per_tooth);
        let ft = a * (k.ktc * c + k.kte);
        let fr = a * (k.krc * c + k.kre);
        let fa = a * (k.kac * c + k.kae);
        // cos(pi/2) = 6e-17 in f64: 1e-12 N is far below any force here.
        assert!((load.fx + fr).abs() < 1e-12, "{load:?}");
        assert!((load.fy - ft).abs() < 1e-12);
        assert!((load.fz - fa).abs() < 1e-12);
        assert!((load.mz - 0.5 * spec.diameter * ft).abs() < 1e-12);
        assert!(
            load.mz > 0.0,
            "Mz opposes the rotation: positive about +z_F"
        );
        // Out of cut (phi = 3 pi / 2) there is no force.
        assert_eq!(cutting_load(&cutter, &k, 1.5 * PI), CuttingLoad::default());
    }

    #[test]
    fn forces_point_the_way_milling_pushes() {
        // Means over a revolution, Table 1 cut, case 1. Up milling pushes the tool back
        // against the feed (Fx < 0); down milling pulls it along (Fx > 0) and pushes it
        // away from the material, which lies on the -y_F side (Fy > 0).
        let k = table1().case(1).unwrap().coefficients;
        let up = sampled_mean(&cutter(MillingMode::Up, 0.0), &k, 0.0, 3600);
        let down = sampled_mean(&cutter(MillingMode::Down, 0.0), &k, 0.0, 3600);
        assert!(
            up[0] < 0.0 && down[0] > 0.0 && down[1] > 0.0,
            "{up:?} {down:?}"
        );
        assert!(up[3] > 0.0 && down[3] > 0.0);
    }

    /// Relative error of each component of `got` against `want`.
    fn relative(got: &[f64; 4], want: &[f64; 4]) -> [f64; 4] {
        std::array::from_fn(|i| ((got[i] - want[i]) / want[i]).abs())
    }

    /// Worst relative error of the sampled mean against the closed form over both modes,
    /// both Table 2 cases, every component and three start angles (one of them, 0, puts the
    /// up-milling entry exactly on a sample).
    fn worst_mean_error(helix_deg: f64, samples: usize) -> f64 {
        let p = table1();
        let mut worst: f64 = 0.0;
        for mode in [MillingMode::Down, MillingMode::Up] {
            let cutter = cutter(mode, helix_deg);
            for case in &p.cases {
                let k = &case.coefficients;
                let want = reference(&cutter, k);
                for start in [0.0, 0.1, 1.0] {
                    let got = sampled_mean(&cutter, k, start, samples);
                    worst = relative(&got, &want).into_iter().fold(worst, f64::max);
                }
            }
        }
        worst
    }

    #[test]
    fn straight_flute_means_match_closed_form() {
        // The acceptance bound is 0.5%. The sampled mean of a force with jumps (the edge
        // forces at entry and exit, the thick chip at a down-milling entry) errs by up to
        // |jump| / K per jump and tooth. The hardest component is the up-milling normal
        // force Fy of case 2: its mean, 4.7 N, is small against jumps of 130 N and 300 N,
        // and needs K = 36000 (0.01 deg; measured worst 0.20%). Down milling reaches 0.09%
        // already at K = 3600.
        let worst = worst_mean_error(0.0, 36_000);
        assert!(worst < 5e-3, "worst relative error {worst}");
    }

    #[test]
    fn helix_keeps_the_mean() {
        // Each slice is the straight-flute force shifted by its lag angle; a shift does not
        // change the mean over a revolution. The 20 slices spread each jump over 20 smaller
        // ones at different sample phases, so fewer samples suffice: K = 7200 gives a
        // measured worst of 0.09% (K = 3600, the CLI default: 0.36%).
        let worst = worst_mean_error(30.0, 7200);
        assert!(worst < 5e-3, "worst relative error {worst}");
    }

    #[test]
    fn default_sampling_meets_the_bound_for_table1() {
        // What `millsim forces` prints by default: the model file's cut (down milling,
        // 30 deg helix) at 3600 samples per revolution. Measured worst 0.024%.
        let p = table1();
        let cutter = Cutter::from_process(&p).unwrap();
        for case in &p.cases {
            let k = &case.coefficients;
            let err = relative(&sampled_mean(&cutter, k, 0.0, 3600), &reference(&cutter, k));
            assert!(
                err.iter().all(|e| *e < 5e-3),
                "case {}: {err:?}",
                case.number
            );
        }
    }

    #[test]
    fn helix_changes_the_shape() {
        // The helix spreads each tooth's entry over the lag k_beta a = 19.8 deg: the jump at
        // the down-milling entry is smoothed and the peak drops. 5% is a conservative floor
        // for the peak drop (the lag is a third of the 56 deg engagement).
        let p = table1();
        let k = p.case(1).unwrap().coefficients;
        let straight = cutter(MillingMode::Down, 0.0);
        let helical = cutter(MillingMode::Down, 30.0);
        let peak = |c: &Cutter| {
            (0..3600)
                .map(|i| cutting_load(c, &k, TAU * i as f64 / 3600.0).fy.abs())
                .fold(0.0, f64::max)
        };
        let (ps, ph) = (peak(&straight), peak(&helical));
        assert!(ph < 0.95 * ps, "peak |Fy| straight {ps}, helical {ph}");
        // The largest step between neighbouring samples (0.1 deg apart): a jump for
        // straight flutes, a ramp of about 1/20 of it (one slice) for the helix.
        let step = |c: &Cutter| {
            (0..3600)
                .map(|i| {
                    let a = TAU * i as f64 / 3600.0;
                    (cutting_load(c, &k, a + TAU / 3600.0).fy - cutting_load(c, &k, a).fy).abs()
                })
                .fold(0.0, f64::max)
        };
        assert!(step(&helical) < 0.1 * step(&straight));
    }

    #[test]
    fn slices_converge() {
        // 20 slices (the model file's default) against 2000: the midpoint rule on a
        // piecewise-smooth integrand differs at most by one slice's share near a jump,
        // i.e. about 1/20 of the entry jump; 6% of the peak bounds that.
        let p = table1();
        let k = p.case(1).unwrap().coefficients;
        let coarse = cutter(MillingMode::Down, 30.0);
        let fine = Cutter::new(CutterSpec {
            axial_slices: 2000,
            ..coarse.spec().clone()
        })
        .unwrap();
        let mut worst: f64 = 0.0;
        let mut peak: f64 = 0.0;
        for i in 0..720 {
            let a = TAU * i as f64 / 720.0;
            let (c, f) = (cutting_load(&coarse, &k, a), cutting_load(&fine, &k, a));
            worst = worst.max((c.fy - f.fy).abs());
            peak = peak.max(f.fy.abs());
        }
        assert!(worst < 0.06 * peak, "worst {worst} N of peak {peak} N");
    }

    #[test]
    fn angle_wraps() {
        let cutter = cutter(MillingMode::Down, 30.0);
        let k = table1().case(2).unwrap().coefficients;
        let a = cutting_load(&cutter, &k, 2.5);
        let b = cutting_load(&cutter, &k, 2.5 + 3.0 * TAU);
        let c = cutting_load(&cutter, &k, 2.5 - 2.0 * TAU);
        // Wrapping adds rounding of a few ulps of 20 rad to the angle: 1e-9 N.
        for (x, y) in a.as_array().iter().zip(b.as_array()) {
            assert!((x - y).abs() < 1e-9);
        }
        for (x, y) in a.as_array().iter().zip(c.as_array()) {
            assert!((x - y).abs() < 1e-9);
        }
    }

    #[test]
    fn period_is_one_tooth_pitch() {
        let cutter = cutter(MillingMode::Up, 30.0);
        let k = table1().case(1).unwrap().coefficients;
        for i in 0..50 {
            let a = 0.013 + i as f64 * 0.1;
            let x = cutting_load(&cutter, &k, a);
            let y = cutting_load(&cutter, &k, a + TAU / 4.0);
            for (u, v) in x.as_array().iter().zip(y.as_array()) {
                assert!((u - v).abs() < 1e-9);
            }
        }
    }
}

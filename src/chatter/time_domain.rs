//! The time-domain stability test: the modal tool as a MuJoCo plant, cut by the regenerative
//! force of [`super::regenerative`], and the critical depth found by bisection on the growth
//! of its vibration.
//!
//! **The plant.** One slide joint per mode, in a chain from the world to the tool tip's site,
//! each with the mode's stiffness, damping and, as armature, its modal mass (the bodies
//! themselves weigh 1e-9 kg, so the mass matrix is diagonal to 1e-7 relative). A force at the
//! tip drives every mode along its direction, and the tip moves by the sum of its
//! direction's modal coordinates. MuJoCo integrates it (Euler, the damping implicit).
//!
//! **A run at one (speed, depth).** First the cut without regeneration (h = c sin phi) until
//! the modes' transients have decayed 30 time constants: the tool then vibrates in its
//! periodic forced response, for which r(t) - r(t - tau) = 0, so it also solves the
//! regenerative equation. Then regeneration is switched on and every mode's velocity is
//! perturbed by 1e-3 of `c w_n`. The tip is sampled once per tooth period; the differences of
//! successive samples remove the periodic part and hold only the perturbation, which in the
//! linear regime obeys the one-period map whose multipliers SDM computes. A linear recurrence
//! of order 2n + 2 (n modes) fitted to them by least squares, after the first tenth, gives
//! those multipliers: the largest tells growth (|mu| > 1) from decay, and flip (real,
//! negative) from Hopf (complex). The forced response is linear in the depth, so it is
//! simulated once per speed at unit depth and scaled.
//!
//! **The force in a step** is the mean of the regenerative force at `samples` instants over
//! `[t - dt/2, t + dt/2]` (the tip extrapolated with its velocity, the delayed tip
//! interpolated from the history): MuJoCo's Euler step, read as leapfrog, applies the force
//! at t as the impulse of that interval, and a tooth's entry and exit fall inside steps. A
//! mean over `[t, t + dt]` lags by half a step (measured: 3% low on the benchmark at 10 us).
//! The step divides the tooth period ([`ModalPlant::step_for`]).

use super::cut::StabilityCut;
use super::modal::{Direction, ModalTool};
use super::regenerative::{regenerative_force, TipHistory};
use super::sdm::{largest_eigenvalue, ChatterKind};
use crate::plant::{Bridge, MujocoPlant, PlantError, DEFAULT_TOOL_SITE};
use crate::spatial::Wrench;
use nalgebra::{Complex, DMatrix, DVector, Vector2, Vector3};
use std::f64::consts::TAU;

/// Settings of the time-domain test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeDomainOptions {
    /// The largest plant step, s; `None`: the smaller of 1/100 of the tooth period and 1/80
    /// of the highest natural period. The step taken divides the tooth period
    /// ([`ModalPlant::step_for`]).
    pub plant_step_s: Option<f64>,
    /// c, m: the nominal chip (it sets the forced vibration, not the stability).
    pub feed_per_tooth_m: f64,
    /// Tooth periods observed after the perturbation.
    pub observed_periods: usize,
    /// Force samples per plant step.
    pub force_samples: usize,
    /// Bisection stops when the bracket is this fraction of its upper end.
    pub relative_tolerance: f64,
}

impl Default for TimeDomainOptions {
    fn default() -> Self {
        Self {
            plant_step_s: None,
            feed_per_tooth_m: 1e-4,
            observed_periods: 120,
            force_samples: 64,
            relative_tolerance: 1e-3,
        }
    }
}

/// What one run showed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Growth {
    /// The largest multiplier of the fitted recurrence (per tooth period).
    pub multiplier: Complex<f64>,
    /// The perturbation grew beyond 5% of the feed (the cut left the linear regime): unstable
    /// whatever the fit says.
    pub saturated: bool,
    /// Plant steps taken.
    pub steps: usize,
}

impl Growth {
    pub fn grows(&self) -> bool {
        self.saturated || self.multiplier.norm() > 1.0
    }
}

/// The boundary the bisection found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeBoundary {
    /// The bracket's unstable end, m.
    pub critical_depth_m: f64,
    /// The kind of the growth at that depth.
    pub kind: ChatterKind,
    pub multiplier: Complex<f64>,
    /// Runs made (each one simulation).
    pub runs: usize,
    /// Plant steps over all runs.
    pub steps: usize,
    pub plant_step_s: f64,
}

/// The MJCF of the modal tool: one slide joint per mode, chained, the tip site last.
pub fn modal_mjcf(tool: &ModalTool, timestep: f64) -> String {
    use crate::emit::xml::{Element, XmlWriter};
    let mut w = XmlWriter::new();
    let written = (|| -> Result<(), crate::emit::EmitError> {
        w.open(Element::new("mujoco").attr("model", "modal_tool"))?;
        w.empty(
            Element::new("option")
                .num("timestep", timestep)
                .nums("gravity", &[0.0; 3])
                .attr("integrator", "Euler"),
        )?;
        w.open(Element::new("worldbody"))?;
        crate::emit::mjcf::write_tool_modes(&mut w, &nalgebra::Isometry3::identity(), &tool.modes)?;
        w.empty(Element::new("site").attr("name", DEFAULT_TOOL_SITE))?;
        for _ in &tool.modes {
            w.close();
        }
        w.close();
        w.close();
        Ok(())
    })();
    written.expect("validated modes and a finite step write a valid MJCF");
    w.finish()
}

/// The modal tool in MuJoCo.
pub struct ModalPlant {
    plant: MujocoPlant,
    tool: ModalTool,
    /// The forced response at unit depth of the last (speed, step, feed) warmed up.
    warm: Option<WarmStart>,
}

/// The end of the cut without regeneration at a depth of 1 m: the response is linear in the
/// depth (the force is, and the plant starts at rest), so every depth at the same speed, step
/// and feed starts from this, scaled, instead of warming up again.
struct WarmStart {
    key: (f64, f64, f64),
    history: Vec<Vector2<f64>>,
    q: Vec<f64>,
    qd: Vec<f64>,
}

impl ModalPlant {
    /// Compiles [`modal_mjcf`] (through a file in the temporary directory, removed after).
    pub fn new(tool: &ModalTool) -> Result<Self, PlantError> {
        let path = std::env::temp_dir().join(format!(
            "millsim-modal-tool-{}-{:p}.xml",
            std::process::id(),
            tool
        ));
        std::fs::write(&path, modal_mjcf(tool, 1e-5)).map_err(|e| PlantError::InvalidInput {
            what: "the modal tool's MJCF",
            value: format!("{} ({e})", path.display()),
            requirement: "a writable temporary directory (TMPDIR)",
        })?;
        let loaded = MujocoPlant::load_mjcf(&path);
        let _ = std::fs::remove_file(&path);
        let mut plant = loaded?;
        // The direct bridge when MuJoCo's library allows it; Python otherwise (same results).
        let _ = plant.set_bridge(Bridge::Direct);
        Ok(Self {
            plant,
            tool: tool.clone(),
            warm: None,
        })
    }

    /// The plant step at `spindle_rpm`: the tooth period divided by the smallest whole
    /// number of steps that keeps the step at or under the one asked for (by default the
    /// smaller of 1/100 of the tooth period and 1/80 of the highest natural period).
    ///
    /// A whole number of steps per tooth period keeps the simulated forced vibration exactly
    /// periodic: with a fractional one, where a tooth's entry falls within a step drifts from
    /// period to period, and the error of that (small, but not smaller than the perturbation)
    /// repeats over several periods and shows up as a multiplier on the unit circle
    /// (measured: e^{2 pi i / 3} at 208.33 steps per period).
    pub fn step_for(
        &self,
        cut: &StabilityCut,
        spindle_rpm: f64,
        options: &TimeDomainOptions,
    ) -> f64 {
        let tau = cut.tooth_period(spindle_rpm);
        let (_, w_max) = self.tool.frequency_span();
        let at_most = options
            .plant_step_s
            .unwrap_or((tau / 100.0).min(TAU / w_max / 80.0));
        tau / (tau / at_most).ceil()
    }

    /// One run at (`spindle_rpm`, `depth_m`).
    pub fn run(
        &mut self,
        cut: &StabilityCut,
        spindle_rpm: f64,
        depth_m: f64,
        options: &TimeDomainOptions,
    ) -> Result<Growth, PlantError> {
        let dt = self.step_for(cut, spindle_rpm, options);
        let n = self.tool.modes.len();
        self.plant.set_timestep(dt)?;
        let tau = cut.tooth_period(spindle_rpm);
        let omega = TAU * spindle_rpm / 60.0;
        let c = options.feed_per_tooth_m;
        let slowest = self
            .tool
            .modes
            .iter()
            .map(|m| m.damping_ratio * m.natural_frequency())
            .fold(f64::INFINITY, f64::min);
        let warm_steps = ((30.0 / slowest).max(5.0 * tau) / dt).ceil() as usize;
        let observe_steps =
            ((options.observed_periods as f64 + 1.0) * tau / dt).ceil() as usize + 2;
        let mut history = TipHistory::new(dt);
        let directions: Vec<Vector2<f64>> = self
            .tool
            .modes
            .iter()
            .map(|m| match m.direction {
                Direction::Feed => Vector2::new(1.0, 0.0),
                Direction::Normal => Vector2::new(0.0, 1.0),
            })
            .collect();
        let samples = options.force_samples.max(1);
        let step = |plant: &mut MujocoPlant,
                    history: &mut TipHistory,
                    depth_m: f64,
                    regenerate: bool|
         -> Result<(), PlantError> {
            let t = history.len() as f64 * dt;
            let sensors = plant.begin_step()?;
            let mut r = Vector2::zeros();
            let mut v = Vector2::zeros();
            for ((q, qd), u) in sensors.q.iter().zip(&sensors.qd).zip(&directions) {
                r += u * *q;
                v += u * *qd;
            }
            history.push(r);
            let mut force = Vector2::zeros();
            for s in 0..samples {
                let offset = ((s as f64 + 0.5) / samples as f64 - 0.5) * dt;
                let delta = if regenerate {
                    r + v * offset - history.at(t + offset - tau)
                } else {
                    Vector2::zeros()
                };
                force += regenerative_force(cut, depth_m, c, omega * (t + offset), delta);
            }
            force /= samples as f64;
            let wrench = Wrench {
                force: Vector3::new(force.x, force.y, 0.0),
                moment: Vector3::zeros(),
            };
            plant.finish_step(&[], &wrench)
        };
        // The cut without regeneration, to its periodic forced response (at unit depth,
        // once per speed, step and feed).
        let key = (spindle_rpm, dt, c);
        let mut steps = 0;
        if self.warm.as_ref().is_none_or(|w| w.key != key) {
            self.plant.reset(&vec![0.0; n], &vec![0.0; n])?;
            let mut unit = TipHistory::new(dt);
            for _ in 0..warm_steps {
                step(&mut self.plant, &mut unit, 1.0, false)?;
            }
            steps += warm_steps;
            let sensors = self.plant.sensors().cloned();
            let (q, qd) = sensors.map_or((vec![0.0; n], vec![0.0; n]), |s| (s.q, s.qd));
            self.warm = Some(WarmStart {
                key,
                history: unit.samples().to_vec(),
                q,
                qd,
            });
        }
        let warm = self.warm.as_ref().expect("warmed up above");
        for r in &warm.history {
            history.push(r * depth_m);
        }
        // The perturbation: every mode's velocity kicked by 1e-3 c w_n.
        let q: Vec<f64> = warm.q.iter().map(|q| q * depth_m).collect();
        let qd: Vec<f64> = warm
            .qd
            .iter()
            .zip(&self.tool.modes)
            .map(|(v, mode)| v * depth_m + 1e-3 * c * mode.natural_frequency())
            .collect();
        self.plant.reset(&q, &qd)?;
        let switch = history.len() as f64 * dt;
        for _ in 0..observe_steps {
            step(&mut self.plant, &mut history, depth_m, true)?;
        }
        steps += observe_steps;
        // Once per tooth period from the switch.
        let tips: Vec<Vector2<f64>> = (0..=options.observed_periods)
            .map(|j| history.at(switch + j as f64 * tau))
            .collect();
        let differences: Vec<Vector2<f64>> = tips.windows(2).map(|w| w[1] - w[0]).collect();
        Ok(Growth {
            // The first tenth skipped: the kick's fast transients (multipliers near 0) die
            // there; one order more than the modes' 2n keeps a lesser multiplier from
            // biasing the fit.
            multiplier: dominant_multiplier(&differences[differences.len() / 10..], 2 * n + 2),
            saturated: differences.iter().any(|d| d.norm() > 0.05 * c),
            steps,
        })
    }

    /// The critical depth at `spindle_rpm`, bisected from the bracket around `guess_m`
    /// (widened by 1.3x until its ends are stable and unstable; at most 10 times each).
    pub fn critical_depth(
        &mut self,
        cut: &StabilityCut,
        spindle_rpm: f64,
        guess_m: f64,
        options: &TimeDomainOptions,
    ) -> Result<Option<TimeBoundary>, PlantError> {
        let mut runs = 0;
        let mut steps = 0;
        let mut eval = |plant: &mut Self, depth: f64| -> Result<Growth, PlantError> {
            let g = plant.run(cut, spindle_rpm, depth, options)?;
            runs += 1;
            steps += g.steps;
            Ok(g)
        };
        let (mut lo, mut hi) = (guess_m / 1.05, guess_m * 1.05);
        let mut widen = 0;
        while eval(self, lo)?.grows() {
            lo /= 1.3;
            widen += 1;
            if widen > 10 {
                return Ok(None);
            }
        }
        let mut at_hi = eval(self, hi)?;
        widen = 0;
        while !at_hi.grows() {
            lo = hi;
            hi *= 1.3;
            at_hi = eval(self, hi)?;
            widen += 1;
            if widen > 10 {
                return Ok(None);
            }
        }
        while hi - lo > options.relative_tolerance * hi {
            let mid = 0.5 * (lo + hi);
            let g = eval(self, mid)?;
            if g.grows() {
                hi = mid;
                at_hi = g;
            } else {
                lo = mid;
            }
        }
        Ok(Some(TimeBoundary {
            critical_depth_m: hi,
            kind: ChatterKind::of(at_hi.multiplier),
            multiplier: at_hi.multiplier,
            runs,
            steps,
            plant_step_s: self.step_for(cut, spindle_rpm, options),
        }))
    }
}

/// The largest root of the linear recurrence `d_j = sum_l alpha_l d_{j-l}` (order `order`,
/// the same coefficients for both components) fitted by least squares to `differences`.
pub fn dominant_multiplier(differences: &[Vector2<f64>], order: usize) -> Complex<f64> {
    let p = order.max(1);
    let scale = differences
        .iter()
        .map(|d| d.norm())
        .fold(0.0f64, f64::max)
        .max(1e-300);
    let rows: Vec<(usize, usize)> = (p..differences.len())
        .flat_map(|j| (0..2).map(move |component| (j, component)))
        .filter(|(j, component)| {
            // Skip a component that never moves (a direction without modes).
            differences[*j][*component] != 0.0
                || (1..=p).any(|l| differences[j - l][*component] != 0.0)
        })
        .collect();
    if rows.len() < p {
        return Complex::new(0.0, 0.0);
    }
    let a = DMatrix::from_fn(rows.len(), p, |r, l| {
        let (j, component) = rows[r];
        differences[j - 1 - l][component] / scale
    });
    let b = DVector::from_fn(rows.len(), |r, _| {
        let (j, component) = rows[r];
        differences[j][component] / scale
    });
    let Ok(alpha) = a.svd(true, true).solve(&b, 1e-14) else {
        return Complex::new(0.0, 0.0);
    };
    // Companion matrix of z^p - alpha_1 z^{p-1} - ... - alpha_p.
    let mut companion = DMatrix::<f64>::zeros(p, p);
    for l in 0..p {
        companion[(0, l)] = alpha[l];
    }
    for r in 1..p {
        companion[(r, r - 1)] = 1.0;
    }
    largest_eigenvalue(&companion)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sequence made of known multipliers gives them back.
    #[test]
    fn the_fitted_recurrence_recovers_the_multipliers_of_its_data() {
        for mu in [
            Complex::new(-1.02, 0.0),
            Complex::from_polar(0.97, 1.9),
            Complex::from_polar(1.01, 0.4),
        ] {
            let other = Complex::from_polar(0.3, 2.5);
            let d: Vec<Vector2<f64>> = (0..80)
                .map(|j| {
                    let a = mu.powi(j) * Complex::new(1.0, 0.5) + other.powi(j);
                    let b = mu.powi(j) * Complex::new(-0.3, 2.0) + other.powi(j) * 0.5;
                    Vector2::new(a.re, b.re) * 1e-8
                })
                .collect();
            let found = dominant_multiplier(&d, 4);
            assert!(
                (found - mu).norm() < 1e-8 || (found - mu.conj()).norm() < 1e-8,
                "{found} vs {mu}"
            );
        }
    }

    #[test]
    fn the_mjcf_chains_one_slide_per_mode_with_the_modal_mass_as_armature() {
        let tool = ModalTool::new(vec![
            super::super::ToolMode::parse("feed:922:0.011:1.34e6").unwrap(),
            super::super::ToolMode::parse("normal:1500:0.02:3e6").unwrap(),
        ])
        .unwrap();
        let xml = modal_mjcf(&tool, 1e-5);
        assert_eq!(xml.matches("type=\"slide\"").count(), 2);
        assert!(xml.contains("axis=\"1 0 0\"") && xml.contains("axis=\"0 1 0\""));
        let m = tool.modes[0].modal_mass();
        let written = crate::emit::xml::fmt_f64(m).unwrap();
        assert!(xml.contains(&format!("armature=\"{written}\"")), "{xml}");
        assert!(xml.contains(DEFAULT_TOOL_SITE));
    }
}

//! The robot's lobes in the closed loop: the scenario's plant (its elastic joints and tool
//! modes in MuJoCo) cutting with the regenerative chip while a controller tracks the path,
//! the depth of cut bisected on whether the run chatters.
//!
//! One run is a `millsim run` of the scenario at (speed, depth), with `[process]
//! regenerative = true`, no log: its verdict is [`crate::vibration::ChatterMetrics::chatter`]
//! (the once-per-tooth second differences grow, or the peak off the tooth harmonics outweighs
//! the forced vibration), or a diverged run. The scenario is prepared once (path, inverse
//! kinematics, the plant's MJCF, in a temporary directory removed on drop); a point changes
//! only the process's depth and speed, which plant and controller read alike.

use crate::run::{prepare_scenario, run_controller_with, Prepared, RunOptions};
use crate::Error;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// What one closed-loop run showed.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosedLoopRun {
    pub chatters: bool,
    pub diverged: bool,
    pub growth_per_tooth: Option<f64>,
    pub chatter_frequency_hz: Option<f64>,
}

/// The boundary the bisection found at one speed.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosedLoopBoundary {
    /// The bracket's chattering end, m.
    pub critical_depth_m: f64,
    /// The run there.
    pub at_critical: ClosedLoopRun,
    pub runs: usize,
}

/// The scenario prepared for closed-loop runs.
pub struct ClosedLoop {
    prepared: Prepared,
    scratch: PathBuf,
}

impl ClosedLoop {
    /// Loads and prepares the scenario at `path`, its chip made regenerative.
    pub fn new(path: &Path) -> Result<Self, Error> {
        let mut scenario = crate::scenario::Scenario::load(path)?;
        let section = scenario
            .process
            .get_or_insert(crate::scenario::ScenarioProcessSection {
                regenerative: true,
                axial_depth_mm: None,
                spindle_rpm: None,
            });
        section.regenerative = true;
        let scratch = std::env::temp_dir().join(format!(
            "millsim-closed-loop-{}-{:p}",
            std::process::id(),
            &scenario
        ));
        let prepared = prepare_scenario(scenario, scratch.clone());
        let prepared = match prepared {
            Ok(p) => p,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&scratch);
                return Err(e);
            }
        };
        Ok(Self { prepared, scratch })
    }

    /// One run of `controller` at `spindle_rpm` and axial depth `depth_m`.
    pub fn run(
        &mut self,
        controller: &str,
        spindle_rpm: f64,
        depth_m: f64,
    ) -> Result<ClosedLoopRun, Error> {
        let process = &mut self.prepared.process;
        process.axial_depth = depth_m;
        process.cutting_speed = std::f64::consts::PI * process.tool.diameter * spindle_rpm / 60.0;
        if let Some(section) = self.prepared.scenario.process.as_mut() {
            section.axial_depth_mm = Some(depth_m * 1e3);
            section.spindle_rpm = Some(spindle_rpm);
        }
        let options = RunOptions {
            progress: false,
            ..RunOptions::default()
        };
        let finished = run_controller_with(
            &self.prepared,
            controller,
            &AtomicBool::new(false),
            &options,
        )?;
        let diverged = matches!(finished.outcome, crate::lockstep::Outcome::Diverged { .. });
        let chatter = finished.metrics.chatter.as_ref();
        Ok(ClosedLoopRun {
            chatters: diverged || chatter.is_some_and(|c| c.chatter),
            diverged,
            growth_per_tooth: chatter.and_then(|c| c.growth_per_tooth),
            chatter_frequency_hz: chatter.and_then(|c| c.chatter_frequency_hz),
        })
    }

    /// The critical depth at `spindle_rpm`: a bracket from `guess_m` (widened by 1.5x, at most
    /// 8 times, not past `max_depth_m`), then bisection until its width is under
    /// `relative_tolerance` of its top. `None`: no chatter up to `max_depth_m`.
    pub fn critical_depth(
        &mut self,
        controller: &str,
        spindle_rpm: f64,
        guess_m: f64,
        max_depth_m: f64,
        relative_tolerance: f64,
    ) -> Result<Option<ClosedLoopBoundary>, Error> {
        let mut runs = 0;
        let mut at = |loop_: &mut Self, depth: f64| {
            runs += 1;
            loop_.run(controller, spindle_rpm, depth)
        };
        let first = at(self, guess_m)?;
        let (mut stable, mut unstable) = if first.chatters {
            (None, Some((guess_m, first)))
        } else {
            (Some(guess_m), None)
        };
        for _ in 0..8 {
            match (stable, &unstable) {
                (Some(_), Some(_)) => break,
                (None, Some((hi, _))) => {
                    let lower = hi / 1.5;
                    let r = at(self, lower)?;
                    if r.chatters {
                        unstable = Some((lower, r));
                    } else {
                        stable = Some(lower);
                    }
                }
                (Some(lo), None) => {
                    if lo >= max_depth_m {
                        return Ok(None);
                    }
                    let higher = (lo * 1.5).min(max_depth_m);
                    let r = at(self, higher)?;
                    if r.chatters {
                        unstable = Some((higher, r));
                    } else {
                        stable = Some(higher);
                    }
                }
                (None, None) => unreachable!("one end is known after the first run"),
            }
        }
        let (mut lo, (mut hi, mut at_hi)) = match (stable, unstable) {
            (Some(lo), Some(hi)) => (lo, hi),
            (Some(_), None) => return Ok(None),
            (None, Some((hi, _))) => {
                return Err(Error::Input(format!(
                    "{controller} at {spindle_rpm} rpm chatters down to {:.4} mm: no stable \
                     depth found under the guess {:.4} mm",
                    hi * 1e3,
                    guess_m * 1e3
                )))
            }
            (None, None) => unreachable!("one end is known after the first run"),
        };
        while (hi - lo) > relative_tolerance * hi {
            let mid = 0.5 * (lo + hi);
            let r = at(self, mid)?;
            if r.chatters {
                hi = mid;
                at_hi = r;
            } else {
                lo = mid;
            }
        }
        Ok(Some(ClosedLoopBoundary {
            critical_depth_m: hi,
            at_critical: at_hi,
            runs,
        }))
    }

    /// The scenario's own speed (rpm) and depth of cut (m).
    pub fn scenario_cut(&self) -> (f64, f64) {
        let p = &self.prepared.process;
        (
            crate::cutting::timing::spindle_speed_rpm(p.cutting_speed, p.tool.diameter),
            p.axial_depth,
        )
    }
}

impl Drop for ClosedLoop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.scratch);
    }
}

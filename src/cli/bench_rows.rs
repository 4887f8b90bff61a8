//! The timed runs of `millsim bench`'s rows: the scenario planned for the bench's steps, a
//! plant per bridge, one lockstep run through `lockstep::run` with the run API's parts
//! (`Prepared::run_parts`, `Prepared::run_setup`) and sinks, and the bare `mj_step` floor.

use crate::bench::Stopwatch;
use crate::control::ControllerFactory;
use crate::lockstep::{self, Outcome, StepSink};
use crate::log::{LogCompression, McapLog, RunEnd};
use crate::plant::{self, Bridge, MujocoPlant};
use crate::run::{log_settings, prepare_scenario, Prepared, RunParts};
use crate::scenario::Scenario;
use crate::sinks::MetricsSink;
use crate::Error;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// The scenario planned for exactly `steps` plant steps, emitted into `out`.
pub(super) fn prepare(
    scenario: Option<&Path>,
    steps: usize,
    out: &Path,
) -> Result<Prepared, Error> {
    let path = scenario.map_or_else(crate::resources::default_scenario, Path::to_path_buf);
    let mut scenario = Scenario::load(&path)?;
    if steps == 0 {
        return Err(Error::Usage("--steps must be at least 1".into()));
    }
    scenario.timing.duration_s = steps as f64 * scenario.timing.plant_dt_s;
    // Shorter than the run (validation wants it so): at most half of it.
    scenario.timing.transient_s = scenario
        .timing
        .transient_s
        .min(0.5 * scenario.timing.duration_s);
    scenario.validate(&format!("{} for {steps} bench steps", path.display()))?;
    let mut prepared = prepare_scenario(scenario, out.to_path_buf())?;
    prepared.bridge = Bridge::Direct;
    Ok(prepared)
}

/// One plant per bridge, loaded from the prepared MJCF.
pub(super) fn load_plant(prepared: &Prepared, bridge: Bridge) -> Result<MujocoPlant, Error> {
    let mut plant = prepared.load_plant()?;
    plant.set_timestep(prepared.scenario.timing.plant_dt_s)?;
    plant.set_bridge(bridge)?;
    Ok(plant)
}

/// The start state of the path, q(0) and q'(0) as `lockstep::run` sets them.
pub(super) fn start_state(prepared: &Prepared) -> (Vec<f64>, Vec<f64>) {
    let n = prepared.file.robot.dof_count();
    let (_, start) = prepared.path.reference(0.0);
    let offset = &prepared.scenario.start.initial_offset_rad;
    (
        (0..n).map(|i| start.q[i] - offset[i]).collect(),
        (0..n).map(|i| start.qd[i]).collect(),
    )
}

/// One lockstep run of `steps` steps with IDPD-HC and the metrics sink, and the MCAP log at
/// `log` with its compression when given (started before the clock, finished inside it: the
/// loop waits for the writer when it falls behind, and the end drains it).
pub(super) fn lockstep_run(
    prepared: &Prepared,
    plant: &mut MujocoPlant,
    controller_name: &str,
    custom: Option<&dyn ControllerFactory>,
    steps: usize,
    log: Option<(&Path, LogCompression)>,
) -> Result<RowTiming, Error> {
    let s = &prepared.scenario;
    let model = &prepared.file.robot;
    let RunParts {
        plant_cutting,
        mut controller,
        mut sensing,
    } = prepared.run_parts(controller_name, custom)?;
    let setup = prepared.run_setup(&plant_cutting, steps);
    let mut metrics = MetricsSink::new(model.dof_count(), s.timing.transient_s);
    let mut logger = match log {
        Some((path, compression)) => {
            let mut settings = log_settings(prepared, controller_name, plant, path);
            settings.compression = compression;
            Some(McapLog::start(settings)?)
        }
        None => None,
    };
    let never = AtomicBool::new(false);
    let clock = Stopwatch::start();
    let outcome = {
        let mut sinks: Vec<&mut dyn StepSink> = vec![&mut metrics];
        if let Some(logger) = logger.as_mut() {
            sinks.push(logger);
        }
        lockstep::run(
            &setup,
            plant,
            &mut sensing,
            controller.as_mut(),
            &mut sinks,
            &never,
        )?
    };
    let written = match logger {
        Some(logger) => Some(logger.finish(RunEnd {
            outcome: outcome.label().to_string(),
            ..RunEnd::default()
        })?),
        None => None,
    };
    let (wall, cpu) = clock.per_call_us(steps);
    if outcome != Outcome::Completed {
        return Err(Error::CheckFailed(format!(
            "the bench run did not complete: {outcome:?}"
        )));
    }
    Ok(RowTiming {
        wall,
        cpu,
        writer_cpu: written.map(|w| 1e6 * w.writer_cpu_s / steps as f64),
    })
}

/// One timed run of a row, µs per step: wall clock and CPU time of the stepping thread, and
/// the CPU time of the MCAP writer thread when the row logs.
#[derive(Clone, Copy, Debug)]
pub(super) struct RowTiming {
    pub(super) wall: f64,
    pub(super) cpu: f64,
    pub(super) writer_cpu: Option<f64>,
}

/// (a): `mj_step` alone.
pub(super) fn bare_run(
    plant: &mut MujocoPlant,
    q0: &[f64],
    steps: usize,
    profiling_timer: bool,
) -> Result<RowTiming, Error> {
    let zeros = vec![0.0; q0.len()];
    plant.reset(q0, &zeros)?;
    let clock = Stopwatch::start();
    plant.run_bare_steps(steps, profiling_timer)?;
    let (wall, cpu) = clock.per_call_us(steps);
    Ok(RowTiming {
        wall,
        cpu,
        writer_cpu: None,
    })
}

/// The Python bridge as a user gets it: with the profiling timer `import mujoco` installs
/// (a direct run before would have cleared it).
pub(super) fn timer_as_python_leaves_it(bridge: Bridge) -> Result<(), Error> {
    if bridge == Bridge::Python {
        plant::set_profiling_timer(true)?;
    }
    Ok(())
}

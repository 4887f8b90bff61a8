//! One controller's run on a prepared scenario: a fresh MuJoCo plant, the sinks (metrics,
//! progress, the MCAP log when asked, the time series when asked), the lockstep loop.

use super::prepare::{Prepared, RunParts};
use super::series::{RunSeries, SeriesSink};
use crate::control::ControllerFactory;
use crate::lockstep::{self, Outcome, StepSink};
use crate::log::live::LiveServer;
use crate::log::{
    LogAttachment, LogCompression, LogFields, LogSettings, McapLog, RunEnd, WrittenLog,
};
use crate::metrics::{RunHeader, RunMetrics};
use crate::plant::MujocoPlant;
use crate::scenario::Scenario;
use crate::sinks::{EffortLimitSink, MetricsSink, ProgressSink, VibrationSink};
use crate::Error;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// Points of the desired tool path drawn on the log's `/scene`.
const SCENE_PATH_POINTS: usize = 1000;

/// One controller's run: its metrics, how it ended and its log.
pub struct Finished {
    pub metrics: RunMetrics,
    pub outcome: Outcome,
    pub log: Option<WrittenLog>,
    /// Wall-clock time of the loop (the log finished), s: printed, never written to a file.
    pub loop_wall_s: f64,
    /// The decimated time series, when [`RunOptions::series_every`] asked for them.
    pub series: Option<RunSeries>,
    /// With a log of one step in N (N > 1): the metrics of the logged steps only, what the
    /// log reproduces.
    pub logged_metrics: Option<RunMetrics>,
    /// With a regenerative chip: the tip's deviation after the transient (the vibration plot).
    pub vibration: Option<crate::vibration::VibrationRecord>,
}

/// How a run's log is written: `--log-compression`, `--log-every`, `--log-fields`.
#[derive(Clone, Copy, Debug)]
pub struct LogFormat {
    pub compression: LogCompression,
    /// One `/step` message per `every` plant steps, from step 0.
    pub every: u64,
    pub fields: LogFields,
}

impl Default for LogFormat {
    fn default() -> Self {
        Self {
            compression: LogCompression::default(),
            every: 1,
            fields: LogFields::Full,
        }
    }
}

/// A sink that hands on every `every`-th step only, from step 0: what a `--log-every` log
/// holds.
struct Decimated<S> {
    every: u64,
    inner: S,
}

impl<S: StepSink> StepSink for Decimated<S> {
    fn record(&mut self, step: &crate::lockstep::StepRecord) -> Result<(), Error> {
        if step.step as u64 % self.every == 0 {
            self.inner.record(step)?;
        }
        Ok(())
    }
}

/// How one controller's run is watched, besides its metrics.
#[derive(Clone, Copy)]
pub struct RunOptions<'a> {
    /// The caller's own controller (the run's name its key); `None`: the one the name
    /// stands for.
    pub custom: Option<&'a dyn ControllerFactory>,
    /// The MCAP log of every step, when given.
    pub log: Option<&'a Path>,
    pub format: LogFormat,
    /// Keep every N-th step of the time series ([`RunSeries`]; 1: every step).
    pub series_every: Option<usize>,
    /// A progress bar on stderr (off in sweep workers, whose parent draws its own).
    pub progress: bool,
    /// The live view this run is served on, when there is one.
    pub live: Option<&'a LiveServer>,
}

impl Default for RunOptions<'_> {
    fn default() -> Self {
        Self {
            custom: None,
            log: None,
            format: LogFormat::default(),
            series_every: None,
            progress: true,
            live: None,
        }
    }
}

/// A run without a log.
pub fn run_controller(
    prepared: &Prepared,
    name: &str,
    interrupt: &AtomicBool,
) -> Result<Finished, Error> {
    run_controller_logged(prepared, name, interrupt, None, LogFormat::default())
}

/// A run, every step logged to `log` when given. The log is finished however the run ends
/// (completed, interrupted, diverged, an error) and records how; a diverged run is an error
/// (no metrics), an interrupted one returns its metrics so far with `Outcome::Interrupted`.
pub fn run_controller_logged(
    prepared: &Prepared,
    name: &str,
    interrupt: &AtomicBool,
    log: Option<&Path>,
    format: LogFormat,
) -> Result<Finished, Error> {
    let finished = run_controller_to_end(prepared, name, interrupt, log, format)?;
    match diverged(&finished) {
        Some(message) => Err(Error::CheckFailed(message)),
        None => Ok(finished),
    }
}

/// The message of a diverged run (`None` for any other outcome).
pub fn diverged(finished: &Finished) -> Option<String> {
    let Outcome::Diverged { step, time, detail } = &finished.outcome else {
        return None;
    };
    let name = &finished.metrics.controller;
    let kept = finished.log.as_ref().map_or(String::new(), |w| {
        format!(
            "; the log {} holds the run up to that step",
            w.path.display()
        )
    });
    Some(format!(
        "run '{name}' diverged at step {step} (t = {time:.6} s): {detail}; no metrics written{kept}. \
         Check the gains, the scenario's plant_dt_s, and what it changes from the paper's \
         scenario ([sensing], [plant] mismatch, [process])"
    ))
}

/// As [`run_controller_logged`], but a diverged run is returned (its metrics up to the
/// divergence, `Outcome::Diverged`) for the caller to report.
pub fn run_controller_to_end(
    prepared: &Prepared,
    name: &str,
    interrupt: &AtomicBool,
    log: Option<&Path>,
    format: LogFormat,
) -> Result<Finished, Error> {
    let options = RunOptions {
        log,
        format,
        ..RunOptions::default()
    };
    run_controller_with(prepared, name, interrupt, &options)
}

/// As [`run_controller_to_end`], with every option of [`RunOptions`].
pub fn run_controller_with(
    prepared: &Prepared,
    name: &str,
    interrupt: &AtomicBool,
    options: &RunOptions,
) -> Result<Finished, Error> {
    let s = &prepared.scenario;
    let model = &prepared.file.robot;
    let RunParts {
        plant_cutting,
        mut controller,
        mut sensing,
    } = prepared.run_parts(name, options.custom)?;
    let reports_estimate = controller.load_estimate().is_some();
    let mut plant = prepared.load_plant()?;
    plant.set_timestep(s.timing.plant_dt_s)?;
    plant.set_bridge(prepared.bridge)?;
    let steps = s.steps();
    let setup = prepared.run_setup(&plant_cutting, steps);
    let mut metrics = MetricsSink::new(model.dof_count(), s.timing.transient_s);
    let mut progress = options.progress.then(|| ProgressSink::new(name, steps));
    let mut effort = EffortLimitSink::new(model);
    let mut vibration = s
        .regenerative()
        .then(|| VibrationSink::new(&plant_cutting, s.timing.plant_dt_s, s.timing.transient_s));
    let mut series = options
        .series_every
        .map(|every| SeriesSink::every(model.dof_count(), steps, every));
    let mut logger = match options.log {
        Some(path) => {
            let mut settings = log_settings(prepared, name, &plant, path);
            if !reports_estimate {
                settings.metadata.insert(
                    "load_estimate".into(),
                    "not reported by the controller: /step holds no estimated load or wrench"
                        .into(),
                );
            }
            settings.compression = options.format.compression;
            settings.every = options.format.every;
            settings.fields = options.format.fields;
            Some(McapLog::start(settings)?)
        }
        None => None,
    };
    // A decimated log reproduces the metrics of the steps it holds: those, accumulated here
    // from the same records, are what `compare` checks it against.
    let mut logged_metrics = (logger.is_some() && options.format.every > 1).then(|| Decimated {
        every: options.format.every,
        inner: MetricsSink::new(model.dof_count(), s.timing.transient_s),
    });
    let mut live = match options.live {
        Some(server) => {
            let tool_path = scene_tool_path(prepared);
            Some(server.sink(
                name,
                model,
                &prepared.scene,
                &tool_path,
                s.timing.plant_dt_s,
            )?)
        }
        None => None,
    };
    let started = std::time::Instant::now();
    let result = {
        let mut sinks: Vec<&mut dyn StepSink> = vec![&mut metrics];
        if let Some(live) = live.as_mut() {
            sinks.push(live);
        }
        if let Some(progress) = progress.as_mut() {
            sinks.push(progress);
        }
        if let Some(effort) = effort.as_mut() {
            sinks.push(effort);
        }
        if let Some(vibration) = vibration.as_mut() {
            sinks.push(vibration);
        }
        if let Some(series) = series.as_mut() {
            sinks.push(series);
        }
        if let Some(logger) = logger.as_mut() {
            sinks.push(logger);
        }
        if let Some(logged) = logged_metrics.as_mut() {
            sinks.push(logged);
        }
        lockstep::run(
            &setup,
            &mut plant,
            &mut sensing,
            controller.as_mut(),
            &mut sinks,
            interrupt,
        )
    };
    if let Some(progress) = &progress {
        progress.finish();
    }
    if let Some(warnings) = plant.other_warnings() {
        eprintln!(
            "millsim: warning: run '{name}' of scenario '{}': MuJoCo raised {warnings}",
            s.scenario.name
        );
    }
    let chatter = vibration.as_ref().map(|v| v.record.metrics());
    let mut end = match &result {
        Ok(Outcome::Completed) => RunEnd {
            outcome: "completed".into(),
            detail: String::new(),
            ..RunEnd::default()
        },
        Ok(Outcome::Interrupted { step }) => RunEnd {
            outcome: "interrupted".into(),
            detail: format!("stopped by a signal before step {step}"),
            ..RunEnd::default()
        },
        Ok(Outcome::Diverged { step, time, detail }) => RunEnd {
            outcome: "diverged".into(),
            detail: format!("at step {step} (t = {time} s): {detail}"),
            ..RunEnd::default()
        },
        Err(e) => RunEnd {
            outcome: "error".into(),
            detail: e.to_string(),
            ..RunEnd::default()
        },
    };
    if let Some(chatter) = &chatter {
        end.summary.insert(
            "chatter".into(),
            serde_json::to_string(chatter).unwrap_or_default(),
        );
    }
    // The log is finished first, whatever happened; the run's own error wins over the log's.
    let written = logger.map(|l| l.finish(end)).transpose();
    let loop_wall_s = started.elapsed().as_secs_f64();
    let outcome = result?;
    let written = written?;
    let header = RunHeader {
        controller: name.to_string(),
        plant_dt_s: s.timing.plant_dt_s,
        control_period_steps: s.timing.control_period_steps,
        duration_s: s.timing.duration_s,
        outcome: outcome.label().to_string(),
    };
    let mut run_metrics = metrics.accumulator.finish(header.clone());
    run_metrics.effort_limits = effort.as_ref().map(EffortLimitSink::finish);
    run_metrics.chatter = chatter;
    Ok(Finished {
        logged_metrics: logged_metrics.map(|d| d.inner.accumulator.finish(header)),
        metrics: run_metrics,
        outcome,
        log: written,
        loop_wall_s,
        series: series.map(SeriesSink::finish),
        vibration: vibration.map(|v| v.record),
    })
}

/// What the log of one run holds besides the steps: versions, the run's identity, the
/// emitted models and the scenario as run. Nothing here depends on the wall clock.
pub fn log_settings(
    prepared: &Prepared,
    name: &str,
    plant: &MujocoPlant,
    path: &Path,
) -> LogSettings {
    let s = &prepared.scenario;
    let model = &prepared.file.robot;
    let metadata: BTreeMap<String, String> = [
        ("millsim_version", env!("CARGO_PKG_VERSION").to_string()),
        ("git_commit", env!("MILLSIM_GIT_COMMIT").to_string()),
        ("mujoco_version", plant.info().mujoco_version.clone()),
        ("mujoco_bridge", plant.bridge().to_string()),
        ("controller", name.to_string()),
        ("scenario", s.scenario.name.clone()),
        ("robot", model.name.clone()),
        ("dof", model.dof_count().to_string()),
        ("joint_names", model.dof_joint_names().join(",")),
        ("plant_dt_s", s.timing.plant_dt_s.to_string()),
        (
            "control_period_steps",
            s.timing.control_period_steps.to_string(),
        ),
        ("duration_s", s.timing.duration_s.to_string()),
        ("transient_s", s.timing.transient_s.to_string()),
        ("planned_steps", s.steps().to_string()),
        ("plant_cutting_case", s.plant.cutting_case.to_string()),
        (
            "controller_cutting_case",
            s.controller.cutting_case.to_string(),
        ),
        ("seed", seed_note(s)),
        (
            "log_time",
            "simulated time since the start of the run, ns".into(),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let mut attachments = Vec::new();
    let mut attach_file = |file: &Path, media_type: &str| {
        // A file that cannot be read is left out rather than failing the run.
        if let (Ok(data), Some(file_name)) = (std::fs::read(file), file.file_name()) {
            attachments.push(LogAttachment {
                name: file_name.to_string_lossy().into_owned(),
                media_type: media_type.into(),
                data,
            });
        }
    };
    attach_file(&prepared.mjcf, "application/xml");
    attach_file(&prepared.urdf, "application/xml");
    if prepared.plant_mjcf != prepared.mjcf {
        attach_file(&prepared.plant_mjcf, "application/xml");
    }
    attach_file(&s.model_path(), "application/toml");
    attachments.push(LogAttachment {
        name: crate::log::read::SCENARIO_ATTACHMENT.into(),
        media_type: "application/toml".into(),
        data: toml::to_string(s).unwrap_or_default().into_bytes(),
    });
    let tool_path = scene_tool_path(prepared);
    LogSettings {
        path: path.to_path_buf(),
        model: model.clone(),
        scene: prepared.scene.clone(),
        tool_path,
        plant_dt_s: s.timing.plant_dt_s,
        planned_steps: s.steps(),
        metadata,
        attachments,
        compression: LogCompression::default(),
        every: 1,
        fields: LogFields::Full,
        tuning: Default::default(),
    }
}

/// The desired tool path drawn on `/scene` (the log's and the live view's): points of the
/// reference, base frame, m.
fn scene_tool_path(prepared: &Prepared) -> Vec<nalgebra::Vector3<f64>> {
    let duration = prepared.scenario.timing.duration_s;
    (0..SCENE_PATH_POINTS)
        .map(|k| {
            let t = duration * k as f64 / (SCENE_PATH_POINTS - 1) as f64;
            prepared
                .path
                .reference(t)
                .0
                .world_from_tool
                .translation
                .vector
        })
        .collect()
}

/// What the log says of the run's random numbers.
fn seed_note(s: &Scenario) -> String {
    match s.sensing.as_ref() {
        Some(sensing)
            if sensing.mode == crate::sensing::SensingMode::Encoder
                && sensing.noise_rad.unwrap_or(0.0) > 0.0 =>
        {
            format!(
                "{}: the seed of the sensing noise (ChaCha8), a rerun with it is bitwise identical",
                sensing.seed.unwrap_or(0)
            )
        }
        _ => "none: the scenario draws no random numbers, a rerun is bitwise identical".into(),
    }
}

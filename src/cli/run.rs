//! `millsim run` and `millsim compare`: the closed loop on the MuJoCo plant.

use crate::control::factory::DEFAULT_COMPARISON;
use crate::control::{controller_by_name, Controller, CONTROLLER_NAMES};
use crate::cutting::CuttingModel;
use crate::emit::{self, EmitOptions};
use crate::lockstep::{self, Outcome, RunSetup, StepSink};
use crate::log::{
    digest_log, LogAttachment, LogCompression, LogDigest, LogFields, LogSettings, McapLog, RunEnd,
    WrittenLog,
};
use crate::metrics::{RunHeader, RunMetrics};
use crate::model::process::{process_from_table, MillingProcess};
use crate::model::robot_file::{self, RobotFile};
use crate::output::OutputDirs;
use crate::path::{plan, PathSpec, PlannedPath};
use crate::plant::{Bridge, MujocoPlant};
use crate::report::joint_errors_plot::{plot_joint_errors, ErrorSeries, JointErrorsFigure};
use crate::scenario::overrides::{self, Setting};
use crate::scenario::{Scenario, DEFAULT_SCENARIO};
use crate::sensing::JointSensing;
use crate::sinks::{MetricsSink, ProgressSink};
use crate::Error;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// IK nodes per second of the joint reference table (quintic Hermite in between).
const PATH_NODES_PER_SECOND: f64 = 200.0;
/// Points kept per run for the Fig. 7 plot.
pub(super) const PLOT_POINTS: usize = 5000;
/// Points of the desired tool path drawn on the log's `/scene`.
const SCENE_PATH_POINTS: usize = 1000;

/// Scenario options shared by `run` and `compare`; each flag overrides the scenario file.
#[derive(clap::Args, Debug, Clone)]
pub struct ScenarioArgs {
    /// Scenario file [default: the paper's, models/paper_scenario.toml]
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Simulated time, s (overrides timing.duration_s)
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    duration: Option<f64>,
    /// Plant step, s (overrides timing.plant_dt_s)
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    plant_dt: Option<f64>,
    /// Controller period in plant steps (overrides timing.control_period_steps)
    #[arg(long, value_name = "N")]
    control_period_steps: Option<u32>,
    /// Start of the metrics "after the transient", s (overrides timing.transient_s)
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    transient: Option<f64>,
    /// Table 2 case the plant cuts with (overrides plant.cutting_case)
    #[arg(long, value_name = "CASE")]
    plant_case: Option<u32>,
    /// Table 2 case of the controllers' empirical estimate (overrides controller.cutting_case)
    #[arg(long, value_name = "CASE")]
    controller_case: Option<u32>,
    /// Set a scenario key, repeatable: a dotted key and a TOML value, e.g.
    /// `--set sensing.mode=encoder --set sensing.gear_ratio=100` (validated like the file;
    /// the named flags above win over it)
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<Setting>,
    /// Output directory [default: logs/<scenario name>]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Who calls MuJoCo's step functions: direct (Rust calls the C entry points of the
    /// library the Python package loaded; no Python call per step) or python (through the
    /// bindings, the reference). Both give bitwise-identical runs.
    #[arg(long, default_value = "direct", value_parser = clap::builder::PossibleValuesParser::new(Bridge::NAMES))]
    bridge: String,
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The controller
    #[arg(long, default_value = "idpd-hc", value_parser = clap::builder::PossibleValuesParser::new(CONTROLLER_NAMES))]
    controller: String,
    /// The MCAP log of every step [default: DIR/<controller>.mcap]
    #[arg(long, value_name = "FILE", conflicts_with = "no_log")]
    log: Option<PathBuf>,
    /// Write no MCAP log
    #[arg(long)]
    no_log: bool,
    #[command(flatten)]
    log_options: LogOptions,
}

/// How the MCAP logs are written.
#[derive(clap::Args, Debug, Clone)]
pub struct LogOptions {
    /// Chunk compression of the MCAP log: none (the fastest; the logged doubles hardly
    /// compress), lz4 (12% smaller, 2-3x the writer's CPU) or zstd (20% smaller, 3x)
    #[arg(long, value_name = "KIND", default_value = "none", value_parser = clap::builder::PossibleValuesParser::new(LogCompression::NAMES))]
    log_compression: String,
    /// Log one step in N on /step (and /tf at its rate among them), from step 0; stated in
    /// the log's metadata. `report` then gives the metrics of the logged steps, and says so
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    log_every: u64,
    /// What /step holds: full (every field) or lean (q, e, U, estimated and true load, tool
    /// error; about a third of the bytes)
    #[arg(long, value_name = "FIELDS", default_value = "full", value_parser = clap::builder::PossibleValuesParser::new(LogFields::NAMES))]
    log_fields: String,
}

impl LogOptions {
    fn format(&self) -> LogFormat {
        LogFormat {
            compression: LogCompression::from_name(&self.log_compression).unwrap_or_default(),
            every: self.log_every,
            fields: LogFields::from_name(&self.log_fields).unwrap_or_default(),
        }
    }
}

/// How a run's log is written: `--log-compression`, `--log-every`, `--log-fields`.
#[derive(Clone, Copy, Debug)]
pub(super) struct LogFormat {
    pub compression: LogCompression,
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

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The controllers to run, comma separated (the first is the reference of the ratios)
    #[arg(long, value_name = "A,B,...", value_delimiter = ',', default_values_t = DEFAULT_COMPARISON.map(String::from), value_parser = clap::builder::PossibleValuesParser::new(CONTROLLER_NAMES))]
    controllers: Vec<String>,
    /// The Fig. 7 plot (PNG or SVG) [default: DIR/fig7_joint_errors.png]
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    log_options: LogOptions,
}

/// Everything a run needs, loaded once.
pub(super) struct Prepared {
    pub scenario: Scenario,
    pub file: RobotFile,
    pub process: MillingProcess,
    pub path: PlannedPath,
    scene: emit::Scene,
    /// The nominal model's MJCF (what the controllers assume).
    pub mjcf: PathBuf,
    urdf: PathBuf,
    /// The MJCF the plant loads: `mjcf` itself, or the nominal model with the scenario's
    /// plant mismatch (`DIR/<robot>_plant.xml`).
    pub plant_mjcf: PathBuf,
    pub out: PathBuf,
    /// The directories the command writes into (`out` first), locked against other runs.
    pub outputs: OutputDirs,
    /// Who steps the plant (`--bridge`; [`Bridge::Direct`] unless told).
    pub bridge: Bridge,
}

/// What a controller run needs besides the plant and the sinks.
pub(super) struct RunParts {
    /// The process as the plant cuts it (the scenario's plant case).
    pub plant_cutting: CuttingModel,
    /// The controller, with its own empirical cutting model (the controller case).
    pub controller: Box<dyn Controller>,
    /// The joint sensors between the plant and the controller.
    pub sensing: JointSensing,
}

impl Prepared {
    /// The cutting models and controller `name` of the scenario.
    pub(super) fn run_parts(&self, name: &str) -> Result<RunParts, Error> {
        let s = &self.scenario;
        let plant_cutting = CuttingModel::new(&self.process, s.plant.cutting_case)?;
        let controller_cutting = CuttingModel::new(&self.process, s.controller.cutting_case)?;
        let controller = controller_by_name(
            name,
            self.file.robot.clone(),
            s.gains(),
            controller_cutting,
            &s.controller,
        )?;
        let sensing = JointSensing::new(
            s.sensing.as_ref(),
            self.file.robot.dof_count(),
            s.timing.plant_dt_s,
            "the scenario",
        )?;
        Ok(RunParts {
            plant_cutting,
            controller,
            sensing,
        })
    }

    /// The loop's fixed inputs for `steps` steps of the scenario.
    pub(super) fn run_setup<'a>(
        &'a self,
        plant_cutting: &'a CuttingModel,
        steps: usize,
    ) -> RunSetup<'a> {
        let s = &self.scenario;
        RunSetup {
            model: &self.file.robot,
            path: &self.path,
            plant_cutting,
            steps,
            control_period_steps: s.timing.control_period_steps,
            initial_offset: &s.start.initial_offset_rad,
        }
    }
}

pub(super) fn prepare(args: &ScenarioArgs) -> Result<Prepared, Error> {
    let scenario_path = args
        .scenario
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_SCENARIO));
    let scenario = Scenario::load(&scenario_path)?;
    let mut scenario =
        overrides::apply(&scenario, &args.set, &scenario_path.display().to_string())?;
    let t = &mut scenario.timing;
    if let Some(v) = args.duration {
        t.duration_s = v;
    }
    if let Some(v) = args.plant_dt {
        t.plant_dt_s = v;
    }
    if let Some(v) = args.control_period_steps {
        t.control_period_steps = v;
    }
    if let Some(v) = args.transient {
        t.transient_s = v;
    }
    if let Some(v) = args.plant_case {
        scenario.plant.cutting_case = v;
    }
    if let Some(v) = args.controller_case {
        scenario.controller.cutting_case = v;
    }
    scenario.validate(&format!(
        "{} with the command-line overrides",
        scenario_path.display()
    ))?;
    let out = args.out.clone().unwrap_or_else(|| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("logs")
            .join(&scenario.scenario.name)
    });
    let mut prepared = prepare_scenario(scenario, out)?;
    prepared.bridge = args.bridge.parse().map_err(Error::Usage)?;
    Ok(prepared)
}

/// Loads the robot file of a validated scenario, plans the path and emits the plant's MJCF
/// into `out`.
pub(super) fn prepare_scenario(scenario: Scenario, out: PathBuf) -> Result<Prepared, Error> {
    let model_path = scenario.model_path();
    let model_text = model_path.display().to_string();
    let file = robot_file::load(&model_path)?;
    if scenario.start.initial_offset_rad.len() != file.robot.dof_count() {
        return Err(Error::Input(format!(
            "start.initial_offset_rad has {} values, the robot {} joints",
            scenario.start.initial_offset_rad.len(),
            file.robot.dof_count()
        )));
    }
    let process = process_from_table(&file.table, &model_text)?;
    for (key, case) in [
        ("plant.cutting_case", scenario.plant.cutting_case),
        ("controller.cutting_case", scenario.controller.cutting_case),
    ] {
        // Named by the scenario key and the model file: the case is the scenario's, the
        // table the model's.
        CuttingModel::new(&process, case).map_err(|e| crate::model::ModelError::BadValue {
            path: format!("the scenario (model {model_text})"),
            key: key.into(),
            value: case.to_string(),
            reason: e.to_string(),
        })?;
    }
    let spec = PathSpec::from_file(&file, &model_text)?;
    let path = plan(&file.robot, &spec, PATH_NODES_PER_SECOND)?;

    // Before anything is written there: another run writing into `out` is refused here.
    let mut outputs = OutputDirs::default();
    outputs.claim(&out, "--out")?;
    // The plant loads the MJCF emitted from this very model file, kept beside the outputs.
    let scene = emit::scene_from_file(&file, &model_text)?;
    let emitted = emit::emit(&file.robot, &scene, &EmitOptions::default(), &model_text)?;
    let [mjcf, urdf] = emit::write_files(&file.robot, &emitted, &out)?;
    let plant_mjcf = if crate::mismatch::is_nominal(&scenario.plant) {
        mjcf.clone()
    } else {
        let plant_robot =
            crate::mismatch::plant_model(&file.robot, &scenario.plant, "the scenario")?;
        let text = emit::mjcf::to_string(
            &plant_robot,
            &scene,
            &EmitOptions::default(),
            &format!("{model_text} with the scenario's plant mismatch"),
        )?;
        let path = out.join(format!("{}_plant.xml", file.robot.name));
        crate::output::atomic::write_file(&path, text.as_bytes())?;
        path
    };
    Ok(Prepared {
        scenario,
        file,
        process,
        path,
        scene,
        mjcf,
        urdf,
        plant_mjcf,
        out,
        outputs,
        bridge: Bridge::Direct,
    })
}

/// One controller's run: its metrics, how it ended and its log.
pub(super) struct Finished {
    pub metrics: RunMetrics,
    /// With `--log-every` N > 1: the metrics of the logged steps only (what the log
    /// reproduces).
    pub logged_metrics: Option<RunMetrics>,
    pub outcome: Outcome,
    pub log: Option<WrittenLog>,
    /// Wall-clock time of the loop (the log finished), s: printed, never written to a file.
    pub loop_wall_s: f64,
}

/// A run without a log.
pub(super) fn run_controller(
    prepared: &Prepared,
    name: &str,
    interrupt: &AtomicBool,
) -> Result<Finished, Error> {
    run_controller_logged(prepared, name, interrupt, None, LogFormat::default())
}

/// A run, every step logged to `log` when given. The log is finished however the run ends
/// (completed, interrupted, diverged, an error) and records how; a diverged run is an error
/// (no metrics), an interrupted one returns its metrics so far with `Outcome::Interrupted`.
pub(super) fn run_controller_logged(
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
fn diverged(finished: &Finished) -> Option<String> {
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
         Check the gains and the scenario's plant_dt_s"
    ))
}

/// As [`run_controller_logged`], but a diverged run is returned (its metrics up to the
/// divergence, `Outcome::Diverged`) for the caller to report.
pub(super) fn run_controller_to_end(
    prepared: &Prepared,
    name: &str,
    interrupt: &AtomicBool,
    log: Option<&Path>,
    format: LogFormat,
) -> Result<Finished, Error> {
    let s = &prepared.scenario;
    let model = &prepared.file.robot;
    let RunParts {
        plant_cutting,
        mut controller,
        mut sensing,
    } = prepared.run_parts(name)?;
    let mut plant = MujocoPlant::load_mjcf(&prepared.plant_mjcf)?;
    plant.set_timestep(s.timing.plant_dt_s)?;
    plant.set_bridge(prepared.bridge)?;
    let steps = s.steps();
    let setup = prepared.run_setup(&plant_cutting, steps);
    let mut metrics = MetricsSink::new(model.dof_count(), s.timing.transient_s);
    let mut progress = ProgressSink::new(name, steps);
    let mut logger = match log {
        Some(path) => {
            let mut settings = log_settings(prepared, name, &plant, path);
            settings.compression = format.compression;
            settings.every = format.every;
            settings.fields = format.fields;
            Some(McapLog::start(settings)?)
        }
        None => None,
    };
    // A decimated log reproduces the metrics of the steps it holds: those, accumulated here
    // from the same records, are what `compare` checks it against.
    let mut logged_metrics = (logger.is_some() && format.every > 1).then(|| {
        Decimated::new(
            format.every,
            MetricsSink::new(model.dof_count(), s.timing.transient_s),
        )
    });
    let started = std::time::Instant::now();
    let result = {
        let mut sinks: Vec<&mut dyn StepSink> = vec![&mut metrics, &mut progress];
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
    progress.finish();
    let end = match &result {
        Ok(Outcome::Completed) => RunEnd {
            outcome: "completed".into(),
            detail: String::new(),
        },
        Ok(Outcome::Interrupted { step }) => RunEnd {
            outcome: "interrupted".into(),
            detail: format!("stopped by a signal before step {step}"),
        },
        Ok(Outcome::Diverged { step, time, detail }) => RunEnd {
            outcome: "diverged".into(),
            detail: format!("at step {step} (t = {time} s): {detail}"),
        },
        Err(e) => RunEnd {
            outcome: "error".into(),
            detail: e.to_string(),
        },
    };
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
    Ok(Finished {
        logged_metrics: logged_metrics.map(|d| d.inner.accumulator.finish(header.clone())),
        metrics: metrics.accumulator.finish(header),
        outcome,
        log: written,
        loop_wall_s,
    })
}

/// What the log of one run holds besides the steps: versions, the run's identity, the
/// emitted models and the scenario as run. Nothing here depends on the wall clock.
pub(super) fn log_settings(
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
    let duration = s.timing.duration_s;
    let tool_path = (0..SCENE_PATH_POINTS)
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
        .collect();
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

/// A sink that hands on every `every`-th step only, from step 0: what a `--log-every` log
/// holds.
struct Decimated<S> {
    every: u64,
    inner: S,
}

impl<S> Decimated<S> {
    fn new(every: u64, inner: S) -> Self {
        Self {
            every: every.max(1),
            inner,
        }
    }
}

impl<S: StepSink> StepSink for Decimated<S> {
    fn record(&mut self, step: &lockstep::StepRecord) -> Result<(), Error> {
        if step.step as u64 % self.every == 0 {
            self.inner.record(step)?;
        }
        Ok(())
    }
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

/// `DIR/metrics.json`: the scenario as run (so `millsim check` can rerun it) and the
/// metrics of every run, keyed by controller name.
#[derive(Serialize, serde::Deserialize)]
pub(super) struct MetricsFile {
    pub scenario: Scenario,
    pub runs: BTreeMap<String, RunMetrics>,
    /// Controllers of a `compare` that diverged, with the message (absent when none did).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub diverged: BTreeMap<String, String>,
}

fn write_metrics(
    prepared: &Prepared,
    runs: &[&Finished],
    diverged: &BTreeMap<String, String>,
) -> Result<PathBuf, Error> {
    let file = MetricsFile {
        scenario: prepared.scenario.clone(),
        runs: runs
            .iter()
            .map(|r| (r.metrics.controller.clone(), r.metrics.clone()))
            .collect(),
        diverged: diverged.clone(),
    };
    let path = prepared.out.join("metrics.json");
    let text = serde_json::to_string_pretty(&file)
        .map_err(|e| Error::Input(format!("cannot encode the metrics: {e}")))?;
    crate::output::write_file(&path, (text + "\n").as_bytes())?;
    Ok(path)
}

pub(super) fn print_run(m: &RunMetrics) {
    println!(
        "{} ({} steps of {} s, {}):",
        m.controller, m.steps, m.plant_dt_s, m.outcome
    );
    println!("  joint   rms e after transient [rad]   max |e| [rad]");
    for (i, (rms, max)) in m.rms_error_rad.iter().zip(&m.max_error_rad).enumerate() {
        println!("  {:>5}   {rms:>27.4e}   {max:>13.4e}", i + 1);
    }
    print_common(&[m]);
}

/// The table of `compare` (and of `report` on the logs it writes): per joint the RMS error
/// of every run and the ratio of the first run's to each other's.
pub(super) fn print_comparison(s: &Scenario, runs: &[&RunMetrics]) {
    let Some(first) = runs.first() else {
        return;
    };
    println!(
        "scenario '{}': plant cuts with Table 2 case {}, controllers estimate with case {}; {} s at {} s per step",
        s.scenario.name,
        s.plant.cutting_case,
        s.controller.cutting_case,
        s.timing.duration_s,
        s.timing.plant_dt_s
    );
    let mut header = String::from("  joint");
    for m in runs {
        header += &format!("   rms e {:<8} [rad]", m.controller);
    }
    for m in &runs[1..] {
        header += &format!("   ratio {}/{}", first.controller, m.controller);
    }
    println!("{header}");
    for i in 0..first.rms_error_rad.len() {
        let mut row = format!("  {:>5}", i + 1);
        for m in runs {
            row += &format!("   {:>20.4e}", m.rms_error_rad[i]);
        }
        for m in &runs[1..] {
            row += &format!("   {:>8.2}", first.rms_error_rad[i] / m.rms_error_rad[i]);
        }
        println!("{row}");
    }
    print!("  {:<38}", "");
    for m in runs {
        print!(" {:>14}", m.controller);
    }
    println!();
    print_common(runs);
}

fn print_common(runs: &[&RunMetrics]) {
    let line = |label: &str, value: &dyn Fn(&RunMetrics) -> String| {
        print!("  {label:<38}");
        for m in runs {
            print!(" {:>14}", value(m));
        }
        println!();
    };
    line("convergence time [s]", &|m| {
        m.convergence_time_s
            .map_or("never".into(), |t| format!("{t:.4}"))
    });
    line("tool position rms / max [mm]", &|m| {
        format!(
            "{:.2e}/{:.2e}",
            m.tool_position_rms_mm, m.tool_position_max_mm
        )
    });
    line("tool orientation rms / max [mrad]", &|m| {
        format!(
            "{:.2e}/{:.2e}",
            m.tool_orientation_rms_mrad, m.tool_orientation_max_mrad
        )
    });
    line("wrench estimate error rms F [N]", &|m| {
        format!("{:.3}", m.wrench_force_error_rms_n)
    });
    line("wrench estimate error rms M [N*m]", &|m| {
        format!("{:.4}", m.wrench_moment_error_rms_nm)
    });
    line("reconstruction rel error max", &|m| {
        m.reconstruction_rel_error_max
            .map_or("-".into(), |r| format!("{r:.2e}"))
    });
}

/// Wall-clock cost of the loop, logging included.
fn print_timing(f: &Finished) {
    println!(
        "{}: {} steps in {:.3} s of wall time, {:.2} us per step ({})",
        f.metrics.controller,
        f.metrics.steps,
        f.loop_wall_s,
        1e6 * f.loop_wall_s / f.metrics.steps.max(1) as f64,
        if f.log.is_some() { "logged" } else { "no log" }
    );
}

fn print_log(log: &WrittenLog) {
    println!(
        "wrote {} ({} steps, {} messages, {} bytes, {:.0} bytes per step)",
        log.path.display(),
        log.steps,
        log.messages,
        log.bytes,
        log.bytes as f64 / log.steps.max(1) as f64
    );
}

pub(super) fn interrupt_flag() -> &'static AtomicBool {
    static FLAG: AtomicBool = AtomicBool::new(false);
    &FLAG
}

/// Ctrl-C and SIGTERM set [`interrupt_flag`]: the loop stops before its next step and the
/// log is finished. A second signal exits at once (the log then loses its open chunk).
pub(super) fn install_interrupt_handler() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let installed = ctrlc::set_handler(|| {
            if interrupt_flag().swap(true, Ordering::SeqCst) {
                eprintln!("millsim: interrupted again: exiting now, the log is not finished");
                std::process::exit(130);
            }
            eprintln!(
                "\nmillsim: interrupted: finishing the step and the log (interrupt again to quit at once)"
            );
        });
        if let Err(e) = installed {
            eprintln!(
                "millsim: warning: no Ctrl-C handler ({e}): an interrupt will not finish the log"
            );
        }
    });
}

/// The error `run` and `compare` end with after an interrupted run, naming what was kept.
fn interrupted(finished: &Finished, metrics: &Path) -> Error {
    let step = match finished.outcome {
        Outcome::Interrupted { step } => step,
        _ => finished.metrics.steps,
    };
    let log = finished.log.as_ref().map_or(String::new(), |l| {
        format!("the log {} and ", l.path.display())
    });
    Error::Interrupted(format!(
        "interrupted: run '{}' stopped before step {step} of {}; {log}{} hold the run so far",
        finished.metrics.controller,
        (finished.metrics.duration_s / finished.metrics.plant_dt_s).round(),
        metrics.display()
    ))
}

/// numpy's OpenBLAS starts a thread pool whose idle threads spin (perf: 11-14% of a run's
/// CPU in `blas_thread_server`), taking the second core from the log writer. MuJoCo steps
/// single-threaded and the plant adapter's numpy calls are on 6-vectors, so the pool buys
/// nothing here. Set before the interpreter starts (OpenBLAS reads it when numpy is
/// imported) and before any thread is spawned; a value the user set is kept.
fn single_threaded_blas() {
    if std::env::var_os("OPENBLAS_NUM_THREADS").is_none() {
        std::env::set_var("OPENBLAS_NUM_THREADS", "1");
    }
}

fn default_log(prepared: &Prepared, controller: &str) -> PathBuf {
    prepared.out.join(format!("{controller}.mcap"))
}

pub fn run(args: RunArgs) -> Result<(), Error> {
    single_threaded_blas();
    install_interrupt_handler();
    let mut prepared = prepare(&args.scenario)?;
    let log = match (&args.log, args.no_log) {
        (_, true) => None,
        (Some(path), false) => Some(path.clone()),
        (None, false) => Some(default_log(&prepared, &args.controller)),
    };
    if let Some(log) = &log {
        prepared.outputs.claim_parent_of(log, "--log")?;
    }
    let finished = run_controller_logged(
        &prepared,
        &args.controller,
        interrupt_flag(),
        log.as_deref(),
        args.log_options.format(),
    )?;
    print_run(&finished.metrics);
    let path = write_metrics(&prepared, &[&finished], &BTreeMap::new())?;
    println!("wrote {}", path.display());
    if let Some(log) = &finished.log {
        print_log(log);
    }
    print_timing(&finished);
    if matches!(finished.outcome, Outcome::Interrupted { .. }) {
        return Err(interrupted(&finished, &path));
    }
    Ok(())
}

pub fn compare(args: CompareArgs) -> Result<(), Error> {
    single_threaded_blas();
    install_interrupt_handler();
    let mut names: Vec<&str> = Vec::new();
    for name in &args.controllers {
        if names.contains(&name.as_str()) {
            return Err(Error::Usage(format!(
                "--controllers names '{name}' twice: each controller runs once"
            )));
        }
        names.push(name);
    }
    let mut prepared = prepare(&args.scenario)?;
    let plot = args
        .plot
        .clone()
        .unwrap_or_else(|| prepared.out.join("fig7_joint_errors.png"));
    // Claimed before the runs, so that a conflict stops the command before minutes of work.
    prepared.outputs.claim_parent_of(&plot, "--plot")?;
    let mut runs: Vec<Finished> = Vec::new();
    // A controller that diverges does not stop the others: the comparison is of those that
    // completed, and the command fails at the end naming the diverged ones.
    let mut divergences: BTreeMap<String, String> = BTreeMap::new();
    for name in names {
        let log = default_log(&prepared, name);
        let finished = run_controller_to_end(
            &prepared,
            name,
            interrupt_flag(),
            Some(&log),
            args.log_options.format(),
        )?;
        if let Some(message) = diverged(&finished) {
            eprintln!("millsim: {message}");
            divergences.insert(name.to_string(), message);
            continue;
        }
        let stop = matches!(finished.outcome, Outcome::Interrupted { .. });
        runs.push(finished);
        if stop {
            let all: Vec<&Finished> = runs.iter().collect();
            let path = write_metrics(&prepared, &all, &divergences)?;
            return Err(interrupted(&runs[runs.len() - 1], &path));
        }
    }
    let all: Vec<&RunMetrics> = runs.iter().map(|r| &r.metrics).collect();
    print_comparison(&prepared.scenario, &all);
    let metrics = write_metrics(&prepared, &runs.iter().collect::<Vec<_>>(), &divergences)?;
    println!("wrote {}", metrics.display());
    // The figure is drawn from the logs, after checking that they reproduce the metrics of
    // the runs: the logs are complete.
    let mut logs = Vec::new();
    for run in &runs {
        print_timing(run);
        if let Some(log) = &run.log {
            print_log(log);
            // One streaming pass for the check and the plot.
            let logged = digest_log(&log.path, PLOT_POINTS)?;
            check_log_reproduces(&logged, run.logged_metrics.as_ref().unwrap_or(&run.metrics))?;
            logs.push(logged);
        }
    }
    if !logs.is_empty() {
        draw_fig7(&logs, &plot)?;
        println!("wrote {}", plot.display());
    }
    if !divergences.is_empty() {
        return Err(Error::CheckFailed(format!(
            "{} of the controllers diverged ({}); {} holds the metrics of the others",
            divergences.len(),
            divergences.keys().cloned().collect::<Vec<_>>().join(", "),
            metrics.display()
        )));
    }
    Ok(())
}

/// Fails unless the log is finished and the metrics recomputed from it are the run's (of
/// the logged steps, for a decimated log), bit for bit.
fn check_log_reproduces(logged: &LogDigest, metrics: &RunMetrics) -> Result<(), Error> {
    if let Some(why) = logged.info.unfinished() {
        return Err(Error::CheckFailed(format!(
            "the log {} was not finished: {why}",
            logged.info.path.display()
        )));
    }
    let from_log = &logged.metrics;
    // As JSON text: NaN (an empty "after the transient") compares equal to itself there.
    let text = |m: &RunMetrics| serde_json::to_string(m).unwrap_or_default();
    if text(from_log) != text(metrics) {
        return Err(Error::CheckFailed(format!(
            "the log {} does not reproduce the run's metrics:\n  run: {}\n  log: {}",
            logged.info.path.display(),
            text(metrics),
            text(from_log)
        )));
    }
    Ok(())
}

/// "A", "A and B", "A, B and C".
fn names_in_words(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => one.to_string(),
        [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
    }
}

/// The paper's Fig. 7 from logs: every log's joint errors, the scenario of the first.
pub(super) fn draw_fig7(logs: &[LogDigest], plot: &Path) -> Result<(), Error> {
    let Some(first) = logs.first() else {
        return Err(Error::Input("no log to draw".into()));
    };
    let s = first.info.scenario()?;
    let mut series_data = Vec::new();
    for log in logs {
        series_data.push((
            log.info.controller()?.to_uppercase(),
            &log.plot_time_s,
            &log.plot_errors,
        ));
    }
    let figure = JointErrorsFigure {
        title: format!(
            "Joint errors e = q_d - q of {} on the MuJoCo plant",
            names_in_words(&series_data.iter().map(|(l, _, _)| l.as_str()).collect::<Vec<_>>())
        ),
        subtitle: format!(
            "plant: Table 2 case {}, controllers' estimate: case {}; plant step {} s, control every {} step(s); K_P = diag{:?}, K_D = diag{:?}",
            s.plant.cutting_case,
            s.controller.cutting_case,
            s.timing.plant_dt_s,
            s.timing.control_period_steps,
            s.controller.kp_per_s2,
            s.controller.kd_per_s
        ),
        joint_names: first.info.joint_names()?,
        series: series_data
            .iter()
            .map(|(label, time_s, errors)| ErrorSeries {
                label: label.clone(),
                time_s,
                errors,
            })
            .collect(),
        transient_s: s.timing.transient_s,
    };
    plot_joint_errors(plot, &figure).map_err(|e| match e {
        crate::report::ReportError::UnsupportedFormat { .. } => Error::Usage(e.to_string()),
        _ => Error::Input(e.to_string()),
    })
}

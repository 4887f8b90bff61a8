//! [`RunRequest`] in, [`RunReport`] out: what `millsim run` and `millsim compare` do, for
//! every front end.

use super::controller::{diverged, run_controller_with, Finished, LogFormat, RunOptions};
use super::files::{check_log_reproduces, draw_fig7, metrics_text, PLOT_POINTS};
use super::prepare::{prepare_scenario_claimed, Prepared};
use super::signals::{install_interrupt_handler, interrupt_flag, single_threaded_blas};
use crate::control::extension::check_custom_name;
use crate::control::{ControllerFactory, ControllerSpec};
use crate::lockstep::Outcome;
use crate::log::digest_log;
use crate::log::live::{LiveOptions, LiveServer};
use crate::metrics::RunMetrics;
use crate::output::OutputDirs;
use crate::plant::Bridge;
use crate::scenario::overrides::{self, Setting};
use crate::scenario::Scenario;
use crate::Error;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where the scenario comes from.
#[derive(Clone, Debug)]
pub enum ScenarioSource {
    /// A scenario file (`--scenario`); [`ScenarioSource::default`] is the paper's.
    File(PathBuf),
    /// A scenario already loaded (a sweep point), with the name its messages give it.
    Value {
        scenario: Box<Scenario>,
        origin: String,
    },
}

impl Default for ScenarioSource {
    fn default() -> Self {
        ScenarioSource::File(crate::resources::default_scenario())
    }
}

/// The named overrides of `run` and `compare` (`--duration`, ...), applied after the
/// `--set` settings, so that they win over them.
#[derive(Clone, Debug, Default)]
pub struct TimingOverrides {
    pub duration_s: Option<f64>,
    pub plant_dt_s: Option<f64>,
    pub control_period_steps: Option<u32>,
    pub transient_s: Option<f64>,
    pub plant_case: Option<u32>,
    pub controller_case: Option<u32>,
}

/// Which MCAP logs a request writes.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Logs {
    /// None (`--no-log`).
    #[default]
    None,
    /// One per controller, `DIR/<controller>.mcap`.
    InOut,
    /// This file (one controller only: `run --log FILE`).
    File(PathBuf),
}

impl Logs {
    /// The file of [`Logs::File`].
    pub fn file(&self) -> Option<&Path> {
        match self {
            Logs::File(path) => Some(path),
            _ => None,
        }
    }
}

/// What a diverged controller does to the request.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OnDivergence {
    /// The request fails with the divergence's message and writes no metrics (`run`).
    #[default]
    Fail,
    /// The others go on; the divergence is reported in [`RunReport::diverged`] and in
    /// `metrics.json`'s `diverged` (`compare`, `sweep`).
    Record,
}

/// One request: a scenario, its overrides, the controllers and the outputs.
#[derive(Clone, Debug)]
pub struct RunRequest {
    pub scenario: ScenarioSource,
    /// `--set KEY=VALUE` settings, in order.
    pub settings: Vec<Setting>,
    pub overrides: TimingOverrides,
    /// Run in this order; names must be distinct. A built-in's name, `python:MODULE:CLASS`,
    /// `plugin:PATH`, or the name of one of `custom_controllers`.
    pub controllers: Vec<String>,
    /// The caller's own controllers, by the names `controllers` gives them
    /// ([`RunRequest::with_controller`]).
    pub custom_controllers: Vec<CustomController>,
    /// The output directory; `None`: `logs/<scenario name>` in the checkout.
    pub out: Option<PathBuf>,
    pub logs: Logs,
    /// How the logs are written (compression, one step in N, fields).
    pub log_format: LogFormat,
    pub bridge: Bridge,
    pub on_divergence: OnDivergence,
    /// The Fig. 7 plot, drawn from the logs (with [`Logs::InOut`]) after they are shown to
    /// reproduce the metrics.
    pub plot: Option<PathBuf>,
    /// Keep every N-th step of each run's time series ([`super::RunSeries`]; 1: every step).
    pub series_every: Option<usize>,
    /// Progress bars on stderr.
    pub progress: bool,
    /// Ctrl-C and SIGTERM stop the run before its next step (the CLI); an embedding host
    /// such as Python keeps its own signal handling.
    pub handle_signals: bool,
    /// Serve the runs live over the Foxglove WebSocket protocol ([`crate::log::live`]).
    pub live: Option<LiveOptions>,
}

impl Default for RunRequest {
    fn default() -> Self {
        Self {
            scenario: ScenarioSource::default(),
            settings: Vec::new(),
            overrides: TimingOverrides::default(),
            controllers: vec!["idpd-hc".into()],
            custom_controllers: Vec::new(),
            out: None,
            logs: Logs::None,
            log_format: LogFormat::default(),
            bridge: Bridge::Direct,
            on_divergence: OnDivergence::Fail,
            plot: None,
            series_every: None,
            progress: true,
            handle_signals: true,
            live: None,
        }
    }
}

/// A controller of the caller's: its name (the key of its run, its log's file stem) and
/// what builds it.
#[derive(Clone)]
pub struct CustomController {
    pub name: String,
    pub factory: Arc<dyn ControllerFactory>,
}

impl std::fmt::Debug for CustomController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CustomController({})", self.name)
    }
}

impl RunRequest {
    /// Adds a controller of one's own to the request's controllers, run under `name`
    /// (letters, digits, `-`, `_`, `.`; not a built-in's name).
    pub fn with_controller(
        mut self,
        name: impl Into<String>,
        factory: impl ControllerFactory + 'static,
    ) -> Self {
        let name = name.into();
        self.controllers.push(name.clone());
        self.custom_controllers.push(CustomController {
            name,
            factory: Arc::new(factory),
        });
        self
    }

    fn custom(&self, name: &str) -> Option<&dyn ControllerFactory> {
        self.custom_controllers
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.factory.as_ref())
    }
}

/// What a request produced.
pub struct RunReport {
    /// The scenario as run (every override applied).
    pub scenario: Scenario,
    pub out: PathBuf,
    /// `DIR/metrics.json`.
    pub metrics_path: PathBuf,
    /// Its exact text.
    pub metrics_json: String,
    /// The runs in `metrics.json` (completed, or the interrupted last one), in order.
    pub runs: Vec<Finished>,
    /// Diverged controllers and their messages ([`OnDivergence::Record`]).
    pub diverged: BTreeMap<String, String>,
    /// True when a signal stopped the last run: the later controllers did not run, and
    /// no plot was drawn.
    pub interrupted: bool,
    /// The Fig. 7 plot, when drawn.
    pub plot: Option<PathBuf>,
    /// With a regenerative chip: `DIR/vibration_<controller>.png` per run.
    pub vibration_plots: Vec<PathBuf>,
}

impl RunReport {
    pub fn metrics(&self) -> Vec<&RunMetrics> {
        self.runs.iter().map(|r| &r.metrics).collect()
    }
}

/// The scenario of a request: loaded, `--set` applied, then the named overrides, validated.
pub fn resolve_scenario(request: &RunRequest) -> Result<Scenario, Error> {
    let (scenario, origin) = match &request.scenario {
        ScenarioSource::File(path) => (Scenario::load(path)?, path.display().to_string()),
        ScenarioSource::Value { scenario, origin } => {
            scenario.validate(origin)?;
            ((**scenario).clone(), origin.clone())
        }
    };
    let mut scenario = overrides::apply(&scenario, &request.settings, &origin)?;
    let o = &request.overrides;
    let t = &mut scenario.timing;
    if let Some(v) = o.duration_s {
        t.duration_s = v;
    }
    if let Some(v) = o.plant_dt_s {
        t.plant_dt_s = v;
    }
    if let Some(v) = o.control_period_steps {
        t.control_period_steps = v;
    }
    if let Some(v) = o.transient_s {
        t.transient_s = v;
    }
    if let Some(v) = o.plant_case {
        scenario.plant.cutting_case = v;
    }
    if let Some(v) = o.controller_case {
        scenario.controller.cutting_case = v;
    }
    scenario.validate(&format!("{origin} with the command-line overrides"))?;
    Ok(scenario)
}

/// `logs/<scenario name>`: in the checkout for a source build, in the current directory for
/// the installed package ([`crate::resources::logs_root`]).
pub fn default_out(scenario: &Scenario) -> PathBuf {
    crate::resources::logs_root().join(&scenario.scenario.name)
}

fn check_controllers(request: &RunRequest) -> Result<(), Error> {
    let names = &request.controllers;
    if names.is_empty() {
        return Err(Error::Usage("no controller to run".into()));
    }
    for custom in &request.custom_controllers {
        check_custom_name(&custom.name).map_err(|e| Error::Usage(e.to_string()))?;
    }
    let mut stems: Vec<String> = Vec::new();
    for (k, name) in names.iter().enumerate() {
        let stem = match request.custom(name) {
            Some(_) => name.clone(),
            None => {
                let spec = ControllerSpec::parse(name).map_err(|e| Error::Usage(e.to_string()))?;
                // A Python class or a plug-in that cannot load stops the request before
                // anything is written or run.
                crate::control::factory::check_loadable(&spec)?;
                spec.file_stem()
            }
        };
        if names[..k].contains(name) {
            return Err(Error::Usage(format!(
                "--controllers names '{name}' twice: each controller runs once"
            )));
        }
        if stems.contains(&stem) {
            return Err(Error::Usage(format!(
                "controller '{name}' would write the files of an earlier one ({stem}.mcap): give them distinct names"
            )));
        }
        stems.push(stem);
    }
    Ok(())
}

/// Runs a request: prepares the scenario (claiming the output directory), runs each
/// controller, writes `metrics.json`, and with logs and a plot checks the logs and draws
/// Fig. 7. An interrupted run ends the request with [`RunReport::interrupted`] (its metrics
/// so far written); a diverged one fails it or is recorded ([`OnDivergence`]).
pub fn execute(request: &RunRequest) -> Result<RunReport, Error> {
    if request.handle_signals {
        single_threaded_blas();
        install_interrupt_handler();
    }
    check_controllers(request)?;
    if matches!(request.logs, Logs::File(_)) && request.controllers.len() != 1 {
        return Err(Error::Usage(
            "a log file names the log of one controller; with several, logs go to DIR/<controller>.mcap".into(),
        ));
    }
    let scenario = resolve_scenario(request)?;
    let out = request
        .out
        .clone()
        .unwrap_or_else(|| default_out(&scenario));
    // A log or plot path that cannot be written is refused before the output directory is
    // claimed: claiming replaces the previous job's files there.
    if let Logs::File(log) = &request.logs {
        check_output_file(log, "--log", &out)?;
    }
    if let Some(plot) = &request.plot {
        check_output_file(plot, "--plot", &out)?;
    }
    check_no_collision(request, &out, &[])?;
    // Bound after the checks of what was asked (a bad scenario is refused without a live
    // view announced first) and before anything is written, so that a port in use stops
    // the request with nothing written.
    let live = match &request.live {
        Some(options) => {
            let server = LiveServer::start(options, &request.controllers)?;
            eprintln!(
                "millsim: live view on {} (Foxglove: Open connection, Foxglove WebSocket)",
                server.url()
            );
            Some(server)
        }
        None => None,
    };
    // What can still refuse the request is found before `out` is claimed, which replaces
    // the previous job's files there: a busy log or plot directory, and the Python
    // environment the plant needs (a missing venv deleted the previous metrics.json).
    let mut outputs = OutputDirs::default();
    for (file, flag) in [
        (request.logs.file(), "--log"),
        (request.plot.as_deref(), "--plot"),
    ] {
        // A file directly in an `out` not made yet is claimed with `out` itself.
        if let Some(file) = file.filter(|f| f.parent().is_some_and(|d| d.is_dir())) {
            outputs.claim_parent_of(file, flag)?;
        }
    }
    crate::plant::python_env()?;
    let mut prepared = prepare_scenario_claimed(scenario, out, outputs)?;
    prepared.bridge = request.bridge;
    if request.progress && !prepared.replaced.is_empty() {
        eprintln!(
            "millsim: {} holds this job's files only: replaced the previous job's {}",
            prepared.out.display(),
            prepared.replaced.join(", ")
        );
    }
    if request.progress {
        for warning in &prepared.arm_warnings {
            eprintln!("millsim: warning: {warning}");
        }
    }
    if let Some(placement) = &prepared.placement {
        if request.progress {
            eprintln!("millsim: {}", super::placement_lines(placement));
        }
        // Recorded as run: `check --baseline` and a rerun from metrics.json take it as given.
        let c = placement.top_face_center * 1e3;
        prepared.scenario.workpiece = Some(crate::scenario::WorkpieceSection {
            top_face_center_mm: vec![c.x, c.y, c.z],
        });
    }
    // The emitted models' names are known now.
    let models = [&prepared.mjcf, &prepared.urdf, &prepared.plant_mjcf];
    check_no_collision(
        request,
        &prepared.out,
        &models.map(|p| (p.as_path(), "model")),
    )?;
    // Claimed before the runs, so that a conflict stops the request before minutes of work.
    if let Logs::File(log) = &request.logs {
        prepared.outputs.claim_parent_of(log, "--log")?;
    }
    if let Some(plot) = &request.plot {
        prepared.outputs.claim_parent_of(plot, "--plot")?;
    }
    let mut runs: Vec<Finished> = Vec::new();
    let mut divergences: BTreeMap<String, String> = BTreeMap::new();
    let mut interrupted = false;
    for name in &request.controllers {
        let log = match &request.logs {
            Logs::None => None,
            Logs::InOut => Some(default_log(&prepared, name)),
            Logs::File(path) => Some(path.clone()),
        };
        let options = RunOptions {
            custom: request.custom(name),
            log: log.as_deref(),
            format: request.log_format,
            series_every: request.series_every,
            progress: request.progress,
            live: live.as_ref(),
        };
        let finished = run_controller_with(&prepared, name, interrupt_flag(), &options)?;
        if let Some(message) = diverged(&finished) {
            match request.on_divergence {
                OnDivergence::Fail => return Err(Error::CheckFailed(message)),
                OnDivergence::Record => {
                    eprintln!("millsim: {message}");
                    divergences.insert(name.to_string(), message);
                    continue;
                }
            }
        }
        interrupted = matches!(finished.outcome, Outcome::Interrupted { .. });
        runs.push(finished);
        if interrupted {
            break;
        }
    }
    if let Some(server) = live {
        server.stop();
    }
    let metrics: Vec<&RunMetrics> = runs.iter().map(|r| &r.metrics).collect();
    let metrics_json = metrics_text(&prepared.scenario, &metrics, &divergences)?;
    let metrics_path = prepared.out.join("metrics.json");
    crate::output::write_file(&metrics_path, metrics_json.as_bytes())?;
    let mut plot = None;
    if !interrupted {
        plot = check_logs_and_draw(&runs, request.plot.as_deref())?;
    }
    let vibration_plots = draw_vibration(&prepared, &runs)?;
    Ok(RunReport {
        scenario: prepared.scenario.clone(),
        out: prepared.out.clone(),
        metrics_path,
        metrics_json,
        runs,
        diverged: divergences,
        interrupted,
        plot,
        vibration_plots,
    })
}

/// [`crate::output::check_file_path`], except for a file directly in an output directory
/// not made yet: the run makes it.
fn check_output_file(file: &Path, flag: &'static str, out: &Path) -> Result<(), Error> {
    let absolute = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let in_new_out = !out.exists()
        && file
            .parent()
            .is_some_and(|parent| absolute(parent) == absolute(out));
    if !in_new_out {
        crate::output::check_file_path(file, flag)?;
    }
    Ok(())
}

/// Refuses a `--log` or `--plot` naming a file this job writes for something else
/// (`metrics.json`, a vibration plot, one of `models`, each other): the later write would
/// replace the earlier and one output would be lost. Paths compare by their directory's
/// canonical form and their name.
fn check_no_collision(
    request: &RunRequest,
    out: &Path,
    models: &[(&Path, &'static str)],
) -> Result<(), Error> {
    let resolved = |path: &Path| -> PathBuf {
        let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        match (absolute.parent(), absolute.file_name()) {
            (Some(dir), Some(name)) => dir
                .canonicalize()
                .map_or(absolute.clone(), |d| d.join(name)),
            _ => absolute,
        }
    };
    let mut taken: Vec<(PathBuf, String)> = vec![(
        out.join("metrics.json"),
        "where this job writes its metrics.json".to_string(),
    )];
    for name in &request.controllers {
        let stem = ControllerSpec::parse(name).map_or_else(|_| name.clone(), |s| s.file_stem());
        taken.push((
            out.join(format!("vibration_{stem}.png")),
            format!("where this job draws the vibration plot of {name}"),
        ));
        if matches!(request.logs, Logs::InOut) {
            taken.push((
                out.join(format!("{stem}.mcap")),
                format!("where this job writes the log of {name}"),
            ));
        }
    }
    for (path, _) in models {
        taken.push((
            path.to_path_buf(),
            "a model file this job emits or loads".into(),
        ));
    }
    let mut asked: Vec<(&Path, &str)> = Vec::new();
    if let Some(plot) = &request.plot {
        asked.push((plot, "--plot"));
    }
    if let Logs::File(log) = &request.logs {
        asked.push((log, "--log"));
    }
    for (i, (path, flag)) in asked.iter().enumerate() {
        let here = resolved(path);
        let clash = taken
            .iter()
            .find(|(other, _)| resolved(other) == here)
            .map(|(_, what)| what.clone())
            .or_else(|| {
                asked[..i]
                    .iter()
                    .find(|(other, _)| resolved(other) == here)
                    .map(|(_, other_flag)| format!("the file of {other_flag} too"))
            });
        if let Some(what) = clash {
            return Err(Error::Usage(format!(
                "{flag} {}: that is {what}: one would replace the other; give {flag} \
                 another file name",
                path.display()
            )));
        }
    }
    Ok(())
}

/// Per run with a regenerative chip, `DIR/vibration_<controller>.png`.
fn draw_vibration(prepared: &Prepared, runs: &[Finished]) -> Result<Vec<PathBuf>, Error> {
    let mut written = Vec::new();
    for run in runs {
        let (Some(record), Some(metrics)) = (&run.vibration, &run.metrics.chatter) else {
            continue;
        };
        let stem = ControllerSpec::parse(&run.metrics.controller)
            .map_or_else(|_| run.metrics.controller.clone(), |spec| spec.file_stem());
        let path = prepared.out.join(format!("vibration_{stem}.png"));
        let figure = crate::report::vibration_plot::VibrationFigure {
            title: format!(
                "{}: tool tip vibration, {} (regenerative chip)",
                prepared.scenario.scenario.name, run.metrics.controller
            ),
            record,
            metrics,
            // Past the tool modes and the eighth tooth harmonic, whichever is higher.
            max_frequency_hz: (8.5 * metrics.tooth_passing_hz)
                .max(1.5 * metrics.chatter_frequency_hz.unwrap_or(0.0))
                .min(0.5 / record.plant_dt_s),
        };
        crate::report::vibration_plot::plot_vibration(&path, &figure)
            .map_err(|e| Error::Input(e.to_string()))?;
        written.push(path);
    }
    Ok(written)
}

/// With a plot asked for: every run's log must reproduce its metrics bit for bit (so the
/// figure shows the runs), then Fig. 7 is drawn from the logs.
fn check_logs_and_draw(runs: &[Finished], plot: Option<&Path>) -> Result<Option<PathBuf>, Error> {
    let Some(plot) = plot else {
        return Ok(None);
    };
    let mut logs = Vec::new();
    for run in runs {
        if let Some(log) = &run.log {
            // One streaming pass for the check and the plot.
            let logged = digest_log(&log.path, PLOT_POINTS)?;
            check_log_reproduces(&logged, run.logged_metrics.as_ref().unwrap_or(&run.metrics))?;
            logs.push(logged);
        }
    }
    if logs.is_empty() {
        return Ok(None);
    }
    draw_fig7(&logs, plot)?;
    Ok(Some(plot.to_path_buf()))
}

/// `DIR/<controller>.mcap`, with the file stem of a `python:` or `plugin:` name
/// ([`ControllerSpec::file_stem`]).
pub fn default_log(prepared: &Prepared, controller: &str) -> PathBuf {
    let stem = ControllerSpec::parse(controller)
        .map_or_else(|_| controller.to_string(), |spec| spec.file_stem());
    prepared.out.join(format!("{stem}.mcap"))
}

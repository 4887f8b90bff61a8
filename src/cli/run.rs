//! `millsim run` and `millsim compare`: the closed loop on the MuJoCo plant, a thin layer
//! over the run API ([`crate::run::execute`]): flags to a request, the report to the screen.

use crate::control::factory::DEFAULT_COMPARISON;
use crate::lockstep::Outcome;
use crate::log::{LogCompression, LogFields, WrittenLog};
use crate::metrics::RunMetrics;
use crate::plant::Bridge;
use crate::run::LogFormat;
use crate::run::{
    execute, Finished, Logs, OnDivergence, RunReport, RunRequest, ScenarioSource, TimingOverrides,
};
use crate::scenario::overrides::Setting;
use crate::scenario::Scenario;
use crate::Error;
use std::path::{Path, PathBuf};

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
    /// The arm: a URDF or xacro file (relative to the current directory) in place of the
    /// robot file's; the process, tool and path stay (sets robot.file)
    #[arg(long, value_name = "FILE")]
    robot: Option<PathBuf>,
    /// The link the spindle is fixed to on --robot [default: the deepest link] (sets
    /// robot.tool_link)
    #[arg(long, value_name = "LINK")]
    tool_link: Option<String>,
    /// A part program (G-code, relative to the current directory) in place of the robot
    /// file's spiral, in the workpiece frame (origin at the top face centre) (sets path.file)
    #[arg(long, value_name = "FILE")]
    path: Option<PathBuf>,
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
    #[arg(long, default_value = "idpd-hc", value_parser = super::controller_name, help = super::controller_help("The controller"))]
    controller: String,
    /// The MCAP log of every step [default: DIR/<controller>.mcap]
    #[arg(long, value_name = "FILE", conflicts_with = "no_log")]
    log: Option<PathBuf>,
    /// Write no MCAP log
    #[arg(long)]
    no_log: bool,
    #[command(flatten)]
    log_options: LogOptions,
    #[command(flatten)]
    live: LiveArgs,
}

/// The live view.
#[derive(clap::Args, Debug, Clone)]
pub struct LiveArgs {
    /// Serve the run live over the Foxglove WebSocket protocol while it runs (Foxglove: Open
    /// connection, ws://HOST:PORT): /step, /tf and /scene at 50 Hz of simulated time
    /// (/<controller>/... per controller in compare); the MCAP log is written as before.
    /// Port 0 picks a free one [default: 127.0.0.1:8765]
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, default_missing_value = crate::log::live::DEFAULT_LIVE_ADDRESS)]
    live: Option<String>,
    /// With --live: pace the run so that simulated time does not run ahead of the wall
    /// clock
    #[arg(long, requires = "live")]
    realtime: bool,
}

impl LiveArgs {
    fn options(&self) -> Result<Option<crate::log::live::LiveOptions>, Error> {
        self.live
            .as_deref()
            .map(|text| crate::log::live::LiveOptions::parse(text, self.realtime))
            .transpose()
            .map_err(Error::Usage)
    }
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

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[arg(long, value_name = "A,B,...", value_delimiter = ',', default_values_t = DEFAULT_COMPARISON.map(String::from), value_parser = super::controller_name, help = super::controller_help("The controllers to run, comma separated (the first is the reference of the ratios)"))]
    controllers: Vec<String>,
    /// The Fig. 7 plot (PNG or SVG) [default: DIR/fig7_joint_errors.png]
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Write no MCAP logs, and so no Fig. 7 (it is drawn from the logs): metrics.json and
    /// the table only
    #[arg(long, conflicts_with = "plot")]
    no_log: bool,
    #[command(flatten)]
    log_options: LogOptions,
    #[command(flatten)]
    live: LiveArgs,
}

impl ScenarioArgs {
    /// `--robot` and `--tool-link` as the settings they stand for, then `--set` (so that
    /// `--set robot.tool_tip_mm=...` adds to the `[robot]` that `--robot` made).
    fn settings(&self) -> Result<Vec<Setting>, Error> {
        let mut settings = Vec::new();
        if let Some(robot) = &self.robot {
            let text = robot.to_string_lossy();
            settings.push(
                format!("robot.file={}", toml::Value::String(text.into_owned()))
                    .parse()
                    .map_err(Error::Usage)?,
            );
        }
        if let Some(link) = &self.tool_link {
            settings.push(
                format!("robot.tool_link={}", toml::Value::String(link.clone()))
                    .parse()
                    .map_err(Error::Usage)?,
            );
        }
        if let Some(path) = &self.path {
            let text = path.to_string_lossy();
            settings.push(
                format!("path.file={}", toml::Value::String(text.into_owned()))
                    .parse()
                    .map_err(Error::Usage)?,
            );
        }
        settings.extend(self.set.iter().cloned());
        Ok(settings)
    }

    /// The request these flags describe (one controller, no log, no plot).
    pub(super) fn request(&self) -> Result<RunRequest, Error> {
        Ok(RunRequest {
            scenario: ScenarioSource::File(
                self.scenario
                    .clone()
                    .unwrap_or_else(crate::resources::default_scenario),
            ),
            settings: self.settings()?,
            overrides: TimingOverrides {
                duration_s: self.duration,
                plant_dt_s: self.plant_dt,
                control_period_steps: self.control_period_steps,
                transient_s: self.transient,
                plant_case: self.plant_case,
                controller_case: self.controller_case,
            },
            out: self.out.clone(),
            bridge: self.bridge.parse().map_err(Error::Usage)?,
            ..RunRequest::default()
        })
    }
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
    if runs.iter().all(|m| m.chatter.is_none()) {
        return;
    }
    type Cell = fn(&crate::vibration::ChatterMetrics) -> String;
    let rows: [(&str, Cell); 4] = [
        ("chatter", |c| if c.chatter { "yes" } else { "no" }.into()),
        ("chatter peak [Hz] / [mm]", |c| {
            format!(
                "{}/{:.1e}",
                c.chatter_frequency_hz
                    .map_or("-".into(), |f| format!("{f:.0}")),
                c.chatter_amplitude_mm
            )
        }),
        ("growth per tooth period", |c| {
            c.growth_per_tooth.map_or("-".into(), |g| format!("{g:.4}"))
        }),
        ("surface error / waviness [mm]", |c| {
            format!("{:.3}/{:.3}", c.surface_error_mm, c.surface_waviness_mm)
        }),
    ];
    for (label, cell) in rows {
        line(label, &|m| m.chatter.as_ref().map_or("-".into(), cell));
    }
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

pub fn run(args: RunArgs) -> Result<(), Error> {
    let request = RunRequest {
        controllers: vec![args.controller.clone()],
        logs: match (&args.log, args.no_log) {
            (_, true) => Logs::None,
            (Some(path), false) => Logs::File(path.clone()),
            (None, false) => Logs::InOut,
        },
        log_format: args.log_options.format(),
        on_divergence: OnDivergence::Fail,
        live: args.live.options()?,
        ..args.scenario.request()?
    };
    let report = execute(&request)?;
    let Some(finished) = report.runs.first() else {
        return Err(Error::Usage("the run produced no metrics".into()));
    };
    print_run(&finished.metrics);
    println!("wrote {}", report.metrics_path.display());
    if let Some(log) = &finished.log {
        print_log(log);
    }
    print_timing(finished);
    if report.interrupted {
        return Err(interrupted(finished, &report.metrics_path));
    }
    Ok(())
}

pub fn compare(args: CompareArgs) -> Result<(), Error> {
    let mut request = RunRequest {
        controllers: args.controllers.clone(),
        logs: if args.no_log { Logs::None } else { Logs::InOut },
        log_format: args.log_options.format(),
        on_divergence: OnDivergence::Record,
        live: args.live.options()?,
        ..args.scenario.request()?
    };
    // The default plot lies in the output directory, known once the scenario is read.
    let out = match &request.out {
        Some(out) => out.clone(),
        None => crate::run::default_out(&crate::run::resolve_scenario(&request)?),
    };
    request.plot = (!args.no_log).then(|| {
        args.plot
            .clone()
            .unwrap_or_else(|| out.join("fig7_joint_errors.png"))
    });
    let report = execute(&request)?;
    if report.interrupted {
        if let Some(last) = report.runs.last() {
            return Err(interrupted(last, &report.metrics_path));
        }
    }
    print_comparison(&report.scenario, &report.metrics());
    println!("wrote {}", report.metrics_path.display());
    for run in &report.runs {
        print_timing(run);
        if let Some(log) = &run.log {
            print_log(log);
        }
    }
    if let Some(plot) = &report.plot {
        println!("wrote {}", plot.display());
    }
    for plot in &report.vibration_plots {
        println!("wrote {}", plot.display());
    }
    diverged_at_end(&report)
}

/// `compare` fails at the end naming the controllers that diverged.
fn diverged_at_end(report: &RunReport) -> Result<(), Error> {
    if report.diverged.is_empty() {
        return Ok(());
    }
    Err(Error::CheckFailed(format!(
        "{} of the controllers diverged ({}); {} holds the metrics of the others",
        report.diverged.len(),
        report
            .diverged
            .keys()
            .cloned()
            .collect::<Vec<_>>()
            .join(", "),
        report.metrics_path.display()
    )))
}

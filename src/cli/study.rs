//! `millsim study [DIR]`: every scenario file of a directory (default
//! `models/studies/robustness/`, one condition each) run with every controller, and one
//! table: the RMS tool-position error after the transient per condition and controller,
//! the winner, and per joint the RMS error. A diverged run is a cell that says so, and the
//! study goes on. Thin over the run functions `compare` uses (no logs).

use crate::control::CONTROLLER_NAMES;
use crate::lockstep::Outcome;
use crate::run::{interrupt_flag, prepare_scenario, run_controller_to_end, Finished};
use crate::scenario::Scenario;
use crate::Error;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The study shipped with millsim.

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Directory of scenario files, one condition each, run in file-name order
    #[arg(value_name = "DIR", default_value = crate::resources::arg::default_study())]
    dir: PathBuf,
    #[arg(long, value_name = "A,B,...", value_delimiter = ',', default_values_t = CONTROLLER_NAMES.map(String::from), value_parser = super::controller_name, help = super::controller_help("The controllers, comma separated (the first is the reference of the ratios)"))]
    controllers: Vec<String>,
    /// Simulated time of every run, s [default: each file's timing.duration_s]
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    duration: Option<f64>,
    /// Output directory: study.json, and each condition's emitted models in a subdirectory
    /// [default: logs/study]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Every condition on this arm: a URDF or xacro file (relative to the current directory;
    /// sets robot.file in each scenario)
    #[arg(long, value_name = "FILE")]
    robot: Option<PathBuf>,
    /// The link the spindle is fixed to on --robot (sets robot.tool_link)
    #[arg(long, value_name = "LINK", requires = "robot")]
    tool_link: Option<String>,
    /// Every condition along this part program (G-code or a pose table; sets path.file)
    #[arg(long, value_name = "FILE")]
    path: Option<PathBuf>,
    /// Also write the tables as Markdown
    #[arg(long, value_name = "FILE")]
    markdown: Option<PathBuf>,
}

/// One condition's runs.
#[derive(Serialize)]
struct Condition {
    file: String,
    name: String,
    /// What the condition is, from the scenario file's first comment line.
    description: String,
    /// Per controller: the result, or why there is none.
    runs: BTreeMap<String, Cell>,
}

#[derive(Serialize, Clone)]
#[serde(untagged)]
enum Cell {
    Completed {
        tool_position_rms_mm: f64,
        rms_error_rad: Vec<f64>,
    },
    Failed {
        outcome: String,
        detail: String,
    },
}

fn cell(finished: &Finished) -> Cell {
    match &finished.outcome {
        Outcome::Completed => Cell::Completed {
            tool_position_rms_mm: finished.metrics.tool_position_rms_mm,
            rms_error_rad: finished.metrics.rms_error_rad.clone(),
        },
        Outcome::Diverged { time, detail, .. } => Cell::Failed {
            outcome: "diverged".into(),
            detail: format!("at t = {time:.4} s: {detail}"),
        },
        Outcome::Interrupted { step } => Cell::Failed {
            outcome: "interrupted".into(),
            detail: format!("before step {step}"),
        },
    }
}

/// The first comment line of a scenario file, without its `#`.
fn description(text: &str) -> String {
    text.lines()
        .find_map(|l| l.trim().strip_prefix('#'))
        .map(|l| l.trim().to_string())
        .unwrap_or_default()
}

fn scenario_files(dir: &Path) -> Result<Vec<PathBuf>, Error> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        Error::io(
            format!("cannot read the study directory {}", dir.display()),
            e,
        )
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::Input(format!(
            "{} holds no scenario files (*.toml)",
            dir.display()
        )));
    }
    Ok(files)
}

pub fn run(args: Args) -> Result<(), Error> {
    let files = scenario_files(&args.dir)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| crate::resources::logs_root().join("study"));
    crate::run::install_interrupt_handler();
    let mut settings: Vec<crate::scenario::overrides::Setting> = Vec::new();
    for (key, value) in [
        (
            "robot.file",
            args.robot
                .as_ref()
                .map(|p| p.to_string_lossy().into_owned()),
        ),
        ("robot.tool_link", args.tool_link.clone()),
        (
            "path.file",
            args.path.as_ref().map(|p| p.to_string_lossy().into_owned()),
        ),
    ] {
        if let Some(value) = value {
            settings.push(
                format!("{key}={}", toml::Value::String(value))
                    .parse()
                    .map_err(Error::Usage)?,
            );
        }
    }
    // The table's directory and the markdown file, held until they are written (each
    // condition's own directory is claimed by its run).
    let mut outputs = crate::output::OutputDirs::default();
    outputs.claim(&out, "--out")?;
    if let Some(markdown) = &args.markdown {
        outputs.claim_parent_of(markdown, "--markdown")?;
    }
    let mut conditions = Vec::new();
    for file in &files {
        let mut scenario = Scenario::load(file)?;
        scenario =
            crate::scenario::overrides::apply(&scenario, &settings, &file.display().to_string())?;
        if let Some(duration) = args.duration {
            scenario.timing.duration_s = duration;
            scenario.validate(&format!("{} with --duration", file.display()))?;
        }
        let stem = file
            .file_stem()
            .map_or_else(|| "condition".into(), |s| s.to_string_lossy().into_owned());
        let text = std::fs::read_to_string(file)
            .map_err(|e| Error::io(format!("cannot read {}", file.display()), e))?;
        let name = scenario.scenario.name.clone();
        let prepared = prepare_scenario(scenario, out.join(&stem))?;
        let mut runs = BTreeMap::new();
        for controller in &args.controllers {
            let finished = run_controller_to_end(
                &prepared,
                controller,
                interrupt_flag(),
                None,
                Default::default(),
            )?;
            if matches!(finished.outcome, Outcome::Interrupted { .. }) {
                return Err(Error::Interrupted(format!(
                    "interrupted in {} ({controller}); no study table written",
                    file.display()
                )));
            }
            runs.insert(controller.clone(), cell(&finished));
        }
        conditions.push(Condition {
            file: file
                .file_name()
                .map_or_else(String::new, |f| f.to_string_lossy().into_owned()),
            name,
            description: description(&text),
            runs,
        });
    }
    let markdown = tables(&conditions, &args.controllers);
    println!("{markdown}");
    let json = serde_json::to_string_pretty(&conditions)
        .map_err(|e| Error::Input(format!("cannot encode the study: {e}")))?;
    let json_path = out.join("study.json");
    crate::output::atomic::write_file(&json_path, (json + "\n").as_bytes())?;
    println!("wrote {}", json_path.display());
    if let Some(path) = &args.markdown {
        crate::output::atomic::write_file(path, markdown.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The two tables: tool error per condition and controller (with the winner), then per
/// joint RMS error of every controller.
fn tables(conditions: &[Condition], controllers: &[String]) -> String {
    let mut text = String::from("| condition |");
    for c in controllers {
        text += &format!(" {c} [mm] |");
    }
    text += " lowest |\n|---|";
    for _ in controllers {
        text += "---|";
    }
    text += "---|\n";
    for condition in conditions {
        text += &format!("| {} |", condition.name);
        let mut best: Option<(&str, f64)> = None;
        for c in controllers {
            match condition.runs.get(c) {
                Some(Cell::Completed {
                    tool_position_rms_mm,
                    ..
                }) => {
                    text += &format!(" {tool_position_rms_mm:.3e} |");
                    if best.is_none_or(|(_, b)| *tool_position_rms_mm < b) {
                        best = Some((c, *tool_position_rms_mm));
                    }
                }
                Some(Cell::Failed { outcome, .. }) => text += &format!(" {outcome} |"),
                None => text += " - |",
            }
        }
        text += &format!(" {} |\n", best.map_or("-", |(c, _)| c));
    }
    text += "\nRMS joint error after the transient, rad, joints 1 to 6:\n\n| condition | controller | 1 | 2 | 3 | 4 | 5 | 6 |\n|---|---|---|---|---|---|---|---|\n";
    for condition in conditions {
        for c in controllers {
            match condition.runs.get(c) {
                Some(Cell::Completed { rms_error_rad, .. }) => {
                    text += &format!("| {} | {c} |", condition.name);
                    for e in rms_error_rad {
                        text += &format!(" {e:.2e} |");
                    }
                    text += "\n";
                }
                Some(Cell::Failed { outcome, detail }) => {
                    let short: String = detail.chars().take(60).collect();
                    text += &format!(
                        "| {} | {c} | {outcome} {short}... | | | | | |\n",
                        condition.name
                    );
                }
                None => {}
            }
        }
    }
    text
}

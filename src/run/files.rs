//! The files of a run besides the logs: `DIR/metrics.json` and the Fig. 7 plot, drawn from
//! the logs once they are shown to reproduce the run's metrics.

use super::controller::Finished;
use super::prepare::Prepared;
use crate::log::LogDigest;
use crate::metrics::RunMetrics;
use crate::report::joint_errors_plot::{plot_joint_errors, ErrorSeries, JointErrorsFigure};
use crate::scenario::Scenario;
use crate::Error;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Points kept per run for the Fig. 7 plot.
pub const PLOT_POINTS: usize = 5000;

/// `DIR/metrics.json`: the scenario as run (so `millsim check` can rerun it) and the
/// metrics of every run, keyed by controller name.
#[derive(Serialize, serde::Deserialize)]
pub struct MetricsFile {
    pub scenario: Scenario,
    pub runs: BTreeMap<String, RunMetrics>,
    /// Controllers of a `compare` that diverged, with the message (absent when none did).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub diverged: BTreeMap<String, String>,
}

/// The text of `DIR/metrics.json` for `runs` (what [`write_metrics`] writes): the CLI, the
/// sweep and the Python package hand out these very bytes.
pub fn metrics_text(
    scenario: &Scenario,
    runs: &[&RunMetrics],
    diverged: &BTreeMap<String, String>,
) -> Result<String, Error> {
    let file = MetricsFile {
        scenario: scenario.clone(),
        runs: runs
            .iter()
            .map(|m| (m.controller.clone(), (*m).clone()))
            .collect(),
        diverged: diverged.clone(),
    };
    let text = serde_json::to_string_pretty(&file)
        .map_err(|e| Error::Usage(format!("cannot encode the metrics: {e}")))?;
    Ok(text + "\n")
}

/// Writes `DIR/metrics.json` whole; returns its path.
pub fn write_metrics(
    prepared: &Prepared,
    runs: &[&Finished],
    diverged: &BTreeMap<String, String>,
) -> Result<PathBuf, Error> {
    let metrics: Vec<&RunMetrics> = runs.iter().map(|r| &r.metrics).collect();
    let text = metrics_text(&prepared.scenario, &metrics, diverged)?;
    let path = prepared.out.join("metrics.json");
    crate::output::write_file(&path, text.as_bytes())?;
    Ok(path)
}

/// Fails unless the log is finished and the metrics recomputed from it are the run's (of
/// the logged steps, for a decimated log), bit for bit.
pub fn check_log_reproduces(logged: &LogDigest, metrics: &RunMetrics) -> Result<(), Error> {
    if let Some(why) = logged.info.unfinished() {
        return Err(Error::CheckFailed(format!(
            "the log {} was not finished: {why}",
            logged.info.path.display()
        )));
    }
    let from_log = &logged.metrics;
    // As JSON text: NaN (an empty "after the transient") compares equal to itself there.
    // The effort-limit counts are the run's alone (a log does not hold the limits), and so
    // are the chatter metrics (the log holds no feed frame).
    let text = |m: &RunMetrics| {
        let mut m = m.clone();
        m.effort_limits = None;
        m.chatter = None;
        serde_json::to_string(&m).unwrap_or_default()
    };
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
pub fn draw_fig7(logs: &[LogDigest], plot: &Path) -> Result<(), Error> {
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

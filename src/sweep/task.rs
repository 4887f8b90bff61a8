//! One task of a sweep: a point's full scenario and one controller, run through the run API
//! into `DIR/points/<id>/`. What a local worker (`millsim sweep-worker`, one JSON line in and
//! one out per task) and a Ray task (the Python package's `millsim._run_task`) both call.

use crate::run::{execute, Logs, OnDivergence, RunRequest, ScenarioSource};
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::PathBuf;

/// The prefix of a result line on a worker's stdout: any other line there (a library that
/// prints) is not taken for a result.
pub const RESULT_PREFIX: &str = "MILLSIM-RESULT ";

/// What a worker is asked to run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Task {
    /// The point's id (`DIR/points/<id>`).
    pub id: String,
    pub controller: String,
    /// The point's scenario, every override applied.
    pub scenario: Scenario,
    /// The directory `scenario.model` is relative to (not part of the serialised scenario).
    pub base_dir: PathBuf,
    /// `DIR/points/<id>`.
    pub out: PathBuf,
    /// Write `DIR/points/<id>/<controller>.mcap`.
    pub log: bool,
}

/// How a task ended. `interrupted` is never a finished point: a rerun computes it again.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TaskResult {
    pub id: String,
    /// "completed", "diverged", "error" (the run refused or failed), "interrupted", or
    /// "crashed" (the worker died during the task; set by the parent).
    pub outcome: String,
    /// Why, for any outcome but "completed".
    pub message: String,
    /// Where the worker's time went (never written to `result.json`: a point's files do not
    /// depend on the wall clock).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timing: Option<TaskTiming>,
}

/// Wall-clock seconds of a task in its worker: the whole task (loading, planning or reusing
/// the path, the plant, the outputs) and the closed loop's share of it.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct TaskTiming {
    pub task_s: f64,
    pub loop_s: f64,
}

/// Runs a task. `handle_signals`: Ctrl-C stops the run (a worker process); an embedding
/// host (Python) keeps its own handling.
pub fn run_task(task: &Task, handle_signals: bool) -> TaskResult {
    let started = std::time::Instant::now();
    let mut scenario = task.scenario.clone();
    scenario.base_dir = task.base_dir.clone();
    let request = RunRequest {
        scenario: ScenarioSource::Value {
            scenario: Box::new(scenario),
            origin: format!("sweep point {}", task.id),
        },
        controllers: vec![task.controller.clone()],
        out: Some(task.out.clone()),
        logs: if task.log { Logs::InOut } else { Logs::None },
        on_divergence: OnDivergence::Record,
        progress: false,
        handle_signals,
        ..RunRequest::default()
    };
    // The point's directory is inside the sweep's, which the sweep holds for its workers.
    let result = crate::output::lock::inside_own_sweep(|| execute(&request));
    let loop_s = result
        .as_ref()
        .map_or(0.0, |r| r.runs.iter().map(|f| f.loop_wall_s).sum());
    let (outcome, message) = match result {
        Ok(report) if report.interrupted => ("interrupted", "stopped by a signal".to_string()),
        Ok(report) => match report.diverged.values().next() {
            Some(message) => ("diverged", message.clone()),
            None => ("completed", String::new()),
        },
        Err(e) => ("error", e.to_string()),
    };
    TaskResult {
        id: task.id.clone(),
        outcome: outcome.into(),
        message,
        timing: Some(TaskTiming {
            task_s: started.elapsed().as_secs_f64(),
            loop_s,
        }),
    }
}

/// `millsim sweep-worker`: tasks as JSON lines on stdin, results as prefixed JSON lines on
/// stdout, until stdin closes. One interpreter and one `import mujoco` serve every task.
pub fn serve(input: impl BufRead, mut output: impl Write) -> Result<(), crate::Error> {
    let io = |e: std::io::Error| crate::Error::io("sweep worker: stdin/stdout".to_string(), e);
    for line in input.lines() {
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        let result = match serde_json::from_str::<Task>(&line) {
            Ok(task) => run_task(&task, true),
            Err(e) => TaskResult {
                id: String::new(),
                outcome: "error".into(),
                message: format!("sweep worker: not a task: {e}"),
                timing: None,
            },
        };
        let text = serde_json::to_string(&result)
            .map_err(|e| crate::Error::Usage(format!("cannot encode a result: {e}")))?;
        writeln!(output, "{RESULT_PREFIX}{text}").map_err(io)?;
        output.flush().map_err(io)?;
        if result.outcome == "interrupted" {
            break;
        }
    }
    Ok(())
}

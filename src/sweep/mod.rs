//! `millsim sweep`: many runs of one scenario, the points of a grid or of random draws times
//! the controllers times the repeats, on a pool of local worker processes or on Ray.
//!
//! - A point's id is a hash (FNV-1a 64) of the millsim version, its full scenario (as TOML,
//!   every override applied), the controller and the repeat: `DIR/points/<id>/` holds what
//!   the run API writes there (`metrics.json`, the MJCF, with `--log` the MCAP), then
//!   `result.json` (outcome and message), written whole, last. A point whose `result.json`
//!   says completed or diverged is finished: a rerun of the sweep skips it, so a sweep
//!   stopped at any moment resumes where it was, and a changed spec computes only its new
//!   points; an `error` or `crashed` point is computed again.
//! - The table (`DIR/results.csv`, `DIR/results.parquet`) is built by the parent from those
//!   files alone, in the spec's order, so every engine and every resumption gives the same
//!   rows. The CSV is rewritten whole after the first finished point and then at most once a
//!   second (a kill leaves a consistent table, at most a second behind the points' files; a
//!   Ctrl-C and the end write it up to date), the Parquet file and the plot at the end.
//! - A point whose scenario is refused, whose run fails or diverges, or whose worker dies, is
//!   a row with its outcome and message; the sweep goes on.

mod engine;
mod parquet;
mod spec;
mod table;
mod task;
mod thrift;

pub use engine::Engine;
pub use spec::{PlotSpec, SweepSpec};
pub use table::{read_metrics, Cell, Table, JOINT_METRICS, SCALAR_METRICS};
pub use task::{run_task, serve, Task, TaskResult, TaskTiming, RESULT_PREFIX};

use crate::metrics::RunMetrics;
use crate::output::OutputDirs;
use crate::report::sweep_plot::{plot_sweep, SweepFigure, SweepLine};
use crate::scenario::Scenario;
use crate::Error;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// FNV-1a 64: enough to tell thousands of points apart; not a security question.
fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    for b in bytes {
        hash ^= u64::from(*b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash
}

/// The id of a run: the millsim version, the full scenario, the controller and the repeat.
pub fn point_id(scenario: &Scenario, controller: &str, repeat: u32) -> Result<String, Error> {
    let text = toml::to_string(scenario)
        .map_err(|e| Error::Usage(format!("cannot write a point's scenario as TOML: {e}")))?;
    let key = format!(
        "millsim {}\ncontroller {controller}\nrepeat {repeat}\n{text}",
        env!("CARGO_PKG_VERSION")
    );
    Ok(format!("{:016x}", fnv1a64(key.as_bytes())))
}

/// A repeat r > 0 of a scenario with sensing noise draws other numbers (seed + r); without
/// random numbers a repeat is the same run again (a reproducibility check).
fn repeat_scenario(scenario: &Scenario, repeat: u32) -> Scenario {
    let mut s = scenario.clone();
    if let Some(sensing) = s.sensing.as_mut() {
        if repeat > 0 && sensing.noise_rad.unwrap_or(0.0) > 0.0 {
            sensing.seed = Some(sensing.seed.unwrap_or(0) + u64::from(repeat));
        }
    }
    s
}

/// What `millsim sweep` is asked.
#[derive(Clone, Debug)]
pub struct SweepRequest {
    pub spec: PathBuf,
    pub engine: Engine,
    /// `None`: `logs/sweep/<name>` in the checkout.
    pub out: Option<PathBuf>,
    pub log: bool,
    pub progress: bool,
}

/// What a sweep did.
#[derive(Debug)]
pub struct SweepReport {
    pub out: PathBuf,
    /// Rows of the full sweep.
    pub total: usize,
    /// Finished by an earlier sweep and skipped.
    pub skipped: usize,
    /// Computed now.
    pub computed: usize,
    /// Rows whose outcome is not "completed".
    pub failed: usize,
    pub csv: PathBuf,
    pub parquet: Option<PathBuf>,
    pub plot: Option<PathBuf>,
    pub interrupted: bool,
    pub wall_s: f64,
    /// The runs computed now, summed: their time in the workers and in the closed loop.
    pub timing: TaskTiming,
}

/// One row of the sweep, finished or not.
struct Entry {
    id: String,
    controller: String,
    repeat: u32,
    index: usize,
    /// `None`: the point's scenario was refused (`result` says why).
    task: Option<Task>,
    result: Option<TaskResult>,
    metrics: Option<RunMetrics>,
}

fn result_path(out: &Path, id: &str) -> PathBuf {
    out.join("points").join(id).join("result.json")
}

/// Outcomes that belong to the point: a rerun keeps them. An `error` or a `crashed` run may
/// come from the machine (a missing package, a killed worker) rather than the point: a rerun
/// computes it again.
fn is_final(outcome: &str) -> bool {
    matches!(outcome, "completed" | "diverged")
}

fn load_result(out: &Path, id: &str) -> Option<TaskResult> {
    let text = std::fs::read_to_string(result_path(out, id)).ok()?;
    serde_json::from_str(&text).ok()
}

/// The entries of the spec, in order: point, repeat, controller.
fn entries(spec: &SweepSpec, out: &Path, log: bool) -> Result<Vec<Entry>, Error> {
    let base_dir = spec.base.base_dir.clone();
    let mut list = Vec::new();
    for index in 0..spec.values.len() {
        let scenario = spec.scenario(index);
        for repeat in 0..spec.repeats {
            for controller in &spec.controllers {
                let entry = match &scenario {
                    Ok(scenario) => {
                        let scenario = repeat_scenario(scenario, repeat);
                        let id = point_id(&scenario, controller, repeat)?;
                        Entry {
                            task: Some(Task {
                                id: id.clone(),
                                controller: controller.clone(),
                                scenario,
                                base_dir: base_dir.clone(),
                                out: out.join("points").join(&id),
                                log,
                            }),
                            id,
                            controller: controller.clone(),
                            repeat,
                            index,
                            result: None,
                            metrics: None,
                        }
                    }
                    Err(e) => {
                        let values: Vec<String> =
                            spec.values[index].iter().map(|v| v.to_string()).collect();
                        let key = format!("refused {controller} {repeat} {}", values.join(" "));
                        let id = format!("{:016x}", fnv1a64(key.as_bytes()));
                        Entry {
                            result: Some(TaskResult {
                                id: id.clone(),
                                outcome: "refused".into(),
                                message: e.to_string(),
                                timing: None,
                            }),
                            id,
                            controller: controller.clone(),
                            repeat,
                            index,
                            task: None,
                            metrics: None,
                        }
                    }
                };
                list.push(entry);
            }
        }
    }
    Ok(list)
}

fn table_of(spec: &SweepSpec, entries: &[Entry]) -> Table {
    let dof = spec.base.start.initial_offset_rad.len();
    let mut table = Table::new(&spec.keys, dof);
    for e in entries {
        let Some(result) = &e.result else { continue };
        table.push(
            &table::RowSource {
                id: &e.id,
                controller: &e.controller,
                repeat: e.repeat,
                values: &spec.values[e.index],
                outcome: &result.outcome,
                message: &result.message,
                metrics: e.metrics.as_ref(),
            },
            dof,
        );
    }
    table
}

/// The metrics of a finished entry, from its `metrics.json`; a file that cannot be read
/// turns the row into an error naming it.
fn attach_metrics(out: &Path, entry: &mut Entry) {
    let Some(result) = &mut entry.result else {
        return;
    };
    if result.outcome != "completed" {
        return;
    }
    let path = out.join("points").join(&entry.id).join("metrics.json");
    match read_metrics(&path, &entry.controller) {
        Ok(Some(m)) => entry.metrics = Some(m),
        Ok(None) => {
            result.outcome = "error".into();
            result.message = format!("{} holds no run of {}", path.display(), entry.controller);
        }
        Err(e) => {
            result.outcome = "error".into();
            result.message = e.to_string();
        }
    }
}

fn number(value: &toml::Value) -> Option<f64> {
    match value {
        toml::Value::Integer(n) => Some(*n as f64),
        toml::Value::Float(x) => Some(*x),
        _ => None,
    }
}

/// The plot of the spec's metric against its key, one line per controller.
fn draw(spec: &SweepSpec, table: &Table, path: &Path) -> Result<bool, Error> {
    let Some(plot) = &spec.plot else {
        return Ok(false);
    };
    let Some(metric) = table.column(&plot.metric) else {
        return Err(Error::Usage(format!(
            "{}: sweep.plot.metric = \"{}\" is not a column of the table (columns: {})",
            spec.path.display(),
            plot.metric,
            table.columns.join(", ")
        )));
    };
    let Some(key) = spec.keys.iter().position(|k| *k == plot.key) else {
        return Ok(false);
    };
    let key_column = 3 + key;
    let mut lines = Vec::new();
    for controller in &spec.controllers {
        // (x, sum, count) per distinct key value.
        let mut sums: Vec<(f64, f64, usize)> = Vec::new();
        for row in table
            .rows
            .iter()
            .filter(|r| matches!(&r[1], Cell::Text(c) if c == controller))
        {
            let x = match &row[key_column] {
                Cell::Int(n) => *n as f64,
                Cell::Float(v) => *v,
                _ => continue,
            };
            let y = match &row[metric] {
                Cell::Int(n) => *n as f64,
                Cell::Float(v) => *v,
                _ => continue,
            };
            match sums.iter_mut().find(|s| s.0 == x) {
                Some(s) => {
                    s.1 += y;
                    s.2 += 1;
                }
                None => sums.push((x, y, 1)),
            }
        }
        sums.sort_by(|a, b| a.0.total_cmp(&b.0));
        lines.push(SweepLine {
            label: controller.clone(),
            points: sums.iter().map(|(x, s, n)| (*x, s / *n as f64)).collect(),
        });
    }
    if spec.values.iter().all(|v| number(&v[key]).is_none()) {
        return Ok(false);
    }
    let figure = SweepFigure {
        title: format!("{}: {} against {}", spec.name, plot.metric, plot.key),
        notes: vec![format!(
            "{}; controllers' mean over the points sharing a value of {}",
            spec.scenario_file.display(),
            plot.key
        )],
        key: plot.key.clone(),
        metric: plot.metric.clone(),
        lines,
    };
    plot_sweep(path, &figure).map_err(|e| Error::Usage(e.to_string()))?;
    Ok(true)
}

/// Hands the pending tasks to the workers that can take one now. A task a worker could not
/// take (it has exited; its `Gone` event follows) stays first in the queue.
fn feed(pool: &mut engine::Pool, pending: &mut VecDeque<usize>, entries: &[Entry]) {
    while let (Some(w), Some(&k)) = (pool.free(), pending.front()) {
        pending.pop_front();
        let Some(task) = &entries[k].task else {
            continue;
        };
        if !pool.send(w, task) {
            pending.push_front(k);
        }
    }
}

/// How often the table is rewritten while a sweep runs: rewriting it whole after every point
/// would cost O(points^2) bytes over a long sweep. It is whole at any moment, and at most this
/// far behind the points' `result.json` files (the end of the sweep and a Ctrl-C write it).
const TABLE_INTERVAL: Duration = Duration::from_secs(1);

fn write_csv(out: &Path, table: &Table) -> Result<PathBuf, Error> {
    let path = out.join("results.csv");
    crate::output::write_file(&path, table.csv().as_bytes())?;
    Ok(path)
}

/// Runs (or resumes) a sweep.
pub fn run_sweep(request: &SweepRequest) -> Result<SweepReport, Error> {
    let started = std::time::Instant::now();
    let spec = SweepSpec::load(&request.spec)?;
    let out = request
        .out
        .clone()
        .unwrap_or_else(|| crate::resources::logs_root().join("sweep").join(&spec.name));
    let mut outputs = OutputDirs::default();
    outputs.claim_tree(&out, "--out")?;
    crate::run::single_threaded_blas();
    crate::run::install_interrupt_handler();
    let mut entries = entries(&spec, &out, request.log)?;
    let mut pending = VecDeque::new();
    let mut skipped = 0;
    for (k, entry) in entries.iter_mut().enumerate() {
        if entry.task.is_none() {
            continue;
        }
        match load_result(&out, &entry.id) {
            Some(result) if result.id == entry.id && is_final(&result.outcome) => {
                entry.result = Some(result);
                attach_metrics(&out, entry);
                skipped += 1;
            }
            _ => pending.push_back(k),
        }
    }
    let to_run = pending.len();
    let bar = progress_bar(request.progress, to_run, skipped, entries.len());
    let mut computed = 0;
    let mut timing = TaskTiming::default();
    let mut interrupted = false;
    if to_run > 0 {
        let engine = match &request.engine {
            Engine::Local { jobs } => Engine::Local {
                jobs: (*jobs).clamp(1, to_run),
            },
            other => other.clone(),
        };
        let mut pool = engine::Pool::start(&engine, &out)?;
        let flag = crate::run::interrupt_flag();
        let by_id = |entries: &[Entry], id: &str| entries.iter().position(|e| e.id == id);
        // Set when the engine itself failed: the sweep stops, what it finished stays.
        let mut engine_failure: Option<String> = None;
        let mut table_written: Option<std::time::Instant> = None;
        loop {
            if !interrupted && flag.load(std::sync::atomic::Ordering::SeqCst) {
                interrupted = true;
                pool.interrupt();
            }
            if !interrupted {
                feed(&mut pool, &mut pending, &entries);
            }
            if pool.in_flight() == 0 && (interrupted || pending.is_empty()) {
                break;
            }
            if !pool.any_alive() {
                engine_failure = Some(format!(
                    "every sweep worker exited ({}); {} runs were not computed",
                    pool.exit_reasons(),
                    pending.len()
                ));
                break;
            }
            let finished: Vec<TaskResult> = match pool.next(Duration::from_millis(200)) {
                None => continue,
                Some(engine::Event::Result(w, result)) => {
                    pool.answered(w, &result.id);
                    // The worker's next task before the bookkeeping: it does not wait for it.
                    if !interrupted {
                        feed(&mut pool, &mut pending, &entries);
                    }
                    vec![result]
                }
                Some(engine::Event::Gone(w)) => match pool.gone(w, &out, !interrupted) {
                    engine::Loss::Worker { tasks, replaced } => tasks
                        .into_iter()
                        .map(|task| TaskResult {
                            id: task.id,
                            outcome: "crashed".into(),
                            message: format!(
                                "the worker died during this run (see {}/worker-{w}.log); {}",
                                out.display(),
                                if replaced {
                                    "a new worker took its place"
                                } else {
                                    "it was not replaced"
                                }
                            ),
                            timing: None,
                        })
                        .collect(),
                    engine::Loss::Engine { tasks, why } => {
                        if !interrupted && (!tasks.is_empty() || !pending.is_empty()) {
                            engine_failure = Some(format!(
                                "the Ray driver exited with {} runs unfinished: {why} (see {}/ray-driver.log)",
                                tasks.len() + pending.len(),
                                out.display()
                            ));
                        }
                        Vec::new()
                    }
                },
            };
            for result in finished {
                // Not finished: computed again by the next sweep.
                if result.outcome == "interrupted" || (interrupted && result.outcome == "crashed") {
                    continue;
                }
                let Some(k) = by_id(&entries, &result.id) else {
                    continue;
                };
                if let Some(t) = result.timing {
                    timing.task_s += t.task_s;
                    timing.loop_s += t.loop_s;
                }
                let kept = TaskResult {
                    timing: None,
                    ..result.clone()
                };
                let text = serde_json::to_string_pretty(&kept)
                    .map_err(|e| Error::Usage(format!("cannot encode a result: {e}")))?;
                let path = result_path(&out, &result.id);
                // A worker that died before its run began left no directory for the point.
                if let Some(point) = path.parent() {
                    std::fs::create_dir_all(point)
                        .map_err(|e| Error::io(format!("cannot create {}", point.display()), e))?;
                }
                crate::output::write_file(&path, (text + "\n").as_bytes())?;
                entries[k].result = Some(result);
                attach_metrics(&out, &mut entries[k]);
                computed += 1;
                bar.inc(1);
                if table_written.is_none_or(|t| t.elapsed() >= TABLE_INTERVAL) {
                    write_csv(&out, &table_of(&spec, &entries))?;
                    table_written = Some(std::time::Instant::now());
                }
            }
            if engine_failure.is_some() {
                break;
            }
        }
        pool.shut_down(Duration::from_secs(10));
        if let Some(why) = engine_failure {
            bar.finish_and_clear();
            write_csv(&out, &table_of(&spec, &entries))?;
            return Err(Error::Input(format!(
                "{why}; {computed} runs finished now are in {}; run the same command again to compute the rest",
                out.join("results.csv").display()
            )));
        }
    }
    bar.finish_and_clear();
    let table = table_of(&spec, &entries);
    let csv = write_csv(&out, &table)?;
    let parquet_path = out.join("results.parquet");
    crate::output::write_file(&parquet_path, &parquet::encode(&table)?)?;
    let plot_path = out.join("plot.png");
    let plot = (!interrupted && draw(&spec, &table, &plot_path)?).then_some(plot_path);
    let failed = table
        .rows
        .iter()
        .filter(|r| !matches!(&r[3 + spec.keys.len()], Cell::Text(o) if o == "completed"))
        .count();
    Ok(SweepReport {
        out,
        total: entries.len(),
        skipped,
        computed,
        failed,
        csv,
        parquet: Some(parquet_path),
        plot,
        interrupted,
        wall_s: started.elapsed().as_secs_f64(),
        timing,
    })
}

fn progress_bar(show: bool, to_run: usize, skipped: usize, total: usize) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    crate::sinks::progress_bar(
        to_run as u64,
        &format!("sweep ({skipped} of {total} done before)"),
        0,
        "runs",
    )
}

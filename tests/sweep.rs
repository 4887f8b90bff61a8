//! `millsim sweep` on the local pool: every row's metrics are a single `millsim run` of its
//! point bit for bit, a sweep killed midway and rerun computes only the missing points, the
//! table is the same whatever was resumed, and a failing point is a row, not a stop.

use crate::common::{millsim, scratch, text};

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A grid sweep of the paper's scenario cut to 0.2 s: `periods` x idpd, idpd-hc.
fn spec(dir: &Path, periods: &str, extra: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = format!(
        "[sweep]\nname = \"t\"\nscenario = \"{}\"\ncontrollers = [\"idpd\", \"idpd-hc\"]\n\
         plot = {{ metric = \"tool_position_rms_mm\", key = \"timing.control_period_steps\" }}\n\
         [set]\ntiming.duration_s = 0.2\ntiming.transient_s = 0.05\n{extra}\n\
         [grid]\ntiming.control_period_steps = [{periods}]\n",
        root.join("models/paper_scenario.toml").display()
    );
    let path = dir.join("spec.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn rows(out: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(out.join("results.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn each_row_is_a_single_run_bit_for_bit() {
    let dir = scratch("sweep", "bitwise");
    let spec = spec(&dir, "1, 7", "");
    let out = dir.join("out");
    let run = millsim(&[
        "sweep",
        spec.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    // The workers' share of task time in the closed loop is reported, never written into a
    // point's files (they do not depend on the wall clock).
    let stdout = String::from_utf8_lossy(&run.stdout);
    let share: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("workers: "))
        .and_then(|l| l.split('%').next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no workers: line in {stdout}"));
    assert!(share > 0.0 && share <= 100.0, "{stdout}");
    for point in std::fs::read_dir(out.join("points")).unwrap() {
        let result = std::fs::read_to_string(point.unwrap().path().join("result.json")).unwrap();
        assert!(!result.contains("timing"), "{result}");
    }
    let table = rows(&out);
    assert_eq!(table.len(), 4, "2 periods x 2 controllers");
    for row in &table {
        let (id, controller, period, outcome) = (&row[0], &row[1], &row[3], &row[4]);
        assert_eq!(outcome, "completed");
        let single = dir.join(format!("single-{id}"));
        let one = millsim(&[
            "run",
            "--controller",
            controller,
            "--no-log",
            "--set",
            "timing.duration_s=0.2",
            "--set",
            "timing.transient_s=0.05",
            "--set",
            &format!("timing.control_period_steps={period}"),
            "--out",
            single.to_str().unwrap(),
        ]);
        assert!(one.status.success(), "{}", text(&one));
        let a = std::fs::read(single.join("metrics.json")).unwrap();
        let b = std::fs::read(out.join("points").join(id).join("metrics.json")).unwrap();
        assert!(
            a == b,
            "point {id} ({controller}, period {period}): metrics.json differs from millsim run's"
        );
    }
    assert!(out.join("results.parquet").is_file());
    assert!(out.join("plot.png").is_file());
    let again = millsim(&[
        "sweep",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        text(&again).contains("0 computed now, 4 finished before"),
        "{}",
        text(&again)
    );
}

#[test]
fn a_killed_sweep_reruns_only_the_missing_points() {
    let dir = scratch("sweep", "resume");
    // 12 points x 2 controllers, one worker: long enough to be killed midway.
    let spec = spec(&dir, "1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12", "");
    let out = dir.join("out");
    let mut child = sweep_until(&spec, &out, "1", 3);
    let results = out.join("results.csv");
    child.kill().unwrap();
    child.wait().unwrap();
    let before = rows(&out);
    // The table may be up to a second behind the points' files (it is rewritten at most once
    // a second): the rerun computes what has no result.json.
    let finished = finished_points(&out);
    assert!(
        before.len() <= finished,
        "{} rows, {finished} results",
        before.len()
    );
    assert!(finished < 24, "killed before the end ({finished} finished)");
    // The table is whole: every row has every column.
    let columns = std::fs::read_to_string(&results)
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .split(',')
        .count();
    assert!(before.iter().all(|r| r.len() == columns));
    let rerun = millsim(&[
        "sweep",
        spec.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(rerun.status.success(), "{}", text(&rerun));
    let expected = format!(
        "24 runs, {} computed now, {finished} finished before",
        24 - finished
    );
    assert!(
        text(&rerun).contains(&expected),
        "want '{expected}': {}",
        text(&rerun)
    );
    let after = rows(&out);
    assert_eq!(after.len(), 24);
    // The rows of the first sweep are unchanged, in the spec's order among the new ones.
    for row in &before {
        assert!(after.contains(row), "row of {} changed", row[0]);
    }
    // The same table as one uninterrupted sweep.
    let fresh = dir.join("fresh");
    let whole = millsim(&[
        "sweep",
        spec.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        fresh.to_str().unwrap(),
    ]);
    assert!(whole.status.success(), "{}", text(&whole));
    assert_eq!(
        std::fs::read_to_string(fresh.join("results.csv")).unwrap(),
        std::fs::read_to_string(&results).unwrap()
    );
}

#[test]
fn failing_points_are_rows_and_the_sweep_goes_on() {
    let dir = scratch("sweep", "failing");
    // K_P = 1e13 diverges within a few steps; a transient longer than the run is refused.
    let spec_path = dir.join("spec.toml");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::write(
        &spec_path,
        format!(
            "[sweep]\nscenario = \"{}\"\ncontrollers = [\"idpd\"]\n[set]\ntiming.duration_s = 0.1\ntiming.transient_s = 0.05\n\
             [grid]\ncontroller.kp_per_s2 = [[22500.0, 22500.0, 22500.0, 22500.0, 16900.0, 16900.0], [1e13, 22500.0, 22500.0, 22500.0, 16900.0, 16900.0]]\n\
             timing.transient_s = [0.05, 0.5]\n",
            root.join("models/paper_scenario.toml").display()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let run = millsim(&[
        "sweep",
        spec_path.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    // The kp lists are quoted cells holding commas: find the outcome by its own cell.
    let outcomes: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| {
            ["completed", "refused", "diverged"]
                .into_iter()
                .find(|o| l.contains(&format!(",{o},")))
                .unwrap_or("?")
        })
        .collect();
    assert_eq!(
        outcomes,
        ["completed", "refused", "diverged", "refused"],
        "{csv}"
    );
    assert!(
        csv.contains("timing.transient_s"),
        "the refusal names the key: {csv}"
    );
}

/// Starts a sweep of `spec` into `out` on `jobs` workers and waits until at least
/// `rows_wanted` points have their `result.json` (the table, rewritten at most once a second,
/// exists from the first). Waiting for the table's rows instead let a sweep whose points reuse
/// one planned path finish all 24 runs before the first rewrite.
fn sweep_until(spec: &Path, out: &Path, jobs: &str, rows_wanted: usize) -> std::process::Child {
    let child = Command::new(env!("CARGO_BIN_EXE_millsim"))
        .args([
            "sweep",
            spec.to_str().unwrap(),
            "--jobs",
            jobs,
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !(out.join("results.csv").is_file() && finished_points(out) >= rows_wanted) {
        assert!(
            std::time::Instant::now() < deadline,
            "fewer than {rows_wanted} finished points after 120 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child
}

/// The pids of the processes whose parent is `parent` and whose command line holds `word`.
fn children_running(parent: u32, word: &str) -> Vec<i32> {
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(status) = std::fs::read_to_string(entry.path().join("status")) else {
            continue;
        };
        let ppid = status
            .lines()
            .find_map(|l| l.strip_prefix("PPid:"))
            .and_then(|v| v.trim().parse::<u32>().ok());
        let cmdline = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
        if ppid == Some(parent) && String::from_utf8_lossy(&cmdline).contains(word) {
            pids.push(pid);
        }
    }
    pids
}

/// The points with a `result.json`.
fn finished_points(out: &Path) -> usize {
    std::fs::read_dir(out.join("points"))
        .unwrap()
        .flatten()
        .filter(|p| p.path().join("result.json").is_file())
        .count()
}

/// Every row of the table is a finished point: its `result.json` and `metrics.json` are
/// there, the row has every column, and the table holds every point with a result.
fn assert_consistent(out: &Path) {
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let columns = csv.lines().next().unwrap().split(',').count();
    let table = rows(out);
    for row in &table {
        assert_eq!(row.len(), columns, "row of {} is cut: {csv}", row[0]);
        let point = out.join("points").join(&row[0]);
        assert!(
            point.join("result.json").is_file(),
            "row {} without result",
            row[0]
        );
        assert!(
            point.join("metrics.json").is_file(),
            "row {} without metrics",
            row[0]
        );
    }
    assert_eq!(
        finished_points(out),
        table.len(),
        "every finished point is a row: {csv}"
    );
}

#[test]
fn ctrl_c_leaves_a_consistent_table_and_a_rerun_finishes_it() {
    let dir = scratch("sweep", "ctrl-c");
    let spec = spec(&dir, "1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12", "");
    let out = dir.join("out");
    let child = sweep_until(&spec, &out, "2", 3);
    // SAFETY: kill(2) on the child this test started and has not reaped.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let stopped = child.wait_with_output().unwrap();
    let said = text(&stopped);
    assert_eq!(stopped.status.code(), Some(130), "{said}");
    let before = rows(&out);
    assert!(before.len() < 24, "stopped before the end: {said}");
    assert!(
        said.contains(&format!(
            "interrupted: {} of 24 runs finished",
            before.len()
        )),
        "{said}"
    );
    assert!(before.iter().all(|r| r[4] == "completed"), "{before:?}");
    // The summary adds up: what was not computed is counted as not started.
    assert!(
        said.contains(&format!(
            "24 runs, {} computed now, 0 finished before, 0 not completed, {} not started",
            before.len(),
            24 - before.len()
        )),
        "{said}"
    );
    assert_consistent(&out);
    let rerun = millsim(&[
        "sweep",
        spec.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(rerun.status.success(), "{}", text(&rerun));
    let expected = format!(
        "24 runs, {} computed now, {} finished before",
        24 - before.len(),
        before.len()
    );
    assert!(
        text(&rerun).contains(&expected),
        "want '{expected}': {}",
        text(&rerun)
    );
    let after = rows(&out);
    for row in &before {
        assert!(after.contains(row), "row of {} changed", row[0]);
    }
    assert_consistent(&out);
}

#[test]
fn a_killed_worker_is_a_crashed_row_is_replaced_and_is_computed_again() {
    let dir = scratch("sweep", "worker-killed");
    let spec = spec(&dir, "1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12", "");
    let out = dir.join("out");
    let child = sweep_until(&spec, &out, "1", 2);
    let workers = children_running(child.id(), "sweep-worker");
    assert_eq!(workers.len(), 1, "one worker: {workers:?}");
    // SAFETY: kill(2) on a process of this test's sweep.
    unsafe {
        libc::kill(workers[0], libc::SIGKILL);
    }
    let finished = child.wait_with_output().unwrap();
    assert!(
        finished.status.success(),
        "the sweep goes on: {}",
        text(&finished)
    );
    let table = rows(&out);
    assert_eq!(table.len(), 24, "every point is a row");
    let crashed: Vec<&Vec<String>> = table.iter().filter(|r| r[4] == "crashed").collect();
    // The worker holds a task but for the instant between answering one and reading the next.
    assert!(crashed.len() <= 1, "{table:?}");
    eprintln!("crashed rows: {}", crashed.len());
    assert!(table
        .iter()
        .all(|r| r[4] == "completed" || r[4] == "crashed"));
    if let Some(row) = crashed.first() {
        assert!(row[5].contains("a new worker took its place"), "{row:?}");
    }
    let rerun = millsim(&[
        "sweep",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(rerun.status.success(), "{}", text(&rerun));
    let expected = format!(
        "24 runs, {} computed now, {} finished before",
        crashed.len(),
        24 - crashed.len()
    );
    assert!(
        text(&rerun).contains(&expected),
        "want '{expected}': {}",
        text(&rerun)
    );
    assert!(rows(&out).iter().all(|r| r[4] == "completed"));
}

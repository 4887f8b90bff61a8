//! `millsim sweep` on the local pool: every row's metrics are a single `millsim run` of its
//! point bit for bit, a sweep killed midway and rerun computes only the missing points, the
//! table is the same whatever was resumed, and a failing point is a row, not a stop.

mod common;
use common::{millsim, scratch, text};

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
    let mut child = Command::new(env!("CARGO_BIN_EXE_millsim"))
        .args([
            "sweep",
            spec.to_str().unwrap(),
            "--jobs",
            "1",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let results = out.join("results.csv");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !(results.is_file() && rows(&out).len() >= 3) {
        assert!(std::time::Instant::now() < deadline, "no rows after 120 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = rows(&out);
    assert!(
        before.len() < 24,
        "killed before the end ({} rows)",
        before.len()
    );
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

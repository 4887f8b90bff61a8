//! `report` reads logs in one streaming pass: a killed run's log (no summary, a torn last
//! chunk) gives the metrics of its complete chunks and says how many steps it recovered and
//! from when data is missing; `--log-every` and `--log-fields lean` logs reproduce the
//! run's metrics (of the logged steps) bit for bit; and (ignored: it writes ~190 MB and
//! measures memory) `report`'s peak RSS does not grow with the log's length.

use crate::common::{millsim, scratch, text};

use millsim::log::schema;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The `/step` messages a reader independent of ours (the mcap crate's `MessageStream`,
/// which checks each chunk's CRC) reads before the file breaks off: their step numbers.
fn readable_steps(path: &Path) -> Vec<u64> {
    use prost::Message;
    let bytes = std::fs::read(path).unwrap();
    let mut steps = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let Ok(message) = message else { break };
        if message.channel.topic == schema::STEP {
            let step = schema::proto::Step::decode(&message.data[..]).unwrap();
            steps.push(step.step);
        }
    }
    steps
}

#[test]
fn a_killed_runs_log_is_reported_with_its_recovered_steps() {
    let dir = scratch("streaming", "killed");
    let out = dir.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_millsim"))
        .args(["run", "--controller", "idpd", "--duration", "5", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let incomplete = out.join(format!("idpd.mcap.incomplete-{}", child.id()));
    // Killed once a few chunks (about 1 MiB each) are on the disk, well before the end.
    let started = Instant::now();
    while std::fs::metadata(&incomplete).map_or(0, |m| m.len()) < 3 << 20 {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!out.join("idpd.mcap").exists());

    let expected = readable_steps(&incomplete);
    let n = expected.len() as u64;
    assert!(n > 2000, "{n} steps readable");
    assert_eq!(
        expected,
        (0..n).collect::<Vec<_>>(),
        "steps 0 to n - 1, no gap"
    );

    let metrics = dir.join("report.json");
    let report = millsim(&[
        "report",
        "--no-plot",
        "--json",
        metrics.to_str().unwrap(),
        incomplete.to_str().unwrap(),
    ]);
    let message = text(&report);
    assert!(report.status.success(), "{message}");
    for part in [
        incomplete.to_str().unwrap(),
        "is an unfinished log",
        "its last chunk is torn or was never finished",
        &format!("Recovered {n} of 50000 planned /step messages"),
        &format!("steps 0 to {}", n - 1),
        &format!(
            "the data from step {n} (t = {:.6} s) on is missing",
            n as f64 * 1e-4
        ),
        &format!("idpd ({n} steps of 0.0001 s, unfinished)"),
    ] {
        assert!(message.contains(part), "no '{part}' in: {message}");
    }
    let run = &json(&metrics)["runs"]["idpd"];
    assert_eq!(run["steps"], n);
    assert_eq!(run["outcome"], "unfinished");
    // Metrics of what is there: finite, and the run's errors (IDPD tracks to ~1e-5 rad).
    for e in run["rms_error_overall_rad"].as_array().unwrap() {
        let e = e.as_f64().unwrap();
        assert!(e > 0.0 && e < 1e-3, "{run}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn decimated_and_lean_logs_reproduce_the_metrics_of_their_steps() {
    let dir = scratch("streaming", "decimated");
    // `compare` fails unless each log reproduces, bit for bit, the run's metrics over the
    // steps it holds (steps 0, 7, 14, ...).
    let out = dir.join("every7");
    let compare = millsim(&[
        "compare",
        "--duration",
        "0.2",
        "--transient",
        "0.05",
        "--log-every",
        "7",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(compare.status.success(), "{}", text(&compare));
    let report_json = dir.join("every7.json");
    let report = millsim(&[
        "report",
        "--no-plot",
        "--json",
        report_json.to_str().unwrap(),
        out.join("idpd-hc.mcap").to_str().unwrap(),
    ]);
    let message = text(&report);
    assert!(report.status.success(), "{message}");
    assert!(
        message.contains(
            "logs every 7th step (--log-every 7): the metrics below are of those 286 steps"
        ),
        "{message}"
    );
    assert_eq!(json(&report_json)["runs"]["idpd-hc"]["steps"], 286); // ceil(2000 / 7)
                                                                     // Every step's metrics are not the logged steps'.
    assert_ne!(
        json(&out.join("metrics.json"))["runs"]["idpd-hc"]["rms_error_rad"],
        json(&report_json)["runs"]["idpd-hc"]["rms_error_rad"]
    );

    // Lean, every step: `report` gives metrics.json's run values bit for bit (JSON floats
    // print shortest-round-trip, so equal text is equal bits).
    let out = dir.join("lean");
    let run = millsim(&[
        "run",
        "--duration",
        "0.2",
        "--transient",
        "0.05",
        "--log-fields",
        "lean",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let lean_json = dir.join("lean.json");
    let report = millsim(&[
        "report",
        "--no-plot",
        "--json",
        lean_json.to_str().unwrap(),
        out.join("idpd-hc.mcap").to_str().unwrap(),
    ]);
    assert!(report.status.success(), "{}", text(&report));
    assert_eq!(
        json(&out.join("metrics.json"))["runs"]["idpd-hc"],
        json(&lean_json)["runs"]["idpd-hc"]
    );
    let log = millsim::log::read_log(&out.join("idpd-hc.mcap")).unwrap();
    assert_eq!(log.log_fields(), "lean");
    assert!(log.reference.iter().all(|r| r.position.is_empty()));
    assert!(log.tool.iter().all(|t| t.actual.is_none()));
    assert!(log
        .joints
        .iter()
        .all(|j| j.velocity.is_empty() && j.error.len() == 6));
    assert!(log.control.iter().all(|c| c.torque.len() == 6));
    std::fs::remove_dir_all(&dir).unwrap();
}

fn logged_run(dir: &Path, seconds: &str) -> PathBuf {
    let out = dir.join(format!("run-{seconds}"));
    let run = millsim(&[
        "run",
        "--controller",
        "idpd",
        "--duration",
        seconds,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    out.join("idpd.mcap")
}

/// Peak RSS of `report --no-plot` on a 2 s log and on a 20 s one (20 000 and 200 000 steps,
/// ~17 and ~175 MB): at most 1.2 times. Both hold the same fixed part (the binary, one
/// chunk, the attachments, at most 5000 plot points); a reader that kept the file or its
/// steps would add ~160 MB for the longer one.
#[test]
#[ignore]
fn reports_peak_rss_does_not_grow_with_the_log() {
    let dir = scratch("streaming", "rss");
    let short_log = logged_run(&dir, "2");
    let long_log = logged_run(&dir, "20");
    // VmHWM as the child reads it itself: a child's `ru_maxrss` would count its parent's.
    let rss = |log: &Path| -> u64 {
        let report = millsim(&[
            "report",
            "--no-plot",
            "--print-peak-rss",
            log.to_str().unwrap(),
        ]);
        assert!(report.status.success(), "{}", text(&report));
        String::from_utf8_lossy(&report.stdout)
            .lines()
            .find_map(|l| l.strip_prefix("vmhwm_kib ")?.parse().ok())
            .unwrap_or_else(|| panic!("no vmhwm_kib line: {}", text(&report)))
    };
    let (short, long) = (rss(&short_log), rss(&long_log));
    println!("report peak RSS: {short} KiB (20000 steps), {long} KiB (200000 steps)");
    assert!(
        long as f64 <= 1.2 * short as f64,
        "{short} KiB for the 2 s log, {long} KiB for the 20 s one"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

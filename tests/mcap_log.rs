//! The MCAP run logs through the binary: a rerun writes the same messages, `report` recomputes
//! `compare`'s metrics and table bit for bit from the logs alone, and a diverging run keeps
//! its log up to the bad step with no NaN in it.

use crate::common::{diverging_run, millsim, scratch, text};

use millsim::log::schema;
use millsim::log::{read_log, LoggedRun};
use serde_json::Value;
use std::path::Path;

/// (topic, schema name, sequence, log time, payload) of every message, in file order.
type RawMessage = (String, String, u32, u64, Vec<u8>);

fn raw_messages(path: &Path) -> Vec<RawMessage> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m
                .channel
                .schema
                .as_ref()
                .map_or(String::new(), |s| s.name.clone());
            (
                m.channel.topic.clone(),
                schema,
                m.sequence,
                m.log_time,
                m.data.into_owned(),
            )
        })
        .collect()
}

#[test]
fn a_rerun_writes_identical_messages() {
    let dir = scratch("mcap", "determinism");
    let mut logs = Vec::new();
    for run in ["a", "b"] {
        let out = dir.join(run);
        let output = millsim(&[
            "run",
            "--controller",
            "idpd-hc",
            "--duration",
            "0.05",
            "--transient",
            "0.02",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(output.status.success(), "{}", text(&output));
        logs.push(out.join("idpd-hc.mcap"));
    }
    let (a, b) = (raw_messages(&logs[0]), raw_messages(&logs[1]));
    // 500 steps on /step, /tf at 50 Hz (every 200 steps: 3), one /scene, one /run/status.
    assert_eq!(a.len(), 500 + 3 + 1 + 1);
    assert_eq!(a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "message {k} ({} at {} ns) differs", x.0, x.3);
    }
    // Metadata and attachments hold no wall-clock time either: the files are the same bytes.
    assert!(
        std::fs::read(&logs[0]).unwrap() == std::fs::read(&logs[1]).unwrap(),
        "the two files differ outside the messages"
    );
    // Sim time as log time, one message per step.
    let steps: Vec<&RawMessage> = a.iter().filter(|m| m.0 == schema::STEP).collect();
    assert_eq!(steps.len(), 500);
    assert_eq!(steps[0].3, 0);
    assert_eq!(steps[1].3, 100_000);
    assert_eq!(steps[499].2, 499);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// What older MCAP readers (Foxglove Studio 1.48's) demand of a log: no chunk without
/// messages, and a message index for every chunk. The schemas and channels are in the first
/// chunk, with the first messages, as the MCAP project's writers put them.
#[test]
fn every_chunk_holds_messages_and_its_index_lists_them() {
    let dir = scratch("mcap", "chunks");
    let output = millsim(&[
        "run",
        "--duration",
        "0.3",
        "--transient",
        "0.05",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", text(&output));
    let bytes = std::fs::read(dir.join("idpd-hc.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert!(
        summary.chunk_indexes.len() >= 2,
        "one chunk only: the test would see little"
    );
    let mut total = 0;
    for (k, index) in summary.chunk_indexes.iter().enumerate() {
        let messages = summary.stream_chunk(&bytes, index).unwrap().count();
        assert!(messages > 0, "chunk {k} holds no message");
        assert!(
            !index.message_index_offsets.is_empty(),
            "chunk {k}'s index lists no message index"
        );
        let listed: u64 = summary
            .read_message_indexes(&bytes, index)
            .unwrap()
            .values()
            .map(|entries| entries.len() as u64)
            .sum();
        assert_eq!(listed, messages as u64, "chunk {k}");
        total += messages;
    }
    let counted: u64 = summary.stats.as_ref().unwrap().message_count;
    assert_eq!(total as u64, counted);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn table_lines(stdout: &[u8]) -> Vec<String> {
    // The table: everything before the first "wrote" line.
    String::from_utf8_lossy(stdout)
        .lines()
        .take_while(|l| !l.starts_with("wrote") && !l.contains("steps in"))
        .map(str::to_string)
        .collect()
}

#[test]
fn report_recomputes_compares_metrics_and_table_from_the_logs() {
    let dir = scratch("mcap", "report");
    let out = dir.to_str().unwrap();
    let compare = millsim(&["compare", "--duration", "0.3", "--out", out]);
    assert!(compare.status.success(), "{}", text(&compare));
    let logs = [dir.join("idpd.mcap"), dir.join("idpd-hc.mcap")];
    let json = dir.join("report.json");
    let plot = dir.join("report_fig7.png");
    let report = millsim(&[
        "report",
        logs[0].to_str().unwrap(),
        logs[1].to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(report.status.success(), "{}", text(&report));
    let table = table_lines(&compare.stdout);
    assert!(table.len() > 10, "{}", text(&compare));
    assert_eq!(table, table_lines(&report.stdout));
    // Every metric bit for bit (serde_json's float text round-trips exactly).
    let read =
        |p: &Path| -> Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    let metrics = read(&dir.join("metrics.json"));
    assert_eq!(metrics["runs"], read(&json)["runs"]);
    // The same figure as compare drew (both from the logs).
    assert_eq!(
        std::fs::read(dir.join("fig7_joint_errors.png")).unwrap(),
        std::fs::read(&plot).unwrap()
    );

    // The file describes itself: versions, run, attachments, 3D topics.
    let log: LoggedRun = read_log(&logs[1]).unwrap();
    assert_eq!(log.steps(), 3000);
    assert_eq!(log.meta("controller").unwrap(), "idpd-hc");
    assert_eq!(
        log.meta("millsim_version").unwrap(),
        env!("CARGO_PKG_VERSION")
    );
    assert!(!log.meta("mujoco_version").unwrap().is_empty());
    assert!(!log.meta("git_commit").unwrap().is_empty());
    for name in [
        "table1_milling_robot.xml",
        "table1_milling_robot.urdf",
        "table1_robot.toml",
        "scenario.toml",
    ] {
        assert!(log.attachments.contains_key(name), "no attachment {name}");
    }
    assert_eq!(log.transforms, 15);
    assert_eq!(log.scenes, 1);
    assert_eq!(log.outcome().unwrap().outcome, "completed");
    assert_eq!(log.outcome["outcome"], "completed");
    // The logged error is e = q_d - q of the logged q and q_d, exactly.
    for (j, r) in log.joints.iter().zip(&log.reference) {
        for i in 0..6 {
            assert_eq!(j.error[i], r.position[i] - j.position[i]);
        }
    }

    // Several logs are one comparison: two runs of one controller, or of two scenarios, are
    // refused (the JSON map by controller kept only the second).
    let other = dir.join("longer");
    let run = millsim(&["run", "--duration", "0.4", "--out", other.to_str().unwrap()]);
    assert!(run.status.success(), "{}", text(&run));
    for (pair, expected) in [
        (
            [logs[1].clone(), other.join("idpd-hc.mcap")],
            "are both runs of 'idpd-hc'",
        ),
        (
            [logs[0].clone(), other.join("idpd-hc.mcap")],
            "ran different scenarios",
        ),
    ] {
        let report = millsim(&[
            "report",
            pair[0].to_str().unwrap(),
            pair[1].to_str().unwrap(),
            "--no-plot",
        ]);
        assert_eq!(report.status.code(), Some(2), "{}", text(&report));
        assert!(text(&report).contains(expected), "{}", text(&report));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A log with no step after the transient has no metrics after it: NaN in the text, null in
/// JSON, said in a note; not a maximum of zero beside an RMS of NaN.
#[test]
fn a_log_without_steps_after_the_transient_reports_no_numbers_for_it() {
    let dir = scratch("mcap", "no-steps-after");
    let out = dir.to_str().unwrap();
    let run = millsim(&[
        "run",
        "--duration",
        "0.2",
        "--transient",
        "0.05",
        "--log-every",
        "100000",
        "--out",
        out,
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let json = dir.join("report.json");
    let report = millsim(&[
        "report",
        dir.join("idpd-hc.mcap").to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
        "--no-plot",
    ]);
    assert!(report.status.success(), "{}", text(&report));
    assert!(
        text(&report).contains("lies after the transient"),
        "{}",
        text(&report)
    );
    let metrics: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let run = &metrics["runs"]["idpd-hc"];
    for key in ["rms_error_rad", "max_error_rad"] {
        assert!(
            run[key].as_array().unwrap().iter().all(Value::is_null),
            "{key}: {}",
            run[key]
        );
    }
    assert!(
        run["tool_position_max_mm"].is_null(),
        "{}",
        run["tool_position_max_mm"]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn assert_all_finite(log: &LoggedRun) {
    let vectors =
        |m: &dyn Fn(usize) -> Vec<f64>| (0..log.steps()).flat_map(m).collect::<Vec<f64>>();
    let all = [
        vectors(&|k| {
            let j = &log.joints[k];
            [
                &j.position,
                &j.velocity,
                &j.acceleration,
                &j.error,
                &j.error_rate,
            ]
            .into_iter()
            .flatten()
            .copied()
            .chain([log.time[k]])
            .collect()
        }),
        vectors(&|k| {
            let c = &log.control[k];
            let w = c.wrench_estimate_base.unwrap();
            let (f, m) = (w.force.unwrap(), w.moment.unwrap());
            c.torque
                .iter()
                .chain(&c.load_estimate)
                .copied()
                .chain([f.x, f.y, f.z, m.x, m.y, m.z])
                .chain(c.reconstruction_rel_error)
                .collect()
        }),
        vectors(&|k| {
            let t = &log.tool[k];
            let p = t.actual.unwrap().position.unwrap();
            vec![
                p.x,
                p.y,
                p.z,
                t.position_error_norm,
                t.orientation_error_angle,
            ]
        }),
        vectors(&|k| {
            let c = &log.cutting[k];
            c.load.iter().copied().chain([c.spindle_angle]).collect()
        }),
    ];
    for values in &all {
        assert!(values.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn a_diverging_run_keeps_its_log_up_to_the_bad_step() {
    let dir = scratch("mcap", "diverge");
    let (run, out) = diverging_run(&dir);
    let message = text(&run);
    assert!(!run.status.success(), "{message}");
    assert!(message.contains("diverged at step"), "{message}");
    assert!(message.contains("idpd-hc.mcap"), "{message}");
    let log = read_log(&out.join("idpd-hc.mcap")).unwrap();
    let status = log.outcome().unwrap();
    assert_eq!(status.outcome, "diverged");
    assert!(
        status.steps as usize == log.steps() && log.steps() < 2000,
        "{status:?}"
    );
    assert!(!status.detail.is_empty());
    assert_all_finite(&log);
    std::fs::remove_dir_all(&dir).unwrap();
}

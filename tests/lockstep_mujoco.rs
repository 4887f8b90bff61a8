//! The closed loop on the real MuJoCo plant, through the binary (the same bridge every user
//! runs): the paper's comparison on a short scenario, the regression gate, matched
//! coefficients, divergence and bad scenarios.

use crate::common::{diverging_run, millsim, scenario_with, scratch, text};

use serde_json::Value;
use std::path::Path;

fn metrics(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap()
}

fn joint_array(run: &Value, key: &str) -> Vec<f64> {
    run[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

#[test]
fn compare_reproduces_the_papers_ordering_and_check_gates_it() {
    let dir = scratch("lockstep", "compare");
    let out = dir.to_str().unwrap();
    let run = millsim(&["compare", "--duration", "0.3", "--out", out]);
    assert!(run.status.success(), "{}", text(&run));
    assert!(dir.join("fig7_joint_errors.png").metadata().unwrap().len() > 10_000);
    let m = metrics(&dir);
    let (idpd, hc) = (&m["runs"]["idpd"], &m["runs"]["idpd-hc"]);
    for run in [idpd, hc] {
        assert_eq!(run["steps"], 3000);
        assert_eq!(run["plant_dt_s"], 1e-4);
        assert_eq!(run["outcome"], "completed");
        assert!(run["tool_position_rms_mm"].as_f64().unwrap().is_finite());
    }
    // Plant case 1, controllers' estimate case 2: IDPD-HC has the lower error on every joint.
    let (a, b) = (
        joint_array(idpd, "rms_error_rad"),
        joint_array(hc, "rms_error_rad"),
    );
    for joint in 0..6 {
        assert!(
            b[joint] < a[joint],
            "joint {}: idpd {:e}, idpd-hc {:e}",
            joint + 1,
            a[joint],
            b[joint]
        );
    }
    // The self-check of the chain (item 4): at rounding level, far below the 1e-8 bound.
    let reconstruction = hc["reconstruction_rel_error_max"].as_f64().unwrap();
    assert!(reconstruction <= 1e-8, "{reconstruction:e}");
    assert!(idpd["reconstruction_rel_error_max"].is_null());

    // The regression gate passes on its own baseline...
    let baseline = dir.join("metrics.json");
    let check = millsim(&["check", "--baseline", baseline.to_str().unwrap()]);
    assert!(check.status.success(), "{}", text(&check));
    // ...and fails, naming the metric, when the baseline says otherwise.
    let mut tampered = m.clone();
    let value = tampered["runs"]["idpd-hc"]["rms_error_rad"][5]
        .as_f64()
        .unwrap();
    tampered["runs"]["idpd-hc"]["rms_error_rad"][5] = Value::from(value * 1.001);
    let tampered_path = dir.join("tampered.json");
    std::fs::write(&tampered_path, tampered.to_string()).unwrap();
    let check = millsim(&["check", "--baseline", tampered_path.to_str().unwrap()]);
    assert!(!check.status.success());
    assert!(
        text(&check).contains("idpd-hc.rms_error_rad[5]"),
        "{}",
        text(&check)
    );
    // A baseline that compares nothing, or fewer joints than the rerun, never passes.
    let mut empty = m.clone();
    empty["runs"] = serde_json::json!({});
    let mut short = m.clone();
    short["runs"]["idpd"]["max_error_rad"] = serde_json::json!([1e-6, 1e-6]);
    for (name, baseline, expected) in [
        ("empty.json", empty, "the baseline holds no run"),
        ("short.json", short, "idpd.max_error_rad (entries)"),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, baseline.to_string()).unwrap();
        let check = millsim(&["check", "--baseline", path.to_str().unwrap()]);
        assert_eq!(check.status.code(), Some(1), "{name}: {}", text(&check));
        assert!(text(&check).contains(expected), "{name}: {}", text(&check));
        assert!(!text(&check).contains("PASS"), "{name}: {}", text(&check));
    }
    // The rerun's scratch directory goes, also when the command fails.
    let pid_dirs: Vec<String> = std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("millsim-check-"))
        .collect();
    let ours: Vec<&String> = pid_dirs
        .iter()
        .filter(|n| {
            let pid = n.trim_start_matches("millsim-check-");
            // Only those of finished processes: another test's check may be running.
            // SAFETY: kill(2) with signal 0 only asks whether the process exists.
            pid.parse::<i32>()
                .is_ok_and(|p| unsafe { libc::kill(p, 0) } != 0)
        })
        .collect();
    assert!(ours.is_empty(), "left behind: {ours:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `check` interrupted during its rerun says so (exit 130) rather than reporting drift.
#[test]
fn an_interrupted_check_says_so() {
    let dir = scratch("lockstep", "check-interrupt");
    let out = dir.join("base");
    let run = millsim(&["run", "--duration", "0.2", "--out", out.to_str().unwrap()]);
    assert!(run.status.success(), "{}", text(&run));
    let mut long = metrics(&out);
    long["scenario"]["timing"]["duration_s"] = Value::from(600.0);
    let baseline = dir.join("long.json");
    std::fs::write(&baseline, long.to_string()).unwrap();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_millsim"))
        .args(["check", "--baseline", baseline.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Past the set-up, inside the rerun's 6 million steps (minutes of work).
    std::thread::sleep(std::time::Duration::from_secs(3));
    let pid = child.id();
    // SAFETY: kill(2) on our own unreaped child.
    assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGINT) }, 0);
    let done = child.wait_with_output().unwrap();
    let said = text(&done);
    assert_eq!(done.status.code(), Some(130), "{said}");
    assert!(
        said.contains("check interrupted during the rerun"),
        "{said}"
    );
    assert!(!said.contains("drifted"), "{said}");
    let scratch_dir = std::env::temp_dir().join(format!("millsim-check-{pid}"));
    assert!(
        !scratch_dir.exists(),
        "{} left behind",
        scratch_dir.display()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn idpd_with_the_true_coefficients_tracks_to_discretisation_error() {
    // With the plant's own coefficients IDPD's model is exact: what remains is the Euler
    // step's and the path table's discretisation, ~1e-9 rad here (0.1 ms step, 200 IK nodes
    // per second). 1e-7 rad is two orders above that and three below IDPD's error with the
    // wrong coefficients (~1e-4 rad on joints 4-6).
    let dir = scratch("lockstep", "matched");
    let run = millsim(&[
        "run",
        "--controller",
        "idpd",
        "--controller-case",
        "1",
        "--duration",
        "0.3",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let m = metrics(&dir);
    for (joint, rms) in joint_array(&m["runs"]["idpd"], "rms_error_rad")
        .iter()
        .enumerate()
    {
        assert!(*rms < 1e-7, "joint {}: {rms:e}", joint + 1);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_diverging_run_stops_with_a_message_and_writes_no_metrics() {
    let dir = scratch("lockstep", "diverge");
    let (run, out) = diverging_run(&dir);
    let message = text(&run);
    assert!(!run.status.success(), "{message}");
    assert!(message.contains("diverged at step"), "{message}");
    assert!(!message.contains("panicked"), "{message}");
    assert!(
        !out.join("metrics.json").exists(),
        "no metrics from a diverged run"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_scenario_values_are_refused_by_name() {
    let dir = scratch("lockstep", "bad");
    for (from, to, key) in [
        ("plant_dt_s = 1e-4", "plant_dt_s = nan", "timing.plant_dt_s"),
        ("duration_s = 5.0", "duration_s = -1.0", "timing.duration_s"),
        (
            "kd_per_s = [300.0,",
            "kd_per_s = [-300.0,",
            "controller.kd_per_s",
        ),
        (
            "control_period_steps = 1",
            "control_period_steps = 0",
            "timing.control_period_steps",
        ),
    ] {
        let scenario = scenario_with(&dir, from, to);
        let run = millsim(&[
            "run",
            "--scenario",
            scenario.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ]);
        let message = text(&run);
        assert!(!run.status.success(), "{to}: {message}");
        assert!(message.contains(key), "{to}: {message}");
    }
    // A flag is validated like the file; a negative one reaches that check too (it is a
    // value, not an unknown option).
    for (flag, value, key) in [
        ("--duration", "0", "timing.duration_s"),
        ("--plant-dt", "-1e-4", "timing.plant_dt_s"),
        ("--transient", "-0.5", "timing.transient_s"),
    ] {
        let run = millsim(&[
            "run",
            flag,
            value,
            "--out",
            dir.join("out").to_str().unwrap(),
        ]);
        let message = text(&run);
        assert_eq!(run.status.code(), Some(1), "{flag} {value}: {message}");
        assert!(message.contains(key), "{flag} {value}: {message}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

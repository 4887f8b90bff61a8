//! `millsim crosscheck` against real MuJoCo (and Pinocchio, installed by
//! `python/setup.sh --test`): the Table 1 robot and two third-party URDFs of different
//! structure agree to 1e-12 relative in every row, and the check does fail when the plant
//! differs from our model by a part in a million.
//!
//! Why 1e-12: two double-precision dynamics codes on these arms agree to ~1e-15..2e-13
//! relative (cancellation in psi = bias - G costs the most: 6e-14 on Table 1, 2e-13 on the
//! Panda); the samples are seeded, so the figures are the same on every run, and 1e-12 still
//! leaves 5x while any modelling difference (a unit, a sign, a frame) is O(1e-6) or larger.
//! The command's own pass/fail uses its `--tolerance`, 1e-10 by default, for arms of the
//! user's that may be worse conditioned.

use millsim::crosscheck::reference::{MujocoReference, Reference};
use millsim::crosscheck::{run, sampling};
use millsim::emit::{self, EmitOptions};
use millsim::model::robot_file;
use millsim::plant::{venv_path, MujocoPlant};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("millsim-test-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `millsim crosscheck ARGS --json OUT` and returns the parsed report.
fn crosscheck(args: &[&str], name: &str) -> Value {
    let json = scratch(name).join("report.json");
    let output = Command::new(env!("CARGO_BIN_EXE_millsim"))
        .arg("crosscheck")
        .args(args)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "crosscheck failed:\n{stdout}\n{stderr}"
    );
    let report: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    std::fs::remove_dir_all(json.parent().unwrap()).unwrap();
    report
}

fn assert_all_rows_agree(report: &Value, samples: u64) {
    assert_eq!(report["pass"], Value::Bool(true));
    assert_eq!(report["samples"].as_u64(), Some(samples));
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 11, "every quantity has a row");
    for row in rows {
        let rel = row["max_rel_error"].as_f64().unwrap();
        assert!(rel <= 1e-12, "{}: {rel:e}", row["quantity"]);
        assert!(row["samples"].as_u64().unwrap() >= samples);
        let references: Vec<&str> = row["references"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["reference"].as_str().unwrap())
            .collect();
        // The test environment has Pinocchio: it must be the third column.
        assert_eq!(references, ["mujoco", "pinocchio"], "{}", row["quantity"]);
    }
}

fn robot_data(relative: &str) -> PathBuf {
    let root = venv_path()
        .join("lib/python3.11/site-packages/cmeel.prefix/share/example-robot-data/robots");
    let path = root.join(relative);
    assert!(
        path.exists(),
        "{} missing: run python/setup.sh --test",
        path.display()
    );
    path
}

#[test]
fn table1_robot_agrees_with_mujoco_and_pinocchio() {
    let report = crosscheck(&["--samples", "200", "--seed", "7"], "table1");
    assert_eq!(report["robot"], "table1_milling_robot");
    assert_all_rows_agree(&report, 200);
    assert_eq!(report["bodies_compared"].as_array().unwrap().len(), 6);
}

#[test]
fn ur5_urdf_agrees() {
    // A 6-DOF arm with offset shoulder and wrist, limited joints, fixed flange links.
    let urdf = robot_data("ur_description/urdf/ur5_robot.urdf");
    let report = crosscheck(
        &["--urdf", urdf.to_str().unwrap(), "--samples", "100"],
        "ur5",
    );
    assert_all_rows_agree(&report, 100);
}

#[test]
fn panda_urdf_agrees() {
    // A 7-DOF arm plus two prismatic fingers: a branched tree with mesh references that do
    // not resolve here.
    let urdf = robot_data("panda_description/urdf/panda.urdf");
    let report = crosscheck(
        &[
            "--urdf",
            urdf.to_str().unwrap(),
            "--tool",
            "panda_hand_tcp",
            "--samples",
            "100",
        ],
        "panda",
    );
    assert_all_rows_agree(&report, 100);
}

#[test]
fn a_part_per_million_mass_error_fails_the_check() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/table1_robot.toml");
    let file = robot_file::load(&path).unwrap();
    let scene = emit::scene_from_file(&file, "table1_robot.toml").unwrap();
    let emitted = emit::emit(&file.robot, &scene, &EmitOptions::default(), "t").unwrap();
    // The plant's link 3 is 356.302 kg * (1 + 1e-6).
    let original = "mass=\"356.302\"";
    assert_eq!(emitted.mjcf.matches(original).count(), 1);
    let perturbed = emitted.mjcf.replace(original, "mass=\"356.302356302\"");
    let dir = scratch("perturbed");
    let mjcf = dir.join("perturbed.xml");
    std::fs::write(&mjcf, perturbed).unwrap();
    let plant = MujocoPlant::load_mjcf(&mjcf).unwrap();
    let mujoco = MujocoReference::new(&file.robot, plant, Some(emit::TOOL_TIP)).unwrap();
    let mut references: Vec<Box<dyn Reference>> = vec![Box::new(mujoco)];
    let samples = sampling::samples(&file.robot, 20, 3);
    let report = run(&file.robot, &mut references, &samples, 3, 1e-10).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(!report.pass);
    let row = |name: &str| report.rows.iter().find(|r| r.quantity == name).unwrap();
    for quantity in ["mass_matrix", "gravity", "inverse_dynamics"] {
        assert!(!row(quantity).pass, "{quantity} must detect the mass error");
        assert!(
            row(quantity).max_rel_error > 1e-8,
            "{quantity}: {:e}",
            row(quantity).max_rel_error
        );
    }
    // Kinematics do not depend on mass and still agree.
    assert!(row("tool_position").pass && row("tool_jacobian").pass);
}

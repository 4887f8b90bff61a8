//! A user's arm in the closed loop: a URDF (UR10 of example-robot-data) and a xacro file
//! (tests/fixtures/xacro: a top file including its macro through `$(find PKG)`, with an
//! argument) run the paper's scenario on the MuJoCo plant that MuJoCo's own URDF parser
//! builds, the workpiece placed for the arm; and the arms the loop cannot take are refused in
//! one line.
//!
//! The cross-check inside every run: IDPD-HC reconstructs the load the plant applied from
//! U - (M q'' + psi + G) of our import of the file, so its reconstruction error compares our
//! URDF import with MuJoCo's (two double-precision codes on the same file: ~1e-12 relative;
//! the bound 1e-10 leaves two orders for the conditioning of M, and a wrong mass, frame or
//! axis in either import gives O(1e-2) and more).

mod common;

use common::{millsim, scratch, text};
use millsim::plant::venv_path;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Bound of the reconstruction self-check across the two imports (see the module docs).
const IMPORTS_AGREE: f64 = 1e-10;

fn ur10() -> PathBuf {
    let path = venv_path().join(
        "lib/python3.11/site-packages/cmeel.prefix/share/example-robot-data/robots/\
         ur_description/urdf/ur10_robot.urdf",
    );
    assert!(
        path.exists(),
        "{} missing: run python/setup.sh --test",
        path.display()
    );
    path
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn demo_xacro() -> PathBuf {
    fixtures().join("xacro/demo_arm_description/urdf/demo_arm.urdf.xacro")
}

fn metrics(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap()
}

fn rms(run: &Value, key: &str) -> f64 {
    run[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} in {run}"))
}

#[test]
fn a_ur10_urdf_mills_in_the_closed_loop_on_mujocos_own_import() {
    let out = scratch("urdf-loop", "ur10");
    let urdf = ur10();
    let run = millsim(&[
        "compare",
        "--robot",
        urdf.to_str().unwrap(),
        "--tool-link",
        "tool0",
        "--duration",
        "0.3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let said = text(&run);
    assert!(run.status.success(), "{said}");
    // The placement is printed as lines to paste, and recorded in the scenario as run.
    assert!(said.contains("workpiece placed for this arm"), "{said}");
    assert!(said.contains("top_face_center_mm = ["), "{said}");
    let m = metrics(&out);
    let placed = &m["scenario"]["workpiece"]["top_face_center_mm"];
    assert_eq!(placed.as_array().map(Vec::len), Some(3), "{m}");
    assert_eq!(m["scenario"]["robot"]["tool_link"], "tool0");

    let idpd = &m["runs"]["idpd"];
    let hc = &m["runs"]["idpd-hc"];
    for run in [idpd, hc] {
        assert_eq!(run["outcome"], "completed", "{run}");
        // The URDF's effort limits are read and the torques counted against them.
        let effort = &run["effort_limits"];
        let limits: Vec<f64> = effort["limit_nm"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(limits, [330.0, 330.0, 150.0, 54.0, 54.0, 54.0], "{effort}");
        assert!(effort["worst_ratio"].as_f64().unwrap() > 0.0, "{effort}");
    }
    let reconstruction = rms(hc, "reconstruction_rel_error_max");
    assert!(reconstruction < IMPORTS_AGREE, "{reconstruction:e}");
    // The paper's comparison on this arm: IDPD-HC follows the tool path far closer.
    assert!(
        rms(hc, "tool_position_rms_mm") < 0.1 * rms(idpd, "tool_position_rms_mm"),
        "{m}"
    );
    // MuJoCo's rendering of the plant it compiled: the tool site and a motor per joint.
    let plant = std::fs::read_to_string(out.join("ur10_plant.xml")).unwrap();
    assert!(plant.contains("name=\"tool_tip\""), "{plant}");
    assert_eq!(
        plant.matches("<motor").count() + plant.matches("<general").count(),
        6
    );
    assert!(out.join("fig7_joint_errors.png").exists());
}

/// The demo xacro scenario (package path and argument given) with `extra` lines appended.
fn demo_scenario(dir: &Path, extra: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let base = std::fs::read_to_string(root.join("models/paper_scenario.toml")).unwrap();
    let text = base.replace(
        "model = \"table1_robot.toml\"",
        &format!(
            "model = \"{}\"",
            root.join("models/table1_robot.toml").display()
        ),
    ) + &format!(
        "\n[robot]\nfile = \"{}\"\ntool_link = \"arm_tool0\"\npackage_path = [\"{}\"]\n\
         xacro_args = {{ prefix = \"arm_\" }}\n{extra}",
        demo_xacro().display(),
        fixtures().join("xacro").display()
    );
    let path = dir.join("scenario.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_xacro_arm_expands_with_its_package_path_and_args_and_its_motors_can_saturate() {
    let dir = scratch("urdf-loop", "xacro");
    let scenario = demo_scenario(&dir, "");
    let run_with = |limits: &str, out: &Path| {
        millsim(&[
            "run",
            "--scenario",
            scenario.to_str().unwrap(),
            "--duration",
            "0.2",
            "--no-log",
            "--set",
            &format!("plant.torque_limits={limits}"),
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let free = dir.join("free");
    let run = run_with("none", &free);
    assert!(run.status.success(), "{}", text(&run));
    // The expansion is kept beside the outputs; the argument renamed every joint.
    let expanded = std::fs::read_to_string(free.join("demo_arm.urdf")).unwrap();
    assert!(expanded.contains("name=\"arm_joint_6\""), "{expanded}");
    let m = metrics(&free);
    let hc = &m["runs"]["idpd-hc"];
    assert!(
        rms(hc, "reconstruction_rel_error_max") < IMPORTS_AGREE,
        "{hc}"
    );
    let over: u64 = hc["effort_limits"]["steps_over"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .sum();
    // The 2 mrad start offsets against kp = 22500 ask more than 3000 N*m of the shoulder at
    // first: the counts see it.
    assert!(over > 0, "{hc}");

    // With plant.torque_limits = "urdf" the motors saturate there: the plant then applies
    // less than U, and the reconstruction (which assumes U was applied) no longer closes.
    let saturated = dir.join("saturated");
    let run = run_with("urdf", &saturated);
    assert!(run.status.success(), "{}", text(&run));
    let m = metrics(&saturated);
    let error = rms(&m["runs"]["idpd-hc"], "reconstruction_rel_error_max");
    assert!(
        error > 1e-3,
        "saturation did not reach the plant: {error:e}"
    );
}

#[test]
fn arms_the_loop_cannot_take_are_refused_in_one_line() {
    let dir = scratch("urdf-loop", "refused");
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    let xacro = demo_xacro();
    let xacro = xacro.to_str().unwrap();
    let three = fixtures().join("three_joint_arm.urdf");
    let tree = fixtures().join("twin_tree.urdf");
    let package = format!(
        "robot.package_path=[\"{}\"]",
        fixtures().join("xacro").display()
    );
    let cases: Vec<(&str, Vec<&str>, &str)> = vec![
        (
            "missing file",
            vec!["--robot", "/nonexistent/arm.urdf"],
            "cannot read model file /nonexistent/arm.urdf",
        ),
        (
            "a robot file as the arm",
            vec!["--robot", "models/table1_robot.toml"],
            "must be a URDF (.urdf) or xacro",
        ),
        (
            "three joints",
            vec!["--robot", three.to_str().unwrap()],
            "3 moving joints (j1, j2, j3): the closed loop needs a 6-axis arm",
        ),
        (
            "a tree",
            vec!["--robot", tree.to_str().unwrap()],
            "4 moving joints",
        ),
        (
            "xacro without its package",
            vec!["--robot", xacro],
            "package 'demo_arm_description' of $(find demo_arm_description) is in none of",
        ),
        (
            "no such tool link",
            vec![
                "--robot",
                xacro,
                "--set",
                &package,
                "--tool-link",
                "flange9",
            ],
            "tool link 'flange9' is not a link of this URDF",
        ),
        (
            "a tool link inside the arm",
            vec!["--robot", xacro, "--set", &package, "--tool-link", "link_3"],
            "does not pass joints joint_4, joint_5, joint_6",
        ),
        (
            "an unreachable placement",
            vec![
                "--robot",
                xacro,
                "--set",
                &package,
                "--set",
                "workpiece.top_face_center_mm=[5000,0,0]",
            ],
            "no joint configuration inside the joint limits reaches the path's first point",
        ),
        (
            "mismatch keys with a URDF arm",
            vec!["--robot", xacro, "--set", "plant.mass_scale=1.1"],
            "apply to the robot file's arm only",
        ),
        (
            "a two-number tip",
            vec!["--robot", xacro, "--set", "robot.tool_tip_mm=[1,2]"],
            "`robot.tool_tip_mm` = [1.0, 2.0]: needs three finite numbers",
        ),
        (
            "torque limits of the DH arm",
            vec!["--set", "plant.torque_limits=urdf"],
            "needs a URDF robot",
        ),
        (
            "an unknown torque-limit mode",
            vec!["--robot", xacro, "--set", "plant.torque_limits=soft"],
            "must be \"urdf\"",
        ),
    ];
    for (what, args, expected) in cases {
        let mut all = vec!["run", "--duration", "0.2", "--no-log", "--out", out];
        all.extend(args);
        let run = millsim(&all);
        let stderr = String::from_utf8_lossy(&run.stderr).to_string();
        assert_eq!(run.status.code(), Some(1), "{what}: {}", text(&run));
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{what}: {stderr}");
        assert!(lines[0].starts_with("error: "), "{what}: {stderr}");
        assert!(lines[0].contains(expected), "{what}: {stderr}");
        assert!(!stderr.contains("Traceback"), "{what}: {stderr}");
    }
}

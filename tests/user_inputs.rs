//! A user's own robot and part program in the closed loop.
//!
//! Arms: a URDF (UR10 of example-robot-data) and a xacro file (tests/fixtures/xacro: a top
//! file including its macro through `$(find PKG)`, with an argument) run the paper's scenario
//! on the MuJoCo plant that MuJoCo's own URDF parser builds, the workpiece placed for the
//! arm; the arms the loop cannot take are refused in one line.
//!
//! Programs: a G-code program (tests/fixtures/gcode/pocket.nc: lines, arcs both ways in I J
//! and R form, a rapid, a plunge, comments) is planned on its geometry at its feeds and
//! milled in the closed loop with a per-line table; malformed programs are refused in one
//! line naming file, line and column.
//!
//! The cross-check inside every run: IDPD-HC reconstructs the load the plant applied from
//! U - (M q'' + psi + G) of our import of the file, so its reconstruction error compares our
//! URDF import with MuJoCo's (two double-precision codes on the same file: ~1e-12 relative;
//! the bound 1e-10 leaves two orders for the conditioning of M, and a wrong mass, frame or
//! axis in either import gives O(1e-2) and more).

use crate::common::{millsim, scratch, text};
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
    // UR10 with one joint's limits swapped, and with a NaN in one joint's origin.
    let ur10_text = std::fs::read_to_string(ur10()).unwrap();
    let swapped = dir.join("ur10_swapped_limits.urdf");
    let limit = "lower=\"-6.28318530718\" upper=\"6.28318530718\"";
    assert!(ur10_text.contains(limit), "the fixture changed");
    std::fs::write(
        &swapped,
        ur10_text.replacen(limit, "lower=\"1\" upper=\"-1\"", 1),
    )
    .unwrap();
    let nan_origin = dir.join("ur10_nan_origin.urdf");
    let origin = "xyz=\"0.0 0.0 0.1273\"";
    assert!(ur10_text.contains(origin), "the fixture changed");
    std::fs::write(
        &nan_origin,
        ur10_text.replacen(origin, "xyz=\"nan 0.0 0.1273\"", 1),
    )
    .unwrap();
    let tree = fixtures().join("twin_tree.urdf");
    let package = format!(
        "robot.package_path=[\"{}\"]",
        fixtures().join("xacro").display()
    );
    let cases: Vec<(&str, Vec<&str>, &str)> = vec![
        (
            "missing file",
            vec!["--robot", "/nonexistent/arm.urdf"],
            "cannot read arm file (robot.file, --robot) /nonexistent/arm.urdf",
        ),
        (
            "a robot file as the arm",
            vec!["--robot", "models/table1_robot.toml"],
            "must be a URDF (.urdf, .xml) or xacro",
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
            "a package path that is not there",
            vec![
                "--robot",
                xacro,
                "--set",
                "robot.package_path=[\"/nonexistent/packages\"]",
            ],
            "robot.package_path: /nonexistent/packages is not a directory",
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
            "limits lower above upper",
            vec!["--robot", swapped.to_str().unwrap()],
            "<limit lower=\"1\" upper=\"-1\">: lower must not exceed upper",
        ),
        (
            "a NaN joint origin",
            vec!["--robot", nan_origin.to_str().unwrap()],
            "<origin xyz=\"NaN 0 0.1273\" rpy=\"0 0 0\"> is not finite",
        ),
        (
            "a depth of cut past the flutes",
            vec!["--set", "process.axial_depth_mm=1000"],
            "`process.axial_depth_mm` = 1000: deeper than the flutes (tool.flute_length_mm = 22)",
        ),
        (
            "a spindle the plant step cannot follow",
            vec!["--set", "process.spindle_rpm=1e6"],
            "more than a quarter of the tooth pitch (22.5 degrees for 4 teeth)",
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
        assert_refused(what, &all, expected);
    }
}

/// The command ends with exit code 1 and one line `error: ...` holding `expected`, with no
/// panic or Python traceback.
fn assert_refused(what: &str, args: &[&str], expected: &str) {
    let run = millsim(args);
    let stderr = String::from_utf8_lossy(&run.stderr).to_string();
    assert_eq!(run.status.code(), Some(1), "{what}: {}", text(&run));
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{what}: {stderr}");
    assert!(lines[0].starts_with("error: "), "{what}: {stderr}");
    assert!(lines[0].contains(expected), "{what}: {stderr}");
    assert!(!stderr.contains("Traceback"), "{what}: {stderr}");
}

/// `compare --path PROGRAM --duration SECONDS --out OUT` (IDPD and IDPD-HC on the Table 1
/// robot), which must succeed; its metrics.
fn compare_along(program: &Path, seconds: &str, out: &Path) -> Value {
    let run = millsim(&[
        "compare",
        "--path",
        program.to_str().unwrap(),
        "--duration",
        seconds,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    metrics(out)
}

fn pocket() -> PathBuf {
    fixtures().join("gcode/pocket.nc")
}

/// The rows of `path --csv`: t (s), x, y, z (mm), line.
fn planned_rows(csv: &Path) -> Vec<(f64, [f64; 3], u32)> {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t_s,x_mm,y_mm,z_mm,line"));
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let f = |i: usize| v[i].parse::<f64>().unwrap();
            (f(0), [f(1), f(2), f(3)], v[4].parse().unwrap())
        })
        .collect()
}

#[test]
fn a_gcode_program_is_planned_on_its_geometry_and_milled_with_a_table_per_line() {
    let dir = scratch("user-inputs", "gcode");
    let csv = dir.join("planned.csv");
    let planned = millsim(&[
        "path",
        "--path",
        pocket().to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--samples-per-second",
        "1000",
    ]);
    assert!(planned.status.success(), "{}", text(&planned));
    let rows = planned_rows(&csv);
    // Arc points at their radius from the programmed centre. The CSV has 1e-6 mm
    // resolution; the geometry itself is ~1e-12 m: 1 um is the acceptance figure, 1e-5 mm
    // leaves the print's rounding room and catches any real deviation.
    let arcs: [(u32, [f64; 2], f64); 4] = [
        (50, [10.0, -10.0], 10.0),
        (70, [10.0, 10.0], 10.0),
        (90, [-30.0, 20.0], 10.0),
        (100, [-30.0, 0.0], 10.0),
    ];
    for (line, centre, radius) in arcs {
        let on: Vec<_> = rows.iter().filter(|r| r.2 == line).collect();
        assert!(on.len() > 100, "line {line}: {} rows", on.len());
        for (t, p, _) in on {
            let r = ((p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2)).sqrt();
            assert!(
                (r - radius).abs() < 1e-5,
                "line {line} at t = {t}: r = {r} mm"
            );
            assert!(
                (p[2] + 3.0).abs() < 1e-6,
                "line {line} at t = {t}: z = {} mm",
                p[2]
            );
        }
    }
    // The feed on the straight moves away from their ends (the jerk-limited ramps take
    // F / a + a / j = 10 ms + 40 ms at 20 mm/s, 2 m/s^2, 50 m/s^3): 1200 mm/min = 20 mm/s
    // within 1% (the acceptance figure; the planner holds it exactly).
    for (line, feed) in [(40, 20.0), (60, 20.0), (80, 20.0), (30, 5.0)] {
        let on: Vec<_> = rows.iter().filter(|r| r.2 == line).collect();
        let (t0, t1) = (on[0].0, on[on.len() - 1].0);
        let middle: Vec<_> = on
            .windows(2)
            .filter(|w| w[0].0 > t0 + 0.1 && w[1].0 < t1 - 0.1)
            .collect();
        assert!(middle.len() > 100, "line {line}");
        for w in middle {
            let d: f64 = (0..3)
                .map(|k| (w[1].1[k] - w[0].1[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            let speed = d / (w[1].0 - w[0].0);
            assert!(
                (speed / feed - 1.0).abs() < 0.01,
                "line {line}: {speed} mm/s"
            );
        }
    }

    // The closed loop follows it: IDPD-HC on the Table 1 robot, the program's S.
    let out = dir.join("run");
    let m = compare_along(&pocket(), "8.8", &out);
    let hc = &m["runs"]["idpd-hc"];
    let idpd = &m["runs"]["idpd"];
    let lines: Vec<u64> = hc["path_lines"]
        .as_array()
        .unwrap_or_else(|| panic!("no path_lines: {hc}"))
        .iter()
        .map(|l| l["line"].as_u64().unwrap())
        .collect();
    assert_eq!(lines, [30, 40, 50, 60, 70, 80, 90, 100, 110], "{hc}");
    for (k, line) in hc["path_lines"].as_array().unwrap().iter().enumerate() {
        let reference = &idpd["path_lines"][k];
        assert_eq!(line["line"], reference["line"]);
        // The cutting lines: IDPD-HC within 20 um of the path everywhere, and closer than
        // IDPD (whose empirical load is off by the case 1 / case 2 difference).
        if (40..=100).contains(&line["line"].as_u64().unwrap()) {
            let max = line["tool_position_max_mm"].as_f64().unwrap();
            assert!(max < 0.02, "{line}");
            assert!(
                line["tool_position_rms_mm"].as_f64().unwrap()
                    < 0.1 * reference["tool_position_rms_mm"].as_f64().unwrap(),
                "{line} against {reference}"
            );
        }
    }
    // The tool cut (the estimate's error is the change of the load over a step, not zero).
    assert!(rms(hc, "wrench_force_error_rms_n") > 1.0, "{hc}");
    // The log's /step carries the program line, in the program's order, and the plant's
    // cutting load is zero where the tool does not cut: the plunge (30) and the rapid (110).
    let mut logged: Vec<u32> = Vec::new();
    let mut load_off_cut = 0.0f64;
    millsim::log::stream::stream_log(&out.join("idpd-hc.mcap"), |_, step| {
        let line = step.program_line.unwrap_or(0);
        if logged.last() != Some(&line) {
            logged.push(line);
        }
        if line == 30 || line == 110 {
            let load = step
                .cutting
                .as_ref()
                .map_or(0.0, |c| c.load.iter().fold(0.0f64, |m, v| m.max(v.abs())));
            load_off_cut = load_off_cut.max(load);
        }
        Ok(())
    })
    .unwrap();
    assert_eq!(logged, [30, 40, 50, 60, 70, 80, 90, 100, 110]);
    assert_eq!(load_off_cut, 0.0);
    // `report` recomputes the per-line table from the log alone, bit for bit.
    let json = dir.join("report.json");
    let report = millsim(&[
        "report",
        out.join("idpd-hc.mcap").to_str().unwrap(),
        "--no-plot",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(report.status.success(), "{}", text(&report));
    let from_log: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(
        from_log["runs"]["idpd-hc"]["path_lines"], hc["path_lines"],
        "{from_log}"
    );
}

#[test]
fn malformed_programs_are_refused_in_one_line_naming_file_line_and_column() {
    let dir = scratch("user-inputs", "bad-gcode");
    let cases: [(&str, &str, &str); 14] = [
        ("unknown word", "G0 X0 Y0 Z5\nE5\n", ":2:1"),
        ("feed move without feed", "G0 X0 Y0 Z5\nG1 X10\n", ":2:"),
        ("zero feed", "G0 X0 Y0 Z5\nG1 X10 F0\n", ":2:"),
        (
            "arc end off its circle",
            "G0 X0 Y0 Z5\nG2 X10 Y0 I3 J0 F100\n",
            ":2:",
        ),
        (
            "R smaller than half the chord",
            "G0 X0 Y0 Z5\nG2 X10 Y0 R2 F100\n",
            ":2:",
        ),
        (
            "K in the XY plane",
            "G0 X0 Y0 Z5\nG2 X10 Y0 I5 K1 F100\n",
            ":2:",
        ),
        (
            "R and I J together",
            "G0 X0 Y0 Z5\nG2 X10 Y0 I5 R5 F100\n",
            ":2:",
        ),
        (
            "cutter compensation",
            "G0 X0 Y0 Z5\nG41 D1 G1 X10 F100\n",
            ":2:",
        ),
        (
            "canned cycle",
            "G0 X0 Y0 Z5\nG81 X10 Y0 Z-3 R1 F100\n",
            ":2:",
        ),
        ("unclosed comment", "G0 X0 Y0 Z5\n(a comment\n", ":2:"),
        ("malformed number", "G0 X0 Y0 Z5\nG1 X1.2.3 F100\n", ":2:"),
        ("no start point", "G1 X10 F100\n", ":1:"),
        // The cutting model turns clockwise; a feed at S0 would cut standing still.
        ("reversed spindle", "G0 X0 Y0 Z5 S1000 M4\n", ":1:19"),
        (
            "stopped spindle",
            "G0 X0 Y0 Z5 S0 M3\nG1 X10 F100\n",
            ":2:1",
        ),
    ];
    for (what, program, at) in cases {
        let file = dir.join(format!("{}.nc", what.replace(' ', "_")));
        std::fs::write(&file, program).unwrap();
        let name = file.to_str().unwrap();
        let expected = format!("{name}{at}");
        assert_refused(what, &["path", "--path", name], &expected);
        // The closed loop refuses it the same way, before anything runs.
        let out = dir.join("out");
        assert_refused(
            what,
            &[
                "run",
                "--path",
                name,
                "--no-log",
                "--out",
                out.to_str().unwrap(),
            ],
            &expected,
        );
    }
    // A program whose feed moves ask for two spindle speeds.
    let file = dir.join("two_speeds.nc");
    std::fs::write(&file, "G0 X0 Y0 Z5 S1000 M3\nG1 X10 F100\nS2000 G1 X20\n").unwrap();
    let out = dir.join("out");
    assert_refused(
        "two spindle speeds",
        &[
            "run",
            "--path",
            file.to_str().unwrap(),
            "--no-log",
            "--out",
            out.to_str().unwrap(),
        ],
        "the feed moves ask for 2 spindle speeds (S 1000, 2000)",
    );
}

#[test]
fn a_table_of_tool_poses_is_followed_in_the_closed_loop_and_bad_tables_are_refused() {
    let dir = scratch("user-inputs", "poses");
    let poses = fixtures().join("gcode/circle_poses.csv");
    let out = dir.join("run");
    let m = compare_along(&poses, "3", &out);
    let (hc, idpd) = (&m["runs"]["idpd-hc"], &m["runs"]["idpd"]);
    // One entry per data row reached; the tool cut (the load changed between steps).
    assert!(hc["path_lines"].as_array().unwrap().len() > 40, "{hc}");
    assert!(rms(hc, "wrench_force_error_rms_n") > 1.0, "{hc}");
    assert!(
        rms(hc, "tool_position_rms_mm") < 0.1 * rms(idpd, "tool_position_rms_mm"),
        "{m}"
    );
    let bad: [(&str, &str, &str); 3] = [
        (
            "tilted axis",
            "t,x,y,z,i,j,k\n0,0,0,0,0,0,1\n1,1,0,0,0.1,0,0.995\n",
            "data row 2: the tool axis",
        ),
        ("times not increasing", "t,x,y,z\n0,0,0,0\n0,1,0,0\n", ":3:"),
        ("not a number", "t,x,y,z\n0,0,0,0\n1,one,0,0\n", ":3:"),
    ];
    for (what, table, expected) in bad {
        let file = dir.join(format!("{}.csv", what.replace(' ', "_")));
        std::fs::write(&file, table).unwrap();
        assert_refused(
            what,
            &[
                "run",
                "--path",
                file.to_str().unwrap(),
                "--no-log",
                "--out",
                out.to_str().unwrap(),
            ],
            expected,
        );
    }
}

#[test]
fn study_and_sweep_take_the_arm_too() {
    let dir = scratch("user-inputs", "study-sweep");
    let urdf = ur10();
    let ur5 = urdf.with_file_name("ur5_robot.urdf");
    // study --robot: every condition of a study directory on the arm.
    let study = dir.join("study");
    std::fs::create_dir_all(&study).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for condition in ["01_ideal", "02_encoder_joint_side"] {
        let text = std::fs::read_to_string(
            root.join(format!("models/studies/robustness/{condition}.toml")),
        )
        .unwrap();
        let text: String = text
            .lines()
            .map(|l| {
                if l.starts_with("model = ") {
                    format!(
                        "model = \"{}\"",
                        root.join("models/table1_robot.toml").display()
                    )
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        std::fs::write(study.join(format!("{condition}.toml")), text).unwrap();
    }
    let out = dir.join("study-out");
    let run = millsim(&[
        "study",
        study.to_str().unwrap(),
        "--robot",
        urdf.to_str().unwrap(),
        "--tool-link",
        "tool0",
        "--duration",
        "0.2",
        "--controllers",
        "idpd-hc",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let table = std::fs::read_to_string(out.join("study.json")).unwrap();
    assert!(table.contains("encoder-joint"), "{table}");
    // A sweep over two arms: [set] gives the tool link before the grid gives the files.
    let spec = dir.join("arms.toml");
    std::fs::write(
        &spec,
        format!(
            "[sweep]\nname = \"arms\"\nscenario = \"{}\"\ncontrollers = [\"idpd-hc\"]\n\n\
             [set]\ntiming.duration_s = 0.2\nrobot.tool_link = \"tool0\"\n\n\
             [grid]\nrobot.file = [\"{}\", \"{}\"]\n",
            root.join("models/paper_scenario.toml").display(),
            urdf.display(),
            ur5.display()
        ),
    )
    .unwrap();
    let out = dir.join("sweep-out");
    let run = millsim(&[
        "sweep",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let rows = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let completed = rows.lines().filter(|l| l.contains(",completed,")).count();
    assert_eq!(completed, 2, "{rows}");
    assert!(
        rows.contains("ur5_robot.urdf") && rows.contains("ur10_robot.urdf"),
        "{rows}"
    );
}

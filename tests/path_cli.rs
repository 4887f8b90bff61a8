//! `millsim path` end to end: the report, the CSV, the plot files, and the refusals (a
//! workpiece out of reach, bad path parameters): non-zero exit, a message naming the key,
//! no panic.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_millsim");
const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("path_cli");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn path_command(args: &[&str]) -> Output {
    Command::new(BIN)
        .arg("path")
        .args(args)
        .output()
        .expect("run millsim")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A copy of the model file with the first line starting with `key =` in `[section]`
/// replaced, written to the scratch directory.
fn model_with(name: &str, section: &str, key: &str, line: &str) -> PathBuf {
    let path = scratch(name);
    std::fs::write(&path, common::model_with_line(section, key, line)).unwrap();
    path
}

#[test]
fn report_csv_and_plots() {
    let csv = scratch("path.csv");
    let png = scratch("path.png");
    let out = path_command(&[
        "--model",
        MODEL,
        "--samples-per-second",
        "20",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "stderr: {}", text(&out.stderr));
    let stdout = text(&out.stdout);
    for expected in [
        "Checks (all passed)",
        "reach",
        "convergence",
        "shoulder front, elbow up, wrist positive",
        "smallest singular value of the scaled Jacobian",
        "peak turn rate of the feed direction",
        "joint6",
        "length 571.",
        "duration 86.",
    ] {
        assert!(stdout.contains(expected), "no '{expected}' in:\n{stdout}");
    }

    let content = std::fs::read_to_string(&csv).unwrap();
    let mut lines = content.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 26);
    assert_eq!(header[0], "time_s");
    assert_eq!(header[7], "q1_rad");
    assert_eq!(header[25], "sigma_min");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    // 20 nodes per second over 86.27 s: ceil(86.27 * 20) intervals, plus the last node.
    let duration = rows.last().unwrap()[0];
    assert!((duration - 86.267).abs() < 1e-3, "{duration}");
    assert_eq!(rows.len(), (duration * 20.0).ceil() as usize + 1);
    assert!(rows.iter().all(|r| r.len() == 26));
    // The tip stays on the plane 3 mm below the top face (765 mm), to rounding.
    assert!(rows.iter().all(|r| (r[4] - 0.762).abs() < 1e-12));
    // The path starts 25 mm from the face centre on +x and ends 15 mm from it.
    let radius = |r: &Vec<f64>| ((r[2] - 1.2966).powi(2) + (r[3] + 0.136).powi(2)).sqrt();
    assert!((radius(&rows[0]) - 0.025).abs() < 1e-12);
    assert!((radius(rows.last().unwrap()) - 0.015).abs() < 1e-12);

    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG"), "not a PNG");

    let svg = scratch("path.svg");
    let out = path_command(&["--samples-per-second", "5", "--plot", svg.to_str().unwrap()]);
    assert!(out.status.success(), "stderr: {}", text(&out.stderr));
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    assert!(svg_text.contains("<svg") && svg_text.contains("q_d [deg]"));
}

#[test]
fn a_workpiece_five_metres_away_is_refused() {
    let model = model_with(
        "far.toml",
        "workpiece",
        "top_face_center_mm",
        "top_face_center_mm = [6296.6, -136.0, 765.0]",
    );
    let out = path_command(&["--model", model.to_str().unwrap()]);
    assert!(!out.status.success());
    let stderr = text(&out.stderr);
    assert!(stderr.contains("workpiece.top_face_center_mm"), "{stderr}");
    assert!(stderr.contains("beyond the arm's reach"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn bad_path_parameters_are_refused_by_key() {
    for (name, key, line, expected) in [
        (
            "nan_radius.toml",
            "start_radius_mm",
            "start_radius_mm = nan",
            "path.start_radius_mm",
        ),
        (
            "negative_ramp.toml",
            "ramp_down_s",
            "ramp_down_s = -1.0",
            "path.ramp_down_s",
        ),
        (
            "negative_margin.toml",
            "singular_value_margin",
            "singular_value_margin = -0.05",
            "path.singular_value_margin",
        ),
    ] {
        let model = model_with(name, "path", key, line);
        let out = path_command(&["--model", model.to_str().unwrap()]);
        assert!(!out.status.success(), "{line} accepted");
        let stderr = text(&out.stderr);
        assert!(
            stderr.contains(&format!("`{expected}`")),
            "{line}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

#[test]
fn a_tool_turning_with_the_feed_is_refused() {
    let model = model_with(
        "feed.toml",
        "path",
        "tool_heading",
        "tool_heading = \"feed\"",
    );
    let out = path_command(&["--model", model.to_str().unwrap()]);
    assert!(!out.status.success());
    let stderr = text(&out.stderr);
    assert!(stderr.contains("too close to a singularity"), "{stderr}");
    assert!(stderr.contains("path.singular_value_margin"), "{stderr}");
}

#[test]
fn unknown_plot_format_is_refused_before_work() {
    let out = path_command(&["--plot", "path.pdf"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains(".png or .svg"));
}

/// A path whose table would not fit in memory is refused before it is allocated (a pitch
/// of 1e-5 mm asked for 285 GB and aborted).
#[test]
fn a_path_too_long_to_tabulate_is_refused() {
    let model = model_with(
        "pitch.toml",
        "path",
        "start_angle_deg",
        "pitch_mm = 1e-5\nstart_angle_deg = 0.0",
    );
    let out = path_command(&["--model", model.to_str().unwrap()]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("more than the 10000000 a table may hold"),
        "{stderr}"
    );
    assert!(stderr.contains("a coarser path.pitch_mm"), "{stderr}");
    assert!(!stderr.contains("memory allocation"), "{stderr}");
}

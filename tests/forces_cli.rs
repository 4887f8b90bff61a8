//! `millsim forces` end to end: the CSV it writes, the plot files, and the refusal of bad
//! process parameters in the model file (non-zero exit, a message naming the key).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_millsim");
const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("forces_cli");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn forces(args: &[&str]) -> Output {
    Command::new(BIN)
        .arg("forces")
        .args(args)
        .output()
        .expect("run millsim")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn csv_has_the_columns_and_one_row_per_sample() {
    let csv = scratch("forces.csv");
    let out = forces(&[
        "--model",
        MODEL,
        "--revolutions",
        "2",
        "--samples-per-revolution",
        "360",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "stderr: {}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("closed form"), "{stdout}");

    let content = std::fs::read_to_string(&csv).unwrap();
    let mut lines = content.lines();
    assert_eq!(
        lines.next().unwrap(),
        "case,time_s,spindle_angle_rad,fx_n,fy_n,fz_n,mz_nm"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    // Both cases of Table 2, 2 revolutions of 360 samples each.
    assert_eq!(rows.len(), 2 * 2 * 360);
    assert!(rows.iter().all(|r| r.len() == 7));
    assert!(rows[..720].iter().all(|r| r[0] == 1.0));
    assert!(rows[720..].iter().all(|r| r[0] == 2.0));
    // Time step: one revolution (60 / 1946.15 rpm = 30.830 ms) over 360 samples. Printed
    // with full precision, so 1e-12 s covers the rounding of the product.
    let dt = 60.0 / (1000.0 * 61.14 / (std::f64::consts::PI * 10.0)) / 360.0;
    assert!((rows[1][1] - dt).abs() < 1e-12);
    assert!((rows[719][1] - 719.0 * dt).abs() < 1e-12);
    // The angle advances one degree per sample.
    assert!((rows[1][2] - rows[0][2] - 1f64.to_radians()).abs() < 1e-12);
    // Mz >= 0 everywhere (it opposes the rotation) and the tool is loaded somewhere.
    assert!(rows.iter().all(|r| r[6] >= 0.0));
    assert!(rows.iter().any(|r| r[6] > 0.5));
}

#[test]
fn single_case_and_unknown_case() {
    let csv = scratch("case2.csv");
    let out = forces(&[
        "--model",
        MODEL,
        "--case",
        "2",
        "--revolutions",
        "1",
        "--samples-per-revolution",
        "100",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "stderr: {}", text(&out.stderr));
    let content = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(content.lines().count(), 1 + 100);
    assert!(content.lines().skip(1).all(|l| l.starts_with("2,")));

    let out = forces(&["--model", MODEL, "--case", "3"]);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("no cutting case 3"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn plots_png_and_svg() {
    for name in ["forces.png", "forces.svg"] {
        let plot = scratch(name);
        let _ = std::fs::remove_file(&plot);
        let out = forces(&[
            "--model",
            MODEL,
            "--samples-per-revolution",
            "720",
            "--plot",
            plot.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "stderr: {}", text(&out.stderr));
        let bytes = std::fs::read(&plot).unwrap();
        if name.ends_with(".png") {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        } else {
            let svg = String::from_utf8(bytes).unwrap();
            assert!(svg.contains("<svg") && svg.contains("Fx [N]") && svg.contains("case 2"));
        }
    }
    let out = forces(&["--model", MODEL, "--plot", "forces.pdf"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains(".png or .svg"));
}

/// A copy of the model file with the first line `key = ...` replaced by `key = value`.
fn model_with(key: &str, value: &str) -> PathBuf {
    let original = std::fs::read_to_string(MODEL).unwrap();
    let mut replaced = false;
    let lines: Vec<String> = original
        .lines()
        .map(|line| {
            if !replaced && line.starts_with(&format!("{key} =")) {
                replaced = true;
                format!("{key} = {value}")
            } else {
                line.to_string()
            }
        })
        .collect();
    assert!(replaced, "the model file has no `{key}` line");
    let safe: String = value
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    let path = scratch(&format!("bad_{key}_{safe}.toml"));
    std::fs::write(&path, lines.join("\n")).unwrap();
    path
}

#[test]
fn bad_process_parameters_are_refused_naming_the_key() {
    // (key in the file, bad value, the key as the message must name it, the value shown)
    let cases = [
        ("teeth", "0", "tool.teeth", "0"),
        ("radial_width_mm", "10.5", "process.radial_width_mm", "10.5"),
        ("axial_depth_mm", "-3.0", "process.axial_depth_mm", "-3"),
        ("axial_depth_mm", "nan", "process.axial_depth_mm", "NaN"),
        (
            "cutting_speed_m_per_min",
            "0.0",
            "process.cutting_speed_m_per_min",
            "0",
        ),
        (
            "feed_velocity_mm_per_s",
            "-1.0",
            "process.feed_velocity_mm_per_s",
            "-1",
        ),
        ("feed_per_tooth_mm", "0.0", "process.feed_per_tooth_mm", "0"),
        (
            "milling_mode",
            "\"sideways\"",
            "process.milling_mode",
            "sideways",
        ),
        (
            "kte_n_per_mm",
            "nan",
            "cutting_case[0] (case 1).kte_n_per_mm",
            "NaN",
        ),
    ];
    for (key, value, named, shown) in cases {
        let model = model_with(key, value);
        let out = forces(&["--model", model.to_str().unwrap()]);
        let stderr = text(&out.stderr);
        assert!(!out.status.success(), "{key} = {value} was accepted");
        assert!(
            stderr.contains(named) && stderr.contains(shown),
            "{key} = {value}: {stderr}"
        );
        assert!(stderr.contains(model.to_str().unwrap()), "{stderr}");
    }
}

//! Helpers shared by the integration tests that run the `millsim` binary.
#![allow(dead_code)] // each test crate uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the binary built for this test run with `args`.
pub fn millsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_millsim"))
        .args(args)
        .output()
        .unwrap()
}

/// A fresh, empty scratch directory unique to this process: `<tmp>/millsim-<suite>-<name>-<pid>`.
pub fn scratch(suite: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("millsim-{suite}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// stdout and stderr of a finished command, for assertions and failure messages.
pub fn text(output: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

/// The paper's scenario with one exact piece of text replaced (it must occur once), its model
/// path made absolute, written to `dir/scenario.toml`.
pub fn scenario_with(dir: &Path, from: &str, to: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("models/paper_scenario.toml")).unwrap();
    assert_eq!(text.matches(from).count(), 1, "'{from}' occurs once");
    let text = text.replace(from, to).replace(
        "model = \"table1_robot.toml\"",
        &format!(
            "model = \"{}\"",
            root.join("models/table1_robot.toml").display()
        ),
    );
    let path = dir.join("scenario.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The Table 1 model file's text with the first line that starts with `key =` after the line
/// `[section]` replaced by `line` (such a line must exist).
pub fn model_with_line(section: &str, key: &str, line: &str) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("models/table1_robot.toml")).unwrap();
    let mut in_section = false;
    let mut done = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            let t = l.trim_start();
            if t.starts_with('[') {
                in_section = t == format!("[{section}]");
            }
            if in_section && !done && t.starts_with(&format!("{key} =")) {
                done = true;
                line.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(done, "no line `{key} =` in [{section}]");
    out.join("\n")
}

/// `millsim run` for 0.2 s of the paper's scenario with K_P = 1e13, which diverges within a
/// few steps, writing to `dir/out`; the command's output and that directory.
pub fn diverging_run(dir: &Path) -> (Output, PathBuf) {
    let scenario = scenario_with(dir, "kp_per_s2 = [22500.0,", "kp_per_s2 = [1e13,");
    let out = dir.join("out");
    let run = millsim(&[
        "run",
        "--scenario",
        scenario.to_str().unwrap(),
        "--duration",
        "0.2",
        "--out",
        out.to_str().unwrap(),
    ]);
    (run, out)
}

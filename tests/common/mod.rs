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

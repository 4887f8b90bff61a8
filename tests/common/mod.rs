//! Helpers shared by the integration tests that run the `millsim` binary.
#![allow(dead_code)] // each test crate uses its own subset

use std::path::PathBuf;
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

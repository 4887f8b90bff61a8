//! `millsim crosscheck --urdf` on models at the edges: robots with no movable joint. The
//! binary must end with an exit code (never a signal) and a clear report.
//!
//! The two zero-dof URDFs of example-robot-data (hector's quadrotor body, one link; iris,
//! a body with five fixed links) used to end the binary with SIGSEGV once Pinocchio was
//! installed: Pinocchio 4.1.0's getFrameJacobian reads an empty vector for a frame on the
//! universe joint of a model without dofs. They need the test set (`python/setup.sh
//! --test`) and are skipped, with the reason printed, when Pinocchio is not installed.

mod common;

use millsim::plant::{pinocchio_available, venv_path};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::Output;

fn robot_data(relative: &str) -> PathBuf {
    let path = venv_path()
        .join("lib/python3.11/site-packages/cmeel.prefix/share/example-robot-data/robots")
        .join(relative);
    assert!(
        path.exists(),
        "{} missing although Pinocchio is installed: run python/setup.sh --test",
        path.display()
    );
    path
}

/// `millsim crosscheck --urdf URDF --samples 20 EXTRA...`, asserting that the process ended
/// with an exit code rather than a signal.
fn crosscheck(urdf: &Path, extra: &[&str]) -> Output {
    let urdf = urdf.to_str().unwrap();
    let mut args = vec!["crosscheck", "--urdf", urdf, "--samples", "20"];
    args.extend_from_slice(extra);
    let output = common::millsim(&args);
    assert!(
        output.status.signal().is_none(),
        "crosscheck on {urdf} was killed by signal {:?}:\n{}",
        output.status.signal(),
        common::text(&output)
    );
    output
}

/// No Python traceback, and no file and line of the adapters, anywhere in the output.
#[track_caller]
fn assert_no_traceback(output: &Output) {
    let text = common::text(output);
    for marker in ["Traceback", ".py\", line", "File \""] {
        assert!(
            !text.contains(marker),
            "output contains {marker:?}:\n{text}"
        );
    }
}

fn skip_without_pinocchio(test: &str) -> bool {
    if pinocchio_available() {
        return false;
    }
    eprintln!("skipping {test}: Pinocchio is not installed in the venv (python/setup.sh --test)");
    true
}

/// A zero-dof URDF passes with all three columns, and the table says that the joint-space
/// rows had nothing to compare.
fn assert_zero_dof_model_passes(relative: &str, bodies: usize) {
    let urdf = robot_data(relative);
    let output = crosscheck(&urdf, &[]);
    let text = common::text(&output);
    assert_eq!(output.status.code(), Some(0), "{text}");
    assert!(
        text.contains("pinocchio rel"),
        "no Pinocchio column:\n{text}"
    );
    assert!(
        text.contains(&format!(
            "PASS: 20 samples (seed 1), {bodies} bodies compared"
        )),
        "{text}"
    );
    assert!(
        text.contains("note: the model has no movable joints (0 degrees of freedom)"),
        "{text}"
    );
    assert_no_traceback(&output);
}

#[test]
fn hector_quadrotor_with_no_joint_ends_with_a_report() {
    if skip_without_pinocchio("hector_quadrotor_with_no_joint_ends_with_a_report") {
        return;
    }
    assert_zero_dof_model_passes("hector_description/robots/quadrotor_base.urdf", 1);
}

#[test]
fn iris_with_only_fixed_joints_ends_with_a_report() {
    if skip_without_pinocchio("iris_with_only_fixed_joints_ends_with_a_report") {
        return;
    }
    // The base and five links welded to it; the tool link (the deepest) is one of them.
    assert_zero_dof_model_passes("iris_description/robots/iris_simple.urdf", 6);
}

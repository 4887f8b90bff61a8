//! `millsim crosscheck --urdf` on models at the edges: robots with no movable joint, and
//! files that MuJoCo or Pinocchio refuse. The binary must end with an exit code (never a
//! signal), and a refusal must be one `error:` line naming the file and the element, with
//! no Python traceback.
//!
//! The two zero-dof URDFs of example-robot-data (hector's quadrotor body, one link; iris,
//! a body with five fixed links) used to end the binary with SIGSEGV once Pinocchio was
//! installed: Pinocchio 4.1.0's getFrameJacobian reads an empty vector for a frame on the
//! universe joint of a model without dofs. They need the test set (`python/setup.sh
//! --test`) and are skipped, with the reason printed, when Pinocchio is not installed.

use crate::common;

use millsim::plant::{pinocchio_available, venv_path};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::Output;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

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

/// stderr as exactly one line starting with `error: `.
#[track_caller]
fn one_error_line(output: &Output) -> String {
    assert_eq!(output.status.code(), Some(1), "{}", common::text(output));
    let stderr = String::from_utf8_lossy(&output.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "stderr is not one line:\n{stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    lines[0].to_string()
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

#[test]
fn mujoco_refusal_is_one_line_naming_the_file_and_the_link() {
    // Without another reference the refusal is the error: one line naming file and link.
    let urdf = fixture("massless_link.urdf");
    let output = crosscheck(&urdf, &["--no-pinocchio"]);
    let line = one_error_line(&output);
    assert_eq!(
        line,
        format!(
            "error: {}: MuJoCo refused the model: mass and inertia of moving bodies must \
             be larger than mjMINVAL (link 'arm')",
            urdf.display()
        )
    );
    assert_no_traceback(&output);
}

#[test]
fn moving_massless_body_is_compared_with_pinocchio_and_mujoco_refusal_stated() {
    if skip_without_pinocchio(
        "moving_massless_body_is_compared_with_pinocchio_and_mujoco_refusal_stated",
    ) {
        return;
    }
    let urdf = fixture("massless_link.urdf");
    let output = crosscheck(&urdf, &[]);
    let text = common::text(&output);
    assert_eq!(output.status.code(), Some(0), "{text}");
    assert!(
        text.contains("pinocchio rel") && !text.contains("mujoco rel"),
        "{text}"
    );
    assert!(
        text.contains(
            "not compared with mujoco: it refused the model: mass and inertia of moving \
             bodies must be larger than mjMINVAL (link 'arm')"
        ),
        "{text}"
    );
    assert!(
        text.contains("warning: link 'arm' moves (joint 'shoulder') and has no mass"),
        "{text}"
    );
    assert_no_traceback(&output);
}

#[test]
fn pinocchio_refusal_is_one_line_with_urdfdom_reason() {
    if skip_without_pinocchio("pinocchio_refusal_is_one_line_with_urdfdom_reason") {
        return;
    }
    // MuJoCo loads the nameless robot, Pinocchio refuses it: compared with MuJoCo, and the
    // table gives urdfdom's reason in one line.
    let urdf = fixture("unnamed_robot.urdf");
    let output = crosscheck(&urdf, &[]);
    let text = common::text(&output);
    assert_eq!(output.status.code(), Some(0), "{text}");
    assert!(
        text.contains("mujoco rel") && !text.contains("pinocchio rel"),
        "{text}"
    );
    assert!(
        text.contains(
            "not compared with pinocchio: it refused the model: No name given for the robot.\n"
        ),
        "{text}"
    );
    // urdfdom's own console line ("at line N in .../model.cpp") is kept out as well.
    assert!(!text.contains("model.cpp"), "{text}");
    assert_no_traceback(&output);
    // The robot is named after the file.
    assert!(text.contains("PASS"), "{text}");
}

/// Broken trees are refused naming the joint or the links: a joint that is its own parent's
/// child (its links were dropped silently, 0 joints, "PASS"), two joints of one name (every
/// quantity then failed against MuJoCo).
#[test]
fn urdf_trees_that_are_not_trees_are_refused() {
    let dir = common::scratch("crosscheck-edge", "trees");
    let arm = std::fs::read_to_string(fixture("three_joint_arm.urdf")).unwrap();
    let self_loop = dir.join("self_loop.urdf");
    std::fs::write(
        &self_loop,
        arm.replacen(
            "<parent link=\"base_link\"/>",
            "<parent link=\"link1\"/>",
            1,
        ),
    )
    .unwrap();
    let twice = dir.join("twice.urdf");
    std::fs::write(&twice, arm.replace("name=\"j2\"", "name=\"j1\"")).unwrap();
    for (urdf, expected) in [
        (
            &self_loop,
            "joint 'j1' has link 'link1' as both its parent and its child",
        ),
        (&twice, "two joints are named 'j1'"),
    ] {
        let output = crosscheck(urdf, &["--no-pinocchio"]);
        let line = one_error_line(&output);
        assert!(line.contains(expected), "{line}");
        assert!(line.contains(urdf.to_str().unwrap()), "{line}");
    }
    // A directory where no file can be checked is no pass for a CI gate, and a link to the
    // directory itself is visited once.
    let bad = dir.join("bad");
    std::fs::create_dir(&bad).unwrap();
    std::fs::write(bad.join("empty.urdf"), "").unwrap();
    std::os::unix::fs::symlink(".", bad.join("again")).unwrap();
    let output = common::millsim(&[
        "crosscheck",
        "--urdf-dir",
        bad.to_str().unwrap(),
        "--no-pinocchio",
    ]);
    let said = common::text(&output);
    assert_eq!(output.status.code(), Some(1), "{said}");
    assert!(said.contains("checked none of the"), "{said}");
    std::fs::remove_dir_all(&dir).unwrap();
}

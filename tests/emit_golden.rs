//! The committed `models/table1_milling_robot.{xml,urdf}` are exactly what `millsim emit`
//! writes from `models/table1_robot.toml` today: regenerating them changes no byte.
//!
//! When this fails after a deliberate change of the model file or of the emitters, run
//! `cargo run -- emit` and commit the new files (the diff shows what changed).

use std::path::{Path, PathBuf};
use std::process::Command;

use millsim::emit::{self, EmitOptions};
use millsim::model::robot_file;

const FILES: [&str; 2] = ["table1_milling_robot.xml", "table1_milling_robot.urdf"];

fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models")
}

/// A fresh directory under the target's scratch space, unique to this test and process.
fn scratch(tag: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("emit_golden_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch directory");
    dir
}

#[track_caller]
fn assert_same_bytes(committed: &Path, regenerated: &[u8]) {
    let expected = std::fs::read(committed)
        .unwrap_or_else(|e| panic!("{}: {e} (run `cargo run -- emit`)", committed.display()));
    if expected == regenerated {
        return;
    }
    let expected = String::from_utf8_lossy(&expected);
    let actual = String::from_utf8_lossy(regenerated);
    let first = expected
        .lines()
        .zip(actual.lines())
        .position(|(a, b)| a != b)
        .unwrap_or_else(|| expected.lines().count().min(actual.lines().count()));
    panic!(
        "{} is stale: line {} is\n  committed:   {}\n  regenerated: {}\nrun `cargo run -- emit` and commit the result",
        committed.display(),
        first + 1,
        expected.lines().nth(first).unwrap_or("<end of file>"),
        actual.lines().nth(first).unwrap_or("<end of file>"),
    );
}

#[test]
fn regenerating_the_committed_files_changes_no_byte() {
    let out = scratch("cli");
    let output = Command::new(env!("CARGO_BIN_EXE_millsim"))
        .arg("emit")
        .arg("--out-dir")
        .arg(&out)
        .output()
        .expect("millsim runs");
    assert!(
        output.status.success(),
        "millsim emit failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        output.stderr.is_empty(),
        "unexpected warnings:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for name in FILES {
        let regenerated = std::fs::read(out.join(name)).expect("emitted file");
        assert_same_bytes(&models_dir().join(name), &regenerated);
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_library_emits_the_same_bytes_as_the_command() {
    let model = millsim::resources::default_model();
    let path = model.as_path();
    let file = robot_file::load(path).expect("the shipped model loads");
    let scene = emit::scene_from_file(&file, &path.display().to_string()).expect("scene");
    let emitted = emit::emit(
        &file.robot,
        &scene,
        &EmitOptions::default(),
        "table1_robot.toml",
    )
    .expect("emits");
    assert_eq!(
        emit::file_names(&file.robot).unwrap(),
        (FILES[0].to_string(), FILES[1].to_string())
    );
    assert_same_bytes(&models_dir().join(FILES[0]), emitted.mjcf.as_bytes());
    assert_same_bytes(&models_dir().join(FILES[1]), emitted.urdf.as_bytes());
}

#[test]
fn check_mode_accepts_the_committed_files_and_rejects_stale_ones() {
    let run = |out: &Path| {
        Command::new(env!("CARGO_BIN_EXE_millsim"))
            .arg("emit")
            .arg("--check")
            .arg("--out-dir")
            .arg(out)
            .output()
            .expect("millsim runs")
    };
    let committed = run(&models_dir());
    assert!(
        committed.status.success(),
        "{}",
        String::from_utf8_lossy(&committed.stderr)
    );

    let out = scratch("check");
    for name in FILES {
        std::fs::copy(models_dir().join(name), out.join(name)).expect("copy");
    }
    let urdf = out.join(FILES[1]);
    let text = std::fs::read_to_string(&urdf).unwrap();
    std::fs::write(&urdf, text.replacen("979.776", "979.777", 1)).unwrap();
    let stale = run(&out);
    assert!(
        !stale.status.success(),
        "a changed file must fail the check"
    );
    let message = String::from_utf8_lossy(&stale.stderr);
    assert!(
        message.contains(FILES[1]) && !message.contains(FILES[0]),
        "{message}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

//! A controller of one's own in Rust: `examples/custom_controller.rs` builds one outside the
//! crate and runs it through the run API beside IDPD; the run API names a failing
//! controller's step and time, and refuses a name that would shadow a built-in.

use super::common::scratch;
use millsim::control::{ControlError, Controller, ControllerContext, Desired, Measurement};
use millsim::run::{execute, RunRequest};
use millsim::scenario::overrides::Setting;
use std::path::Path;
use std::process::Command;

fn short(out: &Path) -> RunRequest {
    RunRequest {
        controllers: Vec::new(),
        settings: ["timing.duration_s=0.01", "timing.transient_s=0"]
            .map(|s| s.parse::<Setting>().unwrap())
            .to_vec(),
        out: Some(out.to_path_buf()),
        progress: false,
        handle_signals: false,
        ..RunRequest::default()
    }
}

#[test]
fn the_example_runs_a_controller_built_outside_the_crate_beside_idpd() {
    // `cargo test` builds the examples beside the binary.
    let example = Path::new(env!("CARGO_BIN_EXE_millsim"))
        .parent()
        .unwrap()
        .join("examples/custom_controller");
    assert!(
        example.exists(),
        "{} is missing: `cargo build --release --example custom_controller` builds it",
        example.display()
    );
    let out = scratch("custom_controller", "example");
    let done = Command::new(&example)
        .arg(&out)
        .arg("0.3")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&done.stdout);
    assert!(
        done.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&done.stderr)
    );
    assert!(stdout.contains("gravity-pd"), "{stdout}");
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
    let runs = &metrics["runs"];
    let (pd, idpd) = (&runs["gravity-pd"], &runs["idpd"]);
    assert_eq!(pd["outcome"], "completed");
    assert_eq!(pd["steps"], idpd["steps"]);
    // No load estimate: none in the metrics, where IDPD has one.
    assert!(pd["wrench_force_error_rms_n"].is_null());
    assert!(idpd["wrench_force_error_rms_n"].as_f64().unwrap() > 0.0);
    // Without inverse dynamics or the load, the cut pushes the tool further off the path
    // (measured over 0.3 s: 0.37 against 0.22 mm RMS).
    let rms = |run: &serde_json::Value| run["tool_position_rms_mm"].as_f64().unwrap();
    assert!(rms(pd) > 1.2 * rms(idpd), "{} vs {}", rms(pd), rms(idpd));
}

/// Zero torque, and a failure at plant step 5.
struct FailsAtStep5;

impl Controller for FailsAtStep5 {
    fn name(&self) -> &str {
        "fails"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        _desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        torque.fill(0.0);
        if measurement.time > 4.5e-4 {
            return Err(ControlError::Failed {
                controller: "fails".into(),
                message: "the observer lost track".into(),
            });
        }
        Ok(())
    }
}

#[test]
fn a_failing_controller_of_ones_own_is_named_with_the_step_and_the_time() {
    let out = scratch("custom_controller", "fails");
    let request = short(&out).with_controller("fails", |_: ControllerContext| {
        Ok(Box::new(FailsAtStep5) as Box<dyn Controller>)
    });
    let message = match execute(&request) {
        Ok(_) => panic!("the run went through"),
        Err(e) => e.to_string(),
    };
    assert_eq!(
        message,
        "controller 'fails': the observer lost track (at plant step 5, t = 0.000500 s)"
    );
}

#[test]
fn a_custom_name_that_shadows_a_built_in_or_is_no_file_name_is_refused() {
    let out = scratch("custom_controller", "names");
    for name in ["idpd", "a/b", ""] {
        let request = short(&out).with_controller(name, |_: ControllerContext| {
            Ok(Box::new(FailsAtStep5) as Box<dyn Controller>)
        });
        let message = match execute(&request) {
            Ok(_) => panic!("'{name}' was taken"),
            Err(e) => e.to_string(),
        };
        assert!(message.contains(&format!("'{name}'")), "{message}");
        assert!(message.contains("not a built-in's name"), "{message}");
    }
}

#[test]
fn a_controller_that_cannot_load_stops_compare_before_anything_is_written() {
    let dir = scratch("custom_controller", "unloadable");
    let out = dir.join("out");
    let out_text = out.display().to_string();
    for (controller, words) in [
        (
            "plugin:/nonexistent/libnone.so",
            "no such file: /nonexistent/libnone.so",
        ),
        (
            "python:no_such_module_here:Thing",
            "cannot import module 'no_such_module_here'",
        ),
    ] {
        let list = format!("idpd,{controller}");
        let done = super::common::millsim(&[
            "compare",
            "--controllers",
            &list,
            "--duration",
            "0.2",
            "--out",
            &out_text,
        ]);
        let stderr = String::from_utf8_lossy(&done.stderr);
        assert_eq!(done.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(words), "{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(!out.exists(), "{controller}: the output directory was made");
    }
}

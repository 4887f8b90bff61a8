//! `millsim diff`: run logs compared step by step, on real runs of `millsim compare` and
//! `millsim run` (MuJoCo; needs the project venv, `python/setup.sh`).

use crate::common::{millsim, scratch, text};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// One `millsim compare --duration 0.2` (IDPD and IDPD-HC logs) shared by the tests.
fn compared() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("diff", "compare").join("out");
        let out = millsim(&[
            "compare",
            "--duration",
            "0.2",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", text(&out));
        dir
    })
}

fn log(name: &str) -> String {
    compared().join(name).to_str().unwrap().to_string()
}

fn diff(args: &[&str]) -> (i32, String) {
    let mut all = vec!["diff"];
    all.extend_from_slice(args);
    let out = millsim(&all);
    (out.status.code().unwrap_or(-1), text(&out))
}

#[test]
fn a_log_against_itself_is_within_any_tolerance() {
    let a = log("idpd.mcap");
    let (code, out) = diff(&[&a, &a, "--tolerance", "0"]);
    assert_eq!(code, 0, "{out}");
    assert!(
        out.contains("2000 steps") && out.contains("within tolerance: all 33 fields"),
        "{out}"
    );
}

#[test]
fn idpd_against_idpd_hc_fails_naming_the_fields() {
    let (a, b) = (log("idpd.mcap"), log("idpd-hc.mcap"));
    let json = compared().parent().unwrap().join("diff.json");
    let (code, out) = diff(&[&a, &b, "--json", json.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    // The controllers differ from their first reconstructed step on; the plant follows a
    // step later; the path and the spindle are the scenario's, the same in both.
    for field in [
        "control.torque (from step 1)",
        "control.reconstructed (from step 1)",
        "joints.position (from step 2)",
        "joints.error (from step 2)",
        "tool.actual.position (from step 2)",
    ] {
        assert!(out.contains(field), "{field} missing in {out}");
    }
    assert!(
        out.contains("control.reconstruction_rel_error: step 1: absent in A, 1 value in B"),
        "{out}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["pass"], false);
    assert_eq!(report["controllers"][1], "idpd-hc");
    let field = |name: &str| {
        report["fields"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["field"] == name)
            .unwrap_or_else(|| panic!("no field {name}"))
            .clone()
    };
    for same in [
        "time",
        "reference.position",
        "cutting.spindle_angle",
        "tool.desired.position",
    ] {
        assert_eq!(field(same)["max_abs"], 0.0, "{same}");
        assert!(field(same)["first_exceeding_step"].is_null(), "{same}");
    }
    assert!(field("joints.error")["max_rel"].as_f64().unwrap() > 1e-2);
}

#[test]
fn fields_select_what_is_compared() {
    let (a, b) = (log("idpd.mcap"), log("idpd-hc.mcap"));
    let (code, out) = diff(&[&a, &b, "--fields", "reference.*,time,tool.desired.*"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("within tolerance: all 6 fields"), "{out}");
    assert!(!out.contains("joints.position"), "{out}");
    let (code, out) = diff(&[&a, &b, "--fields", "joints.*", "--tolerance", "1e-3"]);
    assert_eq!(code, 1, "{out}");
    // A pattern that matches no field is a usage error of the command line: exit 2.
    let (code, out) = diff(&[&a, &b, "--fields", "nothing*"]);
    assert_eq!(code, 2, "{out}");
    assert!(
        out.contains("--fields 'nothing*' matches no field") && out.contains("control.torque"),
        "{out}"
    );
}

#[test]
fn logs_of_different_scenarios_or_lengths_are_refused() {
    let dir = scratch("diff", "other");
    let other = |duration: &str, set: &[&str], name: &str| -> PathBuf {
        let out_dir = dir.join(name);
        let mut args = vec![
            "run",
            "--controller",
            "idpd",
            "--duration",
            duration,
            "--out",
            out_dir.to_str().unwrap(),
        ];
        args.extend_from_slice(set);
        let out = millsim(&args);
        assert!(out.status.success(), "{}", text(&out));
        out_dir.join("idpd.mcap")
    };
    let a = log("idpd.mcap");
    // Another length: the scenario's duration differs, and so does the step count.
    let shorter = other("0.15", &[], "shorter");
    let (code, out) = diff(&[&a, shorter.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains(
            "they ran different scenarios (scenario.toml: timing.duration_s = 0.2 in A, 0.15 in B)"
        ),
        "{out}"
    );
    // Same length, another scenario: the plant's cutting case.
    let case = other("0.2", &["--plant-case", "2"], "case");
    let (code, out) = diff(&[&a, case.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("plant.cutting_case = 1 in A, 2 in B"), "{out}");
    assert!(out.contains(&format!("cannot compare {a} (A)")), "{out}");
    // The same run logged lean: its missing fields would read as zero deviations.
    let lean = other("0.2", &["--log-fields", "lean"], "lean");
    let (code, out) = diff(&[&a, lean.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("they log different fields (--log-fields full in A, lean in B)"),
        "{out}"
    );
    assert!(!out.contains("exceed"), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_file_that_is_not_a_log_is_named() {
    let dir = scratch("diff", "bad");
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, b"not an mcap file").unwrap();
    let a = log("idpd.mcap");
    let (code, out) = diff(&[&a, bad.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains(&bad.display().to_string()), "{out}");
    let missing = Path::new(&dir).join("missing.mcap");
    let (code, out) = diff(&[missing.to_str().unwrap(), &a]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("missing.mcap") && out.contains("cannot open the log"),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

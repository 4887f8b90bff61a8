//! The trajectory twin (`millsim crosscheck --trajectory`): our forward dynamics integrated
//! with MuJoCo's semi-implicit Euler beside real MuJoCo. Needs the project venv
//! (`python/setup.sh`).
//!
//! Bounds are the twin's own (`millsim::crosscheck::twin`, docs/twin_and_diff.md): the
//! one-step relative acceleration disagreement within max(1e-10, C eps cond(M)), the
//! free-running difference within the per-step allowance grown by 1.5 x the open-loop growth
//! rate (while that allowance is within 1e-6 rad). Beyond the bounds
//! the tests assert the levels measured (rounding: |dq'| ~1e-12 rad/s after 10 000 steps), with
//! a factor 100 of room so that another BLAS or MuJoCo build does not fail them.

use crate::common::{millsim, scratch, text};
use millsim::crosscheck::excitation::run_excitation;
use millsim::crosscheck::twin::{TwinComparison, CONDITION_FACTOR, ONE_STEP_REL_BOUND};
use millsim::model::robot_file;
use millsim::plant::MujocoPlant;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

fn repo(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

fn report(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn number(report: &serde_json::Value, key: &str) -> f64 {
    report[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no number '{key}' in {report}"))
}

#[test]
fn table1_under_the_papers_torques_stays_within_its_bound_for_10000_steps() {
    let dir = scratch("twin", "table1");
    let json = dir.join("twin.json");
    let plot = dir.join("twin.png");
    let out = millsim(&[
        "crosscheck",
        "--trajectory",
        "--json",
        json.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out));
    let r = report(&json);
    assert_eq!(r["robot"], "table1_milling_robot");
    assert_eq!(r["steps"], 10_000);
    assert_eq!(r["pass"], true);
    assert!(r["drive"].as_str().unwrap_or("").contains("idpd-hc"), "{r}");
    // Within the bound at every step, and at rounding level in fact.
    assert!(number(&r, "worst_bound_ratio") <= 1.0, "{r}");
    assert!(number(&r, "one_step_rel_max") <= ONE_STEP_REL_BOUND);
    // The bound scales with cond(M) only above the floor: the arm's cond(M) (~1.2e3 on the
    // path) keeps the paper's twin at today's 1e-10 at every step.
    assert_eq!(
        number(&r, "one_step_rel_bound_max"),
        ONE_STEP_REL_BOUND,
        "{r}"
    );
    let condition = number(&r, "mass_matrix_condition_max");
    assert!((100.0..1e4).contains(&condition), "{condition}");
    assert!(r["free_running_stop"].is_null(), "{r}");
    assert!(number(&r, "one_step_rel_max") < 1e-11, "{r}");
    assert!(number(&r, "q_diff_max") < 1e-11, "{r}");
    assert!(number(&r, "qd_diff_max") < 1e-10, "{r}");
    // It grows (the open loop carries the rounding on), slowly: the last point holds the
    // largest difference, and the rate met is the arm's, a few to a few tens of 1/s.
    let last = &r["last"];
    assert_eq!(last["step"], 10_000);
    assert!(number(last, "qd_diff") > 0.0);
    let rate = number(&r, "growth_rate_max_per_s");
    assert!((1.0..100.0).contains(&rate), "{rate}");
    // 10 000 steps are well inside the horizon where the free-running bound says something.
    assert_eq!(r["informative_until_step"], 10_000);
    assert!(text(&out).contains("PASS") && !text(&out).contains("note:"));
    let png = std::fs::read(&plot).unwrap_or_else(|e| panic!("{}: {e}", plot.display()));
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn any_urdf_under_the_excitation_stays_within_its_bound() {
    let urdf = repo("tests/fixtures/twin_tree.urdf");
    let out = millsim(&[
        "crosscheck",
        "--trajectory",
        "--urdf",
        urdf.to_str().unwrap(),
        "--tool",
        "hand",
        "--steps",
        "3000",
    ]);
    assert!(out.status.success(), "{}", text(&out));
    let t = text(&out);
    assert!(
        t.contains("robot twin_tree, 3000 steps") && t.contains("PASS"),
        "{t}"
    );
}

/// The bound is not loose enough to pass a wrong model: the twin with one link's mass off by
/// 1e-6 relative, beside MuJoCo's nominal arm, fails at once.
#[test]
fn a_mass_off_by_one_part_per_million_fails() {
    let model = robot_file::load(&repo("models/table1_robot.toml"))
        .unwrap_or_else(|e| panic!("{e}"))
        .robot;
    let q0 = [0.31, -0.52, 0.83, 0.44, -0.61, 1.12];
    for (relative, should_pass) in [(0.0, true), (1e-6, false)] {
        let mut twin_model = model.clone();
        let last = twin_model.bodies.len() - 1;
        twin_model.bodies[last].inertia.mass *= 1.0 + relative;
        let mut plant = MujocoPlant::load_mjcf(&repo("models/table1_milling_robot.xml"))
            .unwrap_or_else(|e| panic!("{e}"));
        plant.make_rigid_body().unwrap_or_else(|e| panic!("{e}"));
        plant.set_timestep(1e-4).unwrap_or_else(|e| panic!("{e}"));
        let mut comparison = TwinComparison::new(&twin_model, 1e-4, 500, 50, "test", "");
        run_excitation(
            &model,
            &mut plant,
            &q0,
            500,
            &mut comparison,
            &AtomicBool::new(false),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let r = comparison.finish();
        assert_eq!(r.pass, should_pass, "mass off by {relative}: {r:?}");
        if !should_pass {
            let first = r.first_failure.unwrap_or_else(|| panic!("no failure"));
            assert_eq!(first.step, 1, "{first:?}");
            assert!(first.one_step_rel > 10.0 * ONE_STEP_REL_BOUND, "{first:?}");
        }
    }
}

/// Runs the twin on a fixture URDF for `steps` steps, its JSON report in `dir`.
fn twin_on(fixture: &str, steps: &str, dir: &Path) -> (std::process::Output, PathBuf) {
    let json = dir.join(format!("{fixture}.json"));
    let urdf = repo(&format!("tests/fixtures/{fixture}"));
    let out = millsim(&[
        "crosscheck",
        "--trajectory",
        "--urdf",
        urdf.to_str().unwrap(),
        "--steps",
        steps,
        "--json",
        json.to_str().unwrap(),
    ]);
    (out, json)
}

/// A root link named `world` (every UR arm, xarm7, z1) is MuJoCo's world body and
/// `base_link` the emitter's root: both are renamed in the twin's MJCF, and it passes.
#[test]
fn a_link_named_world_is_no_clash() {
    let dir = scratch("twin", "world");
    let (out, json) = twin_on("world_link.urdf", "2000", &dir);
    assert!(out.status.success(), "{}", text(&out));
    assert!(
        !text(&out).contains("names must be unique"),
        "{}",
        text(&out)
    );
    let r = report(&json);
    assert_eq!(r["robot"], "world_link");
    assert_eq!(r["pass"], true);
    assert_eq!(r["steps"], 2000);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Nothing moves: one line naming the file and the reason, exit code 1, no panic.
#[test]
fn a_robot_without_a_moving_joint_is_refused_in_one_line() {
    let dir = scratch("twin", "zero_dof");
    let (out, json) = twin_on("fixed_only.urdf", "100", &dir);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("error: ")
            && stderr.contains("fixed_only.urdf")
            && stderr.contains("no moving joint"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!json.exists(), "no report for a refusal");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A heavy arm with a 1 g finger: cond(M) ~3e7, so the one-step bound is C eps cond(M), above
/// the floor, and the report says how large it got and where.
#[test]
fn the_one_step_bound_scales_with_the_mass_matrix_condition_and_is_reported() {
    let dir = scratch("twin", "scaled");
    let (out, json) = twin_on("light_finger.urdf", "1000", &dir);
    assert!(out.status.success(), "{}", text(&out));
    let r = report(&json);
    assert_eq!(r["pass"], true, "{r}");
    assert_eq!(r["one_step_bound"]["floor"], ONE_STEP_REL_BOUND);
    assert_eq!(r["one_step_bound"]["condition_factor"], CONDITION_FACTOR);
    let condition = number(&r, "mass_matrix_condition_max");
    assert!(condition > 1e6, "{condition}");
    let bound = number(&r, "one_step_rel_bound_max");
    assert_eq!(bound, CONDITION_FACTOR * f64::EPSILON * condition, "{r}");
    assert!(bound > ONE_STEP_REL_BOUND);
    // Evaluated with the growth rate, every 100 steps.
    let step = r["one_step_rel_bound_max_step"].as_u64().unwrap_or(1);
    assert_eq!(step % 100, 0, "{r}");
    // The disagreement needed more than the floor, and stays well within the scaled bound.
    let worst = number(&r, "one_step_rel_max");
    assert!(
        worst > ONE_STEP_REL_BOUND && worst < 0.1 * bound,
        "{worst} vs {bound}"
    );
    assert!(number(&r, "one_step_ratio_max") < 0.1, "{r}");
    let point = &r["series"][1];
    assert!(
        number(point, "one_step_rel_bound") > ONE_STEP_REL_BOUND,
        "{point}"
    );
    assert!(text(&out).contains("one-step bound max(1e-10, 100 eps cond(M))"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The batch over a directory: one row per file (pass, or refused in one line), the same JSON
/// rows and JUnit XML as the plain batch, exit 0 when nothing fails.
#[test]
fn a_directory_of_urdfs_gives_json_and_junit_rows_with_refusals() {
    let dir = scratch("twin", "batch");
    let urdfs = dir.join("urdfs");
    std::fs::create_dir_all(urdfs.join("sub")).unwrap();
    for (fixture, to) in [
        ("world_link.urdf", "world_link.urdf"),
        ("twin_tree.urdf", "sub/twin_tree.urdf"),
        ("fixed_only.urdf", "fixed_only.urdf"),
        ("massless_link.urdf", "massless_link.urdf"),
    ] {
        std::fs::copy(repo(&format!("tests/fixtures/{fixture}")), urdfs.join(to)).unwrap();
    }
    let (json, junit) = (dir.join("rows.json"), dir.join("rows.xml"));
    let out = millsim(&[
        "crosscheck",
        "--trajectory",
        "--urdf-dir",
        urdfs.to_str().unwrap(),
        "--steps",
        "500",
        "--json",
        json.to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("4 files: 2 pass, 0 fail, 2 refused"),
        "{}",
        text(&out)
    );
    let rows = report(&json);
    let rows = rows.as_array().unwrap_or_else(|| panic!("{rows}"));
    let verdicts: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (r["file"].as_str().unwrap(), r["verdict"].as_str().unwrap()))
        .collect();
    assert_eq!(
        verdicts,
        [
            ("fixed_only.urdf", "refused"),
            ("massless_link.urdf", "refused"),
            ("sub/twin_tree.urdf", "pass"),
            ("world_link.urdf", "pass"),
        ]
    );
    for row in rows {
        if row["verdict"] == "refused" {
            let message = row["message"].as_str().unwrap_or("");
            assert!(!message.is_empty() && !message.contains('\n'), "{row}");
            assert!(row["report"].is_null(), "{row}");
        } else {
            assert_eq!(row["report"]["steps"], 500, "{row}");
        }
    }
    // The refusals name the reason and the link.
    assert!(rows[0]["message"]
        .as_str()
        .unwrap_or("")
        .contains("no moving joint"));
    assert!(rows[1]["message"].as_str().unwrap_or("").contains("'arm'"));
    let xml = std::fs::read_to_string(&junit).unwrap_or_else(|e| panic!("{e}"));
    assert!(xml.starts_with("<?xml"), "{xml}");
    assert!(
        xml.contains("tests=\"8\" failures=\"0\" errors=\"0\" skipped=\"4\""),
        "{xml}"
    );
    assert!(
        xml.contains("<testsuite name=\"fixed_only.urdf\" tests=\"2\" failures=\"0\" errors=\"0\" skipped=\"2\""),
        "{xml}"
    );
    let refusal = "<skipped message=\"refused: trajectory twin: robot &apos;fixed_only&apos; has \
                   no moving joint";
    assert!(xml.contains(refusal), "{xml}");
    assert!(
        xml.contains("classname=\"sub/twin_tree.urdf\" name=\"one_step\""),
        "{xml}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--junit` works wherever `--json` does: the static cross-check and the twin of one model
/// write the batch's JUnit report of that one file, its cases passing.
#[test]
fn junit_is_written_for_one_model_as_for_a_batch() {
    let dir = scratch("twin", "junit-one");
    for (args, cases) in [
        (vec!["crosscheck", "--samples", "5"], 11),
        (vec!["crosscheck", "--trajectory", "--steps", "300"], 2),
    ] {
        let junit = dir.join("one.xml");
        let mut args = args.clone();
        args.extend(["--junit", junit.to_str().unwrap()]);
        let out = millsim(&args);
        assert!(out.status.success(), "{}", text(&out));
        let xml = std::fs::read_to_string(&junit).unwrap();
        assert!(
            xml.contains(&format!("tests=\"{cases}\" failures=\"0\" errors=\"0\"")),
            "{args:?}: {xml}"
        );
        assert_eq!(xml.matches("<testcase ").count(), cases, "{xml}");
    }
}

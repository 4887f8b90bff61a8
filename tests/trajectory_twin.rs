//! The trajectory twin (`millsim crosscheck --trajectory`): our forward dynamics integrated
//! with MuJoCo's semi-implicit Euler beside real MuJoCo. Needs the project venv
//! (`python/setup.sh`).
//!
//! Bounds are the twin's own (`millsim::crosscheck::twin`, docs/twin_and_diff.md): the
//! one-step relative acceleration disagreement within 1e-10, the free-running difference
//! within the per-step allowance grown by 1.5 x the open-loop growth rate. Beyond the bounds
//! the tests assert the levels measured (rounding: |dq'| ~1e-12 rad/s after 10 000 steps), with
//! a factor 100 of room so that another BLAS or MuJoCo build does not fail them.

mod common;

use common::{millsim, scratch, text};
use millsim::crosscheck::twin::{run_excitation, TwinComparison, ONE_STEP_REL_BOUND};
use millsim::model::robot_file;
use millsim::plant::MujocoPlant;
use std::path::{Path, PathBuf};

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
        run_excitation(&model, &mut plant, &q0, 500, &mut comparison)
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

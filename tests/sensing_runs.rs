//! The sensing stage and the estimators beyond the paper through the binary, on the real
//! MuJoCo plant: encoder readings on their grid, unlimited resolution reproducing ideal
//! sensing, seeded noise, the delay, IDPD-RLS identifying the plant's coefficients, every
//! controller's metrics reproduced from its log under realistic sensing and mismatch, and
//! bad values refused by key.

// Joint loops index several per-joint arrays at once: `i` reads as the joint number.
#![allow(clippy::needless_range_loop)]

use crate::common::{millsim, scratch, text};

use millsim::log::{read_log, LoggedRun};
use serde_json::Value;
use std::path::Path;

fn run(out: &Path, controller: &str, duration: &str, sets: &[&str]) -> LoggedRun {
    let mut args = vec![
        "run",
        "--controller",
        controller,
        "--duration",
        duration,
        "--transient",
        "0.02",
        "--out",
        out.to_str().unwrap(),
    ];
    for set in sets {
        args.push("--set");
        args.push(set);
    }
    let output = millsim(&args);
    assert!(output.status.success(), "{}", text(&output));
    read_log(&out.join(format!("{controller}.mcap"))).unwrap()
}

/// Counts of 2^20 per motor revolution through a gear of 100: every measured position is a
/// whole number of counts, within half a count of the truth, and the truth is not on it.
#[test]
fn measured_positions_lie_on_the_encoder_grid() {
    let dir = scratch("sensing", "grid");
    let log = run(
        &dir,
        "idpd-hc",
        "0.05",
        &["sensing.mode=encoder", "sensing.gear_ratio=100"],
    );
    let resolution = std::f64::consts::TAU / (1_048_576.0 * 100.0);
    let mut off_grid_truth = 0;
    for joints in &log.joints {
        assert_eq!(joints.measured_position.len(), 6);
        for (measured, truth) in joints.measured_position.iter().zip(&joints.position) {
            let counts = measured / resolution;
            // |counts| < 3e7: its rounding in f64 is below 1e-8 of a count.
            assert!((counts - counts.round()).abs() < 1e-6, "{counts}");
            assert!((measured - truth).abs() <= 0.5 * resolution * (1.0 + 1e-9));
            if (truth / resolution - (truth / resolution).round()).abs() > 1e-3 {
                off_grid_truth += 1;
            }
        }
    }
    assert!(
        off_grid_truth > log.joints.len(),
        "the truth is logged, not the reading"
    );
}

/// `counts_per_rev = inf` and backward differences: the controller reads what ideal sensing
/// gives, up to the rounding that differencing amplifies, so the closed loop is the ideal
/// one to that rounding.
///
/// Bounds: differences of positions of up to ~2 rad recover q' to ~eps |q| / h = 4e-12 rad/s
/// (1e-11 allowed; measured 2.2e-12) and q'' to ~eps |q| / h^2 = 4e-8 rad/s^2 (measured
/// 4.3e-8); through M (~1e3 kg*m^2) that is ~4e-5 N*m in IDPD-HC's reconstructed load, which
/// the closed loop (stiffness M K_P ~ 2e7 N*m/rad) turns into joint deviations of ~1e-12 rad
/// at most. Measured 3.1e-15 rad (4 ulp) over 2000 steps; 1e-13 allowed. The tracking errors
/// are 1e-8 to 1e-5 rad, so a one-step shift of the measurement fails by orders of magnitude.
#[test]
fn unlimited_resolution_reproduces_ideal_sensing_to_rounding() {
    let dir = scratch("sensing", "unlimited");
    let ideal = run(&dir.join("ideal"), "idpd-hc", "0.2", &[]);
    let exact = run(
        &dir.join("encoder"),
        "idpd-hc",
        "0.2",
        &["sensing.mode=encoder", "sensing.counts_per_rev=inf"],
    );
    assert_eq!(ideal.steps(), exact.steps());
    let mut worst: f64 = 0.0;
    for (a, b) in ideal.joints.iter().zip(&exact.joints) {
        assert!(
            a.measured_position.is_empty(),
            "ideal logs no separate reading"
        );
        assert_eq!(
            b.measured_position, b.position,
            "unquantized, undelayed: the truth"
        );
        for i in 0..6 {
            worst = worst.max((a.position[i] - b.position[i]).abs());
            assert!((b.measured_velocity[i] - b.velocity[i]).abs() < 1e-11);
        }
    }
    assert!(worst < 1e-13, "largest joint deviation {worst:e} rad");
}

#[test]
fn noise_is_seeded_and_a_delay_reads_the_past() {
    let dir = scratch("sensing", "noise");
    let sets = [
        "sensing.mode=encoder",
        "sensing.noise_rad=1e-6",
        "sensing.seed=42",
    ];
    let a = run(&dir.join("a"), "idpd", "0.03", &sets);
    let b = run(&dir.join("b"), "idpd", "0.03", &sets);
    let other_seed = [
        "sensing.mode=encoder",
        "sensing.noise_rad=1e-6",
        "sensing.seed=43",
    ];
    let c = run(&dir.join("c"), "idpd", "0.03", &other_seed);
    assert_eq!(a.joints, b.joints, "the same seed gives the same run");
    assert_ne!(a.joints, c.joints, "another seed another noise");
    assert!(a.run["seed"].starts_with("42"), "{}", a.run["seed"]);

    let delayed = run(
        &dir.join("delay"),
        "idpd-hc",
        "0.03",
        &[
            "sensing.mode=encoder",
            "sensing.counts_per_rev=inf",
            "sensing.delay_steps=2",
        ],
    );
    for k in 2..delayed.steps() {
        assert_eq!(
            delayed.joints[k].measured_position,
            delayed.joints[k - 2].position,
            "step {k}"
        );
    }
    // IDPD-HC pairs the delayed measurement with the U applied at the step it describes
    // (`LastStep`): its reconstruction then matches that step's true load as closely as
    // undelayed (measured 1.6e-5 at 2 steps, 1.5e-5 at none: the differenced q'' of the
    // unquantized encoder). Paired with the U of the step just taken instead, the same run
    // diverged at step 99 (tried once, by changing that one line).
    let worst = delayed
        .control
        .iter()
        .filter_map(|c| c.reconstruction_rel_error)
        .fold(0.0f64, f64::max);
    let checked = delayed
        .control
        .iter()
        .filter(|c| c.reconstruction_rel_error.is_some())
        .count();
    assert!(checked > delayed.steps() / 2, "{checked} steps checked");
    assert!(worst < 1e-4, "worst reconstruction error {worst:e}");
}

/// IDPD-RLS with ideal sensing, the plant cutting with case 1 and the controller starting
/// from case 2: every identified coefficient is within 1% of case 1 after half a spindle
/// revolution (15.4 ms at 1946 rpm, two tooth periods) and stays there.
#[test]
fn rls_identifies_the_plants_coefficients() {
    let dir = scratch("sensing", "rls");
    let log = run(&dir, "idpd-rls", "0.2", &[]);
    // Table 2 case 1 in SI, from the scenario's model file.
    let truth = case_coefficients(1);
    let half_revolution = 0.5 * 60.0 / 1946.15;
    let mut within_since: Option<f64> = None;
    for (k, control) in log.control.iter().enumerate() {
        let k_hat = &control.identified_coefficients;
        assert_eq!(k_hat.len(), 6, "step {k}");
        let within = k_hat
            .iter()
            .zip(&truth)
            .all(|(a, b)| ((a - b) / b).abs() < 0.01);
        match (within, within_since) {
            (true, None) => within_since = Some(log.time[k]),
            (false, _) => within_since = None,
            _ => {}
        }
    }
    let since = within_since.expect("the coefficients end within 1%");
    assert!(
        since <= half_revolution,
        "within 1% only from t = {since} s (half a revolution is {half_revolution} s)"
    );
}

fn case_coefficients(case: u32) -> [f64; 6] {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/table1_robot.toml");
    let process = millsim::model::process::load_process(&path).unwrap();
    process.case(case).unwrap().coefficients.as_array()
}

/// Every controller under encoder sensing with a filter, friction, rotor inertia and a
/// payload: `compare` runs them all (it checks each log against its run), and `report`
/// recomputes the same metrics from the logs alone, bit for bit.
#[test]
fn every_controller_is_reproduced_from_its_log_under_realism() {
    let dir = scratch("sensing", "report");
    let out = dir.to_str().unwrap();
    let compare = millsim(&[
        "compare",
        "--controllers",
        "idpd,idpd-hc,idpd-hc-plus,idpd-dob,idpd-rls",
        "--duration",
        "0.1",
        "--transient",
        "0.02",
        "--set",
        "sensing.mode=encoder",
        "--set",
        "sensing.gear_ratio=100",
        "--set",
        "sensing.velocity_estimate=lowpass",
        "--set",
        "sensing.lowpass_cutoff_hz=3000",
        "--set",
        "plant.viscous_friction_nms_per_rad=[50, 50, 30, 10, 10, 5]",
        "--set",
        "plant.coulomb_friction_nm=20",
        "--set",
        "plant.armature_kg_m2=1",
        "--set",
        "plant.payload_mass_kg=5",
        "--out",
        out,
    ]);
    assert!(compare.status.success(), "{}", text(&compare));
    let metrics: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    let names = ["idpd", "idpd-hc", "idpd-hc-plus", "idpd-dob", "idpd-rls"];
    let logs: Vec<String> = names
        .iter()
        .map(|n| dir.join(format!("{n}.mcap")).display().to_string())
        .collect();
    let json = dir.join("report.json");
    let mut args: Vec<&str> = vec!["report", "--no-plot", "--json", json.to_str().unwrap()];
    args.extend(logs.iter().map(String::as_str));
    let report = millsim(&args);
    assert!(report.status.success(), "{}", text(&report));
    let reported: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for name in names {
        assert_eq!(metrics["runs"][name], reported["runs"][name], "{name}");
        assert_eq!(metrics["runs"][name]["outcome"], "completed");
    }
    // The plant's MJCF is the mismatched one, kept beside the outputs and in the log.
    let plant_xml = dir.join("table1_milling_robot_plant.xml");
    assert!(plant_xml.exists());
    let log = read_log(&dir.join("idpd.mcap")).unwrap();
    assert!(log
        .attachments
        .contains_key("table1_milling_robot_plant.xml"));
    // The table names every controller.
    let table = text(&compare);
    for name in names {
        assert!(table.contains(name), "{table}");
    }
}

#[test]
fn bad_sensing_mismatch_and_set_values_are_refused_by_key() {
    let dir = scratch("sensing", "bad");
    let out = dir.to_str().unwrap();
    for (sets, needle) in [
        (
            vec!["sensing.mode=encoder", "sensing.counts_per_rev=0"],
            "sensing.counts_per_rev",
        ),
        (
            vec!["sensing.mode=encoder", "sensing.noise_rad=nan"],
            "sensing.noise_rad",
        ),
        (
            vec!["sensing.mode=encoder", "sensing.delay_steps=-1"],
            "sensing.delay_steps",
        ),
        (vec!["sensing.mode=gyro"], "sensing.mode"),
        (vec!["sensing.gear_ratio=10"], "sensing.gear_ratio"),
        (
            vec!["plant.viscous_friction_nms_per_rad=-5"],
            "plant.viscous_friction_nms_per_rad",
        ),
        (vec!["plant.mass_scale=[1, 1]"], "plant.mass_scale"),
        (vec!["plant.payload_mass_kg=nan"], "plant.payload_mass_kg"),
        // An encoder counts whole steps (1.5 counts ran and diverged, blaming the gains).
        (
            vec!["sensing.mode=encoder", "sensing.counts_per_rev=1.5"],
            "must be a whole number of counts per revolution",
        ),
        // The array of the wrong length is the one named.
        (
            vec!["start.initial_offset_rad=[0.1, 0.1]"],
            "`start.initial_offset_rad` = 2 values",
        ),
        // A payload key without a mass is named itself; a centre of mass far beyond the
        // tool by its key (its parallel-axis inertia overflowed with no key named).
        (
            vec!["plant.payload_inertia_kg_m2=[1,1,1,0,0,0]"],
            "`plant.payload_inertia_kg_m2` = set: a payload needs plant.payload_mass_kg",
        ),
        (
            vec!["plant.payload_mass_kg=5", "plant.payload_com_m=[1e300,0,0]"],
            "`plant.payload_com_m` = [1e300, 0.0, 0.0]",
        ),
        (
            vec!["controller.dob_gain_per_s=20000"],
            "controller.dob_gain_per_s",
        ),
        (
            vec!["controller.rls_forgetting=1.5"],
            "controller.rls_forgetting",
        ),
        (
            vec![
                "plant.joint_stiffness_nm_per_rad=-1",
                "plant.armature_kg_m2=1",
            ],
            "plant.joint_stiffness_nm_per_rad",
        ),
        (
            vec!["plant.joint_stiffness_nm_per_rad=1e6"],
            "plant.armature_kg_m2",
        ),
        (
            vec!["plant.joint_spring_damping_nms_per_rad=10"],
            "plant.joint_spring_damping_nms_per_rad",
        ),
        (
            vec!["sensing.mode=encoder", "sensing.velocity_estimate=magic"],
            "sensing.velocity_estimate",
        ),
        (vec!["timing.nosuch=1"], "timing.nosuch"),
        (vec!["nosuch.key=1"], "nosuch.key"),
    ] {
        let mut args = vec!["run", "--duration", "0.01", "--no-log", "--out", out];
        for set in &sets {
            args.push("--set");
            args.push(set);
        }
        let output = millsim(&args);
        let message = String::from_utf8_lossy(&output.stderr).to_string();
        assert_eq!(output.status.code(), Some(1), "{sets:?}: {}", text(&output));
        assert!(message.contains(needle), "{sets:?}: {message}");
        assert_eq!(message.trim().lines().count(), 1, "one line: {message}");
        assert!(!message.contains("panicked"), "{message}");
    }
    // `check --set` edits the stored scenario with the same checks.
    let baseline = dir.join("baseline");
    let run = millsim(&[
        "run",
        "--controller",
        "idpd",
        "--duration",
        "0.02",
        "--transient",
        "0.01",
        "--no-log",
        "--out",
        baseline.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let metrics = baseline.join("metrics.json");
    let output = millsim(&[
        "check",
        "--baseline",
        metrics.to_str().unwrap(),
        "--set",
        "sensing.moed=encoder",
    ]);
    let message = String::from_utf8_lossy(&output.stderr).to_string();
    assert_eq!(output.status.code(), Some(1), "{}", text(&output));
    assert!(message.contains("sensing.moed"), "{message}");
    // ... and a real change drifts: friction in the plant moves IDPD's metrics.
    let output = millsim(&[
        "check",
        "--baseline",
        metrics.to_str().unwrap(),
        "--set",
        "plant.viscous_friction_nms_per_rad=500",
    ]);
    assert_eq!(output.status.code(), Some(1), "{}", text(&output));
    assert!(text(&output).contains("drifted"), "{}", text(&output));
    // Not KEY=VALUE: a usage error of the command line (exit 2).
    let output = millsim(&["run", "--set", "sensing.mode", "--no-log", "--out", out]);
    assert_eq!(output.status.code(), Some(2), "{}", text(&output));
}

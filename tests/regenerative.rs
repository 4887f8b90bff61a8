//! Regenerative milling in the closed loop (`models/chatter_scenario.toml`): the tool modes
//! in the MuJoCo plant, the regenerative chip, the chatter metrics and plot of a run, the
//! scenario's lobes in the closed loop per controller, and the refusals of bad values.

use crate::common::{millsim, scratch, text};
use millsim::lockstep::coordinates::PlantCoordinates;
use millsim::scenario::Scenario;
use millsim::spatial::Wrench;
use std::path::{Path, PathBuf};

fn chatter_scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chatter_scenario.toml")
}

/// The scenario's plant with its tool modes (900 Hz, zeta 0.03, 2e7 N/m along x_E and y_E),
/// the arm's joints as the path starts, one mode displaced by 10 um and let go: the mode's
/// coordinate rings at its damped frequency and decays by its damping, each mode on its own
/// (the armature is the modal mass of that coordinate alone; the bodies' 1e-9 kg couple it
/// to the arm by ~1e-9). Tolerances: MuJoCo's Euler step shifts the frequency by
/// (omega_n dt)^2 / 24 = 8e-4 at dt = 25 us; zero crossings interpolated linearly over 20
/// periods, 308 steps per period, resolve it to ~1e-4.
#[test]
fn a_tool_mode_in_the_plant_rings_at_its_frequency_and_decays_by_its_damping() {
    let out = scratch("regenerative", "plant");
    let prepared =
        millsim::run::prepare_scenario(Scenario::load(&chatter_scenario()).unwrap(), out).unwrap();
    let mut plant = prepared.load_plant().unwrap();
    let dt = 2.5e-5;
    plant.set_timestep(dt).unwrap();
    let names = plant.info().joint_names.clone();
    let mode_dofs: Vec<usize> = names
        .iter()
        .enumerate()
        .filter(|(_, n)| n.starts_with("tool_mode_"))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(mode_dofs.len(), 2, "{names:?}");
    let coordinates = PlantCoordinates::of(&prepared.file.robot, &plant).unwrap();
    assert!(!coordinates.is_rigid());
    let (_, start) = prepared.path.reference(0.0);
    let q0: Vec<f64> = start.q.iter().take(6).copied().collect();
    let (mut q, qd) = coordinates.plant_state(&q0, &[0.0; 6], None);
    let ringing = mode_dofs[0];
    q[ringing] = 1e-5;
    plant.reset(&q, &qd).unwrap();
    let steps = (20.0 / 900.0 / dt) as usize + 400;
    let mut trace = Vec::with_capacity(steps);
    for _ in 0..steps {
        let sensors = plant.begin_step().unwrap().clone();
        trace.push((sensors.time, sensors.q[ringing], sensors.q[mode_dofs[1]]));
        // Motors hold nothing: only the modes' 22 ms are looked at, the arm sags by g t^2/2.
        plant.finish_step(&[0.0; 6], &Wrench::default()).unwrap();
    }
    // Upward zero crossings, interpolated.
    let crossings: Vec<f64> = trace
        .windows(2)
        .filter(|w| w[0].1 < 0.0 && w[1].1 >= 0.0)
        .map(|w| w[0].0 + (w[1].0 - w[0].0) * (-w[0].1) / (w[1].1 - w[0].1))
        .collect();
    assert!(crossings.len() >= 20, "{} crossings", crossings.len());
    let periods = crossings.len() - 1;
    let measured_hz = periods as f64 / (crossings[periods] - crossings[0]);
    let zeta: f64 = 0.03;
    let damped_hz = 900.0 * (1.0 - zeta * zeta).sqrt();
    assert!(
        (measured_hz - damped_hz).abs() < 2e-3 * damped_hz,
        "{measured_hz} Hz against {damped_hz} Hz"
    );
    // Peaks one period apart fall by exp(-2 pi zeta / sqrt(1 - zeta^2)).
    let peaks: Vec<f64> = trace
        .windows(3)
        .filter(|w| w[1].1 > w[0].1 && w[1].1 >= w[2].1 && w[1].1 > 0.0)
        .map(|w| w[1].1)
        .collect();
    let ratio = (peaks[10] / peaks[0]).powf(0.1);
    let expected = (-std::f64::consts::TAU * zeta / (1.0 - zeta * zeta).sqrt()).exp();
    assert!(
        (ratio - expected).abs() < 0.01 * expected,
        "decay per period {ratio} against {expected}"
    );
    // The other mode (y_E) is not excited by the first beyond coupling through 1e-9 kg.
    let other = trace.iter().fold(0.0f64, |m, t| m.max(t.2.abs()));
    assert!(other < 1e-10, "the y mode moved by {other:e} m");
}

fn chatter_of(metrics: &Path) -> serde_json::Value {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(metrics).unwrap()).unwrap();
    let runs = &json["runs"];
    let run = runs
        .as_array()
        .and_then(|a| a.first())
        .or_else(|| runs.as_object().and_then(|o| o.values().next()))
        .unwrap();
    run["chatter"].clone()
}

/// IDPD on the chatter scenario at 1946 rpm: 4 mm does not chatter, 9 mm does, at the tool
/// mode's frequency (measured: the closed loop's boundary at 6.83 mm, chatter at 888 Hz;
/// docs/chatter.md). The run writes its chatter metrics to metrics.json and to the log's
/// outcome, and the vibration plot beside them.
#[test]
fn the_regenerative_chip_chatters_past_the_boundary_and_not_below() {
    let dir = scratch("regenerative", "runs");
    let scenario = chatter_scenario();
    let run = |depth: &str, out: &Path, log: bool| {
        let mut args = vec![
            "run",
            "--scenario",
            scenario.to_str().unwrap(),
            "--controller",
            "idpd",
            "--set",
            depth,
            "--set",
            "process.spindle_rpm=1946",
            "--out",
            out.to_str().unwrap(),
        ];
        if !log {
            args.push("--no-log");
        }
        let output = millsim(&args);
        assert!(output.status.success(), "{}", text(&output));
        text(&output)
    };
    let shallow = dir.join("shallow");
    let printed = run("process.axial_depth_mm=4", &shallow, true);
    assert!(printed.contains("growth per tooth period"), "{printed}");
    let stable = chatter_of(&shallow.join("metrics.json"));
    assert_eq!(stable["chatter"], false, "{stable}");
    assert!(
        stable["growth_per_tooth"].as_f64().unwrap() < 1.0,
        "{stable}"
    );
    assert!(shallow.join("vibration_idpd.png").is_file());
    let log = millsim::log::read::read_log(&shallow.join("idpd.mcap")).unwrap();
    let logged: serde_json::Value = serde_json::from_str(&log.info.outcome["chatter"]).unwrap();
    assert_eq!(
        logged, stable,
        "the log's outcome carries the run's chatter metrics"
    );

    let deep = dir.join("deep");
    run("process.axial_depth_mm=9", &deep, false);
    let chatter = chatter_of(&deep.join("metrics.json"));
    assert_eq!(chatter["chatter"], true, "{chatter}");
    assert!(
        chatter["growth_per_tooth"].as_f64().unwrap() > 1.01,
        "{chatter}"
    );
    let f = chatter["chatter_frequency_hz"].as_f64().unwrap();
    assert!((800.0..1000.0).contains(&f), "chatter at {f} Hz");
    assert!(
        chatter["surface_waviness_mm"].as_f64().unwrap()
            > 10.0 * stable["surface_waviness_mm"].as_f64().unwrap(),
        "{chatter} vs {stable}"
    );
}

/// The default scenario has no `[process]` and no tool modes: no chatter metrics, no
/// vibration plot (its metrics and log are checked byte for byte by `defaults_unchanged`).
#[test]
fn a_run_without_regeneration_reports_no_chatter() {
    let out = scratch("regenerative", "plain");
    let output = millsim(&[
        "run",
        "--duration",
        "0.2",
        "--no-log",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", text(&output));
    assert!(chatter_of(&out.join("metrics.json")).is_null());
    assert!(!out.join("vibration_idpd-hc.png").exists());
}

/// The scenario's lobes in the closed loop at its own speed: one line per controller, and
/// the boundary each reports is one a run confirms, 10% under it stable, 10% over it
/// chattering.
#[test]
fn closed_loop_lobes_per_controller_are_confirmed_by_runs() {
    let dir = scratch("regenerative", "lobes");
    let json = dir.join("lobes.json");
    let plot = dir.join("lobes.png");
    let scenario = chatter_scenario();
    let output = millsim(&[
        "lobes",
        "--scenario",
        scenario.to_str().unwrap(),
        "--method",
        "time",
        "--controllers",
        "idpd,idpd-dob",
        "--rpm",
        "1946",
        "--time-tolerance",
        "0.05",
        "--json",
        json.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", text(&output));
    assert!(plot.is_file());
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let methods = doc["methods"].as_array().unwrap();
    assert_eq!(methods.len(), 2);
    for (method, controller) in methods.iter().zip(["idpd", "idpd-dob"]) {
        assert_eq!(method["method"], "time");
        assert_eq!(method["controller"], controller);
        let depth = method["points"][0]["critical_depth_mm"].as_f64().unwrap();
        for (factor, chatters) in [(0.9, false), (1.1, true)] {
            let out = dir.join(format!("{controller}-{factor}"));
            let set = format!("process.axial_depth_mm={}", depth * factor);
            let run = millsim(&[
                "run",
                "--scenario",
                scenario.to_str().unwrap(),
                "--controller",
                controller,
                "--set",
                &set,
                "--set",
                "process.spindle_rpm=1946",
                "--no-log",
                "--out",
                out.to_str().unwrap(),
            ]);
            assert!(run.status.success(), "{}", text(&run));
            let metrics = chatter_of(&out.join("metrics.json"));
            let diverged = text(&run).contains("diverged");
            assert_eq!(
                metrics["chatter"].as_bool().unwrap_or(false) || diverged,
                chatters,
                "{controller} at {factor} x {depth} mm: {metrics}"
            );
        }
    }
}

/// Bad values of the new keys name the key and the fix.
#[test]
fn bad_tool_modes_and_process_keys_are_refused_by_name() {
    let scenario = chatter_scenario();
    for (set, needle) in [
        ("plant.tool_modes=[\"feed:900:0.03\"]", "plant.tool_modes"),
        ("plant.tool_modes=[\"axial:900:0.03:2e7\"]", "'axial'"),
        ("plant.tool_modes=[]", "at least one mode"),
        ("process.axial_depth_mm=-1", "process.axial_depth_mm"),
        ("process.spindle_rpm=nan", "process.spindle_rpm"),
        ("timing.plant_dt_s=1e-4", "set timing.plant_dt_s to at most"),
    ] {
        let output = millsim(&[
            "run",
            "--scenario",
            scenario.to_str().unwrap(),
            "--set",
            set,
            "--no-log",
            "--out",
            scratch("regenerative", "refused").to_str().unwrap(),
        ]);
        // A bad scenario value exits 1, as every other (tests/malformed_inputs.rs).
        assert_eq!(output.status.code(), Some(1), "{set}: {}", text(&output));
        assert!(text(&output).contains(needle), "{set}: {}", text(&output));
    }
}

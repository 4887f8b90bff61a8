//! Stability lobes on the single-mode benchmark of Insperger & Stepan (2004): two teeth,
//! Kt = 6e8 N/m^2, Kn = 2e8 N/m^2, one mode in the feed direction of 922 Hz, zeta 0.011,
//! modal mass 0.03993 kg (k = m w_n^2 = 1.340049648e6 N/m), down milling, slotting and 5%
//! radial immersion. What SDM must show: convergence in the number of intervals, the Hopf
//! lobes of ZOA where ZOA is close to exact, the flip lobes ZOA misses; and the command's
//! output and refusals.

use crate::common::{millsim, scratch, text};
use millsim::chatter::lobes::{sdm_point, LobeSearch};
use millsim::chatter::sdm::ModalSystem;
use millsim::chatter::{zoa, ChatterKind, Direction, Milling, ModalTool, StabilityCut, ToolMode};

const STIFFNESS: f64 = 1.340049648e6;

fn tool() -> ModalTool {
    ModalTool::new(vec![ToolMode {
        direction: Direction::Feed,
        natural_frequency_hz: 922.0,
        damping_ratio: 0.011,
        stiffness_n_per_m: STIFFNESS,
    }])
    .unwrap()
}

fn cut(radial_immersion: f64) -> StabilityCut {
    StabilityCut {
        teeth: 2,
        kt: 6e8,
        kn: 2e8,
        radial_immersion,
        milling: Milling::Down,
    }
}

/// SDM's critical depth (mm) and kind at one speed.
fn sdm(rho: f64, rpm: f64, intervals: usize) -> (f64, ChatterKind) {
    let tool = tool();
    let structure = tool.structure();
    let point = sdm_point(
        &ModalSystem::new(&structure),
        &structure,
        &cut(rho),
        rpm,
        intervals,
        10e-3,
        &LobeSearch::default(),
    );
    (point.critical_depth_mm.unwrap(), point.kind.unwrap())
}

/// Second order: doubling the intervals from 400 to 800 changes the depth by under 0.5%
/// at Hopf and flip boundaries of each immersion (measured: 0.003% to 0.25%; from 100
/// to 200 the same speeds change by up to 3.8%, docs/chatter.md).
#[test]
fn sdm_converges_to_half_a_percent_between_400_and_800_intervals() {
    for (rho, rpm, kind) in [
        (1.0, 8000.0, ChatterKind::Hopf),
        (1.0, 11_700.0, ChatterKind::Hopf),
        (1.0, 19_000.0, ChatterKind::Flip),
        (0.05, 12_000.0, ChatterKind::Hopf),
        (0.05, 7700.0, ChatterKind::Flip),
        (0.05, 16_000.0, ChatterKind::Flip),
    ] {
        let (coarse, coarse_kind) = sdm(rho, rpm, 400);
        let (fine, fine_kind) = sdm(rho, rpm, 800);
        assert_eq!(
            (coarse_kind, fine_kind),
            (kind, kind),
            "rho {rho} at {rpm} rpm"
        );
        let change = (fine - coarse).abs() / fine;
        assert!(
            change < 5e-3,
            "rho {rho} at {rpm} rpm: {coarse} mm (k 400) vs {fine} mm (k 800)"
        );
    }
}

/// Slotting, on the Hopf lobes: ZOA under SDM by at most 7% (measured 3.4% to 6.4% at
/// these speeds). One mode in the feed direction sees the harmonics of h(t), which are
/// larger than its mean in a slot (amplitude sqrt(Kt^2 + Kn^2) / 2 against Kn / 2), and the
/// mean is all ZOA keeps: it is close, and conservative, not exact.
#[test]
fn zoa_is_close_to_sdm_on_the_hopf_lobes_of_a_slot() {
    let tool = tool();
    let curves = zoa::lobe_curves(&tool.structure(), &cut(1.0), 50, 20_000);
    for rpm in [7500.0, 10_200.0, 15_000.0, 16_000.0] {
        let zoa_depth = zoa::critical_depth(&curves, rpm).unwrap().depth_m * 1e3;
        let (sdm_depth, kind) = sdm(1.0, rpm, 400);
        assert_eq!(kind, ChatterKind::Hopf, "{rpm} rpm");
        let gap = (sdm_depth - zoa_depth) / sdm_depth;
        assert!(
            gap > 0.0 && gap < 0.07,
            "{rpm} rpm: zoa {zoa_depth} mm, sdm {sdm_depth} mm ({:.2}%)",
            gap * 100.0
        );
    }
}

/// Where ZOA is exact: a slot with four teeth and the same mode in both directions. The
/// harmonics of sum_j H(phi_j) cancel over four evenly spaced teeth in a slot (H(t) is
/// constant), so SDM must converge to ZOA: 2e-5 at 800 intervals (measured 2e-6 to 6e-6;
/// 3.8e-5 at 400, 0.5% at 40).
#[test]
fn sdm_converges_to_zoa_where_the_directional_matrix_is_constant() {
    let mode = tool().modes[0];
    let tool = ModalTool::new(vec![
        mode,
        ToolMode {
            direction: Direction::Normal,
            ..mode
        },
    ])
    .unwrap();
    let cut = StabilityCut {
        teeth: 4,
        ..cut(1.0)
    };
    let structure = tool.structure();
    let curves = zoa::lobe_curves(&structure, &cut, 50, 20_000);
    let system = ModalSystem::new(&structure);
    for rpm in [5000.0, 8000.0, 12_000.0] {
        let zoa_depth = zoa::critical_depth(&curves, rpm).unwrap().depth_m;
        let point = sdm_point(
            &system,
            &structure,
            &cut,
            rpm,
            800,
            1e-3,
            &LobeSearch::default(),
        );
        let sdm_depth = point.critical_depth_mm.unwrap() * 1e-3;
        assert_eq!(point.kind, Some(ChatterKind::Hopf));
        assert!(
            (sdm_depth - zoa_depth).abs() < 2e-5 * zoa_depth,
            "{rpm} rpm: zoa {zoa_depth} m, sdm {sdm_depth} m"
        );
    }
}

/// 5% immersion: between the Hopf lobes SDM finds flip boundaries far under ZOA's, which
/// cannot see them (its mean loses the period of the interrupted cut).
#[test]
fn zoa_misses_the_flip_lobes_of_low_immersion() {
    let tool = tool();
    let curves = zoa::lobe_curves(&tool.structure(), &cut(0.05), 50, 20_000);
    for rpm in [10_500.0, 16_000.0, 17_500.0] {
        let zoa_depth = zoa::critical_depth(&curves, rpm).unwrap().depth_m * 1e3;
        let (sdm_depth, kind) = sdm(0.05, rpm, 400);
        assert_eq!(kind, ChatterKind::Flip, "{rpm} rpm");
        assert!(
            sdm_depth < 0.8 * zoa_depth,
            "{rpm} rpm: sdm flip at {sdm_depth} mm, zoa {zoa_depth} mm"
        );
    }
}

#[test]
fn the_command_writes_the_points_as_json_and_a_plot() {
    let dir = scratch("lobes", "command");
    let json = dir.join("benchmark.json");
    let plot = dir.join("benchmark.png");
    let mode = format!("feed:922:0.011:{STIFFNESS}");
    let out = millsim(&[
        "lobes",
        "--mode",
        &mode,
        "--teeth",
        "2",
        "--kt",
        "6e8",
        "--kn",
        "2e8",
        "--radial-immersion",
        "0.05",
        "--rpm",
        "12000,16000",
        "--method",
        "zoa,sdm",
        "--max-depth-mm",
        "10",
        "--json",
        json.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out));
    let document: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let points = document["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    // The first method's points on top (zoa), each method's under "methods".
    assert_eq!(document["methods"][0]["method"], "zoa");
    assert_eq!(document["methods"][1]["method"], "sdm");
    let sdm_points = document["methods"][1]["points"].as_array().unwrap();
    assert_eq!(sdm_points[0]["rpm"], 12000.0);
    assert_eq!(sdm_points[0]["kind"], "hopf");
    assert_eq!(sdm_points[1]["kind"], "flip");
    let depth = sdm_points[1]["critical_depth_mm"].as_f64().unwrap();
    let (expected, _) = sdm(0.05, 16_000.0, 200);
    assert!(
        (depth - expected).abs() < 1e-12 * expected,
        "{depth} vs {expected}"
    );
    assert!(
        document["methods"][1]["convergence"]["max_relative_change"]
            .as_f64()
            .unwrap()
            < 0.05
    );
    let png = std::fs::read(&plot).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(text(&out).contains("flip"));
}

#[test]
fn bad_lobes_inputs_exit_2_naming_the_value() {
    let base = [
        "lobes",
        "--teeth",
        "2",
        "--kt",
        "6e8",
        "--kn",
        "2e8",
        "--radial-immersion",
        "0.5",
    ];
    for (extra, needle) in [
        (vec!["--mode", "feed:922:0.011", "--rpm", "1000"], "4"),
        (
            vec!["--mode", "side:922:0.011:1e6", "--rpm", "1000"],
            "'side'",
        ),
        (vec!["--mode", "feed:922:-0.1:1e6", "--rpm", "1000"], "ZETA"),
        (vec!["--mode", "feed:922:0.011:1e6"], "--rpm"),
        (vec!["--mode", "feed:922:0.011:1e6", "--rpm", "-5"], "-5"),
        (
            vec!["--mode", "feed:922:0.011:1e6", "--rpm-range", "9:1:1"],
            "9:1:1",
        ),
        (
            vec![
                "--mode",
                "feed:922:0.011:1e6",
                "--rpm",
                "1000",
                "--max-depth-mm",
                "nan",
            ],
            "NaN",
        ),
        (
            vec![
                "--mode",
                "feed:922:0.011:1e6",
                "--rpm",
                "1000",
                "--mark-depth-mm",
                "nan",
            ],
            "--mark-depth-mm NaN",
        ),
        (
            vec![
                "--mode",
                "feed:922:0.011:1e6",
                "--rpm",
                "1000",
                "--plot",
                "x.gif",
            ],
            "gif",
        ),
        (
            vec![
                "--mode",
                "feed:922:0.011:1e6",
                "--mode",
                "normal:922:0.011:1e6",
                "--rpm",
                "1000",
                "--method",
                "time",
                "--observed-periods",
                "20",
            ],
            "at least 60",
        ),
    ] {
        let mut args: Vec<&str> = base.to_vec();
        args.extend(extra.iter().copied());
        let out = millsim(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", text(&out));
        assert!(text(&out).contains(needle), "{args:?}: {}", text(&out));
        assert!(!text(&out).contains("panicked"), "{}", text(&out));
    }
    let out = millsim(&[
        "lobes",
        "--teeth",
        "2",
        "--kt",
        "6e8",
        "--kn",
        "2e8",
        "--radial-immersion",
        "1.5",
        "--mode",
        "feed:922:0.011:1e6",
        "--rpm",
        "1000",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out).contains("--radial-immersion = 1.5"),
        "{}",
        text(&out)
    );
}

mod time_domain {
    //! `--method time`: the modal tool as a MuJoCo plant under the regenerative force.

    use super::*;
    use millsim::chatter::time_domain::{ModalPlant, TimeDomainOptions};

    /// The time-domain boundary, bisected from SDM's.
    fn time(
        plant: &mut ModalPlant,
        rho: f64,
        rpm: f64,
        options: &TimeDomainOptions,
    ) -> (f64, ChatterKind) {
        let (guess, _) = sdm(rho, rpm, 200);
        let b = plant
            .critical_depth(&cut(rho), rpm, guess * 1e-3, options)
            .unwrap()
            .expect("a boundary near SDM's");
        (b.critical_depth_m * 1e3, b.kind)
    }

    /// Within 0.5% of SDM (k = 800) at three speeds of each immersion, a flip and a Hopf
    /// boundary among each, and of the same kind (the issue asks 2%; measured 0.03% to
    /// 0.30%: the bisection's 0.1%, SDM's discretization and the plant step's share).
    #[test]
    fn the_mujoco_plant_chatters_where_sdm_says() {
        let mut plant = ModalPlant::new(&tool()).unwrap();
        let options = TimeDomainOptions::default();
        for (rho, rpm) in [
            (1.0, 8000.0),
            (1.0, 16_000.0),
            (1.0, 19_000.0),
            (0.05, 12_000.0),
            (0.05, 10_500.0),
            (0.05, 16_000.0),
        ] {
            let (sdm_depth, sdm_kind) = sdm(rho, rpm, 800);
            let (time_depth, time_kind) = time(&mut plant, rho, rpm, &options);
            assert_eq!(time_kind, sdm_kind, "rho {rho} at {rpm} rpm");
            let gap = (time_depth - sdm_depth).abs() / sdm_depth;
            assert!(
                gap < 5e-3,
                "rho {rho} at {rpm} rpm: time {time_depth} mm, sdm {sdm_depth} mm"
            );
        }
    }

    /// 0.9 times the boundary decays, 1.1 times grows; and halving the plant step moves the
    /// boundary by under 0.5%.
    #[test]
    fn below_the_boundary_the_vibration_decays_above_it_grows() {
        let mut plant = ModalPlant::new(&tool()).unwrap();
        let options = TimeDomainOptions::default();
        let (rho, rpm) = (0.05, 12_000.0);
        let (depth, _) = time(&mut plant, rho, rpm, &options);
        let below = plant
            .run(&cut(rho), rpm, 0.9 * depth * 1e-3, &options)
            .unwrap();
        let above = plant
            .run(&cut(rho), rpm, 1.1 * depth * 1e-3, &options)
            .unwrap();
        assert!(
            !below.grows() && below.multiplier.norm() < 0.99,
            "{below:?}"
        );
        assert!(above.grows() && above.multiplier.norm() > 1.01, "{above:?}");
        let default_step = plant.step_for(&cut(rho), rpm, &options);
        let halved = TimeDomainOptions {
            plant_step_s: Some(default_step / 2.0),
            ..options
        };
        assert!((plant.step_for(&cut(rho), rpm, &halved) - default_step / 2.0).abs() < 1e-18);
        let (fine, _) = time(&mut plant, rho, rpm, &halved);
        assert!(
            (fine - depth).abs() < 5e-3 * depth,
            "step {default_step} s: {depth} mm; half: {fine} mm"
        );
    }
}

mod robot {
    //! `--scenario`: the scenario's arm linearised at the path's start, motors held.

    use super::*;

    const ELASTIC: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/studies/robustness/14_elastic_joints.toml"
    );
    const PAPER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/paper_scenario.toml");

    /// The robustness study's elastic joints: six coordinates, their natural frequencies
    /// below the tooth-passing frequency (4 x 1946 rpm = 130 Hz), the cut from the scenario,
    /// and the verdict at the scenario's own speed and depth printed.
    #[test]
    fn the_elastic_robot_has_its_joints_as_the_structure_and_a_verdict() {
        let dir = scratch("lobes", "robot");
        let json = dir.join("robot.json");
        let out = millsim(&[
            "lobes",
            "--scenario",
            ELASTIC,
            "--rpm",
            "1946.146644127696",
            "--json",
            json.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", text(&out));
        let document: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let robot = &document["robot"];
        assert_eq!(robot["elastic_joints"].as_array().unwrap().len(), 6);
        let frequencies: Vec<f64> = robot["natural_frequencies_hz"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_f64().unwrap())
            .collect();
        assert_eq!(frequencies.len(), 6);
        assert!(frequencies.windows(2).all(|w| w[0] <= w[1]) && frequencies[0] > 1.0);
        assert!(frequencies[5] < 130.0, "{frequencies:?}");
        assert_eq!(document["cut"]["teeth"], 4);
        assert_eq!(robot["depth_of_cut_mm"], 3.0);
        let depth = document["points"][0]["critical_depth_mm"].as_f64().unwrap();
        assert!(depth > 3.0, "{depth}");
        assert!(
            text(&out).contains("against its depth of cut 3.0000 mm: stable"),
            "{}",
            text(&out)
        );
    }

    #[test]
    fn a_rigid_robot_needs_a_tool_mode_and_time_takes_the_scenarios_own() {
        let out = millsim(&["lobes", "--scenario", PAPER, "--rpm", "1946"]);
        assert_eq!(out.status.code(), Some(2), "{}", text(&out));
        assert!(
            text(&out).contains("rigid") && text(&out).contains("--mode"),
            "{}",
            text(&out)
        );
        let out = millsim(&[
            "lobes",
            "--scenario",
            PAPER,
            "--rpm",
            "1946",
            "--mode",
            "feed:900:0.03:2e7",
            "--method",
            "time",
        ]);
        // The closed loop runs the scenario's plant: --mode modes belong in its [plant].
        assert_eq!(out.status.code(), Some(2), "{}", text(&out));
        assert!(text(&out).contains("[plant] tool_modes"), "{}", text(&out));
        let out = millsim(&[
            "lobes",
            "--scenario",
            PAPER,
            "--rpm",
            "1946",
            "--mode",
            "feed:900:0.03:2e7",
        ]);
        assert!(out.status.success(), "{}", text(&out));
        assert!(
            text(&out).contains("elastic joints: none"),
            "{}",
            text(&out)
        );
    }
}

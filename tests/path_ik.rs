//! The tool path and its inverse kinematics on the Table 1 robot, over the whole default path:
//! FK(IK(x)) against x, the joint rates against finite differences of q_d, the branch, and
//! the refusals (out of reach, near a singularity, bad parameters by key).
//!
//! Tolerances (each stated where it is used): FK(IK) is checked to 1e-9 m and 1e-9 rad, the
//! acceptance bound; Newton stops at 1e-12, so the margin covers the table's interpolation
//! between nodes too.

use crate::common::model_with_line;
use millsim::model::robot_file::{self, RobotFile};
use millsim::path::{plan, PathError, PathSpec, PlannedPath, PoseIk, ToolHeading};
use nalgebra::Isometry3;

const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");

fn model_text() -> String {
    std::fs::read_to_string(MODEL).expect("model file")
}

fn load(text: &str) -> RobotFile {
    robot_file::parse(text, "test.toml").expect("robot sections parse")
}

fn default_plan() -> (RobotFile, PlannedPath) {
    let file = load(&model_text());
    let spec = PathSpec::from_file(&file, "table1_robot.toml").expect("path spec");
    let planned = plan(&file.robot, &spec, 100.0).expect("the default path plans");
    (file, planned)
}

fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        (a.rotation * b.rotation.inverse()).angle(),
    )
}

#[test]
fn fk_of_ik_reproduces_the_whole_default_path() {
    let (file, planned) = default_plan();
    let spec = &planned.spec;
    let mut ik = PoseIk::new(&file.robot, spec.ik_settings()).unwrap();
    let nodes = planned.joints.samples();
    // Every node of the table (one every 10 ms over the whole 86 s path).
    assert!(nodes.len() > 8000, "{} nodes", nodes.len());
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    for node in nodes {
        let (p, r) = pose_error(
            &ik.tool_pose(&node.q),
            &planned.tool.at(node.time).world_from_tool,
        );
        worst_p = worst_p.max(p);
        worst_r = worst_r.max(r);
    }
    println!("nodes: worst |p_d - FK(q_d)| = {worst_p:.3e} m, angle {worst_r:.3e} rad");
    assert!(worst_p < 1e-9 && worst_r < 1e-9);
    // Newton's own stopping rule is 1e-12; the report agrees with the recomputation.
    assert!(planned.report.max_position_residual < 1e-12);
    assert!(planned.report.max_orientation_residual < 1e-12);

    // Between the nodes, where the simulation samples the table (quintic Hermite): at the
    // midpoints and at the quarter points, the interpolated q_d still reproduces x_d.
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    for pair in nodes.windows(2) {
        for f in [0.25, 0.5, 0.75] {
            let t = pair[0].time + f * (pair[1].time - pair[0].time);
            let q = planned.joints.sample(t).q;
            let (p, r) = pose_error(&ik.tool_pose(&q), &planned.tool.at(t).world_from_tool);
            worst_p = worst_p.max(p);
            worst_r = worst_r.max(r);
        }
    }
    println!("between nodes: worst {worst_p:.3e} m, {worst_r:.3e} rad");
    assert!(worst_p < 1e-9 && worst_r < 1e-9);
}

#[test]
fn joint_rates_agree_with_central_differences_of_q_d() {
    // Exact IK (Newton to 1e-12) at t - h, t, t + h, against q'_d = J^-1 x'_d and
    // q''_d = J^-1 (x''_d - J' q'_d) at t.
    //
    // h = 1 ms. Truncation of the central difference of q is h^2/6 |q'''|, of q' it is
    // h^2/6 |q''''|; on this path |q'''| < 0.1 rad/s^3 and |q''''| < 1 rad/s^4 (the ramps'
    // s'''' is 60 v_r / T^3 = 0.4 m/s^4 against lever arms of ~1 m), so both are below
    // 2e-7. Newton's residual (<= 1e-12 m) moves q by < 1e-11 rad, which the differences
    // divide by 2h and h^2: 5e-9 rad/s and 1e-5 rad/s^2 for the second difference of q.
    // Tolerances: 1e-7 rad/s for q'_d, 1e-6 rad/s^2 for q''_d against the difference of
    // q'_d, 2e-5 rad/s^2 against the second difference of q_d.
    let (file, planned) = default_plan();
    let mut ik = PoseIk::new(&file.robot, planned.spec.ik_settings()).unwrap();
    let h = 1e-3;
    let duration = planned.duration();
    let mut solve = |t: f64| {
        let x = planned.tool.at(t);
        let mut q = planned.joints.sample(t).q;
        assert!(ik.solve(&x.world_from_tool, &mut q).converged);
        let rates = ik.rates(&q, &x.twist, &x.acceleration).unwrap();
        (q, rates)
    };
    // The ramps (where s'' and s''' are not zero) densely, the cruise every 2 s, and the
    // instants around the ramp ends.
    let mut times: Vec<f64> = (1..40).map(|i| i as f64 * 0.025).collect();
    times.extend((1..43).map(|i| i as f64 * 2.0));
    times.extend((1..40).map(|i| duration - i as f64 * 0.025));
    times.extend([
        1.0 - 2e-4,
        1.0 + 2e-4,
        duration - 1.0 - 2e-4,
        duration - 1.0 + 2e-4,
    ]);
    let (mut worst_qd, mut worst_qdd, mut worst_qdd2) = (0.0f64, 0.0f64, 0.0f64);
    for &t in &times {
        let (q_minus, r_minus) = solve(t - h);
        let (q, r) = solve(t);
        let (q_plus, r_plus) = solve(t + h);
        let qd_fd = (q_plus - q_minus) / (2.0 * h);
        let qdd_fd = (r_plus.qd - r_minus.qd) / (2.0 * h);
        let qdd_fd2 = (q_plus - 2.0 * q + q_minus) / (h * h);
        worst_qd = worst_qd.max((qd_fd - r.qd).amax());
        worst_qdd = worst_qdd.max((qdd_fd - r.qdd).amax());
        worst_qdd2 = worst_qdd2.max((qdd_fd2 - r.qdd).amax());
    }
    println!(
        "worst |FD - analytic|: q'_d {worst_qd:.3e} rad/s, q''_d {worst_qdd:.3e} rad/s^2 \
         (from q'_d), {worst_qdd2:.3e} rad/s^2 (second difference of q_d)"
    );
    assert!(worst_qd < 1e-7);
    assert!(worst_qdd < 1e-6);
    assert!(worst_qdd2 < 2e-5);

    // The table's sampled q'_d and q''_d are the derivatives of its sampled q_d (the
    // quintic Hermite pieces): same step, same reasoning, between the nodes.
    let (mut worst_qd, mut worst_qdd) = (0.0f64, 0.0f64);
    for i in 0..400 {
        let t = 0.5 + (duration - 1.0) * i as f64 / 400.0 + 0.0037;
        let (a, c, z) = (
            planned.joints.sample(t - h),
            planned.joints.sample(t),
            planned.joints.sample(t + h),
        );
        worst_qd = worst_qd.max(((z.q - a.q) / (2.0 * h) - c.qd).amax());
        worst_qdd = worst_qdd.max(((z.qd - a.qd) / (2.0 * h) - c.qdd).amax());
    }
    println!("table: q'_d {worst_qd:.3e} rad/s, q''_d {worst_qdd:.3e} rad/s^2");
    assert!(worst_qd < 1e-7 && worst_qdd < 1e-6);
}

#[test]
fn rates_with_a_turning_tool_agree_with_central_differences() {
    // x_E along the feed: E turns about its axis, so omega and alpha of x'_d and x''_d are
    // not zero and J' q'_d has angular terms. The default margin refuses this path (see
    // below); with the check lowered, compare where J is well conditioned
    // (sigma_min > 0.2), at h = 1e-4 s: the joints move up to ~1 rad/s and
    // |q'''| ~ 10 rad/s^3 there, truncation 2e-8 rad/s; Newton's 1e-11 rad over 2h is
    // 5e-8 rad/s. Tolerances 1e-6 relative to max(1, |q'_d|) and 1e-4 rad/s^2 for q''_d.
    let file = load(&model_with_line(
        "path",
        "tool_heading",
        "tool_heading = \"feed\"",
    ));
    let mut spec = PathSpec::from_file(&file, "test.toml").unwrap();
    spec.singular_value_margin = 1e-4;
    let planned = plan(&file.robot, &spec, 50.0).expect("plans with the margin lowered");
    let mut ik = PoseIk::new(&file.robot, spec.ik_settings()).unwrap();
    let h = 1e-4;
    let mut solve = |t: f64| {
        let x = planned.tool.at(t);
        let mut q = planned.joints.sample(t).q;
        assert!(ik.solve(&x.world_from_tool, &mut q).converged);
        (q, ik.rates(&q, &x.twist, &x.acceleration).unwrap())
    };
    let mut compared = 0;
    let (mut worst_qd, mut worst_qdd) = (0.0f64, 0.0f64);
    for i in 1..300 {
        let t = planned.duration() * i as f64 / 300.0;
        let (_, r) = solve(t);
        if r.sigma_min < 0.2 {
            continue;
        }
        let (q_minus, r_minus) = solve(t - h);
        let (q_plus, r_plus) = solve(t + h);
        let scale = r.qd.amax().max(1.0);
        worst_qd = worst_qd.max(((q_plus - q_minus) / (2.0 * h) - r.qd).amax() / scale);
        worst_qdd = worst_qdd.max(((r_plus.qd - r_minus.qd) / (2.0 * h) - r.qdd).amax());
        compared += 1;
    }
    println!(
        "turning tool, {compared} times: q'_d {worst_qd:.3e} (relative), \
         q''_d {worst_qdd:.3e} rad/s^2"
    );
    assert!(compared > 100);
    assert!(worst_qd < 1e-6 && worst_qdd < 1e-4);
}

#[test]
fn the_branch_never_changes_and_q_d_is_continuous() {
    let (file, planned) = default_plan();
    let mut ik = PoseIk::new(&file.robot, planned.spec.ik_settings()).unwrap();
    let nodes = planned.joints.samples();
    for node in nodes {
        assert_eq!(
            ik.branch_indicators(&node.q).branch(),
            planned.spec.branch,
            "t = {}",
            node.time
        );
    }
    // Between nodes 10 ms apart no joint moves more than its peak speed allows.
    let peak = planned
        .report
        .peak_qd
        .iter()
        .map(|l| l.value)
        .fold(0.0, f64::max);
    for pair in nodes.windows(2) {
        let step = (pair[1].q - pair[0].q).amax();
        assert!(step <= peak * (pair[1].time - pair[0].time) * 1.01 + 1e-12);
    }
    // The path starts and ends at rest: q'_d = q''_d = 0 at both ends (x'_d = x''_d = 0).
    for node in [&nodes[0], &nodes[nodes.len() - 1]] {
        assert!(node.qd.amax() < 1e-15 && node.qdd.amax() < 1e-15);
    }
    // The reported margin to singularities: the default path is well conditioned.
    assert!(planned.report.sigma_min.value > 0.5);
    println!(
        "sigma_min {:.4} at {}; peak |q'_d| {peak:.5} rad/s",
        planned.report.sigma_min.value, planned.report.sigma_min.place
    );
}

#[test]
fn a_workpiece_out_of_reach_is_refused_naming_the_key() {
    let text = model_with_line(
        "workpiece",
        "top_face_center_mm",
        "top_face_center_mm = [6296.6, -136.0, 765.0]",
    );
    let file = load(&text);
    let spec = PathSpec::from_file(&file, "test.toml").unwrap();
    match plan(&file.robot, &spec, 100.0) {
        Err(e @ PathError::OutOfReach { .. }) => {
            let message = e.to_string();
            assert!(
                message.contains("workpiece.top_face_center_mm"),
                "{message}"
            );
            assert!(message.contains("t = 0.000 s"), "{message}");
        }
        other => panic!("expected OutOfReach, got {other:?}"),
    }
    // Within the reach bound but still beyond what the arm reaches with the tool vertical:
    // Newton does not converge, and the message names the same key.
    let text = model_with_line(
        "workpiece",
        "top_face_center_mm",
        "top_face_center_mm = [2596.6, -136.0, 765.0]",
    );
    let file = load(&text);
    let spec = PathSpec::from_file(&file, "test.toml").unwrap();
    match plan(&file.robot, &spec, 100.0) {
        Err(e @ PathError::Unreachable { .. }) => {
            assert!(
                e.to_string().contains("workpiece.top_face_center_mm"),
                "{e}"
            );
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
}

#[test]
fn a_path_without_a_workpiece_box_is_refused_naming_the_section() {
    let mut table: toml::Table = toml::from_str(&model_text()).unwrap();
    table.remove("workpiece");
    let without = toml::to_string(&table).unwrap();
    let only_material = format!("{without}\n[workpiece]\nmaterial = \"Ti6Al4V\"\n");
    for text in [without, only_material] {
        match PathSpec::from_file(&load(&text), "test.toml") {
            Err(e @ PathError::Model(_)) => {
                let message = e.to_string();
                assert!(
                    message.contains("test.toml") && message.contains("`[workpiece]`"),
                    "{message}"
                );
            }
            other => panic!("expected a model error, got {other:?}"),
        }
    }
}

#[test]
fn a_tool_turning_with_the_feed_is_refused_near_the_wrist_singularity() {
    // The reason for the default `tool_heading = "fixed"`: turning E with the feed swings
    // the wrist centre around the tip once per turn and through theta_5 ~ 0.
    let file = load(&model_with_line(
        "path",
        "tool_heading",
        "tool_heading = \"feed\"",
    ));
    let spec = PathSpec::from_file(&file, "test.toml").unwrap();
    assert_eq!(spec.heading, ToolHeading::Feed);
    match plan(&file.robot, &spec, 100.0) {
        Err(e @ PathError::NearSingular { .. }) => {
            let message = e.to_string();
            assert!(message.contains("path.singular_value_margin"), "{message}");
            assert!(message.contains("mm along the path"), "{message}");
        }
        other => panic!("expected NearSingular, got {other:?}"),
    }
}

#[test]
fn nan_and_negative_path_parameters_are_refused_by_key() {
    let cases = [
        (
            "path",
            "start_radius_mm",
            "start_radius_mm = nan",
            "path.start_radius_mm",
        ),
        (
            "path",
            "end_radius_mm",
            "end_radius_mm = -15.0",
            "path.end_radius_mm",
        ),
        (
            "path",
            "end_radius_mm",
            "end_radius_mm = 30.0",
            "path.end_radius_mm",
        ),
        ("path", "ramp_up_s", "ramp_up_s = -1.0", "path.ramp_up_s"),
        (
            "path",
            "ramp_down_s",
            "ramp_down_s = nan",
            "path.ramp_down_s",
        ),
        ("path", "ramp_up_s", "ramp_up_s = 0.0", "path.ramp_up_s"),
        (
            "path",
            "start_angle_deg",
            "start_angle_deg = inf",
            "path.start_angle_deg",
        ),
        (
            "path",
            "fixed_heading_deg",
            "fixed_heading_deg = nan",
            "path.fixed_heading_deg",
        ),
        (
            "path",
            "singular_value_margin",
            "singular_value_margin = -0.05",
            "path.singular_value_margin",
        ),
        (
            "path",
            "characteristic_length_mm",
            "characteristic_length_mm = nan",
            "path.characteristic_length_mm",
        ),
        ("path", "turn", "turn = \"sideways\"", "path.turn"),
        ("path", "elbow", "elbow = \"sideways\"", "path.elbow"),
        (
            "path",
            "start_radius_mm",
            "start_radius_mm = 99.0",
            "path.start_radius_mm",
        ),
        ("path", "ramp_up_s", "ramp_up_s = 1e6", "path.ramp_up_s"),
        (
            "path",
            "start_radius_mm",
            "start_radius_mm = 25.0\npitch_mm = -2.2",
            "path.pitch_mm",
        ),
        (
            "path",
            "start_radius_mm",
            "start_radius_mm = 25.0\ntip_depth_mm = nan",
            "path.tip_depth_mm",
        ),
        (
            "workpiece",
            "size_mm",
            "size_mm = [200.0, nan, 50.0]",
            "workpiece.size_mm[1]",
        ),
        (
            "process",
            "radial_width_mm",
            "radial_width_mm = -2.2",
            "process.radial_width_mm",
        ),
    ];
    for (section, key, line, expected) in cases {
        let file = load(&model_with_line(section, key, line));
        match PathSpec::from_file(&file, "test.toml") {
            Err(e) => {
                let message = e.to_string();
                assert!(
                    message.contains(&format!("`{expected}`")),
                    "{line}: {message}"
                );
            }
            Ok(_) => panic!("{line} was accepted"),
        }
    }
    // A seed on another branch than the declared one.
    let file = load(&model_with_line(
        "path",
        "seed_joint_deg",
        "seed_joint_deg = [10.0, -60.0, 37.0, 92.0, 100.0, 100.0]",
    ));
    let spec = PathSpec::from_file(&file, "test.toml").unwrap();
    match plan(&file.robot, &spec, 100.0) {
        Err(e @ PathError::SeedBranch { .. }) => assert!(e.to_string().contains("path.elbow")),
        other => panic!("expected SeedBranch, got {other:?}"),
    }
}

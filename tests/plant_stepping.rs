//! The plant's stepping API (`MujocoPlant::begin_step` / `finish_step`) on the Table 1 MJCF,
//! against our own dynamics (`millsim::dynamics`, `millsim::kinematics`).
//!
//! Needs the project venv: `python/setup.sh`.
//!
//! Every test runs once per [`Bridge`] (`<test>::python`, `<test>::direct`): the direct bridge
//! must behave exactly as the Python one, and `both_bridges_step_bit_for_bit` checks that
//! their trajectories are the same bits.
//!
//! Tolerances.
//! - `DYNAMICS_TOL` = 1e-10 relative (to the largest entry of the expected vector): MuJoCo's
//!   `qacc` against `M^{-1} (...)` from our CRBA, RNEA and Jacobian. The two codes agree on
//!   `M`, `J` and the bias forces to ~1e-13 relative (tests/crosscheck_mujoco.rs), and solving
//!   with `M` amplifies that by at most its condition number, which on this arm (link masses
//!   36..980 kg, lever arms 0.1..1 m) is ~1e3..1e4 at the configurations used; 1e-10 keeps a
//!   margin while a wrong application point, sign or frame is O(1e-1) or larger.
//! - `INTEGRATION_TOL` = 1e-12 relative (to max(1, |x|)): the Euler update recomputed from
//!   MuJoCo's own `qacc` is one multiply and add per entry (a few ulps); 1e-12 leaves room and
//!   still fails for any other integrator (explicit Euler differs by h^2 q'' ~ 1e-5 here).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};

use millsim::dynamics::{mass_matrix, rnea, Dynamics};
use millsim::kinematics::{forward_kinematics, frame_jacobian, frame_pose, Kinematics};
use millsim::model::{robot_file, Frame, RobotModel};
use millsim::plant::{Bridge, MujocoPlant, PlantError, PlantSensors};
use millsim::spatial::Wrench;
use nalgebra::{DMatrix, DVector, Isometry3, Translation3, Vector3};

const DYNAMICS_TOL: f64 = 1e-10;
const INTEGRATION_TOL: f64 = 1e-12;

/// A configuration away from singularities and from the zero pose (every joint moves).
const Q0: [f64; 6] = [0.31, -0.52, 0.83, 0.44, -0.61, 1.12];
const QD0: [f64; 6] = [0.2, -0.35, 0.5, -0.8, 1.1, -1.4];
const ZEROS: [f64; 6] = [0.0; 6];

fn repo(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

fn table1_plant(bridge: Bridge) -> MujocoPlant {
    let mut plant = MujocoPlant::load_mjcf(&repo("models/table1_milling_robot.xml"))
        .unwrap_or_else(|e| panic!("loading the Table 1 MJCF: {e}"));
    assert_eq!(plant.info().integrator, "euler");
    plant
        .set_bridge(bridge)
        .unwrap_or_else(|e| panic!("choosing the {bridge} bridge: {e}"));
    assert_eq!(plant.bridge(), bridge);
    plant
}

fn table1_model() -> RobotModel {
    let model = robot_file::load(&repo("models/table1_robot.toml"))
        .unwrap_or_else(|e| panic!("loading the Table 1 model file: {e}"))
        .robot;
    assert_eq!(model.dof_count(), 6);
    model
}

/// The plant's dof order must be ours for the comparisons below to mean anything.
fn assert_same_dofs(plant: &MujocoPlant, model: &RobotModel) {
    assert_eq!(plant.info().joint_names, model.dof_joint_names());
    assert_eq!(plant.info().nu, 6);
}

fn generalized(jacobian: &DMatrix<f64>, wrench: &Wrench) -> DVector<f64> {
    let w = DVector::from_column_slice(&[
        wrench.force.x,
        wrench.force.y,
        wrench.force.z,
        wrench.moment.x,
        wrench.moment.y,
        wrench.moment.z,
    ]);
    jacobian.transpose() * w
}

fn solve(m: &DMatrix<f64>, rhs: &DVector<f64>) -> DVector<f64> {
    m.clone()
        .cholesky()
        .expect("the mass matrix is positive definite")
        .solve(rhs)
}

#[track_caller]
fn assert_vector_rel(actual: &[f64], expected: &[f64], tol: f64, what: &str) {
    assert_eq!(actual.len(), expected.len(), "{what}: length");
    let scale = expected.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    assert!(scale > 0.0, "{what}: expected vector is zero");
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        assert!(
            (a - e).abs() <= tol * scale,
            "{what}[{i}]: got {a:e}, expected {e:e} (diff {:e}, tol {:e})",
            (a - e).abs(),
            tol * scale
        );
    }
}

#[track_caller]
fn assert_entrywise(actual: &[f64], expected: &[f64], tol: f64, what: &str) {
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        let bound = tol * e.abs().max(1.0);
        assert!(
            (a - e).abs() <= bound,
            "{what}[{i}]: got {a:e}, expected {e:e} (diff {:e}, tol {bound:e})",
            (a - e).abs()
        );
    }
}

fn diverged(result: Result<(), PlantError>) -> (f64, u64, String) {
    match result {
        Err(PlantError::Diverged { time, step, detail }) => (time, step, detail),
        other => panic!("expected PlantError::Diverged, got {other:?}"),
    }
}

/// `k` steps with zero ctrl and wrench.
fn idle_steps(plant: &mut MujocoPlant, k: usize) {
    for _ in 0..k {
        plant.begin_step().unwrap();
        plant.finish_step(&ZEROS, &Wrench::default()).unwrap();
    }
}

// --- the wrench acts at the tool tip -----------------------------------------------------------

/// One Euler step from rest with gravity off and ctrl = 0: MuJoCo's qacc is the response to
/// the wrench alone, `M^{-1} J^T W`.
fn qacc_from_rest(plant: &mut MujocoPlant, wrench: &Wrench) -> Vec<f64> {
    plant.reset(&Q0, &ZEROS).unwrap();
    plant.begin_step().unwrap();
    plant.finish_step(&ZEROS, wrench).unwrap();
    plant.begin_step().unwrap().qdd_last.clone()
}

fn the_tool_wrench_acts_at_the_tip_not_at_the_centre_of_mass(bridge: Bridge) {
    let model = table1_model();
    let mut plant = table1_plant(bridge);
    assert_same_dofs(&plant, &model);
    plant.set_gravity(Vector3::zeros()).unwrap();
    assert_eq!(plant.info().gravity, Vector3::zeros());

    let mut dynamics = Dynamics::new(&model);
    let m = mass_matrix(&model, &mut dynamics, &Q0).clone();
    let mut kinematics = Kinematics::new(&model);
    forward_kinematics(&model, &Q0, &mut kinematics);
    let tool = model.tool();
    let j_tip = frame_jacobian(&model, &kinematics, tool);
    // The wrong point: the centre of mass of the tool's body, where xfrc_applied acts.
    let com_frame = Frame {
        name: "tool body com".into(),
        body: tool.body,
        body_from_frame: Isometry3::from_parts(
            Translation3::from(model.bodies[tool.body].inertia.com),
            Default::default(),
        ),
    };
    let j_com = frame_jacobian(&model, &kinematics, &com_frame);
    let lever = frame_pose(&kinematics, tool).translation.vector
        - frame_pose(&kinematics, &com_frame).translation.vector;
    assert!(lever.norm() > 0.1, "tip and centre of mass {lever:?} apart");

    // The sensors' tool pose is frame E of our model (same kinematics, 1e-12 m / rad).
    plant.reset(&Q0, &ZEROS).unwrap();
    let sensors = plant.begin_step().unwrap();
    let ours = frame_pose(&kinematics, tool);
    let diff = ours.inverse() * sensors.world_from_tool;
    assert!(diff.translation.vector.norm() < 1e-12, "{diff:?}");
    assert!(diff.rotation.angle() < 1e-12, "{diff:?}");

    // A pure force at the tip: its moment about the centre of mass is lever x F.
    let force = Wrench {
        force: Vector3::new(180.0, -340.0, 260.0),
        moment: Vector3::zeros(),
    };
    let qacc = qacc_from_rest(&mut plant, &force);
    let expected = solve(&m, &generalized(&j_tip, &force));
    assert_vector_rel(
        &qacc,
        expected.as_slice(),
        DYNAMICS_TOL,
        "qacc (force at tip)",
    );
    let at_com = solve(&m, &generalized(&j_com, &force));
    let gap = (DVector::from_column_slice(&qacc) - &at_com).amax() / at_com.amax();
    assert!(
        gap > 1e-2,
        "qacc must differ from the force applied at the centre of mass (relative gap {gap:e})"
    );

    // A pure moment: a couple is the same about every point of the body, so this checks the
    // angular rows (axes and sign) rather than the point.
    let moment = Wrench {
        force: Vector3::zeros(),
        moment: Vector3::new(-25.0, 40.0, 15.0),
    };
    let qacc = qacc_from_rest(&mut plant, &moment);
    let expected = solve(&m, &generalized(&j_tip, &moment));
    assert_vector_rel(&qacc, expected.as_slice(), DYNAMICS_TOL, "qacc (moment)");

    // Both together, as a cutting wrench is.
    let both = Wrench {
        force: force.force,
        moment: moment.moment,
    };
    let qacc = qacc_from_rest(&mut plant, &both);
    let expected = solve(&m, &generalized(&j_tip, &both));
    assert_vector_rel(&qacc, expected.as_slice(), DYNAMICS_TOL, "qacc (wrench)");
}

// --- Euler step semantics ----------------------------------------------------------------------

fn a_step_is_semi_implicit_euler_with_our_forward_dynamics(bridge: Bridge) {
    let model = table1_model();
    let mut plant = table1_plant(bridge);
    assert_same_dofs(&plant, &model);
    let dt = plant.info().timestep;
    let mut dynamics = Dynamics::new(&model);
    let ctrl = [900.0, -4200.0, 1800.0, 60.0, -45.0, 12.0];
    let wrench = Wrench {
        force: Vector3::new(-150.0, 220.0, 400.0),
        moment: Vector3::new(3.0, -2.0, 8.0),
    };

    plant.reset(&Q0, &QD0).unwrap();
    for k in 0..3u64 {
        let before = plant.begin_step().unwrap().clone();
        assert_eq!(before.step, k);
        plant.finish_step(&ctrl, &wrench).unwrap();
        // The state after the step (the tool pose is refreshed by the next begin_step).
        let after = plant.sensors().unwrap().clone();
        assert_eq!(after.step, k + 1);
        assert!((after.time - before.time - dt).abs() < 1e-15);

        // q'' = M^{-1} (U - rnea(q, q', 0, W)),  rnea(.., W) = psi + G - J^T W.
        let bias = DVector::from_column_slice(rnea(
            &model,
            &mut dynamics,
            &before.q,
            &before.qd,
            &ZEROS,
            Some(&wrench),
        ));
        let m = mass_matrix(&model, &mut dynamics, &before.q).clone();
        let expected = solve(&m, &(DVector::from_column_slice(&ctrl) - bias));
        assert_vector_rel(
            &after.qdd_last,
            expected.as_slice(),
            DYNAMICS_TOL,
            &format!("qacc of step {k}"),
        );

        // q'_{k+1} = q'_k + h q''_k, q_{k+1} = q_k + h q'_{k+1} (semi-implicit Euler).
        let qd_new: Vec<f64> = (0..6)
            .map(|i| before.qd[i] + dt * after.qdd_last[i])
            .collect();
        let q_new: Vec<f64> = (0..6).map(|i| before.q[i] + dt * qd_new[i]).collect();
        assert_entrywise(&after.qd, &qd_new, INTEGRATION_TOL, "qvel");
        assert_entrywise(&after.q, &q_new, INTEGRATION_TOL, "qpos");
        // Explicit Euler (q with the old velocity) would be off by h^2 q'', far above the
        // tolerance: the test tells the two apart.
        let explicit: Vec<f64> = (0..6).map(|i| before.q[i] + dt * before.qd[i]).collect();
        let gap = (0..6)
            .map(|i| (explicit[i] - after.q[i]).abs())
            .fold(0.0, f64::max);
        assert!(gap > 1e3 * INTEGRATION_TOL, "explicit Euler gap {gap:e}");
    }
}

// --- divergence ------------------------------------------------------------------------------

fn an_absurd_ctrl_is_reported_as_divergence_with_its_time(bridge: Bridge) {
    let mut plant = table1_plant(bridge);
    plant.reset(&Q0, &ZEROS).unwrap();
    idle_steps(&mut plant, 5);
    let start = plant.begin_step().unwrap().clone();
    assert_eq!(start.step, 5);
    let mut ctrl = ZEROS;
    ctrl[2] = 1e30;
    let (time, step, detail) = diverged(plant.finish_step(&ctrl, &Wrench::default()));
    assert_eq!(time, start.time, "the time the bad step started from");
    assert_eq!(step, 5);
    // MuJoCo does not reset on a bad ctrl: it drops the actuator forces for the step.
    assert!(detail.contains("mjWARN_BADCTRL"), "{detail}");
    assert!(detail.contains("joint3"), "{detail}");

    // The plant refuses to go on, with the same error, until it is reset.
    let again = plant.begin_step().map(|_| ());
    assert_eq!(diverged(again), (time, step, detail));
    plant.reset(&Q0, &ZEROS).unwrap();
    idle_steps(&mut plant, 2);
    assert_eq!(plant.step_count(), 2);
}

fn a_nan_ctrl_is_refused_and_the_state_kept(bridge: Bridge) {
    let mut plant = table1_plant(bridge);
    plant.reset(&Q0, &QD0).unwrap();
    idle_steps(&mut plant, 3);
    let start = plant.begin_step().unwrap().clone();
    let mut ctrl = ZEROS;
    ctrl[4] = f64::NAN;
    let (time, step, detail) = diverged(plant.finish_step(&ctrl, &Wrench::default()));
    assert_eq!((time, step), (start.time, 3));
    assert!(
        detail.contains("ctrl[4]") && detail.contains("not stepped"),
        "{detail}"
    );
    let kept = plant.sensors().unwrap();
    assert_eq!(kept.q, start.q);
    assert_eq!(kept.qd, start.qd);
    assert_eq!(plant.time(), start.time);

    // The same for a non-finite wrench.
    plant.reset(&Q0, &QD0).unwrap();
    plant.begin_step().unwrap();
    let wrench = Wrench {
        force: Vector3::new(0.0, f64::INFINITY, 0.0),
        moment: Vector3::zeros(),
    };
    let (_, _, detail) = diverged(plant.finish_step(&ZEROS, &wrench));
    assert!(detail.contains("tool wrench"), "{detail}");
}

fn a_huge_wrench_is_reported_although_mujoco_resets_the_state(bridge: Bridge) {
    let mut plant = table1_plant(bridge);
    plant.reset(&Q0, &QD0).unwrap();
    idle_steps(&mut plant, 4);
    let start = plant.begin_step().unwrap().clone();
    let wrench = Wrench {
        force: Vector3::new(1e30, 0.0, 0.0),
        moment: Vector3::zeros(),
    };
    let (time, step, detail) = diverged(plant.finish_step(&ZEROS, &wrench));
    assert_eq!((time, step), (start.time, 4));
    assert!(detail.contains("mjWARN_BADQACC"), "{detail}");
    assert!(detail.contains("reset"), "{detail}");
    assert!(plant.begin_step().is_err());
    plant.reset(&Q0, &QD0).unwrap();
    idle_steps(&mut plant, 1);
}

fn steps_must_alternate_begin_and_finish(bridge: Bridge) {
    let mut plant = table1_plant(bridge);
    plant.reset(&Q0, &ZEROS).unwrap();
    let err = plant.finish_step(&ZEROS, &Wrench::default()).unwrap_err();
    assert!(matches!(err, PlantError::StepSequence { .. }), "{err}");
    plant.begin_step().unwrap();
    // begin_step twice re-runs mj_step1 at the same state.
    let again = plant.begin_step().unwrap().clone();
    assert_eq!(again.step, 0);
    let err = plant
        .finish_step(&[0.0; 5], &Wrench::default())
        .unwrap_err();
    assert!(
        matches!(
            err,
            PlantError::Dimension {
                what: "ctrl",
                expected: 6,
                got: 5
            }
        ),
        "{err}"
    );
    plant.finish_step(&ZEROS, &Wrench::default()).unwrap();
    assert_eq!(plant.step_count(), 1);
}

// --- reset, timestep -----------------------------------------------------------------------

/// 40 steps of a PD controller with a constant tool wrench; the sensors after each step.
fn run(plant: &mut MujocoPlant) -> Vec<PlantSensors> {
    let wrench = Wrench {
        force: Vector3::new(120.0, -80.0, 300.0),
        moment: Vector3::new(0.0, 0.0, 4.0),
    };
    let mut out = Vec::new();
    let mut ctrl = [0.0; 6];
    for _ in 0..40 {
        let s = plant.begin_step().unwrap();
        for i in 0..6 {
            ctrl[i] = 2000.0 * (Q0[i] - s.q[i]) - 100.0 * s.qd[i];
        }
        out.push(s.clone());
        plant.finish_step(&ctrl, &wrench).unwrap();
    }
    out.push(plant.begin_step().unwrap().clone());
    out
}

fn reset_puts_the_plant_back_exactly(bridge: Bridge) {
    let mut plant = table1_plant(bridge);
    plant.reset(&Q0, &QD0).unwrap();
    let initial = plant.begin_step().unwrap().clone();
    assert_eq!(initial.time, 0.0);
    assert_eq!(initial.step, 0);
    assert_eq!(initial.q, Q0);
    assert_eq!(initial.qd, QD0);
    assert_eq!(initial.qdd_last, ZEROS);

    let first = run(&mut plant);
    assert!(plant.time() > 0.039 && plant.step_count() == 40);
    plant.reset(&Q0, &QD0).unwrap();
    assert_eq!(plant.time(), 0.0);
    assert_eq!(plant.step_count(), 0);
    let again = plant.begin_step().unwrap().clone();
    assert_eq!(again, initial, "the sensors after reset, bit for bit");
    let second = run(&mut plant);
    // Bit for bit: mj_resetData clears everything a step reads (applied forces, warm start).
    assert_eq!(first, second);
}

fn the_timestep_is_validated_and_used(bridge: Bridge) {
    let mut plant = table1_plant(bridge);
    for bad in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        let err = plant.set_timestep(bad).unwrap_err();
        assert!(
            matches!(
                err,
                PlantError::InvalidInput {
                    what: "timestep",
                    ..
                }
            ),
            "{bad}: {err}"
        );
    }
    assert_eq!(plant.info().timestep, 1e-3);
    plant.set_timestep(2.5e-4).unwrap();
    assert_eq!(plant.info().timestep, 2.5e-4);
    plant.reset(&Q0, &ZEROS).unwrap();
    idle_steps(&mut plant, 4);
    assert!((plant.time() - 1e-3).abs() < 1e-15, "{}", plant.time());
}

fn a_missing_tool_site_is_named(bridge: Bridge) {
    let mut plant = table1_plant(bridge);
    let err = plant.set_tool_site("spindle").unwrap_err();
    assert!(matches!(err, PlantError::UnknownSite { .. }), "{err}");
    // Any site can carry the tool: frame6 is at the same point as tool_tip.
    plant.set_tool_site("frame6").unwrap();
    assert_eq!(plant.tool_site(), "frame6");
    plant.reset(&Q0, &ZEROS).unwrap();
    plant.begin_step().unwrap();
}

// --- the hot loop allocates nothing on the Rust side --------------------------------------------

/// Counts the Rust heap allocations of the current thread while `COUNTING` is set (Python's
/// own allocations go through CPython's allocator and are not seen here).
struct CountingAllocator;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|n| n.set(n.get() + 1));
        }
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn stepping_allocates_nothing_in_rust(bridge: Bridge) {
    let mut plant = table1_plant(bridge);
    plant.reset(&Q0, &ZEROS).unwrap();
    let wrench = Wrench {
        force: Vector3::new(10.0, 20.0, 30.0),
        moment: Vector3::new(1.0, 2.0, 3.0),
    };
    let mut ctrl = [0.0; 6];
    let mut step = |plant: &mut MujocoPlant| {
        let s = plant.begin_step().unwrap();
        for i in 0..6 {
            ctrl[i] = 2000.0 * (Q0[i] - s.q[i]) - 100.0 * s.qd[i];
        }
        plant.finish_step(&ctrl, &wrench).unwrap();
    };
    for _ in 0..10 {
        step(&mut plant);
    }
    COUNTING.with(|c| c.set(true));
    for _ in 0..200 {
        step(&mut plant);
    }
    COUNTING.with(|c| c.set(false));
    assert_eq!(ALLOCATIONS.with(Cell::get), 0);
}

fn evaluate_in_between_requires_a_reset(bridge: Bridge) {
    let mut plant = table1_plant(bridge);
    plant.reset(&Q0, &QD0).unwrap();
    idle_steps(&mut plant, 2);
    let frame = plant.site_frame("tool_tip").unwrap();
    plant
        .evaluate(
            &ZEROS,
            &ZEROS,
            &ZEROS,
            &frame.tool_point(),
            [0.0; 3],
            [0.0; 3],
        )
        .unwrap();
    let err = plant.begin_step().map(|_| ()).unwrap_err();
    assert!(matches!(err, PlantError::StepSequence { .. }), "{err}");
    plant.reset(&Q0, &QD0).unwrap();
    idle_steps(&mut plant, 1);
}

// --- both bridges ------------------------------------------------------------------------------

/// Each test above runs once per bridge: `NAME::python` and `NAME::direct`.
macro_rules! both_bridges {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            use super::*;

            #[test]
            fn python() {
                super::$name(Bridge::Python)
            }

            #[test]
            fn direct() {
                super::$name(Bridge::Direct)
            }
        }
    )*};
}

both_bridges!(
    the_tool_wrench_acts_at_the_tip_not_at_the_centre_of_mass,
    a_step_is_semi_implicit_euler_with_our_forward_dynamics,
    an_absurd_ctrl_is_reported_as_divergence_with_its_time,
    a_nan_ctrl_is_refused_and_the_state_kept,
    a_huge_wrench_is_reported_although_mujoco_resets_the_state,
    steps_must_alternate_begin_and_finish,
    reset_puts_the_plant_back_exactly,
    the_timestep_is_validated_and_used,
    a_missing_tool_site_is_named,
    stepping_allocates_nothing_in_rust,
    evaluate_in_between_requires_a_reset,
);

// --- the direct bridge is the Python bridge, bit for bit ----------------------------------------

/// Every f64 of the sensors, as bits (`==` on f64 would equate 0.0 and -0.0).
fn sensor_bits(s: &PlantSensors) -> Vec<u64> {
    let pose = &s.world_from_tool;
    let mut bits = vec![s.time.to_bits(), s.step];
    for values in [&s.q, &s.qd, &s.qdd_last] {
        bits.extend(values.iter().map(|v| v.to_bits()));
    }
    bits.extend(pose.translation.vector.iter().map(|v| v.to_bits()));
    bits.extend(pose.rotation.coords.iter().map(|v| v.to_bits()));
    bits
}

/// 1500 steps of a PD controller with a tool wrench that changes every step, the bridge
/// switched to `second` after step `switch_at`; the sensors of every step, as bits.
fn trajectory_bits(first: Bridge, second: Bridge, switch_at: usize) -> Vec<Vec<u64>> {
    let mut plant = table1_plant(first);
    plant.reset(&Q0, &QD0).unwrap();
    let mut out = Vec::new();
    let mut ctrl = [0.0; 6];
    for k in 0..1500 {
        if k == switch_at {
            plant.set_bridge(second).unwrap();
        }
        let s = plant.begin_step().unwrap();
        for i in 0..6 {
            ctrl[i] = 22_500.0 * (Q0[i] - s.q[i]) - 300.0 * s.qd[i] + 50.0 * (k as f64).sin();
        }
        let phase = 0.05 * k as f64;
        let wrench = Wrench {
            force: Vector3::new(300.0 * phase.cos(), -200.0 * phase.sin(), 150.0),
            moment: Vector3::new(0.0, 0.0, 4.0 + phase.sin()),
        };
        out.push(sensor_bits(s));
        plant.finish_step(&ctrl, &wrench).unwrap();
    }
    out.push(sensor_bits(plant.begin_step().unwrap()));
    out
}

#[test]
fn both_bridges_step_bit_for_bit() {
    let reference = trajectory_bits(Bridge::Python, Bridge::Python, 0);
    let moved = |bits: &[Vec<u64>]| bits.first() != bits.last();
    assert!(moved(&reference), "the trajectory must move");
    for (first, second, switch_at) in [
        (Bridge::Direct, Bridge::Direct, 0),
        (Bridge::Python, Bridge::Direct, 700),
        (Bridge::Direct, Bridge::Python, 700),
    ] {
        let other = trajectory_bits(first, second, switch_at);
        assert_eq!(other.len(), reference.len());
        if let Some(k) = (0..reference.len()).find(|&k| other[k] != reference[k]) {
            panic!(
                "{first} then {second} from step {switch_at}: step {k} differs from the Python bridge (time, step, q, qd, qdd_last, tool pose as bits):\n  {:?}\n  {:?}",
                other[k], reference[k]
            );
        }
    }
}

#[test]
fn direct_steps_make_no_python_call() {
    // Another thread holds the GIL for the whole test: a step that called Python would wait
    // for it. Direct steps finish regardless.
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let mut plant = table1_plant(Bridge::Direct);
    plant.reset(&Q0, &QD0).unwrap();
    idle_steps(&mut plant, 1);
    let holding = Arc::new(AtomicBool::new(false));
    let release = Arc::new(AtomicBool::new(false));
    let holder = {
        let (holding, release) = (holding.clone(), release.clone());
        std::thread::spawn(move || {
            pyo3::Python::attach(|_| {
                holding.store(true, Ordering::SeqCst);
                let start = std::time::Instant::now();
                while !release.load(Ordering::SeqCst) && start.elapsed().as_secs() < 60 {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
            })
        })
    };
    while !holding.load(Ordering::SeqCst) {
        std::thread::yield_now();
    }
    idle_steps(&mut plant, 2000);
    let done_while_held = !release.load(Ordering::SeqCst);
    release.store(true, Ordering::SeqCst);
    holder.join().unwrap();
    assert!(done_while_held);
    assert_eq!(plant.step_count(), 2001);
}

//! Plant mismatch on the real MuJoCo plant: each effect acts on the plant (its MJCF) and not
//! on the controllers' nominal model, and ideal sensing stays exact under it.
//!
//! The plant is the MJCF emitted from `mismatch::plant_model` (nominal Table 1 robot plus the
//! mismatch), stepped in closed loop by IDPD-HC with the nominal model and no cutting load.
//! Eq. (10) on the nominal model then reconstructs, as the "load" of the previous step,
//! exactly the force the nominal model lacks:
//! - viscous friction D: `-D q'_{k+1}` (MuJoCo's Euler step integrates damping implicitly,
//!   `(M + h D) q'' = f - D q'_k`, i.e. the damping force at the new velocity);
//! - rotor inertia (armature) A: `-A q''_k`;
//! - Coulomb friction F_c: MuJoCo's frictionloss constraint force, within `[-F_c, F_c]`.
//!
//! Tolerance `LOAD_TOL` = 1e-6 N*m on loads of 1..100 N*m: eq. (10) subtracts RNEA terms of
//! up to ~3e3 N*m (rounding ~1e-12 N*m), and with damping q'' is the velocity difference over
//! h, whose rounding eps |q'| / h ~ 2e-12 rad/s^2 times M (~1e3 kg*m^2) is ~2e-9 N*m. A
//! friction that the plant did not apply, or applied at the old velocity (h D q'' ~ 1e-3 N*m
//! here), fails it.

// Joint loops index several per-joint arrays at once: `i` reads as the joint number.
#![allow(clippy::needless_range_loop)]

use millsim::control::{Controller, Desired, Gains, IdpdHc, LastStep, Measurement};
use millsim::cutting::CuttingModel;
use millsim::dynamics::{mass_matrix, Dynamics};
use millsim::emit::{self, EmitOptions};
use millsim::kinematics::{forward_kinematics, frame_jacobian, Kinematics};
use millsim::model::process::load_process;
use millsim::model::robot_file::{self, RobotFile};
use millsim::plant::{MujocoPlant, ToolPoint};
use millsim::scenario::{PerJoint, PlantSection};
use millsim::spatial::Wrench;
use std::path::{Path, PathBuf};

const LOAD_TOL: f64 = 1e-6;
const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");
const Q0: [f64; 6] = [-0.377, -1.405, 0.544, 1.823, -1.853, -0.824];
const DT: f64 = 1e-4;

fn nominal_section() -> PlantSection {
    PlantSection::nominal(1)
}

/// The plant's robot: `nominal` with the mismatch of `section` (resolved at `DT`).
fn plant_model(
    nominal: &millsim::model::RobotModel,
    section: &PlantSection,
) -> millsim::model::RobotModel {
    let spec = section.resolve(nominal.dof_count(), DT, "test").unwrap();
    millsim::mismatch::plant_model(nominal, &spec.mismatch)
}

fn file() -> RobotFile {
    robot_file::load(Path::new(MODEL)).unwrap()
}

/// The plant MJCF of `section`, written to a scratch file, loaded at `DT`.
fn mismatched_plant(section: &PlantSection, name: &str) -> MujocoPlant {
    let file = file();
    let scene = emit::scene_from_file(&file, MODEL).unwrap();
    let robot = plant_model(&file.robot, section);
    let text = emit::mjcf::to_string(&robot, &scene, &EmitOptions::default(), "test").unwrap();
    let dir = std::env::temp_dir().join(format!("millsim-mismatch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path: PathBuf = dir.join(format!("{name}.xml"));
    std::fs::write(&path, text).unwrap();
    let mut plant = MujocoPlant::load_mjcf(&path).unwrap();
    plant.set_timestep(DT).unwrap();
    plant
}

/// What one closed-loop step saw: the reconstruction of the previous step's load, and the
/// plant's q' and q'' of that step's end.
struct Step {
    reconstructed: Vec<f64>,
    qd_after: Vec<f64>,
    qdd: Vec<f64>,
}

/// IDPD-HC (nominal model) tracking a slow sinusoid about Q0 on `plant`, no cutting load.
fn closed_loop(plant: &mut MujocoPlant, steps: usize) -> Vec<Step> {
    let process = load_process(Path::new(MODEL)).unwrap();
    let cutting = CuttingModel::new(&process, 1).unwrap();
    let mut hc = IdpdHc::new(file().robot, Gains::paper(), cutting).unwrap();
    let reference = |t: f64| {
        let w = 3.0;
        let q: Vec<f64> = Q0.iter().map(|q| q + 0.05 * (w * t).sin()).collect();
        let qd: Vec<f64> = Q0.iter().map(|_| 0.05 * w * (w * t).cos()).collect();
        let qdd: Vec<f64> = Q0.iter().map(|_| -0.05 * w * w * (w * t).sin()).collect();
        (q, qd, qdd)
    };
    let (q0, qd0, _) = reference(0.0);
    plant.reset(&q0, &qd0).unwrap();
    let mut last: Option<LastStep> = None;
    let mut torque = vec![0.0; 6];
    let mut out = Vec::new();
    for k in 0..steps {
        let sensors = plant.begin_step().unwrap().clone();
        if let Some(l) = last.as_mut() {
            l.qdd.copy_from_slice(&sensors.qdd_last);
        }
        let time = k as f64 * DT;
        let (q_d, qd_d, qdd_d) = reference(time);
        let desired = Desired {
            q: &q_d,
            qd: &qd_d,
            qdd: &qdd_d,
            feed_in_tool: nalgebra::UnitQuaternion::identity(),
            cutting: true,
        };
        let measurement = Measurement {
            time,
            q: &sensors.q,
            qd: &sensors.qd,
            last_step: last.as_ref(),
        };
        hc.update(&measurement, &desired, &mut torque).unwrap();
        if let Some(reconstructed) = hc.reconstructed_load() {
            out.push(Step {
                reconstructed: reconstructed.to_vec(),
                qd_after: sensors.qd.clone(),
                qdd: sensors.qdd_last.clone(),
            });
        }
        plant.finish_step(&torque, &Wrench::default()).unwrap();
        last = Some(LastStep {
            time,
            feed_in_tool: nalgebra::UnitQuaternion::identity(),
            cutting: true,
            q: sensors.q.clone(),
            qd: sensors.qd.clone(),
            qdd: vec![0.0; 6],
            torque: torque.clone(),
        });
    }
    out
}

/// Runs IDPD-HC on the plant of `section` and checks that every reconstructed load is
/// `expected(step, joint)` within `LOAD_TOL`, and that the largest is above `felt` (the
/// effect is there to be seen).
fn reconstructs_exactly(
    section: &PlantSection,
    name: &str,
    expected: impl Fn(&Step, usize) -> f64,
    felt: f64,
) {
    let mut plant = mismatched_plant(section, name);
    let steps = closed_loop(&mut plant, 2000);
    let mut largest: f64 = 0.0;
    for step in &steps {
        for i in 0..6 {
            let expected = expected(step, i);
            let error = (step.reconstructed[i] - expected).abs();
            assert!(
                error < LOAD_TOL,
                "{name}, joint {i}: {} vs {expected}",
                step.reconstructed[i]
            );
            largest = largest.max(expected.abs());
        }
    }
    assert!(largest > felt, "{name} must be felt: {largest}");
}

#[test]
fn viscous_friction_is_the_load_idpd_hc_reconstructs() {
    let damping = [80.0, 80.0, 60.0, 20.0, 20.0, 10.0];
    let mut section = nominal_section();
    section.viscous_friction_nms_per_rad = Some(PerJoint::Each(damping.to_vec()));
    // Q = -(friction torque on the joint) = +D q' (the paper's sign: a load the motors must
    // overcome), at the velocity after the step.
    reconstructs_exactly(
        &section,
        "viscous",
        |step, i| damping[i] * step.qd_after[i],
        1.0,
    );
}

#[test]
fn rotor_inertia_is_the_load_idpd_hc_reconstructs() {
    let armature = [5.0, 5.0, 3.0, 1.0, 1.0, 0.5];
    let mut section = nominal_section();
    section.armature_kg_m2 = Some(PerJoint::Each(armature.to_vec()));
    reconstructs_exactly(
        &section,
        "armature",
        |step, i| armature[i] * step.qdd[i],
        0.1,
    );
}

#[test]
fn coulomb_friction_is_bounded_by_its_level_and_reached_while_sliding() {
    let level = [40.0, 40.0, 30.0, 10.0, 10.0, 5.0];
    let mut section = nominal_section();
    section.coulomb_friction_nm = Some(PerJoint::Each(level.to_vec()));
    let mut plant = mismatched_plant(&section, "coulomb");
    let steps = closed_loop(&mut plant, 3000);
    for i in 0..6 {
        let peak = steps
            .iter()
            .map(|s| s.reconstructed[i].abs())
            .fold(0.0, f64::max);
        // MuJoCo's frictionloss is a soft constraint: at most the level, and near it while
        // the joint slides (the sinusoid moves every joint at up to 0.15 rad/s).
        assert!(
            peak <= level[i] + LOAD_TOL,
            "joint {i}: {peak} > {}",
            level[i]
        );
        assert!(
            peak > 0.5 * level[i],
            "joint {i}: {peak} never near {}",
            level[i]
        );
    }
}

/// A 5 kg point payload at the tool tip: MuJoCo's mass matrix of the plant MJCF is our CRBA
/// of the plant model, and differs from the nominal one by `m J_v^T J_v` (J_v the tool
/// tip's linear Jacobian), while the controllers' model is untouched.
#[test]
fn the_payload_changes_the_plants_mass_matrix_by_its_jacobian_term() {
    let mut section = nominal_section();
    section.payload_mass_kg = Some(5.0);
    let nominal = file().robot;
    let mut plant = mismatched_plant(&section, "payload");
    let heavy = plant_model(&nominal, &section);
    let q = [0.3, -0.4, 0.5, 0.2, -0.6, 0.1];
    let tool = ToolPoint {
        body_name: nominal.bodies[nominal.tool().body].name.clone(),
        point_in_body: [0.0; 3],
    };
    let evaluation = plant
        .evaluate(&q, &[0.0; 6], &[0.0; 6], &tool, [0.0; 3], [0.0; 3])
        .unwrap();
    let ours = mass_matrix(&heavy, &mut Dynamics::new(&heavy), &q).clone();
    let before = mass_matrix(&nominal, &mut Dynamics::new(&nominal), &q).clone();
    let scale = ours.amax();
    // Two double-precision CRBAs of a 6-DOF arm: ~1e-13 relative; 1e-11 leaves room.
    assert!(
        (&evaluation.mass_matrix - &ours).amax() < 1e-11 * scale,
        "MuJoCo {} vs ours {}",
        evaluation.mass_matrix,
        ours
    );
    let mut fk = Kinematics::new(&nominal);
    forward_kinematics(&nominal, &q, &mut fk);
    let jacobian = frame_jacobian(&nominal, &fk, nominal.tool());
    let linear = jacobian.rows(0, 3);
    let expected = linear.transpose() * linear * 5.0;
    assert!(
        (&evaluation.mass_matrix - &before - &expected).amax() < 1e-11 * scale,
        "the change is not m J_v^T J_v"
    );
    assert!(expected.amax() > 1.0);
    // The controllers keep the nominal model: the file's robot is unchanged.
    assert_eq!(file().robot, nominal);
}

/// Elastic joints (motor and link coupled by a spring, the rotor inertia on the motor side):
/// started at the springs' static deflection, `delta = -G(q) / k`, and driven with the
/// gravity torque of the link at q, the robot stays where it is: the split of each joint
/// into motor and deflection, the initial state and the actuator on the motor agree.
///
/// Bound 1e-7 rad over 0.1 s: the motor bodies' own mass (1e-6 kg each, MuJoCo needs one) is
/// not in our gravity torque, ~2e-5 N*m on rotors of >= 1 kg*m^2, so at most ~1e-5 rad/s^2
/// and 5e-8 rad after 0.1 s. Started with the springs at rest instead, the links would sag by
/// G / k ~ 1e-3 rad.
#[test]
fn elastic_joints_start_at_their_static_deflection_and_hold_under_gravity_torque() {
    use millsim::dynamics::gravity_forces;
    use millsim::lockstep::coordinates::PlantCoordinates;
    let stiffness = [5e6, 5e6, 3e6, 5e5, 5e5, 2e5];
    let mut section = nominal_section();
    section.armature_kg_m2 = Some(PerJoint::Each(vec![20.0, 20.0, 10.0, 2.0, 2.0, 1.0]));
    section.joint_stiffness_nm_per_rad = Some(PerJoint::Each(stiffness.to_vec()));
    let file = file();
    let scene = emit::scene_from_file(&file, MODEL).unwrap();
    let elastic = section.resolve(6, DT, "test").unwrap().elastic;
    let robot = plant_model(&file.robot, &section);
    let text = emit::mjcf::to_string_of_plant(
        &robot,
        &scene,
        &EmitOptions::default(),
        "test",
        &elastic,
        &[],
    )
    .unwrap();
    let dir = std::env::temp_dir().join(format!("millsim-mismatch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("elastic.xml");
    std::fs::write(&path, text).unwrap();
    let mut plant = MujocoPlant::load_mjcf(&path).unwrap();
    plant.set_timestep(DT).unwrap();
    assert_eq!(plant.info().nv, 12, "a motor and a deflection per joint");
    let mut coordinates = PlantCoordinates::of(&file.robot, &plant).unwrap();
    assert!(!coordinates.is_rigid());
    let deflection = coordinates
        .static_deflection(&mut plant, &Q0, &stiffness)
        .unwrap();
    assert!(deflection.iter().any(|d| d.abs() > 1e-4), "{deflection:?}");
    let (q_plant, qd_plant) = coordinates.plant_state(&Q0, &[0.0; 6], Some(&deflection));
    plant.reset(&q_plant, &qd_plant).unwrap();
    let nominal = file.robot.clone();
    let gravity = gravity_forces(&nominal, &mut Dynamics::new(&nominal), &Q0).to_vec();
    let (mut q, mut qd, mut qdd, mut motor) = ([0.0; 6], [0.0; 6], [0.0; 6], [0.0; 6]);
    let mut load = [0.0; 6];
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        let sensors = plant.begin_step().unwrap().clone();
        coordinates.joints_from_plant(&sensors, &mut q, &mut qd, &mut qdd, &mut motor);
        for i in 0..6 {
            worst = worst.max((q[i] - Q0[i]).abs());
            // The encoder's angle is the motor's, behind the link by the deflection.
            assert!((motor[i] - (q[i] - deflection[i])).abs() < 1e-7);
        }
        coordinates
            .tool_wrench_generalized_force(&plant, &Wrench::default(), &mut load)
            .unwrap();
        plant.finish_step(&gravity, &Wrench::default()).unwrap();
    }
    assert!(worst < 1e-7, "the links moved by {worst:e} rad");
}

/// Link scale factors (mass, centre of mass, inertia of links 5 and 6): MuJoCo's mass matrix
/// and gravity of the plant MJCF are our CRBA and RNEA of the scaled model (1e-11 relative,
/// as above), and both differ from the nominal model's, which the controllers keep.
#[test]
fn link_scale_factors_reach_the_plants_mass_matrix_and_gravity() {
    use millsim::dynamics::gravity_forces;
    let mut section = nominal_section();
    section.mass_scale = Some(PerJoint::Each(vec![1.0, 1.0, 1.0, 1.0, 1.1, 1.1]));
    section.com_scale = Some(PerJoint::Each(vec![1.0, 1.0, 1.0, 1.0, 1.05, 1.05]));
    section.inertia_scale = Some(PerJoint::Each(vec![1.0, 1.0, 1.0, 1.0, 1.1, 1.1]));
    let nominal = file().robot;
    let scaled = plant_model(&nominal, &section);
    let mut plant = mismatched_plant(&section, "scaled");
    let q = [0.3, -0.4, 0.5, 0.2, -0.6, 0.1];
    let tool = ToolPoint {
        body_name: nominal.bodies[nominal.tool().body].name.clone(),
        point_in_body: [0.0; 3],
    };
    let evaluation = plant
        .evaluate(&q, &[0.0; 6], &[0.0; 6], &tool, [0.0; 3], [0.0; 3])
        .unwrap();
    let ours = mass_matrix(&scaled, &mut Dynamics::new(&scaled), &q).clone();
    let before = mass_matrix(&nominal, &mut Dynamics::new(&nominal), &q).clone();
    let scale = ours.amax();
    assert!((&evaluation.mass_matrix - &ours).amax() < 1e-11 * scale);
    assert!(
        (&ours - &before).amax() > 1e-3 * scale,
        "the scaling shows in M"
    );
    let g_ours = gravity_forces(&scaled, &mut Dynamics::new(&scaled), &q).to_vec();
    let g_nominal = gravity_forces(&nominal, &mut Dynamics::new(&nominal), &q).to_vec();
    let g_scale = g_ours.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    for i in 0..6 {
        assert!(
            (evaluation.gravity[i] - g_ours[i]).abs() < 1e-11 * g_scale,
            "joint {i}"
        );
    }
    // The wrist's weight moves the wrist joints' gravity torque by about 10%.
    assert!((g_ours[4] - g_nominal[4]).abs() > 0.05 * g_nominal[4].abs());
    assert_eq!(file().robot, nominal);
}

//! Our dynamics checked against itself through independent routes (Pinocchio's test
//! strategy): CRBA against RNEA columns, G against RNEA at rest, the Jacobian and
//! `J' q'` against finite differences of FK, the tip-wrench term against `J^T W`, and the
//! Coriolis vector against the Lagrangian expression built from M alone.
//!
//! Tolerances: identities between two exact algorithms agree to rounding, ~1e-15 relative per
//! operation over a few hundred operations, so 1e-12 relative. Central finite differences
//! with step h have truncation error ~h^2 |f'''| and rounding ~eps |f| / h; with h = 1e-5
//! on functions of unit scale both are ~1e-10, so those checks use 1e-7 relative.

use millsim::dynamics::{bias_forces, gravity_forces, mass_matrix, rnea, Dynamics};
use millsim::kinematics::{
    body_motions, forward_kinematics, frame_jacobian, frame_jacobian_dot_times_qd, frame_pose,
    Kinematics,
};
use millsim::model::{robot_file, urdf_import, RobotModel};
use millsim::spatial::{Motion, Wrench};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn table1() -> RobotModel {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");
    robot_file::load(std::path::Path::new(path)).unwrap().robot
}

/// A small tree with a prismatic joint, a fixed joint and a branch: exercises what the
/// serial Table 1 arm does not.
fn branched_tree() -> RobotModel {
    let text = r#"<?xml version="1.0"?>
<robot name="tree">
  <link name="base"><inertial><mass value="5"/><inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.3"/></inertial></link>
  <link name="slider"><inertial><origin xyz="0.1 0 0.05" rpy="0.1 0.2 0.3"/><mass value="2"/><inertia ixx="0.05" ixy="0.001" ixz="0.002" iyy="0.06" iyz="0.003" izz="0.07"/></inertial></link>
  <link name="arm_a"><inertial><origin xyz="0 0.2 0" rpy="0 0 0"/><mass value="1.5"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/></inertial></link>
  <link name="arm_b"><inertial><origin xyz="0.15 0 0.1" rpy="0.5 0 0"/><mass value="1.2"/><inertia ixx="0.015" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.012"/></inertial></link>
  <link name="bracket"><inertial><origin xyz="0 0 0.05"/><mass value="0.4"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="hand"><inertial><origin xyz="0.02 0.01 0.03"/><mass value="0.6"/><inertia ixx="0.003" ixy="0" ixz="0.0002" iyy="0.004" iyz="0" izz="0.002"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="slider"/><origin xyz="0 0 0.3" rpy="0 0.4 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="a" type="revolute"><parent link="slider"/><child link="arm_a"/><origin xyz="0.2 0 0.1" rpy="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="b" type="continuous"><parent link="slider"/><child link="arm_b"/><origin xyz="-0.2 0.1 0" rpy="0 0 1.0"/><axis xyz="0 1 1"/></joint>
  <joint name="weld" type="fixed"><parent link="arm_a"/><child link="bracket"/><origin xyz="0 0.4 0" rpy="0 0.7 0"/></joint>
  <joint name="wrist" type="revolute"><parent link="bracket"/><child link="hand"/><origin xyz="0 0 0.1" rpy="0.2 0.1 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"#;
    let robot = urdf_rs::read_from_string(text).unwrap();
    urdf_import::from_urdf(&robot, "tree.urdf", Some("hand")).unwrap()
}

fn models() -> Vec<RobotModel> {
    vec![table1(), branched_tree()]
}

fn random_vector(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

/// `|ours - reference| <= rel * max(max |reference|, floor)`: `floor` is the scale of the
/// quantity where a particular column or vector happens to be zero (1 m for a Jacobian).
fn assert_close(label: &str, ours: &[f64], reference: &[f64], rel: f64, floor: f64) {
    let scale = reference.iter().fold(floor, |m, v| m.max(v.abs()));
    let worst = ours
        .iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        worst <= rel * scale,
        "{label}: max abs error {worst:e} exceeds {rel:e} x scale {scale:e}\n ours {ours:?}\n ref  {reference:?}"
    );
}

#[test]
fn mass_matrix_equals_rnea_columns() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for model in models() {
        let n = model.dof_count();
        let mut data = Dynamics::new(&model);
        for _ in 0..20 {
            let q = random_vector(&mut rng, n, 3.0);
            let qd = random_vector(&mut rng, n, 2.0);
            let m = mass_matrix(&model, &mut data, &q).clone();
            let offset = rnea(&model, &mut data, &q, &qd, &vec![0.0; n], None).to_vec();
            for j in 0..n {
                let mut unit = vec![0.0; n];
                unit[j] = 1.0;
                let column: Vec<f64> = rnea(&model, &mut data, &q, &qd, &unit, None)
                    .iter()
                    .zip(&offset)
                    .map(|(a, b)| a - b)
                    .collect();
                let crba: Vec<f64> = m.column(j).iter().copied().collect();
                // The RNEA column is a difference of two RNEA results that both carry the
                // bias psi + G: its rounding scales with |bias|, which can exceed the column
                // (on the light tree arm, 4.6e-15 against a column of 3.6e-3), so the bias
                // is part of the scale.
                let bias = offset.iter().fold(1e-300, |m: f64, v| m.max(v.abs()));
                assert_close(
                    &format!("{} M column {j}", model.name),
                    &crba,
                    &column,
                    1e-12,
                    bias,
                );
            }
            assert_eq!(m, m.transpose(), "mass matrix must be exactly symmetric");
            assert!(
                m.clone().cholesky().is_some(),
                "mass matrix must be positive definite"
            );
        }
    }
}

#[test]
fn gravity_is_rnea_at_rest_and_bias_is_rnea_without_gravity() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for model in models() {
        let n = model.dof_count();
        let mut data = Dynamics::new(&model);
        for _ in 0..20 {
            let q = random_vector(&mut rng, n, 3.0);
            let qd = random_vector(&mut rng, n, 2.0);
            let zeros = vec![0.0; n];
            let at_rest = rnea(&model, &mut data, &q, &zeros, &zeros, None).to_vec();
            let gravity = gravity_forces(&model, &mut data, &q).to_vec();
            assert_eq!(
                gravity, at_rest,
                "G(q) and RNEA(q, 0, 0) run the same operations"
            );
            let moving = rnea(&model, &mut data, &q, &qd, &zeros, None).to_vec();
            let bias = bias_forces(&model, &mut data, &q, &qd).to_vec();
            let sum: Vec<f64> = bias.iter().zip(&gravity).map(|(a, b)| a + b).collect();
            assert_close(
                &format!("{} psi + G", model.name),
                &sum,
                &moving,
                1e-12,
                1e-300,
            );
        }
    }
}

#[test]
fn single_pendulum_gravity_matches_closed_form() {
    // Table 1 link 6 alone would need the whole arm; a URDF pendulum gives m g l cos(q).
    let text = r#"<robot name="p"><link name="w"/><link name="bob"><inertial><origin xyz="0.7 0 0"/><mass value="3"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
<joint name="j" type="continuous"><parent link="w"/><child link="bob"/><axis xyz="0 -1 0"/></joint></robot>"#;
    let model =
        urdf_import::from_urdf(&urdf_rs::read_from_string(text).unwrap(), "p", None).unwrap();
    let mut data = Dynamics::new(&model);
    for q in [-1.0, 0.0, 0.3, 2.5] {
        // Rotation about -y lifts +x towards +z: the bob at angle q holds torque m g l cos(q).
        let expected = 3.0 * 9.81 * 0.7 * f64::cos(q);
        let g = gravity_forces(&model, &mut data, &[q])[0];
        assert!(
            (g - expected).abs() <= 1e-13 * expected.abs().max(1.0),
            "q={q}: {g} vs {expected}"
        );
        // M = I_yy + m l^2
        let m = mass_matrix(&model, &mut data, &[q])[(0, 0)];
        assert!((m - (0.01 + 3.0 * 0.49)).abs() < 1e-14);
    }
}

#[test]
fn tool_jacobian_matches_finite_differences_of_fk() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let h = 1e-5;
    for model in models() {
        let n = model.dof_count();
        let mut kin = Kinematics::new(&model);
        for _ in 0..10 {
            let q = random_vector(&mut rng, n, 3.0);
            forward_kinematics(&model, &q, &mut kin);
            let jacobian = frame_jacobian(&model, &kin, model.tool());
            for j in 0..n {
                let pose_at = |delta: f64, kin: &mut Kinematics| {
                    let mut shifted = q.clone();
                    shifted[j] += delta;
                    forward_kinematics(&model, &shifted, kin);
                    frame_pose(kin, model.tool())
                };
                let plus = pose_at(h, &mut kin);
                let minus = pose_at(-h, &mut kin);
                let linear = (plus.translation.vector - minus.translation.vector) / (2.0 * h);
                // Angular velocity from the rotation difference: log(R+ R-^T) / 2h.
                let angular = (plus.rotation * minus.rotation.inverse()).scaled_axis() / (2.0 * h);
                let fd: Vec<f64> = linear.iter().chain(angular.iter()).copied().collect();
                let ours: Vec<f64> = jacobian.column(j).iter().copied().collect();
                assert_close(
                    &format!("{} J column {j}", model.name),
                    &ours,
                    &fd,
                    1e-7,
                    1.0,
                );
            }
        }
    }
}

#[test]
fn jacobian_dot_times_qd_matches_finite_differences() {
    // d/dt (J(q) q') along q(t) = q + t q' with q'' = 0 is J' q'.
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let h = 1e-5;
    for model in models() {
        let n = model.dof_count();
        let mut kin = Kinematics::new(&model);
        let bodies = model.bodies.len();
        let (mut v, mut a) = (vec![Motion::zeros(); bodies], vec![Motion::zeros(); bodies]);
        for _ in 0..10 {
            let q = random_vector(&mut rng, n, 3.0);
            let qd = random_vector(&mut rng, n, 2.0);
            let qd_vec = DVector::from_vec(qd.clone());
            let twist_at = |t: f64, kin: &mut Kinematics| {
                let shifted: Vec<f64> = q.iter().zip(&qd).map(|(q, v)| q + t * v).collect();
                forward_kinematics(&model, &shifted, kin);
                frame_jacobian(&model, kin, model.tool()) * &qd_vec
            };
            let fd = (twist_at(h, &mut kin) - twist_at(-h, &mut kin)) / (2.0 * h);
            forward_kinematics(&model, &q, &mut kin);
            body_motions(
                &model,
                &kin,
                &qd,
                &vec![0.0; n],
                &Motion::zeros(),
                &mut v,
                &mut a,
            );
            let ours = frame_jacobian_dot_times_qd(&kin, model.tool(), &v, &a);
            assert_close(
                &format!("{} J'q'", model.name),
                ours.as_slice(),
                fd.as_slice(),
                1e-7,
                1.0,
            );
        }
    }
}

#[test]
fn tip_wrench_enters_as_minus_j_transpose_w() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for model in models() {
        let n = model.dof_count();
        let mut data = Dynamics::new(&model);
        let mut kin = Kinematics::new(&model);
        for _ in 0..20 {
            let q = random_vector(&mut rng, n, 3.0);
            let qd = random_vector(&mut rng, n, 2.0);
            let qdd = random_vector(&mut rng, n, 5.0);
            let f = random_vector(&mut rng, 3, 500.0);
            let m = random_vector(&mut rng, 3, 50.0);
            let wrench = Wrench {
                force: Vector3::new(f[0], f[1], f[2]),
                moment: Vector3::new(m[0], m[1], m[2]),
            };
            let loaded = rnea(&model, &mut data, &q, &qd, &qdd, Some(&wrench)).to_vec();
            let free = rnea(&model, &mut data, &q, &qd, &qdd, None).to_vec();
            forward_kinematics(&model, &q, &mut kin);
            let jacobian = frame_jacobian(&model, &kin, model.tool());
            let w = DVector::from_column_slice(&[f[0], f[1], f[2], m[0], m[1], m[2]]);
            let expected = DVector::from_vec(free) - jacobian.transpose() * w;
            assert_close(
                &format!("{} tip wrench", model.name),
                &loaded,
                expected.as_slice(),
                1e-12,
                1e-300,
            );
        }
    }
}

#[test]
fn coriolis_matches_lagrangian_from_mass_matrix() {
    // psi(q, q') = M'(q) q' - 1/2 d/dq (q'^T M q'), with M' = dM/dt along q' — built from
    // finite differences of M only, so it checks RNEA's velocity terms against CRBA.
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let h = 1e-5;
    for model in models() {
        let n = model.dof_count();
        let mut data = Dynamics::new(&model);
        for _ in 0..5 {
            let q = random_vector(&mut rng, n, 3.0);
            let qd = random_vector(&mut rng, n, 2.0);
            let qd_vec = DVector::from_vec(qd.clone());
            let mut m_at = |shift: &dyn Fn(usize) -> f64| -> DMatrix<f64> {
                let shifted: Vec<f64> = (0..n).map(|i| q[i] + shift(i)).collect();
                mass_matrix(&model, &mut data, &shifted).clone()
            };
            let m_dot = (m_at(&|i| h * qd[i]) - m_at(&|i| -h * qd[i])) / (2.0 * h);
            let mut expected = &m_dot * &qd_vec;
            for k in 0..n {
                let dm_dqk = (m_at(&|i| if i == k { h } else { 0.0 })
                    - m_at(&|i| if i == k { -h } else { 0.0 }))
                    / (2.0 * h);
                expected[k] -= 0.5 * qd_vec.dot(&(&dm_dqk * &qd_vec));
            }
            let psi = bias_forces(&model, &mut data, &q, &qd).to_vec();
            assert_close(
                &format!("{} Coriolis", model.name),
                &psi,
                expected.as_slice(),
                1e-7,
                1e-300,
            );
        }
    }
}

//! Links welded by fixed joints merged into their parent's body (as Pinocchio and MuJoCo's
//! `fusestatic` import them) give the same dynamics as one body per link: M(q), the bias
//! C(q, q') q' + G(q) and the Jacobian of every link frame agree to 1e-14 relative, and
//! every link stays addressable as a frame at the same pose.
//!
//! Tolerance: the two models differ only in the order of the sums (a welded link's inertia
//! is added once at import, rather than propagated through a fixed joint at each
//! evaluation): rounding, a few 1e-16 relative; 1e-14 leaves a margin of ten.

use millsim::dynamics::{bias_forces, gravity_forces, mass_matrix, Dynamics};
use millsim::kinematics::{forward_kinematics, frame_jacobian, frame_pose, Kinematics};
use millsim::model::urdf_import::{import, parse, FixedLinks};
use millsim::model::RobotModel;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Fixed links with mass and rotated inertials: a flange on the root, a bracket inside the
/// chain (a moving link hangs from it), a branch of two welded links, a massless tool tip,
/// and a prismatic joint.
const WELDED: &str = r#"<?xml version="1.0"?>
<robot name="welded">
  <link name="base"><inertial><mass value="5"/><inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.3"/></inertial></link>
  <link name="flange"><inertial><origin xyz="0 0 0.02" rpy="0.1 0 0"/><mass value="0.7"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.003"/></inertial></link>
  <link name="upper"><inertial><origin xyz="0.1 0 0.2" rpy="0.1 0.2 0.3"/><mass value="2"/><inertia ixx="0.05" ixy="0.001" ixz="0.002" iyy="0.06" iyz="0.003" izz="0.07"/></inertial></link>
  <link name="bracket"><inertial><origin xyz="0.03 0.01 0.05" rpy="0 0.5 0.2"/><mass value="0.4"/><inertia ixx="0.001" ixy="0.0001" ixz="0" iyy="0.0012" iyz="0" izz="0.0009"/></inertial></link>
  <link name="sensor"><inertial><origin xyz="0 0.02 0"/><mass value="0.15"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial></link>
  <link name="camera"><inertial><origin xyz="0.01 0 0" rpy="0.3 0.3 0"/><mass value="0.2"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0001"/></inertial></link>
  <link name="fore"><inertial><origin xyz="0.15 0 0.1" rpy="0.5 0 0"/><mass value="1.2"/><inertia ixx="0.015" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.012"/></inertial></link>
  <link name="slider"><inertial><origin xyz="0.02 0.01 0.03"/><mass value="0.6"/><inertia ixx="0.003" ixy="0" ixz="0.0002" iyy="0.004" iyz="0" izz="0.002"/></inertial></link>
  <link name="tip"/>
  <joint name="mount" type="fixed"><parent link="base"/><child link="flange"/><origin xyz="0 0 0.1" rpy="0 0 0.4"/></joint>
  <joint name="shoulder" type="revolute"><parent link="flange"/><child link="upper"/><origin xyz="0 0 0.05" rpy="0.2 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="weld" type="fixed"><parent link="upper"/><child link="bracket"/><origin xyz="0 0.05 0.4" rpy="0 0.7 0"/></joint>
  <joint name="sensor_mount" type="fixed"><parent link="bracket"/><child link="sensor"/><origin xyz="0.05 0 0" rpy="0.3 0 0.1"/></joint>
  <joint name="camera_mount" type="fixed"><parent link="sensor"/><child link="camera"/><origin xyz="0 0.03 0" rpy="0 0 1.2"/></joint>
  <joint name="elbow" type="continuous"><parent link="bracket"/><child link="fore"/><origin xyz="0 0 0.1" rpy="0.2 0.1 0"/><axis xyz="1 0 1"/></joint>
  <joint name="slide" type="prismatic"><parent link="fore"/><child link="slider"/><origin xyz="0.3 0 0" rpy="0 0.4 0"/><axis xyz="1 0 0"/><limit lower="-0.2" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="tool" type="fixed"><parent link="slider"/><child link="tip"/><origin xyz="0 0 0.08"/></joint>
</robot>"#;

fn models() -> (RobotModel, RobotModel) {
    let robot = parse(WELDED, "welded.urdf").unwrap();
    let merged = import(&robot, "welded.urdf", None, FixedLinks::Merge).unwrap();
    let kept = import(&robot, "welded.urdf", None, FixedLinks::Keep).unwrap();
    assert!(merged.warnings.is_empty(), "{:?}", merged.warnings);
    (merged.model, kept.model)
}

#[track_caller]
fn assert_close(label: &str, a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len(), "{label}");
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(
        worst <= 1e-14 * scale,
        "{label}: max difference {worst:e}, scale {scale:e}"
    );
}

#[test]
fn merged_fixed_links_keep_the_dynamics_and_the_frames() {
    let (merged, kept) = models();
    // base, upper, fore, slider: the five welded links are frames only.
    assert_eq!(merged.bodies.len(), 4);
    assert_eq!(kept.bodies.len(), 9);
    assert_eq!(merged.dof_count(), 3);
    assert_eq!(merged.dof_joint_names(), kept.dof_joint_names());
    assert_eq!(merged.frames.len(), 9);
    assert_eq!(merged.tool().name, "tip");
    let mass = |m: &RobotModel| m.bodies.iter().map(|b| b.inertia.mass).sum::<f64>();
    assert!((mass(&merged) - mass(&kept)).abs() < 1e-14);

    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (mut dm, mut dk) = (Dynamics::new(&merged), Dynamics::new(&kept));
    let (mut km, mut kk) = (Kinematics::new(&merged), Kinematics::new(&kept));
    for _ in 0..50 {
        let q: Vec<f64> = vec![
            rng.random_range(-2.0..2.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-0.2..0.2),
        ];
        let qd: Vec<f64> = (0..3).map(|_| rng.random_range(-2.0..2.0)).collect();
        assert_close(
            "M",
            mass_matrix(&merged, &mut dm, &q).as_slice(),
            mass_matrix(&kept, &mut dk, &q).as_slice(),
        );
        let bias = |model: &RobotModel, data: &mut Dynamics| -> Vec<f64> {
            let c = bias_forces(model, data, &q, &qd).to_vec();
            let g = gravity_forces(model, data, &q).to_vec();
            c.iter().zip(&g).map(|(c, g)| c + g).collect()
        };
        assert_close("bias", &bias(&merged, &mut dm), &bias(&kept, &mut dk));
        forward_kinematics(&merged, &q, &mut km);
        forward_kinematics(&kept, &q, &mut kk);
        for frame in &merged.frames {
            let other = kept.frames.iter().find(|f| f.name == frame.name).unwrap();
            assert_close(
                &format!("Jacobian of {}", frame.name),
                frame_jacobian(&merged, &km, frame).as_slice(),
                frame_jacobian(&kept, &kk, other).as_slice(),
            );
            let (a, b) = (frame_pose(&km, frame), frame_pose(&kk, other));
            assert!(
                (a.translation.vector - b.translation.vector).norm() < 1e-14
                    && a.rotation.angle_to(&b.rotation) < 1e-14,
                "pose of {}",
                frame.name
            );
        }
    }
}

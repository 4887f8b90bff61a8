//! Emit the Table 1 model, read the files back, and compare with the model.
//!
//! - The URDF through `urdf_rs::read_file`: masses, centres of mass, inertia elements and
//!   joint positions equal bit for bit; joint rotations through rpy to `RPY_TOL`; the frame
//!   links and the whole chain at several configurations against our forward kinematics.
//! - The MJCF text parsed back: every number equal bit for bit.
//! - Both files loaded in MuJoCo (through `millsim::plant`, needs the project venv:
//!   `python/setup.sh`): names and order, options, body poses, the tool site, and the mass
//!   matrix and bias forces against our dynamics.
//! - Names with `& < > " '` survive both files and MuJoCo.
//!
//! Tolerances, each with its reason:
//! - `RPY_TOL` = 1e-15: a URDF rotation is rebuilt from three angles (atan2 on the way out,
//!   sin/cos and two products on the way in): a few roundings of O(1) numbers, ~4e-16.
//! - `POSE_TOL` = 1e-14 (m, and rotation-matrix entries): poses composed through up to
//!   eight transforms with lengths of O(1 m), each product rounding at ~2e-16; the two sides
//!   compose in different orders (quaternions here, matrices or rpy there).
//! - `DYNAMICS_REL_TOL` = 1e-13 relative to the largest entry: MuJoCo's CRBA/RNE against
//!   ours on numbers that agree to the last bit, except MuJoCo's diagonalisation of the
//!   inertia (`fullinertia` -> principal moments and a quaternion, ~1e-16 relative); a few
//!   hundred roundings of entries up to ~1e3 kg*m^2.

use std::path::{Path, PathBuf};

use millsim::dynamics::{bias_forces, gravity_forces, mass_matrix, Dynamics};
use millsim::emit::{self, urdf::rotation_from_rpy, EmitOptions, Scene, TOOL_TIP};
use millsim::kinematics::{forward_kinematics, frame_pose, Kinematics};
use millsim::model::{robot_file, JointKind, RobotModel};
use millsim::plant::{MujocoPlant, ToolPoint};
use nalgebra::{DMatrix, Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const RPY_TOL: f64 = 1e-15;
const POSE_TOL: f64 = 1e-14;
const DYNAMICS_REL_TOL: f64 = 1e-13;

fn model() -> (RobotModel, Scene) {
    let model = millsim::resources::default_model();
    let path = model.as_path();
    let file = robot_file::load(path).expect("the shipped model loads");
    let scene = emit::scene_from_file(&file, &path.display().to_string()).expect("scene");
    (file.robot, scene)
}

/// Emits into a fresh scratch directory; returns the MJCF and URDF paths.
fn emit_to_scratch(tag: &str, model: &RobotModel, scene: &Scene) -> [PathBuf; 2] {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("emit_roundtrip_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let emitted = emit::emit(model, scene, &EmitOptions::default(), "test").expect("emits");
    emit::write_files(model, &emitted, &dir).expect("writes")
}

fn configurations(seed: u64, count: usize, n: usize) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut all = vec![vec![0.0; n]];
    for _ in 0..count {
        all.push((0..n).map(|_| rng.random_range(-3.1..3.1)).collect());
    }
    all
}

fn max_abs_diff(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    let dp = (a.translation.vector - b.translation.vector).abs().max();
    let dr = (a.rotation.to_rotation_matrix().matrix() - b.rotation.to_rotation_matrix().matrix())
        .abs()
        .max();
    dp.max(dr)
}

#[track_caller]
fn assert_pose(actual: &Isometry3<f64>, expected: &Isometry3<f64>, tol: f64, what: &str) {
    let diff = max_abs_diff(actual, expected);
    assert!(
        diff <= tol,
        "{what}: differs by {diff:e} (tol {tol:e})\n  got {actual}\n  expected {expected}"
    );
}

// --- URDF ---------------------------------------------------------------------------------

fn urdf_pose(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(pose.xyz[0], pose.xyz[1], pose.xyz[2]),
        rotation_from_rpy(*pose.rpy),
    )
}

#[test]
fn urdf_reads_back_to_the_model() {
    let (model, scene) = model();
    let [_, urdf_path] = emit_to_scratch("urdf", &model, &scene);
    let robot = urdf_rs::read_file(&urdf_path).expect("urdf-rs reads the emitted URDF");
    assert_eq!(robot.name, model.name);
    let link = |name: &str| {
        robot
            .links
            .iter()
            .find(|l| l.name == name)
            .unwrap_or_else(|| panic!("link {name}"))
    };
    let joint = |name: &str| {
        robot
            .joints
            .iter()
            .find(|j| j.name == name)
            .unwrap_or_else(|| panic!("joint {name}"))
    };

    for body in &model.bodies {
        let inertial = &link(&body.name).inertial;
        let i = &body.inertia.inertia_about_com;
        // Exact: the text is the shortest round-trip form of each double.
        assert_eq!(inertial.mass.value, body.inertia.mass, "{} mass", body.name);
        assert_eq!(
            *inertial.origin.xyz,
            [body.inertia.com.x, body.inertia.com.y, body.inertia.com.z]
        );
        assert_eq!(*inertial.origin.rpy, [0.0; 3]);
        let t = &inertial.inertia;
        assert_eq!(
            [t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz],
            [
                i[(0, 0)],
                i[(0, 1)],
                i[(0, 2)],
                i[(1, 1)],
                i[(1, 2)],
                i[(2, 2)]
            ],
            "{} inertia",
            body.name
        );
        let j = joint(&body.joint.name);
        assert_eq!(j.child.link, body.name);
        let parent = body
            .parent
            .map_or(emit::URDF_ROOT_LINK, |p| model.bodies[p].name.as_str());
        assert_eq!(j.parent.link, parent);
        let JointKind::Revolute {
            axis,
            limits_rad: None,
        } = &body.joint.kind
        else {
            panic!("the Table 1 joints are revolute without limits");
        };
        assert_eq!(j.joint_type, urdf_rs::JointType::Continuous);
        assert_eq!(*j.axis.xyz, [axis.x, axis.y, axis.z]);
        let t = &body.parent_from_joint.translation;
        assert_eq!(*j.origin.xyz, [t.x, t.y, t.z], "{} origin", j.name);
        assert_pose(
            &urdf_pose(&j.origin),
            &body.parent_from_joint,
            RPY_TOL,
            &j.name,
        );
        assert!(
            j.dynamics.is_none(),
            "no damping or friction in the Table 1 file"
        );
    }
    for (index, frame) in model.frames.iter().enumerate() {
        let name = emit::emitted_frame_name(&model, index);
        let l = link(name);
        assert_eq!(l.inertial.mass.value, 0.0);
        let j = joint(&format!("{name}_joint"));
        assert_eq!(j.joint_type, urdf_rs::JointType::Fixed);
        assert_eq!(j.parent.link, model.bodies[frame.body].name);
        assert_pose(&urdf_pose(&j.origin), &frame.body_from_frame, RPY_TOL, name);
    }
    // Visuals only: the tool on the tool tip link, the boxes on the root.
    assert_eq!(link(TOOL_TIP).visual.len(), 2);
    assert_eq!(link(emit::URDF_ROOT_LINK).visual.len(), scene.boxes.len());
    assert!(robot.links.iter().all(|l| l.collision.is_empty()));

    // The whole chain: URDF poses composed at q against our forward kinematics.
    let mut kinematics = Kinematics::new(&model);
    for q in configurations(5, 10, model.dof_count()) {
        forward_kinematics(&model, &q, &mut kinematics);
        let mut world_from_link = std::collections::HashMap::new();
        world_from_link.insert(emit::URDF_ROOT_LINK.to_string(), Isometry3::identity());
        // Joints are listed parents first (bodies in order, then frames).
        for j in &robot.joints {
            let parent = world_from_link[&j.parent.link];
            let motion = match model.bodies.iter().find(|b| b.joint.name == j.name) {
                Some(b) => {
                    let a = &j.axis.xyz;
                    let axis = nalgebra::Unit::new_normalize(Vector3::new(a[0], a[1], a[2]));
                    UnitQuaternion::from_axis_angle(&axis, q[b.dof.unwrap()])
                }
                None => UnitQuaternion::identity(),
            };
            let pose = parent * urdf_pose(&j.origin) * motion;
            world_from_link.insert(j.child.link.clone(), pose);
        }
        for (i, body) in model.bodies.iter().enumerate() {
            assert_pose(
                &world_from_link[&body.name],
                &kinematics.world_from_body[i],
                POSE_TOL,
                &body.name,
            );
        }
        for (index, frame) in model.frames.iter().enumerate() {
            let name = emit::emitted_frame_name(&model, index);
            assert_pose(
                &world_from_link[name],
                &frame_pose(&kinematics, frame),
                POSE_TOL,
                name,
            );
        }
    }
}

// --- MJCF text ----------------------------------------------------------------------------

/// One element of the emitted MJCF (one per line by construction), with the name of the
/// body it sits in.
#[derive(Debug)]
struct MjcfElement {
    tag: String,
    attributes: Vec<(String, String)>,
    in_body: Option<String>,
}

impl MjcfElement {
    fn get(&self, key: &str) -> &str {
        self.attributes
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
            .unwrap_or_else(|| panic!("<{}> has no `{key}`", self.tag))
    }
    fn numbers(&self, key: &str) -> Vec<f64> {
        self.get(key)
            .split(' ')
            .map(|v| v.parse().expect("a number"))
            .collect()
    }
}

fn unescape(text: &str) -> String {
    text.replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&#9;", "\t")
        .replace("&#10;", "\n")
        .replace("&#13;", "\r")
        .replace("&amp;", "&")
}

fn parse_mjcf(text: &str) -> Vec<MjcfElement> {
    let mut bodies: Vec<String> = Vec::new();
    let mut elements = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with("<?") || line.starts_with("<!--") {
            continue;
        }
        if let Some(tag) = line.strip_prefix("</") {
            if tag == "body>" {
                bodies.pop();
            }
            continue;
        }
        let inner = line.trim_start_matches('<');
        let self_closing = inner.ends_with("/>");
        let inner = inner.trim_end_matches('>').trim_end_matches('/');
        let (tag, mut rest) = inner.split_once(' ').unwrap_or((inner, ""));
        let mut attributes = Vec::new();
        while let Some((key, after)) = rest.split_once("=\"") {
            let (value, after) = after.split_once('"').expect("closing quote");
            attributes.push((key.trim().to_string(), unescape(value)));
            rest = after;
        }
        let element = MjcfElement {
            tag: tag.to_string(),
            attributes,
            in_body: bodies.last().cloned(),
        };
        if tag == "body" && !self_closing {
            bodies.push(element.get("name").to_string());
        }
        elements.push(element);
    }
    elements
}

fn pose_numbers(pose: &Isometry3<f64>) -> (Vec<f64>, Vec<f64>) {
    let q = pose.rotation.quaternion();
    (
        pose.translation.vector.as_slice().to_vec(),
        vec![q.w, q.i, q.j, q.k],
    )
}

#[test]
fn mjcf_numbers_parse_back_to_the_model_bit_for_bit() {
    let (model, scene) = model();
    let emitted = emit::emit(&model, &scene, &EmitOptions::default(), "test").unwrap();
    let elements = parse_mjcf(&emitted.mjcf);
    let of = |tag: &'static str| elements.iter().filter(move |e| e.tag == tag);

    let option = of("option").next().unwrap();
    assert_eq!(option.get("integrator"), "Euler");
    assert_eq!(option.numbers("gravity"), model.gravity.as_slice());
    assert_eq!(
        of("compiler").next().unwrap().get("inertiafromgeom"),
        "false"
    );

    let bodies: Vec<&MjcfElement> = of("body").collect();
    assert_eq!(bodies.len(), model.bodies.len());
    for (element, body) in bodies.iter().zip(&model.bodies) {
        assert_eq!(element.get("name"), body.name, "bodies in model order");
        let parent = body.parent.map(|p| model.bodies[p].name.clone());
        assert_eq!(element.in_body, parent, "{} nesting", body.name);
        let (pos, quat) = pose_numbers(&body.parent_from_joint);
        assert_eq!(element.numbers("pos"), pos, "{} pos", body.name);
        assert_eq!(element.numbers("quat"), quat, "{} quat", body.name);
    }
    for inertial in of("inertial") {
        let name = inertial.in_body.as_deref().unwrap();
        let body = &model.bodies[model.body_index(name).unwrap()];
        let i = &body.inertia.inertia_about_com;
        assert_eq!(inertial.numbers("mass"), [body.inertia.mass]);
        assert_eq!(inertial.numbers("pos"), body.inertia.com.as_slice());
        assert_eq!(
            inertial.numbers("fullinertia"),
            [
                i[(0, 0)],
                i[(1, 1)],
                i[(2, 2)],
                i[(0, 1)],
                i[(0, 2)],
                i[(1, 2)]
            ],
            "{name} fullinertia (MuJoCo order xx yy zz xy xz yz)"
        );
    }
    let joints: Vec<&MjcfElement> = of("joint").collect();
    assert_eq!(joints.len(), model.dof_count());
    for joint in &joints {
        let body = &model.bodies[model.body_index(joint.in_body.as_deref().unwrap()).unwrap()];
        assert_eq!(joint.get("name"), body.joint.name);
        let JointKind::Revolute { axis, .. } = &body.joint.kind else {
            panic!()
        };
        assert_eq!(joint.numbers("axis"), axis.as_slice());
        assert_eq!(joint.get("limited"), "false");
        assert_eq!(joint.numbers("armature"), [body.joint.passive.armature]);
        assert_eq!(joint.numbers("damping"), [body.joint.passive.damping]);
        assert_eq!(joint.numbers("frictionloss"), [body.joint.passive.friction]);
    }
    let sites: Vec<&MjcfElement> = of("site").collect();
    assert_eq!(sites.len(), model.frames.len());
    for (index, frame) in model.frames.iter().enumerate() {
        let name = emit::emitted_frame_name(&model, index);
        let site = sites
            .iter()
            .find(|s| s.get("name") == name)
            .expect("a site per frame");
        assert_eq!(
            site.in_body.as_deref(),
            Some(model.bodies[frame.body].name.as_str())
        );
        let (pos, quat) = pose_numbers(&frame.body_from_frame);
        assert_eq!(site.numbers("pos"), pos, "{name}");
        assert_eq!(site.numbers("quat"), quat, "{name}");
    }
    let motors: Vec<&str> = of("motor").map(|m| m.get("joint")).collect();
    assert_eq!(motors, model.dof_joint_names());
    for geom in of("geom") {
        assert_eq!((geom.get("contype"), geom.get("conaffinity")), ("0", "0"));
        assert_eq!(geom.get("mass"), "0");
    }
}

// --- MuJoCo -------------------------------------------------------------------------------

#[track_caller]
fn assert_matrix_rel(actual: &DMatrix<f64>, expected: &DMatrix<f64>, what: &str) {
    let scale = expected.abs().max();
    let diff = (actual - expected).abs().max();
    assert!(
        diff <= DYNAMICS_REL_TOL * scale,
        "{what}: differs by {diff:e}, {:e} of the largest entry (tol {DYNAMICS_REL_TOL:e})",
        diff / scale
    );
}

#[test]
fn mujoco_loads_both_files_to_our_kinematics_and_dynamics() {
    let (model, scene) = model();
    let [mjcf_path, urdf_path] = emit_to_scratch("mujoco", &model, &scene);
    let mut mjcf = MujocoPlant::load_mjcf(&mjcf_path).unwrap_or_else(|e| panic!("{e}"));
    let mut urdf = MujocoPlant::load_urdf(&urdf_path).unwrap_or_else(|e| panic!("{e}"));
    let n = model.dof_count();

    let info = mjcf.info().clone();
    let body_names: Vec<&str> = model.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(info.body_names, body_names, "MuJoCo's body order is ours");
    assert_eq!(
        info.joint_names,
        model.dof_joint_names(),
        "and so is the dof order"
    );
    assert_eq!((info.nq, info.nv, info.nu), (n, n, n));
    assert_eq!(info.timestep, EmitOptions::default().timestep_s);
    assert_eq!(info.gravity, model.gravity);
    assert_eq!(info.integrator, "euler");
    for index in 0..model.frames.len() {
        assert!(info
            .site_names
            .iter()
            .any(|s| s == emit::emitted_frame_name(&model, index)));
    }
    let tool = model.tool();
    let tool_site = mjcf.site_frame(TOOL_TIP).unwrap();
    assert_eq!(tool_site.body_name, model.bodies[tool.body].name);
    // MuJoCo normalises the site quaternion: an ulp at most.
    assert_pose(
        &tool_site.body_from_site,
        &tool.body_from_frame,
        1e-16,
        "tool_tip site",
    );

    // The URDF keeps every link as a body: the frame links are bodies named like the sites.
    let urdf_info = urdf.info().clone();
    let urdf_tool = ToolPoint {
        body_name: TOOL_TIP.to_string(),
        point_in_body: [0.0; 3],
    };
    let mut dynamics = Dynamics::new(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let zero = vec![0.0; n];
    for q in configurations(17, 8, n) {
        let qd: Vec<f64> = (0..n).map(|_| rng.random_range(-1.5..1.5)).collect();
        let from_mjcf = mjcf
            .evaluate(&q, &qd, &zero, &tool_site.tool_point(), [0.0; 3], [0.0; 3])
            .unwrap();
        let from_urdf = urdf
            .evaluate(&q, &qd, &zero, &urdf_tool, [0.0; 3], [0.0; 3])
            .unwrap();
        let mut kinematics = Kinematics::new(&model);
        forward_kinematics(&model, &q, &mut kinematics);
        for (i, name) in body_names.iter().enumerate() {
            assert_pose(
                &from_mjcf.world_from_body[i],
                &kinematics.world_from_body[i],
                POSE_TOL,
                name,
            );
            let u = urdf_info.body_names.iter().position(|b| b == name).unwrap();
            assert_pose(
                &from_urdf.world_from_body[u],
                &kinematics.world_from_body[i],
                POSE_TOL,
                name,
            );
        }
        for (index, frame) in model.frames.iter().enumerate() {
            let name = emit::emitted_frame_name(&model, index);
            let u = urdf_info.body_names.iter().position(|b| b == name).unwrap();
            assert_pose(
                &from_urdf.world_from_body[u],
                &frame_pose(&kinematics, frame),
                POSE_TOL,
                name,
            );
        }
        let tip = frame_pose(&kinematics, tool).translation.vector;
        assert!(
            (from_mjcf.point_world - tip).abs().max() <= POSE_TOL,
            "tool tip"
        );

        let ours_m = mass_matrix(&model, &mut dynamics, &q).clone();
        let psi = DMatrix::from_column_slice(n, 1, bias_forces(&model, &mut dynamics, &q, &qd));
        let g = DMatrix::from_column_slice(n, 1, gravity_forces(&model, &mut dynamics, &q));
        let ours_bias = psi + g;
        for (label, evaluation) in [("MJCF", &from_mjcf), ("URDF", &from_urdf)] {
            assert_matrix_rel(
                &evaluation.mass_matrix,
                &ours_m,
                &format!("{label} mass matrix"),
            );
            let bias = DMatrix::from_column_slice(n, 1, evaluation.bias.as_slice());
            assert_matrix_rel(&bias, &ours_bias, &format!("{label} bias forces"));
        }
    }
}

// --- names --------------------------------------------------------------------------------

#[test]
fn names_with_xml_characters_survive_both_files_and_mujoco() {
    let (mut model, scene) = model();
    let odd = r#"l&nk<1>"q'"#;
    model.bodies[0].name = odd.to_string();
    model.bodies[1].joint.name = r#"j&<2>"'"#.to_string();
    model.frames[2].name = r#"fr'&"3"#.to_string();
    let emitted = emit::emit(&model, &scene, &EmitOptions::default(), r#"a&b<c>.toml"#).unwrap();
    for text in [&emitted.mjcf, &emitted.urdf] {
        assert!(!text.contains(odd), "raw name in the output");
    }
    assert!(emitted
        .mjcf
        .contains("name=\"l&amp;nk&lt;1&gt;&quot;q&apos;\""));

    let robot = urdf_rs::read_from_string(&emitted.urdf).expect("urdf-rs reads it");
    assert!(robot.links.iter().any(|l| l.name == odd));
    assert!(robot
        .joints
        .iter()
        .any(|j| j.name == model.bodies[1].joint.name));
    assert!(robot.joints.iter().any(|j| j.parent.link == odd));
    assert!(robot.links.iter().any(|l| l.name == model.frames[2].name));

    let elements = parse_mjcf(&emitted.mjcf);
    assert!(elements
        .iter()
        .any(|e| e.tag == "body" && e.get("name") == odd));

    let [mjcf_path, urdf_path] = emit_to_scratch("names", &model, &scene);
    for plant in [
        MujocoPlant::load_mjcf(&mjcf_path),
        MujocoPlant::load_urdf(&urdf_path),
    ] {
        let plant = plant.unwrap_or_else(|e| panic!("{e}"));
        assert!(
            plant.info().body_names.iter().any(|b| b == odd),
            "{:?}",
            plant.info().body_names
        );
        assert!(plant
            .info()
            .joint_names
            .contains(&model.bodies[1].joint.name));
    }
}

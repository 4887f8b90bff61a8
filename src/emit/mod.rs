//! Emission of a [`RobotModel`] as MJCF ([`mjcf`]) and URDF ([`urdf`]), with the visual
//! scene of the model file (the tool, the workpiece, the clamping platform) as a
//! [`Scene`].
//!
//! Guarantees:
//! - **Same numbers.** Every number is written with [`xml::fmt_f64`] (MJCF) or Rust's `{}`
//!   (URDF, through `urdf-rs`), both the shortest text that parses back to the same `f64`:
//!   masses, centres of mass, inertia tensors, joint placements and axes reach MuJoCo
//!   and urdfdom bit for bit. The only conversions are the URDF rpy angles (the rotation
//!   they rebuild agrees with ours to a few 1e-16) and whatever the reader does itself
//!   (MuJoCo diagonalises a `fullinertia` and normalises quaternions).
//! - **Same dynamics.** Bodies carry their explicit inertia (never one inferred from
//!   geoms); joints have exactly the passive terms of [`crate::model::JointPassive`]
//!   (zero unless the model file sets them); visual geoms neither collide nor have mass.
//! - **Deterministic.** The text depends on the model and the scene only (no time stamp,
//!   no absolute path), so the committed files are checked byte for byte.
//! - **Same order.** MuJoCo numbers bodies depth first; emission refuses a model whose
//!   bodies are not stored in that order, so body and dof indices agree with ours.

pub mod mjcf;
pub mod urdf;
pub mod xml;

use crate::model::process::{tool_from_table, Tool};
use crate::model::robot_file::RobotFile;
use crate::model::workcell::{workcell_from_table, WorkBox};
use crate::model::{ModelError, RobotModel};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Name of the MJCF site (and of the URDF link) at the tool frame E.
pub const TOOL_TIP: &str = "tool_tip";
/// Name of the URDF root link, fixed to the world (the base frame 0).
pub const URDF_ROOT_LINK: &str = "base_link";

/// Errors of emitting a model. Messages name the element, the attribute and the value.
#[derive(Debug, thiserror::Error)]
pub enum EmitError {
    #[error("{element} attribute `{attribute}` = {values:?}: MJCF and URDF cannot carry a non-finite number")]
    NotFinite {
        element: String,
        attribute: String,
        values: Vec<f64>,
    },
    #[error("name {name:?}: {reason}")]
    BadName { name: String, reason: String },
    #[error("two {kind}s are named {name:?}: names must be unique")]
    DuplicateName { kind: &'static str, name: String },
    #[error("body '{body}' (index {index}) is out of depth-first order: {reason}")]
    BodyOrder {
        body: String,
        index: usize,
        reason: String,
    },
    #[error("scene: {what} = {value}: {reason}")]
    BadScene {
        what: String,
        value: String,
        reason: String,
    },
    #[error("`{key}` = {value}: {reason}")]
    BadOption {
        key: &'static str,
        value: String,
        reason: String,
    },
    #[error("urdf-rs could not write the URDF: {0}")]
    Urdf(String),
    #[error("cannot write {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}

/// The end mill, drawn as two coaxial cylinders along the tool axis `z_E`, from the tip
/// (the origin of E) into `+z_E`: the fluted part, then the shank.
#[derive(Clone, Debug, PartialEq)]
pub struct ToolGeometry {
    /// D (D_1 of Table 1), m.
    pub cutting_diameter_m: f64,
    /// Length of the fluted part from the tip (L_2 of Table 1), m.
    pub flute_length_m: f64,
    /// D_2 of Table 1, m.
    pub shank_diameter_m: f64,
    /// Overall length from the tip (L_1 of Table 1), m; at least `flute_length_m`.
    pub overall_length_m: f64,
}

impl ToolGeometry {
    /// The drawing of a loaded tool.
    pub fn of(tool: &Tool) -> Self {
        Self {
            cutting_diameter_m: tool.diameter,
            flute_length_m: tool.flute_length,
            shank_diameter_m: tool.shank_diameter,
            overall_length_m: tool.overall_length,
        }
    }
}

/// A box drawn in the scene (the workpiece, the clamping platform).
#[derive(Clone, Debug, PartialEq)]
pub struct VisualBox {
    pub name: String,
    /// The body it is fixed to, `None` for the world.
    pub body: Option<usize>,
    /// Full edge lengths along the box's own x, y, z axes, m.
    pub size_m: [f64; 3],
    /// Pose of the box centre (axes along its edges) in the body frame or the world.
    pub pose: Isometry3<f64>,
    pub rgba: [f64; 4],
}

impl VisualBox {
    /// A box of the work cell, fixed to the world.
    pub fn of_work_box(name: &str, work_box: &WorkBox, rgba: [f64; 4]) -> Self {
        Self {
            name: name.to_string(),
            body: None,
            size_m: work_box.size.into(),
            pose: Isometry3::from_parts(
                Translation3::from(work_box.center()),
                UnitQuaternion::identity(),
            ),
            rgba,
        }
    }
}

/// What the emitted files show besides the robot: visual only, no mass, no collision.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    /// Drawn at the tool frame E of the model.
    pub tool: Option<ToolGeometry>,
    pub boxes: Vec<VisualBox>,
}

/// Simulation options written into the MJCF `<option>`.
#[derive(Clone, Debug, PartialEq)]
pub struct EmitOptions {
    /// `<option timestep>`, s. The harness may change `mjModel.opt.timestep` at run time;
    /// the file's value is what a viewer or a plain `mj_step` loop uses.
    pub timestep_s: f64,
}

impl Default for EmitOptions {
    fn default() -> Self {
        // 1 kHz, a usual robot control rate: about 8 steps per tooth-passing period
        // (4 teeth at about 1946 rpm, 130 Hz).
        Self { timestep_s: 1e-3 }
    }
}

/// Both files as text, and what the URDF could not carry.
#[derive(Clone, Debug)]
pub struct Emitted {
    pub mjcf: String,
    pub urdf: String,
    /// Model data URDF has no place for (for example joint armature), one line each.
    pub warnings: Vec<String>,
}

/// Emits both files. `source` names the model file in the header comments (give a file
/// name, not a path, to keep the output independent of the checkout's location).
pub fn emit(
    model: &RobotModel,
    scene: &Scene,
    options: &EmitOptions,
    source: &str,
) -> Result<Emitted, EmitError> {
    let mjcf = mjcf::to_string(model, scene, options, source)?;
    let (urdf, warnings) = urdf::to_string(model, scene, source)?;
    Ok(Emitted {
        mjcf,
        urdf,
        warnings,
    })
}

/// `<robot>.xml` and `<robot>.urdf`, `<robot>` being the model's name.
pub fn file_names(model: &RobotModel) -> Result<(String, String), EmitError> {
    let name = &model.name;
    let bad = |reason: &str| EmitError::BadName {
        name: name.clone(),
        reason: format!("the robot's name becomes the file name: {reason}"),
    };
    if name.is_empty() || name == "." || name == ".." {
        return Err(bad("it is empty, '.' or '..'"));
    }
    if name
        .chars()
        .any(|c| c == '/' || c == '\\' || c.is_control())
    {
        return Err(bad("it contains a path separator or a control character"));
    }
    Ok((format!("{name}.xml"), format!("{name}.urdf")))
}

/// Writes `<robot>.xml` and `<robot>.urdf` into `out_dir` (created if missing) and
/// returns their paths. Each file is replaced whole ([`crate::output::write_file`]): a
/// plant loading it never reads one half written.
pub fn write_files(
    model: &RobotModel,
    emitted: &Emitted,
    out_dir: &Path,
) -> Result<[PathBuf; 2], EmitError> {
    let (mjcf_name, urdf_name) = file_names(model)?;
    std::fs::create_dir_all(out_dir).map_err(|source| EmitError::Io {
        path: out_dir.display().to_string(),
        source,
    })?;
    let paths = [out_dir.join(mjcf_name), out_dir.join(urdf_name)];
    for (path, text) in paths.iter().zip([&emitted.mjcf, &emitted.urdf]) {
        crate::output::write_file(path, text.as_bytes())?;
    }
    Ok(paths)
}

/// Colours of the scene (visual only).
const RGBA_WORKPIECE: [f64; 4] = [0.62, 0.64, 0.68, 1.0];
const RGBA_PLATFORM: [f64; 4] = [0.3, 0.32, 0.36, 1.0];
pub(crate) const RGBA_FLUTES: [f64; 4] = [0.85, 0.85, 0.9, 1.0];
pub(crate) const RGBA_SHANK: [f64; 4] = [0.55, 0.55, 0.6, 1.0];

/// Reads the scene out of a loaded model file: the tool of `[tool]` (read by
/// [`crate::model::process`]) and the boxes of `[workpiece]` and `[platform]` (read by
/// [`crate::model::workcell`]). Absent sections draw nothing; `[process]` is not needed.
/// `path` only labels the messages.
pub fn scene_from_file(file: &RobotFile, path: &str) -> Result<Scene, ModelError> {
    let tool = tool_from_table(&file.table, path)?;
    let cell = workcell_from_table(&file.table, path)?;
    let boxes = [
        ("workpiece", cell.workpiece, RGBA_WORKPIECE),
        ("platform", cell.platform, RGBA_PLATFORM),
    ]
    .into_iter()
    .filter_map(|(name, work_box, rgba)| Some(VisualBox::of_work_box(name, &work_box?, rgba)))
    .collect();
    Ok(Scene {
        tool: tool.as_ref().map(ToolGeometry::of),
        boxes,
    })
}

/// The name a model frame gets in the emitted files: the tool frame is `tool_tip`, the
/// others keep their names.
pub fn emitted_frame_name(model: &RobotModel, frame: usize) -> &str {
    if frame == model.tool_frame {
        TOOL_TIP
    } else {
        &model.frames[frame].name
    }
}

/// `model` with every body and frame name the emitters would refuse replaced by a free
/// one, for a model that is emitted only to be loaded (the trajectory twin), where names do
/// not enter the comparison (joints keep theirs: they are matched by name):
///
/// - a body named `world` (MuJoCo's world body, usual as the root link of a URDF: every UR
///   arm, xarm7, z1) or [`URDF_ROOT_LINK`] (the root the URDF emitter adds) becomes
///   `world_`, `base_link_` (`_2`, `_3`, ... appended while that is taken);
/// - a frame whose name a body, an earlier frame or a reserved name holds (the URDF import
///   keeps every link as a frame, also those that are bodies), or whose `<name>_joint`
///   a joint holds, becomes `<name>_frame` (suffixed in the same way). The tool frame is
///   emitted as [`TOOL_TIP`] whatever its name, and other frames keep off that name.
///
/// The renamed model passes the name checks of [`mjcf::to_string`] whenever its joint names
/// are unique and its names are non-empty XML text.
pub fn with_emittable_names(model: &RobotModel) -> RobotModel {
    let mut out = model.clone();
    // Every original name stays taken, so that a rename never takes another's name.
    let mut taken: HashSet<String> = model
        .bodies
        .iter()
        .map(|b| b.name.clone())
        .chain(model.frames.iter().map(|f| f.name.clone()))
        .collect();
    let mut joints: HashSet<String> = model.bodies.iter().map(|b| b.joint.name.clone()).collect();
    let fresh = |base: String, taken: &HashSet<String>, joints: &HashSet<String>| {
        let free = |c: &String| !taken.contains(c) && !joints.contains(&format!("{c}_joint"));
        std::iter::once(base.clone())
            .chain((2u64..).map(|i| format!("{base}_{i}")))
            .find(free)
            .unwrap_or(base)
    };
    let reserved = ["world", URDF_ROOT_LINK, TOOL_TIP];
    let mut bodies: HashSet<String> = HashSet::new();
    for body in &mut out.bodies {
        if reserved.contains(&body.name.as_str()) || bodies.contains(&body.name) {
            body.name = fresh(format!("{}_", body.name), &taken, &HashSet::new());
            taken.insert(body.name.clone());
        }
        bodies.insert(body.name.clone());
    }
    let mut frames: HashSet<String> = HashSet::new();
    for (index, frame) in out.frames.iter_mut().enumerate() {
        if index == model.tool_frame {
            continue;
        }
        let clashes = reserved.contains(&frame.name.as_str())
            || bodies.contains(&frame.name)
            || frames.contains(&frame.name)
            || joints.contains(&format!("{}_joint", frame.name));
        if clashes {
            frame.name = fresh(format!("{}_frame", frame.name), &taken, &joints);
            taken.insert(frame.name.clone());
        }
        frames.insert(frame.name.clone());
        joints.insert(format!("{}_joint", frame.name));
    }
    out
}

/// Checks what both formats need: usable, unique names, bodies in depth-first order, a
/// valid scene.
pub(crate) fn check_model_and_scene(model: &RobotModel, scene: &Scene) -> Result<(), EmitError> {
    file_names(model)?;
    let mut seen: HashSet<(&'static str, String)> = HashSet::new();
    let mut unique = |kind: &'static str, name: &str| -> Result<(), EmitError> {
        if name.is_empty() {
            return Err(EmitError::BadName {
                name: name.to_string(),
                reason: format!("a {kind} needs a non-empty name"),
            });
        }
        xml::escape(name)?;
        if !seen.insert((kind, name.to_string())) {
            return Err(EmitError::DuplicateName {
                kind,
                name: name.to_string(),
            });
        }
        Ok(())
    };
    // MuJoCo's world body and the URDF root take these names.
    unique("body", "world")?;
    unique("link", URDF_ROOT_LINK)?;
    for body in &model.bodies {
        unique("body", &body.name)?;
        unique("link", &body.name)?;
        unique("joint", &body.joint.name)?;
    }
    for index in 0..model.frames.len() {
        let name = emitted_frame_name(model, index);
        unique("site", name)?;
        unique("link", name)?;
        unique("joint", &format!("{name}_joint"))?;
    }
    if scene.tool.is_some() {
        unique("geom", mjcf::GEOM_FLUTES)?;
        unique("geom", mjcf::GEOM_SHANK)?;
    }
    for b in &scene.boxes {
        unique("geom", &b.name)?;
        if let Some(body) = b.body {
            if body >= model.bodies.len() {
                return Err(EmitError::BadScene {
                    what: format!("box '{}' body", b.name),
                    value: body.to_string(),
                    reason: format!("the model has {} bodies", model.bodies.len()),
                });
            }
        }
        if b.size_m.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(EmitError::BadScene {
                what: format!("box '{}' size_m", b.name),
                value: format!("{:?}", b.size_m),
                reason: "edges must be positive".into(),
            });
        }
    }
    if let Some(tool) = &scene.tool {
        let values = [
            tool.cutting_diameter_m,
            tool.flute_length_m,
            tool.shank_diameter_m,
            tool.overall_length_m,
        ];
        if values.iter().any(|v| !(v.is_finite() && *v > 0.0))
            || tool.flute_length_m > tool.overall_length_m
        {
            return Err(EmitError::BadScene {
                what: "tool".into(),
                value: format!("{tool:?}"),
                reason: "dimensions must be positive, the flutes no longer than the tool".into(),
            });
        }
    }
    check_depth_first(model)
}

/// MuJoCo numbers bodies (and dofs) depth first, children in file order. The emitters
/// write children in index order, so the model must already be in that order.
fn check_depth_first(model: &RobotModel) -> Result<(), EmitError> {
    let children = children_of(model);
    let mut order = Vec::with_capacity(model.bodies.len());
    let mut stack: Vec<usize> = model
        .bodies
        .iter()
        .enumerate()
        .filter(|(_, b)| b.parent.is_none())
        .map(|(i, _)| i)
        .rev()
        .collect();
    while let Some(body) = stack.pop() {
        order.push(body);
        stack.extend(children[body].iter().rev());
    }
    for (expected, actual) in order.iter().enumerate() {
        if *actual != expected {
            let body = &model.bodies[*actual];
            return Err(EmitError::BodyOrder {
                body: body.name.clone(),
                index: *actual,
                reason: format!(
                    "MuJoCo would number it {expected}; store the bodies depth first so that \
                     body and dof indices agree with MuJoCo's"
                ),
            });
        }
    }
    Ok(())
}

/// Children of every body, in index order.
pub(crate) fn children_of(model: &RobotModel) -> Vec<Vec<usize>> {
    let mut children = vec![Vec::new(); model.bodies.len()];
    for (index, body) in model.bodies.iter().enumerate() {
        if let Some(parent) = body.parent {
            children[parent].push(index);
        }
    }
    children
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::robot_file;
    use crate::model::{Body, Frame, Joint, JointKind, JointPassive, RigidInertia};
    use nalgebra::{Matrix3, Unit, Vector3};

    const MM: f64 = 1e-3;
    const TABLE1: &str = include_str!("../../models/table1_robot.toml");

    fn table1() -> RobotFile {
        robot_file::parse(TABLE1, "table1_robot.toml").expect("the shipped model loads")
    }

    /// The shipped file without the given sections, plus `extra` appended.
    fn variant(drop: &[&str], extra: &str) -> Result<Scene, ModelError> {
        let mut table: toml::Table = toml::from_str(TABLE1).unwrap();
        for key in drop {
            table.remove(*key);
        }
        let mut text = toml::to_string(&table).unwrap();
        text.push_str(extra);
        let file = robot_file::parse(&text, "variant.toml")?;
        scene_from_file(&file, "variant.toml")
    }

    fn body(name: &str, parent: Option<usize>) -> Body {
        Body {
            name: name.into(),
            parent,
            parent_from_joint: Isometry3::translation(0.0, 0.0, 0.1),
            joint: Joint {
                name: format!("{name}_j"),
                kind: JointKind::Revolute {
                    axis: Unit::new_normalize(Vector3::z()),
                    limits_rad: None,
                },
                passive: JointPassive::default(),
                drive: Default::default(),
            },
            inertia: RigidInertia {
                mass: 1.0,
                com: Vector3::zeros(),
                inertia_about_com: Matrix3::identity() * 0.01,
            },
            dof: None,
        }
    }

    fn tree(bodies: Vec<Body>) -> Result<RobotModel, ModelError> {
        let frames = vec![Frame {
            name: "tool".into(),
            body: bodies.len() - 1,
            body_from_frame: Isometry3::identity(),
        }];
        RobotModel::new(
            "tree".into(),
            bodies,
            frames,
            Vector3::new(0.0, 0.0, -9.81),
            0,
        )
    }

    #[test]
    fn scene_of_the_shipped_file() {
        let scene = scene_from_file(&table1(), "table1_robot.toml").unwrap();
        let tool = scene.tool.expect("[tool] is in the file");
        assert_eq!(tool.cutting_diameter_m, 10.0 * MM);
        assert_eq!(tool.flute_length_m, 22.0 * MM);
        assert_eq!(tool.overall_length_m, 70.0 * MM);
        let names: Vec<&str> = scene.boxes.iter().map(|b| b.name.as_str()).collect();
        assert_eq!(names, ["workpiece", "platform"]);
        let workpiece = &scene.boxes[0];
        // Top face centre (1296.6, -136, 765) mm, 50 mm thick: centre 25 mm lower.
        let top =
            workpiece.pose.translation.vector + Vector3::new(0.0, 0.0, workpiece.size_m[2] / 2.0);
        assert!((top - Vector3::new(1.2966, -0.136, 0.765)).norm() < 1e-15);
    }

    #[test]
    fn scene_sections_are_optional_and_checked() {
        let scene = variant(&["workpiece", "platform", "tool"], "").unwrap();
        assert_eq!(scene, Scene::default());
        // Emission reads [tool] on its own: no [process] needed.
        let without_process = variant(&["process", "cutting_case", "path"], "").unwrap();
        assert_eq!(
            without_process,
            scene_from_file(&table1(), "table1_robot.toml").unwrap()
        );
        // A workpiece without its box keys draws nothing.
        let scene = variant(&["workpiece"], "\n[workpiece]\nmaterial = \"Ti6Al4V\"\n").unwrap();
        assert_eq!(scene.boxes.len(), 1);
        let error = variant(
            &["workpiece"],
            "\n[workpiece]\nsize_mm = [1.0, 2.0, 3.0]\ncolour = 1\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            error.contains("workpiece") && error.contains("colour"),
            "{error}"
        );
        let error = variant(
            &["platform"],
            "\n[platform]\nsize_mm = [1.0, -2.0, 3.0]\ntop_face_center_mm = [0.0, 0.0, 0.0]\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            error.contains("platform.size_mm[1]") && error.contains("-2"),
            "{error}"
        );
    }

    #[test]
    fn duplicate_and_unusable_names_are_refused() {
        let file = table1();
        let scene = Scene::default();
        let mut model = file.robot.clone();
        model.bodies[2].name = "link1".into();
        assert!(matches!(
            check_model_and_scene(&model, &scene),
            Err(EmitError::DuplicateName { kind: "body", .. })
        ));
        let mut model = file.robot.clone();
        model.frames[0].name = TOOL_TIP.into();
        assert!(matches!(
            check_model_and_scene(&model, &scene),
            Err(EmitError::DuplicateName { kind: "site", .. })
        ));
        let mut model = file.robot.clone();
        model.bodies[0].name = "world".into();
        assert!(check_model_and_scene(&model, &scene).is_err());
        let mut model = file.robot.clone();
        model.bodies[1].joint.name = "bell\u{7}".into();
        assert!(matches!(
            check_model_and_scene(&model, &scene),
            Err(EmitError::BadName { .. })
        ));
        let mut model = file.robot.clone();
        model.name = "../escape".into();
        assert!(matches!(file_names(&model), Err(EmitError::BadName { .. })));
    }

    #[test]
    fn non_finite_numbers_are_refused_with_their_place() {
        let mut model = table1().robot;
        model.bodies[3].inertia.mass = f64::NAN;
        let scene = Scene::default();
        let error = mjcf::to_string(&model, &scene, &EmitOptions::default(), "t").unwrap_err();
        let message = error.to_string();
        assert!(
            message.contains("link4") && message.contains("mass"),
            "{message}"
        );
        assert!(urdf::to_string(&model, &scene, "t").is_err());
        let options = EmitOptions { timestep_s: 0.0 };
        assert!(mjcf::to_string(&table1().robot, &scene, &options, "t").is_err());
    }

    #[test]
    fn bodies_must_be_in_depth_first_order() {
        // a -> b -> d and a -> c: depth first is a, b, d, c.
        let good = tree(vec![
            body("a", None),
            body("b", Some(0)),
            body("d", Some(1)),
            body("c", Some(0)),
        ])
        .unwrap();
        assert!(check_model_and_scene(&good, &Scene::default()).is_ok());
        let bad = tree(vec![
            body("a", None),
            body("b", Some(0)),
            body("c", Some(0)),
            body("d", Some(1)),
        ])
        .unwrap();
        let error = check_model_and_scene(&bad, &Scene::default()).unwrap_err();
        assert!(
            matches!(error, EmitError::BodyOrder { ref body, .. } if body == "d"),
            "{error}"
        );
    }

    #[test]
    fn emission_is_deterministic() {
        let file = table1();
        let scene = scene_from_file(&file, "t").unwrap();
        let options = EmitOptions::default();
        let first = emit(&file.robot, &scene, &options, "table1_robot.toml").unwrap();
        let second = emit(&file.robot, &scene, &options, "table1_robot.toml").unwrap();
        assert_eq!(first.mjcf, second.mjcf);
        assert_eq!(first.urdf, second.urdf);
        assert!(first.warnings.is_empty(), "{:?}", first.warnings);
    }

    #[test]
    fn fixed_and_limited_joints_and_passive_terms() {
        let mut model = table1().robot;
        model.bodies[5].joint.kind = JointKind::Fixed;
        model.bodies[4].joint.kind = JointKind::Revolute {
            axis: Unit::new_normalize(Vector3::z()),
            limits_rad: Some((-2.0, 2.5)),
        };
        model.bodies[1].joint.passive = JointPassive {
            damping: 3.5,
            friction: 1.25,
            armature: 0.75,
        };
        let model = RobotModel::new(
            model.name.clone(),
            model.bodies,
            model.frames,
            model.gravity,
            model.tool_frame,
        )
        .unwrap();
        let scene = Scene::default();
        let text = mjcf::to_string(&model, &scene, &EmitOptions::default(), "t").unwrap();
        assert!(
            !text.contains("name=\"joint6\""),
            "a fixed joint has no <joint>"
        );
        assert_eq!(text.matches("<motor ").count(), 5);
        assert!(text
            .contains(r#"name="joint5" type="hinge" axis="0 0 1" limited="true" range="-2 2.5""#));
        assert!(text.contains(r#"armature="0.75" damping="3.5" frictionloss="1.25""#));
        let (urdf_text, warnings) = urdf::to_string(&model, &scene, "t").unwrap();
        let robot = urdf_rs::read_from_string(&urdf_text).unwrap();
        let joint = |name: &str| robot.joints.iter().find(|j| j.name == name).unwrap();
        assert_eq!(joint("joint6").joint_type, urdf_rs::JointType::Fixed);
        assert_eq!(joint("joint5").joint_type, urdf_rs::JointType::Revolute);
        assert_eq!(
            (joint("joint5").limit.lower, joint("joint5").limit.upper),
            (-2.0, 2.5)
        );
        let dynamics = joint("joint2").dynamics.as_ref().unwrap();
        assert_eq!((dynamics.damping, dynamics.friction), (3.5, 1.25));
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        assert!(
            warnings[1].contains("joint 'joint5': the model file has no effort"),
            "{warnings:?}"
        );
        assert!(warnings[0].contains("armature"), "{warnings:?}");
        // Only the limited joint has a <limit>; the fixed joint has no <axis> either.
        assert_eq!(urdf_text.matches("<limit ").count(), 1, "{urdf_text}");
        let fixed = &urdf_text[urdf_text.find(r#"<joint name="joint6""#).unwrap()..];
        let fixed = &fixed[..fixed.find("</joint>").unwrap()];
        assert!(
            !fixed.contains("<axis") && !fixed.contains("<limit"),
            "{fixed}"
        );
    }

    #[test]
    fn reserved_and_clashing_names_are_freed_for_emission() {
        // A URDF import as of a UR arm: root link `world` (a body), `base_link` welded to it
        // (a frame), every link also a frame, a frame whose `<name>_joint` a joint holds,
        // and a link already named as the first choice of a rename.
        let path = concat!(
            env!("MILLSIM_SOURCE_DIR"),
            "/tests/fixtures/world_link.urdf"
        );
        let mut model = crate::model::urdf_import::load(Path::new(path), None)
            .unwrap_or_else(|e| panic!("{e}"))
            .model;
        assert_eq!(model.bodies[0].name, "world");
        let scene = Scene::default();
        let options = EmitOptions::default();
        assert!(mjcf::to_string(&model, &scene, &options, "t").is_err());
        let tool = model.tool_frame;
        let spare = (0..model.frames.len())
            .find(|&i| i != tool && model.frames[i].name == "base_link")
            .unwrap_or_else(|| panic!("no base_link frame"));
        model.frames[spare].name = "world_".into();
        model.bodies[2].joint.name = "world_frame_joint".into();
        let root_frame = (0..model.frames.len())
            .find(|&i| model.frames[i].name == "world")
            .unwrap_or_else(|| panic!("no world frame"));
        let renamed = with_emittable_names(&model);
        mjcf::to_string(&renamed, &scene, &options, "t").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(renamed.bodies[0].name, "world__2");
        assert_eq!(renamed.frames[root_frame].name, "world_frame_2");
        assert_eq!(renamed.frames[spare].name, "world_");
        // Joints, the tool frame and the structure are untouched.
        assert_eq!(renamed.dof_joint_names(), model.dof_joint_names());
        assert_eq!(renamed.frames[tool].name, model.frames[tool].name);
        assert_eq!(renamed.bodies.len(), model.bodies.len());
        // A model with nothing to rename comes back as it was.
        let table1 = table1().robot;
        let same = with_emittable_names(&table1);
        assert!(same
            .bodies
            .iter()
            .zip(&table1.bodies)
            .all(|(a, b)| a.name == b.name));
        assert!(same
            .frames
            .iter()
            .zip(&table1.frames)
            .all(|(a, b)| a.name == b.name));
    }
}

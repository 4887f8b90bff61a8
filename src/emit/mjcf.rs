//! MJCF (MuJoCo's XML) of a model: one `<body>` per body, nested as the tree, each with its
//! explicit `<inertial>` (none for a body without mass or inertia: MuJoCo gives it none),
//! its joint and the sites of its named frames; one torque `<motor>` per joint; the scene
//! as visual geoms.
//!
//! Attributes as in the XML reference of MuJoCo 4.0.1 (`mujoco/doc/XMLreference.rst`):
//! - `<compiler angle="radian" inertiafromgeom="false" autolimits="true">`: angles (joint
//!   ranges) in radians, masses never inferred from geoms, limits only where a range is
//!   given (and every `limited`/`ctrllimited` is written out anyway).
//! - `<option integrator="Euler" timestep gravity>`: the integrator whose `qacc` after
//!   `mj_step` is the acceleration that made the step.
//! - `<body pos quat>` = `parent_from_joint` (our body frame is the joint frame, so the
//!   joint sits at the body origin); `<inertial pos mass fullinertia>` = centre of mass and
//!   the tensor about it in body axes (`fullinertia` order: xx yy zz xy xz yz).
//! - `<joint type="hinge"|"slide" axis limited range armature damping frictionloss
//!   actuatorfrclimited="false">`; a fixed joint is a body without a joint.
//! - `<site>` per named frame (the tool frame E as `tool_tip`), with its orientation.
//! - Visual geoms: `contype="0" conaffinity="0" group="1" mass="0"`: no contact, no mass.

use super::xml::{Element, XmlWriter};
use super::{
    check_model_and_scene, children_of, emitted_frame_name, EmitError, EmitOptions, Scene,
};
use crate::model::tool_mode::{Direction, ToolMode};
use crate::model::{JointKind, RobotModel};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

pub const GEOM_FLUTES: &str = "tool_flutes";
pub const GEOM_SHANK: &str = "tool_shank";

/// Visual geoms go into group 1 (drawn by default); the DH frame sites into group 3
/// (hidden by default, toggled in the viewer), the tool tip into group 2.
const VISUAL_GROUP: f64 = 1.0;
const TOOL_TIP_SITE_GROUP: f64 = 2.0;
const FRAME_SITE_GROUP: f64 = 3.0;
const TOOL_TIP_SITE_RADIUS_M: f64 = 0.004;
const FRAME_SITE_RADIUS_M: f64 = 0.01;
const RGBA_TOOL_TIP: [f64; 4] = [0.9, 0.1, 0.1, 1.0];
const RGBA_FRAME: [f64; 4] = [0.2, 0.6, 0.9, 0.6];

/// A joint made elastic in the plant: motor and link coupled by a torsional spring and
/// damper (the gear), the motor driven by the actuator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElasticJoint {
    /// k, N*m/rad.
    pub stiffness_nm_per_rad: f64,
    /// c of the spring, N*m*s/rad.
    pub damping_nms_per_rad: f64,
}

/// Suffix of the motor-side body and joint of an elastic joint (`joint3_motor`).
pub const MOTOR_SUFFIX: &str = "_motor";
/// Mass and principal moment of the motor-side body: MuJoCo refuses a moving body without
/// mass; the rotor's inertia is the joint's armature, so the body itself carries next to
/// nothing (1e-6 kg and 1e-9 kg*m^2 against rotor inertias of 1..20 kg*m^2).
const MOTOR_BODY_MASS_KG: f64 = 1e-6;
const MOTOR_BODY_INERTIA_KG_M2: f64 = 1e-9;

/// Prefix of the body and the slide joint of each tool mode in a plant
/// (`tool_mode_1`, `tool_mode_2`, ...).
pub const TOOL_MODE_PREFIX: &str = "tool_mode_";
/// Mass of a tool mode's body: MuJoCo refuses a moving body without mass; the modal mass is
/// the slide joint's armature, so the body carries next to nothing (1e-9 kg against modal
/// masses of 0.01..10 kg).
const TOOL_MODE_BODY_MASS_KG: f64 = 1e-9;
const TOOL_MODE_BODY_INERTIA_KG_M2: f64 = 1e-15;

/// MJCF of `model` with `scene`. `source` names the model file in the header comment.
pub fn to_string(
    model: &RobotModel,
    scene: &Scene,
    options: &EmitOptions,
    source: &str,
) -> Result<String, EmitError> {
    to_string_of_plant(model, scene, options, source, &[], &[])
}

/// [`to_string`] with the joints of `elastic` (indexed by dof; `None` or missing: rigid)
/// split in two. Such a joint is a motor-side body `<link>_motor` on the joint frame with a
/// hinge `<joint>_motor` (the model's range, armature, damping and friction loss: the rotor
/// and the gear's friction) driven by the actuator, and the link body on the same frame with
/// the hinge `<joint>` measuring the spring's deflection (`stiffness`, spring `damping`,
/// `springref` 0, unlimited). The link's angle is the sum of the two.
///
/// Each of `tool_modes` is a body between the tool's link and the tool tip
/// ([`write_tool_modes`]): the tip site and the tool's geoms move with the modes.
pub fn to_string_of_plant(
    model: &RobotModel,
    scene: &Scene,
    options: &EmitOptions,
    source: &str,
    elastic: &[Option<ElasticJoint>],
    tool_modes: &[ToolMode],
) -> Result<String, EmitError> {
    check_model_and_scene(model, scene)?;
    if !(options.timestep_s.is_finite() && options.timestep_s > 0.0) {
        return Err(EmitError::BadOption {
            key: "timestep_s",
            value: options.timestep_s.to_string(),
            reason: "the time step must be a positive finite number of seconds".into(),
        });
    }
    let mut w = XmlWriter::new();
    w.declaration();
    w.comment(&format!(
        "{}: generated by `millsim emit` from {source}. Do not edit: change the model file and run `millsim emit` again.",
        model.name
    ));
    w.open(Element::new("mujoco").attr("model", model.name.as_str()))?;
    w.empty(
        Element::new("compiler")
            .attr("angle", "radian")
            .attr("inertiafromgeom", "false")
            .attr("autolimits", "true")
            .attr("balanceinertia", "false")
            .num("boundmass", 0.0)
            .num("boundinertia", 0.0)
            .attr("fusestatic", "false")
            .attr("discardvisual", "false"),
    )?;
    w.empty(
        Element::new("option")
            .attr("integrator", "Euler")
            .num("timestep", options.timestep_s)
            .nums("gravity", model.gravity.as_slice()),
    )?;

    w.open(Element::new("worldbody"))?;
    if scene.boxes.iter().any(|b| b.body.is_none()) {
        w.comment("Scene: visual only (no contact, no mass).");
    }
    for b in scene.boxes.iter().filter(|b| b.body.is_none()) {
        write_box(&mut w, b)?;
    }
    let children = children_of(model);
    let joints = Joints {
        model,
        elastic,
        tool_modes,
    };
    for root in (0..model.bodies.len()).filter(|&i| model.bodies[i].parent.is_none()) {
        write_body(&mut w, &joints, scene, &children, root)?;
    }
    w.close(); // worldbody

    w.open(Element::new("actuator"))?;
    for body in model.bodies.iter().filter(|b| b.dof.is_some()) {
        let driven = match joints.elastic_of(body) {
            Some(_) => format!("{}{MOTOR_SUFFIX}", body.joint.name),
            None => body.joint.name.clone(),
        };
        w.empty(
            Element::new("motor")
                .attr("name", body.joint.name.as_str())
                .attr("joint", driven.as_str())
                .num("gear", 1.0)
                .attr("ctrllimited", "false")
                .attr("forcelimited", "false"),
        )?;
    }
    w.close(); // actuator
    Ok(w.finish())
}

/// `pos` and `quat` (w x y z) of a pose, exactly as stored.
fn with_pose(element: Element, pose: &Isometry3<f64>) -> Element {
    let q = pose.rotation.quaternion();
    element
        .nums("pos", pose.translation.vector.as_slice())
        .nums("quat", &[q.w, q.i, q.j, q.k])
}

/// The model, which of its joints are elastic, and the tool's modes.
struct Joints<'a> {
    model: &'a RobotModel,
    elastic: &'a [Option<ElasticJoint>],
    tool_modes: &'a [ToolMode],
}

impl Joints<'_> {
    fn elastic_of(&self, body: &crate::model::Body) -> Option<ElasticJoint> {
        body.dof
            .and_then(|dof| self.elastic.get(dof).copied().flatten())
    }
}

fn write_body(
    w: &mut XmlWriter,
    joints: &Joints,
    scene: &Scene,
    children: &[Vec<usize>],
    index: usize,
) -> Result<(), EmitError> {
    let model = joints.model;
    let body = &model.bodies[index];
    let elastic = joints.elastic_of(body);
    if let Some(spring) = elastic {
        write_motor_side(w, body, spring)?;
    }
    w.open(with_pose(
        Element::new("body").attr("name", body.name.as_str()),
        &match elastic {
            // Inside the motor-side body, which sits on the joint frame.
            Some(_) => Isometry3::identity(),
            None => body.parent_from_joint,
        },
    ))?;
    let inertia = &body.inertia;
    let i = &inertia.inertia_about_com;
    // A body without mass or inertia (a URDF root link without <inertial>) gets no
    // `<inertial>`: MuJoCo refuses a `fullinertia` of zeros ("inertia must have positive
    // eigenvalues") but takes a massless body welded to the world, and refuses a moving one
    // by name ("mass and inertia of moving bodies must be larger than mjMINVAL").
    let massless = inertia.mass == 0.0 && i.iter().all(|v| *v == 0.0);
    if !massless {
        w.empty(
            Element::new("inertial")
                .of(format!("body '{}'", body.name))
                .nums("pos", inertia.com.as_slice())
                .num("mass", inertia.mass)
                .nums(
                    "fullinertia",
                    &[
                        i[(0, 0)],
                        i[(1, 1)],
                        i[(2, 2)],
                        i[(0, 1)],
                        i[(0, 2)],
                        i[(1, 2)],
                    ],
                ),
        )?;
    }
    let joint = &body.joint;
    let (kind, axis, limits) = match &joint.kind {
        JointKind::Revolute { axis, limits_rad } => (Some("hinge"), Some(axis), *limits_rad),
        JointKind::Prismatic { axis, limits_m } => (Some("slide"), Some(axis), *limits_m),
        JointKind::Fixed => (None, None, None),
    };
    if let (Some(kind), Some(axis), Some(spring)) = (kind, axis, elastic) {
        w.empty(
            Element::new("joint")
                .attr("name", joint.name.as_str())
                .attr("type", kind)
                .nums("axis", axis.as_slice())
                .attr("limited", "false")
                .attr("actuatorfrclimited", "false")
                .num("stiffness", spring.stiffness_nm_per_rad)
                .num("springref", 0.0)
                .num("damping", spring.damping_nms_per_rad),
        )?;
    } else if let (Some(kind), Some(axis)) = (kind, axis) {
        w.empty(driven_joint(joint, joint.name.clone(), kind, axis, limits))?;
    }
    for (frame_index, frame) in model.frames.iter().enumerate() {
        if frame.body != index {
            continue;
        }
        let is_tool = frame_index == model.tool_frame;
        let (group, radius, rgba) = if is_tool {
            (TOOL_TIP_SITE_GROUP, TOOL_TIP_SITE_RADIUS_M, RGBA_TOOL_TIP)
        } else {
            (FRAME_SITE_GROUP, FRAME_SITE_RADIUS_M, RGBA_FRAME)
        };
        // With tool modes, the tip and the tool's geoms sit in the last mode's body, on the
        // tool frame.
        let modes = if is_tool { joints.tool_modes } else { &[] };
        write_tool_modes(w, &frame.body_from_frame, modes)?;
        let site_pose = if modes.is_empty() {
            frame.body_from_frame
        } else {
            Isometry3::identity()
        };
        w.empty(
            with_pose(
                Element::new("site").attr("name", emitted_frame_name(model, frame_index)),
                &site_pose,
            )
            .attr("type", "sphere")
            .num("size", radius)
            .num("group", group)
            .nums("rgba", &rgba),
        )?;
        if is_tool {
            if let Some(tool) = &scene.tool {
                write_tool(w, &site_pose, tool)?;
            }
        }
        for _ in modes {
            w.close();
        }
    }
    for b in scene.boxes.iter().filter(|b| b.body == Some(index)) {
        write_box(w, b)?;
    }
    for &child in &children[index] {
        write_body(w, joints, scene, children, child)?;
    }
    w.close();
    if elastic.is_some() {
        w.close(); // the motor-side body
    }
    Ok(())
}

/// Opens one body per tool mode, nested, the first at `parent_from_tool` and the others on
/// it: each with a slide joint along the tool frame's x (feed) or y (normal), its spring (k,
/// `springref` 0), damper (c = 2 zeta omega_n m) and the modal mass m = k / omega_n^2 as
/// armature, so each mode is a mass-spring-damper of its own and the tip moves by the sum of
/// its direction's coordinates (unit mode shapes). What this leaves out: the modal masses'
/// inertial reaction on the arm (the armature belongs to the joint's coordinate alone), which
/// is m q'' against the arm's load of the same force. The caller closes the bodies.
pub fn write_tool_modes(
    w: &mut XmlWriter,
    parent_from_tool: &Isometry3<f64>,
    modes: &[ToolMode],
) -> Result<(), EmitError> {
    for (i, mode) in modes.iter().enumerate() {
        let name = format!("{TOOL_MODE_PREFIX}{}", i + 1);
        let pose = if i == 0 {
            *parent_from_tool
        } else {
            Isometry3::identity()
        };
        w.open(with_pose(
            Element::new("body").attr("name", name.as_str()),
            &pose,
        ))?;
        w.empty(
            Element::new("inertial")
                .nums("pos", &[0.0, 0.0, 0.0])
                .num("mass", TOOL_MODE_BODY_MASS_KG)
                .nums("diaginertia", &[TOOL_MODE_BODY_INERTIA_KG_M2; 3]),
        )?;
        let axis = match mode.direction {
            Direction::Feed => [1.0, 0.0, 0.0],
            Direction::Normal => [0.0, 1.0, 0.0],
        };
        let mass = mode.modal_mass();
        w.empty(
            Element::new("joint")
                .of(format!("tool mode {}", i + 1))
                .attr("name", name.as_str())
                .attr("type", "slide")
                .nums("axis", &axis)
                .attr("limited", "false")
                .attr("actuatorfrclimited", "false")
                .num("stiffness", mode.stiffness_n_per_m)
                .num("springref", 0.0)
                .num(
                    "damping",
                    2.0 * mode.damping_ratio * mode.natural_frequency() * mass,
                )
                .num("armature", mass),
        )?;
    }
    Ok(())
}

/// Opens the motor-side body of an elastic joint: on the joint frame, the rotor's hinge with
/// the model's range and passive terms.
fn write_motor_side(
    w: &mut XmlWriter,
    body: &crate::model::Body,
    spring: ElasticJoint,
) -> Result<(), EmitError> {
    let joint = &body.joint;
    let (kind, axis, limits) = match &joint.kind {
        JointKind::Revolute { axis, limits_rad } => ("hinge", axis, *limits_rad),
        JointKind::Prismatic { axis, limits_m } => ("slide", axis, *limits_m),
        JointKind::Fixed => return Ok(()),
    };
    if !(spring.stiffness_nm_per_rad.is_finite() && spring.stiffness_nm_per_rad > 0.0) {
        return Err(EmitError::BadOption {
            key: "stiffness",
            value: spring.stiffness_nm_per_rad.to_string(),
            reason: format!(
                "joint '{}': an elastic joint needs a positive finite stiffness",
                joint.name
            ),
        });
    }
    w.open(with_pose(
        Element::new("body").attr("name", format!("{}{MOTOR_SUFFIX}", body.name)),
        &body.parent_from_joint,
    ))?;
    w.empty(
        Element::new("inertial")
            .nums("pos", &[0.0, 0.0, 0.0])
            .num("mass", MOTOR_BODY_MASS_KG)
            .nums("diaginertia", &[MOTOR_BODY_INERTIA_KG_M2; 3]),
    )?;
    w.empty(driven_joint(
        joint,
        format!("{}{MOTOR_SUFFIX}", joint.name),
        kind,
        axis,
        limits,
    ))
}

/// The `<joint>` the actuator drives: the model's range and passive terms (rotor inertia,
/// damping, friction loss), named `name`.
fn driven_joint(
    joint: &crate::model::Joint,
    name: String,
    kind: &'static str,
    axis: &nalgebra::Unit<Vector3<f64>>,
    limits: Option<(f64, f64)>,
) -> Element {
    let element = Element::new("joint")
        .attr("name", name)
        .attr("type", kind)
        .nums("axis", axis.as_slice());
    let element = match limits {
        Some((lower, upper)) => element
            .attr("limited", "true")
            .nums("range", &[lower, upper]),
        None => element.attr("limited", "false"),
    };
    element
        .attr("actuatorfrclimited", "false")
        .num("armature", joint.passive.armature)
        .num("damping", joint.passive.damping)
        .num("frictionloss", joint.passive.friction)
}

fn visual(element: Element) -> Element {
    element
        .attr("contype", "0")
        .attr("conaffinity", "0")
        .num("group", VISUAL_GROUP)
        .num("mass", 0.0)
}

fn write_box(w: &mut XmlWriter, b: &super::VisualBox) -> Result<(), EmitError> {
    let half = b.size_m.map(|v| v / 2.0);
    w.empty(visual(
        with_pose(
            Element::new("geom")
                .attr("name", b.name.as_str())
                .attr("type", "box"),
            &b.pose,
        )
        .nums("size", &half)
        .nums("rgba", &b.rgba),
    ))
}

/// The end mill along `z_E` from the tip: flutes over `[0, L_2]`, shank over `[L_2, L_1]`.
fn write_tool(
    w: &mut XmlWriter,
    body_from_tool: &Isometry3<f64>,
    tool: &super::ToolGeometry,
) -> Result<(), EmitError> {
    let segments = [
        (
            GEOM_FLUTES,
            tool.cutting_diameter_m,
            0.0,
            tool.flute_length_m,
            super::RGBA_FLUTES,
        ),
        (
            GEOM_SHANK,
            tool.shank_diameter_m,
            tool.flute_length_m,
            tool.overall_length_m,
            super::RGBA_SHANK,
        ),
    ];
    for (name, diameter, start, end, rgba) in segments {
        if end <= start {
            continue;
        }
        let half_length = (end - start) / 2.0;
        let center_in_tool = Isometry3::from_parts(
            Translation3::from(Vector3::new(0.0, 0.0, start + half_length)),
            UnitQuaternion::identity(),
        );
        w.empty(visual(
            with_pose(
                Element::new("geom")
                    .attr("name", name)
                    .attr("type", "cylinder"),
                &(body_from_tool * center_in_tool),
            )
            .nums("size", &[diameter / 2.0, half_length])
            .nums("rgba", &rgba),
        ))?;
    }
    Ok(())
}

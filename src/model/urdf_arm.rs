//! A user's 6-axis arm for the closed loop, from a URDF: our import of the file
//! ([`super::urdf_import`], fixed links merged) with the tool frame E mounted on the tool
//! link, checked for what the loop needs before anything runs.
//!
//! The mount: E sits at `tool_tip` in the tool link's frame, turned by `tool_rpy` (URDF's
//! fixed-axis roll-pitch-yaw). The default puts the tip at `[0, 0, L]` (the end mill of
//! length L along the link's +z, the usual flange convention of ROS-Industrial `tool0`) and
//! turns E by 180 degrees about x, so that z_E points from the tip back into the spindle, as
//! the Table 1 tool frame does (the path wants z_E along the face normal, the spindle above
//! the tip). No mass is added for the tool: an end mill of 10 mm weighs tens of grams.
//!
//! Refused, each in one line naming the file and the link or joint: a tool link the file does
//! not have; fewer or more than six moving joints (listed); a prismatic moving joint (the IK
//! branches and the Table 2 process assume six revolute axes); a mimic joint (the loop
//! drives every joint on its own, MuJoCo's import would too, and the robot would not be the
//! one the file describes); a tool link not reached by all six joints (on another branch of
//! the tree); a moving body without mass or with an inertia that is not positive definite
//! (MuJoCo refuses both, and M(q) would be singular).

use super::urdf_import::{self, FixedLinks};
use super::{Frame, JointKind, ModelError, RobotModel};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Moving joints the closed loop drives: the paper's gains, offsets and IK branches are for a
/// 6-axis arm.
pub const ARM_JOINTS: usize = 6;

/// Name of the tool frame E added to the imported model.
pub const TOOL_FRAME: &str = "millsim_tool";

/// Where the tool is fixed.
#[derive(Clone, Debug, PartialEq)]
pub struct ToolMount {
    /// The link the spindle is fixed to (`None`: the deepest link).
    pub tool_link: Option<String>,
    /// The tip in the tool link's frame, m.
    pub tip: Vector3<f64>,
    /// E's orientation in the tool link's frame, roll, pitch, yaw (fixed axes), rad.
    pub rpy: [f64; 3],
}

/// The default orientation of E in the tool link: z_E along the link's -z.
pub const DEFAULT_TOOL_RPY: [f64; 3] = [std::f64::consts::PI, 0.0, 0.0];

/// An arm ready for the loop.
#[derive(Clone, Debug)]
pub struct UrdfArm {
    /// Our model: fixed links merged, E mounted ([`RobotModel::tool`]).
    pub model: RobotModel,
    /// The tool link's name (what MuJoCo's import calls the body E is fixed to).
    pub tool_link: String,
    /// E in the tool link's frame.
    pub link_from_tool: Isometry3<f64>,
    /// What the import noticed but accepted (one line each).
    pub warnings: Vec<String>,
}

/// Reads `text` (the URDF at `path`, which labels messages) and mounts the tool.
pub fn arm_from_text(text: &str, path: &str, mount: &ToolMount) -> Result<UrdfArm, ModelError> {
    let refuse = |message: String| ModelError::Urdf {
        path: path.to_string(),
        message,
    };
    let robot = urdf_import::parse(text, path)?;
    if let Some(joint) = robot.joints.iter().find(|j| j.mimic.is_some()) {
        let leader = joint.mimic.as_ref().map_or("", |m| m.joint.as_str());
        return Err(refuse(format!(
            "joint '{}' mimics joint '{leader}': the closed loop drives every joint on its own; \
             give the arm without mimic joints (a gripper's fingers are not part of the arm)",
            joint.name
        )));
    }
    if let Some(name) = &mount.tool_link {
        if !robot.links.iter().any(|l| &l.name == name) {
            let links: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
            return Err(refuse(format!(
                "tool link '{name}' is not a link of this URDF (links: {})",
                links.join(", ")
            )));
        }
    }
    let imported =
        urdf_import::import(&robot, path, mount.tool_link.as_deref(), FixedLinks::Merge)?;
    let model = imported.model;
    let link_frame = model.tool().clone();
    let tool_link = link_frame.name.clone();

    let moving: Vec<&str> = model.dof_joint_names();
    if moving.len() != ARM_JOINTS {
        return Err(refuse(format!(
            "{} moving joints ({}): the closed loop needs a 6-axis arm; give the arm's URDF \
             without extra axes, or fix the others (type=\"fixed\")",
            moving.len(),
            if moving.is_empty() {
                "none".to_string()
            } else {
                moving.join(", ")
            }
        )));
    }
    for body in &model.bodies {
        if let JointKind::Prismatic { .. } = body.joint.kind {
            return Err(refuse(format!(
                "joint '{}' is prismatic: the closed loop takes six revolute joints",
                body.joint.name
            )));
        }
    }
    // The chain from the world to the tool link must hold all six joints.
    let mut on_chain = Vec::new();
    let mut body = Some(link_frame.body);
    while let Some(index) = body {
        if model.bodies[index].dof.is_some() {
            on_chain.push(model.bodies[index].joint.name.as_str());
        }
        body = model.bodies[index].parent;
    }
    if on_chain.len() != ARM_JOINTS {
        let off: Vec<&str> = moving
            .iter()
            .copied()
            .filter(|j| !on_chain.contains(j))
            .collect();
        return Err(refuse(format!(
            "the chain to tool link '{tool_link}' does not pass joints {}: choose a tool link at \
             the end of the arm (robot.tool_link)",
            off.join(", ")
        )));
    }
    for body in model.bodies.iter().filter(|b| b.dof.is_some()) {
        let inertia = &body.inertia;
        let eigen = inertia.inertia_about_com.symmetric_eigenvalues();
        if !(inertia.mass > 0.0 && inertia.mass.is_finite()) {
            return Err(refuse(format!(
                "link '{}' moves (joint '{}') and has no mass, with the links welded to it: \
                 MuJoCo refuses it and M(q) would be singular; give it an <inertial>",
                body.name, body.joint.name
            )));
        }
        if eigen.iter().any(|e| e.is_nan() || *e <= 0.0) {
            return Err(refuse(format!(
                "link '{}' moves (joint '{}') and its inertia is not positive definite \
                 (principal moments {:.3e}, {:.3e}, {:.3e} kg*m^2): MuJoCo refuses it; fix its \
                 <inertia>",
                body.name, body.joint.name, eigen[0], eigen[1], eigen[2]
            )));
        }
    }

    let [roll, pitch, yaw] = mount.rpy;
    let link_from_tool = Isometry3::from_parts(
        Translation3::from(mount.tip),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    );
    let mut frames = model.frames.clone();
    frames.push(Frame {
        name: TOOL_FRAME.to_string(),
        body: link_frame.body,
        body_from_frame: link_frame.body_from_frame * link_from_tool,
    });
    let tool_frame = frames.len() - 1;
    let model = RobotModel::new(
        model.name.clone(),
        model.bodies.clone(),
        frames,
        model.gravity,
        tool_frame,
    )?;
    Ok(UrdfArm {
        model,
        tool_link,
        link_from_tool,
        warnings: imported.warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6R arm of unit links along z (axes z, y, y, z, y, z), with an extra branch link.
    fn arm_urdf(extra: &str) -> String {
        let axes = ["0 0 1", "0 1 0", "0 1 0", "0 0 1", "0 1 0", "0 0 1"];
        let mut text = String::from("<robot name=\"six\"><link name=\"base\"/>");
        let mut parent = "base".to_string();
        for (i, axis) in axes.iter().enumerate() {
            let child = format!("l{}", i + 1);
            text += &format!(
                "<link name=\"{child}\"><inertial><origin xyz=\"0 0 0.1\"/><mass value=\"2\"/>\
                 <inertia ixx=\"0.1\" iyy=\"0.1\" izz=\"0.05\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/>\
                 </inertial></link><joint name=\"j{}\" type=\"revolute\"><parent link=\"{parent}\"/>\
                 <child link=\"{child}\"/><origin xyz=\"0 0 0.3\"/><axis xyz=\"{axis}\"/>\
                 <limit lower=\"-3\" upper=\"3\" effort=\"100\" velocity=\"2\"/></joint>",
                i + 1
            );
            parent = child;
        }
        text += "<link name=\"tool0\"/><joint name=\"flange\" type=\"fixed\"><parent link=\"l6\"/>\
                 <child link=\"tool0\"/><origin xyz=\"0 0 0.1\"/></joint>";
        text += extra;
        text += "</robot>";
        text
    }

    fn mount(link: Option<&str>) -> ToolMount {
        ToolMount {
            tool_link: link.map(str::to_string),
            tip: Vector3::new(0.0, 0.0, 0.07),
            rpy: DEFAULT_TOOL_RPY,
        }
    }

    #[test]
    fn the_tool_frame_is_mounted_on_the_tool_link_and_drive_limits_are_read() {
        let arm = arm_from_text(&arm_urdf(""), "six.urdf", &mount(Some("tool0"))).unwrap();
        assert_eq!(arm.tool_link, "tool0");
        assert_eq!(arm.model.tool().name, TOOL_FRAME);
        let body = arm.model.tool().body;
        let link = arm.model.frames.iter().find(|f| f.name == "tool0").unwrap();
        assert_eq!(body, link.body);
        // E = tool0 * (0, 0, 0.07) * Rx(pi): the tip 7 cm out along tool0's z, z_E back.
        let e = arm.model.tool().body_from_frame;
        let tip = link.body_from_frame * nalgebra::Point3::new(0.0, 0.0, 0.07);
        // Two compositions of exact small numbers: a few roundings of 1e-16.
        assert!((e.translation.vector - tip.coords).norm() < 1e-15);
        let z_e = e.rotation * Vector3::z();
        let z_link = link.body_from_frame.rotation * Vector3::z();
        assert!((z_e + z_link).norm() < 1e-15);
        let joint = &arm
            .model
            .bodies
            .iter()
            .find(|b| b.dof == Some(0))
            .unwrap()
            .joint;
        assert_eq!(joint.drive.velocity, Some(2.0));
        assert_eq!(joint.drive.effort, Some(100.0));
    }

    #[test]
    fn arms_the_loop_cannot_drive_are_refused_in_one_line_naming_what() {
        let branch = "<link name=\"side\"><inertial><mass value=\"1\"/><inertia ixx=\"0.1\" \
                      iyy=\"0.1\" izz=\"0.1\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>\
                      <joint name=\"j7\" type=\"revolute\"><parent link=\"l3\"/><child \
                      link=\"side\"/><axis xyz=\"1 0 0\"/><limit lower=\"-1\" upper=\"1\" \
                      effort=\"1\" velocity=\"1\"/></joint>";
        let mimic = branch.replace(
            "<axis xyz=\"1 0 0\"/>",
            "<axis xyz=\"1 0 0\"/><mimic joint=\"j3\"/>",
        );
        let massless = arm_urdf("").replacen("<mass value=\"2\"/>", "<mass value=\"0\"/>", 1);
        let cases: [(&str, String, Option<&str>, &str); 5] = [
            (
                "seven joints",
                arm_urdf(branch),
                Some("tool0"),
                "7 moving joints (j1, j2, j3, j4, j5, j6, j7)",
            ),
            (
                "mimic",
                arm_urdf(&mimic),
                Some("tool0"),
                "joint 'j7' mimics joint 'j3'",
            ),
            (
                "no such link",
                arm_urdf(""),
                Some("flange9"),
                "tool link 'flange9' is not a link",
            ),
            (
                "short chain",
                arm_urdf(""),
                Some("l4"),
                "does not pass joints j5, j6",
            ),
            (
                "massless",
                massless,
                Some("tool0"),
                "link 'l1' moves (joint 'j1') and has no mass",
            ),
        ];
        for (what, text, link, expected) in cases {
            let error = arm_from_text(&text, "arm.urdf", &mount(link))
                .err()
                .unwrap_or_else(|| panic!("{what}: accepted"))
                .to_string();
            assert!(error.contains(expected), "{what}: {error}");
            assert!(error.starts_with("arm.urdf: "), "{what}: {error}");
            assert_eq!(error.lines().count(), 1, "{what}: {error}");
        }
    }
}

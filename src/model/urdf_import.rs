//! URDF import through `urdf-rs` into the same [`RobotModel`] the Table 1 file gives, so a
//! user's own robot runs through every algorithm and check.
//!
//! The root link (the one that is nobody's child) becomes a body welded to the world, as
//! MuJoCo and Pinocchio treat a fixed-base URDF. Revolute, continuous, prismatic and fixed
//! joints are supported; floating, planar and spherical joints are refused by name. Mimic
//! tags are ignored (the joint stays independent), as in MuJoCo's URDF import.

use super::inertia::RigidInertia;
use super::{Body, Frame, Joint, JointKind, JointPassive, ModelError, RobotModel};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// Gravity of an imported robot: URDF does not carry it; MuJoCo's and Pinocchio's default.
pub const STANDARD_GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// URDF `origin`: translation xyz, then fixed-axis roll-pitch-yaw `R = Rz(y) Ry(p) Rx(r)`.
pub fn pose_from_urdf(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// Reads a URDF file; `tool_link` names the link whose frame is the tool frame E (default:
/// the deepest link, the end of the longest chain).
pub fn load(path: &Path, tool_link: Option<&str>) -> Result<RobotModel, ModelError> {
    let path_text = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
        path: path_text.clone(),
        source,
    })?;
    parse(&text, &path_text, tool_link)
}

/// A URDF's text into our model; `path` only labels messages.
pub fn parse(text: &str, path: &str, tool_link: Option<&str>) -> Result<RobotModel, ModelError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Urdf {
        path: path.to_string(),
        message: e.to_string(),
    })?;
    from_urdf(&robot, path, tool_link)
}

/// Converts a parsed URDF; `path` only labels messages.
pub fn from_urdf(
    robot: &urdf_rs::Robot,
    path: &str,
    tool_link: Option<&str>,
) -> Result<RobotModel, ModelError> {
    let error = |message: String| ModelError::Urdf {
        path: path.to_string(),
        message,
    };
    let link_by_name: HashMap<&str, &urdf_rs::Link> =
        robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    let mut has_parent: HashMap<&str, &str> = HashMap::new();
    for joint in &robot.joints {
        for link in [&joint.parent.link, &joint.child.link] {
            if !link_by_name.contains_key(link.as_str()) {
                return Err(error(format!(
                    "joint '{}' refers to link '{link}', which the file does not define",
                    joint.name
                )));
            }
        }
        if let Some(other) = has_parent.insert(joint.child.link.as_str(), joint.name.as_str()) {
            return Err(error(format!(
                "link '{}' is the child of two joints ('{other}' and '{}')",
                joint.child.link, joint.name
            )));
        }
        children
            .entry(joint.parent.link.as_str())
            .or_default()
            .push(joint);
    }
    let roots: Vec<&str> = robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|name| !has_parent.contains_key(name))
        .collect();
    let root = match roots.as_slice() {
        [root] => *root,
        [] => return Err(error("no root link: the joints form a loop".into())),
        many => {
            return Err(error(format!(
                "{} root links ({}): a URDF robot is one tree",
                many.len(),
                many.join(", ")
            )))
        }
    };

    let mut bodies = Vec::with_capacity(robot.links.len());
    let root_link = link_by_name[root];
    bodies.push(Body {
        name: root.to_string(),
        parent: None,
        parent_from_joint: Isometry3::identity(),
        joint: Joint {
            name: format!("{root}_to_world"),
            kind: JointKind::Fixed,
            passive: JointPassive::default(),
        },
        inertia: link_inertia(root_link, path)?,
        dof: None,
    });
    // Depth-first from the root, children in file order: parents always precede children,
    // and the dof order follows the URDF's joint order along each chain.
    let mut stack: Vec<(usize, &str)> = vec![(0, root)];
    let mut depth = vec![0usize];
    while let Some((parent_index, link_name)) = stack.pop() {
        let Some(joints) = children.get(link_name) else {
            continue;
        };
        for joint in joints.iter().rev() {
            let child = link_by_name[joint.child.link.as_str()];
            let kind = joint_kind(joint, path)?;
            let passive = joint
                .dynamics
                .as_ref()
                .map_or_else(JointPassive::default, |d| JointPassive {
                    damping: d.damping,
                    friction: d.friction,
                    armature: 0.0,
                });
            bodies.push(Body {
                name: child.name.clone(),
                parent: Some(parent_index),
                parent_from_joint: pose_from_urdf(&joint.origin),
                joint: Joint {
                    name: joint.name.clone(),
                    kind,
                    passive,
                },
                inertia: link_inertia(child, path)?,
                dof: None,
            });
            depth.push(depth[parent_index] + 1);
            stack.push((bodies.len() - 1, child.name.as_str()));
        }
    }
    let tool_body = match tool_link {
        Some(name) => bodies
            .iter()
            .position(|b| b.name == name)
            .ok_or_else(|| error(format!("tool link '{name}' is not a link of this URDF")))?,
        None => (0..bodies.len())
            .max_by_key(|&i| (depth[i], std::cmp::Reverse(i)))
            .unwrap_or(0),
    };
    let frames = vec![Frame {
        name: bodies[tool_body].name.clone(),
        body: tool_body,
        body_from_frame: Isometry3::identity(),
    }];
    RobotModel::new(
        robot.name.clone(),
        bodies,
        frames,
        Vector3::from(STANDARD_GRAVITY),
        0,
    )
}

fn joint_kind(joint: &urdf_rs::Joint, path: &str) -> Result<JointKind, ModelError> {
    let bad = |reason: String| ModelError::BadValue {
        path: path.to_string(),
        key: format!("joint '{}'", joint.name),
        value: format!("{:?}", joint.joint_type),
        reason,
    };
    let axis = Vector3::from(joint.axis.xyz.0);
    let unit_axis = || {
        if axis.iter().all(|v| v.is_finite()) && axis.norm() > 1e-12 {
            Ok(Unit::new_normalize(axis))
        } else {
            Err(bad(format!(
                "axis {:?} is not a usable direction",
                joint.axis.xyz.0
            )))
        }
    };
    let limits = || {
        let (lower, upper) = (joint.limit.lower, joint.limit.upper);
        (lower.is_finite() && upper.is_finite() && lower < upper).then_some((lower, upper))
    };
    Ok(match joint.joint_type {
        urdf_rs::JointType::Revolute => JointKind::Revolute {
            axis: unit_axis()?,
            limits_rad: limits(),
        },
        urdf_rs::JointType::Continuous => JointKind::Revolute {
            axis: unit_axis()?,
            limits_rad: None,
        },
        urdf_rs::JointType::Prismatic => JointKind::Prismatic {
            axis: unit_axis()?,
            limits_m: limits(),
        },
        urdf_rs::JointType::Fixed => JointKind::Fixed,
        _ => {
            return Err(bad(
                "only revolute, continuous, prismatic and fixed joints are supported".into(),
            ))
        }
    })
}

fn link_inertia(link: &urdf_rs::Link, path: &str) -> Result<RigidInertia, ModelError> {
    let inertial = &link.inertial;
    let i = &inertial.inertia;
    let in_inertial_frame = RigidInertia {
        mass: inertial.mass.value,
        com: Vector3::zeros(),
        inertia_about_com: RigidInertia::tensor_from_elements([
            i.ixx, i.iyy, i.izz, i.ixy, i.iyz, i.ixz,
        ]),
    };
    let inertia = in_inertial_frame.transformed(&pose_from_urdf(&inertial.origin));
    inertia.check(true).map_err(|defect| ModelError::BadValue {
        path: path.to_string(),
        key: format!("link '{}' <inertial>", link.name),
        value: format!("mass {} kg", inertial.mass.value),
        reason: defect.to_string(),
    })?;
    Ok(inertia)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_LINK: &str = r#"<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"><inertial><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="upper"><inertial><origin xyz="0 0 0.25" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.001"/></inertial></link>
  <link name="tip"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 2 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="upper"/><child link="tip"/><origin xyz="0 0 0.5"/></joint>
</robot>"#;

    #[test]
    fn imports_tree_with_fixed_leaf_as_tool() {
        let robot = urdf_rs::read_from_string(TWO_LINK).unwrap();
        let model = from_urdf(&robot, "two_link.urdf", None).unwrap();
        assert_eq!(model.dof_count(), 1);
        assert_eq!(model.bodies.len(), 3);
        assert_eq!(model.tool().name, "tip");
        match &model.bodies[1].joint.kind {
            JointKind::Revolute { axis, limits_rad } => {
                assert_eq!(axis.into_inner(), Vector3::y());
                assert_eq!(*limits_rad, Some((-1.0, 1.0)));
            }
            other => panic!("expected revolute, got {other:?}"),
        }
        assert_eq!(model.bodies[1].inertia.com, Vector3::new(0.0, 0.0, 0.25));
    }

    #[test]
    fn refuses_unknown_tool_link_and_floating_joint() {
        let robot = urdf_rs::read_from_string(TWO_LINK).unwrap();
        let err = from_urdf(&robot, "f.urdf", Some("hand")).unwrap_err();
        assert!(err.to_string().contains("tool link 'hand'"), "{err}");
        let floating = TWO_LINK.replace("type=\"fixed\"", "type=\"floating\"");
        let robot = urdf_rs::read_from_string(&floating).unwrap();
        let err = from_urdf(&robot, "f.urdf", None).unwrap_err();
        assert!(err.to_string().contains("tip_joint"), "{err}");
    }
}

//! URDF import through `urdf-rs` into the same [`RobotModel`] the Table 1 file gives, so a
//! user's own robot runs through every algorithm and check.
//!
//! As Pinocchio and MuJoCo (`fusestatic`) do:
//! - the root link (the one that is nobody's child) is a body welded to the world;
//! - a link welded to its parent by a `fixed` joint is merged into the parent's rigid body
//!   ([`FixedLinks::Merge`]: masses, centres of mass and inertias combined by the
//!   parallel-axis theorem), and stays addressable as a named [`Frame`]; every link is a
//!   frame of that name;
//! - a massless link is legal (welded to a body with mass, or the fixed root, it adds
//!   nothing); a moving body without mass is accepted with a warning (RNEA and CRBA are
//!   defined for it; M(q) is then singular), MuJoCo refuses it;
//! - an inertia that is not physical (not positive definite by rounding, principal moments
//!   violating the triangle inequality) is a warning and kept as written;
//! - only the elements the dynamics read are given to urdf-rs ([`super::urdf_text`]):
//!   geometry never stops the import, and unexpanded xacro is refused naming the line.
//!
//! Revolute, continuous, prismatic and fixed joints are supported; floating, planar and
//! spherical joints are refused by name. Mimic tags are ignored (the joint stays
//! independent), as in MuJoCo's URDF import.

use super::inertia::{InertiaDefect, RigidInertia};
use super::{Body, DriveLimits, Frame, Joint, JointKind, JointPassive, ModelError, RobotModel};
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

/// How links welded by `fixed` joints are imported.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FixedLinks {
    /// Merged into the rigid body of their parent (Pinocchio's import, MuJoCo's
    /// `fusestatic`): masses, centres of mass and inertias combine by the parallel-axis
    /// theorem, and the link stays addressable as a [`Frame`] of that body.
    Merge,
    /// One body per link, welded to its parent by a [`JointKind::Fixed`] joint.
    Keep,
}

/// An imported model and what the import noticed but accepted.
#[derive(Clone, Debug)]
pub struct Imported {
    pub model: RobotModel,
    /// One line each, naming the link: inertias that are not physical (kept as written:
    /// RNEA and CRBA are defined for any symmetric inertia) and moving bodies without mass.
    pub warnings: Vec<String>,
}

/// Reads a URDF file (fixed links merged); `tool_link` names the link whose frame is the
/// tool frame E (default: the deepest link, the end of the longest chain).
pub fn load(path: &Path, tool_link: Option<&str>) -> Result<Imported, ModelError> {
    load_with(path, tool_link, FixedLinks::Merge)
}

/// [`load`] with the choice of [`FixedLinks`].
pub fn load_with(
    path: &Path,
    tool_link: Option<&str>,
    fixed: FixedLinks,
) -> Result<Imported, ModelError> {
    let path_text = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
        what: "URDF file",
        path: path_text.clone(),
        source,
    })?;
    let robot = parse(&text, &path_text)?;
    let mut imported = import(&robot, &path_text, tool_link, fixed)?;
    if imported.model.name.is_empty() {
        // urdfdom (Pinocchio) refuses a nameless robot; MuJoCo and we need no name, but the
        // report does: the file's stem.
        imported.model.name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
    }
    Ok(imported)
}

/// The URDF text parsed by urdf-rs after [`super::urdf_text::for_dynamics`] (geometry and
/// extensions dropped, unexpanded xacro refused).
pub fn parse(text: &str, path: &str) -> Result<urdf_rs::Robot, ModelError> {
    let dynamics = super::urdf_text::for_dynamics(text, path)?;
    urdf_rs::read_from_string(&dynamics).map_err(|e| ModelError::Urdf {
        path: path.to_string(),
        message: e.to_string(),
    })
}

/// Converts a parsed URDF with fixed links merged, warnings dropped; `path` only labels
/// messages.
pub fn from_urdf(
    robot: &urdf_rs::Robot,
    path: &str,
    tool_link: Option<&str>,
) -> Result<RobotModel, ModelError> {
    import(robot, path, tool_link, FixedLinks::Merge).map(|i| i.model)
}

/// Where a URDF link ended up: the body it belongs to and its frame in that body.
#[derive(Clone)]
struct LinkPlace {
    body: usize,
    body_from_link: Isometry3<f64>,
}

/// Converts a parsed URDF; `path` only labels messages.
///
/// Every link becomes a [`Frame`] named like it, in depth-first order from the root, so
/// that it stays addressable whether or not it was merged (its pose is
/// `world_from_body * body_from_frame`).
pub fn import(
    robot: &urdf_rs::Robot,
    path: &str,
    tool_link: Option<&str>,
    fixed: FixedLinks,
) -> Result<Imported, ModelError> {
    let error = |message: String| ModelError::Urdf {
        path: path.to_string(),
        message,
    };
    if robot.links.is_empty() {
        return Err(ModelError::NoLinks {
            path: path.to_string(),
        });
    }
    let link_by_name: HashMap<&str, &urdf_rs::Link> =
        robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    let mut has_parent: HashMap<&str, &str> = HashMap::new();
    let mut joint_names = std::collections::HashSet::new();
    for joint in &robot.joints {
        if !joint_names.insert(joint.name.as_str()) {
            return Err(error(format!(
                "two joints are named '{}': joint names must be unique",
                joint.name
            )));
        }
        if joint.parent.link == joint.child.link {
            return Err(error(format!(
                "joint '{}' has link '{}' as both its parent and its child",
                joint.name, joint.child.link
            )));
        }
        let origin = &joint.origin;
        if !origin
            .xyz
            .0
            .iter()
            .chain(&origin.rpy.0)
            .all(|v| v.is_finite())
        {
            return Err(error(format!(
                "joint '{}': <origin xyz=\"{}\" rpy=\"{}\"> is not finite; give its pose in \
                 finite metres and radians",
                joint.name,
                origin.xyz.0.map(|v| v.to_string()).join(" "),
                origin.rpy.0.map(|v| v.to_string()).join(" ")
            )));
        }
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

    let mut warnings = Vec::new();
    let mut bodies = vec![Body {
        name: root.to_string(),
        parent: None,
        parent_from_joint: Isometry3::identity(),
        joint: Joint {
            name: format!("{root}_to_world"),
            kind: JointKind::Fixed,
            passive: JointPassive::default(),
            drive: DriveLimits::default(),
        },
        inertia: RigidInertia::zero(),
        dof: None,
    }];
    // Links in depth-first order from the root, children in file order: parents always
    // precede children, and the dof order follows the URDF's joint order along each chain.
    let mut links: Vec<(&urdf_rs::Link, LinkPlace, usize)> = Vec::with_capacity(robot.links.len());
    // A link's body is made when the link is visited (not when its parent lists it), so
    // bodies are numbered depth first, as MuJoCo numbers them.
    type Entry<'u> = (
        &'u str,
        Option<(&'u urdf_rs::Joint, JointKind, LinkPlace)>,
        usize,
    );
    let mut stack: Vec<Entry> = vec![(root, None, 0)];
    while let Some((link_name, via, depth)) = stack.pop() {
        let link = link_by_name[link_name];
        let place = match via {
            None => LinkPlace {
                body: 0,
                body_from_link: Isometry3::identity(),
            },
            Some((joint, kind, parent)) => {
                let joint_in_body = parent.body_from_link * pose_from_urdf(&joint.origin);
                if kind == JointKind::Fixed && fixed == FixedLinks::Merge {
                    LinkPlace {
                        body: parent.body,
                        body_from_link: joint_in_body,
                    }
                } else {
                    let passive = joint
                        .dynamics
                        .as_ref()
                        .map_or_else(JointPassive::default, |d| JointPassive {
                            damping: d.damping,
                            friction: d.friction,
                            armature: 0.0,
                        });
                    bodies.push(Body {
                        name: joint.child.link.clone(),
                        parent: Some(parent.body),
                        parent_from_joint: joint_in_body,
                        joint: Joint {
                            name: joint.name.clone(),
                            kind,
                            passive,
                            drive: drive_limits(joint),
                        },
                        inertia: RigidInertia::zero(),
                        dof: None,
                    });
                    LinkPlace {
                        body: bodies.len() - 1,
                        body_from_link: Isometry3::identity(),
                    }
                }
            }
        };
        let mut pushed = Vec::new();
        for joint in children.get(link_name).into_iter().flatten() {
            let kind = joint_kind(joint, path)?;
            pushed.push((
                joint.child.link.as_str(),
                Some((*joint, kind, place.clone())),
                depth + 1,
            ));
        }
        // Reversed onto the stack: the first child in the file is visited first.
        stack.extend(pushed.into_iter().rev());
        links.push((link, place, depth));
    }
    // Links the tree from the root never reaches sit on a loop of joints (a joint whose
    // parent is its own child, or a cycle): silently dropped, they would make another robot.
    if links.len() < robot.links.len() {
        let reached: std::collections::HashSet<&str> =
            links.iter().map(|(l, _, _)| l.name.as_str()).collect();
        let lost: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|name| !reached.contains(name))
            .collect();
        return Err(error(format!(
            "{} link(s) not connected to the root link '{root}': {} (their joints form a loop)",
            lost.len(),
            lost.join(", ")
        )));
    }

    // Each link's inertia moved into its body's frame and added to the body.
    for (link, place, _) in &links {
        let inertia = link_inertia(link, path, &mut warnings)?;
        let body = &mut bodies[place.body];
        body.inertia = body
            .inertia
            .combined_with(&inertia.transformed(&place.body_from_link));
    }
    for body in bodies.iter().filter(|b| b.joint.kind != JointKind::Fixed) {
        if body.inertia.mass == 0.0 {
            warnings.push(format!(
                "link '{}' moves (joint '{}') and has no mass, with the links welded to it: \
                 compared only against references that accept it (MuJoCo refuses moving \
                 bodies without mass)",
                body.name, body.joint.name
            ));
        }
    }

    let frames: Vec<Frame> = links
        .iter()
        .map(|(link, place, _)| Frame {
            name: link.name.clone(),
            body: place.body,
            body_from_frame: place.body_from_link,
        })
        .collect();
    let tool_frame = match tool_link {
        Some(name) => frames
            .iter()
            .position(|f| f.name == name)
            .ok_or_else(|| error(format!("tool link '{name}' is not a link of this URDF")))?,
        None => (0..links.len())
            .max_by_key(|&i| (links[i].2, std::cmp::Reverse(i)))
            .unwrap_or(0),
    };
    let model = RobotModel::new(
        robot.name.clone(),
        bodies,
        frames,
        Vector3::from(STANDARD_GRAVITY),
        tool_frame,
    )?;
    Ok(Imported { model, warnings })
}

/// The velocity and effort of a joint's `<limit>`: a value that is not a positive finite
/// number (urdf-rs reads an absent attribute as 0) states no limit.
fn drive_limits(joint: &urdf_rs::Joint) -> DriveLimits {
    let stated = |v: f64| (v.is_finite() && v > 0.0).then_some(v);
    DriveLimits {
        velocity: stated(joint.limit.velocity),
        effort: stated(joint.limit.effort),
    }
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
    // lower = upper (urdf-rs reads absent attributes as 0) or an infinite bound states no
    // range; lower above upper, or NaN, is a broken file, not an unlimited joint.
    let limits = || {
        let (lower, upper) = (joint.limit.lower, joint.limit.upper);
        if lower.is_nan() || upper.is_nan() || lower > upper {
            return Err(bad(format!(
                "<limit lower=\"{lower}\" upper=\"{upper}\">: lower must not exceed upper \
                 (and neither be NaN); swap them, or state the joint's real range"
            )));
        }
        Ok((lower.is_finite() && upper.is_finite() && lower < upper).then_some((lower, upper)))
    };
    Ok(match joint.joint_type {
        urdf_rs::JointType::Revolute => JointKind::Revolute {
            axis: unit_axis()?,
            limits_rad: limits()?,
        },
        urdf_rs::JointType::Continuous => JointKind::Revolute {
            axis: unit_axis()?,
            limits_rad: None,
        },
        urdf_rs::JointType::Prismatic => JointKind::Prismatic {
            axis: unit_axis()?,
            limits_m: limits()?,
        },
        urdf_rs::JointType::Fixed => JointKind::Fixed,
        _ => {
            return Err(bad(
                "only revolute, continuous, prismatic and fixed joints are supported".into(),
            ))
        }
    })
}

/// The link's inertia in the link frame, as written. Not finite or a negative mass is an
/// error; other defects (not positive definite, triangle inequality, mass 0 with a tensor)
/// are warnings: such inertias are common in real URDFs (a 1e-6 kg placeholder with a
/// rounded tensor) and Pinocchio takes them as they are.
fn link_inertia(
    link: &urdf_rs::Link,
    path: &str,
    warnings: &mut Vec<String>,
) -> Result<RigidInertia, ModelError> {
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
    match inertia.check(true) {
        Ok(()) => {}
        Err(defect @ (InertiaDefect::NotFinite | InertiaDefect::NotSymmetric)) => {
            return Err(bad_inertia(link, path, &defect))
        }
        Err(defect @ InertiaDefect::NegativeMass(m)) if m < 0.0 => {
            return Err(bad_inertia(link, path, &defect))
        }
        Err(defect) => warnings.push(format!(
            "link '{}' <inertial> (mass {} kg): {defect}; kept as written",
            link.name, inertial.mass.value
        )),
    }
    Ok(inertia)
}

fn bad_inertia(link: &urdf_rs::Link, path: &str, defect: &InertiaDefect) -> ModelError {
    ModelError::BadValue {
        path: path.to_string(),
        key: format!("link '{}' <inertial>", link.name),
        value: format!("mass {} kg", link.inertial.mass.value),
        reason: defect.to_string(),
    }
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
    fn imports_tree_with_fixed_leaf_merged_as_tool_frame() {
        let robot = urdf_rs::read_from_string(TWO_LINK).unwrap();
        let model = from_urdf(&robot, "two_link.urdf", None).unwrap();
        assert_eq!(model.dof_count(), 1);
        // base, upper; the massless tip merged into upper, addressable as a frame.
        assert_eq!(model.bodies.len(), 2);
        assert_eq!(model.frames.len(), 3);
        assert_eq!(model.tool().name, "tip");
        assert_eq!(model.tool().body, 1);
        assert_eq!(
            model.tool().body_from_frame.translation.vector,
            Vector3::new(0.0, 0.0, 0.5)
        );
        match &model.bodies[1].joint.kind {
            JointKind::Revolute { axis, limits_rad } => {
                assert_eq!(axis.into_inner(), Vector3::y());
                assert_eq!(*limits_rad, Some((-1.0, 1.0)));
            }
            other => panic!("expected revolute, got {other:?}"),
        }
        assert_eq!(model.bodies[1].inertia.com, Vector3::new(0.0, 0.0, 0.25));
        let kept = import(&robot, "two_link.urdf", None, FixedLinks::Keep).unwrap();
        assert_eq!(kept.model.bodies.len(), 3);
        assert_eq!(kept.model.tool().body, 2);
    }

    #[test]
    fn welded_mass_combines_and_unphysical_inertia_is_a_warning() {
        // The tip now has 1 kg at its origin, 0.5 m above upper's origin, and a tensor whose
        // principal moments violate the triangle inequality (0.1 > 0.01 + 0.01).
        let text = TWO_LINK.replace(
            r#"<link name="tip"/>"#,
            r#"<link name="tip"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>"#,
        );
        let robot = urdf_rs::read_from_string(&text).unwrap();
        let imported = import(&robot, "t.urdf", None, FixedLinks::Merge).unwrap();
        let upper = &imported.model.bodies[1].inertia;
        assert_eq!(upper.mass, 2.0);
        assert!((upper.com - Vector3::new(0.0, 0.0, 0.375)).norm() < 1e-15);
        // I_xx about the joint axis origin: 0.02 + 0.1 + 1 * 0.25^2 + 1 * 0.5^2 about the
        // joint origin, i.e. about the com: 0.02 + 0.1 + 2 * (0.125)^2.
        let expected = 0.02 + 0.1 + 2.0 * 0.125f64.powi(2);
        assert!((upper.inertia_about_com[(0, 0)] - expected).abs() < 1e-15);
        assert_eq!(imported.warnings.len(), 1, "{:?}", imported.warnings);
        assert!(
            imported.warnings[0].starts_with("link 'tip' <inertial> (mass 1 kg): principal"),
            "{:?}",
            imported.warnings
        );
    }

    #[test]
    fn negative_mass_is_an_error_and_an_empty_robot_is_named_as_such() {
        let text = TWO_LINK.replace(r#"<mass value="2"/>"#, r#"<mass value="-2"/>"#);
        let robot = urdf_rs::read_from_string(&text).unwrap();
        let err = from_urdf(&robot, "n.urdf", None).unwrap_err().to_string();
        assert!(err.contains("link 'base'") && err.contains("-2"), "{err}");
        let robot = parse("<robot><!-- no links --></robot>", "e.urdf").unwrap();
        let err = from_urdf(&robot, "e.urdf", None).unwrap_err().to_string();
        assert_eq!(
            err,
            "e.urdf: the file defines no <link>: there is no robot to import"
        );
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

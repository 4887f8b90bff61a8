//! Loader of the robot file (`models/*.toml`): a serial arm in standard Denavit–Hartenberg
//! form, the tool frame E, the tool, the process and the workpiece, with units in the key
//! names. Converts to SI once and validates every value; an unknown key is an error that
//! names the key and the file.
//!
//! DH convention (standard, as in Table 1): frame i-1 -> frame i is
//! `Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`, `theta_i = q_i + theta_offset_i`. In the tree
//! model the body of link i has its frame at the joint (frame i-1 turned by theta_i), so
//! `F_i = Tz(d_i) Tx(a_i) Rx(alpha_i)` becomes the placement of joint i+1 and the DH frame
//! i is kept as the named frame `frame{i}` on body i.

use super::inertia::RigidInertia;
use super::{Body, Frame, Joint, JointKind, JointPassive, ModelError, RobotModel};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::path::Path;

/// mm -> m and kg*mm^2 -> kg*m^2 by division: the exact integers 1e3 and 1e6 give the
/// double nearest to the decimal value (700 mm -> 0.7 m), where multiplying by the inexact
/// 1e-3 would not (0.7000000000000001).
fn mm(value: f64) -> f64 {
    value / 1e3
}

fn kg_mm2(value: f64) -> f64 {
    value / 1e6
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RobotSection {
    name: String,
    #[allow(dead_code)]
    source: Option<String>,
    gravity_m_per_s2: [f64; 3],
    inertia_products: InertiaProducts,
}

#[derive(Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
enum InertiaProducts {
    TensorElement,
    ProductIntegral,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct LinkSection {
    name: String,
    d_mm: f64,
    a_mm: f64,
    alpha_deg: f64,
    #[serde(default)]
    theta_offset_deg: f64,
    mass_kg: f64,
    com_mm: [f64; 3],
    inertia_kg_mm2: [f64; 6],
    #[serde(default)]
    damping_nms_per_rad: f64,
    #[serde(default)]
    friction_nm: f64,
    #[serde(default)]
    armature_kg_m2: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct ToolFrameSection {
    position_mm: [f64; 3],
    cardan_xyz_deg: [f64; 3],
}

/// A cell of the seed paper that had to be read: raw text, the reading chosen and why.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Reading {
    pub cell: String,
    pub raw: String,
    pub reading: String,
    pub why: String,
}

/// The sections this loader reads; the others are kept in [`RobotFile::table`] for their
/// own loaders.
#[derive(Deserialize, Debug)]
struct RobotSections {
    robot: RobotSection,
    link: Vec<LinkSection>,
    tool_frame: ToolFrameSection,
    #[serde(default)]
    reading: Vec<Reading>,
    #[serde(flatten)]
    #[allow(dead_code)]
    others: toml::Table,
}

/// Sections of the file and who reads them. Anything else is an unknown key.
const KNOWN_SECTIONS: [&str; 10] = [
    "robot",
    "link",
    "tool_frame",
    "tool",
    "process",
    "cutting_case",
    "workpiece",
    "platform",
    "path",
    "reading",
];

/// Everything the robot file describes, in SI.
#[derive(Clone, Debug)]
pub struct RobotFile {
    pub robot: RobotModel,
    pub readings: Vec<Reading>,
    /// The file's sections as parsed, for the loaders of the other sections (process,
    /// workpiece) that live beside their own data types.
    pub table: toml::Table,
}

/// Loads and validates a robot file.
pub fn load(path: &Path) -> Result<RobotFile, ModelError> {
    let (text, path_text) = read_model_text(path)?;
    parse(&text, &path_text)
}

/// A model file's text and its path as the messages show it.
pub fn read_model_text(path: &Path) -> Result<(String, String), ModelError> {
    let path_text = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
        what: "robot file",
        path: path_text.clone(),
        source,
    })?;
    Ok((text, path_text))
}

/// A model file's text as a TOML table; `path` only labels the messages.
pub fn parse_table(text: &str, path: &str) -> Result<toml::Table, ModelError> {
    toml::from_str(text).map_err(|e| ModelError::Syntax {
        path: path.to_string(),
        message: super::toml_error(&e, text),
    })
}

/// Parses a robot file's text; `path` only labels the messages.
pub fn parse(text: &str, path: &str) -> Result<RobotFile, ModelError> {
    let table = parse_table(text, path)?;
    if let Some(unknown) = table.keys().find(|k| !KNOWN_SECTIONS.contains(&k.as_str())) {
        return Err(ModelError::Syntax {
            path: path.to_string(),
            message: format!(
                "unknown section `{unknown}` (known: {})",
                KNOWN_SECTIONS.join(", ")
            ),
        });
    }
    // Deserialising the text itself (not the table) keeps line and column in the messages.
    let sections: RobotSections = toml::from_str(text).map_err(|e| ModelError::Syntax {
        path: path.to_string(),
        message: super::toml_error(&e, text),
    })?;
    let RobotSections {
        robot,
        link: links,
        tool_frame,
        reading: readings,
        ..
    } = sections;
    let model = build_model(path, &robot, &links, &tool_frame)?;
    Ok(RobotFile {
        robot: model,
        readings,
        table,
    })
}

/// Deserialises one section, labelling errors with the file and the section.
pub fn section<T: serde::de::DeserializeOwned>(
    table: &toml::Table,
    key: &str,
    path: &str,
) -> Result<T, ModelError> {
    let value = table.get(key).ok_or_else(|| ModelError::Syntax {
        path: path.to_string(),
        message: format!("missing section `{key}`"),
    })?;
    value
        .clone()
        .try_into()
        .map_err(|e: toml::de::Error| ModelError::Syntax {
            path: path.to_string(),
            message: format!("in `{key}`: {}", e.message()),
        })
}

fn finite(path: &str, key: String, values: &[f64]) -> Result<(), ModelError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(ModelError::BadValue {
            path: path.to_string(),
            key,
            value: format!("{values:?}"),
            reason: format!("{v} is not a finite number"),
        }),
        None => Ok(()),
    }
}

/// `Tz(d) Tx(a) Rx(alpha)`: the fixed part of one standard DH row.
pub fn dh_fixed_part(d: f64, a: f64, alpha: f64) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha);
    // Tz(d) Tx(a) is a pure translation (a, 0, d); Rx(alpha) follows it.
    Isometry3::from_parts(Translation3::new(a, 0.0, d), rotation)
}

/// Cardan angles x-y'-z'': `R = Rx(a) Ry(b) Rz(c)`.
pub fn cardan_xyz(angles: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), angles[0])
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angles[1])
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angles[2])
}

fn build_model(
    path: &str,
    robot: &RobotSection,
    links: &[LinkSection],
    tool_frame: &ToolFrameSection,
) -> Result<RobotModel, ModelError> {
    finite(
        path,
        "robot.gravity_m_per_s2".into(),
        &robot.gravity_m_per_s2,
    )?;
    if links.is_empty() {
        return Err(ModelError::Syntax {
            path: path.to_string(),
            message: "no `[[link]]` rows: a robot needs at least one link".into(),
        });
    }
    let mut bodies = Vec::with_capacity(links.len());
    let mut frames = Vec::with_capacity(links.len() + 1);
    // Placement of the next joint in the previous body's frame: F_{i-1} (identity for the base).
    let mut next_placement = Isometry3::identity();
    for (index, link) in links.iter().enumerate() {
        let key = |field: &str| format!("link[{index}] ({}).{field}", link.name);
        finite(path, key("d_mm"), &[link.d_mm])?;
        finite(path, key("a_mm"), &[link.a_mm])?;
        finite(path, key("alpha_deg"), &[link.alpha_deg])?;
        finite(path, key("theta_offset_deg"), &[link.theta_offset_deg])?;
        finite(path, key("mass_kg"), &[link.mass_kg])?;
        finite(path, key("com_mm"), &link.com_mm)?;
        finite(path, key("inertia_kg_mm2"), &link.inertia_kg_mm2)?;
        for (field, value) in [
            ("damping_nms_per_rad", link.damping_nms_per_rad),
            ("friction_nm", link.friction_nm),
            ("armature_kg_m2", link.armature_kg_m2),
        ] {
            finite(path, key(field), &[value])?;
            if value < 0.0 {
                return Err(ModelError::BadValue {
                    path: path.to_string(),
                    key: key(field),
                    value: value.to_string(),
                    reason: "must be zero or positive".into(),
                });
            }
        }
        if link.mass_kg <= 0.0 {
            return Err(ModelError::BadValue {
                path: path.to_string(),
                key: key("mass_kg"),
                value: link.mass_kg.to_string(),
                reason: "a link's mass must be positive".into(),
            });
        }
        let mut elements = link.inertia_kg_mm2.map(kg_mm2);
        if robot.inertia_products == InertiaProducts::ProductIntegral {
            for product in &mut elements[3..] {
                *product = -*product;
            }
        }
        let in_dh_frame = RigidInertia {
            mass: link.mass_kg,
            com: Vector3::from(link.com_mm.map(mm)),
            inertia_about_com: RigidInertia::tensor_from_elements(elements),
        };
        in_dh_frame
            .check(false)
            .map_err(|defect| ModelError::BadValue {
                path: path.to_string(),
                key: key("inertia_kg_mm2"),
                value: format!("{:?}", link.inertia_kg_mm2),
                reason: defect.to_string(),
            })?;
        let joint_from_dh_frame =
            dh_fixed_part(mm(link.d_mm), mm(link.a_mm), link.alpha_deg.to_radians());
        let offset =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), link.theta_offset_deg.to_radians());
        bodies.push(Body {
            name: link.name.clone(),
            parent: index.checked_sub(1),
            parent_from_joint: next_placement
                * Isometry3::from_parts(Translation3::identity(), offset),
            joint: Joint {
                name: format!("joint{}", index + 1),
                kind: JointKind::Revolute {
                    axis: Unit::new_normalize(Vector3::z()),
                    limits_rad: None,
                },
                passive: JointPassive {
                    damping: link.damping_nms_per_rad,
                    friction: link.friction_nm,
                    armature: link.armature_kg_m2,
                },
                drive: Default::default(),
            },
            inertia: in_dh_frame.transformed(&joint_from_dh_frame),
            dof: None,
        });
        frames.push(Frame {
            name: format!("frame{}", index + 1),
            body: index,
            body_from_frame: joint_from_dh_frame,
        });
        next_placement = joint_from_dh_frame;
    }
    finite(
        path,
        "tool_frame.position_mm".into(),
        &tool_frame.position_mm,
    )?;
    finite(
        path,
        "tool_frame.cardan_xyz_deg".into(),
        &tool_frame.cardan_xyz_deg,
    )?;
    let last_from_tool = Isometry3::from_parts(
        Translation3::from(Vector3::from(tool_frame.position_mm.map(mm))),
        cardan_xyz(tool_frame.cardan_xyz_deg.map(f64::to_radians)),
    );
    let last = links.len() - 1;
    frames.push(Frame {
        name: "tool".into(),
        body: last,
        body_from_frame: next_placement * last_from_tool,
    });
    let tool_index = frames.len() - 1;
    RobotModel::new(
        robot.name.clone(),
        bodies,
        frames,
        Vector3::from(robot.gravity_m_per_s2),
        tool_index,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE1: &str = include_str!("../../models/table1_robot.toml");

    #[test]
    fn table1_loads_in_si() {
        let file = parse(TABLE1, "table1_robot.toml").expect("the shipped model loads");
        let robot = &file.robot;
        assert_eq!(robot.dof_count(), 6);
        // Sum of the six masses of Table 1, kg.
        let expected_mass = 979.776 + 255.520 + 356.302 + 268.237 + 55.235 + 36.306;
        assert!((robot.total_mass() - expected_mass).abs() < 1e-9);
        // d_1 = 514.5 mm becomes the height of joint 2's placement.
        assert!((robot.bodies[1].parent_from_joint.translation.z - 0.5145).abs() < 1e-15);
        assert!(!file.readings.is_empty());
    }

    #[test]
    fn tool_axis_lies_along_x6() {
        let file = parse(TABLE1, "t").unwrap();
        let robot = &file.robot;
        let frame6 = &robot.frames[5];
        let tool = robot.tool();
        let six_from_tool = frame6.body_from_frame.inverse() * tool.body_from_frame;
        let z_tool_in_6 = six_from_tool.rotation * Vector3::z();
        assert!((z_tool_in_6 - Vector3::x()).norm() < 1e-15);
    }
}

//! URDF of a model, written through `urdf-rs` (`write_to_string`).
//!
//! - A massless root link `base_link` stands for the world (the base frame 0); each body
//!   with no parent hangs from it by its joint.
//! - One link per body, its frame the body (= joint) frame; `<inertial>` at the centre of
//!   mass with identity rotation and the full tensor about the centre of mass in body
//!   axes, as stored.
//! - One joint per body: `continuous` (revolute without limits), `revolute` with
//!   `<limit>`, `prismatic`, `fixed`; `<origin>` = `parent_from_joint`, `<axis>` = the
//!   joint axis; `<dynamics>` when the model has damping or friction.
//! - The named frames (DH frames, the tool frame E as `tool_tip`) as massless links on
//!   fixed joints `<frame>_joint`.
//! - The tool and the boxes of the scene as `<visual>` only (no `<collision>`).
//!
//! URDF orientations are rpy angles, fixed axes X-Y-Z: `R = Rz(yaw) Ry(pitch) Rx(roll)`
//! ([`rpy_from_rotation`]). URDF has no armature: a non-zero one is reported as a warning.
//!
//! `urdf-rs` writes every joint's `<limit>` and `<axis>` (they are not optional there);
//! [`without_unused_limits`] then removes the `<limit>` of `continuous` and `fixed` joints
//! and the `<axis>` of `fixed` ones, so that no tool reads a zero effort or speed from
//! them. A `revolute` or `prismatic` joint keeps the model file's range; URDF requires
//! `effort` and `velocity` there too, which the model file does not hold: they are written
//! as 0 (MuJoCo reads no force limit from 0) and reported as a warning.

use super::{check_model_and_scene, emitted_frame_name, EmitError, Scene, URDF_ROOT_LINK};
use crate::model::{JointKind, RobotModel};
use nalgebra::{Isometry3, Rotation3, UnitQuaternion};
use urdf_rs::{
    Axis, Color, Dynamics, Geometry, Inertia, Inertial, Joint, JointLimit, JointType, Link,
    LinkName, Mass, Material, Pose, Robot, Vec3, Vec4, Visual,
};

/// Range written for a prismatic joint without limits (URDF requires one), m.
const UNLIMITED_PRISMATIC_M: f64 = 1e6;

/// rpy angles `[roll, pitch, yaw]` with `R = Rz(yaw) Ry(pitch) Rx(roll)`, pitch in
/// `[-pi/2, pi/2]`.
///
/// Yaw first, from the first column; then pitch and roll from `Rz(-yaw) R = Ry(pitch)
/// Rx(roll)`, whose entries used here are all of order one. Near gimbal lock (pitch close
/// to +-pi/2) yaw is ill-determined, but roll is computed for that very yaw, so the
/// angles still rebuild R to a few 1e-16 (reading roll and yaw separately from the small
/// entries `R21, R22` and `R10, R00` would lose digits as 1 / cos(pitch)). At exact
/// gimbal lock yaw is 0.
pub fn rpy_from_rotation(rotation: &Rotation3<f64>) -> [f64; 3] {
    let r = rotation.matrix();
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    let (s, c) = yaw.sin_cos();
    // Rz(-yaw) R = [[cp, sp sr, sp cr], [0, cr, -sr], [-sp, cp sr, cp cr]].
    let pitch = (-r[(2, 0)]).atan2(c * r[(0, 0)] + s * r[(1, 0)]);
    let roll = (s * r[(0, 2)] - c * r[(1, 2)]).atan2(c * r[(1, 1)] - s * r[(0, 1)]);
    [roll, pitch, yaw]
}

/// `Rz(yaw) Ry(pitch) Rx(roll)`, the URDF reading of rpy.
pub fn rotation_from_rpy(rpy: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), rpy[2])
        * UnitQuaternion::from_axis_angle(&nalgebra::Vector3::y_axis(), rpy[1])
        * UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), rpy[0])
}

/// `x + 0.0` turns -0 into +0, so that the text never says `-0`.
fn clean(x: f64) -> f64 {
    x + 0.0
}

fn vec3(v: [f64; 3]) -> Vec3 {
    Vec3(v.map(clean))
}

/// `<origin>` of a pose; `element` names it in the error for a non-finite pose.
fn pose(isometry: &Isometry3<f64>, element: impl Fn() -> String) -> Result<Pose, EmitError> {
    let t = &isometry.translation.vector;
    let q = isometry.rotation.quaternion();
    check_finite(element(), "origin", &[t.x, t.y, t.z, q.w, q.i, q.j, q.k])?;
    Ok(Pose {
        xyz: vec3([t.x, t.y, t.z]),
        rpy: vec3(rpy_from_rotation(&isometry.rotation.to_rotation_matrix())),
    })
}

fn massless_link(name: &str) -> Link {
    Link {
        name: name.to_string(),
        inertial: Inertial::default(),
        visual: Vec::new(),
        collision: Vec::new(),
    }
}

fn visual(name: &str, origin: Pose, geometry: Geometry, rgba: [f64; 4]) -> Visual {
    Visual {
        name: Some(name.to_string()),
        origin,
        geometry,
        material: Some(Material {
            name: name.to_string(),
            color: Some(Color {
                rgba: Vec4(rgba.map(clean)),
            }),
            texture: None,
        }),
    }
}

fn fixed_joint(name: String, parent: &str, child: &str, origin: Pose) -> Joint {
    Joint {
        name,
        joint_type: JointType::Fixed,
        origin,
        parent: LinkName {
            link: parent.to_string(),
        },
        child: LinkName {
            link: child.to_string(),
        },
        axis: Axis::default(),
        limit: JointLimit::default(),
        calibration: None,
        dynamics: None,
        mimic: None,
        safety_controller: None,
    }
}

fn check_finite(element: String, attribute: &str, values: &[f64]) -> Result<(), EmitError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(EmitError::NotFinite {
            element,
            attribute: attribute.to_string(),
            values: values.to_vec(),
        })
    }
}

/// The URDF of `model` with `scene` as an `urdf-rs` robot, and the warnings about model
/// data URDF cannot hold.
pub fn to_robot(model: &RobotModel, scene: &Scene) -> Result<(Robot, Vec<String>), EmitError> {
    check_model_and_scene(model, scene)?;
    let mut warnings = Vec::new();
    let mut links = vec![massless_link(URDF_ROOT_LINK)];
    let mut joints = Vec::new();

    for (index, body) in model.bodies.iter().enumerate() {
        let inertia = &body.inertia;
        let i = &inertia.inertia_about_com;
        let inertial_of = || format!("<inertial> of link '{}'", body.name);
        check_finite(inertial_of(), "mass", &[inertia.mass])?;
        check_finite(inertial_of(), "origin", inertia.com.as_slice())?;
        check_finite(inertial_of(), "inertia", i.as_slice())?;
        let mut link = massless_link(&body.name);
        link.inertial = Inertial {
            origin: Pose {
                xyz: vec3([inertia.com.x, inertia.com.y, inertia.com.z]),
                rpy: vec3([0.0; 3]),
            },
            mass: Mass {
                value: clean(inertia.mass),
            },
            inertia: Inertia {
                ixx: clean(i[(0, 0)]),
                ixy: clean(i[(0, 1)]),
                ixz: clean(i[(0, 2)]),
                iyy: clean(i[(1, 1)]),
                iyz: clean(i[(1, 2)]),
                izz: clean(i[(2, 2)]),
            },
        };
        for b in scene.boxes.iter().filter(|b| b.body == Some(index)) {
            link.visual.push(box_visual(b)?);
        }
        links.push(link);

        let joint = &body.joint;
        let placement = &body.parent_from_joint;
        let (joint_type, axis, limits) = match &joint.kind {
            JointKind::Revolute {
                axis,
                limits_rad: None,
            } => (JointType::Continuous, Some(axis), None),
            JointKind::Revolute {
                axis,
                limits_rad: Some(l),
            } => (JointType::Revolute, Some(axis), Some(*l)),
            JointKind::Prismatic { axis, limits_m } => {
                (JointType::Prismatic, Some(axis), *limits_m)
            }
            JointKind::Fixed => (JointType::Fixed, None, None),
        };
        let mut limit = JointLimit::default();
        if joint_type == JointType::Revolute || joint_type == JointType::Prismatic {
            warnings.push(format!(
                "joint '{}': the model file has no effort or velocity limit; URDF requires \
                 them and they are written as 0",
                joint.name
            ));
        }
        if let Some((lower, upper)) = limits {
            check_finite(
                format!("<joint name=\"{}\">", joint.name),
                "limit",
                &[lower, upper],
            )?;
            limit.lower = clean(lower);
            limit.upper = clean(upper);
        } else if joint_type == JointType::Prismatic {
            // URDF prismatic joints always have a range; a model without one gets a
            // range no arm reaches, which urdfdom and MuJoCo then apply (harmlessly).
            limit.lower = -UNLIMITED_PRISMATIC_M;
            limit.upper = UNLIMITED_PRISMATIC_M;
            warnings.push(format!(
                "joint '{}': URDF prismatic joints need limits; written as +-{UNLIMITED_PRISMATIC_M} m",
                joint.name
            ));
        }
        let passive = &joint.passive;
        if passive.armature != 0.0 {
            warnings.push(format!(
                "joint '{}': armature {} is not representable in URDF and was dropped (the MJCF has it)",
                joint.name, passive.armature
            ));
        }
        let dynamics = (passive.damping != 0.0 || passive.friction != 0.0).then(|| Dynamics {
            damping: clean(passive.damping),
            friction: clean(passive.friction),
        });
        let parent = match body.parent {
            Some(p) => model.bodies[p].name.as_str(),
            None => URDF_ROOT_LINK,
        };
        joints.push(Joint {
            name: joint.name.clone(),
            joint_type,
            origin: pose(placement, || format!("<joint name=\"{}\">", joint.name))?,
            parent: LinkName {
                link: parent.to_string(),
            },
            child: LinkName {
                link: body.name.clone(),
            },
            axis: match axis {
                Some(a) => Axis {
                    xyz: vec3([a.x, a.y, a.z]),
                },
                None => Axis::default(),
            },
            limit,
            calibration: None,
            dynamics,
            mimic: None,
            safety_controller: None,
        });
    }

    for (index, frame) in model.frames.iter().enumerate() {
        let name = emitted_frame_name(model, index);
        let mut link = massless_link(name);
        if index == model.tool_frame {
            if let Some(tool) = &scene.tool {
                link.visual = tool_visuals(tool);
            }
        }
        links.push(link);
        joints.push(fixed_joint(
            format!("{name}_joint"),
            &model.bodies[frame.body].name,
            name,
            pose(&frame.body_from_frame, || {
                format!("<joint name=\"{name}_joint\">")
            })?,
        ));
    }

    // World-fixed boxes hang from the root link.
    for b in scene.boxes.iter().filter(|b| b.body.is_none()) {
        let visual = box_visual(b)?;
        links[0].visual.push(visual);
    }

    Ok((
        Robot {
            name: model.name.clone(),
            version: None,
            links,
            joints,
            materials: Vec::new(),
        },
        warnings,
    ))
}

fn box_visual(b: &super::VisualBox) -> Result<Visual, EmitError> {
    Ok(visual(
        &b.name,
        pose(&b.pose, || format!("<visual name=\"{}\">", b.name))?,
        Geometry::Box {
            size: vec3(b.size_m),
        },
        b.rgba,
    ))
}

/// The end mill in the tool frame: cylinders are centred on their origin, axis along z.
fn tool_visuals(tool: &super::ToolGeometry) -> Vec<Visual> {
    let segments = [
        (
            super::mjcf::GEOM_FLUTES,
            tool.cutting_diameter_m,
            0.0,
            tool.flute_length_m,
            super::RGBA_FLUTES,
        ),
        (
            super::mjcf::GEOM_SHANK,
            tool.shank_diameter_m,
            tool.flute_length_m,
            tool.overall_length_m,
            super::RGBA_SHANK,
        ),
    ];
    segments
        .into_iter()
        .filter(|(_, _, start, end, _)| end > start)
        .map(|(name, diameter, start, end, rgba)| {
            visual(
                name,
                Pose {
                    xyz: vec3([0.0, 0.0, (start + end) / 2.0]),
                    rpy: vec3([0.0; 3]),
                },
                Geometry::Cylinder {
                    radius: diameter / 2.0,
                    length: end - start,
                },
                rgba,
            )
        })
        .collect()
}

/// The URDF text: an XML declaration and a header comment, then what `urdf-rs` writes.
pub fn to_string(
    model: &RobotModel,
    scene: &Scene,
    source: &str,
) -> Result<(String, Vec<String>), EmitError> {
    let (robot, warnings) = to_robot(model, scene)?;
    let body = urdf_rs::write_to_string(&robot).map_err(|e| EmitError::Urdf(e.to_string()))?;
    let body = without_unused_limits(&body);
    let comment = format!(
        "{}: generated by `millsim emit` from {source}. Do not edit: change the model file and run `millsim emit` again.",
        model.name
    )
    .replace("--", "- -");
    let mut text =
        format!("<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<!-- {comment} -->\n{body}");
    if !text.ends_with('\n') {
        text.push('\n');
    }
    Ok((text, warnings))
}

/// `urdf-rs`'s text without the `<limit>` of `continuous` and `fixed` joints and the
/// `<axis>` of `fixed` ones (see the module documentation). urdf-rs writes one element per
/// line, a joint's children between its `<joint ... type="...">` line and `</joint>`.
fn without_unused_limits(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut joint_type = "";
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        if trimmed.starts_with("<joint ") {
            joint_type = ["continuous", "fixed"]
                .into_iter()
                .find(|t| trimmed.contains(&format!("type=\"{t}\"")))
                .unwrap_or("");
        } else if trimmed.starts_with("</joint>") {
            joint_type = "";
        }
        let drop = (trimmed.starts_with("<limit ") && !joint_type.is_empty())
            || (trimmed.starts_with("<axis ") && joint_type == "fixed");
        if !drop {
            out.push_str(line);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn max_difference(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
        (a.matrix() - b.matrix()).abs().max()
    }

    #[test]
    fn rpy_rebuilds_the_rotation() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20_000 {
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ));
            let r = q.to_rotation_matrix();
            let back = rotation_from_rpy(rpy_from_rotation(&r)).to_rotation_matrix();
            // A few roundings in the matrix, atan2, sin and cos: several 1e-16.
            assert!(
                max_difference(&r, &back) < 2e-15,
                "{q:?} {:e}",
                max_difference(&r, &back)
            );
        }
    }

    #[test]
    fn rpy_of_quarter_turns_and_gimbal_lock() {
        use std::f64::consts::FRAC_PI_2;
        let angles = [0.0, FRAC_PI_2, -FRAC_PI_2, std::f64::consts::PI];
        for roll in angles {
            for pitch in angles {
                for yaw in angles {
                    let r = rotation_from_rpy([roll, pitch, yaw]).to_rotation_matrix();
                    let back = rotation_from_rpy(rpy_from_rotation(&r)).to_rotation_matrix();
                    assert!(max_difference(&r, &back) < 2e-15, "{roll} {pitch} {yaw}");
                }
            }
        }
        // Close to gimbal lock, where reading roll and yaw from the small entries fails.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for k in 2..=15 {
            for sign in [1.0, -1.0] {
                let pitch = sign * (FRAC_PI_2 - 10f64.powi(-k));
                let roll = rng.random_range(-3.0..3.0);
                let yaw = rng.random_range(-3.0..3.0);
                let r = rotation_from_rpy([roll, pitch, yaw]).to_rotation_matrix();
                let back = rotation_from_rpy(rpy_from_rotation(&r)).to_rotation_matrix();
                assert!(
                    max_difference(&r, &back) < 2e-15,
                    "pitch {pitch}: {:e}",
                    max_difference(&r, &back)
                );
            }
        }
        // Rx(90 deg) is the DH twist of link 1: roll pi/2 (to rounding), no pitch or yaw.
        let rx = UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), FRAC_PI_2);
        let rpy = rpy_from_rotation(&rx.to_rotation_matrix());
        assert!(
            (rpy[0] - FRAC_PI_2).abs() < 1e-15 && rpy[1] == 0.0 && rpy[2] == 0.0,
            "{rpy:?}"
        );
    }
}

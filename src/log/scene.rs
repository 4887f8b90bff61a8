//! The 3D replay: `/tf` (`foxglove.FrameTransforms`, every body frame, named frame and the
//! desired tool frame from [`ROOT_FRAME`], from our forward kinematics of the logged q) and
//! `/scene` (`foxglove.SceneUpdate`, once): each link as a cylinder from its joint to its
//! children's joints with a sphere at the joint, the end mill at the tool frame, the desired
//! tool tip, the workpiece and platform boxes, and the desired tool path. Every entity is
//! locked to its frame, so the scene moves with `/tf`.

use super::schema::fox::{
    line_primitive, Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms,
    LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive,
    Vector3 as FoxVector3,
};
use super::schema::foxglove_proto::google::protobuf::Timestamp;
use super::schema::{DESIRED_TOOL_FRAME, ROOT_FRAME};
use crate::emit::{emitted_frame_name, Scene};
use crate::kinematics::{forward_kinematics, frame_pose, Kinematics};
use crate::model::RobotModel;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

const LINK_RGBA: [f64; 4] = [0.93, 0.55, 0.16, 1.0];
const JOINT_RGBA: [f64; 4] = [0.35, 0.36, 0.4, 1.0];
const DESIRED_TIP_RGBA: [f64; 4] = [0.1, 0.8, 0.2, 0.6];
const PATH_RGBA: [f64; 4] = [0.12, 0.45, 0.95, 1.0];
/// Width of the tool path line, px (scale invariant).
const PATH_THICKNESS_PX: f64 = 2.0;

/// The frame names on `/tf`, in order: bodies, then named frames (the tool frame as
/// `tool_tip`, as in the emitted MJCF and URDF), then the desired tool frame.
struct FrameNames {
    bodies: Vec<String>,
    /// (frame index, name), skipping a name a body already has.
    frames: Vec<(usize, String)>,
}

impl FrameNames {
    fn new(model: &RobotModel) -> Self {
        let bodies: Vec<String> = model.bodies.iter().map(|b| b.name.clone()).collect();
        let frames = (0..model.frames.len())
            .map(|i| (i, emitted_frame_name(model, i).to_string()))
            .filter(|(_, name)| !bodies.contains(name))
            .collect();
        Self { bodies, frames }
    }

    fn tool(&self, model: &RobotModel) -> String {
        emitted_frame_name(model, model.tool_frame).to_string()
    }
}

/// What `/tf` and `/scene` are drawn from, with the reused `/tf` message: one for the log
/// writer and one for each live sink, so both draw the same frames.
pub(super) struct Display {
    model: RobotModel,
    names: FrameNames,
    kinematics: Kinematics,
    transforms: FrameTransforms,
}

impl Display {
    pub(super) fn new(model: RobotModel) -> Self {
        Self {
            names: FrameNames::new(&model),
            kinematics: Kinematics::new(&model),
            transforms: FrameTransforms::default(),
            model,
        }
    }

    /// The `/scene` message of this robot with `scene` and the desired `tool_path`.
    pub(super) fn scene(&self, scene: &Scene, tool_path: &[Vector3<f64>]) -> SceneUpdate {
        scene_update(&self.model, &self.names, scene, tool_path)
    }

    /// The `/tf` message at joint positions `q` (our forward kinematics) and the desired
    /// tool pose, stamped `log_time_ns`.
    pub(super) fn transforms(
        &mut self,
        q: &[f64],
        tool_desired: &Isometry3<f64>,
        log_time_ns: u64,
    ) -> &FrameTransforms {
        forward_kinematics(&self.model, q, &mut self.kinematics);
        frame_transforms(
            &self.model,
            &self.names,
            &self.kinematics,
            tool_desired,
            log_time_ns,
            &mut self.transforms,
        );
        &self.transforms
    }
}

/// Every entity of `scene` stamped `log_time_ns` (the time it is sent at).
pub(super) fn stamp(scene: &mut SceneUpdate, log_time_ns: u64) {
    let stamp = timestamp(log_time_ns);
    for entity in &mut scene.entities {
        entity.timestamp = Some(stamp);
    }
}

/// google.protobuf.Timestamp of a log time (ns): seconds and the nanoseconds after them.
pub(super) fn timestamp(log_time_ns: u64) -> Timestamp {
    Timestamp {
        seconds: (log_time_ns / 1_000_000_000) as i64,
        nanos: (log_time_ns % 1_000_000_000) as i32,
    }
}

fn fox_vector(v: &Vector3<f64>) -> FoxVector3 {
    FoxVector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn fox_quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    let c = &q.coords; // i, j, k, w
    Quaternion {
        x: c[0],
        y: c[1],
        z: c[2],
        w: c[3],
    }
}

fn fox_pose(p: &Isometry3<f64>) -> Pose {
    Pose {
        position: Some(fox_vector(&p.translation.vector)),
        orientation: Some(fox_quaternion(&p.rotation)),
    }
}

fn color(rgba: [f64; 4]) -> Option<Color> {
    Some(Color {
        r: rgba[0],
        g: rgba[1],
        b: rgba[2],
        a: rgba[3],
    })
}

/// Fills `message` with the frames at this step (the first call sizes it; later calls
/// only overwrite numbers).
fn frame_transforms(
    model: &RobotModel,
    names: &FrameNames,
    kinematics: &Kinematics,
    tool_desired: &Isometry3<f64>,
    log_time_ns: u64,
    message: &mut FrameTransforms,
) {
    let stamp = timestamp(log_time_ns);
    let poses = kinematics
        .world_from_body
        .iter()
        .zip(&names.bodies)
        .map(|(pose, name)| (*pose, name.as_str()))
        .chain(
            names
                .frames
                .iter()
                .map(|(i, name)| (frame_pose(kinematics, &model.frames[*i]), name.as_str())),
        )
        .chain([(*tool_desired, DESIRED_TOOL_FRAME)]);
    for (k, (pose, name)) in poses.enumerate() {
        if message.transforms.len() <= k {
            message.transforms.push(FrameTransform {
                parent_frame_id: ROOT_FRAME.into(),
                child_frame_id: name.into(),
                ..Default::default()
            });
        }
        let t = &mut message.transforms[k];
        t.timestamp = Some(stamp);
        t.translation = Some(fox_vector(&pose.translation.vector));
        t.rotation = Some(fox_quaternion(&pose.rotation));
    }
}

/// A cylinder of `diameter` from `a` to `b` (in the entity's frame); `None` when they meet.
fn segment(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    diameter: f64,
    rgba: [f64; 4],
) -> Option<CylinderPrimitive> {
    let axis = b - a;
    let length = axis.norm();
    if length < 1e-6 {
        return None;
    }
    // The cylinder's own axis is z.
    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let centre = Isometry3::from_parts(Translation3::from((a + b) / 2.0), rotation);
    Some(CylinderPrimitive {
        pose: Some(fox_pose(&centre)),
        size: Some(FoxVector3 {
            x: diameter,
            y: diameter,
            z: length,
        }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: color(rgba),
    })
}

fn sphere(at: &Vector3<f64>, diameter: f64, rgba: [f64; 4]) -> SpherePrimitive {
    SpherePrimitive {
        pose: Some(fox_pose(&Isometry3::from_parts(
            Translation3::from(*at),
            UnitQuaternion::identity(),
        ))),
        size: Some(FoxVector3 {
            x: diameter,
            y: diameter,
            z: diameter,
        }),
        color: color(rgba),
    }
}

fn entity(id: &str, frame_id: &str) -> SceneEntity {
    SceneEntity {
        frame_id: frame_id.into(),
        id: id.into(),
        // Lifetime zero: until replaced or deleted.
        frame_locked: true,
        ..Default::default()
    }
}

/// The scene, stamped later with the first step's time.
fn scene_update(
    model: &RobotModel,
    names: &FrameNames,
    scene: &Scene,
    tool_path: &[Vector3<f64>],
) -> SceneUpdate {
    let origin = Vector3::zeros();
    let children = |parent: Option<usize>| {
        model
            .bodies
            .iter()
            .filter(move |b| b.parent == parent)
            .map(|b| b.parent_from_joint.translation.vector)
    };
    // Link thickness in proportion to the arm's size.
    let reach: f64 = model
        .bodies
        .iter()
        .map(|b| b.parent_from_joint.translation.vector.norm())
        .sum();
    let link_diameter = (0.04 * reach).clamp(0.01, 0.25);
    let joint_diameter = 1.5 * link_diameter;

    let mut entities = Vec::new();
    let mut base = entity("base", ROOT_FRAME);
    base.cylinders = children(None)
        .filter_map(|c| segment(&origin, &c, link_diameter, JOINT_RGBA))
        .collect();
    entities.push(base);

    let tool_frame = model.tool();
    for (i, body) in model.bodies.iter().enumerate() {
        let mut link = entity(&body.name, &body.name);
        link.spheres
            .push(sphere(&origin, joint_diameter, JOINT_RGBA));
        link.cylinders = children(Some(i))
            .filter_map(|c| segment(&origin, &c, link_diameter, LINK_RGBA))
            .collect();
        if tool_frame.body == i {
            // The spindle holder, from the link's joint to the top of the tool.
            let length = scene.tool.as_ref().map_or(0.0, |t| t.overall_length_m);
            let top = tool_frame.body_from_frame * nalgebra::Point3::new(0.0, 0.0, length);
            link.cylinders.extend(segment(
                &origin,
                &top.coords,
                0.5 * link_diameter,
                JOINT_RGBA,
            ));
        }
        entities.push(link);
    }

    let tool_name = names.tool(model);
    if let Some(tool) = &scene.tool {
        let mut mill = entity("tool", &tool_name);
        let along_z = |start: f64, end: f64, diameter: f64, rgba: [f64; 4]| {
            segment(
                &Vector3::new(0.0, 0.0, start),
                &Vector3::new(0.0, 0.0, end),
                diameter,
                rgba,
            )
        };
        mill.cylinders.extend(along_z(
            0.0,
            tool.flute_length_m,
            tool.cutting_diameter_m,
            crate::emit::RGBA_FLUTES,
        ));
        mill.cylinders.extend(along_z(
            tool.flute_length_m,
            tool.overall_length_m,
            tool.shank_diameter_m,
            crate::emit::RGBA_SHANK,
        ));
        entities.push(mill);
    }
    let tip_diameter = scene
        .tool
        .as_ref()
        .map_or(0.01, |t| 1.5 * t.cutting_diameter_m);
    let mut desired = entity("tool_tip_desired", DESIRED_TOOL_FRAME);
    desired
        .spheres
        .push(sphere(&origin, tip_diameter, DESIRED_TIP_RGBA));
    entities.push(desired);

    for b in &scene.boxes {
        let frame = b.body.map_or(ROOT_FRAME, |i| model.bodies[i].name.as_str());
        let mut cube = entity(&b.name, frame);
        cube.cubes.push(CubePrimitive {
            pose: Some(fox_pose(&b.pose)),
            size: Some(FoxVector3 {
                x: b.size_m[0],
                y: b.size_m[1],
                z: b.size_m[2],
            }),
            color: color(b.rgba),
        });
        entities.push(cube);
    }

    if tool_path.len() >= 2 {
        let mut path = entity("tool_path", ROOT_FRAME);
        path.lines.push(LinePrimitive {
            r#type: line_primitive::Type::LineStrip as i32,
            pose: Some(fox_pose(&Isometry3::identity())),
            thickness: PATH_THICKNESS_PX,
            scale_invariant: true,
            points: tool_path
                .iter()
                .map(|p| Point3 {
                    x: p.x,
                    y: p.y,
                    z: p.z,
                })
                .collect(),
            color: color(PATH_RGBA),
            ..Default::default()
        });
        entities.push(path);
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

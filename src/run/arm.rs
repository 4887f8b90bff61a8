//! The scenario's `[robot]` arm (a URDF or xacro file) in place of the robot file's: the
//! process, tool, workpiece and path of the robot file stay, the arm, its joint limits and
//! the tool mount come from the URDF, and the workpiece is placed for that arm unless the
//! scenario places it (`[workpiece] top_face_center_mm`).
//!
//! The controllers get our import of the file ([`crate::model::urdf_arm`]); the plant is the
//! same file read by MuJoCo's own URDF parser ([`crate::plant::MujocoPlant::load_urdf_plant`]),
//! so every run cross-checks the two imports: the joints must come out the same, in the same
//! order, and the closed loop's error would show any difference in the dynamics.

use super::memo::{reuse_or_try, LastResult};
use crate::model::process::tool_from_table;
use crate::model::robot_file::RobotFile;
use crate::model::urdf_arm::{self, ToolMount, UrdfArm, DEFAULT_TOOL_RPY};
use crate::model::{ModelError, RobotModel};
use crate::path::placement::{place_workpiece, Placement};
use crate::path::{Branch, Joints, PathSpec, ToolHeading};
use crate::plant::{SceneBox, UrdfPlantMount};
use crate::scenario::Scenario;
use crate::Error;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Where the MuJoCo plant of a run comes from.
#[derive(Clone, Debug)]
pub enum PlantSource {
    /// An MJCF file millsim emitted from the robot file.
    Mjcf(PathBuf),
    /// A URDF file read by MuJoCo's URDF parser, with the mount added.
    Urdf {
        urdf: PathBuf,
        mount: UrdfPlantMount,
    },
}

/// The arm of a `[robot]` scenario, loaded and placed.
pub struct ScenarioArm {
    /// The robot file with the URDF arm in place of its own and the workpiece (and the
    /// platform under it) where the path is planned.
    pub file: RobotFile,
    pub arm: UrdfArm,
    /// The URDF text (the expansion, for a xacro file).
    pub urdf_text: String,
    /// Whether `urdf_text` came from xacro (and has to be written out for MuJoCo).
    pub expanded: bool,
    /// The file as the scenario names it.
    pub source: PathBuf,
    /// The search's result when the scenario did not place the workpiece.
    pub placement: Option<Placement>,
    /// The path's seed and branch, found for this arm at the chosen placement.
    pub seeded: PathSpec,
}

/// The last workpiece placement searched in this process, and the last seed found at a
/// given placement, with the arm and the path spec they came from ([`super::memo`]): a
/// sweep's points on one `[robot]` arm search once per worker.
type ArmAndSpec = (RobotModel, PathSpec);
type Seed = (Joints, Branch, ToolHeading);
static PLACEMENTS: Mutex<LastResult<ArmAndSpec, Placement>> = Mutex::new(LastResult::new());
static SEEDS: Mutex<LastResult<ArmAndSpec, Option<Seed>>> = Mutex::new(LastResult::new());

fn is_xacro(path: &Path) -> bool {
    path.to_string_lossy().ends_with(".xacro")
}

/// Loads `[robot]` of `scenario` against the robot file `robot_file` (`model_text` labels
/// its messages): reads (or expands) the URDF, mounts the tool, places the workpiece.
pub fn load_scenario_arm(
    scenario: &Scenario,
    robot_file: &RobotFile,
    model_text: &str,
    program: Option<std::sync::Arc<crate::path::program_path::PartProgram>>,
) -> Result<ScenarioArm, Error> {
    let section = scenario.robot.as_ref().ok_or_else(|| {
        Error::Usage("load_scenario_arm needs a scenario with a [robot] section".into())
    })?;
    let source = scenario.base_dir.join(&section.file);
    let label = source.display().to_string();
    let (urdf_text, expanded) = if is_xacro(&source) {
        if !source.is_file() {
            return Err(ModelError::Io {
                what: "arm file (robot.file, --robot)",
                path: label,
                source: std::io::Error::from(std::io::ErrorKind::NotFound),
            }
            .into());
        }
        let package_path: Vec<PathBuf> = section
            .package_path
            .iter()
            .flatten()
            .map(|p| scenario.base_dir.join(p))
            .collect();
        // A directory that is not there finds no package: said here, not as a package
        // missing from the other directories.
        if let Some(missing) = package_path.iter().find(|p| !p.is_dir()) {
            return Err(Error::Input(format!(
                "robot.package_path: {} is not a directory (give directories that hold ROS \
                 packages, as ROS_PACKAGE_PATH would)",
                missing.display()
            )));
        }
        let args = section.xacro_args.clone().unwrap_or_default();
        (
            crate::plant::expand_xacro(&source, &package_path, &args)?,
            true,
        )
    } else {
        let text = std::fs::read_to_string(&source).map_err(|source| ModelError::Io {
            what: "arm file (robot.file, --robot)",
            path: label.clone(),
            source,
        })?;
        (text, false)
    };
    let tool = tool_from_table(&robot_file.table, model_text)?;
    let default_tip = Vector3::new(0.0, 0.0, tool.as_ref().map_or(0.0, |t| t.overall_length));
    let mount = ToolMount {
        tool_link: section.tool_link.clone(),
        tip: section
            .tool_tip_mm
            .as_ref()
            .map_or(default_tip, |v| Vector3::new(v[0], v[1], v[2]) * 1e-3),
        rpy: section.tool_rpy_deg.as_ref().map_or(DEFAULT_TOOL_RPY, |v| {
            [v[0].to_radians(), v[1].to_radians(), v[2].to_radians()]
        }),
    };
    let arm = urdf_arm::arm_from_text(&urdf_text, &label, &mount)?;

    // The path of the robot file, on this arm.
    let mut file = RobotFile {
        robot: arm.model.clone(),
        readings: robot_file.readings.clone(),
        table: robot_file.table.clone(),
    };
    let mut spec = PathSpec::from_file(&file, model_text).map_err(Error::from)?;
    spec.program = program;
    let (centre, placement) = match &scenario.workpiece {
        Some(w) => {
            let c = &w.top_face_center_mm;
            (Vector3::new(c[0], c[1], c[2]) * 1e-3, None)
        }
        None => {
            let found = reuse_or_try(&PLACEMENTS, (arm.model.clone(), spec.clone()), |(m, s)| {
                place_workpiece(m, s)
            })
            .map_err(Error::from)?;
            (found.top_face_center, Some(found))
        }
    };
    let mut seeded = spec.placed_at(centre);
    match &placement {
        Some(found) => {
            seeded.seed = found.seed;
            seeded.branch = found.branch;
            seeded.heading = found.heading;
        }
        None => {
            let (seed, branch, heading) =
                reuse_or_try(&SEEDS, (arm.model.clone(), seeded.clone()), |(m, s)| {
                    crate::path::placement::seed_at(m, s)
                })
                .map_err(Error::from)?
                .ok_or_else(|| {
                    let c = centre * 1e3;
                    Error::Path(Box::new(crate::path::PathError::NoSeed {
                        file: label.clone(),
                        placement_mm: [c.x, c.y, c.z],
                    }))
                })?;
            seeded.seed = seed;
            seeded.branch = branch;
            seeded.heading = heading;
        }
    }
    move_workcell(&mut file.table, &seeded);
    Ok(ScenarioArm {
        file,
        arm,
        urdf_text,
        expanded,
        source,
        placement,
        seeded,
    })
}

/// Puts `[workpiece]` of the table where `spec` has it, and the platform under it: the
/// workpiece's footprint and 100 mm each side, from the floor (z = 0) to the workpiece's
/// bottom; no platform when the workpiece stands on the floor.
fn move_workcell(table: &mut toml::Table, spec: &PathSpec) {
    let mm = |v: f64| toml::Value::Float(v * 1e3);
    let top = spec.workpiece.top_face_center;
    if let Some(toml::Value::Table(workpiece)) = table.get_mut("workpiece") {
        workpiece.insert(
            "top_face_center_mm".into(),
            toml::Value::Array(vec![mm(top.x), mm(top.y), mm(top.z)]),
        );
    }
    let bottom = top.z - spec.workpiece.size.z;
    if bottom > 0.01 {
        let mut platform = toml::Table::new();
        let size = spec.workpiece.size;
        platform.insert(
            "size_mm".into(),
            toml::Value::Array(vec![mm(size.x + 0.2), mm(size.y + 0.2), mm(bottom)]),
        );
        platform.insert(
            "top_face_center_mm".into(),
            toml::Value::Array(vec![mm(top.x), mm(top.y), mm(bottom)]),
        );
        table.insert("platform".into(), toml::Value::Table(platform));
    } else {
        table.remove("platform");
    }
}

/// The plant mount of `arm`: the tool site at E, a motor per joint, the scene's boxes.
pub fn plant_mount(
    arm: &UrdfArm,
    scene: &crate::emit::Scene,
    scenario: &Scenario,
    record: PathBuf,
) -> UrdfPlantMount {
    let t = arm.link_from_tool.translation.vector;
    let r = arm.link_from_tool.rotation;
    let boxes = scene
        .boxes
        .iter()
        .filter(|b| b.body.is_none())
        .map(|b| {
            let p = b.pose.translation.vector;
            let q = b.pose.rotation;
            SceneBox {
                name: b.name.clone(),
                pos: [p.x, p.y, p.z],
                quat: [q.w, q.i, q.j, q.k],
                half_size: b.size_m.map(|s| 0.5 * s),
                rgba: b.rgba,
            }
        })
        .collect();
    let g = arm.model.gravity;
    UrdfPlantMount {
        tool_link: arm.tool_link.clone(),
        site_pos: [t.x, t.y, t.z],
        site_quat: [r.w, r.i, r.j, r.k],
        joints: arm
            .model
            .dof_joint_names()
            .into_iter()
            .map(str::to_string)
            .collect(),
        torque_limits: scenario.saturates_at_effort_limits(),
        timestep: scenario.timing.plant_dt_s,
        gravity: [g.x, g.y, g.z],
        scene: boxes,
        record,
    }
}

/// The placement as the lines to paste into a scenario.
pub fn placement_lines(placement: &Placement) -> String {
    let c = placement.top_face_center * 1e3;
    format!(
        "workpiece placed for this arm ({} of {} candidates feasible; smallest sigma_min of the \
         scaled Jacobian along the path {:.3}): to keep it, add to the scenario\n[workpiece]\n\
         top_face_center_mm = [{:.1}, {:.1}, {:.1}]",
        placement.feasible, placement.candidates, placement.min_sigma, c.x, c.y, c.z
    )
}

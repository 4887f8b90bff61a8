//! Loading a scenario's robot, path and models once, before any controller runs.

use super::arm::{load_scenario_arm, plant_mount, PlantSource, ScenarioArm};
use super::memo::{reuse_or_try, LastResult};
use crate::control::{
    build_controller, Controller, ControllerContext, ControllerFactory, ControllerSpec,
};
use crate::cutting::CuttingModel;
use crate::emit::{self, EmitOptions};
use crate::lockstep::RunSetup;
use crate::model::process::{process_from_table, CuttingCoefficients, MillingProcess};
use crate::model::robot_file::{self, RobotFile};
use crate::model::RobotModel;
use crate::output::OutputDirs;
use crate::path::placement::Placement;
use crate::path::{plan, PathSpec, PlannedPath};
use crate::plant::{Bridge, MujocoPlant};
use crate::scenario::Scenario;
use crate::sensing::JointSensing;
use crate::Error;
use std::path::PathBuf;
use std::sync::Mutex;

/// IK nodes per second of the joint reference table (quintic Hermite in between).
pub const PATH_NODES_PER_SECOND: f64 = 200.0;

/// The last path planned in this process, with the robot and spec it came from
/// ([`super::memo`]).
static PLANS: Mutex<LastResult<(RobotModel, PathSpec), PlannedPath>> =
    Mutex::new(LastResult::new());

fn plan_reusing_the_last(robot: &RobotModel, spec: &PathSpec) -> Result<PlannedPath, Error> {
    reuse_or_try(&PLANS, (robot.clone(), spec.clone()), |(robot, spec)| {
        plan(robot, spec, PATH_NODES_PER_SECOND).map_err(Error::from)
    })
}

/// Everything a run needs, loaded once.
pub struct Prepared {
    pub scenario: Scenario,
    pub file: RobotFile,
    pub process: MillingProcess,
    pub path: PlannedPath,
    pub(crate) scene: emit::Scene,
    /// The nominal model's MJCF (what the controllers assume).
    pub mjcf: PathBuf,
    pub(crate) urdf: PathBuf,
    /// The MJCF the plant loads: `mjcf` itself, or the nominal model with the scenario's
    /// plant mismatch (`DIR/<robot>_plant.xml`).
    pub plant_mjcf: PathBuf,
    /// The plant's spring stiffness per joint when it has elastic joints (`inf`: rigid),
    /// N*m/rad; empty otherwise.
    pub joint_stiffness: Vec<f64>,
    pub out: PathBuf,
    /// The directories the command writes into (`out` first), locked against other runs.
    pub outputs: OutputDirs,
    /// Who steps the plant (`--bridge`; [`Bridge::Direct`] unless told).
    pub bridge: Bridge,
    /// What the plant is loaded from ([`Prepared::load_plant`]).
    pub plant_source: PlantSource,
    /// Where the workpiece was placed for a `[robot]` arm the scenario did not place.
    pub placement: Option<Placement>,
    /// What the URDF import noticed but accepted (one line each).
    pub arm_warnings: Vec<String>,
    /// The files of the previous job in `out` that this one replaced (removed when it
    /// claimed the directory: `crate::output::job`).
    pub replaced: Vec<String>,
}

/// What a controller run needs besides the plant and the sinks.
pub struct RunParts {
    /// The process as the plant cuts it (the scenario's plant case).
    pub plant_cutting: CuttingModel,
    /// The controller, with its own empirical cutting model (the controller case).
    pub controller: Box<dyn Controller>,
    /// The joint sensors between the plant and the controller.
    pub sensing: JointSensing,
}

impl Prepared {
    /// A fresh plant of this run (the emitted MJCF, or the URDF through MuJoCo's parser).
    pub fn load_plant(&self) -> Result<MujocoPlant, Error> {
        Ok(match &self.plant_source {
            PlantSource::Mjcf(mjcf) => MujocoPlant::load_mjcf(mjcf)?,
            PlantSource::Urdf { urdf, mount } => {
                let plant = MujocoPlant::load_urdf_plant(urdf, mount)?;
                let ours = self.file.robot.dof_joint_names();
                if plant.info().joint_names != ours {
                    return Err(Error::CheckFailed(format!(
                        "{}: MuJoCo's URDF import gives the joints {} where ours gives {}: the \
                         plant and the controllers' model would not be the same robot",
                        urdf.display(),
                        plant.info().joint_names.join(", "),
                        ours.join(", ")
                    )));
                }
                plant
            }
        })
    }

    /// The cutting models and controller `name` of the scenario: the caller's own when
    /// `custom` is given (built by it, `name` its key), else the one `name` stands for
    /// ([`ControllerSpec`]).
    pub fn run_parts(
        &self,
        name: &str,
        custom: Option<&dyn ControllerFactory>,
    ) -> Result<RunParts, Error> {
        let s = &self.scenario;
        let plant_cutting = CuttingModel::new(&self.process, s.plant.cutting_case)?;
        let context = self.controller_context()?;
        let controller = match custom {
            Some(factory) => factory.build(context)?,
            None => build_controller(&ControllerSpec::parse(name)?, context)?,
        };
        let (dof, h) = (self.file.robot.dof_count(), s.timing.plant_dt_s);
        let sensing_spec =
            crate::scenario::sensing::resolve(s.sensing.as_ref(), dof, h, "the scenario")?;
        let sensing = JointSensing::new(&sensing_spec, dof, h);
        Ok(RunParts {
            plant_cutting,
            controller,
            sensing,
        })
    }

    /// What a controller of this scenario is built from.
    pub fn controller_context(&self) -> Result<ControllerContext, Error> {
        let s = &self.scenario;
        let mut cutting = CuttingModel::new(&self.process, s.controller.cutting_case)?;
        if let Some(scale) = s.controller.coefficient_scale {
            let scaled = cutting.coefficients().as_array().map(|k| k * scale);
            cutting.set_coefficients(CuttingCoefficients::from_array(scaled));
        }
        Ok(ControllerContext {
            model: self.file.robot.clone(),
            gains: s.gains(),
            plant_dt_s: s.timing.plant_dt_s,
            control_period_steps: s.timing.control_period_steps,
            cutting,
            tuning: s.controller.clone(),
        })
    }

    /// The loop's fixed inputs for `steps` steps of the scenario.
    pub fn run_setup<'a>(&'a self, plant_cutting: &'a CuttingModel, steps: usize) -> RunSetup<'a> {
        let s = &self.scenario;
        RunSetup {
            model: &self.file.robot,
            path: &self.path,
            plant_cutting,
            steps,
            control_period_steps: s.timing.control_period_steps,
            initial_offset: &s.start.initial_offset_rad,
            joint_stiffness: &self.joint_stiffness,
            regenerative: s.regenerative(),
            plant_dt_s: s.timing.plant_dt_s,
        }
    }
}

/// The process as the scenario's `[process]` and the part program's `S` changed it, checked
/// as the model file's own values are (the model file alone was checked when loaded): the
/// depth of cut within the flutes, and a spindle that the plant step can follow.
fn check_changed_process(
    process: &MillingProcess,
    plant_dt_s: f64,
    from_program: bool,
    model_text: &str,
) -> Result<(), Error> {
    let bad = |key: &str, value: String, reason: String| {
        Error::from(crate::model::ModelError::BadValue {
            path: format!("the scenario (model {model_text})"),
            key: key.into(),
            value,
            reason,
        })
    };
    let tool = &process.tool;
    if process.axial_depth > tool.flute_length {
        return Err(bad(
            "process.axial_depth_mm",
            (process.axial_depth * 1e3).to_string(),
            format!(
                "deeper than the flutes (tool.flute_length_mm = {})",
                tool.flute_length * 1e3
            ),
        ));
    }
    // The plant samples the cutting load at one spindle angle per step: beyond a quarter of
    // the tooth pitch per step the samples no longer follow the teeth and the load aliases.
    let rpm = process.cutting_speed * 60.0 / (std::f64::consts::PI * tool.diameter);
    let degrees_per_step = 360.0 * rpm / 60.0 * plant_dt_s;
    let limit = 360.0 / tool.teeth as f64 / 4.0;
    if degrees_per_step > limit {
        let max_rpm = limit / 360.0 * 60.0 / plant_dt_s;
        let key = if from_program {
            "the part program's S"
        } else {
            "process.spindle_rpm"
        };
        return Err(bad(
            key,
            format!("{rpm:.6e} rpm"),
            format!(
                "the spindle turns {degrees_per_step:.3e} degrees per plant step \
                 (timing.plant_dt_s = {plant_dt_s}), more than a quarter of the tooth pitch \
                 ({limit} degrees for {} teeth): the cutting load sampled once a step would \
                 alias; at this step at most {max_rpm:.0} rpm, or a smaller timing.plant_dt_s",
                tool.teeth
            ),
        ));
    }
    Ok(())
}

/// Loads the robot file of a validated scenario, plans the path and emits the plant's MJCF
/// into `out`.
pub fn prepare_scenario(scenario: Scenario, out: PathBuf) -> Result<Prepared, Error> {
    prepare_scenario_claimed(scenario, out, OutputDirs::default())
}

/// [`prepare_scenario`] for a command that claimed some of its directories already
/// (`outputs`: the log's, the plot's), so that a busy one refuses the command before `out`
/// is claimed, which replaces the previous job's files there.
pub fn prepare_scenario_claimed(
    scenario: Scenario,
    out: PathBuf,
    mut outputs: OutputDirs,
) -> Result<Prepared, Error> {
    let model_path = scenario.model_path();
    let model_text = model_path.display().to_string();
    let mut file = robot_file::load(&model_path)?;
    let program = match scenario.program_path() {
        Some(path) => Some(load_program(&scenario, &path)?),
        None => None,
    };
    let arm = match scenario.robot {
        Some(_) => Some(load_scenario_arm(
            &scenario,
            &file,
            &model_text,
            program.as_ref().map(|p| p.timed.clone()),
        )?),
        None => None,
    };
    if let Some(arm) = &arm {
        file = arm.file.clone();
    } else if let Some(w) = &scenario.workpiece {
        move_table_workcell(&mut file.table, &w.top_face_center_mm);
    }
    if scenario.start.initial_offset_rad.len() != file.robot.dof_count() {
        return Err(Error::Usage(format!(
            "start.initial_offset_rad has {} values, the robot {} joints",
            scenario.start.initial_offset_rad.len(),
            file.robot.dof_count()
        )));
    }
    let mut process = process_from_table(&file.table, &model_text)?;
    if let Some(section) = &scenario.process {
        if let Some(depth) = section.axial_depth_mm {
            process.axial_depth = depth * 1e-3;
        }
        if let Some(rpm) = section.spindle_rpm {
            process.cutting_speed = std::f64::consts::PI * process.tool.diameter * rpm / 60.0;
        }
    }
    let program_rpm = program.as_ref().and_then(|p| p.spindle_rpm);
    if let Some(rpm) = program_rpm {
        // S of the program: v_c = pi D n.
        process.cutting_speed = std::f64::consts::PI * process.tool.diameter * rpm / 60.0;
    }
    check_changed_process(
        &process,
        scenario.timing.plant_dt_s,
        program_rpm.is_some(),
        &model_text,
    )?;
    for (key, case) in [
        ("plant.cutting_case", scenario.plant.cutting_case),
        ("controller.cutting_case", scenario.controller.cutting_case),
    ] {
        // Named by the scenario key and the model file: the case is the scenario's, the
        // table the model's.
        CuttingModel::new(&process, case).map_err(|e| crate::model::ModelError::BadValue {
            path: format!("the scenario (model {model_text})"),
            key: key.into(),
            value: case.to_string(),
            reason: e.to_string(),
        })?;
    }
    let spec = match &arm {
        Some(arm) => arm.seeded.clone(),
        None => {
            let mut spec = PathSpec::from_file(&file, &model_text)?;
            spec.program = program.as_ref().map(|p| p.timed.clone());
            spec
        }
    };
    let path = plan_reusing_the_last(&file.robot, &spec)?;

    // Before anything is written there: another run writing into `out` is refused here.
    // The directory becomes this job's: the previous job's files there go.
    let replaced = outputs.claim_job(&out, "--out")?;
    let scene = emit::scene_from_file(&file, &model_text)?;
    if let Some(arm) = arm {
        let mut prepared = prepare_arm(scenario, file, arm, process, path, scene, out, outputs)?;
        prepared.replaced = replaced;
        return Ok(prepared);
    }
    // The plant loads the MJCF emitted from this very model file, kept beside the outputs.
    let emitted = emit::emit(&file.robot, &scene, &EmitOptions::default(), &model_text)?;
    let [mjcf, urdf] = emit::write_files(&file.robot, &emitted, &out)?;
    // `[plant]` resolved once: the elastic joints, the mismatch and the tool's modes.
    let plant = scenario.plant.resolve(
        file.robot.dof_count(),
        scenario.timing.plant_dt_s,
        "the scenario",
    )?;
    let joint_stiffness = plant.joint_stiffness();
    let plant_mjcf = if plant.nominal {
        mjcf.clone()
    } else {
        let plant_robot = crate::mismatch::plant_model(&file.robot, &plant.mismatch);
        let text = emit::mjcf::to_string_of_plant(
            &plant_robot,
            &scene,
            &EmitOptions::default(),
            &format!("{model_text} with the scenario's plant mismatch"),
            &plant.elastic,
            &plant.tool_modes,
        )?;
        let path = out.join(format!("{}_plant.xml", file.robot.name));
        crate::output::atomic::write_file(&path, text.as_bytes())?;
        path
    };
    Ok(Prepared {
        scenario,
        file,
        process,
        path,
        scene,
        plant_source: PlantSource::Mjcf(plant_mjcf.clone()),
        mjcf,
        urdf,
        plant_mjcf,
        joint_stiffness,
        out,
        outputs,
        bridge: Bridge::Direct,
        placement: None,
        arm_warnings: Vec::new(),
        replaced,
    })
}

/// The rest of [`prepare_scenario`] for a `[robot]` arm: the URDF (a xacro file's
/// expansion written out as `DIR/<name>.urdf`) is what MuJoCo's parser reads for the plant;
/// `DIR/<robot>_plant.xml` will hold MuJoCo's own rendering of the mounted plant.
#[allow(clippy::too_many_arguments)]
fn prepare_arm(
    scenario: Scenario,
    file: RobotFile,
    arm: ScenarioArm,
    process: MillingProcess,
    path: PlannedPath,
    scene: emit::Scene,
    out: PathBuf,
    outputs: OutputDirs,
) -> Result<Prepared, Error> {
    let urdf = if arm.expanded {
        let name = arm
            .source
            .file_name()
            .map(|n| n.to_string_lossy().trim_end_matches(".xacro").to_string())
            .unwrap_or_else(|| format!("{}.urdf", file.robot.name));
        let name = if name.ends_with(".urdf") {
            name
        } else {
            format!("{name}.urdf")
        };
        let expanded = out.join(name);
        crate::output::atomic::write_file(&expanded, arm.urdf_text.as_bytes())?;
        expanded
    } else {
        arm.source.clone()
    };
    let record = out.join(format!("{}_plant.xml", file.robot.name));
    let mount = plant_mount(&arm.arm, &scene, &scenario, record.clone());
    Ok(Prepared {
        scenario,
        file,
        process,
        path,
        scene,
        plant_source: PlantSource::Urdf {
            urdf: urdf.clone(),
            mount,
        },
        mjcf: record.clone(),
        urdf,
        plant_mjcf: record,
        joint_stiffness: Vec::new(),
        out,
        outputs,
        bridge: Bridge::Direct,
        placement: arm.placement,
        arm_warnings: arm.arm.warnings,
        replaced: Vec::new(),
    })
}

/// A part program, timed, with the one spindle speed its cutting moves ask for.
struct LoadedProgram {
    timed: std::sync::Arc<crate::path::program_path::PartProgram>,
    spindle_rpm: Option<f64>,
}

/// Reads, parses and times `[path] file`; prints its warnings; refuses a program whose feed
/// moves ask for more than one spindle speed (the cutting model takes one).
fn load_program(scenario: &Scenario, path: &std::path::Path) -> Result<LoadedProgram, Error> {
    let limits = scenario.motion_limits();
    let (timed, warnings) = crate::path::program_path::load_part_program(path, &limits)?;
    for warning in &warnings {
        eprintln!("millsim: warning: {warning}");
    }
    // A pose table has no S: the process's spindle speed.
    let mut speeds: Vec<f64> = match &timed {
        crate::path::program_path::PartProgram::Gcode(program) => program
            .moves()
            .iter()
            .filter(|m| !m.is_rapid())
            .filter_map(|m| m.spindle_rpm)
            .collect(),
        crate::path::program_path::PartProgram::Poses(_) => Vec::new(),
    };
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    if speeds.len() > 1 {
        return Err(Error::Input(format!(
            "{}: the feed moves ask for {} spindle speeds (S {}): the cutting model takes one \
             spindle speed per run; split the program or use one S",
            path.display(),
            speeds.len(),
            speeds
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(LoadedProgram {
        timed: std::sync::Arc::new(timed),
        spindle_rpm: speeds.first().copied(),
    })
}

/// Moves `[workpiece]` of a robot file's table to `top_face_center_mm` (the scenario's
/// placement), and `[platform]` by the same offset.
fn move_table_workcell(table: &mut toml::Table, top_face_center_mm: &[f64]) {
    let as_vec = |v: Option<&toml::Value>| -> Option<Vec<f64>> {
        v?.as_array()?
            .iter()
            .map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
            .collect()
    };
    let Some(old) = table
        .get("workpiece")
        .and_then(|w| as_vec(w.get("top_face_center_mm")))
    else {
        return;
    };
    let shift: Vec<f64> = (0..3).map(|i| top_face_center_mm[i] - old[i]).collect();
    for section in ["workpiece", "platform"] {
        if let Some(toml::Value::Table(t)) = table.get_mut(section) {
            if let Some(c) = as_vec(t.get("top_face_center_mm")) {
                let moved = (0..3)
                    .map(|i| toml::Value::Float(c[i] + shift[i]))
                    .collect();
                t.insert("top_face_center_mm".into(), toml::Value::Array(moved));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the memo is tested on: a coarser path than a run's (its IK is most of a plan's
    /// time, and these tests run unoptimised, tests/unit/Cargo.toml), the same planning.
    const TEST_NODES_PER_SECOND: f64 = PATH_NODES_PER_SECOND / 10.0;

    #[test]
    fn a_plan_is_reused_for_the_same_robot_and_spec_only() {
        let path =
            std::path::Path::new(env!("MILLSIM_SOURCE_DIR")).join("models/table1_robot.toml");
        let file = robot_file::load(&path).unwrap();
        let mut spec = PathSpec::from_file(&file, "table1").unwrap();
        let mut memo = LastResult::new();
        let plan_with = |memo: &mut LastResult<(RobotModel, PathSpec), PlannedPath>,
                         robot: &RobotModel,
                         spec: &PathSpec| {
            memo.get_or_try((robot.clone(), spec.clone()), |(r, s)| {
                plan(r, s, TEST_NODES_PER_SECOND)
            })
            .unwrap()
        };
        let first = plan_with(&mut memo, &file.robot, &spec);
        let again = plan_with(&mut memo, &file.robot, &spec);
        assert_eq!(memo.computed(), 1);
        // The reused path is the planned one: the same reference at every time.
        for t in [0.0, 0.37, 1.0] {
            assert_eq!(first.reference(t).1, again.reference(t).1);
        }
        // A changed spec plans again, and so does a changed robot.
        spec.feed_velocity *= 0.9;
        plan_with(&mut memo, &file.robot, &spec);
        assert_eq!(memo.computed(), 2);
        let mut heavier = file.robot.clone();
        heavier.bodies[1].inertia.mass *= 1.01;
        plan_with(&mut memo, &heavier, &spec);
        assert_eq!(memo.computed(), 3);
        plan_with(&mut memo, &heavier, &spec);
        assert_eq!(memo.computed(), 3);
    }
}

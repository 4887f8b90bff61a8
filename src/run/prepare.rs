//! Loading a scenario's robot, path and models once, before any controller runs.

use crate::control::{controller_by_name, Controller};
use crate::cutting::CuttingModel;
use crate::emit::{self, EmitOptions};
use crate::lockstep::RunSetup;
use crate::model::process::{process_from_table, CuttingCoefficients, MillingProcess};
use crate::model::robot_file::{self, RobotFile};
use crate::output::OutputDirs;
use crate::path::{plan, PathSpec, PlannedPath};
use crate::plant::Bridge;
use crate::scenario::Scenario;
use crate::sensing::JointSensing;
use crate::Error;
use std::path::PathBuf;

/// IK nodes per second of the joint reference table (quintic Hermite in between).
pub const PATH_NODES_PER_SECOND: f64 = 200.0;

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
    /// The cutting models and controller `name` of the scenario.
    pub fn run_parts(&self, name: &str) -> Result<RunParts, Error> {
        let s = &self.scenario;
        let plant_cutting = CuttingModel::new(&self.process, s.plant.cutting_case)?;
        let mut controller_cutting = CuttingModel::new(&self.process, s.controller.cutting_case)?;
        if let Some(scale) = s.controller.coefficient_scale {
            let scaled = controller_cutting
                .coefficients()
                .as_array()
                .map(|k| k * scale);
            controller_cutting.set_coefficients(CuttingCoefficients::from_array(scaled));
        }
        let controller = controller_by_name(
            name,
            self.file.robot.clone(),
            s.gains(),
            controller_cutting,
            &s.controller,
        )?;
        let sensing = JointSensing::new(
            s.sensing.as_ref(),
            self.file.robot.dof_count(),
            s.timing.plant_dt_s,
            "the scenario",
        )?;
        Ok(RunParts {
            plant_cutting,
            controller,
            sensing,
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
        }
    }
}

/// Loads the robot file of a validated scenario, plans the path and emits the plant's MJCF
/// into `out`.
pub fn prepare_scenario(scenario: Scenario, out: PathBuf) -> Result<Prepared, Error> {
    let model_path = scenario.model_path();
    let model_text = model_path.display().to_string();
    let file = robot_file::load(&model_path)?;
    if scenario.start.initial_offset_rad.len() != file.robot.dof_count() {
        return Err(Error::Usage(format!(
            "start.initial_offset_rad has {} values, the robot {} joints",
            scenario.start.initial_offset_rad.len(),
            file.robot.dof_count()
        )));
    }
    let process = process_from_table(&file.table, &model_text)?;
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
    let spec = PathSpec::from_file(&file, &model_text)?;
    let path = plan(&file.robot, &spec, PATH_NODES_PER_SECOND)?;

    // Before anything is written there: another run writing into `out` is refused here.
    let mut outputs = OutputDirs::default();
    outputs.claim(&out, "--out")?;
    // The plant loads the MJCF emitted from this very model file, kept beside the outputs.
    let scene = emit::scene_from_file(&file, &model_text)?;
    let emitted = emit::emit(&file.robot, &scene, &EmitOptions::default(), &model_text)?;
    let [mjcf, urdf] = emit::write_files(&file.robot, &emitted, &out)?;
    let elastic =
        crate::mismatch::plant_elasticity(&scenario.plant, file.robot.dof_count(), "the scenario")?;
    let joint_stiffness: Vec<f64> = if elastic.iter().any(Option::is_some) {
        elastic
            .iter()
            .map(|e| e.map_or(f64::INFINITY, |e| e.stiffness_nm_per_rad))
            .collect()
    } else {
        Vec::new()
    };
    let plant_mjcf = if crate::mismatch::is_nominal(&scenario.plant) {
        mjcf.clone()
    } else {
        let plant_robot =
            crate::mismatch::plant_model(&file.robot, &scenario.plant, "the scenario")?;
        let text = emit::mjcf::to_string_with_elastic_joints(
            &plant_robot,
            &scene,
            &EmitOptions::default(),
            &format!("{model_text} with the scenario's plant mismatch"),
            &elastic,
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
        mjcf,
        urdf,
        plant_mjcf,
        joint_stiffness,
        out,
        outputs,
        bridge: Bridge::Direct,
    })
}

//! What `millsim crosscheck` does, as a library call (the CLI and the Python package):
//! a robot file (emitted to MJCF and URDF in a scratch directory) or a URDF, against MuJoCo
//! and, when installed and wanted, Pinocchio.

use super::reference::{MujocoReference, PinocchioReference, Reference};
use super::{run as run_check, sampling, Report};
use crate::emit::{self, EmitOptions};
use crate::model::{robot_file, urdf_import, RobotModel};
use crate::plant::{pinocchio_available, MujocoPlant};
use crate::Error;
use std::path::{Path, PathBuf};

/// The most random states a cross-check takes: each is a few milliseconds of three codes,
/// and their records are kept for the report (a hundred million aborted on memory).
pub const MAX_SAMPLES: usize = 1_000_000;

/// What to check.
#[derive(Clone, Debug)]
pub struct CrosscheckRequest {
    /// A robot file (TOML); `None` with no `urdf`: the built-in Table 1 robot.
    pub model: Option<PathBuf>,
    /// A URDF instead, with the link whose origin is the tool frame (default: the deepest).
    pub urdf: Option<PathBuf>,
    pub tool: Option<String>,
    pub samples: usize,
    pub seed: u64,
    pub tolerance: f64,
    /// Use Pinocchio when it is installed.
    pub pinocchio: bool,
}

/// The report, and whether Pinocchio took part.
pub fn crosscheck(request: &CrosscheckRequest) -> Result<(Report, bool), Error> {
    if !(1..=MAX_SAMPLES).contains(&request.samples) {
        return Err(Error::Usage(format!(
            "samples = {}: give 1 to {MAX_SAMPLES} random states",
            request.samples
        )));
    }
    if request.model.is_some() && request.urdf.is_some() {
        return Err(Error::Usage(
            "model and urdf name the robot twice: give one of them".into(),
        ));
    }
    if request.tool.is_some() && request.urdf.is_none() {
        return Err(Error::Usage(
            "tool names a link of a URDF: give urdf too (a robot file states its tool)".into(),
        ));
    }
    if !(request.tolerance.is_finite() && request.tolerance > 0.0) {
        return Err(Error::Usage(format!(
            "--tolerance {} must be a positive number (for example 1e-10)",
            request.tolerance
        )));
    }
    let use_pinocchio = request.pinocchio && pinocchio_available();
    let (model, mut references, scratch) = match &request.urdf {
        Some(urdf) => {
            let (model, references) =
                urdf_references(urdf, request.tool.as_deref(), use_pinocchio)?;
            (model, references, None)
        }
        None => {
            let path = request
                .model
                .clone()
                .unwrap_or_else(crate::resources::default_model);
            let scratch = ScratchDir::new()?;
            let (model, references) = model_references(&path, scratch.path(), use_pinocchio)?;
            (model, references, Some(scratch))
        }
    };
    let samples = sampling::samples(&model, request.samples, request.seed);
    let report = run_check(
        &model,
        &mut references,
        &samples,
        request.seed,
        request.tolerance,
    )?;
    drop(scratch);
    Ok((report, use_pinocchio))
}

/// The references of one robot, MuJoCo first.
pub type References = Vec<Box<dyn Reference>>;

fn urdf_references(
    urdf: &Path,
    tool: Option<&str>,
    use_pinocchio: bool,
) -> Result<(RobotModel, References), Error> {
    let model = urdf_import::load(urdf, tool)?.model;
    // The references that load the file; a refusal by all of them is the first one's error.
    let (references, refused) = super::urdf::references(&model, urdf, use_pinocchio)?;
    if references.is_empty() {
        let reasons: Vec<String> = refused
            .iter()
            .map(|r| format!("{} refused it: {}", r.reference, r.reason))
            .collect();
        return Err(Error::CheckFailed(format!(
            "{}: no reference loads this URDF ({})",
            urdf.display(),
            reasons.join("; ")
        )));
    }
    Ok((model, references))
}

/// A robot file emitted to MJCF and URDF in `scratch`, and the references that load those.
pub fn model_references(
    path: &Path,
    scratch: &Path,
    use_pinocchio: bool,
) -> Result<(RobotModel, References), Error> {
    let file = robot_file::load(path)?;
    let path_text = path.display().to_string();
    let scene = emit::scene_from_file(&file, &path_text)?;
    let emitted = emit::emit(&file.robot, &scene, &EmitOptions::default(), &path_text)?;
    let [mjcf, urdf] = emit::write_files(&file.robot, &emitted, scratch)?;
    let model = file.robot;
    let mujoco =
        MujocoReference::new(&model, MujocoPlant::load_mjcf(&mjcf)?, Some(emit::TOOL_TIP))?;
    let mut references: References = vec![Box::new(mujoco)];
    if use_pinocchio {
        let layout = MujocoPlant::load_urdf(&urdf)?.info().clone();
        references.push(Box::new(PinocchioReference::new(&model, urdf, layout)?));
    }
    Ok((model, references))
}

/// A temporary directory removed when dropped.
pub struct ScratchDir(PathBuf);

impl ScratchDir {
    pub fn new() -> Result<Self, Error> {
        Self::for_command("crosscheck")
    }

    /// `<tmp>/millsim-<command>-<pid>`, removed when dropped (also after an error or an
    /// interrupt, which end the command by returning).
    pub fn for_command(command: &str) -> Result<Self, Error> {
        let path = std::env::temp_dir().join(format!("millsim-{command}-{}", std::process::id()));
        std::fs::create_dir_all(&path)
            .map_err(|e| Error::io(format!("cannot create {}", path.display()), e))?;
        Ok(Self(path))
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

//! `millsim crosscheck`: our dynamics against MuJoCo (and Pinocchio when installed).

use crate::crosscheck::reference::{MujocoReference, PinocchioReference, Reference};
use crate::crosscheck::{format_table, run as run_check, sampling, DEFAULT_TOLERANCE};
use crate::emit::{self, EmitOptions};
use crate::model::{robot_file, urdf_import, RobotModel};
use crate::plant::{pinocchio_available, MujocoPlant};
use crate::Error;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
#[command(
    about = "Compare our kinematics and dynamics with MuJoCo (and Pinocchio when installed)",
    long_about = "Draws seeded random states (q, q', q'') and tool-tip wrenches and compares our \
        FK, tool Jacobian, mass matrix, bias, gravity, Coriolis and inverse dynamics (with and \
        without the tip wrench) against MuJoCo's, and Pinocchio's when `python/setup.sh --test` \
        installed it. Prints one row per quantity and exits non-zero when any row exceeds the \
        tolerance.\n\nWith --model (default: the Table 1 robot) the model file is emitted as \
        MJCF and URDF to a temporary directory and MuJoCo loads those. With --urdf MuJoCo loads \
        the user's URDF with its own parser (meshes are not needed and may be missing)."
)]
pub struct Args {
    /// Robot file (TOML) to check [default: the built-in Table 1 robot]
    #[arg(long, value_name = "FILE", conflicts_with = "urdf")]
    model: Option<PathBuf>,
    /// A URDF file to check instead of a robot file
    #[arg(long, value_name = "FILE")]
    urdf: Option<PathBuf>,
    /// URDF link whose origin is the tool frame [default: the deepest link]
    #[arg(long, value_name = "LINK", requires = "urdf")]
    tool: Option<String>,
    /// Number of random states
    #[arg(long, default_value_t = 100, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    samples: u32,
    /// Seed of the random states (ChaCha8)
    #[arg(long, default_value_t = 1, value_name = "S")]
    seed: u64,
    /// Relative tolerance of every row
    #[arg(long, default_value_t = DEFAULT_TOLERANCE, value_name = "REL", allow_hyphen_values = true)]
    tolerance: f64,
    /// Also write the report as JSON (robot, samples, pass, rows)
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
    /// Skip Pinocchio even when it is installed
    #[arg(long)]
    no_pinocchio: bool,
}

pub fn run(args: Args) -> Result<(), Error> {
    if !(args.tolerance.is_finite() && args.tolerance > 0.0) {
        return Err(Error::Usage(format!(
            "--tolerance {} must be a positive number (for example 1e-10)",
            args.tolerance
        )));
    }
    let use_pinocchio = !args.no_pinocchio && pinocchio_available();
    let (model, mut references, scratch) = match &args.urdf {
        Some(urdf) => {
            let (model, references) = urdf_references(urdf, args.tool.as_deref(), use_pinocchio)?;
            (model, references, None)
        }
        None => {
            let path = args
                .model
                .clone()
                .unwrap_or_else(|| PathBuf::from(crate::cli::DEFAULT_MODEL));
            let scratch = ScratchDir::new()?;
            let (model, references) = model_references(&path, scratch.path(), use_pinocchio)?;
            (model, references, Some(scratch))
        }
    };
    let samples = sampling::samples(&model, args.samples as usize, args.seed);
    let report = run_check(&model, &mut references, &samples, args.seed, args.tolerance)?;
    drop(scratch);
    print!("{}", format_table(&report));
    if !use_pinocchio && !args.no_pinocchio {
        println!("(Pinocchio not installed: `python/setup.sh --test` adds it as a third column)");
    }
    if let Some(out) = &args.json {
        let text = serde_json::to_string_pretty(&report)
            .map_err(|e| Error::Input(format!("cannot encode the report as JSON: {e}")))?;
        crate::output::write_file(out, (text + "\n").as_bytes())?;
    }
    if report.pass {
        Ok(())
    } else {
        let failed: Vec<&str> = report
            .rows
            .iter()
            .filter(|r| !r.pass)
            .map(|r| r.quantity.as_str())
            .collect();
        Err(Error::CheckFailed(format!(
            "crosscheck failed: {} exceed the relative tolerance {:e}",
            failed.join(", "),
            args.tolerance
        )))
    }
}

type References = Vec<Box<dyn Reference>>;

fn urdf_references(
    urdf: &Path,
    tool: Option<&str>,
    use_pinocchio: bool,
) -> Result<(RobotModel, References), Error> {
    let model = urdf_import::load(urdf, tool)?;
    let mujoco = MujocoReference::new(&model, MujocoPlant::load_urdf(urdf)?, None)?;
    let layout = mujoco.info().clone();
    let mut references: References = vec![Box::new(mujoco)];
    if use_pinocchio {
        references.push(Box::new(PinocchioReference::new(
            &model,
            urdf.to_path_buf(),
            layout,
        )?));
    }
    Ok((model, references))
}

fn model_references(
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
struct ScratchDir(PathBuf);

impl ScratchDir {
    fn new() -> Result<Self, Error> {
        let path = std::env::temp_dir().join(format!("millsim-crosscheck-{}", std::process::id()));
        std::fs::create_dir_all(&path)
            .map_err(|e| Error::io(format!("cannot create {}", path.display()), e))?;
        Ok(Self(path))
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

//! `millsim emit`: writes the model as MJCF (`<robot>.xml`, for MuJoCo) and URDF
//! (`<robot>.urdf`), `<robot>` being `robot.name` of the model file.
//!
//! Both files carry the model's numbers exactly (shortest round-trip decimal text):
//! explicit inertias, joint placements and axes, passive joint terms only where the model
//! file sets them. The MJCF has one torque motor per joint, the Euler integrator, sites at
//! the DH frames and at the tool tip (frame E), and the tool and the workpiece as visual
//! geoms without mass or contact. The output is deterministic: the files in `models/` are
//! checked byte for byte by `tests/emit_golden.rs`, so run this after changing the model
//! file (`--check` tells whether the files on disk are current).

use crate::emit::{self, EmitOptions};
use crate::model::robot_file;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Robot model file (TOML).
    #[arg(long, value_name = "FILE", default_value = crate::resources::arg::default_model())]
    pub model: PathBuf,
    /// Directory to write into [default: the model file's directory; the current directory for
    /// the installed package's built-in model].
    #[arg(long, value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
    /// MJCF simulation time step `<option timestep>`, seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = EmitOptions::default().timestep_s, allow_hyphen_values = true)]
    pub timestep: f64,
    /// Write nothing; fail if the files in the output directory differ from what would be
    /// written.
    #[arg(long)]
    pub check: bool,
}

pub fn run(args: Args) -> Result<(), crate::Error> {
    let path_text = args.model.display().to_string();
    let file = robot_file::load(&args.model)?;
    let scene = emit::scene_from_file(&file, &path_text)?;
    let source = args
        .model
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path_text.clone());
    let options = EmitOptions {
        timestep_s: args.timestep,
    };
    let emitted = emit::emit(&file.robot, &scene, &options, &source)?;
    for warning in &emitted.warnings {
        eprintln!("warning: {warning}");
    }
    let out_dir = match args.out_dir {
        Some(dir) => dir,
        // The installed package's own models are not the user's to rewrite.
        None if crate::resources::installed()
            && args.model.starts_with(crate::resources::data_root()) =>
        {
            PathBuf::from(".")
        }
        None => match args.model.parent() {
            Some(parent) if !parent.as_os_str().is_empty() => parent.to_path_buf(),
            _ => PathBuf::from("."),
        },
    };
    if args.check {
        let (mjcf_name, urdf_name) = emit::file_names(&file.robot)?;
        let mut stale = Vec::new();
        for (name, text) in [(mjcf_name, &emitted.mjcf), (urdf_name, &emitted.urdf)] {
            let path = out_dir.join(name);
            match std::fs::read(&path) {
                Ok(bytes) if bytes == text.as_bytes() => println!("up to date: {}", path.display()),
                Ok(_) => stale.push(format!("{} differs", path.display())),
                Err(e) => stale.push(format!("{}: {e}", path.display())),
            }
        }
        if !stale.is_empty() {
            return Err(crate::Error::CheckFailed(format!(
                "emitted files are stale ({}); run `millsim emit --model {}`",
                stale.join("; "),
                path_text
            )));
        }
        return Ok(());
    }
    let mut outputs = crate::output::OutputDirs::default();
    outputs.claim(&out_dir, "--out-dir")?;
    for path in emit::write_files(&file.robot, &emitted, &out_dir)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

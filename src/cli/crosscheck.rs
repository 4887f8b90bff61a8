//! `millsim crosscheck`: our dynamics against MuJoCo (and Pinocchio when installed).

use crate::crosscheck::api::{crosscheck, CrosscheckRequest};
use crate::crosscheck::{format_table, DEFAULT_TOLERANCE};
use crate::Error;
use std::path::PathBuf;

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
    let (report, used_pinocchio) = crosscheck(&CrosscheckRequest {
        model: args.model.clone(),
        urdf: args.urdf.clone(),
        tool: args.tool.clone(),
        samples: args.samples as usize,
        seed: args.seed,
        tolerance: args.tolerance,
        pinocchio: !args.no_pinocchio,
    })?;
    print!("{}", format_table(&report));
    if !used_pinocchio && !args.no_pinocchio {
        println!("(Pinocchio not installed: `python/setup.sh --test` adds it as a third column)");
    }
    if let Some(out) = &args.json {
        let text = serde_json::to_string_pretty(&report)
            .map_err(|e| Error::Usage(format!("cannot encode the report as JSON: {e}")))?;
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

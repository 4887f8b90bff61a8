//! `millsim crosscheck`: our dynamics against MuJoCo (and Pinocchio when installed).

use crate::crosscheck::api::{model_references, ScratchDir};
use crate::crosscheck::urdf::{self as batch, BatchOptions, Verdict};
use crate::crosscheck::{format_table, run as run_check, sampling, Refusal, DEFAULT_TOLERANCE};
use crate::model::urdf_import;
use crate::plant::pinocchio_available;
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
        the user's URDF with its own parser (meshes are not needed and may be missing). A \
        reference that refuses the URDF (MuJoCo: moving bodies without mass) is named with \
        its reason and the others are compared.\n\nWith --urdf-dir every *.urdf below DIR is \
        checked: one summary line per file, --json and --junit reports, and a non-zero exit \
        when any file fails (a file no reference loads is skipped, with the reason).\n\n\
        With --trajectory: the trajectory twin instead, our forward dynamics integrated with \
        MuJoCo's semi-implicit Euler beside MuJoCo for --steps steps under the same torques and \
        tip wrench (the Table 1 robot: the paper's IDPD-HC run; --model or --urdf: an \
        excitation; --urdf-dir: every *.urdf below DIR, one row each, pass, fail or refused in \
        one line, with --json and --junit reports as above), failing above the stated bound \
        (docs/twin_and_diff.md)."
)]
pub struct Args {
    /// Robot file (TOML) to check [default: the built-in Table 1 robot]
    #[arg(long, value_name = "FILE", conflicts_with_all = ["urdf", "urdf_dir"])]
    model: Option<PathBuf>,
    /// A URDF file to check instead of a robot file
    #[arg(long, value_name = "FILE", conflicts_with = "urdf_dir")]
    urdf: Option<PathBuf>,
    /// Check every *.urdf below DIR (recursively) and print one summary table
    #[arg(long, value_name = "DIR")]
    urdf_dir: Option<PathBuf>,
    /// Also write a JUnit XML report (one test case per file and quantity; one file without
    /// --urdf-dir), wherever --json works
    #[arg(long, value_name = "OUT")]
    junit: Option<PathBuf>,
    /// URDF link whose origin is the tool frame [default: the deepest link]
    #[arg(long, value_name = "LINK", requires = "urdf")]
    tool: Option<String>,
    /// Number of random states
    #[arg(long, default_value_t = 100, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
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
    /// Run the trajectory twin (our forward dynamics beside MuJoCo's steps) instead
    #[arg(long, conflicts_with_all = ["samples", "seed", "tolerance", "no_pinocchio"])]
    trajectory: bool,
    /// Steps of the trajectory twin
    #[arg(long, default_value_t = 10_000, value_name = "N", requires = "trajectory", value_parser = clap::value_parser!(u64).range(1..))]
    steps: u64,
    /// Plot of the trajectory twin's differences and bounds (PNG or SVG)
    #[arg(
        long,
        value_name = "FILE",
        requires = "trajectory",
        conflicts_with = "urdf_dir"
    )]
    plot: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Error> {
    if !(args.tolerance.is_finite() && args.tolerance > 0.0) {
        return Err(Error::Usage(format!(
            "--tolerance {} must be a positive number (for example 1e-10)",
            args.tolerance
        )));
    }
    // Held until the reports are written: no other millsim writes there meanwhile.
    let _outputs = crate::output::OutputDirs::for_files(&[
        (args.json.as_deref(), "--json"),
        (args.junit.as_deref(), "--junit"),
        (args.plot.as_deref(), "--plot"),
    ])?;
    if args.trajectory {
        let scratch = ScratchDir::new()?;
        return super::twin::run(super::twin::TwinArgs {
            model: args.model.as_deref(),
            urdf: args.urdf.as_deref(),
            urdf_dir: args.urdf_dir.as_deref(),
            tool: args.tool.as_deref(),
            steps: args.steps,
            json: args.json.as_deref(),
            junit: args.junit.as_deref(),
            plot: args.plot.as_deref(),
            scratch: scratch.path(),
        });
    }
    let use_pinocchio = !args.no_pinocchio && pinocchio_available();
    if let Some(dir) = &args.urdf_dir {
        return run_batch(&args, dir, use_pinocchio);
    }
    let mut refused = Vec::new();
    let mut warnings = Vec::new();
    let (model, mut references, scratch) = match &args.urdf {
        Some(urdf) => {
            let imported = urdf_import::load(urdf, args.tool.as_deref())?;
            let (references, refusals) = batch::references(&imported.model, urdf, use_pinocchio)?;
            if references.is_empty() {
                return Err(no_reference(urdf, &refusals));
            }
            refused = refusals;
            warnings = imported.warnings;
            (imported.model, references, None)
        }
        None => {
            let path = args
                .model
                .clone()
                .unwrap_or_else(crate::resources::default_model);
            let scratch = ScratchDir::new()?;
            let (model, references) = model_references(&path, scratch.path(), use_pinocchio)?;
            (model, references, Some(scratch))
        }
    };
    let samples = sampling::samples(&model, args.samples as usize, args.seed);
    let mut report = run_check(&model, &mut references, &samples, args.seed, args.tolerance)?;
    report.refused = refused;
    report.warnings = warnings;
    drop(scratch);
    print!("{}", format_table(&report));
    for warning in &report.warnings {
        println!("warning: {warning}");
    }
    if !use_pinocchio && !args.no_pinocchio {
        println!("(Pinocchio not installed: `python/setup.sh --test` adds it as a third column)");
    }
    if let Some(out) = &args.json {
        let text = serde_json::to_string_pretty(&report)
            .map_err(|e| Error::Input(format!("cannot encode the report as JSON: {e}")))?;
        crate::output::write_file(out, (text + "\n").as_bytes())?;
    }
    if let Some(out) = &args.junit {
        // The batch's report of one file: the same cases, the same XML.
        let file = args
            .urdf
            .clone()
            .or_else(|| args.model.clone())
            .unwrap_or_else(crate::resources::default_model);
        let result = batch::FileResult {
            file: file.display().to_string(),
            robot: report.robot.clone(),
            degrees_of_freedom: Some(report.degrees_of_freedom),
            verdict: if report.pass {
                batch::Verdict::Pass
            } else {
                batch::Verdict::Fail
            },
            message: None,
            references: references.iter().map(|r| r.name().to_string()).collect(),
            refused: report.refused.clone(),
            warnings: report.warnings.clone(),
            report: Some(report.clone()),
        };
        crate::output::write_file(out, batch::junit_xml(&[result], args.tolerance).as_bytes())?;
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

/// No reference loads `urdf`: one refusal is reported as the reference's own error (one
/// line naming the file and the element), several in one line.
fn no_reference(urdf: &Path, refused: &[Refusal]) -> Error {
    let reasons: Vec<String> = refused
        .iter()
        .map(|r| {
            let who = if r.reference == "mujoco" {
                "MuJoCo"
            } else {
                "Pinocchio"
            };
            format!("{who} refused the model: {}", r.reason)
        })
        .collect();
    let text = if reasons.is_empty() {
        "no reference to compare with".to_string()
    } else {
        reasons.join("; ")
    };
    Error::CheckFailed(format!("{}: {text}", urdf.display()))
}

fn run_batch(args: &Args, dir: &Path, use_pinocchio: bool) -> Result<(), Error> {
    let files = batch::find_urdfs(dir)?;
    if files.is_empty() {
        return Err(Error::Usage(format!(
            "--urdf-dir {}: no *.urdf file below it",
            dir.display()
        )));
    }
    let options = BatchOptions {
        samples: args.samples as usize,
        seed: args.seed,
        tolerance: args.tolerance,
        use_pinocchio,
    };
    let results: Vec<batch::FileResult> = files
        .iter()
        .map(|file| {
            let relative = file.strip_prefix(dir).unwrap_or(file).display().to_string();
            batch::check_file(file, &relative, &options)
        })
        .collect();
    print!("{}", batch::format_summary(&results, args.tolerance));
    if !use_pinocchio && !args.no_pinocchio {
        println!("(Pinocchio not installed: `python/setup.sh --test` adds it as a reference)");
    }
    if let Some(out) = &args.json {
        let text = serde_json::to_string_pretty(&results)
            .map_err(|e| Error::Usage(format!("cannot encode the report as JSON: {e}")))?;
        crate::output::write_file(out, (text + "\n").as_bytes())?;
    }
    if let Some(out) = &args.junit {
        crate::output::write_file(out, batch::junit_xml(&results, args.tolerance).as_bytes())?;
    }
    let failed: Vec<&str> = results
        .iter()
        .filter(|r| r.verdict == Verdict::Fail)
        .map(|r| r.file.as_str())
        .collect();
    if !failed.is_empty() {
        return Err(Error::CheckFailed(format!(
            "crosscheck failed on {} of {} files: {}",
            failed.len(),
            results.len(),
            failed.join(", ")
        )));
    }
    // As a CI gate, a directory where no file could be checked has shown nothing.
    if results.iter().all(|r| r.verdict == Verdict::Skipped) {
        return Err(Error::CheckFailed(format!(
            "crosscheck checked none of the {} files below {}: no reference loads any of them",
            results.len(),
            dir.display()
        )));
    }
    Ok(())
}

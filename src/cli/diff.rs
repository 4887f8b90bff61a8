//! `millsim diff A.mcap B.mcap`: two run logs compared step by step ([`crate::log::diff`]), a
//! CI gate for trajectories across MuJoCo versions, bridges or code changes.

use crate::log::diff::{diff_logs, select_fields, LogDiff, DEFAULT_TOLERANCE};
use crate::Error;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
#[command(
    about = "Compare two run logs step by step; exit 1 when a field deviates beyond the tolerance",
    long_about = "Compares two MCAP run logs (`millsim run`, `millsim compare`) step by step: \
        every field of the /step messages (joints.position, control.torque, \
        cutting.wrench_base.force, tool.actual.orientation, time, ...). A field's deviation at \
        a step is max |a - b| over its components, relative to the largest magnitude the field \
        has reached so far in either log. Prints each field's largest deviation and the first \
        step that exceeds the tolerance; exits 0 when every field stays within it, 1 otherwise. \
        Logs of different scenarios (their attached scenario.toml), robots or step counts are \
        refused. Both logs are streamed, not read whole (docs/twin_and_diff.md)."
)]
pub struct Args {
    /// The reference log
    #[arg(value_name = "A.mcap")]
    a: PathBuf,
    /// The log compared with it
    #[arg(value_name = "B.mcap")]
    b: PathBuf,
    /// Relative tolerance of every field
    #[arg(long, default_value_t = DEFAULT_TOLERANCE, value_name = "REL", allow_hyphen_values = true)]
    tolerance: f64,
    /// Only these fields: comma-separated names, `*` matching any characters
    /// (e.g. `joints.*,control.torque`)
    #[arg(long, value_name = "PATTERN", value_delimiter = ',')]
    fields: Vec<String>,
    /// Also write the comparison as JSON
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Error> {
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        return Err(Error::Usage(format!(
            "--tolerance {} must be a finite number >= 0 (for example 1e-9)",
            args.tolerance
        )));
    }
    let selected = select_fields(&args.fields).map_err(Error::Usage)?;
    let _outputs = crate::output::OutputDirs::for_files(&[(args.json.as_deref(), "--json")])?;
    let diff = diff_logs(&args.a, &args.b, &selected, args.tolerance)?;
    print_diff(&diff);
    if let Some(out) = &args.json {
        let text = serde_json::to_string_pretty(&diff)
            .map_err(|e| Error::Usage(format!("cannot encode the comparison as JSON: {e}")))?;
        crate::output::write_file(out, (text + "\n").as_bytes())?;
    }
    if diff.pass {
        return Ok(());
    }
    let exceeding: Vec<String> = diff
        .exceeding()
        .map(|f| {
            format!(
                "{} (from step {})",
                f.field,
                f.first_exceeding_step.unwrap_or_default()
            )
        })
        .collect();
    Err(Error::CheckFailed(format!(
        "the logs differ beyond the relative tolerance {:e} in {} of {} fields: {}",
        diff.tolerance,
        exceeding.len(),
        diff.fields.len(),
        exceeding.join(", ")
    )))
}

fn print_diff(d: &LogDiff) {
    println!(
        "A: {} ({})\nB: {} ({})\nscenario '{}', {} steps, relative tolerance {:e}",
        d.a.display(),
        d.controllers[0],
        d.b.display(),
        d.controllers[1],
        d.scenario,
        d.steps,
        d.tolerance
    );
    let width = d
        .fields
        .iter()
        .map(|f| f.field.len())
        .max()
        .unwrap_or(5)
        .max(5);
    println!(
        "{:<width$} {:>11} {:>11} {:>8} {:>11} {:>10}",
        "field", "max |a-b|", "max rel", "at step", "scale", "exceeds at"
    );
    for f in &d.fields {
        println!(
            "{:<width$} {:>11.3e} {:>11.3e} {:>8} {:>11.3e} {:>10}",
            f.field,
            f.max_abs,
            f.max_rel,
            f.max_rel_step,
            f.scale,
            f.first_exceeding_step
                .map_or_else(|| "-".to_string(), |s| s.to_string())
        );
    }
    for f in &d.fields {
        if let Some(shape) = &f.shape_mismatch {
            println!("{}: {shape}", f.field);
        }
    }
    let n = d.exceeding().count();
    if n == 0 {
        println!("within tolerance: all {} fields", d.fields.len());
    } else {
        println!("{n} of {} fields exceed the tolerance", d.fields.len());
    }
}

//! `millsim check --baseline FILE`: the regression gate. Reruns the scenario stored in a
//! metrics file and fails, naming the metric, when one drifts beyond the tolerance.

use crate::metrics::RunMetrics;
use crate::run::{interrupt_flag, run_controller, MetricsFile};
use crate::Error;
use std::path::PathBuf;

/// Default relative drift allowed. The same build on the same MuJoCo reproduces a run bit for
/// bit (drift 0); another CPU or libm may round the cutting model's sin/cos differently in
/// the last place, which a few thousand closed-loop steps do not amplify beyond ~1e-10. Any
/// real change (model, gains, coefficients, step) moves the metrics by 1e-3 or more.
pub const DEFAULT_DRIFT: f64 = 1e-6;

/// The self-check of IDPD-HC's reconstruction must stay at rounding level in every run.
pub const RECONSTRUCTION_LIMIT: f64 = 1e-8;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A metrics.json written by `millsim run` or `millsim compare`
    #[arg(long, value_name = "FILE")]
    baseline: PathBuf,
    /// Relative drift allowed per metric
    #[arg(long, default_value_t = DEFAULT_DRIFT, value_name = "REL", allow_hyphen_values = true)]
    tolerance: f64,
    /// Directory the stored scenario's model path is relative to [default: models/]
    #[arg(long, value_name = "DIR")]
    model_dir: Option<PathBuf>,
    /// Set a key of the stored scenario before the rerun, repeatable (`--set
    /// sensing.mode=encoder`): how far the metrics move under a change, against the baseline
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<crate::scenario::overrides::Setting>,
    /// Output directory of the rerun [default: a temporary directory]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// One compared figure.
struct Drift {
    metric: String,
    baseline: f64,
    now: f64,
    rel: f64,
    pass: bool,
}

fn compare_value(metric: String, baseline: f64, now: f64, tolerance: f64) -> Drift {
    // Floor 1e-12 of the metric's unit: metrics that are exactly zero stay comparable.
    let rel = (now - baseline).abs() / baseline.abs().max(1e-12);
    Drift {
        pass: rel <= tolerance,
        metric,
        baseline,
        now,
        rel,
    }
}

fn drifts(name: &str, base: &RunMetrics, now: &RunMetrics, tolerance: f64) -> Vec<Drift> {
    let mut out = Vec::new();
    let arrays: [(&str, &Vec<f64>, &Vec<f64>); 4] = [
        ("rms_error_rad", &base.rms_error_rad, &now.rms_error_rad),
        ("max_error_rad", &base.max_error_rad, &now.max_error_rad),
        (
            "rms_error_overall_rad",
            &base.rms_error_overall_rad,
            &now.rms_error_overall_rad,
        ),
        (
            "max_error_overall_rad",
            &base.max_error_overall_rad,
            &now.max_error_overall_rad,
        ),
    ];
    for (key, a, b) in arrays {
        if a.len() != b.len() {
            // Another robot, or a damaged baseline: entries would be compared with nothing.
            out.push(Drift {
                metric: format!("{name}.{key} (entries)"),
                baseline: a.len() as f64,
                now: b.len() as f64,
                rel: f64::INFINITY,
                pass: false,
            });
        }
        for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
            out.push(compare_value(
                format!("{name}.{key}[{i}]"),
                *x,
                *y,
                tolerance,
            ));
        }
    }
    let scalars = [
        (
            "tool_position_rms_mm",
            base.tool_position_rms_mm,
            now.tool_position_rms_mm,
        ),
        (
            "tool_position_max_mm",
            base.tool_position_max_mm,
            now.tool_position_max_mm,
        ),
        (
            "tool_orientation_rms_mrad",
            base.tool_orientation_rms_mrad,
            now.tool_orientation_rms_mrad,
        ),
        (
            "tool_orientation_max_mrad",
            base.tool_orientation_max_mrad,
            now.tool_orientation_max_mrad,
        ),
        (
            "wrench_force_error_rms_n",
            base.wrench_force_error_rms_n,
            now.wrench_force_error_rms_n,
        ),
        (
            "wrench_moment_error_rms_nm",
            base.wrench_moment_error_rms_nm,
            now.wrench_moment_error_rms_nm,
        ),
        ("steps", base.steps as f64, now.steps as f64),
    ];
    for (key, x, y) in scalars {
        out.push(compare_value(format!("{name}.{key}"), x, y, tolerance));
    }
    if let Some(r) = now.reconstruction_rel_error_max {
        out.push(Drift {
            metric: format!("{name}.reconstruction_rel_error_max (limit {RECONSTRUCTION_LIMIT:e})"),
            baseline: base.reconstruction_rel_error_max.unwrap_or(f64::NAN),
            now: r,
            rel: r,
            pass: r <= RECONSTRUCTION_LIMIT,
        });
    }
    out
}

pub fn run(args: Args) -> Result<(), Error> {
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        return Err(Error::Usage(format!(
            "--tolerance {} must be zero or a positive number",
            args.tolerance
        )));
    }
    let text = std::fs::read_to_string(&args.baseline).map_err(|e| {
        Error::io(
            format!("cannot read the baseline {}", args.baseline.display()),
            e,
        )
    })?;
    let mut baseline: MetricsFile = serde_json::from_str(&text).map_err(|e| {
        Error::Input(format!(
            "{} is not a millsim metrics file: {e}",
            args.baseline.display()
        ))
    })?;
    baseline.scenario.base_dir = args
        .model_dir
        .clone()
        .unwrap_or_else(crate::resources::models_dir);
    baseline
        .scenario
        .validate(&args.baseline.display().to_string())?;
    let scenario = crate::scenario::overrides::apply(
        &baseline.scenario,
        &args.set,
        &args.baseline.display().to_string(),
    )?;
    if baseline.runs.is_empty() {
        return Err(Error::Input(format!(
            "{}: the baseline holds no run (\"runs\" is empty): nothing to compare; give the \
             metrics.json of a run or compare that completed",
            args.baseline.display()
        )));
    }
    crate::run::install_interrupt_handler();
    // The rerun's files, in a directory of its own removed however the command ends
    // (unless --out keeps them).
    let (scratch, scratch_dir) = match &args.out {
        Some(out) => (out.clone(), None),
        None => {
            let dir = crate::crosscheck::api::ScratchDir::for_command("check")?;
            (dir.path().to_path_buf(), Some(dir))
        }
    };
    let prepared = crate::run::prepare_scenario(scenario, scratch)?;
    let mut all = Vec::new();
    for (name, base) in &baseline.runs {
        let now = run_controller(&prepared, name, interrupt_flag())?;
        if now.metrics.outcome == "interrupted" {
            return Err(Error::Interrupted(format!(
                "check interrupted during the rerun of '{name}': nothing was compared"
            )));
        }
        if now.metrics.outcome != base.outcome {
            return Err(Error::CheckFailed(format!(
                "run '{name}' ended '{}', the baseline '{}'",
                now.metrics.outcome, base.outcome
            )));
        }
        all.extend(drifts(name, base, &now.metrics, args.tolerance));
    }
    drop(prepared);
    drop(scratch_dir);
    println!(
        "{:<58} {:>14} {:>14} {:>10}  result",
        "metric", "baseline", "now", "drift"
    );
    for d in &all {
        println!(
            "{:<58} {:>14.6e} {:>14.6e} {:>10.2e}  {}",
            d.metric,
            d.baseline,
            d.now,
            d.rel,
            if d.pass { "pass" } else { "FAIL" }
        );
    }
    let failed: Vec<&str> = all
        .iter()
        .filter(|d| !d.pass)
        .map(|d| d.metric.as_str())
        .collect();
    if failed.is_empty() {
        println!(
            "PASS: {} metrics within {:e} of {}",
            all.len(),
            args.tolerance,
            args.baseline.display()
        );
        Ok(())
    } else {
        Err(Error::CheckFailed(format!(
            "{} metric(s) drifted beyond {:e}: {}",
            failed.len(),
            args.tolerance,
            failed.join(", ")
        )))
    }
}

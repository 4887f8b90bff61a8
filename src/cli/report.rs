//! `millsim report LOG.mcap...`: the metrics table and the Fig. 7 plot recomputed from run
//! logs alone. On the two logs `compare` writes it prints the very table `compare` printed.

use super::run::{print_comparison, print_run};
use crate::log::read_log;
use crate::metrics::RunMetrics;
use crate::output::OutputDirs;
use crate::run::draw_fig7;
use crate::Error;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// MCAP logs written by `millsim run` or `millsim compare`
    #[arg(required = true, value_name = "LOG.mcap")]
    logs: Vec<PathBuf>,
    /// The Fig. 7 plot (PNG or SVG) [default: fig7_joint_errors.png beside the first log]
    #[arg(long, value_name = "FILE", conflicts_with = "no_plot")]
    plot: Option<PathBuf>,
    /// Draw no plot
    #[arg(long)]
    no_plot: bool,
    /// Also write the metrics as JSON: {"runs": {controller: metrics}} (as in metrics.json)
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Error> {
    let plot = (!args.no_plot).then(|| {
        args.plot.clone().unwrap_or_else(|| {
            args.logs[0]
                .parent()
                .unwrap_or(std::path::Path::new("."))
                .join("fig7_joint_errors.png")
        })
    });
    // Its files land in a run's directory (beside the logs by default): not while another
    // command writes there.
    let mut outputs = OutputDirs::default();
    if let Some(json) = &args.json {
        outputs.claim_parent_of(json, "--json")?;
    }
    if let Some(plot) = &plot {
        outputs.claim_parent_of(plot, "--plot")?;
    }
    let mut logs = Vec::new();
    let mut metrics: Vec<RunMetrics> = Vec::new();
    for path in &args.logs {
        let log = read_log(path)?;
        let status = log.outcome()?;
        if status.outcome != "completed" {
            eprintln!(
                "note: {} records a run that ended '{}' after {} of {} steps: {}",
                path.display(),
                status.outcome,
                status.steps,
                status.planned_steps,
                status.detail
            );
        }
        metrics.push(log.metrics()?);
        logs.push(log);
    }
    match metrics.as_slice() {
        [single] => print_run(single),
        all => print_comparison(&logs[0].scenario()?, &all.iter().collect::<Vec<_>>()),
    }
    if let Some(json) = &args.json {
        let runs: BTreeMap<&str, &RunMetrics> =
            metrics.iter().map(|m| (m.controller.as_str(), m)).collect();
        let text = serde_json::to_string_pretty(&serde_json::json!({ "runs": runs }))
            .map_err(|e| Error::Usage(format!("cannot encode the metrics: {e}")))?;
        crate::output::write_file(json, (text + "\n").as_bytes())?;
        println!("wrote {}", json.display());
    }
    if let Some(plot) = &plot {
        draw_fig7(&logs, plot)?;
        println!("wrote {}", plot.display());
    }
    Ok(())
}

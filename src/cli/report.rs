//! `millsim report LOG.mcap...`: the metrics table and the Fig. 7 plot recomputed from run
//! logs alone. On the two logs `compare` writes it prints the very table `compare` printed.
//! Each log is read in one streaming pass ([`crate::log::digest`]); an unfinished log (a
//! killed run) gives the metrics of its complete chunks, with a note saying what is missing.

use super::run::{print_comparison, print_run};
use crate::log::digest::UNFINISHED;
use crate::log::{digest_log, LogDigest};
use crate::metrics::RunMetrics;
use crate::output::OutputDirs;
use crate::run::{draw_fig7, PLOT_POINTS};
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
    /// Print `vmhwm_kib <peak RSS>` at the end (for `bench` and the memory test: a child's
    /// `ru_maxrss` counts its parent's peak, since `exec` records the replaced memory's)
    #[arg(long, hide = true)]
    print_peak_rss: bool,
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
    for path in &args.logs {
        // One streaming pass per log: memory does not grow with its length.
        let log = digest_log(path, PLOT_POINTS)?;
        if let (Some(why), 0) = (log.info.unfinished(), log.info.steps) {
            return Err(Error::Input(format!(
                "{}: an unfinished log without one complete chunk of steps ({why}): nothing \
                 to report",
                path.display()
            )));
        }
        describe(&log);
        logs.push(log);
    }
    check_one_comparison(&logs)?;
    let metrics: Vec<&RunMetrics> = logs.iter().map(|l| &l.metrics).collect();
    match metrics.as_slice() {
        [single] => print_run(single),
        all => print_comparison(&logs[0].info.scenario()?, all),
    }
    if let Some(json) = &args.json {
        let runs: BTreeMap<&str, &RunMetrics> = metrics
            .iter()
            .map(|m| (m.controller.as_str(), *m))
            .collect();
        let text = serde_json::to_string_pretty(&serde_json::json!({ "runs": runs }))
            .map_err(|e| Error::Input(format!("cannot encode the metrics: {e}")))?;
        crate::output::write_file(json, (text + "\n").as_bytes())?;
        println!("wrote {}", json.display());
    }
    if let Some(plot) = &plot {
        draw_fig7(&logs, plot)?;
        println!("wrote {}", plot.display());
    }
    if args.print_peak_rss {
        println!("vmhwm_kib {}", crate::bench::peak_rss_kib()?);
    }
    Ok(())
}

/// Several logs make one comparison (one table, one JSON map by controller): of one scenario,
/// one log per controller. Two runs of one controller would keep only the second; logs of
/// different scenarios would print under the first one's header.
fn check_one_comparison(logs: &[LogDigest]) -> Result<(), Error> {
    let Some((first, rest)) = logs.split_first() else {
        return Ok(());
    };
    let scenario = first.info.scenario()?;
    for (i, log) in rest.iter().enumerate() {
        let path = log.info.path.display();
        if let Some(twin) = logs[..=i]
            .iter()
            .find(|other| other.metrics.controller == log.metrics.controller)
        {
            return Err(Error::Usage(format!(
                "{} and {path} are both runs of '{}': a report of several logs compares the \
                 controllers of one scenario, one log each; report them one at a time, or \
                 compare the two step by step with `millsim diff`",
                twin.info.path.display(),
                log.metrics.controller
            )));
        }
        if log.info.scenario()? != scenario {
            return Err(Error::Usage(format!(
                "{} and {path} ran different scenarios (their attached scenario.toml differ): \
                 a report of several logs compares the controllers of one scenario; report \
                 them one at a time",
                first.info.path.display()
            )));
        }
    }
    Ok(())
}

/// Notes on stderr for what the metrics are not: of a run that did not complete, of an
/// unfinished log (what was recovered and from when data is missing), of decimated steps.
fn describe(log: &LogDigest) {
    let info = &log.info;
    let path = info.path.display();
    let m = &log.metrics;
    if m.steps > 0 && m.rms_error_rad.iter().all(|v| v.is_nan()) {
        eprintln!(
            "note: {path}: none of its {} logged steps lies after the transient ({} s): the \
             metrics after it are empty (NaN here, null in JSON); log more often (--log-every) \
             or run longer",
            m.steps, m.transient_s
        );
    }
    if let Some(why) = info.unfinished() {
        // Messages on /step the run would have written (one in `log_every` plant steps).
        let planned = match (info.planned_steps(), info.log_every()) {
            (Ok(n), Ok(every)) => n.div_ceil(every as usize).to_string(),
            _ => "?".to_string(),
        };
        let (recovered, missing) = match info.last_step {
            Some((step, time)) => {
                let dt: f64 = info.meta_parse("plant_dt_s").unwrap_or(f64::NAN);
                let every = info.log_every().unwrap_or(1);
                (
                    format!("steps 0 to {step} (t = 0 to {time:.6} s)"),
                    format!(
                        "the data from step {} (t = {:.6} s) on is missing",
                        step + every,
                        time + every as f64 * dt
                    ),
                )
            }
            None => ("no step".into(), "every step is missing".into()),
        };
        eprintln!(
            "note: {path} is an unfinished log: {why}. Recovered {} of {planned} planned /step \
             messages from its complete chunks: {recovered}; {missing}. The metrics below are \
             of the recovered steps (outcome '{UNFINISHED}').",
            info.steps
        );
    } else if let Ok(status) = info.outcome() {
        if status.outcome != "completed" {
            eprintln!(
                "note: {path} records a run that ended '{}' after {} of {} steps: {}",
                status.outcome, status.steps, status.planned_steps, status.detail
            );
        }
    }
    if let Ok(every) = info.log_every() {
        if every > 1 {
            eprintln!(
                "note: {path} logs every {every}th step (--log-every {every}): the metrics \
                 below are of those {} steps, not of every step of the run (they equal, bit \
                 for bit, the run's metrics over the same steps)",
                info.steps
            );
        }
    }
}

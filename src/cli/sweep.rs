//! `millsim sweep SPEC.toml`: a thin layer over [`crate::sweep::run_sweep`]; and the hidden
//! `millsim sweep-worker`, the local engine's worker process.

use crate::sweep::{run_sweep, Engine, SweepRequest};
use crate::Error;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The sweep file: base scenario, controllers, [grid] or [random], repeats (docs/sweep.md)
    #[arg(value_name = "SPEC.toml")]
    spec: PathBuf,
    /// Worker processes (local) or Ray CPUs for a local Ray [default: the machine's cores]
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Where the runs go: local worker processes, or Ray tasks calling the Python package
    #[arg(long, default_value = "local", value_parser = ["local", "ray"])]
    engine: String,
    /// A running Ray cluster to join (ray), e.g. 10.0.0.5:6379 or "auto"; without it a local
    /// Ray starts
    #[arg(long, value_name = "ADDR")]
    address: Option<String>,
    /// Output directory [default: logs/sweep/<name>]; a rerun there skips finished points
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write each run's MCAP log into DIR/points/<id>/
    #[arg(long)]
    log: bool,
}

pub fn run(args: Args) -> Result<(), Error> {
    let jobs = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    if jobs == 0 {
        return Err(Error::Usage(
            "--jobs 0: a sweep needs at least one worker".into(),
        ));
    }
    if args.address.as_deref().is_some_and(|a| a.trim().is_empty()) {
        return Err(Error::Usage(
            "--address is empty: give the Ray cluster's HOST:PORT (or leave --address out to \
             start a local Ray)"
                .into(),
        ));
    }
    if args.address.is_some() && args.engine != "ray" {
        return Err(Error::Usage(
            "--address joins a Ray cluster: it needs --engine ray".into(),
        ));
    }
    let engine = match args.engine.as_str() {
        "ray" => Engine::Ray {
            address: args.address.clone(),
            jobs,
        },
        _ => Engine::Local { jobs },
    };
    let report = run_sweep(&SweepRequest {
        spec: args.spec.clone(),
        engine,
        out: args.out.clone(),
        log: args.log,
        progress: true,
    })?;
    // An interrupted sweep leaves points it never started (or stopped mid-run): counted, so
    // the figures add up (the runs not completed are among those computed or finished).
    let not_started = report
        .total
        .saturating_sub(report.computed + report.skipped);
    let not_started = if not_started > 0 {
        format!(", {not_started} not started")
    } else {
        String::new()
    };
    println!(
        "sweep {}: {} runs, {} computed now, {} finished before, {} not completed{not_started}; {:.1} s",
        args.spec.display(),
        report.total,
        report.computed,
        report.skipped,
        report.failed,
        report.wall_s
    );
    let t = report.timing;
    if t.task_s > 0.0 {
        // What a worker's time went to: the closed loop (physics and control) against the
        // rest of each task (the scenario, the path or its reuse, the plant, the outputs).
        println!(
            "workers: {:.0}% of their task time in the closed loop ({:.2} s of {:.2} s)",
            100.0 * t.loop_s / t.task_s,
            t.loop_s,
            t.task_s
        );
    }
    println!("wrote {}", report.csv.display());
    if let Some(parquet) = &report.parquet {
        println!("wrote {}", parquet.display());
    }
    if let Some(plot) = &report.plot {
        println!("wrote {}", plot.display());
    }
    if report.interrupted {
        return Err(Error::Interrupted(format!(
            "interrupted: {} of {} runs finished; {} holds them; run the same command again to compute the rest",
            report.total - (report.total - report.skipped - report.computed),
            report.total,
            report.csv.display()
        )));
    }
    Ok(())
}

/// The local engine's worker: tasks on stdin, results on stdout (`crate::sweep::serve`).
pub fn worker() -> Result<(), Error> {
    // A worker outlives a parent killed outright (SIGKILL, a crash) only to keep a point's
    // directory locked against the rerun: the kernel ends it with its parent.
    // SAFETY: prctl(PR_SET_PDEATHSIG) takes a signal number and changes nothing else.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
    }
    crate::run::single_threaded_blas();
    crate::run::install_interrupt_handler();
    let stdin = std::io::stdin();
    crate::sweep::serve(stdin.lock(), std::io::stdout().lock())
}

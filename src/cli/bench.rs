//! `millsim bench`: what one lockstep step costs, measured in one run against MuJoCo's bare
//! `mj_step` and a plain-Python IDPD loop on the same MJCF, with the per-call cost of our
//! dynamics and the peak memory of a short and a ten times longer run.
//!
//! Rows (µs per plant step, the median of `--repeats` timed runs of `--steps` steps; each
//! lockstep run also over a bare (a) run just before it, those ratios' median printed):
//! - (a) `mj_step` alone through the C entry point, in one loop, zero ctrl: the floor; with
//!   the profiling timer off (as the direct bridge runs) and on (as `import mujoco` leaves it);
//! - (b) the lockstep loop (`lockstep::run`) with IDPD-HC, the cutting model on the plant,
//!   the load reconstruction and the MCAP log (`crate::log`) at its default settings
//!   (chunks uncompressed), per bridge;
//! - (b') the same with the log's chunks lz4-compressed (what lz4 costs);
//! - (c) the same without the log;
//! - (e) the realistic loop: encoder sensing (2^20 counts, gear 100), q' through the
//!   low-pass filter, `idpd-dob`, the default log; its target is at most 1.1 times (b);
//! - (d) `python/bench_python_idpd.py`: PD plus inverse dynamics with MuJoCo's `mj_fullM`
//!   and `qfrc_bias` in a Python loop (no cutting, no reconstruction, no log);
//! - (g), (h): controllers of one's own, in Python and in C, against the built-in
//!   (`bench_controllers`).

use super::bench_rows::{
    bare_run, load_plant, lockstep_run, prepare, start_state, timer_as_python_leaves_it, RowTiming,
};
use crate::bench::{self, KernelTiming, PythonIdpd, Timings};
use crate::cutting::CuttingModel;
use crate::log::LogCompression;
use crate::plant::{self, Bridge, MujocoPlant};
use crate::run::{prepare_scenario, Prepared};
use crate::scenario::Scenario;
use crate::Error;
use std::path::{Path, PathBuf};

/// The controller of the lockstep rows.
const CONTROLLER: &str = "idpd-hc";
/// Steps of the warm-up run before each timed series.
const WARM_UP_STEPS: usize = 2000;
/// The printed prefix of `--rss-probe`'s answer.
const RSS_PREFIX: &str = "vmhwm_kib";

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario file [default: the paper's, models/paper_scenario.toml]
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Plant steps per timed run (the path is planned for this many steps)
    #[arg(long, value_name = "N", default_value_t = 20_000)]
    steps: usize,
    /// Timed runs per row; the median is printed
    #[arg(long, value_name = "R", default_value_t = 5)]
    repeats: usize,
    /// Calls per batch of the per-call table (5 batches after a warm-up, the median printed)
    #[arg(long, value_name = "N", default_value_t = bench::CALLS_PER_BATCH)]
    calls: usize,
    /// Steps of the short memory run, in a child process (the long one has ten times as
    /// many); 0 skips the memory rows
    #[arg(long, value_name = "N", default_value_t = 5_000)]
    memory_steps: usize,
    /// Working folder (emitted MJCF, MCAP logs) [default: a new folder in the temp dir,
    /// removed at the end]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Print only the per-call table (for profiling our dynamics)
    #[arg(long)]
    kernels_only: bool,
    /// Print only the controller rows (g, g1, g2, h0, h1: a controller in Python and in C
    /// against the built-in)
    #[arg(long)]
    controllers_only: bool,
    /// Exit 1 when a target is missed (plain `bench` reports the figures and exits 0)
    #[arg(long)]
    check: bool,
    /// Run the lockstep once (direct bridge, everything on) for --steps steps and print the
    /// peak RSS: the child process of the memory rows
    #[arg(long, hide = true)]
    rss_probe: bool,
}

/// The timed rows, in the order printed.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Row {
    Bare {
        timer: bool,
    },
    Lockstep {
        bridge: Bridge,
        log: Option<LogCompression>,
    },
    /// (e): encoder, low-pass, IDPD-DOB, the default log, direct bridge.
    Realistic,
    /// (f): as (b), on a URDF arm through MuJoCo's URDF import (the project's demo xacro).
    UrdfArm,
}

/// The arm of row (f): the 6R demo of tests/fixtures, expanded by xacro.
const URDF_ARM_XACRO: &str = concat!(
    env!("MILLSIM_SOURCE_DIR"),
    "/tests/fixtures/xacro/demo_arm_description/urdf/demo_arm.urdf.xacro"
);

/// The scenario of row (f): the bench's, with the demo arm as `[robot]`.
fn urdf_arm_scenario(scenario: &Scenario) -> Scenario {
    let mut scenario = scenario.clone();
    let packages = Path::new(URDF_ARM_XACRO)
        .ancestors()
        .nth(3)
        .map(Path::to_path_buf)
        .unwrap_or_default();
    scenario.robot = Some(crate::scenario::RobotSection {
        file: PathBuf::from(URDF_ARM_XACRO),
        tool_link: Some("tool0".into()),
        tool_tip_mm: None,
        tool_rpy_deg: None,
        package_path: Some(vec![packages]),
        xacro_args: None,
    });
    scenario
}

/// The controller of the realistic row (e).
const REALISTIC_CONTROLLER: &str = "idpd-dob";

/// The sensing of the realistic row (e): a motor-side encoder and a filtered velocity.
fn realistic_sensing() -> crate::sensing::SensingSection {
    crate::sensing::SensingSection {
        mode: crate::sensing::SensingMode::Encoder,
        counts_per_rev: Some(crate::scenario::PerJoint::One(1_048_576.0)),
        gear_ratio: Some(crate::scenario::PerJoint::One(100.0)),
        velocity_estimate: Some(crate::sensing::EstimatorKind::Lowpass),
        lowpass_cutoff_hz: Some(3000.0),
        ..Default::default()
    }
}

/// The compression of the (b) rows: the default ([`LogCompression::None`]).
const DEFAULT_LOG: LogCompression = LogCompression::None;

/// (a): the floor every ratio is taken against.
const BARE: Row = Row::Bare { timer: false };

const ROWS: [Row; 9] = [
    BARE,
    Row::Bare { timer: true },
    Row::Lockstep {
        bridge: Bridge::Direct,
        log: Some(DEFAULT_LOG),
    },
    Row::Lockstep {
        bridge: Bridge::Python,
        log: Some(DEFAULT_LOG),
    },
    Row::Lockstep {
        bridge: Bridge::Direct,
        log: Some(LogCompression::Lz4),
    },
    Row::Lockstep {
        bridge: Bridge::Direct,
        log: None,
    },
    Row::Lockstep {
        bridge: Bridge::Python,
        log: None,
    },
    Row::Realistic,
    Row::UrdfArm,
];

impl Row {
    fn label(self) -> String {
        match self {
            Row::Bare { timer } => format!(
                "(a{}) mj_step alone, C entry point, zero ctrl, timer {}",
                if timer { "'" } else { " " },
                if timer { "on" } else { "off" }
            ),
            Row::Lockstep {
                bridge,
                log: Some(LogCompression::Lz4),
            } => format!("(b') lockstep, {bridge} bridge: the same, log chunks lz4-compressed"),
            Row::Lockstep {
                bridge,
                log: Some(_),
            } => format!(
                "(b)  lockstep, {bridge} bridge: IDPD-HC + cutting + HC + MCAP log (default)"
            ),
            Row::Lockstep { bridge, log: None } => {
                format!("(c)  lockstep, {bridge} bridge: the same, no log")
            }
            Row::Realistic => {
                "(e)  lockstep, direct bridge: encoder, low-pass, IDPD-DOB, log (default)".into()
            }
            Row::UrdfArm => {
                "(f)  lockstep, direct bridge: as (b), a URDF arm (demo xacro, MuJoCo's import)"
                    .into()
            }
        }
    }
}

/// The plants of the timed rows: one for `mj_step` alone, one per bridge.
struct Plants {
    bare: MujocoPlant,
    direct: MujocoPlant,
    python: MujocoPlant,
    q0: Vec<f64>,
    /// The scenario with the realistic sensing of row (e).
    realistic: Prepared,
    /// Row (f): the URDF arm's scenario and its plant.
    urdf: Prepared,
    urdf_plant: MujocoPlant,
}

impl Plants {
    fn run(
        &mut self,
        prepared: &Prepared,
        row: Row,
        steps: usize,
        log: &Path,
    ) -> Result<RowTiming, Error> {
        match row {
            Row::Bare { timer } => bare_run(&mut self.bare, &self.q0, steps, timer),
            Row::Lockstep {
                bridge,
                log: compression,
            } => {
                let plant = match bridge {
                    Bridge::Direct => &mut self.direct,
                    Bridge::Python => &mut self.python,
                };
                timer_as_python_leaves_it(bridge)?;
                let result = lockstep_run(
                    prepared,
                    plant,
                    CONTROLLER,
                    None,
                    steps,
                    compression.map(|c| (log, c)),
                );
                if compression.is_some() {
                    let _ = std::fs::remove_file(log);
                }
                result
            }
            Row::UrdfArm => {
                timer_as_python_leaves_it(Bridge::Direct)?;
                let result = lockstep_run(
                    &self.urdf,
                    &mut self.urdf_plant,
                    CONTROLLER,
                    None,
                    steps,
                    Some((log, DEFAULT_LOG)),
                );
                let _ = std::fs::remove_file(log);
                result
            }
            Row::Realistic => {
                timer_as_python_leaves_it(Bridge::Direct)?;
                let result = lockstep_run(
                    &self.realistic,
                    &mut self.direct,
                    REALISTIC_CONTROLLER,
                    None,
                    steps,
                    Some((log, DEFAULT_LOG)),
                );
                let _ = std::fs::remove_file(log);
                result
            }
        }
    }
}

/// The child of the memory rows: one full run, then `vmhwm_kib <peak RSS>`.
fn rss_probe(prepared: &Prepared, steps: usize) -> Result<(), Error> {
    let mut plant = load_plant(prepared, Bridge::Direct)?;
    let log = prepared.out.join("rss-probe.mcap");
    lockstep_run(
        prepared,
        &mut plant,
        CONTROLLER,
        None,
        steps,
        Some((&log, LogCompression::default())),
    )?;
    // The log stays for the parent to time `report` on (see `report_peak_rss`).
    println!("{RSS_PREFIX} {}", bench::peak_rss_kib()?);
    Ok(())
}

/// Peak RSS, KiB, of `millsim report --no-plot` on the log the memory probe of `steps`
/// steps left (removed after).
fn report_peak_rss(steps: usize, out: &Path) -> Result<u64, Error> {
    let (exe, leading) = crate::resources::millsim_command()
        .map_err(|e| Error::io("cannot find the millsim executable", e))?;
    let log = out.join(format!("rss-{steps}")).join("rss-probe.mcap");
    let output = std::process::Command::new(&exe)
        .args(&leading)
        .args(["report", "--no-plot", "--print-peak-rss"])
        .arg(&log)
        .output()
        .map_err(|e| Error::io(format!("cannot run {}", exe.display()), e))?;
    let _ = std::fs::remove_file(&log);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let kib = stdout.lines().find_map(|line| {
        line.strip_prefix(RSS_PREFIX)
            .and_then(|v| v.trim().parse::<u64>().ok())
    });
    let Some(kib) = kib.filter(|_| output.status.success()) else {
        return Err(Error::CheckFailed(format!(
            "`millsim report --no-plot {}` failed ({}): {}",
            log.display(),
            output.status,
            String::from_utf8_lossy(&output.stderr)
        )));
    };
    Ok(kib)
}

/// Runs `millsim bench --rss-probe --steps <steps>` and returns its peak RSS, KiB.
fn child_peak_rss(args: &Args, steps: usize, out: &Path) -> Result<u64, Error> {
    let (exe, leading) = crate::resources::millsim_command()
        .map_err(|e| Error::io("cannot find the millsim executable", e))?;
    let dir = out.join(format!("rss-{steps}"));
    let mut command = std::process::Command::new(&exe);
    command
        .args(&leading)
        .args([
            "bench",
            "--rss-probe",
            "--steps",
            &steps.to_string(),
            "--out",
        ])
        .arg(&dir);
    if let Some(scenario) = &args.scenario {
        command.arg("--scenario").arg(scenario);
    }
    let output = command
        .output()
        .map_err(|e| Error::io(format!("cannot run {}", exe.display()), e))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    let value = stdout.lines().find_map(|line| {
        line.strip_prefix(RSS_PREFIX)
            .and_then(|v| v.trim().parse::<u64>().ok())
    });
    match value {
        Some(kib) if output.status.success() => Ok(kib),
        _ => Err(Error::CheckFailed(format!(
            "the memory probe of {steps} steps failed ({}): {stdout}{}",
            output.status,
            String::from_utf8_lossy(&output.stderr)
        ))),
    }
}

pub fn run(args: Args) -> Result<(), Error> {
    let (out, remove_out) = match &args.out {
        Some(dir) => (dir.clone(), false),
        None => (
            std::env::temp_dir().join(format!("millsim-bench-{}", std::process::id())),
            true,
        ),
    };
    let result = bench(&args, &out);
    if remove_out {
        let _ = std::fs::remove_dir_all(&out);
    }
    result
}

fn bench(args: &Args, out: &Path) -> Result<(), Error> {
    let steps = args.steps;
    let prepared = prepare(args.scenario.as_deref(), steps, out)?;
    if args.rss_probe {
        return rss_probe(&prepared, steps);
    }
    let s = &prepared.scenario;
    let repeats = args.repeats.max(1);
    let progress = |what: &str| eprintln!("bench: {what}");
    let gains = s.gains();
    let plant_cutting = CuttingModel::new(&prepared.process, s.plant.cutting_case)?;
    let controller_cutting = CuttingModel::new(&prepared.process, s.controller.cutting_case)?;
    let kernels = || {
        bench::kernels(
            &prepared.file.robot,
            &prepared.path,
            &plant_cutting,
            &controller_cutting,
            &gains,
            args.calls,
            bench::BATCHES,
        )
    };
    if args.kernels_only {
        print_kernels(&kernels()?, args.calls);
        return Ok(());
    }
    if args.controllers_only {
        let mut plant = load_plant(&prepared, Bridge::Direct)?;
        let missed = super::bench_controllers::controller_rows(
            &prepared,
            &mut plant,
            steps,
            repeats,
            WARM_UP_STEPS,
        )?;
        return bench::check_targets(args.check, missed);
    }

    // (a), (b), (c): every row once per round, `repeats` rounds, so that whatever else the
    // machine does falls on all rows alike; each row warmed up first. The host's speed
    // drifts by up to 2x over seconds (the same 2 s lockstep run took 3.7 to 6.0 µs per step
    // in twelve runs in a row), so each lockstep row is also paired with a bare (a) run just
    // before it: the ratio of the two adjacent runs, taken round by round, cancels a drift
    // slower than one pair, which the ratio of the rows' medians does not.
    let (q0, _) = start_state(&prepared);
    let mut realistic_scenario = prepared.scenario.clone();
    realistic_scenario.sensing = Some(realistic_sensing());
    realistic_scenario.validate("the bench's realistic row")?;
    let mut realistic = prepare_scenario(realistic_scenario, out.join("realistic"))?;
    realistic.bridge = Bridge::Direct;
    let urdf = prepare_scenario(urdf_arm_scenario(&prepared.scenario), out.join("urdf_arm"))?;
    let urdf_plant = load_plant(&urdf, Bridge::Direct)?;
    let mut plants = Plants {
        urdf,
        urdf_plant,
        bare: load_plant(&prepared, Bridge::Direct)?,
        direct: load_plant(&prepared, Bridge::Direct)?,
        python: load_plant(&prepared, Bridge::Python)?,
        q0: q0.clone(),
        realistic,
    };
    let log = prepared.out.join("bench.mcap");
    progress("warm-up");
    for row in ROWS {
        plants.run(&prepared, row, WARM_UP_STEPS.min(steps), &log)?;
    }
    let mut samples: Vec<Vec<RowTiming>> = vec![Vec::new(); ROWS.len()];
    // Per row, the ratio to its adjacent bare run, one per round (empty for the bare rows).
    let mut paired: Vec<Vec<f64>> = vec![Vec::new(); ROWS.len()];
    for round in 0..repeats {
        progress(&format!("round {} of {repeats}", round + 1));
        for ((row, samples), paired) in ROWS.iter().zip(samples.iter_mut()).zip(&mut paired) {
            let partner = match row {
                Row::Lockstep { .. } | Row::Realistic | Row::UrdfArm => {
                    Some(plants.run(&prepared, BARE, steps, &log)?)
                }
                Row::Bare { .. } => None,
            };
            let timing = plants.run(&prepared, *row, steps, &log)?;
            if let Some(partner) = partner {
                paired.push(timing.wall / partner.wall);
            }
            samples.push(timing);
        }
    }
    drop(plants);
    // `Timing` summarises any samples: here its `_us` fields hold ratios.
    let paired: Vec<Option<bench::Timing>> = paired
        .iter()
        .map(|ratios| bench::Timing::from_samples(ratios))
        .collect();
    let timed: Vec<Timings> = samples
        .iter()
        .map(|s| Timings::from_pairs(&s.iter().map(|t| (t.wall, t.cpu)).collect::<Vec<_>>()))
        .collect();
    // The writer thread's CPU per step, median over the rounds, for the rows that log.
    let writer_cpu: Vec<Option<f64>> = samples
        .iter()
        .map(|s| {
            let values: Vec<f64> = s.iter().filter_map(|t| t.writer_cpu).collect();
            bench::Timing::from_samples(&values).map(|stats| stats.median_us)
        })
        .collect();
    // (d) plain Python.
    progress("plain-Python IDPD");
    let python = plant::venv_path().join("bin").join("python");
    let script = crate::resources::python_dir().join("bench_python_idpd.py");
    let (python_wall, python_cpu) = bench::python_idpd(&PythonIdpd {
        python: &python,
        script: &script,
        mjcf: &prepared.mjcf,
        steps,
        plant_dt_s: s.timing.plant_dt_s,
        q0: &q0,
        gains: &gains,
        repeats,
    })?;
    // Per call.
    progress("per-call costs");
    let kernels = kernels()?;
    // Memory.
    let memory = if args.memory_steps > 0 {
        progress("peak RSS of a short and a ten times longer run");
        let short = child_peak_rss(args, args.memory_steps, out)?;
        let long = child_peak_rss(args, 10 * args.memory_steps, out)?;
        progress("peak RSS of `report` on the logs of those runs");
        let report_short = report_peak_rss(args.memory_steps, out)?;
        let report_long = report_peak_rss(10 * args.memory_steps, out)?;
        Some((short, long, report_short, report_long))
    } else {
        None
    };

    let library = plant::mujoco_library_path()?;
    println!(
        "millsim bench: scenario '{}', {steps} plant steps of {} s per run, median of {repeats} runs; Table 1 MJCF {}",
        s.scenario.name,
        s.timing.plant_dt_s,
        prepared.mjcf.display()
    );
    println!(
        "MuJoCo {} ({}); controller {CONTROLLER}, control every {} step(s)",
        plant::CHECKED_MUJOCO_VERSION_STRING,
        library.display(),
        s.timing.control_period_steps
    );
    println!();
    let row_timing = |row: Row| {
        ROWS.iter()
            .position(|r| *r == row)
            .map(|i| timed[i])
            .expect("every row is timed")
    };
    let bare = row_timing(BARE);
    let direct_all_row = Row::Lockstep {
        bridge: Bridge::Direct,
        log: Some(DEFAULT_LOG),
    };
    let direct_all = row_timing(direct_all_row);
    let direct_all_paired = ROWS
        .iter()
        .position(|r| *r == direct_all_row)
        .and_then(|i| paired[i]);
    println!(
        "{:<70} {:>8} {:>8} {:>7} {:>7}  / adjacent (a): median [min, max]",
        "per plant step (wall clock; cpu: the stepping thread)",
        "µs/step",
        "cpu µs",
        "/ (a)",
        "(d) /",
    );
    let print_row = |label: &str, wall: f64, cpu: f64, paired: Option<bench::Timing>| {
        let paired = paired.map_or_else(String::new, |p| {
            format!("  {:>5.2} [{:.2}, {:.2}]", p.median_us, p.min_us, p.max_us)
        });
        println!(
            "{label:<70} {wall:>8.3} {cpu:>8.3} {:>7.2} {:>7.2}{paired}",
            wall / bare.wall.median_us,
            python_wall / wall
        );
    };
    for ((row, timing), paired) in ROWS.iter().zip(&timed).zip(&paired) {
        print_row(
            &row.label(),
            timing.wall.median_us,
            timing.cpu.median_us,
            *paired,
        );
    }
    print_row(
        "(d)  plain-Python IDPD loop (mj_fullM, qfrc_bias, PD), its own process",
        python_wall,
        python_cpu,
        None,
    );
    println!(
        "  / (a): the ratio of the rows' medians; / adjacent (a): each lockstep run over the bare run just before it, per round"
    );
    println!(
        "  timer: the profiling callback (mjcb_time) `import mujoco` installs; direct steps clear it, the python bridge and (d) run with it"
    );
    println!(
        "  wall - cpu: time the stepping thread waited, for the MCAP writer thread (its pool of batches full) or for a core"
    );
    for (row, writer) in ROWS.iter().zip(&writer_cpu) {
        if let Some(writer) = writer {
            println!(
                "  the MCAP writer thread of {}: {writer:.3} µs CPU per step",
                row.label()
                    .split_once(':')
                    .map_or(row.label().as_str(), |(head, _)| head)
                    .trim_end()
            );
        }
    }
    println!();
    print_kernels(&kernels, args.calls);
    if let Some((short, long, report_short, report_long)) = memory {
        println!();
        println!(
            "peak RSS (VmHWM of a child process: one run, direct bridge, IDPD-HC, metrics and MCAP log)"
        );
        println!(
            "  {:>8} steps: {:>9.1} MiB",
            args.memory_steps,
            short as f64 / 1024.0
        );
        println!(
            "  {:>8} steps: {:>9.1} MiB  ({:+.1} MiB, x{:.3})",
            10 * args.memory_steps,
            long as f64 / 1024.0,
            (long as f64 - short as f64) / 1024.0,
            long as f64 / short as f64
        );
        println!(
            "peak RSS of `millsim report --no-plot` on the logs of those runs (a child process)"
        );
        println!(
            "  {:>8} steps: {:>9.1} MiB",
            args.memory_steps,
            report_short as f64 / 1024.0
        );
        println!(
            "  {:>8} steps: {:>9.1} MiB  ({:+.1} MiB, x{:.3})",
            10 * args.memory_steps,
            report_long as f64 / 1024.0,
            (report_long as f64 - report_short as f64) / 1024.0,
            report_long as f64 / report_short as f64
        );
    }
    println!();
    let kernel_us = |name: &str| {
        kernels
            .iter()
            .find(|k| k.name == name)
            .map_or(f64::NAN, |k| k.timing.wall.median_us)
    };
    let rnea = kernel_us("rnea");
    let (plain_force, regenerative_force) =
        (kernel_us("cutting_wrench"), kernel_us("cutting_regen"));
    let missed = std::cell::Cell::new(0usize);
    let verdict = |ok: bool| {
        if ok {
            "yes"
        } else {
            missed.set(missed.get() + 1);
            "NO"
        }
    };
    let over_bare = direct_all.wall.median_us / bare.wall.median_us;
    let over_bare_cpu = direct_all.cpu.median_us / bare.cpu.median_us;
    let over_adjacent = direct_all_paired.map_or(f64::NAN, |p| p.median_us);
    // Host noise only ever adds time: the fastest run of each row is its least disturbed.
    let over_bare_fastest = direct_all.wall.min_us / bare.wall.min_us;
    let speedup = python_wall / direct_all.wall.median_us;
    let speedup_cpu = python_cpu / direct_all.cpu.median_us;
    println!("targets (figures of this run; CPU-time ratios in brackets):");
    // The writer runs on the other core: its CPU per step at the default settings must not
    // exceed the physics' (issue 14), or the writer, not the plant, sets the pace.
    let default_writer = ROWS
        .iter()
        .position(|r| *r == direct_all_row)
        .and_then(|i| writer_cpu[i])
        .unwrap_or(f64::NAN);
    println!(
        "  MCAP writer CPU per step of (b), direct / (a) CPU per step:  {default_writer:.3} / {:.3} µs = {:.2} (at most 1: {})",
        bare.cpu.median_us,
        default_writer / bare.cpu.median_us,
        verdict(default_writer <= bare.cpu.median_us)
    );
    println!(
        "  direct lockstep, everything on / mj_step alone (timer off): {over_bare:.2} [{over_bare_cpu:.2}] (at most 1.5: {})",
        verdict(over_bare <= 1.5)
    );
    println!(
        "    the same, median of the ratios to the adjacent bare run:  {over_adjacent:.2} (at most 1.5: {})",
        verdict(over_adjacent <= 1.5)
    );
    println!(
        "    the same, fastest run over fastest run:                   {over_bare_fastest:.2} (at most 1.5: {})",
        verdict(over_bare_fastest <= 1.5)
    );
    println!(
        "  plain-Python IDPD / direct lockstep, everything on:         {speedup:.2} [{speedup_cpu:.2}] (at least 3: {})",
        verdict(speedup >= 3.0)
    );
    println!(
        "  RNEA per call:                                              {rnea:.3} µs, {:.2} of mj_step (at most 0.5 µs: {})",
        rnea / bare.wall.median_us,
        verdict(rnea <= 0.5)
    );
    let regenerative_over_plain = regenerative_force / plain_force;
    println!(
        "  cutting wrench, regenerative chip / nominal chip, per call: {regenerative_force:.3} / {plain_force:.3} µs = {regenerative_over_plain:.2} (at most 1.2: {})",
        verdict(regenerative_over_plain <= 1.2)
    );
    let realistic_index = ROWS.iter().position(|r| *r == Row::Realistic);
    let realistic = row_timing(Row::Realistic);
    let realistic_over_b = realistic.wall.median_us / direct_all.wall.median_us;
    let realistic_over_b_cpu = realistic.cpu.median_us / direct_all.cpu.median_us;
    let realistic_paired = realistic_index
        .and_then(|i| paired[i])
        .map_or(f64::NAN, |p| p.median_us)
        / over_adjacent;
    println!(
        "  (e) realistic (encoder, low-pass, IDPD-DOB, log) / (b):   {realistic_over_b:.2} [{realistic_over_b_cpu:.2}] (at most 1.1: {})",
        verdict(realistic_over_b <= 1.1)
    );
    println!(
        "    the same, from the medians of the ratios to the adjacent bare runs: {realistic_paired:.2} (at most 1.1: {})",
        verdict(realistic_paired <= 1.1)
    );
    let urdf_arm = row_timing(Row::UrdfArm);
    let urdf_over_b = urdf_arm.wall.median_us / direct_all.wall.median_us;
    let urdf_over_b_cpu = urdf_arm.cpu.median_us / direct_all.cpu.median_us;
    let urdf_paired = ROWS
        .iter()
        .position(|r| *r == Row::UrdfArm)
        .and_then(|i| paired[i])
        .map_or(f64::NAN, |p| p.median_us)
        / over_adjacent;
    println!(
        "  (f) a URDF arm / (b) the Table 1 arm:                      {urdf_over_b:.2} [{urdf_over_b_cpu:.2}] (at most 1.1: {})",
        verdict(urdf_over_b <= 1.1)
    );
    println!(
        "    the same, from the medians of the ratios to the adjacent bare runs: {urdf_paired:.2} (at most 1.1: {})",
        verdict(urdf_paired <= 1.1)
    );
    if let Some((short, long, report_short, report_long)) = memory {
        let ratio = long as f64 / short as f64;
        println!(
            "  peak RSS, ten times the steps / the steps:                  {ratio:.3} (at most 1.1: {})",
            verdict(ratio <= 1.1)
        );
        let ratio = report_long as f64 / report_short as f64;
        println!(
            "  report's peak RSS, a ten times longer log / the log:        {ratio:.3} (at most 1.2: {})",
            verdict(ratio <= 1.2)
        );
    }
    let mut plant = load_plant(&prepared, Bridge::Direct)?;
    let missed = missed.get()
        + super::bench_controllers::controller_rows(
            &prepared,
            &mut plant,
            steps,
            repeats,
            WARM_UP_STEPS,
        )?;
    bench::check_targets(args.check, missed)
}

fn print_kernels(kernels: &[KernelTiming], calls: usize) {
    println!(
        "per call (median of {} batches of {calls} calls after {} warm-up calls; wall clock, and this thread's CPU time)",
        bench::BATCHES,
        calls / 10
    );
    println!(
        "  {:<16} {:<66} {:>8} {:>8} {:>8}",
        "", "", "µs/call", "min", "cpu µs"
    );
    for k in kernels {
        println!(
            "  {:<16} {:<66} {:>8.3} {:>8.3} {:>8.3}",
            k.name, k.what, k.timing.wall.median_us, k.timing.wall.min_us, k.timing.cpu.median_us
        );
    }
}

//! The measuring tools of `millsim bench` (`cli/bench.rs` runs them and prints the table):
//!
//! - [`time_calls`]: the per-call cost of a function, `warm-up` calls first, then
//!   `repeats` batches of `calls` calls, the median batch reported;
//! - [`kernels`]: that harness on our dynamics and the other per-step pieces of the loop
//!   (RNEA, CRBA mass matrix, one IDPD-HC update, the cutting model, the path reference, the
//!   loop's own tool Jacobian);
//! - [`python_idpd`]: the plain-Python IDPD loop (`python/bench_python_idpd.py`) run as a
//!   subprocess with the venv's interpreter, its printed µs/step parsed;
//! - [`peak_rss_kib`]: the process's peak resident set (`VmHWM` of `/proc/self/status`).
//!
//! Figures are wall-clock times on whatever else the machine is doing: they are printed, never
//! asserted (tests check correctness, not speed). Every ratio the bench prints compares
//! figures measured in the same run.

use crate::control::{Controller, Desired, Gains, IdpdHc, LastStep, Measurement};
use crate::cutting::CuttingModel;
use crate::dynamics::{mass_matrix, rnea, Dynamics};
use crate::kinematics::{
    forward_kinematics, frame_jacobian_from_transforms, JointTransforms, Kinematics,
};
use crate::model::RobotModel;
use crate::path::PlannedPath;
use crate::spatial::Wrench;
use nalgebra::{DMatrix, Vector3};
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

/// Calls per batch of [`time_calls`] in `millsim bench` (1e5).
pub const CALLS_PER_BATCH: usize = 100_000;
/// Batches of [`time_calls`]; the median is reported.
pub const BATCHES: usize = 5;

/// A wall clock and this thread's CPU clock, started together.
///
/// The machine is shared (two cores, other processes building): wall time is what a run
/// takes, CPU time what it costs when the thread is not waiting for a core. Both are printed.
#[derive(Clone, Copy, Debug)]
pub struct Stopwatch {
    wall: Instant,
    cpu: f64,
}

/// CPU time of the calling thread, s (`CLOCK_THREAD_CPUTIME_ID`).
pub fn thread_cpu_seconds() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec; this clock exists on Linux.
    let status = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if status == 0 {
        t.tv_sec as f64 + 1e-9 * t.tv_nsec as f64
    } else {
        f64::NAN
    }
}

impl Stopwatch {
    pub fn start() -> Self {
        Self {
            wall: Instant::now(),
            cpu: thread_cpu_seconds(),
        }
    }

    /// (wall, CPU) seconds since the start.
    pub fn elapsed(&self) -> (f64, f64) {
        (
            self.wall.elapsed().as_secs_f64(),
            thread_cpu_seconds() - self.cpu,
        )
    }

    /// (wall, CPU) µs per call for `calls` calls since the start.
    pub fn per_call_us(&self, calls: usize) -> (f64, f64) {
        let (wall, cpu) = self.elapsed();
        let calls = calls.max(1) as f64;
        (wall * 1e6 / calls, cpu * 1e6 / calls)
    }
}

/// The spread of a per-call (or per-step) cost over repeated batches, µs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    pub median_us: f64,
    pub min_us: f64,
    pub max_us: f64,
}

impl Timing {
    /// From per-batch figures (µs per call); `None` when there are none.
    pub fn from_samples(samples: &[f64]) -> Option<Self> {
        let mut sorted: Vec<f64> = samples.iter().copied().filter(|x| x.is_finite()).collect();
        if sorted.is_empty() {
            return None;
        }
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        let median = if n % 2 == 1 {
            sorted[n / 2]
        } else {
            0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
        };
        Some(Self {
            median_us: median,
            min_us: sorted[0],
            max_us: sorted[n - 1],
        })
    }
}

/// Wall-clock and CPU timings of the same batches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timings {
    pub wall: Timing,
    pub cpu: Timing,
}

impl Timings {
    /// From (wall, CPU) µs of each batch.
    pub fn from_pairs(samples: &[(f64, f64)]) -> Self {
        let nan = Timing {
            median_us: f64::NAN,
            min_us: f64::NAN,
            max_us: f64::NAN,
        };
        let wall: Vec<f64> = samples.iter().map(|s| s.0).collect();
        let cpu: Vec<f64> = samples.iter().map(|s| s.1).collect();
        Self {
            wall: Timing::from_samples(&wall).unwrap_or(nan),
            cpu: Timing::from_samples(&cpu).unwrap_or(nan),
        }
    }
}

/// The cost of one call of `f`: `calls / 10` warm-up calls, then `repeats` batches of
/// `calls` calls; µs per call of each batch, summarised.
pub fn time_calls(calls: usize, repeats: usize, mut f: impl FnMut()) -> Timings {
    let calls = calls.max(1);
    for _ in 0..calls / 10 {
        f();
    }
    let samples: Vec<(f64, f64)> = (0..repeats.max(1))
        .map(|_| {
            let clock = Stopwatch::start();
            for _ in 0..calls {
                f();
            }
            clock.per_call_us(calls)
        })
        .collect();
    Timings::from_pairs(&samples)
}

/// One row of the per-call table.
#[derive(Clone, Debug)]
pub struct KernelTiming {
    pub name: &'static str,
    pub what: &'static str,
    pub timing: Timings,
}

/// The per-call cost of the pieces of one lockstep step, at the path's start state (q, and a
/// velocity and acceleration of the size a run sees), `calls` calls per batch.
pub fn kernels(
    model: &RobotModel,
    path: &PlannedPath,
    plant_cutting: &CuttingModel,
    controller_cutting: &CuttingModel,
    gains: &Gains,
    calls: usize,
    repeats: usize,
) -> Result<Vec<KernelTiming>, crate::control::ControlError> {
    let n = model.dof_count();
    let (tool_reference, start) = path.reference(0.0);
    let q: Vec<f64> = (0..n).map(|i| start.q[i]).collect();
    let qd: Vec<f64> = (0..n).map(|i| 0.3 - 0.1 * i as f64).collect();
    let qdd: Vec<f64> = (0..n).map(|i| 2.0 - 0.7 * i as f64).collect();
    let wrench = Wrench {
        force: Vector3::new(-150.0, 220.0, 400.0),
        moment: Vector3::new(3.0, -2.0, 8.0),
    };
    let mut rows = Vec::new();
    let mut kinematics = Kinematics::new(model);
    rows.push(KernelTiming {
        name: "kinematics",
        what: "forward kinematics: every body's pose and joint axis",
        timing: time_calls(calls, repeats, || {
            forward_kinematics(model, black_box(&q), &mut kinematics);
            black_box(&kinematics);
        }),
    });
    let mut dynamics = Dynamics::new(model);
    rows.push(KernelTiming {
        name: "rnea",
        what: "RNEA U(q, q', q'') with the tool wrench, joint transforms included",
        timing: time_calls(calls, repeats, || {
            black_box(rnea(
                model,
                &mut dynamics,
                black_box(&q),
                black_box(&qd),
                black_box(&qdd),
                Some(black_box(&wrench)),
            ));
        }),
    });
    rows.push(KernelTiming {
        name: "mass_matrix",
        what: "CRBA M(q), forward kinematics included",
        timing: time_calls(calls, repeats, || {
            black_box(mass_matrix(model, &mut dynamics, black_box(&q)));
        }),
    });

    let mut controller = IdpdHc::new(model.clone(), gains.clone(), controller_cutting.clone())?;
    // Two states a step apart, alternated: each update's previous step is the state of the
    // update before, as in the loop (so its kinematics at q_{k-1} are the ones the previous
    // update left, see `control::split_law`). The same two vectors alternate, so q_{k-1} is
    // bit for bit the previous update's q, whatever the rounding of a shift and back.
    let q_shifted: Vec<f64> = q.iter().map(|x| x + 1e-5).collect();
    let states: [(Vec<f64>, LastStep); 2] =
        [(&q, &q_shifted), (&q_shifted, &q)].map(|(q_now, q_before)| {
            (
                q_now.clone(),
                LastStep {
                    time: 0.0,
                    feed_in_tool: tool_reference.feed_frame_in_tool(),
                    cutting: true,
                    q: q_before.clone(),
                    qd: qd.clone(),
                    qdd: qdd.clone(),
                    torque: vec![100.0; n],
                },
            )
        });
    let (q_d, qd_d, qdd_d): (Vec<f64>, Vec<f64>, Vec<f64>) = (
        (0..n).map(|i| start.q[i]).collect(),
        (0..n).map(|i| start.qd[i]).collect(),
        (0..n).map(|i| start.qdd[i]).collect(),
    );
    let feed_in_tool = tool_reference.feed_frame_in_tool();
    let mut torque = vec![0.0; n];
    let mut failure = None;
    let mut k = 0usize;
    let timing = time_calls(calls, repeats, || {
        let (q_now, last) = &states[k % 2];
        k += 1;
        let measurement = Measurement {
            time: 0.01,
            q: black_box(q_now),
            qd: black_box(&qd),
            last_step: Some(last),
        };
        let desired = Desired {
            q: &q_d,
            qd: &qd_d,
            qdd: &qdd_d,
            feed_in_tool,
            cutting: true,
        };
        if let Err(e) = controller.update(&measurement, &desired, &mut torque) {
            failure.get_or_insert(e);
        }
        black_box(&torque);
    });
    if let Some(e) = failure {
        return Err(e);
    }
    rows.push(KernelTiming {
        name: "idpd_hc_update",
        what: "one IDPD-HC update in the loop's steady state: eqs. (10)-(11), (2)",
        timing,
    });

    let world_from_feed = tool_reference.world_from_tool.rotation * feed_in_tool;
    let mut t = 0.0;
    rows.push(KernelTiming {
        name: "cutting_wrench",
        what: "the cutting model's wrench on the tool (teeth x axial slices)",
        timing: time_calls(calls, repeats, || {
            t += 1e-4;
            black_box(plant_cutting.wrench_on_tool(black_box(t), &world_from_feed));
        }),
    });
    // The same with the regenerative chip, as the loop computes it: the tip's deviation
    // recorded, the one a tooth period ago interpolated, their difference in the feed frame,
    // and the chip of each slice clipped. The deviation circles by 20 um at 900 Hz, so that
    // chips are clipped now and then.
    let mut regeneration =
        crate::cutting::Regeneration::new(plant_cutting.spindle().tooth_period(), 1e-4);
    // A table of the deviations, cycled, so that the row times the chip and not the test
    // signal's sines.
    let deviations: Vec<Vector3<f64>> = (0..1000)
        .map(|k| {
            let phase = std::f64::consts::TAU * 900.0 * k as f64 * 1e-4;
            Vector3::new(2e-5 * phase.cos(), 2e-5 * phase.sin(), 0.0)
        })
        .collect();
    let mut t = 0.0;
    let mut k = 0usize;
    rows.push(KernelTiming {
        name: "cutting_regen",
        what: "the same, the chip regenerative (the tip's history, the delayed difference)",
        timing: time_calls(calls, repeats, || {
            t += 1e-4;
            k = (k + 1) % deviations.len();
            let delta = regeneration.advance(black_box(deviations[k]), &world_from_feed);
            black_box(plant_cutting.regenerative_wrench_on_tool(
                black_box(t),
                &world_from_feed,
                delta,
            ));
        }),
    });
    let duration = path.duration();
    let mut t = 0.0;
    rows.push(KernelTiming {
        name: "path_reference",
        what: "the path's reference x_d(t), q_d(t) and derivatives",
        timing: time_calls(calls, repeats, || {
            t += 1e-4;
            if t > duration {
                t = 0.0;
            }
            black_box(path.reference(black_box(t)));
        }),
    });
    let mut jacobian = DMatrix::zeros(6, n);
    let mut transforms = JointTransforms::new(model);
    rows.push(KernelTiming {
        name: "tool_jacobian",
        what: "the controllers' J_E(q): joint transforms and the tool Jacobian",
        timing: time_calls(calls, repeats, || {
            transforms.fill(model, black_box(&q));
            frame_jacobian_from_transforms(model, &transforms, model.tool(), &mut jacobian);
            black_box(&jacobian);
        }),
    });
    Ok(rows)
}

/// The `us_per_step <wall> cpu_us_per_step <cpu>` line of `bench_python_idpd.py`.
pub fn parse_us_per_step(stdout: &str) -> Option<(f64, f64)> {
    stdout.lines().rev().find_map(|line| {
        let mut words = line.split_whitespace();
        let wall = match (words.next(), words.next()) {
            (Some("us_per_step"), Some(value)) => value.parse::<f64>().ok()?,
            _ => return None,
        };
        let cpu = match (words.next(), words.next()) {
            (Some("cpu_us_per_step"), Some(value)) => value.parse::<f64>().ok()?,
            _ => f64::NAN,
        };
        wall.is_finite().then_some((wall, cpu))
    })
}

/// What the plain-Python loop runs on.
pub struct PythonIdpd<'a> {
    pub python: &'a Path,
    pub script: &'a Path,
    pub mjcf: &'a Path,
    pub steps: usize,
    pub plant_dt_s: f64,
    pub q0: &'a [f64],
    pub gains: &'a Gains,
    pub repeats: usize,
}

/// Runs `bench_python_idpd.py` and returns its median (wall, CPU) µs per step.
pub fn python_idpd(run: &PythonIdpd) -> Result<(f64, f64), crate::Error> {
    let list = |values: &[f64]| {
        values
            .iter()
            .map(|v| format!("{v:e}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let output = std::process::Command::new(run.python)
        .arg(run.script)
        .arg(run.mjcf)
        .args(["--steps", &run.steps.to_string()])
        .args(["--dt", &format!("{:e}", run.plant_dt_s)])
        .args(["--q0", &list(run.q0)])
        .args(["--kp", &list(&run.gains.kp)])
        .args(["--kd", &list(&run.gains.kd)])
        .args(["--repeats", &run.repeats.to_string()])
        .output()
        .map_err(|e| crate::Error::io(format!("cannot run {}", run.python.display()), e))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    match parse_us_per_step(&stdout) {
        Some(us) if output.status.success() => Ok(us),
        _ => Err(crate::Error::CheckFailed(format!(
            "{} {} failed ({}): {}{}",
            run.python.display(),
            run.script.display(),
            output.status,
            stdout,
            String::from_utf8_lossy(&output.stderr)
        ))),
    }
}

/// `VmHWM` (peak resident set) of this process, KiB.
pub fn peak_rss_kib() -> Result<u64, crate::Error> {
    let status = std::fs::read_to_string("/proc/self/status")
        .map_err(|e| crate::Error::io("cannot read /proc/self/status", e))?;
    parse_vmhwm_kib(&status)
        .ok_or_else(|| crate::Error::CheckFailed("/proc/self/status has no VmHWM line".to_string()))
}

/// The `VmHWM:  123 kB` line of a `/proc/<pid>/status` text, KiB.
pub fn parse_vmhwm_kib(status: &str) -> Option<u64> {
    status.lines().find_map(|line| {
        let rest = line.strip_prefix("VmHWM:")?;
        rest.trim().strip_suffix("kB")?.trim().parse().ok()
    })
}

/// Plain `bench` reports figures; `--check` fails when a target was missed.
pub fn check_targets(check: bool, missed: usize) -> Result<(), crate::Error> {
    println!();
    match (check, missed) {
        (false, _) => {
            println!("figures only: `millsim bench --check` exits 1 when a target is missed ({missed} missed in this run)");
            Ok(())
        }
        (true, 0) => Ok(()),
        (true, _) => Err(crate::Error::CheckFailed(format!(
            "bench --check: {missed} target(s) missed in this run (the lines ending in NO); the machine's speed drifts, so rerun before reading much into one"
        ))),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn check_fails_on_a_missed_target_and_plain_bench_never() {
        assert!(super::check_targets(false, 3).is_ok());
        assert!(super::check_targets(true, 0).is_ok());
        let message = super::check_targets(true, 2).unwrap_err().to_string();
        assert!(message.contains("2 target(s) missed"), "{message}");
    }

    use super::*;

    #[test]
    fn the_median_of_batches() {
        let t = Timing::from_samples(&[3.0, 1.0, 2.0, f64::NAN, 10.0]).unwrap();
        assert_eq!((t.median_us, t.min_us, t.max_us), (2.5, 1.0, 10.0));
        let t = Timing::from_samples(&[3.0, 1.0, 2.0]).unwrap();
        assert_eq!(t.median_us, 2.0);
        assert!(Timing::from_samples(&[]).is_none());
    }

    #[test]
    fn the_python_figure_and_vmhwm_are_parsed() {
        let out = "repeat 1: 12.5 us/step\nus_per_step 12.250000 cpu_us_per_step 12.0\n";
        assert_eq!(parse_us_per_step(out), Some((12.25, 12.0)));
        let (wall, cpu) = parse_us_per_step("us_per_step 3.5\n").unwrap();
        assert!(wall == 3.5 && cpu.is_nan());
        assert_eq!(parse_us_per_step("us_per_step nan\n"), None);
        assert_eq!(parse_us_per_step("nothing\n"), None);
        let status = "Name:\tmillsim\nVmPeak:\t  300 kB\nVmHWM:\t  123456 kB\nVmRSS:\t 1 kB\n";
        assert_eq!(parse_vmhwm_kib(status), Some(123_456));
        assert_eq!(parse_vmhwm_kib("VmRSS: 1 kB\n"), None);
    }

    #[test]
    fn time_calls_counts_every_call() {
        let mut count = 0usize;
        let t = time_calls(100, 3, || count += 1);
        assert_eq!(count, 10 + 300);
        assert!(t.wall.median_us >= 0.0 && t.cpu.median_us >= 0.0);
    }
}

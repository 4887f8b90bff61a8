//! The controller rows of `millsim bench`: what a controller of one's own costs per control
//! period against the built-in, on the bench's scenario, direct bridge, no log.
//!
//! - (g)  the built-in `idpd`;
//! - (g1) IDPD written in Python (`examples/python_controller.py`, `Idpd`), over (g);
//! - (g2) IDPD as a C plug-in (`examples/c_controller/idpd.c`, compiled here with the
//!   system's `cc`), over (g): target at most 1.1;
//! - (h0) a Rust controller that holds G(q) of its first measurement, doing nothing per call:
//!   the loop without a controller's work;
//! - (h1) the same controller in Python: (h1) - (h0) is the Python call's own cost per control
//!   period (the measurement's copies, the call, reading the answer): target at most 10 µs.
//!
//! Each row runs once per round, `repeats` rounds, so that a drift of the machine falls on
//! every row alike; the ratios are of medians of one run.

use super::bench_rows::{lockstep_run, RowTiming};
use crate::bench::Timings;
use crate::control::services::ModelServices;
use crate::control::{
    ControlError, Controller, ControllerContext, ControllerFactory, Desired, Measurement,
};
use crate::plant::MujocoPlant;
use crate::run::Prepared;
use crate::Error;
use std::path::{Path, PathBuf};

/// The Python IDPD of row (g1).
const PYTHON_IDPD: &str = "python:examples.python_controller:Idpd";
/// The holding controller of row (h1).
const PYTHON_HOLD: &str = "python:bench_hold_controller:Hold";
/// The C source of row (g2).
fn c_idpd_source() -> PathBuf {
    crate::resources::examples_dir()
        .join("c_controller")
        .join("idpd.c")
}

/// U = G(q) of the first measurement, held: a controller with no work per call.
struct Hold {
    services: ModelServices,
    torque: Option<Vec<f64>>,
}

impl Controller for Hold {
    fn name(&self) -> &str {
        "hold"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        _desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        if self.torque.is_none() {
            let mut gravity = vec![0.0; torque.len()];
            self.services
                .gravity(measurement.q, &mut gravity)
                .map_err(|e| ControlError::Failed {
                    controller: "hold".into(),
                    message: e.to_string(),
                })?;
            self.torque = Some(gravity);
        }
        if let Some(held) = &self.torque {
            torque.copy_from_slice(held);
        }
        Ok(())
    }
}

fn hold_factory(context: ControllerContext) -> Result<Box<dyn Controller>, ControlError> {
    Ok(Box::new(Hold {
        services: ModelServices::new(&context)?,
        torque: None,
    }))
}

/// One row: a controller by name, or the Rust holding controller.
#[derive(Clone, Debug)]
enum Subject {
    Named(String),
    RustHold,
}

/// Compiles the C IDPD into `out`; `Err` says why it cannot (no compiler, ...).
fn compile_c_idpd(out: &Path) -> Result<PathBuf, String> {
    let library = out.join("libidpd.so");
    let include = crate::resources::include_dir();
    let source = c_idpd_source();
    let compiler = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let done = std::process::Command::new(&compiler)
        .args(["-shared", "-fPIC", "-O2", "-I"])
        .arg(&include)
        .arg("-o")
        .arg(&library)
        .arg(&source)
        .output()
        .map_err(|e| format!("cannot run the C compiler '{compiler}': {e}"))?;
    if !done.status.success() {
        return Err(format!(
            "'{compiler}' failed on {}: {}",
            source.display(),
            String::from_utf8_lossy(&done.stderr)
                .lines()
                .next()
                .unwrap_or_default()
        ));
    }
    Ok(library)
}

/// Times the controller rows and prints them; returns how many targets were missed.
pub fn controller_rows(
    prepared: &Prepared,
    plant: &mut MujocoPlant,
    steps: usize,
    repeats: usize,
    warm_up: usize,
) -> Result<usize, Error> {
    // `examples.python_controller` and `python/bench_hold_controller.py` import from the
    // checkout (or the installed package's data), wherever the bench is started.
    crate::control::python::prepend_python_path(crate::resources::data_root())?;
    crate::control::python::prepend_python_path(&crate::resources::python_dir())?;
    let plugin = compile_c_idpd(&prepared.out);
    let mut rows: Vec<(&str, Subject)> = vec![
        ("(g)  built-in idpd", Subject::Named("idpd".into())),
        (
            "(g1) idpd in Python (examples/python_controller.py)",
            Subject::Named(PYTHON_IDPD.into()),
        ),
    ];
    if let Ok(library) = &plugin {
        rows.push((
            "(g2) idpd as a C plug-in (examples/c_controller/idpd.c, cc -O2)",
            Subject::Named(format!("plugin:{}", library.display())),
        ));
    }
    rows.push((
        "(h0) a Rust controller holding G(q0): no work per call",
        Subject::RustHold,
    ));
    rows.push((
        "(h1) the same in Python (python/bench_hold_controller.py)",
        Subject::Named(PYTHON_HOLD.into()),
    ));
    let run = |plant: &mut MujocoPlant, subject: &Subject, steps: usize| match subject {
        Subject::Named(name) => lockstep_run(prepared, plant, name, None, steps, None),
        Subject::RustHold => {
            let factory: &dyn ControllerFactory = &hold_factory;
            lockstep_run(prepared, plant, "hold", Some(factory), steps, None)
        }
    };
    eprintln!("bench: the controller rows");
    for (_, subject) in &rows {
        run(plant, subject, warm_up.min(steps))?;
    }
    let mut samples: Vec<Vec<RowTiming>> = vec![Vec::new(); rows.len()];
    for _ in 0..repeats {
        for ((_, subject), samples) in rows.iter().zip(samples.iter_mut()) {
            samples.push(run(plant, subject, steps)?);
        }
    }
    let timed: Vec<Timings> = samples
        .iter()
        .map(|s| Timings::from_pairs(&s.iter().map(|t| (t.wall, t.cpu)).collect::<Vec<_>>()))
        .collect();
    let period = prepared.scenario.timing.control_period_steps.max(1) as f64;
    println!();
    println!(
        "{:<70} {:>8} {:>8} {:>7}",
        "controllers of one's own (direct bridge, no log), per plant step",
        "µs/step",
        "cpu µs",
        "/ (g)"
    );
    let builtin_cpu = timed[0].cpu.median_us;
    for ((label, _), timing) in rows.iter().zip(&timed) {
        println!(
            "{label:<70} {:>8.3} {:>8.3} {:>7.2}",
            timing.wall.median_us,
            timing.cpu.median_us,
            timing.cpu.median_us / builtin_cpu
        );
    }
    if let Err(why) = &plugin {
        println!("(g2) skipped: {why}");
    }
    let cpu = |label: &str| {
        rows.iter()
            .position(|(l, _)| l.starts_with(label))
            .map(|i| timed[i].cpu.median_us)
    };
    let mut missed = 0;
    if let (Some(rust), Some(python)) = (cpu("(h0)"), cpu("(h1)")) {
        let overhead = (python - rust) * period;
        missed += usize::from(overhead > 10.0);
        println!(
            "  the Python call's own cost, (h1) - (h0): {overhead:.2} µs CPU per control period (at most 10: {})",
            if overhead <= 10.0 { "yes" } else { "NO" }
        );
    }
    if let (Some(builtin), Some(c)) = (cpu("(g)"), cpu("(g2)")) {
        let ratio = c / builtin;
        missed += usize::from(ratio > 1.1);
        println!(
            "  the C plug-in over the built-in, (g2) / (g): {ratio:.3} (at most 1.1: {})",
            if ratio <= 1.1 { "yes" } else { "NO" }
        );
    }
    Ok(missed)
}

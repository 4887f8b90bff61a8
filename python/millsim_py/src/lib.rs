//! `millsim._native`: the run API of the millsim crate for Python, the only file of the
//! package that touches pyo3. Each function takes plain values, calls the library, and
//! returns dicts of plain values (the arrays as little-endian f64 bytes, which the Python
//! layer `millsim/__init__.py` views as numpy arrays): the typed surface lives in Python.
//!
//! The runs step the `mujoco` module already imported in this interpreter (the plant imports
//! it by name). The GIL is held for the whole run: no other Python thread may touch that
//! mjData meanwhile (docs/python.md).

use millsim::run::{
    execute, Logs, OnDivergence, RunReport, RunRequest, ScenarioSource, TimingOverrides,
};
use millsim::scenario::overrides::Setting;
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use std::path::PathBuf;

create_exception!(
    _native,
    MillsimError,
    PyException,
    "A refusal or failure of millsim: the message names the file, the key and the value."
);

fn error(e: millsim::Error) -> PyErr {
    MillsimError::new_err(e.to_string())
}

fn bytes<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyBytes> {
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    PyBytes::new(py, &raw)
}

fn report_dict<'py>(py: Python<'py>, report: &RunReport) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("metrics_json", &report.metrics_json)?;
    out.set_item("metrics_path", report.metrics_path.display().to_string())?;
    out.set_item("out", report.out.display().to_string())?;
    out.set_item("interrupted", report.interrupted)?;
    out.set_item("diverged", report.diverged.clone().into_pyobject(py)?)?;
    out.set_item(
        "plot",
        report.plot.as_ref().map(|p| p.display().to_string()),
    )?;
    let runs = PyList::empty(py);
    for run in &report.runs {
        let r = PyDict::new(py);
        r.set_item("controller", &run.metrics.controller)?;
        r.set_item("outcome", &run.metrics.outcome)?;
        r.set_item(
            "log",
            run.log.as_ref().map(|l| l.path.display().to_string()),
        )?;
        r.set_item("loop_wall_s", run.loop_wall_s)?;
        if let Some(s) = &run.series {
            let series = PyDict::new(py);
            series.set_item("dof", s.dof)?;
            series.set_item("every", s.every)?;
            series.set_item("time", bytes(py, &s.time_s))?;
            series.set_item("q", bytes(py, &s.q))?;
            series.set_item("e", bytes(py, &s.e))?;
            series.set_item("U", bytes(py, &s.u))?;
            series.set_item("true_load", bytes(py, &s.true_load))?;
            series.set_item("estimated_load", bytes(py, &s.estimated_load))?;
            r.set_item("series", series)?;
        }
        runs.append(r)?;
    }
    out.set_item("runs", runs)?;
    Ok(out)
}

/// Runs controllers on a scenario. `settings` are `KEY=VALUE` texts as `--set` takes them;
/// `log`: None (no log), "dir" (DIR/<controller>.mcap) or a file (one controller).
#[pyfunction]
#[pyo3(signature = (scenario, controllers, settings, out, log, every, bridge, record_divergence, plot))]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    scenario: Option<PathBuf>,
    controllers: Vec<Bound<'py, PyAny>>,
    settings: Vec<String>,
    out: Option<PathBuf>,
    log: Option<String>,
    every: Option<usize>,
    bridge: &str,
    record_divergence: bool,
    plot: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let settings = settings
        .iter()
        .map(|s| s.parse::<Setting>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(MillsimError::new_err)?;
    let mut request = RunRequest {
        scenario: scenario.map_or_else(ScenarioSource::default, ScenarioSource::File),
        settings,
        overrides: TimingOverrides::default(),
        controllers: Vec::new(),
        out,
        logs: match log.as_deref() {
            None => Logs::None,
            Some("dir") => Logs::InOut,
            Some(file) => Logs::File(PathBuf::from(file)),
        },
        bridge: bridge.parse().map_err(MillsimError::new_err)?,
        on_divergence: if record_divergence {
            OnDivergence::Record
        } else {
            OnDivergence::Fail
        },
        plot,
        series_every: every,
        progress: false,
        handle_signals: false,
        ..RunRequest::default()
    };
    for controller in controllers {
        request = match controller.extract::<String>() {
            Ok(name) => {
                request.controllers.push(name);
                request
            }
            Err(_) => {
                let (key, object) = python_controller(&controller)?;
                request.with_controller(key.clone(), move |context| {
                    let object = Python::attach(|py| object.clone_ref(py));
                    millsim::control::python::python_controller(object, key.clone(), context)
                })
            }
        };
    }
    // A directory of its own: Python's runs never mix with the command line's outputs in
    // `logs/<scenario name>` (of the current directory: docs/python.md).
    if request.out.is_none() {
        let scenario = millsim::run::resolve_scenario(&request).map_err(error)?;
        request.out = Some(millsim::run::default_out(&scenario).join(PYTHON_OUT));
    }
    let report = execute(&request).map_err(error)?;
    report_dict(py, &report)
}

/// The subdirectory of `logs/<scenario name>` where Python's runs go unless told.
const PYTHON_OUT: &str = "python";

/// A controller object's key, `python:MODULE:CLASS` of its type, as the command line
/// names a class; the object must have `update`.
fn python_controller(object: &Bound<'_, PyAny>) -> PyResult<(String, Py<PyAny>)> {
    let kind = object.get_type();
    let class = kind.name()?.to_string();
    let module = kind.module()?.to_string();
    if !object.getattr("update").is_ok_and(|u| u.is_callable()) {
        return Err(pyo3::exceptions::PyTypeError::new_err(format!(
            "controller: a {module}.{class} has no update(self, m) method; give a controller's name \
             (idpd, idpd-hc, ...) or an object with reset(self, robot) and update(self, m)"
        )));
    }
    Ok((format!("python:{module}:{class}"), object.clone().unbind()))
}

/// The crosscheck report as JSON text (what `millsim crosscheck --json` writes).
#[pyfunction]
#[pyo3(signature = (model, urdf, tool, samples, seed, tolerance, pinocchio))]
fn crosscheck(
    model: Option<PathBuf>,
    urdf: Option<PathBuf>,
    tool: Option<String>,
    samples: usize,
    seed: u64,
    tolerance: f64,
    pinocchio: bool,
) -> PyResult<(String, bool)> {
    let request = millsim::crosscheck::api::CrosscheckRequest {
        model,
        urdf,
        tool,
        samples,
        seed,
        tolerance,
        pinocchio,
    };
    let (report, used) = millsim::crosscheck::api::crosscheck(&request).map_err(error)?;
    let text = serde_json::to_string_pretty(&report)
        .map_err(|e| MillsimError::new_err(format!("cannot encode the report: {e}")))?;
    Ok((text + "\n", used))
}

/// One sweep task (JSON, as a local worker reads it) run here; its result as JSON. What the
/// Ray engine's tasks call.
#[pyfunction]
fn run_task(task: &str) -> PyResult<String> {
    let task: millsim::sweep::Task = serde_json::from_str(task)
        .map_err(|e| MillsimError::new_err(format!("not a sweep task: {e}")))?;
    let result = millsim::sweep::run_task(&task, false);
    serde_json::to_string(&result)
        .map_err(|e| MillsimError::new_err(format!("cannot encode a result: {e}")))
}

/// Declares the installed package's layout: `data` (the package's `data` folder: models,
/// adapters, header, examples) and the interpreter that runs it (`sys.executable`, which
/// child processes such as sweep workers run as `python -m millsim`).
#[pyfunction]
fn use_installed(data: PathBuf, python: PathBuf) {
    millsim::resources::use_installed(data, python);
}

/// Runs a `millsim` command line (`argv[0]` the program's name) in this interpreter and
/// returns its exit status: the package's `millsim` command.
#[pyfunction]
fn cli(argv: Vec<std::ffi::OsString>) -> u8 {
    millsim::cli::main_with_args(argv)
}

/// The version of the millsim crate this module was built from, and its git commit.
#[pyfunction]
fn version() -> (&'static str, &'static str) {
    (env!("CARGO_PKG_VERSION"), millsim::GIT_COMMIT)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The interpreter is the user's: the library must not start one.
    millsim::plant::run_in_host_interpreter();
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(crosscheck, m)?)?;
    m.add_function(wrap_pyfunction!(run_task, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    m.add_function(wrap_pyfunction!(use_installed, m)?)?;
    m.add_function(wrap_pyfunction!(cli, m)?)?;
    m.add("MillsimError", m.py().get_type::<MillsimError>())?;
    m.add_class::<millsim::control::python::PyRobot>()?;
    m.add_class::<millsim::control::python::PyMeasurement>()?;
    m.add_class::<millsim::control::python::PyLastStep>()?;
    m.add_class::<millsim::control::python::PyDesired>()?;
    Ok(())
}

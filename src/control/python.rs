//! A controller written in Python: an object with `reset(robot)` and `update(m)`, called by
//! the loop (never as a MuJoCo callback) once per control period; the contract is in
//! docs/controllers.md.
//!
//! Cheap where it can be: the measurement `m` and its arrays are made once, at the start, and
//! refilled in place at every call (like MuJoCo's `data.qpos`), so a call costs one Python
//! method call plus the copies of its numbers. The model services (`robot.rnea(...)`, ...)
//! are our dynamics ([`ModelServices`]) behind numpy arrays.
//!
//! The only module besides `plant` that touches pyo3: the interpreter is the plant's (the
//! project venv's, or the host's inside the Python package).

use super::services::{LengthError, ModelServices};
use super::{ControlError, Controller, ControllerContext, Desired, LoadEstimate, Measurement};
use pyo3::buffer::PyBuffer;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::path::{Path, PathBuf};

/// Imports `module` (the current directory first on `sys.path`, then `PYTHONPATH` and the
/// venv), instantiates `class` without arguments and wraps it (`python:MODULE:CLASS`).
pub fn load_class(
    module: &str,
    class: &str,
    context: ControllerContext,
) -> Result<Box<dyn Controller>, ControlError> {
    let label = format!("python:{module}:{class}");
    let cwd = search_the_current_directory(module, class)?;
    let object = Python::attach(|py| -> Result<Py<PyAny>, ControlError> {
        let class_object = import_class(py, module, class, &cwd)?;
        let object = class_object.call0().map_err(|e| ControlError::Failed {
            controller: label.clone(),
            message: format!(
                "{class}() without arguments failed: {}",
                exception_text(py, &e)
            ),
        })?;
        Ok(object.unbind())
    })?;
    python_controller(object, label, context)
}

/// Whether `module` imports and holds `class`, without instantiating it: the run checks
/// every Python controller it names before it writes anything.
pub fn check_class(module: &str, class: &str) -> Result<(), ControlError> {
    let cwd = search_the_current_directory(module, class)?;
    Python::attach(|py| import_class(py, module, class, &cwd).map(|_| ()))
}

/// Starts the interpreter and puts the current directory first on its `sys.path`; returns
/// that directory.
fn search_the_current_directory(module: &str, class: &str) -> Result<PathBuf, ControlError> {
    let failed = |message: String| ControlError::Failed {
        controller: format!("python:{module}:{class}"),
        message,
    };
    let cwd = std::env::current_dir().map_err(|e| failed(format!("the current directory: {e}")))?;
    // In this controller's name, not prepend_python_path's generic one.
    prepend_python_path(&cwd).map_err(|e| match e {
        ControlError::Failed { message, .. } => failed(message),
        other => other,
    })?;
    Ok(cwd)
}

/// `module.class`, once the current directory `cwd` is on `sys.path`.
fn import_class<'py>(
    py: Python<'py>,
    module: &str,
    class: &str,
    cwd: &Path,
) -> Result<Bound<'py, PyAny>, ControlError> {
    let failed = |message: String| ControlError::Failed {
        controller: format!("python:{module}:{class}"),
        message,
    };
    let in_python = |what: &str, e: PyErr| failed(format!("{what}: {}", exception_text(py, &e)));
    let imported = py.import(module).map_err(|e| {
        in_python(
            &format!(
                "cannot import module '{module}' (searched the current directory {}, PYTHONPATH and the venv)",
                cwd.display()
            ),
            e,
        )
    })?;
    imported
        .getattr(class)
        .map_err(|e| in_python(&format!("module '{module}' has no class '{class}'"), e))
}

/// Puts `dir` first on the interpreter's `sys.path` (once): where `python:` modules of the
/// checkout import from, wherever the command was started (`millsim bench`).
pub fn prepend_python_path(dir: &Path) -> Result<(), ControlError> {
    let failed = |message: String| ControlError::Failed {
        controller: "python".into(),
        message,
    };
    crate::plant::python_env().map_err(|e| failed(e.to_string()))?;
    Python::attach(|py| {
        let dir = dir.display().to_string();
        let path = py
            .import("sys")
            .and_then(|sys| sys.getattr("path"))
            .map_err(|e| failed(exception_text(py, &e)))?;
        let listed: bool = path
            .call_method1("__contains__", (&dir,))
            .and_then(|b| b.extract())
            .unwrap_or(false);
        if !listed {
            path.call_method1("insert", (0, &dir))
                .map_err(|e| failed(exception_text(py, &e)))?;
        }
        Ok(())
    })
}

/// Wraps a Python controller object (`millsim.run(controller=obj)`): checks that it has
/// `update`, calls its `reset(robot)`.
pub fn python_controller(
    object: Py<PyAny>,
    label: String,
    context: ControllerContext,
) -> Result<Box<dyn Controller>, ControlError> {
    let n = context.model.dof_count();
    let services = ModelServices::new(&context)?;
    Python::attach(|py| {
        let failed = |message: String| ControlError::Failed {
            controller: label.clone(),
            message,
        };
        let bound = object.bind(py);
        let method = |name: &str| -> Option<Py<PyAny>> {
            bound
                .getattr(name)
                .ok()
                .filter(|m| m.is_callable())
                .map(Bound::unbind)
        };
        let update = method("update").ok_or_else(|| {
            failed("has no update(self, m) method: a controller needs reset(self, robot) and update(self, m)".into())
        })?;
        let reset = method("reset");
        let load_estimate = method("load_estimate");
        let numpy = py
            .import("numpy")
            .map_err(|e| failed(format!("numpy: {}", exception_text(py, &e))))?;
        let zeros = numpy
            .getattr("zeros")
            .map_err(|e| failed(exception_text(py, &e)))?;
        let mut arrays = Vec::new();
        let array = || -> Result<(Py<PyAny>, PyBuffer<f64>), ControlError> {
            let a = zeros
                .call1((n,))
                .map_err(|e| failed(exception_text(py, &e)))?;
            let buffer = PyBuffer::<f64>::get(&a).map_err(|e| failed(exception_text(py, &e)))?;
            Ok((a.unbind(), buffer))
        };
        let take = |arrays: &mut Vec<PyBuffer<f64>>| -> Result<Py<PyAny>, ControlError> {
            let (a, buffer) = array()?;
            arrays.push(buffer);
            Ok(a)
        };
        // Order of `arrays`: q, qd, desired q, qd, qdd, last q, qd, qdd, torque.
        let q = take(&mut arrays)?;
        let qd = take(&mut arrays)?;
        let desired = PyDesired {
            q: take(&mut arrays)?,
            qd: take(&mut arrays)?,
            qdd: take(&mut arrays)?,
            cutting: false,
        };
        let last = PyLastStep {
            q: take(&mut arrays)?,
            qd: take(&mut arrays)?,
            qdd: take(&mut arrays)?,
            torque: take(&mut arrays)?,
        };
        let new_object = |e: PyErr| failed(exception_text(py, &e));
        let measurement = Py::new(
            py,
            PyMeasurement {
                time: 0.0,
                q,
                qd,
                last: None,
                last_object: Py::new(py, last).map_err(new_object)?,
                desired: Py::new(py, desired).map_err(new_object)?,
                q_values: vec![0.0; n],
                feed_in_tool: [1.0, 0.0, 0.0, 0.0],
            },
        )
        .map_err(new_object)?;
        let gains = PyDict::new(py);
        let kp = numpy
            .call_method1("array", (context.gains.kp.clone(),))
            .map_err(new_object)?;
        let kd = numpy
            .call_method1("array", (context.gains.kd.clone(),))
            .map_err(new_object)?;
        let namespace = py
            .import("types")
            .and_then(|t| t.getattr("SimpleNamespace"))
            .map_err(new_object)?;
        gains.set_item("kp", kp).map_err(new_object)?;
        gains.set_item("kd", kd).map_err(new_object)?;
        let gains = namespace.call((), Some(&gains)).map_err(new_object)?;
        let robot = Py::new(
            py,
            PyRobot {
                n,
                dt: context.control_period_s(),
                gains: gains.unbind(),
                services,
                empty: numpy.getattr("empty").map_err(new_object)?.unbind(),
            },
        )
        .map_err(new_object)?;
        if let Some(reset) = &reset {
            reset
                .call1(py, (robot.clone_ref(py),))
                .map_err(|e| failed(format!("reset(robot) raised {}", exception_text(py, &e))))?;
        }
        Ok(Box::new(PythonController {
            label: label.clone(),
            n,
            update,
            load_estimate,
            measurement,
            arrays,
            robot,
            estimate: LoadEstimate {
                generalized: vec![0.0; n],
                ..LoadEstimate::default()
            },
        }) as Box<dyn Controller>)
    })
}

/// One line of a Python exception: its type, its text, and where in the user's code it was
/// raised (the innermost frame).
fn exception_text(py: Python<'_>, error: &PyErr) -> String {
    let kind = error
        .get_type(py)
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "Exception".into());
    let text = error
        .value(py)
        .str()
        .map(|s| s.to_string())
        .unwrap_or_default();
    let mut place = String::new();
    let mut traceback = error.traceback(py).map(|t| t.into_any());
    while let Some(tb) = traceback {
        let next = tb.getattr("tb_next").ok().filter(|t| !t.is_none());
        if next.is_none() {
            let line: Option<u32> = tb.getattr("tb_lineno").and_then(|l| l.extract()).ok();
            let file: Option<String> = tb
                .getattr("tb_frame")
                .and_then(|f| f.getattr("f_code"))
                .and_then(|c| c.getattr("co_filename"))
                .and_then(|f| f.extract())
                .ok();
            if let (Some(file), Some(line)) = (file, line) {
                place = format!(" ({file}:{line})");
            }
        }
        traceback = next;
    }
    let one_line = text.lines().next().unwrap_or_default().to_string();
    if one_line.is_empty() {
        format!("{kind}{place}")
    } else {
        format!("{kind}: {one_line}{place}")
    }
}

struct PythonController {
    label: String,
    n: usize,
    update: Py<PyAny>,
    load_estimate: Option<Py<PyAny>>,
    measurement: Py<PyMeasurement>,
    /// The buffers of the measurement's arrays, in the order [`python_controller`] made
    /// them: refilled in place before each call.
    arrays: Vec<PyBuffer<f64>>,
    robot: Py<PyRobot>,
    estimate: LoadEstimate,
}

impl PythonController {
    fn failed(&self, message: String) -> ControlError {
        ControlError::Failed {
            controller: self.label.clone(),
            message,
        }
    }

    /// Copies the measurement and the reference into the Python objects.
    fn fill(&self, py: Python<'_>, measurement: &Measurement, desired: &Desired) -> PyResult<()> {
        let a = &self.arrays;
        a[0].copy_from_slice(py, measurement.q)?;
        a[1].copy_from_slice(py, measurement.qd)?;
        a[2].copy_from_slice(py, desired.q)?;
        a[3].copy_from_slice(py, desired.qd)?;
        a[4].copy_from_slice(py, desired.qdd)?;
        if let Some(last) = measurement.last_step {
            a[5].copy_from_slice(py, &last.q)?;
            a[6].copy_from_slice(py, &last.qd)?;
            a[7].copy_from_slice(py, &last.qdd)?;
            a[8].copy_from_slice(py, &last.torque)?;
        }
        let mut m = self.measurement.borrow_mut(py);
        m.time = measurement.time;
        m.q_values.copy_from_slice(measurement.q);
        let f = desired.feed_in_tool;
        m.feed_in_tool = [f.w, f.i, f.j, f.k];
        m.last = measurement
            .last_step
            .is_some()
            .then(|| m.last_object.clone_ref(py));
        m.desired.borrow_mut(py).cutting = desired.cutting;
        Ok(())
    }
}

/// `out` read from what a Python call returned or was given: a float64 buffer (a numpy
/// array) or any sequence of numbers, of exactly `out.len()` values. The error says what it
/// was ("an array of shape [5], the robot has 6 joints").
fn read_array(value: &Bound<'_, PyAny>, out: &mut [f64]) -> Result<(), String> {
    let py = value.py();
    let n = out.len();
    if let Ok(buffer) = PyBuffer::<f64>::get(value) {
        if buffer.item_count() != n {
            return Err(format!(
                "an array of shape {:?}, the robot has {n} joints",
                buffer.shape()
            ));
        }
        // (n,), (n, 1) or (1, n) hold the joints in one order; (2, 3) for six joints does not.
        if buffer.shape().iter().filter(|&&d| d > 1).count() > 1 {
            return Err(format!(
                "an array of shape {:?}, not a vector of {n} numbers (give shape ({n},))",
                buffer.shape()
            ));
        }
        return buffer
            .copy_to_slice(py, out)
            .map_err(|e| exception_text(py, &e));
    }
    // numpy converts a complex array element by element to float, dropping the imaginary
    // part with only a warning: refuse complex (and any non-numeric) dtypes by name.
    if let Ok(kind) = value
        .getattr("dtype")
        .and_then(|d| d.getattr("kind"))
        .and_then(|k| k.extract::<String>())
    {
        if !matches!(kind.as_str(), "f" | "i" | "u" | "b" | "O") {
            let dtype = value
                .getattr("dtype")
                .map(|d| d.to_string())
                .unwrap_or_default();
            return Err(format!(
                "an array of dtype {dtype}, not {n} real numbers (give a numpy array of float64)"
            ));
        }
    }
    let values: Vec<f64> = value.extract().map_err(|_| {
        let kind = value
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default();
        format!("a {kind}, not {n} numbers (give a numpy array of float64)")
    })?;
    if values.len() != n {
        return Err(format!("{} values, the robot has {n} joints", values.len()));
    }
    out.copy_from_slice(&values);
    Ok(())
}

fn non_finite(values: &[f64]) -> Option<String> {
    values
        .iter()
        .position(|v| !v.is_finite())
        .map(|i| format!("[{i}] = {} (joint {})", values[i], i + 1))
}

impl Controller for PythonController {
    fn name(&self) -> &str {
        &self.label
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        Python::attach(|py| {
            self.fill(py, measurement, desired)
                .map_err(|e| self.failed(exception_text(py, &e)))?;
            let answer = self
                .update
                .call1(py, (self.measurement.clone_ref(py),))
                .map_err(|e| self.failed(format!("update(m) raised {}", exception_text(py, &e))))?;
            read_array(answer.bind(py), torque)
                .map_err(|e| self.failed(format!("update(m) returned {e}")))?;
            if let Some(bad) = non_finite(torque) {
                return Err(self.failed(format!("update(m) returned U{bad}")));
            }
            if let Some(load_estimate) = &self.load_estimate {
                let answer = load_estimate.call0(py).map_err(|e| {
                    self.failed(format!("load_estimate() raised {}", exception_text(py, &e)))
                })?;
                let mut load = std::mem::take(&mut self.estimate.generalized);
                let read = read_array(answer.bind(py), &mut load);
                self.estimate.generalized = load;
                read.map_err(|e| self.failed(format!("load_estimate() returned {e}")))?;
                if let Some(bad) = non_finite(&self.estimate.generalized) {
                    return Err(self.failed(format!("load_estimate() returned Q_hat{bad}")));
                }
                let mut robot = self.robot.borrow_mut(py);
                // The wrench the reported load stands for: NaN where J_E is not square.
                self.estimate.wrench = match robot.services.wrench_of_load(
                    measurement.q,
                    &self.estimate.generalized,
                    measurement.time,
                    &self.label,
                ) {
                    Ok(wrench) => wrench,
                    Err(ControlError::Dimension { .. }) => {
                        LoadEstimate::not_reported(self.n).wrench
                    }
                    Err(e) => return Err(e),
                };
            }
            Ok(())
        })
    }

    fn load_estimate(&self) -> Option<&LoadEstimate> {
        self.load_estimate.as_ref().map(|_| &self.estimate)
    }
}

/// `robot` of `reset(self, robot)`: the robot's size, the gains and the model services.
#[pyclass(name = "Robot", module = "millsim")]
pub struct PyRobot {
    /// Joints.
    #[pyo3(get)]
    n: usize,
    /// The control period, s.
    #[pyo3(get)]
    dt: f64,
    /// `gains.kp`, `gains.kd`: the scenario's (1/s^2, 1/s).
    #[pyo3(get)]
    gains: Py<PyAny>,
    services: ModelServices,
    /// `numpy.empty`, for the answers.
    empty: Py<PyAny>,
}

fn length_error(e: LengthError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The services' inputs read from Python: `N` arguments of n values each.
fn arguments<const N: usize>(
    named: [(&str, &Bound<'_, PyAny>); N],
    n: usize,
) -> PyResult<[Vec<f64>; N]> {
    let mut out: [Vec<f64>; N] = std::array::from_fn(|_| vec![0.0; n]);
    for ((name, value), values) in named.iter().zip(out.iter_mut()) {
        read_array(value, values).map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?;
    }
    Ok(out)
}

impl PyRobot {
    /// A new numpy array of `shape` holding `values`.
    fn answer<'py>(
        &self,
        py: Python<'py>,
        shape: &[usize],
        values: &[f64],
    ) -> PyResult<Bound<'py, PyAny>> {
        let array = self.empty.bind(py).call1((PyTuple::new(py, shape)?,))?;
        PyBuffer::<f64>::get(&array)?.copy_from_slice(py, values)?;
        Ok(array)
    }
}

#[pymethods]
impl PyRobot {
    /// `M(q) qdd + psi(q, qd) + G(q)`, N*m.
    fn rnea<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let [q, qd, qdd] = arguments([("q", q), ("qd", qd), ("qdd", qdd)], self.n)?;
        let mut out = vec![0.0; self.n];
        self.services
            .rnea(&q, &qd, &qdd, &mut out)
            .map_err(length_error)?;
        self.answer(py, &[self.n], &out)
    }

    /// `M(q)`, n x n, kg*m^2.
    fn mass_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let [q] = arguments([("q", q)], self.n)?;
        let n = self.n;
        let mut out = vec![0.0; n * n];
        self.services
            .mass_matrix(&q, &mut out)
            .map_err(length_error)?;
        self.answer(py, &[n, n], &out)
    }

    /// `psi(q, qd) + G(q)`, N*m.
    fn bias<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let [q, qd] = arguments([("q", q), ("qd", qd)], self.n)?;
        let mut out = vec![0.0; self.n];
        self.services
            .bias(&q, &qd, &mut out)
            .map_err(length_error)?;
        self.answer(py, &[self.n], &out)
    }

    /// `G(q)`, N*m.
    fn gravity<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let [q] = arguments([("q", q)], self.n)?;
        let mut out = vec![0.0; self.n];
        self.services.gravity(&q, &mut out).map_err(length_error)?;
        self.answer(py, &[self.n], &out)
    }

    /// `J_E(q)`: 6 x n, rows v_x, v_y, v_z, w_x, w_y, w_z, world axes, at the tool tip.
    fn tool_jacobian<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let [q] = arguments([("q", q)], self.n)?;
        let n = self.n;
        let mut out = vec![0.0; 6 * n];
        self.services
            .tool_jacobian(&q, &mut out)
            .map_err(length_error)?;
        self.answer(py, &[6, n], &out)
    }

    /// The tool frame E in the world at q: a 4 x 4 homogeneous transform (m).
    fn tool_pose<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let [q] = arguments([("q", q)], self.n)?;
        let (position, rotation) = self.services.tool_pose(&q).map_err(length_error)?;
        let r = rotation.to_rotation_matrix();
        let mut out = [0.0; 16];
        for row in 0..3 {
            for col in 0..3 {
                out[4 * row + col] = r[(row, col)];
            }
            out[4 * row + 3] = position[row];
        }
        out[15] = 1.0;
        self.answer(py, &[4, 4], &out)
    }

    /// The paper's `Q_hat = -J_E^T W_hat` (eq. 1's sign: U = M u + psi + G + Q_hat) of the
    /// controller's empirical cutting model at `m.time` and `m.q`: what IDPD compensates.
    fn empirical_load<'py>(
        &mut self,
        py: Python<'py>,
        m: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = m.cast::<PyMeasurement>().map_err(|_| {
            PyTypeError::new_err("empirical_load(m) takes the measurement update(m) was given")
        })?;
        let m = m.borrow();
        let [w, x, y, z] = m.feed_in_tool;
        let feed = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(w, x, y, z));
        let cutting = m.desired.borrow(py).cutting;
        let mut out = vec![0.0; self.n];
        self.services
            .empirical_load(m.time, &m.q_values, feed, cutting, &mut out)
            .map_err(length_error)?;
        self.answer(py, &[self.n], &out)
    }
}

/// `m` of `update(self, m)`: refilled in place at every call (copy what you keep).
#[pyclass(name = "Measurement", module = "millsim")]
pub struct PyMeasurement {
    /// s
    #[pyo3(get)]
    time: f64,
    /// Measured q (through the sensing stage), rad.
    #[pyo3(get)]
    q: Py<PyAny>,
    /// Measured q', rad/s.
    #[pyo3(get)]
    qd: Py<PyAny>,
    /// `None` on the first call, else the previous step (`q`, `qd`, `qdd`, `torque`).
    #[pyo3(get)]
    last: Option<Py<PyLastStep>>,
    last_object: Py<PyLastStep>,
    /// The reference now: `q`, `qd`, `qdd`, `cutting`.
    #[pyo3(get)]
    desired: Py<PyDesired>,
    q_values: Vec<f64>,
    /// R_EF, w x y z: what the empirical load needs of the path.
    feed_in_tool: [f64; 4],
}

/// `m.last`: the previous plant step as IDPD-HC reads it.
#[pyclass(name = "LastStep", module = "millsim")]
pub struct PyLastStep {
    #[pyo3(get)]
    q: Py<PyAny>,
    #[pyo3(get)]
    qd: Py<PyAny>,
    /// The q'' that step produced.
    #[pyo3(get)]
    qdd: Py<PyAny>,
    /// The torque applied during it, N*m.
    #[pyo3(get)]
    torque: Py<PyAny>,
}

/// `m.desired`: the reference at `m.time`.
#[pyclass(name = "Desired", module = "millsim")]
pub struct PyDesired {
    #[pyo3(get)]
    q: Py<PyAny>,
    #[pyo3(get)]
    qd: Py<PyAny>,
    #[pyo3(get)]
    qdd: Py<PyAny>,
    /// Whether the path has the tool cutting now.
    #[pyo3(get)]
    cutting: bool,
}

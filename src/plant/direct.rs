//! The direct bridge: MuJoCo's C entry points (`mj_step1`, `mj_step2`, `mj_step`,
//! `mj_getState`) called from Rust on the very `mjModel` / `mjData` that the Python package
//! compiled and owns, in the very `libmujoco` it loaded. No Python call per step.
//!
//! How the library is found: the `mujoco` package's folder (`mujoco.__file__`) holds
//! `libmujoco.so.<version>`; Python loaded it with `RTLD_LOCAL`, so its symbols are not
//! global. `dlopen(path, RTLD_NOW | RTLD_NOLOAD)` returns the handle of the copy already
//! mapped (and fails rather than load a second one); `dlsym` on it gives the entry points.
//! It is accepted only when `mj_version()` / `mj_versionString()` are the release this file
//! and `mj_guard.c` were checked against ([`CHECKED_MUJOCO_VERSION`]) and equal what the
//! Python package reports (`mujoco.mj_version()`, `mujoco.__version__`): the same library.
//!
//! The objects: `MjModel._address` and `MjData._address` are the C pointers. The arrays the
//! stepping reads and writes are reached through the numpy views of `stepping.rs` (their
//! buffer pointers, taken once), so no struct layout is hard-coded here; `time` is read with
//! `mj_getState(.., mjSTATE_TIME)`.
//!
//! Errors: MuJoCo's `mju_error` must not return, and a `longjmp` must not cross Rust
//! frames. Every direct call therefore goes through `millsim_mj_guarded_steps` of
//! `mj_guard.c`, which sets a recovery point in C and installs (once per process, in front of
//! MuJoCo's current global log handler, with the public `mju_setLogHandler`) a handler that
//! jumps back to it on an error raised during a guarded call, copying the message. The call
//! then returns the message, the plant reports [`PlantError::MujocoFatal`] as the Python path
//! does, and refuses to step until `reset` (`mj_resetData` also rewinds MuJoCo's stack that the
//! jump skipped). Anything else (warnings, errors outside guarded calls) goes on to the
//! previous handler; the Python bindings' own calls install a thread-local handler that takes
//! precedence, so their behaviour is unchanged. The guard is tested once (a guarded
//! `mju_error`) before the first direct step.
//!
//! Callbacks: `import mujoco` (every new `MjData`, in fact) installs a profiling timer in the
//! global `mjcb_time`: it costs about a quarter of a bare `mj_step` on the Table 1 robot
//! (`millsim bench` measures it) and is code of the Python package run without its
//! interpreter. A direct step clears it (`mjcb_time = NULL`, process-wide; only
//! `MjData.timer` statistics are lost). Any other global callback (`mjcb_control`,
//! `mjcb_passive`, ...) would run Python code without the interpreter: the bridge refuses to
//! start, or to reset, while one is set.

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use pyo3::prelude::*;

use super::PlantError;

/// `mj_version()` of the MuJoCo release the direct bridge was checked against (its headers
/// and the log-message layout of `mj_guard.c`): 4.0.1.
pub const CHECKED_MUJOCO_VERSION: i32 = 4_000_001;
/// `mj_versionString()` of that release.
pub const CHECKED_MUJOCO_VERSION_STRING: &str = "4.0.1";

/// `mjSTATE_TIME` of `mjtState` (mjtype.h).
const MJ_STATE_TIME: c_int = 1 << 0;
/// `mjSTATE_QPOS` of `mjtState`.
const MJ_STATE_QPOS: c_int = 1 << 1;
/// Room for an error message: `mjLogMessage.subject` holds 1024 bytes.
const MESSAGE_CAPACITY: usize = 1024;

/// The global callbacks besides `mjcb_time` (mujoco.h). While one is set, a step would call
/// it; the bridge only runs when all are NULL.
const OTHER_CALLBACKS: [&str; 7] = [
    "mjcb_passive",
    "mjcb_control",
    "mjcb_contactfilter",
    "mjcb_sensor",
    "mjcb_act_dyn",
    "mjcb_act_gain",
    "mjcb_act_bias",
];

type StepFn = unsafe extern "C" fn(*const c_void, *mut c_void);
type GetStateFn = unsafe extern "C" fn(*const c_void, *const c_void, *mut f64, c_int);
type VersionFn = unsafe extern "C" fn() -> c_int;
type VersionStringFn = unsafe extern "C" fn() -> *const c_char;
type LogHandler = unsafe extern "C" fn(*const c_void);
type SetLogHandlerFn = unsafe extern "C" fn(Option<LogHandler>) -> Option<LogHandler>;
type MjuErrorFn = unsafe extern "C" fn(*const c_char, ...);
type TimeFn = unsafe extern "C" fn() -> f64;

// src/plant/mj_guard.c, compiled by build.rs.
extern "C" {
    fn millsim_mj_install_guard(set_log_handler: SetLogHandlerFn);
    fn millsim_mj_guarded_steps(
        step: StepFn,
        m: *const c_void,
        d: *mut c_void,
        count: usize,
        message: *mut c_char,
        capacity: usize,
    ) -> c_int;
    fn millsim_mj_guard_self_test(
        mju_error: MjuErrorFn,
        message: *mut c_char,
        capacity: usize,
    ) -> c_int;
}

/// The `libmujoco` of the Python package, opened once per process.
pub(super) struct Library {
    pub path: PathBuf,
    step: StepFn,
    step1: StepFn,
    step2: StepFn,
    get_state: GetStateFn,
    /// `&mjcb_time`.
    timer: *mut Option<TimeFn>,
    /// The timer the Python package installed, for [`Library::set_profiling_timer`].
    python_timer: Option<TimeFn>,
    /// `(name, &mjcb_*)` of [`OTHER_CALLBACKS`].
    callbacks: Vec<(&'static str, *const Option<LogHandler>)>,
}

// SAFETY: the pointers are entry points and global variables of a library that stays mapped
// for the life of the process (the handle is never closed, and Python keeps its own).
unsafe impl Send for Library {}
unsafe impl Sync for Library {}

static LIBRARY: OnceLock<Result<Library, PlantError>> = OnceLock::new();

/// The library, opened and checked on first use (the interpreter must be running and
/// `mujoco` imported, as after any plant load).
pub(super) fn library(py: Python<'_>) -> Result<&'static Library, PlantError> {
    LIBRARY
        .get_or_init(|| Library::open(py))
        .as_ref()
        .map_err(Clone::clone)
}

/// The path of the MuJoCo library the direct bridge calls (opened and checked on first use).
pub fn mujoco_library_path() -> Result<PathBuf, PlantError> {
    super::python_env()?;
    Python::attach(|py| library(py).map(|l| l.path.clone()))
}

/// Puts back (`true`) or clears (`false`) the profiling timer callback `mjcb_time` that
/// `import mujoco` installs, process-wide. A direct step clears it anyway; a new `MjData`
/// (another plant loaded) installs it again when it is clear. For measurements
/// (`millsim bench`): physics does not depend on it.
pub fn set_profiling_timer(on: bool) -> Result<(), PlantError> {
    super::python_env()?;
    // Attached: the timer is the Python package's code, and nothing steps meanwhile.
    Python::attach(|py| library(py).map(|l| l.set_profiling_timer(on)))
}

fn unavailable(detail: impl Into<String>) -> PlantError {
    PlantError::DirectBridge {
        detail: detail.into(),
    }
}

/// Refuses a library whose version is not the one the bridge was checked against.
pub fn check_abi(library: &Path, version: i32, version_string: &str) -> Result<(), PlantError> {
    if version == CHECKED_MUJOCO_VERSION && version_string == CHECKED_MUJOCO_VERSION_STRING {
        Ok(())
    } else {
        Err(PlantError::MujocoAbi {
            library: library.to_path_buf(),
            found: version,
            found_string: version_string.to_owned(),
            checked: CHECKED_MUJOCO_VERSION,
            checked_string: CHECKED_MUJOCO_VERSION_STRING,
        })
    }
}

/// The shared library in the package folder: `libmujoco.so.<version>`, or the only
/// `libmujoco.so*` there.
fn library_file(package_dir: &Path, version: &str) -> Result<PathBuf, PlantError> {
    let exact = package_dir.join(format!("libmujoco.so.{version}"));
    if exact.is_file() {
        return Ok(exact);
    }
    let entries = std::fs::read_dir(package_dir)
        .map_err(|e| unavailable(format!("cannot list {}: {e}", package_dir.display())))?;
    let mut found: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libmujoco.so"))
        })
        .collect();
    found.sort();
    match found.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(unavailable(format!(
            "no libmujoco.so* in the mujoco package folder {}",
            package_dir.display()
        ))),
        many => Err(unavailable(format!(
            "several MuJoCo libraries in {} and none named libmujoco.so.{version}: {}",
            package_dir.display(),
            many.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ))),
    }
}

fn dlerror_text() -> String {
    // SAFETY: dlerror returns NULL or a NUL-terminated string valid until the next dl* call.
    let text = unsafe { libc::dlerror() };
    if text.is_null() {
        "no detail".into()
    } else {
        unsafe { CStr::from_ptr(text) }
            .to_string_lossy()
            .into_owned()
    }
}

/// `dlsym(handle, name)`, non-NULL.
fn symbol(handle: *mut c_void, path: &Path, name: &str) -> Result<*mut c_void, PlantError> {
    let c_name = CString::new(name).map_err(|_| unavailable("symbol name with a NUL byte"))?;
    // SAFETY: handle is a live dlopen handle and c_name a NUL-terminated string.
    let address = unsafe { libc::dlsym(handle, c_name.as_ptr()) };
    if address.is_null() {
        Err(unavailable(format!(
            "{} has no symbol {name} ({})",
            path.display(),
            dlerror_text()
        )))
    } else {
        Ok(address)
    }
}

/// A function symbol as the function pointer type `F` (checked against mujoco.h).
///
/// # Safety
/// `F` must be the symbol's C signature.
unsafe fn function<F: Copy>(handle: *mut c_void, path: &Path, name: &str) -> Result<F, PlantError> {
    assert_eq!(std::mem::size_of::<F>(), std::mem::size_of::<*mut c_void>());
    let address = symbol(handle, path, name)?;
    // SAFETY: a function pointer and a data pointer have the same representation on the
    // platforms dlsym exists on; the caller vouches for the signature.
    Ok(unsafe { std::mem::transmute_copy::<*mut c_void, F>(&address) })
}

impl Library {
    fn open(py: Python<'_>) -> Result<Self, PlantError> {
        let py_err = |during: &str| {
            let during = during.to_owned();
            move |e: PyErr| PlantError::python(py, during, e)
        };
        let mujoco = py.import("mujoco").map_err(py_err("importing mujoco"))?;
        let package_file: String = mujoco
            .getattr("__file__")
            .and_then(|f| f.extract())
            .map_err(py_err("reading mujoco.__file__"))?;
        let package_version: String = mujoco
            .getattr("__version__")
            .and_then(|v| v.extract())
            .map_err(py_err("reading mujoco.__version__"))?;
        let python_mj_version: i32 = mujoco
            .getattr("mj_version")
            .and_then(|f| f.call0()?.extract())
            .map_err(py_err("calling mujoco.mj_version()"))?;
        let package_dir = Path::new(&package_file).parent().ok_or_else(|| {
            unavailable(format!("mujoco.__file__ = {package_file} has no folder"))
        })?;
        let path = library_file(package_dir, &package_version)?;
        let path = std::fs::canonicalize(&path).unwrap_or(path);
        let c_path = CString::new(path.as_os_str().as_bytes())
            .map_err(|_| unavailable(format!("{} contains a NUL byte", path.display())))?;
        // SAFETY: c_path is NUL-terminated; RTLD_NOLOAD only looks the library up.
        let handle = unsafe { libc::dlopen(c_path.as_ptr(), libc::RTLD_NOW | libc::RTLD_NOLOAD) };
        if handle.is_null() {
            return Err(unavailable(format!(
                "{} is not loaded in this process (dlopen with RTLD_NOLOAD: {}): the mujoco package loaded another library",
                path.display(),
                dlerror_text()
            )));
        }
        // SAFETY (all `function` calls): the types are the prototypes of mujoco.h 4.0.1:
        // int mj_version(void); const char* mj_versionString(void);
        // void mj_step(const mjModel*, mjData*) (and step1, step2);
        // void mj_getState(const mjModel*, const mjData*, mjtNum*, int);
        // mjfLogHandler mju_setLogHandler(mjfLogHandler); void mju_error(const char*, ...).
        let version: VersionFn = unsafe { function(handle, &path, "mj_version")? };
        let version_string: VersionStringFn =
            unsafe { function(handle, &path, "mj_versionString")? };
        // SAFETY: both take no argument; the string is static in the library.
        let (found, found_string) = unsafe {
            let text = version_string();
            let text = if text.is_null() {
                String::new()
            } else {
                CStr::from_ptr(text).to_string_lossy().into_owned()
            };
            (version(), text)
        };
        check_abi(&path, found, &found_string)?;
        if found != python_mj_version || found_string != package_version {
            return Err(unavailable(format!(
                "{} reports MuJoCo {found_string} ({found}), the Python package {package_version} ({python_mj_version}): not the library the package uses",
                path.display()
            )));
        }
        let step: StepFn = unsafe { function(handle, &path, "mj_step")? };
        let step1: StepFn = unsafe { function(handle, &path, "mj_step1")? };
        let step2: StepFn = unsafe { function(handle, &path, "mj_step2")? };
        let get_state: GetStateFn = unsafe { function(handle, &path, "mj_getState")? };
        let set_log_handler: SetLogHandlerFn =
            unsafe { function(handle, &path, "mju_setLogHandler")? };
        let mju_error: MjuErrorFn = unsafe { function(handle, &path, "mju_error")? };
        let timer = symbol(handle, &path, "mjcb_time")? as *mut Option<TimeFn>;
        let callbacks = OTHER_CALLBACKS
            .iter()
            .map(|name| {
                Ok((
                    *name,
                    symbol(handle, &path, name)? as *const Option<LogHandler>,
                ))
            })
            .collect::<Result<Vec<_>, PlantError>>()?;
        // SAFETY: mjcb_time is a function pointer variable (mjfTime, NULL when unset).
        let python_timer = unsafe { *timer };

        // SAFETY: installs mj_guard.c's handler with MuJoCo's own setter; then one guarded
        // mju_error, which the guard must turn into a return with the message.
        let mut message = vec![0 as c_char; MESSAGE_CAPACITY];
        let caught = unsafe {
            millsim_mj_install_guard(set_log_handler);
            millsim_mj_guard_self_test(mju_error, message.as_mut_ptr(), message.len())
        };
        let text = message_text(&message);
        if caught != 1 || text != "millsim guard self-test" {
            return Err(unavailable(format!(
                "the mju_error guard did not catch its self-test (returned {caught}, message '{text}')"
            )));
        }
        Ok(Self {
            path,
            step,
            step1,
            step2,
            get_state,
            timer,
            python_timer,
            callbacks,
        })
    }

    /// Refuses to run while a global callback other than the timer is set.
    pub fn check_callbacks(&self) -> Result<(), PlantError> {
        for (name, address) in &self.callbacks {
            // SAFETY: a function pointer variable of the library.
            if unsafe { (**address).is_some() } {
                return Err(unavailable(format!(
                    "{name} is set (mujoco.set_{name}?): a step would call it without the Python interpreter"
                )));
            }
        }
        Ok(())
    }

    /// Whether `mjcb_time` is set.
    pub fn profiling_timer(&self) -> bool {
        // SAFETY: a function pointer variable of the library.
        unsafe { (*self.timer).is_some() }
    }

    /// `mjcb_time` = the Python package's timer (`true`) or NULL (`false`), process-wide.
    pub fn set_profiling_timer(&self, on: bool) {
        // SAFETY: as above; writing a function pointer the library only reads. No step runs
        // meanwhile on this thread, and the plant is not shared across threads.
        unsafe { *self.timer = if on { self.python_timer } else { None } }
    }
}

/// The NUL-terminated text in `buffer`.
fn message_text(buffer: &[c_char]) -> String {
    let bytes: Vec<u8> = buffer
        .iter()
        .take_while(|c| **c != 0)
        .map(|c| *c as u8)
        .collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

/// One plant's direct calls: the library, the C addresses of its `mjModel` and `mjData`,
/// and a buffer for an error message.
pub(super) struct DirectCalls {
    library: &'static Library,
    model: *const c_void,
    data: *mut c_void,
    message: Vec<c_char>,
}

// SAFETY: the pointers address the mjModel / mjData owned by the plant's Python objects,
// which the plant keeps alive and only touches through `&mut self`.
unsafe impl Send for DirectCalls {}

impl DirectCalls {
    /// For the Python `MjModel` and `MjData`. Checks that the addresses are those objects:
    /// `mj_getState` through them must give `data.time` and `data.qpos`.
    pub fn new(
        py: Python<'_>,
        model: &Bound<'_, PyAny>,
        data: &Bound<'_, PyAny>,
    ) -> Result<Self, PlantError> {
        let library = library(py)?;
        library.check_callbacks()?;
        let address = |object: &Bound<'_, PyAny>, what: &str| -> Result<usize, PlantError> {
            let address: usize = object
                .getattr("_address")
                .and_then(|a| a.extract())
                .map_err(|e| PlantError::python(py, format!("reading {what}._address"), e))?;
            if address == 0 {
                return Err(unavailable(format!("{what}._address is NULL")));
            }
            Ok(address)
        };
        let calls = Self {
            library,
            model: address(model, "MjModel")? as *const c_void,
            data: address(data, "MjData")? as *mut c_void,
            message: vec![0; MESSAGE_CAPACITY],
        };
        let time: f64 = data
            .getattr("time")
            .and_then(|t| t.extract())
            .map_err(|e| PlantError::python(py, "reading data.time", e))?;
        let qpos: Vec<f64> = data
            .getattr("qpos")
            .and_then(|q| q.call_method0("tolist")?.extract())
            .map_err(|e| PlantError::python(py, "reading data.qpos", e))?;
        let mut state = vec![0.0; qpos.len()];
        // SAFETY: model / data are live; state has nq entries, what mjSTATE_QPOS writes.
        unsafe {
            (library.get_state)(calls.model, calls.data, state.as_mut_ptr(), MJ_STATE_QPOS);
        }
        if calls.time().to_bits() != time.to_bits() || state != qpos {
            return Err(unavailable(
                "mj_getState through MjModel._address / MjData._address does not read the Python MjData",
            ));
        }
        Ok(calls)
    }

    pub fn library(&self) -> &'static Library {
        self.library
    }

    /// `count` calls of `step`, guarded; the error message if MuJoCo failed.
    fn guarded(&mut self, step: StepFn, count: usize) -> Result<(), String> {
        // SAFETY: model / data are live (the plant holds their Python objects); the guard's
        // contract is in mj_guard.c; message has MESSAGE_CAPACITY bytes.
        let failed = unsafe {
            millsim_mj_guarded_steps(
                step,
                self.model,
                self.data,
                count,
                self.message.as_mut_ptr(),
                self.message.len(),
            )
        };
        if failed == 0 {
            Ok(())
        } else {
            Err(message_text(&self.message))
        }
    }

    /// `mj_step1`, with the profiling timer cleared first (see the module docs).
    pub fn step1(&mut self) -> Result<(), String> {
        if self.library.profiling_timer() {
            self.library.set_profiling_timer(false);
        }
        self.guarded(self.library.step1, 1)
    }

    /// `mj_step2`.
    pub fn step2(&mut self) -> Result<(), String> {
        self.guarded(self.library.step2, 1)
    }

    /// `count` calls of `mj_step` in one guarded loop, the timer left as it is.
    pub fn steps(&mut self, count: usize) -> Result<(), String> {
        self.guarded(self.library.step, count)
    }

    /// `mjData.time`.
    pub fn time(&self) -> f64 {
        let mut time = 0.0;
        // SAFETY: one mjtNum is what mjSTATE_TIME writes.
        unsafe { (self.library.get_state)(self.model, self.data, &mut time, MJ_STATE_TIME) };
        time
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_checked_release_is_accepted() {
        let path = Path::new("/x/libmujoco.so.4.0.1");
        assert!(check_abi(path, 4_000_001, "4.0.1").is_ok());
        for (version, text) in [
            (4_000_002, "4.0.2"),
            (4_001_000, "4.1.0"),
            (4_000_001, "4.0.1rc"),
        ] {
            let err = check_abi(path, version, text).unwrap_err();
            let message = err.to_string();
            assert!(
                matches!(err, PlantError::MujocoAbi { found, .. } if found == version),
                "{message}"
            );
            assert!(
                message.contains("4.0.1") && message.contains(text),
                "{message}"
            );
            assert!(message.contains("--bridge python"), "{message}");
        }
    }

    #[test]
    fn messages_stop_at_the_nul() {
        let mut buffer = vec![0 as c_char; 8];
        for (i, b) in b"abc".iter().enumerate() {
            buffer[i] = *b as c_char;
        }
        assert_eq!(message_text(&buffer), "abc");
    }
}

//! The embedded CPython, started once per process so that it *is* the project venv.
//!
//! pyo3's own start-up (`Py_InitializeEx`) ignores venvs: `sys.prefix` stays the base
//! installation and `.pth` files in the venv are never processed. Here the interpreter is
//! initialised from a `PyConfig` whose program name is `<venv>/bin/python`, so CPython finds
//! the venv's `pyvenv.cfg` exactly as the venv's own `python` executable would.
//!
//! After start-up a guard checks what actually got loaded, because a wrong libpython runs
//! silently (see shared/PLATFORM_NOTES.md: pyenv's and Debian's 3.11 share a soname):
//! - `sys.prefix` is the venv;
//! - exactly one libpython is mapped (read from `/proc/self/maps`), it belongs to the
//!   installation the venv was made from (`sys.base_prefix`), and it lies in the `LIBDIR`
//!   recorded by that installation's standard library (`sysconfig`), i.e. core and stdlib
//!   come from one build;
//! - the interpreter's `major.minor` is the one in the libpython soname, the library pyo3
//!   linked at build time;
//! - the interpreter pyo3 was configured with at build time (`PYO3_PYTHON`, set in
//!   `.cargo/config.toml`) belongs to that same installation;
//! - `mujoco` imports, at the version pinned in `python/requirements.txt`.
//!
//! Every failure names the fix (usually `python/setup.sh`).

use std::ffi::{CStr, CString};
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

use pyo3::ffi;
use pyo3::prelude::*;

use super::PlantError;

pub use crate::resources::{venv_path, DEFAULT_VENV};

/// The runtime pins; the start-up guard compares the imported mujoco with its pin.
const RUNTIME_REQUIREMENTS: &str = include_str!("../../python/requirements.txt");

/// The interpreter pyo3 was configured with when this crate was compiled (cargo `[env]`).
const BUILD_PYTHON: Option<&str> = option_env!("PYO3_PYTHON");

/// What the start-up guard found; all paths canonical.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PythonEnv {
    /// The venv (`sys.prefix`).
    pub venv: PathBuf,
    /// The installation the venv was created from (`sys.base_prefix`).
    pub base_prefix: PathBuf,
    /// The libpython mapped into this process.
    pub libpython: PathBuf,
    /// `sys.version`.
    pub python_version: String,
    /// `mujoco.__version__`.
    pub mujoco_version: String,
}

static PYTHON_ENV: OnceLock<Result<PythonEnv, PlantError>> = OnceLock::new();

/// Whether this process's interpreter is a host's (the extension module `millsim._native`
/// loaded by the user's Python) rather than one millsim starts.
static HOSTED: AtomicBool = AtomicBool::new(false);

/// Declares that the interpreter is the host's: called by the extension module when Python
/// imports it, before any plant exists. From then on [`python_env`] starts nothing and checks
/// only `mujoco` and the adapters. One compiled library serves the binary and the extension
/// (the binary links libpython, the extension must not: that is the link step's business,
/// `build.rs`), so the mode is this flag, not a build feature.
pub fn run_in_host_interpreter() {
    HOSTED.store(true, Ordering::SeqCst);
}

/// Starts the interpreter (first call only) and returns what the start-up guard found.
/// Every later call returns the first outcome: CPython cannot be re-initialised.
pub fn python_env() -> Result<&'static PythonEnv, PlantError> {
    let start = || {
        if HOSTED.load(Ordering::SeqCst) {
            start_hosted()
        } else {
            start_embedded(&venv_path())
        }
    };
    let env = if HOSTED.load(Ordering::SeqCst) && PYTHON_ENV.get().is_none() {
        // Two threads of the host may get here at once. The one that starts the check
        // imports modules, and an import lets go of the GIL now and then; were the other
        // waiting for the check while holding the GIL, neither could go on (seen: two
        // threads' first `millsim.run` hung for good). So the wait holds no GIL; the check
        // takes it again itself.
        Python::attach(|py| py.detach(|| PYTHON_ENV.get_or_init(start)))
    } else {
        PYTHON_ENV.get_or_init(start)
    };
    env.as_ref().map_err(Clone::clone)
}

/// Inside the extension module the host interpreter is already running: it is whatever the
/// user started, so only `mujoco` and the adapters' path are checked.
fn start_hosted() -> Result<PythonEnv, PlantError> {
    // SAFETY: Py_IsInitialized may be called at any time.
    if unsafe { ffi::Py_IsInitialized() } == 0 {
        return Err(PlantError::InterpreterInit {
            venv: venv_path(),
            message: "millsim runs as an extension module here: inside a Python interpreter, which it does not start".into(),
        });
    }
    Python::attach(|py| {
        let sys = py
            .import("sys")
            .map_err(|e| PlantError::python(py, "importing sys", e))?;
        let get = |attr: &str| -> Result<String, PlantError> {
            sys.getattr(attr)
                .and_then(|v| v.extract::<String>())
                .map_err(|e| PlantError::python(py, format!("reading sys.{attr}"), e))
        };
        let (prefix, base_prefix, python_version) =
            (get("prefix")?, get("base_prefix")?, get("version")?);
        let mujoco_version = adapters_and_mujoco(py, &sys)?;
        Ok(PythonEnv {
            venv: canonical(Path::new(&prefix)),
            base_prefix: canonical(Path::new(&base_prefix)),
            libpython: PathBuf::new(),
            python_version,
            mujoco_version,
        })
    })
}

/// The binary's interpreter: started here as the project venv's, then guarded.
fn start_embedded(venv: &Path) -> Result<PythonEnv, PlantError> {
    let program = venv.join("bin").join("python");
    if !program.exists() || !venv.join("pyvenv.cfg").is_file() {
        return Err(PlantError::VenvMissing {
            venv: venv.to_path_buf(),
        });
    }
    // SAFETY: Py_IsInitialized may be called at any time.
    if unsafe { ffi::Py_IsInitialized() } == 0 {
        initialize_from_config(venv, &program)?;
    }
    // If something else initialised CPython first, the guard below reports what it is.
    Python::attach(|py| guard(py, venv))
}

/// `Py_InitializeFromConfig` with program name `<venv>/bin/python`, then release the GIL
/// (`PyEval_SaveThread`) so `Python::attach` works from any thread.
fn initialize_from_config(venv: &Path, program: &Path) -> Result<(), PlantError> {
    let init_error = |message: String| PlantError::InterpreterInit {
        venv: venv.to_path_buf(),
        message,
    };
    let program_c = CString::new(program.as_os_str().as_bytes())
        .map_err(|_| init_error(format!("path {} contains a NUL byte", program.display())))?;

    let mut config = std::mem::MaybeUninit::<ffi::PyConfig>::uninit();
    // SAFETY: PyConfig_InitPythonConfig fully initialises the struct it is given; the config
    // is only used through raw pointers until PyConfig_Clear releases its strings, and the
    // interpreter is not yet running, so no other thread can touch CPython meanwhile (callers
    // go through the OnceLock in `python_env`).
    unsafe {
        ffi::PyConfig_InitPythonConfig(config.as_mut_ptr());
        let config = config.as_mut_ptr();
        // As pyo3's own start-up: leave SIGINT to the Rust program.
        (*config).install_signal_handlers = 0;
        let status = ffi::PyConfig_SetBytesString(
            config,
            std::ptr::addr_of_mut!((*config).program_name),
            program_c.as_ptr(),
        );
        if ffi::PyStatus_Exception(status) != 0 {
            ffi::PyConfig_Clear(config);
            return Err(init_error(format!(
                "setting program_name: {}",
                status_message(&status)
            )));
        }
        let status = ffi::Py_InitializeFromConfig(config);
        ffi::PyConfig_Clear(config);
        if ffi::PyStatus_Exception(status) != 0 {
            return Err(init_error(status_message(&status)));
        }
        // The thread state is never restored: pyo3 attaches per call from here on.
        ffi::PyEval_SaveThread();
    }
    Ok(())
}

fn status_message(status: &ffi::PyStatus) -> String {
    let text = |ptr: *const std::ffi::c_char| {
        if ptr.is_null() {
            None
        } else {
            // SAFETY: CPython fills these with static NUL-terminated strings (or NULL).
            Some(
                unsafe { CStr::from_ptr(ptr) }
                    .to_string_lossy()
                    .into_owned(),
            )
        }
    };
    match (text(status.func), text(status.err_msg)) {
        (Some(func), Some(msg)) => format!("{func}: {msg}"),
        (None, Some(msg)) => msg,
        _ => format!("CPython start-up failed (exit code {})", status.exitcode),
    }
}

fn canonical(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

/// The libpython shared objects mapped into this process (canonical, deduplicated).
fn mapped_libpythons() -> Result<Vec<PathBuf>, PlantError> {
    let maps = std::fs::read_to_string("/proc/self/maps").map_err(|e| PlantError::Guard {
        check: "read /proc/self/maps".into(),
        found: e.to_string(),
        fix: "run on Linux with /proc mounted".into(),
    })?;
    let mut found: Vec<PathBuf> = Vec::new();
    for line in maps.lines() {
        // address perms offset dev inode pathname: the path is the sixth field, may hold spaces.
        let Some(path) = line.splitn(6, ' ').nth(5).map(str::trim) else {
            continue;
        };
        let path = Path::new(path);
        let is_libpython = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with("libpython") && n.contains(".so"));
        if is_libpython {
            let path = canonical(path);
            if !found.contains(&path) {
                found.push(path);
            }
        }
    }
    Ok(found)
}

/// `major.minor` from a libpython file name (`libpython3.11.so.1.0` -> `3.11`).
fn soname_version(libpython: &Path) -> Option<String> {
    let name = libpython.file_name()?.to_str()?;
    let rest = name.strip_prefix("libpython")?;
    let version = rest.split(".so").next()?;
    Some(
        version
            .trim_end_matches(|c: char| !c.is_ascii_digit())
            .to_owned(),
    )
}

/// The version pinned for `package` in a requirements text (`package==X`).
fn pinned_version<'a>(requirements: &'a str, package: &str) -> Option<&'a str> {
    requirements.lines().find_map(|line| {
        let line = line.split('#').next()?.trim();
        let (name, version) = line.split_once("==")?;
        name.trim()
            .eq_ignore_ascii_case(package)
            .then_some(version.trim())
    })
}

fn guard(py: Python<'_>, venv: &Path) -> Result<PythonEnv, PlantError> {
    let py_err = |during: &str| {
        let during = during.to_owned();
        move |e: PyErr| PlantError::python(py, during, e)
    };
    let sys = py.import("sys").map_err(py_err("importing sys"))?;
    let get_str = |obj: &Bound<'_, PyAny>, attr: &str| -> Result<String, PlantError> {
        obj.getattr(attr)
            .and_then(|v| v.extract::<String>())
            .map_err(py_err(&format!("reading sys.{attr}")))
    };
    let prefix = PathBuf::from(get_str(&sys, "prefix")?);
    let base_prefix = PathBuf::from(get_str(&sys, "base_prefix")?);
    let python_version = get_str(&sys, "version")?;
    let version_info = sys
        .getattr("version_info")
        .map_err(py_err("reading sys.version_info"))?;
    let version_part = |part: &str| -> Result<u32, PlantError> {
        version_info
            .getattr(part)
            .and_then(|v| v.extract::<u32>())
            .map_err(py_err(&format!("reading sys.version_info.{part}")))
    };
    let (major, minor) = (version_part("major")?, version_part("minor")?);

    let venv = canonical(venv);
    let base_prefix = canonical(&base_prefix);
    if canonical(&prefix) != venv {
        return Err(PlantError::NotInVenv {
            venv,
            prefix: prefix.clone(),
        });
    }

    let libs = mapped_libpythons()?;
    let libpython = match libs.as_slice() {
        [one] => one.clone(),
        [] => {
            return Err(PlantError::Guard {
                check: "libpython mapped into the process".into(),
                found: "none (a statically linked interpreter?)".into(),
                fix: "build with PYO3_PYTHON=/usr/bin/python3.11 (.cargo/config.toml), which links Debian's shared libpython".into(),
            })
        }
        many => {
            return Err(PlantError::Guard {
                check: "exactly one libpython mapped into the process".into(),
                found: many
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                fix: "make sure no other Python is loaded (LD_PRELOAD, LD_LIBRARY_PATH)".into(),
            })
        }
    };
    if !libpython.starts_with(&base_prefix) {
        return Err(PlantError::LibpythonMismatch {
            libpython,
            base_prefix,
            detail: "the loaded libpython is not part of the installation the venv was made from"
                .into(),
        });
    }
    let libdir: Option<String> = py
        .import("sysconfig")
        .and_then(|s| s.getattr("get_config_var")?.call1(("LIBDIR",))?.extract())
        .map_err(py_err("reading sysconfig LIBDIR"))?;
    if let Some(libdir) = libdir {
        if libpython.parent() != Some(canonical(Path::new(&libdir)).as_path()) {
            return Err(PlantError::LibpythonMismatch {
                libpython,
                base_prefix,
                detail: format!(
                    "the standard library was built for a libpython in {libdir}: core and stdlib come from different builds"
                ),
            });
        }
    }
    let runtime_minor = format!("{major}.{minor}");
    if let Some(linked) = soname_version(&libpython) {
        if linked != runtime_minor {
            return Err(PlantError::Guard {
                check: "Python version pyo3 linked (libpython soname)".into(),
                found: format!("linked {linked}, running {runtime_minor}"),
                fix: "rebuild (cargo clean -p pyo3-ffi) and re-run python/setup.sh".into(),
            });
        }
    }
    if let Some(build_python) = BUILD_PYTHON {
        let build_python = canonical(Path::new(build_python));
        if !build_python.starts_with(&base_prefix) {
            return Err(PlantError::Guard {
                check: "interpreter pyo3 was built for (PYO3_PYTHON) is the venv's base interpreter".into(),
                found: format!(
                    "PYO3_PYTHON={} at build time, venv made from {}",
                    build_python.display(),
                    base_prefix.display()
                ),
                fix: "run python/setup.sh (it rebuilds a venv made from another interpreter), or rebuild with PYO3_PYTHON set to the venv's base interpreter".into(),
            });
        }
    }

    let mujoco_version = adapters_and_mujoco(py, &sys)?;
    Ok(PythonEnv {
        venv,
        base_prefix,
        libpython,
        python_version,
        mujoco_version,
    })
}

/// The adapters' directory first on `sys.path`, then `mujoco` at its pinned version; returns
/// that version.
fn adapters_and_mujoco(py: Python<'_>, sys: &Bound<'_, PyModule>) -> Result<String, PlantError> {
    let py_err = |during: &str| {
        let during = during.to_owned();
        move |e: PyErr| PlantError::python(py, during, e)
    };
    // The adapter's directory first on sys.path, then mujoco.
    let adapters = crate::resources::python_dir().display().to_string();
    let path = sys.getattr("path").map_err(py_err("reading sys.path"))?;
    let already: bool = path
        .contains(&adapters)
        .map_err(py_err("reading sys.path"))?;
    if !already {
        path.call_method1("insert", (0, &adapters))
            .map_err(py_err("extending sys.path"))?;
    }
    let mujoco = py.import("mujoco").map_err(|e| PlantError::ModuleImport {
        module: "mujoco".into(),
        message: PlantError::python_message(py, &e),
        fix: "python/setup.sh".into(),
    })?;
    let mujoco_version: String = mujoco
        .getattr("__version__")
        .and_then(|v| v.extract())
        .map_err(py_err("reading mujoco.__version__"))?;
    if let Some(pinned) = pinned_version(RUNTIME_REQUIREMENTS, "mujoco") {
        if pinned != mujoco_version {
            return Err(PlantError::MujocoVersion {
                found: mujoco_version,
                pinned: pinned.to_owned(),
            });
        }
    }
    Ok(mujoco_version)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soname_gives_major_minor() {
        let lib = Path::new("/usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0");
        assert_eq!(soname_version(lib).as_deref(), Some("3.11"));
        let lib = Path::new("/opt/py/lib/libpython3.13t.so");
        assert_eq!(soname_version(lib).as_deref(), Some("3.13"));
    }

    #[test]
    fn pins_are_read_from_requirements() {
        assert_eq!(
            pinned_version(RUNTIME_REQUIREMENTS, "mujoco"),
            Some("4.0.1")
        );
        let text = "# c\nNumPy == 2.4.6  # why\nmujoco-core==4.0.1\n";
        assert_eq!(pinned_version(text, "numpy"), Some("2.4.6"));
        assert_eq!(pinned_version(text, "mujoco"), None);
    }
}

//! Where millsim's own files are, and where its outputs go by default.
//!
//! Two layouts:
//! - **A source build** (the checkout): the built-in models in `<checkout>/models`, the
//!   Python adapters in `<checkout>/python`, default outputs in `<checkout>/logs`; the
//!   checkout's path is compiled in.
//! - **The installed Python package** (a wheel, anywhere): the package carries the same
//!   files in its `data` folder (`millsim/data/models`, `.../python`, `.../include`,
//!   `.../examples`), which `millsim._native` declares at import ([`use_installed`]); default
//!   outputs go to `./logs` of the current directory, and the `millsim` command a child
//!   process runs is `python -m millsim` of that interpreter. Nothing then refers to the
//!   checkout, which may be gone.
//!
//! The layout is chosen once, before any command runs; every path below follows it.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The checkout this crate was compiled from.
const CHECKOUT: &str = env!("MILLSIM_SOURCE_DIR");

/// The installed package's layout, when declared.
#[derive(Debug, Clone)]
struct Installed {
    /// The package's `data` folder.
    data: PathBuf,
    /// The interpreter running the package (`sys.executable`).
    python: PathBuf,
}

static INSTALLED: OnceLock<Installed> = OnceLock::new();

/// Declares the installed package's layout: `data` holds `models/`, `python/`, `include/`
/// and `examples/`; `python` is the interpreter that imported the package. Called by the
/// extension module at import; a second call changes nothing.
pub fn use_installed(data: PathBuf, python: PathBuf) {
    let _ = INSTALLED.set(Installed { data, python });
}

/// Whether the files are the installed package's (not the checkout's).
pub fn installed() -> bool {
    INSTALLED.get().is_some()
}

/// The folder holding `models/`, `python/`, `include/` and `examples/`.
pub fn data_root() -> &'static Path {
    match INSTALLED.get() {
        Some(installed) => &installed.data,
        None => Path::new(CHECKOUT),
    }
}

/// The built-in models (`models/`): the paper's robot and scenario, the studies.
pub fn models_dir() -> PathBuf {
    data_root().join("models")
}

/// The Python side of millsim: the plant adapter `millsim_plant.py`, `pinocchio_ref.py`,
/// the Ray driver, the benchmark scripts.
pub fn python_dir() -> PathBuf {
    data_root().join("python")
}

/// The C header of the plug-in controller interface.
pub fn include_dir() -> PathBuf {
    data_root().join("include")
}

/// The examples (the C controller the bench compiles).
pub fn examples_dir() -> PathBuf {
    data_root().join("examples")
}

/// The built-in scenario: the paper's.
pub fn default_scenario() -> PathBuf {
    models_dir().join("paper_scenario.toml")
}

/// The built-in robot file: the Table 1 robot of the seed paper.
pub fn default_model() -> PathBuf {
    models_dir().join("table1_robot.toml")
}

/// The built-in study: the robustness conditions.
pub fn default_study() -> PathBuf {
    models_dir().join("studies").join("robustness")
}

/// Where outputs go unless told: `<checkout>/logs` in a source build, `./logs` of the
/// current directory in the installed package (never inside the package).
pub fn logs_root() -> PathBuf {
    match INSTALLED.get() {
        Some(_) => PathBuf::from("logs"),
        None => Path::new(CHECKOUT).join("logs"),
    }
}

/// The program and leading arguments that run a `millsim` command in a child process: this
/// executable in a source build, `python -m millsim` in the installed package (where the
/// current executable is the interpreter).
pub fn millsim_command() -> Result<(PathBuf, Vec<OsString>), std::io::Error> {
    match INSTALLED.get() {
        Some(installed) => Ok((
            installed.python.clone(),
            vec![OsString::from("-m"), OsString::from("millsim")],
        )),
        None => Ok((std::env::current_exe()?, Vec::new())),
    }
}

/// The venv a source build's binary runs its embedded interpreter as, when `MILLSIM_VENV`
/// is not set.
pub const DEFAULT_VENV: &str = concat!(env!("MILLSIM_SOURCE_DIR"), "/.venv");

/// The venv path: `MILLSIM_VENV` if set (and not empty; relative to the current
/// directory), else `<checkout>/.venv`.
pub fn venv_path() -> PathBuf {
    let path = match std::env::var_os("MILLSIM_VENV") {
        Some(path) if !path.is_empty() => PathBuf::from(path),
        _ => PathBuf::from(DEFAULT_VENV),
    };
    std::path::absolute(&path).unwrap_or(path)
}

/// The interpreter of millsim's Python side for child processes (the Ray driver): the
/// package's interpreter when installed, else the venv's.
pub fn python_executable() -> PathBuf {
    match INSTALLED.get() {
        Some(installed) => installed.python.clone(),
        None => venv_path().join("bin").join("python"),
    }
}

/// A path as the `&'static str` a command-line default takes (computed once per call
/// site: the layout is fixed before the command line is parsed).
pub fn leak(path: PathBuf) -> &'static str {
    Box::leak(path.display().to_string().into_boxed_str())
}

/// Cached `&'static str` defaults for the command line's `default_value`s.
macro_rules! static_default {
    ($name:ident, $path:expr) => {
        pub fn $name() -> &'static str {
            static TEXT: OnceLock<&'static str> = OnceLock::new();
            TEXT.get_or_init(|| leak($path))
        }
    };
}

/// Command-line defaults as text.
pub mod arg {
    use super::{leak, OnceLock};
    static_default!(default_model, super::default_model());
    static_default!(default_scenario, super::default_scenario());
    static_default!(default_study, super::default_study());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_source_build_finds_the_checkouts_files() {
        // Unit tests run in the source build: nothing declared the package's layout.
        assert!(!installed());
        assert!(
            default_scenario().is_file(),
            "{}",
            default_scenario().display()
        );
        assert!(default_model().is_file());
        assert!(default_study().is_dir());
        assert!(python_dir().join("millsim_plant.py").is_file());
        assert!(include_dir().join("millsim_controller.h").is_file());
        assert_eq!(logs_root(), Path::new(CHECKOUT).join("logs"));
        assert_eq!(arg::default_model(), default_model().display().to_string());
    }
}

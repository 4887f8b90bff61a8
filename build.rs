//! Build steps of the millsim crate. Each is one function called from `main`.

use std::path::{Path, PathBuf};

fn main() {
    let sources = source_dir();
    compile_mujoco_guard(&sources);
    record_git_commit();
    link_libpython();
}

/// The repository's root, where `src/` is: the package's own directory for the millsim
/// package, two levels up for tests/unit, which compiles the same sources for their unit
/// tests. Given to the crate as `MILLSIM_SOURCE_DIR` (what its tests read files of the
/// repository by; `CARGO_MANIFEST_DIR` names the package compiling it).
fn source_dir() -> PathBuf {
    let manifest_dir = PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"),
    );
    let root = manifest_dir
        .ancestors()
        .find(|dir| dir.join("src/lib.rs").is_file() && dir.join("build.rs").is_file())
        .unwrap_or_else(|| {
            panic!(
                "no directory above {} holds src/lib.rs and build.rs",
                manifest_dir.display()
            )
        })
        .to_path_buf();
    println!("cargo:rustc-env=MILLSIM_SOURCE_DIR={}", root.display());
    // The package's optimisation level (0 for tests/unit): the benchmarks among the unit
    // tests refuse to print figures of an unoptimised build.
    let opt_level = std::env::var("OPT_LEVEL").unwrap_or_else(|_| "unknown".to_string());
    println!("cargo:rustc-env=MILLSIM_OPT_LEVEL={opt_level}");
    root
}

/// The binary (and this package's tests and examples) embed CPython, so they link libpython;
/// the Python extension (python/millsim_py) must not, and links the same compiled library.
/// pyo3 is therefore configured as for an extension module everywhere
/// (`PYO3_BUILD_EXTENSION_MODULE` in `.cargo/config.toml`: it then links nothing), and the
/// link is added here, for this package's own executables only (`rustc-link-arg` does not
/// reach dependents). One pyo3 configuration means `maturin build` reuses the crate that
/// `cargo build --release` compiled instead of compiling it a second time. The library is
/// the one of `PYO3_PYTHON`, the interpreter pyo3 is configured with.
fn link_libpython() {
    println!("cargo:rerun-if-env-changed=PYO3_PYTHON");
    let python = std::env::var("PYO3_PYTHON").unwrap_or_else(|_| "python3".to_string());
    let output = std::process::Command::new(&python)
        .args([
            "-c",
            "import sysconfig as s; print(s.get_config_var('LIBDIR')); print(s.get_config_var('LDVERSION'))",
        ])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {python} (PYO3_PYTHON) to find libpython: {e}"));
    let text = String::from_utf8_lossy(&output.stdout);
    let mut lines = text.lines();
    let (Some(lib_dir), Some(version)) = (lines.next(), lines.next()) else {
        panic!(
            "{python} (PYO3_PYTHON) did not print its LIBDIR and LDVERSION: {}",
            String::from_utf8_lossy(&output.stderr)
        );
    };
    println!("cargo:rustc-link-arg=-L{lib_dir}");
    println!("cargo:rustc-link-arg=-lpython{version}");
}

/// The C error guard of the direct MuJoCo bridge (`src/plant/mj_guard.c`, see
/// `src/plant/direct.rs`): the recovery point for `mju_error` must be set in C, because a
/// `longjmp` may not cross Rust frames. It does not link against MuJoCo (it is handed the
/// entry points found at run time), so it builds without the Python venv.
fn compile_mujoco_guard(sources: &Path) {
    let source = sources.join("src/plant/mj_guard.c");
    println!("cargo:rerun-if-changed={}", source.display());
    cc::Build::new()
        .file(&source)
        .std("c11")
        .warnings(true)
        .extra_warnings(true)
        .warnings_into_errors(true)
        .compile("millsim_mj_guard");
}

/// `MILLSIM_GIT_COMMIT`: the commit the binary is built from (`git rev-parse HEAD`), or
/// "unknown" outside a git checkout. The build script reruns when HEAD moves (HEAD, the
/// branch it names, packed refs). Uncommitted changes are not detected: that would need
/// `git status`, which rewrites the index.
fn record_git_commit() {
    let git = |args: &[&str]| -> Option<String> {
        let output = std::process::Command::new("git")
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .ok()?;
        let text = String::from_utf8(output.stdout).ok()?;
        (output.status.success() && !text.trim().is_empty()).then(|| text.trim().to_string())
    };
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=MILLSIM_GIT_COMMIT={commit}");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut watched = Vec::new();
    if let Some(git_dir) = git(&["rev-parse", "--git-dir"]) {
        watched.push(root.join(git_dir).join("HEAD"));
    }
    if let Some(common) = git(&["rev-parse", "--git-common-dir"]) {
        let common = root.join(common);
        if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
            watched.push(common.join(branch));
        }
        watched.push(common.join("packed-refs"));
    }
    // A missing file would make cargo rerun the script on every build.
    for path in watched.iter().filter(|p| p.exists()) {
        println!("cargo:rerun-if-changed={}", path.display());
    }
}

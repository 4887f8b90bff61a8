//! No source file of the project is over 900 lines (issue 22: one job per file): Rust under
//! `src/`, `tests/` and `examples/`, Python and shell under `python/` (the package's sources
//! included, the venv's and the viewer's installed packages not). A file that grows past it
//! is split by its jobs, not let through.

use std::path::{Path, PathBuf};

const MAX_LINES: usize = 900;

/// Every file under `dir` whose name ends with one of `extensions`, skipping `__pycache__`.
fn sources(dir: &Path, extensions: &[&str], found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        // `data/` of the package holds links into models/, python/ and examples/: the files
        // are counted where they live.
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if path.is_symlink() || name == "__pycache__" {
            continue;
        }
        if path.is_dir() {
            sources(&path, extensions, found);
        } else if extensions.iter().any(|e| name.ends_with(e)) {
            found.push(path);
        }
    }
}

#[test]
fn no_source_file_is_over_900_lines() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for dir in ["src", "tests", "examples"] {
        sources(&root.join(dir), &[".rs", ".py", ".c"], &mut files);
    }
    sources(
        &root.join("python"),
        &[".rs", ".py", ".sh", ".c"],
        &mut files,
    );
    assert!(files.len() > 150, "found only {} files", files.len());
    let mut long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let lines = std::fs::read_to_string(f).ok()?.lines().count();
            (lines > MAX_LINES).then(|| format!("{} ({lines} lines)", f.display()))
        })
        .collect();
    long.sort();
    assert!(long.is_empty(), "over {MAX_LINES} lines: {long:?}");
}

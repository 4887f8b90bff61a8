//! An output directory holds the files of one job (`run`, `compare`): the job that claims it
//! replaces the files the previous job wrote there, so `metrics.json`, the logs and the plot
//! beside each other always come from one command.
//!
//! What a job wrote is listed in `DIR/.millsim-outputs`, one file name a line, as each file
//! is published ([`super::publish`]). The next job removes exactly those files (only names of
//! plain files directly in `DIR`: nothing of the user's, no subdirectory), then starts its own
//! list. A log cut off by a killed run (`NAME.incomplete-<pid>`) is never listed: its name
//! says what it is, and it is left for the user.

use super::OutputError;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The list of the last job's files in its output directory.
pub const JOB_FILE: &str = ".millsim-outputs";

/// The job directories this process holds (canonical) and the files written there so far.
static JOBS: Mutex<Vec<(PathBuf, Vec<String>)>> = Mutex::new(Vec::new());

fn io_error(path: &Path, context: &'static str) -> impl FnOnce(std::io::Error) -> OutputError {
    let path = path.to_path_buf();
    move |source| OutputError::Io {
        path,
        context,
        source,
    }
}

/// Starts a job in the locked directory `dir` (canonical): removes the files the previous
/// job listed, and returns their names.
pub(super) fn begin(dir: &Path) -> Result<Vec<String>, OutputError> {
    let list = dir.join(JOB_FILE);
    let previous = match std::fs::read_to_string(&list) {
        Ok(text) => text.lines().map(str::to_string).collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(io_error(&list, "read the previous job's file list")(e)),
    };
    let mut removed = Vec::new();
    for name in previous {
        let plain = !name.is_empty() && !name.contains('/') && name != ".." && name != ".";
        let path = dir.join(&name);
        if plain && path.symlink_metadata().is_ok_and(|m| m.is_file()) {
            std::fs::remove_file(&path)
                .map_err(io_error(&path, "remove the previous job's file"))?;
            removed.push(name);
        }
    }
    write_list(dir, &[])?;
    let mut jobs = JOBS.lock().unwrap_or_else(|e| e.into_inner());
    jobs.retain(|(d, _)| d != dir);
    jobs.push((dir.to_path_buf(), Vec::new()));
    Ok(removed)
}

/// Ends the job in `dir` (its lock released): later writes there are no longer listed.
pub(super) fn end(dir: &Path) {
    let mut jobs = JOBS.lock().unwrap_or_else(|e| e.into_inner());
    jobs.retain(|(d, _)| d != dir);
}

/// Lists `path` among its job's files when it lies directly in a job directory of this
/// process. A list that cannot be written loses nothing but the next job's clean-up, so it
/// does not fail the write.
pub(super) fn record(path: &Path) {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else {
        return;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let Ok(dir) = dir.canonicalize() else {
        return;
    };
    let name = name.to_string_lossy().into_owned();
    let mut jobs = JOBS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((dir, names)) = jobs.iter_mut().find(|(d, _)| *d == dir) {
        if !names.contains(&name) {
            names.push(name);
            let _ = write_list(dir, names);
        }
    }
}

/// `DIR/.millsim-outputs` written whole (temporary, rename).
fn write_list(dir: &Path, names: &[String]) -> Result<(), OutputError> {
    let list = dir.join(JOB_FILE);
    let temp = super::temp_path(&list);
    let mut text = names.join("\n");
    if !text.is_empty() {
        text.push('\n');
    }
    std::fs::write(&temp, text).map_err(io_error(&temp, "write the job's file list"))?;
    std::fs::rename(&temp, &list).map_err(io_error(&list, "write the job's file list"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_replaces_the_files_of_the_previous_one_and_nothing_else() {
        let dir = std::env::temp_dir().join(format!("millsim-job-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        let dir = dir.canonicalize().unwrap();
        std::fs::write(dir.join("mine.txt"), "the user's").unwrap();
        assert!(begin(&dir).unwrap().is_empty());
        for name in ["metrics.json", "idpd.mcap"] {
            super::super::write_file(&dir.join(name), b"first job").unwrap();
        }
        end(&dir);
        // Written after the job ended: not the job's.
        super::super::write_file(&dir.join("later.json"), b"x").unwrap();
        let list = std::fs::read_to_string(dir.join(JOB_FILE)).unwrap();
        assert_eq!(list, "metrics.json\nidpd.mcap\n");
        // A hand-edited list cannot reach outside the directory.
        std::fs::write(dir.join(JOB_FILE), format!("{list}../escape\nsub\n")).unwrap();
        let removed = begin(&dir).unwrap();
        assert_eq!(removed, ["metrics.json", "idpd.mcap"]);
        assert!(dir.join("mine.txt").exists() && dir.join("later.json").exists());
        assert!(dir.join("sub").is_dir());
        super::super::write_file(&dir.join("metrics.json"), b"second job").unwrap();
        end(&dir);
        assert_eq!(
            std::fs::read_to_string(dir.join(JOB_FILE)).unwrap(),
            "metrics.json\n"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

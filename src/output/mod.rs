//! Where a command's files land, and the two guarantees millsim gives about them.
//!
//! - [`lock`]: one command per output directory. A command claims every directory it writes
//!   into ([`OutputDirs::claim`]) before writing anything there; a directory another running
//!   millsim holds is refused with that process's PID and command line. The claim is an
//!   exclusive `flock(2)` on `DIR/.millsim.lock`, which the kernel drops when its holder
//!   exits however it exits, so a killed run never leaves a stale lock behind.
//! - [`atomic`]: a file appears whole or not at all. It is written as `NAME.tmp-<pid>` in its
//!   own directory, flushed to the disk and renamed over `NAME` ([`write_file`]); a reader
//!   sees the old file or the new one, never a mix, and two writers never interleave. The run
//!   log is written as `NAME.incomplete-<pid>` and renamed when finished (see
//!   [`crate::log::writer`]): a name ending that way is a run that was cut off.
//!
//! - [`job`]: the files of one job. A `run` or `compare` that claims its output directory
//!   ([`OutputDirs::claim_job`]) replaces the files the previous job listed there.
//!
//! Why both: the lock tells the user at once that two commands compete for a directory (an
//! atomic rename alone would keep the files whole but silently keep the last run's); the
//! atomic write keeps files whole where no lock reaches (two commands naming the same
//! `--csv` file, a reader opening `metrics.json` while it is replaced).

pub mod atomic;
pub mod job;
pub mod lock;

pub use atomic::{check_replaceable, incomplete_path, publish, temp_path, write_file};
pub use lock::{check_file_path, DirLock, OutputDirs, LOCK_FILE};

use std::path::PathBuf;

/// Errors at the output boundary: claiming a directory, writing a file into it.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error(
        "the output directory {} is in use by {owner}: two commands writing into one directory \
         would overwrite each other's files. Wait for it to end, or give this command another \
         directory ({flag})",
        dir.display()
    )]
    Busy {
        dir: PathBuf,
        /// Who holds it, as the lock file records it ("millsim PID 4242: `millsim run ...`").
        owner: String,
        /// The option that chooses the directory (`--out`, `--log`, ...).
        flag: &'static str,
    },
    #[error("{flag} {}: cannot write a file there: {reason}", path.display())]
    NotAFile {
        path: PathBuf,
        flag: &'static str,
        reason: String,
    },
    #[error("{}: cannot {context}: {source}{}", path.display(), atomic::disk_hint(source))]
    Io {
        path: PathBuf,
        context: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "cannot write {} (through {}): {context}: {source}{}; the previous {} (if any) is unchanged",
        path.display(),
        temp.display(),
        atomic::disk_hint(source),
        path.display()
    )]
    Write {
        /// The file asked for.
        path: PathBuf,
        /// The temporary file it was being written as (removed again).
        temp: PathBuf,
        context: &'static str,
        #[source]
        source: std::io::Error,
    },
}

/// Why `name` cannot be the name of a default output directory `logs/<name>` (a scenario's or
/// a sweep's name), or `None`: the name must stay one directory inside `logs/`.
pub fn directory_name_refusal(name: &str) -> Option<&'static str> {
    if name.is_empty() || name.trim().is_empty() {
        Some("must not be empty: it names the default output directory logs/<name>")
    } else if name.contains('/') || name.contains('\\') || name.contains('\0') {
        Some(
            "must be one directory name (no '/', '\\' or NUL): it names the default output \
             directory logs/<name>; give --out DIR to write elsewhere",
        )
    } else if name == "." || name == ".." {
        Some("must not be '.' or '..': it names the default output directory logs/<name>")
    } else {
        None
    }
}

/// Makes a write over the process's file size limit (`ulimit -f`) an error instead of death.
///
/// Past the limit the kernel sends SIGXFSZ, whose default action kills the process before it
/// can say which file or finish its log; ignored, the write fails with EFBIG and the error
/// names the file. Call once at start-up, before any thread is spawned.
pub fn ignore_file_size_signal() {
    // SAFETY: setting a signal's disposition to SIG_IGN installs no handler code; it is
    // async-signal-safe and has no precondition.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}

/// A closed stdout (`millsim report LOG | head`) ends the process quietly, as it ends any
/// Unix tool, instead of a panic with a backtrace from `println!` (Rust ignores SIGPIPE).
/// Files being written then keep their temporary names, never the final one.
pub fn default_broken_pipe_signal() {
    // SAFETY: restores the default disposition; no handler code, no precondition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(test)]
mod tests {
    use super::directory_name_refusal;

    #[test]
    fn a_default_output_name_stays_one_directory_in_logs() {
        for good in ["paper", "robustness study", "sweep-1.v2", "ünï"] {
            assert_eq!(directory_name_refusal(good), None, "{good}");
        }
        for bad in [
            "",
            " ",
            "/tmp/x",
            "../../tmp",
            "a/b",
            "..",
            ".",
            "a\\b",
            "a\0b",
        ] {
            assert!(directory_name_refusal(bad).is_some(), "{bad:?}");
        }
    }
}

//! One command per output directory: an exclusive advisory lock on `DIR/.millsim.lock`.
//!
//! The lock is `flock(LOCK_EX | LOCK_NB)` on the open lock file. The kernel holds it for the
//! open file and drops it when the file is closed, which happens when the process exits for
//! any reason (a clean end, Ctrl-C, SIGKILL, a crash): there is never a stale lock to clean
//! up, whatever the file's contents say. The file records its holder's PID and command line
//! (TOML) so that a refused command can name it.
//!
//! The holder removes the file when it lets go, so a finished directory holds only outputs.
//! That opens one race, closed here: a second process may open the file just before the
//! holder removes it and lock the removed file after the holder closes it. So a process that
//! gets the lock checks that its open file is still the one at `DIR/.millsim.lock` (same
//! device and inode) and otherwise starts again with the file now there.
//!
//! The lock is advisory: it binds millsim processes (of this version or later), not other
//! programs writing into the directory.

use super::OutputError;
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::unix::fs::MetadataExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

/// The lock file's name in an output directory.
pub const LOCK_FILE: &str = ".millsim.lock";

/// Attempts to lock a file that its holder keeps replacing (removing on release, another
/// process creating it again); each round needs another process to come and go in between,
/// so more than a few rounds means something else is wrong.
const ATTEMPTS: usize = 20;

/// What the lock file records about its holder.
#[derive(Debug, Serialize, Deserialize)]
struct Owner {
    pid: u32,
    command: String,
    /// Whether the holder owns the directories below this one too (a job's or a sweep's
    /// output directory), not only the files it writes here (the directory of a `--csv`).
    #[serde(default)]
    tree: bool,
}

impl Owner {
    fn this_process() -> Self {
        Self {
            pid: std::process::id(),
            command: std::env::args_os()
                .map(|a| a.to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join(" "),
            tree: false,
        }
    }

    /// "millsim PID 4242 (`millsim run --out D`)", or what is known when the file does not
    /// (yet) hold a record: its holder writes it just after taking the lock.
    fn describe(text: &str) -> String {
        match toml::from_str::<Owner>(text) {
            Ok(o) if o.pid == std::process::id() => {
                format!("this very process (PID {}: `{}`)", o.pid, o.command)
            }
            Ok(o) => format!("millsim PID {} (`{}`)", o.pid, o.command),
            Err(_) => "another millsim (it has not recorded its PID yet)".into(),
        }
    }
}

/// An exclusive lock on one directory, held until dropped (or the process exits).
#[derive(Debug)]
pub struct DirLock {
    /// The directory, canonical (so that two spellings of one directory are one lock).
    dir: PathBuf,
    path: PathBuf,
    /// Open for as long as the lock is held: closing it releases the lock.
    file: File,
}

impl DirLock {
    /// Locks `dir` (which must exist), or fails naming the process holding it. `flag` is the
    /// option that chose the directory, for the message.
    pub fn acquire(dir: &Path, flag: &'static str) -> Result<Self, OutputError> {
        let path = dir.join(LOCK_FILE);
        let io_error = |context: &'static str| {
            let path = path.clone();
            move |source| OutputError::Io {
                path,
                context,
                source,
            }
        };
        for _ in 0..ATTEMPTS {
            // Rust opens files with O_CLOEXEC: no child process inherits (and so holds) it.
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(io_error("open the lock file (is the directory writable?)"))?;
            // SAFETY: flock on a descriptor we own and keep open; no memory is involved.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let error = std::io::Error::last_os_error();
                match error.raw_os_error() {
                    Some(libc::EWOULDBLOCK) => {
                        let mut text = String::new();
                        // Unreadable: described as not recorded yet.
                        let _ = file.read_to_string(&mut text);
                        return Err(OutputError::Busy {
                            dir: dir.to_path_buf(),
                            owner: Owner::describe(&text),
                            flag,
                        });
                    }
                    Some(libc::EINTR) => continue,
                    _ => {
                        return Err(io_error(
                            "lock the lock file (does this file system support flock?)",
                        )(error))
                    }
                }
            }
            if !is_same_file(&file, &path) {
                // Locked a file its last holder removed meanwhile: try the one there now.
                continue;
            }
            let record = toml::to_string(&Owner::this_process()).unwrap_or_default();
            file.set_len(0)
                .and_then(|()| file.seek(SeekFrom::Start(0)))
                .and_then(|_| file.write_all(record.as_bytes()))
                .map_err(io_error("record this process in the lock file"))?;
            return Ok(Self {
                dir: dir.to_path_buf(),
                path,
                file,
            });
        }
        Err(io_error("lock the lock file")(std::io::Error::other(
            format!("it was replaced {ATTEMPTS} times while being locked"),
        )))
    }

    /// The directory locked.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Records that this process owns the directories below this one too, so that another
    /// millsim refuses to write into them ([`OutputDirs::claim`]).
    fn hold_tree(&mut self) -> Result<(), OutputError> {
        let record = toml::to_string(&Owner {
            tree: true,
            ..Owner::this_process()
        })
        .unwrap_or_default();
        self.file
            .set_len(0)
            .and_then(|()| self.file.seek(SeekFrom::Start(0)))
            .and_then(|_| self.file.write_all(record.as_bytes()))
            .map_err(|source| OutputError::Io {
                path: self.path.clone(),
                context: "record this process in the lock file",
                source,
            })
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        // Removed while still held (the file closes after this), and only if it is still
        // ours: a command may have removed its whole directory already (`check` removes its
        // scratch directory).
        if is_same_file(&self.file, &self.path) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Refuses a `flag` path that cannot become a file: an existing directory, something that is
/// not a regular file (a device, a FIFO, a symbolic link: a write would replace it), a name
/// ending in `/` (or `.`, `..`), or a file in a directory that does not exist.
pub fn check_file_path(file: &Path, flag: &'static str) -> Result<(), OutputError> {
    let refuse = |reason: String| OutputError::NotAFile {
        path: file.to_path_buf(),
        flag,
        reason,
    };
    let text = file.as_os_str().to_string_lossy();
    if file.is_dir() {
        let example = match flag {
            "--plot" => "fig7.png",
            "--json" => "report.json",
            "--junit" => "report.xml",
            "--csv" => "table.csv",
            "--markdown" => "table.md",
            _ => "run.mcap",
        };
        return Err(refuse(format!(
            "it is a directory; give a file name in it, e.g. {}/{example}",
            file.display()
        )));
    }
    if let Some(reason) = super::atomic::replace_refusal(file) {
        return Err(refuse(reason));
    }
    if text.ends_with('/') || file.file_name().is_none() {
        return Err(refuse("it names no file (it ends in a directory)".into()));
    }
    if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            let what = if dir.exists() {
                "is not a directory"
            } else {
                "does not exist"
            };
            return Err(refuse(format!(
                "its directory {} {what}; create it first or give another path",
                dir.display()
            )));
        }
    }
    Ok(())
}

thread_local! {
    /// Set while this thread runs a sweep's point ([`inside_own_sweep`]).
    static INSIDE_OWN_SWEEP: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` (a sweep's point, in a worker) with the enclosing-directory check off: the
/// point's directory lies in the sweep's output directory, which the sweep holds for its
/// workers.
pub fn inside_own_sweep<T>(f: impl FnOnce() -> T) -> T {
    let before = INSIDE_OWN_SWEEP.with(|flag| flag.replace(true));
    let result = f();
    INSIDE_OWN_SWEEP.with(|flag| flag.set(before));
    result
}

/// Who holds the directory `dir` and the tree below it when it is another process (its
/// record's description), or `None`: no lock file, a lock no one holds, a holder of the
/// directory's own files only, this very process or the one that started it. A shared, non-blocking probe: it never
/// takes the lock from anyone.
fn tree_held_by_another(dir: &Path) -> Option<String> {
    let path = dir.join(LOCK_FILE);
    let mut file = File::open(&path).ok()?;
    // SAFETY: flock on a descriptor we own; no memory is involved.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) } == 0 {
        // SAFETY: as above; the probe's lock is released at once (and with the file).
        unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_UN) };
        return None;
    }
    let mut text = String::new();
    let _ = file.read_to_string(&mut text);
    // SAFETY: getppid(2) has no preconditions and cannot fail.
    let parent = unsafe { libc::getppid() } as u32;
    match toml::from_str::<Owner>(&text) {
        // Ours, our parent's (a millsim that started this one to write there: `bench`'s
        // memory probe, a sweep's local worker), or held for its own files only.
        Ok(owner) if owner.pid == std::process::id() || owner.pid == parent || !owner.tree => None,
        Ok(_) => Some(Owner::describe(&text)),
        // Held, not recorded yet (its holder writes the record just after locking).
        Err(_) => None,
    }
}

/// Whether the open `file` is the file at `path` now.
fn is_same_file(file: &File, path: &Path) -> bool {
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// The directories one command writes into, each locked until this is dropped.
#[derive(Debug, Default)]
pub struct OutputDirs {
    held: Vec<DirLock>,
    /// The held directories that are a job's ([`OutputDirs::claim_job`]), canonical.
    jobs: Vec<PathBuf>,
}

impl Drop for OutputDirs {
    fn drop(&mut self) {
        for dir in &self.jobs {
            super::job::end(dir);
        }
    }
}

impl OutputDirs {
    /// Creates `dir` if missing and locks it, unless this command holds it already; fails
    /// when another process holds it. `flag` is the option that chose it, for the message.
    pub fn claim(&mut self, dir: &Path, flag: &'static str) -> Result<(), OutputError> {
        let io_error = |context: &'static str| {
            move |source| OutputError::Io {
                path: dir.to_path_buf(),
                context,
                source,
            }
        };
        std::fs::create_dir_all(dir).map_err(io_error("create the output directory"))?;
        let canonical = dir
            .canonicalize()
            .map_err(io_error("resolve the output directory"))?;
        // flock locks belong to an open file, not to a process: locking the directory a
        // second time here would refuse this very command.
        if self.held.iter().any(|lock| lock.dir == canonical) {
            return Ok(());
        }
        // A directory inside one another millsim holds is that command's (a sweep's point,
        // a run's subdirectory): writing there would mix with its files.
        if !INSIDE_OWN_SWEEP.with(std::cell::Cell::get) {
            for enclosing in canonical.ancestors().skip(1) {
                if let Some(owner) = tree_held_by_another(enclosing) {
                    return Err(OutputError::Busy {
                        dir: enclosing.to_path_buf(),
                        owner,
                        flag,
                    });
                }
            }
        }
        let lock = DirLock::acquire(&canonical, flag).map_err(|error| match error {
            // In the user's spelling of the directory.
            OutputError::Busy { owner, flag, .. } => OutputError::Busy {
                dir: dir.to_path_buf(),
                owner,
                flag,
            },
            other => other,
        })?;
        self.held.push(lock);
        Ok(())
    }

    /// [`OutputDirs::claim`], and the directory becomes this job's: the files the previous job
    /// wrote there are removed (their names returned), and the files written there from now
    /// on are listed for the next ([`super::job`]).
    pub fn claim_job(
        &mut self,
        dir: &Path,
        flag: &'static str,
    ) -> Result<Vec<String>, OutputError> {
        self.claim_tree(dir, flag)?;
        let canonical = dir.canonicalize().map_err(|source| OutputError::Io {
            path: dir.to_path_buf(),
            context: "resolve the output directory",
            source,
        })?;
        if self.jobs.contains(&canonical) {
            return Ok(Vec::new());
        }
        let removed = super::job::begin(&canonical)?;
        self.jobs.push(canonical);
        Ok(removed)
    }

    /// [`OutputDirs::claim`], and the directories below `dir` become this command's too: another
    /// millsim is refused there (a job's, a sweep's output directory).
    pub fn claim_tree(&mut self, dir: &Path, flag: &'static str) -> Result<(), OutputError> {
        self.claim(dir, flag)?;
        let canonical = dir.canonicalize().map_err(|source| OutputError::Io {
            path: dir.to_path_buf(),
            context: "resolve the output directory",
            source,
        })?;
        match self.held.iter_mut().find(|lock| lock.dir == canonical) {
            Some(lock) => lock.hold_tree(),
            None => Ok(()),
        }
    }

    /// Claims the directory `file` is written into (the current one for a bare name), after
    /// checking that `file` names a file that can be written there: not an existing directory,
    /// not a path ending in a separator, and in a directory that exists. Checked before the
    /// command runs, so a run is never simulated only to fail at its end, and nothing is ever
    /// written beside a directory the user named as the file (`DIR.incomplete-<pid>`).
    pub fn claim_parent_of(&mut self, file: &Path, flag: &'static str) -> Result<(), OutputError> {
        check_file_path(file, flag)?;
        match file.parent() {
            Some(dir) if !dir.as_os_str().is_empty() => self.claim(dir, flag),
            _ => self.claim(Path::new("."), flag),
        }
    }

    /// Claims the directory of every file given (`(path, flag)`, `None` for an option not
    /// given), each checked as [`OutputDirs::claim_parent_of`] does: for a command whose
    /// outputs are single files (`forces --csv`, `diff --json`, ...), before it computes.
    pub fn for_files(files: &[(Option<&Path>, &'static str)]) -> Result<Self, OutputError> {
        let mut outputs = Self::default();
        for (file, flag) in files {
            if let Some(file) = file {
                outputs.claim_parent_of(file, flag)?;
            }
        }
        Ok(outputs)
    }

    /// The directories held, canonical.
    pub fn dirs(&self) -> impl Iterator<Item = &Path> {
        self.held.iter().map(DirLock::dir)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("millsim-lock-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_held_directory_is_refused_naming_the_holder_and_freed_on_drop() {
        let dir = scratch("held");
        let mut first = OutputDirs::default();
        first.claim(&dir, "--out").unwrap();
        // Claiming again through the same set is a no-op, not a conflict with itself.
        first.claim(&dir.join("."), "--out").unwrap();
        assert_eq!(first.dirs().count(), 1);
        let record = std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap();
        assert!(
            record.contains(&format!("pid = {}", std::process::id())),
            "{record}"
        );

        // Another open file of the lock (as another process would have) is refused.
        let message = OutputDirs::default()
            .claim(&dir, "--out")
            .unwrap_err()
            .to_string();
        assert!(
            message.contains(&format!("PID {}", std::process::id())),
            "{message}"
        );
        assert!(message.contains("--out"), "{message}");
        assert!(message.contains(&dir.display().to_string()), "{message}");

        drop(first);
        assert!(!dir.join(LOCK_FILE).exists(), "the lock file is removed");
        OutputDirs::default().claim(&dir, "--out").unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_lock_file_left_behind_is_no_lock() {
        // What a killed holder leaves: the file and its record, but no flock.
        let dir = scratch("stale");
        std::fs::write(dir.join(LOCK_FILE), "pid = 1\ncommand = \"millsim run\"\n").unwrap();
        let mut dirs = OutputDirs::default();
        dirs.claim(&dir, "--out").unwrap();
        let record = std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap();
        assert!(
            record.contains(&format!("pid = {}", std::process::id())),
            "{record}"
        );
        drop(dirs);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_directory_removed_under_the_lock_is_no_error() {
        let dir = scratch("removed");
        let mut dirs = OutputDirs::default();
        dirs.claim(&dir.join("out"), "--out").unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        drop(dirs);
    }

    #[test]
    fn an_unrecorded_holder_is_described_as_such() {
        assert!(Owner::describe("").contains("not recorded"));
        assert_eq!(
            Owner::describe("pid = 7\ncommand = \"millsim run --out D\"\n"),
            "millsim PID 7 (`millsim run --out D`)"
        );
    }
}

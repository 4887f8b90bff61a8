//! Files that appear whole or not at all: written under a temporary name beside the final
//! one, flushed to the disk (`fsync`), then renamed over it.
//!
//! `rename(2)` within one directory replaces the name in one step: a reader opens the old file
//! or the new one, never a half-written one, and two processes writing the same file each
//! write their own temporary (its name holds the PID), so their bytes never interleave; the
//! last rename wins. The temporary is in the same directory because a rename cannot cross
//! file systems. A process killed mid-write leaves `NAME.tmp-<pid>` (never `NAME` half
//! written); anything with that ending is a leftover and may be deleted.

use super::OutputError;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// `DIR/NAME.tmp-<pid>`: where [`write_file`] writes `DIR/NAME` before the rename.
pub fn temp_path(path: &Path) -> PathBuf {
    with_suffix(path, "tmp")
}

/// `DIR/NAME.incomplete-<pid>`: where a run log is written until it is finished (then it is
/// renamed to `DIR/NAME`). The name stays when the run is cut off (killed, or the disk
/// filled up), saying so, and it no longer ends in the extension, so `*.mcap` does not pick
/// it up for a finished log.
pub fn incomplete_path(path: &Path) -> PathBuf {
    with_suffix(path, "incomplete")
}

fn with_suffix(path: &Path, what: &str) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!("{name}.{what}-{}", std::process::id()))
}

/// Why `path` must not be replaced by a file, when something other than a regular file is
/// there: a write ends in a rename over the name, which would replace a device (`/dev/null`),
/// a FIFO or a socket by a plain file, and a symbolic link by a copy (its target untouched).
pub fn replace_refusal(path: &Path) -> Option<String> {
    use std::os::unix::fs::FileTypeExt;
    let kind = path.symlink_metadata().ok()?.file_type();
    let what = if kind.is_file() || kind.is_dir() {
        // A directory is refused by `check_file_path`, which knows the flag's example.
        return None;
    } else if kind.is_symlink() {
        let target = std::fs::read_link(path)
            .map(|t| format!(" to {}", t.display()))
            .unwrap_or_default();
        return Some(format!(
            "it is a symbolic link{target}, which the write would replace by a plain file; \
             give the file it points to, or another name"
        ));
    } else if kind.is_char_device() {
        "a character device"
    } else if kind.is_block_device() {
        "a block device"
    } else if kind.is_fifo() {
        "a FIFO (named pipe)"
    } else if kind.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    };
    Some(format!(
        "it is {what}, which the write would replace by a plain file (outputs are written \
         whole and renamed into place); give the path of a regular file, or a new name"
    ))
}

/// [`replace_refusal`] as an error, for a write whose option is not known here.
pub fn check_replaceable(path: &Path) -> Result<(), OutputError> {
    match replace_refusal(path) {
        Some(reason) => Err(OutputError::NotAFile {
            path: path.to_path_buf(),
            flag: "output",
            reason,
        }),
        None => Ok(()),
    }
}

/// Writes `bytes` to `path` whole: through [`temp_path`], flushed, renamed. On failure the
/// temporary is removed and a previous `path` is left as it was. A `path` that is not a
/// regular file ([`replace_refusal`]) is refused before anything is written.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    check_replaceable(path)?;
    let temp = temp_path(path);
    let error = |context: &'static str| {
        let (path, temp) = (path.to_path_buf(), temp.clone());
        move |source| OutputError::Write {
            path,
            temp,
            context,
            source,
        }
    };
    let result = File::create(&temp)
        .map_err(error("cannot create the temporary file"))
        .and_then(|mut file| {
            file.write_all(bytes)
                .map_err(error("cannot write the temporary file"))?;
            publish(&file, &temp, path)
        });
    if result.is_err() {
        // The temporary holds nothing anyone asked for; a failed removal leaves a file whose
        // name says it is a leftover.
        let _ = std::fs::remove_file(&temp);
    }
    result
}

/// Makes the written file `temp` (open as `file`) the file `path`: flushes its data to the
/// disk, renames it, and flushes the directory entry.
///
/// The data goes to the disk before the rename so that a power cut never leaves `path`
/// naming a file whose blocks were not written (on ext4 and xfs, a rename may reach the disk
/// before the data unless the data is synced first).
pub fn publish(file: &File, temp: &Path, path: &Path) -> Result<(), OutputError> {
    let error = |context: &'static str| {
        move |source| OutputError::Write {
            path: path.to_path_buf(),
            temp: temp.to_path_buf(),
            context,
            source,
        }
    };
    // Checked again at the rename: the name may have become something else meanwhile.
    check_replaceable(path)?;
    file.sync_all()
        .map_err(error("cannot flush the temporary file to the disk"))?;
    std::fs::rename(temp, path).map_err(error("cannot rename the temporary file"))?;
    super::job::record(path);
    // The rename is done and visible; syncing the directory only makes it survive a power
    // cut, and some file systems refuse fsync on a directory (EINVAL): not worth failing for.
    let dir = match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir,
        _ => Path::new("."),
    };
    if let Ok(dir) = File::open(dir) {
        let _ = dir.sync_all();
    }
    Ok(())
}

/// What to do about a full disk or a file size limit, appended to an I/O error's message
/// (empty for other errors).
pub fn disk_hint(error: &std::io::Error) -> &'static str {
    match error.raw_os_error() {
        Some(libc::ENOSPC) => " (the disk is full: free space or write elsewhere, then rerun)",
        Some(libc::EDQUOT) => {
            " (the disk quota is used up: free space or write elsewhere, then rerun)"
        }
        Some(libc::EFBIG) => {
            " (the file reached the process's file size limit: raise `ulimit -f`, then rerun)"
        }
        _ => "",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("millsim-atomic-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn a_file_replaces_the_old_one_whole_and_leaves_no_temporary() {
        let dir = scratch("replace");
        let path = dir.join("metrics.json");
        write_file(&path, b"old").unwrap();
        write_file(&path, b"new and longer").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new and longer");
        assert_eq!(names(&dir), ["metrics.json"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_names_both_files() {
        let dir = scratch("fail");
        let path = dir.join("metrics.json");
        write_file(&path, b"old").unwrap();
        // A directory where the temporary file would go: creating it fails.
        std::fs::create_dir(temp_path(&path)).unwrap();
        let message = write_file(&path, b"new").unwrap_err().to_string();
        assert!(message.contains("metrics.json.tmp-"), "{message}");
        assert!(message.contains("is unchanged"), "{message}");
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn devices_fifos_and_links_are_never_replaced() {
        let dir = scratch("special");
        let fifo = dir.join("pipe");
        let c_path = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path; mkfifo has no other precondition.
        assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o644) }, 0);
        let target = dir.join("real.csv");
        std::fs::write(&target, b"kept").unwrap();
        let link = dir.join("link.csv");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        for (path, what) in [
            (Path::new("/dev/null"), "a character device"),
            (fifo.as_path(), "a FIFO"),
            (link.as_path(), "a symbolic link to"),
        ] {
            let message = write_file(path, b"new").unwrap_err().to_string();
            assert!(message.contains(what), "{message}");
            assert!(message.contains("regular file") || message.contains("points to"));
        }
        use std::os::unix::fs::FileTypeExt;
        assert!(fifo.symlink_metadata().unwrap().file_type().is_fifo());
        assert!(link.symlink_metadata().unwrap().file_type().is_symlink());
        assert!(Path::new("/dev/null")
            .metadata()
            .unwrap()
            .file_type()
            .is_char_device());
        assert_eq!(std::fs::read(&target).unwrap(), b"kept");
        // The file a link points to is an ordinary target.
        write_file(&target, b"new").unwrap();
        assert_eq!(std::fs::read(&link).unwrap(), b"new");
        assert_eq!(names(&dir), ["link.csv", "pipe", "real.csv"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn temporary_names_sit_beside_the_file_and_name_the_process() {
        let pid = std::process::id();
        assert_eq!(
            temp_path(Path::new("out/metrics.json")),
            PathBuf::from(format!("out/metrics.json.tmp-{pid}"))
        );
        assert_eq!(
            incomplete_path(Path::new("out/idpd.mcap")),
            PathBuf::from(format!("out/idpd.mcap.incomplete-{pid}"))
        );
    }

    #[test]
    fn full_disks_and_size_limits_say_what_to_do() {
        let full = std::io::Error::from_raw_os_error(libc::ENOSPC);
        assert!(disk_hint(&full).contains("disk is full"));
        let limit = std::io::Error::from_raw_os_error(libc::EFBIG);
        assert!(disk_hint(&limit).contains("ulimit -f"));
        assert_eq!(disk_hint(&std::io::Error::other("x")), "");
    }
}

//! Every step of a closed-loop run to an MCAP file, and back.
//!
//! One file per controller run (`DIR/<controller>.mcap`, written as
//! `DIR/<controller>.mcap.incomplete-<pid>` and renamed when finished: see [`writer`]).
//! `/step` carries one message per plant step, protobuf-encoded with the schema of
//! `proto/millsim/log.proto` embedded in the file; its groups:
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/step` | `millsim.Step` | time and step number, and the groups below |
//! | `/step.joints` | `millsim.Joints` | q, q', q'' measured; e = q_d - q, e' = q'_d - q' |
//! | `/step.reference` | `millsim.Reference` | q_d, q'_d, q''_d |
//! | `/step.control` | `millsim.Control` | U, Q_hat, W_hat, IDPD-HC's self-check |
//! | `/step.cutting` | `millsim.Cutting` | spindle angle; the true wrench (base and tool axes), Q |
//! | `/step.tool` | `millsim.Tool` | actual and desired tool pose, their error |
//! | `/run/status` | `millsim.RunStatus` | once, at the end: how the run ended |
//! | `/tf` | `foxglove.FrameTransforms` | every link frame, DH frame and the tool (display rate) |
//! | `/scene` | `foxglove.SceneUpdate` | links, tool, workpiece, platform, tool path (once) |
//!
//! The log time of a message is the simulated time of its step in nanoseconds; no payload
//! holds a wall-clock time, so rerunning a scenario writes the same bytes. Metadata records
//! (`millsim`: versions, controller, scenario; `outcome`: how the run ended) and attachments
//! (the MJCF, URDF, robot model and scenario files) make a file self-describing.
//!
//! [`writer`]: the sink the lockstep loop feeds, encoding on a writer thread. [`stream`]: a
//! file read front to back in bounded memory, finished or not; [`digest`]: from that the
//! metrics and the Fig. 7 series; [`read`]: every message kept, for tests; [`diff`]: two
//! files compared step by step, streamed.

pub mod diff;
pub mod digest;
pub mod live;
mod live_server;
pub mod options;
pub mod read;
mod scene;
pub mod schema;
mod step_message;
pub mod stream;
mod websocket;
pub mod writer;

pub use digest::{digest_log, LogDigest};
pub use options::{
    LogAttachment, LogCompression, LogFields, LogSettings, RunEnd, WriterTuning, WrittenLog,
};
pub use read::{read_log, LoggedRun};
pub use stream::{stream_log, LogEnd, LogInfo};
pub use writer::McapLog;

use std::path::{Path, PathBuf};

/// Errors at the log boundary: writing, reading and decoding MCAP files.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{}: {context}: {source}", path.display())]
    Io {
        path: PathBuf,
        context: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: MCAP {context}: {source}", path.display())]
    Mcap {
        path: PathBuf,
        context: &'static str,
        #[source]
        source: mcap::McapError,
    },
    #[error("{}: message {index} on '{topic}' does not decode as {schema}: {message}", path.display())]
    Decode {
        path: PathBuf,
        topic: String,
        schema: String,
        index: usize,
        message: String,
    },
    #[error("{}: {what}", path.display())]
    Content { path: PathBuf, what: String },
    /// Two logs that `millsim diff` cannot compare step by step.
    #[error("cannot compare {} (A) with {} (B): {what}", a.display(), b.display())]
    NotComparable {
        a: PathBuf,
        b: PathBuf,
        what: String,
    },
    #[error("step {step} has a non-finite {field} ({value}): it is not logged")]
    NonFinite {
        step: usize,
        field: &'static str,
        value: f64,
    },
    #[error("{}: the log writer stopped: {detail}", path.display())]
    WriterStopped { path: PathBuf, detail: String },
    /// Writing the log failed part way (a full disk, the file size limit, an I/O error): the
    /// file was cut back to its last complete chunk and ended there (see [`writer`]).
    #[error("{}", cut_message(path, *steps_kept, cause, not_ended.as_ref()))]
    Cut {
        /// The file as left (its incomplete name).
        path: PathBuf,
        /// Steps in the complete chunks kept: steps 0 to `steps_kept - 1`.
        steps_kept: u64,
        #[source]
        cause: Box<LogError>,
        /// Why the cut file could not be ended, if it could not (then only a streaming
        /// reader reads its complete chunks).
        not_ended: Option<std::io::Error>,
    },
    /// The finished log could not be put in place (flushed to the disk, renamed).
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}

/// The first I/O error in `error`'s chain of causes (the mcap crate's own message for one
/// does not say which).
fn io_error_in<'a>(error: &'a (dyn std::error::Error + 'static)) -> Option<&'a std::io::Error> {
    let mut next = Some(error);
    while let Some(e) = next {
        if let Some(io) = e.downcast_ref::<std::io::Error>() {
            return Some(io);
        }
        next = e.source();
    }
    None
}

fn cut_message(
    path: &Path,
    steps_kept: u64,
    cause: &LogError,
    not_ended: Option<&std::io::Error>,
) -> String {
    let hint = |io| crate::output::atomic::disk_hint(io);
    let why = match (cause, io_error_in(cause)) {
        // The mcap crate's message for an I/O error leaves out the error itself: say it
        // instead of that message.
        (LogError::Mcap { path, context, .. }, Some(io)) => {
            format!("{}: MCAP {context}: {io}{}", path.display(), hint(io))
        }
        (_, Some(io)) => format!("{cause}{}", hint(io)),
        (_, None) => cause.to_string(),
    };
    let held = match steps_kept {
        0 => "no step yet, only the run's metadata and attachments".to_string(),
        n => format!("steps 0 to {}", n - 1),
    };
    let kept = match not_ended {
        None => format!(
            "the log is cut after its last complete chunk and ended there: {} holds {held}; \
             any MCAP reader reads it, but it has no summary, which `millsim report` needs \
             (`mcap recover` writes a copy with one)",
            path.display()
        ),
        Some(e) => format!(
            "the log {} could not be ended after its last complete chunk ({e}): its complete \
             chunks ({held}) read with a streaming reader or `mcap recover`",
            path.display()
        ),
    };
    format!("{why}; {kept}")
}

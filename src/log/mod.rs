//! Every step of a closed-loop run to an MCAP file, and back.
//!
//! One file per controller run (`DIR/<controller>.mcap`). `/step` carries one message per
//! plant step, protobuf-encoded with the schema of `proto/millsim/log.proto` embedded in the
//! file; its groups:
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
//! [`writer`]: the sink the lockstep loop feeds, encoding on a writer thread. [`read`]: a
//! file back into messages, metrics and the Fig. 7 series.

pub mod read;
mod scene;
pub mod schema;
pub mod writer;

pub use read::{read_log, LoggedRun};
pub use writer::{LogAttachment, LogCompression, LogSettings, McapLog, RunEnd, WrittenLog};

use std::path::PathBuf;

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
    #[error("step {step} has a non-finite {field} ({value}): it is not logged")]
    NonFinite {
        step: usize,
        field: &'static str,
        value: f64,
    },
    #[error("{}: the log writer stopped: {detail}", path.display())]
    WriterStopped { path: PathBuf, detail: String },
}

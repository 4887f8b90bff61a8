//! How a log is written: the choices of the command line (compression, fields), the writer's
//! tuning, what a log is made from besides the steps, and what a finished one reports. Data
//! only; the writer ([`super::writer`]) acts on it.

use crate::emit::Scene;
use crate::model::RobotModel;
use mcap::Compression;
use nalgebra::Vector3;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Uncompressed chunk size, at most, bytes: about 0.1 s of the paper's run (0.1 ms steps).
pub const CHUNK_MAX_BYTES: u64 = 1 << 20;
/// zstd level when zstd is chosen: 1, the fastest the mcap crate takes (3 costs 40% more
/// for 4% smaller files on these doubles).
pub const ZSTD_LEVEL: u32 = 1;

/// How chunks are compressed. The logged doubles hardly compress (lz4 keeps 88% of the
/// bytes, zstd 80%), and compression is most of the writer thread's work, so the default is
/// none: the only choice whose writer CPU per step stays under a bare `mj_step` (about 1.7-2
/// us of CPU here). Measured per step of the paper's run (`writer_options` below, and
/// `millsim bench`; figures and commands in docs/benchmarks.md): none 997 bytes, 1.3-1.5 us;
/// lz4 873 bytes, 3.3-5.4 us; zstd level 1 798 bytes, ~4.2 us; level 3 749 bytes, ~6.9 us.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LogCompression {
    Lz4,
    Zstd,
    /// The default.
    #[default]
    None,
}

impl LogCompression {
    pub const NAMES: [&'static str; 3] = ["lz4", "zstd", "none"];

    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "lz4" => Some(Self::Lz4),
            "zstd" => Some(Self::Zstd),
            "none" => Some(Self::None),
            _ => None,
        }
    }

    pub(super) fn mcap(self) -> Option<Compression> {
        match self {
            Self::Lz4 => Some(Compression::Lz4),
            Self::Zstd => Some(Compression::Zstd),
            Self::None => None,
        }
    }
}

/// Which fields of a step `/step` holds (`--log-fields`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LogFields {
    /// Every field of `proto/millsim/log.proto`.
    #[default]
    Full,
    /// What the metrics and the Fig. 7 plot need, and the controller's output: q, e, U, the
    /// estimated and true load (Q_hat, W_hat, Q, W), IDPD-HC's self-check and the tool
    /// error (vector and norm, position and orientation). Left out: q', q'', e', the
    /// measured state, the reference, the spindle angle, the wrench in tool axes, the tool
    /// poses, the identified coefficients (the groups stay, with fewer fields).
    Lean,
}

impl LogFields {
    pub const NAMES: [&'static str; 2] = ["full", "lean"];

    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "full" => Some(Self::Full),
            "lean" => Some(Self::Lean),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Full => "full",
            Self::Lean => "lean",
        }
    }
}

/// What a log file is made from besides the steps.
pub struct LogSettings {
    /// The finished log (written as [`output::incomplete_path`] of it until then).
    pub path: PathBuf,
    /// The robot (for the link frames on `/tf` and the geometry on `/scene`).
    pub model: RobotModel,
    /// Tool, workpiece and platform drawn on `/scene`.
    pub scene: Scene,
    /// The tool tip's desired path, base frame, m: a line on `/scene`.
    pub tool_path: Vec<Vector3<f64>>,
    pub plant_dt_s: f64,
    pub planned_steps: usize,
    /// The `millsim` metadata record (versions, controller, scenario; no wall-clock time).
    pub metadata: BTreeMap<String, String>,
    pub attachments: Vec<LogAttachment>,
    pub compression: LogCompression,
    /// One `/step` message every this many plant steps (1: every step), from step 0.
    pub every: u64,
    pub fields: LogFields,
    /// Chunk size and zstd level: the defaults except where the writer's options are
    /// measured (`writer_options` below).
    pub tuning: WriterTuning,
}

/// The knobs of the MCAP writer that the command line does not offer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WriterTuning {
    /// Uncompressed chunk size, at most, bytes.
    pub chunk_max_bytes: u64,
    /// zstd level, when zstd is chosen (1 to 19 in the mcap crate).
    pub zstd_level: u32,
}

impl Default for WriterTuning {
    fn default() -> Self {
        Self {
            chunk_max_bytes: CHUNK_MAX_BYTES,
            zstd_level: ZSTD_LEVEL,
        }
    }
}

/// A file attached to the log (log and create time 0: no wall clock in the file).
pub struct LogAttachment {
    pub name: String,
    pub media_type: String,
    pub data: Vec<u8>,
}

/// How the run ended, as the log records it.
#[derive(Clone, Debug, Default)]
pub struct RunEnd {
    /// "completed", "interrupted", "diverged" or "error".
    pub outcome: String,
    pub detail: String,
    /// Further keys of the `outcome` metadata (`chatter`: the run's chatter metrics as JSON).
    pub summary: BTreeMap<String, String>,
}

/// A finished log file.
#[derive(Clone, Debug)]
pub struct WrittenLog {
    /// Its final name.
    pub path: PathBuf,
    /// Steps on `/step`.
    pub steps: u64,
    /// Messages on all topics.
    pub messages: u64,
    /// File size, bytes.
    pub bytes: u64,
    /// CPU time of the writer thread from its first step to the finished file, s.
    pub writer_cpu_s: f64,
}

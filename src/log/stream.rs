//! A log file read front to back in one pass, in bounded memory: the records as they come
//! (mcap's sans-io [`LinearReader`] fed from the file a block at a time), each `/step`
//! message handed to the caller and dropped. Nothing needs the summary section, so a log
//! whose run was killed (`NAME.mcap.incomplete-<pid>`, no summary, a torn last chunk) reads
//! to the end of its last complete chunk.
//!
//! Memory: the reader holds one chunk (at most [`super::options::CHUNK_MAX_BYTES`] plus a
//! message, compressed and decompressed) and the attachments (the model files, a few
//! hundred kB); what a caller keeps per step is its own business ([`super::read`] keeps
//! everything, [`super::digest`] a metrics accumulator and a decimated plot series).
//!
//! Chunks are checked against their CRC before any of their messages is handed on
//! (`prevalidate_chunk_crcs`), so a torn or damaged chunk contributes nothing: the steps
//! handed on are exactly those of the complete chunks.

use super::schema::{self, proto};
use super::LogError;
use crate::scenario::Scenario;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use prost::Message;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Name of the attached scenario (the scenario as run, command-line overrides applied).
pub const SCENARIO_ATTACHMENT: &str = "scenario.toml";

/// Largest record other than a chunk the reader accepts, bytes: a damaged length field must
/// not make it allocate gigabytes. Our largest records are the attachments (MJCF, URDF:
/// tens of kB) and chunks of about 1 MiB.
const RECORD_LENGTH_LIMIT: usize = 256 << 20;

/// How far a read got.
#[derive(Clone, Debug, PartialEq)]
pub enum LogEnd {
    /// The file ends with its footer and holds `/run/status`: the run's log was finished.
    Finished,
    /// The file stops before that (a killed run, a full disk, a damaged chunk): `why` says
    /// how; every step before the stop was read.
    Unfinished { why: String },
}

/// Everything of a log but its steps, as far as the read got.
#[derive(Debug, Default)]
pub struct LogInfo {
    pub path: PathBuf,
    /// The `millsim` metadata record.
    pub run: BTreeMap<String, String>,
    /// The `outcome` metadata record (absent from an unfinished log).
    pub outcome: BTreeMap<String, String>,
    /// Attachments by name.
    pub attachments: BTreeMap<String, Vec<u8>>,
    pub status: Option<proto::RunStatus>,
    /// Messages on `/step`, `/tf` and `/scene`.
    pub steps: usize,
    pub transforms: usize,
    pub scenes: usize,
    /// Plant step number and simulated time (s) of the last `/step` message read.
    pub last_step: Option<(u64, f64)>,
    /// `None` until the read is over.
    pub end: Option<LogEnd>,
}

impl LogInfo {
    pub(super) fn content(&self, what: String) -> LogError {
        LogError::Content {
            path: self.path.clone(),
            what,
        }
    }

    /// A value of the `millsim` metadata record.
    pub fn meta(&self, key: &str) -> Result<&str, LogError> {
        self.run.get(key).map(String::as_str).ok_or_else(|| {
            self.content(format!(
                "the '{}' metadata has no key '{key}' (not a millsim run log, or its header \
                 is damaged)",
                schema::METADATA_RUN
            ))
        })
    }

    pub fn meta_parse<T: std::str::FromStr>(&self, key: &str) -> Result<T, LogError> {
        let text = self.meta(key)?;
        text.parse().map_err(|_| {
            self.content(format!(
                "metadata {key} = '{text}' is not a valid value for it"
            ))
        })
    }

    pub fn controller(&self) -> Result<&str, LogError> {
        self.meta("controller")
    }

    pub fn planned_steps(&self) -> Result<usize, LogError> {
        self.meta_parse("planned_steps")
    }

    /// Every how many plant steps `/step` holds one (`--log-every`; 1 in logs written before
    /// the option existed, which do not say).
    pub fn log_every(&self) -> Result<u64, LogError> {
        if !self.run.contains_key(schema::META_LOG_EVERY) {
            return Ok(1);
        }
        let every: u64 = self.meta_parse(schema::META_LOG_EVERY)?;
        if every == 0 {
            return Err(self.content(format!("metadata {} = 0", schema::META_LOG_EVERY)));
        }
        Ok(every)
    }

    /// `full` or `lean` (`--log-fields`; `full` in logs that do not say).
    pub fn log_fields(&self) -> &str {
        self.run
            .get(schema::META_LOG_FIELDS)
            .map_or("full", String::as_str)
    }

    pub fn joint_names(&self) -> Result<Vec<String>, LogError> {
        Ok(self
            .meta("joint_names")?
            .split(',')
            .map(str::to_string)
            .collect())
    }

    /// The scenario as run, from its attachment.
    pub fn scenario(&self) -> Result<Scenario, LogError> {
        let bytes = self
            .attachments
            .get(SCENARIO_ATTACHMENT)
            .ok_or_else(|| self.content(format!("no attachment '{SCENARIO_ATTACHMENT}'")))?;
        let text = std::str::from_utf8(bytes)
            .map_err(|e| self.content(format!("{SCENARIO_ATTACHMENT} is not UTF-8: {e}")))?;
        toml::from_str(text)
            .map_err(|e| self.content(format!("{SCENARIO_ATTACHMENT} does not parse: {e}")))
    }

    /// How the run ended: the `/run/status` message.
    pub fn outcome(&self) -> Result<&proto::RunStatus, LogError> {
        self.status.as_ref().ok_or_else(|| {
            self.content(format!(
                "no {} message: the log was not finished",
                schema::STATUS
            ))
        })
    }

    pub fn is_finished(&self) -> bool {
        self.end == Some(LogEnd::Finished)
    }

    /// Why the read stopped early, if it did.
    pub fn unfinished(&self) -> Option<&str> {
        match &self.end {
            Some(LogEnd::Unfinished { why }) => Some(why),
            _ => None,
        }
    }
}

/// The channels seen so far: topic, schema name, message encoding.
struct ChannelInfo {
    topic: String,
    schema: String,
    encoding: String,
}

/// Reads `path` front to back, handing every `/step` message to `on_step` (with what the
/// read has gathered so far: the `millsim` metadata comes before the first step), and
/// returns the rest.
///
/// Errors: a file that cannot be opened, is not MCAP, or breaks off before the first
/// `/step` message or the run's metadata; a message that does not decode; whatever
/// `on_step` returns; a damaged record or chunk (a CRC that does not match, a length past
/// its record). A file that breaks off (ends inside its last chunk, or ends without a
/// footer or `/run/status`) is not an error: the read stops at the end of the last complete
/// chunk and [`LogInfo::end`] says why.
pub fn stream_log<F>(path: &Path, on_step: F) -> Result<LogInfo, LogError>
where
    F: FnMut(&LogInfo, proto::Step) -> Result<(), LogError>,
{
    let file = File::open(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        context: "cannot open the log",
        source,
    })?;
    stream_reader(path, file, on_step)
}

/// As [`stream_log`], from any reader; `path` labels the messages.
pub fn stream_reader<R, F>(path: &Path, mut file: R, mut on_step: F) -> Result<LogInfo, LogError>
where
    R: Read,
    F: FnMut(&LogInfo, proto::Step) -> Result<(), LogError>,
{
    let mut info = LogInfo {
        path: path.to_path_buf(),
        ..Default::default()
    };
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT),
    );
    let mut channels: HashMap<u16, ChannelInfo> = HashMap::new();
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut seen_header = false;
    let mut seen_footer = false;
    let mut bytes_read: u64 = 0;
    let stop = loop {
        let event = match reader.next_event() {
            None => break None,
            Some(Ok(event)) => event,
            Some(Err(e)) => break Some((e, bytes_read)),
        };
        let (opcode, data) = match event {
            LinearReadEvent::ReadRequest(n) => {
                // At least 64 kB per read: the reader asks for a record's missing bytes,
                // often a handful.
                let buf = reader.insert(n.max(1 << 16));
                let read = file.read(buf).map_err(|source| LogError::Io {
                    path: path.to_path_buf(),
                    context: "cannot read the log",
                    source,
                })?;
                reader.notify_read(read);
                bytes_read += read as u64;
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        let record = match mcap::parse_record(opcode, data) {
            Ok(r) => r,
            Err(e) => break Some((e, bytes_read)),
        };
        match record {
            Record::Header(_) => seen_header = true,
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                channels.insert(
                    c.id,
                    ChannelInfo {
                        topic: c.topic,
                        schema,
                        encoding: c.message_encoding,
                    },
                );
            }
            Record::Metadata(m) => match m.name.as_str() {
                schema::METADATA_RUN => info.run = m.metadata,
                schema::METADATA_OUTCOME => info.outcome = m.metadata,
                _ => {}
            },
            Record::Attachment { header, data, .. } => {
                info.attachments.insert(header.name, data.into_owned());
            }
            Record::Message { header, data } => {
                let Some(channel) = channels.get(&header.channel_id) else {
                    return Err(info.content(format!(
                        "a message on channel {} comes before that channel's record",
                        header.channel_id
                    )));
                };
                let expected = match channel.topic.as_str() {
                    schema::STEP => Some(schema::STEP_SCHEMA),
                    schema::STATUS => Some(schema::STATUS_SCHEMA),
                    _ => None,
                };
                if let Some(expected) = expected {
                    if channel.schema != expected || channel.encoding != schema::ENCODING {
                        return Err(info.content(format!(
                            "topic {} has schema '{}' ({}), millsim writes {expected} (protobuf)",
                            channel.topic, channel.schema, channel.encoding
                        )));
                    }
                }
                match channel.topic.as_str() {
                    schema::STEP => {
                        let index = info.steps;
                        let step: proto::Step = decode(path, channel, index, &data)?;
                        check_step(&info, &step)?;
                        let (number, time) = (step.step, step.time);
                        on_step(&info, step)?;
                        info.steps += 1;
                        info.last_step = Some((number, time));
                    }
                    schema::STATUS => info.status = Some(decode(path, channel, 0, &data)?),
                    schema::TRANSFORMS => info.transforms += 1,
                    schema::SCENE => info.scenes += 1,
                    _ => {}
                }
            }
            Record::Footer(_) => seen_footer = true,
            _ => {}
        }
    };
    if !seen_header {
        let why = stop.map_or("it is empty".to_string(), |(e, _)| e.to_string());
        return Err(info.content(format!(
            "not an MCAP file ({why}): `millsim report` reads the logs of `millsim run` and \
             `millsim compare`"
        )));
    }
    if info.run.is_empty() {
        let why = match &stop {
            Some((e, at)) => format!("the file breaks off after {at} bytes: {e}"),
            None => "it has none".into(),
        };
        return Err(info.content(format!(
            "no '{}' metadata record ({why}): not a millsim run log, or cut before any step",
            schema::METADATA_RUN
        )));
    }
    info.end = Some(match stop {
        None if seen_footer && info.status.is_some() => LogEnd::Finished,
        None if seen_footer => LogEnd::Unfinished {
            why: format!(
                "it ends without a {} message (its writer stopped, e.g. on a full disk)",
                schema::STATUS
            ),
        },
        None => LogEnd::Unfinished {
            why: "it ends without a footer".into(),
        },
        // A hard kill leaves the open chunk torn (the file ends inside it) or with the
        // writer's placeholder header (lengths of !0, which read as a chunk that ends inside
        // a record).
        Some((mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc, _)) => {
            LogEnd::Unfinished {
                why: "its last chunk is torn or was never finished (its run was killed, or its \
                      disk filled up)"
                    .into(),
            }
        }
        // Anything else is damage, not a run cut short: refused, rather than metrics of
        // part of a run from a file that looks whole.
        Some((e, at)) => {
            return Err(info.content(format!(
                "the file is damaged ({e}; found within its first {at} bytes, after {} \
                 steps): rerun the scenario, or copy the readable part with `mcap recover`",
                info.steps
            )))
        }
    });
    Ok(info)
}

fn decode<M: Message + Default>(
    path: &Path,
    channel: &ChannelInfo,
    index: usize,
    data: &[u8],
) -> Result<M, LogError> {
    M::decode(data).map_err(|e| LogError::Decode {
        path: path.to_path_buf(),
        topic: channel.topic.clone(),
        schema: channel.schema.clone(),
        index,
        message: e.to_string(),
    })
}

/// The `index`-th `/step` message must be plant step `index * log_every` and hold all five
/// groups (a lean log's groups hold fewer fields, but are there).
fn check_step(info: &LogInfo, step: &proto::Step) -> Result<(), LogError> {
    let index = info.steps as u64;
    let expected = index.saturating_mul(info.log_every()?);
    if step.step != expected {
        return Err(info.content(format!(
            "message {index} on {} is step {}, expected step {expected}",
            schema::STEP,
            step.step
        )));
    }
    let groups = [
        ("joints", step.joints.is_some()),
        ("reference", step.reference.is_some()),
        ("control", step.control.is_some()),
        ("cutting", step.cutting.is_some()),
        ("tool", step.tool.is_some()),
    ];
    if let Some((group, _)) = groups.iter().find(|(_, present)| !present) {
        return Err(info.content(format!(
            "message {index} on {} has no {group} group",
            schema::STEP
        )));
    }
    Ok(())
}

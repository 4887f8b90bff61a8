//! The MCAP log sink: the stepping thread copies each step's numbers into a preallocated
//! batch; a writer thread encodes (protobuf), compresses and writes them.
//!
//! Why a thread: encoding, compressing and writing a step's `/step` message costs a few us
//! (see [`LogCompression`]), about a whole lockstep step, so on the stepping thread it would
//! double a run. The sink's share is a copy of ~110 numbers and a finiteness check;
//! the rest runs on the machine's other core. Batches of at
//! most [`BATCH_MAX_STEPS`] steps (and [`BATCH_MAX_SIM_S`] of simulated time) circulate in
//! a pool of [`POOL_BATCHES`]: the hot loop never allocates, and a writer that falls behind
//! makes the loop wait rather than letting memory grow.
//!
//! Where the file is: the log of `DIR/NAME.mcap` is written as `DIR/NAME.mcap.incomplete-<pid>`
//! ([`crate::output::incomplete_path`]) and renamed to `DIR/NAME.mcap` once finished (flushed
//! to the disk first). So a file at the final name is always a finished log, with its summary,
//! and two runs can never write into one file; a name ending in `.incomplete-<pid>` is a run
//! that was cut off, by process `<pid>`. A previous log of the same name is removed when the
//! new one starts (where it used to be truncated), so that freeing it is not in the run's
//! timed end. Finished chunks are handed to the disk as they are written
//! (`sync_file_range`), so the fsync at the end waits for the last one only.
//!
//! What a crash can lose: on Ctrl-C, SIGTERM, divergence or an error the loop ends, and
//! [`McapLog::finish`] (or `Drop`) drains the batches, writes `/run/status` and the
//! `outcome` metadata, finishes the file (summary, indexes, footer) and renames it. A hard
//! kill leaves the `.incomplete-<pid>` file: it loses the open chunk (at most
//! [`super::options::CHUNK_MAX_BYTES`] uncompressed and at most [`CHUNK_MAX_SIM_S`] of simulated time) and the
//! batches in flight (at most `POOL_BATCHES` batches); everything before is in complete
//! chunks that a streaming reader or `mcap recover` reads.
//!
//! A write that fails (a full disk, the file size limit, an I/O error) stops the run with
//! [`LogError::Cut`], naming the file: the file is cut back to the end of its last complete
//! chunk (which frees the disk space of the torn one) and ended there with the MCAP data-end
//! record and footer, so any MCAP reader reads all of it; it has no summary (`millsim report`
//! wants one; `mcap recover` writes a copy with one) and keeps the `.incomplete-<pid>` name.

use super::options::{LogCompression, LogFields, LogSettings, RunEnd, WrittenLog};
use super::scene::{stamp, Display};
use super::schema::{self, log_time_ns, proto};
use super::step_message::{empty_step, fill_step, Block, StepSample};
use super::LogError;
use crate::lockstep::{StepRecord, StepSink};
use crate::output;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use prost::Message;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Steps per batch handed to the writer thread, at most.
pub const BATCH_MAX_STEPS: usize = 256;
/// Simulated time per batch, at most, s.
pub const BATCH_MAX_SIM_S: f64 = 0.02;
/// Batches in circulation between the loop and the writer.
pub const POOL_BATCHES: usize = 4;
/// Simulated time per chunk, at most, s (bounds what a hard kill loses on coarse steps).
pub const CHUNK_MAX_SIM_S: f64 = 1.0;
/// Rate of `/tf` in simulated time, Hz.
pub const DISPLAY_RATE_HZ: f64 = 50.0;
#[derive(Default)]
struct Batch {
    samples: Vec<StepSample>,
    len: usize,
}

enum ToWriter {
    Steps(Batch),
    End(RunEnd),
}

/// The sink. Create with [`McapLog::start`], hand it to `lockstep::run`, then
/// [`McapLog::finish`] with the outcome. Dropped unfinished (an early return), it still
/// finishes the file and renames it, recording the outcome "error".
pub struct McapLog {
    path: PathBuf,
    /// Steps not a multiple of this are not logged (`LogSettings::every`).
    every: u64,
    current: Batch,
    to_writer: mpsc::Sender<ToWriter>,
    free: Receiver<Batch>,
    thread: Option<JoinHandle<Result<WrittenLog, LogError>>>,
}

impl McapLog {
    /// Creates the file and writes its header, schemas, channels, `millsim` metadata and
    /// attachments before returning; steps then go through the writer thread.
    pub fn start(settings: LogSettings) -> Result<Self, LogError> {
        let dof = settings.model.dof_count();
        let steps_per_second = 1.0 / settings.plant_dt_s;
        let batch_steps =
            ((BATCH_MAX_SIM_S * steps_per_second).floor() as usize).clamp(1, BATCH_MAX_STEPS);
        let incomplete = output::incomplete_path(&settings.path);
        let every = settings.every.max(1);
        let encoder = Encoder::create(settings).inspect_err(|_| {
            // A log that could not even start holds nothing of the run.
            let _ = std::fs::remove_file(&incomplete);
        })?;
        let path = encoder.final_path.clone();
        let (to_writer, from_loop) = mpsc::channel();
        let (give_back, free) = mpsc::sync_channel(POOL_BATCHES);
        let new_batch = || Batch {
            samples: vec![StepSample::new(dof); batch_steps],
            len: 0,
        };
        for _ in 1..POOL_BATCHES {
            // Cannot fail: the receiver is alive and the channel holds POOL_BATCHES.
            let _ = give_back.send(new_batch());
        }
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || encoder.run(from_loop, give_back))
            .map_err(|source| LogError::Io {
                path: path.clone(),
                context: "cannot start the log writer thread",
                source,
            })?;
        Ok(Self {
            path,
            every,
            current: new_batch(),
            to_writer,
            free,
            thread: Some(thread),
        })
    }

    /// The finished log's path (not yet there while the run goes on).
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn stopped(&mut self) -> LogError {
        // The writer has gone: its own error says why.
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => LogError::WriterStopped {
                path: self.path.clone(),
                detail: "the writer thread panicked".into(),
            },
            _ => LogError::WriterStopped {
                path: self.path.clone(),
                detail: "it ended before the run".into(),
            },
        }
    }

    fn hand_over(&mut self) -> Result<(), LogError> {
        let Ok(next) = self.free.recv() else {
            return Err(self.stopped());
        };
        let full = std::mem::replace(&mut self.current, next);
        if self.to_writer.send(ToWriter::Steps(full)).is_err() {
            return Err(self.stopped());
        }
        Ok(())
    }

    /// Writes the remaining steps, `/run/status` and the `outcome` metadata, finishes the
    /// file and renames it to its final name ([`LogSettings::path`]). A write that failed
    /// during the run is returned here as [`LogError::Cut`] (the file left cut, see the
    /// module docs), unless the loop met it first.
    pub fn finish(mut self, end: RunEnd) -> Result<WrittenLog, LogError> {
        self.finish_with(end)
    }

    fn finish_with(&mut self, end: RunEnd) -> Result<WrittenLog, LogError> {
        let Some(thread) = self.thread.take() else {
            return Err(LogError::WriterStopped {
                path: self.path.clone(),
                detail: "the log was already finished".into(),
            });
        };
        let rest = std::mem::take(&mut self.current);
        // A send fails only when the writer has stopped; joining it gives the reason.
        let _ = self.to_writer.send(ToWriter::Steps(rest));
        let _ = self.to_writer.send(ToWriter::End(end));
        match thread.join() {
            Ok(result) => result,
            Err(_) => Err(LogError::WriterStopped {
                path: self.path.clone(),
                detail: "the writer thread panicked".into(),
            }),
        }
    }
}

impl Drop for McapLog {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.finish_with(RunEnd {
                outcome: "error".into(),
                detail: "the run stopped before its log was finished".into(),
                ..RunEnd::default()
            });
        }
    }
}

impl StepSink for McapLog {
    fn record(&mut self, step: &StepRecord) -> Result<(), crate::Error> {
        // Decimated here, before the copy: a skipped step costs the loop nothing more.
        if step.step as u64 % self.every != 0 {
            return Ok(());
        }
        let batch = &mut self.current;
        batch.samples[batch.len].fill(step)?;
        batch.len += 1;
        if batch.len == batch.samples.len() {
            self.hand_over()?;
        }
        Ok(())
    }
}

/// The writer thread's state: the MCAP writer, its channels, reusable messages.
struct Encoder {
    /// Where the bytes go until the log is finished: [`output::incomplete_path`].
    path: PathBuf,
    /// Where the finished log goes.
    final_path: PathBuf,
    writer: Writer<BufWriter<LogFile>>,
    /// File offset where the last complete chunk (or, before the first, the records ahead of
    /// it) ends; shared with the [`LogFile`] the writer owns.
    complete_end: Arc<AtomicU64>,
    /// The uncompressed size past which the open chunk is closed before the next message,
    /// bytes (the MCAP writer's own rule, applied here: `LogFile`), and the open chunk's
    /// uncompressed size so far.
    chunk_target: u64,
    chunk_bytes: u64,
    /// `/step` messages written, and how many of them are in complete chunks.
    step_messages: u64,
    steps_in_complete_chunks: u64,
    channels: Channels,
    sequences: [u32; 4],
    buf: Vec<u8>,
    /// The reused `/step` message.
    step_message: proto::Step,
    /// What `/tf` and `/scene` are drawn from.
    display: Display,
    scene: Option<schema::fox::SceneUpdate>,
    display_every: u64,
    /// The first step at or after which the next `/tf` goes out: with `--log-every` the
    /// logged steps need not fall on multiples of `display_every`.
    next_display: u64,
    fields: LogFields,
    planned_steps: usize,
    steps: u64,
    messages_written: u64,
    last_time: f64,
}

#[derive(Clone, Copy)]
struct Channels {
    step: u16,
    status: u16,
    transforms: u16,
    scene: u16,
}

/// Index into `Encoder::sequences`.
const SEQ_STEP: usize = 0;
const SEQ_STATUS: usize = 1;
const SEQ_TRANSFORMS: usize = 2;
const SEQ_SCENE: usize = 3;

/// The log's file under the MCAP writer, noting where complete chunks end.
///
/// The encoder decides where chunks end: the MCAP writer is told not to close chunks itself
/// (`chunk_size(None)`), and the encoder calls its public `flush()`, which finishes the open
/// chunk and flushes the `BufWriter` above into this file, down to [`LogFile::flush`]. Only
/// those calls flush the file (the `BufWriter` writes its buffer without flushing when it
/// fills or seeks), so the file's position at a flush is the end of complete records: where
/// a failed log is cut back to ([`Encoder::cut`]).
struct LogFile {
    file: File,
    complete_end: Arc<AtomicU64>,
    /// Tests only: the bytes the "disk" takes; a write past them fails with ENOSPC after
    /// writing what fits, as a full file system does.
    #[cfg(test)]
    capacity: u64,
}

impl Write for LogFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        #[cfg(test)]
        let buf = {
            let room = self.capacity.saturating_sub(self.file.stream_position()?);
            if room == 0 && !buf.is_empty() {
                return Err(std::io::Error::from_raw_os_error(libc::ENOSPC));
            }
            &buf[..buf.len().min(usize::try_from(room).unwrap_or(usize::MAX))]
        };
        self.file.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()?;
        let offset = self.file.stream_position()?;
        self.complete_end.store(offset, Ordering::Relaxed);
        // Starts writing the finished chunk to the disk now, without waiting for it, so
        // that the fsync before the rename has only the last chunk left to wait for
        // (measured: 25 ms for the whole 44 MB log of a 5 s run, all in its end).
        // Only a hint: a failure shows in that fsync.
        // SAFETY: a syscall on a descriptor this struct owns; no memory is passed.
        unsafe {
            libc::sync_file_range(self.file.as_raw_fd(), 0, 0, libc::SYNC_FILE_RANGE_WRITE);
        }
        Ok(())
    }
}

impl Seek for LogFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.file.seek(pos)
    }
}

/// Bytes of MCAP records (the specification's "Records": an opcode, a u64 length, then the
/// fields; a string or byte array is a u32 length and its bytes), as the MCAP writer counts
/// a chunk's uncompressed size.
mod record_len {
    use std::collections::BTreeMap;

    const HEAD: u64 = 1 + 8;

    fn string(s: &str) -> u64 {
        4 + s.len() as u64
    }

    /// Schema: id u16, name, encoding, data.
    pub fn schema(name: &str, encoding: &str, data: &[u8]) -> u64 {
        HEAD + 2 + string(name) + string(encoding) + 4 + data.len() as u64
    }

    /// Channel: id u16, schema id u16, topic, message encoding, metadata (a u32 byte length,
    /// then key and value strings).
    pub fn channel(topic: &str, encoding: &str, metadata: &BTreeMap<String, String>) -> u64 {
        let map: u64 = metadata.iter().map(|(k, v)| string(k) + string(v)).sum();
        HEAD + 2 + 2 + string(topic) + string(encoding) + 4 + map
    }

    /// Message: channel id u16, sequence u32, log time u64, publish time u64, data.
    pub fn message(data_len: usize) -> u64 {
        HEAD + 2 + 4 + 8 + 8 + data_len as u64
    }
}

/// The MCAP data-end record (no data-section CRC: 0 says "not computed", which readers
/// accept) and a footer saying there is no summary, then the closing magic: what ends a
/// file cut back to its last complete chunk (MCAP spec, "Data End", "Footer").
fn summaryless_end() -> Vec<u8> {
    const DATA_END: u8 = 0x0F;
    const FOOTER: u8 = 0x02;
    let mut end = Vec::with_capacity(50);
    end.push(DATA_END);
    end.extend_from_slice(&4u64.to_le_bytes());
    end.extend_from_slice(&0u32.to_le_bytes()); // data_section_crc
    end.push(FOOTER);
    end.extend_from_slice(&20u64.to_le_bytes());
    end.extend_from_slice(&0u64.to_le_bytes()); // summary_start: no summary
    end.extend_from_slice(&0u64.to_le_bytes()); // summary_offset_start
    end.extend_from_slice(&0u32.to_le_bytes()); // summary_crc
    end.extend_from_slice(mcap::MAGIC);
    end
}

impl Encoder {
    fn create(settings: LogSettings) -> Result<Self, LogError> {
        let final_path = settings.path;
        // A device, a FIFO or a link under the final name is never removed nor replaced.
        output::check_replaceable(&final_path)?;
        // Never the final name while writing: see the module docs.
        let path = output::incomplete_path(&final_path);
        let mcap_error = |context| {
            let path = path.clone();
            move |source| LogError::Mcap {
                path,
                context,
                source,
            }
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| LogError::Io {
                path: dir.to_path_buf(),
                context: "cannot create the log's directory",
                source,
            })?;
        }
        let file = File::create(&path).map_err(|source| LogError::Io {
            path: path.clone(),
            context: "cannot create the log file",
            source,
        })?;
        // A previous run's log under the final name goes now rather than at the rename:
        // freeing its blocks costs about as long as syncing them (22 ms for 44 MB on ext4),
        // which would otherwise fall in the timed end of the run (and of `bench`'s logged
        // rows, which rewrite one file). It is what happened to it before, when the log was
        // written under its final name (truncated here). A failure shows in the rename.
        let _ = std::fs::remove_file(&final_path);
        let complete_end = Arc::new(AtomicU64::new(0));
        let file = LogFile {
            file,
            complete_end: Arc::clone(&complete_end),
            #[cfg(test)]
            capacity: tests::DISK_CAPACITY.with(std::cell::Cell::get),
        };
        let dof = settings.model.dof_count();
        let steps_per_second = 1.0 / settings.plant_dt_s;
        let chunk = ((estimated_bytes_per_step(dof) as f64 * steps_per_second * CHUNK_MAX_SIM_S)
            as u64)
            .clamp(4096, settings.tuning.chunk_max_bytes.max(4096));
        let level = match settings.compression {
            LogCompression::Zstd => settings.tuning.zstd_level,
            _ => 0, // lz4: its default, fastest level
        };
        let mut writer = WriteOptions::new()
            .compression(settings.compression.mcap())
            .compression_level(level)
            // No zstd worker threads: the machine's other core steps the plant.
            .compression_threads(0)
            // The encoder closes the chunks itself (`Encoder::put`).
            .chunk_size(None)
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(mcap_error("cannot start the file"))?;

        // What `/step` holds, for the readers (`report` says when the steps are decimated).
        let mut metadata = settings.metadata;
        metadata.insert(
            schema::META_LOG_EVERY.into(),
            settings.every.max(1).to_string(),
        );
        metadata.insert(
            schema::META_LOG_FIELDS.into(),
            settings.fields.name().into(),
        );
        writer
            .write_metadata(&Metadata {
                name: schema::METADATA_RUN.into(),
                metadata,
            })
            .map_err(mcap_error("cannot write the metadata"))?;
        for a in &settings.attachments {
            writer
                .attach(&Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: a.name.clone(),
                    media_type: a.media_type.clone(),
                    data: Cow::Borrowed(&a.data),
                })
                .map_err(mcap_error("cannot attach a file"))?;
        }
        // Metadata and attachments are on the disk: a failure from here on keeps them (cut
        // back to here at worst). Written before any schema or channel: those open the first
        // chunk, which then holds the first messages too, as the MCAP project's own writers
        // do. A metadata record after them would close a chunk holding no message, whose
        // chunk index lists no message index: Foxglove Studio 1.48 refuses such a log.
        writer
            .flush()
            .map_err(mcap_error("cannot write the log's header"))?;
        // The schema and channel records open the first chunk: they count in its
        // uncompressed size, as the messages after them do.
        let no_metadata = BTreeMap::new();
        let mut chunk_bytes = 0u64;
        let mut channel = |writer: &mut Writer<_>,
                           (name, encoding, data): (&str, &str, &[u8]),
                           topic: &str|
         -> Result<u16, LogError> {
            let id = writer
                .add_schema(name, encoding, data)
                .map_err(mcap_error("cannot add a schema"))?;
            chunk_bytes += record_len::schema(name, encoding, data);
            let channel = writer
                .add_channel(id, topic, schema::ENCODING, &no_metadata)
                .map_err(mcap_error("cannot add a channel"))?;
            chunk_bytes += record_len::channel(topic, schema::ENCODING, &no_metadata);
            Ok(channel)
        };
        let ours = |name| (name, schema::ENCODING, schema::DESCRIPTORS);
        let step = channel(&mut writer, ours(schema::STEP_SCHEMA), schema::STEP)?;
        let status = channel(&mut writer, ours(schema::STATUS_SCHEMA), schema::STATUS)?;
        let transforms = channel(
            &mut writer,
            (
                schema::TRANSFORMS_SCHEMA,
                schema::ENCODING,
                schema::TRANSFORMS_DESCRIPTORS,
            ),
            schema::TRANSFORMS,
        )?;
        let scene = channel(
            &mut writer,
            (
                schema::SCENE_SCHEMA,
                schema::ENCODING,
                schema::SCENE_DESCRIPTORS,
            ),
            schema::SCENE,
        )?;

        let display = Display::new(settings.model);
        let scene_message = display.scene(&settings.scene, &settings.tool_path);
        let display_every = ((1.0 / (DISPLAY_RATE_HZ * settings.plant_dt_s)).round() as u64).max(1);
        Ok(Self {
            path,
            final_path,
            writer,
            complete_end,
            chunk_target: chunk,
            chunk_bytes,
            step_messages: 0,
            steps_in_complete_chunks: 0,
            channels: Channels {
                step,
                status,
                transforms,
                scene,
            },
            sequences: [0; 4],
            buf: Vec::with_capacity(4096),
            step_message: empty_step(),
            display,
            scene: Some(scene_message),
            display_every,
            next_display: 0,
            fields: settings.fields,
            planned_steps: settings.planned_steps,
            steps: 0,
            messages_written: 0,
            last_time: 0.0,
        })
    }

    /// The thread's body: steps until the end, then the status, the file's end and its
    /// final name; a write that fails cuts the file back instead ([`Self::cut`]).
    fn run(
        mut self,
        from_loop: Receiver<ToWriter>,
        give_back: SyncSender<Batch>,
    ) -> Result<WrittenLog, LogError> {
        let cpu_start = crate::bench::thread_cpu_seconds();
        match self.write_all(from_loop, give_back) {
            Ok(()) => self.publish(cpu_start),
            Err(error) => Err(self.cut(error)),
        }
    }

    fn write_all(
        &mut self,
        from_loop: Receiver<ToWriter>,
        give_back: SyncSender<Batch>,
    ) -> Result<(), LogError> {
        let end = loop {
            match from_loop.recv() {
                Ok(ToWriter::Steps(mut batch)) => {
                    for sample in &batch.samples[..batch.len] {
                        self.write_step(sample)?;
                    }
                    batch.len = 0;
                    // Fails only at the end, when the loop no longer takes batches back.
                    let _ = give_back.try_send(batch);
                }
                Ok(ToWriter::End(end)) => break end,
                Err(_) => {
                    break RunEnd {
                        outcome: "error".into(),
                        detail: "the run's log sink went away without finishing the log".into(),
                        ..RunEnd::default()
                    }
                }
            }
        };
        self.write_end(&end)?;
        let mcap_error = |context| {
            let path = self.path.clone();
            move |source| LogError::Mcap {
                path,
                context,
                source,
            }
        };
        self.writer
            .finish()
            .map_err(mcap_error("cannot finish the file"))?;
        Ok(())
    }

    /// The finished file onto the disk and to its final name.
    fn publish(self, cpu_start: f64) -> Result<WrittenLog, LogError> {
        let Self {
            path,
            final_path,
            writer,
            steps,
            messages_written,
            ..
        } = self;
        // `finish` flushed its writer, so this writes nothing more.
        let log_file = writer.into_inner().into_inner().map_err(|e| LogError::Io {
            path: path.clone(),
            context: "cannot write the end of the log",
            source: e.into_error(),
        })?;
        output::publish(&log_file.file, &path, &final_path)?;
        let bytes = std::fs::metadata(&final_path).map_or(0, |m| m.len());
        Ok(WrittenLog {
            path: final_path,
            steps,
            messages: messages_written,
            bytes,
            writer_cpu_s: crate::bench::thread_cpu_seconds() - cpu_start,
        })
    }

    /// Ends a log whose write failed: cuts the file back to the end of its last complete
    /// chunk, which frees the torn chunk's space on a full disk, and ends it there with the
    /// data-end record and a footer (see the module docs). The file keeps its incomplete
    /// name. Returns the error to report, which says what the file holds.
    fn cut(self, error: LogError) -> LogError {
        let complete_end = self.complete_end.load(Ordering::Relaxed);
        // After a failed write the MCAP writer's state is unknown, so it must write nothing
        // more: `into_inner` marks it finished without writing (its `Drop` then writes
        // nothing either), `into_parts` drops what the BufWriter holds unwritten. The lz4
        // stream of an open chunk may still write its end on the way out: it is cut below.
        let (log_file, _unwritten) = self.writer.into_inner().into_parts();
        let mut file = log_file.file;
        let ended = file
            .set_len(complete_end)
            .and_then(|()| file.seek(SeekFrom::Start(complete_end)))
            .and_then(|_| file.write_all(&summaryless_end()))
            .and_then(|()| file.sync_all());
        LogError::Cut {
            path: self.path,
            steps_kept: self.steps_in_complete_chunks,
            cause: Box::new(error),
            not_ended: ended.err(),
        }
    }

    fn put(&mut self, channel_id: u16, seq: usize, log_time: u64) -> Result<(), LogError> {
        let header = MessageHeader {
            channel_id,
            sequence: self.sequences[seq],
            log_time,
            publish_time: log_time,
        };
        self.sequences[seq] = self.sequences[seq].wrapping_add(1);
        self.messages_written += 1;
        if self.chunk_bytes > self.chunk_target {
            self.finish_chunk("cannot write a message")?;
        }
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| LogError::Mcap {
                path: self.path.clone(),
                context: "cannot write a message",
                source,
            })?;
        self.chunk_bytes += record_len::message(self.buf.len());
        Ok(())
    }

    /// Closes the open chunk through the MCAP writer's public `flush()` (which also flushes
    /// the file: [`LogFile::flush`] notes where it ends). Every `/step` message written
    /// before is then in complete chunks.
    fn finish_chunk(&mut self, context: &'static str) -> Result<(), LogError> {
        self.writer.flush().map_err(|source| LogError::Mcap {
            path: self.path.clone(),
            context,
            source,
        })?;
        self.chunk_bytes = 0;
        self.steps_in_complete_chunks = self.step_messages;
        Ok(())
    }

    fn encode(buf: &mut Vec<u8>, message: &impl Message) {
        buf.clear();
        // Cannot fail: a Vec grows as needed.
        let _ = message.encode(buf);
    }

    fn write_step(&mut self, s: &StepSample) -> Result<(), LogError> {
        let log_time = log_time_ns(s.time);
        fill_step(&mut self.step_message, s, self.fields);
        Self::encode(&mut self.buf, &self.step_message);
        self.put(self.channels.step, SEQ_STEP, log_time)?;
        self.step_messages += 1;

        if s.step >= self.next_display {
            self.next_display = (s.step / self.display_every + 1) * self.display_every;
            if let Some(mut scene) = self.scene.take() {
                stamp(&mut scene, log_time);
                Self::encode(&mut self.buf, &scene);
                self.put(self.channels.scene, SEQ_SCENE, log_time)?;
            }
            let transforms = self
                .display
                .transforms(s.block(Block::Q), &s.tool_desired, log_time);
            Self::encode(&mut self.buf, transforms);
            self.put(self.channels.transforms, SEQ_TRANSFORMS, log_time)?;
        }
        self.steps += 1;
        self.last_time = s.time;
        Ok(())
    }

    fn write_end(&mut self, end: &RunEnd) -> Result<(), LogError> {
        let status = proto::RunStatus {
            time: self.last_time,
            steps: self.steps,
            outcome: end.outcome.clone(),
            detail: end.detail.clone(),
            planned_steps: self.planned_steps as u64,
        };
        Self::encode(&mut self.buf, &status);
        self.put(
            self.channels.status,
            SEQ_STATUS,
            log_time_ns(self.last_time),
        )?;
        let mut metadata = BTreeMap::from([
            ("outcome".to_string(), end.outcome.clone()),
            ("detail".to_string(), end.detail.clone()),
            ("steps_logged".to_string(), self.steps.to_string()),
            ("last_time_s".to_string(), self.last_time.to_string()),
        ]);
        for (key, value) in &end.summary {
            metadata.entry(key.clone()).or_insert_with(|| value.clone());
        }
        // Finishes the open chunk, which holds the last steps and `/run/status` (a metadata
        // record goes outside chunks).
        self.finish_chunk("cannot write the outcome")?;
        self.writer
            .write_metadata(&Metadata {
                name: schema::METADATA_OUTCOME.into(),
                metadata,
            })
            .map_err(|source| LogError::Mcap {
                path: self.path.clone(),
                context: "cannot write the outcome",
                source,
            })?;
        Ok(())
    }
}

/// Uncompressed bytes of one step on /step, about: ~11 doubles per joint and ~60 more,
/// their protobuf tags, and the message's 31-byte record header.
fn estimated_bytes_per_step(dof: usize) -> usize {
    9 * (11 * dof + 60) + 31
}

#[cfg(test)]
#[path = "writer_tests.rs"]
pub(super) mod tests;

//! Writing and reading run files with the `mcap` crate (its only call site).

use super::atomic::PartialFile;
use super::{
    foxglove, parse_stage_name, FileOptions, InputAttachment, InputLabel, Pictures, PlanEntry,
    RunLog, Sha256Digest, StageId, StageInput, StageLog, StageRecord,
};
use mcap::records::{MessageHeader, Metadata, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Attachment, Compression, WriteOptions};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{Cursor, Seek, Write};
use std::path::{Path, PathBuf};

/// Message encoding of the `/<stage>/canonical` topics: the bytes of [`super::CanonicalWriter`].
pub const CANONICAL_ENCODING: &str = "skinage.canonical";
/// Largest record (or decompressed chunk) a reader accepts: 1 GiB.
pub const MAX_RECORD_BYTES: usize = 1 << 30;
/// Largest record (or decompressed chunk) a reader of a `file_bytes`-long run accepts: a record
/// is never longer than its file, and a chunk decompresses to at most 16 times the whole file
/// (and a 64 MiB allowance), so a damaged length field cannot make the reader allocate more than
/// a small multiple of the file it was given; never over [`MAX_RECORD_BYTES`].
pub fn record_length_limit(file_bytes: usize) -> usize {
    MAX_RECORD_BYTES.min(file_bytes.saturating_mul(16).saturating_add(64 << 20))
}
/// Largest run file a reader loads: 4 GiB.
pub const MAX_RUN_FILE_BYTES: u64 = 4 << 30;

/// Largest attachment a reader accepts: 256 MiB (a face mesh or texture).
pub const MAX_ATTACHMENT_BYTES: usize = 256 << 20;
/// Largest metadata record (keys and values together) a reader accepts: 16 MiB.
pub const MAX_METADATA_BYTES: usize = 16 << 20;

const RUN_FORMAT: &str = "skinage.run.v1";
const STAGE_METADATA_PREFIX: &str = "stage.";

/// Every writer option pinned in one place: the crate's defaults depend on the machine's core
/// count (compression threads) and on the crate version (library string, chunk size).
pub(super) fn write_options() -> WriteOptions {
    WriteOptions::new()
        .profile("")
        .library(format!("skinage {}", env!("CARGO_PKG_VERSION")))
        .compression(Some(Compression::Zstd))
        // Level 9: the canonical topics and the views' meshes come out 8 % smaller than at 3,
        // for seconds more on the default run (docs/record-format.md, "Size").
        .compression_level(9)
        .compression_threads(0)
        .chunk_size(Some(4 << 20))
        .use_chunks(true)
        .emit_statistics(true)
        .emit_summary_offsets(true)
        .emit_message_indexes(true)
        .emit_chunk_indexes(true)
        .emit_attachment_indexes(true)
        .emit_metadata_indexes(true)
        .repeat_channels(true)
        .repeat_schemas(true)
        .calculate_chunk_crcs(true)
        .calculate_data_section_crc(true)
        .calculate_summary_section_crc(true)
        .calculate_attachment_crcs(true)
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: cannot read the run file: {source}")]
    Unreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write the run file: {source}")]
    Unwritable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: the run file is {bytes} bytes, over the limit of {limit}")]
    TooLarge {
        path: PathBuf,
        bytes: u64,
        limit: u64,
    },
    #[error("{path}: not a readable MCAP run file: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    #[error("{path}: the chunk at byte {offset} is damaged ({reason}); it holds topics {}", topics.join(", "))]
    CorruptChunk {
        path: PathBuf,
        offset: u64,
        reason: String,
        /// The topics whose messages the chunk holds, from the summary's chunk index.
        topics: Vec<String>,
    },
    #[error("{path}: metadata `{record}` is malformed: {problem}")]
    BadMetadata {
        path: PathBuf,
        record: String,
        problem: String,
    },
    #[error("encoding the run failed: {0}")]
    Encode(String),
    #[error("writing the run failed: {0}")]
    Write(std::io::Error),
    #[error("{path}: {finding}")]
    Breaks { path: PathBuf, finding: ReadFinding },
}

/// A way a readable file breaks the rules of a skinage run. [`read_run`] refuses a run with any
/// but [`ReadFinding::SummaryDamaged`] (damage it recovers from, noted in
/// [`RecordedRun::recovered`]); `inspect` lists them all.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReadFinding {
    #[error("attachment `{name}` appears {count} times (a run carries each input once)")]
    DuplicateAttachment { name: String, count: usize },
    #[error("attachment `{name}` is no input role of a run")]
    UnknownAttachment { name: String },
    #[error("attachment `{name}` is {bytes} bytes, over the limit of {limit}")]
    AttachmentTooLarge {
        name: String,
        bytes: usize,
        limit: usize,
    },
    #[error("attachment `{name}` cannot be read: {problem}")]
    AttachmentUndecodable { name: String, problem: String },
    #[error("metadata `{name}` is {bytes} bytes, over the limit of {limit}")]
    MetadataTooLarge {
        name: String,
        bytes: usize,
        limit: usize,
    },
    #[error("metadata `{name}` appears {count} times")]
    DuplicateMetadata { name: String, count: usize },
    #[error("a record follows the footer")]
    RecordAfterFooter,
    #[error("the summary or footer is damaged ({reason}); read by a linear scan of the intact data section")]
    SummaryDamaged { reason: String },
    #[error("the data section is damaged: {0}; the rest was read record by record")]
    DataDamaged(super::LostRange),
    #[error("{count} message(s) on channel {channel_id} are lost: its channel record was lost")]
    OrphanMessages { channel_id: u16, count: usize },
    #[error("{} the data section's CRC did not match although every chunk and attachment checks: a record without a CRC of its own (metadata, an index) may be altered", if *.before_recovery { "in the file this one was recovered from," } else { "" })]
    DataCrcMismatch { before_recovery: bool },
    #[error("recovered from a damaged file, which lost {what}")]
    LostBeforeRecovery { what: String },
}

impl ReadFinding {
    /// Whether the finding is damage that was read around, not a broken rule.
    pub fn is_recovered_damage(&self) -> bool {
        matches!(self, ReadFinding::SummaryDamaged { .. }) || self.is_data_loss()
    }

    /// Whether the finding is damage that lost (or left unchecked) run data, in this file or in
    /// the one it was recovered from: a summary rebuilt from intact data loses nothing.
    pub fn is_data_loss(&self) -> bool {
        matches!(
            self,
            ReadFinding::DataDamaged(_)
                | ReadFinding::OrphanMessages { .. }
                | ReadFinding::DataCrcMismatch { .. }
                | ReadFinding::LostBeforeRecovery { .. }
        )
    }
}

fn encode_error(e: mcap::McapError) -> RecordError {
    match e {
        // Kept whole: a file's writer says why a write failed (a full disk, a size limit).
        mcap::McapError::Io(source) => RecordError::Write(source),
        other => RecordError::Encode(other.to_string()),
    }
}

/// The run metadata key saying a run was written without wall times.
pub const REPRODUCIBLE_METADATA: &str = "reproducible";
/// The channel metadata key of a view topic's offset on the run's timeline.
const TIMELINE_OFFSET_METADATA: &str = "timeline_offset_ns";

/// A stage's metadata record: its [`StageRecord`], `wall_s` and `timed_notes` left out of a
/// reproducible run.
fn stage_metadata(
    record: &StageRecord,
    topic: &str,
    reproducible: bool,
) -> BTreeMap<String, String> {
    let inputs: Vec<serde_json::Value> = record
        .inputs
        .iter()
        .map(|i| serde_json::json!({"label": i.label, "sha256": i.sha256.to_hex()}))
        .collect();
    let mut metadata = BTreeMap::from([
        ("stage".into(), record.name()),
        ("version".into(), record.version.to_string()),
        ("key".into(), record.key.to_hex()),
        ("output".into(), record.output.to_hex()),
        ("output_topic".into(), topic.into()),
        (
            "parameters".into(),
            record
                .parameters
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect(),
        ),
        (
            "parameters_sha256".into(),
            record.parameters_sha256().to_hex(),
        ),
        (
            "inputs".into(),
            serde_json::Value::Array(inputs).to_string(),
        ),
        (
            "counts".into(),
            serde_json::to_string(&record.counts).unwrap_or_default(),
        ),
        (
            "warnings".into(),
            serde_json::to_string(&record.warnings).unwrap_or_default(),
        ),
        (
            "notes".into(),
            serde_json::to_string(&record.notes).unwrap_or_default(),
        ),
    ]);
    if !reproducible {
        metadata.insert("wall_s".into(), format!("{:.6}", record.wall_s));
        metadata.insert(
            "timed_notes".into(),
            serde_json::to_string(&record.timed_notes).unwrap_or_default(),
        );
    }
    metadata
}

/// The structured-syntax suffix (RFC 8878) of an attachment stored as a zstd frame: a run
/// carries `face.mesh` as `model/obj+zstd`, its bytes the OBJ compressed; readers see the
/// original bytes and media type.
pub const ZSTD_MEDIA_SUFFIX: &str = "+zstd";
/// zstd level of the compressed attachments: the chunks' level. The default OBJ comes out at
/// 0.34 MB in about half a second; level 19 would save 0.07 MB more for some 7 s (both on
/// a machine shared with builds, docs/record-format.md, "Size").
const ATTACHMENT_ZSTD_LEVEL: i32 = 9;

/// The media type and bytes an input file is stored with: the text inputs (every media type
/// but pictures, which are compressed already) as a zstd frame that declares its size, the
/// pictures as they are.
fn stored_attachment(attachment: &InputAttachment) -> Result<(String, Cow<'_, [u8]>), RecordError> {
    if attachment.media_type.starts_with("image/") || attachment.bytes.is_empty() {
        return Ok((
            attachment.media_type.clone(),
            Cow::Borrowed(&attachment.bytes[..]),
        ));
    }
    let data = zstd::bulk::compress(&attachment.bytes, ATTACHMENT_ZSTD_LEVEL)
        .map_err(RecordError::Write)?;
    Ok((
        format!("{}{ZSTD_MEDIA_SUFFIX}", attachment.media_type),
        Cow::Owned(data),
    ))
}

/// The original bytes and media type of an attachment stored as a zstd frame: its declared
/// size is checked against [`MAX_ATTACHMENT_BYTES`] before anything is allocated, and the frame
/// must decompress to exactly that size.
fn decompressed_attachment(
    attachment: &RecordedAttachment,
) -> Result<Option<RecordedAttachment>, String> {
    let Some(media_type) = attachment.media_type.strip_suffix(ZSTD_MEDIA_SUFFIX) else {
        return Ok(None);
    };
    let declared = match zstd::zstd_safe::get_frame_content_size(&attachment.data) {
        Ok(Some(bytes)) => bytes,
        Ok(None) => return Err("its zstd frame does not declare its size".into()),
        Err(_) => return Err("it is not a zstd frame".into()),
    };
    if declared > MAX_ATTACHMENT_BYTES as u64 {
        return Err(format!(
            "its zstd frame declares {declared} bytes, over the limit of {MAX_ATTACHMENT_BYTES}"
        ));
    }
    let data = zstd::bulk::decompress(&attachment.data, declared as usize)
        .map_err(|e| format!("its zstd frame does not decompress: {e}"))?;
    if data.len() as u64 != declared {
        return Err(format!(
            "its zstd frame declares {declared} bytes but holds {}",
            data.len()
        ));
    }
    Ok(Some(RecordedAttachment {
        name: attachment.name.clone(),
        media_type: media_type.to_owned(),
        data,
    }))
}

/// Each view's message bytes, the pictures as `pictures` says (encoded side by side, in order).
fn encoded_views(
    views: &[super::ViewMessage],
    pictures: Pictures,
) -> Result<Vec<Vec<u8>>, RecordError> {
    use rayon::prelude::*;
    views
        .par_iter()
        .map(|view| match (&view.view, pictures) {
            (foxglove::View::Image(image), Pictures::Preview) => {
                super::pixels::preview_image(image)
                    .map(|preview| prost::Message::encode_to_vec(&preview))
                    .map_err(|problem| {
                        RecordError::Encode(format!("{}: no preview: {problem}", view.topic))
                    })
            }
            _ => Ok(view.view.encoded()),
        })
        .collect()
}

/// Writes the run to `path` atomically (see [`super::write_file_atomically`]).
pub fn write_run(path: &Path, log: &RunLog) -> Result<(), RecordError> {
    let mut file = RunFile::create(
        path,
        &log.run_metadata,
        &log.attachments,
        log.file_options(),
    )?;
    for stage in &log.stages {
        file.write_stage(stage)?;
    }
    file.commit(&log.plan)
}

/// The run file's bytes. The same log gives the same bytes, and they are those [`write_run`]
/// and a [`RunFile`] fed the same stages write.
pub fn encode_run(log: &RunLog) -> Result<Vec<u8>, RecordError> {
    let mut writer = RunWriter::start(
        Cursor::new(Vec::new()),
        &log.run_metadata,
        &log.attachments,
        log.file_options(),
    )?;
    for stage in &log.stages {
        writer.write_stage(stage)?;
    }
    Ok(writer.finish(&log.plan)?.into_inner())
}

/// A run being written record by record: the inputs and the run's metadata first, then each
/// stage (its record, canonical output and views) as it is handed over, the plan last (the
/// runner settles it as it goes). Only the open chunk is held in memory, so a run's size does
/// not bound what a process must hold. The bytes depend only on what is handed over, in order.
pub struct RunWriter<W: Write + Seek> {
    writer: mcap::Writer<W>,
    schema_ids: BTreeMap<&'static str, u16>,
    options: FileOptions,
}

impl<W: Write + Seek> RunWriter<W> {
    /// Starts a run on `sink` with its metadata and input files (each as
    /// `stored_attachment` says); a reproducible run records no wall times.
    pub fn start(
        sink: W,
        run_metadata: &BTreeMap<String, String>,
        attachments: &[InputAttachment],
        options: FileOptions,
    ) -> Result<Self, RecordError> {
        let reproducible = options.reproducible;
        let mut writer = write_options().create(sink).map_err(encode_error)?;
        for attachment in attachments {
            let (media_type, data) = stored_attachment(attachment)?;
            writer
                .attach(&Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: attachment.name.clone(),
                    media_type,
                    data,
                })
                .map_err(encode_error)?;
        }
        let mut run_metadata = run_metadata.clone();
        run_metadata.insert("format".into(), RUN_FORMAT.into());
        if reproducible {
            run_metadata.insert(
                REPRODUCIBLE_METADATA.into(),
                "true: no wall times recorded".into(),
            );
        }
        writer
            .write_metadata(&Metadata {
                name: "run".into(),
                metadata: run_metadata,
            })
            .map_err(encode_error)?;
        Ok(RunWriter {
            writer,
            schema_ids: BTreeMap::new(),
            options,
        })
    }

    /// Writes one stage: its metadata record, its canonical output, its views.
    pub fn write_stage(&mut self, stage: &StageLog) -> Result<(), RecordError> {
        let writer = &mut self.writer;
        let topic = stage.record.canonical_topic();
        writer
            .write_metadata(&Metadata {
                name: format!("{STAGE_METADATA_PREFIX}{}", stage.record.name()),
                metadata: stage_metadata(&stage.record, &topic, self.options.reproducible),
            })
            .map_err(encode_error)?;

        let channel = writer
            .add_channel(
                0,
                &topic,
                CANONICAL_ENCODING,
                &BTreeMap::from([("output_sha256".into(), stage.record.output.to_hex())]),
            )
            .map_err(encode_error)?;
        writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: channel,
                    sequence: 0,
                    log_time: 0,
                    publish_time: 0,
                },
                &stage.canonical_output,
            )
            .map_err(encode_error)?;

        let encoded = encoded_views(&stage.views, self.options.pictures)?;
        for (sequence, (view, bytes)) in stage.views.iter().zip(encoded).enumerate() {
            let schema_id = match view.schema() {
                None => 0,
                Some(schema) => match self.schema_ids.get(schema.name()) {
                    Some(&id) => id,
                    None => {
                        let id = writer
                            .add_schema(
                                schema.name(),
                                foxglove::MESSAGE_ENCODING,
                                schema.descriptor_set(),
                            )
                            .map_err(encode_error)?;
                        self.schema_ids.insert(schema.name(), id);
                        id
                    }
                },
            };
            let channel = writer
                .add_channel(
                    schema_id,
                    &view.topic,
                    view.view.message_encoding(),
                    &BTreeMap::from([(
                        TIMELINE_OFFSET_METADATA.into(),
                        view.timeline_offset_ns.to_string(),
                    )]),
                )
                .map_err(encode_error)?;
            let time_ns = view.run_time_ns();
            writer
                .write_to_known_channel(
                    &MessageHeader {
                        channel_id: channel,
                        sequence: sequence as u32,
                        log_time: time_ns,
                        publish_time: time_ns,
                    },
                    &bytes,
                )
                .map_err(encode_error)?;
        }
        Ok(())
    }

    /// Writes the plan (when there is one) and the summary, and hands the sink back.
    pub fn finish(mut self, plan: &[PlanEntry]) -> Result<W, RecordError> {
        if !plan.is_empty() {
            self.writer
                .write_metadata(&Metadata {
                    name: PLAN_METADATA.into(),
                    metadata: plan
                        .iter()
                        .map(|e| (e.name.clone(), e.value_text()))
                        .collect(),
                })
                .map_err(encode_error)?;
        }
        self.writer.finish().map_err(encode_error)?;
        Ok(self.writer.into_inner())
    }
}

/// A run file being written to its path: a [`RunWriter`] on a [`PartialFile`] beside it,
/// renamed over the path by [`RunFile::commit`]; dropped uncommitted (a failed run), it leaves
/// nothing behind and an earlier file at the path untouched.
pub struct RunFile {
    writer: RunWriter<PartialFile>,
    path: PathBuf,
}

impl RunFile {
    /// Starts the run file at `path` (see [`RunWriter::start`]).
    pub fn create(
        path: &Path,
        run_metadata: &BTreeMap<String, String>,
        attachments: &[InputAttachment],
        options: FileOptions,
    ) -> Result<RunFile, RecordError> {
        let unwritable = |source| RecordError::Unwritable {
            path: path.to_owned(),
            source,
        };
        let file = PartialFile::create(path).map_err(unwritable)?;
        let writer = RunWriter::start(file, run_metadata, attachments, options)
            .map_err(|e| written_error(path, e))?;
        Ok(RunFile {
            writer,
            path: path.to_owned(),
        })
    }

    /// See [`RunWriter::write_stage`].
    pub fn write_stage(&mut self, stage: &StageLog) -> Result<(), RecordError> {
        self.writer
            .write_stage(stage)
            .map_err(|e| written_error(&self.path, e))
    }

    /// Finishes the file (see [`RunWriter::finish`]), flushes it to disk and renames it over its
    /// path.
    pub fn commit(self, plan: &[PlanEntry]) -> Result<(), RecordError> {
        let path = self.path;
        let file = self
            .writer
            .finish(plan)
            .map_err(|e| written_error(&path, e))?;
        file.commit()
            .map_err(|source| RecordError::Unwritable { path, source })
    }
}

/// An error of the writer on the file at `path`, said as the file's.
fn written_error(path: &Path, error: RecordError) -> RecordError {
    match error {
        RecordError::Write(source) => RecordError::Unwritable {
            path: path.to_owned(),
            source,
        },
        RecordError::Encode(reason) => RecordError::Unwritable {
            path: path.to_owned(),
            source: std::io::Error::other(reason),
        },
        other => other,
    }
}

/// An attachment as read back (its CRC checked).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedAttachment {
    pub name: String,
    pub media_type: String,
    pub data: Vec<u8>,
}

/// A message as read back.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedMessage {
    pub topic: String,
    pub message_encoding: String,
    pub schema_name: Option<String>,
    /// On the run's timeline.
    pub log_time_ns: u64,
    /// Where the clock of the stage that wrote the message starts on the run's timeline (its
    /// channel's `timeline_offset_ns`; 0 where there is none).
    pub timeline_offset_ns: u64,
    pub data: Vec<u8>,
}

/// A run file as plain data.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedRun {
    pub path: PathBuf,
    pub library: String,
    pub run_metadata: BTreeMap<String, String>,
    /// Stage records in the order they were written (the pipeline order).
    pub stages: Vec<StageRecord>,
    pub attachments: Vec<RecordedAttachment>,
    pub messages: Vec<RecordedMessage>,
    /// The run's plan (empty for runs written before plans), in pipeline order.
    pub plan: Vec<super::PlanEntry>,
    /// Damage read around (a damaged summary, lost byte ranges of the data section, or the
    /// losses a recovered file declares), to be said wherever the run is used.
    pub recovered: Vec<ReadFinding>,
}

impl RecordedRun {
    pub fn stage(&self, stage: StageId) -> Option<&StageRecord> {
        self.stages.iter().find(|s| s.stage == stage)
    }

    pub fn stage_named(&self, name: &str) -> Option<&StageRecord> {
        self.stages.iter().find(|s| s.name() == name)
    }

    pub fn messages_on<'a>(&'a self, topic: &str) -> impl Iterator<Item = &'a RecordedMessage> {
        let topic = topic.to_owned();
        self.messages.iter().filter(move |m| m.topic == topic)
    }

    pub fn attachment(&self, name: &str) -> Option<&RecordedAttachment> {
        self.attachments.iter().find(|a| a.name == name)
    }
}

/// Reads a whole run file, checking every CRC: chunks (before decompressing them), data section,
/// summary section, and attachments (which `mcap::parse_record` checks).
pub fn read_run(path: &Path) -> Result<RecordedRun, RecordError> {
    decode_run(path, &run_file_bytes(path)?)
}

/// Reads a run file as [`read_run`] does, but returns every [`ReadFinding`] instead of refusing
/// the run for one (for `inspect`).
pub fn read_run_with_findings(path: &Path) -> Result<(RecordedRun, Vec<ReadFinding>), RecordError> {
    decode_run_with_findings(path, &run_file_bytes(path)?)
}

/// A run file's bytes, its size checked against [`MAX_RUN_FILE_BYTES`] before it is read.
pub(super) fn run_file_bytes(path: &Path) -> Result<Vec<u8>, RecordError> {
    let unreadable = |source| RecordError::Unreadable {
        path: path.to_owned(),
        source,
    };
    let size = std::fs::metadata(path).map_err(unreadable)?.len();
    if size > MAX_RUN_FILE_BYTES {
        return Err(RecordError::TooLarge {
            path: path.to_owned(),
            bytes: size,
            limit: MAX_RUN_FILE_BYTES,
        });
    }
    let bytes = std::fs::read(path).map_err(unreadable)?;
    Ok(bytes)
}

/// A view channel's place on the run's timeline, from its metadata (0 where there is none).
pub(super) fn timeline_offset_ns(metadata: &std::collections::BTreeMap<String, String>) -> u64 {
    metadata
        .get(TIMELINE_OFFSET_METADATA)
        .and_then(|t| t.parse().ok())
        .unwrap_or(0)
}

struct Channel {
    topic: String,
    message_encoding: String,
    schema_id: u16,
    timeline_offset_ns: u64,
}

impl Channel {
    fn from_record(c: mcap::records::Channel) -> Self {
        Channel {
            timeline_offset_ns: timeline_offset_ns(&c.metadata),
            topic: c.topic,
            message_encoding: c.message_encoding,
            schema_id: c.schema_id,
        }
    }
}

/// Decodes run-file bytes; `path` is only used in messages. A run that breaks a rule (see
/// [`ReadFinding`]) is refused; a damaged summary is read around and noted in `recovered`.
pub fn decode_run(path: &Path, bytes: &[u8]) -> Result<RecordedRun, RecordError> {
    let (run, findings) = decode_run_with_findings(path, bytes)?;
    match findings.into_iter().find(|f| !f.is_recovered_damage()) {
        Some(finding) => Err(RecordError::Breaks {
            path: path.to_owned(),
            finding,
        }),
        None => Ok(run),
    }
}

/// What a run's attachments and metadata break of the rules.
fn rule_findings(
    attachments: &[RecordedAttachment],
    metadata: &[(String, BTreeMap<String, String>)],
) -> Vec<ReadFinding> {
    let mut findings = Vec::new();
    let mut names: BTreeMap<&str, usize> = BTreeMap::new();
    for a in attachments {
        *names.entry(&a.name).or_default() += 1;
        if super::InputRole::from_name(&a.name).is_none() && a.name != "scene" {
            findings.push(ReadFinding::UnknownAttachment {
                name: a.name.clone(),
            });
        }
        if a.data.len() > MAX_ATTACHMENT_BYTES {
            findings.push(ReadFinding::AttachmentTooLarge {
                name: a.name.clone(),
                bytes: a.data.len(),
                limit: MAX_ATTACHMENT_BYTES,
            });
        }
    }
    // A second input of one role is the worst: a reader would silently pick one. First, then.
    let duplicates = names
        .into_iter()
        .filter(|&(_, count)| count > 1)
        .map(|(name, count)| ReadFinding::DuplicateAttachment {
            name: name.to_owned(),
            count,
        });
    findings.splice(0..0, duplicates);
    let mut records: BTreeMap<&str, usize> = BTreeMap::new();
    for (name, fields) in metadata {
        *records.entry(name).or_default() += 1;
        let bytes: usize = fields.iter().map(|(k, v)| k.len() + v.len()).sum();
        if bytes > MAX_METADATA_BYTES {
            findings.push(ReadFinding::MetadataTooLarge {
                name: name.clone(),
                bytes,
                limit: MAX_METADATA_BYTES,
            });
        }
    }
    for (name, count) in records {
        if count > 1 {
            findings.push(ReadFinding::DuplicateMetadata {
                name: name.to_owned(),
                count,
            });
        }
    }
    findings
}

/// A reader that checks every CRC and length of a run file of `file_len` bytes.
fn strict_reader(file_len: usize) -> LinearReader {
    LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(false)
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(record_length_limit(file_len)),
    )
}

/// Decodes run-file bytes, returning the run with every [`ReadFinding`].
pub fn decode_run_with_findings(
    path: &Path,
    bytes: &[u8],
) -> Result<(RecordedRun, Vec<ReadFinding>), RecordError> {
    let corrupt = |reason: String| RecordError::Corrupt {
        path: path.to_owned(),
        reason,
    };
    let mut reader = strict_reader(bytes.len());
    let mut fed = 0usize;

    let mut library = String::new();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, Channel> = BTreeMap::new();
    let mut metadata: Vec<(String, BTreeMap<String, String>)> = Vec::new();
    let mut attachments = Vec::new();
    let mut messages = Vec::new();
    let mut saw_footer = false;
    let mut saw_data_end = false;
    let mut findings = Vec::new();

    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(event) => event,
            // The data section ended intact: what follows is only the summary's index.
            Err(e) if saw_data_end && !saw_footer => {
                findings.push(ReadFinding::SummaryDamaged {
                    reason: e.to_string(),
                });
                break;
            }
            Err(e) => {
                let strict = locate_damage(path, bytes, fed, e.to_string());
                if saw_footer {
                    return Err(strict);
                }
                return super::salvage::decode_salvaged(path, bytes, strict);
            }
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(bytes.len() - fed);
                reader.insert(n).copy_from_slice(&bytes[fed..fed + n]);
                reader.notify_read(n);
                fed += n;
            }
            LinearReadEvent::Record { data, opcode } => {
                if saw_footer {
                    findings.push(ReadFinding::RecordAfterFooter);
                }
                let record = match super::salvage::parse_walked(opcode, data) {
                    Ok(record) => record,
                    Err(e) if saw_data_end => {
                        findings.push(ReadFinding::SummaryDamaged {
                            reason: e.to_string(),
                        });
                        break;
                    }
                    Err(e) => {
                        return super::salvage::decode_salvaged(path, bytes, corrupt(e.to_string()))
                    }
                };
                match record {
                    Record::Header(h) => library = h.library,
                    Record::Schema { header, .. } => {
                        schemas.insert(header.id, header.name);
                    }
                    Record::Channel(c) => {
                        channels.insert(c.id, Channel::from_record(c));
                    }
                    Record::Message { header, data } => {
                        let Some(channel) = channels.get(&header.channel_id) else {
                            let strict = corrupt(format!(
                                "message on undeclared channel {}",
                                header.channel_id
                            ));
                            return super::salvage::decode_salvaged(path, bytes, strict);
                        };
                        messages.push(RecordedMessage {
                            topic: channel.topic.clone(),
                            message_encoding: channel.message_encoding.clone(),
                            schema_name: schemas.get(&channel.schema_id).cloned(),
                            log_time_ns: header.log_time,
                            timeline_offset_ns: channel.timeline_offset_ns,
                            data: data.into_owned(),
                        });
                    }
                    Record::Attachment { header, data, .. } => {
                        attachments.push(RecordedAttachment {
                            name: header.name,
                            media_type: header.media_type,
                            data: data.into_owned(),
                        });
                    }
                    Record::Metadata(m) => metadata.push((m.name, m.metadata)),
                    Record::Footer(_) => saw_footer = true,
                    Record::DataEnd(_) => saw_data_end = true,
                    _ => {}
                }
            }
        }
    }
    if !saw_footer && !saw_data_end {
        let strict = corrupt("the file ends before its footer (truncated?)".into());
        return super::salvage::decode_salvaged(path, bytes, strict);
    }

    if !saw_footer && findings.is_empty() {
        findings.push(ReadFinding::SummaryDamaged {
            reason: "the file ends after its data section (truncated summary)".into(),
        });
    }
    assemble_run(path, library, metadata, attachments, messages, findings)
}

/// The run of the records read: its metadata parsed into stage records, its rules checked.
pub(super) fn assemble_run(
    path: &Path,
    library: String,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    attachments: Vec<RecordedAttachment>,
    messages: Vec<RecordedMessage>,
    mut findings: Vec<ReadFinding>,
) -> Result<(RecordedRun, Vec<ReadFinding>), RecordError> {
    let corrupt = |reason: String| RecordError::Corrupt {
        path: path.to_owned(),
        reason,
    };
    let mut attachments = attachments;
    for attachment in &mut attachments {
        match decompressed_attachment(attachment) {
            Ok(Some(original)) => *attachment = original,
            Ok(None) => {}
            Err(problem) => findings.push(ReadFinding::AttachmentUndecodable {
                name: attachment.name.clone(),
                problem,
            }),
        }
    }
    findings.extend(rule_findings(&attachments, &metadata));
    let mut run_metadata = None;
    let mut stages = Vec::new();
    let mut plan = Vec::new();
    for (name, fields) in metadata {
        if name == "run" {
            run_metadata = Some(fields);
        } else if name == PLAN_METADATA {
            plan = parsed_plan(path, &fields)?;
        } else if name == super::salvage::RECOVERY_METADATA {
            findings.extend(super::salvage::declared_losses(&fields));
        } else if let Some(stage) = name.strip_prefix(STAGE_METADATA_PREFIX) {
            stages.push(parse_stage_metadata(path, &name, stage, &fields)?);
        }
    }
    let run_metadata = run_metadata
        .ok_or_else(|| corrupt("no `run` metadata record: not a skinage run".into()))?;
    if run_metadata.get("format").map(String::as_str) != Some(RUN_FORMAT) {
        return Err(corrupt(format!(
            "run format {:?}, expected {RUN_FORMAT}",
            run_metadata.get("format")
        )));
    }
    let recovered = findings
        .iter()
        .filter(|f| f.is_recovered_damage())
        .cloned()
        .collect();
    Ok((
        RecordedRun {
            path: path.to_owned(),
            library,
            run_metadata,
            stages,
            attachments,
            messages,
            plan,
            recovered,
        },
        findings,
    ))
}

/// The name of the metadata record holding the run's plan.
const PLAN_METADATA: &str = "plan";

/// The `plan` record's entries, in the order of [`super::sort_plan`].
fn parsed_plan(
    path: &Path,
    fields: &BTreeMap<String, String>,
) -> Result<Vec<super::PlanEntry>, RecordError> {
    let mut plan = Vec::new();
    for (name, value) in fields {
        let entry = super::PlanEntry::parse(name, value).ok_or_else(|| RecordError::Corrupt {
            path: path.to_owned(),
            reason: format!("plan entry `{name}` = {value:?} is not `<ran|reused|skipped>: <why>`"),
        })?;
        plan.push(entry);
    }
    let order = |name: &str| {
        super::parse_stage_name(name.split('.').next().unwrap_or(name)).map(|(stage, _)| stage)
    };
    plan.sort_by(|a, b| {
        order(&a.name)
            .cmp(&order(&b.name))
            .then(a.name.cmp(&b.name))
    });
    Ok(plan)
}

/// Names the chunk around byte `fed` (where reading stopped) and the topics it holds, when the
/// summary section checks (its CRC and every record's layout, so nothing in a damaged one
/// sizes an allocation); otherwise a plain [`RecordError::Corrupt`].
fn locate_damage(path: &Path, bytes: &[u8], fed: usize, reason: String) -> RecordError {
    if let Some(summary) = super::salvage::trusted_summary(bytes) {
        let fed = fed as u64;
        if let Some(chunk) = summary
            .chunk_indexes
            .iter()
            .find(|c| c.chunk_start_offset < fed && fed <= c.chunk_start_offset + c.chunk_length)
        {
            let mut topics: Vec<String> = chunk
                .message_index_offsets
                .keys()
                .filter_map(|id| summary.channels.get(id).map(|c| c.topic.clone()))
                .collect();
            topics.sort();
            return RecordError::CorruptChunk {
                path: path.to_owned(),
                offset: chunk.chunk_start_offset,
                reason,
                topics,
            };
        }
    }
    RecordError::Corrupt {
        path: path.to_owned(),
        reason,
    }
}

fn parse_stage_metadata(
    path: &Path,
    record_name: &str,
    stage_name: &str,
    fields: &BTreeMap<String, String>,
) -> Result<StageRecord, RecordError> {
    let bad = |problem: String| RecordError::BadMetadata {
        path: path.to_owned(),
        record: record_name.to_owned(),
        problem,
    };
    let field = |key: &str| {
        fields
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| bad(format!("missing field `{key}`")))
    };
    let digest = |key: &str| {
        let text = field(key)?;
        Sha256Digest::from_hex(text)
            .ok_or_else(|| bad(format!("`{key}` is not a SHA-256 hex digest")))
    };
    let (stage, instance) =
        parse_stage_name(stage_name).ok_or_else(|| bad(format!("unknown stage `{stage_name}`")))?;
    let version = field("version")?
        .parse::<u32>()
        .map_err(|_| bad("`version` is not an integer".into()))?;
    let parameters_hex = field("parameters")?;
    if parameters_hex.len() % 2 != 0 || !parameters_hex.is_ascii() {
        return Err(bad("`parameters` is not hex".into()));
    }
    let parameters = (0..parameters_hex.len() / 2)
        .map(|k| u8::from_str_radix(&parameters_hex[2 * k..2 * k + 2], 16))
        .collect::<Result<Vec<u8>, _>>()
        .map_err(|_| bad("`parameters` is not hex".into()))?;

    #[derive(serde::Deserialize)]
    struct RawInput {
        label: String,
        sha256: String,
    }
    let raw_inputs: Vec<RawInput> =
        serde_json::from_str(field("inputs")?).map_err(|e| bad(format!("`inputs`: {e}")))?;
    let inputs = raw_inputs
        .into_iter()
        .map(|i| {
            let label = InputLabel::parse(&i.label)
                .ok_or_else(|| bad(format!("unknown input label `{}`", i.label)))?;
            Sha256Digest::from_hex(&i.sha256)
                .map(|sha256| StageInput { label, sha256 })
                .ok_or_else(|| bad("an input's `sha256` is not a digest".into()))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let counts: BTreeMap<String, u64> =
        serde_json::from_str(field("counts")?).map_err(|e| bad(format!("`counts`: {e}")))?;
    let warnings: Vec<String> =
        serde_json::from_str(field("warnings")?).map_err(|e| bad(format!("`warnings`: {e}")))?;
    // Runs written before notes existed have none.
    let notes: Vec<String> = match fields.get("notes") {
        None => Vec::new(),
        Some(text) => serde_json::from_str(text).map_err(|e| bad(format!("`notes`: {e}")))?,
    };
    // A reproducible run (and a run written before they existed) records no timed notes.
    let timed_notes: Vec<String> = match fields.get("timed_notes") {
        None => Vec::new(),
        Some(text) => serde_json::from_str(text).map_err(|e| bad(format!("`timed_notes`: {e}")))?,
    };
    // A reproducible run records no wall times.
    let wall_s = match fields.get("wall_s") {
        None => 0.0,
        Some(text) => text
            .parse::<f64>()
            .map_err(|_| bad("`wall_s` is not a number".into()))?,
    };
    Ok(StageRecord {
        stage,
        instance,
        version,
        parameters,
        inputs,
        key: digest("key")?,
        output: digest("output")?,
        counts,
        warnings,
        notes,
        timed_notes,
        wall_s,
    })
}

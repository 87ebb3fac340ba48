//! The run record: canonical encoding, SHA-256 digests, and the MCAP file of a run.
//!
//! This module is the only place that calls the `mcap` crate. A run is plain data ([`RunLog`]),
//! written either in one go ([`write_run`]) or stage by stage as the run goes ([`RunFile`]),
//! both through a temporary file that is renamed over the target when complete, so a failed run
//! never replaces a good file; both give the same bytes for the same run. Reading ([`read_run`])
//! checks every CRC, refuses records larger than [`MAX_RECORD_BYTES`] before decompressing them,
//! and returns plain data ([`RecordedRun`]) for `inspect`, `verify` and `export`.
//!
//! ## Layout of a run file
//! - **attachments**: the scene file (`scene`) and every input file by role (`face.mesh`,
//!   `face.texture`, …). Names are roles, never paths: nothing is written where a name says.
//! - **metadata** `run`: format, tool and version, scene name, original file names.
//! - **metadata** `stage.<name>`: one per stage record (see [`StageRecord`]).
//! - **metadata** `plan` (the last record before the summary: the runner settles it as it
//!   goes): per stage and sub-result (`expressions.smile`, `plasticity.band.60-70`)
//!   whether it `ran`, was `reused` or `skipped`, and why: `<decision>: <reason>`.
//! - **topic** `/<stage>/canonical`: the stage's canonical output bytes (message encoding
//!   [`CANONICAL_ENCODING`], no schema); its SHA-256 is the record's `output`.
//! - **topics** `/<stage>/…`: views for Foxglove in its published schemas, Protobuf-encoded
//!   (see [`foxglove`]).
//!
//! Message log times are nanoseconds on the run's timeline: simulated time, the expressions one
//! after the other (0 for static stages; see [`ViewMessage`]).

mod atomic;
mod canonical;
pub mod foxglove;
mod mcap_io;
mod pixels;
mod salvage;
mod sheet_layout;
mod stage;
mod verify;

pub use atomic::{remove_partial_files, write_file_atomically, PartialFile};
pub use canonical::{CanonicalEncode, CanonicalReader, CanonicalWriter, DecodeError, Sha256Digest};
pub use mcap_io::{
    decode_run, decode_run_with_findings, encode_run, read_run, read_run_with_findings, write_run,
    ReadFinding, RecordError, RecordedAttachment, RecordedMessage, RecordedRun, RunFile, RunWriter,
    CANONICAL_ENCODING, MAX_ATTACHMENT_BYTES, MAX_METADATA_BYTES, MAX_RECORD_BYTES,
    MAX_RUN_FILE_BYTES,
};
pub use pixels::{
    beside_picture_path, carried_pictures, compose_recorded, holds_previews, picture_file_stem,
    picture_notes, render_pixel_findings,
};
pub use salvage::{recover_run_file, LostRange, Recovery};
pub use sheet_layout::{CellSource, SheetLayout};
pub use stage::{
    parse_stage_name, stage_key, stage_name, InputLabel, InputRole, StageId, StageInput,
    StageRecord,
};
pub use verify::{verify_run, VerifyFinding};

use std::collections::BTreeMap;

/// An input file carried inside the run.
#[derive(Debug, Clone, PartialEq)]
pub struct InputAttachment {
    /// A role such as `scene` or `face.mesh`; never a path.
    pub name: String,
    pub media_type: String,
    pub bytes: Vec<u8>,
}

/// A message for a viewer.
///
/// Its time has two parts: `log_time_ns` on the stage's own clock (an expression's simulated
/// time from its start; 0 for a static view), and `timeline_offset_ns`, where that clock starts
/// on the run's timeline (the expressions one after the other, see docs/record-format.md). The
/// file's log time is their sum, and so is every timestamp the message holds; the offset is
/// also kept in the channel's metadata, so a reused view can be placed on another run's
/// timeline.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewMessage {
    pub topic: String,
    pub log_time_ns: u64,
    pub timeline_offset_ns: u64,
    pub view: foxglove::View,
}

impl ViewMessage {
    /// A view at `log_time_ns` on its stage's clock, at the start of the run's timeline.
    pub fn new(
        topic: impl Into<String>,
        log_time_ns: u64,
        view: impl Into<foxglove::View>,
    ) -> Self {
        let mut view = view.into();
        view.stamp_mut(log_time_ns);
        ViewMessage {
            topic: topic.into(),
            log_time_ns,
            timeline_offset_ns: 0,
            view,
        }
    }

    pub fn schema(&self) -> Option<foxglove::Schema> {
        self.view.schema()
    }

    /// The message's time on the run's timeline, ns.
    pub fn run_time_ns(&self) -> u64 {
        self.log_time_ns.saturating_add(self.timeline_offset_ns)
    }

    /// Places the view's stage clock at `offset_ns` on the run's timeline.
    pub fn set_timeline_offset(&mut self, offset_ns: u64) {
        self.timeline_offset_ns = offset_ns;
        let time_ns = self.run_time_ns();
        self.view.stamp_mut(time_ns);
    }
}

/// One stage as the run file holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct StageLog {
    pub record: StageRecord,
    /// The canonical output bytes whose SHA-256 is `record.output`.
    pub canonical_output: Vec<u8>,
    pub views: Vec<ViewMessage>,
}

/// A whole run as plain data, ready to be written.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunLog {
    pub run_metadata: BTreeMap<String, String>,
    pub attachments: Vec<InputAttachment>,
    pub stages: Vec<StageLog>,
    /// What the runner decided for each stage and sub-result, in the order it decided.
    pub plan: Vec<PlanEntry>,
    /// Write no wall times, so that the same inputs give the same file bytes on any machine
    /// and thread count (`run --reproducible`).
    pub reproducible: bool,
    /// How the run file carries the pictures (the exact ones are always beside the run).
    pub pictures: Pictures,
}

/// How a run file carries its pictures (`run --pictures`): the render stage's output lists
/// every picture's exact-pixel digest either way, so its hash does not depend on this.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Pictures {
    /// Each picture as its lossless PNG: the run alone holds the exact pixels.
    #[default]
    Exact,
    /// Each 8-bit picture as a JPEG preview ([`PREVIEW_JPEG_QUALITY`]); the exact pixels are
    /// the PNG files written beside the run. The 16-bit height layer stays PNG.
    Preview,
}

/// JPEG quality of a picture's preview in a run file (docs/record-format.md, "Size").
pub const PREVIEW_JPEG_QUALITY: u8 = 85;

/// What a run file is written with besides its records.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FileOptions {
    /// No wall times (see [`RunLog::reproducible`]).
    pub reproducible: bool,
    pub pictures: Pictures,
}

/// What became of one stage or sub-result in a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Decision {
    /// Computed in this run.
    Ran,
    /// Loaded (a cache entry or an earlier run whose key matched) instead of computed.
    Reused,
    /// Not needed by the scene's outputs (or adding nothing to them).
    Skipped,
}

impl Decision {
    pub fn as_str(self) -> &'static str {
        match self {
            Decision::Ran => "ran",
            Decision::Reused => "reused",
            Decision::Skipped => "skipped",
        }
    }

    pub fn from_name(name: &str) -> Option<Decision> {
        [Decision::Ran, Decision::Reused, Decision::Skipped]
            .into_iter()
            .find(|d| d.as_str() == name)
    }
}

/// Puts a plan in the order a run file gives it back: by stage (the pipeline's order), then by
/// name.
pub fn sort_plan(plan: &mut [PlanEntry]) {
    let stage = |name: &str| StageId::from_name(name.split('.').next().unwrap_or(name));
    plan.sort_by(|a, b| {
        stage(&a.name)
            .cmp(&stage(&b.name))
            .then_with(|| a.name.cmp(&b.name))
    });
}

/// One line of a run's plan: a stage or sub-result by record name, its decision and why.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanEntry {
    /// `face`, `expressions.smile`, `plasticity.band.60-70`, `render.age40`, …
    pub name: String,
    pub decision: Decision,
    pub reason: String,
}

impl PlanEntry {
    pub fn new(name: impl Into<String>, decision: Decision, reason: impl Into<String>) -> Self {
        PlanEntry {
            name: name.into(),
            decision,
            reason: reason.into(),
        }
    }

    /// The entry as the run file's `plan` metadata holds it: `<decision>: <reason>`.
    pub fn value_text(&self) -> String {
        format!("{}: {}", self.decision.as_str(), self.reason)
    }

    /// Parses [`PlanEntry::value_text`] back; `None` for text that is not one.
    pub fn parse(name: &str, value: &str) -> Option<PlanEntry> {
        let (decision, reason) = value.split_once(": ")?;
        Some(PlanEntry::new(name, Decision::from_name(decision)?, reason))
    }
}

impl RunLog {
    /// The options the log's file is written with.
    pub fn file_options(&self) -> FileOptions {
        FileOptions {
            reproducible: self.reproducible,
            pictures: self.pictures,
        }
    }

    pub fn stage(&self, stage: StageId) -> Option<&StageLog> {
        self.stages.iter().find(|s| s.record.stage == stage)
    }

    /// The record named `name` (`face`, `expressions.smile`).
    pub fn stage_named(&self, name: &str) -> Option<&StageLog> {
        self.stages.iter().find(|s| s.record.name() == name)
    }
}

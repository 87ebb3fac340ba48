//! The stage cache: stage records with their canonical output and views, found by stage key.
//!
//! A stage key hashes the stage's name, version, parameters and input hashes
//! ([`crate::record::stage_key`]); equal keys mean an output that may be reused. An entry is
//! looked up in a cache folder (`<key>.mcap`, written atomically) or in earlier run files.
//! Nothing found is trusted: an entry is used only when it decodes (every MCAP CRC holds), it
//! records the key asked for under the name asked for, and its canonical bytes hash to the
//! output it records. Anything else is a [`Lookup::Damaged`] that names the entry and the
//! problem; the caller recomputes and the fresh result replaces the entry.
//!
//! An entry file is a run file of one stage (the same format, read by the same reader). The
//! folder is kept under a size limit by removing the entries used longest ago first (their
//! modification time is refreshed on every hit); the limit never changes a run's results.

use crate::record::{
    self, foxglove, RecordedRun, RunLog, Sha256Digest, StageLog, StageRecord, ViewMessage,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The default size limit of a cache folder, bytes.
pub const DEFAULT_LIMIT_BYTES: u64 = 4 << 30;

#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("cache folder {folder}: cannot write there: {source}")]
    Unwritable {
        folder: PathBuf,
        source: std::io::Error,
    },
    #[error("cache folder {folder}: cannot list it: {source}")]
    Unreadable {
        folder: PathBuf,
        source: std::io::Error,
    },
    #[error("cache entry {path}: cannot encode it: {source}")]
    Encode {
        path: PathBuf,
        source: record::RecordError,
    },
}

/// What a lookup found.
#[derive(Debug)]
pub enum Lookup {
    Miss,
    /// A verified entry, and where it came from (for the plan).
    Hit {
        stage: Box<StageLog>,
        from: String,
    },
    /// An entry that cannot be trusted: where, and why.
    Damaged {
        from: String,
        problem: String,
    },
}

/// A cache folder with its size limit.
#[derive(Debug, Clone)]
pub struct StageCache {
    folder: PathBuf,
    limit_bytes: u64,
}

impl StageCache {
    /// The cache at `folder` (created if absent), refused unless a file can be written there:
    /// checked before any work starts.
    pub fn open(folder: &Path, limit_bytes: u64) -> Result<StageCache, CacheError> {
        let unwritable = |source| CacheError::Unwritable {
            folder: folder.to_owned(),
            source,
        };
        std::fs::create_dir_all(folder).map_err(unwritable)?;
        let probe = folder.join(".skinage-write-probe");
        record::write_file_atomically(&probe, b"probe").map_err(unwritable)?;
        std::fs::remove_file(&probe).map_err(unwritable)?;
        Ok(StageCache {
            folder: folder.to_owned(),
            limit_bytes,
        })
    }

    pub fn folder(&self) -> &Path {
        &self.folder
    }

    /// The file of the entry with `key`.
    pub fn entry_path(&self, key: &Sha256Digest) -> PathBuf {
        self.folder.join(format!("{}.mcap", key.to_hex()))
    }

    /// The entry of stage record `name` with `key`, verified.
    pub fn load(&self, key: &Sha256Digest, name: &str) -> Lookup {
        let path = self.entry_path(key);
        let bytes = match std::fs::read(&path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Lookup::Miss,
            Err(e) => {
                return Lookup::Damaged {
                    from: path.display().to_string(),
                    problem: format!("cannot read it: {e}"),
                }
            }
        };
        let from = path.display().to_string();
        let found = record::decode_run(&path, &bytes)
            .map_err(|e| e.to_string())
            .and_then(|run| verified_stage(&run, key, name));
        match found {
            Ok(stage) => {
                // Used now: the last to be pruned.
                let _ = std::fs::File::options()
                    .append(true)
                    .open(&path)
                    .and_then(|f| f.set_modified(std::time::SystemTime::now()));
                Lookup::Hit {
                    stage: Box::new(stage),
                    from,
                }
            }
            Err(problem) => Lookup::Damaged { from, problem },
        }
    }

    /// Writes `stage` as the entry of its key (atomically), then keeps the folder under its
    /// limit.
    pub fn store(&self, stage: &StageLog) -> Result<(), CacheError> {
        let path = self.entry_path(&stage.record.key);
        let log = RunLog {
            run_metadata: BTreeMap::from([("cache_entry".to_owned(), stage.record.name())]),
            attachments: Vec::new(),
            stages: vec![stage.clone()],
            plan: Vec::new(),
            reproducible: false,
            // A cache entry keeps the exact pictures, so a reused render is the render.
            pictures: record::Pictures::Exact,
        };
        let bytes = record::encode_run(&log).map_err(|source| CacheError::Encode {
            path: path.clone(),
            source,
        })?;
        record::write_file_atomically(&path, &bytes).map_err(|source| CacheError::Unwritable {
            folder: self.folder.clone(),
            source,
        })?;
        self.prune(self.limit_bytes)?;
        Ok(())
    }

    /// Removes entries, used longest ago first, until the folder's entries total at most
    /// `limit_bytes`; returns (entries removed, bytes kept).
    pub fn prune(&self, limit_bytes: u64) -> Result<(usize, u64), CacheError> {
        let unreadable = |source| CacheError::Unreadable {
            folder: self.folder.clone(),
            source,
        };
        let mut entries = Vec::new();
        for item in std::fs::read_dir(&self.folder).map_err(unreadable)? {
            let item = item.map_err(unreadable)?;
            let path = item.path();
            if path.extension().and_then(|e| e.to_str()) != Some("mcap") {
                continue;
            }
            let meta = item.metadata().map_err(unreadable)?;
            let used = meta.modified().unwrap_or(std::time::UNIX_EPOCH);
            entries.push((used, path, meta.len()));
        }
        entries.sort();
        let mut total: u64 = entries.iter().map(|e| e.2).sum();
        let mut removed = 0;
        for (_, path, len) in entries {
            if total <= limit_bytes {
                break;
            }
            std::fs::remove_file(&path).map_err(|source| CacheError::Unwritable {
                folder: self.folder.clone(),
                source,
            })?;
            total -= len;
            removed += 1;
        }
        Ok((removed, total))
    }
}

/// Where earlier results are looked up: a cache folder, earlier run files, or both.
#[derive(Debug, Default)]
pub struct Reuse {
    pub cache: Option<StageCache>,
    /// Earlier runs (`--reuse`), each with its stages by key.
    pub earlier: Vec<(PathBuf, BTreeMap<Sha256Digest, StageLog>)>,
}

impl Reuse {
    /// Reuses nothing.
    pub fn none() -> Reuse {
        Reuse::default()
    }

    pub fn is_off(&self) -> bool {
        self.cache.is_none() && self.earlier.is_empty()
    }

    /// Adds the stages of the earlier run `run`, each verified against its recorded output
    /// hash (a stage whose bytes do not hash to it is left out).
    pub fn add_run(&mut self, run: &RecordedRun) {
        let mut by_key = BTreeMap::new();
        for record in &run.stages {
            if let Ok(stage) = verified_stage_log(run, record) {
                by_key.insert(record.key, stage);
            }
        }
        self.earlier.push((run.path.clone(), by_key));
    }

    /// The stage `name` with `key`: from the cache folder first, then the earlier runs.
    pub fn find(&self, key: &Sha256Digest, name: &str) -> Lookup {
        let mut damaged = None;
        if let Some(cache) = &self.cache {
            match cache.load(key, name) {
                Lookup::Miss => {}
                hit @ Lookup::Hit { .. } => return hit,
                d @ Lookup::Damaged { .. } => damaged = Some(d),
            }
        }
        for (path, stages) in &self.earlier {
            if let Some(stage) = stages.get(key).filter(|s| s.record.name() == name) {
                return Lookup::Hit {
                    stage: Box::new(stage.clone()),
                    from: path.display().to_string(),
                };
            }
        }
        damaged.unwrap_or(Lookup::Miss)
    }

    /// Keeps a freshly computed stage in the cache folder, if there is one.
    pub fn store(&self, stage: &StageLog) -> Result<(), CacheError> {
        match &self.cache {
            Some(cache) => cache.store(stage),
            None => Ok(()),
        }
    }
}

/// The one stage of a cache entry, checked: its name, its key and its output hash.
fn verified_stage(run: &RecordedRun, key: &Sha256Digest, name: &str) -> Result<StageLog, String> {
    let [record] = run.stages.as_slice() else {
        return Err(format!(
            "it holds {} stage records, not one",
            run.stages.len()
        ));
    };
    if record.name() != name {
        return Err(format!("it holds stage `{}`, not `{name}`", record.name()));
    }
    if record.key != *key {
        return Err(format!(
            "it records key {}, not {}",
            record.key.short(),
            key.short()
        ));
    }
    let recomputed = record::stage_key(
        &record.name(),
        record.version,
        &record.parameters,
        &record.inputs,
    );
    if recomputed != record.key {
        return Err(format!(
            "its parameters and inputs hash to key {}, not the {} it records",
            recomputed.short(),
            record.key.short()
        ));
    }
    verified_stage_log(run, record)
}

/// A recorded stage with its canonical bytes (which must hash to its output) and its views:
/// the messages on its topics (`/<stage>/<instance>/…`; for a stage without an instance, those
/// under `/<stage>/` that belong to none of its instances).
fn verified_stage_log(run: &RecordedRun, record: &StageRecord) -> Result<StageLog, String> {
    let canonical_topic = record.canonical_topic();
    let canonical = run
        .messages_on(&canonical_topic)
        .next()
        .ok_or_else(|| format!("no message on {canonical_topic}"))?;
    let actual = Sha256Digest::of(&canonical.data);
    if actual != record.output {
        return Err(format!(
            "its output bytes hash to {}, not the {} it records",
            actual.short(),
            record.output.short()
        ));
    }
    let stage = record.stage.as_str();
    let prefix = match &record.instance {
        Some(instance) => format!("/{stage}/{instance}/"),
        None => format!("/{stage}/"),
    };
    let instance_prefixes: Vec<String> = run
        .stages
        .iter()
        .filter(|r| r.stage == record.stage)
        .filter_map(|r| r.instance.as_ref())
        .map(|i| format!("/{stage}/{i}/"))
        .collect();
    let mut views = Vec::new();
    for message in &run.messages {
        let mine = message.topic.starts_with(&prefix)
            && message.topic != canonical_topic
            && (record.instance.is_some()
                || !instance_prefixes
                    .iter()
                    .any(|p| message.topic.starts_with(p)));
        if !mine {
            continue;
        }
        let schema = match message.schema_name.as_deref() {
            Some(name) => foxglove::Schema::from_name(name)
                .ok_or_else(|| format!("topic {} has unknown schema {name}", message.topic))?,
            None if message.message_encoding == foxglove::LAYOUT_ENCODING => {
                views.push(ViewMessage::new(
                    message.topic.clone(),
                    message.log_time_ns,
                    foxglove::View::Layout(message.data.clone()),
                ));
                continue;
            }
            None => return Err(format!("topic {} has no schema", message.topic)),
        };
        if message.message_encoding != foxglove::MESSAGE_ENCODING {
            return Err(format!(
                "topic {} is in `{}`, not {} (written by an older skinage)",
                message.topic,
                message.message_encoding,
                foxglove::MESSAGE_ENCODING
            ));
        }
        let view = foxglove::View::decode(schema, &message.data)
            .map_err(|e| format!("a message on {} does not decode: {e}", message.topic))?;
        // Back on the stage's own clock: the runner places it on this run's timeline.
        let stage_time_ns = message
            .log_time_ns
            .checked_sub(message.timeline_offset_ns)
            .ok_or_else(|| format!("a message on {} precedes its offset", message.topic))?;
        views.push(ViewMessage::new(message.topic.clone(), stage_time_ns, view));
    }
    Ok(StageLog {
        record: record.clone(),
        canonical_output: canonical.data.clone(),
        views,
    })
}

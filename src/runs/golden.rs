//! `skinage golden check|update`: every scene in `pipelines/` marked `golden = true` is run
//! and each stage's key and output hash compared with `golden/<scene>.json`.
//!
//! A golden file is written by `update` only from a run that has been checked by other means
//! (its pictures looked at, its tests passing); `check` then fails on any change of result —
//! a physics parameter, an input file, or code that computes differently.

use super::{StageHashes, StageVerdict};
use crate::record::Sha256Digest;
use crate::scene::Scene;
use std::path::{Path, PathBuf};

/// The format tag of golden files.
pub const GOLDEN_FORMAT: &str = "skinage.golden.v1";

#[derive(Debug, thiserror::Error)]
pub enum GoldenError {
    #[error("{path}: cannot read: {source}")]
    Unreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a golden file: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: no golden file for golden scene `{scene}`; run `skinage golden update` once its results have been checked")]
    Missing { path: PathBuf, scene: String },
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Pipeline(#[from] crate::pipeline::PipelineError),
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// A golden file: each stage record's hashes, in pipeline order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Golden {
    pub scene: String,
    pub stages: Vec<(String, StageHashes)>,
}

impl Golden {
    pub fn to_json(&self) -> String {
        let stages: Vec<serde_json::Value> = self
            .stages
            .iter()
            .map(|(name, h)| {
                serde_json::json!({"stage": name, "key": h.key.to_hex(), "output": h.output.to_hex()})
            })
            .collect();
        let value = serde_json::json!({
            "format": GOLDEN_FORMAT,
            "scene": self.scene,
            "stages": stages,
        });
        serde_json::to_string_pretty(&value).expect("JSON values serialize") + "\n"
    }

    pub fn load(path: &Path) -> Result<Golden, GoldenError> {
        let text = std::fs::read_to_string(path).map_err(|source| GoldenError::Unreadable {
            path: path.to_owned(),
            source,
        })?;
        let invalid = |message: String| GoldenError::Invalid {
            path: path.to_owned(),
            message,
        };
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| invalid(e.to_string()))?;
        if value["format"] != GOLDEN_FORMAT {
            return Err(invalid(format!("`format` is not {GOLDEN_FORMAT:?}")));
        }
        let scene = value["scene"]
            .as_str()
            .ok_or_else(|| invalid("`scene` is missing".into()))?
            .to_owned();
        let mut stages = Vec::new();
        for h in value["stages"]
            .as_array()
            .ok_or_else(|| invalid("`stages` is missing".into()))?
        {
            let name = h["stage"]
                .as_str()
                .ok_or_else(|| invalid("a stage without its `stage` name".into()))?;
            let digest = |field: &str| {
                h[field]
                    .as_str()
                    .and_then(Sha256Digest::from_hex)
                    .ok_or_else(|| invalid(format!("stage `{name}`: `{field}` is not a SHA-256")))
            };
            stages.push((
                name.to_owned(),
                StageHashes {
                    key: digest("key")?,
                    output: digest("output")?,
                },
            ));
        }
        Ok(Golden { scene, stages })
    }
}

/// Runs `scene` and collects its golden hashes.
pub fn golden_of(scene: &Scene) -> Result<Golden, GoldenError> {
    let log = crate::pipeline::run(scene)?;
    Ok(Golden {
        scene: scene.name.clone(),
        stages: log
            .stages
            .iter()
            .map(|s| {
                (
                    s.record.name(),
                    StageHashes {
                        key: s.record.key,
                        output: s.record.output,
                    },
                )
            })
            .collect(),
    })
}

/// The golden scenes among `pipelines/*.toml` (sub-folders hold libraries, not scenes), by
/// file name.
pub fn golden_scenes(pipelines: &Path) -> Result<Vec<Scene>, GoldenError> {
    let entries = std::fs::read_dir(pipelines).map_err(|source| GoldenError::Unreadable {
        path: pipelines.to_owned(),
        source,
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    let mut scenes = Vec::new();
    for file in files {
        let scene = Scene::load(&file)?;
        if scene.golden {
            scenes.push(scene);
        }
    }
    Ok(scenes)
}

impl Golden {
    pub fn get(&self, name: &str) -> Option<&StageHashes> {
        self.stages.iter().find(|(n, _)| n == name).map(|(_, h)| h)
    }
}

/// How a run compares with its golden file, per stage in pipeline order (then the golden
/// file's stages the run no longer has).
pub fn compare(expected: &Golden, actual: &Golden) -> Vec<(String, StageVerdict)> {
    let mut out: Vec<(String, StageVerdict)> = actual
        .stages
        .iter()
        .map(|(name, a)| {
            let verdict = match expected.get(name) {
                None => StageVerdict::Missing,
                Some(e) if a == e => StageVerdict::Same,
                Some(e) if a.key == e.key => StageVerdict::OnlyOutputDiffers,
                // Without the parameters a golden file cannot tell parameters from inputs.
                Some(_) => StageVerdict::ParametersDiffer,
            };
            (name.clone(), verdict)
        })
        .collect();
    for (name, _) in &expected.stages {
        if actual.get(name).is_none() {
            out.push((name.clone(), StageVerdict::Missing));
        }
    }
    out
}

/// The golden file of `scene` in `golden_dir`.
pub fn golden_path(golden_dir: &Path, scene: &str) -> PathBuf {
    golden_dir.join(format!("{scene}.json"))
}

/// Writes a golden file atomically.
pub fn write_golden(path: &Path, golden: &Golden) -> Result<(), GoldenError> {
    crate::record::write_file_atomically(path, golden.to_json().as_bytes()).map_err(|source| {
        GoldenError::Write {
            path: path.to_owned(),
            source,
        }
    })
}

//! `skinage batch`: every face of a folder through one scene, one run file per face, and a
//! manifest of what each gave.
//!
//! Faces are the folder's `*.obj` files in name order; each takes `<stem>.landmarks.toml` beside
//! it (and the scene's unit and scale). `--shard I/N` keeps the faces whose position in that
//! order is I modulo N, so N machines share a dataset without talking. Faces run in parallel
//! (`--jobs`); each run is deterministic, so the hashes do not depend on the job count. A face
//! that fails is recorded with its error and the others go on. A face whose run file already
//! exists and carries exactly the inputs it would be run with (same scene, mesh, landmarks and
//! other attachments, same tool version, hence the same stage keys) is kept, not run again:
//! re-running an interrupted batch finishes only the missing faces.

use crate::pipeline::StageRecord;
use crate::record::{self, RecordedRun};
use crate::scene::Scene;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What happened to one face.
#[derive(Debug, Clone, PartialEq)]
pub enum FaceStatus {
    /// Run now.
    Ran,
    /// Its run file already held the same inputs.
    Reused,
    Failed(String),
}

/// One line of the manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceResult {
    pub face: String,
    pub run_file: Option<PathBuf>,
    pub status: FaceStatus,
    pub stages: Vec<StageRecord>,
    pub wall_s: f64,
}

/// Which 1/N of the dataset this machine takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(text: &str) -> Result<Shard, String> {
        let (i, n) = text
            .split_once('/')
            .ok_or_else(|| format!("{text:?}: a shard is I/N, for example 0/4"))?;
        let (index, count) = (
            i.trim()
                .parse::<usize>()
                .map_err(|e| format!("{text:?}: {e}"))?,
            n.trim()
                .parse::<usize>()
                .map_err(|e| format!("{text:?}: {e}"))?,
        );
        if count == 0 || index >= count {
            return Err(format!("{text:?}: need 0 ≤ I < N"));
        }
        Ok(Shard { index, count })
    }
}

/// The faces of `folder` this shard takes, in name order.
pub fn dataset_faces(folder: &Path, shard: Shard) -> std::io::Result<Vec<PathBuf>> {
    let mut faces: Vec<PathBuf> = std::fs::read_dir(folder)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x.eq_ignore_ascii_case("obj")))
        .collect();
    faces.sort();
    Ok(faces
        .into_iter()
        .enumerate()
        .filter(|(k, _)| k % shard.count == shard.index)
        .map(|(_, p)| p)
        .collect())
}

/// Whether `existing` was made from exactly the input files `inputs` (and this tool version).
fn same_inputs(existing: &RecordedRun, inputs: &[record::InputAttachment]) -> bool {
    existing
        .run_metadata
        .get("tool_version")
        .map(String::as_str)
        == Some(env!("CARGO_PKG_VERSION"))
        && existing.attachments.len() == inputs.len()
        && inputs.iter().all(|i| {
            existing
                .attachment(&i.name)
                .is_some_and(|a| a.data == i.bytes)
        })
}

/// Runs one face into `<out_dir>/<stem>.mcap`, or reuses that file when it has the same inputs.
fn run_face(scene: &Scene, face: &Path, out_dir: &Path) -> FaceResult {
    let started = Instant::now();
    let stem = face
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let run_file = out_dir.join(format!("{stem}.mcap"));
    let attempt = || -> Result<(FaceStatus, Vec<StageRecord>), String> {
        let scene = scene
            .clone()
            .with_face(face.to_owned(), None, None, None)
            .map_err(|e| e.to_string())?;
        let inputs = crate::pipeline::input_attachments(&scene).map_err(|e| e.to_string())?;
        if let Ok(existing) = record::read_run(&run_file) {
            if same_inputs(&existing, &inputs) {
                return Ok((FaceStatus::Reused, existing.stages));
            }
        }
        let log = crate::pipeline::run(&scene).map_err(|e| e.to_string())?;
        record::write_run(&run_file, &log).map_err(|e| e.to_string())?;
        Ok((
            FaceStatus::Ran,
            log.stages.into_iter().map(|s| s.record).collect(),
        ))
    };
    let (status, stages) = attempt().unwrap_or_else(|e| (FaceStatus::Failed(e), Vec::new()));
    let failed = matches!(status, FaceStatus::Failed(_));
    FaceResult {
        face: face
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        run_file: (!failed).then_some(run_file),
        status,
        stages,
        wall_s: started.elapsed().as_secs_f64(),
    }
}

/// Runs every face through `scene` into `out_dir` (which must exist); `progress` hears of each
/// face as it ends (from the worker threads). Results are in face order.
pub fn run_batch(
    scene: &Scene,
    faces: &[PathBuf],
    out_dir: &Path,
    progress: &(dyn Fn(&FaceResult) + Sync),
) -> Vec<FaceResult> {
    faces
        .par_iter()
        .with_max_len(1)
        .map(|face| {
            let result = run_face(scene, face, out_dir);
            progress(&result);
            result
        })
        .collect()
}

fn status_word(status: &FaceStatus) -> (&'static str, String) {
    match status {
        FaceStatus::Ran => ("ok", String::new()),
        FaceStatus::Reused => ("reused", String::new()),
        FaceStatus::Failed(e) => ("failed", e.clone()),
    }
}

/// `manifest.json`: per face its status, error, ages and every stage's key, output and time.
pub fn manifest_json(scene: &Scene, results: &[FaceResult]) -> String {
    let ages: Vec<f64> = scene
        .aging
        .as_ref()
        .map(|a| {
            std::iter::once(a.schedule.start_age_years)
                .chain(a.schedule.target_ages_years.iter().copied())
                .collect()
        })
        .unwrap_or_default();
    let faces: Vec<serde_json::Value> = results
        .iter()
        .map(|r| {
            let (status, error) = status_word(&r.status);
            serde_json::json!({
                "face": r.face,
                "run_file": r.run_file.as_ref().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned()),
                "status": status,
                "error": error,
                "ages": ages,
                "wall_s": r.wall_s,
                "stages": r.stages.iter().map(|s| serde_json::json!({
                    "stage": s.name(),
                    "key": s.key.to_hex(),
                    "output": s.output.to_hex(),
                    "wall_s": s.wall_s,
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    serde_json::to_string_pretty(&serde_json::json!({
        "format": "skinage.batch_manifest.v1",
        "scene": scene.name,
        "faces": faces,
    }))
    .expect("JSON values serialize")
        + "\n"
}

/// `manifest.csv`: one row per face and stage (a failed face: one row with its error).
pub fn manifest_csv(results: &[FaceResult]) -> String {
    let quote = crate::csv::quoted;
    let mut out = String::from("face,status,error,stage,key,output,stage_wall_s\n");
    for r in results {
        let (status, error) = status_word(&r.status);
        if r.stages.is_empty() {
            out += &format!("{},{status},{},,,,\n", quote(&r.face), quote(&error));
        }
        for s in &r.stages {
            out += &format!(
                "{},{status},,{},{},{},{:.6}\n",
                quote(&r.face),
                s.name(),
                s.key.to_hex(),
                s.output.to_hex(),
                s.wall_s
            );
        }
    }
    out
}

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
//!
//! The [`manifest()`] names the scene by its [`scene_digest`] (every input but the face's) and
//! the tool version, so that shards run apart can be checked and joined by [`merge`] into the
//! manifest a local batch of the whole dataset writes.

pub mod manifest;
pub mod merge;

pub use manifest::{Manifest, ManifestFace, ManifestStage, ManifestStatus, MANIFEST_FORMAT};

use crate::pipeline::StageRecord;
use crate::record::{self, CanonicalWriter, InputRole, RecordedRun, Sha256Digest};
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
fn run_face(
    scene: &Scene,
    face: &Path,
    out_dir: &Path,
    options: record::FileOptions,
) -> FaceResult {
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
        let products = crate::pipeline::run_products_into(
            &scene,
            &crate::cache::Reuse::none(),
            &run_file,
            options,
        )
        .map_err(|e| e.to_string())?;
        // A run carrying previews has its exact pictures beside it.
        if let (record::Pictures::Preview, Some(render)) = (options.pictures, &products.render) {
            crate::pipeline::write_exact_pictures(render, &run_file).map_err(|e| e.to_string())?;
        }
        let log = products.log;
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

/// Runs every face through `scene` into `out_dir` (which must exist), the run files written
/// with `options`; `progress` hears of each face as it ends (from the worker threads).
/// Results are in face order.
pub fn run_batch(
    scene: &Scene,
    faces: &[PathBuf],
    out_dir: &Path,
    options: record::FileOptions,
    progress: &(dyn Fn(&FaceResult) + Sync),
) -> Vec<FaceResult> {
    faces
        .par_iter()
        .with_max_len(1)
        .map(|face| {
            let result = run_face(scene, face, out_dir, options);
            progress(&result);
            result
        })
        .collect()
}

/// The manifest of `results`, the faces of `shard` run through `scene` (whose own inputs hash to
/// `scene_sha256`).
pub fn manifest(
    scene: &Scene,
    scene_sha256: &Sha256Digest,
    shard: Shard,
    results: &[FaceResult],
) -> Manifest {
    let ages_years: Vec<f64> = scene
        .aging
        .as_ref()
        .map(|a| a.schedule.reported_ages_years())
        .unwrap_or_default();
    let faces = results
        .iter()
        .map(|r| {
            let (status, error) = match &r.status {
                FaceStatus::Ran => (ManifestStatus::Ok, String::new()),
                FaceStatus::Reused => (ManifestStatus::Reused, String::new()),
                FaceStatus::Failed(e) => (ManifestStatus::Failed, e.clone()),
            };
            ManifestFace {
                face: r.face.clone(),
                run_file: r
                    .run_file
                    .as_ref()
                    .and_then(|p| p.file_name())
                    .map(|n| n.to_string_lossy().into_owned()),
                status,
                error,
                ages_years: ages_years.clone(),
                wall_s: r.wall_s,
                stages: r
                    .stages
                    .iter()
                    .map(|s| ManifestStage {
                        stage: s.name(),
                        key: s.key.to_hex(),
                        output: s.output.to_hex(),
                        wall_s: s.wall_s,
                    })
                    .collect(),
            }
        })
        .collect();
    Manifest {
        format: MANIFEST_FORMAT.to_owned(),
        scene: scene.name.clone(),
        scene_sha256: scene_sha256.to_hex(),
        tool_version: env!("CARGO_PKG_VERSION").to_owned(),
        shard: format!("{}/{}", shard.index, shard.count),
        faces,
    }
}

/// SHA-256 over the scene's own input files, every input of a run but the face's (mesh,
/// texture, landmarks), which change from face to face: two shards ran the same scene when
/// these agree. Canonical bytes: per role in [`InputRole::ALL`] order, its name and, where the
/// scene has that input, its bytes.
pub fn scene_digest(scene: &Scene) -> std::io::Result<Sha256Digest> {
    let read = |path: Option<&PathBuf>| path.map(std::fs::read).transpose();
    let mut writer = CanonicalWriter::new("skinage.batch_scene_inputs.v1");
    for role in InputRole::ALL {
        let bytes = match role {
            InputRole::Scene => Some(scene.source_bytes.clone()),
            InputRole::FaceMesh | InputRole::FaceTexture | InputRole::FaceLandmarks => continue,
            InputRole::AnatomyAtlas => read(scene.atlas_path.as_ref())?,
            InputRole::ExpressionsLibrary => {
                read(scene.expressions.as_ref().map(|p| &p.library_path))?
            }
            InputRole::AgingLibrary => read(scene.aging.as_ref().map(|p| &p.library_path))?,
            InputRole::AgingTrends => read(scene.aging.as_ref().map(|p| &p.trends_path))?,
        };
        writer.str(role.as_str());
        match bytes {
            Some(bytes) => writer.u8(1).bytes_with_len(&bytes),
            None => writer.u8(0),
        };
    }
    Ok(Sha256Digest::of(&writer.finish()))
}

//! `skinage batch`: every face of a folder through one scene, a run file per face and a manifest;
//! with `--merge`, the shard manifests of a dataset joined into one.
//! Progress goes to stderr: a progress bar on a terminal (faces done, failed, rate, time left),
//! one plain line per face otherwise; the summary to stdout; each failed face is named on stderr
//! and makes the outcome a difference.

use super::common::thread_pool;
use super::Outcome;
use crate::batch::merge::{self, MergeTarget};
use crate::batch::{self, FaceResult, FaceStatus, Manifest, ManifestStatus, Shard};
use crate::cli::AllowedPaths;
use crate::record;
use crate::scene::{Scene, SceneAccess};
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// The scene whose face every face of the folder replaces (its own need not exist), with
/// `landmarks` for the faces without a file of their own.
pub fn batch_scene(
    path: &Path,
    landmarks: Option<std::path::PathBuf>,
    allowed: AllowedPaths,
) -> Result<Scene> {
    let access = SceneAccess {
        allowed_folders: allowed.folders(),
        face_replaced: true,
    };
    let scene = Scene::load_with(path, &access)?;
    Ok(match landmarks {
        Some(landmarks) => scene.with_default_landmarks(landmarks)?,
        None => scene,
    })
}

/// Runs the faces of `faces_dir` in `shard` on `jobs` workers into `out`, the run files
/// written with `options`.
pub fn execute(
    scene: &Scene,
    faces_dir: &Path,
    out: &Path,
    jobs: Option<usize>,
    shard: Shard,
    options: crate::record::FileOptions,
) -> Result<Outcome> {
    let faces = batch::dataset_faces(faces_dir, shard)
        .with_context(|| format!("{}: cannot list the faces", faces_dir.display()))?;
    if faces.is_empty() {
        bail!("{}: no .obj faces in this shard", faces_dir.display());
    }
    let scene_sha256 = batch::scene_digest(scene)
        .with_context(|| format!("{}: cannot read its inputs", scene.source_path.display()))?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let pool = thread_pool(jobs)?;
    let progress = Progress::new(faces.len(), std::io::stderr().is_terminal());
    let results =
        pool.install(|| batch::run_batch(scene, &faces, out, options, &|r| progress.face_done(r)));
    progress.finish();
    let manifest = batch::manifest(scene, &scene_sha256, shard, &results);
    let written = write_manifest(&manifest, shard, out)?;
    Ok(report(&manifest.faces, faces_dir, &written))
}

/// Joins the shard manifests in `shard_dirs` into the manifest of the whole dataset
/// `faces_dir` in `out`, each run file put beside it.
pub fn execute_merge(
    scene: &Scene,
    faces_dir: &Path,
    out: &Path,
    shard_dirs: &[PathBuf],
) -> Result<Outcome> {
    let faces = batch::dataset_faces(faces_dir, Shard { index: 0, count: 1 })
        .with_context(|| format!("{}: cannot list the faces", faces_dir.display()))?;
    let target = MergeTarget {
        scene: scene.name.clone(),
        scene_sha256: batch::scene_digest(scene)
            .with_context(|| format!("{}: cannot read its inputs", scene.source_path.display()))?
            .to_hex(),
        tool_version: env!("CARGO_PKG_VERSION").to_owned(),
        faces: faces
            .iter()
            .filter_map(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .collect(),
    };
    let shards = merge::read_shard_manifests(shard_dirs)?;
    let merged = merge::merge(&target, &shards)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    merge::gather_run_files(&merged.run_files, out)
        .with_context(|| format!("cannot put the run files into {}", out.display()))?;
    let whole = Shard { index: 0, count: 1 };
    let written = write_manifest(&merged.manifest, whole, out)?;
    eprintln!("merged {} shard manifest(s)", shards.len());
    Ok(report(&merged.manifest.faces, faces_dir, &written))
}

/// Writes the manifest's JSON and CSV files for `shard` into `out`; returns the JSON's path.
fn write_manifest(manifest: &Manifest, shard: Shard, out: &Path) -> Result<PathBuf> {
    for (extension, text) in [("json", manifest.to_json()), ("csv", manifest.to_csv())] {
        let path = out.join(Manifest::file_name(shard, extension));
        record::write_file_atomically(&path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(out.join(Manifest::file_name(shard, "json")))
}

/// Faces done so far, told as each ends (from the worker threads).
struct Progress {
    total: usize,
    done: AtomicUsize,
    failed: AtomicUsize,
    started: Instant,
    /// The bar on a terminal; none for plain lines.
    bar: Option<ProgressBar>,
}

impl Progress {
    fn new(total: usize, terminal: bool) -> Progress {
        let bar =
            terminal.then(|| {
                let bar =
                    ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
                bar.set_style(
                ProgressStyle::with_template(
                    "{bar:32} {pos}/{len} faces, {msg} | {rate} | {elapsed} elapsed, ~{eta} left",
                )
                .expect("the template is valid")
                .with_key("rate", |state: &ProgressState, w: &mut dyn std::fmt::Write| {
                    let _ = write!(w, "{:.2} faces/s", state.per_sec());
                }),
            );
                bar.set_message("0 failed");
                bar
            });
        Progress {
            total,
            done: AtomicUsize::new(0),
            failed: AtomicUsize::new(0),
            started: Instant::now(),
            bar,
        }
    }

    fn face_done(&self, r: &FaceResult) {
        let done = self.done.fetch_add(1, Ordering::SeqCst) + 1;
        let failed = match r.status {
            FaceStatus::Failed(_) => self.failed.fetch_add(1, Ordering::SeqCst) + 1,
            _ => self.failed.load(Ordering::SeqCst),
        };
        let status = match &r.status {
            FaceStatus::Ran => "ok".to_owned(),
            FaceStatus::Reused => "reused".to_owned(),
            FaceStatus::Failed(e) => format!("failed: {e}"),
        };
        match &self.bar {
            Some(bar) => {
                if let FaceStatus::Failed(_) = r.status {
                    bar.println(format!("{} {status}", r.face));
                }
                bar.set_message(format!("{failed} failed"));
                bar.inc(1);
            }
            None => {
                let elapsed_s = self.started.elapsed().as_secs_f64();
                let rate = done as f64 / elapsed_s.max(1e-9);
                let left_s = (self.total - done) as f64 / rate;
                eprintln!(
                    "[{done}/{}] {} {status} ({:.1} s); {failed} failed, {rate:.2} faces/s, {} left",
                    self.total,
                    r.face,
                    r.wall_s,
                    duration_text(left_s)
                );
            }
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}

/// `left_s` as a person reads it: `42 s`, `3 min 5 s`, `2 h 10 min`.
fn duration_text(left_s: f64) -> String {
    let s = left_s.round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {} s", s / 60, s % 60),
        _ => format!("{} h {} min", s / 3600, s % 3600 / 60),
    }
}

/// The summary line, then each failed face with its error; a difference when any failed.
fn report(faces: &[batch::ManifestFace], faces_dir: &Path, manifest: &Path) -> Outcome {
    let count = |status| faces.iter().filter(|f| f.status == status).count();
    println!(
        "{} face(s): {} ran, {} reused, {} failed; manifest {}",
        faces.len(),
        count(ManifestStatus::Ok),
        count(ManifestStatus::Reused),
        count(ManifestStatus::Failed),
        manifest.display()
    );
    let failed: Vec<_> = faces
        .iter()
        .filter(|f| f.status == ManifestStatus::Failed)
        .collect();
    for f in &failed {
        eprintln!("{}: {}", faces_dir.join(&f.face).display(), f.error);
    }
    if failed.is_empty() {
        Outcome::Success
    } else {
        Outcome::DifferenceFound
    }
}

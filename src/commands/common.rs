//! Pieces more than one command needs: the worker pool, the scene with an optional other face,
//! and the one-line summary of a stage record.

use crate::cli::{AllowedPaths, FaceOverride};
use crate::pipeline::StageRecord;
use crate::scene::{Scene, SceneAccess};
use anyhow::{bail, Context, Result};
use std::path::Path;

/// A pool of `threads` workers (default: all cores); zero is refused.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            bail!("--threads must be at least 1");
        }
        builder = builder.num_threads(n);
    }
    builder.build().context("cannot start the worker threads")
}

/// The scene file, with its face replaced when the command line names another.
pub fn load_scene(path: &Path, face: FaceOverride, allowed: AllowedPaths) -> Result<Scene> {
    let access = SceneAccess {
        allowed_folders: allowed.folders(),
        face_replaced: face.face.is_some(),
    };
    let scene = Scene::load_with(path, &access)?;
    Ok(match face.face {
        Some(mesh) => {
            scene.with_face(mesh, face.unit.map(Into::into), face.scale, face.landmarks)?
        }
        None => scene,
    })
}

/// A scene as its file says (no face replaced), its inputs inside its folder tree or `allowed`.
pub fn load_scene_as_written(path: &Path, allowed: AllowedPaths) -> Result<Scene> {
    let access = SceneAccess {
        allowed_folders: allowed.folders(),
        face_replaced: false,
    };
    Ok(Scene::load_with(path, &access)?)
}

/// The run's plan: one line per stage and sub-result, its decision and why.
pub fn print_plan(plan: &[crate::record::PlanEntry]) {
    if plan.is_empty() {
        return;
    }
    println!("plan:");
    for entry in plan {
        println!(
            "  {:<28} {:<7}  {}",
            entry.name,
            entry.decision.as_str(),
            entry.reason
        );
    }
}

/// The stage's line, then its warnings, notes and timed notes, one per line.
pub fn print_stage_line(record: &StageRecord) {
    let counts: Vec<String> = record
        .counts
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    println!(
        "{:<10} v{}  key {}  output {}  {:>8.3} s  {}",
        record.name(),
        record.version,
        record.key.short(),
        record.output.short(),
        record.wall_s,
        counts.join(" ")
    );
    for warning in &record.warnings {
        println!("    warning: {warning}");
    }
    for note in &record.notes {
        println!("    note: {note}");
    }
    for note in &record.timed_notes {
        println!("    timed: {note}");
    }
}

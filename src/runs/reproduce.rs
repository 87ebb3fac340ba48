//! `skinage reproduce RUN.mcap`: re-executes a run from nothing but its own attachments and
//! compares every stage's key and output hash with the recorded ones.
//!
//! The attachments are written into a fresh folder under names this module chooses from a
//! fixed list of roles (an attachment's name is never used as a path), the scene is parsed with
//! its input files taken by role, and the face's unit and scale come from the run's metadata
//! (a `--face` override changes them without changing the attached scene).

use super::{compare_records, StageVerdict};
use crate::mesh::LengthUnit;
use crate::pipeline::PipelineError;
use crate::record::RecordedRun;
use crate::scene::{InputFiles, Scene, SceneError};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The input roles a run may carry, and the file name each is written under.
const ROLES: [(&str, &str); 8] = [
    ("scene", "scene.toml"),
    ("face.mesh", "face.obj"),
    ("face.texture", "face-texture"),
    ("face.landmarks", "face-landmarks.toml"),
    ("anatomy.atlas", "anatomy-atlas.toml"),
    ("expressions.library", "expressions-library.toml"),
    ("aging.library", "aging-library.toml"),
    ("aging.trends", "aging-trends.toml"),
];

#[derive(Debug, thiserror::Error)]
pub enum ReproduceError {
    #[error("{path}: the run carries no `{role}` attachment, so it cannot be re-executed")]
    MissingAttachment { path: PathBuf, role: &'static str },
    #[error("{path}: run metadata `{key}` = {value:?} is not valid")]
    BadMetadata {
        path: PathBuf,
        key: &'static str,
        value: String,
    },
    #[error("cannot write the run's inputs into {folder}: {source}")]
    Workspace {
        folder: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: its attached scene does not load: {source}")]
    Scene {
        path: PathBuf,
        source: Box<SceneError>,
    },
    #[error("{path}: re-executing it failed: {source}")]
    Pipeline {
        path: PathBuf,
        source: Box<PipelineError>,
    },
}

/// One stage: what the run recorded against what re-executing gave.
#[derive(Debug, Clone, PartialEq)]
pub struct ReproducedStage {
    pub name: String,
    pub verdict: StageVerdict,
}

/// The scene a run was made from, rebuilt from its attachments in `workspace`.
pub fn attached_scene(run: &RecordedRun, workspace: &Path) -> Result<Scene, ReproduceError> {
    let mut by_role = BTreeMap::new();
    for (role, file) in ROLES {
        let Some(attachment) = run.attachment(role) else {
            continue;
        };
        let extension = match attachment.media_type.as_str() {
            "image/jpeg" => ".jpg",
            "image/png" => ".png",
            _ => "",
        };
        let path = workspace.join(format!("{file}{extension}"));
        std::fs::write(&path, &attachment.data).map_err(|source| ReproduceError::Workspace {
            folder: workspace.to_owned(),
            source,
        })?;
        by_role.insert(role.to_owned(), path);
    }
    let scene_path = by_role
        .get("scene")
        .cloned()
        .ok_or(ReproduceError::MissingAttachment {
            path: run.path.clone(),
            role: "scene",
        })?;
    if !by_role.contains_key("face.mesh") {
        return Err(ReproduceError::MissingAttachment {
            path: run.path.clone(),
            role: "face.mesh",
        });
    }
    let bytes = run
        .attachment("scene")
        .map(|a| a.data.clone())
        .unwrap_or_default();
    let mut scene = Scene::parse_with_files(&scene_path, bytes, InputFiles::ByRole(&by_role))
        .map_err(|source| ReproduceError::Scene {
            path: run.path.clone(),
            source: Box::new(source),
        })?;
    let metadata = |key: &'static str| run.run_metadata.get(key).cloned().unwrap_or_default();
    let bad = |key: &'static str, value: String| ReproduceError::BadMetadata {
        path: run.path.clone(),
        key,
        value,
    };
    let unit = metadata("face_unit");
    scene.face.load.unit = match unit.as_str() {
        "mm" => LengthUnit::Mm,
        "cm" => LengthUnit::Cm,
        "m" => LengthUnit::M,
        _ => return Err(bad("face_unit", unit)),
    };
    let scale = metadata("face_scale");
    scene.face.load.scale = match scale.parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 => s,
        _ => return Err(bad("face_scale", scale)),
    };
    Ok(scene)
}

/// Re-executes `run` in `workspace` (an empty folder) and compares every recorded stage.
pub fn reproduce(
    run: &RecordedRun,
    workspace: &Path,
) -> Result<Vec<ReproducedStage>, ReproduceError> {
    let scene = attached_scene(run, workspace)?;
    let log = crate::pipeline::run(&scene).map_err(|source| ReproduceError::Pipeline {
        path: run.path.clone(),
        source: Box::new(source),
    })?;
    let mut stages: Vec<ReproducedStage> = run
        .stages
        .iter()
        .map(|recorded| {
            let name = recorded.name();
            let verdict = match log.stage_named(&name) {
                Some(again) => compare_records(recorded, &again.record),
                None => StageVerdict::Missing,
            };
            ReproducedStage { name, verdict }
        })
        .collect();
    for again in &log.stages {
        let name = again.record.name();
        if run.stage_named(&name).is_none() {
            stages.push(ReproducedStage {
                name,
                verdict: StageVerdict::Missing,
            });
        }
    }
    Ok(stages)
}

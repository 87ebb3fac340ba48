//! The runner: stages in a fixed order, each recorded with its key and output hash.
//!
//! [`run`] is the one short function that calls the stages and passes their data explicitly.
//! [`record_stage`] is the shared wrapper: it computes the key before the stage runs (so a later
//! runner can reuse an output whose key matches), times the stage, and hashes its canonical
//! output.

mod face;
mod stage;

pub use face::{face_parameters_bytes, FaceStageOutput};
pub use stage::{stage_key, StageId, StageInput, StageRecord};

use crate::mesh::MeshError;
use crate::record::{
    CanonicalEncode, InputAttachment, RunLog, Sha256Digest, StageLog, ViewMessage,
};
use crate::scene::Scene;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("{path}: cannot read input file: {source}")]
    Input {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
}

/// What a stage hands back to [`record_stage`].
pub struct StageResult<T> {
    pub output: T,
    pub counts: BTreeMap<String, u64>,
    pub warnings: Vec<String>,
    pub views: Vec<ViewMessage>,
}

/// Runs `stage_fn` as stage `stage`, appends its log to `log`, and returns its output.
pub fn record_stage<T: CanonicalEncode, E>(
    log: &mut RunLog,
    stage: StageId,
    parameters: Vec<u8>,
    inputs: Vec<StageInput>,
    stage_fn: impl FnOnce() -> Result<StageResult<T>, E>,
) -> Result<T, E> {
    let key = stage_key(stage.as_str(), stage.version(), &parameters, &inputs);
    let started = Instant::now();
    let result = stage_fn()?;
    let canonical_output = result.output.canonical_bytes();
    let wall_s = started.elapsed().as_secs_f64();
    log.stages.push(StageLog {
        record: StageRecord {
            stage,
            version: stage.version(),
            parameters,
            inputs,
            key,
            output: Sha256Digest::of(&canonical_output),
            counts: result.counts,
            warnings: result.warnings,
            wall_s,
        },
        canonical_output,
        views: result.views,
    });
    Ok(result.output)
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn media_type(path: &Path) -> &'static str {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("obj") => "model/obj",
        Some("jpg" | "jpeg") => "image/jpeg",
        Some("png") => "image/png",
        Some("toml") => "application/toml",
        _ => "application/octet-stream",
    }
}

fn read_input(path: &Path) -> Result<Vec<u8>, PipelineError> {
    std::fs::read(path).map_err(|source| PipelineError::Input {
        path: path.to_owned(),
        source,
    })
}

/// The run's input files, each as an attachment named by its role.
fn input_attachments(scene: &Scene) -> Result<Vec<InputAttachment>, PipelineError> {
    let mut attachments = vec![
        InputAttachment {
            name: "scene".into(),
            media_type: "application/toml".into(),
            bytes: scene.source_bytes.clone(),
        },
        InputAttachment {
            name: "face.mesh".into(),
            media_type: media_type(&scene.face.mesh_path).into(),
            bytes: read_input(&scene.face.mesh_path)?,
        },
    ];
    if let Some(texture) = &scene.face.texture_path {
        attachments.push(InputAttachment {
            name: "face.texture".into(),
            media_type: media_type(texture).into(),
            bytes: read_input(texture)?,
        });
    }
    Ok(attachments)
}

fn run_metadata(scene: &Scene) -> BTreeMap<String, String> {
    let mut metadata = BTreeMap::from([
        ("tool".to_owned(), "skinage".to_owned()),
        (
            "tool_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        ),
        ("scene_name".to_owned(), scene.name.clone()),
        ("scene_file".to_owned(), file_name(&scene.source_path)),
        (
            "face_mesh_file".to_owned(),
            file_name(&scene.face.mesh_path),
        ),
        (
            "face_unit".to_owned(),
            scene.face.load.unit.as_str().to_owned(),
        ),
        (
            "face_scale".to_owned(),
            format!("{:?}", scene.face.load.scale),
        ),
        (
            "units".to_owned(),
            "SI: metres, seconds, pascals".to_owned(),
        ),
    ]);
    if let Some(texture) = &scene.face.texture_path {
        metadata.insert("face_texture_file".to_owned(), file_name(texture));
    }
    metadata
}

/// Runs every stage built so far on `scene` and returns the run as plain data.
pub fn run(scene: &Scene) -> Result<RunLog, PipelineError> {
    let attachments = input_attachments(scene)?;
    let mesh_sha256 = Sha256Digest::of(&attachments[1].bytes);
    let mut log = RunLog {
        run_metadata: run_metadata(scene),
        attachments,
        stages: Vec::new(),
    };
    let _face = record_stage(
        &mut log,
        StageId::Face,
        face_parameters_bytes(&scene.face),
        vec![StageInput {
            label: "file:face.mesh".into(),
            sha256: mesh_sha256,
        }],
        || face::run_face_stage(&scene.face),
    )?;
    Ok(log)
}

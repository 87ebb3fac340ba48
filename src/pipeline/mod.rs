//! The runner: stages in a fixed order, each recorded with its key and output hash.
//!
//! [`run`] is the one short function that calls the stages and passes their data explicitly.
//! [`record_stage`] is the shared wrapper: it computes the key before the stage runs (so a later
//! runner can reuse an output whose key matches), times the stage, and hashes its canonical
//! output.
//!
//! [`run_products_into`] writes the run file as the run goes: each stage, once recorded, is
//! handed to a [`crate::record::RunFile`] and its canonical bytes and views are dropped from
//! memory, so a run's peak memory is its typed outputs, not its file. The file's bytes are
//! those [`crate::record::write_run`] writes for the same run.

mod anatomy;
mod expressions;
mod face;
pub mod plan;
mod plasticity;
mod render;
mod reuse;
mod sagging;

pub use crate::record::{
    parse_stage_name, render_pixel_findings, stage_key, stage_name, InputLabel, InputRole, StageId,
    StageInput, StageRecord,
};
pub use face::{face_parameters_bytes, FaceStageOutput};
pub use plasticity::DEPTH_COLOUR_FULL_M;
pub use render::{
    age_tag, render_products, write_exact_pictures, NamedImage, Pixels, RenderOutput,
};

use crate::anatomy::{AnatomyError, AnatomyOutput};
use crate::cache::Reuse;
use crate::mesh::{FaceMesh, MeshError};
use crate::muscles::{MuscleError, MusclesOutput};
use crate::record::{
    CanonicalEncode, InputAttachment, RunFile, RunLog, Sha256Digest, StageLog, ViewMessage,
};
use crate::scene::Scene;
use crate::skin::FaceTissue;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    Anatomy(#[from] AnatomyError),
    #[error(transparent)]
    Muscles(#[from] MuscleError),
    #[error(transparent)]
    Skin(#[from] crate::skin::SkinError),
    #[error(transparent)]
    Sagging(#[from] crate::sagging::SaggingError),
    #[error(transparent)]
    Life(#[from] crate::plasticity::LifeError),
    #[error("{path}: cannot decode the texture: {source}")]
    Texture {
        path: std::path::PathBuf,
        source: image::ImageError,
    },
    #[error("{path}: cannot read input file: {source}")]
    Input {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
}

/// What a stage hands back to [`record_stage`].
pub struct StageResult<T> {
    pub output: T,
    pub counts: BTreeMap<String, u64>,
    pub warnings: Vec<String>,
    /// See [`StageRecord::notes`].
    pub notes: Vec<String>,
    /// See [`StageRecord::timed_notes`].
    pub timed_notes: Vec<String>,
    pub views: Vec<ViewMessage>,
}

impl<T> StageResult<T> {
    /// A result with no warnings and no notes.
    pub fn new(output: T, counts: BTreeMap<String, u64>, views: Vec<ViewMessage>) -> Self {
        StageResult {
            output,
            counts,
            warnings: Vec::new(),
            notes: Vec::new(),
            timed_notes: Vec::new(),
            views,
        }
    }

    pub fn with_warnings(self, warnings: Vec<String>) -> Self {
        StageResult { warnings, ..self }
    }

    pub fn with_notes(self, notes: Vec<String>) -> Self {
        StageResult { notes, ..self }
    }

    pub fn with_timed_notes(self, timed_notes: Vec<String>) -> Self {
        StageResult {
            timed_notes,
            ..self
        }
    }
}

/// Runs `stage_fn` as stage `stage`, appends its log to `log`, and returns its output.
pub fn record_stage<T: CanonicalEncode, E>(
    log: &mut RunLog,
    stage: StageId,
    instance: Option<&str>,
    parameters: Vec<u8>,
    inputs: Vec<StageInput>,
    stage_fn: impl FnOnce() -> Result<StageResult<T>, E>,
) -> Result<T, E> {
    crate::progress::stage(&stage_name(stage, instance));
    let (result, computed_s) = timed(stage_fn);
    record_finished_stage(log, stage, instance, parameters, inputs, result, computed_s)
}

/// What `f` returns, and the wall-clock seconds it took.
fn timed<R>(f: impl FnOnce() -> R) -> (R, f64) {
    let started = Instant::now();
    let result = f();
    (result, started.elapsed().as_secs_f64())
}

/// [`record_stage`] for a stage already run (in `computed_s` seconds): stages that do not
/// depend on each other run side by side and are recorded in their fixed order.
pub fn record_finished_stage<T: CanonicalEncode, E>(
    log: &mut RunLog,
    stage: StageId,
    instance: Option<&str>,
    parameters: Vec<u8>,
    inputs: Vec<StageInput>,
    result: Result<StageResult<T>, E>,
    computed_s: f64,
) -> Result<T, E> {
    let key = stage_key(
        &stage_name(stage, instance),
        stage.version(),
        &parameters,
        &inputs,
    );
    let result = result?;
    let (canonical_output, encoding_s) = timed(|| result.output.canonical_bytes());
    let wall_s = computed_s + encoding_s;
    crate::progress::recorded(&stage_name(stage, instance), wall_s);
    log.stages.push(StageLog {
        record: StageRecord {
            stage,
            instance: instance.map(str::to_owned),
            version: stage.version(),
            parameters,
            inputs,
            key,
            output: Sha256Digest::of(&canonical_output),
            counts: result.counts,
            warnings: result.warnings,
            notes: result.notes,
            timed_notes: result.timed_notes,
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
pub fn input_attachments(scene: &Scene) -> Result<Vec<InputAttachment>, PipelineError> {
    let mut attachments = vec![
        InputAttachment {
            name: InputRole::Scene.as_str().into(),
            media_type: "application/toml".into(),
            bytes: scene.source_bytes.clone(),
        },
        InputAttachment {
            name: InputRole::FaceMesh.as_str().into(),
            media_type: media_type(&scene.face.mesh_path).into(),
            bytes: read_input(&scene.face.mesh_path)?,
        },
    ];
    let library = scene.expressions.as_ref().map(|p| p.library_path.clone());
    let aging_library = scene.aging.as_ref().map(|p| p.library_path.clone());
    let aging_trends = scene.aging.as_ref().map(|p| p.trends_path.clone());
    let optional = [
        (InputRole::FaceTexture, &scene.face.texture_path),
        (InputRole::FaceLandmarks, &scene.face.landmarks_path),
        (InputRole::AnatomyAtlas, &scene.atlas_path),
        (InputRole::ExpressionsLibrary, &library),
        (InputRole::AgingLibrary, &aging_library),
        (InputRole::AgingTrends, &aging_trends),
    ];
    for (role, path) in optional {
        if let Some(path) = path {
            attachments.push(InputAttachment {
                name: role.as_str().into(),
                media_type: media_type(path).into(),
                bytes: read_input(path)?,
            });
        }
    }
    if let (None, Some(known)) = (&scene.face.landmarks_path, scene.face.known_topology) {
        // The face's topology supplied its landmarks: the run carries them like a file.
        attachments.push(InputAttachment {
            name: InputRole::FaceLandmarks.as_str().into(),
            media_type: "application/toml".into(),
            bytes: known.landmarks_toml.as_bytes().to_vec(),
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

fn file_input(log: &RunLog, role: InputRole) -> StageInput {
    let bytes = log
        .attachments
        .iter()
        .find(|a| a.name == role.as_str())
        .map(|a| a.bytes.as_slice())
        .unwrap_or_default();
    StageInput {
        label: InputLabel::File(role),
        sha256: Sha256Digest::of(bytes),
    }
}

fn stage_input(log: &RunLog, stage: StageId) -> StageInput {
    StageInput {
        label: InputLabel::Stage(stage),
        sha256: log
            .stage(stage)
            .map(|s| s.record.output)
            .unwrap_or(Sha256Digest([0; 32])),
    }
}

/// A run's record and the typed outputs later steps (pictures) draw from.
pub struct RunProducts {
    pub log: RunLog,
    pub face: FaceMesh,
    pub anatomy: Option<AnatomyOutput>,
    pub muscles: Option<MusclesOutput>,
    pub expressions: Vec<crate::skin::ExpressionOutput>,
    pub plasticity: Option<crate::plasticity::PlasticityOutput>,
    pub sagging: Option<crate::sagging::SaggingOutput>,
    pub render: Option<RenderOutput>,
}

/// Runs every stage built so far on `scene` and returns the run as plain data.
pub fn run(scene: &Scene) -> Result<RunLog, PipelineError> {
    Ok(run_products(scene)?.log)
}

/// [`run`], keeping the stage outputs. The stages in their order, each on the scene trimmed
/// to its outputs ([`plan::plan_run`]); each stage's adapter (in this module's files) builds
/// its inputs, parameters and views and records itself.
pub fn run_products(scene: &Scene) -> Result<RunProducts, PipelineError> {
    run_products_reusing(scene, &Reuse::none())
}

/// [`run_products`], each stage that can be rebuilt from its bytes looked up in `reuse` first
/// (see [`crate::cache`]); reused or fresh, every hash is the same.
pub fn run_products_reusing(scene: &Scene, reuse: &Reuse) -> Result<RunProducts, PipelineError> {
    let mut products = run_planned(scene, reuse, &mut None)?;
    crate::record::sort_plan(&mut products.log.plan);
    Ok(products)
}

/// [`run_products_reusing`], the run file written to `out` as the stages finish (atomically:
/// nothing is at `out` until the run is complete; a failed run leaves an earlier file as it
/// was), with `options` (a reproducible file records no wall times; the pictures exact or as
/// previews). The returned log's stages hold their records only: their canonical bytes and
/// views are in the file.
pub fn run_products_into(
    scene: &Scene,
    reuse: &Reuse,
    out: &Path,
    options: crate::record::FileOptions,
) -> Result<RunProducts, PipelineError> {
    let mut stream = Some(Streamed {
        out: out.to_owned(),
        options,
        file: None,
        handed_over: 0,
    });
    let mut products = run_planned(scene, reuse, &mut stream)?;
    products.log.reproducible = options.reproducible;
    products.log.pictures = options.pictures;
    crate::record::sort_plan(&mut products.log.plan);
    if let Some(mut stream) = stream {
        stream.hand_over(&mut products.log)?;
        if let Some(file) = stream.file {
            file.commit(&products.log.plan)?;
        }
    }
    Ok(products)
}

/// A run file being written as the run goes on: opened when the first stage is handed over
/// (so a run that fails on its face leaves no folder or file behind), `handed_over` stages
/// written so far, with `options`.
struct Streamed {
    out: std::path::PathBuf,
    options: crate::record::FileOptions,
    file: Option<RunFile>,
    handed_over: usize,
}

impl Streamed {
    /// Writes the stages recorded since the last call and drops their bytes and views from
    /// `log` (a stage's views are final once the adapter that recorded it returns).
    fn hand_over(&mut self, log: &mut RunLog) -> Result<(), PipelineError> {
        if self.handed_over == log.stages.len() {
            return Ok(());
        }
        let file = match &mut self.file {
            Some(file) => file,
            None => self.file.insert(RunFile::create(
                &self.out,
                &log.run_metadata,
                &log.attachments,
                self.options,
            )?),
        };
        for stage in &mut log.stages[self.handed_over..] {
            file.write_stage(stage)?;
            stage.canonical_output = Vec::new();
            stage.views = Vec::new();
        }
        self.handed_over = log.stages.len();
        Ok(())
    }
}

/// Hands the stages recorded so far to the run file, where the run is streamed.
fn hand_over(stream: &mut Option<Streamed>, log: &mut RunLog) -> Result<(), PipelineError> {
    match stream {
        Some(stream) => stream.hand_over(log),
        None => Ok(()),
    }
}

/// [`run_products_reusing`] before its plan is put in the run file's order; the stages
/// handed to `stream` as they are recorded, where there is one.
fn run_planned(
    scene: &Scene,
    reuse: &Reuse,
    stream: &mut Option<Streamed>,
) -> Result<RunProducts, PipelineError> {
    let plan = plan::plan_run(scene);
    let mut log = RunLog {
        run_metadata: run_metadata(scene),
        attachments: input_attachments(scene)?,
        stages: Vec::new(),
        plan: plan.entries,
        reproducible: false,
        pictures: crate::record::Pictures::Exact,
    };
    let simulate_life = plan.simulate_life;
    let scene = &plan.scene;
    let face = face::record_face(&mut log, reuse, scene)?.mesh;
    let anatomy = anatomy::record_anatomy(&mut log, scene, &face)?;
    hand_over(stream, &mut log)?;
    let Some(anatomy) = anatomy else {
        return Ok(RunProducts {
            log,
            face,
            anatomy: None,
            muscles: None,
            expressions: Vec::new(),
            plasticity: None,
            sagging: None,
            render: None,
        });
    };
    let muscles = anatomy::record_muscles(&mut log, scene, &face, &anatomy)?;
    hand_over(stream, &mut log)?;
    let tissue = FaceTissue {
        mesh: &face,
        vertex_regions: &anatomy.vertex_regions,
        muscles: &muscles,
    };
    // The expressions and the life (which simulates cycles of its own) need only the face, its
    // anatomy and its muscles: they are simulations of their own, each deterministic, so they
    // run side by side and are recorded in the pipeline's order. The first to fail, in that
    // order, is the error. Those found in `reuse` are not simulated.
    let reused_expressions = expressions::look_up_expressions(&mut log, reuse, scene);
    let reused_life = plasticity::look_up_life(&mut log, reuse, scene);
    let expression_found: Vec<bool> = reused_expressions.iter().map(Option::is_some).collect();
    let life_needed = simulate_life && reused_life.is_none();
    announce_simulations(scene, &expression_found, life_needed);
    let (simulated, life) = rayon::join(
        || expressions::simulate_expressions(scene, tissue, &expression_found),
        || {
            life_needed
                .then(|| plasticity::simulate_life(scene, tissue, &anatomy))
                .flatten()
        },
    );
    let expressions =
        expressions::record_expressions(&mut log, reuse, scene, reused_expressions, simulated)?;
    hand_over(stream, &mut log)?;
    let plasticity = if simulate_life {
        plasticity::record_plasticity(&mut log, reuse, scene, reused_life, life)?
    } else {
        None
    };
    let sagging = sagging::record_sagging(&mut log, scene, tissue, &anatomy)?;
    hand_over(stream, &mut log)?;
    let render = render::record_render(
        &mut log,
        reuse,
        scene,
        tissue,
        render::RenderSources {
            features: &anatomy.features,
            life: plasticity.as_ref(),
            sagging: sagging.as_ref(),
            expressions: &expressions,
        },
    )?;
    hand_over(stream, &mut log)?;
    Ok(RunProducts {
        log,
        face,
        anatomy: Some(anatomy),
        muscles: Some(muscles),
        expressions,
        plasticity,
        sagging,
        render,
    })
}

/// Tells the progress board the simulations about to run side by side and the simulated
/// seconds they take: each expression not reused, and each cycle of the life's repertoire in
/// each of its age bands.
fn announce_simulations(scene: &Scene, expression_found: &[bool], life_needed: bool) {
    let mut planned_s = 0.0;
    let mut stages = Vec::new();
    if let Some(plan) = &scene.expressions {
        let settle_s = plan.settings.settle_s;
        planned_s += plan
            .expressions
            .iter()
            .zip(expression_found)
            .filter(|(_, &found)| !found)
            .map(|(e, _)| e.duration_s() + settle_s)
            .sum::<f64>();
        stages.push("expressions");
    }
    if let (true, Some(aging)) = (life_needed, &scene.aging) {
        let schedule = &aging.schedule;
        let cycle_s: f64 = schedule
            .repertoire
            .iter()
            .map(|entry| {
                let mut expression = entry.expression.clone();
                expression.hold_s = entry.hold_s.min(schedule.simulated_hold_s);
                expression.duration_s() + aging.settings.settle_s
            })
            .sum();
        planned_s += cycle_s * crate::plasticity::age_bands(schedule).len() as f64;
        stages.push("plasticity");
    }
    crate::progress::stage(&stages.join(" + "));
    crate::progress::plan_simulated_s(planned_s);
}

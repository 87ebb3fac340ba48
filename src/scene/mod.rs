//! Scene files: TOML → a validated [`Scene`].
//!
//! The raw structs mirror the file and reject unknown keys; [`Scene::load`] resolves paths
//! (relative to the scene file), checks ranges and fails naming the key. Stage code only ever
//! sees a `Scene`, so it never re-checks its input.
//!
//! A scene may come from someone else, and a run attaches its inputs, so a scene is contained:
//! every input it names must resolve (symbolic links followed) inside the scene file's folder
//! tree or a folder the user allows ([`SceneAccess::allowed_folders`], `--allow-path`); any
//! other path is refused naming the key, before the file is opened. A scene file over
//! [`MAX_SCENE_BYTES`] is refused before it is read, and a syntax error names the file, line
//! and column and the kind of problem, never the text of the line.
//!
//! ```toml
//! [scene]
//! name = "default"          # [a-z0-9_-]{1,64}: names output files
//! golden = false            # whether `golden check` runs it (later)
//!
//! [face]
//! mesh = "faces/lee_perry_smith/head.obj"
//! unit = "m"                # length unit of the file: "mm", "cm" or "m"
//! scale = 0.93              # extra factor for files without physical units (default 1)
//! texture = "faces/lee_perry_smith/lambertian.jpg"   # optional colour texture
//! landmarks = "faces/lee_perry_smith/landmarks.toml"  # feature points for the anatomy warp
//! subdivision = 0           # Loop subdivision levels, 0..=4 (0 = as loaded)
//!
//! [anatomy]                 # optional: without it the run stops after the face stage
//! atlas = "anatomy/atlas.toml"
//!
//! [expressions]             # optional (needs [anatomy]): without it the run stops after muscles
//! library = "expressions/library.toml"
//! run = ["raise_brows", "frown", "smile", "squint"]
//! frame_rate_hz = 10        # recorded frames per simulated second
//! settle_s = 0.2            # simulated after each release
//! strain_model = "paper"    # "paper" (principal where a muscle guides, rosette elsewhere) | "small"
//!                           # | "stabilised" (the paper's plus a weak membrane on principal triangles)
//! mass_model = "paper"      # "paper" (§3.2's L_j and area accelerations) | "lumped"
//! integrator = "explicit"   # "explicit" (at the stability limit) | "implicit" (Newton–CG) |
//!                           # "assembled" (Newton, sparse Cholesky) | "quasi-static" (equilibrium
//!                           # at each frame); all but explicit need lumped masses
//! implicit_step_ms = 2      # the implicit and assembled integrators' step
//! implicit_tolerance = 1e-6 # Newton and CG stop at this residual relative to the step's first
//! newton_tolerance_nm = 1   # assembled, quasi-static: Newton stops when no coordinate moves more
//! tolerance_um = 5          # optional: the position RMS error accepted; the runner then picks
//!                           # the cheapest setting that meets it (the settings above are its base)
//! min_step_us = 0           # explicit: selective mass scaling floor (0 = off; reported)
//! active_margin_mm = 25     # skin farther than this from the driven skin is held at rest
//! margin_tolerance = 0.01   # optional, replaces the margin: skin a pilot equilibrium of the
//!                           # held expression moves and bulges by less than this share of its
//!                           # peaks, and too little to push compressed skin's bulge past that
//!                           # share, is held at rest (see skin::region)
//!
//! [aging]                   # optional (needs [anatomy]): stage `plasticity`
//! library = "expressions/library.toml"   # where the repertoire's expressions are defined
//! trends = "aging/trends.toml"           # how the skin changes with age (see plasticity::trends)
//! start_age = 20            # years; permanent wrinkles are zero here
//! target_ages = [30, 50, 70]
//! band_years = 10           # the skin is re-evaluated at least this often
//! simulated_hold_s = 0.4    # longer holds are simulated this long, then extended at rest
//! settle_s = 0.2            # simulated after each release
//! min_step_us = 250         # mass scaling floor of the cycles (see aging)
//! active_margin_mm = 25
//! margin_tolerance = 0.01   # optional, as in [expressions]
//! repertoire = [ { expression = "smile", per_day = 40, hold_s = 1.5 } ]
//! sex = "unspecified"       # "female" | "male" | "unspecified" (default): dermis thickness
//! sun_exposure = "typical"  # "typical" (default) | "skin_cancer_history": +4 years of skin age
//! smoking = "never"         # "never" (default) | "five_years_or_more": +1 year of skin age
//!                           # (sources and limits: plasticity::factors)
//!
//! [sagging]                 # optional (needs [aging]): stage `sagging`, at the aging's ages
//! compliance_gain_by_80 = 22.6  # the ties' compliance gained by 80 (see sagging::TieLaxity)
//! frontalis_tone_pa_by_80 = 0   # optional (default 0): the brow-lifting tone (sagging::FrontalisTone)
//!
//! [render]                  # optional (needs [aging]): stage `render`
//! texture_resolution = 1024 # texels per side of the UV layers
//! panel_size = [512, 576]   # pixels; the height is the contact sheet's row height
//! furrow_darkening = 0.0    # painted furrow darkening, a fraction (off: furrows shade by relief)
//! age_tone = true           # uneven, sallower tone with age
//! age_spots = true          # age spots
//! portrait_mm_per_pixel = 0.4   # portraits: a pixel's side at the framed centre, 0.1 to 5 mm
//! views_yaw_deg = [0, 35]       # the portraits' turns, each -90 to 90, 1 to 4 of them
//! closeup_mm_per_pixel = 0.1    # close-ups: at the framed point, 0.05 to 2 mm
//! closeups = ["eyes_forehead", "glabella", "mouth"]   # any of these, each once
//!
//! [render.expressions]      # optional: strips of expression frames (needs [expressions]);
//!                           # by default every expression the scene runs, as below
//! names = ["smile", "frown"]    # of the scene's [expressions] run, each once ([] = no strips)
//! frames = 5                # a count (spread evenly over the recording, one moved onto the
//!                           # peak, the first and last kept)
//!                           # or frame indices, e.g. [0, 4, 6], each below the frame count
//! view = "portrait"         # "portrait" or a close-up ("eyes_forehead", "glabella", "mouth")
//! yaw_deg = 0               # the portrait's turn, -90 to 90
//! mm_per_pixel = 0.5        # at the framed point: portrait 0.1 to 5, close-up 0.05 to 2
//! [outputs]                 # optional: what the run is for (without it, all the sections make)
//! expressive_wrinkles = ["raise_brows"]   # expressions of `expressions.run` to simulate
//! permanent_depth_at = [50]  # ages (the aging's start or target ages) whose permanent wrinkles are wanted
//! descent_at = [80]          # target ages whose sagging is wanted (needs [sagging])
//! renders_at = [50]          # ages to draw (needs [render]); none: no render stage
//!
//! [materials.forehead]      # optional overrides per region (see tissue::material for the defaults)
//! e1_mpa = 0.1
//! ```

use crate::anatomy::{Atlas, Landmarks, Region};
use crate::input::{read_limited, toml_problem};
use crate::mesh::{LengthUnit, LoadOptions};
use crate::skin::{
    Expression, Integrator, MassModel, MaterialOverride, MaterialTable, SimulationSettings,
    StrainModel,
};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Highest Loop subdivision level a scene may ask for (×4 triangles per level).
pub const MAX_SUBDIVISION_LEVEL: u32 = 4;

/// Largest scene file read: 1 MiB (the shipped scenes are under 4 kB).
pub const MAX_SCENE_BYTES: u64 = 1 << 20;

/// What a scene may reach and what the command replaces.
#[derive(Debug, Clone, Default)]
pub struct SceneAccess {
    /// Folders besides the scene's own folder tree whose files the scene may name.
    pub allowed_folders: Vec<PathBuf>,
    /// The command replaces the scene's face (`batch`): its `face.mesh`, `face.texture` and
    /// `face.landmarks` need not exist and are never opened.
    pub face_replaced: bool,
}

/// An error message with the source lines a TOML error quotes (`12 | text`, `  |  ^`) taken out.
fn without_quoted_source(message: &str) -> String {
    message
        .lines()
        .filter(|line| {
            let t = line.trim_start();
            !(t.starts_with('|')
                || t.split_once(" |")
                    .is_some_and(|(n, _)| n.trim().parse::<u64>().is_ok()))
        })
        .collect::<Vec<_>>()
        .join(" ")
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    scene: RawSceneHeader,
    face: RawFace,
    anatomy: Option<RawAnatomy>,
    expressions: Option<RawExpressions>,
    aging: Option<RawAging>,
    sagging: Option<RawSagging>,
    render: Option<RawRender>,
    outputs: Option<RawOutputs>,
    #[serde(default)]
    materials: std::collections::BTreeMap<Region, MaterialOverride>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExpressions {
    library: PathBuf,
    run: Vec<String>,
    frame_rate_hz: Option<f64>,
    settle_s: Option<f64>,
    strain_model: Option<RawStrainModel>,
    mass_model: Option<RawMassModel>,
    max_steps: Option<u64>,
    integrator: Option<RawIntegrator>,
    implicit_step_ms: Option<f64>,
    implicit_tolerance: Option<f64>,
    newton_tolerance_nm: Option<f64>,
    tolerance_um: Option<f64>,
    min_step_us: Option<f64>,
    active_margin_mm: Option<f64>,
    margin_tolerance: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAging {
    library: PathBuf,
    trends: PathBuf,
    start_age: Option<f64>,
    target_ages: Vec<f64>,
    band_years: Option<f64>,
    simulated_hold_s: Option<f64>,
    settle_s: Option<f64>,
    min_step_us: Option<f64>,
    active_margin_mm: Option<f64>,
    margin_tolerance: Option<f64>,
    repertoire: Vec<RawDailyExpression>,
    sex: Option<String>,
    sun_exposure: Option<String>,
    smoking: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRender {
    texture_resolution: Option<usize>,
    panel_size: Option<[usize; 2]>,
    furrow_darkening: Option<f64>,
    age_tone: Option<bool>,
    age_spots: Option<bool>,
    portrait_mm_per_pixel: Option<f64>,
    views_yaw_deg: Option<Vec<f64>>,
    closeup_mm_per_pixel: Option<f64>,
    closeups: Option<Vec<String>>,
    expressions: Option<RawRenderExpressions>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRenderExpressions {
    names: Option<Vec<String>>,
    frames: Option<RawFrames>,
    view: Option<String>,
    yaw_deg: Option<f64>,
    mm_per_pixel: Option<f64>,
}

/// `frames = 5` or `frames = [0, 4, 6]`.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawFrames {
    Count(i64),
    Indices(Vec<i64>),
}

pub use crate::render::strips::FrameChoice;

/// Where an expression strip looks from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StripView {
    Portrait { yaw_deg: f64 },
    Closeup(crate::render::views::Closeup),
}

/// The expression strips the render stage draws (`[render.expressions]`), already checked
/// against the scene's expressions and their frame counts.
#[derive(Debug, Clone, PartialEq)]
pub struct StripPlan {
    /// Expression names, in the scene's `[expressions] run` order.
    pub names: Vec<String>,
    pub frames: FrameChoice,
    pub view: StripView,
    /// A pixel's side at the framed point, m.
    pub pixel_m: f64,
}

/// How the face is rendered at each age (stage `render`).
#[derive(Debug, Clone, PartialEq)]
pub struct RenderPlan {
    /// Texels along each side of the UV layers.
    pub texture_resolution: usize,
    /// Pixels; `panel_height` is the contact sheet's row height.
    pub panel_width: usize,
    pub panel_height: usize,
    pub colour: crate::render::layers::ColourLayers,
    /// A portrait pixel's side at the framed centre, m.
    pub portrait_pixel_m: f64,
    /// The portraits' turns about the vertical axis, degrees (0: front).
    pub view_yaws_deg: Vec<f64>,
    /// A close-up pixel's side at the framed point, m.
    pub closeup_pixel_m: f64,
    pub closeups: Vec<crate::render::views::Closeup>,
    /// Strips of expression frames; none without `[expressions]` or with `names = []`.
    pub strips: Option<StripPlan>,
    /// The ages drawn where `[outputs]` asks for fewer than the aging reports, years; `None`:
    /// every age (set by the run's plan, not by the `[render]` section).
    pub only_ages_years: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDailyExpression {
    expression: String,
    per_day: f64,
    hold_s: f64,
}

/// A life to age the face through, already checked against the library, the atlas and the
/// trends file.
#[derive(Debug, Clone, PartialEq)]
pub struct AgingPlan {
    pub library_path: PathBuf,
    pub trends_path: PathBuf,
    pub trends: crate::plasticity::AgingTrends,
    pub schedule: crate::plasticity::LifeSchedule,
    /// How each cycle is simulated (explicit, one frame: the aging keeps only the loads).
    pub settings: SimulationSettings,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum RawIntegrator {
    Explicit,
    Implicit,
    Assembled,
    #[serde(rename = "quasi-static")]
    QuasiStatic,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum RawStrainModel {
    Paper,
    Small,
    Stabilised,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum RawMassModel {
    Paper,
    Lumped,
}

/// The expressions a scene simulates, already checked against the library and the atlas.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpressionPlan {
    pub library_path: PathBuf,
    pub expressions: Vec<Expression>,
    pub settings: SimulationSettings,
    /// The position RMS error the scene accepts, m (`tolerance_um`): the runner then picks the
    /// cheapest setting that meets it ([`crate::skin::accuracy`]); `None`: `settings` stand.
    pub tolerance_m: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOutputs {
    #[serde(default)]
    expressive_wrinkles: Vec<String>,
    #[serde(default)]
    permanent_depth_at: Vec<f64>,
    #[serde(default)]
    descent_at: Vec<f64>,
    #[serde(default)]
    renders_at: Vec<f64>,
}

/// What a run is for: the results the runner works backward from (see
/// `pipeline::plan`). Every name and age is one the scene's sections can make (checked).
#[derive(Debug, Clone, PartialEq)]
pub struct OutputsPlan {
    /// Expressions of `[expressions] run` whose expressive wrinkles are wanted.
    pub expressive_wrinkles: Vec<String>,
    /// Ages (the aging's start age or target ages) whose permanent wrinkles are wanted, years,
    /// increasing.
    pub permanent_depth_at_years: Vec<f64>,
    /// Target ages whose descent under gravity is wanted, years, increasing.
    pub descent_at_years: Vec<f64>,
    /// Ages to draw, years, increasing; empty: no render stage.
    pub renders_at_years: Vec<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSagging {
    compliance_gain_by_80: f64,
    #[serde(default)]
    frontalis_tone_pa_by_80: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAnatomy {
    atlas: PathBuf,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSceneHeader {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    golden: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFace {
    mesh: PathBuf,
    unit: LengthUnit,
    scale: Option<f64>,
    texture: Option<PathBuf>,
    landmarks: Option<PathBuf>,
    subdivision: Option<u32>,
}

/// The face a scene runs on.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceSpec {
    pub mesh_path: PathBuf,
    pub texture_path: Option<PathBuf>,
    /// Where the atlas's feature points are on this face (needed by the anatomy stage).
    pub landmarks_path: Option<PathBuf>,
    /// The landmarks file parsed, where the scene maps anatomy (the only reader of them).
    pub landmarks: Option<Landmarks>,
    /// The shipped topology the mesh matched when no landmark file was given: its landmarks
    /// are `landmarks` and its file is attached to the run as `face.landmarks`.
    pub known_topology: Option<&'static crate::anatomy::KnownTopology>,
    /// Landmarks for a replacement face without a file of its own (`batch --landmarks`).
    pub default_landmarks_path: Option<PathBuf>,
    pub load: LoadOptions,
    pub subdivision_levels: u32,
    /// How the levels refine: Loop from a scene file; the study's mesh-convergence rows split
    /// midpoints so every level lies on one surface.
    pub refinement: crate::mesh::Refinement,
}

/// A validated scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub name: String,
    pub description: String,
    pub golden: bool,
    /// The scene file as read, byte for byte (it is attached to the run).
    pub source_bytes: Vec<u8>,
    pub source_path: PathBuf,
    pub face: FaceSpec,
    /// The anatomy atlas; without one the run stops after the face stage.
    pub atlas_path: Option<PathBuf>,
    /// The atlas parsed (once, here: the library's expressions are checked against it and the
    /// anatomy stage maps it).
    pub atlas: Option<Atlas>,
    /// The skin materials: defaults with the scene's `[materials.<region>]` overrides.
    pub materials: MaterialTable,
    /// The expressions to simulate (needs the atlas); without them the run stops after `muscles`.
    pub expressions: Option<ExpressionPlan>,
    /// The life to age the face through (needs the atlas): stage `plasticity`.
    pub aging: Option<AgingPlan>,
    /// The face's descent under gravity at the aging's ages (needs the aging): stage `sagging`.
    pub sagging: Option<crate::sagging::SaggingPlan>,
    /// Pictures of the face at each age (needs the aging): stage `render`.
    pub render: Option<RenderPlan>,
    /// What the run is for; `None`: everything the sections above make.
    pub outputs: Option<OutputsPlan>,
}

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: cannot read the scene file: {source}")]
    Unreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{path}: `{key}` = {value}: {expected}")]
    OutOfRange {
        path: PathBuf,
        key: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("{path}: `{key}` is required: {reason}")]
    Missing {
        path: PathBuf,
        key: &'static str,
        reason: &'static str,
    },
    #[error("{path}: `{key}` names {file}, which does not exist")]
    MissingFile {
        path: PathBuf,
        key: &'static str,
        file: PathBuf,
    },
    #[error("{path}: `{key}` names {file}, outside the scene's folder {root} (allow its folder with --allow-path DIR)")]
    OutsideScene {
        path: PathBuf,
        key: &'static str,
        file: PathBuf,
        root: PathBuf,
    },
    #[error("{path}: the scene file is {bytes} bytes, over the limit of {limit}")]
    TooLarge {
        path: PathBuf,
        bytes: u64,
        limit: u64,
    },
    #[error(
        "{path}: the face {mesh} matches no known topology and no landmark file is given: {reason}"
    )]
    NoLandmarks {
        path: PathBuf,
        mesh: PathBuf,
        reason: String,
    },
}

/// Where a scene's input files are.
#[derive(Debug, Clone, Copy)]
pub enum InputFiles<'a> {
    /// At the paths the scene names, relative to the scene file, contained as `SceneAccess` says.
    BesideScene(&'a SceneAccess),
    /// By role (`face.mesh`, `aging.trends`, …, the run file's attachment names), whatever the
    /// scene names; a missing optional one (the texture) is left out.
    ByRole(&'a std::collections::BTreeMap<String, PathBuf>),
}

fn valid_name(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
}

impl Scene {
    /// Reads and validates a scene file; its inputs must lie in its own folder tree.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        Scene::load_with(path, &SceneAccess::default())
    }

    /// Reads and validates a scene file, its inputs contained as `access` says.
    pub fn load_with(path: &Path, access: &SceneAccess) -> Result<Scene, SceneError> {
        let unreadable = |source| SceneError::Unreadable {
            path: path.to_owned(),
            source,
        };
        let bytes = read_limited(path, MAX_SCENE_BYTES)
            .map_err(unreadable)?
            .map_err(|bytes| SceneError::TooLarge {
                path: path.to_owned(),
                bytes,
                limit: MAX_SCENE_BYTES,
            })?;
        Scene::parse_with_files(path, bytes, InputFiles::BesideScene(access))
    }

    /// Validates scene text; relative file names resolve against `path`'s folder (and stay in it).
    pub fn parse(path: &Path, bytes: Vec<u8>) -> Result<Scene, SceneError> {
        Scene::parse_with_files(
            path,
            bytes,
            InputFiles::BesideScene(&SceneAccess::default()),
        )
    }

    /// Validates scene text, its input files found as `files` says.
    pub fn parse_with_files(
        path: &Path,
        bytes: Vec<u8>,
        files: InputFiles<'_>,
    ) -> Result<Scene, SceneError> {
        let text = std::str::from_utf8(&bytes).map_err(|_| SceneError::Syntax {
            path: path.to_owned(),
            message: "the scene file is not UTF-8 text".into(),
        })?;
        let raw: RawScene = toml::from_str(text).map_err(|e| SceneError::Syntax {
            path: path.to_owned(),
            message: toml_problem(text, &e),
        })?;
        let out_of_range = |key, value: String, expected| SceneError::OutOfRange {
            path: path.to_owned(),
            key,
            value,
            expected,
        };
        if !valid_name(&raw.scene.name) {
            return Err(out_of_range(
                "scene.name",
                format!("{:?}", raw.scene.name),
                "1 to 64 characters of a-z, 0-9, '-' and '_'",
            ));
        }
        let files = Resolver {
            path,
            folder: path.parent().unwrap_or(Path::new("")),
            files,
        };
        let resolve = |key, file: &Path| files.required(key, file);
        let mut face = face_spec(path, &raw.face, &files)?;
        let atlas_path = raw
            .anatomy
            .as_ref()
            .map(|a| resolve("anatomy.atlas", &a.atlas))
            .transpose()?;
        let atlas = atlas_path
            .as_deref()
            .map(|atlas| parsed_atlas(path, atlas))
            .transpose()?;
        let materials = MaterialTable::with_overrides(&raw.materials).map_err(|message| {
            SceneError::Syntax {
                path: path.to_owned(),
                message,
            }
        })?;
        let (expressions, aging) = simulation_plans(path, &raw, atlas.as_ref(), &files)?;
        let sagging = match (&raw.sagging, &aging) {
            (None, _) => None,
            (Some(_), None) => {
                return Err(SceneError::Missing {
                    path: path.to_owned(),
                    key: "aging",
                    reason: "the sagging stage ages the tissue by the aging's trends, at its ages",
                })
            }
            (Some(raw_sagging), Some(plan)) => Some(crate::sagging::SaggingPlan {
                compliance_gain_by_80: checked_number(path)(
                    "sagging.compliance_gain_by_80",
                    raw_sagging.compliance_gain_by_80,
                    &|v| (0.0..=1000.0).contains(&v),
                    "a compliance gain from 0 to 1000",
                )?,
                frontalis_tone_pa_by_80: checked_number(path)(
                    "sagging.frontalis_tone_pa_by_80",
                    raw_sagging.frontalis_tone_pa_by_80,
                    &|v| (0.0..=1e5).contains(&v),
                    "a stress from 0 to 100000 Pa",
                )?,
                start_age_years: plan.schedule.start_age_years,
                target_ages_years: plan.schedule.target_ages_years.clone(),
            }),
        };
        let render = match (&raw.render, &aging) {
            (None, _) => None,
            (Some(_), None) => {
                return Err(SceneError::Missing {
                    path: path.to_owned(),
                    key: "aging",
                    reason: "the render stage draws the face at the ages the aging reports",
                })
            }
            (Some(r), Some(_)) => Some(render_plan(path, r, expressions.as_ref())?),
        };
        let outputs = raw
            .outputs
            .as_ref()
            .map(|o| outputs_plan(path, o, &expressions, &aging, &sagging, &render))
            .transpose()?;
        let face_replaced = matches!(files.files, InputFiles::BesideScene(a) if a.face_replaced);
        if atlas.is_some() && !face_replaced {
            face.landmarks = match face.landmarks_path.as_deref() {
                Some(landmarks) => Some(parsed_landmarks(path, landmarks)?),
                None => Some(known_topology_landmarks(path, &mut face)?),
            };
        }
        Ok(Scene {
            name: raw.scene.name,
            description: raw.scene.description,
            golden: raw.scene.golden,
            source_bytes: bytes,
            source_path: path.to_owned(),
            face,
            atlas_path,
            atlas,
            materials,
            expressions,
            aging,
            sagging,
            render,
            outputs,
        })
    }

    /// The scene with its face replaced by another mesh (its texture dropped: a texture belongs
    /// to one UV layout). `unit` and `scale` default to the scene's. Landmarks: `landmarks`, or
    /// else `<stem>.landmarks.toml` beside the mesh; with neither, a scene with anatomy fails.
    pub fn with_face(
        mut self,
        mesh_path: PathBuf,
        unit: Option<LengthUnit>,
        scale: Option<f64>,
        landmarks: Option<PathBuf>,
    ) -> Result<Scene, SceneError> {
        if !mesh_path.is_file() {
            return Err(SceneError::MissingFile {
                path: self.source_path.clone(),
                key: "--face",
                file: mesh_path,
            });
        }
        if let Some(scale) = scale {
            if !(scale.is_finite() && scale > 0.0) {
                return Err(SceneError::OutOfRange {
                    path: self.source_path.clone(),
                    key: "--scale",
                    value: scale.to_string(),
                    expected: "a finite number above 0",
                });
            }
            self.face.load.scale = scale;
        }
        if let Some(unit) = unit {
            self.face.load.unit = unit;
        }
        let beside = mesh_path.with_extension("landmarks.toml");
        let landmarks = landmarks.or_else(|| self.face.default_landmarks_path.clone());
        self.face.known_topology = None;
        self.face.mesh_path = mesh_path;
        self.face.texture_path = None;
        self.face.landmarks_path = match landmarks {
            Some(path) if path.is_file() => Some(path),
            Some(path) => {
                return Err(SceneError::MissingFile {
                    path: self.source_path.clone(),
                    key: "--landmarks",
                    file: path,
                })
            }
            None if beside.is_file() => Some(beside),
            None => None,
        };
        self.face.landmarks = match (&self.atlas, self.face.landmarks_path.as_deref()) {
            (Some(_), Some(landmarks)) => Some(parsed_landmarks(&self.source_path, landmarks)?),
            (Some(_), None) => Some(known_topology_landmarks(&self.source_path, &mut self.face)?),
            (None, _) => None,
        };
        Ok(self)
    }

    /// The scene with `landmarks` for every replacement face that has no landmark file of its
    /// own beside it (`batch --landmarks`).
    pub fn with_default_landmarks(mut self, landmarks: PathBuf) -> Result<Scene, SceneError> {
        if !landmarks.is_file() {
            return Err(SceneError::MissingFile {
                path: self.source_path.clone(),
                key: "--landmarks",
                file: landmarks,
            });
        }
        self.face.default_landmarks_path = Some(landmarks);
        Ok(self)
    }
}

/// Where a scene's files resolve, and the errors that name the scene key of a missing one.
struct Resolver<'a> {
    path: &'a Path,
    folder: &'a Path,
    files: InputFiles<'a>,
}

impl Resolver<'_> {
    /// The file of scene key `key`; `None` where the files are given by role and lack it.
    fn optional(&self, key: &'static str, file: &Path) -> Result<Option<PathBuf>, SceneError> {
        let resolved = match self.files {
            InputFiles::BesideScene(access) => {
                let resolved = self.folder.join(file);
                if resolved.is_file() {
                    self.contained(key, &resolved, access)?;
                }
                resolved
            }
            InputFiles::ByRole(by_role) => match by_role.get(key) {
                Some(p) => p.clone(),
                None => return Ok(None),
            },
        };
        if resolved.is_file() {
            Ok(Some(resolved))
        } else {
            Err(SceneError::MissingFile {
                path: self.path.to_owned(),
                key,
                file: resolved,
            })
        }
    }

    /// Refuses `resolved` (an existing file) unless it lies in the scene's folder tree or an
    /// allowed folder, symbolic links followed; nothing is opened.
    fn contained(
        &self,
        key: &'static str,
        resolved: &Path,
        access: &SceneAccess,
    ) -> Result<(), SceneError> {
        let folder = if self.folder.as_os_str().is_empty() {
            Path::new(".")
        } else {
            self.folder
        };
        let root = std::fs::canonicalize(folder).unwrap_or_else(|_| folder.to_owned());
        let real = std::fs::canonicalize(resolved).map_err(|_| SceneError::MissingFile {
            path: self.path.to_owned(),
            key,
            file: resolved.to_owned(),
        })?;
        let inside = std::iter::once(root.clone())
            .chain(
                access
                    .allowed_folders
                    .iter()
                    .filter_map(|f| std::fs::canonicalize(f).ok()),
            )
            .any(|allowed| real.starts_with(allowed));
        if inside {
            Ok(())
        } else {
            Err(SceneError::OutsideScene {
                path: self.path.to_owned(),
                key,
                file: resolved.to_owned(),
                root,
            })
        }
    }

    fn required(&self, key: &'static str, file: &Path) -> Result<PathBuf, SceneError> {
        self.optional(key, file)?
            .ok_or_else(|| SceneError::MissingFile {
                path: self.path.to_owned(),
                key,
                file: PathBuf::from(format!("<no `{key}` among the given files>")),
            })
    }
}

/// The face of the scene: its files resolved, its scale and subdivision checked (landmarks are
/// parsed later, where the scene maps anatomy).
fn face_spec(path: &Path, raw: &RawFace, files: &Resolver<'_>) -> Result<FaceSpec, SceneError> {
    let out_of_range = |key, value: String, expected| SceneError::OutOfRange {
        path: path.to_owned(),
        key,
        value,
        expected,
    };
    let scale = raw.scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(out_of_range(
            "face.scale",
            scale.to_string(),
            "a finite number above 0",
        ));
    }
    let subdivision_levels = raw.subdivision.unwrap_or(0);
    if subdivision_levels > MAX_SUBDIVISION_LEVEL {
        return Err(out_of_range(
            "face.subdivision",
            subdivision_levels.to_string(),
            "an integer from 0 to 4",
        ));
    }
    let load = LoadOptions {
        unit: raw.unit,
        scale,
    };
    if matches!(files.files, InputFiles::BesideScene(a) if a.face_replaced) {
        // Every face of the command replaces this one: its files are never opened.
        return Ok(FaceSpec {
            mesh_path: files.folder.join(&raw.mesh),
            texture_path: None,
            landmarks_path: None,
            landmarks: None,
            known_topology: None,
            default_landmarks_path: None,
            load,
            subdivision_levels,
            refinement: crate::mesh::Refinement::Loop,
        });
    }
    let landmarks_path = match files.files {
        // A run attaches the landmarks it used, whether the scene named them or the face's
        // topology supplied them.
        InputFiles::ByRole(by_role) if raw.landmarks.is_none() => {
            by_role.get("face.landmarks").cloned()
        }
        _ => raw
            .landmarks
            .as_deref()
            .map(|t| files.required("face.landmarks", t))
            .transpose()?,
    };
    Ok(FaceSpec {
        mesh_path: files.required("face.mesh", &raw.mesh)?,
        texture_path: raw
            .texture
            .as_deref()
            .map(|t| files.optional("face.texture", t))
            .transpose()?
            .flatten(),
        landmarks_path,
        landmarks: None,
        known_topology: None,
        default_landmarks_path: None,
        load,
        subdivision_levels,
        refinement: crate::mesh::Refinement::Loop,
    })
}

/// The landmarks of the shipped topology `face`'s mesh has (recorded in `face.known_topology`).
fn known_topology_landmarks(path: &Path, face: &mut FaceSpec) -> Result<Landmarks, SceneError> {
    let no_landmarks = |reason: String| SceneError::NoLandmarks {
        path: path.to_owned(),
        mesh: face.mesh_path.clone(),
        reason,
    };
    let (mesh, _) = crate::mesh::load_obj(&face.mesh_path, face.load)
        .map_err(|e| no_landmarks(format!("the mesh does not load: {e}")))?;
    let known = crate::anatomy::known_topology(&mesh).ok_or_else(|| {
        no_landmarks(
            "the anatomy stage warps the atlas onto the face through its landmarks; give `face.landmarks` (or --landmarks, or <face>.landmarks.toml beside it)".into(),
        )
    })?;
    face.known_topology = Some(known);
    known.landmarks().map_err(|e| no_landmarks(e.to_string()))
}

/// The expressions to simulate and the life to age through, each checked against the atlas.
fn simulation_plans(
    path: &Path,
    raw: &RawScene,
    atlas: Option<&Atlas>,
    files: &Resolver<'_>,
) -> Result<(Option<ExpressionPlan>, Option<AgingPlan>), SceneError> {
    let expressions = match (&raw.expressions, atlas) {
        (None, _) => None,
        (Some(_), None) => {
            return Err(SceneError::Missing {
                path: path.to_owned(),
                key: "anatomy.atlas",
                reason: "expressions contract muscles, which the atlas defines",
            })
        }
        (Some(e), Some(atlas)) => Some(expression_plan(
            path,
            &files.required("expressions.library", &e.library)?,
            e,
            atlas,
        )?),
    };
    let aging = match (&raw.aging, atlas) {
        (None, _) => None,
        (Some(_), None) => {
            return Err(SceneError::Missing {
                path: path.to_owned(),
                key: "anatomy.atlas",
                reason: "aging repeats expressions, which contract the atlas's muscles",
            })
        }
        (Some(a), Some(atlas)) => Some(aging_plan(
            path,
            &files.required("aging.library", &a.library)?,
            &files.required("aging.trends", &a.trends)?,
            a,
            atlas,
        )?),
    };
    Ok((expressions, aging))
}

/// The atlas at `atlas`, its problems reported against the scene `path`.
fn parsed_atlas(path: &Path, atlas: &Path) -> Result<Atlas, SceneError> {
    Atlas::load(atlas).map_err(|e| SceneError::Syntax {
        path: path.to_owned(),
        message: without_quoted_source(&e.to_string()),
    })
}

/// The face's landmarks at `landmarks`, their problems reported against the scene `path`.
fn parsed_landmarks(path: &Path, landmarks: &Path) -> Result<Landmarks, SceneError> {
    Landmarks::load(landmarks).map_err(|e| SceneError::Syntax {
        path: path.to_owned(),
        message: without_quoted_source(&e.to_string()),
    })
}

/// The library's expressions named by `names` (the key reported as `key` on a miss), checked
/// against the atlas's muscles.
fn library_expressions<'n>(
    path: &Path,
    library: &Path,
    atlas: &Atlas,
    key: &'static str,
    names: impl IntoIterator<Item = &'n str>,
) -> Result<Vec<Expression>, SceneError> {
    let syntax = |message: String| SceneError::Syntax {
        path: path.to_owned(),
        message,
    };
    let muscles: Vec<String> = atlas.muscles.iter().map(|m| m.name.clone()).collect();
    let all =
        crate::expressions::load_library(library, &muscles).map_err(|e| syntax(e.to_string()))?;
    let mut expressions = Vec::new();
    for name in names {
        let e = all
            .iter()
            .find(|e| e.name == name)
            .ok_or_else(|| SceneError::OutOfRange {
                path: path.to_owned(),
                key,
                value: format!("{name:?}"),
                expected: "names of expressions in the library",
            })?;
        if !valid_name(&e.name) {
            return Err(syntax(format!(
                "expression name {:?} must be a-z, 0-9, '-' and '_'",
                e.name
            )));
        }
        expressions.push(e.clone());
    }
    Ok(expressions)
}

/// A range check that names the scene key at fault.
/// A `margin_tolerance`: a share of the pilot's peak displacement.
fn valid_share(v: f64) -> bool {
    v > 0.0 && v < 1.0
}
const SHARE: &str = "a share of the peak displacement above 0 and below 1 (0.01 = 1 %)";

fn checked_number<'p>(
    path: &'p Path,
) -> impl Fn(&'static str, f64, &dyn Fn(f64) -> bool, &'static str) -> Result<f64, SceneError> + 'p
{
    move |key, value, valid, expected| {
        if value.is_finite() && valid(value) {
            Ok(value)
        } else {
            Err(SceneError::OutOfRange {
                path: path.to_owned(),
                key,
                value: value.to_string(),
                expected,
            })
        }
    }
}

fn render_plan(
    path: &Path,
    raw: &RawRender,
    expressions: Option<&ExpressionPlan>,
) -> Result<RenderPlan, SceneError> {
    let number = checked_number(path);
    let resolution = raw.texture_resolution.unwrap_or(1024);
    number(
        "render.texture_resolution",
        resolution as f64,
        &|v| (16.0..=8192.0).contains(&v),
        "16 to 8192 texels",
    )?;
    let [width, height] = raw.panel_size.unwrap_or([512, 576]);
    for side in [width, height] {
        number(
            "render.panel_size",
            side as f64,
            &|v| (16.0..=8192.0).contains(&v),
            "[width, height], each 16 to 8192 pixels",
        )?;
    }
    let view_yaws_deg = raw.views_yaw_deg.clone().unwrap_or_else(|| vec![0.0, 35.0]);
    number(
        "render.views_yaw_deg",
        view_yaws_deg.len() as f64,
        &|n| (1.0..=4.0).contains(&n),
        "1 to 4 views (the count is shown)",
    )?;
    for &yaw in &view_yaws_deg {
        number(
            "render.views_yaw_deg",
            yaw,
            &|v| (-90.0..=90.0).contains(&v),
            "each view's turn from -90 to 90 degrees",
        )?;
    }
    let all_closeups: Vec<String> = crate::render::views::Closeup::ALL
        .iter()
        .map(|c| c.as_str().to_owned())
        .collect();
    let mut closeups = Vec::new();
    for name in raw.closeups.as_ref().unwrap_or(&all_closeups) {
        let known = crate::render::views::Closeup::from_name(name);
        match known {
            Some(c) if !closeups.contains(&c) => closeups.push(c),
            _ => {
                return Err(SceneError::OutOfRange {
                    path: path.to_owned(),
                    key: "render.closeups",
                    value: format!("{name:?}"),
                    expected: "each once, from \"eyes_forehead\", \"glabella\", \"mouth\"",
                })
            }
        }
    }
    Ok(RenderPlan {
        texture_resolution: resolution,
        panel_width: width,
        panel_height: height,
        colour: crate::render::layers::ColourLayers {
            furrow_darkening: number(
                "render.furrow_darkening",
                raw.furrow_darkening.unwrap_or(0.0),
                &|v| (0.0..=1.0).contains(&v),
                "a fraction from 0 to 1",
            )?,
            age_tone: raw.age_tone.unwrap_or(true),
            age_spots: raw.age_spots.unwrap_or(true),
        },
        portrait_pixel_m: 1e-3
            * number(
                "render.portrait_mm_per_pixel",
                raw.portrait_mm_per_pixel.unwrap_or(0.4),
                &|v| (0.1..=5.0).contains(&v),
                "0.1 to 5 mm per pixel",
            )?,
        view_yaws_deg,
        closeup_pixel_m: 1e-3
            * number(
                "render.closeup_mm_per_pixel",
                raw.closeup_mm_per_pixel.unwrap_or(0.1),
                &|v| (0.05..=2.0).contains(&v),
                "0.05 to 2 mm per pixel",
            )?,
        closeups,
        strips: strip_plan(path, raw.expressions.as_ref(), expressions)?,
        only_ages_years: None,
    })
}

/// `[outputs]` checked against what the scene's sections can make: each expression among
/// `expressions.run`, each age one the aging reports (descent: a target age), each once.
fn outputs_plan(
    path: &Path,
    raw: &RawOutputs,
    expressions: &Option<ExpressionPlan>,
    aging: &Option<AgingPlan>,
    sagging: &Option<crate::sagging::SaggingPlan>,
    render: &Option<RenderPlan>,
) -> Result<OutputsPlan, SceneError> {
    let missing = |key, reason| SceneError::Missing {
        path: path.to_owned(),
        key,
        reason,
    };
    let not_made = |key, value: String, expected| SceneError::OutOfRange {
        path: path.to_owned(),
        key,
        value,
        expected,
    };
    let mut expressive_wrinkles: Vec<String> = Vec::new();
    for name in &raw.expressive_wrinkles {
        let plan = expressions.as_ref().ok_or_else(|| {
            missing(
                "expressions",
                "outputs.expressive_wrinkles names expressions the [expressions] section simulates",
            )
        })?;
        if !plan.expressions.iter().any(|e| &e.name == name) || expressive_wrinkles.contains(name) {
            return Err(not_made(
                "outputs.expressive_wrinkles",
                format!("{name:?}"),
                "each once, a name from expressions.run",
            ));
        }
        expressive_wrinkles.push(name.clone());
    }
    let life_ages: Vec<f64> = aging
        .as_ref()
        .map(|a| a.schedule.reported_ages_years())
        .unwrap_or_default();
    let ages = |key: &'static str,
                given: &[f64],
                section: Option<(&'static str, &'static str)>,
                possible: &[f64],
                expected: &'static str|
     -> Result<Vec<f64>, SceneError> {
        if let (false, Some((needed, reason))) = (given.is_empty(), section) {
            return Err(missing(needed, reason));
        }
        let mut out: Vec<f64> = Vec::new();
        for &age in given {
            if !possible.contains(&age) || out.contains(&age) {
                return Err(not_made(key, age.to_string(), expected));
            }
            out.push(age);
        }
        out.sort_by(f64::total_cmp);
        Ok(out)
    };
    let targets = aging
        .as_ref()
        .map(|a| a.schedule.target_ages_years.clone())
        .unwrap_or_default();
    Ok(OutputsPlan {
        expressive_wrinkles,
        permanent_depth_at_years: ages(
            "outputs.permanent_depth_at",
            &raw.permanent_depth_at,
            aging.is_none().then_some((
                "aging",
                "permanent wrinkles come from the [aging] section's life",
            )),
            &life_ages,
            "each once, the aging's start age or one of its target ages",
        )?,
        descent_at_years: ages(
            "outputs.descent_at",
            &raw.descent_at,
            sagging
                .is_none()
                .then_some(("sagging", "the descent comes from the [sagging] section")),
            &targets,
            "each once, one of the aging's target ages",
        )?,
        renders_at_years: ages(
            "outputs.renders_at",
            &raw.renders_at,
            render
                .is_none()
                .then_some(("render", "pictures come from the [render] section")),
            &life_ages,
            "each once, the aging's start age or one of its target ages",
        )?,
    })
}

/// The `[render.expressions]` strips (every expression the scene runs, 5 frames, the front
/// portrait at 0.5 mm, by default), each choice checked against the expressions run and the
/// frames their simulations record.
fn strip_plan(
    path: &Path,
    raw: Option<&RawRenderExpressions>,
    expressions: Option<&ExpressionPlan>,
) -> Result<Option<StripPlan>, SceneError> {
    let out_of_range = |key, value: String, expected| SceneError::OutOfRange {
        path: path.to_owned(),
        key,
        value,
        expected,
    };
    let Some(plan) = expressions else {
        return match raw {
            None => Ok(None),
            Some(_) => Err(SceneError::Missing {
                path: path.to_owned(),
                key: "expressions",
                reason: "the expression strips draw the frames the expressions stage records",
            }),
        };
    };
    let default = RawRenderExpressions::default();
    let raw = raw.unwrap_or(&default);
    let run: Vec<&str> = plan.expressions.iter().map(|e| e.name.as_str()).collect();
    let names: Vec<String> = match &raw.names {
        None => run.iter().map(|n| n.to_string()).collect(),
        Some(names) => {
            for (k, name) in names.iter().enumerate() {
                if !run.contains(&name.as_str()) || names[..k].contains(name) {
                    return Err(out_of_range(
                        "render.expressions.names",
                        format!("{name:?}"),
                        "each once, from the expressions the scene runs ([expressions] run)",
                    ));
                }
            }
            // In the scene's order, so strips and stages line up.
            run.iter()
                .filter(|n| names.iter().any(|m| m == *n))
                .map(|n| n.to_string())
                .collect()
        }
    };
    if names.is_empty() {
        return Ok(None);
    }
    let fewest_frames = plan
        .expressions
        .iter()
        .filter(|e| names.contains(&e.name))
        .map(|e| crate::skin::recorded_frame_count(e, &plan.settings))
        .min()
        .unwrap_or(1);
    let frames = strip_frames(path, raw.frames.as_ref(), fewest_frames)?;
    let number = checked_number(path);
    let view_name = raw.view.as_deref().unwrap_or("portrait");
    let (view, pixel_range, pixel_expected): (StripView, (f64, f64), &'static str) =
        if view_name == "portrait" {
            let yaw_deg = number(
                "render.expressions.yaw_deg",
                raw.yaw_deg.unwrap_or(0.0),
                &|v| (-90.0..=90.0).contains(&v),
                "the portrait's turn from -90 to 90 degrees",
            )?;
            (
                StripView::Portrait { yaw_deg },
                (0.1, 5.0),
                "0.1 to 5 mm per pixel for a portrait",
            )
        } else {
            let closeup = crate::render::views::Closeup::from_name(view_name).ok_or_else(|| {
                out_of_range(
                    "render.expressions.view",
                    format!("{view_name:?}"),
                    "\"portrait\", \"eyes_forehead\", \"glabella\" or \"mouth\"",
                )
            })?;
            if raw.yaw_deg.is_some() {
                return Err(out_of_range(
                    "render.expressions.yaw_deg",
                    format!("{:?}", raw.yaw_deg.unwrap_or_default()),
                    "only for view = \"portrait\" (close-ups look from the front)",
                ));
            }
            (
                StripView::Closeup(closeup),
                (0.05, 2.0),
                "0.05 to 2 mm per pixel for a close-up",
            )
        };
    let pixel_m = 1e-3
        * number(
            "render.expressions.mm_per_pixel",
            raw.mm_per_pixel.unwrap_or(0.5),
            &|v| (pixel_range.0..=pixel_range.1).contains(&v),
            pixel_expected,
        )?;
    Ok(Some(StripPlan {
        names,
        frames,
        view,
        pixel_m,
    }))
}

/// `render.expressions.frames` (5 by default) checked against the fewest frames an expression
/// drawn records.
fn strip_frames(
    path: &Path,
    frames: Option<&RawFrames>,
    fewest_frames: usize,
) -> Result<FrameChoice, SceneError> {
    let out_of_range = |key, value: String, expected| SceneError::OutOfRange {
        path: path.to_owned(),
        key,
        value,
        expected,
    };
    Ok(match frames.unwrap_or(&RawFrames::Count(5)) {
        &RawFrames::Count(n) => {
            if !(1..=MAX_STRIP_FRAMES as i64).contains(&n) || n as usize > fewest_frames {
                return Err(out_of_range(
                    "render.expressions.frames",
                    n.to_string(),
                    "a count from 1 to the frames each expression records (at most 16), or a list of frame indices",
                ));
            }
            FrameChoice::Evenly(n as usize)
        }
        RawFrames::Indices(indices) => {
            let bad = |value: String| {
                out_of_range(
                    "render.expressions.frames",
                    value,
                    "1 to 16 distinct frame indices, each below the frames every expression drawn records",
                )
            };
            if indices.is_empty() || indices.len() > MAX_STRIP_FRAMES {
                return Err(bad(format!("{indices:?}")));
            }
            for (k, &i) in indices.iter().enumerate() {
                if i < 0 || i as usize >= fewest_frames || indices[..k].contains(&i) {
                    return Err(bad(format!(
                        "{i} (the expressions drawn record {fewest_frames} frames, 0 to {})",
                        fewest_frames - 1
                    )));
                }
            }
            FrameChoice::Indices(indices.iter().map(|&i| i as usize).collect())
        }
    })
}

/// The most frames one expression strip may hold.
pub const MAX_STRIP_FRAMES: usize = 16;

/// The life's repertoire: each expression from the library once, with its daily count and hold.
fn aging_repertoire(
    path: &Path,
    library: &Path,
    raw: &RawAging,
    atlas: &Atlas,
) -> Result<Vec<crate::plasticity::DailyExpression>, SceneError> {
    let number = checked_number(path);
    let expressions = library_expressions(
        path,
        library,
        atlas,
        "aging.repertoire.expression",
        raw.repertoire.iter().map(|r| r.expression.as_str()),
    )?;
    let mut repertoire = Vec::new();
    for (entry, expression) in raw.repertoire.iter().zip(expressions) {
        if repertoire
            .iter()
            .any(|e: &crate::plasticity::DailyExpression| e.expression.name == expression.name)
        {
            return Err(SceneError::OutOfRange {
                path: path.to_owned(),
                key: "aging.repertoire.expression",
                value: format!("{:?}", expression.name),
                expected: "each expression once (add the counts)",
            });
        }
        repertoire.push(crate::plasticity::DailyExpression {
            per_day: number(
                "aging.repertoire.per_day",
                entry.per_day,
                &|v| (0.0..=100_000.0).contains(&v),
                "0 to 100000 times a day",
            )?,
            hold_s: number(
                "aging.repertoire.hold_s",
                entry.hold_s,
                &|v| (0.0..=3600.0).contains(&v),
                "0 to 3600 seconds",
            )?,
            expression,
        });
    }
    Ok(repertoire)
}

/// The `[aging]` individual factors; an unknown value names its key and the values it takes.
fn individual_factors(
    path: &Path,
    raw: &RawAging,
) -> Result<crate::plasticity::IndividualFactors, SceneError> {
    use crate::plasticity::{Sex, Smoking, SunExposure};
    fn pick<T: Copy + Default>(
        path: &Path,
        key: &'static str,
        given: &Option<String>,
        parse: fn(&str) -> Option<T>,
        expected: &'static str,
    ) -> Result<T, SceneError> {
        match given {
            None => Ok(T::default()),
            Some(text) => parse(text).ok_or_else(|| SceneError::OutOfRange {
                path: path.to_owned(),
                key,
                value: format!("{text:?}"),
                expected,
            }),
        }
    }
    Ok(crate::plasticity::IndividualFactors {
        sex: pick(
            path,
            "aging.sex",
            &raw.sex,
            Sex::parse,
            "one of \"female\", \"male\", \"unspecified\"",
        )?,
        sun: pick(
            path,
            "aging.sun_exposure",
            &raw.sun_exposure,
            SunExposure::parse,
            "one of \"typical\", \"skin_cancer_history\"",
        )?,
        smoking: pick(
            path,
            "aging.smoking",
            &raw.smoking,
            Smoking::parse,
            "one of \"never\", \"five_years_or_more\"",
        )?,
    })
}

fn aging_plan(
    path: &Path,
    library: &Path,
    trends_path: &Path,
    raw: &RawAging,
    atlas: &Atlas,
) -> Result<AgingPlan, SceneError> {
    let number = checked_number(path);
    let repertoire = aging_repertoire(path, library, raw, atlas)?;
    let start_age_years = number(
        "aging.start_age",
        raw.start_age.unwrap_or(20.0),
        &|v| (0.0..=120.0).contains(&v),
        "an age from 0 to 120 years",
    )?;
    let mut previous = start_age_years;
    for &age in &raw.target_ages {
        number(
            "aging.target_ages",
            age,
            &|v| v > previous && v <= 150.0,
            "ages above the start age, increasing, at most 150 years",
        )?;
        previous = age;
    }
    if raw.target_ages.is_empty() {
        return Err(SceneError::Missing {
            path: path.to_owned(),
            key: "aging.target_ages",
            reason: "at least one age to report",
        });
    }
    let trends =
        crate::plasticity::AgingTrends::load(trends_path).map_err(|e| SceneError::Syntax {
            path: path.to_owned(),
            message: without_quoted_source(&e.to_string()),
        })?;
    let factors = individual_factors(path, raw)?;
    let schedule = crate::plasticity::LifeSchedule {
        factors,
        start_age_years,
        target_ages_years: raw.target_ages.clone(),
        band_years: number(
            "aging.band_years",
            raw.band_years.unwrap_or(10.0),
            &|v| (0.5..=100.0).contains(&v),
            "0.5 to 100 years",
        )?,
        repertoire,
        simulated_hold_s: number(
            "aging.simulated_hold_s",
            raw.simulated_hold_s.unwrap_or(0.4),
            &|v| (0.05..=60.0).contains(&v),
            "0.05 to 60 seconds (several damping times)",
        )?,
    };
    let settings = SimulationSettings {
        // One frame: the aging keeps the loads, not the motion.
        frame_rate_hz: 1e-9,
        settle_s: number(
            "aging.settle_s",
            raw.settle_s.unwrap_or(0.2),
            &|v| (0.0..=60.0).contains(&v),
            "0 to 60 seconds",
        )?,
        strain_model: StrainModel::Paper,
        mass_model: MassModel::Paper,
        max_steps: 5_000_000,
        integrator: Integrator::Explicit,
        min_step_s: 1e-6
            * number(
                "aging.min_step_us",
                raw.min_step_us.unwrap_or(250.0),
                &|v| (0.0..=1000.0).contains(&v),
                "0 (no mass scaling) to 1000 µs",
            )?,
        active_margin_m: 1e-3
            * number(
                "aging.active_margin_mm",
                raw.active_margin_mm.unwrap_or(25.0),
                &|v| v > 0.0,
                "a distance above 0",
            )?,
        margin_tolerance: raw
            .margin_tolerance
            .map(|v| number("aging.margin_tolerance", v, &valid_share, SHARE))
            .transpose()?,
    };
    Ok(AgingPlan {
        library_path: library.to_owned(),
        trends_path: trends_path.to_owned(),
        trends,
        schedule,
        settings,
    })
}

fn expression_plan(
    path: &Path,
    library: &Path,
    raw: &RawExpressions,
    atlas: &Atlas,
) -> Result<ExpressionPlan, SceneError> {
    let expressions = library_expressions(
        path,
        library,
        atlas,
        "expressions.run",
        raw.run.iter().map(String::as_str),
    )?;
    let number = checked_number(path);
    let frame_rate_hz = number(
        "expressions.frame_rate_hz",
        raw.frame_rate_hz.unwrap_or(10.0),
        &|v| (0.5..=1000.0).contains(&v),
        "a rate from 0.5 to 1000 frames per second",
    )?;
    let settle_s = number(
        "expressions.settle_s",
        raw.settle_s.unwrap_or(0.2),
        &|v| (0.0..=60.0).contains(&v),
        "0 to 60 seconds",
    )?;
    let settings = SimulationSettings {
        frame_rate_hz,
        settle_s,
        strain_model: match raw.strain_model.unwrap_or(RawStrainModel::Paper) {
            RawStrainModel::Paper => StrainModel::Paper,
            RawStrainModel::Small => StrainModel::SmallStrain,
            RawStrainModel::Stabilised => StrainModel::Stabilised,
        },
        mass_model: match raw.mass_model.unwrap_or(RawMassModel::Paper) {
            RawMassModel::Paper => MassModel::Paper,
            RawMassModel::Lumped => MassModel::Lumped,
        },
        max_steps: raw.max_steps.unwrap_or(5_000_000),
        active_margin_m: 1e-3
            * number(
                "expressions.active_margin_mm",
                raw.active_margin_mm.unwrap_or(25.0),
                &|v| v > 0.0,
                "a distance above 0 (use a large one to simulate the whole face)",
            )?,
        margin_tolerance: raw
            .margin_tolerance
            .map(|v| number("expressions.margin_tolerance", v, &valid_share, SHARE))
            .transpose()?,
        min_step_s: 1e-6
            * number(
                "expressions.min_step_us",
                raw.min_step_us.unwrap_or(0.0),
                &|v| (0.0..=1000.0).contains(&v),
                "0 (no mass scaling) to 1000 µs",
            )?,
        integrator: expression_integrator(path, raw)?,
    };
    if settings.integrator.needs_lumped_masses() && settings.mass_model != MassModel::Lumped {
        return Err(SceneError::Missing {
            path: path.to_owned(),
            key: "expressions.mass_model",
            reason: "the implicit, assembled and quasi-static integrators need mass_model = \"lumped\" (the paper's two masses have no single mass matrix)",
        });
    }
    let tolerance_m = raw
        .tolerance_um
        .map(|um| {
            number(
                "expressions.tolerance_um",
                um,
                &|v| v > 0.0 && v <= 1e4,
                "a position RMS error above 0 and at most 10 000 µm",
            )
            .map(|v| v * 1e-6)
        })
        .transpose()?;
    Ok(ExpressionPlan {
        library_path: library.to_owned(),
        expressions,
        settings,
        tolerance_m,
    })
}

/// `[expressions] integrator` and its keys (step, tolerances), checked.
fn expression_integrator(path: &Path, raw: &RawExpressions) -> Result<Integrator, SceneError> {
    let number = checked_number(path);
    let newton_tolerance_m = |nm: Option<f64>| {
        number(
            "expressions.newton_tolerance_nm",
            nm.unwrap_or(1.0),
            &|v| v > 0.0 && v <= 1e6,
            "a length above 0 and at most 1 mm (10⁶ nm)",
        )
        .map(|v| v * 1e-9)
    };
    Ok(match raw.integrator.unwrap_or(RawIntegrator::Explicit) {
        RawIntegrator::Explicit => Integrator::Explicit,
        RawIntegrator::Implicit => {
            let step_ms = number(
                "expressions.implicit_step_ms",
                raw.implicit_step_ms.unwrap_or(2.0),
                &|v| v > 0.0 && v <= 100.0,
                "a step above 0 and at most 100 ms",
            )?;
            let tolerance = number(
                "expressions.implicit_tolerance",
                raw.implicit_tolerance
                    .unwrap_or(crate::skin::implicit::ImplicitSettings::default().tolerance),
                &|v| (1e-14..=0.1).contains(&v),
                "a relative residual from 1e-14 to 0.1",
            )?;
            Integrator::Implicit {
                step_s: step_ms * 1e-3,
                tolerance,
            }
        }
        RawIntegrator::Assembled => Integrator::Assembled {
            step_s: 1e-3
                * number(
                    "expressions.implicit_step_ms",
                    raw.implicit_step_ms.unwrap_or(2.0),
                    &|v| v > 0.0 && v <= 100.0,
                    "a step above 0 and at most 100 ms",
                )?,
            tolerance_m: newton_tolerance_m(raw.newton_tolerance_nm)?,
        },
        RawIntegrator::QuasiStatic => Integrator::QuasiStatic {
            tolerance_m: newton_tolerance_m(raw.newton_tolerance_nm)?,
        },
    })
}

//! `skinage study`: what accuracy costs in time.
//!
//! One expression of a scene (its first, or one named) is simulated under a grid of settings and
//! each result is compared with a **reference**: the scene's finest refinement level (its
//! `subdivision`), the explicit integrator at the true stability limit (no mass scaling), lumped
//! masses (ρ·h·A: the diagonal of the consistent discretisation, of which the paper's per-vertex
//! accelerations are an approximation, and the only masses the implicit integrator has), and
//! the scene's strain model. The grid varies one thing at a time:
//!
//! - **mass scaling** — the explicit step's floor (`min_step_us`), the explicit integrator's
//!   accuracy lever: the step is the stability limit, and the floor lifts it by adding mass;
//! - **implicit step** — the matrix-free backward Euler (Newton–CG) at its fastest setting;
//! - **assembled step** — backward Euler by Newton with the assembled stiffness and a sparse
//!   Cholesky solve ([`crate::skin::assembled`]) at fixed steps (lumped masses, 1 nm Newton
//!   tolerance);
//! - **quasi-static** — equilibrium at each recorded frame (inertia dropped), the same solver;
//! - **refinement** — a series of its own on one surface: the loaded mesh refined by midpoint
//!   splits ([`crate::mesh::split_midpoints`]) to levels 0..=max(L, 2) at [`series_settings`];
//!   each row is measured against the series' Richardson limit u* = u_L + (u_L − u_{L−1})/(2ᵖ − 1),
//!   p = log₂(|u_{L−2} − u_{L−1}|/|u_{L−1} − u_L|) observed per quantity ([`Convergence`]; the
//!   finest level stands for the limit where p < [`MIN_EXTRAPOLATED_ORDER`]). Loop subdivision
//!   and midpoint splits both keep the coarse vertices and number triangle t's children
//!   4t..4t+4, so every level compares on the coarse mesh;
//! - **strain model** — the rosette everywhere instead of the paper's principal measure;
//! - **stabilisation** — the principal measure with the weak membrane term that closes its free
//!   modes ([`StrainModel::Stabilised`]), or without it where the scene has it;
//! - **mass model** — the paper's L_j and area accelerations instead of lumped masses.
//!
//! The last three are modelling choices, not discretisations: their "error" is how far the
//! answer moves. The scene's own setting is the **default** and is marked; so are the paper's
//! choices (explicit, principal strain, the paper's masses).
//!
//! **Errors** (each against the reference, on the coarse mesh):
//! - *position*: the displacement from rest of every coarse vertex at every recorded frame; RMS
//!   over the vertices the reference moves by more than 1 µm, and the largest, m;
//! - *bulge*: per coarse triangle the mean over its children of the expressive bulge at its peak
//!   (§3.3.1); RMS over triangles where either run bulges by more than 1 µm, and the difference of
//!   the face's largest, m;
//! - *permanent depth*: the depth the expression leaves over the scene's life (§3.3.2,
//!   d_p = a·N·Σd·Δt: a at the start age from the trends, N = per day × days from the start to the
//!   last target age, per day from the repertoire or 1), compared as the bulge is, m. Without an
//!   `[aging]` section there is no depth.
//!
//! Relative errors divide by the reference's RMS of the same quantity.
//!
//! **Cost**: wall time (and the process's CPU seconds) of building the model and simulating (the expression stage's work; the
//! face, anatomy and muscles are built once per level and not counted), the steps taken, and the
//! most heap bytes live at once while doing it ([`crate::memory`]; absent when the counting
//! allocator is not installed).

pub mod plot;
pub mod report;

use crate::mesh::{FaceMesh, Refinement};
use crate::muscles::MusclesOutput;
use crate::pipeline::{self, PipelineError};
use crate::scene::Scene;
use crate::skin::free_modes::{free_mode_share, FreeModeShare};
use crate::skin::{
    self, Expression, ExpressionOutput, ExpressionSetup, FaceTissue, Integrator, MassModel,
    SimulationSettings, StrainModel,
};
use std::time::Instant;

/// What a setting varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    Reference,
    Default,
    MassScaling,
    ImplicitStep,
    Assembled,
    QuasiStatic,
    Refinement,
    StrainModel,
    Stabilisation,
    MassModel,
}

impl Axis {
    pub fn as_str(self) -> &'static str {
        match self {
            Axis::Reference => "reference",
            Axis::Default => "default",
            Axis::MassScaling => "mass scaling",
            Axis::ImplicitStep => "implicit step",
            Axis::Assembled => "assembled step",
            Axis::QuasiStatic => "quasi-static",
            Axis::Refinement => "refinement",
            Axis::StrainModel => "strain model",
            Axis::Stabilisation => "stabilisation",
            Axis::MassModel => "mass model",
        }
    }

    /// The axis named `name`: [`Axis::as_str`] with `-` for spaces (`assembled-step`).
    pub fn parse(name: &str) -> Option<Axis> {
        Axis::ALL
            .into_iter()
            .find(|axis| axis.as_str().replace(' ', "-") == name)
    }

    pub const ALL: [Axis; 10] = [
        Axis::Reference,
        Axis::Default,
        Axis::MassScaling,
        Axis::ImplicitStep,
        Axis::Assembled,
        Axis::QuasiStatic,
        Axis::Refinement,
        Axis::StrainModel,
        Axis::Stabilisation,
        Axis::MassModel,
    ];

    /// Whether a study restricted to `axes` still runs this axis: the reference, the default
    /// and the refinement series always (every row is measured against the first, the report
    /// marks the second, and the series is its own measurement).
    pub fn kept_by(self, axes: &[Axis]) -> bool {
        matches!(self, Axis::Reference | Axis::Default | Axis::Refinement) || axes.contains(&self)
    }

    /// What a row's distance from the reference measures on this axis.
    pub fn measures(self) -> Measures {
        match self {
            // The refinement rows keep one surface and are measured against their own
            // series' extrapolated limit.
            Axis::Reference
            | Axis::MassScaling
            | Axis::ImplicitStep
            | Axis::Assembled
            | Axis::Refinement => Measures::Error,
            Axis::QuasiStatic | Axis::StrainModel | Axis::Stabilisation | Axis::MassModel => {
                Measures::Sensitivity
            }
            // The scene's settings (the paper's masses at a floor, say): model and step together.
            Axis::Default => Measures::ErrorAndSensitivity,
        }
    }
}

/// Whether a row's difference from the reference is a discretisation error (the same model,
/// discretised more coarsely, against its converged reference) or a model sensitivity (another
/// model: the answer moves, and nothing says which is nearer the truth).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measures {
    Error,
    Sensitivity,
    ErrorAndSensitivity,
}

impl Measures {
    pub fn as_str(self) -> &'static str {
        match self {
            Measures::Error => "discretisation error",
            Measures::Sensitivity => "model sensitivity",
            Measures::ErrorAndSensitivity => {
                "the scene's own settings: an error where coarser, a sensitivity where the model differs"
            }
        }
    }
}

/// One point of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct StudySetting {
    pub axis: Axis,
    /// Refinement level of the face.
    pub level: u32,
    /// How the face was refined to `level`: Loop (the scene's face), or midpoint splits (the
    /// mesh-convergence series, every level on the loaded mesh's surface).
    pub refinement: Refinement,
    pub settings: SimulationSettings,
    /// The scene's own setting.
    pub is_default: bool,
}

impl StudySetting {
    /// The paper's choices: explicit, principal strain where a muscle guides, its masses.
    pub fn is_paper(&self) -> bool {
        self.settings.integrator == Integrator::Explicit
            && self.settings.strain_model == StrainModel::Paper
            && self.settings.mass_model == MassModel::Paper
    }

    /// What this point varies, in a few characters (for the plot).
    pub fn short_label(&self) -> String {
        match self.axis {
            Axis::Reference => "reference".to_owned(),
            Axis::Default => self.label(),
            Axis::MassScaling => format!("floor {:.0} µs", self.settings.min_step_s * 1e6),
            Axis::ImplicitStep => match self.settings.integrator {
                Integrator::Implicit { step_s, tolerance } => {
                    format!("Newton–CG {} ms, tol {tolerance:.0e}", step_s * 1e3)
                }
                _ => self.label(),
            },
            Axis::Assembled => match self.settings.integrator {
                Integrator::Assembled { step_s, .. } => format!("assembled {} ms", step_s * 1e3),
                _ => self.label(),
            },
            Axis::QuasiStatic => "quasi-static".to_owned(),
            Axis::Refinement => format!("level {}", self.level),
            Axis::StrainModel | Axis::Stabilisation => match self.settings.strain_model {
                StrainModel::SmallStrain => "small strain".to_owned(),
                StrainModel::Paper => "paper strain".to_owned(),
                StrainModel::Stabilised => "stabilised".to_owned(),
            },
            Axis::MassModel => match self.settings.mass_model {
                MassModel::Paper => "paper masses".to_owned(),
                MassModel::Lumped => "lumped masses".to_owned(),
            },
        }
    }

    /// A short name: what differs from a plain explicit run.
    pub fn label(&self) -> String {
        let mut parts = vec![match self.refinement {
            Refinement::Loop => format!("L{}", self.level),
            Refinement::Midpoint => format!("L{} midpoint", self.level),
        }];
        match self.settings.integrator {
            Integrator::Explicit if self.settings.min_step_s > 0.0 => {
                parts.push(format!("floor {:.0} µs", self.settings.min_step_s * 1e6))
            }
            Integrator::Explicit => parts.push("explicit CFL".to_owned()),
            Integrator::Implicit { step_s, tolerance } => {
                parts.push(format!("implicit {} ms", step_s * 1e3));
                parts.push(format!("tol {tolerance:.0e}"));
            }
            Integrator::Assembled {
                step_s,
                tolerance_m,
            } => {
                parts.push(format!("assembled {} ms", step_s * 1e3));
                parts.push(format!("Newton {:.0e} m", tolerance_m));
            }
            Integrator::QuasiStatic { tolerance_m } => {
                parts.push("quasi-static".to_owned());
                parts.push(format!("Newton {:.0e} m", tolerance_m));
            }
        }
        match self.settings.strain_model {
            StrainModel::SmallStrain => parts.push("small strain".to_owned()),
            StrainModel::Stabilised => parts.push("stabilised".to_owned()),
            StrainModel::Paper => {}
        }
        if self.settings.mass_model == MassModel::Lumped {
            parts.push("lumped".to_owned());
        }
        parts.join(", ")
    }
}

/// Mass scaling floors studied, s.
const FLOORS_S: [f64; 6] = [25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1000e-6];
/// The matrix-free implicit integrator (Newton–CG) at its fastest setting of the earlier
/// studies: a 2 ms step, tolerance 1e-2 (its step and tolerance sweeps gave the same error to
/// 0.01 µm at 1.3–6 times the cost; docs/accuracy-study.md keeps that table).
const MATRIX_FREE_STEP_S: f64 = 2e-3;
const MATRIX_FREE_TOLERANCE: f64 = 1e-2;
/// Assembled implicit steps studied, s, and the Newton tolerance of the assembled rows, m.
const ASSEMBLED_STEPS_S: [f64; 6] = [2e-3, 5e-3, 10e-3, 20e-3, 50e-3, 100e-3];
pub const NEWTON_TOLERANCE_M: f64 = 1e-9;
/// The mesh-convergence series' mass-scaling floor, s: the explicit step, lumped masses, as the
/// reference, at the grid's finest floor (its error against the reference on the scene's face
/// is the 25 µs mass-scaling row's) so that the finest level costs an eighth of the reference.
pub const SERIES_FLOOR_S: f64 = 25e-6;
/// The series needs three levels for an observed order.
pub const SERIES_LEVELS_AT_LEAST: u32 = 2;

/// The finest level of the mesh-convergence series on a scene whose finest level is
/// `finest_level`.
pub fn series_finest_level(finest_level: u32) -> u32 {
    finest_level.max(SERIES_LEVELS_AT_LEAST)
}

/// The settings of the mesh-convergence series around the scene's `scene_settings`.
pub fn series_settings(scene_settings: &SimulationSettings) -> SimulationSettings {
    SimulationSettings {
        integrator: Integrator::Explicit,
        min_step_s: SERIES_FLOOR_S,
        mass_model: MassModel::Lumped,
        ..*scene_settings
    }
}

/// The grid around `scene_settings` with the finest level `finest_level`: reference first,
/// then the default, then each axis; no setting twice. Every row is on the scene's face (Loop
/// refinement to `finest_level`) but the refinement series, levels 0 to
/// [`series_finest_level`] by midpoint splits at [`series_settings`].
pub fn study_grid(scene_settings: &SimulationSettings, finest_level: u32) -> Vec<StudySetting> {
    let at = |axis, level, settings| StudySetting {
        axis,
        level,
        refinement: Refinement::Loop,
        settings,
        is_default: false,
    };
    let reference = SimulationSettings {
        integrator: Integrator::Explicit,
        min_step_s: 0.0,
        mass_model: MassModel::Lumped,
        ..*scene_settings
    };
    let mut grid = vec![at(Axis::Reference, finest_level, reference)];
    grid.push(at(Axis::Default, finest_level, *scene_settings));
    for floor in FLOORS_S {
        grid.push(at(
            Axis::MassScaling,
            finest_level,
            SimulationSettings {
                min_step_s: floor,
                ..reference
            },
        ));
    }
    let lumped_with = |integrator| SimulationSettings {
        integrator,
        mass_model: MassModel::Lumped,
        min_step_s: 0.0,
        ..*scene_settings
    };
    grid.push(at(
        Axis::ImplicitStep,
        finest_level,
        lumped_with(Integrator::Implicit {
            step_s: MATRIX_FREE_STEP_S,
            tolerance: MATRIX_FREE_TOLERANCE,
        }),
    ));
    for step_s in ASSEMBLED_STEPS_S {
        grid.push(at(
            Axis::Assembled,
            finest_level,
            lumped_with(Integrator::Assembled {
                step_s,
                tolerance_m: NEWTON_TOLERANCE_M,
            }),
        ));
    }
    grid.push(at(
        Axis::QuasiStatic,
        finest_level,
        lumped_with(Integrator::QuasiStatic {
            tolerance_m: NEWTON_TOLERANCE_M,
        }),
    ));
    for level in 0..=series_finest_level(finest_level) {
        grid.push(StudySetting {
            refinement: Refinement::Midpoint,
            ..at(Axis::Refinement, level, series_settings(scene_settings))
        });
    }
    grid.push(at(
        Axis::StrainModel,
        finest_level,
        SimulationSettings {
            strain_model: match scene_settings.strain_model {
                StrainModel::Paper | StrainModel::Stabilised => StrainModel::SmallStrain,
                StrainModel::SmallStrain => StrainModel::Paper,
            },
            ..*scene_settings
        },
    ));
    // The stabilising membrane term on or off (the rosette everywhere has no free modes).
    if scene_settings.strain_model != StrainModel::SmallStrain {
        grid.push(at(
            Axis::Stabilisation,
            finest_level,
            SimulationSettings {
                strain_model: match scene_settings.strain_model {
                    StrainModel::Stabilised => StrainModel::Paper,
                    _ => StrainModel::Stabilised,
                },
                ..*scene_settings
            },
        ));
    }
    grid.push(at(
        Axis::MassModel,
        finest_level,
        SimulationSettings {
            mass_model: MassModel::Paper,
            ..reference
        },
    ));
    let mut unique: Vec<StudySetting> = Vec::with_capacity(grid.len());
    for setting in grid {
        match unique.iter_mut().find(|u| {
            u.level == setting.level
                && u.refinement == setting.refinement
                && u.settings == setting.settings
        }) {
            // The scene's setting may coincide with a grid point: keep the point, mark it.
            Some(existing) => existing.is_default |= setting.axis == Axis::Default,
            None => unique.push(StudySetting {
                is_default: setting.axis == Axis::Default,
                ..setting
            }),
        }
    }
    unique
}

/// A setting's errors against the reference (m, and relative to the reference's RMS).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StudyErrors {
    pub position_rms_m: f64,
    pub position_relative: f64,
    pub position_max_m: f64,
    pub bulge_rms_m: f64,
    pub bulge_relative: f64,
    pub peak_bulge_error_m: f64,
    /// `None` without an `[aging]` section.
    pub depth_rms_m: Option<f64>,
    pub depth_relative: Option<f64>,
    pub peak_depth_error_m: Option<f64>,
}

/// What a setting measured.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyRow {
    pub setting: StudySetting,
    /// The diagnosis when the simulation stopped instead of finishing.
    pub failure: Option<String>,
    pub wall_s: f64,
    /// CPU seconds of the whole process meanwhile (every thread; on a shared machine the
    /// fairer cost: wall time counts the other processes' turns too).
    pub cpu_s: f64,
    pub steps: u64,
    /// What the assembled solver did (zeros for the other integrators).
    pub solver: skin::assembled::SolverCounts,
    /// Most heap bytes live at once while building and simulating (`None`: not counted).
    pub peak_heap_bytes: Option<usize>,
    pub triangles: usize,
    pub peak_bulge_m: f64,
    pub peak_depth_m: Option<f64>,
    pub errors: Option<StudyErrors>,
    /// At the frame farthest from rest, how much of the principal triangles' strain lies in
    /// the principal measure's free modes ([`crate::skin::free_modes`]; `None` if it stopped).
    pub free_modes: Option<FreeModeShare>,
}

/// A whole study.
#[derive(Debug, Clone, PartialEq)]
pub struct Study {
    pub scene_name: String,
    pub expression: String,
    pub threads: usize,
    /// The depth metric's a and N (None without aging).
    pub depth_factor: Option<DepthFactor>,
    pub rows: Vec<StudyRow>,
    /// The refinement series' changes and observed orders (its rows' errors are against the
    /// limit extrapolated from it).
    pub convergence: Convergence,
}

/// A refinement series on one surface: how much each refinement changes a quantity, the order
/// observed, and what its rows are measured against.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    pub refinement: Refinement,
    /// The series' levels, coarsest first, and their triangles.
    pub levels: Vec<u32>,
    pub triangles: Vec<usize>,
    pub position: ObservedOrder,
    pub bulge: ObservedOrder,
    /// `None` without an `[aging]` section.
    pub depth: Option<ObservedOrder>,
}

/// Orders below this are not extrapolated: 1/(2ᵖ − 1) grows without bound as p → 0.
pub const MIN_EXTRAPOLATED_ORDER: f64 = 0.5;

/// One quantity's convergence along a refinement series (empty: no change measured).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ObservedOrder {
    /// RMS of the change from each level to the next (as the study's errors are measured), m,
    /// coarsest pair first.
    pub changes_m: Vec<f64>,
    /// p = log₂(|u_{L−2} − u_{L−1}| / |u_{L−1} − u_L|) from the last two changes (`None` when
    /// one is zero).
    pub order: Option<f64>,
}

impl ObservedOrder {
    fn from_changes(changes_m: Vec<f64>) -> ObservedOrder {
        let order = match changes_m.as_slice() {
            [.., a, b] if *a > 0.0 && *b > 0.0 => Some((a / b).log2()),
            _ => None,
        };
        ObservedOrder { changes_m, order }
    }

    /// The Richardson factor r of u* = u_L + r·(u_L − u_{L−1}), r = 1/(2ᵖ − 1); 0 (the finest
    /// level is the limit) where no order of at least [`MIN_EXTRAPOLATED_ORDER`] is observed.
    pub fn richardson_factor(&self) -> f64 {
        match self.order {
            Some(p) if p >= MIN_EXTRAPOLATED_ORDER => 1.0 / (2f64.powf(p) - 1.0),
            _ => 0.0,
        }
    }

    pub fn is_extrapolated(&self) -> bool {
        self.richardson_factor() > 0.0
    }
}

/// d_p = a·N·Σd·Δt for the studied expression.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthFactor {
    pub plasticity_per_s: f64,
    pub per_day: f64,
    pub years: f64,
    pub start_age_years: f64,
}

impl DepthFactor {
    /// N: the performances over the life.
    pub fn repetitions(&self) -> f64 {
        self.per_day * crate::plasticity::DAYS_PER_YEAR * self.years
    }

    /// a·N: permanent depth per unit plastic load, 1/s · count.
    pub fn depth_per_load(&self) -> f64 {
        self.plasticity_per_s * self.repetitions()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error(
        "{path}: the study needs an [expressions] section (it studies one of its expressions)"
    )]
    NoExpressions { path: std::path::PathBuf },
    #[error("{path}: no expression `{name}` in the scene's [expressions] run list (it has: {available})")]
    UnknownExpression {
        path: std::path::PathBuf,
        name: String,
        available: String,
    },
    #[error("{path}: the study needs the face's landmarks and an anatomy atlas (the muscles drive the expression)")]
    NoAnatomy { path: std::path::PathBuf },
    #[error("the reference setting ({label}) did not finish: {diagnosis}")]
    ReferenceFailed { label: String, diagnosis: String },
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
}

/// A face ready to simulate at one level.
struct PreparedLevel {
    mesh: FaceMesh,
    vertex_regions: Vec<crate::anatomy::Region>,
    muscles: MusclesOutput,
}

impl PreparedLevel {
    fn face(&self) -> FaceTissue<'_> {
        FaceTissue {
            mesh: &self.mesh,
            vertex_regions: &self.vertex_regions,
            muscles: &self.muscles,
        }
    }
}

fn prepare_level(
    scene: &Scene,
    level: u32,
    refinement: Refinement,
) -> Result<PreparedLevel, StudyError> {
    let mut until_muscles = scene.clone();
    until_muscles.face.subdivision_levels = level;
    until_muscles.face.refinement = refinement;
    until_muscles.expressions = None;
    until_muscles.aging = None;
    until_muscles.render = None;
    let products = pipeline::run_products(&until_muscles)?;
    match (products.anatomy, products.muscles) {
        (Some(anatomy), Some(muscles)) => Ok(PreparedLevel {
            mesh: products.face,
            vertex_regions: anatomy.vertex_regions,
            muscles,
        }),
        _ => Err(StudyError::NoAnatomy {
            path: scene.source_path.clone(),
        }),
    }
}

/// One simulation and its cost.
struct Measured {
    output: Result<ExpressionOutput, skin::SkinError>,
    wall_s: f64,
    cpu_s: f64,
    peak_heap_bytes: Option<usize>,
    free_modes: Option<FreeModeShare>,
}

/// CPU seconds this process has used, every thread, user and system.
fn process_cpu_s() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let usage = unsafe {
        let mut usage = std::mem::zeroed::<libc::rusage>();
        if libc::getrusage(libc::RUSAGE_SELF, &mut usage) != 0 {
            return f64::NAN;
        }
        usage
    };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

fn simulate(
    scene: &Scene,
    prepared: &PreparedLevel,
    expression: &Expression,
    settings: &SimulationSettings,
) -> Measured {
    crate::memory::reset_peak();
    let started = Instant::now();
    let cpu_started_s = process_cpu_s();
    let setup = ExpressionSetup::new(prepared.face(), expression, settings, &scene.materials);
    let model = setup.model(&scene.materials, settings);
    let output = setup.simulate(&model, expression, settings);
    let (wall_s, cpu_s) = (
        started.elapsed().as_secs_f64(),
        process_cpu_s() - cpu_started_s,
    );
    let peak_heap_bytes = crate::memory::peak_since_reset();
    let free_modes = output
        .as_ref()
        .ok()
        .and_then(|output| peak_frame(output, &model.rest_positions_m))
        .map(|positions| free_mode_share(&model, positions));
    Measured {
        output,
        wall_s,
        cpu_s,
        peak_heap_bytes,
        free_modes,
    }
}

/// The positions of the frame that moves the skin farthest from rest (largest Σ|x − x₀|²).
fn peak_frame<'a>(
    output: &'a ExpressionOutput,
    rest_m: &[nalgebra::Vector3<f64>],
) -> Option<&'a [nalgebra::Vector3<f64>]> {
    let moved = |positions: &[nalgebra::Vector3<f64>]| -> f64 {
        positions
            .iter()
            .zip(rest_m)
            .map(|(x, r)| (x - r).norm_squared())
            .sum()
    };
    output
        .frames
        .iter()
        .map(|f| (moved(&f.positions_m), f.positions_m.as_slice()))
        .fold(None, |best: Option<(f64, &[_])>, (m, p)| match best {
            Some((b, _)) if b >= m => best,
            _ => Some((m, p)),
        })
        .map(|(_, p)| p)
}

/// Explicit steps `settings` needs at the step limit at rest (a lower bound: stiff phases shrink
/// the step).
fn steps_at_rest_limit(
    scene: &Scene,
    prepared: &PreparedLevel,
    expression: &Expression,
    settings: &SimulationSettings,
) -> f64 {
    let model = ExpressionSetup::new(prepared.face(), expression, settings, &scene.materials)
        .model(&scene.materials, settings);
    let mut scratch = model.scratch();
    let at_rest = model.respond_into(&model.rest_positions_m, &mut scratch);
    (expression.duration_s() + settings.settle_s) / model.stable_step_s(at_rest.stiffest_modulus_pa)
}

/// What a study reports while it runs.
pub enum StudyEvent<'a> {
    /// Before the first simulation: the grid's size and what the reference costs at least.
    Planned {
        settings: usize,
        reference: String,
        reference_steps_at_least: f64,
    },
    /// A setting has been measured.
    Measured(&'a StudyRow),
}

/// The fields a setting is compared on, on the coarse mesh.
#[derive(Clone)]
struct CoarseFields {
    /// Per frame, per coarse vertex: displacement from rest, m.
    displacements_m: Vec<Vec<nalgebra::Vector3<f64>>>,
    /// Per coarse triangle: mean over children of the peak bulge, m.
    bulge_m: Vec<f64>,
    /// Per coarse triangle: mean over children of the plastic load, m·s.
    load_m_s: Vec<f64>,
}

fn coarse_fields(
    output: &ExpressionOutput,
    rest: &FaceMesh,
    level: u32,
    coarse_vertices: usize,
    coarse_triangles: usize,
) -> CoarseFields {
    let children = 4usize.pow(level);
    let coarse_mean = |fine: &[f64]| -> Vec<f64> {
        (0..coarse_triangles)
            .map(|t| fine[t * children..(t + 1) * children].iter().sum::<f64>() / children as f64)
            .collect()
    };
    CoarseFields {
        displacements_m: output
            .frames
            .iter()
            .map(|f| {
                (0..coarse_vertices)
                    .map(|j| f.positions_m[j] - rest.vertex_positions_m[j].coords)
                    .collect()
            })
            .collect(),
        bulge_m: coarse_mean(&output.peak_bulge_m()),
        load_m_s: coarse_mean(&output.bulge_integral_m_s),
    }
}

/// Values above this count as "moved" or "bulging", m.
const SIGNIFICANT_M: f64 = 1e-6;

fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 {
        0.0
    } else {
        (sum / n as f64).sqrt()
    }
}

fn field_errors(field: &[f64], reference: &[f64], significant: f64) -> (f64, f64, f64) {
    let pairs = || {
        field
            .iter()
            .zip(reference)
            .filter(move |(a, b)| a.abs() > significant || b.abs() > significant)
    };
    let error = rms(pairs().map(|(a, b)| a - b));
    let scale = rms(pairs().map(|(_, b)| *b));
    let peak = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    (
        error,
        if scale > 0.0 { error / scale } else { 0.0 },
        (peak(field) - peak(reference)).abs(),
    )
}

fn compare(
    fields: &CoarseFields,
    reference: &CoarseFields,
    depth: Option<&DepthFactor>,
) -> StudyErrors {
    let moved: Vec<usize> = (0..reference.displacements_m.first().map_or(0, Vec::len))
        .filter(|&j| {
            reference
                .displacements_m
                .iter()
                .any(|f| f[j].norm() > SIGNIFICANT_M)
        })
        .collect();
    let frame_pairs = || {
        fields
            .displacements_m
            .iter()
            .zip(&reference.displacements_m)
    };
    let position_rms_m =
        rms(frame_pairs().flat_map(|(a, b)| moved.iter().map(|&j| (a[j] - b[j]).norm())));
    let reference_rms = rms(frame_pairs().flat_map(|(_, b)| moved.iter().map(|&j| b[j].norm())));
    let position_max_m = frame_pairs()
        .flat_map(|(a, b)| moved.iter().map(move |&j| (a[j] - b[j]).norm()))
        .fold(0.0, f64::max);
    let (bulge_rms_m, bulge_relative, peak_bulge_error_m) =
        field_errors(&fields.bulge_m, &reference.bulge_m, SIGNIFICANT_M);
    let depth_errors = depth.map(|d| {
        let factor = d.depth_per_load();
        let to_depth = |load: &[f64]| load.iter().map(|l| l * factor).collect::<Vec<f64>>();
        field_errors(
            &to_depth(&fields.load_m_s),
            &to_depth(&reference.load_m_s),
            SIGNIFICANT_M,
        )
    });
    StudyErrors {
        position_rms_m,
        position_relative: if reference_rms > 0.0 {
            position_rms_m / reference_rms
        } else {
            0.0
        },
        position_max_m,
        bulge_rms_m,
        bulge_relative,
        peak_bulge_error_m,
        depth_rms_m: depth_errors.map(|e| e.0),
        depth_relative: depth_errors.map(|e| e.1),
        peak_depth_error_m: depth_errors.map(|e| e.2),
    }
}

fn depth_factor(scene: &Scene, expression: &str) -> Option<DepthFactor> {
    let aging = scene.aging.as_ref()?;
    let schedule = &aging.schedule;
    let last = schedule
        .target_ages_years
        .iter()
        .copied()
        .fold(schedule.start_age_years, f64::max);
    let per_day = schedule
        .repertoire
        .iter()
        .find(|e| e.expression.name == expression)
        .map_or(1.0, |e| e.per_day);
    let years = last - schedule.start_age_years;
    Some(DepthFactor {
        plasticity_per_s: aging.trends.at(schedule.start_age_years).plasticity_per_s,
        per_day,
        years,
        start_age_years: schedule.start_age_years,
    })
}

/// The expression `name` of the scene's run list (default: its first).
fn chosen_expression<'a>(
    scene: &'a Scene,
    name: Option<&str>,
) -> Result<&'a Expression, StudyError> {
    let plan = scene
        .expressions
        .as_ref()
        .ok_or_else(|| StudyError::NoExpressions {
            path: scene.source_path.clone(),
        })?;
    match name {
        None => plan.expressions.first(),
        Some(name) => plan.expressions.iter().find(|e| e.name == name),
    }
    .ok_or_else(|| StudyError::UnknownExpression {
        path: scene.source_path.clone(),
        name: name.unwrap_or_default().to_owned(),
        available: plan
            .expressions
            .iter()
            .map(|e| e.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// The series' changes and orders, and the limit its rows are measured against: per quantity
/// u* = u_L + r·(u_L − u_{L−1}) with r from that quantity's observed order (or the finest level
/// where none is observed). `series` holds each level's fields, coarsest first.
fn converge(
    refinement: Refinement,
    series: &[(u32, usize, CoarseFields)],
    depth: Option<&DepthFactor>,
) -> (Convergence, CoarseFields) {
    let changes: Vec<StudyErrors> = series
        .windows(2)
        .map(|pair| compare(&pair[0].2, &pair[1].2, depth))
        .collect();
    let order = |pick: &dyn Fn(&StudyErrors) -> Option<f64>| -> Option<ObservedOrder> {
        let changes_m: Option<Vec<f64>> = changes.iter().map(pick).collect();
        changes_m.map(ObservedOrder::from_changes)
    };
    let position = order(&|e| Some(e.position_rms_m)).unwrap_or_default();
    let bulge = order(&|e| Some(e.bulge_rms_m)).unwrap_or_default();
    let depth_order = depth.and_then(|_| order(&|e| e.depth_rms_m));
    let (fine, coarse) = match series {
        [.., coarse, fine] => (&fine.2, &coarse.2),
        [only] => (&only.2, &only.2),
        [] => unreachable!("a series has at least one level"),
    };
    // Richardson: the limit is the fine value plus r times the last change.
    let extrapolate = |fine: &[f64], coarse: &[f64], r: f64| -> Vec<f64> {
        fine.iter()
            .zip(coarse)
            .map(|(f, c)| f + r * (f - c))
            .collect()
    };
    let (rp, rb, rd) = (
        position.richardson_factor(),
        bulge.richardson_factor(),
        depth_order
            .as_ref()
            .map_or(0.0, ObservedOrder::richardson_factor),
    );
    let limit = CoarseFields {
        displacements_m: fine
            .displacements_m
            .iter()
            .zip(&coarse.displacements_m)
            .map(|(f, c)| f.iter().zip(c).map(|(f, c)| f + (f - c) * rp).collect())
            .collect(),
        bulge_m: extrapolate(&fine.bulge_m, &coarse.bulge_m, rb),
        load_m_s: extrapolate(&fine.load_m_s, &coarse.load_m_s, rd),
    };
    let convergence = Convergence {
        refinement,
        levels: series.iter().map(|s| s.0).collect(),
        triangles: series.iter().map(|s| s.1).collect(),
        position,
        bulge,
        depth: depth_order,
    };
    (convergence, limit)
}

/// The expression `expression` (default: the scene's first) at `settings` on the scene's face
/// refined by `refinement` to each level from 0 to `finest_level`: how much each refinement
/// changes the answer, and the order observed (what the study's refinement rows report, here
/// for any refinement rule).
pub fn refinement_series(
    scene: &Scene,
    expression: Option<&str>,
    refinement: Refinement,
    finest_level: u32,
    settings: &SimulationSettings,
) -> Result<Convergence, StudyError> {
    let chosen = chosen_expression(scene, expression)?;
    let depth = depth_factor(scene, &chosen.name);
    let mut series = Vec::new();
    for level in 0..=finest_level {
        let prepared = prepare_level(scene, level, refinement)?;
        let output = simulate(scene, &prepared, chosen, settings)
            .output
            .map_err(|diagnosis| StudyError::ReferenceFailed {
                label: format!("level {level} of the {} series", refinement.as_str()),
                diagnosis: diagnosis.to_string(),
            })?;
        series.push((level, prepared, output));
    }
    let (coarse_vertices, coarse_triangles) = (
        series[0].1.mesh.vertex_count(),
        series[0].1.mesh.triangle_count(),
    );
    let fields: Vec<(u32, usize, CoarseFields)> = series
        .iter()
        .map(|(level, prepared, output)| {
            (
                *level,
                prepared.mesh.triangle_count(),
                coarse_fields(
                    output,
                    &prepared.mesh,
                    *level,
                    coarse_vertices,
                    coarse_triangles,
                ),
            )
        })
        .collect();
    Ok(converge(refinement, &fields, depth.as_ref()).0)
}

/// The refinement series' convergence; each of its rows (`series`: the row's index and fields)
/// measured against the series' limit and reported.
fn measure_series(
    rows: &mut [StudyRow],
    series: &[(usize, CoarseFields)],
    depth: Option<&DepthFactor>,
    progress: &mut impl FnMut(StudyEvent<'_>),
) -> Convergence {
    let levels: Vec<(u32, usize, CoarseFields)> = series
        .iter()
        .map(|(i, fields)| (rows[*i].setting.level, rows[*i].triangles, fields.clone()))
        .collect();
    let (convergence, limit) = converge(Refinement::Midpoint, &levels, depth);
    for (i, fields) in series {
        rows[*i].errors = Some(compare(fields, &limit, depth));
        progress(StudyEvent::Measured(&rows[*i]));
    }
    convergence
}

/// The faces a study simulates on, each by (refinement, level).
type PreparedFaces = Vec<((Refinement, u32), PreparedLevel)>;

/// Each face the grid needs, built once.
fn prepare_faces(scene: &Scene, grid: &[StudySetting]) -> Result<PreparedFaces, StudyError> {
    let mut faces: PreparedFaces = Vec::new();
    for setting in grid {
        let key = (setting.refinement, setting.level);
        if !faces.iter().any(|(k, _)| *k == key) {
            faces.push((
                key,
                prepare_level(scene, setting.level, setting.refinement)?,
            ));
        }
    }
    Ok(faces)
}

/// Runs the study of `expression` (default: the scene's first) on `scene`; `progress` hears the
/// plan, then each row as it is measured (the refinement series' rows once the series is
/// complete: their errors are against its extrapolated limit).
pub fn run_study(
    scene: &Scene,
    expression: Option<&str>,
    progress: impl FnMut(StudyEvent<'_>),
) -> Result<Study, StudyError> {
    run_study_of(scene, expression, &Axis::ALL, progress)
}

/// [`run_study`] on the rows of `axes` only (and those [`Axis::kept_by`] keeps).
pub fn run_study_of(
    scene: &Scene,
    expression: Option<&str>,
    axes: &[Axis],
    mut progress: impl FnMut(StudyEvent<'_>),
) -> Result<Study, StudyError> {
    let chosen = chosen_expression(scene, expression)?;
    let plan = scene
        .expressions
        .as_ref()
        .ok_or_else(|| StudyError::NoExpressions {
            path: scene.source_path.clone(),
        })?;
    let finest_level = scene.face.subdivision_levels;
    let depth = depth_factor(scene, &chosen.name);
    let mut grid = study_grid(&plan.settings, finest_level);
    grid.retain(|setting| setting.axis.kept_by(axes));
    let faces = prepare_faces(scene, &grid)?;
    let face_of = |setting: &StudySetting| {
        &faces
            .iter()
            .find(|(k, _)| *k == (setting.refinement, setting.level))
            .expect("every face of the grid was prepared")
            .1
    };
    // Loop and midpoint splits keep the loaded mesh's vertices and number triangle t's
    // children 4t..4t+4: every level compares on the loaded mesh.
    let loaded = prepare_level(scene, 0, Refinement::Loop)?.mesh;
    let (coarse_vertices, coarse_triangles) = (loaded.vertex_count(), loaded.triangle_count());
    let mut reference_fields: Option<CoarseFields> = None;
    let mut series: Vec<(usize, CoarseFields)> = Vec::new();
    let mut rows = Vec::new();
    progress(StudyEvent::Planned {
        settings: grid.len(),
        reference: grid[0].label(),
        reference_steps_at_least: steps_at_rest_limit(
            scene,
            face_of(&grid[0]),
            chosen,
            &grid[0].settings,
        ),
    });
    for setting in grid {
        let prepared = face_of(&setting);
        let measured = simulate(scene, prepared, chosen, &setting.settings);
        let mut row = StudyRow {
            setting: setting.clone(),
            failure: None,
            wall_s: measured.wall_s,
            cpu_s: measured.cpu_s,
            steps: 0,
            solver: Default::default(),
            peak_heap_bytes: measured.peak_heap_bytes,
            triangles: prepared.mesh.triangle_count(),
            peak_bulge_m: 0.0,
            peak_depth_m: None,
            errors: None,
            free_modes: measured.free_modes,
        };
        match measured.output {
            Err(diagnosis) => row.failure = Some(failed_row(&setting, &diagnosis)?),
            Ok(output) => {
                let fields = coarse_fields(
                    &output,
                    &prepared.mesh,
                    setting.level,
                    coarse_vertices,
                    coarse_triangles,
                );
                row.steps = output.steps;
                row.solver = output.solver;
                row.peak_bulge_m = fields.bulge_m.iter().copied().fold(0.0, f64::max);
                row.peak_depth_m = depth.map(|d| {
                    fields.load_m_s.iter().copied().fold(0.0, f64::max) * d.depth_per_load()
                });
                if setting.axis == Axis::Reference {
                    reference_fields = Some(fields.clone());
                }
                if setting.axis == Axis::Refinement {
                    series.push((rows.len(), fields));
                    rows.push(row);
                    continue;
                }
                // The grid starts with the reference, and a failed reference ends the study.
                let Some(reference) = &reference_fields else {
                    return Err(StudyError::ReferenceFailed {
                        label: setting.label(),
                        diagnosis: "the reference was not simulated first".to_owned(),
                    });
                };
                // Against itself the reference's errors are exactly zero.
                row.errors = Some(compare(&fields, reference, depth.as_ref()));
            }
        }
        progress(StudyEvent::Measured(&row));
        rows.push(row);
    }
    let convergence = measure_series(&mut rows, &series, depth.as_ref(), &mut progress);
    Ok(Study {
        scene_name: scene.name.clone(),
        expression: chosen.name.clone(),
        threads: rayon::current_num_threads(),
        depth_factor: depth,
        rows,
        convergence,
    })
}

/// A row whose simulation stopped: its diagnosis, or the study's end when the row is the
/// reference or a level of the refinement series (without every level there is no series and
/// no limit to measure against).
fn failed_row(
    setting: &StudySetting,
    diagnosis: &impl std::fmt::Display,
) -> Result<String, StudyError> {
    match setting.axis {
        Axis::Reference => Err(StudyError::ReferenceFailed {
            label: setting.label(),
            diagnosis: diagnosis.to_string(),
        }),
        Axis::Refinement => Err(StudyError::ReferenceFailed {
            label: setting.label(),
            diagnosis: format!("a level of the refinement series stopped: {diagnosis}"),
        }),
        _ => Ok(diagnosis.to_string()),
    }
}

/// Indices of the rows on the Pareto front of (time, error): finished, and no other finished row
/// is at least as fast and at least as accurate, and strictly one of the two.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            let (t, e) = points[i];
            t.is_finite()
                && e.is_finite()
                && !points
                    .iter()
                    .enumerate()
                    .any(|(k, &(tk, ek))| k != i && tk <= t && ek <= e && (tk < t || ek < e))
        })
        .collect()
}

/// Pixels of `pareto.png`.
pub const PLOT_SIZE: (u32, u32) = (1800, 640);

/// Writes `study.csv`, `study.md` and `pareto.png` into `folder` (created if missing), each
/// atomically; returns their paths.
pub fn write_study(
    study: &Study,
    folder: &std::path::Path,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    use anyhow::Context;
    std::fs::create_dir_all(folder)
        .with_context(|| format!("cannot create the folder {}", folder.display()))?;
    let pixels = plot::pareto_pixels(study, PLOT_SIZE.0, PLOT_SIZE.1)
        .map_err(|e| anyhow::anyhow!("cannot draw the Pareto plot: {e}"))?;
    let mut png = Vec::new();
    image::RgbImage::from_raw(PLOT_SIZE.0, PLOT_SIZE.1, pixels)
        .context("the plot's pixel buffer has the wrong size")?
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .context("cannot encode the Pareto plot")?;
    let files = [
        ("study.csv", report::study_csv(study).into_bytes()),
        ("study.md", report::study_markdown(study).into_bytes()),
        ("pareto.png", png),
    ];
    let mut written = Vec::new();
    for (name, bytes) in files {
        let path = folder.join(name);
        crate::record::write_file_atomically(&path, &bytes)
            .with_context(|| format!("cannot write {}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

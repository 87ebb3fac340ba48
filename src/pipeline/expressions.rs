//! Recording of stage `expressions`: one record per expression, its frames as views.

use super::reuse::{look_up, record_and_keep, Reused};
use super::{file_input, stage_input, timed, PipelineError, StageResult};
use crate::cache::Reuse;
use crate::mesh::FaceMesh;
use crate::record::foxglove::{self, ColoredMesh};
use crate::record::{CanonicalWriter, ViewMessage};
use crate::record::{InputRole, RunLog, StageId, StageInput};
use crate::scene::{ExpressionPlan, Scene};
use crate::skin::{
    self, Expression, ExpressionOutput, ExpressionSetup, FaceTissue, MaterialTable, SkinError,
    SkinModel,
};
use nalgebra::Point3;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Bulge heights shown at full colour in the views, m.
const BULGE_COLOUR_FULL_M: f64 = 0.5e-3;
/// Strains shown at the ends of the colour ramp (±).
const STRAIN_COLOUR_FULL: f64 = 0.2;

pub fn expression_parameters_bytes(
    expression: &Expression,
    plan: &ExpressionPlan,
    materials: &MaterialTable,
) -> Vec<u8> {
    let mut w = CanonicalWriter::new("skinage.expression_parameters.v1");
    w.str(&expression.name);
    expression.encode_timeline_into(&mut w);
    plan.settings.encode_into(&mut w);
    materials.encode_into(&mut w);
    // Only a scene that asks for accuracy on demand has one (the others' bytes are unchanged).
    if let Some(tolerance_m) = plan.tolerance_m {
        w.str("tolerance_m").f64(tolerance_m);
    }
    w.finish()
}

/// Per-vertex values from per-triangle ones: the mean over the triangles around each vertex.
pub(super) fn vertex_average(mesh: &FaceMesh, per_triangle: &[f64]) -> Vec<f64> {
    mesh.vertex_means(per_triangle, |_| true)
}

/// Where and how long a mesh frame of a view is shown.
pub(super) struct Shown {
    /// On the stage's own clock, s.
    pub time_s: f64,
    /// How long it stays after its time (0: until replaced), s.
    pub lifetime_s: f64,
    /// Where the face's origin sits in the `face` frame (to show several side by side), m.
    pub position_m: [f64; 3],
    /// Entity metadata besides what the colour means (e.g. the age).
    pub metadata: Vec<(&'static str, String)>,
}

impl Shown {
    /// At `time_s`, until replaced, at the origin.
    pub fn at(time_s: f64) -> Self {
        Shown {
            time_s,
            lifetime_s: 0.0,
            position_m: [0.0; 3],
            metadata: Vec::new(),
        }
    }
}

/// Nanoseconds of `s` seconds (times on a view's clock are never negative).
fn nanoseconds(s: f64) -> u64 {
    (s * 1e9).round().max(0.0) as u64
}

pub(super) fn frame_view(
    triangle_indices: &[[u32; 3]],
    topic: String,
    shown: Shown,
    positions: &[Point3<f64>],
    colors: Vec<foxglove::Color>,
    what: &str,
) -> ViewMessage {
    let time_ns = nanoseconds(shown.time_s);
    let mut metadata = vec![
        ("colour", what.to_owned()),
        ("units", "positions in metres".to_owned()),
    ];
    metadata.extend(shown.metadata);
    ViewMessage::new(
        topic,
        time_ns,
        foxglove::colored_mesh_scene_update(&ColoredMesh {
            entity_id: "face",
            frame_id: "face",
            lifetime_ns: nanoseconds(shown.lifetime_s),
            position_m: shown.position_m,
            vertex_positions_m: positions,
            triangle_indices,
            vertex_colors: &colors,
            metadata: &metadata,
        }),
    )
}

/// Where the `k`-th of several faces shown side by side sits: along x, a face's width and a
/// margin apart, m.
pub(super) fn side_by_side_m(mesh: &FaceMesh, k: usize) -> [f64; 3] {
    let (lo, hi) = mesh.bounds_m();
    [k as f64 * 1.15 * (hi.x - lo.x), 0.0, 0.0]
}

/// The pause on the run's timeline between one expression's last frame and the next one's
/// first, s.
pub const EXPRESSION_GAP_S: f64 = 0.5;

/// Where each expression's clock starts on the run's timeline, ns: the expressions of
/// `outputs` (the scene's order) one after the other, [`EXPRESSION_GAP_S`] apart.
pub(super) fn timeline_offsets_ns(outputs: &[ExpressionOutput]) -> Vec<u64> {
    let mut offsets = Vec::with_capacity(outputs.len());
    let mut next_ns = 0u64;
    for output in outputs {
        offsets.push(next_ns);
        let end_s = output.frames.last().map_or(0.0, |f| f.time_s);
        next_ns = next_ns
            .saturating_add(nanoseconds(end_s))
            .saturating_add(nanoseconds(EXPRESSION_GAP_S));
    }
    offsets
}

/// The inputs of every `expressions.<name>` record (recorded after the muscles).
fn expression_inputs(log: &RunLog) -> Vec<StageInput> {
    vec![
        stage_input(log, StageId::Face),
        stage_input(log, StageId::Anatomy),
        stage_input(log, StageId::Muscles),
        file_input(log, InputRole::ExpressionsLibrary),
    ]
}

/// Per expression of the scene, in its order, an earlier result of the same key, if any.
pub(super) fn look_up_expressions(
    log: &mut RunLog,
    reuse: &Reuse,
    scene: &Scene,
) -> Vec<Option<Reused<ExpressionOutput>>> {
    let Some(plan) = &scene.expressions else {
        return Vec::new();
    };
    let inputs = expression_inputs(log);
    plan.expressions
        .iter()
        .map(|expression| {
            look_up(
                log,
                reuse,
                StageId::Expressions,
                Some(&expression.name),
                &expression_parameters_bytes(expression, plan, &scene.materials),
                &inputs,
                |stage| ExpressionOutput::from_canonical(&stage.canonical_output).ok(),
            )
        })
        .collect()
}

/// The simulations of the scene's expressions not already `reused`, in the scene's order, each
/// with the seconds it took (run side by side; recorded later by [`record_expressions`]).
pub(super) fn simulate_expressions(
    scene: &Scene,
    face: FaceTissue<'_>,
    reused: &[bool],
) -> Vec<Option<Simulated>> {
    let Some(plan) = &scene.expressions else {
        return Vec::new();
    };
    plan.expressions
        .par_iter()
        .zip(reused)
        .map(|(expression, &reused)| {
            if reused {
                return None;
            }
            let _shown_as = crate::progress::label(|| format!("expressions.{}", expression.name));
            Some(timed(|| {
                let setup =
                    ExpressionSetup::new(face, expression, &plan.settings, &scene.materials);
                let choice = match plan.tolerance_m {
                    Some(tolerance_m) => Some(skin::accuracy::choose_settings(
                        &setup,
                        &scene.materials,
                        expression,
                        &plan.settings,
                        tolerance_m,
                    )?),
                    None => None,
                };
                let settings = choice.as_ref().map_or(plan.settings, |c| c.chosen.settings);
                let model = setup.model(&scene.materials, &settings);
                run_expression_stage(&setup, &model, expression, &settings, choice.as_ref())
            }))
        })
        .collect()
}

/// One expression's simulation as a stage result, and the seconds it took.
pub(super) type Simulated = (Result<StageResult<ExpressionOutput>, SkinError>, f64);

/// Records one stage `expressions.<name>` per expression, in the scene's order: the reused
/// one where there is one, else the simulated one (kept for later runs).
pub(super) fn record_expressions(
    log: &mut RunLog,
    reuse: &Reuse,
    scene: &Scene,
    reused: Vec<Option<Reused<ExpressionOutput>>>,
    simulated: Vec<Option<Simulated>>,
) -> Result<Vec<ExpressionOutput>, PipelineError> {
    let Some(plan) = &scene.expressions else {
        return Ok(Vec::new());
    };
    let mut outputs = Vec::new();
    for ((expression, reused), simulated) in plan.expressions.iter().zip(reused).zip(simulated) {
        let output = match (reused, simulated) {
            (Some(found), _) => found.record(log),
            (None, Some(simulated)) => record_and_keep(
                log,
                reuse,
                StageId::Expressions,
                Some(&expression.name),
                expression_parameters_bytes(expression, plan, &scene.materials),
                expression_inputs(log),
                simulated,
            )?,
            (None, None) => unreachable!("an expression not reused is simulated"),
        };
        outputs.push(output);
        let offset_ns = *timeline_offsets_ns(&outputs)
            .last()
            .expect("one offset per output");
        if let Some(stage) = log.stages.last_mut() {
            stage
                .views
                .iter_mut()
                .for_each(|v| v.set_timeline_offset(offset_ns));
        }
    }
    Ok(outputs)
}

/// The expression stage's counts: steps, peaks, the masses scaled, the skin simulated.
fn expression_counts(
    setup: &ExpressionSetup<'_>,
    model: &SkinModel,
    output: &ExpressionOutput,
) -> BTreeMap<String, u64> {
    let mesh = setup.face.mesh;
    let peaks = &setup.peak_contractions;
    let peak_bulge = output.peak_bulge_m();
    let max_bulge = peak_bulge.iter().copied().fold(0.0, f64::max);
    let max_displacement = output.peak_displacement_m(&model.rest_positions_m);
    let mut counts = BTreeMap::from([
        ("frames".to_owned(), output.frames.len() as u64),
        ("steps".to_owned(), output.steps),
        ("stiff_steps".to_owned(), output.stiff_steps),
        (
            "muscles_active".to_owned(),
            peaks.iter().filter(|&&c| c > 0.0).count() as u64,
        ),
        ("max_bulge_um".to_owned(), (max_bulge * 1e6).round() as u64),
        (
            "max_displacement_um".to_owned(),
            (max_displacement * 1e6).round() as u64,
        ),
        (
            "step_min_ns".to_owned(),
            (output.smallest_step_s * 1e9).round() as u64,
        ),
        (
            "mass_scaled_vertices".to_owned(),
            model.mass_scaled_vertices as u64,
        ),
        (
            "vertices_active".to_owned(),
            model.lumped_mass_kg.iter().filter(|&&m| m > 0.0).count() as u64,
        ),
        (
            "triangles_simulated".to_owned(),
            model.triangle_rest.len() as u64,
        ),
        (
            "added_mass_ppm".to_owned(),
            (model.added_mass_fraction * 1e6).round() as u64,
        ),
        (
            "step_max_ns".to_owned(),
            (output.largest_step_s * 1e9).round() as u64,
        ),
        (
            "triangles_bulging".to_owned(),
            peak_bulge.iter().filter(|&&d| d > 1e-6).count() as u64,
        ),
        ("triangles_face".to_owned(), mesh.triangle_count() as u64),
    ]);
    if let Some(region) = &setup.region {
        counts.insert(
            "region_estimated_error_ppm".to_owned(),
            (region.estimated_error * 1e6).round() as u64,
        );
        counts.insert(
            "region_reach_um".to_owned(),
            (region.reach_m * 1e6).round() as u64,
        );
    }
    counts
}

fn run_expression_stage(
    setup: &ExpressionSetup<'_>,
    model: &SkinModel,
    expression: &Expression,
    settings: &skin::SimulationSettings,
    choice: Option<&skin::accuracy::Choice>,
) -> Result<StageResult<ExpressionOutput>, SkinError> {
    let mesh = setup.face.mesh;
    let output = setup.simulate(model, expression, settings)?;
    let counts = expression_counts(setup, model, &output);
    // Two views per frame shown (at most VIEW_FRAME_RATE_HZ): the bulge heights and the strain
    // across the wrinkle lines, each averaged from triangles to vertices and colour-mapped.
    type Field = (
        &'static str,
        fn(&skin::Frame) -> &[f64],
        fn(f64) -> f64,
        &'static str,
    );
    let fields: [Field; 2] = [
        (
            "bulge",
            |f| &f.bulge_m,
            |d| d / BULGE_COLOUR_FULL_M,
            "expressive bulge height, 0 to 0.5 mm (viridis)",
        ),
        (
            "strain",
            |f| &f.strain_across,
            |e| 0.5 + 0.5 * e / STRAIN_COLOUR_FULL,
            "strain across the wrinkle line, -0.2 to +0.2 (viridis)",
        ),
    ];
    let triangle_indices = mesh.triangle_indices();
    let mut views = Vec::new();
    let times_s: Vec<f64> = output.frames.iter().map(|f| f.time_s).collect();
    let shown = foxglove::view_frames(&times_s);
    for (n, &k) in shown.iter().enumerate() {
        let frame = &output.frames[k];
        // Shown until the next frame shown; the last for one view period.
        let lifetime_s = shown
            .get(n + 1)
            .map_or(1.0 / foxglove::VIEW_FRAME_RATE_HZ, |&next| {
                times_s[next] - frame.time_s
            });
        let positions: Vec<Point3<f64>> =
            frame.positions_m.iter().map(|p| Point3::from(*p)).collect();
        for (name, values, to_unit, what) in fields {
            let per_vertex = vertex_average(mesh, values(frame));
            views.push(frame_view(
                &triangle_indices,
                format!("/expressions/{}/{name}", expression.name),
                Shown {
                    lifetime_s,
                    ..Shown::at(frame.time_s)
                },
                &positions,
                per_vertex
                    .iter()
                    .map(|&v| foxglove::viridis(to_unit(v)))
                    .collect(),
                what,
            ));
        }
    }
    let mut notes = vec![step_note(model, &output, settings)];
    notes.extend(
        setup
            .region
            .as_ref()
            .map(|r| r.note(model.triangle_rest.len(), mesh.triangle_count())),
    );
    notes.extend(choice.map(skin::accuracy::Choice::note));
    Ok(StageResult::new(output, counts, views)
        .with_notes(notes)
        .with_timed_notes(vec![model.lane_choice().note()]))
}

/// What the assembled solver did, for the note.
fn solver_note(counts: &skin::assembled::SolverCounts, tolerance_m: f64) -> String {
    format!(
        "{} solves, {} Newton iterations (tolerance {tolerance_m:.1e} m; {} solves stopped at the cap), {} sparse Cholesky factorisations and {} triangular solves, {} line-search halvings",
        counts.solves,
        counts.newton_iterations,
        counts.unconverged,
        counts.factorizations,
        counts.linear_solves,
        counts.line_search_halvings
    )
}

/// The step the run used and what set it.
pub(super) fn step_note(
    model: &SkinModel,
    output: &ExpressionOutput,
    settings: &skin::SimulationSettings,
) -> String {
    let taken = format!(
        "{} steps ({} with a triangle past its knee), Δt {:.3e} to {:.3e} s",
        output.steps, output.stiff_steps, output.smallest_step_s, output.largest_step_s
    );
    let scaling = if settings.min_step_s > 0.0 {
        format!(
            "; selective mass scaling to a {:.0} µs floor raised the mass of {} vertices (+{:.3} % of the total)",
            settings.min_step_s * 1e6,
            model.mass_scaled_vertices,
            model.added_mass_fraction * 100.0
        )
    } else {
        String::new()
    };
    let mut scratch = model.scratch();
    let at_rest = model.step_limit(
        model
            .respond_into(&model.rest_positions_m, &mut scratch)
            .stiffest_modulus_pa,
    );
    let stiffest_e2 = model
        .triangle_rest
        .iter()
        .map(|r| r.e2_pa)
        .fold(0.0, f64::max);
    let past_knee = model.step_limit(stiffest_e2);
    match settings.integrator {
        skin::Integrator::Explicit => format!(
            "explicit: {taken}. The limit is recomputed every step from the stiffest element: at rest {at_rest}; with a triangle past its knee in tension (E2) {past_knee}{scaling}"
        ),
        skin::Integrator::Implicit { step_s, tolerance } => format!(
            "implicit: {taken}, fixed by the scene at {step_s:.3e} s (Newton–CG to a relative residual of {tolerance:e}); the explicit limit would be, at rest, {at_rest}"
        ),
        skin::Integrator::Assembled {
            step_s,
            tolerance_m,
        } => format!(
            "assembled implicit: {taken}, fixed by the scene at {step_s:.3e} s; {}; the explicit limit would be, at rest, {at_rest}",
            solver_note(&output.solver, tolerance_m)
        ),
        skin::Integrator::QuasiStatic { tolerance_m } => format!(
            "quasi-static: equilibrium at each of {} frames and the hold's end; {}",
            output.frames.len() - 1,
            solver_note(&output.solver, tolerance_m)
        ),
    }
}

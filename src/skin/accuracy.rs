//! Accuracy on demand: the cheapest setting whose estimated error meets a scene's tolerance
//! (`[expressions] tolerance_um`, on position RMS).
//!
//! **Estimate.** A pilot on the expression's own face and model, in the reference's family:
//! the explicit step with lumped masses at a mass-scaling floor of [`PILOT_FLOOR_S`], and at
//! twice it. The floor's error grows at least linearly with it (the study measured powers
//! 1.4–2.2), so the pilot's own error is at most about the distance between the two,
//! e_p ≈ |u(2f) − u(f)|; a candidate's error is bounded by its distance from the pilot plus e_p
//! (the triangle inequality). (A first version piloted with backward Euler at 1 and 2 ms: on a
//! quick expression that step is not yet asymptotic — it damps the membrane's fast modes — and
//! the estimate fell short of the measured error, 24 µm against a 20 µm tolerance.) Distances
//! are the study's position RMS ([`position_rms_m`]): the displacement of every vertex the pilot
//! moves by more than 1 µm, at every recorded frame.
//!
//! **Choice.** The candidates form a fixed ladder, cheapest first ([`ladder`]; the order is the
//! study's measured cost, docs/accuracy-study.md); they are tried in order and the first whose
//! estimate meets the tolerance is taken, so the choice depends only on the inputs (never on a
//! timing). The next rung's estimate and cost are measured too (what the next-tighter setting
//! would have cost). A tolerance below the pilot's own error, or that no rung meets within
//! `max_steps`, is an error naming the best estimate reached and its cost.

use super::{
    ExpressionOutput, ExpressionSetup, Integrator, MassModel, MaterialTable, SimulationSettings,
    SkinError,
};
use crate::expressions::Expression;
use nalgebra::Vector3;
use std::time::Instant;

/// The pilot's mass-scaling floor, s (the run the candidates are measured against).
pub const PILOT_FLOOR_S: f64 = 25e-6;
/// The assembled solver's Newton tolerance in the pilot and the ladder, m.
pub const NEWTON_TOLERANCE_M: f64 = 1e-9;
/// Vertices that move less than this (in the pilot) are not counted, m (as in the study).
const MOVED_M: f64 = 1e-6;

/// One rung's measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    pub settings: SimulationSettings,
    /// The estimated position RMS error, m (`None`: the run stopped, see `failure`).
    pub estimate_m: Option<f64>,
    pub steps: u64,
    pub wall_s: f64,
    pub failure: Option<String>,
}

/// What the runner chose and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    pub tolerance_m: f64,
    pub chosen: Measured,
    /// The pilot's own error estimate, m.
    pub pilot_error_m: f64,
    /// The next-tighter rung (absent where the chosen one is the last).
    pub next_tighter: Option<Measured>,
    /// Every rung tried before the chosen one.
    pub rejected: Vec<Measured>,
}

/// The candidates, cheapest first: equilibrium at each frame, the assembled backward Euler at
/// 100, 50, 20, 10, 5 and 2 ms, then the explicit step at mass-scaling floors from 1 ms down to 25 µs;
/// all with lumped masses, the reference's (the paper's masses alone move the answer 10–18 µm
/// from it, so with them no rung meets a tolerance below that).
pub fn ladder(base: &SimulationSettings) -> Vec<SimulationSettings> {
    let lumped = |integrator| SimulationSettings {
        integrator,
        mass_model: MassModel::Lumped,
        min_step_s: 0.0,
        ..*base
    };
    let mut rungs = vec![lumped(Integrator::QuasiStatic {
        tolerance_m: NEWTON_TOLERANCE_M,
    })];
    for step_s in [100e-3, 50e-3, 20e-3, 10e-3, 5e-3, 2e-3] {
        rungs.push(lumped(Integrator::Assembled {
            step_s,
            tolerance_m: NEWTON_TOLERANCE_M,
        }));
    }
    for floor_s in [1000e-6, 500e-6, 250e-6, 100e-6, 50e-6, 25e-6] {
        rungs.push(SimulationSettings {
            min_step_s: floor_s,
            ..lumped(Integrator::Explicit)
        });
    }
    rungs
}

/// Position RMS of `output` against `reference`, m: over every frame and every vertex the
/// reference moves by more than 1 µm from `rest` at some frame (both runs on the same mesh).
pub fn position_rms_m(
    output: &ExpressionOutput,
    reference: &ExpressionOutput,
    rest: &[Vector3<f64>],
) -> f64 {
    let moved: Vec<usize> = (0..rest.len())
        .filter(|&j| {
            reference
                .frames
                .iter()
                .any(|f| (f.positions_m[j] - rest[j]).norm() > MOVED_M)
        })
        .collect();
    let (mut sum, mut count) = (0.0, 0usize);
    for (a, b) in output.frames.iter().zip(&reference.frames) {
        for &j in &moved {
            sum += (a.positions_m[j] - b.positions_m[j]).norm_squared();
            count += 1;
        }
    }
    if count == 0 {
        0.0
    } else {
        (sum / count as f64).sqrt()
    }
}

fn run(
    setup: &ExpressionSetup<'_>,
    materials: &MaterialTable,
    expression: &Expression,
    settings: &SimulationSettings,
) -> (Result<ExpressionOutput, SkinError>, f64) {
    let started = Instant::now();
    let model = setup.model(materials, settings);
    let output = setup.simulate(&model, expression, settings);
    (output, started.elapsed().as_secs_f64())
}

/// Chooses the cheapest rung of [`ladder`] around `base` whose estimated position RMS error
/// meets `tolerance_m` (> 0; the scene checks it).
pub fn choose_settings(
    setup: &ExpressionSetup<'_>,
    materials: &MaterialTable,
    expression: &Expression,
    base: &SimulationSettings,
    tolerance_m: f64,
) -> Result<Choice, SkinError> {
    let pilot_at = |floor_s| SimulationSettings {
        integrator: Integrator::Explicit,
        mass_model: MassModel::Lumped,
        min_step_s: floor_s,
        ..*base
    };
    let (pilot, pilot_s) = run(setup, materials, expression, &pilot_at(PILOT_FLOOR_S));
    let pilot = pilot?;
    let (coarse_pilot, _) = run(setup, materials, expression, &pilot_at(2.0 * PILOT_FLOOR_S));
    let rest: Vec<Vector3<f64>> = setup
        .face
        .mesh
        .vertex_positions_m
        .iter()
        .map(|p| p.coords)
        .collect();
    let pilot_error_m = position_rms_m(&coarse_pilot?, &pilot, &rest);
    let measure = |settings: &SimulationSettings| {
        let (output, wall_s) = run(setup, materials, expression, settings);
        match output {
            Ok(output) => Measured {
                settings: *settings,
                estimate_m: Some(position_rms_m(&output, &pilot, &rest) + pilot_error_m),
                steps: output.steps,
                wall_s,
                failure: None,
            },
            Err(e) => Measured {
                settings: *settings,
                estimate_m: None,
                steps: 0,
                wall_s,
                failure: Some(e.to_string()),
            },
        }
    };
    let rungs = ladder(base);
    let mut rejected: Vec<Measured> = Vec::new();
    for (k, settings) in rungs.iter().enumerate() {
        let measured = measure(settings);
        if measured.estimate_m.is_some_and(|e| e <= tolerance_m) {
            let next_tighter = rungs.get(k + 1).map(measure);
            return Ok(Choice {
                tolerance_m,
                chosen: measured,
                pilot_error_m,
                next_tighter,
                rejected,
            });
        }
        rejected.push(measured);
    }
    let best = rejected
        .iter()
        .filter(|m| m.estimate_m.is_some())
        .min_by(|a, b| {
            a.estimate_m
                .partial_cmp(&b.estimate_m)
                .expect("finite estimates")
        });
    Err(SkinError::ToleranceNotMet {
        expression: expression.name.clone(),
        tolerance_m,
        pilot_error_m,
        pilot_wall_s: pilot_s,
        best_m: best.and_then(|m| m.estimate_m).unwrap_or(f64::INFINITY),
        best_setting: best.map_or("none finished".to_owned(), |m| describe(&m.settings)),
        best_steps: best.map_or(0, |m| m.steps),
        best_wall_s: best.map_or(0.0, |m| m.wall_s),
    })
}

/// A rung in a few words.
pub fn describe(settings: &SimulationSettings) -> String {
    match settings.integrator {
        Integrator::Explicit if settings.min_step_s > 0.0 => {
            format!("explicit, {:.0} µs floor", settings.min_step_s * 1e6)
        }
        Integrator::Explicit => "explicit at the stability limit".to_owned(),
        Integrator::Implicit { step_s, .. } => format!("Newton–CG {} ms", step_s * 1e3),
        Integrator::Assembled { step_s, .. } => format!("assembled {} ms", step_s * 1e3),
        Integrator::QuasiStatic { .. } => "quasi-static".to_owned(),
    }
}

impl Choice {
    /// The choice in one line, for the stage's note.
    pub fn note(&self) -> String {
        let rung = |m: &Measured| {
            format!(
                "{} ({} µm estimated, {} steps, {:.2} s)",
                describe(&m.settings),
                m.estimate_m
                    .map_or("no estimate".to_owned(), |e| format!("{:.3}", e * 1e6)),
                m.steps,
                m.wall_s
            )
        };
        let next = self
            .next_tighter
            .as_ref()
            .map_or("none (the last rung)".to_owned(), rung);
        format!(
            "accuracy on demand: tolerance {:.3} µm position RMS; chose {}; next tighter {}; pilot (explicit, lumped, {:.0} µs floor against {:.0} µs) error {:.3} µm; {} cheaper rungs rejected",
            self.tolerance_m * 1e6,
            rung(&self.chosen),
            next,
            PILOT_FLOOR_S * 1e6,
            2.0 * PILOT_FLOOR_S * 1e6,
            self.pilot_error_m * 1e6,
            self.rejected.len()
        )
    }
}

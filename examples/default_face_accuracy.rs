//! Accuracy on the default face (the scan, its slivers): an assembled reference whose own error
//! is measured by step halving, the smile's study rows against it (position RMS), and each
//! expression's accuracy-on-demand choice at 1 % of its peak displacement, its wall time
//! against its simulated duration and its error measured against the reference.
//!
//! `cargo run --release --example default_face_accuracy -- SCENE [rows|tolerance] [EXPRESSION...]`
//!
//! **Reference.** Backward Euler by the assembled solver (no step limit from the slivers) at
//! h = [`REFERENCE_STEP_S`] (5 ms), lumped masses (the study's reference family), and at 2h and 4h:
//! for a first-order method the error of the h run is about its distance from the 2h run, and
//! the order is checked as p = log₂(|u(4h) − u(2h)| / |u(2h) − u(h)|) (≈ 1 where that holds).
//! Distances are [`position_rms_m`]: every vertex the reference moves by more than 1 µm, every
//! recorded frame. **Peak displacement** is the largest, over the frames, RMS displacement from
//! rest of those vertices; the tolerance is 1 % of it.

use skinage::skin::accuracy::{choose_settings, describe, position_rms_m};
use skinage::skin::{
    ExpressionOutput, ExpressionSetup, FaceTissue, Integrator, MassModel, SimulationSettings,
};
use std::time::Instant;

/// The reference's step, s (and twice and four times it for the halving), unless
/// `SKINAGE_REFERENCE_STEP_MS` sets it.
const REFERENCE_STEP_S: f64 = 5e-3;
const NEWTON_TOLERANCE_M: f64 = 1e-9;
/// The tolerance as a share of the peak displacement.
const TOLERANCE_SHARE: f64 = 0.01;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut scene = skinage::scene::Scene::load(std::path::Path::new(&args[1])).unwrap();
    let mode = args.get(2).map_or("tolerance", String::as_str).to_owned();
    let only: Vec<String> = args.iter().skip(3).cloned().collect();
    let reference_step_s = std::env::var("SKINAGE_REFERENCE_STEP_MS")
        .map_or(REFERENCE_STEP_S, |ms| ms.parse::<f64>().unwrap() * 1e-3);
    let plan = scene.expressions.clone().unwrap();
    scene.expressions = None;
    scene.aging = None;
    scene.render = None;
    scene.sagging = None;
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let anatomy = products.anatomy.as_ref().unwrap();
    let face = FaceTissue {
        mesh: &products.face,
        vertex_regions: &anatomy.vertex_regions,
        muscles: products.muscles.as_ref().unwrap(),
    };
    let rest: Vec<_> = products
        .face
        .vertex_positions_m
        .iter()
        .map(|p| p.coords)
        .collect();
    println!(
        "{}: {} triangles, {} rayon threads",
        args[1],
        products.face.triangle_indices().len(),
        rayon::current_num_threads()
    );
    for expression in &plan.expressions {
        if !only.is_empty() && !only.contains(&expression.name) {
            continue;
        }
        let setup = ExpressionSetup::new(face, expression, &plan.settings, &scene.materials);
        let run = |settings: &SimulationSettings| {
            let (started, cpu_started_s) = (Instant::now(), cpu_s());
            let model = setup.model(&scene.materials, settings);
            let output = setup.simulate(&model, expression, settings).unwrap();
            (
                output,
                started.elapsed().as_secs_f64(),
                cpu_s() - cpu_started_s,
            )
        };
        let lumped = |integrator, min_step_s| SimulationSettings {
            integrator,
            min_step_s,
            mass_model: MassModel::Lumped,
            ..plan.settings
        };
        let assembled = |step_s| {
            lumped(
                Integrator::Assembled {
                    step_s,
                    tolerance_m: NEWTON_TOLERANCE_M,
                },
                0.0,
            )
        };
        let simulated_s = expression.duration_s() + plan.settings.settle_s;
        println!(
            "\n== {} (simulated {simulated_s:.2} s: {:.2} s of motion, {:.2} s settling)",
            expression.name,
            expression.duration_s(),
            plan.settings.settle_s
        );
        let mut halving: Vec<ExpressionOutput> = Vec::new();
        for factor in [1.0, 2.0, 4.0] {
            let (output, wall_s, cpu) = run(&assembled(factor * reference_step_s));
            println!(
                "reference run, assembled {:.0} ms: {wall_s:.2} s wall, {cpu:.2} CPU s, {} steps, {:?}",
                factor * reference_step_s * 1e3,
                output.steps,
                output.solver
            );
            halving.push(output);
        }
        let reference = &halving[0];
        let e_h = position_rms_m(&halving[1], reference, &rest);
        let e_2h = position_rms_m(&halving[2], &halving[1], &rest);
        let (peak_rms_m, peak_max_m) = peak_displacement_m(reference, &rest);
        println!(
            "reference error bound |u(2h) − u(h)| = {:.3} µm; |u(4h) − u(2h)| = {:.3} µm; observed order {:.2}",
            e_h * 1e6,
            e_2h * 1e6,
            (e_2h / e_h).log2()
        );
        println!(
            "peak displacement: RMS {:.1} µm, largest vertex {:.1} µm",
            peak_rms_m * 1e6,
            peak_max_m * 1e6
        );
        let row = |label: &str, settings: &SimulationSettings| {
            let (output, wall_s, cpu) = run(settings);
            println!(
                "| {label} | {wall_s:.2} | {cpu:.2} | {} | {} | {:.3} |",
                output.steps,
                output.solver.newton_iterations,
                position_rms_m(&output, reference, &rest) * 1e6
            );
        };
        if mode == "rows" {
            println!("| setting | wall, s | CPU, s | steps | Newton its | position RMS, µm |");
            println!("|---|---:|---:|---:|---:|---:|");
            row("scene default (paper masses, 20 µs floor)", &plan.settings);
            for floor_us in [20.0, 50.0, 100.0, 250.0] {
                row(
                    &format!("explicit, {floor_us:.0} µs floor, lumped"),
                    &lumped(Integrator::Explicit, floor_us * 1e-6),
                );
            }
            for step_ms in [100.0, 50.0, 20.0] {
                row(
                    &format!("assembled {step_ms:.0} ms, lumped"),
                    &assembled(step_ms * 1e-3),
                );
            }
            row(
                "quasi-static, lumped",
                &lumped(
                    Integrator::QuasiStatic {
                        tolerance_m: NEWTON_TOLERANCE_M,
                    },
                    0.0,
                ),
            );
            continue;
        }
        let tolerance_m = TOLERANCE_SHARE * peak_rms_m;
        let (started, cpu_started_s) = (Instant::now(), cpu_s());
        let choice = choose_settings(
            &setup,
            &scene.materials,
            expression,
            &plan.settings,
            tolerance_m,
        )
        .unwrap();
        println!(
            "choice in {:.2} s wall ({:.2} CPU s): {}",
            started.elapsed().as_secs_f64(),
            cpu_s() - cpu_started_s,
            choice.note()
        );
        let (output, wall_s, cpu) = run(&choice.chosen.settings);
        println!(
            "chosen {}: {wall_s:.2} s wall ({cpu:.2} CPU s) for {simulated_s:.2} s simulated ({:.2}× real time), {} steps; error against the reference {:.3} µm (± {:.3}), tolerance {:.3} µm",
            describe(&choice.chosen.settings),
            simulated_s / wall_s,
            output.steps,
            position_rms_m(&output, reference, &rest) * 1e6,
            e_h * 1e6,
            tolerance_m * 1e6
        );
    }
}

/// The largest RMS displacement from rest over the frames of the vertices `output` moves by
/// more than 1 µm, and the largest single displacement, m.
fn peak_displacement_m(output: &ExpressionOutput, rest: &[nalgebra::Vector3<f64>]) -> (f64, f64) {
    let moved: Vec<usize> = (0..rest.len())
        .filter(|&j| {
            output
                .frames
                .iter()
                .any(|f| (f.positions_m[j] - rest[j]).norm() > 1e-6)
        })
        .collect();
    let (mut peak_rms, mut peak_max) = (0.0f64, 0.0f64);
    for frame in &output.frames {
        let mut sum = 0.0;
        for &j in &moved {
            let d = (frame.positions_m[j] - rest[j]).norm();
            sum += d * d;
            peak_max = peak_max.max(d);
        }
        if !moved.is_empty() {
            peak_rms = peak_rms.max((sum / moved.len() as f64).sqrt());
        }
    }
    (peak_rms, peak_max)
}

/// CPU seconds of this process, every thread.
fn cpu_s() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let usage = unsafe {
        let mut usage = std::mem::zeroed::<libc::rusage>();
        libc::getrusage(libc::RUSAGE_SELF, &mut usage);
        usage
    };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

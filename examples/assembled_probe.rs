//! Times the assembled implicit and quasi-static integrators on a scene's first expression and
//! measures each against the explicit step at a 25 µs mass-scaling floor with lumped masses
//! (the study puts that setting within 0.04 µm of its reference), with the solver's counts.
//!
//! `cargo run --release --example assembled_probe -- SCENE [STEP_MS...]` (steps default to the
//! study's 2, 5, 10 and 20 ms; `0` is quasi-static). With `SKINAGE_PROBE_NO_REFERENCE=1` only
//! the time and the solver's counts are measured; `SKINAGE_PROBE_TOLERANCE_M` sets the Newton
//! tolerance (default the study's 1e-9 m).

use skinage::skin::accuracy::position_rms_m;
use skinage::skin::{ExpressionSetup, FaceTissue, Integrator, MassModel, SimulationSettings};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut scene = skinage::scene::Scene::load(std::path::Path::new(&args[1])).unwrap();
    let plan = scene.expressions.clone().unwrap();
    scene.expressions = None;
    scene.aging = None;
    scene.render = None;
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let anatomy = products.anatomy.as_ref().unwrap();
    let face = FaceTissue {
        mesh: &products.face,
        vertex_regions: &anatomy.vertex_regions,
        muscles: products.muscles.as_ref().unwrap(),
    };
    let expression = &plan.expressions[0];
    let setup = ExpressionSetup::new(face, expression, &plan.settings, &scene.materials);
    let rest: Vec<_> = products
        .face
        .vertex_positions_m
        .iter()
        .map(|p| p.coords)
        .collect();
    let lumped = |integrator, min_step_s| SimulationSettings {
        integrator,
        min_step_s,
        mass_model: MassModel::Lumped,
        ..plan.settings
    };
    let run = |settings: &SimulationSettings| {
        let (started, cpu_started_s) = (Instant::now(), cpu_s());
        let model = setup.model(&scene.materials, settings);
        println!(
            "  model built in {:.2} s ({:.2} CPU s)",
            started.elapsed().as_secs_f64(),
            cpu_s() - cpu_started_s
        );
        let output = setup.simulate(&model, expression, settings).unwrap();
        (
            output,
            started.elapsed().as_secs_f64(),
            cpu_s() - cpu_started_s,
        )
    };
    let reference = std::env::var_os("SKINAGE_PROBE_NO_REFERENCE")
        .is_none()
        .then(|| {
            let (reference, wall_s, cpu) = run(&lumped(Integrator::Explicit, 25e-6));
            println!(
                "proxy reference: floor 25 µs, {wall_s:.2} s ({cpu:.2} CPU s), {} steps",
                reference.steps
            );
            reference
        });
    let steps_ms: Vec<f64> = match args.len() {
        0..=2 => vec![2.0, 5.0, 10.0, 20.0, 0.0],
        _ => args[2..].iter().map(|a| a.parse().unwrap()).collect(),
    };
    let tolerance_m: f64 =
        std::env::var("SKINAGE_PROBE_TOLERANCE_M").map_or(1e-9, |t| t.parse().unwrap());
    for step_ms in steps_ms {
        let integrator = if step_ms > 0.0 {
            Integrator::Assembled {
                step_s: step_ms * 1e-3,
                tolerance_m,
            }
        } else {
            Integrator::QuasiStatic { tolerance_m }
        };
        let settings = lumped(integrator, 0.0);
        let (output, wall_s, cpu) = run(&settings);
        let error = reference
            .as_ref()
            .map(|r| position_rms_m(&output, r, &rest) * 1e6);
        println!(
            "{:?}: {wall_s:.2} s ({cpu:.2} CPU s), {} steps, {error:?} µm, {:?}",
            settings.integrator, output.steps, output.solver
        );
    }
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

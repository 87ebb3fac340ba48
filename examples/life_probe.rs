//! The life's region by tolerance (issue 19): the permanent depth at the last target age of a
//! life simulated on the whole face, against the same life with each cycle restricted to the
//! skin of a 25 mm margin, of a tolerance's pilot per band (each band's skin and muscles, what
//! `margin_tolerance` in [aging] does), and of one pilot per expression on one band's skin
//! reused for every band. Largest and RMS depth difference over the face's triangles, relative
//! to the whole face's deepest triangle; the triangles each cycle simulates; the time.
//!
//! `cargo run --release --example life_probe -- SCENE [TOLERANCE ...]`; `LIFE_PROBE_SUBDIVISION`
//! replaces the face's subdivision level, `LIFE_PROBE_AGES` (comma-separated years) its target
//! ages, `LIFE_PROBE_SHARED_BAND` the band whose skin the shared pilots use (default 0).

use rayon::prelude::*;
use skinage::plasticity::{self, BandLoads, LifeInputs};
use skinage::skin::{ExpressionSetup, FaceTissue, ModelOptions, SkinModel};
use std::time::Instant;

/// How each cycle's skin is chosen.
#[derive(Clone, Copy)]
enum Region {
    WholeFace,
    Margin,
    PilotPerBand(f64),
    SharedPilot(f64, usize),
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tolerances: Vec<f64> = args[2..].iter().filter_map(|a| a.parse().ok()).collect();
    let tolerances = if tolerances.is_empty() {
        vec![0.01]
    } else {
        tolerances
    };
    let mut scene = skinage::scene::Scene::load(std::path::Path::new(&args[1])).unwrap();
    if let Ok(levels) = std::env::var("LIFE_PROBE_SUBDIVISION") {
        scene.face.subdivision_levels = levels.parse().unwrap();
    }
    let mut plan = scene.aging.clone().unwrap();
    if let Ok(ages) = std::env::var("LIFE_PROBE_AGES") {
        plan.schedule.target_ages_years = ages.split(',').map(|a| a.parse().unwrap()).collect();
    }
    let shared_band: usize = std::env::var("LIFE_PROBE_SHARED_BAND")
        .map(|b| b.parse().unwrap())
        .unwrap_or(0);
    scene.expressions = None;
    scene.aging = None;
    scene.sagging = None;
    scene.render = None;
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let anatomy = products.anatomy.as_ref().unwrap();
    let inputs = LifeInputs {
        mesh: &products.face,
        vertex_regions: &anatomy.vertex_regions,
        muscles: products.muscles.as_ref().unwrap(),
        anatomy,
        materials: &scene.materials,
        trends: &plan.trends,
        schedule: &plan.schedule,
        settings: &plan.settings,
    };
    let bands = plasticity::age_bands(&plan.schedule);
    println!(
        "scene {} ({} triangles), ages {:?}, {} bands × {} expressions, margin {} mm",
        args[1],
        products.face.triangle_count(),
        plan.schedule.target_ages_years,
        bands.len(),
        plan.schedule.repertoire.len(),
        plan.settings.active_margin_m * 1e3
    );
    let start = Instant::now();
    let (whole, _) = life_depth_m(&inputs, Region::WholeFace);
    let whole_s = start.elapsed().as_secs_f64();
    let deepest_m = whole.iter().copied().fold(0.0, f64::max);
    println!(
        "whole face: {whole_s:.1} s, deepest {:.2} µm at {} years",
        deepest_m * 1e6,
        plan.schedule.target_ages_years.last().unwrap()
    );
    println!(
        "  region                         s  triangles/cycle (min-max)  largest µm (%)  RMS µm (%)"
    );
    let mut variants = vec![Region::Margin];
    for &t in &tolerances {
        variants.push(Region::PilotPerBand(t));
        variants.push(Region::SharedPilot(t, shared_band));
    }
    for region in variants {
        let start = Instant::now();
        let (depth_m, triangles) = life_depth_m(&inputs, region);
        let seconds = start.elapsed().as_secs_f64();
        let differences: Vec<f64> = depth_m
            .iter()
            .zip(&whole)
            .map(|(a, b)| (a - b).abs())
            .collect();
        let largest_m = differences.iter().copied().fold(0.0, f64::max);
        let rms_m =
            (differences.iter().map(|d| d * d).sum::<f64>() / differences.len() as f64).sqrt();
        let label = match region {
            Region::WholeFace => "whole face".to_owned(),
            Region::Margin => "25 mm margin".to_owned(),
            Region::PilotPerBand(t) => format!("tolerance {t}, pilot per band"),
            Region::SharedPilot(t, b) => format!("tolerance {t}, band {b}'s pilot"),
        };
        println!(
            "  {label:<28} {seconds:6.1}  {:>6.0} ({}-{})  {:>8.3} ({:.2} %)  {:.3} ({:.2} %)",
            triangles.iter().sum::<usize>() as f64 / triangles.len() as f64,
            triangles.iter().min().unwrap(),
            triangles.iter().max().unwrap(),
            largest_m * 1e6,
            100.0 * largest_m / deepest_m,
            rms_m * 1e6,
            100.0 * rms_m / deepest_m
        );
    }
}

/// The depth at the last target age, per triangle, m, with each cycle's skin chosen by
/// `region`, and the triangles each cycle simulated (jobs in band, then repertoire order).
fn life_depth_m(inputs: &LifeInputs<'_>, region: Region) -> (Vec<f64>, Vec<usize>) {
    let schedule = inputs.schedule;
    let bands = plasticity::age_bands(schedule);
    let skins = plasticity::band_skins(inputs, &bands);
    let muscles: Vec<_> = bands
        .iter()
        .zip(&skins)
        .map(|(b, (table, _))| plasticity::band_muscles(inputs, table, b.skin_age_years).unwrap())
        .collect();
    let expressions = plasticity::simulated_repertoire(schedule);
    let face = |b: usize| FaceTissue {
        mesh: inputs.mesh,
        vertex_regions: inputs.vertex_regions,
        muscles: &muscles[b],
    };
    let mut settings = *inputs.settings;
    settings.margin_tolerance = match region {
        Region::PilotPerBand(t) | Region::SharedPilot(t, _) => Some(t),
        Region::WholeFace | Region::Margin => None,
    };
    let shared: Vec<Vec<bool>> = match region {
        Region::SharedPilot(_, s) => expressions
            .par_iter()
            .map(|e| ExpressionSetup::new(face(s), e, &settings, &skins[s].0).active_vertices)
            .collect(),
        _ => Vec::new(),
    };
    let options = ModelOptions {
        strain_model: settings.strain_model,
        mass_model: settings.mass_model,
        min_step_s: settings.min_step_s,
    };
    let jobs: Vec<(usize, usize)> = (0..bands.len())
        .flat_map(|b| (0..expressions.len()).map(move |e| (b, e)))
        .collect();
    let results: Vec<(Vec<f64>, usize)> = jobs
        .par_iter()
        .map(|&(b, e)| {
            let expression = &expressions[e];
            // The shared pilots are taken above; a job's own setup takes one only per band.
            let mut job_settings = settings;
            if let Region::SharedPilot(..) = region {
                job_settings.margin_tolerance = None;
            }
            let setup = ExpressionSetup::new(face(b), expression, &job_settings, &skins[b].0);
            let active: Option<&[bool]> = match region {
                Region::WholeFace => None,
                Region::SharedPilot(..) => Some(&shared[e]),
                Region::Margin | Region::PilotPerBand(_) => Some(&setup.active_vertices),
            };
            let model = SkinModel::new(
                inputs.mesh,
                inputs.vertex_regions,
                &muscles[b],
                &skins[b].0,
                options,
                active,
            );
            let output = setup.simulate(&model, expression, &settings).unwrap();
            let load = plasticity::cycle_load_m_s(
                &output,
                expression.hold_s,
                schedule.repertoire[e].hold_s,
            );
            (load, model.triangle_rest.len())
        })
        .collect();
    let triangles = results.iter().map(|r| r.1).collect();
    let mut results = results.into_iter();
    let band_loads: Vec<BandLoads> = bands
        .iter()
        .zip(&skins)
        .map(|(band, (_, plasticity_per_s))| BandLoads {
            band: *band,
            plasticity_per_s: *plasticity_per_s,
            cycle_loads_m_s: (0..expressions.len())
                .map(|_| results.next().unwrap().0)
                .collect(),
            steps: Vec::new(),
            cycle_compression_m_s: Vec::new(),
        })
        .collect();
    let depths = plasticity::accumulate(schedule, &band_loads, inputs.mesh.triangle_count());
    (depths.last().unwrap().1.clone(), triangles)
}

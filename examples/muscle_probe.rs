//! Whether an expression needs the patches of the muscles it does not drive (issue 19, "only
//! the muscles an expression drives"): per expression of a scene, the muscles stage built from
//! every muscle and from the driven ones only, what changes in the skin the expression
//! simulates (ties, tie points, principal directions, wrinkle lines), and the expression
//! simulated on both against each other. Also whether a relaxed muscle's tie target, the
//! skin stage's `root + (rest − root)·(1 − c)` at c = 0, is its rest target bit for bit.
//!
//! `cargo run --release --example muscle_probe -- SCENE`; `MUSCLE_PROBE_ONLY` (comma-separated
//! names, default `raise_brows`) limits the expressions.

use nalgebra::Vector3;
use skinage::anatomy::{AnatomyOutput, MuscleId};
use skinage::muscles::{self, MusclesOutput, Tie, TissueLayers};
use skinage::record::CanonicalEncode;
use skinage::skin::{self, ExpressionSetup, FaceTissue, ModelOptions, SkinModel};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut scene = skinage::scene::Scene::load(std::path::Path::new(&args[1])).unwrap();
    let plan = scene.expressions.clone().unwrap();
    scene.expressions = None;
    scene.aging = None;
    scene.sagging = None;
    scene.render = None;
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let mesh = &products.face;
    let anatomy = products.anatomy.as_ref().unwrap();
    let layers = TissueLayers::from_materials(&scene.materials);
    let (full, full_s) = timed_build(anatomy, mesh, &layers);
    let settings = plan.settings;
    let options = ModelOptions {
        strain_model: settings.strain_model,
        mass_model: settings.mass_model,
        min_step_s: settings.min_step_s,
    };
    println!(
        "scene {} ({} triangles, {} vertices, {} muscles): muscles stage {:.3} s (best of 3)",
        args[1],
        mesh.triangle_count(),
        mesh.vertex_count(),
        full.muscles.len(),
        full_s
    );
    let only: Vec<String> = std::env::var("MUSCLE_PROBE_ONLY")
        .unwrap_or_else(|_| "raise_brows".to_owned())
        .split(',')
        .map(str::to_owned)
        .collect();
    for expression in plan.expressions.iter().filter(|e| only.contains(&e.name)) {
        let face = FaceTissue {
            mesh,
            vertex_regions: &anatomy.vertex_regions,
            muscles: &full,
        };
        let setup = ExpressionSetup::new(face, expression, &settings, &scene.materials);
        let active = &setup.active_vertices;
        let peaks = &setup.peak_contractions;
        let driven_names: Vec<&str> = full
            .muscles
            .iter()
            .zip(peaks)
            .filter(|(_, &c)| c > 0.0)
            .map(|(m, _)| m.name.as_str())
            .collect();
        let mut only_driven = anatomy.clone();
        only_driven
            .muscles
            .retain(|m| driven_names.contains(&m.name.as_str()));
        for (i, m) in only_driven.muscles.iter_mut().enumerate() {
            m.id = MuscleId(i as u16);
        }
        let (driven, driven_s) = timed_build(&only_driven, mesh, &layers);
        println!(
            "\n{}: drives {:?}; muscles stage on those only {:.3} s; {} of {} vertices simulated",
            expression.name,
            driven_names,
            driven_s,
            active.iter().filter(|&&a| a).count(),
            mesh.vertex_count()
        );
        compare_ties(mesh, &full, &driven, peaks, active);
        relaxed_targets_at_rest(mesh, &full, peaks);
        let simulate = |muscles: &MusclesOutput| {
            let model = SkinModel::new(
                mesh,
                &anatomy.vertex_regions,
                muscles,
                &scene.materials,
                options,
                Some(active),
            );
            let peaks = expression.peak_contractions(&muscles.muscles);
            skin::simulate_expression(&model, expression, &peaks, mesh.triangle_count(), &settings)
                .unwrap()
        };
        let start = Instant::now();
        let with_every = simulate(&full);
        let every_s = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let with_driven = simulate(&driven);
        let driven_run_s = start.elapsed().as_secs_f64();
        let rest: Vec<Vector3<f64>> = mesh.vertex_positions_m.iter().map(|p| p.coords).collect();
        let peak_m = with_every.peak_displacement_m(&rest);
        let bulge_every = with_every.peak_bulge_m();
        let peak_bulge_m = bulge_every.iter().copied().fold(0.0, f64::max);
        let (mut max_m, mut sum_sq, mut n) = (0.0f64, 0.0, 0usize);
        for (a, b) in with_every.frames.iter().zip(&with_driven.frames) {
            for (p, q) in a.positions_m.iter().zip(&b.positions_m) {
                let d = (p - q).norm();
                max_m = max_m.max(d);
                sum_sq += d * d;
                n += 1;
            }
        }
        let bulge_m = bulge_every
            .iter()
            .zip(with_driven.peak_bulge_m())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let peak_bulge_driven_m = with_driven
            .peak_bulge_m()
            .iter()
            .copied()
            .fold(0.0, f64::max);
        println!(
            "  simulated with every muscle {every_s:.1} s, with the driven only {driven_run_s:.1} s; output bytes equal: {}",
            with_every.canonical_bytes() == with_driven.canonical_bytes()
        );
        println!(
            "  position: largest difference {:.1} µm ({:.2} % of the peak {:.0} µm), RMS {:.2} µm; peak bulge {:.1} µm against {:.1} µm, largest triangle difference {:.1} µm ({:.1} %)",
            max_m * 1e6,
            100.0 * max_m / peak_m,
            peak_m * 1e6,
            (sum_sq / n as f64).sqrt() * 1e6,
            peak_bulge_m * 1e6,
            peak_bulge_driven_m * 1e6,
            bulge_m * 1e6,
            100.0 * bulge_m / peak_bulge_m
        );
    }
}

/// The muscles stage on `anatomy`, and its best time of three, s.
fn timed_build(
    anatomy: &AnatomyOutput,
    mesh: &skinage::mesh::FaceMesh,
    layers: &TissueLayers,
) -> (MusclesOutput, f64) {
    let mut best = f64::INFINITY;
    let mut output = None;
    for _ in 0..3 {
        let start = Instant::now();
        output = Some(muscles::build_muscles(anatomy, mesh, layers).unwrap());
        best = best.min(start.elapsed().as_secs_f64());
    }
    (output.unwrap(), best)
}

/// How the skin the expression simulates is tied and directed with every muscle and with the
/// driven only (muscle ids differ between the two: compared by name).
fn compare_ties(
    mesh: &skinage::mesh::FaceMesh,
    full: &MusclesOutput,
    driven: &MusclesOutput,
    peaks: &[f64],
    active: &[bool],
) {
    let name = |m: &MusclesOutput, tie: &Tie| match tie {
        Tie::Muscle { muscle, .. } => Some(m.muscles[muscle.index()].name.clone()),
        Tie::Anchor { .. } => None,
    };
    let (mut to_relaxed, mut changed_tie, mut moved_point) = (0, 0, 0usize);
    let mut relaxed_names = std::collections::BTreeMap::<String, usize>::new();
    for (v, (a, b)) in full.ties.iter().zip(&driven.ties).enumerate() {
        if !active[v] {
            continue;
        }
        if let Tie::Muscle { muscle, .. } = a {
            if peaks[muscle.index()] == 0.0 {
                to_relaxed += 1;
                *relaxed_names
                    .entry(full.muscles[muscle.index()].name.clone())
                    .or_default() += 1;
            }
        }
        // Ids differ between the two builds: the muscle by name, the point by (u, v).
        let point = |tie: &Tie| match *tie {
            Tie::Muscle { u, v, .. } => Some((u.to_bits(), v.to_bits())),
            Tie::Anchor { .. } => None,
        };
        if name(full, a) != name(driven, b) {
            changed_tie += 1;
        } else if point(a) != point(b) {
            moved_point += 1;
        }
    }
    let (mut direction_changed, mut lines_lost, mut lines_gained, mut in_region) = (0, 0, 0, 0);
    let mut largest_turn_deg = 0.0f64;
    for (t, tri) in mesh.triangle_vertices.iter().enumerate() {
        if !tri.iter().any(|v| active[v.index()]) {
            continue;
        }
        in_region += 1;
        match (full.triangle_directions[t], driven.triangle_directions[t]) {
            (Some(_), None) => lines_lost += 1,
            (None, Some(_)) => lines_gained += 1,
            (Some(a), Some(b)) if a != b => {
                direction_changed += 1;
                let cos = a.normalize().dot(&b.normalize()).abs().min(1.0);
                largest_turn_deg = largest_turn_deg.max(cos.acos().to_degrees());
            }
            _ => {}
        }
    }
    println!(
        "  simulated vertices tied to relaxed muscles: {to_relaxed} {relaxed_names:?}; with the driven muscles only, {changed_tie} simulated vertices change muscle or become anchors, {moved_point} keep their muscle at another tie point"
    );
    println!(
        "  of {in_region} simulated triangles, without the relaxed patches {lines_lost} lose their wrinkle line (no principal direction, no bulge), {lines_gained} gain one, {direction_changed} turn theirs (by up to {largest_turn_deg:.1}°)"
    );
}

/// A relaxed muscle's tie target in the skin stage is root + (rest − root)·1: a fixed point,
/// but equal to the rest target only where that sum rounds back to it. Counts the coordinates
/// where it does not (an anchor at the rest target would then not be bit-identical).
fn relaxed_targets_at_rest(mesh: &skinage::mesh::FaceMesh, full: &MusclesOutput, peaks: &[f64]) {
    let (mut relaxed, mut differ) = (0usize, 0usize);
    for (v, tie) in full.ties.iter().enumerate() {
        let Tie::Muscle {
            muscle, u, v: w, ..
        } = *tie
        else {
            continue;
        };
        if peaks[muscle.index()] > 0.0 {
            continue;
        }
        relaxed += 1;
        let m = &full.muscles[muscle.index()];
        let b = m.patch.point(u, w).coords;
        let a = m.full_contraction_point(u, w).coords;
        let offset = mesh.vertex_positions_m[v].coords - b;
        let (rest, root) = (b + offset, a + offset);
        let keep = 1.0 - 0.0f64;
        let at_zero = root + (rest - root) * keep;
        differ += (0..3)
            .filter(|&k| at_zero[k].to_bits() != rest[k].to_bits())
            .count();
    }
    println!(
        "  relaxed muscles' ties on the face: {relaxed}; coordinates where root + (rest − root) is not the rest target bit for bit: {differ} of {}",
        3 * relaxed
    );
}

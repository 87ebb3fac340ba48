//! What holding the far skin at rest costs in accuracy: per expression of a scene, the whole
//! face simulated, then the skin within each margin of the driven skin only, and the restricted
//! result's error against the whole face — position RMS over the driven vertices and over the
//! region, the largest position error in the region, and the largest peak-bulge error anywhere.
//! Also how far from the driven skin the whole face's motion reaches (the margin each share of
//! the peak displacement needs), and the regions chosen from tolerances by a pilot
//! (`skin::region`) against the whole face likewise (their time includes the pilot's).
//!
//! For each tolerance, where its peak-bulge error comes from: the worst triangle's place (held,
//! on the region's edge, or how many rings inside), its pilot and whole-face bulges, the largest
//! error by ring from the held skin, and the whole face's bulging triangles the pilot missed.
//!
//! `cargo run --release --example margin_probe -- SCENE [MARGIN_MM ...]`; `MARGIN_PROBE_ONLY`
//! (comma-separated names) limits the expressions.

use nalgebra::Vector3;
use skinage::skin::region::{ActiveRegion, Pilot};
use skinage::skin::{self, ExpressionOutput, FaceTissue, ModelOptions, SkinModel};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let margins_mm: Vec<f64> = if args.len() > 2 {
        // "-" for none (the tolerances only).
        args[2..].iter().filter_map(|a| a.parse().ok()).collect()
    } else {
        vec![5.0, 10.0, 25.0, 50.0]
    };
    let mut scene = skinage::scene::Scene::load(std::path::Path::new(&args[1])).unwrap();
    let plan = scene.expressions.clone().unwrap();
    scene.expressions = None;
    scene.aging = None;
    scene.sagging = None;
    scene.render = None;
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let mesh = &products.face;
    let anatomy = products.anatomy.as_ref().unwrap();
    let muscles = products.muscles.as_ref().unwrap();
    let face = FaceTissue {
        mesh,
        vertex_regions: &anatomy.vertex_regions,
        muscles,
    };
    let settings = plan.settings;
    let options = ModelOptions {
        strain_model: settings.strain_model,
        mass_model: settings.mass_model,
        min_step_s: settings.min_step_s,
    };
    println!(
        "scene {} ({} triangles), margins {:?} mm",
        args[1],
        mesh.triangle_count(),
        margins_mm
    );
    let only: Option<Vec<String>> = std::env::var("MARGIN_PROBE_ONLY")
        .ok()
        .map(|names| names.split(',').map(str::to_owned).collect());
    for expression in plan
        .expressions
        .iter()
        .filter(|e| only.as_ref().is_none_or(|names| names.contains(&e.name)))
    {
        let peaks = expression.peak_contractions(&muscles.muscles);
        let driven = skin::active_vertices(&mesh.vertex_positions_m, &muscles.ties, &peaks, 0.0);
        let distance_m = distance_to_driven_m(mesh, &driven);
        let start = Instant::now();
        let whole = SkinModel::new(
            mesh,
            &anatomy.vertex_regions,
            muscles,
            &scene.materials,
            options,
            None,
        );
        let reference =
            skin::simulate_expression(&whole, expression, &peaks, mesh.triangle_count(), &settings)
                .unwrap();
        let whole_s = start.elapsed().as_secs_f64();
        let moved = peak_displacements_m(&reference, &whole.rest_positions_m);
        let peak_m = moved.iter().copied().fold(0.0, f64::max);
        let peak_bulge = reference.peak_bulge_m();
        let peak_bulge_m = peak_bulge.iter().copied().fold(0.0, f64::max);
        println!(
            "\n{}: whole face {} triangles, {:.1} s; peak displacement {:.0} µm, peak bulge {:.0} µm; {} driven vertices",
            expression.name,
            whole.triangle_rest.len(),
            whole_s,
            peak_m * 1e6,
            peak_bulge_m * 1e6,
            driven.iter().filter(|&&d| d).count()
        );
        for share in [0.1, 0.03, 0.01, 0.003] {
            println!(
                "  skin moving more than {:>4.1} % of the peak reaches {:.1} mm from the driven skin",
                share * 100.0,
                reach_m(&moved, &distance_m, share * peak_m) * 1e3
            );
        }
        println!("  region           triangles  time_s  rms_driven_um (%)  rms_region_um (%)  max_region_um (%)  bulge_err_um (%)  bulge_err_region_um (%)");
        let compare = Compare {
            mesh,
            reference: &reference,
            driven: &driven,
            peak_m,
            peak_bulge: &peak_bulge,
            peak_bulge_m,
        };
        let restricted = |active: &[bool]| {
            let start = Instant::now();
            let model = SkinModel::new(
                mesh,
                &anatomy.vertex_regions,
                muscles,
                &scene.materials,
                options,
                Some(active),
            );
            let run = skin::simulate_expression(
                &model,
                expression,
                &peaks,
                mesh.triangle_count(),
                &settings,
            )
            .unwrap();
            (
                run,
                model.triangle_rest.len(),
                start.elapsed().as_secs_f64(),
            )
        };
        for &margin_mm in &margins_mm {
            let active = skin::active_vertices(
                &mesh.vertex_positions_m,
                &muscles.ties,
                &peaks,
                margin_mm * 1e-3,
            );
            let (run, triangles, seconds) = restricted(&active);
            compare.row(
                &format!("margin {margin_mm} mm"),
                &run,
                &active,
                triangles,
                seconds,
            );
        }
        let start = Instant::now();
        let pilot = Pilot::new(face, &scene.materials, settings.strain_model, &peaks).unwrap();
        let pilot_s = start.elapsed().as_secs_f64();
        for tolerance in [0.03, 0.01, 0.003] {
            let region = ActiveRegion::from_pilot_fields(
                &mesh.vertex_positions_m,
                &mesh.triangle_vertices,
                &pilot,
                &driven,
                tolerance,
            );
            let (run, triangles, seconds) = restricted(&region.active_vertices);
            compare.row(
                &format!("tolerance {tolerance}"),
                &run,
                &region.active_vertices,
                triangles,
                seconds + pilot_s,
            );
            println!(
                "      pilot {:.1} s, peak {:.0} µm, estimated error {:.2} %",
                pilot_s,
                region.pilot_peak_m * 1e6,
                region.estimated_error * 100.0,
            );
            compare.bulge_sources(&run, &pilot, &region.active_vertices, tolerance);
        }
    }
}

/// A restricted run against the whole face.
struct Compare<'a> {
    mesh: &'a skinage::mesh::FaceMesh,
    reference: &'a ExpressionOutput,
    driven: &'a [bool],
    peak_m: f64,
    peak_bulge: &'a [f64],
    peak_bulge_m: f64,
}

impl Compare<'_> {
    fn row(
        &self,
        label: &str,
        run: &ExpressionOutput,
        active: &[bool],
        triangles: usize,
        seconds: f64,
    ) {
        let rms_driven = position_rms_m(run, self.reference, self.driven);
        let rms_region = position_rms_m(run, self.reference, active);
        let max_region = position_max_m(run, self.reference, active);
        let bulge = run.peak_bulge_m();
        let in_region: Vec<bool> = self
            .mesh
            .triangle_vertices
            .iter()
            .map(|t| t.iter().all(|v| active[v.index()]))
            .collect();
        let bulge_error = |only: Option<&[bool]>| {
            bulge
                .iter()
                .zip(self.peak_bulge)
                .enumerate()
                .filter(|(t, _)| only.is_none_or(|o| o[*t]))
                .map(|(_, (a, b))| (a - b).abs())
                .fold(0.0, f64::max)
        };
        let all = bulge_error(None);
        let inside = bulge_error(Some(&in_region));
        let pct = |x: f64, of: f64| if of > 0.0 { 100.0 * x / of } else { 0.0 };
        println!(
            "  {:<16} {:>9} {:>7.1}  {:>8.1} ({:>5.1})  {:>8.1} ({:>5.1})  {:>8.1} ({:>5.1})  {:>7.1} ({:>5.1})  {:>7.1} ({:>5.1})",
            label,
            triangles,
            seconds,
            rms_driven * 1e6,
            pct(rms_driven, self.peak_m),
            rms_region * 1e6,
            pct(rms_region, self.peak_m),
            max_region * 1e6,
            pct(max_region, self.peak_m),
            all * 1e6,
            pct(all, self.peak_bulge_m),
            inside * 1e6,
            pct(inside, self.peak_bulge_m),
        );
    }
}

impl Compare<'_> {
    /// Where `run`'s peak-bulge error against the whole face comes from.
    fn bulge_sources(
        &self,
        run: &ExpressionOutput,
        pilot: &Pilot,
        active: &[bool],
        tolerance: f64,
    ) {
        let rings = rings_from_held(self.mesh, active);
        let bulge = run.peak_bulge_m();
        let pilot_peak = pilot.bulge_m.iter().copied().fold(0.0, f64::max);
        let pct = |x: f64, of: f64| if of > 0.0 { 100.0 * x / of } else { 0.0 };
        let mut by_ring = [0.0f64; 6];
        let mut worst = (0.0, 0usize);
        for (t, corners) in self.mesh.triangle_vertices.iter().enumerate() {
            let error = (bulge[t] - self.peak_bulge[t]).abs();
            let ring = corners.iter().map(|v| rings[v.index()]).min().unwrap();
            by_ring[ring.min(5)] = by_ring[ring.min(5)].max(error);
            if error > worst.0 {
                worst = (error, t);
            }
        }
        let t = worst.1;
        let ring = self.mesh.triangle_vertices[t]
            .iter()
            .map(|v| rings[v.index()])
            .min()
            .unwrap();
        println!(
            "      worst bulge error {:.1} µm at triangle {t} (ring {ring}; 0 = a held corner): whole face {:.1} µm ({:.1} %), restricted {:.1} µm, pilot {:.1} µm ({:.2} % of the pilot's peak {:.0} µm)",
            worst.0 * 1e6,
            self.peak_bulge[t] * 1e6,
            pct(self.peak_bulge[t], self.peak_bulge_m),
            bulge[t] * 1e6,
            pilot.bulge_m[t] * 1e6,
            pct(pilot.bulge_m[t], pilot_peak),
            pilot_peak * 1e6,
        );
        println!(
            "      largest bulge error by ring from the held skin (0 = a held corner, 5 = 5 or more), % of the peak: {}",
            by_ring
                .iter()
                .map(|e| format!("{:.1}", pct(*e, self.peak_bulge_m)))
                .collect::<Vec<_>>()
                .join(" ")
        );
        // The whole face's bulges above the tolerance's share that the pilot put below it.
        let missed: Vec<usize> = (0..self.peak_bulge.len())
            .filter(|&t| {
                self.peak_bulge[t] > tolerance * self.peak_bulge_m
                    && pilot.bulge_m[t] <= tolerance * pilot_peak
            })
            .collect();
        let missed_peak = missed
            .iter()
            .map(|&t| self.peak_bulge[t])
            .fold(0.0, f64::max);
        println!(
            "      whole-face bulges over {} % the pilot put under it: {} triangles, the largest {:.1} µm ({:.1} %)",
            tolerance * 100.0,
            missed.len(),
            missed_peak * 1e6,
            pct(missed_peak, self.peak_bulge_m)
        );
    }
}

/// Per vertex, how many edges it is from a held vertex (0 for a held one; `usize::MAX` where
/// nothing is held).
fn rings_from_held(mesh: &skinage::mesh::FaceMesh, active: &[bool]) -> Vec<usize> {
    let mut rings: Vec<usize> = active
        .iter()
        .map(|&a| if a { usize::MAX } else { 0 })
        .collect();
    loop {
        let mut changed = false;
        for corners in &mesh.triangle_vertices {
            let nearest = corners.iter().map(|v| rings[v.index()]).min().unwrap();
            for v in corners {
                if nearest != usize::MAX && rings[v.index()] > nearest + 1 {
                    rings[v.index()] = nearest + 1;
                    changed = true;
                }
            }
        }
        if !changed {
            return rings;
        }
    }
}

/// Per vertex, the distance to the nearest driven vertex, m (brute force: a probe).
fn distance_to_driven_m(mesh: &skinage::mesh::FaceMesh, driven: &[bool]) -> Vec<f64> {
    let points: Vec<_> = mesh
        .vertex_positions_m
        .iter()
        .zip(driven)
        .filter(|(_, &d)| d)
        .map(|(p, _)| *p)
        .collect();
    mesh.vertex_positions_m
        .iter()
        .map(|p| {
            points
                .iter()
                .map(|d| (p - d).norm())
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

/// The farthest from the driven skin of the vertices that move more than `threshold_m`, m.
fn reach_m(moved_m: &[f64], distance_m: &[f64], threshold_m: f64) -> f64 {
    moved_m
        .iter()
        .zip(distance_m)
        .filter(|(m, _)| **m > threshold_m)
        .map(|(_, d)| *d)
        .fold(0.0, f64::max)
}

fn peak_displacements_m(run: &ExpressionOutput, rest_m: &[Vector3<f64>]) -> Vec<f64> {
    (0..rest_m.len())
        .map(|v| {
            run.frames
                .iter()
                .map(|f| (f.positions_m[v] - rest_m[v]).norm())
                .fold(0.0, f64::max)
        })
        .collect()
}

fn position_rms_m(run: &ExpressionOutput, reference: &ExpressionOutput, only: &[bool]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (a, b) in run.frames.iter().zip(&reference.frames) {
        for v in (0..only.len()).filter(|&v| only[v]) {
            sum += (a.positions_m[v] - b.positions_m[v]).norm_squared();
            n += 1;
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

fn position_max_m(run: &ExpressionOutput, reference: &ExpressionOutput, only: &[bool]) -> f64 {
    let mut worst = 0.0f64;
    for (a, b) in run.frames.iter().zip(&reference.frames) {
        for v in (0..only.len()).filter(|&v| only[v]) {
            worst = worst.max((a.positions_m[v] - b.positions_m[v]).norm());
        }
    }
    worst
}

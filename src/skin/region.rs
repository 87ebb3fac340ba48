//! The skin an expression moves, chosen from a stated tolerance (`margin_tolerance`).
//!
//! **Pilot.** One equilibrium of the whole face with every muscle at the expression's peak
//! contraction ([`super::assembled::quasi_static_step`], lumped masses, inertia dropped): what
//! each vertex's displacement is when the expression is held. An equilibrium is the cheap part
//! of an expression (one Newton solve against the tens of thousands of explicit steps of its
//! simulation), and the skin an expression moves is set by how far the membrane and its ties
//! carry the muscles' pull, which the equilibrium has whole.
//!
//! **Region.** A vertex is simulated when the pilot moves it by more than `tolerance` times the
//! pilot's largest displacement, when it is a corner of a triangle the pilot bulges by more than
//! that share of its largest bulge, or when it is tied to a contracted muscle; then one ring of
//! triangles more; then every held vertex near enough to compressed skin that holding it could
//! move that skin's bulge by more than the tolerance's share of the peak bulge (its pilot
//! displacement over its distance to a triangle, a strain, against [`held_strain_allowance`]);
//! the rest is held at rest. So the held skin is where the held expression moves it, and bulges
//! it, by at most that share of its peaks, and far enough from skin near the bulge's onset.
//! Position alone is not enough: the bulge's square-root law turns a small strain past its onset
//! into a large height, so skin that barely moves can still wrinkle, and a held boundary whose
//! skin should move by a few µm changes the compression of simulated skin millimetres inside it
//! enough to raise or flatten a bulge there. The estimate recorded is the larger of the largest pilot
//! displacement of a held vertex and the largest pilot bulge of a triangle with every corner
//! held, each relative to the pilot's peak (at most the tolerance). It is the pilot's estimate,
//! not a bound on the dynamic run: a fast expression compresses skin in passing that its
//! equilibrium stretches, which no static pilot sees; the error measured against the whole
//! face's simulation is in docs/selective.md.
//!
//! A pilot the solver cannot finish leaves the whole face simulated (nothing held, no
//! restriction error), and says so.
//!
//! The region replaces a fixed margin around the driven skin (`active_margin_mm`), which
//! follows where the muscles are tied, not how far the skin carries their pull.

use super::assembled::{quasi_static_step, AssembledSystem, NewtonSettings};
use super::kernel::BULGE_ONSET_COMPRESSION;
use super::{
    bulge_height_m, FaceTissue, MassModel, MaterialTable, ModelOptions, SkinModel, StrainModel,
};
use crate::mesh::VertexId;
use crate::record::CanonicalWriter;

/// The pilot's Newton tolerance, m (far below any tolerance share of a displacement).
pub const PILOT_NEWTON_TOLERANCE_M: f64 = 1e-9;
/// The pilot's Newton iterations before it counts as failed.
pub const PILOT_NEWTON_ITERATIONS: usize = 50;

/// How the skin an expression moves was chosen, and what holding the rest gives up.
#[derive(Debug, Clone, PartialEq)]
pub struct ActiveRegion {
    /// Per vertex, whether it is simulated.
    pub active_vertices: Vec<bool>,
    /// The share of the pilot's peak displacement below which skin is held.
    pub tolerance: f64,
    /// The pilot's largest displacement, m (0 where the pilot failed).
    pub pilot_peak_m: f64,
    /// The largest pilot displacement of a held vertex over the pilot's peak: the estimated
    /// error of holding it (0 where nothing is held).
    pub estimated_error: f64,
    /// The farthest simulated vertex from the skin the muscles pull, m: the margin a ball
    /// around the driven skin would have needed.
    pub reach_m: f64,
    /// Why the pilot failed, where it did (the whole face is then simulated).
    pub pilot_failure: Option<String>,
}

impl ActiveRegion {
    /// The region of `tolerance` on `face` for an expression with `peak_contractions`.
    pub fn from_pilot(
        face: FaceTissue<'_>,
        materials: &MaterialTable,
        strain_model: StrainModel,
        peak_contractions: &[f64],
        tolerance: f64,
    ) -> ActiveRegion {
        let positions = &face.mesh.vertex_positions_m;
        let driven = super::active_vertices(positions, &face.muscles.ties, peak_contractions, 0.0);
        let pilot = match Pilot::new(face, materials, strain_model, peak_contractions) {
            Ok(pilot) => pilot,
            Err(failure) => {
                return ActiveRegion {
                    reach_m: reach_m(positions, &driven, &vec![true; positions.len()]),
                    active_vertices: vec![true; positions.len()],
                    tolerance,
                    pilot_peak_m: 0.0,
                    estimated_error: 0.0,
                    pilot_failure: Some(failure),
                }
            }
        };
        let mut region = ActiveRegion::from_pilot_fields(
            positions,
            &face.mesh.triangle_vertices,
            &pilot,
            &driven,
            tolerance,
        );
        region.reach_m = reach_m(positions, &driven, &region.active_vertices);
        region
    }

    /// The region of `tolerance` for a `pilot` on the mesh of `positions_m` and
    /// `triangle_vertices` and the `driven` vertices (`reach_m` left 0): the skin the pilot
    /// moves or bulges by more than the tolerance's share of its peaks, one ring of triangles
    /// around it, and the held skin near enough to compressed skin to push its bulge past the
    /// tolerance ([`held_strain_allowance`]).
    pub fn from_pilot_fields(
        positions_m: &[nalgebra::Point3<f64>],
        triangle_vertices: &[[VertexId; 3]],
        pilot: &Pilot,
        driven: &[bool],
        tolerance: f64,
    ) -> ActiveRegion {
        let pilot_peak_m = pilot.displacement_m.iter().copied().fold(0.0, f64::max);
        let peak_bulge_m = pilot.bulge_m.iter().copied().fold(0.0, f64::max);
        let mut core: Vec<bool> = pilot
            .displacement_m
            .iter()
            .zip(driven)
            .map(|(&d, &pulled)| pulled || d > tolerance * pilot_peak_m)
            .collect();
        for (corners, &bulge) in triangle_vertices.iter().zip(&pilot.bulge_m) {
            if bulge > tolerance * peak_bulge_m {
                corners.iter().for_each(|v| core[v.index()] = true);
            }
        }
        // One ring more: a held vertex next to the core would pin the strain of the core's
        // outermost triangles, where the bulge's square-root law is at its most sensitive.
        let mut active_vertices = core.clone();
        for corners in triangle_vertices {
            if corners.iter().any(|v| core[v.index()]) {
                corners
                    .iter()
                    .for_each(|v| active_vertices[v.index()] = true);
            }
        }
        guard_compressed_skin(
            positions_m,
            triangle_vertices,
            pilot,
            tolerance * peak_bulge_m,
            &mut active_vertices,
        );
        let share = |value: f64, peak: f64| if peak > 0.0 { value / peak } else { 0.0 };
        let held_peak_m = pilot
            .displacement_m
            .iter()
            .zip(&active_vertices)
            .filter(|(_, &active)| !active)
            .map(|(&d, _)| d)
            .fold(0.0, f64::max);
        // A triangle with a held corner is simulated, but its bulge is only as good as the
        // held corner's position; one with every corner held reads 0.
        let held_bulge_m = triangle_vertices
            .iter()
            .zip(&pilot.bulge_m)
            .filter(|(corners, _)| corners.iter().all(|v| !active_vertices[v.index()]))
            .map(|(_, &b)| b)
            .fold(0.0, f64::max);
        ActiveRegion {
            active_vertices,
            tolerance,
            pilot_peak_m,
            estimated_error: share(held_peak_m, pilot_peak_m)
                .max(share(held_bulge_m, peak_bulge_m)),
            reach_m: 0.0,
            pilot_failure: None,
        }
    }

    /// What the record says of it.
    pub fn note(&self, triangles_simulated: usize, triangles: usize) -> String {
        let simulated = format!(
            "{triangles_simulated} of {triangles} triangles simulated ({:.1} %)",
            100.0 * triangles_simulated as f64 / triangles.max(1) as f64
        );
        match &self.pilot_failure {
            Some(failure) => format!(
                "region: the pilot failed ({failure}), so the whole face is simulated; {simulated}"
            ),
            None => format!(
                "region: skin the held expression moves or bulges by more than {} of its peaks (a pilot equilibrium: {:.0} µm displacement), a ring around it and the skin near enough to compressed skin to move its bulge by that share are simulated, the rest held at rest; {simulated}, reaching {:.1} mm from the skin the muscles pull; estimated error of the held skin {:.2} % of the peaks (the largest pilot displacement or bulge held)",
                percent(self.tolerance),
                self.pilot_peak_m * 1e6,
                self.reach_m * 1e3,
                self.estimated_error * 100.0
            ),
        }
    }
}

fn percent(share: f64) -> String {
    format!("{} %", share * 100.0)
}

/// The rule's canonical bytes, for a stage key.
pub fn encode_tolerance_into(tolerance: Option<f64>, w: &mut CanonicalWriter) {
    if let Some(tolerance) = tolerance {
        w.str("margin_tolerance").f64(tolerance);
    }
}

/// How far the stretch across a triangle may move before its bulge (§3.3.1, of band size
/// `band_m`, at `stretch_across` in the pilot) changes by more than `bulge_error_m`: the bulge is
/// 0 above the onset and rises as a square root below it, so a triangle near the onset allows
/// almost nothing (a bulge error of 1 % of a 600 µm peak on a 2 mm band is a strain of 2e-5).
pub fn held_strain_allowance(band_m: f64, stretch_across: f64, bulge_error_m: f64) -> f64 {
    let onset = 1.0 - BULGE_ONSET_COMPRESSION;
    let half = 0.5 * band_m;
    // The stretch at which the bulge is `height_m`: λ = √(onset² − (2h/b)²).
    let stretch_at = |height_m: f64| {
        let h = (height_m / half).min(onset);
        (onset * onset - h * h).max(0.0).sqrt()
    };
    let bulge_m = bulge_height_m(band_m, stretch_across);
    let compressed = (stretch_across - stretch_at(bulge_m + bulge_error_m)).max(0.0);
    // Tension lowers a bulge, at most to 0: within the error where the bulge is.
    let stretched = if bulge_m > bulge_error_m {
        (stretch_at(bulge_m - bulge_error_m) - stretch_across).max(0.0)
    } else {
        f64::INFINITY
    };
    compressed.min(stretched)
}

/// Makes active every held vertex whose pilot displacement, spread over its distance to a
/// triangle, is a strain above that triangle's [`held_strain_allowance`] for `bulge_error_m`.
/// Holding a vertex at rest moves the simulated skin's strain near it by about its displacement
/// over the distance; where that strain is near the bulge's onset, the square-root law turns it
/// into a bulge the whole face does not have (the canonical face's smile at 1 %: 25 µm, 3.9 %
/// of its peak, two rings inside the region, where neither the whole face nor the pilot bulges).
fn guard_compressed_skin(
    positions_m: &[nalgebra::Point3<f64>],
    triangle_vertices: &[[VertexId; 3]],
    pilot: &Pilot,
    bulge_error_m: f64,
    active_vertices: &mut [bool],
) {
    use rayon::prelude::*;
    let strained: Vec<(nalgebra::Point3<f64>, f64)> = triangle_vertices
        .iter()
        .zip(pilot.stretch_across.iter().zip(&pilot.band_m))
        .filter(|(_, (_, &band_m))| band_m > 0.0)
        .map(|(corners, (&stretch, &band_m))| {
            let [a, b, c] = corners.map(|v| positions_m[v.index()].coords);
            (
                nalgebra::Point3::from((a + b + c) / 3.0),
                held_strain_allowance(band_m, stretch, bulge_error_m),
            )
        })
        .collect();
    let guarded: Vec<bool> = positions_m
        .par_iter()
        .zip(&pilot.displacement_m)
        .zip(&*active_vertices)
        .map(|((p, &moved_m), &active)| {
            active
                || strained
                    .iter()
                    .any(|(centre, allowance)| moved_m > allowance * (p - centre).norm())
        })
        .collect();
    active_vertices.copy_from_slice(&guarded);
}

/// The whole face held at the expression's peak: per vertex its displacement, m, and per face
/// triangle its expressive bulge (§3.3.1), m, the stretch across its wrinkle direction and its
/// band size, m (1 and 0 for a triangle the skin model leaves out).
#[derive(Debug, Clone, PartialEq)]
pub struct Pilot {
    pub displacement_m: Vec<f64>,
    pub bulge_m: Vec<f64>,
    pub stretch_across: Vec<f64>,
    pub band_m: Vec<f64>,
}

impl Pilot {
    pub fn new(
        face: FaceTissue<'_>,
        materials: &MaterialTable,
        strain_model: StrainModel,
        peak_contractions: &[f64],
    ) -> Result<Pilot, String> {
        let whole = SkinModel::new(
            face.mesh,
            face.vertex_regions,
            face.muscles,
            materials,
            ModelOptions {
                strain_model,
                mass_model: MassModel::Lumped,
                min_step_s: 0.0,
            },
            None,
        );
        let mut system = AssembledSystem::new(&whole).map_err(|e| e.to_string())?;
        let mut state = whole.rest_state();
        let mut scratch = whole.scratch();
        quasi_static_step(
            &whole,
            &mut system,
            &mut state,
            &mut scratch,
            peak_contractions,
            &NewtonSettings {
                max_iterations: PILOT_NEWTON_ITERATIONS,
                tolerance_m: PILOT_NEWTON_TOLERANCE_M,
            },
        )
        .map_err(|e| e.to_string())?;
        let displacement_m: Vec<f64> = state
            .positions_m
            .iter()
            .zip(&whole.rest_positions_m)
            .map(|(p, r)| (p - r).norm())
            .collect();
        let mut bulge_m = vec![0.0; face.mesh.triangle_count()];
        let mut stretch_across = vec![1.0; face.mesh.triangle_count()];
        let mut band_m = vec![0.0; face.mesh.triangle_count()];
        for (slot, &stretch) in scratch.stretch_across.iter().enumerate() {
            let t = whole.triangle_ids[slot].index();
            bulge_m[t] = bulge_height_m(whole.triangle_band_m[slot], stretch);
            stretch_across[t] = stretch;
            band_m[t] = whole.triangle_band_m[slot];
        }
        let fields = [&displacement_m, &bulge_m, &stretch_across];
        if fields.iter().all(|f| f.iter().all(|d| d.is_finite())) {
            Ok(Pilot {
                displacement_m,
                bulge_m,
                stretch_across,
                band_m,
            })
        } else {
            Err("the equilibrium is not finite".to_owned())
        }
    }
}

/// The farthest `active` vertex from a `driven` one, m (0 where none is driven).
fn reach_m(positions_m: &[nalgebra::Point3<f64>], driven: &[bool], active: &[bool]) -> f64 {
    let pulled: Vec<_> = positions_m
        .iter()
        .zip(driven)
        .filter(|(_, &d)| d)
        .map(|(p, _)| *p)
        .collect();
    if pulled.is_empty() {
        return 0.0;
    }
    positions_m
        .iter()
        .zip(active)
        .filter(|(_, &a)| a)
        .map(|(p, _)| {
            pulled
                .iter()
                .map(|d| (p - d).norm_squared())
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .fold(0.0, f64::max)
}

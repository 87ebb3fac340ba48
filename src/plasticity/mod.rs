//! Stage `plasticity`: permanent wrinkles from a life of expressions (§3.3.2), on skin that
//! changes with age.
//!
//! Inputs: the face, its vertex regions, the muscles stage, the material table (the skin at the
//! trends' reference age), the [`AgingTrends`], a [`LifeSchedule`] and the simulation settings.
//! Output (`skinage.plasticity.v2`): at the start age and every target age, the permanent
//! wrinkle depth d_p of every face triangle (m) and the same depth as a continuous per-vertex
//! field (area-weighted, linear over each triangle: [`crate::geometry::fields`]); per vertex
//! the wrinkle line direction and the life's bulge-weighted compression across and along it
//! ([`fields`]); and the wrinkle lines synthesised from those fields ([`lines`]: per line its
//! samples' rest position, UV, triangle, depth and half-width, m). Per age band: the skin age,
//! the plasticity degree a (1/s) and each expression's repetitions and peak plastic load. The
//! per-age records (`skinage.permanent_wrinkles.v2`) carry the same per-age fields.
//!
//! **The sum.** d_p = a·Σᵢ dᵢ·tᵢ over every step of every expression of a life. A life holds
//! about 10⁶ smiles, so the sum is not formed by simulating each: the life is cut into age bands
//! (every `band_years`, and at each target age); on each band's skin (the trends at the band's
//! middle age) each expression of the repertoire is simulated once, from rest, and its plastic
//! load L = Σ over the cycle's steps of d·Δt is multiplied by the band's repetitions
//! (per day × days) and the band's a. Under fixed skin every repetition starts from rest and
//! repeats the same steps, so this is the brute-force sum reordered (tested against it).
//!
//! **Long holds.** A repertoire hold longer than `simulated_hold_s` is simulated for
//! `simulated_hold_s` (by then the skin has stopped moving: many damping times τ) and the rest
//! of the hold adds (hold − simulated)·d_hold, d_hold the bulge at the simulated hold's end —
//! the remainder of the sum for skin at rest under a held contraction (the skin still creeps a
//! little on its soft springs: within 1 % after 0.3 s, `tests/aging.rs`).
//!
//! **Why the sum is cheap enough.** Aging runs the explicit step with a high selective mass
//! scaling floor (`min_step_us`, 250 µs by default): the skin is driven over 0.3 s onsets and
//! damped in τ ≈ 30 ms, so the added inertia moves the stiff elements' periods from microseconds
//! to below a millisecond — still far faster than the loading — and leaves the quasi-static
//! bulges unchanged (`scripts/check-mass-scaling.sh`: the smile at refinement 2 peaks at 404 µm
//! with and without, in 6,477 steps instead of 523,835).

pub mod calibrate;
pub mod factors;
pub mod fields;
pub mod line_forms;
pub mod lines;
pub mod trends;

pub use factors::{IndividualFactors, Sex, Smoking, SunExposure};
pub use fields::LineDirections;
pub use lines::{LineSample, LineSettings, WrinkleLine};
pub use trends::{AgeKnot, AgingTrends, TrendsError};

use crate::anatomy::{AnatomyOutput, Region};
use crate::mesh::FaceMesh;
use crate::muscles::{MuscleError, MusclesOutput, Tie, TissueLayers};
use crate::record::{CanonicalEncode, CanonicalWriter};
use crate::skin::{
    self, Expression, ExpressionSetup, FaceTissue, MaterialTable, SimulationSettings, SkinError,
};
use nalgebra::Matrix3;
use rayon::prelude::*;

/// Days in a year (Julian), for daily repetitions over years.
pub const DAYS_PER_YEAR: f64 = 365.25;

/// One expression of the daily repertoire.
#[derive(Debug, Clone, PartialEq)]
pub struct DailyExpression {
    pub expression: Expression,
    /// Times a day.
    pub per_day: f64,
    /// How long each is held, s (replaces the library's hold).
    pub hold_s: f64,
}

/// A life: when it starts, the ages to report, and what the face does every day.
#[derive(Debug, Clone, PartialEq)]
pub struct LifeSchedule {
    /// Years; the permanent wrinkles are zero here.
    pub start_age_years: f64,
    /// Strictly increasing, above the start age, years.
    pub target_ages_years: Vec<f64>,
    /// The skin is re-evaluated at least this often, years.
    pub band_years: f64,
    pub repertoire: Vec<DailyExpression>,
    /// Holds longer than this are simulated this long and extended at rest, s.
    pub simulated_hold_s: f64,
    /// Whose life: sex, sun, smoking (see [`factors`]; `Default` is neutral).
    pub factors: IndividualFactors,
}

/// A stretch of life on one skin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgeBand {
    pub from_years: f64,
    pub to_years: f64,
    /// The age whose skin the band simulates (its middle), years.
    pub skin_age_years: f64,
}

impl AgeBand {
    pub fn days(&self) -> f64 {
        (self.to_years - self.from_years) * DAYS_PER_YEAR
    }
}

/// The bands from the start age to the last target: cut every `band_years` and at every target.
pub fn age_bands(schedule: &LifeSchedule) -> Vec<AgeBand> {
    let end = schedule
        .target_ages_years
        .last()
        .copied()
        .unwrap_or(schedule.start_age_years);
    let mut cuts = vec![schedule.start_age_years];
    let mut k = 1.0;
    loop {
        let age = schedule.start_age_years + k * schedule.band_years;
        if age >= end - 1e-9 {
            break;
        }
        cuts.push(age);
        k += 1.0;
    }
    cuts.extend(schedule.target_ages_years.iter().copied());
    cuts.sort_by(f64::total_cmp);
    cuts.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    cuts.windows(2)
        .map(|w| AgeBand {
            from_years: w[0],
            to_years: w[1],
            skin_age_years: 0.5 * (w[0] + w[1]),
        })
        .collect()
}

/// One expression's plastic load over one performance of `lived_hold_s`, per face triangle,
/// m·s: the simulated Σ d·Δt, plus the held bulge over the part of the hold not simulated.
pub fn cycle_load_m_s(
    simulated: &skin::ExpressionOutput,
    simulated_hold_s: f64,
    lived_hold_s: f64,
) -> Vec<f64> {
    let extra_s = (lived_hold_s - simulated_hold_s).max(0.0);
    simulated
        .bulge_integral_m_s
        .iter()
        .zip(&simulated.hold_end_bulge_m)
        .map(|(load, held)| load + extra_s * held)
        .collect()
}

/// One band's simulations: per repertoire entry, the load of one performance per triangle.
#[derive(Debug, Clone, PartialEq)]
pub struct BandLoads {
    pub band: AgeBand,
    pub plasticity_per_s: f64,
    /// Per repertoire entry, per face triangle, m·s.
    pub cycle_loads_m_s: Vec<Vec<f64>>,
    /// Per repertoire entry, the explicit steps its cycle took.
    pub steps: Vec<u64>,
    /// Per repertoire entry, per face triangle, the bulge-weighted compression tensor of one
    /// performance, m·s ([`fields::cycle_compression_m_s`]).
    pub cycle_compression_m_s: Vec<Vec<Matrix3<f64>>>,
}

/// The permanent wrinkles at one age.
#[derive(Debug, Clone, PartialEq)]
pub struct AgeDepth {
    pub age_years: f64,
    /// Per face triangle, m.
    pub depth_m: Vec<f64>,
    /// Per vertex: the depth as a continuous field (area-weighted mean of the triangles
    /// around it, linear over each triangle), m.
    pub depth_vertex_m: Vec<f64>,
    /// Per vertex: the wrinkle line direction and the life's compression ([`fields`]).
    pub directions: LineDirections,
    /// The wrinkle lines synthesised from those fields ([`lines`]).
    pub lines: Vec<WrinkleLine>,
}

/// d_p per triangle at the start age (zero) and at every target age: Σ over the bands up to it
/// of a · Σ over the repertoire of (per day · days) · load, summed in band then repertoire
/// order.
pub fn accumulate(
    schedule: &LifeSchedule,
    bands: &[BandLoads],
    triangles: usize,
) -> Vec<(f64, Vec<f64>)> {
    let mut depth = vec![0.0; triangles];
    let mut next = 0;
    let mut ages = vec![(schedule.start_age_years, depth.clone())];
    for target in &schedule.target_ages_years {
        while next < bands.len() && bands[next].band.to_years <= target + 1e-9 {
            let b = &bands[next];
            for (entry, loads) in schedule.repertoire.iter().zip(&b.cycle_loads_m_s) {
                let repetitions = entry.per_day * b.band.days();
                for (d, load) in depth.iter_mut().zip(loads) {
                    *d += b.plasticity_per_s * repetitions * load;
                }
            }
            next += 1;
        }
        ages.push((*target, depth.clone()));
    }
    ages
}

/// A life's permanent wrinkles.
#[derive(Debug, Clone, PartialEq)]
pub struct PlasticityOutput {
    pub start_age_years: f64,
    pub bands: Vec<BandSummary>,
    pub ages: Vec<AgeDepth>,
}

/// What the record keeps of a band.
#[derive(Debug, Clone, PartialEq)]
pub struct BandSummary {
    pub band: AgeBand,
    pub plasticity_per_s: f64,
    /// Per repertoire entry: name, repetitions over the band, steps of its cycle, and its
    /// largest per-triangle load of one performance (m·s).
    pub entries: Vec<(String, f64, u64, f64)>,
}

/// What the face and its muscles give every simulation of a life.
pub struct LifeInputs<'a> {
    pub mesh: &'a FaceMesh,
    pub vertex_regions: &'a [Region],
    /// The muscles stage on the scene's (young) skin: what the band muscles are checked against.
    pub muscles: &'a MusclesOutput,
    /// The anatomy the muscles were built from: each band rebuilds them on its aged layers.
    pub anatomy: &'a AnatomyOutput,
    pub materials: &'a MaterialTable,
    pub trends: &'a AgingTrends,
    pub schedule: &'a LifeSchedule,
    pub settings: &'a SimulationSettings,
}

/// Why a life could not be simulated.
#[derive(Debug, thiserror::Error)]
pub enum LifeError {
    #[error(transparent)]
    Skin(#[from] SkinError),
    #[error("the muscles rebuilt on the skin of age {age_years} years: {source}")]
    Muscles { age_years: f64, source: MuscleError },
}

/// The muscles under a band's skin: the patches lowered by that skin's dermis + hypodermis and
/// the young face's ties re-measured to them, so the thinning trends move the muscles and the
/// ties' rest lengths.
///
/// Which muscle (and which point of it) a vertex is tied to is the young face's, kept at every
/// age: thinner fat does not move skin off the muscle beneath it. Re-choosing the ties on the
/// aged layers (the muscles stage's reach scales with the layer depth) let a few vertices at a
/// muscle's edge switch between a muscle and a fixed anchor as the depth changed, which moved
/// the permanent depth there by a large fraction for a 10 % change of the hypodermis; kept, a
/// tie's rest length changes by the change of the layers above the muscle. The fibre directions
/// are the young ones too (a patch lowered along the normals keeps its directions to first
/// order).
pub fn band_muscles(
    inputs: &LifeInputs<'_>,
    skin: &MaterialTable,
    age_years: f64,
) -> Result<MusclesOutput, LifeError> {
    let layers = TissueLayers::from_materials(skin);
    let aged = crate::muscles::build_muscles(inputs.anatomy, inputs.mesh, &layers)
        .map_err(|source| LifeError::Muscles { age_years, source })?;
    Ok(young_ties_on_aged_muscles(inputs, &layers, aged))
}

/// The young ties (their muscle and point) with rest lengths and anchors measured on `aged`'s
/// patches and the aged layers.
fn young_ties_on_aged_muscles(
    inputs: &LifeInputs<'_>,
    layers: &TissueLayers,
    aged: MusclesOutput,
) -> MusclesOutput {
    let normals = inputs.mesh.vertex_normals();
    let ties = inputs
        .muscles
        .ties
        .iter()
        .enumerate()
        .map(|(vertex, tie)| {
            let region = inputs.vertex_regions[vertex];
            let n = normals[vertex];
            let underside = inputs.mesh.vertex_positions_m[vertex] - n * layers.dermis_m(region);
            match *tie {
                Tie::Muscle { muscle, u, v, .. } => Tie::Muscle {
                    muscle,
                    u,
                    v,
                    rest_length_m: (aged.muscles[muscle.index()].patch.point(u, v) - underside)
                        .norm(),
                },
                Tie::Anchor { .. } => {
                    let hypodermis = layers.hypodermis_m(region);
                    Tie::Anchor {
                        anchor_m: underside - n * hypodermis,
                        rest_length_m: hypodermis,
                    }
                }
            }
        })
        .collect();
    MusclesOutput {
        muscles: aged.muscles,
        ties,
        vertex_dermis_m: aged.vertex_dermis_m,
        vertex_directions: inputs.muscles.vertex_directions.clone(),
        triangle_directions: inputs.muscles.triangle_directions.clone(),
    }
}

/// Each band's skin (its material table at the band's skin age) and its mean plasticity
/// rate a over the band, 1/s.
pub fn band_skins(inputs: &LifeInputs<'_>, bands: &[AgeBand]) -> Vec<(MaterialTable, f64)> {
    let young = inputs.schedule.factors.materials(inputs.materials);
    let trends = inputs.schedule.factors.trends(inputs.trends);
    bands
        .iter()
        .map(|b| {
            let (table, _) = trends.skin_at(&young, b.skin_age_years);
            let a = trends.mean_plasticity_per_s(b.from_years, b.to_years);
            (table, a)
        })
        .collect()
}

/// The repertoire's expressions as a band simulates them: each hold cut to
/// `simulated_hold_s` (the rest of the hold is added at rest, [`cycle_load_m_s`]).
pub fn simulated_repertoire(schedule: &LifeSchedule) -> Vec<Expression> {
    schedule
        .repertoire
        .iter()
        .map(|entry| {
            let mut expression = entry.expression.clone();
            expression.hold_s = entry.hold_s.min(schedule.simulated_hold_s);
            expression
        })
        .collect()
}

/// Simulates one cycle of every repertoire expression on every band's skin and muscles (in
/// parallel; each simulation is deterministic, and they are gathered in band then repertoire
/// order). A band's a is the trends' mean a over the band (exact for knots that are linear in
/// age), so that the depth is a·load integrated over the life, the form the calibration fits.
pub fn simulate_bands(inputs: &LifeInputs<'_>) -> Result<Vec<BandLoads>, LifeError> {
    let schedule = inputs.schedule;
    let bands = age_bands(schedule);
    let skins = band_skins(inputs, &bands);
    let muscles: Vec<MusclesOutput> = bands
        .par_iter()
        .zip(&skins)
        .map(|(b, (table, _))| band_muscles(inputs, table, b.skin_age_years))
        .collect::<Result<_, _>>()?;
    let expressions = simulated_repertoire(schedule);
    let jobs: Vec<(usize, usize)> = (0..bands.len())
        .flat_map(|b| (0..expressions.len()).map(move |e| (b, e)))
        .collect();
    type CycleResult = (Vec<f64>, u64, Vec<Matrix3<f64>>);
    let results: Vec<Result<CycleResult, SkinError>> = jobs
        .par_iter()
        .map(|&(b, e)| {
            let expression = &expressions[e];
            let _shown_as = crate::progress::label(|| {
                let band = &bands[b];
                format!(
                    "life {}-{}: {}",
                    band.from_years, band.to_years, expression.name
                )
            });
            let face = FaceTissue {
                mesh: inputs.mesh,
                vertex_regions: inputs.vertex_regions,
                muscles: &muscles[b],
            };
            let setup = ExpressionSetup::new(face, expression, inputs.settings, &skins[b].0);
            let model = setup.model(&skins[b].0, inputs.settings);
            let output = setup.simulate(&model, expression, inputs.settings)?;
            let lived_hold_s = schedule.repertoire[e].hold_s;
            let load = cycle_load_m_s(&output, expression.hold_s, lived_hold_s);
            let compression = fields::cycle_compression_m_s(inputs.mesh, &output, lived_hold_s);
            Ok((load, output.steps, compression))
        })
        .collect();
    let mut results = results.into_iter();
    let mut out = Vec::with_capacity(bands.len());
    for (band, (_, plasticity_per_s)) in bands.into_iter().zip(skins) {
        let mut cycle_loads_m_s = Vec::new();
        let mut steps = Vec::new();
        let mut cycle_compression_m_s = Vec::new();
        for _ in &expressions {
            let (load, s, compression) = results.next().expect("one result per job")?;
            cycle_loads_m_s.push(load);
            steps.push(s);
            cycle_compression_m_s.push(compression);
        }
        out.push(BandLoads {
            band,
            plasticity_per_s,
            cycle_loads_m_s,
            steps,
            cycle_compression_m_s,
        });
    }
    Ok(out)
}

/// The stage: band simulations, the sums, and each age's fields and lines.
pub fn simulate_life(inputs: &LifeInputs<'_>) -> Result<PlasticityOutput, LifeError> {
    let bands = simulate_bands(inputs)?;
    let mesh = inputs.mesh;
    let depths = accumulate(inputs.schedule, &bands, mesh.triangle_count());
    let cycles: Vec<Vec<Vec<Matrix3<f64>>>> = bands
        .iter()
        .map(|b| b.cycle_compression_m_s.clone())
        .collect();
    let compression =
        fields::accumulate_compression(inputs.schedule, &bands, &cycles, mesh.triangle_count());
    let band_m: Vec<f64> = crate::skin::model::triangle_regions(mesh, inputs.vertex_regions)
        .into_iter()
        .map(|region| inputs.materials.get(region).band_size_m)
        .collect();
    let rest: Vec<nalgebra::Vector3<f64>> =
        mesh.vertex_positions_m.iter().map(|p| p.coords).collect();
    let triangle_indices = mesh.triangle_indices();
    let ages = depths
        .into_par_iter()
        .zip(compression)
        .map(|((age_years, depth_m), tensors)| {
            let depth_vertex_m =
                crate::geometry::fields::vertex_field(&rest, &triangle_indices, &depth_m);
            let directions = fields::line_directions(mesh, &tensors);
            let lines = lines::synthesise_lines(
                mesh,
                &depth_vertex_m,
                &directions,
                &band_m,
                &LineSettings::default(),
            );
            AgeDepth {
                age_years,
                depth_m,
                depth_vertex_m,
                directions,
                lines,
            }
        })
        .collect();
    let summaries = bands
        .iter()
        .map(|b| BandSummary {
            band: b.band,
            plasticity_per_s: b.plasticity_per_s,
            entries: inputs
                .schedule
                .repertoire
                .iter()
                .zip(&b.cycle_loads_m_s)
                .zip(&b.steps)
                .map(|((entry, loads), &steps)| {
                    (
                        entry.expression.name.clone(),
                        entry.per_day * b.band.days(),
                        steps,
                        loads.iter().copied().fold(0.0, f64::max),
                    )
                })
                .collect(),
        })
        .collect();
    Ok(PlasticityOutput {
        start_age_years: inputs.schedule.start_age_years,
        bands: summaries,
        ages,
    })
}

/// The format tag of one age's permanent wrinkles (the per-age records).
pub const AGE_DEPTH_FORMAT: &str = "skinage.permanent_wrinkles.v2";

impl CanonicalEncode for AgeDepth {
    fn canonical_bytes(&self) -> Vec<u8> {
        let mut w = CanonicalWriter::new(AGE_DEPTH_FORMAT);
        w.f64(self.age_years);
        self.encode_fields_into(&mut w);
        w.finish()
    }
}

impl AgeDepth {
    /// Per triangle depth; per vertex depth, line direction and compressions; the lines.
    fn encode_fields_into(&self, w: &mut CanonicalWriter) {
        w.len(self.depth_m.len());
        for d in &self.depth_m {
            w.f64(*d);
        }
        let directions = &self.directions;
        w.len(self.depth_vertex_m.len());
        for v in 0..self.depth_vertex_m.len() {
            let l = directions.line_direction[v];
            w.f64(self.depth_vertex_m[v]).f64(l.x).f64(l.y).f64(l.z);
            w.f64(directions.compression_across[v])
                .f64(directions.compression_along[v]);
        }
        lines::encode_lines_into(&self.lines, w);
    }
}

impl AgeDepth {
    /// Decodes canonical bytes from an untrusted source (counts checked before allocating).
    pub fn from_canonical(bytes: &[u8]) -> Result<AgeDepth, crate::record::DecodeError> {
        let mut r = crate::record::CanonicalReader::new(bytes, AGE_DEPTH_FORMAT)?;
        let age_years = r.f64()?;
        let age = AgeDepth::decode_fields(&mut r, age_years)?;
        r.finish()?;
        Ok(age)
    }

    /// The fields [`AgeDepth::encode_fields_into`] writes.
    fn decode_fields(
        r: &mut crate::record::CanonicalReader<'_>,
        age_years: f64,
    ) -> Result<AgeDepth, crate::record::DecodeError> {
        let n = r.count(8)?;
        let mut depth_m = Vec::with_capacity(n);
        for _ in 0..n {
            depth_m.push(r.f64()?);
        }
        let n = r.count(48)?;
        let mut depth_vertex_m = Vec::with_capacity(n);
        let mut directions = LineDirections {
            line_direction: Vec::with_capacity(n),
            compression_across: Vec::with_capacity(n),
            compression_along: Vec::with_capacity(n),
        };
        for _ in 0..n {
            depth_vertex_m.push(r.f64()?);
            directions
                .line_direction
                .push(nalgebra::Vector3::new(r.f64()?, r.f64()?, r.f64()?));
            directions.compression_across.push(r.f64()?);
            directions.compression_along.push(r.f64()?);
        }
        let lines = lines::decode_lines(r)?;
        Ok(AgeDepth {
            age_years,
            depth_m,
            depth_vertex_m,
            directions,
            lines,
        })
    }

    /// The record instance of this age: `age70` (`age72.5` for a fractional age).
    pub fn instance_name(&self) -> String {
        format!("age{}", self.age_years)
    }
}

/// The format tag of the plasticity stage's canonical bytes.
pub const PLASTICITY_FORMAT: &str = "skinage.plasticity.v2";

impl CanonicalEncode for PlasticityOutput {
    fn canonical_bytes(&self) -> Vec<u8> {
        let mut w = CanonicalWriter::new(PLASTICITY_FORMAT);
        w.f64(self.start_age_years);
        w.len(self.bands.len());
        for b in &self.bands {
            w.f64(b.band.from_years)
                .f64(b.band.to_years)
                .f64(b.band.skin_age_years)
                .f64(b.plasticity_per_s);
            w.len(b.entries.len());
            for (name, repetitions, steps, peak) in &b.entries {
                w.str(name).f64(*repetitions).u64(*steps).f64(*peak);
            }
        }
        w.len(self.ages.len());
        for age in &self.ages {
            w.f64(age.age_years);
            age.encode_fields_into(&mut w);
        }
        w.finish()
    }
}

impl PlasticityOutput {
    /// Decodes canonical bytes from an untrusted source (a cache entry, an earlier run).
    pub fn from_canonical(bytes: &[u8]) -> Result<PlasticityOutput, crate::record::DecodeError> {
        let mut r = crate::record::CanonicalReader::new(bytes, PLASTICITY_FORMAT)?;
        let start_age_years = r.f64()?;
        let n = r.count(40)?;
        let mut bands = Vec::with_capacity(n);
        for _ in 0..n {
            let band = AgeBand {
                from_years: r.f64()?,
                to_years: r.f64()?,
                skin_age_years: r.f64()?,
            };
            let plasticity_per_s = r.f64()?;
            let m = r.count(32)?;
            let mut entries = Vec::with_capacity(m);
            for _ in 0..m {
                let len = r.count(1)?;
                let name = r.utf8(len)?;
                entries.push((name, r.f64()?, r.u64()?, r.f64()?));
            }
            bands.push(BandSummary {
                band,
                plasticity_per_s,
                entries,
            });
        }
        let n = r.count(32)?;
        let mut ages = Vec::with_capacity(n);
        for _ in 0..n {
            let age_years = r.f64()?;
            ages.push(AgeDepth::decode_fields(&mut r, age_years)?);
        }
        r.finish()?;
        Ok(PlasticityOutput {
            start_age_years,
            bands,
            ages,
        })
    }
}

impl LifeSchedule {
    /// The ages the life reports, years: its start, then its target ages.
    pub fn reported_ages_years(&self) -> Vec<f64> {
        std::iter::once(self.start_age_years)
            .chain(self.target_ages_years.iter().copied())
            .collect()
    }

    pub fn encode_into(&self, w: &mut CanonicalWriter) {
        w.f64(self.start_age_years);
        w.len(self.target_ages_years.len());
        for a in &self.target_ages_years {
            w.f64(*a);
        }
        w.f64(self.band_years).f64(self.simulated_hold_s);
        self.factors.encode_into(w);
        w.len(self.repertoire.len());
        for entry in &self.repertoire {
            let e = &entry.expression;
            w.str(&e.name).f64(entry.per_day).f64(entry.hold_s);
            e.encode_timeline_into(w);
        }
    }
}

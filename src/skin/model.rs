//! Global assembly and time stepping: the kernel on every triangle, gathered on vertices, and
//! the per-vertex motion of §3.2.
//!
//! Prepared once at rest ([`SkinModel::new`]): flat arrays of triangle rest data, a vertex →
//! (triangle, corner) incidence list in a fixed order, vertex masses, spring targets. A step
//! ([`SkinModel::step`]) fills per-triangle force slots in parallel, then each vertex sums its
//! slots in that fixed order — the result does not depend on the thread count — and moves. No
//! allocation happens per step.
//!
//! **Layout for speed, bits unchanged.** Slots hold the rosette triangles first, then the
//! principal ones, each in mesh order; the incidence keeps mesh order, so every per-vertex sum
//! adds the same terms in the same order as a mesh-ordered loop would. The rosette and the
//! principal triangles are each evaluated [`LANES`] at a time from a column store of their own
//! ([`super::lanes`]), and the vertices likewise ([`super::advance`]), by the widest
//! instruction set the processor has; each lane does the scalar kernel's operations, so the
//! results are the scalar reference's bits ([`InstructionSet::Scalar`], which
//! [`SkinModel::set_instruction_set`] selects; the tests compare every set against it).
//!
//! **Motion.** a = a_int + a_ext + a_visco. With [`MassModel::Paper`] (§3.2 as printed, with the
//! constants its units need): a_int = F_int / (ρ·h·w·L_j), L_j the summed rest length of the
//! edges at vertex j and w = (√3/12)·(mean edge length at j), the strip width for which an
//! equilateral mesh gives the lumped mass; a_ext = F_ext / (ρ·h·A_j). With [`MassModel::Lumped`]
//! one mass ρ·h·A_j divides every force. a_visco = −v/τ is integrated exactly
//! (v ← v·e^(−Δt/τ)), so damping sets no step limit. Integrator: semi-implicit (symplectic)
//! Euler, v += Δt·a, x += Δt·v.
//!
//! **Connective springs** (F_ext): vertex j hangs from its tie point p_j (a muscle's patch point,
//! or a fixed anchor) at its rest offset o_j = x_j(rest) − p_j(rest), whose length is the tie's
//! rest length (the hypodermis, plus the dermis it hangs from). The spring pulls x_j toward
//! p_j + o_j with stiffness k_c·A_j along the tie (the length spring of the paper) and k_c·A_j/3
//! across it (the hypodermis resists shear with G = E/3, incompressible). (A length-only spring lets a vertex swing freely on a
//! sphere about its anchor: in a released brow raise the forehead's edge vertices swung 6 mm and
//! stayed there.) A muscle tie's point moves with its muscle's contraction c:
//! p = A + (1 − c)·(B − A), A the attachment (the patch's v = 0 edge below the tie, or a
//! sphincter's centre) and B the tie point at rest — the exact image of S(u*, v*) under the
//! contraction map, precomputed so a step evaluates no spline. Zero force at rest.
//!
//! **Time step** (explicit): Δt ≤ ½·min over triangles of (smallest altitude)/√(E_eff/ρ), E_eff
//! the stiffest tangent modulus in effect (E1, or E2 once a triangle is past its knee — checked
//! after every step), scaled by √(min m_int/m_lumped) for the paper's masses, and ≤ ½·2/ω for
//! the stiffest spring.

use super::advance::{advance_blocks, CornerRows, VertexInputs};
use super::halves::Halves;
use super::kernel::{respond, StrainMode, TriangleResponse, TriangleRest};
pub use super::lanes::StepSummary;
use super::lanes::{
    evaluate_blocks, force_index, BlockKernel, InstructionSet, PrincipalBlocks, RosetteBlocks,
    TriangleBlocks, BLOCK_VALUES, LANES,
};
use super::material::MaterialTable;
use crate::anatomy::Region;
use crate::mesh::{FaceMesh, TriangleId};
use crate::muscles::{MusclesOutput, Tie};
use nalgebra::Vector3;
use rayon::prelude::*;

/// How accelerations are formed from forces (§3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MassModel {
    Paper,
    Lumped,
}

/// Which strain measure triangles with a principal direction use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StrainModel {
    /// The paper: the principal (large-strain) measure where a muscle guides, the rosette elsewhere.
    Paper,
    /// The rosette everywhere (for the accuracy study).
    SmallStrain,
}

/// How a [`SkinModel`] is built from the face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelOptions {
    pub strain_model: StrainModel,
    pub mass_model: MassModel,
    /// Selective mass scaling floor, s (0 = none).
    pub min_step_s: f64,
}

/// A chunk of vertices' positions and velocities, as the vertex pass hands them out.
type VertexChunk<'a> = (&'a mut [Vector3<f64>], &'a mut [Vector3<f64>]);

/// The parts of a block-laid-out force buffer and of the stretches that hold some rosette
/// blocks and some principal ones.
struct ForceViews<'a> {
    rosette_forces: &'a mut [f64],
    rosette_stretch: &'a mut [f64],
    principal_forces: &'a mut [f64],
    principal_stretch: &'a mut [f64],
}

impl<'a> ForceViews<'a> {
    /// These views before rosette block `rosette` and principal block `principal` (counted from
    /// the views' first), and from them on.
    fn split_at(self, rosette: usize, principal: usize) -> (ForceViews<'a>, ForceViews<'a>) {
        fn parts<'b>(
            forces: &'b mut [f64],
            stretch: &'b mut [f64],
            blocks: usize,
        ) -> [(&'b mut [f64], &'b mut [f64]); 2] {
            let (f0, f1) = forces.split_at_mut(blocks * BLOCK_VALUES);
            let (s0, s1) = stretch.split_at_mut((blocks * LANES).min(stretch.len()));
            [(f0, s0), (f1, s1)]
        }
        let [(r0, rs0), (r1, rs1)] = parts(self.rosette_forces, self.rosette_stretch, rosette);
        let [(p0, ps0), (p1, ps1)] =
            parts(self.principal_forces, self.principal_stretch, principal);
        (
            ForceViews {
                rosette_forces: r0,
                rosette_stretch: rs0,
                principal_forces: p0,
                principal_stretch: ps0,
            },
            ForceViews {
                rosette_forces: r1,
                rosette_stretch: rs1,
                principal_forces: p1,
                principal_stretch: ps1,
            },
        )
    }
}

/// Blocks of one kind's store from `first_block` (its first triangle in slot `first_slot +
/// first_block·LANES`), with their forces and stretches.
struct KindPart<'a, K> {
    store: &'a TriangleBlocks<K>,
    first_slot: usize,
    first_block: usize,
    forces: &'a mut [f64],
    stretch: &'a mut [f64],
}

/// The simulated skin: everything prepared at rest.
pub struct SkinModel {
    pub rest_positions_m: Vec<Vector3<f64>>,
    /// Triangles that carry stress, and their ids in the face mesh.
    pub triangle_vertices: Vec<[u32; 3]>,
    pub triangle_ids: Vec<TriangleId>,
    pub triangle_rest: Vec<TriangleRest>,
    pub triangle_band_m: Vec<f64>,
    pub triangle_density: Vec<f64>,
    /// CSR: the corners at vertex j are entries `offsets[j]..offsets[j + 1]`, in mesh order
    /// (the order every per-vertex sum takes), as the slot and as where the corner's force
    /// starts in [`Scratch`]'s block-laid-out forces.
    incidence_offsets: Vec<u32>,
    incidence_slot: Vec<u32>,
    incidence_force: Vec<u32>,
    /// Slots `0..rosette_blocks.count` (the rosette triangles) in lane blocks, and the rest
    /// (the principal triangles).
    rosette_blocks: RosetteBlocks,
    principal_blocks: PrincipalBlocks,
    /// The incidence in rows of [`LANES`] vertices, for the vertex pass.
    corner_rows: CornerRows,
    /// Per block of [`LANES`] vertices, whether any has mass (the vertex pass skips the others),
    /// and how many blocks do (what sets whether the vertex pass is worth handing out).
    block_moves: Vec<bool>,
    moving_vertex_blocks: usize,
    /// Per block of [`LANES`] vertices, whether every one is tied to a fixed anchor.
    block_anchored: Vec<bool>,
    /// What evaluates the step ([`InstructionSet::best`] unless set otherwise).
    instruction_set: InstructionSet,
    /// Where a large mesh's step splits in two ([`super::halves`]); `None` where it does not.
    halves: Option<Halves>,
    /// `target_rest`, `target_root` and `tie_axis` by axis, for the vertex pass.
    spring_by_axis: [[Vec<f64>; 3]; 3],
    pub lumped_mass_kg: Vec<f64>,
    internal_mass_kg: Vec<f64>,
    external_mass_kg: Vec<f64>,
    spring_stiffness_n_per_m: Vec<f64>,
    /// Tie target at c = 0 (B) and its attachment (A); muscle index or `u16::MAX` for an anchor.
    target_rest: Vec<Vector3<f64>>,
    target_root: Vec<Vector3<f64>>,
    target_muscle: Vec<u16>,
    /// Unit direction of each tie at rest (from its point to the vertex).
    tie_axis: Vec<Vector3<f64>>,
    pub damping_time_s: Vec<f64>,
    /// The distinct damping times, s, and which of them each vertex has: e^(−Δt/τ) is formed
    /// once per distinct τ whenever the step changes.
    distinct_damping_times_s: Vec<f64>,
    damping_class: Vec<u32>,
    pub mass_model: MassModel,
    /// ½·min over triangles of altitude·√ρ, scaled for the paper's masses: the membrane limit
    /// is this over √E.
    membrane_step_scale: f64,
    /// The stable step with every triangle in its soft phase, and the springs' limit, s.
    soft_step_s: f64,
    spring_step_s: f64,
    /// The elements that set those limits (`usize::MAX` where none does).
    soft_limit_slot: usize,
    stiff_limit_slot: usize,
    spring_limit_vertex: usize,
    /// Vertices whose mass selective mass scaling raised, and the mass added (fraction of the
    /// physical total).
    pub mass_scaled_vertices: usize,
    pub added_mass_fraction: f64,
}

/// The explicit step limit and the element that sets it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLimit {
    pub step_s: f64,
    pub cause: StepLimitCause,
    /// The limiting triangle's smallest rest altitude, m (0 for a spring).
    pub altitude_m: f64,
}

/// Which element's stability sets the explicit step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepLimitCause {
    /// A triangle in its soft phase (E1; its face id).
    SoftTriangle(Option<TriangleId>),
    /// The thinnest triangle at the stiffest tangent modulus in effect (a triangle past its
    /// knee sets that modulus: E2).
    StiffTriangle {
        triangle: Option<TriangleId>,
        modulus_pa: f64,
    },
    /// A vertex's connective spring.
    Spring {
        vertex: usize,
    },
    None,
}

impl std::fmt::Display for StepLimit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let triangle = |t: &Option<TriangleId>| t.map_or("-".to_owned(), |t| t.0.to_string());
        match &self.cause {
            StepLimitCause::SoftTriangle(t) => write!(
                f,
                "{:.3e} s, set by triangle {} in its soft phase (smallest altitude {:.3} mm)",
                self.step_s,
                triangle(t),
                self.altitude_m * 1e3
            ),
            StepLimitCause::StiffTriangle {
                triangle: t,
                modulus_pa,
            } => write!(
                f,
                "{:.3e} s, set by triangle {} (smallest altitude {:.3} mm) at the stiffest modulus in effect, {:.3} MPa",
                self.step_s,
                triangle(t),
                self.altitude_m * 1e3,
                modulus_pa * 1e-6
            ),
            StepLimitCause::Spring { vertex } => write!(
                f,
                "{:.3e} s, set by the connective spring of vertex {vertex}",
                self.step_s
            ),
            StepLimitCause::None => write!(f, "unbounded (nothing moves)"),
        }
    }
}

/// Positions and velocities, m and m/s.
#[derive(Debug, Clone, PartialEq)]
pub struct SkinState {
    pub positions_m: Vec<Vector3<f64>>,
    pub velocities_m_s: Vec<Vector3<f64>>,
}

/// Shear over normal stiffness of a connective tie: G/E = 1/3 for an incompressible layer.
const SHEAR_TO_NORMAL: f64 = 1.0 / 3.0;

/// Triangles per work unit; meshes smaller than [`PARALLEL_FROM`] triangles run on one thread
/// (below it the cost of handing out work exceeds the work).
const CHUNK: usize = 1024;
const PARALLEL_FROM: usize = 8192;

/// Per-triangle scratch, reused every step.
pub struct Scratch {
    /// Each triangle's three corner forces, N, in blocks of [`LANES`] triangles
    /// ([`force_index`]; the rosette slots, then the others from the next whole block). Only
    /// these are kept per step: the full responses are formed per recorded frame by
    /// [`SkinModel::responses`].
    forces_n: Vec<f64>,
    /// Where a step in halves writes the new forces while the vertex passes still read the old
    /// (then the two swap); empty until the first such step.
    next_forces_n: Vec<f64>,
    /// Each triangle's stretch ratio across its wrinkle line (what the bulge height uses); 1,
    /// and not evaluated, where a triangle has no wrinkle line (and so no band to bulge).
    pub stretch_across: Vec<f64>,
    /// e^(−Δt/τ_j) for the step `damping_step_s` it was computed for, per vertex and per
    /// distinct τ.
    damping_factor: Vec<f64>,
    class_damping_factor: Vec<f64>,
    damping_step_s: f64,
}

impl SkinModel {
    pub fn new(
        mesh: &FaceMesh,
        vertex_regions: &[Region],
        muscles: &MusclesOutput,
        materials: &MaterialTable,
        options: ModelOptions,
        active_vertices: Option<&[bool]>,
    ) -> SkinModel {
        let ModelOptions {
            strain_model,
            mass_model,
            min_step_s,
        } = options;
        let active = |v: usize| active_vertices.is_none_or(|a| a[v]);
        let vertex_count = mesh.vertex_count();
        let rest_positions_m: Vec<Vector3<f64>> =
            mesh.vertex_positions_m.iter().map(|p| p.coords).collect();
        let excluded: std::collections::BTreeSet<TriangleId> =
            mesh.mechanics_excluded.iter().copied().collect();
        let mut triangle_vertices = Vec::new();
        let mut triangle_ids = Vec::new();
        let mut triangle_rest = Vec::new();
        let mut triangle_band_m = Vec::new();
        let mut triangle_density = Vec::new();
        for (t, tri) in mesh.triangle_vertices.iter().enumerate() {
            let id = TriangleId(t as u32);
            if excluded.contains(&id) || !tri.iter().any(|v| active(v.index())) {
                continue;
            }
            let corners = tri.map(|v| rest_positions_m[v.index()]);
            let region = majority_region(tri.map(|v| vertex_regions[v.index()]));
            let material = materials.get(region);
            let direction = match strain_model {
                StrainModel::Paper => muscles.triangle_directions[t],
                StrainModel::SmallStrain => None,
            };
            let Some(rest) = TriangleRest::new(corners, material, direction)
                .or_else(|| TriangleRest::new(corners, material, None))
            else {
                continue;
            };
            triangle_vertices.push(tri.map(|v| v.0));
            triangle_ids.push(id);
            triangle_rest.push(rest);
            // Wrinkle lines exist where a muscle gives the skin a principal direction (§3.3.1);
            // elsewhere no band is set and no bulge is raised.
            let has_wrinkle_line = muscles.triangle_directions[t].is_some();
            triangle_band_m.push(if has_wrinkle_line {
                material.band_size_m
            } else {
                0.0
            });
            triangle_density.push(material.density_kg_m3);
        }

        let mut counts = vec![0u32; vertex_count + 1];
        for tri in &triangle_vertices {
            for &v in tri {
                counts[v as usize + 1] += 1;
            }
        }
        for j in 0..vertex_count {
            counts[j + 1] += counts[j];
        }
        let incidence_offsets = counts.clone();
        let mut fill = counts;
        let mut mesh_incidence = vec![(0u32, 0u8); triangle_vertices.len() * 3];
        for (slot, tri) in triangle_vertices.iter().enumerate() {
            for (corner, &v) in tri.iter().enumerate() {
                mesh_incidence[fill[v as usize] as usize] = (slot as u32, corner as u8);
                fill[v as usize] += 1;
            }
        }

        let mut lumped_mass_kg = vec![0.0; vertex_count];
        let mut area_m2 = vec![0.0; vertex_count];
        let mut edge_sum_m = vec![0.0; vertex_count];
        let mut edge_count = vec![0u32; vertex_count];
        for (slot, tri) in triangle_vertices.iter().enumerate() {
            let rest = &triangle_rest[slot];
            let share = rest.rest_area_m2 / 3.0;
            for k in 0..3 {
                let v = tri[k] as usize;
                lumped_mass_kg[v] += triangle_density[slot] * rest.thickness_m * share;
                area_m2[v] += share;
                // Each interior edge is seen from two triangles: half its length from each.
                let l = (rest_positions_m[tri[(k + 1) % 3] as usize] - rest_positions_m[v]).norm();
                for end in [v, tri[(k + 1) % 3] as usize] {
                    edge_sum_m[end] += 0.5 * l;
                    edge_count[end] += 1;
                }
            }
        }
        let internal_mass_kg: Vec<f64> = (0..vertex_count)
            .map(|j| {
                if edge_count[j] == 0 || area_m2[j] == 0.0 {
                    return 0.0;
                }
                let per_area = lumped_mass_kg[j] / area_m2[j];
                let edges_at_j = edge_count[j] as f64 / 2.0;
                let mean_edge = edge_sum_m[j] / edges_at_j;
                let strip = 3.0f64.sqrt() / 12.0 * mean_edge;
                per_area * strip * edge_sum_m[j]
            })
            .collect();
        // Vertices outside the active region are held at rest (zero mass = not moved).
        for (j, m) in lumped_mass_kg.iter_mut().enumerate() {
            if !active(j) {
                *m = 0.0;
            }
        }
        // Selective mass scaling: a triangle whose soft-phase limit ½·altitude/√(E1/ρ) is below
        // `min_step_s` (slivers) raises its vertices' masses by (min_step/limit)², so no element
        // holds the whole face's step below `min_step_s`. The added mass is reported.
        let physical_mass_kg: f64 = lumped_mass_kg.iter().sum();
        let mut scale = vec![1.0f64; vertex_count];
        for (slot, tri) in triangle_vertices.iter().enumerate() {
            let rest = &triangle_rest[slot];
            let limit = 0.5 * rest.min_altitude_m / (rest.e1_pa / triangle_density[slot]).sqrt();
            if limit < min_step_s {
                let factor = (min_step_s / limit).powi(2);
                for &v in tri {
                    scale[v as usize] = scale[v as usize].max(factor);
                }
            }
        }
        let mass_scaled_vertices = scale.iter().filter(|&&s| s > 1.0).count();
        for (m, s) in lumped_mass_kg.iter_mut().zip(&scale) {
            *m *= s;
        }
        let added_mass_fraction =
            lumped_mass_kg.iter().sum::<f64>() / physical_mass_kg.max(f64::MIN_POSITIVE) - 1.0;
        let internal_mass_kg: Vec<f64> = internal_mass_kg
            .iter()
            .zip(&scale)
            .enumerate()
            .map(|(j, (m, s))| if active(j) { m * s } else { 0.0 })
            .collect();
        let external_mass_kg = lumped_mass_kg.clone();

        let mut spring_stiffness_n_per_m = vec![0.0; vertex_count];
        let mut target_rest = vec![Vector3::zeros(); vertex_count];
        let mut target_root = vec![Vector3::zeros(); vertex_count];
        let mut target_muscle = vec![u16::MAX; vertex_count];
        let mut tie_axis = vec![Vector3::z(); vertex_count];
        let mut damping_time_s = vec![0.0; vertex_count];
        for j in 0..vertex_count {
            let material = materials.get(vertex_regions[j]);
            spring_stiffness_n_per_m[j] = material.connective_stiffness_pa_per_m * area_m2[j];
            damping_time_s[j] = material.damping_time_s;
            let (rest_target, root, muscle) = match muscles.ties[j] {
                Tie::Muscle { muscle, u, v, .. } => {
                    let m = &muscles.muscles[muscle.index()];
                    let b = m.patch.point(u, v).coords;
                    let a = match m.centre_m {
                        Some(c) if m.kind == crate::anatomy::MuscleKind::Sphincter => c.coords,
                        _ => m.patch.point(u, 0.0).coords,
                    };
                    (b, a, muscle.0)
                }
                Tie::Anchor { anchor_m, .. } => (anchor_m.coords, anchor_m.coords, u16::MAX),
            };
            let offset = rest_positions_m[j] - rest_target;
            tie_axis[j] = offset.try_normalize(0.0).unwrap_or_else(Vector3::z);
            target_rest[j] = rest_target + offset;
            target_root[j] = root + offset;
            target_muscle[j] = muscle;
        }
        let mass_ratio = match mass_model {
            MassModel::Lumped => 1.0,
            MassModel::Paper => internal_mass_kg
                .iter()
                .zip(&lumped_mass_kg)
                .filter(|(_, l)| **l > 0.0)
                .map(|(i, l)| i / l)
                .fold(1.0, f64::min),
        };
        // Each triangle's limit uses the smallest (scaled) mass density among its corners.
        let density_scale: Vec<f64> = triangle_vertices
            .iter()
            .map(|t| {
                t.iter()
                    .map(|&v| scale[v as usize])
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        // Each limit is a minimum over elements; the element that sets it is kept for the record.
        let argmin = |values: &mut dyn Iterator<Item = f64>| {
            values
                .enumerate()
                .fold((usize::MAX, f64::INFINITY), |best, (i, v)| {
                    if v < best.1 {
                        (i, v)
                    } else {
                        best
                    }
                })
        };
        let (stiff_limit_slot, stiff_scale) = argmin(
            &mut triangle_rest
                .iter()
                .zip(&triangle_density)
                .zip(&density_scale)
                .map(|((r, rho), s)| r.min_altitude_m * (rho * s).sqrt()),
        );
        let membrane_step_scale = 0.5 * mass_ratio.sqrt() * stiff_scale;
        let (soft_limit_slot, soft_limit) = argmin(
            &mut triangle_rest
                .iter()
                .zip(&triangle_density)
                .zip(&density_scale)
                .map(|((r, rho), s)| r.min_altitude_m / (r.e1_pa / (rho * s)).sqrt()),
        );
        let soft_step_s = 0.5 * mass_ratio.sqrt() * soft_limit;
        let (spring_limit_vertex, spring_limit) = argmin(
            &mut spring_stiffness_n_per_m
                .iter()
                .zip(&external_mass_kg)
                .map(|(k, m)| {
                    if *m > 0.0 && *k > 0.0 {
                        2.0 / (k / m).sqrt()
                    } else {
                        f64::INFINITY
                    }
                }),
        );
        let spring_step_s = 0.5 * spring_limit;

        // Slots are renumbered: the rosette triangles first, then the others, each in mesh
        // order, so that the rosette ones run in lane blocks. Everything above summed in mesh
        // order, and the incidence keeps it, so no sum changes.
        let is_rosette =
            |slot: &usize| matches!(triangle_rest[*slot].mode, StrainMode::Rosette { .. });
        let order: Vec<usize> = (0..triangle_rest.len())
            .filter(is_rosette)
            .chain((0..triangle_rest.len()).filter(|s| !is_rosette(s)))
            .collect();
        let mut new_slot = vec![0u32; order.len()];
        for (new, &old) in order.iter().enumerate() {
            new_slot[old] = new as u32;
        }
        let renumber = |slot: usize| {
            if slot == usize::MAX {
                slot
            } else {
                new_slot[slot] as usize
            }
        };
        let (soft_limit_slot, stiff_limit_slot) =
            (renumber(soft_limit_slot), renumber(stiff_limit_slot));
        let triangle_vertices = permuted(&triangle_vertices, &order);
        let triangle_ids = permuted(&triangle_ids, &order);
        let triangle_rest = permuted(&triangle_rest, &order);
        let triangle_band_m = permuted(&triangle_band_m, &order);
        let triangle_density = permuted(&triangle_density, &order);
        let mut rosette_blocks = RosetteBlocks::default();
        let mut principal_blocks = PrincipalBlocks::default();
        for ((vertices, rest), band) in triangle_vertices
            .iter()
            .zip(&triangle_rest)
            .zip(&triangle_band_m)
        {
            let kept = rosette_blocks.push(*vertices, rest, *band > 0.0)
                || principal_blocks.push(*vertices, rest, *band > 0.0);
            assert!(kept, "a triangle of neither kind");
        }
        rosette_blocks.finish();
        principal_blocks.finish();
        assert_eq!(
            rosette_blocks.count + principal_blocks.count,
            triangle_rest.len()
        );
        let rosette_count = rosette_blocks.count;
        let rosette_positions = rosette_blocks.blocks() * LANES;
        let (incidence_slot, incidence_force): (Vec<u32>, Vec<u32>) = mesh_incidence
            .iter()
            .map(|&(old, corner)| {
                let slot = new_slot[old as usize] as usize;
                let position = if slot < rosette_count {
                    slot
                } else {
                    slot - rosette_count + rosette_positions
                };
                (
                    slot as u32,
                    force_index(position, corner as usize, 0) as u32,
                )
            })
            .unzip();
        let force_values = (rosette_positions + principal_blocks.blocks() * LANES) * 9;
        let corner_rows = CornerRows::new(
            &incidence_offsets,
            &incidence_force,
            u32::try_from(force_values).expect("fewer than 4·10⁸ triangles"),
        );
        let by_axis =
            |values: &[Vector3<f64>]| [0, 1, 2].map(|a| values.iter().map(|p| p[a]).collect());
        let spring_by_axis = [
            by_axis(&target_rest),
            by_axis(&target_root),
            by_axis(&tie_axis),
        ];
        let block_moves: Vec<bool> = lumped_mass_kg
            .chunks(LANES)
            .map(|block| block.iter().any(|&m| m > 0.0))
            .collect();
        let mut distinct_damping_times_s: Vec<f64> = Vec::new();
        let damping_class = damping_time_s
            .iter()
            .map(|&tau: &f64| {
                let class = distinct_damping_times_s
                    .iter()
                    .position(|t| t.to_bits() == tau.to_bits())
                    .unwrap_or_else(|| {
                        distinct_damping_times_s.push(tau);
                        distinct_damping_times_s.len() - 1
                    });
                class as u32
            })
            .collect();
        let mut model = SkinModel {
            moving_vertex_blocks: block_moves.iter().filter(|&&moves| moves).count(),
            block_anchored: target_muscle
                .chunks(LANES)
                .map(|block| block.iter().all(|&m| m == u16::MAX))
                .collect(),
            block_moves,
            instruction_set: InstructionSet::best(),
            halves: None,
            spring_by_axis,
            soft_limit_slot,
            stiff_limit_slot,
            spring_limit_vertex,
            mass_scaled_vertices,
            added_mass_fraction,

            membrane_step_scale,
            soft_step_s,
            spring_step_s,
            rest_positions_m,
            triangle_vertices,
            triangle_ids,
            triangle_rest,
            triangle_band_m,
            triangle_density,
            incidence_offsets,
            incidence_slot,
            incidence_force,
            rosette_blocks,
            principal_blocks,
            corner_rows,
            lumped_mass_kg,
            internal_mass_kg,
            external_mass_kg,
            spring_stiffness_n_per_m,
            target_rest,
            target_root,
            target_muscle,
            tie_axis,
            damping_time_s,
            distinct_damping_times_s,
            damping_class,
            mass_model,
        };
        model.split_step(true);
        model
    }

    /// Evaluates the step with `isa` from now on (one of [`InstructionSet::available`]; the
    /// results are the same bits whichever, which `tests/lanes.rs` checks).
    pub fn set_instruction_set(&mut self, isa: InstructionSet) {
        self.instruction_set = isa;
    }

    /// Whether a large mesh steps in two halves that do not wait for each other
    /// ([`super::halves`]; on where the mesh allows it). Off, it steps in separate parallel
    /// passes: the same bits, which `tests/expressions.rs` checks.
    pub fn split_step(&mut self, split: bool) {
        self.halves = if split && self.triangle_rest.len() >= PARALLEL_FROM {
            Halves::new(
                &self.rosette_blocks,
                &self.principal_blocks,
                self.corner_rows.blocks(),
            )
        } else {
            None
        };
    }

    /// Where the step splits, if it does.
    pub fn halves(&self) -> Option<Halves> {
        self.halves
    }

    pub fn vertex_count(&self) -> usize {
        self.rest_positions_m.len()
    }

    pub fn rest_state(&self) -> SkinState {
        SkinState {
            positions_m: self.rest_positions_m.clone(),
            velocities_m_s: vec![Vector3::zeros(); self.vertex_count()],
        }
    }

    pub fn scratch(&self) -> Scratch {
        Scratch {
            // A last block of zeros, never written, is what padded corner rows read.
            forces_n: vec![0.0; self.force_positions() * 9 + BLOCK_VALUES],
            // Sized by the first step in halves (none on one thread).
            next_forces_n: Vec::new(),
            stretch_across: vec![1.0; self.triangle_rest.len()],
            damping_factor: vec![1.0; self.vertex_count()],
            class_damping_factor: vec![1.0; self.distinct_damping_times_s.len()],
            damping_step_s: 0.0,
        }
    }

    /// Positions in the block-laid-out force buffer: the rosette slots padded to whole blocks,
    /// then the principal ones likewise.
    fn force_positions(&self) -> usize {
        (self.rosette_blocks.blocks() + self.principal_blocks.blocks()) * LANES
    }

    /// Fills `scratch` with every triangle's response at `positions` (fixed slots, in parallel
    /// for large meshes, [`LANES`] triangles of one kind at a time) and returns the stiffest
    /// tangent modulus in effect, Pa, and whether any triangle is past its knee — exact maxima,
    /// so the thread count cannot change them.
    pub fn respond_into(&self, positions: &[Vector3<f64>], scratch: &mut Scratch) -> StepSummary {
        let views = self.force_views(&mut scratch.forces_n, &mut scratch.stretch_across);
        let parallel = self.triangle_rest.len() >= PARALLEL_FROM;
        self.respond_views(views, [0, 0], positions, 0, parallel)
    }

    /// The rosette and principal parts of a force buffer and of the stretches (the padding
    /// block of zeros left out: padded corner rows read it, nothing writes it).
    fn force_views<'a>(&self, forces: &'a mut [f64], stretch: &'a mut [f64]) -> ForceViews<'a> {
        let (rosette_forces, principal_forces) =
            forces.split_at_mut(self.rosette_blocks.blocks() * BLOCK_VALUES);
        let (rosette_stretch, principal_stretch) = stretch.split_at_mut(self.rosette_blocks.count);
        ForceViews {
            rosette_forces,
            rosette_stretch,
            principal_forces: &mut principal_forces
                [..self.principal_blocks.blocks() * BLOCK_VALUES],
            principal_stretch,
        }
    }

    /// Evaluates the triangles `views` hold — rosette blocks from `first_blocks[0]` and
    /// principal ones from `first_blocks[1]` — at `positions`, the positions of vertices
    /// `first_vertex..`.
    fn respond_views(
        &self,
        views: ForceViews<'_>,
        first_blocks: [usize; 2],
        positions: &[Vector3<f64>],
        first_vertex: usize,
        parallel: bool,
    ) -> StepSummary {
        let rosette = KindPart {
            store: &self.rosette_blocks,
            first_slot: 0,
            first_block: first_blocks[0],
            forces: views.rosette_forces,
            stretch: views.rosette_stretch,
        };
        let principal = KindPart {
            store: &self.principal_blocks,
            first_slot: self.rosette_blocks.count,
            first_block: first_blocks[1],
            forces: views.principal_forces,
            stretch: views.principal_stretch,
        };
        let rosette = self.respond_part(rosette, positions, first_vertex, parallel);
        let principal = self.respond_part(principal, positions, first_vertex, parallel);
        rosette.and(principal)
    }

    /// Evaluates one kind's blocks (fixed slots, in parallel when asked, [`LANES`] triangles at
    /// a time, or one at a time by the scalar reference).
    fn respond_part<K: BlockKernel + Sync>(
        &self,
        part: KindPart<'_, K>,
        positions: &[Vector3<f64>],
        first_vertex: usize,
        parallel: bool,
    ) -> StepSummary {
        if part.forces.is_empty() {
            return StepSummary::default();
        }
        let isa = self.instruction_set;
        let chunk = |(i, (forces, stretch)): (usize, (&mut [f64], &mut [f64]))| {
            let first_block = part.first_block + i * (CHUNK / LANES);
            if isa == InstructionSet::Scalar {
                let first_slot = part.first_slot + first_block * LANES;
                return self.respond_one_by_one(
                    first_slot,
                    positions,
                    first_vertex,
                    forces,
                    stretch,
                );
            }
            evaluate_blocks(
                isa,
                part.store,
                first_block,
                positions,
                first_vertex,
                forces,
                stretch,
            )
        };
        let chunk_values = CHUNK / LANES * BLOCK_VALUES;
        if parallel {
            part.forces
                .par_chunks_mut(chunk_values)
                .zip(part.stretch.par_chunks_mut(CHUNK))
                .enumerate()
                .map(chunk)
                .reduce(StepSummary::default, StepSummary::and)
        } else {
            part.forces
                .chunks_mut(chunk_values)
                .zip(part.stretch.chunks_mut(CHUNK))
                .enumerate()
                .map(chunk)
                .fold(StepSummary::default(), StepSummary::and)
        }
    }

    /// The scalar reference for the triangles in slots `first_slot..` (as many as `stretch`
    /// holds), into block-laid-out `forces`.
    fn respond_one_by_one(
        &self,
        first_slot: usize,
        positions: &[Vector3<f64>],
        first_vertex: usize,
        forces: &mut [f64],
        stretch: &mut [f64],
    ) -> StepSummary {
        let mut summary = StepSummary::default();
        for (k, s) in stretch.iter_mut().enumerate() {
            let slot = first_slot + k;
            let t = self.triangle_vertices[slot];
            let x = t.map(|v| positions[v as usize - first_vertex]);
            let response = respond(&self.triangle_rest[slot], &x);
            for (corner, f) in response.forces_n.iter().enumerate() {
                for axis in 0..3 {
                    forces[force_index(k, corner, axis)] = f[axis];
                }
            }
            if self.triangle_band_m[slot] > 0.0 {
                *s = response.stretch_across;
            }
            summary.stiffest_modulus_pa = summary.stiffest_modulus_pa.max(response.stiffness_pa);
            summary.past_knee |= response.past_knee;
        }
        summary
    }

    /// Every triangle's full response (strains, stresses, forces) at `positions`, by slot.
    pub fn responses(&self, positions: &[Vector3<f64>]) -> Vec<TriangleResponse> {
        self.triangle_rest
            .iter()
            .zip(&self.triangle_vertices)
            .map(|(r, t)| {
                respond(
                    r,
                    &[
                        positions[t[0] as usize],
                        positions[t[1] as usize],
                        positions[t[2] as usize],
                    ],
                )
            })
            .collect()
    }

    /// The explicit stability limit when the stiffest tangent modulus in effect is
    /// `modulus_pa`, s: min over triangles of ½·altitude/√(max(E, E1_t)/ρ_t) — which is
    /// min(soft limit, scale/√E) exactly — and the springs' limit.
    pub fn stable_step_s(&self, modulus_pa: f64) -> f64 {
        let stiff = if modulus_pa > 0.0 {
            self.membrane_step_scale / modulus_pa.sqrt()
        } else {
            f64::INFINITY
        };
        self.soft_step_s.min(stiff).min(self.spring_step_s)
    }

    /// What sets the explicit step when the stiffest tangent modulus in effect is `modulus_pa`.
    pub fn step_limit(&self, modulus_pa: f64) -> StepLimit {
        let stiff = if modulus_pa > 0.0 {
            self.membrane_step_scale / modulus_pa.sqrt()
        } else {
            f64::INFINITY
        };
        let triangle = |slot: usize| self.triangle_ids.get(slot).copied();
        let candidates = [
            (
                self.soft_step_s,
                StepLimitCause::SoftTriangle(triangle(self.soft_limit_slot)),
            ),
            (
                stiff,
                StepLimitCause::StiffTriangle {
                    triangle: triangle(self.stiff_limit_slot),
                    modulus_pa,
                },
            ),
            (
                self.spring_step_s,
                StepLimitCause::Spring {
                    vertex: self.spring_limit_vertex,
                },
            ),
        ];
        let (step_s, cause) =
            candidates
                .into_iter()
                .fold((f64::INFINITY, StepLimitCause::None), |best, c| {
                    if c.0 < best.0 {
                        c
                    } else {
                        best
                    }
                });
        let altitude_m = |t: Option<TriangleId>| {
            t.and_then(|id| self.triangle_ids.iter().position(|&x| x == id))
                .map_or(0.0, |slot| self.triangle_rest[slot].min_altitude_m)
        };
        StepLimit {
            step_s,
            altitude_m: match cause {
                StepLimitCause::SoftTriangle(t)
                | StepLimitCause::StiffTriangle { triangle: t, .. } => altitude_m(t),
                _ => 0.0,
            },
            cause,
        }
    }

    /// The internal (membrane) force on vertex j from the responses in `scratch`, N.
    #[inline]
    pub fn internal_force(&self, j: usize, scratch: &Scratch) -> Vector3<f64> {
        self.internal_force_from(j, &scratch.forces_n)
    }

    /// The internal force on vertex j from block-laid-out triangle forces, N: its corners'
    /// forces summed in mesh order.
    #[inline]
    fn internal_force_from(&self, j: usize, forces: &[f64]) -> Vector3<f64> {
        let (a, b) = (
            self.incidence_offsets[j] as usize,
            self.incidence_offsets[j + 1] as usize,
        );
        let mut f = Vector3::zeros();
        for &start in &self.incidence_force[a..b] {
            let start = start as usize;
            f += Vector3::new(
                forces[start],
                forces[start + LANES],
                forces[start + 2 * LANES],
            );
        }
        f
    }

    /// Where vertex j's spring pulls it toward with the muscles at `contractions` (its tie point
    /// plus its rest offset), m.
    #[inline]
    pub fn spring_target(&self, j: usize, contractions: &[f64]) -> Vector3<f64> {
        let m = self.target_muscle[j];
        if m == u16::MAX {
            return self.target_rest[j];
        }
        let keep = 1.0 - contractions[m as usize];
        self.target_root[j] + (self.target_rest[j] - self.target_root[j]) * keep
    }

    /// One explicit step of `dt_s` with the muscles at `contractions`; `scratch` must hold the
    /// responses at `state`'s positions and holds those at the new positions afterwards.
    pub fn step(
        &self,
        state: &mut SkinState,
        scratch: &mut Scratch,
        contractions: &[f64],
        dt_s: f64,
    ) -> StepSummary {
        self.damping_factors(scratch, dt_s);
        let Scratch {
            forces_n,
            next_forces_n,
            stretch_across,
            damping_factor,
            ..
        } = scratch;
        let inputs = VertexInputs {
            rows: &self.corner_rows,
            forces_n,
            lumped_mass_kg: &self.lumped_mass_kg,
            block_moves: &self.block_moves,
            block_anchored: &self.block_anchored,
            internal_mass_kg: &self.internal_mass_kg,
            external_mass_kg: &self.external_mass_kg,
            mass_model: self.mass_model,
            spring_stiffness_n_per_m: &self.spring_stiffness_n_per_m,
            target_rest: &self.spring_by_axis[0],
            target_root: &self.spring_by_axis[1],
            target_muscle: &self.target_muscle,
            tie_axis: &self.spring_by_axis[2],
            shear_to_normal: SHEAR_TO_NORMAL,
            damping_factor,
            contractions,
            dt_s,
        };
        let parallel = self.moving_vertex_blocks * LANES >= PARALLEL_FROM / 2;
        let (positions, velocities) = (&mut state.positions_m, &mut state.velocities_m_s);
        // On one thread the halves would only run one after the other, through a second force
        // buffer that the plain step does without.
        let two_threads = rayon::current_num_threads() > 1;
        let Some(halves) = self.halves.filter(|_| parallel && two_threads) else {
            self.advance_vertices(&inputs, 0, positions, velocities, parallel);
            return self.respond_into(&state.positions_m, scratch);
        };
        // The halves read the old forces through `inputs` and write the new ones here (sized
        // on the first step in halves: it holds the same padding block of zeros).
        next_forces_n.resize(forces_n.len(), 0.0);
        let views = self.force_views(next_forces_n, stretch_across);
        let (first, rest) = views.split_at(halves.rosette[0], halves.principal[0]);
        let (seam, second) = rest.split_at(
            halves.rosette[1] - halves.rosette[0],
            halves.principal[1] - halves.principal[0],
        );
        let split = halves.second_vertex_block * LANES;
        let (x_first, x_second) = positions.split_at_mut(split);
        let (v_first, v_second) = velocities.split_at_mut(split);
        let (summary_first, summary_second) = rayon::join(
            || {
                self.advance_vertices(&inputs, 0, x_first, v_first, true);
                self.respond_views(first, [0, 0], x_first, 0, true)
            },
            || {
                self.advance_vertices(&inputs, split, x_second, v_second, true);
                let firsts = [halves.rosette[1], halves.principal[1]];
                self.respond_views(second, firsts, x_second, split, true)
            },
        );
        let seam_firsts = [halves.rosette[0], halves.principal[0]];
        let summary_seam = self.respond_views(seam, seam_firsts, positions, 0, false);
        std::mem::swap(forces_n, next_forces_n);
        summary_first.and(summary_second).and(summary_seam)
    }

    /// e^(−Δt/τ_j) per vertex for a step of `dt_s`, kept in `scratch` until the step changes.
    /// It changes in its last bits from step to step (it divides what is left of a frame), so
    /// the exp is taken once per distinct τ, not per vertex.
    pub(super) fn damping_factors<'a>(&self, scratch: &'a mut Scratch, dt_s: f64) -> &'a [f64] {
        if scratch.damping_step_s != dt_s {
            let classes = &mut scratch.class_damping_factor;
            for (factor, tau) in classes.iter_mut().zip(&self.distinct_damping_times_s) {
                *factor = (-dt_s / tau).exp();
            }
            for (factor, &class) in scratch.damping_factor.iter_mut().zip(&self.damping_class) {
                *factor = classes[class as usize];
            }
            scratch.damping_step_s = dt_s;
        }
        &scratch.damping_factor
    }

    /// Moves vertices `first_vertex..` (a multiple of [`LANES`]; `positions` and `velocities`
    /// hold them) by the forces `inputs` holds: whole blocks in lanes, the vertices past the
    /// last whole block (and every vertex, for the scalar reference) one at a time.
    fn advance_vertices(
        &self,
        inputs: &VertexInputs<'_>,
        first_vertex: usize,
        positions: &mut [Vector3<f64>],
        velocities: &mut [Vector3<f64>],
        parallel: bool,
    ) {
        let isa = self.instruction_set;
        let in_lanes = if isa == InstructionSet::Scalar {
            0
        } else {
            (self.corner_rows.blocks() * LANES).saturating_sub(first_vertex)
        }
        .min(positions.len());
        let (x_lanes, x_tail) = positions.split_at_mut(in_lanes);
        let (v_lanes, v_tail) = velocities.split_at_mut(in_lanes);
        let first_block = first_vertex / LANES;
        let blocks = |(i, (x, v)): (usize, VertexChunk<'_>)| {
            advance_blocks(isa, inputs, first_block + i * (CHUNK / LANES), x, v)
        };
        if parallel {
            x_lanes
                .par_chunks_mut(CHUNK)
                .zip(v_lanes.par_chunks_mut(CHUNK))
                .enumerate()
                .for_each(blocks);
        } else {
            x_lanes
                .chunks_mut(CHUNK)
                .zip(v_lanes.chunks_mut(CHUNK))
                .enumerate()
                .for_each(blocks);
        }
        let first_in_tail = first_vertex + in_lanes;
        for (k, (x, v)) in x_tail.iter_mut().zip(v_tail).enumerate() {
            self.advance_one(inputs, first_in_tail + k, x, v);
        }
    }

    /// The scalar reference's move of vertex j.
    fn advance_one(
        &self,
        inputs: &VertexInputs<'_>,
        j: usize,
        x: &mut Vector3<f64>,
        v: &mut Vector3<f64>,
    ) {
        let mass = self.lumped_mass_kg[j];
        if mass <= 0.0 {
            return;
        }
        let internal = self.internal_force_from(j, inputs.forces_n);
        let external = self.spring_force(j, *x, inputs.contractions);
        let acceleration = match self.mass_model {
            MassModel::Lumped => (internal + external) / mass,
            MassModel::Paper => {
                internal / self.internal_mass_kg[j] + external / self.external_mass_kg[j]
            }
        };
        *v += acceleration * inputs.dt_s;
        *v *= inputs.damping_factor[j];
        *x += *v * inputs.dt_s;
    }

    /// The force on every vertex at `positions` (membrane + springs), N, into `out`; `scratch`
    /// receives the triangle responses.
    pub fn forces_into(
        &self,
        positions: &[Vector3<f64>],
        contractions: &[f64],
        scratch: &mut Scratch,
        out: &mut [Vector3<f64>],
    ) -> StepSummary {
        let summary = self.respond_into(positions, scratch);
        let scratch_ref = &*scratch;
        let force = |(j, f): (usize, &mut Vector3<f64>)| {
            *f = self.internal_force(j, scratch_ref)
                + self.spring_force(j, positions[j], contractions);
        };
        if self.vertex_count() >= PARALLEL_FROM / 2 {
            out.par_iter_mut()
                .with_min_len(CHUNK)
                .enumerate()
                .for_each(force);
        } else {
            out.iter_mut().enumerate().for_each(force);
        }
        summary
    }

    /// The connective spring's force on vertex j at `x`, N: stiffness k along the tie, k/3
    /// across it (an incompressible layer's shear modulus is a third of its Young's modulus).
    #[inline]
    pub fn spring_force(&self, j: usize, x: Vector3<f64>, contractions: &[f64]) -> Vector3<f64> {
        let d = self.spring_target(j, contractions) - x;
        let axis = self.tie_axis[j];
        let along = axis * d.dot(&axis);
        (along + (d - along) * SHEAR_TO_NORMAL) * self.spring_stiffness_n_per_m[j]
    }

    /// A diagonal estimate of each vertex's stiffness, N/m (spring + E1·h·A/altitude² of the
    /// triangles around it): the Jacobi preconditioner of the implicit solve.
    pub fn stiffness_estimate_n_per_m(&self) -> Vec<f64> {
        let mut k = self.spring_stiffness_n_per_m.clone();
        for (j, k) in k.iter_mut().enumerate() {
            let corners =
                self.incidence_offsets[j] as usize..self.incidence_offsets[j + 1] as usize;
            for &slot in &self.incidence_slot[corners] {
                let rest = &self.triangle_rest[slot as usize];
                *k += rest.e1_pa * rest.thickness_m * rest.rest_area_m2
                    / (rest.min_altitude_m * rest.min_altitude_m);
            }
        }
        k
    }

    /// Kinetic energy with the lumped masses, J.
    pub fn kinetic_energy_j(&self, state: &SkinState) -> f64 {
        state
            .velocities_m_s
            .iter()
            .zip(&self.lumped_mass_kg)
            .map(|(v, m)| 0.5 * m * v.norm_squared())
            .sum()
    }
}

/// Every triangle's region by [`majority_region`] of its corners' regions.
pub fn triangle_regions(mesh: &FaceMesh, vertex_regions: &[Region]) -> Vec<Region> {
    mesh.triangle_vertices
        .iter()
        .map(|t| majority_region(t.map(|v| vertex_regions[v.index()])))
        .collect()
}

/// The region most of a triangle's corners lie in (the first corner's on a three-way split):
/// the region whose material the triangle takes.
pub fn majority_region(r: [Region; 3]) -> Region {
    if r[1] == r[2] {
        r[1]
    } else {
        r[0]
    }
}

/// `values` in the order `order` lists them.
fn permuted<T: Clone>(values: &[T], order: &[usize]) -> Vec<T> {
    order.iter().map(|&i| values[i].clone()).collect()
}

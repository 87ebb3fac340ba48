//! The assembled implicit integrator: backward Euler, and quasi-static equilibrium, by Newton's
//! method on an energy with an assembled sparse tangent stiffness and a sparse Cholesky solve.
//!
//! **Backward Euler** minimises the incremental potential
//! Φ(x) = Σⱼ mⱼ·|xⱼ − x̂ⱼ|²/(2Δt²) + W(x), x̂ = xₙ + Δt·vₙ, whose stationary point is
//! M·(vₙ₊₁ − vₙ)/Δt = f(xₙ₊₁) with vₙ₊₁ = (xₙ₊₁ − xₙ)/Δt; damping is then applied exactly,
//! v ← v·e^(−Δt/τ), as in the other integrators. **Quasi-static** drops the inertia: x minimises
//! W(x) with the muscles where they are at the end of the step (equilibrium at each frame), and
//! the velocities are zero. W is the membrane's strain energy ([`super::hessian`]) plus the
//! connective springs' ½·dᵀK·d. Masses are lumped (ρ·h·A). Vertices without mass are held.
//!
//! **Newton.** Each iteration solves H·δ = −∇Φ with H = M/Δt² + K, K the exact per-triangle
//! Hessians plus the springs' (positive definite) stiffness, and a backtracking line search
//! halves the step until Φ falls by the Armijo share of ∇Φ·δ. It stops when the largest step of
//! a vertex coordinate is below the tolerance, m. The pattern of H (the free vertices'
//! coordinates, a block per pair that shares a triangle, its upper triangle by column) and its
//! fill-reducing symbolic factorisation are built once per model ([`AssembledSystem::new`]).
//!
//! **Solve.** Compression makes triangle Hessians indefinite, but near a stable equilibrium the
//! assembled H is positive definite, and Newton with it converges fast where Newton with every
//! triangle's Hessian projected to positive semi-definite converges only linearly. So H itself
//! is CG's operator, and the preconditioner is a kept numeric Cholesky factorisation, of an
//! earlier iterate of this or an earlier step: of H itself where its factorisation succeeds
//! (then CG at that iterate converges at once), else of the projected Ĥ (always positive
//! definite; once H is found indefinite in a solve, the rest of that solve factorises only Ĥ).
//! While H changes little, a few triangular solves and products with the assembled H replace a
//! factorisation. When the kept factor no longer preconditions well — CG has not reached
//! [`PCG_RELATIVE_RESIDUAL`]·|∇Φ| in [`PCG_MAX_ITERATIONS`] iterations, or met non-positive
//! curvature — the matrix is factorised afresh at the iterate and CG run again; if it still
//! stops early its iterate is taken, and if it meets non-positive curvature at once the step
//! with the fresh factor, Ĥ⁻¹·(−∇Φ), is. CG stops at the first direction of non-positive
//! curvature with the iterate it has (Steihaug's rule), and every CG iterate from zero is a
//! descent direction, so the line search's contract holds in every case.
//!
//! **Keep or refresh, predicted.** A failed attempt with the kept factor costs about as much as
//! a fresh factorisation, so the kept factor is tried only while the iterate is nearer (the
//! largest coordinate move) to where it was made than a trusted distance: the distance at which
//! it last failed, grown by [`TRUST_GROWTH`] past the distances at which it served. A failure
//! that a fresh factor repeats (the projection's, not the distance's) does not shrink it. The
//! distance depends only on the iterates, so the choice is as deterministic as they are.
//!
//! **Determinism.** The per-triangle Hessians and energies fill fixed slots (in parallel) and are
//! added in slot order; each value of the Newton matrix is gathered on its own (in parallel) from
//! its terms in slot order; the factorisation, the triangular solves and CG run on one thread
//! (faer's parallel kernels, tried, cost more than they saved at this size on a shared machine:
//! docs/accuracy-study.md). The same inputs give the same bits on any number of threads
//! (`tests/convergence.rs` checks 1, 2 and 8).

use super::hessian::{triangle_energy_j, triangle_hessian, triangle_hessian_pair, TriangleHessian};
use super::model::{Scratch, SkinModel, SkinState, StepSummary};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, LltRef, SymbolicCholesky};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, Par};
use nalgebra::Vector3;
use rayon::prelude::*;

/// The residual, as a share of |∇Φ|, to which CG solves each Newton system (an inexact Newton
/// step whose error is far below the Newton iteration's own contraction).
pub const PCG_RELATIVE_RESIDUAL: f64 = 1e-3;
/// CG iterations before the kept factorisation is refreshed: it is when CG's residual falls by
/// less than about (1e-3)^(1/6) ≈ 0.32 an iteration (a triangular solve pair reads the whole
/// factor, so a factor that needs many more CG iterations costs more than a fresh one:
/// docs/accuracy-study.md has the measurements).
pub const PCG_MAX_ITERATIONS: usize = 6;
/// How much farther than a distance at which the kept factor preconditioned well it is trusted
/// next (the trusted distance grows back where the motion slows).
pub const TRUST_GROWTH: f64 = 2.0;
/// Halvings of a Newton step before the line search gives up.
const MAX_HALVINGS: usize = 30;
/// Armijo's share of the predicted decrease.
const ARMIJO: f64 = 1e-4;
/// No entry marker in the per-triangle value map.
const NONE: u32 = u32::MAX;

/// How hard each solve tries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonSettings {
    pub max_iterations: usize,
    /// Newton stops when no vertex coordinate moves more than this in an iteration, m.
    pub tolerance_m: f64,
}

/// What the solver did, summed over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolverCounts {
    /// Solves (steps of backward Euler, or frames of quasi-static equilibrium).
    pub solves: u64,
    pub newton_iterations: u64,
    /// Numeric Cholesky factorisations (the symbolic one is done once per model).
    pub factorizations: u64,
    /// Of those, factorisations of the exact matrix that found it indefinite (the projected one
    /// was factorised instead).
    pub indefinite_factorizations: u64,
    /// Triangular solve pairs with a factorisation (one per preconditioned CG iteration, and
    /// one per direct solve).
    pub linear_solves: u64,
    pub line_search_halvings: u64,
    /// Solves that stopped at the iteration cap before meeting the tolerance.
    pub unconverged: u64,
}

/// Which triangle Hessians an assembly uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Hessian {
    /// Exact (indefinite where triangles are compressed): CG's operator.
    Exact,
    /// Projected to positive semi-definite: the factorised preconditioner.
    Projected,
    /// Both at once (an iteration that refactorises before it tries CG).
    Both,
}

/// How a preconditioned CG solve ended.
enum Cg {
    /// At the residual asked for.
    Converged(Vec<f64>),
    /// At the iteration cap or at non-positive curvature, with an iterate (a descent direction).
    Stopped(Vec<f64>),
    /// No kept factorisation, or non-positive curvature at the first direction.
    Failed,
}

/// The sparse system's structure for one model, and its work buffers.
pub struct AssembledSystem {
    /// Per vertex, its first coordinate's row, or [`NONE`] for a held vertex.
    dof_of_vertex: Vec<u32>,
    free_vertices: Vec<u32>,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// Per value position, where its triangle terms start in [`Self::value_sources`] (the
    /// gather map that lets the values be summed in parallel in the serial order).
    value_source_start: Vec<u32>,
    /// Per value position, its triangle terms as slot·81 + entry, in slot order.
    value_sources: Vec<u32>,
    /// Per value position, its diagonal block's term as free vertex·9 + entry, or [`NONE`].
    value_diagonal_source: Vec<u32>,
    /// Per free vertex, the spring stiffness matrix, N/m, row-major (formed on the first solve).
    spring_stiffness: Vec<[f64; 9]>,
    symbolic: SymbolicCholesky<usize>,
    /// The projected Newton matrix's values (what is factorised).
    values: Vec<f64>,
    /// The exact Newton matrix's values, on the same pattern (CG's operator).
    exact_values: Vec<f64>,
    hessians: Vec<TriangleHessian>,
    /// The projected triangle Hessians where [`Hessian::Both`] forms them.
    projected_hessians: Vec<TriangleHessian>,
    energies: Vec<f64>,
    /// The kept numeric factor's values (the symbolic factor's layout), valid while
    /// `factor_kept`.
    factor_values: Vec<f64>,
    factor_kept: bool,
    /// Work memory of faer's factorisation and solves (sized once `scratch_sized`).
    scratch: MemBuffer,
    scratch_sized: bool,
    /// The free vertices' positions where the kept factorisation was made, m.
    factor_positions_m: Vec<Vector3<f64>>,
    /// How far (the largest coordinate move since the factorisation) the kept factor is trusted
    /// to precondition, m: where the iterate has moved farther, the matrix is factorised afresh
    /// without first trying the kept factor (see [`AssembledSystem::minimize`]).
    trusted_distance_m: f64,
    rhs: Vec<f64>,
    /// −∇Φ at the current Newton iterate (the right-hand side before a solve overwrites it).
    gradient_rhs: Vec<f64>,
    forces: Vec<Vector3<f64>>,
    trial: Vec<Vector3<f64>>,
    pub counts: SolverCounts,
    /// Φ before and after each Newton step the last solve took through its line search, J
    /// (what the tests check falls).
    pub potential_trace_j: Vec<[f64; 2]>,
}

/// Why a system could not be built or solved.
#[derive(Debug, thiserror::Error)]
pub enum AssembledError {
    #[error("the sparse symbolic factorisation failed: {0}")]
    Symbolic(String),
    #[error(
        "the Newton matrix is not positive definite even after a diagonal shift of {shift:.3e} N/m"
    )]
    NotPositiveDefinite { shift: f64 },
}

/// The CSC pattern (column pointers, row indices) of the Newton matrix's upper triangle: a 3×3
/// block per free vertex and per pair of free vertices sharing a triangle.
fn upper_pattern(
    model: &SkinModel,
    dof_of_vertex: &[u32],
    free_vertices: &[u32],
) -> (Vec<usize>, Vec<usize>) {
    let dofs = 3 * free_vertices.len();
    // (column, row) pairs of the upper triangle, sorted: the CSC pattern.
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    let add_block = |pairs: &mut Vec<(u32, u32)>, a: u32, b: u32| {
        for i in 0..3 {
            for k in 0..3 {
                let (r, c) = (a + i, b + k);
                if r <= c {
                    pairs.push((c, r));
                }
            }
        }
    };
    for &v in free_vertices {
        let d = dof_of_vertex[v as usize];
        add_block(&mut pairs, d, d);
    }
    for tri in &model.triangle_vertices {
        for &a in tri {
            for &b in tri {
                let (da, db) = (dof_of_vertex[a as usize], dof_of_vertex[b as usize]);
                if da != NONE && db != NONE {
                    add_block(&mut pairs, da, db);
                }
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut col_ptr = vec![0usize; dofs + 1];
    for &(c, _) in &pairs {
        col_ptr[c as usize + 1] += 1;
    }
    for c in 0..dofs {
        col_ptr[c + 1] += col_ptr[c];
    }
    let row_idx: Vec<usize> = pairs.iter().map(|&(_, r)| r as usize).collect();
    (col_ptr, row_idx)
}

impl AssembledSystem {
    /// The pattern and symbolic factorisation of `model`'s Newton matrix.
    pub fn new(model: &SkinModel) -> Result<AssembledSystem, AssembledError> {
        let n = model.vertex_count();
        let mut dof_of_vertex = vec![NONE; n];
        let mut free_vertices = Vec::new();
        for (j, dof) in dof_of_vertex.iter_mut().enumerate() {
            if model.lumped_mass_kg[j] > 0.0 {
                *dof = 3 * free_vertices.len() as u32;
                free_vertices.push(j as u32);
            }
        }
        let dofs = 3 * free_vertices.len();
        let (col_ptr, row_idx) = upper_pattern(model, &dof_of_vertex, &free_vertices);
        let position = |r: u32, c: u32| -> u32 {
            if r > c {
                return NONE;
            }
            let rows = &row_idx[col_ptr[c as usize]..col_ptr[c as usize + 1]];
            let at = rows
                .binary_search(&(r as usize))
                .expect("every block of the pattern was added");
            (col_ptr[c as usize] + at) as u32
        };
        // Per triangle, where each entry (3a + i, 3b + k) of its Hessian adds into the values
        // (the upper triangle only; NONE elsewhere); per free vertex, its diagonal block's.
        let triangle_entries: Vec<[u32; 81]> = model
            .triangle_vertices
            .iter()
            .map(|tri| {
                let mut entries = [NONE; 81];
                for a in 0..3 {
                    for b in 0..3 {
                        let (da, db) = (
                            dof_of_vertex[tri[a] as usize],
                            dof_of_vertex[tri[b] as usize],
                        );
                        if da == NONE || db == NONE {
                            continue;
                        }
                        for i in 0..3 {
                            for k in 0..3 {
                                entries[(3 * a + i) * 9 + 3 * b + k] =
                                    position(da + i as u32, db + k as u32);
                            }
                        }
                    }
                }
                entries
            })
            .collect();
        let diagonal_entries: Vec<[u32; 9]> = free_vertices
            .iter()
            .map(|&v| {
                let d = dof_of_vertex[v as usize];
                let mut entries = [NONE; 9];
                for i in 0..3 {
                    for k in 0..3 {
                        entries[3 * i + k] = position(d + i as u32, d + k as u32);
                    }
                }
                entries
            })
            .collect();
        let symbolic = factorize_symbolic_cholesky(
            SymbolicSparseColMatRef::new_checked(dofs, dofs, &col_ptr, None, &row_idx),
            faer::Side::Upper,
            Default::default(),
            Default::default(),
        )
        .map_err(|e| AssembledError::Symbolic(format!("{e:?}")))?;
        let nonzeros = row_idx.len();
        let (value_source_start, value_sources) = gather_map(&triangle_entries, nonzeros);
        let mut value_diagonal_source = vec![NONE; nonzeros];
        for (k, entries) in diagonal_entries.iter().enumerate() {
            for (e, &at) in entries.iter().enumerate() {
                if at != NONE {
                    value_diagonal_source[at as usize] = (9 * k + e) as u32;
                }
            }
        }
        let factor_values = vec![0.0; symbolic.len_val()];
        Ok(AssembledSystem {
            dof_of_vertex,
            free_vertices,
            col_ptr,
            row_idx,
            value_source_start,
            value_sources,
            value_diagonal_source,
            spring_stiffness: Vec::new(),
            symbolic,
            values: vec![0.0; nonzeros],
            exact_values: vec![0.0; nonzeros],
            hessians: vec![TriangleHessian::zeros(); model.triangle_vertices.len()],
            projected_hessians: Vec::new(),
            energies: vec![0.0; model.triangle_vertices.len()],
            factor_values,
            factor_kept: false,
            scratch: MemBuffer::new(faer::dyn_stack::StackReq::EMPTY),
            scratch_sized: false,
            factor_positions_m: Vec::new(),
            trusted_distance_m: f64::INFINITY,
            rhs: vec![0.0; dofs],
            gradient_rhs: vec![0.0; dofs],
            forces: vec![Vector3::zeros(); n],
            trial: vec![Vector3::zeros(); n],
            counts: SolverCounts::default(),
            potential_trace_j: Vec::new(),
        })
    }

    /// Unknowns of the system (three per free vertex).
    pub fn unknowns(&self) -> usize {
        self.rhs.len()
    }

    /// Non-zeros of the upper triangle of the Newton matrix.
    pub fn nonzeros(&self) -> usize {
        self.row_idx.len()
    }

    /// Φ at `positions`: inertia (when given: masses over Δt² and x̂) plus strain and spring
    /// energy, J. Per-triangle terms are formed in parallel and summed in slot order.
    pub fn potential_j(
        &mut self,
        model: &SkinModel,
        positions: &[Vector3<f64>],
        contractions: &[f64],
        inertia: Option<(&[Vector3<f64>], f64)>,
    ) -> f64 {
        let energy = |(slot, e): (usize, &mut f64)| {
            let t = model.triangle_vertices[slot];
            *e = triangle_energy_j(
                &model.triangle_rest[slot],
                &t.map(|v| positions[v as usize]),
            );
        };
        if self.energies.len() >= PARALLEL_FROM {
            self.energies
                .par_iter_mut()
                .with_min_len(CHUNK)
                .enumerate()
                .for_each(energy);
        } else {
            self.energies.iter_mut().enumerate().for_each(energy);
        }
        let mut total = 0.0;
        for e in &self.energies {
            total += e;
        }
        for &v in &self.free_vertices {
            let j = v as usize;
            let d = model.spring_target(j, contractions) - positions[j];
            total += 0.5 * model.spring_force(j, positions[j], contractions).dot(&d);
            if let Some((predicted, dt_s)) = inertia {
                total +=
                    0.5 * model.lumped_mass_kg[j] * (positions[j] - predicted[j]).norm_squared()
                        / (dt_s * dt_s);
            }
        }
        total
    }

    /// The Newton matrix at `positions`: triangle Hessians (`Hessian::Projected` into the
    /// values that are factorised, `Hessian::Exact` into CG's operator, `Hessian::Both` into
    /// each), springs, and `mass_scale`·M on the diagonal (1/Δt², or 0 for equilibrium).
    fn assemble(
        &mut self,
        model: &SkinModel,
        positions: &[Vector3<f64>],
        mass_scale: f64,
        kind: Hessian,
    ) {
        let corners = |slot: usize| model.triangle_vertices[slot].map(|v| positions[v as usize]);
        let parallel = self.hessians.len() >= PARALLEL_FROM;
        if kind == Hessian::Both {
            self.projected_hessians
                .resize(self.hessians.len(), TriangleHessian::zeros());
            let pair = |(slot, (exact, projected)): (
                usize,
                (&mut TriangleHessian, &mut TriangleHessian),
            )| {
                (*exact, *projected) =
                    triangle_hessian_pair(&model.triangle_rest[slot], &corners(slot));
            };
            if parallel {
                self.hessians
                    .par_iter_mut()
                    .zip(&mut self.projected_hessians)
                    .with_min_len(CHUNK)
                    .enumerate()
                    .for_each(pair);
            } else {
                self.hessians
                    .iter_mut()
                    .zip(&mut self.projected_hessians)
                    .enumerate()
                    .for_each(pair);
            }
        } else {
            let projected = kind == Hessian::Projected;
            let hessian = |(slot, h): (usize, &mut TriangleHessian)| {
                *h = triangle_hessian(&model.triangle_rest[slot], &corners(slot), projected);
            };
            if parallel {
                self.hessians
                    .par_iter_mut()
                    .with_min_len(CHUNK)
                    .enumerate()
                    .for_each(hessian);
            } else {
                self.hessians.iter_mut().enumerate().for_each(hessian);
            }
        }
        // Each value is its diagonal block's term (springs and masses) and then its triangles'
        // terms in slot order, the same sum on any number of threads.
        let value_at = |at: usize, hessians: &[TriangleHessian]| {
            let mut value = 0.0;
            let diagonal_source = self.value_diagonal_source[at];
            if diagonal_source != NONE {
                let (k, e) = (diagonal_source as usize / 9, diagonal_source as usize % 9);
                let mass = if e % 4 == 0 {
                    model.lumped_mass_kg[self.free_vertices[k] as usize] * mass_scale
                } else {
                    0.0
                };
                value += self.spring_stiffness[k][e] + mass;
            }
            let sources =
                self.value_source_start[at] as usize..self.value_source_start[at + 1] as usize;
            for &source in &self.value_sources[sources] {
                let (slot, e) = (source as usize / 81, source as usize % 81);
                value += hessians[slot][(e / 9, e % 9)];
            }
            value
        };
        let gather = |values: &mut [f64], hessians: &[TriangleHessian]| {
            if parallel {
                values
                    .par_iter_mut()
                    .with_min_len(8 * CHUNK)
                    .enumerate()
                    .for_each(|(at, v)| *v = value_at(at, hessians));
            } else {
                for (at, v) in values.iter_mut().enumerate() {
                    *v = value_at(at, hessians);
                }
            }
        };
        match kind {
            Hessian::Exact => gather(&mut self.exact_values, &self.hessians),
            Hessian::Projected => gather(&mut self.values, &self.hessians),
            Hessian::Both => {
                gather(&mut self.exact_values, &self.hessians);
                gather(&mut self.values, &self.projected_hessians);
            }
        }
    }

    /// Factorises the values, shifting the diagonal where rounding leaves a singular matrix.
    fn factorize(&mut self) -> Result<(), AssembledError> {
        let dofs = self.rhs.len();
        let mut shift = 0.0;
        let largest = (0..dofs)
            .map(|c| self.values[self.col_ptr[c + 1] - 1].abs())
            .fold(0.0, f64::max);
        for _ in 0..4 {
            if shift > 0.0 {
                for c in 0..dofs {
                    // The diagonal is the last entry of each column of the upper triangle.
                    self.values[self.col_ptr[c + 1] - 1] += shift;
                }
            }
            if self.factorize_values(false) {
                return Ok(());
            }
            shift = if shift == 0.0 {
                1e-10 * largest.max(1e-30)
            } else {
                shift * 1e3
            };
        }
        Err(AssembledError::NotPositiveDefinite { shift })
    }

    /// Factorises the exact Newton matrix; false where it is not positive definite (counted).
    fn factorize_exact(&mut self) -> bool {
        let factorized = self.factorize_values(true);
        if !factorized {
            self.counts.indefinite_factorizations += 1;
        }
        factorized
    }

    /// The numeric factorisation of the exact or the projected values into the kept factor;
    /// false (and no factor kept) where the matrix is not positive definite. The factor's
    /// values and work memory are kept between factorisations (no allocation per refresh).
    fn factorize_values(&mut self, exact: bool) -> bool {
        let dofs = self.rhs.len();
        let par = self.prepare_scratch();
        let symbolic =
            SymbolicSparseColMatRef::new_checked(dofs, dofs, &self.col_ptr, None, &self.row_idx);
        let values = if exact {
            &self.exact_values
        } else {
            &self.values
        };
        let matrix = SparseColMatRef::new(symbolic, values);
        self.counts.factorizations += 1;
        self.factor_kept = self
            .symbolic
            .factorize_numeric_llt(
                &mut self.factor_values,
                matrix,
                faer::Side::Upper,
                LltRegularization::default(),
                par,
                MemStack::new(&mut self.scratch),
                Default::default(),
            )
            .is_ok();
        self.factor_kept
    }

    /// The parallelism faer runs with (one thread), with the work memory sized for it.
    fn prepare_scratch(&mut self) -> Par {
        let par = Par::Seq;
        if !self.scratch_sized {
            let needed = self
                .symbolic
                .factorize_numeric_llt_scratch::<f64>(par, Default::default())
                .or(self.symbolic.solve_in_place_scratch::<f64>(1, par));
            self.scratch = MemBuffer::new(needed);
            self.scratch_sized = true;
        }
        par
    }

    /// `values` ← L⁻ᵀ·L⁻¹·`values` with the kept factor (nothing without one), counted.
    fn solve_with_factor(&mut self, values: &mut [f64]) {
        if self.factor_kept {
            let par = self.prepare_scratch();
            let dofs = values.len();
            LltRef::<usize, f64>::new(&self.symbolic, &self.factor_values)
                .solve_in_place_with_conj(
                    Conj::No,
                    faer::MatMut::from_column_major_slice_mut(values, dofs, 1),
                    par,
                    MemStack::new(&mut self.scratch),
                );
        }
        self.counts.linear_solves += 1;
    }

    /// Minimises Φ from `positions` (updated in place); returns the summary at the result.
    /// `inertia` is (x̂, Δt) for backward Euler, `None` for equilibrium.
    pub fn minimize(
        &mut self,
        model: &SkinModel,
        positions: &mut [Vector3<f64>],
        scratch: &mut Scratch,
        contractions: &[f64],
        inertia: Option<(&[Vector3<f64>], f64)>,
        settings: &NewtonSettings,
    ) -> Result<(), AssembledError> {
        self.counts.solves += 1;
        let mass_scale = inertia.map_or(0.0, |(_, dt_s)| 1.0 / (dt_s * dt_s));
        let mut forces = std::mem::take(&mut self.forces);
        let mut trial = std::mem::take(&mut self.trial);
        let mut gradient_rhs = std::mem::take(&mut self.gradient_rhs);
        if self.spring_stiffness.is_empty() {
            self.spring_stiffness = self.spring_matrices(model, contractions);
        }
        let (mut converged, mut result) = (false, Ok(()));
        // Whether a refresh tries the exact matrix first (until it is found indefinite).
        let mut exact_allowed = true;
        // Φ at the current iterate, once known (the accepted trial's value).
        let mut potential: Option<f64> = None;
        self.potential_trace_j.clear();
        for _ in 0..settings.max_iterations {
            self.counts.newton_iterations += 1;
            model.forces_into(positions, contractions, scratch, &mut forces);
            self.minus_gradient_into_rhs(model, positions, &forces, inertia);
            gradient_rhs.clone_from(&self.rhs);
            // The exact H at this iterate is CG's operator; the projected one is factorised
            // afresh here when the kept factor no longer preconditions it well.
            let moved_m = self.distance_from_factor_m(positions);
            let kept_tried = moved_m < self.trusted_distance_m;
            // Predicted to refactorise the projected matrix: both Hessians in one pass.
            let hessians = if kept_tried || exact_allowed {
                Hessian::Exact
            } else {
                Hessian::Both
            };
            self.assemble(model, positions, mass_scale, hessians);
            let mut outcome = if kept_tried {
                self.preconditioned_solve(&gradient_rhs)
            } else {
                Cg::Failed
            };
            if kept_tried && matches!(outcome, Cg::Converged(_)) {
                self.trusted_distance_m = self.trusted_distance_m.max(TRUST_GROWTH * moved_m);
            }
            if !matches!(outcome, Cg::Converged(_)) {
                let trusted_before = self.trusted_distance_m;
                if kept_tried {
                    self.trusted_distance_m = moved_m;
                }
                let refreshed =
                    self.refresh_factor(model, positions, mass_scale, hessians, &mut exact_allowed);
                if let Err(e) = refreshed {
                    result = Err(e);
                    break;
                }
                outcome = self.preconditioned_solve(&gradient_rhs);
                if kept_tried && !matches!(outcome, Cg::Converged(_)) {
                    // A fresh factor fails as well: the projection, not the distance, is at
                    // fault, and the failure says nothing about how far the factor carries.
                    self.trusted_distance_m = trusted_before;
                }
            }
            let step = match outcome {
                Cg::Converged(step) | Cg::Stopped(step) => step,
                Cg::Failed => {
                    // Negative curvature at CG's first direction: the projected Newton step.
                    self.rhs.copy_from_slice(&gradient_rhs);
                    self.solve_rhs()
                }
            };
            let step_m = step.iter().fold(0.0f64, |m, s| m.max(s.abs()));
            if step_m <= settings.tolerance_m {
                // Below the tolerance: take it and stop (Φ's change is at its rounding here).
                positions_copy(positions, &mut trial);
                self.apply(positions, &trial, &step, 1.0);
                converged = true;
                break;
            }
            let slope: f64 = -step
                .iter()
                .zip(&gradient_rhs)
                .map(|(s, g)| s * g)
                .sum::<f64>();
            let start = match potential {
                Some(value) => value,
                None => self.potential_j(model, positions, contractions, inertia),
            };
            let searched = self.search_line(
                model,
                positions,
                &mut trial,
                &step,
                (start, slope),
                contractions,
                inertia,
            );
            let Some((end, lambda)) = searched else {
                // No step along δ lowers Φ: at its rounding floor.
                converged = true;
                break;
            };
            positions.copy_from_slice(&trial);
            potential = Some(end);
            self.potential_trace_j.push([start, end]);
            if lambda * step_m <= settings.tolerance_m {
                converged = true;
                break;
            }
        }
        if !converged {
            self.counts.unconverged += 1;
        }
        self.forces = forces;
        self.trial = trial;
        self.gradient_rhs = gradient_rhs;
        result
    }

    /// A fresh factor at `positions`: the exact matrix's while `exact_allowed` (cleared once it
    /// is found indefinite), else the projected one's (assembled here unless `assembled`
    /// already holds it).
    fn refresh_factor(
        &mut self,
        model: &SkinModel,
        positions: &[Vector3<f64>],
        mass_scale: f64,
        assembled: Hessian,
        exact_allowed: &mut bool,
    ) -> Result<(), AssembledError> {
        if !(*exact_allowed && self.factorize_exact()) {
            *exact_allowed = false;
            if assembled == Hessian::Exact {
                self.assemble(model, positions, mass_scale, Hessian::Projected);
            }
            self.factorize()?;
        }
        self.keep_factor_positions(positions);
        Ok(())
    }

    /// The right-hand side as −∇Φ at `positions`, from the model's `forces` there and the
    /// inertia term of backward Euler where there is one.
    fn minus_gradient_into_rhs(
        &mut self,
        model: &SkinModel,
        positions: &[Vector3<f64>],
        forces: &[Vector3<f64>],
        inertia: Option<(&[Vector3<f64>], f64)>,
    ) {
        for (k, &v) in self.free_vertices.iter().enumerate() {
            let j = v as usize;
            let mut minus_gradient = forces[j];
            if let Some((predicted, dt_s)) = inertia {
                minus_gradient -=
                    (positions[j] - predicted[j]) * (model.lumped_mass_kg[j] / (dt_s * dt_s));
            }
            for a in 0..3 {
                self.rhs[3 * k + a] = minus_gradient[a];
            }
        }
    }

    /// Backtracking along `step` from `positions` (Φ = `start`, directional derivative
    /// `slope`): the first halving that satisfies Armijo, as (Φ there, the step's fraction),
    /// left in `trial`; `None` when no halving lowers Φ.
    #[allow(clippy::too_many_arguments)]
    fn search_line(
        &mut self,
        model: &SkinModel,
        positions: &[Vector3<f64>],
        trial: &mut Vec<Vector3<f64>>,
        step: &[f64],
        (start, slope): (f64, f64),
        contractions: &[f64],
        inertia: Option<(&[Vector3<f64>], f64)>,
    ) -> Option<(f64, f64)> {
        let mut lambda = 1.0;
        for _ in 0..MAX_HALVINGS {
            positions_copy(positions, trial);
            self.apply(trial, positions, step, lambda);
            let value = self.potential_j(model, trial, contractions, inertia);
            // Strictly lower as well: at Φ's rounding floor the Armijo bound reads Φ itself.
            if value < start && value <= start + ARMIJO * lambda * slope {
                return Some((value, lambda));
            }
            self.counts.line_search_halvings += 1;
            lambda *= 0.5;
        }
        None
    }

    /// H·x for the exact Newton matrix (the upper triangle by column, mirrored), into `out`.
    fn multiply_into(&self, x: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for c in 0..x.len() {
            let (mut column_sum, xc) = (0.0, x[c]);
            for at in self.col_ptr[c]..self.col_ptr[c + 1] {
                let (r, value) = (self.row_idx[at], self.exact_values[at]);
                out[r] += value * xc;
                if r != c {
                    column_sum += value * x[r];
                }
            }
            out[c] += column_sum;
        }
    }

    /// The kept factorisation applied to `residual`, into `out` (a triangular solve pair).
    fn precondition_into(&mut self, residual: &[f64], out: &mut [f64]) {
        out.copy_from_slice(residual);
        self.solve_with_factor(out);
    }

    /// H⁻¹·`rhs` for the exact H by conjugate gradients preconditioned with the kept
    /// factorisation of a projected H, to [`PCG_RELATIVE_RESIDUAL`]·|rhs| within
    /// [`PCG_MAX_ITERATIONS`]. Where H is not positive definite CG stops at the first direction
    /// of non-positive curvature (Steihaug's rule) with the iterate it has, a descent direction.
    fn preconditioned_solve(&mut self, rhs: &[f64]) -> Cg {
        if !self.factor_kept {
            return Cg::Failed;
        }
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let dofs = rhs.len();
        let target = PCG_RELATIVE_RESIDUAL * dot(rhs, rhs).sqrt();
        let mut solution = vec![0.0; dofs];
        let mut residual = rhs.to_vec();
        let mut preconditioned = vec![0.0; dofs];
        let mut product = vec![0.0; dofs];
        self.precondition_into(&residual, &mut preconditioned);
        let mut direction = preconditioned.clone();
        let mut rz = dot(&residual, &preconditioned);
        for iteration in 0..PCG_MAX_ITERATIONS {
            self.multiply_into(&direction, &mut product);
            let curvature = dot(&direction, &product);
            if curvature <= 0.0 || !curvature.is_finite() {
                return if iteration == 0 {
                    Cg::Failed
                } else {
                    Cg::Stopped(solution)
                };
            }
            let alpha = rz / curvature;
            for k in 0..dofs {
                solution[k] += alpha * direction[k];
                residual[k] -= alpha * product[k];
            }
            if dot(&residual, &residual).sqrt() <= target {
                return Cg::Converged(solution);
            }
            self.precondition_into(&residual, &mut preconditioned);
            let rz_next = dot(&residual, &preconditioned);
            let beta = rz_next / rz;
            rz = rz_next;
            for k in 0..dofs {
                direction[k] = preconditioned[k] + beta * direction[k];
            }
        }
        Cg::Stopped(solution)
    }

    /// −H⁻¹·∇Φ from the right-hand side (which it consumes).
    fn solve_rhs(&mut self) -> Vec<f64> {
        let dofs = self.rhs.len();
        let mut step = std::mem::take(&mut self.rhs);
        self.solve_with_factor(&mut step);
        self.rhs = vec![0.0; dofs];
        step
    }

    /// `out` = `base` + λ·δ on the free vertices.
    fn apply(&self, out: &mut [Vector3<f64>], base: &[Vector3<f64>], step: &[f64], lambda: f64) {
        for (k, &v) in self.free_vertices.iter().enumerate() {
            let j = v as usize;
            out[j] = base[j] + Vector3::new(step[3 * k], step[3 * k + 1], step[3 * k + 2]) * lambda;
        }
    }

    /// Forgets the kept factorisation (the next solve factorises afresh).
    pub fn forget_factorization(&mut self) {
        self.factor_kept = false;
        self.factor_positions_m.clear();
        self.trusted_distance_m = f64::INFINITY;
    }

    /// The largest move of a free vertex coordinate from where the kept factorisation was made,
    /// m (infinite without one).
    fn distance_from_factor_m(&self, positions: &[Vector3<f64>]) -> f64 {
        if !self.factor_kept || self.factor_positions_m.is_empty() {
            return f64::INFINITY;
        }
        self.free_vertices
            .iter()
            .zip(&self.factor_positions_m)
            .map(|(&v, kept)| (positions[v as usize] - kept).amax())
            .fold(0.0, f64::max)
    }

    /// Remembers where the kept factorisation was made.
    fn keep_factor_positions(&mut self, positions: &[Vector3<f64>]) {
        self.factor_positions_m.clear();
        self.factor_positions_m
            .extend(self.free_vertices.iter().map(|&v| positions[v as usize]));
    }

    /// Each free vertex's spring stiffness, N/m, row-major. The spring is linear,
    /// f(x) = K·(target − x), so K·eᵢ is the force at target − eᵢ (where the force is zero at
    /// the target itself); the contractions only move the target.
    fn spring_matrices(&self, model: &SkinModel, contractions: &[f64]) -> Vec<[f64; 9]> {
        self.free_vertices
            .iter()
            .map(|&v| {
                let j = v as usize;
                let target = model.spring_target(j, contractions);
                let mut k = [0.0; 9];
                for i in 0..3 {
                    let column = model.spring_force(j, target - Vector3::ith(i, 1.0), contractions);
                    for r in 0..3 {
                        k[3 * r + i] = column[r];
                    }
                }
                k
            })
            .collect()
    }

    /// Which unknowns vertex j has (`None` for a held vertex).
    pub fn unknowns_of(&self, j: usize) -> Option<usize> {
        (self.dof_of_vertex[j] != NONE).then_some(self.dof_of_vertex[j] as usize)
    }
}

/// Triangles per work unit and the size from which Hessians and energies are formed in
/// parallel (as for the forces).
const CHUNK: usize = 1024;
const PARALLEL_FROM: usize = 8192;

/// Per value position, its triangles' terms (slot·81 + entry) in slot order, as start offsets
/// and a flat list: the map by which each value is summed on its own.
fn gather_map(triangle_entries: &[[u32; 81]], nonzeros: usize) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; nonzeros + 1];
    for entries in triangle_entries {
        for &at in entries.iter().filter(|&&at| at != NONE) {
            start[at as usize + 1] += 1;
        }
    }
    for at in 0..nonzeros {
        start[at + 1] += start[at];
    }
    let mut next = start.clone();
    let mut sources = vec![0u32; start[nonzeros] as usize];
    for (slot, entries) in triangle_entries.iter().enumerate() {
        for (e, &at) in entries.iter().enumerate() {
            if at != NONE {
                sources[next[at as usize] as usize] = (81 * slot + e) as u32;
                next[at as usize] += 1;
            }
        }
    }
    (start, sources)
}

/// Copies `positions` into `out` and returns it.
fn positions_copy<'a>(
    positions: &[Vector3<f64>],
    out: &'a mut Vec<Vector3<f64>>,
) -> &'a [Vector3<f64>] {
    out.clear();
    out.extend_from_slice(positions);
    out
}

/// One backward-Euler step of `dt_s` by assembled Newton.
pub fn assembled_step(
    model: &SkinModel,
    system: &mut AssembledSystem,
    state: &mut SkinState,
    scratch: &mut Scratch,
    contractions: &[f64],
    dt_s: f64,
    settings: &NewtonSettings,
) -> Result<StepSummary, AssembledError> {
    let predicted: Vec<Vector3<f64>> = state
        .positions_m
        .iter()
        .zip(&state.velocities_m_s)
        .map(|(x, v)| x + v * dt_s)
        .collect();
    let mut positions = predicted.clone();
    system.minimize(
        model,
        &mut positions,
        scratch,
        contractions,
        Some((&predicted, dt_s)),
        settings,
    )?;
    let damping = model.damping_factors(scratch, dt_s);
    for j in 0..model.vertex_count() {
        if model.lumped_mass_kg[j] <= 0.0 {
            continue;
        }
        let v = (positions[j] - state.positions_m[j]) / dt_s;
        state.positions_m[j] = positions[j];
        state.velocities_m_s[j] = v * damping[j];
    }
    Ok(model.respond_into(&state.positions_m, scratch))
}

/// Equilibrium with the muscles at `contractions`, from the current positions; velocities zero.
pub fn quasi_static_step(
    model: &SkinModel,
    system: &mut AssembledSystem,
    state: &mut SkinState,
    scratch: &mut Scratch,
    contractions: &[f64],
    settings: &NewtonSettings,
) -> Result<StepSummary, AssembledError> {
    system.minimize(
        model,
        &mut state.positions_m,
        scratch,
        contractions,
        None,
        settings,
    )?;
    state
        .velocities_m_s
        .iter_mut()
        .for_each(|v| *v = Vector3::zeros());
    Ok(model.respond_into(&state.positions_m, scratch))
}

//! The membrane's strain energy and its exact second derivative, one triangle at a time: what
//! the assembled implicit solver ([`super::assembled`]) needs beyond the kernels' forces.
//!
//! The kernels ([`super::kernels`]) compute the forces as the exact gradient of an energy; this
//! module writes that energy and its Hessian down for the same triangle, in the same units
//! (corner positions, m; energy, J; stiffness, N/m), so that −∇W is the kernels' force and
//! ∂²W/∂x² its derivative (`tests/skin.rs` checks both against finite differences).
//!
//! - **Law.** w(ε) = ∫₀^ε σ: E1·ε²/2 up to the knee ε_t, then E1·ε_t²/2 + E1·ε_t·(|ε| − ε_t) +
//!   E2·(|ε| − ε_t)²/2, times κ for ε < 0 (σ = w′ is [`Law::stress_pa`], w″ its tangent).
//! - **Rosette.** W = h·A₀·Σᵢ w(λᵢ(E)), E = ½(FᵀF − I). The stress S = Σ w′(λᵢ)·vᵢvᵢᵀ varies as
//!   dS = Σ w″(λᵢ)(vᵢᵀ dE vᵢ)·vᵢvᵢᵀ + (w′(λ₁) − w′(λ₂))/(λ₁ − λ₂)·(v₁ᵀ dE v₂)·(v₁v₂ᵀ + v₂v₁ᵀ)
//!   (the divided difference becomes w″ when the strains meet), and dP = dF·S + F·dS for the
//!   first Piola stress P = F·S, whose h·A₀·P·D⁻ᵀ is the gradient on corners 1 and 2.
//! - **Principal.** W = h·A₀·[w(λ − 1) + w(1/λ − 1)], λ = |s|/L with s = Q′ − P′ = Σ g_c·x_c
//!   linear in the corners; below [`CRUSH_STRETCH`] W continues as its tangent parabola. In s:
//!   H = h·A₀·[W″·uuᵀ/L² + W′·(I − uuᵀ)/(L·|s|)], u = s/|s|; in x, g_c·g_d·H. A stabilised
//!   triangle adds its membrane term's energy and Hessian, a rosette's with w·h·A₀.
//!
//! **Projection.** Compression makes both Hessians indefinite (the geometric term of a
//! compressed triangle, the across-segment term of a shortened segment). Newton needs a descent
//! direction, so [`project_psd`] clamps negative eigenvalues to zero (for the principal measure
//! the two eigen-directions are known and the clamp is done in closed form; for the rosette the
//! matrix splits into an out-of-plane 2×2 and an in-plane 4×4 block, projected apart, and a
//! triangle stretched both ways is semi-definite as it is and not projected at all). A collapsed triangle
//! has no force and no stiffness.

use super::kernel::TriangleRest;
use super::kernels::law::alive;
use super::kernels::{symmetric_eigen, Law, PrincipalRest, RosetteRest, CRUSH_STRETCH};
use nalgebra::{Matrix3, SMatrix, Vector3};

/// A triangle's Hessian, `[corner][axis]` by `[corner][axis]`: entry (3a + i, 3b + k).
pub type TriangleHessian = SMatrix<f64, 9, 9>;

/// The strain energy per unit rest volume of one principal axis, J/m³ (the integral of
/// [`Law::stress_pa`]).
pub fn law_energy(law: &Law<f64>, strain: f64) -> f64 {
    let magnitude = strain.abs();
    let t = law.transition_strain;
    let energy = if magnitude <= t {
        0.5 * law.e1_pa * magnitude * magnitude
    } else {
        let past = magnitude - t;
        0.5 * law.e1_pa * t * t + law.e1_pa * t * past + 0.5 * law.e2_pa * past * past
    };
    if strain >= 0.0 {
        energy
    } else {
        energy * law.compression_factor
    }
}

/// The triangle's strain energy at corner positions `x`, J (0 for a collapsed triangle).
pub fn triangle_energy_j(rest: &TriangleRest, x: &[Vector3<f64>; 3]) -> f64 {
    let corners = corners_of(x);
    if !alive::<f64>(&corners) {
        return 0.0;
    }
    if let Some(rosette) = rest.rosette_rest() {
        rosette_energy_j(&rosette, x)
    } else if let Some(principal) = rest.principal_rest() {
        let segment = segment_of(&principal, x);
        let stretch = segment.norm() / principal.rest_segment_m;
        principal.thickness_area_m3 * principal_energy(&principal.law, stretch)
            + stabiliser_of(&principal).map_or(0.0, |membrane| rosette_energy_j(&membrane, x))
    } else {
        0.0
    }
}

fn rosette_energy_j(rosette: &RosetteRest<f64>, x: &[Vector3<f64>; 3]) -> f64 {
    let (fa, fb) = deformation_columns(rosette, x);
    let (l1, l2, _) = green_strain_eigen(fa, fb);
    rosette.thickness_area_m3 * (law_energy(&rosette.law, l1) + law_energy(&rosette.law, l2))
}

/// A stabilised principal triangle's membrane term as a rosette of its own (w·h·A₀).
fn stabiliser_of(principal: &PrincipalRest<f64>) -> Option<RosetteRest<f64>> {
    (principal.stabiliser_thickness_area_m3 > 0.0).then_some(RosetteRest {
        rest_inverse: principal.stabiliser_rest_inverse,
        thickness_area_m3: principal.stabiliser_thickness_area_m3,
        law: principal.law,
    })
}

/// A rosette's 9×9 Hessian, projected where asked and not semi-definite as it is.
fn rosette_hessian(
    rosette: &RosetteRest<f64>,
    x: &[Vector3<f64>; 3],
    projected: bool,
) -> TriangleHessian {
    let (edges, stretched) = rosette_edge_hessian(rosette, x);
    let edges = if projected && !stretched {
        project_rosette_psd(edges, x)
    } else {
        edges
    };
    expand_edges(&edges)
}

/// The triangle's exact Hessian of its energy at `x`, N/m (zero for a collapsed triangle);
/// `projected` clamps it to positive semi-definite.
pub fn triangle_hessian(
    rest: &TriangleRest,
    x: &[Vector3<f64>; 3],
    projected: bool,
) -> TriangleHessian {
    let corners = corners_of(x);
    if !alive::<f64>(&corners) {
        return TriangleHessian::zeros();
    }
    if let Some(rosette) = rest.rosette_rest() {
        rosette_hessian(&rosette, x, projected)
    } else if let Some(principal) = rest.principal_rest() {
        // The stabilised sum is projected term by term: a sum of semi-definite matrices is one.
        let hessian = principal_hessian(&principal, x, projected);
        match stabiliser_of(&principal) {
            Some(membrane) => hessian + rosette_hessian(&membrane, x, projected),
            None => hessian,
        }
    } else {
        TriangleHessian::zeros()
    }
}

/// The exact and the projected Hessian of [`triangle_hessian`] at once (the same bits as its two
/// calls), the shared terms formed once: what a Newton iteration that refactorises needs.
pub fn triangle_hessian_pair(
    rest: &TriangleRest,
    x: &[Vector3<f64>; 3],
) -> (TriangleHessian, TriangleHessian) {
    let corners = corners_of(x);
    if !alive::<f64>(&corners) {
        return (TriangleHessian::zeros(), TriangleHessian::zeros());
    }
    if let Some(rosette) = rest.rosette_rest() {
        rosette_hessian_pair(&rosette, x)
    } else if let Some(principal) = rest.principal_rest() {
        let (exact, projected) = principal_hessian_pair(&principal, x);
        match stabiliser_of(&principal) {
            Some(membrane) => {
                let (membrane_exact, membrane_projected) = rosette_hessian_pair(&membrane, x);
                (exact + membrane_exact, projected + membrane_projected)
            }
            None => (exact, projected),
        }
    } else {
        (TriangleHessian::zeros(), TriangleHessian::zeros())
    }
}

/// [`rosette_hessian`] exact and projected.
fn rosette_hessian_pair(
    rosette: &RosetteRest<f64>,
    x: &[Vector3<f64>; 3],
) -> (TriangleHessian, TriangleHessian) {
    let (edges, stretched) = rosette_edge_hessian(rosette, x);
    let exact = expand_edges(&edges);
    if stretched {
        (exact, exact)
    } else {
        (exact, expand_edges(&project_rosette_psd(edges, x)))
    }
}

/// The projected Hessian by the whole 6×6 edge matrix's eigen-decomposition, for every rosette
/// triangle (principal ones as [`triangle_hessian`]): the reference the split projection that
/// [`triangle_hessian`] uses is tested against.
pub fn triangle_hessian_by_full_projection(
    rest: &TriangleRest,
    x: &[Vector3<f64>; 3],
) -> TriangleHessian {
    match rest.rosette_rest() {
        Some(rosette) if alive::<f64>(&corners_of(x)) => {
            expand_edges(&project_psd(rosette_edge_hessian(&rosette, x).0))
        }
        _ => triangle_hessian(rest, x, true),
    }
}

fn corners_of(x: &[Vector3<f64>; 3]) -> [[f64; 3]; 3] {
    x.map(|p| [p.x, p.y, p.z])
}

/// F's columns, F = [e₁ e₂]·D⁻¹.
fn deformation_columns(
    rest: &RosetteRest<f64>,
    x: &[Vector3<f64>; 3],
) -> (Vector3<f64>, Vector3<f64>) {
    let (e1, e2) = (x[1] - x[0], x[2] - x[0]);
    let [d00, d10, d01, d11] = rest.rest_inverse;
    (e1 * d00 + e2 * d10, e1 * d01 + e2 * d11)
}

/// E = ½(FᵀF − I)'s eigenvalues (larger first) and the unit eigenvector of the larger.
fn green_strain_eigen(fa: Vector3<f64>, fb: Vector3<f64>) -> (f64, f64, [f64; 2]) {
    symmetric_eigen(
        0.5 * (fa.dot(&fa) - 1.0),
        0.5 * fa.dot(&fb),
        0.5 * (fb.dot(&fb) - 1.0),
    )
}

/// ∂²W/∂e² in the edges (e₁, e₂) = (x₁ − x₀, x₂ − x₀), unprojected, and whether it is positive
/// semi-definite by construction: both principal stresses and the law's tangents (and their
/// divided difference) non-negative make the material term dE:dS and the geometric term
/// tr(dFᵀ·dF·S) each a sum of non-negative squares.
fn rosette_edge_hessian(
    rest: &RosetteRest<f64>,
    x: &[Vector3<f64>; 3],
) -> (SMatrix<f64, 6, 6>, bool) {
    let law = &rest.law;
    let (fa, fb) = deformation_columns(rest, x);
    let (l1, l2, [c, s]) = green_strain_eigen(fa, fb);
    let (v1, v2) = ([c, s], [-s, c]);
    let (s1, s2) = (law.stress_pa(l1), law.stress_pa(l2));
    let (t1, t2) = (law.tangent_pa(l1), law.tangent_pa(l2));
    // The divided difference of the stress between the two strains, its limit w″ where they meet.
    let gap = l1 - l2;
    let divided = if gap.abs() > 1e-10 * (1.0 + l1.abs()) {
        (s1 - s2) / gap
    } else {
        0.5 * (t1 + t2)
    };
    let outer = |a: [f64; 2], b: [f64; 2]| [[a[0] * b[0], a[0] * b[1]], [a[1] * b[0], a[1] * b[1]]];
    let quad = |m: [[f64; 2]; 2], a: [f64; 2], b: [f64; 2]| {
        a[0] * (m[0][0] * b[0] + m[0][1] * b[1]) + a[1] * (m[1][0] * b[0] + m[1][1] * b[1])
    };
    let (p1, p2) = (outer(v1, v1), outer(v2, v2));
    let stress = [
        [s1 * p1[0][0] + s2 * p2[0][0], s1 * p1[0][1] + s2 * p2[0][1]],
        [s1 * p1[1][0] + s2 * p2[1][0], s1 * p1[1][1] + s2 * p2[1][1]],
    ];
    let [d00, d10, d01, d11] = rest.rest_inverse;
    let mut hessian = SMatrix::<f64, 6, 6>::zeros();
    for column in 0..6 {
        let mut unit = [Vector3::zeros(), Vector3::zeros()];
        unit[column / 3][column % 3] = 1.0;
        let (dfa, dfb) = (unit[0] * d00 + unit[1] * d10, unit[0] * d01 + unit[1] * d11);
        let de_off = 0.5 * (fa.dot(&dfb) + fb.dot(&dfa));
        let de = [[fa.dot(&dfa), de_off], [de_off, fb.dot(&dfb)]];
        let (a1, a2, a12) = (quad(de, v1, v1), quad(de, v2, v2), quad(de, v1, v2));
        let mixed = outer(v1, v2);
        let ds = |r: usize, k: usize| {
            t1 * a1 * p1[r][k] + t2 * a2 * p2[r][k] + divided * a12 * (mixed[r][k] + mixed[k][r])
        };
        // dP = dF·S + F·dS, column by column (P's columns pair with fa, fb).
        let dpa = dfa * stress[0][0] + dfb * stress[1][0] + fa * ds(0, 0) + fb * ds(1, 0);
        let dpb = dfa * stress[0][1] + dfb * stress[1][1] + fa * ds(0, 1) + fb * ds(1, 1);
        // ∂W/∂e₁ = h·A₀·(pa·d00 + pb·d01), ∂W/∂e₂ = h·A₀·(pa·d10 + pb·d11).
        let g1 = (dpa * d00 + dpb * d01) * rest.thickness_area_m3;
        let g2 = (dpa * d10 + dpb * d11) * rest.thickness_area_m3;
        for axis in 0..3 {
            hessian[(axis, column)] = g1[axis];
            hessian[(3 + axis, column)] = g2[axis];
        }
    }
    let stretched = s1 >= 0.0 && s2 >= 0.0 && t1 >= 0.0 && t2 >= 0.0 && divided >= 0.0;
    // Exact in exact arithmetic; symmetrised against rounding.
    ((hessian + hessian.transpose()) * 0.5, stretched)
}

/// The 9×9 Hessian in the corners from the 6×6 in the edges: x₀ enters both edges with −1.
fn expand_edges(edges: &SMatrix<f64, 6, 6>) -> TriangleHessian {
    let block = |a: usize, b: usize| edges.fixed_view::<3, 3>(3 * a, 3 * b).into_owned();
    let (h11, h12, h21, h22) = (block(0, 0), block(0, 1), block(1, 0), block(1, 1));
    let mut out = TriangleHessian::zeros();
    let blocks: [[Matrix3<f64>; 3]; 3] = [
        [h11 + h12 + h21 + h22, -(h11 + h21), -(h12 + h22)],
        [-(h11 + h12), h11, h12],
        [-(h21 + h22), h21, h22],
    ];
    for (a, row) in blocks.iter().enumerate() {
        for (b, m) in row.iter().enumerate() {
            out.fixed_view_mut::<3, 3>(3 * a, 3 * b).copy_from(m);
        }
    }
    out
}

/// A symmetric 6×6 matrix (a rosette triangle's, in its edges) with its negative eigenvalues set
/// to zero.
pub fn project_psd(m: SMatrix<f64, 6, 6>) -> SMatrix<f64, 6, 6> {
    // Most triangles are stretched and their matrix positive definite: a Cholesky factorisation
    // (a fraction of an eigen-decomposition's cost; the assembled solver's profile had the
    // decomposition at a fifth of its time) shows it, and the matrix is returned as it is.
    project_psd_6(m)
}

/// [`project_psd`] of a rosette triangle's edge Hessian, by its two decoupled blocks. In the
/// orthonormal basis of each edge's normal part (n·e₁, n·e₂) and in-plane part, the matrix is
/// block-diagonal: an out-of-plane edge variation dF = n·aᵀ has dE = sym(Fᵀ·dF) = 0 (F's columns
/// lie in the plane) and meets an in-plane one only through dF₁ᵀ·dF₂ = 0. So the projection is
/// that of a 2×2 block (the stress, scaled) and a 4×4 block (often definite; a Cholesky
/// factorisation shows it), the same matrix as the 6×6 eigen-decomposition gives, at a fraction
/// of its cost (`tests/skin.rs` compares the two).
fn project_rosette_psd(edges: SMatrix<f64, 6, 6>, x: &[Vector3<f64>; 3]) -> SMatrix<f64, 6, 6> {
    let normal = (x[1] - x[0]).cross(&(x[2] - x[0])).normalize();
    let tangent = (x[1] - x[0]).normalize();
    let binormal = normal.cross(&tangent);
    // Columns: the normal part of e₁ and e₂, then the in-plane parts of e₁ and of e₂.
    let mut basis = SMatrix::<f64, 6, 6>::zeros();
    for (column, (edge, direction)) in [
        (0, normal),
        (1, normal),
        (0, tangent),
        (0, binormal),
        (1, tangent),
        (1, binormal),
    ]
    .into_iter()
    .enumerate()
    {
        basis
            .fixed_view_mut::<3, 1>(3 * edge, column)
            .copy_from(&direction);
    }
    let rotated = basis.transpose() * edges * basis;
    let out_of_plane = project_psd_2(rotated.fixed_view::<2, 2>(0, 0).into_owned());
    let in_plane = project_psd_4(rotated.fixed_view::<4, 4>(2, 2).into_owned());
    let mut projected = SMatrix::<f64, 6, 6>::zeros();
    projected
        .fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&out_of_plane);
    projected.fixed_view_mut::<4, 4>(2, 2).copy_from(&in_plane);
    let back = basis * projected * basis.transpose();
    (back + back.transpose()) * 0.5
}

/// A small symmetric matrix with its negative eigenvalues set to zero (returned as it is when a
/// Cholesky factorisation shows it definite).
macro_rules! project_small_psd {
    ($name:ident, $dimension:literal) => {
        fn $name(m: SMatrix<f64, $dimension, $dimension>) -> SMatrix<f64, $dimension, $dimension> {
            if m.cholesky().is_some() {
                return m;
            }
            let eigen = m.symmetric_eigen();
            if eigen.eigenvalues.iter().all(|&l| l >= 0.0) {
                return m;
            }
            let clamped = eigen.eigenvalues.map(|l| l.max(0.0));
            let v = &eigen.eigenvectors;
            v * SMatrix::<f64, $dimension, $dimension>::from_diagonal(&clamped) * v.transpose()
        }
    };
}
project_small_psd!(project_psd_2, 2);
project_small_psd!(project_psd_6, 6);
project_small_psd!(project_psd_4, 4);

/// Each corner's weight in the segment s = Q′ − P′ = Σ g_c·x_c.
fn segment_weights(rest: &PrincipalRest<f64>) -> [f64; 3] {
    let mut g = [0.0; 3];
    for (end, sign) in [(rest.ends[0], -1.0), (rest.ends[1], 1.0)] {
        let (k, r) = (end[0] as usize, end[1]);
        g[k] += sign * (1.0 - r);
        g[(k + 1) % 3] += sign * r;
    }
    g
}

fn segment_of(rest: &PrincipalRest<f64>, x: &[Vector3<f64>; 3]) -> Vector3<f64> {
    let g = segment_weights(rest);
    x[0] * g[0] + x[1] * g[1] + x[2] * g[2]
}

/// w(λ − 1) + w(1/λ − 1) and its first two derivatives in λ at `stretch` ≥ the crush floor.
fn principal_terms(law: &Law<f64>, stretch: f64) -> (f64, f64, f64) {
    let squared = stretch * stretch;
    let across = 1.0 / stretch - 1.0;
    let energy = law_energy(law, stretch - 1.0) + law_energy(law, across);
    let first = law.stress_pa(stretch - 1.0) - law.stress_pa(across) / squared;
    let second = law.tangent_pa(stretch - 1.0)
        + law.tangent_pa(across) / (squared * squared)
        + 2.0 * law.stress_pa(across) / (stretch * squared);
    (energy, first, second)
}

/// The principal measure's energy per unit rest volume at stretch λ, J/m³ (the tangent
/// parabola below the crush floor).
fn principal_energy(law: &Law<f64>, stretch: f64) -> f64 {
    if stretch >= CRUSH_STRETCH {
        return principal_terms(law, stretch).0;
    }
    let (w, first, second) = principal_terms(law, CRUSH_STRETCH);
    let below = stretch - CRUSH_STRETCH;
    w + first * below + 0.5 * second * below * below
}

/// dW/dλ and d²W/dλ² per unit rest volume at λ.
fn principal_derivatives(law: &Law<f64>, stretch: f64) -> (f64, f64) {
    let evaluated = stretch.max(CRUSH_STRETCH);
    let (_, first, second) = principal_terms(law, evaluated);
    (first + second * (stretch - evaluated), second)
}

fn principal_hessian(
    rest: &PrincipalRest<f64>,
    x: &[Vector3<f64>; 3],
    projected: bool,
) -> TriangleHessian {
    let Some((along, along_stiffness, across_stiffness)) = principal_stiffness(rest, x) else {
        return TriangleHessian::zeros();
    };
    if projected {
        principal_expand(
            rest,
            &along,
            along_stiffness.max(0.0),
            across_stiffness.max(0.0),
        )
    } else {
        principal_expand(rest, &along, along_stiffness, across_stiffness)
    }
}

/// [`principal_hessian`] exact and projected.
fn principal_hessian_pair(
    rest: &PrincipalRest<f64>,
    x: &[Vector3<f64>; 3],
) -> (TriangleHessian, TriangleHessian) {
    let Some((along, along_stiffness, across_stiffness)) = principal_stiffness(rest, x) else {
        return (TriangleHessian::zeros(), TriangleHessian::zeros());
    };
    let exact = principal_expand(rest, &along, along_stiffness, across_stiffness);
    if along_stiffness >= 0.0 && across_stiffness >= 0.0 {
        (exact, exact)
    } else {
        let projected = principal_expand(
            rest,
            &along,
            along_stiffness.max(0.0),
            across_stiffness.max(0.0),
        );
        (exact, projected)
    }
}

/// The segment's direction uuᵀ and its stiffness along and across it (`None` for a collapsed
/// segment).
fn principal_stiffness(
    rest: &PrincipalRest<f64>,
    x: &[Vector3<f64>; 3],
) -> Option<(Matrix3<f64>, f64, f64)> {
    let segment = segment_of(rest, x);
    let length = segment.norm();
    if length <= 0.0 {
        return None;
    }
    let rest_length = rest.rest_segment_m;
    let (first, second) = principal_derivatives(&rest.law, length / rest_length);
    let u = segment / length;
    Some((
        u * u.transpose(),
        rest.thickness_area_m3 * second / (rest_length * rest_length),
        rest.thickness_area_m3 * first / (rest_length * length),
    ))
}

/// The 9×9 Hessian of the segment's stiffness along (`along`: uuᵀ) and across it.
fn principal_expand(
    rest: &PrincipalRest<f64>,
    along: &Matrix3<f64>,
    along_stiffness: f64,
    across_stiffness: f64,
) -> TriangleHessian {
    let in_segment = along * along_stiffness + (Matrix3::identity() - along) * across_stiffness;
    let g = segment_weights(rest);
    let mut out = TriangleHessian::zeros();
    for a in 0..3 {
        for b in 0..3 {
            out.fixed_view_mut::<3, 3>(3 * a, 3 * b)
                .copy_from(&(in_segment * (g[a] * g[b])));
        }
    }
    out
}

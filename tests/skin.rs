//! The skin membrane against independent answers: the patch test, energy gradients by finite
//! differences, the strain-gauge rosette solved by hand, a uniaxial strip, exact decay, the
//! bulge formula, small-strain agreement of the two measures (property test).

mod common;

use nalgebra::{Matrix3, Point3, Vector3};
use proptest::prelude::*;
use skinage::anatomy::Region;
use skinage::mesh::{parse_obj, FaceMesh, LengthUnit, LoadOptions};
use skinage::muscles::{MusclesOutput, Tie};
use skinage::skin::{
    bulge_height_m, respond, Material, MaterialTable, SkinModel, StrainModel, TriangleRest,
};
use std::path::Path;

fn material() -> Material {
    Material::default_for(Region::Forehead)
}

/// The strain energy per unit rest volume of the two-phase law (κ on compression).
fn energy_density(m: &Material, e: f64) -> f64 {
    let a = e.abs();
    let w = if a <= m.transition_strain {
        0.5 * m.e1_pa * a * a
    } else {
        let t = m.transition_strain;
        0.5 * m.e1_pa * t * t + m.e1_pa * t * (a - t) + 0.5 * m.e2_pa * (a - t) * (a - t)
    };
    if e >= 0.0 {
        w
    } else {
        w * m.compression_factor
    }
}

/// An irregular flat mesh: a 6 × 6 grid, interior vertices jittered, 1 cm cells.
fn irregular_sheet() -> FaceMesh {
    let n = 6;
    let mut text = String::new();
    for j in 0..=n {
        for i in 0..=n {
            let interior = i > 0 && j > 0 && i < n && j < n;
            let (dx, dy) = if interior {
                (
                    0.3 * ((i * 7 + j * 3) as f64).sin(),
                    0.3 * ((i * 5 + j * 11) as f64).cos(),
                )
            } else {
                (0.0, 0.0)
            };
            let (x, y) = (0.01 * (i as f64 + dx), 0.01 * (j as f64 + dy));
            text += &format!("v {x} {y} 0\nvt {} {}\n", x / 0.06, y / 0.06);
        }
    }
    let id = |i: usize, j: usize| j * (n + 1) + i + 1;
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if (i + j) % 2 == 0 {
                text += &format!("f {a}/{a} {b}/{b} {c}/{c}\nf {a}/{a} {c}/{c} {d}/{d}\n");
            } else {
                text += &format!("f {a}/{a} {b}/{b} {d}/{d}\nf {b}/{b} {c}/{c} {d}/{d}\n");
            }
        }
    }
    parse_obj(
        Path::new("sheet.obj"),
        &text,
        LoadOptions {
            unit: LengthUnit::M,
            scale: 1.0,
        },
    )
    .unwrap()
    .0
}

fn corners(
    mesh: &FaceMesh,
    t: usize,
    map: impl Fn(Vector3<f64>) -> Vector3<f64>,
) -> [Vector3<f64>; 3] {
    mesh.triangle_vertices[t].map(|v| map(mesh.vertex_positions_m[v.index()].coords))
}

#[test]
fn patch_test_uniform_stretch_gives_every_triangle_the_same_strain_and_stress() {
    let mesh = irregular_sheet();
    let a = Matrix3::new(1.08, 0.03, 0.0, 0.01, 0.95, 0.0, 0.0, 0.0, 1.0);
    let deform = |p: Vector3<f64>| a * p;
    // The exact Green strain of the imposed map, in the plane.
    let c = a.transpose() * a;
    let (exx, eyy, exy) = (
        0.5 * (c[(0, 0)] - 1.0),
        0.5 * (c[(1, 1)] - 1.0),
        0.5 * c[(0, 1)],
    );
    let (e1, e2, _) = skinage::skin::symmetric_eigen(exx, exy, eyy);
    let m = material();
    for t in 0..mesh.triangle_count() {
        let rest = TriangleRest::new(corners(&mesh, t, |p| p), &m, None).unwrap();
        let r = respond(&rest, &corners(&mesh, t, deform));
        assert!(
            (r.strain_along - e1).abs() <= 1e-9 * e1.abs(),
            "triangle {t}: {} vs {e1}",
            r.strain_along
        );
        assert!(
            (r.strain_across - e2).abs() <= 1e-9 * e2.abs(),
            "triangle {t}"
        );
        assert!((r.stress_pa[0] - m.stress_pa(e1)).abs() <= 1e-9 * m.stress_pa(e1).abs());
        assert!(
            (r.stress_pa[1] - m.stress_pa(e2) * m.compression_factor).abs()
                <= 1e-9 * (m.stress_pa(e2) * m.compression_factor).abs()
        );
    }
    // Uniform stress is in equilibrium: interior vertices feel no net membrane force.
    let mut net = vec![Vector3::zeros(); mesh.vertex_count()];
    let mut scale = 0.0f64;
    for t in 0..mesh.triangle_count() {
        let rest = TriangleRest::new(corners(&mesh, t, |p| p), &m, None).unwrap();
        let r = respond(&rest, &corners(&mesh, t, deform));
        for (k, v) in mesh.triangle_vertices[t].iter().enumerate() {
            net[v.index()] += r.forces_n[k];
            scale = scale.max(r.forces_n[k].norm());
        }
    }
    for (v, f) in net.iter().enumerate() {
        let (i, j) = (v % 7, v / 7);
        if i > 0 && j > 0 && i < 6 && j < 6 {
            assert!(f.norm() <= 1e-9 * scale, "vertex {v}: {f}");
        }
    }
}

#[test]
fn the_principal_measure_passes_the_patch_test_along_a_uniform_direction() {
    let mesh = irregular_sheet();
    let a = Matrix3::new(1.12, 0.0, 0.0, 0.0, 0.9, 0.0, 0.0, 0.0, 1.0);
    let m = material();
    let lambda_x = 1.12; // the wrinkle line runs along x, ⊥ the direction y
    for t in 0..mesh.triangle_count() {
        let rest = TriangleRest::new(corners(&mesh, t, |p| p), &m, Some(Vector3::y())).unwrap();
        let r = respond(&rest, &corners(&mesh, t, |p| a * p));
        assert!(
            (r.strain_along - (lambda_x - 1.0)).abs() < 1e-12,
            "triangle {t}"
        );
        assert!((r.strain_across - (1.0 / lambda_x - 1.0)).abs() < 1e-12);
        let sum = r.forces_n[0] + r.forces_n[1] + r.forces_n[2];
        let scale = r.forces_n.iter().map(|f| f.norm()).fold(0.0, f64::max);
        assert!(sum.norm() <= 1e-12 * scale, "triangle {t}");
    }
}

/// The rosette by hand: three edge gauges, the 3 × 3 system solved with nalgebra, against the
/// kernel's strain tensor (its principal values).
#[test]
fn the_rosette_of_edge_gauges_gives_the_kernels_strain() {
    let p = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.01, 0.001, 0.0),
        Vector3::new(0.003, 0.008, 0.0),
    ];
    let x = [
        p[0],
        Vector3::new(0.0104, 0.0012, 0.0003),
        Vector3::new(0.0028, 0.0083, -0.0002),
    ];
    let m = material();
    let r = respond(&TriangleRest::new(p, &m, None).unwrap(), &x);
    let mut rows = Matrix3::zeros();
    let mut gauges = Vector3::zeros();
    for k in 0..3 {
        let (a, b) = (k, (k + 1) % 3);
        let rest = p[b] - p[a];
        let (c, s) = (rest.x / rest.norm(), rest.y / rest.norm());
        rows[(k, 0)] = c * c;
        rows[(k, 1)] = s * s;
        rows[(k, 2)] = s * c;
        gauges[k] =
            ((x[b] - x[a]).norm_squared() - rest.norm_squared()) / (2.0 * rest.norm_squared());
    }
    let e = rows.lu().solve(&gauges).unwrap();
    let (l1, l2, _) = skinage::skin::symmetric_eigen(e.x, 0.5 * e.z, e.y);
    assert!(
        (r.strain_along - l1).abs() < 1e-12 && (r.strain_across - l2).abs() < 1e-12,
        "{} {} vs {l1} {l2}",
        r.strain_along,
        r.strain_across
    );
}

/// Forces are −∂W/∂x of W = h·A₀·Σ w(εᵢ): central differences agree, for both measures, in
/// tension and past the knee, and the three forces sum to zero.
#[test]
fn forces_are_the_gradient_of_the_strain_energy() {
    let p = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.01, 0.0, 0.0),
        Vector3::new(0.004, 0.009, 0.0),
    ];
    let m = material();
    for (direction, x) in [
        (
            None,
            [
                p[0],
                Vector3::new(0.0112, 0.0004, 0.0002),
                Vector3::new(0.0041, 0.0094, -0.0003),
            ],
        ),
        (
            None,
            [
                p[0],
                Vector3::new(0.0145, 0.0004, 0.0002),
                Vector3::new(0.0041, 0.0094, -0.0003),
            ],
        ),
        (
            Some(Vector3::new(0.2, 1.0, 0.0).normalize()),
            [
                p[0],
                Vector3::new(0.0121, 0.0004, 0.0002),
                Vector3::new(0.0036, 0.0092, 0.0003),
            ],
        ),
    ] {
        let rest = TriangleRest::new(p, &m, direction).unwrap();
        let energy = |x: &[Vector3<f64>; 3]| {
            let r = respond(&rest, x);
            let strains = match rest.mode {
                skinage::skin::StrainMode::Rosette { .. } => [r.strain_along, r.strain_across],
                skinage::skin::StrainMode::Principal { .. } => [r.strain_along, r.strain_across],
            };
            rest.thickness_m
                * rest.rest_area_m2
                * strains.iter().map(|&e| energy_density(&m, e)).sum::<f64>()
        };
        let r = respond(&rest, &x);
        let sum = r.forces_n.iter().fold(Vector3::zeros(), |a, f| a + f);
        assert!(sum.norm() < 1e-12 * r.forces_n[1].norm());
        let h = 1e-9;
        for k in 0..3 {
            for axis in 0..3 {
                let (mut plus, mut minus) = (x, x);
                plus[k][axis] += h;
                minus[k][axis] -= h;
                let fd = -(energy(&plus) - energy(&minus)) / (2.0 * h);
                let f = r.forces_n[k][axis];
                assert!(
                    (f - fd).abs() <= 1e-5 * r.forces_n[k].norm().max(1e-12),
                    "corner {k} axis {axis}: {f} vs {fd}"
                );
            }
        }
    }
}

#[test]
fn the_large_strain_measure_stays_valid_where_the_rosette_leaves_its_domain() {
    let p = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.01, 0.0, 0.0),
        Vector3::new(0.0, 0.01, 0.0),
    ];
    let stretch = |v: Vector3<f64>| Vector3::new(3.0 * v.x, v.y / 3.0, v.z);
    let x = p.map(stretch);
    let m = material();
    let rosette = respond(&TriangleRest::new(p, &m, None).unwrap(), &x);
    assert!(
        rosette.strain_along > 1.0,
        "small-strain reading leaves (−1, 1): {}",
        rosette.strain_along
    );
    let principal = respond(&TriangleRest::new(p, &m, Some(Vector3::y())).unwrap(), &x);
    assert!((principal.strain_along - 2.0).abs() < 1e-12, "λx = 3");
    assert!(principal.stretch_across > 0.0 && (principal.stretch_across - 1.0 / 3.0).abs() < 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]
    /// For a small incompressible stretch along the wrinkle line, the rosette and the principal
    /// measure agree to second order.
    #[test]
    fn the_two_measures_agree_for_small_strains(
        eps in -1e-3f64..1e-3,
        angle in 0.0f64..std::f64::consts::PI,
        shape in 0.2f64..0.8,
        height in 0.4f64..1.2,
    ) {
        let p = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.01, 0.0, 0.0), Vector3::new(0.01 * shape, 0.01 * height, 0.0)];
        let (c, s) = (angle.cos(), angle.sin());
        let along = Vector3::new(c, s, 0.0);   // the wrinkle line
        let across = Vector3::new(-s, c, 0.0); // the principal direction
        let lambda = 1.0 + eps;
        let map = |v: Vector3<f64>| along * (lambda * v.dot(&along)) + across * (v.dot(&across) / lambda);
        let x = p.map(map);
        let m = material();
        let rosette = respond(&TriangleRest::new(p, &m, None).unwrap(), &x);
        let principal = respond(&TriangleRest::new(p, &m, Some(across)).unwrap(), &x);
        let bound = 4.0 * eps * eps + 1e-14;
        let (r_along, r_across) = if eps >= 0.0 { (rosette.strain_along, rosette.strain_across) } else { (rosette.strain_across, rosette.strain_along) };
        prop_assert!((r_along - principal.strain_along).abs() <= bound, "{} vs {}", r_along, principal.strain_along);
        prop_assert!((r_across - principal.strain_across).abs() <= bound);
    }
}

#[test]
fn bulge_heights_follow_the_triangle_of_the_paper() {
    // The band folds only the compression past the 1 % onset: l0 = 0.99 mm (band 2 mm)
    // compressed to l = 0.8 mm: d = √(0.99² − 0.8²) mm = √0.3401 mm = 0.583181 mm.
    assert!((bulge_height_m(2e-3, 0.8) - 0.3401f64.sqrt() * 1e-3).abs() < 1e-15);
    assert!((bulge_height_m(2e-3, 0.8) - 0.583181e-3).abs() < 1e-9);
    assert_eq!(bulge_height_m(2e-3, 1.0), 0.0);
    assert_eq!(bulge_height_m(2e-3, 1.3), 0.0);
    // Shortened by less than the onset: in plane, no bulge; just past it, a small one.
    assert_eq!(bulge_height_m(2e-3, 0.995), 0.0);
    assert_eq!(bulge_height_m(2e-3, 0.99), 0.0);
    let just_past = bulge_height_m(2e-3, 0.989);
    assert!(just_past > 0.0 && just_past < 0.05e-3, "{just_past}");
    assert!(
        (bulge_height_m(2e-3, 0.0) - 0.99e-3).abs() < 1e-18,
        "fully folded: b(1 − ε₀)/2"
    );
}

/// A model of the sheet with anchors everywhere and (almost) no spring: only the membrane acts.
fn sheet_model(mesh: &FaceMesh, spring_pa_per_m: f64, pinned: &[bool]) -> SkinModel {
    let mut table = MaterialTable::default();
    for m in &mut table.materials {
        m.connective_stiffness_pa_per_m = spring_pa_per_m;
    }
    let muscles = MusclesOutput {
        muscles: Vec::new(),
        ties: mesh
            .vertex_positions_m
            .iter()
            .map(|p| Tie::Anchor {
                anchor_m: *p - Vector3::z() * 0.003,
                rest_length_m: 0.002,
            })
            .collect(),
        vertex_dermis_m: vec![0.001; mesh.vertex_count()],
        vertex_directions: vec![None; mesh.vertex_count()],
        triangle_directions: vec![None; mesh.triangle_count()],
    };
    let regions = vec![Region::Forehead; mesh.vertex_count()];
    let active: Vec<bool> = pinned.iter().map(|p| !p).collect();
    let options = skinage::skin::ModelOptions {
        strain_model: StrainModel::Paper,
        mass_model: skinage::skin::MassModel::Lumped,
        min_step_s: 0.0,
    };
    SkinModel::new(mesh, &regions, &muscles, &table, options, Some(&active))
}

#[test]
fn a_free_vertex_speed_decays_exactly_as_exp_of_minus_t_over_tau() {
    let mesh = irregular_sheet();
    let model = sheet_model(&mesh, 1e-12, &vec![false; mesh.vertex_count()]);
    let mut state = model.rest_state();
    let v0 = Vector3::new(0.01, -0.02, 0.005);
    state.velocities_m_s.iter_mut().for_each(|v| *v = v0);
    let mut scratch = model.scratch();
    model.respond_into(&state.positions_m, &mut scratch);
    let (dt, steps) = (1e-5, 3000);
    for _ in 0..steps {
        model.step(&mut state, &mut scratch, &[], dt);
    }
    let tau = material().damping_time_s;
    let expected = v0 * (-(dt * steps as f64) / tau).exp();
    for v in &state.velocities_m_s {
        assert!(
            (v - expected).norm() <= 1e-9 * expected.norm(),
            "{v} vs {expected}"
        );
    }
}

/// A strip pinned at x = 0, its x = L end pinned at a prescribed stretch, relaxed dynamically:
/// the reaction on the pulled end over the rest cross-section follows the law's nominal stress
/// (1 + ε)·σ(E), E the Green strain — E1 below the knee, E2 above it.
#[test]
fn a_stretched_strip_follows_the_two_phase_law_with_its_knee() {
    let (nx, ny, cell) = (8usize, 2usize, 0.002);
    let mut text = String::new();
    for j in 0..=ny {
        for i in 0..=nx {
            text += &format!(
                "v {} {} 0\nvt {} {}\n",
                i as f64 * cell,
                j as f64 * cell,
                i as f64 / nx as f64,
                j as f64 / ny as f64
            );
        }
    }
    let id = |i: usize, j: usize| j * (nx + 1) + i + 1;
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            text += &format!("f {a}/{a} {b}/{b} {c}/{c}\nf {a}/{a} {c}/{c} {d}/{d}\n");
        }
    }
    let (mesh, _) = parse_obj(
        Path::new("strip.obj"),
        &text,
        LoadOptions {
            unit: LengthUnit::M,
            scale: 1.0,
        },
    )
    .unwrap();
    let pinned: Vec<bool> = (0..mesh.vertex_count())
        .map(|v| v % (nx + 1) == 0 || v % (nx + 1) == nx)
        .collect();
    let model = sheet_model(&mesh, 1e-12, &pinned);
    let m = material();
    let mut curve = Vec::new();
    for strain in [0.05, 0.15, 0.34, 0.45, 0.6] {
        let mut state = model.rest_state();
        let length = nx as f64 * cell;
        for (v, x) in state.positions_m.iter_mut().enumerate() {
            // Start from the homogeneous stretch, then let the interior relax.
            x.x *= 1.0 + strain;
            if !pinned[v] {
                x.x += 1e-5 * ((v * 13) as f64).sin() * cell;
            }
        }
        let mut scratch = model.scratch();
        let mut summary = model.respond_into(&state.positions_m, &mut scratch);
        for _ in 0..20000 {
            let dt = model.stable_step_s(summary.stiffest_modulus_pa);
            summary = model.step(&mut state, &mut scratch, &[], dt);
        }
        let reaction: f64 = (0..mesh.vertex_count())
            .filter(|v| v % (nx + 1) == nx)
            .map(|v| -model.internal_force(v, &scratch).x)
            .sum();
        let section = m.dermis_thickness_m * ny as f64 * cell;
        let green = 0.5 * ((1.0 + strain) * (1.0 + strain) - 1.0);
        let nominal = (1.0 + strain) * m.stress_pa(green);
        let measured = reaction / section;
        assert!(
            (measured - nominal).abs() <= 1e-5 * nominal,
            "ε = {strain}: {measured} vs {nominal} Pa"
        );
        curve.push((green, measured / (1.0 + strain)));
        let _ = length;
    }
    // The measured curve's slopes: E1 between the two points below the knee, E2 above it.
    let slope = |a: (f64, f64), b: (f64, f64)| (b.1 - a.1) / (b.0 - a.0);
    assert!(curve[1].0 < m.transition_strain && curve[2].0 > m.transition_strain);
    assert!((slope(curve[0], curve[1]) - m.e1_pa).abs() < 1e-3 * m.e1_pa);
    assert!((slope(curve[3], curve[4]) - m.e2_pa).abs() < 1e-3 * m.e2_pa);
    let _ = Point3::<f64>::origin();
}

#[test]
fn a_run_away_vertex_is_found_beyond_the_limit_and_only_there() {
    use nalgebra::Vector3;
    let rest = vec![Vector3::zeros(); 4];
    let mut moved = rest.clone();
    moved[2] = Vector3::new(0.0, 0.03, 0.0);
    let limit = skinage::skin::RUNAWAY_DISPLACEMENT_M;
    assert_eq!(skinage::skin::runaway_vertex(&moved, &rest, limit), None);
    moved[3] = Vector3::new(0.04, 0.0, 0.04);
    let (vertex, distance) = skinage::skin::runaway_vertex(&moved, &rest, limit).unwrap();
    assert_eq!(vertex, 3);
    assert!((distance - 0.04 * 2f64.sqrt()).abs() < 1e-15);
}

#[test]
fn a_crushed_principal_triangle_has_finite_forces_continuous_at_the_crush_floor() {
    use skinage::skin::kernel::CRUSH_STRETCH;
    let p = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.01, 0.0, 0.0),
        Vector3::new(0.004, 0.008, 0.0),
    ];
    // The principal direction is y: the wrinkle segment runs along x.
    let rest = TriangleRest::new(p, &material(), Some(Vector3::y())).unwrap();
    let squeezed = |lambda: f64| {
        let x = p.map(|v| Vector3::new(v.x * lambda, v.y, v.z));
        respond(&rest, &x).forces_n[1].x
    };
    let (below, above) = (
        squeezed(CRUSH_STRETCH - 1e-7),
        squeezed(CRUSH_STRETCH + 1e-7),
    );
    assert!(
        (below - above).abs() <= 1e-5 * above.abs(),
        "{below} N vs {above} N"
    );
    // Crushed further, the force grows linearly, not as 1/λ³: at λ = 10⁻⁶ it is
    // (w′ − k·λ_c) / w′ times the floor's force. By hand for this skin (E1 0.1 MPa, E2 21 MPa,
    // knee 0.3, κ 0.01): across the segment ε = 1, σ = 14.73 MPa; w′ = −0.042 − 14.73/0.25 =
    // −58.96 MPa; k = 0.21 + 21/0.0625 + 2·14.73/0.125 = 571.9 MPa; ratio (58.96 + 285.95)/58.96
    // = 5.850. The 1/λ³ law would give 10¹⁷.
    let crushed = squeezed(1e-6);
    assert!(crushed.is_finite());
    let ratio = crushed / above;
    assert!(
        (ratio - 5.850).abs() < 0.01,
        "{crushed} N vs {above} N: {ratio}"
    );
    assert!(crushed.signum() == above.signum());
}

/// The two-phase law's stress at strain `e`, Pa: E1 to the knee, E2 past it, κ-scaled in
/// compression (the law as the material table states it, written out here).
fn textbook_stress(m: &Material, e: f64) -> f64 {
    let a = e.abs();
    let t = m.transition_strain;
    let s = if a <= t {
        m.e1_pa * a
    } else {
        m.e1_pa * t + m.e2_pa * (a - t)
    };
    if e >= 0.0 {
        s
    } else {
        -m.compression_factor * s
    }
}

/// The law's tangent modulus at strain `e`, Pa.
fn textbook_tangent(m: &Material, e: f64) -> f64 {
    let k = if e.abs() <= m.transition_strain {
        m.e1_pa
    } else {
        m.e2_pa
    };
    if e >= 0.0 {
        k
    } else {
        m.compression_factor * k
    }
}

/// The corner forces of a triangle by the textbook, N: the rosette through nalgebra's
/// eigen-decomposition of E = ½(FᵀF − I) and S = Σ σ(λᵢ)·vᵢvᵢᵀ, f = −h·A₀·F·S·D⁻ᵀ; the
/// principal measure as −∂/∂x of h·A₀·[w(λ − 1) + w(1/λ − 1)], λ = |P′Q′|/|PQ| (continued as its
/// tangent parabola below the crush floor), the end forces shared by the ratios along the edges.
fn textbook_forces(rest: &TriangleRest, m: &Material, x: &[Vector3<f64>; 3]) -> [Vector3<f64>; 3] {
    let volume = rest.thickness_m * rest.rest_area_m2;
    match rest.mode {
        skinage::skin::StrainMode::Rosette { rest_inverse } => {
            let edges = nalgebra::Matrix3x2::from_columns(&[x[1] - x[0], x[2] - x[0]]);
            let f = edges * rest_inverse;
            let e = (f.transpose() * f - nalgebra::Matrix2::identity()) * 0.5;
            let eigen = nalgebra::SymmetricEigen::new(e);
            let mut s = nalgebra::Matrix2::zeros();
            for i in 0..2 {
                let v = eigen.eigenvectors.column(i);
                s += v * v.transpose() * textbook_stress(m, eigen.eigenvalues[i]);
            }
            let corners = -(f * s * rest_inverse.transpose()) * volume;
            let (f1, f2) = (
                corners.column(0).into_owned(),
                corners.column(1).into_owned(),
            );
            [-(f1 + f2), f1, f2]
        }
        skinage::skin::StrainMode::Principal {
            ends,
            rest_segment_m,
        } => {
            let end = |(k, r): (u8, f64)| {
                let k = k as usize;
                x[k] + (x[(k + 1) % 3] - x[k]) * r
            };
            let segment = end(ends[1]) - end(ends[0]);
            let stretch = segment.norm() / rest_segment_m;
            let slope =
                |l: f64| textbook_stress(m, l - 1.0) - textbook_stress(m, 1.0 / l - 1.0) / (l * l);
            let floor = skinage::skin::kernel::CRUSH_STRETCH;
            let dw = if stretch >= floor {
                slope(stretch)
            } else {
                let curvature = textbook_tangent(m, floor - 1.0)
                    + textbook_tangent(m, 1.0 / floor - 1.0) / floor.powi(4)
                    + 2.0 * textbook_stress(m, 1.0 / floor - 1.0) / floor.powi(3);
                slope(floor) + curvature * (stretch - floor)
            };
            let pull = segment.normalize() * (volume * dw / rest_segment_m);
            let mut forces = [Vector3::zeros(); 3];
            for ((k, r), sign) in [(ends[0], 1.0), (ends[1], -1.0)] {
                let k = k as usize;
                forces[k] += pull * (sign * (1.0 - r));
                forces[(k + 1) % 3] += pull * (sign * r);
            }
            forces
        }
    }
}

/// Both kernels (the lanes' arithmetic, with its own eigen-decomposition and per-lane selects)
/// agree with the textbook evaluation to rounding: 1e-12 of the largest force, over 400 random
/// triangles of each kind stretched and compressed through and past the knee, sheared, rotated
/// out of plane, and (principal) crushed below the floor. A 1e-6 relative error in the shear
/// stress or in dW/dλ fails it.
#[test]
fn both_kernels_agree_with_a_textbook_evaluation_to_rounding() {
    let m = material();
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move |lo: f64, hi: f64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        lo + (hi - lo) * (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut worst = [0.0f64; 2];
    for case in 0..800 {
        let principal = case % 2 == 1;
        let p = [
            Vector3::zeros(),
            Vector3::new(uniform(0.5, 1.5), uniform(-0.3, 0.3), 0.0) * 1e-3,
            Vector3::new(uniform(-0.3, 0.7), uniform(0.5, 1.5), 0.0) * 1e-3,
        ];
        let angle = uniform(0.0, std::f64::consts::PI);
        let direction = principal.then(|| Vector3::new(angle.cos(), angle.sin(), 0.0));
        let Some(rest) = TriangleRest::new(p, &m, direction) else {
            continue;
        };
        assert_eq!(
            matches!(rest.mode, skinage::skin::StrainMode::Principal { .. }),
            principal
        );
        // A stretch along a random axis from 0.2 (crushed) to 1.8 (far past the knee), a shear,
        // then a rotation out of the plane.
        let (along, across) = (uniform(0.2, 1.8), uniform(0.2, 1.8));
        let shear = uniform(-0.4, 0.4);
        let theta = uniform(0.0, std::f64::consts::PI);
        let (c, s) = (theta.cos(), theta.sin());
        let stretch = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
            * Matrix3::new(along, shear, 0.0, 0.0, across, 0.0, 0.0, 0.0, 1.0)
            * Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0);
        let tilt =
            nalgebra::Rotation3::from_euler_angles(uniform(-1.0, 1.0), uniform(-1.0, 1.0), 0.0);
        let x = p.map(|q| tilt * (stretch * q) + Vector3::new(0.01, -0.02, 0.03));
        let kernel = respond(&rest, &x).forces_n;
        let textbook = textbook_forces(&rest, &m, &x);
        let scale = textbook.iter().map(|f| f.norm()).fold(0.0, f64::max);
        assert!(scale > 0.0, "case {case}: no force");
        let error = kernel
            .iter()
            .zip(&textbook)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max)
            / scale;
        worst[principal as usize] = worst[principal as usize].max(error);
        assert!(
            error <= 1e-12,
            "case {case} ({}): {kernel:?} vs {textbook:?}, relative {error:e}",
            if principal { "principal" } else { "rosette" }
        );
    }
    eprintln!(
        "largest relative difference: rosette {:e}, principal {:e}",
        worst[0], worst[1]
    );
}

/// A small deterministic generator (the tests' draws are the same on every run).
struct Draws(u64);

impl Draws {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn between(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.next()
    }
}

/// The assembled Hessian of both kernels equals central differences of the kernels' forces,
/// −∂f/∂x, to 1e-6 relative, on random triangles stretched, compressed and sheared (tension and
/// compression on either side of the knee, κ below 1 so compression is soft); every other
/// principal triangle carries the stabilised model's membrane term.
#[test]
fn the_exact_hessian_equals_finite_differences_of_the_forces() {
    use skinage::skin::hessian::triangle_hessian;
    let mut draws = Draws(20);
    let m = material();
    let mut checked = [0usize; 3];
    for case in 0..120 {
        let rest_corners = random_rest_triangle(&mut draws);
        let principal = case % 2 == 1;
        let direction = principal.then(|| {
            let angle = draws.between(0.0, std::f64::consts::PI);
            Vector3::new(angle.cos(), angle.sin(), 0.0)
        });
        let Some(rest) = TriangleRest::new(rest_corners, &m, direction) else {
            continue;
        };
        let stabilised = case % 4 == 3;
        let rest = if stabilised {
            rest.with_stabiliser(rest_corners, skinage::skin::STABILISER_WEIGHT)
        } else {
            rest
        };
        // Stretch (0.6–1.6 along x, 0.6–1.5 along y), shear and an out-of-plane tilt.
        let (sx, sy, shear) = (
            draws.between(0.6, 1.6),
            draws.between(0.6, 1.5),
            draws.between(-0.4, 0.4),
        );
        let tilt = draws.between(-0.3, 0.3);
        let deform = Matrix3::new(sx, shear, 0.0, 0.0, sy, 0.0, tilt, -tilt, 1.0);
        let offset = Vector3::new(0.001, -0.002, 0.0005);
        let x = rest_corners.map(|p| deform * p + offset);
        let hessian = triangle_hessian(&rest, &x, false);
        let h = 1e-9;
        let mut worst: f64 = 0.0;
        for column in 0..9 {
            let (mut plus, mut minus) = (x, x);
            plus[column / 3][column % 3] += h;
            minus[column / 3][column % 3] -= h;
            let (fp, fm) = (respond(&rest, &plus), respond(&rest, &minus));
            for row in 0..9 {
                let fd =
                    -(fp.forces_n[row / 3][row % 3] - fm.forces_n[row / 3][row % 3]) / (2.0 * h);
                worst = worst.max((hessian[(row, column)] - fd).abs());
            }
        }
        let scale = hessian.norm();
        assert!(
            scale > 0.0,
            "case {case}: a deformed triangle has stiffness"
        );
        assert!(
            worst <= 1e-6 * scale,
            "case {case} ({}): largest difference {worst:.3e} N/m against |H| {scale:.3e} N/m",
            if principal { "principal" } else { "rosette" }
        );
        checked[principal as usize + stabilised as usize] += 1;
    }
    assert!(
        checked[0] >= 50 && checked[1] >= 25 && checked[2] >= 25,
        "{checked:?}"
    );
}

/// The projection keeps the Hessian where it is positive semi-definite and only removes the
/// negative curvature that compression brings.
#[test]
fn the_projected_hessian_is_positive_semidefinite_and_unchanged_in_tension() {
    use skinage::skin::hessian::{triangle_hessian, triangle_hessian_pair};
    let m = material();
    let p = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.01, 0.0, 0.0),
        Vector3::new(0.003, 0.009, 0.0),
    ];
    for direction in [None, Some(Vector3::y())] {
        let rest = TriangleRest::new(p, &m, direction).unwrap();
        for (stretch, indefinite) in [(1.1, false), (0.8, true)] {
            let x = p.map(|c| Vector3::new(c.x * stretch, c.y * stretch, c.z));
            let exact = triangle_hessian(&rest, &x, false);
            let projected = triangle_hessian(&rest, &x, true);
            // The solver's one-pass pair is the same two matrices.
            assert_eq!(triangle_hessian_pair(&rest, &x), (exact, projected));
            let lowest = |h: &skinage::skin::hessian::TriangleHessian| {
                h.symmetric_eigenvalues()
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min)
            };
            let scale = exact.norm();
            assert!(lowest(&projected) >= -1e-9 * scale);
            assert_eq!(
                lowest(&exact) < -1e-9 * scale,
                indefinite,
                "stretch {stretch}"
            );
            if !indefinite {
                assert!((exact - projected).norm() <= 1e-9 * scale);
            }
        }
    }
}

/// The rosette's projection by its out-of-plane and in-plane blocks is the projection of the
/// whole 6×6 edge Hessian (by its eigen-decomposition), to rounding, on random stretched,
/// compressed, sheared and tilted triangles; and it leaves a triangle stretched both ways as it is.
#[test]
fn the_split_projection_equals_the_whole_projection() {
    use skinage::skin::hessian::{
        triangle_hessian, triangle_hessian_by_full_projection, triangle_hessian_pair,
    };
    let mut draws = Draws(7);
    let m = material();
    let (mut indefinite, mut stretched) = (0, 0);
    for _ in 0..200 {
        let rest_corners = random_rest_triangle(&mut draws);
        let Some(rest) = TriangleRest::new(rest_corners, &m, None) else {
            continue;
        };
        let (sx, sy, shear) = (
            draws.between(0.6, 1.5),
            draws.between(0.6, 1.5),
            draws.between(-0.4, 0.4),
        );
        let tilt = draws.between(-0.3, 0.3);
        let deform = Matrix3::new(sx, shear, 0.0, 0.0, sy, 0.0, tilt, -tilt, 1.0);
        let x = rest_corners.map(|p| deform * p + Vector3::new(0.001, -0.002, 0.0005));
        let exact = triangle_hessian(&rest, &x, false);
        let split = triangle_hessian(&rest, &x, true);
        let whole = triangle_hessian_by_full_projection(&rest, &x);
        assert_eq!(triangle_hessian_pair(&rest, &x), (exact, split));
        let scale = exact.norm();
        assert!(
            (split - whole).norm() <= 1e-10 * scale,
            "split and whole projections differ by {:e} of {scale:e}",
            (split - whole).norm()
        );
        if exact.symmetric_eigenvalues().min() < -1e-9 * scale {
            indefinite += 1;
        } else if (split - exact).norm() == 0.0 {
            stretched += 1;
        }
    }
    assert!(
        indefinite >= 50 && stretched >= 20,
        "{indefinite} indefinite, {stretched} as they were"
    );
}

/// The quasi-static solver on the strip of the test above: its ends pinned at a prescribed
/// stretch, the interior starting at rest. Equilibrium is the homogeneous stretch (every vertex
/// at (1 + ε)·X) and the end's reaction the law's nominal stress (1 + ε)·σ(E), in closed form.
#[test]
fn quasi_static_equilibrium_of_a_stretched_strip_is_the_homogeneous_stretch() {
    use skinage::skin::assembled::{quasi_static_step, AssembledSystem, NewtonSettings};
    let (nx, ny, cell) = (8usize, 2usize, 0.002);
    let mut text = String::new();
    for j in 0..=ny {
        for i in 0..=nx {
            text += &format!("v {} {} 0\nvt 0 0\n", i as f64 * cell, j as f64 * cell);
        }
    }
    let id = |i: usize, j: usize| j * (nx + 1) + i + 1;
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            text += &format!("f {a}/{a} {b}/{b} {c}/{c}\nf {a}/{a} {c}/{c} {d}/{d}\n");
        }
    }
    let options = LoadOptions {
        unit: LengthUnit::M,
        scale: 1.0,
    };
    let (mesh, _) = parse_obj(Path::new("strip.obj"), &text, options).unwrap();
    let pinned: Vec<bool> = (0..mesh.vertex_count())
        .map(|v| v % (nx + 1) == 0 || v % (nx + 1) == nx)
        .collect();
    let model = sheet_model(&mesh, 1e-12, &pinned);
    let m = material();
    for strain in [0.05, 0.34] {
        let mut state = model.rest_state();
        for (v, x) in state.positions_m.iter_mut().enumerate() {
            if v % (nx + 1) == nx {
                x.x *= 1.0 + strain;
            }
        }
        let mut scratch = model.scratch();
        let mut system = AssembledSystem::new(&model).unwrap();
        let settings = NewtonSettings {
            max_iterations: 50,
            tolerance_m: 1e-13,
        };
        quasi_static_step(
            &model,
            &mut system,
            &mut state,
            &mut scratch,
            &[],
            &settings,
        )
        .unwrap();
        assert_eq!(system.counts.unconverged, 0, "{:?}", system.counts);
        for (v, x) in state.positions_m.iter().enumerate() {
            let expected = mesh.vertex_positions_m[v]
                .coords
                .component_mul(&Vector3::new(1.0 + strain, 1.0, 1.0));
            assert!(
                (x - expected).norm() <= 1e-10,
                "ε = {strain}, vertex {v}: {x} vs {expected}"
            );
        }
        let reaction: f64 = (0..mesh.vertex_count())
            .filter(|v| v % (nx + 1) == nx)
            .map(|v| -model.internal_force(v, &scratch).x)
            .sum();
        let section = m.dermis_thickness_m * ny as f64 * cell;
        let green = 0.5 * ((1.0 + strain) * (1.0 + strain) - 1.0);
        let nominal = (1.0 + strain) * m.stress_pa(green);
        assert!(
            ((reaction / section) - nominal).abs() <= 1e-7 * nominal,
            "ε = {strain}: reaction {} Pa against the law's {nominal} Pa",
            reaction / section
        );
    }
}

/// The Hessian −∂f/∂x of one triangle at `x` by central differences of its forces (9×9, N/m),
/// symmetrised.
fn finite_difference_hessian(
    rest: &TriangleRest,
    x: &[Vector3<f64>; 3],
) -> nalgebra::SMatrix<f64, 9, 9> {
    let h = 1e-9;
    let mut hessian = nalgebra::SMatrix::<f64, 9, 9>::zeros();
    for column in 0..9 {
        let (mut plus, mut minus) = (*x, *x);
        plus[column / 3][column % 3] += h;
        minus[column / 3][column % 3] -= h;
        let (fp, fm) = (respond(rest, &plus), respond(rest, &minus));
        for row in 0..9 {
            hessian[(row, column)] =
                -(fp.forces_n[row / 3][row % 3] - fm.forces_n[row / 3][row % 3]) / (2.0 * h);
        }
    }
    (hessian + hessian.transpose()) * 0.5
}

/// The principal measure's free modes (issue 24.2): one principal triangle's energy depends only
/// on the stretch along its wrinkle segment, so of its 9 − 6 = 3 in-plane deformation modes two
/// cost nothing (stretch along the muscle, and shear); the rosette (a full membrane) has none.
/// Counted as the Hessian's null space at rest beyond the 6 rigid motions, by finite differences
/// of the forces (κ = 1 so the law is smooth through zero strain), and shown directly: a 30 %
/// compression along the muscle leaves every force at zero. Would fail on a measure that resisted
/// all in-plane strain (the rosette's count, 0) or on one with no stiffness at all (3).
#[test]
fn a_principal_triangle_has_two_zero_energy_deformations_and_the_rosette_none() {
    let m = Material {
        compression_factor: 1.0,
        ..material()
    };
    // A tilted rest triangle (no axis-aligned accidents), edges of 6–10 mm.
    let tilt = Matrix3::new(0.9, -0.3, 0.1, 0.3, 0.9, -0.2, 0.0, 0.3, 0.95);
    let rest_corners = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.009, 0.001, 0.0),
        Vector3::new(0.002, 0.008, 0.0),
    ]
    .map(|p| tilt * p);
    let in_plane_direction = (rest_corners[2] - rest_corners[0]).normalize();
    let zero_modes = |direction: Option<Vector3<f64>>| {
        let rest = TriangleRest::new(rest_corners, &m, direction).unwrap();
        let hessian = finite_difference_hessian(&rest, &rest_corners);
        let eigenvalues = hessian.symmetric_eigenvalues();
        let largest = eigenvalues.amax();
        assert!(largest > 0.0);
        eigenvalues
            .iter()
            .filter(|e| e.abs() <= 1e-6 * largest)
            .count()
            - 6
    };
    assert_eq!(zero_modes(Some(in_plane_direction)), 2, "principal");
    assert_eq!(zero_modes(None), 0, "rosette");

    // 30 % shorter along the muscle, unchanged across it: the wrinkle segment keeps its length.
    let rest = TriangleRest::new(rest_corners, &m, Some(in_plane_direction)).unwrap();
    let compressed =
        rest_corners.map(|p| p - in_plane_direction * (0.3 * p.dot(&in_plane_direction)));
    let forces = respond(&rest, &compressed).forces_n;
    let largest_force_n = forces.iter().map(|f| f.norm()).fold(0.0, f64::max);
    // For scale: the same compression costs the rosette triangle forces of order 0.1 N.
    let rosette = TriangleRest::new(rest_corners, &m, None).unwrap();
    let rosette_force_n = respond(&rosette, &compressed)
        .forces_n
        .iter()
        .map(|f| f.norm())
        .fold(0.0, f64::max);
    assert!(
        largest_force_n <= 1e-9 * rosette_force_n,
        "{largest_force_n:e} N against the rosette's {rosette_force_n:e} N"
    );
}

/// A tilted principal triangle of edges 6–10 mm, its rest corners and an in-plane muscle
/// direction (along edge 2).
fn tilted_principal_triangle() -> ([Vector3<f64>; 3], Vector3<f64>) {
    let tilt = Matrix3::new(0.9, -0.3, 0.1, 0.3, 0.9, -0.2, 0.0, 0.3, 0.95);
    let corners = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.009, 0.001, 0.0),
        Vector3::new(0.002, 0.008, 0.0),
    ]
    .map(|p| tilt * p);
    let direction = (corners[2] - corners[0]).normalize();
    (corners, direction)
}

/// `corners` stretched by `stretch` along the unit `axis` (a homogeneous deformation).
fn stretched_along(
    corners: &[Vector3<f64>; 3],
    axis: Vector3<f64>,
    stretch: f64,
) -> [Vector3<f64>; 3] {
    corners.map(|p| p + axis * ((stretch - 1.0) * p.dot(&axis)))
}

/// The stabilised model closes the free modes: the same triangle as the zero-mode test above,
/// with the membrane term, has no zero-energy deformation beyond rigid motion (the paper's has
/// two). Fails on a stabiliser of weight 0 (2 modes, the paper's count).
#[test]
fn a_stabilised_principal_triangle_has_no_zero_energy_deformation() {
    let m = Material {
        compression_factor: 1.0,
        ..material()
    };
    let (rest_corners, direction) = tilted_principal_triangle();
    let paper = TriangleRest::new(rest_corners, &m, Some(direction)).unwrap();
    let zero_modes = |rest: &TriangleRest| {
        let eigenvalues = finite_difference_hessian(rest, &rest_corners).symmetric_eigenvalues();
        let largest = eigenvalues.amax();
        eigenvalues
            .iter()
            .filter(|e| e.abs() <= 1e-6 * largest)
            .count()
            - 6
    };
    assert_eq!(zero_modes(&paper), 2);
    let stabilised = paper.with_stabiliser(rest_corners, skinage::skin::STABILISER_WEIGHT);
    assert_eq!(zero_modes(&stabilised), 0);
    // A rosette triangle is left as it is: it has no free modes to close.
    let rosette = TriangleRest::new(rest_corners, &m, None).unwrap();
    assert_eq!(rosette.with_stabiliser(rest_corners, 0.1), rosette);
}

/// The stabilised energy is the paper's plus w times the rosette's, by hand on homogeneous
/// deformations of the segment's frame. Across the segment (the paper's free mode) a stretch s
/// leaves the segment's length, so the paper's energy is 0 and the stabilised one is
/// w·h·A₀·w(E) with E = (s² − 1)/2 the one nonzero principal Green strain; along the segment the
/// paper's energy is h·A₀·[w(s − 1) + w(1/s − 1)] and the membrane adds w·h·A₀·w((s² − 1)/2).
/// The forces are the stabilised energy's gradient (central differences) and the paper's forces
/// plus the membrane's. Fails on a stabiliser whose weight is not applied (10 times the energy)
/// or whose forces are left out of the kernel (the gradient check).
#[test]
fn the_stabilised_energy_is_the_papers_plus_the_weighted_membrane_by_hand() {
    use skinage::skin::hessian::triangle_energy_j;
    let m = material();
    let w = skinage::skin::STABILISER_WEIGHT;
    let (rest_corners, direction) = tilted_principal_triangle();
    let paper = TriangleRest::new(rest_corners, &m, Some(direction)).unwrap();
    let stabilised = paper.with_stabiliser(rest_corners, w);
    let volume = m.dermis_thickness_m * paper.rest_area_m2;
    let normal = (rest_corners[1] - rest_corners[0])
        .cross(&(rest_corners[2] - rest_corners[0]))
        .normalize();
    let segment = normal.cross(&direction);
    for stretch in [0.8, 0.97, 1.05, 1.2, 1.5] {
        let green = 0.5 * (stretch * stretch - 1.0);
        // Across the segment: along the muscle direction.
        let x = stretched_along(&rest_corners, direction, stretch);
        let hand = w * volume * energy_density(&m, green);
        let energy = triangle_energy_j(&stabilised, &x);
        assert!(triangle_energy_j(&paper, &x).abs() <= 1e-12 * hand);
        assert!(
            (energy - hand).abs() <= 1e-9 * hand,
            "across, stretch {stretch}: {energy:e} J, by hand {hand:e} J"
        );
        // Along the segment.
        let x = stretched_along(&rest_corners, segment, stretch);
        let paper_hand =
            volume * (energy_density(&m, stretch - 1.0) + energy_density(&m, 1.0 / stretch - 1.0));
        let hand = paper_hand + w * volume * energy_density(&m, green);
        let energy = triangle_energy_j(&stabilised, &x);
        assert!(
            (energy - hand).abs() <= 1e-9 * hand,
            "along, stretch {stretch}: {energy:e} J, by hand {hand:e} J"
        );
        // Forces: −∇ of the stabilised energy, and the paper's plus the membrane's.
        let x = x.map(|p| p + Vector3::new(0.0, 0.0, 1e-4 * p.x * 1e3));
        let forces = respond(&stabilised, &x).forces_n;
        let paper_forces = respond(&paper, &x).forces_n;
        let membrane = TriangleRest {
            thickness_m: w * m.dermis_thickness_m,
            ..TriangleRest::new(rest_corners, &m, None).unwrap()
        };
        let membrane_forces = respond(&membrane, &x).forces_n;
        let scale = forces.iter().map(|f| f.norm()).fold(0.0, f64::max);
        let h = 1e-9;
        for c in 0..3 {
            let sum = paper_forces[c] + membrane_forces[c];
            assert!((forces[c] - sum).norm() <= 1e-12 * scale, "corner {c}");
            for axis in 0..3 {
                let (mut plus, mut minus) = (x, x);
                plus[c][axis] += h;
                minus[c][axis] -= h;
                let gradient = (triangle_energy_j(&stabilised, &plus)
                    - triangle_energy_j(&stabilised, &minus))
                    / (2.0 * h);
                assert!(
                    (forces[c][axis] + gradient).abs() <= 1e-6 * scale,
                    "stretch {stretch}, corner {c}, axis {axis}: {} N against −∇W {} N",
                    forces[c][axis],
                    -gradient
                );
            }
        }
    }
}

/// The free-mode measure splits a triangle's Green strain by hand: a stretch s across the
/// segment (along the muscle) is all free (E_yy = (s² − 1)/2, share 1), one along the segment
/// none (E_xx = (s² − 1)/2), a simple shear γ in the segment's frame gives E_xy = γ/2 and
/// E_yy = γ²/2. Fails on a measure that reads the strain in the muscle's frame
/// rather than the segment's (the first two swap).
#[test]
fn the_free_mode_share_splits_the_strain_along_and_across_the_segment_by_hand() {
    use skinage::skin::free_modes::segment_strain;
    let m = material();
    let (rest_corners, direction) = tilted_principal_triangle();
    let rest = TriangleRest::new(rest_corners, &m, Some(direction)).unwrap();
    let normal = (rest_corners[1] - rest_corners[0])
        .cross(&(rest_corners[2] - rest_corners[0]))
        .normalize();
    let segment = normal.cross(&direction);
    let s = 1.1;
    let green = 0.5 * (s * s - 1.0);
    let across = segment_strain(
        &rest,
        &rest_corners,
        &stretched_along(&rest_corners, direction, s),
    )
    .unwrap();
    assert!((across.across - green).abs() < 1e-12, "{across:?}");
    assert!(across.along.abs() < 1e-12 && across.shear.abs() < 1e-12);
    assert!((across.free_squared() / across.norm_squared() - 1.0).abs() < 1e-12);
    let along = segment_strain(
        &rest,
        &rest_corners,
        &stretched_along(&rest_corners, segment, s),
    )
    .unwrap();
    assert!((along.along - green).abs() < 1e-12, "{along:?}");
    assert!(along.free_squared() <= 1e-20);
    // Simple shear: the point at y across the segment moves γ·y along it.
    let gamma = 0.2;
    let sheared = rest_corners.map(|p| p + segment * (gamma * p.dot(&direction)));
    let shear = segment_strain(&rest, &rest_corners, &sheared).unwrap();
    // (The segment's sense is the order of its ends: the shear's sign is not the point.)
    assert!((shear.shear.abs() - 0.5 * gamma).abs() < 1e-12, "{shear:?}");
    assert!(
        (shear.across - 0.5 * gamma * gamma).abs() < 1e-12,
        "{shear:?}"
    );
    assert!(shear.along.abs() < 1e-12);
    // A rosette triangle has no segment.
    let rosette = TriangleRest::new(rest_corners, &m, None).unwrap();
    assert!(segment_strain(&rosette, &rest_corners, &rest_corners).is_none());
}

/// A rest triangle in the xy-plane, 6–12 mm a side, drawn from `draws` (the Hessian tests').
fn random_rest_triangle(draws: &mut Draws) -> [Vector3<f64>; 3] {
    [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(
            draws.between(0.006, 0.012),
            draws.between(-0.002, 0.002),
            0.0,
        ),
        Vector3::new(
            draws.between(-0.002, 0.008),
            draws.between(0.006, 0.012),
            0.0,
        ),
    ]
}

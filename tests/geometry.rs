//! B-spline patches and the thin-plate-spline warp against analytic facts.

use nalgebra::{Point2, Point3};
use skinage::geometry::bspline::{BSplinePatch, PatchError};
use skinage::geometry::tps::ThinPlateSpline;

/// A curved sheet of key points, metres: `across` × `along`.
fn open_grid(across: usize, along: usize) -> Vec<Vec<Point3<f64>>> {
    (0..across)
        .map(|i| {
            (0..along)
                .map(|j| {
                    let (x, y) = (0.01 * i as f64 + 0.002 * (j as f64).sin(), 0.012 * j as f64);
                    Point3::new(x, y, 0.004 * (x * 60.0).sin() * (y * 40.0).cos())
                })
                .collect()
        })
        .collect()
}

/// Rings around an ellipse, like an orbicularis oculi.
fn ring_grid(around: usize, rings: usize) -> Vec<Vec<Point3<f64>>> {
    (0..around)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / around as f64;
            (0..rings)
                .map(|j| {
                    let r = 0.02 + 0.01 * j as f64;
                    Point3::new(r * a.cos(), 0.6 * r * a.sin(), 0.003 * (2.0 * a).cos())
                })
                .collect()
        })
        .collect()
}

#[test]
fn patches_pass_through_every_key_point() {
    for (grid, periodic) in [
        (open_grid(2, 2), false),
        (open_grid(3, 3), false),
        (open_grid(4, 5), false),
        (open_grid(6, 4), false),
        (ring_grid(8, 3), true),
        (ring_grid(12, 2), true),
    ] {
        let patch = BSplinePatch::interpolate(&grid, periodic).unwrap();
        for (i, column) in grid.iter().enumerate() {
            for (j, q) in column.iter().enumerate() {
                let p = patch.point(patch.u_parameters[i], patch.v_parameters[j]);
                assert!((p - q).norm() < 1e-9, "({i}, {j}): {:e} m", (p - q).norm());
            }
        }
    }
}

#[test]
fn derivatives_agree_with_finite_differences() {
    for (grid, periodic) in [
        (open_grid(4, 5), false),
        (open_grid(3, 2), false),
        (ring_grid(8, 3), true),
    ] {
        let patch = BSplinePatch::interpolate(&grid, periodic).unwrap();
        let h = 1e-6;
        for &(u, v) in &[
            (0.13, 0.27),
            (0.5, 0.5),
            (0.71, 0.88),
            (0.33, 0.05),
            (0.97, 0.61),
        ] {
            let (_, su, sv) = patch.evaluate(u, v);
            let fd_u = (patch.point(u + h, v) - patch.point(u - h, v)) / (2.0 * h);
            let fd_v = (patch.point(u, v + h) - patch.point(u, v - h)) / (2.0 * h);
            assert!(
                (su - fd_u).norm() <= 1e-6 * su.norm().max(1e-3),
                "Su at ({u}, {v})"
            );
            assert!(
                (sv - fd_v).norm() <= 1e-6 * sv.norm().max(1e-3),
                "Sv at ({u}, {v})"
            );
        }
    }
}

/// Uniform periodic cubics are C² everywhere, the seam u = 0 ≡ 1 included: position, ∂S/∂u and
/// the one-sided difference quotients of ∂S/∂u (→ ∂²S/∂u²) agree across it.
#[test]
fn a_closed_patch_is_c2_across_its_seam() {
    let patch = BSplinePatch::interpolate(&ring_grid(8, 3), true).unwrap();
    for v in [0.0, 0.4, 1.0] {
        let (p0, su0, _) = patch.evaluate(0.0, v);
        let (p1, su1, _) = patch.evaluate(1.0 - 1e-12, v);
        assert!((p0 - p1).norm() < 1e-12);
        assert!((su0 - su1).norm() < 1e-9 * su0.norm());
        let mut previous_gap = f64::INFINITY;
        for h in [1e-3, 1e-4, 1e-5] {
            let right = (patch.evaluate(h, v).1 - su0) / h;
            let left = (su0 - patch.evaluate(1.0 - h, v).1) / h;
            let gap = (right - left).norm();
            assert!(
                gap < previous_gap || gap < 1e-6,
                "second derivative jumps at the seam: {gap}"
            );
            previous_gap = gap;
        }
        assert!(previous_gap < 1e-3 * (patch.evaluate(0.5, v).1.norm()));
    }
}

#[test]
fn degenerate_grids_are_refused() {
    let mut grid = open_grid(3, 3);
    grid[1][2] = grid[1][1];
    assert!(matches!(
        BSplinePatch::interpolate(&grid, false),
        Err(PatchError::Coincident {
            across: 1,
            along: 1,
            direction: "v"
        })
    ));
    assert!(matches!(
        BSplinePatch::interpolate(&open_grid(1, 3), false),
        Err(PatchError::TooFewPoints { .. })
    ));
    let mut ragged = open_grid(3, 3);
    ragged[2].pop();
    assert!(matches!(
        BSplinePatch::interpolate(&ragged, false),
        Err(PatchError::Ragged)
    ));
}

#[test]
fn closest_point_finds_the_foot_of_the_perpendicular() {
    let patch = BSplinePatch::interpolate(&open_grid(4, 5), false).unwrap();
    for &(u, v) in &[(0.3, 0.4), (0.6, 0.7), (0.5, 0.2)] {
        let (p, su, sv) = patch.evaluate(u, v);
        let normal = su.cross(&sv).normalize();
        let x = p + normal * 0.003;
        let (cu, cv, d) = patch.closest_point(x);
        assert!(
            (cu - u).abs() < 1e-7 && (cv - v).abs() < 1e-7,
            "({cu}, {cv}) vs ({u}, {v})"
        );
        assert!((d - 0.003).abs() < 1e-9);
    }
}

#[test]
fn contraction_maps_control_points_affinely() {
    // Scaling every control point about C scales the surface about C (affine invariance).
    let patch = BSplinePatch::interpolate(&ring_grid(8, 3), true).unwrap();
    let centre = Point3::new(0.001, -0.002, 0.0);
    let scaled = patch.map_control_points(|_, _, p| centre + (p - centre) * 0.7);
    for &(u, v) in &[(0.1, 0.2), (0.55, 0.9)] {
        let expected = centre + (patch.point(u, v) - centre) * 0.7;
        assert!((scaled.point(u, v) - expected).norm() < 1e-15);
    }
    let identity = patch.map_control_points(|_, _, p| p);
    assert_eq!(identity, patch);
}

#[test]
fn the_warp_hits_its_feature_points_and_reproduces_affine_maps() {
    let sources = [
        Point2::new(0.2f64, 0.3),
        Point2::new(0.8, 0.25),
        Point2::new(0.5, 0.9),
        Point2::new(0.45, 0.5),
        Point2::new(0.3, 0.7),
        Point2::new(0.7, 0.65),
    ];
    let bent: Vec<Point2<f64>> = sources
        .iter()
        .map(|p| Point2::new(p.x + 0.05 * (p.y * 5.0f64).sin(), p.y + 0.03 * p.x * p.x))
        .collect();
    let warp = ThinPlateSpline::fit(&sources, &bent).unwrap();
    for (s, t) in sources.iter().zip(&bent) {
        assert!((warp.apply(*s) - t).norm() < 1e-12);
    }
    let affine =
        |p: &Point2<f64>| Point2::new(1.1 * p.x - 0.2 * p.y + 0.05, 0.3 * p.x + 0.9 * p.y - 0.1);
    let targets: Vec<Point2<f64>> = sources.iter().map(affine).collect();
    let warp = ThinPlateSpline::fit(&sources, &targets).unwrap();
    for q in [
        Point2::new(0.1, 0.1),
        Point2::new(0.9, 0.95),
        Point2::new(0.5, 0.5),
    ] {
        assert!((warp.apply(q) - affine(&q)).norm() < 1e-12);
    }
    let collinear = [
        Point2::new(0.0, 0.0),
        Point2::new(0.5, 0.5),
        Point2::new(1.0, 1.0),
    ];
    assert!(ThinPlateSpline::fit(&collinear, &collinear).is_err());
}

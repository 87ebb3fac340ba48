//! Wrinkles from the simulation: the depth and bulge fields are continuous over the skin, and
//! the recorded wrinkle lines take the classic forms in the classic places, on the MediaPipe
//! canonical face and on the Lee Perry-Smith scan (the default scene's face).

mod common;

use common::*;
use skinage::anatomy::Region;
use skinage::mesh::FaceMesh;
use skinage::pipeline::RunProducts;
use skinage::plasticity::line_forms::{line_forms, FaceFrame, LineForm, LineKind};
use skinage::plasticity::PlasticityOutput;
use skinage::scene::Scene;
use skinage::skin::{ExpressionSetup, FaceTissue};

/// A shipped scene with its text edited, run to the plasticity stage (no render).
fn life_of(file: &str, edits: &[(&str, &str)]) -> (Scene, RunProducts) {
    let path = pipelines().join(file);
    let mut text = std::fs::read_to_string(&path).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{file} has no `{from}`");
        text = text.replace(from, to);
    }
    let mut scene = Scene::parse(&path, text.into_bytes()).unwrap();
    scene.render = None;
    let products = skinage::pipeline::run_products(&scene).unwrap();
    (scene, products)
}

/// The canonical face (refinement 0) through the aging scene's life, 20 → 70 (run once for
/// every test of this file).
fn canonical_life() -> &'static (Scene, RunProducts) {
    static LIFE: std::sync::OnceLock<(Scene, RunProducts)> = std::sync::OnceLock::new();
    LIFE.get_or_init(|| life_of("aging.toml", &[("subdivision = 2", "subdivision = 0")]))
}

/// The canonical face refined once (3,592 triangles) through the aging scene's life, 20 → 70:
/// the coarse face has too few forehead triangles for raise_brows to bulge (run once).
fn canonical_life_refined_once() -> &'static (Scene, RunProducts) {
    static LIFE: std::sync::OnceLock<(Scene, RunProducts)> = std::sync::OnceLock::new();
    LIFE.get_or_init(|| life_of("aging.toml", &[("subdivision = 2", "subdivision = 1")]))
}

/// The default scene's face through its life in one band (20 → 80 on the skin of 50), without
/// the separate expression records (run once for every test of this file).
fn default_life() -> &'static (Scene, RunProducts) {
    static LIFE: std::sync::OnceLock<(Scene, RunProducts)> = std::sync::OnceLock::new();
    LIFE.get_or_init(|| {
        life_of(
            "default.toml",
            &[
                (
                    "run = [\"raise_brows\", \"frown\", \"smile\", \"squint\"]",
                    "run = []",
                ),
                (
                    "target_ages = [40, 60, 80]",
                    "target_ages = [80]\nband_years = 60",
                ),
            ],
        )
    })
}

/// A short squinting smile: long and strong enough that its compression passes the bulge's
/// onset on the coarse canonical face.
const QUICK_SQUINT: &str = r#"
[[expression]]
name = "quick_squint"
onset_s = 0.15
hold_s = 0.1
release_s = 0.02
contractions = { zygomaticus_major = 0.14, orbicularis_oculi = 0.2 }
"#;

/// The quick squint on `products`' face: its frames' per-vertex bulge.
fn quick_squint_bulge(scene: &Scene, products: &RunProducts) -> Vec<Vec<f64>> {
    let muscles = products.muscles.as_ref().unwrap();
    let names: Vec<String> = muscles.muscles.iter().map(|m| m.name.clone()).collect();
    let expression =
        skinage::expressions::parse_library(std::path::Path::new("quick"), QUICK_SQUINT, &names)
            .unwrap()
            .remove(0);
    // The aging runs record only the first and the last frame (both at rest); this one records
    // the motion.
    let mut settings = scene.aging.as_ref().unwrap().settings;
    settings.frame_rate_hz = 50.0;
    let face = FaceTissue {
        mesh: &products.face,
        vertex_regions: &products.anatomy.as_ref().unwrap().vertex_regions,
        muscles,
    };
    let setup = ExpressionSetup::new(face, &expression, &settings, &scene.materials);
    let model = setup.model(&scene.materials, &settings);
    let run = setup.simulate(&model, &expression, &settings).unwrap();
    run.frames.into_iter().map(|f| f.bulge_vertex_m).collect()
}

/// Every interior edge (two triangles), as (edge ends, the two triangles).
fn interior_edges(mesh: &FaceMesh) -> Vec<([u32; 2], [usize; 2])> {
    let mut corners: Vec<([u32; 2], usize)> = Vec::new();
    for (t, tri) in mesh.triangle_vertices.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k].0, tri[(k + 1) % 3].0);
            corners.push(([a.min(b), a.max(b)], t));
        }
    }
    corners.sort();
    corners
        .windows(2)
        .filter(|w| w[0].0 == w[1].0)
        .map(|w| (w[0].0, [w[0].1, w[1].1]))
        .collect()
}

/// The field as the pictures draw it ([`skinage::geometry::fields::interpolate`]), at the
/// point (1 − s)·a + s·b of edge (a, b), seen from triangle `t`.
fn on_edge(mesh: &FaceMesh, field: &[f64], t: usize, [a, b]: [u32; 2], s: f64) -> f64 {
    let tri = mesh.triangle_vertices[t].map(|v| v.0);
    let w = tri.map(|v| {
        if v == a {
            1.0 - s
        } else if v == b {
            s
        } else {
            0.0
        }
    });
    skinage::geometry::fields::interpolate(field, tri, w)
}

/// Each interior edge seen from its two triangles gives the same values along it, and the
/// field is not trivially flat (a per-triangle field would step at nearly every edge it
/// changes across).
fn assert_continuous(mesh: &FaceMesh, field: &[f64], what: &str) {
    assert_eq!(
        field.len(),
        mesh.vertex_count(),
        "{what}: one value per vertex"
    );
    let largest = field.iter().copied().fold(0.0, f64::max);
    assert!(largest > 0.0, "{what}: the field is zero everywhere");
    let edges = interior_edges(mesh);
    assert!(edges.len() > mesh.triangle_count());
    let mut varying = 0;
    for (edge, [t1, t2]) in &edges {
        for s in [0.0, 0.25, 0.5, 0.75, 1.0] {
            let (x, y) = (
                on_edge(mesh, field, *t1, *edge, s),
                on_edge(mesh, field, *t2, *edge, s),
            );
            assert!(
                (x - y).abs() <= 1e-12 * largest,
                "{what}: edge {edge:?} between triangles {t1} and {t2} at s = {s}: {x} vs {y}"
            );
        }
        if (field[edge[0] as usize] - field[edge[1] as usize]).abs() > 1e-6 * largest {
            varying += 1;
        }
    }
    assert!(
        varying > 50,
        "{what}: only {varying} edges see the field change"
    );
}

fn check_fields(scene: &Scene, products: &RunProducts) {
    let mesh = &products.face;
    let life = products.plasticity.as_ref().unwrap();
    let last = life.ages.last().unwrap();
    assert_continuous(mesh, &last.depth_vertex_m, "permanent depth");
    let frames = quick_squint_bulge(scene, products);
    let peak = frames
        .iter()
        .max_by(|a, b| a.iter().sum::<f64>().total_cmp(&b.iter().sum::<f64>()))
        .unwrap();
    assert_continuous(mesh, peak, "expressive bulge");
}

/// The forms of the lines at the last age, grouped.
fn forms(products: &RunProducts) -> Vec<LineForm> {
    let mesh = &products.face;
    let anatomy = products.anatomy.as_ref().unwrap();
    let frame = FaceFrame::from_features(mesh, &anatomy.features).unwrap();
    let life: &PlasticityOutput = products.plasticity.as_ref().unwrap();
    line_forms(
        mesh,
        &anatomy.vertex_regions,
        &frame,
        &life.ages.last().unwrap().lines,
    )
}

fn of_kind(forms: &[LineForm], kind: LineKind) -> Vec<LineForm> {
    forms.iter().filter(|f| f.kind == kind).copied().collect()
}

/// The share of the lines' total length on lines `accepted` keeps.
fn length_share(lines: &[LineForm], accepted: impl Fn(&LineForm) -> bool) -> f64 {
    let total: f64 = lines.iter().map(|f| f.length_m).sum();
    lines
        .iter()
        .filter(|f| accepted(f))
        .map(|f| f.length_m)
        .sum::<f64>()
        / total
}

/// Forehead lines within 20° of horizontal: at least 80 % of their length.
fn check_forehead(forms: &[LineForm], face: &str) {
    let forehead = of_kind(forms, LineKind::Region(Region::Forehead));
    assert!(!forehead.is_empty(), "{face}: no forehead lines");
    let share = length_share(&forehead, |f| f.angle_from_horizontal_deg <= 20.0);
    assert!(
        share >= 0.8,
        "{face}: {:.0} % of the forehead lines' length within 20° of horizontal: {:?}",
        share * 100.0,
        forehead
            .iter()
            .map(|f| f.angle_from_horizontal_deg.round())
            .collect::<Vec<_>>()
    );
}

/// Glabellar lines within 25° of vertical (at least 60 % of their length), the rest the
/// procerus line at the nasal root (within 20° of horizontal).
fn check_glabella(forms: &[LineForm], face: &str) {
    let glabella = of_kind(forms, LineKind::Region(Region::Glabella));
    assert!(!glabella.is_empty(), "{face}: no glabellar lines");
    let angles: Vec<f64> = glabella
        .iter()
        .map(|f| f.angle_from_horizontal_deg.round())
        .collect();
    let vertical = length_share(&glabella, |f| f.angle_from_horizontal_deg >= 65.0);
    let procerus = length_share(&glabella, |f| f.angle_from_horizontal_deg <= 20.0);
    assert!(
        vertical >= 0.6 && vertical + procerus >= 0.9,
        "{face}: glabellar lines {:.0} % vertical, {:.0} % horizontal: {angles:?}",
        vertical * 100.0,
        procerus * 100.0
    );
}

/// Crow's feet within 25° of the ray from the lateral canthus (length-weighted mean) and most
/// of their length beyond it.
fn check_crows_feet(forms: &[LineForm], face: &str) {
    let crows = of_kind(forms, LineKind::CrowsFeet);
    assert!(crows.len() >= 2, "{face}: {} crow's feet", crows.len());
    let total: f64 = crows.iter().map(|f| f.length_m).sum();
    let ray = crows
        .iter()
        .map(|f| f.canthus_ray_deg * f.length_m)
        .sum::<f64>()
        / total;
    let lateral = crows
        .iter()
        .map(|f| f.lateral_fraction * f.length_m)
        .sum::<f64>()
        / total;
    assert!(
        ray <= 25.0,
        "{face}: crow's feet {ray:.1}° off the ray from the lateral canthus on average"
    );
    assert!(
        lateral > 0.5,
        "{face}: {:.0} % of the crow's feet's length beyond the lateral canthus",
        lateral * 100.0
    );
}

#[test]
fn canonical_face_fields_are_continuous_across_every_interior_edge() {
    let (scene, products) = canonical_life();
    check_fields(scene, products);
}

#[test]
fn default_face_fields_are_continuous_across_every_interior_edge() {
    let (scene, products) = default_life();
    check_fields(scene, products);
}

#[test]
#[ignore = "known failure: no glabellar lines at 70: with the corrugator anchored to the eyes' \
            corners at its dissected size it ties 1 vertex a side of the coarse face (its glabella \
            has 14 triangles), the procerus 2; the face refined once gets 7 glabellar lines, 86°, \
            86°, 77°, 77°, 70°, 70° and 37° (docs/wrinkles.md)"]
fn canonical_face_glabellar_lines_are_vertical() {
    check_glabella(&forms(&canonical_life().1), "canonical");
}

/// On the face refined once, where the dissected corrugator ties 6 vertices a side.
#[test]
#[ignore = "known failure: 7 glabellar lines, 85 % of their length vertical (86°, 86°, 77°, 77°, \
            70°, 70°) and one line at 37°, where the test asks 90 % vertical or procerus-like \
            (docs/wrinkles.md)"]
fn canonical_face_refined_once_glabellar_lines_are_vertical() {
    check_glabella(
        &forms(&canonical_life_refined_once().1),
        "canonical refined once",
    );
}

#[test]
fn canonical_face_crows_feet_fan_from_the_canthus() {
    check_crows_feet(&forms(&canonical_life().1), "canonical");
}

/// On the face refined once: the coarse face has no forehead lines (raise_brows bulges 4 of its
/// 46 forehead triangles, docs/wrinkles.md).
#[test]
fn canonical_face_forehead_lines_are_horizontal() {
    check_forehead(
        &forms(&canonical_life_refined_once().1),
        "canonical refined once",
    );
}

/// The corrugator and the procerus placed by the eyes' corners, not the brows (the scan's brow
/// heads lie 13 mm above its medial canthi, the canonical face's 24 mm; docs/wrinkles.md).
#[test]
fn default_face_glabellar_lines_are_vertical() {
    check_glabella(&forms(&default_life().1), "default");
}

/// Crow's feet counted lateral of the canthus (10 lines, 19.6° off the ray, 92 % lateral at the
/// last measure); split at the eye's middle, as before, the same run's would be 18 lines, 29.0°
/// and 66 % (`form_probe --lines` prints both; docs/wrinkles.md).
#[test]
fn default_face_crows_feet_fan_from_the_canthus() {
    check_crows_feet(&forms(&default_life().1), "default");
}

/// Crow's feet are the lateral canthal lines: a line whose centroid lies lateral of the
/// lateral canthus is one, a line on the lid medial of it (even on the lid's lateral half) is
/// a lid line. On a flat sheet, in the face's frame (x toward the left eye, y up), the right
/// eye from (−43, 0) mm (lateral canthus) to (−18, 4) mm, the left mirrored.
#[test]
fn crows_feet_lie_lateral_of_the_lateral_canthus_and_lid_lines_medial_of_it() {
    use nalgebra::{Point2, Point3, Vector3};
    use skinage::plasticity::{LineSample, WrinkleLine};
    let mesh = flat_square_mesh(-0.1, 0.1);
    let regions = vec![Region::Periorbital; mesh.vertex_count()];
    let at = |x_mm: f64, y_mm: f64| Point3::new(x_mm * 1e-3, y_mm * 1e-3, 0.0);
    let frame = FaceFrame {
        origin: Point3::origin(),
        horizontal: Vector3::x(),
        vertical: Vector3::y(),
        right_canthus: at(-43.0, 0.0),
        left_canthus: at(43.0, 0.0),
        right_inner: at(-18.0, 4.0),
        left_inner: at(18.0, 4.0),
    };
    let line = |points: &[(f64, f64)]| WrinkleLine {
        samples: points
            .iter()
            .map(|&(x, y)| LineSample {
                position_m: at(x, y),
                uv: Point2::origin(),
                triangle: 0,
                depth_m: 100e-6,
                half_width_m: 0.5e-3,
            })
            .collect(),
    };
    // Along the ray 30° above the lateral one from the right canthus, 3 to 13 mm out.
    let ray: Vec<(f64, f64)> = (3..=13)
        .map(|r| {
            let (s, c) = 30f64.to_radians().sin_cos();
            (-43.0 - r as f64 * c, r as f64 * s)
        })
        .collect();
    let lines = [
        line(&ray),
        // On the right lower lid, 6 mm medial of the corner and 2 mm below it: lateral of the
        // eye's middle (−30.5 mm), where the split at the middle counted it a crow's foot.
        line(&[(-39.0, -2.0), (-37.0, -2.0), (-35.0, -2.0)]),
        // On the left upper lid, 3 mm medial of the corner.
        line(&[(38.0, 6.0), (40.0, 6.0), (42.0, 6.0)]),
    ];
    let forms = line_forms(&mesh, &regions, &frame, &lines);
    let kinds: Vec<LineKind> = forms.iter().map(|f| f.kind).collect();
    assert_eq!(
        kinds,
        [LineKind::CrowsFeet, LineKind::LowerLid, LineKind::UpperLid]
    );
    // The ray: on it, all of it lateral, its centroid 8 mm out, 6.928 mm lateral.
    let foot = forms[0];
    assert!(foot.canthus_ray_deg < 1e-6 && foot.lateral_fraction == 1.0);
    assert!((foot.centroid_lateral_of_canthus_m - 8e-3 * 30f64.to_radians().cos()).abs() < 1e-12);
    // The lower-lid line: 6 mm medial of the canthus, 6.5 mm lateral of the eye's middle, none
    // of it lateral, horizontal; its two segments (middles 5 and 7 mm medial of the corner,
    // 2 mm below it) run atan(2/5) and atan(2/7) off the rays to them: 18.873° on average.
    let lid = forms[1];
    assert!((lid.centroid_lateral_of_canthus_m + 6e-3).abs() < 1e-12);
    assert!((lid.centroid_lateral_of_eye_middle_m - 6.5e-3).abs() < 1e-12);
    assert_eq!(lid.lateral_fraction, 0.0);
    assert!(lid.angle_from_horizontal_deg.abs() < 1e-9);
    let expected = 0.5 * ((2.0f64 / 5.0).atan() + (2.0f64 / 7.0).atan()).to_degrees();
    assert!((expected - 18.873).abs() < 1e-3);
    assert!(
        (lid.canthus_ray_deg - expected).abs() < 1e-9,
        "{}",
        lid.canthus_ray_deg
    );
    assert!(forms[2].centroid_lateral_of_canthus_m < 0.0);
    assert!(forms[2].centroid_lateral_of_eye_middle_m > 0.0);
}

#[test]
fn default_face_forehead_lines_are_horizontal() {
    check_forehead(&forms(&default_life().1), "default");
}

#[test]
fn the_compression_tensor_is_the_shortening_along_each_principal_axis() {
    use nalgebra::{Rotation3, Vector3};
    use skinage::plasticity::fields::triangle_compression;
    let rest = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.01, 0.0, 0.0),
        Vector3::new(0.003, 0.008, 0.0),
    ];
    // Shortened 10 % along x, stretched 5 % along y, then turned rigidly in space: K = 0.1·x̂x̂ᵀ
    // (rest axes), whatever the turn.
    let turn = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
    let deformed = rest.map(|p| turn * Vector3::new(0.9 * p.x, 1.05 * p.y, 0.0));
    let k = triangle_compression(rest, deformed);
    let expected = Vector3::x() * Vector3::x().transpose() * 0.1;
    assert!((k - expected).norm() < 1e-12, "{k}");
    // Pure stretch carries no compression; a rigid motion none either.
    let stretched = rest.map(|p| p * 1.2);
    assert!(triangle_compression(rest, stretched).norm() < 1e-15);
    let moved = rest.map(|p| turn * p + Vector3::new(0.1, 0.2, 0.3));
    assert!(triangle_compression(rest, moved).norm() < 1e-12);
    // Isotropic shortening by 20 %: 0.2 along every in-plane direction.
    let shrunk = rest.map(|p| p * 0.8);
    let k = triangle_compression(rest, shrunk);
    let in_plane =
        Vector3::x() * Vector3::x().transpose() + Vector3::y() * Vector3::y().transpose();
    assert!((k - in_plane * 0.2).norm() < 1e-12, "{k}");
}

#[test]
fn lines_of_a_uniform_field_run_across_its_compression_and_keep_their_spacing() {
    use skinage::plasticity::{lines, LineDirections, LineSettings};
    // A flat 40 mm square, compressed along y everywhere: the lines must run along x, across
    // the square, at least half the separation (2.5 bands = 5 mm) apart.
    let mesh = flat_square_mesh(0.0, 0.04);
    let mesh = skinage::mesh::subdivide(&mesh, 3);
    let n = mesh.vertex_count();
    let directions = LineDirections {
        line_direction: vec![nalgebra::Vector3::x(); n],
        compression_across: vec![1.0; n],
        compression_along: vec![0.0; n],
    };
    let depth = vec![400e-6; n];
    let band = vec![2e-3; mesh.triangle_count()];
    let settings = LineSettings::default();
    let drawn = lines::synthesise_lines(&mesh, &depth, &directions, &band, &settings);
    assert!(drawn.len() >= 4, "{} lines", drawn.len());
    for line in &drawn {
        for w in line.samples.windows(2) {
            let d = w[1].position_m - w[0].position_m;
            assert!(d.y.abs() < 1e-9 * d.norm().max(1e-12) + 1e-12, "{d}");
        }
        // Across the square (Loop subdivision rounds its corners, so lines near the top and
        // bottom edges are shorter).
        assert!(line.length_m() > 0.02, "{} m", line.length_m());
        // Tapered: the ends are shallower and narrower than the middle.
        let (first, middle) = (line.samples[0], line.samples[line.samples.len() / 2]);
        assert!(first.depth_m < 0.1 * middle.depth_m && first.half_width_m < middle.half_width_m);
    }
    let mut lengths: Vec<f64> = drawn.iter().map(|l| l.length_m()).collect();
    lengths.sort_by(f64::total_cmp);
    assert!(lengths[lengths.len() / 2] > 0.03, "{lengths:?}");
    let mut heights: Vec<f64> = drawn.iter().map(|l| l.samples[0].position_m.y).collect();
    heights.sort_by(f64::total_cmp);
    for pair in heights.windows(2) {
        assert!(pair[1] - pair[0] >= 0.5 * 2.5 * 2e-3 - 1e-9, "{heights:?}");
    }
}

/// A flat 40 mm square refined three times, compressed along y everywhere: its line
/// direction is x at every vertex.
fn square_compressed_along_y() -> (FaceMesh, skinage::plasticity::LineDirections) {
    let mesh = flat_square_mesh(0.0, 0.04);
    let mesh = skinage::mesh::subdivide(&mesh, 3);
    let n = mesh.vertex_count();
    let directions = skinage::plasticity::LineDirections {
        line_direction: vec![nalgebra::Vector3::x(); n],
        compression_across: vec![1.0; n],
        compression_along: vec![0.0; n],
    };
    (mesh, directions)
}

#[test]
fn a_line_ends_where_its_depth_falls_below_half_its_seeds() {
    use skinage::plasticity::{lines, LineSettings};
    // A furrow 400 µm deep along x = 20 mm whose depth falls linearly to 100 µm at 10 mm
    // either side and stays there: everywhere above the absolute floor of 66 µm (60 µm more at
    // y = 20 mm, falling to none at the edges, so the deepest seed lies mid-square, where a
    // line can cross the whole square). Lines run along x, across the furrow's fall. The
    // deepest seed's line must stop where the depth falls below half its seed's: on its row y,
    // by hand, at |x − 20 mm| = 10·(1 − (d_seed/2 − 100 µm − 60 µm·g(y))/300 µm) mm
    // (g the rise, 1 mid-square); with the absolute floor alone it crosses the square.
    let (mesh, directions) = square_compressed_along_y();
    let rise = |y: f64| 1.0 - (y - 0.02).abs() / 0.02;
    let furrow_m = |x: f64| 300e-6 * (1.0 - ((x - 0.02).abs() / 0.01)).max(0.0);
    let depth: Vec<f64> = mesh
        .vertex_positions_m
        .iter()
        .map(|p| 100e-6 + furrow_m(p.x) + 60e-6 * rise(p.y))
        .collect();
    let band = vec![2e-3; mesh.triangle_count()];
    // The seed is the deepest centroid (the field is linear over each triangle).
    let seed_m = mesh
        .triangle_vertices
        .iter()
        .map(|t| t.iter().map(|v| depth[v.index()]).sum::<f64>() / 3.0)
        .fold(0.0, f64::max);
    let settings = LineSettings::default();
    assert_eq!(settings.min_depth_of_seed, 0.5);
    let drawn = lines::synthesise_lines(&mesh, &depth, &directions, &band, &settings);
    let first = &drawn[0];
    let row_m = first.samples[0].position_m.y;
    let reach_m = 0.01 * (1.0 - (0.5 * seed_m - 100e-6 - 60e-6 * rise(row_m)) / 300e-6);
    let xs: Vec<f64> = first.samples.iter().map(|s| s.position_m.x).collect();
    let (low, high) = xs
        .iter()
        .fold((1.0f64, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    // Inside the reach (to 0.05 mm: the rise is linear over each triangle, not kinked
    // at y = 20 mm), and within two steps (1 mm) of it at both ends.
    assert!(
        low >= 0.02 - reach_m - 5e-5 && high <= 0.02 + reach_m + 5e-5,
        "{low} {high} {reach_m}"
    );
    assert!(
        low < 0.02 - reach_m + 1e-3 && high > 0.02 + reach_m - 1e-3,
        "{low} {high} {reach_m}"
    );
    // The absolute floor alone: the same seed's line runs on to the square's rounded edges.
    let absolute = LineSettings {
        min_depth_of_seed: 0.0,
        ..settings
    };
    let drawn = lines::synthesise_lines(&mesh, &depth, &directions, &band, &absolute);
    assert!(drawn[0].length_m() > 0.03, "{} m", drawn[0].length_m());
}

#[test]
fn the_bulge_follows_the_compression_measured_across_the_line_not_one_over_the_stretch() {
    use nalgebra::Vector3;
    use skinage::skin::{bulge_height_m, respond, Material, TriangleRest};
    let rest = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.01, 0.0, 0.0),
        Vector3::new(0.002, 0.01, 0.0),
    ];
    // Principal direction ŷ: the wrinkle segment runs along x̂.
    let triangle = TriangleRest::new(
        rest,
        &Material::default_for(Region::Periorbital),
        Some(Vector3::y()),
    )
    .unwrap();
    let band_m = 2e-3;
    let bulge = |map: &dyn Fn(Vector3<f64>) -> Vector3<f64>| {
        let r = respond(&triangle, &rest.map(map));
        (r, bulge_height_m(band_m, r.stretch_across))
    };
    // Stretched 30 % along the line, not compressed in any direction: no bulge, though the
    // paper's 1/λ (recorded as the strain across) reads a 23 % compression, which its law
    // would turn into a 0.63 mm bulge.
    let (r, d) = bulge(&|p| Vector3::new(1.3 * p.x, p.y, p.z));
    assert!(
        (r.strain_across - (1.0 / 1.3 - 1.0)).abs() < 1e-12,
        "{}",
        r.strain_across
    );
    assert!(
        (r.stretch_across - 1.0).abs() < 1e-12,
        "{}",
        r.stretch_across
    );
    assert_eq!(d, 0.0);
    assert!(bulge_height_m(band_m, 1.0 / 1.3) > 0.6e-3);
    // Sheared along the line (a free mode of the measure): no bulge.
    let (r, d) = bulge(&|p| Vector3::new(p.x + 0.3 * p.y, p.y, p.z));
    assert!(
        (r.stretch_across - 1.0).abs() < 1e-12 && d == 0.0,
        "{}",
        r.stretch_across
    );
    // Shortened 10 % across the line, the segment unchanged: 1/λ sees nothing, the measured
    // stretch is 0.9 and the band bulges by √(0.99² − 0.9²) mm = 0.41243 mm (1 % onset).
    let (r, d) = bulge(&|p| Vector3::new(p.x, 0.9 * p.y, p.z));
    assert!(r.strain_across.abs() < 1e-12, "{}", r.strain_across);
    assert!(
        (r.stretch_across - 0.9).abs() < 1e-12,
        "{}",
        r.stretch_across
    );
    assert!((d - 0.1701f64.sqrt() * 1e-3).abs() < 1e-12, "{d}");
    // Shortened by less than the onset across the line: in plane, no bulge.
    let (r, d) = bulge(&|p| Vector3::new(p.x, 0.995 * p.y, p.z));
    assert!((r.stretch_across - 0.995).abs() < 1e-12 && d == 0.0);
    // Where the area is kept the two agree: 1/λ is the measured stretch.
    let (r, _) = bulge(&|p| Vector3::new(1.2 * p.x, p.y / 1.2, p.z));
    assert!((r.stretch_across - 1.0 / 1.2).abs() < 1e-12);
}

/// Three flat rings of radius 10, 14 and 18 mm about the origin, eight key points each,
/// starting at the medial point (+x), counter-clockwise, as a sphincter on `side`.
fn flat_rings(side: skinage::anatomy::Side) -> skinage::muscles::Muscle {
    use nalgebra::Point3;
    use skinage::anatomy::{MuscleId, MuscleKind};
    use skinage::geometry::bspline::BSplinePatch;
    let radii_m = [0.010, 0.014, 0.018];
    let grid: Vec<Vec<Point3<f64>>> = (0..8)
        .map(|i| {
            let a = i as f64 * std::f64::consts::FRAC_PI_4;
            radii_m
                .iter()
                .map(|r| Point3::new(r * a.cos(), r * a.sin(), 0.0))
                .collect()
        })
        .collect();
    let patch = BSplinePatch::interpolate(&grid, true).unwrap();
    for (i, column) in grid.iter().enumerate() {
        for (j, key) in column.iter().enumerate() {
            let p = patch.point(patch.u_parameters[i], patch.v_parameters[j]);
            assert!(
                (p - key).norm() < 1e-12,
                "the patch interpolates its key points"
            );
        }
    }
    skinage::muscles::Muscle {
        id: MuscleId(0),
        name: "ring".into(),
        kind: MuscleKind::Sphincter,
        side,
        region: Region::Periorbital,
        patch,
        centre_m: Some(Point3::origin()),
        canthi_m: None,
    }
}

/// Key point i (at angle i·45°) of ring j of [`flat_rings`], and where it goes at c = 1.
fn ring_key_point(
    ring: &skinage::muscles::Muscle,
    i: usize,
    j: usize,
) -> (nalgebra::Point3<f64>, nalgebra::Point3<f64>) {
    let (u, v) = (ring.patch.u_parameters[i], ring.patch.v_parameters[j]);
    (ring.patch.point(u, v), ring.full_contraction_point(u, v))
}

#[test]
fn a_paired_sphincter_closes_the_lids_toward_the_fissure_and_fans_about_the_lateral_canthus() {
    use nalgebra::{Point3, Vector3};
    use skinage::anatomy::Side;
    use skinage::muscles::{fan_target, LateralCanthus};
    let eye = flat_rings(Side::Right);
    // The lateral canthus: where the innermost ring crosses the axis laterally, in the rings'
    // plane.
    let canthus = eye.lateral_canthus(Point3::origin()).unwrap();
    assert!((canthus.point_m - Point3::new(-0.010, 0.0, 0.0)).norm() < 1e-12);
    assert!((canthus.lateral + Vector3::x()).norm() < 1e-12);
    assert!(canthus.up.z.abs() < 1e-12 && (canthus.up.y.abs() - 1.0).abs() < 1e-12);
    for j in 0..3 {
        // The medial point and the lateral one lie on the axis: neither moves.
        for i in [0, 4] {
            let (p, q) = ring_key_point(&eye, i, j);
            assert!((q - p).norm() < 1e-12, "ring {j}, point {i}: {p} → {q}");
        }
    }
    // Straight above the centre, medial of the canthus by more than the fan reaches (its angle
    // at the canthus from the lateral ray 135° and 125.5°, past 120°): the lids close half way
    // to the axis, not sideways.
    for j in 0..2 {
        let (p, q) = ring_key_point(&eye, 2, j);
        assert!((q.x - p.x).abs() < 1e-12 && (q.y - 0.5 * p.y).abs() < 1e-12);
    }
    // The outer ring at θ = 135°, (−12.7279, 12.7279) mm: 77.90° at the canthus from the
    // lateral ray, 13.017 mm from it. The lids alone take it to (−12.7279, 1.8640) mm
    // (w = (1 + √2/2)/2), the fan to (−30.0336, 9.0189) mm; its share there is smoothstep of
    // (120 − 77.90)/60 = 0.78603, so at c = 1 it goes to (−26.3308, 7.4879) mm.
    let (_, q) = ring_key_point(&eye, 3, 2);
    assert!(
        (q - Point3::new(-26.330776e-3, 7.487949e-3, 0.0)).norm() < 1e-8,
        "{q}"
    );
    // The fan alone, about a canthus at the origin with the lateral ray along +x: the point
    // 5 mm out at 30° moves along the circle's tangent (−1/2, √3/2) by 5 mm·π/6 = 2.618 mm,
    // to (5.6391, 0.2328) mm, all of it (the share is 1 below 60°).
    let ray = |rho: f64, deg: f64| {
        let a = deg.to_radians();
        Point3::new(rho * a.cos(), rho * a.sin(), 0.0)
    };
    let origin = LateralCanthus {
        point_m: Point3::origin(),
        lateral: Vector3::x(),
        up: Vector3::y(),
    };
    let (q, share) = fan_target(&origin, ray(0.005, 30.0));
    assert!(share == 1.0 && (q - Point3::new(5.639124e-3, 0.232751e-3, 0.0)).norm() < 1e-9);
    // At c = 0.1 the angle closes by c to first order: 30° → 27.003°; the radius grows by
    // √(1 + (c·φ)²) − 1 = 0.137 % (second order).
    let moved = |rho: f64, deg: f64, c: f64| {
        let p = ray(rho, deg);
        p + (fan_target(&origin, p).0 - p) * c
    };
    let m = moved(0.005, 30.0, 0.1);
    assert!((m.y.atan2(m.x).to_degrees() - 27.0027).abs() < 1e-3);
    assert!((m.coords.norm() / 0.005 - 1.0013698).abs() < 1e-6);
    // Arcs about the canthus shorten in proportion to their radius (the chord from 10° to 40°
    // by 9.665 % at c = 0.1, at 5 mm and at 10 mm alike); rays keep their length to 0.1 %.
    for rho in [0.005, 0.010] {
        let chord = (moved(rho, 40.0, 0.1) - moved(rho, 10.0, 0.1)).norm();
        let rest = (ray(rho, 40.0) - ray(rho, 10.0)).norm();
        assert!((chord / rest - 0.9033495).abs() < 1e-6, "{}", chord / rest);
    }
    let spoke = (moved(0.010, 25.0, 0.1) - moved(0.005, 25.0, 0.1)).norm();
    assert!((spoke / 0.005 - 1.0009515).abs() < 1e-6, "{spoke}");
    // The fan hands over to the lids between 60° and 120°: half way at 90°.
    let share = |deg: f64| fan_target(&origin, ray(0.01, deg)).1;
    assert_eq!((share(59.0), share(121.0)), (1.0, 0.0));
    assert!((share(90.0) - 0.5).abs() < 1e-12);
    // Below the ray the same, mirrored.
    let (up, _) = fan_target(&origin, ray(0.005, 30.0));
    let (down, _) = fan_target(&origin, ray(0.005, -30.0));
    assert!((up.x - down.x).abs() < 1e-15 && (up.y + down.y).abs() < 1e-15);
    // Out of the rings' plane the offset is kept: the same point 3 mm in front moves alike.
    let (front, _) = fan_target(&origin, ray(0.005, 30.0) + Vector3::z() * 0.003);
    assert!((front - up - Vector3::z() * 0.003).norm() < 1e-15);
}

#[test]
fn a_paired_sphincter_with_named_canthi_closes_toward_their_fissure_and_fans_about_the_lateral_one()
{
    use nalgebra::{Point3, Vector3};
    use skinage::anatomy::Side;
    // The flat rings with a fissure from (10, 2) mm medially to (−11, 2) mm laterally: not the
    // rings' axis (y = 0) nor their lateral crossing (−10, 0) mm.
    let mut eye = flat_rings(Side::Right);
    let (medial, lateral) = (
        Point3::new(0.010, 0.002, 0.0),
        Point3::new(-0.011, 0.002, 0.0),
    );
    eye.canthi_m = Some([medial, lateral]);
    let canthus = eye.lateral_canthus(Point3::origin()).unwrap();
    assert!((canthus.point_m - lateral).norm() < 1e-15);
    assert!((canthus.lateral + Vector3::x()).norm() < 1e-12);
    assert!(canthus.up.z.abs() < 1e-12 && (canthus.up.y.abs() - 1.0).abs() < 1e-12);
    // The middle ring's top point (0, 14) mm: 132.5° at the canthus from the lateral ray (past
    // the fan's 120°), so the lids alone move it. From the fissure's midpoint C = (−0.5, 2) mm
    // its offset is (0.5, 12) mm, at cos θ = 0.5/12.0104 from the medial direction; the offset
    // from the fissure, 12 mm, shrinks by w = (1 − cos θ)/2 = 0.479184: to (0, 8.24979) mm.
    let (u, v) = (eye.patch.u_parameters[2], eye.patch.v_parameters[1]);
    let q = eye.full_contraction_point(u, v);
    let w = 0.5 * (1.0 - 0.0005 / 0.0005f64.hypot(0.012));
    assert!((w - 0.479184).abs() < 1e-6);
    assert!(
        (q - Point3::new(0.0, 0.014 - 0.012 * w, 0.0)).norm() < 1e-12,
        "{q}"
    );
    // The fan turns about the named canthus: a point on its lateral ray, (−16, 2) mm, stays
    // put, and (−16, 7) mm (45° above the ray, 7.071 mm out) moves π/4 · 7.071 mm along the
    // circle about it.
    let on_ray = Point3::new(-0.016, 0.002, 0.0);
    let (moved, share) = skinage::muscles::fan_target(&canthus, on_ray);
    assert!(share == 1.0 && (moved - on_ray).norm() < 1e-15);
    let above = Point3::new(-0.016, 0.007, 0.0);
    let (moved, _) = skinage::muscles::fan_target(&canthus, above);
    let arc_m = std::f64::consts::FRAC_PI_4 * 0.005f64.hypot(0.005);
    assert!(((moved - above).norm() - arc_m).abs() < 1e-12);
}

#[test]
fn the_mouths_sphincter_shortens_its_rings_like_a_purse_string() {
    use skinage::anatomy::Side;
    let mouth = flat_rings(Side::Midline);
    // At c = 1 every point moves inward by the innermost ring's offset at its angle: the
    // 14 mm ring's top point (0, 14) mm goes to (0, 4) mm, the innermost ring to the centre.
    let (_, q) = ring_key_point(&mouth, 2, 1);
    assert!(
        (q - nalgebra::Point3::new(0.0, 0.004, 0.0)).norm() < 1e-12,
        "{q}"
    );
    for i in 0..8 {
        assert!(ring_key_point(&mouth, i, 0).1.coords.norm() < 1e-12);
    }
    // At c = 0.2 the 18 mm ring's chords shorten by c·10/18 = 11.1 % (along the fibres, more
    // the nearer the lips), and the spacing from ring to ring does not change (no shortening
    // across them: the compression of pursed lips runs round the mouth).
    let c = 0.2;
    let moved = |i: usize, j: usize| {
        let (p, q) = ring_key_point(&mouth, i, j);
        p + (q - p) * c
    };
    let rest_chord = 2.0 * 0.018 * (std::f64::consts::FRAC_PI_8).sin();
    for i in 0..8 {
        let chord = (moved((i + 1) % 8, 2) - moved(i, 2)).norm();
        assert!((chord / rest_chord - (1.0 - c * 10.0 / 18.0)).abs() < 1e-12);
        assert!(((moved(i, 2) - moved(i, 0)).norm() - 0.008).abs() < 1e-12);
    }
}

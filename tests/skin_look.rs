//! The aged skin's look: lentigines sized in millimetres on the default face's own metric and
//! irregular in shape, a micro-relief that deepens and grows anisotropic with age, close-ups
//! framed at 0.1 mm per pixel, pictures independent of the thread count, and render keys
//! refused by name.

use nalgebra::{Point3, Vector3};
use skinage::render::layers::{self, ColourLayers};
use skinage::render::pigment::{self, FaceRegion, SkinMap};
use skinage::render::shade::{self, FaceLook, Lighting};
use skinage::render::skin_relief::{patch_mean, MicroRelief};
use skinage::render::views::{self, Closeup, Framing};
use std::path::PathBuf;

fn pipelines() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipelines")
}

/// The face, anatomy and muscles of a scene, without expressions, aging or render.
fn face_only(scene: &str) -> skinage::pipeline::RunProducts {
    let mut scene = skinage::scene::Scene::load(&pipelines().join(scene)).unwrap();
    scene.expressions = None;
    scene.aging = None;
    scene.render = None;
    skinage::pipeline::run_products(&scene).unwrap()
}

/// The lentigines' connected texel patches (4-neighbours, shape coverage over a half): each
/// patch's area on the skin from the texels' own metric, m², and its texels.
fn spot_patches(skin: &SkinMap, shape: &layers::Layer<f32>) -> Vec<(f64, Vec<usize>)> {
    let r = skin.resolution;
    let mut seen = vec![false; r * r];
    let mut patches = Vec::new();
    for start in 0..r * r {
        if seen[start] || shape.texels[start] <= 0.5 {
            continue;
        }
        let mut stack = vec![start];
        seen[start] = true;
        let mut texels = Vec::new();
        while let Some(k) = stack.pop() {
            texels.push(k);
            let (x, y) = (k % r, k / r);
            let mut neighbours = Vec::new();
            if x > 0 {
                neighbours.push(k - 1);
            }
            if x + 1 < r {
                neighbours.push(k + 1);
            }
            if y > 0 {
                neighbours.push(k - r);
            }
            if y + 1 < r {
                neighbours.push(k + r);
            }
            for n in neighbours {
                if !seen[n] && shape.texels[n] > 0.5 {
                    seen[n] = true;
                    stack.push(n);
                }
            }
        }
        let area_m2: f64 = texels.iter().map(|&k| skin.texel_m[k].powi(2)).sum();
        patches.push((area_m2, texels));
    }
    patches
}

#[test]
fn lentigines_on_the_default_face_are_millimetres_across_and_stay_off_the_scalp() {
    let products = face_only("default.toml");
    let mesh = &products.face;
    let features = &products.anatomy.as_ref().unwrap().features;
    let points = views::feature_points(mesh, features);
    let region = FaceRegion::from_features(&points).expect("the default face has its features");
    let skin = SkinMap::new(mesh, Some(&region), 1024);
    let get = |name: &str| points.iter().find(|(n, _)| n == name).unwrap().1;
    let (forehead, chin) = (get("forehead"), get("chin"));
    let up = (forehead - chin).normalize();

    let count_at = |age: f64| {
        let spots = pigment::lentigines(&skin, age);
        spot_patches(&skin, &pigment::lentigo_shape_layer(&skin, &spots)).len()
    };
    assert_eq!(count_at(30.0), 0, "no lentigines on young skin");
    let (at60, at80) = (count_at(60.0), count_at(80.0));
    assert!(count_at(45.0) <= at60 && at60 < at80, "{at60} {at80}");

    let spots = pigment::lentigines(&skin, 80.0);
    let patches = spot_patches(&skin, &pigment::lentigo_shape_layer(&skin, &spots));
    // Patches cut by a UV seam or merged with a neighbour are a few; the bulk are single spots.
    let mut diameters_mm: Vec<f64> = patches
        .iter()
        .map(|(area, _)| 2e3 * (area / std::f64::consts::PI).sqrt())
        .collect();
    diameters_mm.sort_by(f64::total_cmp);
    let n = diameters_mm.len();
    assert!(n >= 20, "{n} lentigines at 80");
    let median = diameters_mm[n / 2];
    assert!(
        (2.0..=5.0).contains(&median),
        "median {median} mm of {diameters_mm:?}"
    );
    let within = diameters_mm
        .iter()
        .filter(|d| (1.0..=10.0).contains(*d))
        .count();
    assert!(within as f64 >= 0.9 * n as f64, "{diameters_mm:?}");
    // Irregular, not disks: each spot's elongation (the square root of its texels' largest
    // over second-largest second moment on the skin; 1 for a disk) spreads well above 1.
    let mut elongations: Vec<f64> = patches
        .iter()
        .filter(|(_, texels)| texels.len() >= 12)
        .map(|(_, texels)| {
            let points: Vec<Point3<f64>> = texels
                .iter()
                .map(|&k| skin.positions_m[k].unwrap())
                .collect();
            let mean =
                points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / points.len() as f64;
            let moments = points.iter().fold(nalgebra::Matrix3::zeros(), |m, p| {
                let d = p.coords - mean;
                m + d * d.transpose()
            });
            let mut eigen: Vec<f64> = moments.symmetric_eigenvalues().iter().copied().collect();
            eigen.sort_by(|a, b| b.total_cmp(a));
            (eigen[0] / eigen[1]).sqrt()
        })
        .collect();
    elongations.sort_by(f64::total_cmp);
    let m = elongations.len();
    assert!(m >= 10, "{m} spots large enough to measure");
    assert!(elongations[m / 2] > 1.2, "{elongations:?}");
    assert!(elongations[m - 1] > 1.6, "{elongations:?}");
    // None on the scalp: every spot texel lies below the hairline (2 cm above the forehead
    // feature point, along the chin-to-forehead direction).
    for (_, texels) in &patches {
        for &k in texels {
            let p = skin.positions_m[k].unwrap();
            assert!((p - forehead).dot(&up) < 0.02, "a spot on the scalp at {p}");
        }
    }
}

#[test]
fn micro_relief_deepens_and_grows_anisotropic_with_age() {
    // A flat patch 6 mm square, the dominant furrows to run along x.
    let (e1, e2) = (Vector3::x(), Vector3::y());
    let origin = Point3::new(0.031, -0.012, 0.087);
    let axis = Some((Vector3::x(), 1.0));
    let stats = |age: f64| {
        let relief = MicroRelief::at_age(age);
        let depth = patch_mean(&relief, origin, (e1, e2), axis, 6e-3, 240, |s| -s.height_m);
        let across = patch_mean(&relief, origin, (e1, e2), axis, 6e-3, 240, |s| {
            s.gradient.dot(&e2).powi(2)
        });
        let along = patch_mean(&relief, origin, (e1, e2), axis, 6e-3, 240, |s| {
            s.gradient.dot(&e1).powi(2)
        });
        // Furrows running along x slope across them, along y.
        (depth, across / along)
    };
    let (d20, a20) = stats(20.0);
    let (d50, a50) = stats(50.0);
    let (d80, a80) = stats(80.0);
    assert!(d20 > 0.0 && d20 < d50 && d50 < d80, "{d20} {d50} {d80}");
    assert!(a20 < a50 && a50 < a80, "{a20} {a50} {a80}");
    assert!(a20 < 1.6, "young skin is nearly isotropic: {a20}");
    assert!(a80 > 3.0, "old skin's furrows run one way: {a80}");
    // Without an axis the network has no preferred direction at any age.
    let relief = MicroRelief::at_age(80.0);
    let across = patch_mean(&relief, origin, (e1, e2), None, 6e-3, 240, |s| {
        s.gradient.dot(&e2).powi(2)
    });
    let along = patch_mean(&relief, origin, (e1, e2), None, 6e-3, 240, |s| {
        s.gradient.dot(&e1).powi(2)
    });
    assert!((across / along - 1.0).abs() < 0.25, "{across} {along}");
}

#[test]
fn closeups_of_the_default_face_are_a_tenth_of_a_millimetre_per_pixel_at_the_framed_point() {
    let products = face_only("default.toml");
    let mesh = &products.face;
    let points = views::feature_points(mesh, &products.anatomy.as_ref().unwrap().features);
    for kind in Closeup::ALL {
        let framing = Framing::closeup(kind, &points, 0.1e-3).expect("features present");
        let camera = framing.camera();
        let (right, up) = framing.right_and_up();
        // The framed point, and the feature points in the picture on the face around it
        // (within 2 cm of its depth: the ears' side points lie farther back).
        let toward_viewer = right.cross(&up);
        let mut checked = vec![framing.centre_m];
        checked.extend(points.iter().map(|(_, p)| *p).filter(|p| {
            let (pixel, _) = camera.project(*p);
            pixel.x >= 0.0
                && pixel.y >= 0.0
                && pixel.x < framing.width as f64
                && pixel.y < framing.height as f64
                && (p - framing.centre_m).dot(&toward_viewer).abs() < 0.02
        }));
        assert!(checked.len() >= 2, "{kind:?} frames no feature point");
        for p in checked {
            for direction in [right, up] {
                let (a, _) = camera.project(p - direction * 0.5e-3);
                let (b, _) = camera.project(p + direction * 0.5e-3);
                let pixels_per_mm = (b - a).norm();
                assert!(
                    (pixels_per_mm - 10.0).abs() <= 1.0,
                    "{kind:?} at {p}: {pixels_per_mm} px per mm"
                );
            }
        }
    }
    // The portraits give at least 2 pixels per millimetre to the skin nearest the camera.
    let bounds = skinage::render::framing_bounds(mesh, products.muscles.as_ref().unwrap());
    for yaw in [0.0, 35.0] {
        let framing = Framing::portrait(bounds, yaw, 0.4e-3);
        let camera = framing.camera();
        let (right, _) = framing.right_and_up();
        for (name, p) in &points {
            let (a, _) = camera.project(p - right * 0.5e-3);
            let (b, _) = camera.project(p + right * 0.5e-3);
            assert!(
                (b - a).norm() >= 2.0,
                "{name} at yaw {yaw}: {}",
                (b - a).norm()
            );
        }
    }
}

#[test]
fn a_render_is_the_same_on_one_two_and_eight_threads() {
    let products = face_only("aging.toml");
    let mesh = &products.face;
    let muscles = products.muscles.as_ref().unwrap();
    let points = views::feature_points(mesh, &products.anatomy.as_ref().unwrap().features);
    let region = FaceRegion::from_features(&points);
    let skin = SkinMap::new(mesh, region.as_ref(), 256);
    // Wrinkle lines of a uniform field (300 µm deep, compressed along the face's vertical), drawn
    // as the render stage draws the simulated ones.
    let band = vec![2e-3; mesh.triangle_count()];
    let directions = skinage::plasticity::LineDirections {
        line_direction: mesh
            .vertex_normals()
            .iter()
            .map(|n| (Vector3::x() - n * n.x).normalize())
            .collect(),
        compression_across: vec![1.0; mesh.vertex_count()],
        compression_along: vec![0.0; mesh.vertex_count()],
    };
    let lines = skinage::plasticity::lines::synthesise_lines(
        mesh,
        &vec![300e-6; mesh.vertex_count()],
        &directions,
        &band,
        &skinage::plasticity::LineSettings::default(),
    );
    assert!(!lines.is_empty());
    let height = skinage::render::wrinkles::height_from_lines(mesh, &lines, 256);
    let furrows = skinage::render::furrows::FurrowField::new(mesh, &lines, 64);
    let colour = ColourLayers {
        furrow_darkening: 0.35,
        age_tone: true,
        age_spots: true,
    };
    let albedo = layers::compose_albedo(
        &layers::base_colour(None, 256),
        &height,
        &colour,
        80.0,
        &skin,
    );
    let look = FaceLook {
        mesh,
        positions_m: &mesh.vertex_positions_m,
        rest_positions_m: &mesh.vertex_positions_m,
        albedo: &albedo,
        furrows: &furrows,
        relief: MicroRelief::at_age(80.0),
        fibre_directions: &muscles.vertex_directions,
        lateral: region.map(|r| r.lateral()),
    };
    let framings = [
        Framing::fit(
            skinage::render::framing_bounds(mesh, muscles),
            35.0,
            96,
            108,
        ),
        Framing::closeup(Closeup::Glabella, &points, 0.2e-3).unwrap(),
    ];
    let render_on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                framings
                    .iter()
                    .map(|f| shade::render_view(&look, f, &Lighting::default()))
                    .collect::<Vec<_>>()
            })
    };
    let one = render_on(1);
    assert!(
        one[1].pixels().any(|p| p.0 != one[1].get_pixel(0, 0).0),
        "a blank close-up"
    );
    assert_eq!(one, render_on(2));
    assert_eq!(one, render_on(8));
}

#[test]
fn render_keys_out_of_range_are_refused_by_name() {
    let path = pipelines().join("aging.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    for (line, key) in [
        ("closeups = [\"nose\"]", "render.closeups"),
        ("closeups = [\"mouth\", \"mouth\"]", "render.closeups"),
        ("views_yaw_deg = [0, 120]", "render.views_yaw_deg"),
        ("views_yaw_deg = []", "render.views_yaw_deg"),
        (
            "closeup_mm_per_pixel = 0.001",
            "render.closeup_mm_per_pixel",
        ),
        ("portrait_mm_per_pixel = 50", "render.portrait_mm_per_pixel"),
        (
            "portrait_mm_per_pixel = 0.01",
            "render.portrait_mm_per_pixel",
        ),
        ("closeup_mm_per_pixel = 3", "render.closeup_mm_per_pixel"),
        (
            "views_yaw_deg = [0, 10, 20, 30, 40]",
            "render.views_yaw_deg",
        ),
        ("views_yaw_deg = [-91]", "render.views_yaw_deg"),
        ("panel_size = [8, 576]", "render.panel_size"),
        ("panel_size = [512, 9000]", "render.panel_size"),
        ("furrow_darkening = 1.5", "render.furrow_darkening"),
        ("texture_resolution = 8", "render.texture_resolution"),
        ("texture_resolution = 16384", "render.texture_resolution"),
    ] {
        // The scene sets its texture resolution: the case replaces that line.
        let changed = if line.starts_with("texture_resolution") {
            text.replace("texture_resolution = 1024", line)
        } else {
            text.replace("[render]\n", &format!("[render]\n{line}\n"))
        };
        assert_ne!(changed, text);
        let err = skinage::scene::Scene::parse(&path, changed.into_bytes()).unwrap_err();
        let message = err.to_string();
        assert!(message.contains(key), "{line} → {message}");
        assert!(message.contains("aging.toml"), "{message}");
    }
}

#[test]
fn furrows_run_across_the_fibres_and_along_the_face_where_no_muscle_lies() {
    let n = Vector3::z();
    let angle_to = |a: Vector3<f64>, b: Vector3<f64>| a.dot(&b).abs().min(1.0).acos().to_degrees();
    // Over a muscle whose fibres run up: the furrows run sideways, fully.
    let (axis, held) = shade::furrow_axis(n, Vector3::y(), Some(Vector3::x())).unwrap();
    assert!(angle_to(axis, Vector3::x()) < 1e-6 && (held - 1.0).abs() < 1e-12);
    // Fibres running sideways win over the lateral direction where they hold fully.
    let (axis, _) = shade::furrow_axis(n, Vector3::x(), Some(Vector3::x())).unwrap();
    assert!(angle_to(axis, Vector3::y()) < 1e-6);
    // No muscle: along the face's lateral direction, as strongly as it orients.
    let (axis, held) =
        shade::furrow_axis(n, Vector3::zeros(), Some(Vector3::new(1.0, 0.0, 0.3))).unwrap();
    assert!(angle_to(axis, Vector3::x()) < 1e-6);
    assert!((held - shade::LATERAL_ORIENTATION).abs() < 1e-12);
    // Half over a muscle whose fibres run up at 45°: between, and changing smoothly.
    let fibre = Vector3::new(-1.0, 1.0, 0.0).normalize() * 0.5;
    let (axis, _) = shade::furrow_axis(n, fibre, Some(Vector3::x())).unwrap();
    let toward = angle_to(axis, Vector3::x());
    assert!(toward > 1.0 && toward < 44.0, "{toward}");
    assert!(shade::furrow_axis(n, Vector3::zeros(), None).is_none());
}

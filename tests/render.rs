//! The render stage's pieces: the rasterizer's coverage, the bump layer, bump-mapped normals
//! against the analytic tilt, and repeatable pictures.

mod common;

use common::*;
use nalgebra::{Point2, Point3, Vector3};
use skinage::render::layers::{furrow_profile, Layer};
use skinage::render::shade::{bumped_normal, SurfaceFrames};
use skinage::render::{Camera, Canvas};

#[test]
fn the_rasterizer_covers_exactly_the_pixels_whose_centres_lie_in_the_triangle() {
    // A 10 × 10 picture of the square [0, 10]² m at one pixel per metre: world (x, y) is pixel
    // (x, 10 − y). No pixel centre lies on an edge of this triangle.
    let camera = Camera::framing(
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(10.0, 10.0, 0.0),
        0.0,
        10,
        10,
        1.0,
    );
    let pixels = [(1.2, 1.1), (8.7, 1.3), (1.4, 8.9)];
    let world = pixels.map(|(x, y)| Point3::new(x, 10.0 - y, 0.0));
    let mut canvas = Canvas::new(10, 10, [0.0; 3]);
    canvas.draw_triangles(&camera, &[world], |_| [1.0; 3]);
    let drawn = canvas.downsample(1);
    let cross = |a: (f64, f64), b: (f64, f64), p: (f64, f64)| {
        (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)
    };
    let mut covered = 0;
    for y in 0..10u32 {
        for x in 0..10u32 {
            let p = (x as f64 + 0.5, y as f64 + 0.5);
            let signs = [
                cross(pixels[0], pixels[1], p),
                cross(pixels[1], pixels[2], p),
                cross(pixels[2], pixels[0], p),
            ];
            let inside = signs.iter().all(|&s| s > 0.0) || signs.iter().all(|&s| s < 0.0);
            let lit = drawn.get_pixel(x, y).0 == [255, 255, 255];
            assert_eq!(lit, inside, "pixel ({x}, {y})");
            covered += inside as usize;
        }
    }
    assert!(covered > 20, "{covered}");
}

/// A flat 20 mm square in z = 0 whose UVs are its coordinates over 20 mm.
#[test]
fn tiles_pass_their_state_through_their_pixels_in_row_major_order() {
    use skinage::render::encode_srgb;
    let (width, height) = (6, 4);
    let mut canvas = Canvas::new(width, height, [0.0; 3]);
    // Each pixel counts how many of its tile's pixels came before it (itself included) and
    // leaves the tile's last pixel unshaded.
    canvas.par_shade_blocks(2, |_x, _y, seen: &mut usize| {
        *seen += 1;
        (*seen < 4).then_some([*seen as f32 / 4.0, 0.0, 0.0])
    });
    let picture = canvas.downsample(1);
    for y in 0..height {
        for x in 0..width {
            let order = 1 + x % 2 + 2 * (y % 2);
            let expected = if order < 4 { order as f32 / 4.0 } else { 0.0 };
            let red = picture.get_pixel(x as u32, y as u32).0[0];
            assert_eq!(red, encode_srgb(expected), "pixel ({x}, {y})");
        }
    }
}

fn flat_square() -> skinage::mesh::FaceMesh {
    flat_square_mesh(0.0, 0.02)
}

#[test]
fn a_wrinkle_of_known_depth_tilts_the_normal_by_its_slope() {
    let mesh = flat_square();
    let positions = mesh.vertex_positions_m.clone();
    let frames = SurfaceFrames::new(&mesh, &positions);
    // ∇u = x̂ / 20 mm, ∇v = ŷ / 20 mm.
    for j in 0..4 {
        assert!((frames.grad_u[j] - Vector3::new(50.0, 0.0, 0.0)).norm() < 1e-9);
        assert!((frames.grad_v[j] - Vector3::new(0.0, 50.0, 0.0)).norm() < 1e-9);
    }
    // A furrow along y at x = 10 mm: depth 100 µm, half-width 1 mm.
    let (depth, half, line_x) = (100e-6, 1e-3, 0.01);
    let resolution = 4096;
    let mut height = Layer::filled(resolution, 0.0f32);
    for y in 0..resolution {
        for x in 0..resolution {
            let uv = height.texel_uv(x, y);
            height.texels[y * resolution + x] =
                (-depth * furrow_profile(uv.x * 0.02 - line_x, half)) as f32;
        }
    }
    let normal_at = |x_m: f64| {
        bumped_normal(
            Vector3::z(),
            frames.grad_u[0],
            frames.grad_v[0],
            &height,
            Point2::new(x_m / 0.02, 0.5),
        )
    };
    // Steepest at half the half-width: slope d·π/(2w); the normal tilts by atan of it, toward
    // the furrow's centre line (the furrow's wall faces it): z = h(x) has normal (−h', 0, 1).
    let steepest = depth * std::f64::consts::PI / (2.0 * half);
    let n = normal_at(line_x + 0.5 * half);
    let tilt = n.z.acos();
    assert!(
        (tilt - steepest.atan()).abs() < 0.01 * steepest.atan(),
        "tilt {tilt} vs {}",
        steepest.atan()
    );
    assert!(n.x < 0.0 && n.y.abs() < 1e-9);
    // On the line and far from it the surface is level.
    assert!(normal_at(line_x).z > 1.0 - 1e-6);
    assert_eq!(normal_at(line_x + 3.0 * half), Vector3::z());
}

#[test]
fn a_drawn_line_has_the_furrow_profile_in_metres_and_nothing_beyond_it() {
    // A straight line along y at x = 10 mm on the flat 20 mm square (1 UV unit = 20 mm), depth
    // 100 µm, half-width 1 mm: the layer must be −A·profile(|x − 10 mm|) within 1 mm of the
    // line (measured on the skin), and 0 beyond it.
    use skinage::plasticity::{LineSample, WrinkleLine};
    let mesh = flat_square();
    let (depth, half) = (100e-6, 1e-3);
    let samples = (0..=20)
        .map(|k| {
            let y = 0.004 + 0.0006 * k as f64;
            LineSample {
                position_m: nalgebra::Point3::new(0.01, y, 0.0),
                uv: Point2::new(0.5, y / 0.02),
                triangle: if y / 0.02 > 0.5 { 1 } else { 0 },
                depth_m: depth,
                half_width_m: half,
            }
        })
        .collect();
    let resolution = 1000;
    let height =
        skinage::render::wrinkles::height_from_lines(&mesh, &[WrinkleLine { samples }], resolution);
    let mut furrowed = 0;
    for y in 0..resolution {
        for x in 0..resolution {
            let uv = height.texel_uv(x, y);
            let h = height.texels[y * resolution + x] as f64;
            let (x_m, y_m) = (uv.x * 0.02, uv.y * 0.02);
            let expected = if (0.004..=0.016).contains(&y_m) {
                -depth * furrow_profile(x_m - 0.01, half)
            } else {
                h // the caps at the ends are round; checked below only for sign
            };
            assert!((h - expected).abs() < 1e-9, "({x}, {y}): {h} vs {expected}");
            assert!(h <= 0.0);
            if (x_m - 0.01).abs() >= half + 1e-12 {
                assert_eq!(
                    h,
                    0.0,
                    "({x}, {y}) is {} mm from the line",
                    (x_m - 0.01) * 1e3
                );
            }
            if h < 0.0 {
                furrowed += 1;
            }
        }
    }
    // At (1000 / 20 mm)² = 2500 texels per mm²: the 12 mm × 2 mm strip (60,000) and the two
    // half-disc caps of radius 1 mm (7,854).
    assert!((66_000..69_500).contains(&furrowed), "{furrowed}");
}

#[test]
fn two_renders_of_the_same_inputs_are_identical() {
    let scene = small_aging_scene(256, [128, 144]);
    let first = skinage::pipeline::run_products(&scene).unwrap();
    let second = skinage::pipeline::run_products(&scene).unwrap();
    let (a, b) = (first.render.unwrap(), second.render.unwrap());
    // Per age: the portraits, three close-ups, the albedo and the height layer.
    assert_eq!(a.images.len(), 4 * 6 + 1);
    assert_eq!(a, b);
    // The wrinkles deepen with age: the height layer at 70 holds deeper furrows than at 30.
    let deepest = |name: &str| match &a.images.iter().find(|i| i.name == name).unwrap().pixels {
        skinage::pipeline::Pixels::Grey16 { values, .. } => *values.iter().max().unwrap(),
        _ => panic!("{name} is not a height layer"),
    };
    assert_eq!(deepest("height.age20"), 0);
    assert!(deepest("height.age70") > deepest("height.age30"));
}

#[test]
fn verify_decodes_every_carried_picture_and_catches_a_swapped_one() {
    let scene = small_aging_scene(128, [64, 72]);
    let mut log = skinage::pipeline::run(&scene).unwrap();
    let bytes = skinage::record::encode_run(&log).unwrap();
    let run = skinage::record::decode_run(std::path::Path::new("good.mcap"), &bytes).unwrap();
    assert_eq!(skinage::record::verify_run(&run), vec![]);
    // Carry the age-30 face where the age-70 face should be: the stage hashes still hold, the
    // pixels do not.
    let render = log
        .stages
        .iter_mut()
        .find(|s| s.record.name() == "render")
        .unwrap();
    let young = render
        .views
        .iter()
        .find(|v| v.topic == "/render/face/age30")
        .unwrap()
        .view
        .clone();
    let old = render
        .views
        .iter_mut()
        .find(|v| v.topic == "/render/face/age70")
        .unwrap();
    old.view = young;
    let bytes = skinage::record::encode_run(&log).unwrap();
    let run = skinage::record::decode_run(std::path::Path::new("swapped.mcap"), &bytes).unwrap();
    let findings = skinage::record::verify_run(&run);
    // The face, and the contact sheet cut from it (carried by reference).
    assert_eq!(findings.len(), 2, "{findings:?}");
    let message = findings[0].to_string();
    assert!(
        message.contains("face.age70") && message.contains("pixels hash"),
        "{message}"
    );
    let message = findings[1].to_string();
    assert!(
        message.contains("contact_sheet") && message.contains("/render/face/age70"),
        "{message}"
    );
}

/// `diff` composes the contact sheet from the pictures it refers to and reports how it differs
/// (before it was carried by reference, it was read as an embedded PNG; a layout then gave no
/// line at all, so this fails if the sheet stops being composed).
#[test]
fn diff_reports_the_contact_sheet_composed_from_its_pictures() {
    let recorded = |panel: [usize; 2], name: &str| {
        let log = skinage::pipeline::run(&small_aging_scene(128, panel)).unwrap();
        let bytes = skinage::record::encode_run(&log).unwrap();
        skinage::record::decode_run(std::path::Path::new(name), &bytes).unwrap()
    };
    let (a, b) = (recorded([64, 72], "a.mcap"), recorded([64, 80], "b.mcap"));
    let render = skinage::runs::diff::diff_runs(&a, &b)
        .into_iter()
        .find(|d| d.name == "render")
        .unwrap();
    assert!(
        render
            .details
            .iter()
            .any(|line| line.starts_with("/render/contact_sheet: sizes differ")),
        "{:?}",
        render.details
    );
}

/// `pipelines/aging.toml` made small (as [`small_aging_scene`]) with `[expressions]` running
/// raise_brows and frown at 5 frames a second, and `strips` added to the file.
fn small_scene_with_expressions(strips: &str) -> Result<skinage::scene::Scene, String> {
    let path = pipelines().join("aging.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("subdivision = 2", "subdivision = 0")
        .replace(
            "texture_resolution = 1024",
            "texture_resolution = 128\npanel_size = [64, 72]\n\
             portrait_mm_per_pixel = 2.5\ncloseup_mm_per_pixel = 1.0",
        );
    let text = format!(
        "{text}\n{strips}\n[expressions]\nlibrary = \"expressions/library.toml\"\n\
         run = [\"raise_brows\", \"frown\"]\nframe_rate_hz = 5\nsettle_s = 0.0\n"
    );
    skinage::scene::Scene::parse(&path, text.into_bytes()).map_err(|e| e.to_string())
}

#[test]
fn bad_expression_strips_name_the_key() {
    // raise_brows and frown last 1 s: at 5 frames a second they record frames 0 to 5.
    let cases = [
        ("names = [\"smile\"]", "render.expressions.names"),
        ("names = [\"frown\", \"frown\"]", "render.expressions.names"),
        ("frames = 0", "render.expressions.frames"),
        ("frames = 7", "render.expressions.frames"),
        ("frames = [0, 6]", "render.expressions.frames"),
        ("frames = [2, 2]", "render.expressions.frames"),
        ("frames = [-1]", "render.expressions.frames"),
        ("view = \"ear\"", "render.expressions.view"),
        ("yaw_deg = 120", "render.expressions.yaw_deg"),
        (
            "view = \"mouth\"\nyaw_deg = 10",
            "render.expressions.yaw_deg",
        ),
        ("mm_per_pixel = 0.01", "render.expressions.mm_per_pixel"),
        (
            "view = \"glabella\"\nmm_per_pixel = 3",
            "render.expressions.mm_per_pixel",
        ),
        ("colour = true", "colour"),
    ];
    for (table, key) in cases {
        let message = small_scene_with_expressions(&format!("[render.expressions]\n{table}"))
            .expect_err(table);
        assert!(message.contains(key), "{table} → {message}");
        assert!(message.contains("aging.toml"), "{message}");
    }
    // Frames 0 to 5 exist: the last one and a count of six are fine.
    for table in [
        "frames = [5]",
        "frames = 6",
        "view = \"glabella\"\nmm_per_pixel = 2",
    ] {
        let scene = small_scene_with_expressions(&format!("[render.expressions]\n{table}"));
        assert!(scene.is_ok(), "{table}: {scene:?}");
    }
    // Strips need the expressions stage's frames.
    let path = pipelines().join("aging.toml");
    let text = std::fs::read_to_string(&path).unwrap() + "\n[render.expressions]\nframes = 3\n";
    let message = skinage::scene::Scene::parse(&path, text.into_bytes())
        .unwrap_err()
        .to_string();
    assert!(message.contains("`expressions` is required"), "{message}");
}

#[test]
fn a_count_of_frames_spreads_over_the_recording_with_one_on_the_peak() {
    use skinage::render::strips::chosen_frames;
    use skinage::render::strips::FrameChoice;
    // 13 frames (0..=12): five spread at 0, 3, 6, 9, 12; the peak at 5 takes 6's place.
    assert_eq!(
        chosen_frames(&FrameChoice::Evenly(5), 13, 5),
        vec![0, 3, 5, 9, 12]
    );
    // The rest frame and the last stay: of 0, 6, 12 the peak at 3 takes 6's place (0 is as
    // near); two frames are the rest and the peak.
    assert_eq!(
        chosen_frames(&FrameChoice::Evenly(3), 13, 3),
        vec![0, 3, 12]
    );
    assert_eq!(chosen_frames(&FrameChoice::Evenly(2), 13, 4), vec![0, 4]);
    // A peak already on the spread changes nothing; one frame is the peak alone.
    assert_eq!(
        chosen_frames(&FrameChoice::Evenly(5), 13, 9),
        vec![0, 3, 6, 9, 12]
    );
    assert_eq!(chosen_frames(&FrameChoice::Evenly(1), 13, 7), vec![7]);
    // A list is drawn in time order.
    assert_eq!(
        chosen_frames(&FrameChoice::Indices(vec![8, 2, 4]), 13, 5),
        vec![2, 4, 8]
    );
}

#[test]
fn expression_strips_show_the_frames_and_the_sheet_their_peaks() {
    use skinage::pipeline::Pixels;
    let scene = small_scene_with_expressions("[render.expressions]\nframes = 3").unwrap();
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let output = products.render.as_ref().unwrap();
    let render = products.log.stage_named("render").unwrap();
    let rgb = |name: &str| match &output
        .images
        .iter()
        .find(|i| i.name == name)
        .unwrap()
        .pixels
    {
        Pixels::Rgb8(i) => i.clone(),
        _ => panic!("{name} is not RGB"),
    };
    for expression in &products.expressions {
        let name = &expression.name;
        // Three frames, each carried on its own at its simulated time, the first at rest.
        let frames: Vec<_> = render
            .views
            .iter()
            .filter(|v| v.topic == format!("/render/frames/{name}"))
            .collect();
        assert_eq!(frames.len(), 3, "{name}");
        assert_eq!(frames[0].log_time_ns, 0);
        assert!(frames
            .windows(2)
            .all(|w| w[0].log_time_ns < w[1].log_time_ns));
        // Side by side in the strip: the expression changes the face between rest and peak.
        let strip = rgb(&format!("strip.{name}"));
        let w = strip.width() / 3;
        assert_eq!(strip.width(), 3 * w);
        let peak = skinage::render::strips::peak_frame(expression);
        assert!(peak > 0, "{name}: the peak is not the rest frame");
        let differing = (0..strip.height())
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| strip.get_pixel(x, y) != strip.get_pixel(x + w, y))
            .count();
        assert!(
            differing > 0,
            "{name}: rest and later frames are the same picture"
        );
        // At rest nothing bulges: no expressive line.
        let band = vec![2e-3; products.face.triangle_count()];
        let at_rest =
            skinage::render::strips::frame_lines(&products.face, &expression.frames[0], &band);
        assert!(
            at_rest.is_empty(),
            "{name}: {} lines at rest",
            at_rest.len()
        );
    }
    assert_eq!(render.record.counts["expression_frames_drawn"], 6);
    // The sheet gains the column of peaks: wider than the same sheet without strips.
    let plain = small_scene_with_expressions("[render.expressions]\nnames = []").unwrap();
    let plain = skinage::pipeline::run_products(&plain).unwrap();
    let plain_sheet = match &plain.render.unwrap().images.last().unwrap().pixels {
        Pixels::Rgb8(i) => i.width(),
        _ => unreachable!(),
    };
    assert!(rgb("contact_sheet").width() > plain_sheet);
    // Every carried picture decodes to the listed pixels.
    let bytes = skinage::record::encode_run(&products.log).unwrap();
    let run = skinage::record::decode_run(std::path::Path::new("strips.mcap"), &bytes).unwrap();
    assert_eq!(skinage::record::verify_run(&run), vec![]);
}

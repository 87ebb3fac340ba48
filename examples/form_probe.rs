//! Where each expression compresses the skin near the eyes and brows: at the end of each
//! repertoire expression's hold, the bulge-weighted and the plain mean compression tensor K
//! (`plasticity::fields`) in the face's frame (xx horizontal, yy vertical) over a few zones
//! (periorbital triangles lateral to the right or mirrored left canthus, below or above the eye,
//! the upper lid's lateral 6 mm; glabella; forehead), and how many triangles bulge there (> 1 µm).
//!
//! With `--lines`, instead: the scene's life run to its last age (no render, no separate
//! expression records) and the form of every recorded wrinkle line there
//! (`plasticity::line_forms`), grouped by kind, with each group's length-weighted means.
//!
//! `cargo run --release --example form_probe -- SCENE [--lines]` (a scene with an `[aging]`
//! repertoire)

use skinage::anatomy::Region;
use skinage::plasticity::fields::triangle_compression;
use skinage::plasticity::line_forms::{line_forms, FaceFrame, LineForm};
use skinage::skin::{ExpressionSetup, FaceTissue};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut scene = skinage::scene::Scene::load(std::path::Path::new(&args[1])).unwrap();
    if args.iter().any(|a| a == "--lines") {
        let map = args
            .iter()
            .position(|a| a == "--map")
            .and_then(|i| args.get(i + 1));
        print_line_forms(scene, map.map(std::path::Path::new));
        return;
    }
    let plan = scene.aging.clone().unwrap();
    scene.expressions = None;
    scene.aging = None;
    scene.render = None;
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let mesh = &products.face;
    let anatomy = products.anatomy.as_ref().unwrap();
    let muscles = products.muscles.as_ref().unwrap();
    let frame = FaceFrame::from_features(mesh, &anatomy.features).unwrap();
    let regions = skinage::skin::model::triangle_regions(mesh, &anatomy.vertex_regions);
    let (canthus, inner) = (
        frame.plane(&frame.right_canthus),
        frame.plane(&frame.right_inner),
    );
    let zone = |t: usize| -> Option<&'static str> {
        let (x, y) = frame.plane(&centroid(mesh, t));
        // Mirror the left side onto the right (x < 0 is the right side).
        let x = -x.abs();
        match regions[t] {
            Region::Periorbital => {
                if x < canthus.0 {
                    Some("crows_feet")
                } else if x < canthus.0 + 0.006 && y > canthus.1 {
                    // The upper lid's lateral end, where the fan hands over to the lids.
                    Some("upper_lid_corner")
                } else if y < canthus.1.min(inner.1) {
                    Some("lower_lid")
                } else {
                    Some("upper_lid")
                }
            }
            Region::Glabella => Some("glabella"),
            Region::Forehead => Some("forehead"),
            _ => None,
        }
    };
    let names = [
        "crows_feet",
        "lower_lid",
        "upper_lid",
        "upper_lid_corner",
        "glabella",
        "forehead",
    ];
    for entry in &plan.schedule.repertoire {
        let expression = &entry.expression;
        let face = FaceTissue {
            mesh,
            vertex_regions: &anatomy.vertex_regions,
            muscles,
        };
        let setup = ExpressionSetup::new(face, expression, &plan.settings, &scene.materials);
        let model = setup.model(&scene.materials, &plan.settings);
        let run = setup.simulate(&model, expression, &plan.settings).unwrap();
        if let Some(i) = args.iter().position(|a| a == "--map") {
            let tensors = skinage::plasticity::fields::cycle_compression_m_s(mesh, &run, 1.0);
            let dirs = skinage::plasticity::fields::line_directions(mesh, &tensors);
            let rest: Vec<_> = mesh.vertex_positions_m.iter().map(|p| p.coords).collect();
            let bulge = skinage::geometry::fields::vertex_field(
                &rest,
                &mesh.triangle_indices(),
                &run.hold_end_bulge_m,
            );
            let path = format!("{}-{}.png", args[i + 1], expression.name);
            draw_map(
                &products,
                &frame,
                &bulge,
                400e-6,
                &dirs,
                &[],
                std::path::Path::new(&path),
            );
        }
        let mut sums = vec![[0.0f64; 9]; names.len()];
        for (t, tri) in mesh.triangle_vertices.iter().enumerate() {
            let Some(z) = zone(t) else { continue };
            let zi = names.iter().position(|n| *n == z).unwrap();
            let rest = tri.map(|v| mesh.vertex_positions_m[v.index()].coords);
            let deformed = tri.map(|v| run.hold_end_positions_m[v.index()]);
            let k = triangle_compression(rest, deformed);
            let (h, v) = (frame.horizontal, frame.vertical);
            let d = run.hold_end_bulge_m[t];
            // xy mirrored onto the right side, as the zones are.
            let mirror = if frame.plane(&centroid(mesh, t)).0 > 0.0 {
                -1.0
            } else {
                1.0
            };
            let s = &mut sums[zi];
            s[0] += d * (h.transpose() * k * h)[0];
            s[1] += d * (v.transpose() * k * v)[0];
            s[2] += mirror * d * (h.transpose() * k * v)[0];
            s[3] += d;
            s[6] += (h.transpose() * k * h)[0];
            s[7] += (v.transpose() * k * v)[0];
            s[8] += mirror * (h.transpose() * k * v)[0];
            s[4] += 1.0;
            if d > 1e-6 {
                s[5] += 1.0;
            }
        }
        // Each side's bulge (µm summed over triangles) over the glabella and the forehead below
        // 35 mm: the frown's two corrugators should dig alike.
        let mut sides = [0.0f64; 2];
        for (t, region) in regions.iter().enumerate() {
            if !matches!(region, Region::Glabella | Region::Forehead) {
                continue;
            }
            let (x, y) = frame.plane(&centroid(mesh, t));
            if y < 0.035 {
                sides[usize::from(x > 0.0)] += run.hold_end_bulge_m[t] * 1e6;
            }
        }
        println!(
            "{:12} brows: bulge summed right {:.0} um, left {:.0} um",
            expression.name, sides[0], sides[1]
        );
        for (name, s) in names.iter().zip(&sums) {
            let w = s[3].max(1e-30);
            // The bulge-weighted compression's major axis, degrees from horizontal (the lines
            // run perpendicular to it).
            let axis_deg = 0.5 * (2.0 * s[2]).atan2(s[0] - s[1]).to_degrees();
            println!(
                "{:12} {:10}: {:5.0} tris, {:5.0} bulge, mean bulge {:6.1} um; K xx {:6.4} yy {:6.4} xy {:7.4} (axis {axis_deg:4.0}°); unweighted {:6.4} {:6.4} {:7.4}",
                expression.name,
                name,
                s[4],
                s[5],
                s[3] / s[4].max(1.0) * 1e6,
                s[0] / w,
                s[1] / w,
                s[2] / w,
                s[6] / s[4].max(1.0),
                s[7] / s[4].max(1.0),
                s[8] / s[4].max(1.0)
            );
        }
    }
}

/// The life's lines at its last age, by kind.
fn print_line_forms(mut scene: skinage::scene::Scene, map: Option<&std::path::Path>) {
    scene.expressions = None;
    scene.render = None;
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let mesh = &products.face;
    let anatomy = products.anatomy.as_ref().unwrap();
    let frame = FaceFrame::from_features(mesh, &anatomy.features).unwrap();
    let life = products.plasticity.as_ref().unwrap();
    let last = life.ages.last().unwrap();
    let mut forms = line_forms(mesh, &anatomy.vertex_regions, &frame, &last.lines);
    forms.sort_by_key(|a| a.kind);
    for group in forms.chunk_by(|a, b| a.kind == b.kind) {
        let total: f64 = group.iter().map(|f| f.length_m).sum();
        let mean =
            |x: fn(&LineForm) -> f64| group.iter().map(|f| x(f) * f.length_m).sum::<f64>() / total;
        let angles: Vec<String> = group
            .iter()
            .map(|f| format!("{:.0}", f.angle_from_horizontal_deg))
            .collect();
        println!(
            "{:12} {:2} lines, {:5.0} mm, {:4.1}° mean from horizontal [{}]; canthus ray {:4.1}°, lateral {:3.0} %, deepest {:5.1} um",
            group[0].kind.as_str(),
            group.len(),
            total * 1e3,
            mean(|f| f.angle_from_horizontal_deg),
            angles.join(" "),
            mean(|f| f.canthus_ray_deg),
            mean(|f| f.lateral_fraction) * 100.0,
            group.iter().map(|f| f.deepest_m).fold(0.0, f64::max) * 1e6,
        );
    }
    // The crow's feet as the split before counted them: every periorbital line whose centroid
    // lies lateral of the nearer eye's middle (lateral-half lid lines included).
    let by_middle: Vec<&LineForm> = forms
        .iter()
        .filter(|f| {
            use skinage::plasticity::line_forms::LineKind;
            matches!(
                f.kind,
                LineKind::CrowsFeet | LineKind::LowerLid | LineKind::UpperLid
            ) && f.centroid_lateral_of_eye_middle_m > 0.0
        })
        .collect();
    let total: f64 = by_middle
        .iter()
        .map(|f| f.length_m)
        .sum::<f64>()
        .max(1e-300);
    let mean =
        |x: fn(&LineForm) -> f64| by_middle.iter().map(|f| x(f) * f.length_m).sum::<f64>() / total;
    println!(
        "crow's feet split at the eye's middle: {} lines, {:.0} mm, canthus ray {:4.1}°, lateral {:3.0} %",
        by_middle.len(),
        total * 1e3,
        mean(|f| f.canthus_ray_deg),
        mean(|f| f.lateral_fraction) * 100.0
    );
    // Each eye line: its centroid from the nearer lateral canthus (mm, x lateral-positive).
    let all = line_forms(mesh, &anatomy.vertex_regions, &frame, &last.lines);
    for (line, form) in last.lines.iter().zip(&all) {
        if !matches!(
            form.kind,
            skinage::plasticity::line_forms::LineKind::CrowsFeet
                | skinage::plasticity::line_forms::LineKind::LowerLid
                | skinage::plasticity::line_forms::LineKind::UpperLid
        ) {
            continue;
        }
        let n = line.samples.len() as f64;
        let (cx, cy) = line.samples.iter().fold((0.0, 0.0), |(x, y), s| {
            let (px, py) = frame.plane(&s.position_m);
            (x + px / n, y + py / n)
        });
        let canthus = if cx < 0.0 {
            frame.plane(&frame.right_canthus)
        } else {
            frame.plane(&frame.left_canthus)
        };
        let (dx, dy) = ((cx - canthus.0) * cx.signum(), cy - canthus.1);
        // How far from the corner the line reaches (its farthest sample, in the face's plane).
        let reach_m = line
            .samples
            .iter()
            .map(|s| {
                let (px, py) = frame.plane(&s.position_m);
                (px - canthus.0).hypot(py - canthus.1)
            })
            .fold(0.0, f64::max);
        println!(
            "  {:10} centroid {:6.1} mm lateral, {:6.1} mm up of the canthus: {:5.1} mm, {:3.0}° from horizontal, {:3.0}° off the ray, {:3.0} % lateral, reaches {:4.1} mm from the corner",
            form.kind.as_str(), dx * 1e3, dy * 1e3, form.length_m * 1e3, form.angle_from_horizontal_deg, form.canthus_ray_deg, form.lateral_fraction * 100.0, reach_m * 1e3
        );
    }
    let deepest = last.depth_vertex_m.iter().copied().fold(0.0, f64::max);
    let muscles = products.muscles.as_ref().unwrap();
    for m in &muscles.muscles {
        let ties = muscles
            .ties
            .iter()
            .filter(
                |t| matches!(t, skinage::muscles::Tie::Muscle { muscle, .. } if *muscle == m.id),
            )
            .count();
        println!("{}: {ties} vertices tied", m.name);
        if let Some(c) = m.centre_m {
            let mm = |p: nalgebra::Point3<f64>| {
                let (x, y) = frame.plane(&p);
                format!("({:.1}, {:.1})", x * 1e3, y * 1e3)
            };
            let canthus = m.lateral_canthus(c).map(|k| mm(k.point_m));
            println!("{}: centre {} lateral canthus {:?}", m.name, mm(c), canthus);
        }
    }
    for name in [
        "right_eye_outer",
        "right_eye_inner",
        "right_brow_inner",
        "right_brow_outer",
        "forehead",
        "nose_tip",
    ] {
        if let Some((_, atlas, uv)) = anatomy.features.iter().find(|f| f.0 == name) {
            println!("feature {name}: atlas {atlas:?} face uv {uv:?}");
        }
    }
    let (rc, ri) = (
        frame.plane(&frame.right_canthus),
        frame.plane(&frame.right_inner),
    );
    println!(
        "right canthus ({:.1}, {:.1}) mm, inner ({:.1}, {:.1}) mm",
        rc.0 * 1e3,
        rc.1 * 1e3,
        ri.0 * 1e3,
        ri.1 * 1e3
    );
    if let Some(path) = map {
        draw_map(
            &products,
            &frame,
            &last.depth_vertex_m,
            600e-6,
            &last.directions,
            &last.lines,
            path,
        );
    }
    println!(
        "age {}: deepest vertex {:.0} um",
        last.age_years,
        deepest * 1e6
    );
}

/// The brows, eyes and glabella seen from the front in the face's frame (x from 75 mm right
/// of the eyes' middle to 75 mm left, y from 35 mm below to 55 mm above, 6 px/mm): the
/// permanent depth in grey (white none, black 600 µm) tinted by region, the line direction at
/// each vertex deeper than 30 µm (green, length by coherence), the lines (red), the muscles'
/// key points (blue: corrugator, cyan: procerus, magenta: orbicularis oculi) and the canthi.
fn draw_map(
    products: &skinage::pipeline::RunProducts,
    frame: &FaceFrame,
    depth_vertex_m: &[f64],
    full_scale_m: f64,
    dirs: &skinage::plasticity::LineDirections,
    lines: &[skinage::plasticity::WrinkleLine],
    path: &std::path::Path,
) {
    // FORM_PROBE_WINDOW="x0_mm,y1_mm,px_per_mm,width_px,height_px" picks another window.
    let window: Vec<f64> = std::env::var("FORM_PROBE_WINDOW")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .filter(|v: &Vec<f64>| v.len() == 5)
        .unwrap_or_else(|| vec![-75.0, 55.0, 6.0, 900.0, 540.0]);
    let (x0, y1, px_per_mm) = (window[0], window[1], window[2]);
    let (w, h) = (window[3] as u32, window[4] as u32);
    let mesh = &products.face;
    let anatomy = products.anatomy.as_ref().unwrap();
    let regions = skinage::skin::model::triangle_regions(mesh, &anatomy.vertex_regions);
    let forward = frame.horizontal.cross(&frame.vertical);
    let to_px = |p: &nalgebra::Point3<f64>| {
        let (x, y) = frame.plane(p);
        ((x * 1e3 - x0) * px_per_mm, (y1 - y * 1e3) * px_per_mm)
    };
    let mut image = image::RgbImage::from_pixel(w, h, image::Rgb([40, 40, 40]));
    let mut zbuf = vec![f64::NEG_INFINITY; (w * h) as usize];
    let tint = |r: Region| -> [f64; 3] {
        match r {
            Region::Forehead => [1.0, 0.95, 0.85],
            Region::Glabella => [1.0, 0.8, 0.8],
            Region::Periorbital => [0.85, 0.9, 1.0],
            Region::Nose => [0.9, 1.0, 0.9],
            _ => [0.95, 0.95, 0.95],
        }
    };
    for (t, tri) in mesh.triangle_vertices.iter().enumerate() {
        let p = tri.map(|v| mesh.vertex_positions_m[v.index()]);
        let n = (p[1] - p[0]).cross(&(p[2] - p[0]));
        if n.dot(&forward) <= 0.0 {
            continue;
        }
        let q = p.map(|x| to_px(&x));
        let z = p.map(|x| (x - frame.origin).dot(&forward));
        let d = tri.map(|v| depth_vertex_m[v.index()]);
        let (lo_x, hi_x) = (
            q.iter().map(|a| a.0).fold(f64::MAX, f64::min),
            q.iter().map(|a| a.0).fold(f64::MIN, f64::max),
        );
        let (lo_y, hi_y) = (
            q.iter().map(|a| a.1).fold(f64::MAX, f64::min),
            q.iter().map(|a| a.1).fold(f64::MIN, f64::max),
        );
        if hi_x < 0.0 || hi_y < 0.0 || lo_x >= w as f64 || lo_y >= h as f64 {
            continue;
        }
        let area = (q[1].0 - q[0].0) * (q[2].1 - q[0].1) - (q[2].0 - q[0].0) * (q[1].1 - q[0].1);
        if area.abs() < 1e-12 {
            continue;
        }
        let c = tint(regions[t]);
        for py in lo_y.max(0.0) as u32..=(hi_y.min(h as f64 - 1.0) as u32) {
            for px in lo_x.max(0.0) as u32..=(hi_x.min(w as f64 - 1.0) as u32) {
                let (sx, sy) = (px as f64 + 0.5, py as f64 + 0.5);
                let w1 =
                    ((q[2].0 - q[1].0) * (sy - q[1].1) - (sx - q[1].0) * (q[2].1 - q[1].1)) / area;
                let w2 =
                    ((q[0].0 - q[2].0) * (sy - q[2].1) - (sx - q[2].0) * (q[0].1 - q[2].1)) / area;
                let w3 = 1.0 - w1 - w2;
                if w1 < 0.0 || w2 < 0.0 || w3 < 0.0 {
                    continue;
                }
                let zz = w1 * z[0] + w2 * z[1] + w3 * z[2];
                let i = (py * w + px) as usize;
                if zz <= zbuf[i] {
                    continue;
                }
                zbuf[i] = zz;
                let depth = w1 * d[0] + w2 * d[1] + w3 * d[2];
                let g = 255.0 * (1.0 - (depth / full_scale_m).min(1.0));
                image.put_pixel(px, py, image::Rgb(c.map(|k| (k * g) as u8)));
            }
        }
    }
    let mut segment = |a: (f64, f64), b: (f64, f64), colour: [u8; 3]| {
        let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) as usize).max(1);
        for k in 0..=steps {
            let s = k as f64 / steps as f64;
            let (x, y) = (a.0 + (b.0 - a.0) * s, a.1 + (b.1 - a.1) * s);
            if x >= 0.0 && y >= 0.0 && x < w as f64 && y < h as f64 {
                image.put_pixel(x as u32, y as u32, image::Rgb(colour));
            }
        }
    };
    let normals = mesh.vertex_normals();
    for (v, p) in mesh.vertex_positions_m.iter().enumerate() {
        if depth_vertex_m[v] < 0.05 * full_scale_m || normals[v].dot(&forward) <= 0.2 {
            continue;
        }
        let (k1, k2) = (dirs.compression_across[v], dirs.compression_along[v]);
        let coherence = if k1 > 0.0 { (k1 - k2) / (k1 + k2) } else { 0.0 };
        let half = dirs.line_direction[v] * (0.8e-3 * coherence.max(0.2));
        segment(to_px(&(p - half)), to_px(&(p + half)), [0, 150, 0]);
    }
    for line in lines {
        for pair in line.samples.windows(2) {
            segment(
                to_px(&pair[0].position_m),
                to_px(&pair[1].position_m),
                [220, 0, 0],
            );
        }
    }
    for muscle in &anatomy.muscles {
        let colour = match muscle.name.as_str() {
            "corrugator_supercilii_right" | "corrugator_supercilii_left" => [0, 0, 255],
            "procerus" => [0, 200, 200],
            "orbicularis_oculi_right" | "orbicularis_oculi_left" => [200, 0, 200],
            "frontalis_right" | "frontalis_left" => [255, 140, 0],
            _ => continue,
        };
        for column in &muscle.key_points {
            for k in column {
                let (x, y) = to_px(&k.position_m);
                for dy in -2..=2 {
                    let y = y + dy as f64;
                    segment((x - 2.0, y), (x + 2.0, y), colour);
                }
            }
        }
    }
    for c in [
        frame.right_canthus,
        frame.right_inner,
        frame.left_canthus,
        frame.left_inner,
    ] {
        let (x, y) = to_px(&c);
        segment((x - 6.0, y), (x + 6.0, y), [255, 255, 0]);
        segment((x, y - 6.0), (x, y + 6.0), [255, 255, 0]);
    }
    image.save(path).unwrap();
}

/// Triangle `t`'s centroid, m.
fn centroid(mesh: &skinage::mesh::FaceMesh, t: usize) -> nalgebra::Point3<f64> {
    let sum = mesh.triangle_vertices[t]
        .iter()
        .map(|v| mesh.vertex_positions_m[v.index()].coords)
        .sum::<nalgebra::Vector3<f64>>();
    nalgebra::Point3::from(sum / 3.0)
}

//! The aged skin's look: lentigines sized in millimetres on the default face's own metric,
//! irregular in outline and uneven in tone, more where the sun reaches; a tone that turns
//! yellower, less red and less even with age; a micro-relief that deepens, elongates and grows
//! anisotropic with age while its slopes stay gentle; close-ups
//! framed at 0.1 mm per pixel, pictures independent of the thread count, and render keys
//! refused by name.

use nalgebra::{Point3, Vector3};
use skinage::render::layers::{self, ColourLayers};
use skinage::render::pigment::{self, FaceRegion, SkinMap};
use skinage::render::shade::{self, FaceLook, Lighting};
use skinage::render::skin_relief::{patch_mean, MicroRelief};
use skinage::render::views::{self, Closeup, Framing};
use std::path::PathBuf;

mod common;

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

/// The isoperimetric ratio P²/(4πA) of a set of grid cells, its perimeter the count of cell
/// sides between the set and the rest (1 for a disk drawn finely; more for a staircase, far
/// more for a ragged outline).
fn isoperimetric_ratio(cells: &std::collections::BTreeSet<(i64, i64)>) -> f64 {
    let sides: usize = cells
        .iter()
        .map(|&(x, y)| {
            [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)]
                .iter()
                .filter(|n| !cells.contains(n))
                .count()
        })
        .sum();
    (sides as f64).powi(2) / (4.0 * std::f64::consts::PI * cells.len() as f64)
}

/// How much rougher a patch's outline is than that of the ellipse with its own second moments,
/// both drawn on the same texel grid (the grid's staircase cancels): the ratio of their
/// isoperimetric ratios, about 1 for a disk or an ellipse.
fn border_irregularity(texels: &[usize], resolution: usize) -> f64 {
    let cells: std::collections::BTreeSet<(i64, i64)> = texels
        .iter()
        .map(|&k| ((k % resolution) as i64, (k / resolution) as i64))
        .collect();
    let n = cells.len() as f64;
    let (mx, my) = cells.iter().fold((0.0, 0.0), |(a, b), &(x, y)| {
        (a + x as f64 / n, b + y as f64 / n)
    });
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for &(x, y) in &cells {
        let (dx, dy) = (x as f64 - mx, y as f64 - my);
        sxx += dx * dx / n;
        sxy += dx * dy / n;
        syy += dy * dy / n;
    }
    // A uniform ellipse's covariance is a²/4 along each axis: its edge is at Mahalanobis 2.
    let det = sxx * syy - sxy * sxy;
    let reach = 2.0 * sxx.max(syy).sqrt() + 2.0;
    let mut ellipse = std::collections::BTreeSet::new();
    let (x0, y0) = ((mx - reach).floor() as i64, (my - reach).floor() as i64);
    let (x1, y1) = ((mx + reach).ceil() as i64, (my + reach).ceil() as i64);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (dx, dy) = (x as f64 - mx, y as f64 - my);
            if (syy * dx * dx - 2.0 * sxy * dx * dy + sxx * dy * dy) / det <= 4.0 {
                ellipse.insert((x, y));
            }
        }
    }
    isoperimetric_ratio(&cells) / isoperimetric_ratio(&ellipse)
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
    assert_eq!(count_at(20.0), 0, "no lentigines at 20");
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
        .filter(|d| (1.0..=15.0).contains(*d))
        .count();
    // A ragged border sheds a few islands, counted here as patches of their own.
    assert!(within as f64 >= 0.8 * n as f64, "{diameters_mm:?}");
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
    // Ragged outlines: most spots' outlines are longer than their own ellipse's on the same
    // grid (P²/4πA over the ellipse's; a disk, an ellipse or the smooth blobs before, about 1).
    let mut rough: Vec<f64> = patches
        .iter()
        .filter(|(_, texels)| texels.len() >= 30)
        .map(|(_, texels)| border_irregularity(texels, skin.resolution))
        .collect();
    rough.sort_by(f64::total_cmp);
    let m = rough.len();
    assert!(m >= 8, "{m} spots large enough for their outline");
    assert!(rough[m / 2] > 1.15, "median outline irregularity {rough:?}");
    // Uneven tone inside a spot and between spots: over each spot's fully covered texels, the
    // darkness varies (coefficient of variation), and the spots' mean darkness spreads.
    let darkness = pigment::lentigo_layer(&skin, &spots);
    let shape = pigment::lentigo_shape_layer(&skin, &spots);
    let mut within = Vec::new();
    let mut means = Vec::new();
    for (_, texels) in patches.iter().filter(|(_, t)| t.len() >= 30) {
        let inside: Vec<f64> = texels
            .iter()
            .filter(|&&k| shape.texels[k] >= 0.999 && skin.face_weight[k] >= 0.999)
            .map(|&k| darkness.texels[k] as f64)
            .collect();
        if inside.len() < 10 {
            continue;
        }
        let mean = inside.iter().sum::<f64>() / inside.len() as f64;
        let var = inside.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / inside.len() as f64;
        within.push(var.sqrt() / mean);
        means.push(mean);
    }
    within.sort_by(f64::total_cmp);
    means.sort_by(f64::total_cmp);
    assert!(
        means.len() >= 8,
        "{} spots to read the tone of",
        means.len()
    );
    assert!(
        within[within.len() / 2] > 0.08,
        "tone within a spot: {within:?}"
    );
    assert!(
        means[means.len() - 1] > 1.6 * means[0],
        "tone between spots: {means:?}"
    );
    // More on sun-exposed skin: the share of the skin a spot covers on the fully exposed face
    // (forehead, temples, cheeks, nose) is several times that under the brows and on the lips.
    let covered_share = |keep: &dyn Fn(usize) -> bool| {
        let (mut area, mut covered) = (0.0, 0.0);
        for k in 0..skin.resolution * skin.resolution {
            if skin.face_weight[k] < 0.99 || !keep(k) {
                continue;
            }
            let a = skin.texel_m[k].powi(2);
            area += a;
            if shape.texels[k] > 0.5 {
                covered += a;
            }
        }
        (covered / area, area)
    };
    let (exposed, exposed_m2) = covered_share(&|k| skin.sun_exposure[k] >= 0.99);
    let (sheltered, sheltered_m2) = covered_share(&|k| skin.sun_exposure[k] <= 0.3);
    assert!(sheltered_m2 > 4e-4, "{sheltered_m2} m² sheltered");
    assert!(exposed_m2 > sheltered_m2, "{exposed_m2} vs {sheltered_m2}");
    eprintln!(
        "spots at 80: {n}, median {median:.1} mm, outline irregularity median {:.2}, \
         tone within a spot (CV) median {:.2}, spots' mean darkness {:.2}–{:.2}, covered share \
         exposed {exposed:.4} sheltered {sheltered:.4}",
        rough[m / 2],
        within[within.len() / 2],
        means[0],
        means[means.len() - 1]
    );
    assert!(
        exposed > 3.0 * sheltered,
        "exposed {exposed}, sheltered {sheltered}"
    );
    let between_brows = Point3::from(
        (get("right_brow_middle").coords
            + get("right_eye_inner").coords
            + get("right_eye_outer").coords)
            / 3.0,
    );
    assert!(
        region.sun_exposure(between_brows) < 0.3,
        "under the brow: {}",
        region.sun_exposure(between_brows)
    );
    let lips = Point3::from((get("upper_lip").coords + get("lower_lip").coords) / 2.0);
    assert!(
        region.sun_exposure(lips) < 0.3,
        "lips: {}",
        region.sun_exposure(lips)
    );
    assert!(region.sun_exposure(forehead - up * 0.015) > 0.99);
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
    // The relief's root-mean-square slope rises with age (its contrast in a picture: below).
    let rms_slope = |age: f64| {
        let relief = MicroRelief::at_age(age);
        patch_mean(&relief, origin, (e1, e2), axis, 6e-3, 240, |s| {
            s.gradient.norm_squared()
        })
        .sqrt()
    };
    let (s20, s80) = (rms_slope(20.0), rms_slope(80.0));
    assert!(s20 < s80, "{s20} {s80}");
    // Cells drawn out along the axis with age: the height's correlation length along the axis
    // over that across it, about 1 at 20, well above at 80.
    let stretch = |age: f64| {
        let relief = MicroRelief::at_age(age);
        let n = 300;
        let step = 6e-3 / n as f64;
        let grid: Vec<f64> = (0..n * n)
            .map(|k| {
                let (i, j) = (k % n, k / n);
                let p = origin + e1 * (i as f64 * step) + e2 * (j as f64 * step);
                relief.sample(p, axis, 0.0).height_m
            })
            .collect();
        let mean = grid.iter().sum::<f64>() / grid.len() as f64;
        let variance = grid.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / grid.len() as f64;
        // The first lag (in samples) at which the autocorrelation falls below a half.
        let length = |di: usize, dj: usize| {
            (1..n / 3)
                .find(|&lag| {
                    let (mut sum, mut count) = (0.0, 0);
                    for j in 0..n - lag * dj {
                        for i in 0..n - lag * di {
                            let a = grid[j * n + i] - mean;
                            let b = grid[(j + lag * dj) * n + i + lag * di] - mean;
                            sum += a * b;
                            count += 1;
                        }
                    }
                    sum / count as f64 / variance < 0.5
                })
                .unwrap_or(n / 3) as f64
        };
        length(1, 0) / length(0, 1)
    };
    let (l20, l80) = (stretch(20.0), stretch(80.0));
    eprintln!("rms slope {s20:.3} → {s80:.3}, gradient anisotropy {a20:.2} → {a80:.2}, correlation length along/across {l20:.2} → {l80:.2}");
    assert!(l20 < 1.35, "young cells are round: {l20}");
    assert!(
        l80 > 1.6 && l80 > l20,
        "old cells are drawn out along the axis: {l20} {l80}"
    );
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
fn the_micro_relief_shows_at_a_tenth_of_a_millimetre_per_pixel_and_more_with_age_but_subtly() {
    // A flat 20 mm square of even skin over a muscle whose fibres run up (furrows run across,
    // along x), seen from the front at 0.1 mm per pixel under the portrait lights.
    let mesh = common::flat_square_mesh(0.0, 0.02);
    let albedo = layers::Layer::filled(64, [0.6f32, 0.45, 0.38]);
    let furrows = skinage::render::furrows::FurrowField::new(&mesh, &[], 32);
    let fibres = vec![Some(Vector3::y()); mesh.vertex_count()];
    let framing = Framing {
        centre_m: Point3::new(0.01, 0.01, 0.0),
        yaw_deg: 0.0,
        pixel_m: 0.1e-3,
        width: 120,
        height: 120,
        eye_distance_m: 0.4,
    };
    // The luminance's coefficient of variation over the picture (the relief's contrast).
    let contrast = |age: f64| {
        let look = FaceLook {
            mesh: &mesh,
            positions_m: &mesh.vertex_positions_m,
            rest_positions_m: &mesh.vertex_positions_m,
            albedo: &albedo,
            furrows: &furrows,
            relief: MicroRelief::at_age(age),
            fibre_directions: &fibres,
            lateral: None,
        };
        let picture = shade::render_view(&look, &framing, &Lighting::default());
        let lum: Vec<f64> = picture
            .pixels()
            .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
            .collect();
        let n = lum.len() as f64;
        let mean = lum.iter().sum::<f64>() / n;
        (lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / n).sqrt() / mean
    };
    let (c20, c50, c80) = (contrast(20.0), contrast(50.0), contrast(80.0));
    eprintln!("micro-relief contrast at 20, 50, 80: {c20:.4} {c50:.4} {c80:.4}");
    assert!(c20 < c50 && c50 < c80, "{c20} {c50} {c80}");
    // Seen at 80, a texture, not a crackle glaze: a few per cent of the tone.
    assert!(c80 > 0.01 && c80 < 0.06, "contrast at 80: {c80}");
}

#[test]
fn skin_tone_turns_yellower_less_red_and_less_even_with_age_but_only_a_little() {
    let products = face_only("default.toml");
    let mesh = &products.face;
    let points = views::feature_points(mesh, &products.anatomy.as_ref().unwrap().features);
    let region = FaceRegion::from_features(&points).unwrap();
    let skin = SkinMap::new(mesh, Some(&region), 512);
    let base = layers::base_colour(None, 512);
    let level = layers::Layer::filled(512, 0.0f32);
    let tone_only = ColourLayers {
        furrow_darkening: 0.0,
        age_tone: true,
        age_spots: false,
    };
    // Over the face away from the cheeks' flush: mean red over green (redness), mean of red and
    // green over blue (yellowness), the luminance's mean and coefficient of variation.
    let stats = |age: f64| {
        let albedo = layers::compose_albedo(&base, &level, &tone_only, age, &skin);
        let kept: Vec<[f64; 3]> = (0..512 * 512)
            .filter(|&k| skin.face_weight[k] >= 0.99 && skin.flush_weight[k] < 0.05)
            .map(|k| albedo.texels[k].map(f64::from))
            .collect();
        let n = kept.len() as f64;
        let red = kept.iter().map(|c| c[0] / c[1]).sum::<f64>() / n;
        let yellow = kept.iter().map(|c| 0.5 * (c[0] + c[1]) / c[2]).sum::<f64>() / n;
        let lum: Vec<f64> = kept
            .iter()
            .map(|c| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2])
            .collect();
        let mean = lum.iter().sum::<f64>() / n;
        let cv = (lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / n).sqrt() / mean;
        assert!(n > 5000.0, "{n} texels of face");
        (red, yellow, mean, cv)
    };
    let (red20, yellow20, lum20, cv20) = stats(20.0);
    let (red80, yellow80, lum80, cv80) = stats(80.0);
    eprintln!("R/G {red20:.3} → {red80:.3}, (R+G)/2B {yellow20:.3} → {yellow80:.3}, luminance {lum20:.3} → {lum80:.3}, CV {cv20:.3} → {cv80:.3}");
    assert!(red80 < 0.98 * red20, "less red: {red20} → {red80}");
    assert!(
        yellow80 > 1.04 * yellow20,
        "yellower: {yellow20} → {yellow80}"
    );
    assert!(cv80 > 1.1 * cv20, "less even: {cv20} → {cv80}");
    // Subtle: the face darkens by a little, not a lot.
    assert!(lum80 < lum20 && lum80 > 0.8 * lum20, "{lum20} → {lum80}");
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

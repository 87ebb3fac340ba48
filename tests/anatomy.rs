//! Anatomy and muscles against analytic cases (a flat sheet, where every answer is known), the
//! shipped faces, deformed faces, and bad atlases.

mod common;

use common::*;
use nalgebra::{Point2, Point3, Vector3};
use skinage::anatomy::{
    feature_warp, map_anatomy, AnatomyError, AnatomyInputs, Atlas, AtlasError, Landmarks,
    MuscleKind, Region,
};
use skinage::mesh::{parse_obj, LengthUnit, LoadOptions};
use skinage::muscles::{build_muscles, Tie, TissueLayers};
use std::path::Path;

const METRES: LoadOptions = LoadOptions {
    unit: LengthUnit::M,
    scale: 1.0,
};

/// A 10 cm flat square with UV = position / 10 cm; a linear muscle along +y at x = 1.5–3.5 cm
/// and a circular sphincter of radius 1–2 cm centred at (7, 5) cm.
const FLAT_ATLAS: &str = r#"
[atlas]
name = "flat"
[features]
a = [0.0, 0.0]
b = [1.0, 0.0]
c = [1.0, 1.0]
d = [0.0, 1.0]
e = [0.5, 0.5]
[regions]
forehead = [[0.5, 0.5]]
[[muscle]]
name = "strap"
kind = "linear"
side = "midline"
region = "forehead"
rows = [
  [[0.15, 0.2], [0.25, 0.2], [0.35, 0.2]],
  [[0.15, 0.4], [0.25, 0.4], [0.35, 0.4]],
  [[0.15, 0.6], [0.25, 0.6], [0.35, 0.6]],
  [[0.15, 0.8], [0.25, 0.8], [0.35, 0.8]],
]
[[muscle]]
name = "ring"
kind = "sphincter"
side = "midline"
region = "forehead"
centre = [0.7, 0.5]
rows = [
  [[0.80, 0.5], [0.770711, 0.570711], [0.7, 0.6], [0.629289, 0.570711], [0.6, 0.5], [0.629289, 0.429289], [0.7, 0.4], [0.770711, 0.429289]],
  [[0.90, 0.5], [0.841421, 0.641421], [0.7, 0.7], [0.558579, 0.641421], [0.5, 0.5], [0.558579, 0.358579], [0.7, 0.3], [0.841421, 0.358579]],
]
"#;

const FLAT_LANDMARKS: &str = r#"
[features]
a = { uv = [0.0, 0.0] }
b = { uv = [1.0, 0.0] }
c = { uv = [1.0, 1.0] }
d = { uv = [0.0, 1.0] }
e = { uv = [0.5, 0.5] }
"#;

fn flat() -> (skinage::mesh::FaceMesh, Atlas, Landmarks) {
    let (mesh, _) = parse_obj(Path::new("flat.obj"), &grid_obj(20, 0.1), METRES).unwrap();
    let atlas = Atlas::parse(Path::new("atlas.toml"), FLAT_ATLAS).unwrap();
    let landmarks = Landmarks::parse(Path::new("flat.landmarks.toml"), FLAT_LANDMARKS).unwrap();
    (mesh, atlas, landmarks)
}

#[test]
fn on_a_flat_sheet_key_points_ties_and_directions_are_exact() {
    let (mesh, atlas, landmarks) = flat();
    let anatomy = map_anatomy(&AnatomyInputs {
        atlas: &atlas,
        landmarks: &landmarks,
        mesh: &mesh,
        face_path: Path::new("flat.obj"),
    })
    .unwrap();
    // Key point (0, 0) sits on the vertex at (1.5 cm, 2 cm): it maps onto it.
    let corner = anatomy.muscles[0].key_points[0][0].position_m;
    assert!(
        (corner - Point3::new(0.015, 0.02, 0.0)).norm() < 1e-15,
        "{corner}"
    );
    assert!(anatomy
        .vertex_regions
        .iter()
        .all(|&r| r == Region::Forehead));

    let layers = TissueLayers::default();
    let (dermis, hypodermis) = (
        layers.dermis_m(Region::Forehead),
        layers.hypodermis_m(Region::Forehead),
    );
    let muscles = build_muscles(&anatomy, &mesh, &layers).unwrap();
    let normals = mesh.vertex_normals();
    assert!(normals.iter().all(|n| (n - Vector3::z()).norm() < 1e-12));
    let (mut strap, mut ring) = (0, 0);
    for (v, tie) in muscles.ties.iter().enumerate() {
        let x = mesh.vertex_positions_m[v];
        match *tie {
            Tie::Muscle {
                muscle,
                rest_length_m,
                ..
            } => {
                // The patch lies exactly one dermis + hypodermis below the flat skin.
                assert!(
                    (rest_length_m - hypodermis).abs() < 1e-12,
                    "{rest_length_m}"
                );
                let d = muscles.vertex_directions[v].unwrap();
                if muscle.0 == 0 {
                    strap += 1;
                    assert!((0.015..=0.035).contains(&x.x) && (0.02..=0.08).contains(&x.y));
                    assert!(d.y.abs() > 1.0 - 1e-9, "linear fibres run along y: {d}");
                } else {
                    ring += 1;
                    let radial = Vector3::new(x.x - 0.07, x.y - 0.05, 0.0).normalize();
                    assert!(
                        d.dot(&radial).abs() < 0.03,
                        "sphincter fibres run around: {d}"
                    );
                }
            }
            Tie::Anchor {
                anchor_m,
                rest_length_m,
            } => {
                assert_eq!(rest_length_m, hypodermis);
                assert!((anchor_m - Point3::new(x.x, x.y, -(dermis + hypodermis))).norm() < 1e-15);
            }
        }
    }
    // 5 × 13 grid vertices lie strictly inside the strap (x 1.5–3.5 cm, y 2–8 cm).
    assert!(strap >= 3 * 11, "{strap}");
    assert!(ring > 20, "{ring}");
    // Triangles inside a muscle get its direction; those far from both get none.
    assert!(muscles.triangle_directions.iter().any(|d| d.is_some()));
    assert!(muscles.triangle_directions[0].is_none());
}

#[test]
fn contraction_zero_is_the_identity_and_linear_muscles_pull_toward_their_attachment() {
    let (mesh, atlas, landmarks) = flat();
    let anatomy = map_anatomy(&AnatomyInputs {
        atlas: &atlas,
        landmarks: &landmarks,
        mesh: &mesh,
        face_path: Path::new("flat.obj"),
    })
    .unwrap();
    let muscles = build_muscles(&anatomy, &mesh, &TissueLayers::default()).unwrap();
    for m in &muscles.muscles {
        assert_eq!(m.contracted(0.0), m.patch);
    }
    let strap = &muscles.muscles[0];
    let half = strap.contracted(0.5);
    for u in [0.0, 0.3, 1.0] {
        let root = strap.patch.point(u, 0.0);
        assert!(
            (half.point(u, 0.0) - root).norm() < 1e-15,
            "the attachment stays"
        );
        let expected = root + (strap.patch.point(u, 1.0) - root) * 0.5;
        assert!((half.point(u, 1.0) - expected).norm() < 1e-15);
    }
    let ring = &muscles.muscles[1];
    assert_eq!(ring.kind, MuscleKind::Sphincter);
    let centre = ring.centre_m.unwrap();
    // A midline sphincter purses: at c = 1 its innermost ring closes on the centre, and every
    // point keeps its offset from the innermost ring's point at the same u.
    let full = ring.contracted(1.0);
    assert!((full.point(0.3, 0.0) - centre).norm() < 1e-15);
    let offset = ring.patch.point(0.3, 0.6) - ring.patch.point(0.3, 0.0);
    assert!((full.point(0.3, 0.6) - centre - offset).norm() < 1e-15);
}

#[test]
fn the_warp_maps_atlas_features_onto_the_face_exactly() {
    let atlas = Atlas::load(&pipelines().join("anatomy/atlas.toml")).unwrap();
    for (face, landmarks, unit) in [
        (
            "faces/lee_perry_smith/head.obj",
            "faces/lee_perry_smith/landmarks.toml",
            LengthUnit::M,
        ),
        (
            "faces/mediapipe/canonical_face_model.obj",
            "faces/mediapipe/landmarks.toml",
            LengthUnit::Cm,
        ),
    ] {
        let (mesh, _) =
            skinage::mesh::load_obj(&pipelines().join(face), LoadOptions { unit, scale: 1.0 })
                .unwrap();
        let landmarks = Landmarks::load(&pipelines().join(landmarks)).unwrap();
        let (warp, features) = feature_warp(&atlas, &landmarks, &mesh).unwrap();
        assert_eq!(features.len(), atlas.features.len());
        for (name, atlas_point, face_point) in features {
            assert!(
                (warp.apply(atlas_point) - face_point).norm() < 1e-12,
                "{face}: {name}"
            );
        }
    }
}

/// On the canonical face the atlas's features are its own landmarks, so the warp is the
/// identity and a key point placed at a vertex's UV lands on that vertex.
#[test]
fn a_key_point_at_a_vertex_uv_maps_to_that_vertex() {
    let (mesh, _) = skinage::mesh::load_obj(
        &canonical_obj(),
        LoadOptions {
            unit: LengthUnit::Cm,
            scale: 1.0,
        },
    )
    .unwrap();
    let atlas_text = std::fs::read_to_string(pipelines().join("anatomy/atlas.toml")).unwrap();
    let uv_of = |v: usize| {
        let (t, k) = mesh
            .triangle_vertices
            .iter()
            .enumerate()
            .find_map(|(t, tri)| tri.iter().position(|x| x.index() == v).map(|k| (t, k)))
            .unwrap();
        mesh.corner_texcoords[t][k]
    };
    let (a, b, c, d) = (uv_of(1), uv_of(4), uv_of(5), uv_of(195));
    let extra = format!(
        "\n[[muscle]]\nname = \"probe\"\nkind = \"linear\"\nside = \"midline\"\nregion = \"nose\"\nrows = [[[{}, {}], [{}, {}]], [[{}, {}], [{}, {}]]]\n",
        a.x, a.y, b.x, b.y, c.x, c.y, d.x, d.y
    );
    let atlas = Atlas::parse(Path::new("atlas.toml"), &(atlas_text + &extra)).unwrap();
    let landmarks = Landmarks::load(&pipelines().join("faces/mediapipe/landmarks.toml")).unwrap();
    let anatomy = map_anatomy(&AnatomyInputs {
        atlas: &atlas,
        landmarks: &landmarks,
        mesh: &mesh,
        face_path: &canonical_obj(),
    })
    .unwrap();
    let probe = anatomy.muscles.iter().find(|m| m.name == "probe").unwrap();
    for (point, vertex) in [
        (&probe.key_points[0][0], 1),
        (&probe.key_points[1][0], 4),
        (&probe.key_points[0][1], 5),
        (&probe.key_points[1][1], 195),
    ] {
        let error = (point.position_m - mesh.vertex_positions_m[vertex]).norm();
        assert!(error < 1e-12, "vertex {vertex}: {error:e} m");
    }
}

#[test]
fn every_muscle_has_a_footprint_on_the_shipped_faces() {
    for scene in ["default.toml", "canonical_refined.toml"] {
        let scene = scene_until_muscles(scene);
        let products = skinage::pipeline::run_products(&scene).unwrap();
        let muscles = products.muscles.unwrap();
        assert_eq!(muscles.muscles.len(), 19);
        for m in &muscles.muscles {
            let ties = muscles
                .ties
                .iter()
                .filter(|t| matches!(t, Tie::Muscle { muscle, .. } if *muscle == m.id))
                .count();
            assert!(
                ties > 0,
                "{}: `{}` has an empty footprint",
                scene.name,
                m.name
            );
        }
        let record = products
            .log
            .stage(skinage::pipeline::StageId::Muscles)
            .unwrap();
        assert!(
            record.record.warnings.is_empty(),
            "{:?}",
            record.record.warnings
        );
    }
}

/// Faces of other shapes with the canonical topology: the same atlas lands on the same UV
/// triangles with the same weights, so the key points move with the face.
#[test]
fn the_atlas_follows_deformed_faces() {
    let dir = tempfile::tempdir().unwrap();
    let scene = pipelines().join("canonical_refined.toml");
    let base = skinage::pipeline::run_products(&load_test_scene(&scene).unwrap()).unwrap();
    let base_anatomy = base.anatomy.unwrap();
    for (k, (strength, phase)) in [(1.0, 0.3), (-0.8, 1.7)].into_iter().enumerate() {
        let obj = dir.path().join(format!("deformed{k}.obj"));
        std::fs::write(&obj, deformed_canonical_obj(strength, phase)).unwrap();
        let landmarks = pipelines().join("faces/mediapipe/landmarks.toml");
        let deformed_scene = load_test_scene(&scene)
            .unwrap()
            .with_face(obj.clone(), None, None, Some(landmarks.clone()))
            .unwrap();
        let products = skinage::pipeline::run_products(&deformed_scene).unwrap();
        let anatomy = products.anatomy.unwrap();
        let mut moved = 0.0f64;
        for (a, b) in base_anatomy.muscles.iter().zip(&anatomy.muscles) {
            for (ca, cb) in a.key_points.iter().zip(&b.key_points) {
                for (pa, pb) in ca.iter().zip(cb) {
                    assert_eq!(pa.triangle, pb.triangle);
                    assert!(pa
                        .weights
                        .iter()
                        .zip(&pb.weights)
                        .all(|(x, y)| (x - y).abs() < 1e-12));
                    let expected = skinage::geometry::interpolate_3d(
                        pb.weights,
                        products.face.triangle_points(pb.triangle),
                    );
                    assert!((pb.position_m - expected).norm() < 1e-15);
                    moved = moved.max((pa.position_m - pb.position_m).norm());
                }
            }
        }
        assert!(
            moved > 2e-3,
            "the deformation moves key points by millimetres: {moved}"
        );
        let muscles = products.muscles.unwrap();
        assert!(
            muscles
                .ties
                .iter()
                .filter(|t| matches!(t, Tie::Muscle { .. }))
                .count()
                > 1000
        );
        if let Ok(folder) = std::env::var("SKINAGE_KEEP_PICTURES") {
            let out = Path::new(&folder).join(format!("deformed{k}-muscles.png"));
            let output = skinage(&[
                "overlay",
                scene.to_str().unwrap(),
                "--face",
                obj.to_str().unwrap(),
                "--landmarks",
                landmarks.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ]);
            assert!(output.status.success(), "{}", stderr(&output));
        }
    }
}

fn atlas_error(text: &str) -> String {
    match Atlas::parse(Path::new("bad-atlas.toml"), text) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted:\n{text}"),
    }
}

#[test]
fn bad_atlases_are_refused_naming_the_muscle() {
    let missing = FLAT_ATLAS.replace(
        "[[0.15, 0.6], [0.25, 0.6], [0.35, 0.6]]",
        "[[0.15, 0.6], [0.25, 0.6]]",
    );
    let message = atlas_error(&missing);
    assert!(
        message.contains("strap") && message.contains("key point is missing"),
        "{message}"
    );
    let coincident = FLAT_ATLAS.replace(
        "[[0.15, 0.6], [0.25, 0.6], [0.35, 0.6]]",
        "[[0.15, 0.4], [0.25, 0.6], [0.35, 0.6]]",
    );
    let message = atlas_error(&coincident);
    assert!(
        message.contains("strap") && message.contains("coincide"),
        "{message}"
    );
    let message = atlas_error(&FLAT_ATLAS.replace("centre = [0.7, 0.5]\n", ""));
    assert!(
        message.contains("ring") && message.contains("centre"),
        "{message}"
    );
    let message = atlas_error(&FLAT_ATLAS.replace("kind = \"linear\"", "kind = \"circular\""));
    assert!(
        message.contains("bad-atlas.toml") && message.contains("circular"),
        "{message}"
    );
    // Only a paired sphincter has canthi, and they must be features.
    let message = atlas_error(&FLAT_ATLAS.replace(
        "centre = [0.7, 0.5]\n",
        "centre = [0.7, 0.5]\ncanthi = [\"a\", \"b\"]\n",
    ));
    assert!(
        message.contains("ring") && message.contains("paired sphincter"),
        "{message}"
    );
    let paired = FLAT_ATLAS
        .replace(
            "side = \"midline\"\nregion = \"forehead\"\ncentre",
            "side = \"right\"\nregion = \"forehead\"\ncentre",
        )
        .replace(
            "centre = [0.7, 0.5]\n",
            "centre = [0.7, 0.5]\ncanthi = [\"e\", \"eye_outer\"]\n",
        );
    let message = atlas_error(&paired);
    assert!(
        message.contains("ring") && message.contains("`eye_outer`, which is not a feature"),
        "{message}"
    );
    let message = atlas_error(&paired.replace("eye_outer", "a"));
    assert!(
        message.contains("ring") && message.contains("name the right side's"),
        "{message}"
    );
    let named = paired
        .replace("\"e\", \"eye_outer\"", "\"right_in\", \"right_out\"")
        .replace(
            "e = [0.5, 0.5]\n",
            "e = [0.5, 0.5]\nright_in = [0.6, 0.5]\nright_out = [0.8, 0.5]\nleft_in = [0.4, 0.5]\n",
        );
    let message = atlas_error(&named);
    assert!(
        message.contains("ring") && message.contains("`left_out`, which is not a feature"),
        "{message}"
    );
    let atlas = Atlas::parse(
        Path::new("atlas.toml"),
        &named.replace(
            "left_in = [0.4, 0.5]\n",
            "left_in = [0.4, 0.5]\nleft_out = [0.2, 0.5]\n",
        ),
    )
    .unwrap();
    let twins: Vec<_> = atlas.muscles.iter().filter_map(|m| m.canthi).collect();
    assert_eq!(
        twins,
        [
            [Point2::new(0.6, 0.5), Point2::new(0.8, 0.5)],
            [Point2::new(0.4, 0.5), Point2::new(0.2, 0.5)]
        ]
    );
    assert!(matches!(
        Atlas::load(Path::new("/nowhere/atlas.toml")),
        Err(AtlasError::Unreadable { .. })
    ));
}

#[test]
fn a_feature_missing_on_the_face_is_an_error_naming_it() {
    let (mesh, atlas, _) = flat();
    let landmarks = Landmarks::parse(
        Path::new("flat.landmarks.toml"),
        &FLAT_LANDMARKS.replace("e = { uv = [0.5, 0.5] }\n", ""),
    )
    .unwrap();
    let err = map_anatomy(&AnatomyInputs {
        atlas: &atlas,
        landmarks: &landmarks,
        mesh: &mesh,
        face_path: Path::new("flat.obj"),
    })
    .unwrap_err();
    assert!(
        matches!(&err, AnatomyError::FeatureMissing { feature, .. } if feature == "e"),
        "{err}"
    );
    assert!(err.to_string().contains("flat.landmarks.toml"));
}

#[test]
fn a_key_point_outside_the_uv_chart_is_an_error() {
    let (mesh, _, landmarks) = flat();
    let atlas = Atlas::parse(
        Path::new("atlas.toml"),
        &FLAT_ATLAS.replace("[0.35, 0.8]]", "[1.35, 0.8]]"),
    )
    .unwrap();
    let err = map_anatomy(&AnatomyInputs {
        atlas: &atlas,
        landmarks: &landmarks,
        mesh: &mesh,
        face_path: Path::new("flat.obj"),
    })
    .unwrap_err();
    assert!(
        matches!(&err, AnatomyError::OutsideChart { muscle, .. } if muscle == "strap"),
        "{err}"
    );
    assert!(err.to_string().contains("key point (2, 3)"), "{err}");
}

#[test]
fn overlapping_uv_triangles_at_different_places_are_an_error() {
    // Two triangles 5 cm apart share one UV triangle.
    let text = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.05\nv 0.1 0 0.05\nv 0 0.1 0.05\n\
                vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\nf 4/1 5/2 6/3\n";
    let (mesh, _) = parse_obj(Path::new("folded.obj"), text, METRES).unwrap();
    let atlas = Atlas::parse(
        Path::new("atlas.toml"),
        r#"
[atlas]
name = "t"
[features]
a = [0.0, 0.0]
b = [1.0, 0.0]
c = [0.0, 1.0]
[regions]
cheek = [[0.2, 0.2]]
[[muscle]]
name = "m"
kind = "linear"
side = "midline"
region = "cheek"
rows = [[[0.1, 0.1], [0.2, 0.1]], [[0.1, 0.2], [0.2, 0.2]]]
"#,
    )
    .unwrap();
    let landmarks = Landmarks::parse(
        Path::new("l.toml"),
        "[features]\na = { uv = [0.0, 0.0] }\nb = { uv = [1.0, 0.0] }\nc = { uv = [0.0, 1.0] }\n",
    )
    .unwrap();
    let err = map_anatomy(&AnatomyInputs {
        atlas: &atlas,
        landmarks: &landmarks,
        mesh: &mesh,
        face_path: Path::new("folded.obj"),
    })
    .unwrap_err();
    assert!(matches!(err, AnatomyError::OverlappingUv { .. }), "{err}");
    assert!(err.to_string().contains("folded.obj"));
    let _ = Point2::new(0.0, 0.0);
}

#[test]
fn the_cli_reports_a_bad_atlas_without_clobbering_output() {
    let dir = tempfile::tempdir().unwrap();
    let atlas = dir.path().join("atlas.toml");
    std::fs::write(
        &atlas,
        FLAT_ATLAS.replace("[[0.15, 0.6], [0.25, 0.6], [0.35, 0.6]]", "[[0.15, 0.6]]"),
    )
    .unwrap();
    let scene = dir.path().join("s.toml");
    std::fs::write(&scene, format!(
        "[scene]\nname = \"s\"\n[face]\nmesh = {:?}\nunit = \"cm\"\nlandmarks = {:?}\n[anatomy]\natlas = {:?}\n",
        canonical_obj().display().to_string(),
        pipelines().join("faces/mediapipe/landmarks.toml").display().to_string(),
        atlas.display().to_string()
    )).unwrap();
    let out = dir.path().join("s.mcap");
    std::fs::write(&out, b"earlier").unwrap();
    let output = skinage(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2));
    let message = stderr(&output);
    assert!(
        message.contains("atlas.toml") && message.contains("strap"),
        "{message}"
    );
    assert_eq!(std::fs::read(&out).unwrap(), b"earlier");
}

/// The eye's sphincter closes toward the palpebral fissure between the face's own eye corners:
/// on both shipped faces its canthi are the corner landmarks (the warp is exact there), lowered
/// with the patch. On the scan the rings' own lateral crossing, which it used before, lies far
/// from the eye's outer corner (the rings are warped like any key points, and the scan's UV
/// layout bends round the eye).
#[test]
fn the_eyes_sphincter_takes_its_fissure_from_the_faces_eye_corners() {
    for (scene, ring_error_mm) in [
        ("default.toml", Some(5.0)),
        ("canonical_refined.toml", None),
    ] {
        let scene = scene_until_muscles(scene);
        let products = skinage::pipeline::run_products(&scene).unwrap();
        let anatomy = products.anatomy.as_ref().unwrap();
        let muscles = products.muscles.as_ref().unwrap();
        for (side, muscle) in [
            ("right", "orbicularis_oculi_right"),
            ("left", "orbicularis_oculi_left"),
        ] {
            let mapped = anatomy.muscles.iter().find(|m| m.name == muscle).unwrap();
            let canthi = mapped.canthi.unwrap();
            for (corner, point) in ["inner", "outer"].iter().zip(&canthi) {
                let name = format!("{side}_eye_{corner}");
                let (_, _, face_uv) = anatomy.features.iter().find(|f| f.0 == name).unwrap();
                assert!(
                    (point.face_uv - face_uv).norm() < 1e-9,
                    "{}: {muscle}: {name} at {} against {face_uv}",
                    scene.name,
                    point.face_uv
                );
            }
            let m = muscles.muscles.iter().find(|m| m.name == muscle).unwrap();
            let [_, lateral] = m.canthi_m.unwrap();
            let layers = TissueLayers::from_materials(&scene.materials);
            let depth_m =
                layers.dermis_m(Region::Periorbital) + layers.hypodermis_m(Region::Periorbital);
            let lowered = canthi[1].position_m - canthi[1].normal * depth_m;
            assert!(
                (lowered - lateral).norm() < 1e-12,
                "{}: {muscle}: the canthus is not lowered by the layers' {depth_m} m",
                scene.name
            );
            let centre = m.centre_m.unwrap();
            let named = m.lateral_canthus(centre).unwrap();
            assert!((named.point_m - lateral).norm() < 1e-15);
            let mut from_rings = m.clone();
            from_rings.canthi_m = None;
            let ring_canthus = from_rings.lateral_canthus(centre).unwrap().point_m;
            if let Some(at_least_mm) = ring_error_mm {
                let off_mm = (ring_canthus - lateral).norm() * 1e3;
                assert!(
                    off_mm > at_least_mm,
                    "{}: {muscle}: the rings' crossing {off_mm:.1} mm from the eye corner",
                    scene.name
                );
            }
        }
    }
}

/// A muscle's key points in the face's frame (mm): x from the midline (the inner canthi's
/// midpoint) toward the subject's left, h above the same side's medial canthus;
/// `points[across][along]` as the anatomy stage gives them.
fn in_face_frame_mm(scene_file: &str, muscle: &str) -> Vec<Vec<(f64, f64)>> {
    use skinage::plasticity::line_forms::FaceFrame;
    let scene = scene_until_muscles(scene_file);
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let anatomy = products.anatomy.as_ref().unwrap();
    let frame = FaceFrame::from_features(&products.face, &anatomy.features).unwrap();
    let (right, left) = (
        frame.plane(&frame.right_inner),
        frame.plane(&frame.left_inner),
    );
    let midline = 0.5 * (right.0 + left.0);
    let m = anatomy.muscles.iter().find(|m| m.name == muscle).unwrap();
    m.key_points
        .iter()
        .map(|column| {
            column
                .iter()
                .map(|p| {
                    let (x, y) = frame.plane(&p.position_m);
                    let canthus = if x < midline { right } else { left };
                    ((x - midline) * 1e3, (y - canthus.1) * 1e3)
                })
                .collect()
        })
        .collect()
}

/// The corrugator supercilii arises from bone, so on every face it lies where the dissections
/// find it relative to bone-fixed landmarks (the medial canthi, the midline), whatever the
/// brow hair does: the origin (row 0) 3–14 mm from the midline (its medial and lateral origin
/// points 2.9 ± 1.0 and 14.0 ± 2.8 mm from the nasion, Janis et al. 2007, "Anatomy of the
/// corrugator supercilii muscle: part I", Plast Reconstr Surg 120:1647, PMID 18040200) and
/// 10–20 mm above the medial canthus (the muscle lies where the vertical through the medial
/// canthus meets the glabella's height, Lee et al. 2020, Clin Anat 33:795), 6–19 mm across
/// (12.6 ± 3.3 mm, mean ± 2 SD, 50 hemibrows, "Anatomocosmetic implication rules of the
/// corrugator supercilii muscle", Surg Radiol Anat), its insertion 23–43 mm from the midline
/// (no farther than the lateralmost insertion, 43.3 ± 2.9 mm, Janis), its fibres within 30°
/// of horizontal. On the canonical face (the atlas's own, where the shape is drawn) it
/// narrows toward the insertion and rises laterally; on the scan the anchors' similarity keeps
/// its place but not its shape (the scan's texture is squeezed up and down there: 7.4 mm
/// across at the origin, 9.1 at the insertion, fibres 2° down), so those two are not asked
/// of it. The scan's brow heads lie 13 mm above its medial canthi against the canonical
/// face's 24 mm: the muscle follows the bone, not the brow.
#[test]
fn the_corrugator_arises_from_bone_at_its_dissected_place_on_both_faces() {
    for scene in ["canonical_refined.toml", "default.toml"] {
        for side in ["right", "left"] {
            let points = in_face_frame_mm(scene, &format!("corrugator_supercilii_{side}"));
            let last = points[0].len() - 1;
            let mid = |j: usize| {
                let (a, b) = (points[0][j], points[1][j]);
                (0.5 * (a.0 + b.0).abs(), 0.5 * (a.1 + b.1))
            };
            let across = |j: usize| {
                let (a, b) = (points[0][j], points[1][j]);
                (a.0 - b.0).hypot(a.1 - b.1)
            };
            let (origin, insertion) = (mid(0), mid(last));
            let (wide, narrow) = (across(0), across(last));
            let rise_deg = (insertion.1 - origin.1)
                .atan2(insertion.0 - origin.0)
                .to_degrees();
            let said = format!(
                "{scene}, {side}: origin {:.1} mm from the midline, {:.1} mm above the medial \
                 canthus, {wide:.1} mm across; insertion {:.1} mm from the midline, {narrow:.1} \
                 mm across; fibres rising {rise_deg:.0}°",
                origin.0, origin.1, insertion.0
            );
            eprintln!("{said}");
            assert!((3.0..=14.0).contains(&origin.0), "{said}");
            assert!((10.0..=20.0).contains(&origin.1), "{said}");
            assert!((6.0..=19.0).contains(&wide), "{said}");
            assert!((23.0..=43.0).contains(&insertion.0), "{said}");
            assert!(rise_deg.abs() <= 30.0, "{said}");
            if scene == "canonical_refined.toml" {
                assert!((4.0..wide).contains(&narrow), "{said}");
                assert!(rise_deg > 0.0, "{said}");
            }
        }
    }
}

/// The procerus arises from the fascia over the lower nasal bone and the upper lateral nasal
/// cartilage and inserts into the skin between the brows (Gray's Anatomy, 41st ed., ch. 30):
/// on both faces its origin (row 0) lies within 6 mm of the medial canthi's height (the nasal
/// bones lie between the canthi), its insertion 10–25 mm above them, within 8 mm of the
/// midline.
#[test]
fn the_procerus_runs_from_the_nasal_bones_to_the_skin_between_the_brows_on_both_faces() {
    for scene in ["canonical_refined.toml", "default.toml"] {
        let points = in_face_frame_mm(scene, "procerus");
        let last = points[0].len() - 1;
        for column in &points {
            let (origin, insertion) = (column[0], column[last]);
            let said = format!(
                "{scene}: origin ({:.1}, {:.1}) mm, insertion ({:.1}, {:.1}) mm (from the \
                 midline, above the medial canthus)",
                origin.0, origin.1, insertion.0, insertion.1
            );
            eprintln!("{said}");
            assert!(origin.1.abs() <= 6.0 && origin.0.abs() <= 8.0, "{said}");
            assert!(
                (10.0..=25.0).contains(&insertion.1) && insertion.0.abs() <= 8.0,
                "{said}"
            );
        }
    }
}

/// The anchors' map is a similarity: two anchors are taken exactly onto the face's, more are
/// taken exactly when a similarity relates them (any rotation, scale and shift), and anchors
/// that coincide define none.
#[test]
fn anchors_define_the_similarity_that_takes_them_onto_the_face() {
    use skinage::anatomy::AnchorMap;
    let (angle, scale, shift) = (0.3_f64, 0.52, Vector3::new(0.04, 0.09, 0.0).xy());
    let similar = |p: Point2<f64>| {
        let (s, c) = angle.sin_cos();
        Point2::new(
            scale * (c * p.x - s * p.y) + shift.x,
            scale * (s * p.x + c * p.y) + shift.y,
        )
    };
    let corners = [
        Point2::new(0.419, 0.613),
        Point2::new(0.581, 0.613),
        Point2::new(0.280, 0.624),
        Point2::new(0.720, 0.624),
    ];
    for n in [2, 4] {
        let targets: Vec<Point2<f64>> = corners[..n].iter().map(|&p| similar(p)).collect();
        let map = AnchorMap::fit(&corners[..n], &targets).unwrap();
        for p in [corners[0], Point2::new(0.47, 0.70), Point2::new(0.1, -0.3)] {
            assert!(
                (map.apply(p) - similar(p)).norm() < 1e-12,
                "{n} anchors: {p}"
            );
        }
    }
    // Two anchors are matched exactly even when no similarity relates more of them.
    let two = [Point2::new(0.3, 0.2), Point2::new(0.5, 0.7)];
    let map = AnchorMap::fit(&corners[..2], &two).unwrap();
    assert!((map.apply(corners[0]) - two[0]).norm() < 1e-12);
    assert!((map.apply(corners[1]) - two[1]).norm() < 1e-12);
    let same = [corners[0]; 3];
    assert!(AnchorMap::fit(&same, &corners[..3]).is_none());
    // An anchor that is not a feature is refused, naming the muscle.
    let message = atlas_error(&FLAT_ATLAS.replace(
        "name = \"strap\"\n",
        "name = \"strap\"\nanchors = [\"a\", \"nasion\"]\n",
    ));
    assert!(
        message.contains("strap") && message.contains("`nasion`, which is not a feature"),
        "{message}"
    );
}

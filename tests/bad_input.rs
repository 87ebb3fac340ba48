//! Every kind of bad input: a clear error naming the file (and line), a non-zero exit, no panic,
//! and no earlier output clobbered.

mod common;

use common::*;
use skinage::mesh::{parse_obj, LengthUnit, LoadOptions, MeshError};
use std::path::Path;

const METRES: LoadOptions = LoadOptions {
    unit: LengthUnit::M,
    scale: 1.0,
};

fn parse(text: &str) -> Result<(skinage::mesh::FaceMesh, skinage::mesh::MeshReport), MeshError> {
    parse_obj(Path::new("face.obj"), text, METRES)
}

const SQUARE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n";

#[test]
fn missing_file_names_the_file() {
    let err = skinage::mesh::load_obj(Path::new("/nonexistent/face.obj"), METRES).unwrap_err();
    assert!(matches!(err, MeshError::Unreadable { .. }));
    assert!(err.to_string().contains("/nonexistent/face.obj"), "{err}");
}

#[test]
fn text_that_is_no_obj_is_refused() {
    let err = parse("hello world\nthis is not a mesh\n").unwrap_err();
    assert!(matches!(err, MeshError::NotObj { .. }), "{err}");
    assert!(err.to_string().contains("face.obj"), "{err}");
    let err = parse("").unwrap_err();
    assert!(matches!(err, MeshError::NotObj { .. }), "{err}");
}

#[test]
fn binary_data_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("face.obj");
    std::fs::write(&path, [0x89u8, b'P', b'N', b'G', 0xff, 0xfe, 0, 1]).unwrap();
    let err = skinage::mesh::load_obj(&path, METRES).unwrap_err();
    assert!(matches!(err, MeshError::NotObj { .. }), "{err}");
}

#[test]
fn a_mesh_without_uvs_is_refused() {
    let err = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap_err();
    assert!(matches!(err, MeshError::NoTexcoords { .. }), "{err}");
    let err = parse(&format!("{SQUARE}f 1/1 2/2 3/3\nf 1 3 4\n")).unwrap_err();
    match err {
        MeshError::MissingTexcoords { line, .. } => assert_eq!(line, 10),
        other => panic!("{other}"),
    }
}

#[test]
fn an_index_out_of_range_names_its_line() {
    let err = parse(&format!("{SQUARE}f 1/1 2/2 3/3\nf 1/1 3/3 9/4\n")).unwrap_err();
    match &err {
        MeshError::IndexOutOfRange {
            line, kind, index, ..
        } => {
            assert_eq!((*line, *kind, *index), (10, "v", 9));
        }
        other => panic!("{other}"),
    }
    assert!(err.to_string().starts_with("face.obj:10:"), "{err}");
    let err = parse(&format!("{SQUARE}f 1/1 2/2 3/7\n")).unwrap_err();
    assert!(
        matches!(err, MeshError::IndexOutOfRange { kind: "vt", .. }),
        "{err}"
    );
}

#[test]
fn non_finite_coordinates_name_their_line() {
    for bad in ["nan", "inf", "-inf", "NaN"] {
        let text =
            format!("v 0 0 0\nv 1 {bad} 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n");
        match parse(&text).unwrap_err() {
            MeshError::NonFinite { line, text, .. } => {
                assert_eq!(line, 2);
                assert_eq!(text, bad);
            }
            other => panic!("{other}"),
        }
    }
    let err = parse("v 0 0 0\nv 1 x 0\n").unwrap_err();
    assert!(matches!(err, MeshError::BadRecord { line: 2, .. }), "{err}");
}

#[test]
fn a_mesh_without_faces_is_empty() {
    let err = parse(SQUARE).unwrap_err();
    assert!(matches!(err, MeshError::Empty { .. }), "{err}");
}

#[test]
fn a_non_manifold_edge_is_refused_naming_its_vertices() {
    // Three triangles on the edge 1–3.
    let text =
        format!("{SQUARE}v 0.5 0.5 1\nvt 0.5 0.5\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\nf 1/1 5/5 3/3\n");
    match parse(&text).unwrap_err() {
        MeshError::NonManifoldEdge {
            first,
            second,
            triangles,
            ..
        } => assert_eq!((first, second, triangles), (1, 3, 3)),
        other => panic!("{other}"),
    }
}

#[test]
fn degenerate_and_duplicate_triangles_are_counted_and_survived() {
    // Triangle 3 repeats triangle 1 (rotated); triangle 4 has three collinear corners.
    let text = format!(
        "{SQUARE}v 2 0 0\nv 3 0 0\nvt 0 0\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\nf 2/2 3/3 1/1\nf 2/2 5/5 6/5\n"
    );
    let (mesh, report) = parse(&text).unwrap();
    assert_eq!(report.duplicate_triangles_dropped, 1);
    assert_eq!(mesh.triangle_count(), 3);
    assert_eq!(report.degenerate_triangles.len(), 1);
    assert_eq!(mesh.mechanics_excluded, report.degenerate_triangles);
    assert_eq!(report.warnings().len(), 2, "{:?}", report.warnings());
    // A triangle with a repeated corner is degenerate too.
    let text = format!("{SQUARE}f 1/1 2/2 3/3\nf 1/1 1/1 4/4\n");
    let (mesh, report) = parse(&text).unwrap();
    assert_eq!(report.degenerate_triangles.len(), 1);
    assert_eq!(mesh.mechanics_excluded.len(), 1);
}

#[test]
fn a_mesh_of_only_degenerate_triangles_is_refused() {
    let err = parse("v 0 0 0\nv 1 0 0\nv 2 0 0\nvt 0 0\nf 1/1 2/1 3/1\n").unwrap_err();
    assert!(matches!(err, MeshError::AllDegenerate { .. }), "{err}");
}

#[test]
fn slivers_of_aspect_ten_thousand_are_kept_for_the_mechanics() {
    let text = "v 0 0 0\nv 1 0 0\nv 0.5 1e-4 0\nvt 0 0\nvt 1 0\nvt 0.5 0\nf 1/1 2/2 3/3\n";
    let (mesh, report) = parse(text).unwrap();
    assert!(report.degenerate_triangles.is_empty());
    assert!(mesh.mechanics_excluded.is_empty());
}

/// The binary: a bad face exits non-zero, names the file and line, and leaves an earlier run file
/// of the same name untouched.
#[test]
fn the_cli_refuses_a_bad_face_without_clobbering_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.mcap");
    std::fs::write(&out, b"an earlier good run").unwrap();
    let bad = dir.path().join("bad.obj");
    std::fs::write(&bad, "v 0 0 0\nv 1 nan 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\n").unwrap();
    let scene = write_scene(dir.path(), "bad", &bad, "m", 0);
    let output = skinage(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2), "{}", stderr(&output));
    let message = stderr(&output);
    assert!(message.contains("bad.obj:2:"), "{message}");
    assert!(message.contains("not a finite number"), "{message}");
    assert!(!message.contains("panicked"), "{message}");
    assert_eq!(std::fs::read(&out).unwrap(), b"an earlier good run");
    // No partial file is left beside it either.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(".skinage-partial")
        })
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn bad_scenes_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let obj = canonical_obj();
    let cases = [
        (
            "[scene]\nname = \"x\"\ncolour = 1\n[face]\nmesh = \"m.obj\"\nunit = \"cm\"\n",
            "colour",
        ),
        (
            &format!(
                "[scene]\nname = \"x\"\n[face]\nmesh = {:?}\nunit = \"cm\"\nsubdivision = 9\n",
                obj.display().to_string()
            ) as &str,
            "face.subdivision",
        ),
        (
            &format!(
                "[scene]\nname = \"x\"\n[face]\nmesh = {:?}\nunit = \"furlong\"\n",
                obj.display().to_string()
            ),
            "furlong",
        ),
        (
            &format!(
                "[scene]\nname = \"x\"\n[face]\nmesh = {:?}\nunit = \"cm\"\nscale = -1\n",
                obj.display().to_string()
            ),
            "face.scale",
        ),
        (
            "[scene]\nname = \"x\"\n[face]\nmesh = \"nowhere.obj\"\nunit = \"cm\"\n",
            "face.mesh",
        ),
        (
            "[scene]\nname = \"../up\"\n[face]\nmesh = \"m.obj\"\nunit = \"cm\"\n",
            "scene.name",
        ),
        ("[scene\nname = ", "scene.toml"),
    ];
    for (text, expected) in cases {
        let scene = dir.path().join("scene.toml");
        std::fs::write(&scene, text).unwrap();
        let output = skinage(&[
            "run",
            scene.to_str().unwrap(),
            "--out",
            dir.path().join("o.mcap").to_str().unwrap(),
        ]);
        assert_eq!(output.status.code(), Some(2), "{text}");
        let message = stderr(&output);
        assert!(message.contains(expected), "{text}\n→ {message}");
        assert!(message.contains("scene.toml"), "{message}");
        assert!(!message.contains("panicked"), "{message}");
    }
}

#[test]
fn truncated_or_foreign_run_files_are_refused_by_inspect() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "t", &canonical_obj(), "cm", 0);
    let run = dir.path().join("t.mcap");
    let output = skinage(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let bytes = std::fs::read(&run).unwrap();
    // Cut inside the `run` record: what is left holds no run to read around the damage (a
    // file cut after it is read around its losses: docs/record-format.md, "Damaged runs").
    let run_record = bytes
        .windows(b"skinage.run.v1".len())
        .position(|w| w == b"skinage.run.v1")
        .unwrap();
    for (name, content) in [
        ("truncated.mcap", bytes[..run_record].to_vec()),
        ("empty.mcap", Vec::new()),
        ("text.mcap", b"not an mcap file at all".to_vec()),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, content).unwrap();
        for flags in [&[][..], &["--verify"][..], &["--json"][..]] {
            let mut args = vec!["inspect", path.to_str().unwrap()];
            args.extend_from_slice(flags);
            let output = skinage(&args);
            assert_eq!(
                output.status.code(),
                Some(2),
                "{name} {flags:?}: {}",
                stderr(&output)
            );
            let message = stderr(&output);
            assert!(message.contains(name), "{message}");
            assert!(!message.contains("panicked"), "{message}");
        }
    }
    // Cut inside the summary, the data section is intact: read by a linear scan, and said so.
    let path = dir.path().join("tail-cut.mcap");
    std::fs::write(&path, &bytes[..bytes.len() - 9]).unwrap();
    let output = skinage(&["inspect", path.to_str().unwrap(), "--verify"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("linear scan"),
        "{}",
        stderr(&output)
    );
    let output = skinage(&["inspect", dir.path().join("absent.mcap").to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr(&output).contains("absent.mcap"));
}

/// A damaged run file never panics the reader: each of 300 single-byte changes spread over the
/// file is either refused with an error, read around with the damage said (`recovered`), or,
/// where a CRC cannot see it (the few unchecked bytes such as record padding), still read back
/// and verified.
#[test]
fn single_byte_damage_anywhere_is_refused_or_verified_never_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let scene = load_test_scene(&pipelines().join("canonical.toml")).unwrap();
    let log = skinage::pipeline::run(&scene).unwrap();
    let bytes = skinage::record::encode_run(&log).unwrap();
    let path = dir.path().join("damaged.mcap");
    // Each decoded stage against the same stage of the run that wrote the file (not one stage
    // against all: that reads every multi-stage file as damaged, so the check could not fail).
    let intact = |run: &skinage::record::RecordedRun| {
        run.stages.len() == log.stages.len()
            && run
                .stages
                .iter()
                .zip(&log.stages)
                .all(|(decoded, written)| decoded.output == written.record.output)
    };
    // The comparison can tell: the undamaged file is intact (the old comparison, every stage
    // against stage 0's output, fails here: the canonical run's stages differ).
    assert!(intact(&skinage::record::decode_run(&path, &bytes).unwrap()));
    let mut accepted_unremarked = 0;
    for k in 0..300 {
        let mut damaged = bytes.clone();
        let at = k * (bytes.len() - 1) / 299;
        damaged[at] ^= 0x5a;
        match skinage::record::decode_run(&path, &damaged) {
            Err(e) => assert!(e.to_string().contains("damaged.mcap"), "{e}"),
            Ok(run) => {
                // Damage read around is said; what is read without a word is few.
                if run.recovered.is_empty() {
                    accepted_unremarked += 1;
                }
                let findings = skinage::record::verify_run(&run);
                // Accepted and consistent means the stage data came through unchanged: all of
                // it, or, where a lost range is said, every stage that was read.
                if findings.is_empty() {
                    if run.recovered.iter().any(|f| f.is_data_loss()) {
                        assert!(
                            run.stages.iter().all(|read| log
                                .stage_named(&read.name())
                                .is_some_and(|written| written.record.output == read.output)),
                            "byte {at}"
                        );
                    } else {
                        assert!(intact(&run), "byte {at}");
                    }
                }
            }
        }
    }
    assert!(
        accepted_unremarked < 30,
        "{accepted_unremarked} of 300 damaged files were accepted without a finding"
    );
}

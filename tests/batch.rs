//! `batch` over a synthetic dataset: every face recorded in the manifest, the same hashes for
//! any job count, an interrupted batch finishing only the missing faces, and a broken face
//! reported without stopping the others; `synth-faces` is repeatable.

mod common;

use common::*;

/// Per face: its file, status and (stage, output hash) pairs.
type FaceHashes = (String, String, Vec<(String, String)>);

fn manifest_hashes(folder: &std::path::Path) -> Vec<FaceHashes> {
    let text = std::fs::read_to_string(folder.join("manifest.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    json["faces"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["face"].as_str().unwrap().to_owned(),
                f["status"].as_str().unwrap().to_owned(),
                f["stages"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|s| {
                        (
                            s["stage"].as_str().unwrap().to_owned(),
                            s["output"].as_str().unwrap().to_owned(),
                        )
                    })
                    .collect(),
            )
        })
        .collect()
}

#[test]
fn a_batch_records_every_face_the_same_for_any_job_count_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let faces = dir.path().join("faces");
    let synth = skinage(&[
        "synth-faces",
        "--count",
        "3",
        "--seed",
        "5",
        "--out",
        faces.to_str().unwrap(),
    ]);
    assert!(synth.status.success(), "{}", stderr(&synth));
    // A fourth face is broken: a vertex with a NaN coordinate.
    let broken = std::fs::read_to_string(faces.join("face_000.obj"))
        .unwrap()
        .replacen("\nv ", "\nv NaN 0 0\nv ", 1);
    std::fs::write(faces.join("face_bad.obj"), broken).unwrap();
    std::fs::copy(
        faces.join("face_000.landmarks.toml"),
        faces.join("face_bad.landmarks.toml"),
    )
    .unwrap();
    let scene = quick_scene(dir.path(), "canonical.toml", &["quick_brows"], "");
    let batch = |out: &str, jobs: &str| {
        let out = dir.path().join(out);
        let output = skinage(&[
            "batch",
            scene.to_str().unwrap(),
            "--faces",
            faces.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            jobs,
        ]);
        (out, output)
    };
    let (one, output) = batch("one", "1");
    assert_eq!(
        output.status.code(),
        Some(1),
        "a failed face makes the batch exit 1"
    );
    assert!(
        stderr(&output).contains("face_bad.obj"),
        "{}",
        stderr(&output)
    );
    let hashes = manifest_hashes(&one);
    assert_eq!(hashes.len(), 4);
    let statuses: Vec<&str> = hashes.iter().map(|h| h.1.as_str()).collect();
    assert_eq!(statuses, ["ok", "ok", "ok", "failed"]);
    assert!(
        hashes[..3].iter().all(|h| h.2.len() == 4),
        "face, anatomy, muscles, one expression"
    );
    // Distinct faces, distinct outputs.
    assert_ne!(hashes[0].2[0].1, hashes[1].2[0].1);
    let csv = std::fs::read_to_string(one.join("manifest.csv")).unwrap();
    assert!(csv.contains("\"face_bad.obj\",failed,"), "{csv}");

    let (two, _) = batch("two", "2");
    assert_eq!(manifest_hashes(&two), hashes);

    // Interrupted: one run file lost. Running again runs that face only.
    std::fs::remove_file(two.join("face_001.mcap")).unwrap();
    let (_, again) = batch("two", "2");
    assert!(
        stdout(&again).contains("4 face(s): 1 ran, 2 reused, 1 failed"),
        "{}",
        stdout(&again)
    );
    assert_eq!(manifest_hashes(&two)[1].1, "ok");
    let statuses: Vec<String> = manifest_hashes(&two).iter().map(|h| h.1.clone()).collect();
    assert_eq!(statuses, ["reused", "ok", "reused", "failed"]);
}

#[test]
fn synthetic_faces_are_repeatable_and_distinct() {
    let dir = tempfile::tempdir().unwrap();
    for out in ["a", "b"] {
        let path = dir.path().join(out);
        let output = skinage(&[
            "synth-faces",
            "--count",
            "2",
            "--seed",
            "9",
            "--out",
            path.to_str().unwrap(),
        ]);
        assert!(output.status.success());
    }
    let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
    assert_eq!(read("a/face_001.obj"), read("b/face_001.obj"));
    assert_ne!(read("a/face_000.obj"), read("a/face_001.obj"));
}

#[test]
fn shards_split_the_dataset_without_overlap() {
    let dir = tempfile::tempdir().unwrap();
    skinage::synth::write_dataset(dir.path(), 5, 1).unwrap();
    let mut seen = Vec::new();
    for index in 0..2 {
        let shard = skinage::batch::Shard { index, count: 2 };
        seen.extend(skinage::batch::dataset_faces(dir.path(), shard).unwrap());
    }
    seen.sort();
    let all = skinage::batch::dataset_faces(dir.path(), "0/1".parse().unwrap()).unwrap();
    assert_eq!(seen, all);
    assert_eq!(all.len(), 5);
    assert!("2/2".parse::<skinage::batch::Shard>().is_err());
}

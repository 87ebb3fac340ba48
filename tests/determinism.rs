//! The same inputs give the same stage hashes, on every run and for every thread count, and the
//! same run-file bytes once the wall times and the timed notes (the fields that may differ) are
//! equal.

mod common;

use common::*;
use skinage::pipeline;
use skinage::record::{encode_run, RunLog};
use skinage::scene::Scene;

fn run_with_threads(scene: &Scene, threads: usize) -> RunLog {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| pipeline::run(scene)).unwrap()
}

fn without_wall_times(mut log: RunLog) -> RunLog {
    for stage in &mut log.stages {
        stage.record.wall_s = 0.0;
        stage.record.timed_notes.clear();
    }
    log
}

#[test]
fn thread_count_does_not_change_any_digest_or_byte() {
    let dir = tempfile::tempdir().unwrap();
    // A fine mesh (14 368 triangles: above the size where the kernel runs in parallel) with a
    // short expression, and the default face up to its muscles.
    let quick = quick_scene(dir.path(), "canonical_refined.toml", &["quick_brows"], "");
    for scene in [
        load_test_scene(&quick).unwrap(),
        scene_until_muscles("default.toml"),
    ] {
        let reference = without_wall_times(run_with_threads(&scene, 1));
        for threads in [2, 8] {
            let other = without_wall_times(run_with_threads(&scene, threads));
            for (a, b) in reference.stages.iter().zip(&other.stages) {
                assert_eq!(a.record.output, b.record.output, "{threads} threads");
                assert_eq!(a.record.key, b.record.key);
            }
            assert_eq!(encode_run(&reference).unwrap(), encode_run(&other).unwrap());
        }
    }
}

/// The binary, by hand's equivalent: runs of the canonical scene on 1 and 2 threads report
/// identical stage output hashes through `inspect --json`; the two reproducible ones
/// (`--reproducible` on 2 threads by RAYON_NUM_THREADS, SKINAGE_REPRODUCIBLE=1 on 1) are the
/// same file byte for byte, while a plain run records its wall times and, in each expression's
/// timed notes, the lane variant the timed probe chose.
#[test]
fn cli_runs_agree_across_repeats_and_thread_counts() {
    let dir = tempfile::tempdir().unwrap();
    let scene = pipelines().join("canonical.toml");
    let mut outputs = Vec::new();
    // (name, flags, environment)
    type Run<'a> = (&'a str, &'a [&'a str], &'a [(&'a str, &'a str)]);
    let runs: [Run; 3] = [
        ("plain", &["--threads", "1"], &[]),
        (
            "reproducible_2",
            &["--reproducible"],
            &[("RAYON_NUM_THREADS", "2")],
        ),
        (
            "reproducible_1",
            &[],
            &[("RAYON_NUM_THREADS", "1"), ("SKINAGE_REPRODUCIBLE", "1")],
        ),
    ];
    for (name, flags, env) in runs {
        let out = dir.path().join(format!("{name}.mcap"));
        let mut args = vec![
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(flags);
        let run = skinage_with_env(&args, env);
        assert!(run.status.success(), "{}", stderr(&run));
        let inspect = skinage(&["inspect", out.to_str().unwrap(), "--json"]);
        assert!(inspect.status.success(), "{}", stderr(&inspect));
        let json: serde_json::Value = serde_json::from_slice(&inspect.stdout).unwrap();
        let stages: Vec<(String, String)> = json["stages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                (
                    s["key"].as_str().unwrap().to_owned(),
                    s["output"].as_str().unwrap().to_owned(),
                )
            })
            .collect();
        assert!(!stages.is_empty());
        outputs.push(stages);
    }
    assert_eq!(outputs[0], outputs[1]);
    assert_eq!(outputs[1], outputs[2]);
    let bytes = |name: &str| std::fs::read(dir.path().join(format!("{name}.mcap"))).unwrap();
    assert!(
        bytes("reproducible_1") == bytes("reproducible_2"),
        "two reproducible runs differ in their bytes"
    );
    let wall_times = |name: &str| {
        skinage::record::read_run(&dir.path().join(format!("{name}.mcap")))
            .unwrap()
            .stages
            .iter()
            .map(|s| s.wall_s)
            .sum::<f64>()
    };
    assert!(wall_times("plain") > 0.0, "a plain run records its times");
    assert_eq!(wall_times("reproducible_1"), 0.0);
    let timed_notes = |name: &str| -> Vec<(String, Vec<String>)> {
        skinage::record::read_run(&dir.path().join(format!("{name}.mcap")))
            .unwrap()
            .stages
            .iter()
            .filter(|s| !s.timed_notes.is_empty())
            .map(|s| (s.name(), s.timed_notes.clone()))
            .collect()
    };
    let plain_notes = timed_notes("plain");
    assert!(
        plain_notes
            .iter()
            .any(|(name, notes)| name.starts_with("expressions.")
                && notes.iter().any(|n| n.starts_with("lanes "))),
        "a plain run records the lane choice: {plain_notes:?}"
    );
    assert!(timed_notes("reproducible_1").is_empty());
    assert!(timed_notes("reproducible_2").is_empty());
    assert_ne!(bytes("plain"), bytes("reproducible_1"));
}

/// `run` writes its file stage by stage as the run goes ([`pipeline::run_products_into`]); the
/// file is byte for byte the run assembled in memory and written in one go, the log it hands
/// back keeps the stage records only (their bytes and views went to the file), and nothing but
/// the run file is left in its folder.
#[test]
fn a_run_streamed_to_its_file_is_the_run_written_in_one_go() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_aging_scene(128, [64, 72]);
    let out = dir.path().join("streamed.mcap");
    let options = skinage::record::FileOptions {
        reproducible: true,
        pictures: skinage::record::Pictures::Preview,
    };
    let streamed =
        pipeline::run_products_into(&scene, &skinage::cache::Reuse::none(), &out, options).unwrap();
    let mut whole = pipeline::run(&scene).unwrap();
    whole.reproducible = true;
    whole.pictures = skinage::record::Pictures::Preview;
    assert!(whole.stage_named("render").is_some());
    assert!(std::fs::read(&out).unwrap() == encode_run(&whole).unwrap());
    assert_eq!(streamed.log.stages.len(), whole.stages.len());
    for (kept, written) in streamed.log.stages.iter().zip(&whole.stages) {
        assert_eq!(
            (kept.record.name(), kept.record.key, kept.record.output),
            (
                written.record.name(),
                written.record.key,
                written.record.output
            )
        );
        assert!(kept.canonical_output.is_empty() && kept.views.is_empty());
    }
    let run = skinage::record::read_run(&out).unwrap();
    assert_eq!(skinage::record::verify_run(&run), vec![]);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("streamed.mcap")]);
}

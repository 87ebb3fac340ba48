//! `[outputs]`: the runner works backward from what a scene asks for, runs only that, and the
//! results it keeps are the whole scene's, bit for bit.

mod common;

use common::pipelines;
use skinage::pipeline::{self, plan};
use skinage::record::{self, Decision, RunLog};
use skinage::scene::Scene;

/// `pipelines/aging.toml` made small (the unrefined face, small pictures), with two
/// expressions to simulate, and `extra` appended.
fn small_scene(extra: &str) -> Result<Scene, skinage::scene::SceneError> {
    let path = pipelines().join("aging.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("subdivision = 2", "subdivision = 0")
        .replace(
            "texture_resolution = 1024",
            "texture_resolution = 64\npanel_size = [48, 54]\n\
             portrait_mm_per_pixel = 5\ncloseup_mm_per_pixel = 2\ncloseups = [\"glabella\"]",
        )
        .replace(
            "[aging]",
            "[expressions]\nlibrary = \"expressions/library.toml\"\nrun = [\"frown\", \"smile\"]\n\n[aging]",
        );
    Scene::parse(&path, format!("{text}\n{extra}").into_bytes())
}

fn output_of(log: &RunLog, name: &str) -> Option<record::Sha256Digest> {
    log.stage_named(name).map(|s| s.record.output)
}

fn decision(log: &RunLog, name: &str) -> Option<Decision> {
    log.plan.iter().find(|e| e.name == name).map(|e| e.decision)
}

#[test]
fn outputs_run_only_what_they_need_and_keep_the_whole_scenes_results() {
    let whole = pipeline::run(&small_scene("").unwrap()).unwrap();
    // The same scene asked for the frown and the depth at 30; a repertoire entry done zero
    // times a day is added (it adds nothing, so it is not simulated).
    let trimmed_scene =
        small_scene("[outputs]\nexpressive_wrinkles = [\"frown\"]\npermanent_depth_at = [30]\n")
            .map(|mut scene| {
                let aging = scene.aging.as_mut().unwrap();
                let mut sad = aging.schedule.repertoire[0].clone();
                let library = skinage::expressions::load_library(
                    &aging.library_path,
                    &scene
                        .atlas
                        .as_ref()
                        .unwrap()
                        .muscles
                        .iter()
                        .map(|m| m.name.clone())
                        .collect::<Vec<_>>(),
                )
                .unwrap();
                sad.expression = library.into_iter().find(|e| e.name == "sad").unwrap();
                sad.per_day = 0.0;
                aging.schedule.repertoire.push(sad);
                scene
            })
            .unwrap();
    let trimmed = pipeline::run(&trimmed_scene).unwrap();

    for name in ["expressions.frown", "plasticity.age20", "plasticity.age30"] {
        assert!(
            output_of(&trimmed, name).is_some(),
            "{name} was not recorded"
        );
        assert_eq!(output_of(&trimmed, name), output_of(&whole, name), "{name}");
    }
    for name in ["expressions.smile", "plasticity.age50", "sagging", "render"] {
        assert_eq!(output_of(&trimmed, name), None, "{name} was recorded");
    }
    let life = trimmed.stage_named("plasticity").unwrap();
    assert_eq!(life.record.counts["bands"], 1);
    assert_eq!(life.record.counts["cycles_simulated"], 5);
    assert_eq!(
        whole.stage_named("plasticity").unwrap().record.counts["bands"],
        5
    );

    // The plan says what was skipped and why; it travels in the run file.
    let bytes = record::encode_run(&trimmed).unwrap();
    let run = record::decode_run(std::path::Path::new("trimmed.mcap"), &bytes).unwrap();
    assert_eq!(run.plan, trimmed.plan);
    assert_eq!(decision(&trimmed, "expressions.frown"), Some(Decision::Ran));
    assert_eq!(
        decision(&trimmed, "expressions.smile"),
        Some(Decision::Skipped)
    );
    assert_eq!(
        decision(&trimmed, "plasticity.band.20-30"),
        Some(Decision::Ran)
    );
    assert_eq!(
        decision(&trimmed, "plasticity.band.30-40"),
        Some(Decision::Skipped)
    );
    assert_eq!(
        decision(&trimmed, "plasticity.cycle.sad"),
        Some(Decision::Skipped)
    );
    assert_eq!(decision(&trimmed, "render"), Some(Decision::Skipped));
    // No render stage: no render topic either.
    assert!(run.messages.iter().all(|m| !m.topic.starts_with("/render")));
    assert!(whole.stage_named("render").is_some());
}

#[test]
fn a_render_of_one_age_draws_that_age_only() {
    let scene = small_scene("[outputs]\nrenders_at = [30]\n").unwrap();
    let products = pipeline::run_products(&scene).unwrap();
    let names: Vec<&str> = products
        .render
        .as_ref()
        .unwrap()
        .images
        .iter()
        .map(|i| i.name.as_str())
        .collect();
    assert!(!names.is_empty());
    assert!(
        names
            .iter()
            .all(|n| n.ends_with("age30") || *n == "contact_sheet"),
        "{names:?}"
    );
    let log = &products.log;
    assert_eq!(decision(log, "render.age30"), Some(Decision::Ran));
    assert_eq!(decision(log, "render.age70"), Some(Decision::Skipped));
    assert_eq!(decision(log, "expressions.frown"), Some(Decision::Skipped));
    assert!(log.stage_named("plasticity.age50").is_none());
}

#[test]
fn a_scene_without_outputs_plans_everything() {
    let scene = Scene::load(&pipelines().join("default.toml")).unwrap();
    let plan = plan::plan_run(&scene);
    assert_eq!(plan.scene, scene);
    assert!(plan.simulate_life);
    assert!(
        plan.entries.iter().all(|e| e.decision == Decision::Ran),
        "{:?}",
        plan.entries
    );
}

#[test]
fn the_shipped_selective_scenes_plan_what_they_say() {
    let brow = plan::plan_run(&Scene::load(&pipelines().join("brow-raise.toml")).unwrap());
    let ran: Vec<&str> = brow
        .entries
        .iter()
        .filter(|e| e.decision == Decision::Ran)
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(
        ran,
        ["face", "anatomy", "muscles", "expressions.raise_brows"]
    );
    assert!(!brow.simulate_life && brow.scene.sagging.is_none() && brow.scene.render.is_none());

    let forehead = plan::plan_run(&Scene::load(&pipelines().join("forehead-at-50.toml")).unwrap());
    let aging = forehead.scene.aging.as_ref().unwrap();
    assert_eq!(aging.schedule.target_ages_years, [40.0, 50.0]);
    assert!(forehead.simulate_life && forehead.scene.expressions.is_none());
    assert!(forehead.scene.sagging.is_none() && forehead.scene.render.is_none());
    let skipped: Vec<&str> = forehead
        .entries
        .iter()
        .filter(|e| e.decision == Decision::Skipped && e.name.starts_with("plasticity.band"))
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(
        skipped,
        [
            "plasticity.band.50-60",
            "plasticity.band.60-70",
            "plasticity.band.70-80"
        ]
    );
}

/// The shipped selective scenes are the default scene asked for less: every section the same
/// (the forehead's target ages aside, which add 50), so what they compute is the default run's.
#[test]
fn the_shipped_selective_scenes_are_the_default_scene_asked_for_less() {
    let default = Scene::load(&pipelines().join("default.toml")).unwrap();
    for name in ["brow-raise.toml", "forehead-at-50.toml"] {
        let mut scene = Scene::load(&pipelines().join(name)).unwrap();
        assert!(scene.outputs.is_some(), "{name}");
        scene.name = default.name.clone();
        scene.description = default.description.clone();
        scene.source_bytes = default.source_bytes.clone();
        scene.source_path = default.source_path.clone();
        scene.outputs = None;
        if name == "forehead-at-50.toml" {
            let ages = &mut scene.aging.as_mut().unwrap().schedule.target_ages_years;
            assert_eq!(*ages, [40.0, 50.0, 60.0, 80.0]);
            ages.retain(|&a| a != 50.0);
            // The sagging stage runs at the aging's ages.
            let sagging = &mut scene.sagging.as_mut().unwrap().target_ages_years;
            sagging.retain(|&a| a != 50.0);
        }
        for (section, same) in [
            ("face", scene.face == default.face),
            (
                "anatomy",
                scene.atlas == default.atlas && scene.materials == default.materials,
            ),
            ("expressions", scene.expressions == default.expressions),
            ("aging", scene.aging == default.aging),
            ("sagging", scene.sagging == default.sagging),
            ("render", scene.render == default.render),
        ] {
            assert!(same, "{name}: [{section}] differs from default.toml's");
        }
        assert!(
            scene == default,
            "{name} differs from default.toml beyond its outputs"
        );
    }
}

#[test]
fn an_output_the_scene_cannot_make_is_an_error_naming_it() {
    for (extra, key, value) in [
        (
            "expressive_wrinkles = [\"pucker\"]",
            "outputs.expressive_wrinkles",
            "\"pucker\"",
        ),
        (
            "expressive_wrinkles = [\"frown\", \"frown\"]",
            "outputs.expressive_wrinkles",
            "\"frown\"",
        ),
        (
            "permanent_depth_at = [40]",
            "outputs.permanent_depth_at",
            "40",
        ),
        ("renders_at = [90]", "outputs.renders_at", "90"),
        ("descent_at = [30]", "`sagging`", "[sagging]"),
        ("render_at = [30]", "render_at", "unknown field"),
    ] {
        let error = small_scene(&format!("[outputs]\n{extra}\n"))
            .err()
            .unwrap_or_else(|| panic!("{extra} was accepted"))
            .to_string();
        assert!(
            error.contains(key) && error.contains(value) && error.contains("aging.toml"),
            "{extra}: {error}"
        );
    }
}

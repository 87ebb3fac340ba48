//! `skinage study`: the grid, the errors against the reference, the files it writes.

mod common;

use common::{load_test_scene, pipelines, quick_scene, skinage, stderr};
use skinage::mesh::Refinement;
use skinage::skin::{Integrator, MassModel, StrainModel};
use skinage::study::{
    pareto_front, refinement_series, run_study, series_settings, study_grid, Axis, Measures,
};

/// The quick smile on the canonical face refined once, aged as the aging scene ages it.
fn quick_study_scene(folder: &std::path::Path) -> skinage::scene::Scene {
    let path = quick_scene(folder, "canonical.toml", &["quick_smile"], "");
    let aging = std::fs::read_to_string(pipelines().join("aging.toml")).unwrap();
    let aging_section = &aging[aging.find("[aging]").unwrap()..aging.find("[render]").unwrap()];
    let absolute = |key: &str, text: &str| {
        text.replace(
            &format!("{key} = \""),
            &format!("{key} = \"{}/", pipelines().display()),
        )
    };
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("subdivision = 0", "subdivision = 1")
        + "\n"
        + &absolute("trends", &absolute("library", aging_section));
    std::fs::write(&path, &text).unwrap();
    load_test_scene(&path).unwrap()
}

/// One CSV line's fields (quoted fields may hold commas).
fn csv_fields(line: &str) -> Vec<String> {
    let mut fields = vec![String::new()];
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => fields.push(String::new()),
            _ => fields.last_mut().unwrap().push(c),
        }
    }
    fields
}

#[test]
fn the_grid_starts_with_the_reference_and_varies_one_thing_at_a_time() {
    let scene = skinage::scene::Scene::load(&pipelines().join("canonical.toml")).unwrap();
    let settings = scene.expressions.unwrap().settings;
    let grid = study_grid(&settings, 2);
    let reference = &grid[0];
    assert_eq!(reference.axis, Axis::Reference);
    assert_eq!(reference.level, 2);
    assert_eq!(reference.settings.integrator, Integrator::Explicit);
    assert_eq!(reference.settings.min_step_s, 0.0);
    assert_eq!(reference.settings.mass_model, MassModel::Lumped);
    assert_eq!(grid.iter().filter(|s| s.is_default).count(), 1);
    for (i, a) in grid.iter().enumerate() {
        for b in &grid[i + 1..] {
            assert!(
                a.level != b.level || a.refinement != b.refinement || a.settings != b.settings,
                "{} twice",
                a.label()
            );
        }
    }
    // The refinement series: three levels of midpoint splits (one surface), the rest on the
    // scene's Loop face.
    let series: Vec<(u32, Refinement)> = grid
        .iter()
        .filter(|s| s.axis == Axis::Refinement)
        .map(|s| (s.level, s.refinement))
        .collect();
    assert_eq!(
        series,
        vec![
            (0, Refinement::Midpoint),
            (1, Refinement::Midpoint),
            (2, Refinement::Midpoint)
        ]
    );
    for s in grid.iter().filter(|s| s.axis != Axis::Refinement) {
        assert_eq!(
            (s.level, s.refinement),
            (2, Refinement::Loop),
            "{}",
            s.label()
        );
    }
    // A scene at level 0 still gets a series of three levels (an order needs three).
    let coarse_grid = study_grid(&settings, 0);
    assert_eq!(
        coarse_grid
            .iter()
            .filter(|s| s.axis == Axis::Refinement)
            .count(),
        3
    );
    assert!(grid
        .iter()
        .filter(|s| s.settings.integrator.needs_lumped_masses())
        .all(|s| s.settings.mass_model == MassModel::Lumped));
    assert!(grid.iter().any(|s| s.is_paper()));
    // The stabilised measure beside the paper's: one row, a sensitivity, nothing else changed.
    let stabilised: Vec<_> = grid
        .iter()
        .filter(|s| s.axis == Axis::Stabilisation)
        .collect();
    assert_eq!(stabilised.len(), 1);
    assert_eq!(
        stabilised[0].settings,
        skinage::skin::SimulationSettings {
            strain_model: StrainModel::Stabilised,
            ..settings
        }
    );
    assert_eq!(Axis::Stabilisation.measures(), Measures::Sensitivity);
}

#[test]
fn the_pareto_front_keeps_exactly_the_undominated_points() {
    // (time, error): 0 and 2 and 4 are undominated; 1 is beaten by 0, 3 by 2, 5 has no error.
    let points = [
        (1.0, 10.0),
        (2.0, 10.0),
        (3.0, 1.0),
        (4.0, 1.0),
        (10.0, 0.1),
        (0.5, f64::NAN),
    ];
    assert_eq!(pareto_front(&points), vec![0, 2, 4]);
}

#[test]
fn a_study_measures_errors_that_shrink_as_the_settings_refine() {
    let folder = tempfile::tempdir().unwrap();
    let scene = quick_study_scene(folder.path());
    let (mut measured, mut planned_steps) = (0, 0.0);
    let study = run_study(&scene, None, |event| match event {
        skinage::study::StudyEvent::Planned {
            reference_steps_at_least,
            ..
        } => planned_steps = reference_steps_at_least,
        skinage::study::StudyEvent::Measured(_) => measured += 1,
    })
    .unwrap();
    assert_eq!(measured, study.rows.len());
    // The plan's estimate is the rest-state limit: the run takes at least that many steps.
    assert!(planned_steps > 100.0 && study.rows[0].steps as f64 >= 0.99 * planned_steps);
    assert_eq!(study.expression, "quick_smile");
    let row = |axis: Axis, pick: &dyn Fn(&skinage::study::StudySetting) -> bool| {
        study
            .rows
            .iter()
            .find(|r| r.setting.axis == axis && pick(&r.setting))
            .unwrap_or_else(|| panic!("no {axis:?} row"))
    };
    let errors =
        |r: &skinage::study::StudyRow| r.errors.unwrap_or_else(|| panic!("{:?}", r.failure));
    let reference = &study.rows[0];
    assert_eq!(errors(reference).position_rms_m, 0.0);
    assert!(reference.steps > 0 && reference.peak_bulge_m > 1e-6);

    // Mass scaling: a higher floor adds more mass and moves the answer further.
    let floor = |us: f64| {
        errors(row(Axis::MassScaling, &|s| {
            (s.settings.min_step_s - us * 1e-6).abs() < 1e-12
        }))
    };
    assert!(floor(1000.0).position_rms_m > floor(100.0).position_rms_m);
    assert!(floor(1000.0).bulge_rms_m > floor(100.0).bulge_rms_m);

    // Backward Euler (assembled) damps the membrane's fast oscillations at steps far above
    // their periods (its error then saturates); a smaller step is still closer, and none is far
    // off. Quasi-static equilibrium drops the inertia: finite, and off by what the motion adds.
    let assembled = |step_ms: f64| {
        errors(row(
            Axis::Assembled,
            &|s| matches!(s.settings.integrator, Integrator::Assembled { step_s, .. } if (step_s - step_ms * 1e-3).abs() < 1e-12),
        ))
    };
    assert!(assembled(2.0).position_relative < 0.25);
    assert!(
        assembled(2.0).position_rms_m < assembled(20.0).position_rms_m,
        "assembled 2 ms: {:e} m, 20 ms: {:e} m",
        assembled(2.0).position_rms_m,
        assembled(20.0).position_rms_m
    );
    let quasi_static = errors(row(Axis::QuasiStatic, &|_| true));
    assert!(quasi_static.position_rms_m.is_finite() && quasi_static.position_relative < 1.0);

    // The coarse level is compared on its own vertices and triangles, and differs; the
    // refinement rows are measured against their series' limit, nearer at each level.
    let coarse = row(Axis::Refinement, &|s| s.level == 0);
    assert!(coarse.triangles * 4 == reference.triangles);
    let series_errors: Vec<f64> = (0..=2)
        .map(|level| errors(row(Axis::Refinement, &|s| s.level == level)).position_rms_m)
        .collect();
    assert!(
        series_errors[0] > series_errors[1] && series_errors[1] > series_errors[2],
        "{series_errors:?}"
    );
    assert_eq!(study.convergence.position.changes_m.len(), 2);

    // The depth follows the load: a·N times the bulge integral, with N from the repertoire.
    let depth = study.depth_factor.unwrap();
    assert_eq!(depth.per_day, 1.0, "quick_smile is not in the repertoire");
    assert!((depth.repetitions() - 365.25 * 50.0).abs() < 1e-9);
    assert!(reference.peak_depth_m.unwrap() > 0.0);
    for r in &study.rows {
        if let Some(e) = &r.errors {
            for v in [e.position_rms_m, e.bulge_rms_m, e.depth_rms_m.unwrap()] {
                assert!(v.is_finite() && v >= 0.0, "{}: {v}", r.setting.label());
            }
        }
    }
}

#[test]
fn the_study_command_writes_its_table_and_plot() {
    let folder = tempfile::tempdir().unwrap();
    let scene = quick_study_scene(folder.path());
    let out = folder.path().join("study");
    let result = skinage(&[
        "study",
        scene.source_path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--expression",
        "quick_smile",
    ]);
    assert!(result.status.success(), "{}", stderr(&result));
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let grid_size = study_grid(&scene.expressions.as_ref().unwrap().settings, 1).len();
    assert_eq!(csv.lines().count(), 1 + grid_size);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert!(header.contains(&"position_rms_m") && header.contains(&"peak_heap_bytes"));
    let heap_column = header.iter().position(|h| *h == "peak_heap_bytes").unwrap();
    // The binary counts its heap: every row has a peak, above the mesh's own size.
    let reference_heap: usize = csv_fields(csv.lines().nth(1).unwrap())[heap_column]
        .parse()
        .unwrap();
    assert!(reference_heap > 100_000, "{reference_heap} bytes");
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("Reference: **L1, explicit CFL, lumped**"));
    assert!(md.contains("| setting | axis |"));
    // Errors apart from sensitivities: a coarser step of the reference's model is an error, a
    // change of the model (the strain measure, the quasi-static balance) a sensitivity.
    assert!(md.contains("## Errors and sensitivities"), "{md}");
    assert!(
        md.contains("- mass scaling: discretisation error\n"),
        "{md}"
    );
    assert!(md.contains("- strain model: model sensitivity\n"), "{md}");
    assert!(md.contains("- quasi-static: model sensitivity\n"), "{md}");
    assert!(md.contains("- stabilisation: model sensitivity\n"), "{md}");
    // The free modes' share per row: the reference's principal triangles are counted.
    assert!(md.contains("## Free modes"), "{md}");
    let share_column = header.iter().position(|h| *h == "free_mode_share").unwrap();
    let reference_share: f64 = csv_fields(csv.lines().nth(1).unwrap())[share_column]
        .parse()
        .unwrap();
    assert!((0.0..=1.0).contains(&reference_share), "{reference_share}");
    let plot = image::open(out.join("pareto.png")).unwrap().to_rgb8();
    assert_eq!(plot.dimensions(), skinage::study::PLOT_SIZE);
    let colours: std::collections::BTreeSet<[u8; 3]> = plot.pixels().map(|p| p.0).collect();
    assert!(colours.len() > 50, "the plot is nearly blank");
}

#[test]
fn a_study_without_expressions_or_with_an_unknown_one_says_so() {
    let folder = tempfile::tempdir().unwrap();
    let no_expressions =
        common::write_scene(folder.path(), "bare", &common::canonical_obj(), "cm", 0);
    let out = folder.path().join("study");
    let result = skinage(&[
        "study",
        no_expressions.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(result.status.code(), Some(2));
    assert!(stderr(&result).contains("bare.toml") && stderr(&result).contains("[expressions]"));
    let scene = quick_scene(folder.path(), "canonical.toml", &["quick_smile"], "");
    let result = skinage(&[
        "study",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--expression",
        "yawn",
    ]);
    assert_eq!(result.status.code(), Some(2));
    assert!(
        stderr(&result).contains("yawn") && stderr(&result).contains("quick_smile"),
        "{}",
        stderr(&result)
    );
    assert!(
        !out.exists(),
        "nothing is written for a study that cannot run"
    );
}

/// Accuracy on demand: for three tolerances the setting the runner picks, simulated and
/// compared with the study's reference (explicit at the stability limit, lumped masses, the
/// same face), is within each; a tighter tolerance never picks a less accurate setting.
#[test]
fn the_chosen_setting_meets_each_tolerance_against_the_reference() {
    use skinage::skin::accuracy::{choose_settings, describe, position_rms_m};
    use skinage::skin::{ExpressionSetup, FaceTissue, SimulationSettings};
    let folder = tempfile::tempdir().unwrap();
    let path = quick_scene(folder.path(), "canonical.toml", &["quick_smile"], "");
    let scene = common::load_test_scene(&path).unwrap();
    let plan = scene.expressions.clone().unwrap();
    let mut until_muscles = scene.clone();
    until_muscles.expressions = None;
    until_muscles.aging = None;
    let products = skinage::pipeline::run_products(&until_muscles).unwrap();
    let anatomy = products.anatomy.as_ref().unwrap();
    let face = FaceTissue {
        mesh: &products.face,
        vertex_regions: &anatomy.vertex_regions,
        muscles: products.muscles.as_ref().unwrap(),
    };
    let expression = &plan.expressions[0];
    let setup = ExpressionSetup::new(face, expression, &plan.settings, &scene.materials);
    let simulate = |settings: &SimulationSettings| {
        let model = setup.model(&scene.materials, settings);
        setup.simulate(&model, expression, settings).unwrap()
    };
    let reference = simulate(&SimulationSettings {
        integrator: Integrator::Explicit,
        min_step_s: 0.0,
        mass_model: MassModel::Lumped,
        ..plan.settings
    });
    let rest: Vec<_> = products
        .face
        .vertex_positions_m
        .iter()
        .map(|p| p.coords)
        .collect();
    let mut errors = Vec::new();
    for tolerance_um in [20.0, 5.0, 1.0] {
        let choice = choose_settings(
            &setup,
            &scene.materials,
            expression,
            &plan.settings,
            tolerance_um * 1e-6,
        )
        .unwrap();
        let measured = position_rms_m(&simulate(&choice.chosen.settings), &reference, &rest);
        println!(
            "tolerance {tolerance_um} µm: {} (estimate {:.3} µm), measured {:.3} µm",
            describe(&choice.chosen.settings),
            choice.chosen.estimate_m.unwrap() * 1e6,
            measured * 1e6
        );
        assert!(
            measured <= tolerance_um * 1e-6,
            "tolerance {tolerance_um} µm: {} measured {:.3} µm",
            describe(&choice.chosen.settings),
            measured * 1e6
        );
        assert!(choice.chosen.estimate_m.unwrap() <= tolerance_um * 1e-6);
        errors.push(measured);
    }
    assert!(
        errors.windows(2).all(|w| w[1] <= w[0] * (1.0 + 1e-9)),
        "{errors:?}"
    );
}

#[test]
fn a_tolerance_of_zero_or_one_no_setting_meets_is_an_error_that_says_so() {
    let folder = tempfile::tempdir().unwrap();
    let zero = quick_scene(
        folder.path(),
        "canonical.toml",
        &["quick_smile"],
        "tolerance_um = 0",
    );
    let message = common::load_test_scene(&zero).unwrap_err().to_string();
    assert!(message.contains("tolerance_um"), "{message}");
    let tiny = quick_scene(
        folder.path(),
        "canonical.toml",
        &["quick_smile"],
        "tolerance_um = 1e-9\nmax_steps = 3000",
    );
    let result = skinage(&[
        "run",
        tiny.to_str().unwrap(),
        "--out",
        folder.path().join("out").to_str().unwrap(),
    ]);
    assert!(!result.status.success());
    let message = stderr(&result);
    assert!(
        message.contains("no setting meets the tolerance") && message.contains("best estimate"),
        "{message}"
    );
}

/// Mesh convergence on one surface: the quick smile on the canonical face at levels 0, 1 and 2
/// of midpoint splits converges with an observed order p = log₂(|u₀ − u₁|/|u₁ − u₂|) between 1
/// and 2 (linear triangles: 2 for a smooth problem, 1 where the regions and muscle attachments
/// follow the vertices; above 1.2 here). The same check fails on a wrong refinement: Loop subdivision, which
/// moves the surface at every level, gives an order outside that range on the same smile (this
/// test runs it to show so). Measured when written: midpoint 1.54 (position changes 190 and
/// 65 µm), Loop 0.89 (185 and 100 µm); the bounds [1.2, 2.2] sit between them with a margin of
/// about 0.3 each side, so a refinement that changes the answer as Loop's does fails.
#[test]
fn midpoint_refinement_converges_at_an_observed_order_and_loop_refinement_does_not() {
    let folder = tempfile::tempdir().unwrap();
    let scene = load_test_scene(&quick_scene(
        folder.path(),
        "canonical.toml",
        &["quick_smile"],
        "",
    ))
    .unwrap();
    let settings = series_settings(&scene.expressions.as_ref().unwrap().settings);
    let order_of = |refinement| {
        let c = refinement_series(&scene, None, refinement, 2, &settings).unwrap();
        println!(
            "{}: position changes {:?} µm, order {:?}; bulge changes {:?} µm, order {:?}",
            refinement.as_str(),
            c.position
                .changes_m
                .iter()
                .map(|c| c * 1e6)
                .collect::<Vec<_>>(),
            c.position.order,
            c.bulge
                .changes_m
                .iter()
                .map(|c| c * 1e6)
                .collect::<Vec<_>>(),
            c.bulge.order
        );
        c.position.order.unwrap()
    };
    let in_range = |p: f64| (1.2..=2.2).contains(&p);
    let midpoint = order_of(Refinement::Midpoint);
    assert!(in_range(midpoint), "midpoint splits: p = {midpoint:.3}");
    let loop_order = order_of(Refinement::Loop);
    assert!(
        !in_range(loop_order),
        "Loop subdivision: p = {loop_order:.3}"
    );
}

/// `--axes` names the axes as the table does (spaces as dashes); a study restricted to some
/// keeps the reference, the default and the refinement series; an unknown name is an error
/// that lists the known ones, before anything is simulated.
#[test]
fn axes_are_named_as_in_the_table_and_an_unknown_one_is_an_error() {
    for axis in Axis::ALL {
        assert_eq!(Axis::parse(&axis.as_str().replace(' ', "-")), Some(axis));
    }
    assert_eq!(Axis::parse("assembled"), None);
    let only = [Axis::Assembled, Axis::QuasiStatic];
    let kept: Vec<Axis> = Axis::ALL.into_iter().filter(|a| a.kept_by(&only)).collect();
    assert_eq!(
        kept,
        [
            Axis::Reference,
            Axis::Default,
            Axis::Assembled,
            Axis::QuasiStatic,
            Axis::Refinement
        ]
    );
    let dir = tempfile::tempdir().unwrap();
    let result = skinage(&[
        "study",
        pipelines().join("study.toml").to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
        "--axes",
        "assembled-step,nonsense",
    ]);
    assert!(!result.status.success());
    let message = stderr(&result);
    assert!(
        message.contains("unknown axis `nonsense`") && message.contains("quasi-static"),
        "{message}"
    );
}

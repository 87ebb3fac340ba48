//! The skin a tolerance chooses (`skin::region`): the restricted result's peak bulge against
//! the whole face's, and the strain a held boundary may put on simulated skin before its bulge
//! moves by more than a stated error (`held_strain_allowance`), against the bulge law itself and
//! a hand computation.

mod common;

use skinage::skin::region::{held_strain_allowance, ActiveRegion};
use skinage::skin::{self, bulge_height_m, FaceTissue, ModelOptions, SkinModel};

const BAND_M: f64 = 2e-3;
const ERROR_M: f64 = 6e-6;

/// Skin at rest may compress to the stretch where the bulge is the error: with a 1 % onset and a
/// 2 mm band, λ = √(0.99² − (2 · 6 µm / 2 mm)²), worked by hand.
#[test]
fn skin_at_rest_may_compress_to_the_stretch_that_bulges_by_the_error() {
    let by_hand = 1.0 - (0.99f64 * 0.99 - 0.006 * 0.006).sqrt();
    let allowance = held_strain_allowance(BAND_M, 1.0, ERROR_M);
    assert!((allowance - by_hand).abs() < 1e-12, "{allowance} {by_hand}");
    let bulge_m = bulge_height_m(BAND_M, 1.0 - allowance);
    assert!((bulge_m - ERROR_M).abs() < 1e-12, "{bulge_m}");
}

/// Near and past the onset the allowance is what moves the bulge by exactly the error, in
/// whichever direction comes first; it shrinks toward the onset, where the square root is steep.
#[test]
fn near_the_onset_the_allowance_moves_the_bulge_by_the_error_and_shrinks() {
    let mut last = f64::INFINITY;
    for stretch in [0.9999, 0.995, 0.991, 0.9901] {
        let allowance = held_strain_allowance(BAND_M, stretch, ERROR_M);
        let moved_m = bulge_height_m(BAND_M, stretch - allowance) - bulge_height_m(BAND_M, stretch);
        assert!((moved_m - ERROR_M).abs() < 1e-12, "{stretch}: {moved_m}");
        assert!(allowance < last, "{stretch}: {allowance} ≥ {last}");
        last = allowance;
    }
    // At the onset itself the square root is steepest: 0.99 − √(0.99² − 0.006²), by hand.
    let at_onset = held_strain_allowance(BAND_M, 0.99, ERROR_M);
    let by_hand = 0.99 - (0.99f64 * 0.99 - 0.006 * 0.006).sqrt();
    assert!((at_onset - by_hand).abs() < 1e-12, "{at_onset} {by_hand}");
    assert!(at_onset < last && at_onset < 2e-5, "{at_onset}");
    for stretch in [0.989, 0.98, 0.95] {
        let bulge_m = bulge_height_m(BAND_M, stretch);
        assert!(bulge_m > ERROR_M, "{stretch}");
        let allowance = held_strain_allowance(BAND_M, stretch, ERROR_M);
        let deeper = bulge_height_m(BAND_M, stretch - allowance) - bulge_m;
        let shallower = bulge_m - bulge_height_m(BAND_M, stretch + allowance);
        // One direction moves it by the error, the other by no more.
        let (larger, smaller) = (deeper.max(shallower), deeper.min(shallower));
        assert!(
            (larger - ERROR_M).abs() < 1e-12,
            "{stretch}: {deeper} {shallower}"
        );
        assert!(
            smaller <= ERROR_M + 1e-12,
            "{stretch}: {deeper} {shallower}"
        );
    }
}

/// A bulge no larger than the error may fall to nothing: tension cannot move it by more, so only
/// compression limits it.
#[test]
fn a_bulge_within_the_error_is_limited_by_compression_only() {
    let stretch = 0.98999;
    assert!(bulge_height_m(BAND_M, stretch) <= ERROR_M);
    let allowance = held_strain_allowance(BAND_M, stretch, ERROR_M);
    let moved_m = bulge_height_m(BAND_M, stretch - allowance) - bulge_height_m(BAND_M, stretch);
    assert!((moved_m - ERROR_M).abs() < 1e-12, "{moved_m}");
}

/// The canonical face's smile (the library's, 898 triangles) restricted to the region of a 1 %
/// tolerance keeps every triangle's peak bulge within 1 % of the whole face's peak bulge, and its
/// position within 1 % of the peak displacement; a 5 mm margin around the driven skin is off by
/// more than that in both. Without the guard on compressed skin the region of this tolerance
/// missed the bulge by 3.9 % (a bulge two rings inside it that neither the whole face nor the
/// pilot has, docs/selective.md).
#[test]
fn the_smiles_region_of_a_tolerance_keeps_its_peak_bulge_within_it_and_a_small_margin_does_not() {
    let mut scene = common::load_test_scene(&common::pipelines().join("canonical.toml")).unwrap();
    let plan = scene.expressions.take().unwrap();
    scene.aging = None;
    scene.sagging = None;
    scene.render = None;
    let products = skinage::pipeline::run_products(&scene).unwrap();
    let (mesh, muscles) = (&products.face, products.muscles.as_ref().unwrap());
    let vertex_regions = &products.anatomy.as_ref().unwrap().vertex_regions;
    let smile = plan.expressions.iter().find(|e| e.name == "smile").unwrap();
    let settings = plan.settings;
    let peaks = smile.peak_contractions(&muscles.muscles);
    let simulate = |active: Option<&[bool]>| {
        let options = ModelOptions {
            strain_model: settings.strain_model,
            mass_model: settings.mass_model,
            min_step_s: settings.min_step_s,
        };
        let model = SkinModel::new(
            mesh,
            vertex_regions,
            muscles,
            &scene.materials,
            options,
            active,
        );
        let run =
            skin::simulate_expression(&model, smile, &peaks, mesh.triangle_count(), &settings)
                .unwrap();
        (run, model.triangle_rest.len())
    };
    let (whole, whole_triangles) = simulate(None);
    let rest = &whole.frames[0].positions_m;
    let peak_m = whole.peak_displacement_m(rest);
    let whole_bulge = whole.peak_bulge_m();
    let peak_bulge_m = whole_bulge.iter().copied().fold(0.0, f64::max);
    let errors = |run: &skin::ExpressionOutput| {
        let position_m = run
            .frames
            .iter()
            .zip(&whole.frames)
            .flat_map(|(a, b)| a.positions_m.iter().zip(&b.positions_m))
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        let bulge_m = run
            .peak_bulge_m()
            .iter()
            .zip(&whole_bulge)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        (position_m, bulge_m)
    };
    let tolerance = 0.01;
    let face = FaceTissue {
        mesh,
        vertex_regions,
        muscles,
    };
    let region = ActiveRegion::from_pilot(
        face,
        &scene.materials,
        settings.strain_model,
        &peaks,
        tolerance,
    );
    assert!(region.pilot_failure.is_none(), "{region:?}");
    let (chosen, chosen_triangles) = simulate(Some(&region.active_vertices));
    let (position_m, bulge_m) = errors(&chosen);
    let small = skin::active_vertices(&mesh.vertex_positions_m, &muscles.ties, &peaks, 0.005);
    let (too_small, small_triangles) = simulate(Some(&small));
    let (small_position_m, small_bulge_m) = errors(&too_small);
    let report = format!(
        "peak {:.0} µm, peak bulge {:.0} µm; region {chosen_triangles} of {whole_triangles} triangles: position {:.1} µm, bulge {:.1} µm; 5 mm margin, {small_triangles} triangles: position {:.1} µm, bulge {:.1} µm",
        peak_m * 1e6,
        peak_bulge_m * 1e6,
        position_m * 1e6,
        bulge_m * 1e6,
        small_position_m * 1e6,
        small_bulge_m * 1e6
    );
    println!("{report}");
    // Something is held and the smile bulges, or the test shows nothing.
    assert!(chosen_triangles < whole_triangles, "{report}");
    assert!(peak_bulge_m > 1e-4, "{report}");
    assert!(position_m <= tolerance * peak_m, "{report}");
    assert!(bulge_m <= tolerance * peak_bulge_m, "{report}");
    assert!(small_position_m > tolerance * peak_m, "{report}");
    assert!(small_bulge_m > tolerance * peak_bulge_m, "{report}");
}

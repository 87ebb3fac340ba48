#![allow(dead_code)]
//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn pipelines() -> PathBuf {
    repo().join("pipelines")
}

pub fn canonical_obj() -> PathBuf {
    pipelines().join("faces/mediapipe/canonical_face_model.obj")
}

/// Runs the real binary.
pub fn skinage(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skinage"))
        .args(args)
        // The tests' scenes in temporary folders name the shipped inputs.
        .env("SKINAGE_ALLOW_PATH", pipelines())
        .output()
        .expect("the skinage binary runs")
}

/// Runs the real binary with `env` set (and SKINAGE_REPRODUCIBLE only where `env` sets it).
pub fn skinage_with_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skinage"))
        .args(args)
        .env("SKINAGE_ALLOW_PATH", pipelines())
        .env_remove("SKINAGE_REPRODUCIBLE")
        .envs(env.iter().copied())
        .output()
        .expect("the skinage binary runs")
}

pub fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

pub fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Writes a scene for `mesh` (absolute path) into `folder` and returns its path.
pub fn write_scene(
    folder: &Path,
    name: &str,
    mesh: &Path,
    unit: &str,
    subdivision: u32,
) -> PathBuf {
    let scene = folder.join(format!("{name}.toml"));
    std::fs::write(
        &scene,
        format!(
            "[scene]\nname = \"{name}\"\n\n[face]\nmesh = {:?}\nunit = \"{unit}\"\nsubdivision = {subdivision}\n",
            mesh.display().to_string()
        ),
    )
    .unwrap();
    scene
}

/// A flat square grid of `n`×`n` cells in the z = 0 plane, UV = position / size (affine).
pub fn grid_obj(n: usize, size: f64) -> String {
    let mut text = String::new();
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (size * i as f64 / n as f64, size * j as f64 / n as f64);
            text += &format!("v {x} {y} 0\nvt {} {}\n", x / size, y / size);
        }
    }
    let id = |i: usize, j: usize| j * (n + 1) + i + 1;
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            text += &format!("f {a}/{a} {b}/{b} {c}/{c}\nf {a}/{a} {c}/{c} {d}/{d}\n");
        }
    }
    text
}

/// The canonical face deformed by a smooth non-rigid map (widths, lengths, a bulge and a shear,
/// all smooth functions of position), written as OBJ text with the original UVs and faces.
pub fn deformed_canonical_obj(strength: f64, phase: f64) -> String {
    let text = std::fs::read_to_string(canonical_obj()).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("v ") {
            let v: Vec<f64> = rest
                .split_whitespace()
                .map(|t| t.parse().unwrap())
                .collect();
            let (x, y, z) = (v[0], v[1], v[2]);
            let x2 = x * (1.0 + 0.18 * strength * (0.2 * y + phase).cos());
            let y2 = y * (1.0 + 0.12 * strength) + 0.4 * strength * (0.3 * x + phase).sin();
            let z2 = z + 0.8 * strength * (-(x * x + (y + 2.0) * (y + 2.0)) / 30.0).exp();
            out += &format!("v {x2} {y2} {z2}\n");
        } else {
            out += line;
            out.push('\n');
        }
    }
    out
}

/// A short expression library (60 ms timelines) for tests that need the expressions stage to
/// run on fine meshes in a second or two.
pub const QUICK_EXPRESSIONS: &str = r#"
[[expression]]
name = "quick_brows"
onset_s = 0.02
hold_s = 0.02
release_s = 0.02
contractions = { frontalis = 0.2 }

[[expression]]
name = "quick_smile"
onset_s = 0.02
hold_s = 0.02
release_s = 0.02
contractions = { zygomaticus_major = 0.14, orbicularis_oculi = 0.08 }
"#;

/// A copy of shipped scene `base` (paths made absolute) whose expressions are `run` from
/// [`QUICK_EXPRESSIONS`], written into `folder`.
pub fn quick_scene(folder: &Path, base: &str, run: &[&str], extra: &str) -> PathBuf {
    let library = folder.join("quick_expressions.toml");
    std::fs::write(&library, QUICK_EXPRESSIONS).unwrap();
    let text = std::fs::read_to_string(pipelines().join(base)).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("[expressions]") {
            break;
        }
        let absolute = |key: &str, line: &str| -> Option<String> {
            let rest = line
                .strip_prefix(key)?
                .trim_start()
                .strip_prefix('=')?
                .trim();
            let relative = rest.trim_matches('"');
            Some(format!(
                "{key} = {:?}",
                pipelines().join(relative).display().to_string()
            ))
        };
        let rewritten = ["mesh", "texture", "landmarks", "atlas"]
            .iter()
            .find_map(|key| absolute(key, line))
            .unwrap_or_else(|| line.to_owned());
        out += &rewritten;
        out.push('\n');
    }
    let names: Vec<String> = run.iter().map(|n| format!("{n:?}")).collect();
    out += &format!(
        "\n[expressions]\nlibrary = {:?}\nrun = [{}]\nframe_rate_hz = 50\nsettle_s = 0.0\n{extra}\n",
        library.display().to_string(),
        names.join(", ")
    );
    let path = folder.join(format!("quick-{}", base));
    std::fs::write(&path, out).unwrap();
    path
}

/// A shipped scene without its expressions and aging (for tests of the stages before them).
pub fn scene_until_muscles(name: &str) -> skinage::scene::Scene {
    let mut scene = load_test_scene(&pipelines().join(name)).unwrap();
    scene.expressions = None;
    scene.aging = None;
    scene
}

/// The canonical face's vertices as its file gives them (centimetres), vertex i the i-th `v`.
pub fn canonical_vertices() -> Vec<nalgebra::Vector3<f64>> {
    std::fs::read_to_string(canonical_obj())
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("v "))
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .skip(1)
                .map(|t| t.parse().unwrap())
                .collect();
            nalgebra::Vector3::new(v[0], v[1], v[2])
        })
        .collect()
}

/// Root-mean-square distance between two equally long point lists.
pub fn rms_distance(a: &[nalgebra::Vector3<f64>], b: &[nalgebra::Vector3<f64>]) -> f64 {
    (a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).norm_squared())
        .sum::<f64>()
        / a.len() as f64)
        .sqrt()
}

/// Expression `name` as recorded in the run file `run`.
pub fn recorded_expression(run: &Path, name: &str) -> skinage::skin::ExpressionOutput {
    let run = skinage::record::read_run(run).unwrap();
    let record = run.stage_named(&format!("expressions.{name}")).unwrap();
    let message = run.messages_on(&record.canonical_topic()).next().unwrap();
    skinage::skin::ExpressionOutput::from_canonical(&message.data).unwrap()
}

/// `pipelines/aging.toml` made small for tests: the unrefined face, `resolution`² layers and
/// `panel` pictures.
pub fn small_aging_scene(resolution: usize, panel: [usize; 2]) -> skinage::scene::Scene {
    let path = pipelines().join("aging.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("subdivision = 2", "subdivision = 0")
        .replace(
            "texture_resolution = 1024",
            &format!(
                "texture_resolution = {resolution}\npanel_size = [{}, {}]\n\
                 portrait_mm_per_pixel = 2.5\ncloseup_mm_per_pixel = 1.0",
                panel[0], panel[1]
            ),
        );
    skinage::scene::Scene::parse(&path, text.into_bytes()).unwrap()
}

/// A scene file loaded as the binary loads it for the tests: it may name the shipped inputs
/// (the tests' scenes in temporary folders do).
pub fn load_test_scene(path: &Path) -> Result<skinage::scene::Scene, skinage::scene::SceneError> {
    skinage::scene::Scene::load_with(
        path,
        &skinage::scene::SceneAccess {
            allowed_folders: vec![pipelines()],
            face_replaced: false,
        },
    )
}

/// A flat square in z = 0 from (`from_m`, `from_m`) to (`to_m`, `to_m`) metres, two triangles,
/// its UVs running 0 to 1 over it.
pub fn flat_square_mesh(from_m: f64, to_m: f64) -> skinage::mesh::FaceMesh {
    let (a, b) = (from_m, to_m);
    let obj = format!(
        "v {a} {a} 0\nv {b} {a} 0\nv {b} {b} 0\nv {a} {b} 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n"
    );
    let options = skinage::mesh::LoadOptions {
        unit: skinage::mesh::LengthUnit::M,
        scale: 1.0,
    };
    skinage::mesh::parse_obj(Path::new("square.obj"), &obj, options)
        .expect("a flat square parses")
        .0
}

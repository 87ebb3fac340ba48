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

//! The PNGs a run writes beside its run file, named `<stem>-<what>.png` after the run file's stem,
//! and the texture they are drawn over. Pictures are views for people: they are not hashed and
//! the run file holds everything they are drawn from.

use crate::pipeline;
use crate::render;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// For each expression, its peak frame (largest total bulge): the bulge heights (0–0.5 mm) and
/// the strain across the wrinkle lines (−0.2 to +0.2) on the deformed face, as PNGs beside the run.
pub fn write_expression_pictures(
    products: &pipeline::RunProducts,
    texture_path: Option<&Path>,
    out: &Path,
) -> Result<Vec<PathBuf>> {
    let Some(muscles) = &products.muscles else {
        return Ok(Vec::new());
    };
    if products.expressions.is_empty() {
        return Ok(Vec::new());
    }
    let texture = load_texture(texture_path)?;
    let (folder, stem) = beside(out);
    let mut written = Vec::new();
    for expression in &products.expressions {
        let Some(peak) = expression.frames.iter().max_by(|a, b| {
            a.bulge_m
                .iter()
                .sum::<f64>()
                .total_cmp(&b.bulge_m.iter().sum::<f64>())
        }) else {
            continue;
        };
        let positions: Vec<nalgebra::Point3<f64>> = peak
            .positions_m
            .iter()
            .map(|p| nalgebra::Point3::from(*p))
            .collect();
        let strain_vertex = vertex_field_at_rest(&products.face, &peak.strain_across);
        for (what, values, range, style) in [
            (
                "bulge",
                &peak.bulge_vertex_m,
                (0.0, 0.5e-3),
                render::FieldStyle::OverSkin,
            ),
            (
                "strain",
                &strain_vertex,
                (-0.2, 0.2),
                render::FieldStyle::Everywhere,
            ),
        ] {
            let image = render::render_scalar_field(
                &products.face,
                texture.as_ref(),
                &positions,
                values,
                range,
                style,
                muscles,
                &render::FRONT_AND_THREE_QUARTER,
                480,
                540,
            );
            let path = folder.join(format!("{stem}-{}-{what}.png", expression.name));
            render::write_png(&path, &image)
                .with_context(|| format!("cannot write {}", path.display()))?;
            written.push(path);
        }
    }
    Ok(written)
}

/// A per-triangle quantity as a continuous per-vertex field on the face at rest.
fn vertex_field_at_rest(face: &crate::mesh::FaceMesh, per_triangle: &[f64]) -> Vec<f64> {
    let rest: Vec<nalgebra::Vector3<f64>> =
        face.vertex_positions_m.iter().map(|p| p.coords).collect();
    crate::geometry::fields::vertex_field(&rest, &face.triangle_indices(), per_triangle)
}

/// For each target age, the permanent wrinkle depth (0–1 mm over the skin) on the face at
/// rest, as `<stem>-depth-<age>.png` beside the run.
pub fn write_depth_pictures(
    products: &pipeline::RunProducts,
    texture_path: Option<&Path>,
    out: &Path,
) -> Result<Vec<PathBuf>> {
    let (Some(muscles), Some(plasticity)) = (&products.muscles, &products.plasticity) else {
        return Ok(Vec::new());
    };
    let texture = load_texture(texture_path)?;
    let (folder, stem) = beside(out);
    let mut written = Vec::new();
    for age in &plasticity.ages {
        let image = render::render_scalar_field(
            &products.face,
            texture.as_ref(),
            &products.face.vertex_positions_m,
            &age.depth_vertex_m,
            (0.0, pipeline::DEPTH_COLOUR_FULL_M),
            render::FieldStyle::OverSkin,
            muscles,
            &render::FRONT_AND_THREE_QUARTER,
            480,
            540,
        );
        let path = folder.join(format!("{stem}-depth-{}.png", age.age_years));
        render::write_png(&path, &image)
            .with_context(|| format!("cannot write {}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

/// Every picture of the render stage as its exact PNG beside the run
/// (`<stem>-contact-sheet.png`, `<stem>-face-<age>.png`, `<stem>-closeup-<view>-<age>.png`,
/// `<stem>-texture-<age>.png`, `<stem>-height-<age>.png`, `<stem>-strip-<expression>.png`):
/// the pixels the render output's digests name (see [`pipeline::write_exact_pictures`]).
pub fn write_render_pictures(products: &pipeline::RunProducts, out: &Path) -> Result<Vec<PathBuf>> {
    let Some(render) = &products.render else {
        return Ok(Vec::new());
    };
    Ok(pipeline::write_exact_pictures(render, out)?)
}

/// The texture at `path`, decoded; none when the scene has none.
pub fn load_texture(path: Option<&Path>) -> Result<Option<render::Texture>> {
    path.map(|path| {
        render::Texture::load(path)
            .with_context(|| format!("{}: cannot decode the texture", path.display()))
    })
    .transpose()
}

/// The folder of `out` and its file stem: where pictures of a run go, and their prefix.
pub fn beside(out: &Path) -> (&Path, String) {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    (out.parent().unwrap_or(Path::new(".")), stem)
}

//! Stage `render`: per age, the texture layers and the face rendered with them (portraits and
//! close-ups, see [`crate::render::views`]); per expression drawn, a strip of its recorded
//! frames with the frame's bulge as wrinkle bump on the deformed face
//! ([`crate::render::strips`]); a contact sheet with a row per age and the expressions' peak
//! frames beside the rows.
//!
//! Output (`skinage.render.v1`): per image its name, size, pixel format and the SHA-256 of its
//! decoded pixels (RGB8, or 16-bit grey little-endian for the height layer: depth in units of
//! 0.1 µm), in a fixed order: per age `face`, `closeup.*`, `texture`, `height`; then
//! `strip.<expression>` per strip; then `contact_sheet`. The pixels travel as files beside the
//! run (exact PNGs, [`write_exact_pictures`]) and on `/render/<name>` topics
//! (`foxglove.CompressedImage`: PNG, or a JPEG preview where the run file is written with
//! [`crate::record::Pictures::Preview`]; the output hashes the exact pixels either way), but for
//! the contact sheet, which travels as its layout ([`crate::record::SheetLayout`]: cut from
//! the pictures the run carries, composed again by `report` and `inspect --verify`); each drawn
//! frame also travels alone on `/render/frames/<expression>` at its time on the run's timeline
//! (its pixels are the strip's, so the strip's digest covers them), and so does the peak frame
//! where the strip leaves it out (the sheet's digest covers it). View `/render/mesh/age<N>`:
//! the face in 3D coloured per vertex by the age's albedo. The drawn expressions' output digests
//! are part of the stage's parameters (a stage input names a stage without its instance).

use super::{file_input, stage_input, PipelineError, StageResult};
use crate::mesh::FaceMesh;
use crate::muscles::MusclesOutput;
use crate::picture::{self as sheet, SideColumn};
use crate::plasticity::PlasticityOutput;
use crate::plasticity::WrinkleLine;
use crate::record::{
    foxglove, CanonicalEncode, CanonicalWriter, InputRole, RunLog, Sha256Digest, StageId,
    ViewMessage,
};
use crate::render::furrows::FurrowField;
use crate::render::layers::{self, Layer};
use crate::render::pigment::{FaceRegion, SkinMap};
use crate::render::shade::{self, FaceLook, Lighting};
use crate::render::skin_relief::MicroRelief;
use crate::render::views::{self, Closeup, Framing};
use crate::render::{self, Texture};
use crate::sagging::SaggingOutput;
use crate::scene::{FrameChoice, RenderPlan, Scene, StripPlan, StripView};
use crate::skin::{ExpressionOutput, FaceTissue, MaterialTable};
use image::{Rgb, RgbImage};
use nalgebra::Point3;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// One picture of the stage, decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum Pixels {
    Rgb8(RgbImage),
    /// Row-major 16-bit grey.
    Grey16 {
        width: u32,
        height: u32,
        values: Vec<u16>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct NamedImage {
    /// `face.age70`, `closeup.glabella.age70`, `texture.age70`, `height.age70`,
    /// `contact_sheet`.
    pub name: String,
    pub pixels: Pixels,
}

impl NamedImage {
    fn size(&self) -> (u32, u32) {
        match &self.pixels {
            Pixels::Rgb8(i) => (i.width(), i.height()),
            Pixels::Grey16 { width, height, .. } => (*width, *height),
        }
    }

    fn pixel_digest(&self) -> Sha256Digest {
        match &self.pixels {
            Pixels::Rgb8(i) => Sha256Digest::of(i.as_raw()),
            Pixels::Grey16 { values, .. } => {
                let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
                Sha256Digest::of(&bytes)
            }
        }
    }

    /// The picture as PNG bytes.
    pub fn png(&self) -> Vec<u8> {
        match &self.pixels {
            Pixels::Rgb8(i) => render::encode_png(
                i.as_raw(),
                i.width(),
                i.height(),
                image::ExtendedColorType::Rgb8,
            ),
            Pixels::Grey16 {
                width,
                height,
                values,
            } => render::encode_png(
                bytemuck::cast_slice(values),
                *width,
                *height,
                image::ExtendedColorType::L16,
            ),
        }
    }
}

/// The render stage's output.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOutput {
    pub images: Vec<NamedImage>,
}

impl CanonicalEncode for RenderOutput {
    fn canonical_bytes(&self) -> Vec<u8> {
        let mut w = CanonicalWriter::new("skinage.render.v1");
        w.len(self.images.len());
        for image in &self.images {
            let (width, height) = image.size();
            w.str(&image.name).u32(width).u32(height);
            w.str(match image.pixels {
                Pixels::Rgb8(_) => "rgb8",
                Pixels::Grey16 { .. } => "grey16le",
            });
            w.digest(&image.pixel_digest());
        }
        w.finish()
    }
}

pub fn render_parameters_bytes(plan: &RenderPlan) -> Vec<u8> {
    let mut w = CanonicalWriter::new("skinage.render_parameters.v3");
    w.u64(plan.texture_resolution as u64)
        .u64(plan.panel_width as u64)
        .u64(plan.panel_height as u64)
        .f64(plan.colour.furrow_darkening)
        .u8(plan.colour.age_tone as u8)
        .u8(plan.colour.age_spots as u8)
        .f64(plan.portrait_pixel_m)
        .f64(plan.closeup_pixel_m);
    w.len(plan.view_yaws_deg.len());
    for yaw in &plan.view_yaws_deg {
        w.f64(*yaw);
    }
    w.len(plan.closeups.len());
    for closeup in &plan.closeups {
        w.str(closeup.as_str());
    }
    match &plan.strips {
        None => {
            w.u8(0);
        }
        Some(strips) => {
            w.u8(1).len(strips.names.len());
            for name in &strips.names {
                w.str(name);
            }
            match &strips.frames {
                FrameChoice::Evenly(n) => {
                    w.u8(0).u64(*n as u64);
                }
                FrameChoice::Indices(indices) => {
                    w.u8(1).len(indices.len());
                    for &i in indices {
                        w.u64(i as u64);
                    }
                }
            }
            match strips.view {
                StripView::Portrait { yaw_deg } => {
                    w.str("portrait").f64(yaw_deg);
                }
                StripView::Closeup(c) => {
                    w.str(c.as_str());
                }
            }
            w.f64(strips.pixel_m);
        }
    }
    // Only where the outputs draw fewer ages: the keys of whole renders stay as they were.
    if let Some(ages) = &plan.only_ages_years {
        w.len(ages.len());
        for age in ages {
            w.f64(*age);
        }
    }
    w.finish()
}

/// Height layer texels quantized to 0.1 µm of depth for the 16-bit picture.
const HEIGHT_UNIT_M: f64 = 1e-7;

/// The earlier stages' products the render draws from (each absent where its stage did not run).
#[derive(Clone, Copy)]
pub(super) struct RenderSources<'a> {
    pub features: &'a [crate::anatomy::FeaturePair],
    pub life: Option<&'a PlasticityOutput>,
    pub sagging: Option<&'a SaggingOutput>,
    pub expressions: &'a [ExpressionOutput],
}

/// Records stage `render` when the scene asks for pictures and a life was simulated; the
/// face's texture is decoded here, the one place it is needed.
pub(super) fn record_render(
    log: &mut RunLog,
    reuse: &crate::cache::Reuse,
    scene: &Scene,
    face: FaceTissue<'_>,
    drawn_from: RenderSources<'_>,
) -> Result<Option<RenderOutput>, PipelineError> {
    let RenderSources {
        features,
        life,
        sagging,
        expressions,
    } = drawn_from;
    let (Some(plan), Some(life)) = (&scene.render, life) else {
        return Ok(None);
    };
    let texture = scene_texture(scene)?;
    let mut inputs = vec![
        stage_input(log, StageId::Face),
        stage_input(log, StageId::Anatomy),
        stage_input(log, StageId::Muscles),
        stage_input(log, StageId::Plasticity),
    ];
    if sagging.is_some() {
        inputs.push(stage_input(log, StageId::Sagging));
    }
    if scene.face.texture_path.is_some() {
        inputs.push(file_input(log, InputRole::FaceTexture));
    }
    let mut parameters = render_parameters_bytes(plan);
    let mut materials = CanonicalWriter::new("skinage.materials.v1");
    scene.materials.encode_into(&mut materials);
    parameters.extend(materials.finish());
    // The expressions drawn are per-expression stages, which a stage input cannot name: their
    // output digests join the parameters, so the key follows them.
    let mut drawn = CanonicalWriter::new("skinage.render_drawn_expressions.v1");
    let names = plan.strips.as_ref().map_or(&[][..], |s| &s.names[..]);
    drawn.len(names.len());
    for name in names {
        let record = log.stage_named(&format!("expressions.{name}"));
        drawn.str(name).digest(
            &record
                .map(|s| s.record.output)
                .unwrap_or(Sha256Digest([0; 32])),
        );
    }
    parameters.extend(drawn.finish());
    let output = super::reuse::reuse_or_run(
        log,
        reuse,
        StageId::Render,
        None,
        parameters,
        inputs,
        super::reuse::render_output,
        || {
            run_render_stage(
                &RenderInputs {
                    mesh: face.mesh,
                    muscles: face.muscles,
                    vertex_regions: face.vertex_regions,
                    materials: &scene.materials,
                    features,
                    texture: texture.as_ref(),
                    life,
                    sagging,
                    expressions,
                },
                plan,
            )
        },
    )
    .unwrap_or_else(|never| match never {});
    // Each expression's drawn frames at its place on the run's timeline.
    let offsets = super::expressions::timeline_offsets_ns(expressions);
    if let Some(stage) = log.stages.last_mut() {
        for view in &mut stage.views {
            let offset = expressions
                .iter()
                .zip(&offsets)
                .find(|(e, _)| view.topic == format!("/render/frames/{}", e.name));
            if let Some((_, &offset_ns)) = offset {
                view.set_timeline_offset(offset_ns);
            }
        }
    }
    Ok(Some(output))
}

/// The render stage's output for a run's products (what [`super::run_products`] returns for a
/// scene), computed again without recording: for benchmarks and checks. `None` when the scene
/// asks for no pictures or the products hold no life.
pub fn render_products(
    scene: &Scene,
    products: &super::RunProducts,
) -> Result<Option<RenderOutput>, PipelineError> {
    let (Some(plan), Some(life), Some(anatomy), Some(muscles)) = (
        &scene.render,
        &products.plasticity,
        &products.anatomy,
        &products.muscles,
    ) else {
        return Ok(None);
    };
    let texture = scene_texture(scene)?;
    let inputs = RenderInputs {
        mesh: &products.face,
        muscles,
        vertex_regions: &anatomy.vertex_regions,
        materials: &scene.materials,
        features: &anatomy.features,
        texture: texture.as_ref(),
        life,
        sagging: products.sagging.as_ref(),
        expressions: &products.expressions,
    };
    let result = run_render_stage(&inputs, plan).unwrap_or_else(|never| match never {});
    Ok(Some(result.output))
}

/// The scene's face texture, decoded (here, the one place it is needed); none without one.
fn scene_texture(scene: &Scene) -> Result<Option<Texture>, PipelineError> {
    scene
        .face
        .texture_path
        .as_deref()
        .map(|path| {
            Texture::load(path).map_err(|source| PipelineError::Texture {
                path: path.to_owned(),
                source,
            })
        })
        .transpose()
}

/// What the render stage reads besides the plan.
struct RenderInputs<'a> {
    mesh: &'a FaceMesh,
    muscles: &'a MusclesOutput,
    vertex_regions: &'a [crate::anatomy::Region],
    materials: &'a MaterialTable,
    features: &'a [crate::anatomy::FeaturePair],
    texture: Option<&'a Texture>,
    life: &'a PlasticityOutput,
    sagging: Option<&'a SaggingOutput>,
    /// The expressions stage's outputs, in the scene's order.
    expressions: &'a [ExpressionOutput],
}

/// What every picture of the stage shares: the face, its base colour and metric, the lighting.
struct Painter<'a> {
    mesh: &'a FaceMesh,
    muscles: &'a MusclesOutput,
    base: Layer<[f32; 3]>,
    skin: SkinMap,
    lateral: Option<nalgebra::Vector3<f64>>,
    plan: &'a RenderPlan,
    lighting: Lighting,
}

/// One look's layers in UV: the wrinkle height (the picture of it), the furrows the shading
/// evaluates, the albedo.
struct LookLayers {
    height: Layer<f32>,
    furrows: FurrowField,
    albedo: Layer<[f32; 3]>,
}

impl Painter<'_> {
    /// The layers of the face at `age_years` with `lines` (the simulated wrinkles' height; the
    /// micro-relief is added to it per sample in the shading, where its scale can follow the
    /// sampling).
    fn layers(&self, lines: &[&WrinkleLine], age_years: f64) -> LookLayers {
        let height = render::wrinkles::height_from_lines(
            self.mesh,
            lines.iter().copied(),
            self.plan.texture_resolution,
        );
        let furrows = FurrowField::new(
            self.mesh,
            lines.iter().copied(),
            furrow_cells(self.plan.texture_resolution),
        );
        let albedo = layers::compose_albedo(
            &self.base,
            &height,
            &self.plan.colour,
            age_years,
            &self.skin,
        );
        LookLayers {
            height,
            furrows,
            albedo,
        }
    }

    /// The face at `positions_m` with `layers` at `age_years`, through each framing.
    fn pictures(
        &self,
        layers: &LookLayers,
        positions_m: &[Point3<f64>],
        age_years: f64,
        framings: &[Framing],
    ) -> Vec<RgbImage> {
        let look = FaceLook {
            mesh: self.mesh,
            positions_m,
            rest_positions_m: &self.mesh.vertex_positions_m,
            albedo: &layers.albedo,
            furrows: &layers.furrows,
            relief: MicroRelief::at_age(age_years),
            fibre_directions: &self.muscles.vertex_directions,
            lateral: self.lateral,
        };
        shade::render_views(&look, framings, &self.lighting)
    }
}

fn run_render_stage(
    inputs: &RenderInputs<'_>,
    plan: &RenderPlan,
) -> Result<StageResult<RenderOutput>, std::convert::Infallible> {
    let RenderInputs {
        mesh,
        muscles,
        features,
        texture,
        life,
        sagging,
        ..
    } = *inputs;
    let bounds = render::framing_bounds(mesh, muscles);
    let feature_points = views::feature_points(mesh, features);
    let region = FaceRegion::from_features(&feature_points);
    let skin = SkinMap::new(mesh, region.as_ref(), plan.texture_resolution);
    let painter = Painter {
        mesh,
        muscles,
        base: layers::base_colour(texture, plan.texture_resolution),
        skin,
        lateral: region.map(|r| r.lateral()),
        plan,
        lighting: Lighting::default(),
    };
    let portraits: Vec<Framing> = plan
        .view_yaws_deg
        .iter()
        .map(|&yaw| Framing::portrait(bounds, yaw, plan.portrait_pixel_m))
        .collect();
    let closeups: Vec<(Closeup, Framing)> = plan
        .closeups
        .iter()
        .filter_map(|&c| Framing::closeup(c, &feature_points, plan.closeup_pixel_m).map(|f| (c, f)))
        .collect();
    let mut framings = portraits.clone();
    framings.extend(closeups.iter().map(|(_, f)| *f));
    let mut images = Vec::new();
    let mut rows = Vec::new();
    let mut layout_rows = Vec::new();
    let mut textured_meshes = Vec::new();
    let drawn = |age: &&crate::plasticity::AgeDepth| {
        plan.only_ages_years
            .as_ref()
            .is_none_or(|ages| ages.contains(&age.age_years))
    };
    for age in life.ages.iter().filter(drawn) {
        // The face's shape at this age: rest + its descent, where the sagging stage ran
        // (framed by the rest face's bounds, so the shape change shows against a fixed frame).
        let positions_m = sagging
            .and_then(|s| s.aged_positions_at(&mesh.vertex_positions_m, age.age_years))
            .unwrap_or_else(|| mesh.vertex_positions_m.clone());
        let lines: Vec<&WrinkleLine> = age.lines.iter().collect();
        let layers = painter.layers(&lines, age.age_years);
        let mut pictures = painter.pictures(&layers, &positions_m, age.age_years, &framings);
        let close: Vec<(Closeup, RgbImage)> = closeups
            .iter()
            .map(|(c, _)| *c)
            .zip(pictures.split_off(portraits.len()))
            .collect();
        textured_meshes.push(textured_mesh_view(
            mesh,
            &positions_m,
            &layers.albedo,
            age.age_years,
            textured_meshes.len(),
        ));
        let (named, row, cells) = age_pictures(age.age_years, pictures, close, &layers, plan);
        images.extend(named);
        rows.push(row);
        layout_rows.push(cells);
    }
    let strips = plan
        .strips
        .as_ref()
        .map(|strips| expression_strips(inputs, &painter, strips, bounds, &feature_points))
        .unwrap_or_default();
    let (strip_images, frame_views) = strip_pictures(&strips);
    images.extend(strip_images);
    let (sheet_image, layout) = contact_sheet_with_layout(rows, layout_rows, &strips, plan);
    images.push(sheet_image);
    let mut views = picture_views(&images, &layout);
    views.extend(frame_views);
    views.extend(textured_meshes);
    let counts = BTreeMap::from([
        ("images".to_owned(), images.len() as u64),
        ("closeups_framed".to_owned(), closeups.len() as u64),
    ])
    .into_iter()
    .chain(plan_counts(muscles, plan, life, &strips))
    .collect();
    Ok(StageResult::new(RenderOutput { images }, counts, views))
}

/// The contact sheet of the age rows and the expressions' peaks, and its layout: the sheet is
/// made of pictures the run carries, so it travels as its layout (see `record::SheetLayout`),
/// its pixels hashed like every picture's.
fn contact_sheet_with_layout(
    rows: Vec<sheet::SheetRow>,
    layout_rows: Vec<Vec<(String, crate::record::CellSource)>>,
    strips: &[DrawnStrip],
    plan: &RenderPlan,
) -> (NamedImage, crate::record::SheetLayout) {
    let side = SideColumn {
        caption: "EXPRESSION PEAKS".into(),
        pictures: strips
            .iter()
            .map(|s| (s.name.clone(), s.peak.clone()))
            .collect(),
    };
    let layout = crate::record::SheetLayout {
        row_height_px: plan.panel_height as u32,
        rows: rows
            .iter()
            .zip(layout_rows)
            .map(|(row, cells)| (row.label.clone(), cells))
            .collect(),
        side: (!side.pictures.is_empty()).then(|| {
            let cells = strips
                .iter()
                .map(|s| {
                    let topic = format!("/render/frames/{}", s.name);
                    let source = crate::record::CellSource::whole(
                        topic,
                        seconds_to_ns(s.peak_time_s),
                        &s.peak,
                    );
                    (s.name.clone(), source)
                })
                .collect();
            (side.caption.clone(), cells)
        }),
    };
    let image = NamedImage {
        name: CONTACT_SHEET.into(),
        pixels: Pixels::Rgb8(sheet::contact_sheet(
            &rows,
            plan.panel_height as u32,
            Some(&side),
        )),
    };
    (image, layout)
}

/// Every picture as a PNG view on its topic, and the contact sheet as its layout.
fn picture_views(images: &[NamedImage], layout: &crate::record::SheetLayout) -> Vec<ViewMessage> {
    // PNG encoding takes a while per picture: the pictures are encoded side by side,
    // collected in their order.
    let mut views: Vec<ViewMessage> = images
        .par_iter()
        .filter(|image| image.name != CONTACT_SHEET)
        .map(|image| {
            ViewMessage::new(
                picture_topic(&image.name),
                0,
                foxglove::compressed_png("render", image.png()),
            )
        })
        .collect();
    views.push(ViewMessage::new(
        picture_topic(CONTACT_SHEET),
        0,
        foxglove::View::Layout(layout.to_bytes()),
    ));
    views
}

/// Each strip as its picture (`strip.<name>`), and each of its frames as a message of its own
/// at its simulated time on `/render/frames/<name>` (placed on the run's timeline by
/// [`record_render`]).
fn strip_pictures(strips: &[DrawnStrip]) -> (Vec<NamedImage>, Vec<ViewMessage>) {
    let mut images = Vec::new();
    let mut frame_views = Vec::new();
    for strip in strips {
        images.push(NamedImage {
            name: format!("strip.{}", strip.name),
            pixels: Pixels::Rgb8(render::strips::strip_picture(&strip.frames)),
        });
        // The peak joins the frames where it was not drawn in the strip: the contact sheet
        // is cut from it.
        let peak = (!strip.peak_drawn).then_some((strip.peak_time_s, &strip.peak));
        let mut shown: Vec<(f64, &RgbImage)> = strip.frames.iter().map(|(t, p)| (*t, p)).collect();
        shown.extend(peak);
        shown.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (time_s, picture) in shown {
            frame_views.push(ViewMessage::new(
                format!("/render/frames/{}", strip.name),
                seconds_to_ns(time_s),
                foxglove::compressed_png("render", png_bytes(picture)),
            ));
        }
    }
    (images, frame_views)
}

/// Writes every picture of `output` as its exact PNG beside the run file `run`
/// ([`crate::record::beside_picture_path`], each atomically): the pixels the output's digests
/// name, where a run that carries previews points `inspect --verify` and `report`.
pub fn write_exact_pictures(
    output: &RenderOutput,
    run: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>, PipelineError> {
    let named: Vec<(&NamedImage, std::path::PathBuf)> = output
        .images
        .iter()
        .filter_map(|image| Some((image, crate::record::beside_picture_path(run, &image.name)?)))
        .collect();
    // PNG encoding takes a while per picture: side by side, each written as it is encoded.
    named
        .par_iter()
        .map(|(image, path)| {
            crate::record::write_file_atomically(path, &image.png())
                .map(|()| path.clone())
                .map_err(|source| {
                    PipelineError::Record(crate::record::RecordError::Unwritable {
                        path: path.clone(),
                        source,
                    })
                })
        })
        .collect()
}

/// The render output's name of the contact sheet.
const CONTACT_SHEET: &str = "contact_sheet";

/// The topic a render picture travels on: `face.age20` → `/render/face/age20`.
fn picture_topic(name: &str) -> String {
    format!("/render/{}", name.replace('.', "/"))
}

/// A frame's time from its expression's start, as a view's stage time.
fn seconds_to_ns(time_s: f64) -> u64 {
    (time_s * 1e9).round() as u64
}

/// The face at `positions_m` coloured by its age's albedo as a 3D view
/// (`/render/mesh/age<N>`): per vertex, the sRGB mean of the texture at its corners' UVs (a
/// vertex on a UV seam has several), the `slot`-th of the ages side by side.
fn textured_mesh_view(
    mesh: &FaceMesh,
    positions_m: &[Point3<f64>],
    albedo: &Layer<[f32; 3]>,
    age_years: f64,
    slot: usize,
) -> ViewMessage {
    let mut sums = vec![[0.0f64; 3]; mesh.vertex_count()];
    let mut corners = vec![0u32; mesh.vertex_count()];
    for (triangle, uvs) in mesh.triangle_vertices.iter().zip(&mesh.corner_texcoords) {
        for (v, uv) in triangle.iter().zip(uvs) {
            let linear = albedo.sample(*uv);
            for (sum, c) in sums[v.index()].iter_mut().zip(linear) {
                *sum += c as f64;
            }
            corners[v.index()] += 1;
        }
    }
    let colors: Vec<foxglove::Color> = sums
        .iter()
        .zip(&corners)
        .map(|(sum, &n)| {
            let mean = sum.map(|c| (c / n.max(1) as f64) as f32);
            foxglove::Color::from_srgb8(mean.map(render::encode_srgb))
        })
        .collect();
    let tag = age_tag(age_years);
    super::expressions::frame_view(
        &mesh.triangle_indices(),
        format!("/render/mesh/{tag}"),
        super::expressions::Shown {
            position_m: super::expressions::side_by_side_m(mesh, slot),
            metadata: vec![("age_years", age_years.to_string())],
            ..super::expressions::Shown::at(0.0)
        },
        positions_m,
        colors,
        "the face's albedo at this age (sRGB, per vertex from the texture)",
    )
}

/// The stage's counts that follow from its inputs and plan: fibre directions, resolution,
/// permanent and expressive wrinkle lines, frames drawn.
fn plan_counts(
    muscles: &MusclesOutput,
    plan: &RenderPlan,
    life: &PlasticityOutput,
    strips: &[DrawnStrip],
) -> Vec<(String, u64)> {
    vec![
        (
            "vertices_with_fibre_direction".to_owned(),
            muscles.vertex_directions.iter().flatten().count() as u64,
        ),
        (
            "texture_resolution".to_owned(),
            plan.texture_resolution as u64,
        ),
        (
            "wrinkle_lines".to_owned(),
            life.ages.iter().map(|a| a.lines.len() as u64).sum(),
        ),
        (
            "expression_frames_drawn".to_owned(),
            strips.iter().map(|s| s.frames.len() as u64).sum(),
        ),
        (
            "expression_wrinkle_lines".to_owned(),
            strips.iter().map(|s| s.lines as u64).sum(),
        ),
    ]
}

/// One expression's strip: its frames drawn (time, picture), its peak's picture, and how many
/// expressive wrinkle lines its frames held.
struct DrawnStrip {
    name: String,
    frames: Vec<(f64, RgbImage)>,
    peak: RgbImage,
    /// The peak's time from the expression's start, s, and whether it is one of `frames`.
    peak_time_s: f64,
    peak_drawn: bool,
    lines: usize,
}

/// The strips of `strips`: each chosen frame of each expression drawn on the face at the
/// life's first age (its permanent lines and skin), the frame's own lines over them, on the
/// frame's deformed positions. None when the view cannot be framed on this face.
fn expression_strips(
    inputs: &RenderInputs<'_>,
    painter: &Painter<'_>,
    strips: &StripPlan,
    bounds: (Point3<f64>, Point3<f64>),
    feature_points: &[(String, Point3<f64>)],
) -> Vec<DrawnStrip> {
    let framing = match strips.view {
        StripView::Portrait { yaw_deg } => Some(Framing::portrait(bounds, yaw_deg, strips.pixel_m)),
        StripView::Closeup(c) => Framing::closeup(c, feature_points, strips.pixel_m),
    };
    let (Some(framing), Some(first_age)) = (framing, inputs.life.ages.first()) else {
        return Vec::new();
    };
    let band_m: Vec<f64> = crate::skin::model::triangle_regions(inputs.mesh, inputs.vertex_regions)
        .into_iter()
        .map(|region| inputs.materials.get(region).band_size_m)
        .collect();
    let mut drawn = Vec::new();
    for output in inputs.expressions {
        if !strips.names.contains(&output.name) {
            continue;
        }
        let peak = render::strips::peak_frame(output);
        let mut chosen = render::strips::chosen_frames(&strips.frames, output.frames.len(), peak);
        let peak_drawn = chosen.contains(&peak);
        if !peak_drawn {
            chosen.push(peak);
        }
        let mut pictures = Vec::new();
        let mut line_count = 0;
        for &k in &chosen {
            let frame = &output.frames[k];
            let expressive = render::strips::frame_lines(inputs.mesh, frame, &band_m);
            line_count += expressive.len();
            let lines: Vec<&WrinkleLine> = first_age.lines.iter().chain(&expressive).collect();
            let layers = painter.layers(&lines, first_age.age_years);
            let positions: Vec<Point3<f64>> =
                frame.positions_m.iter().map(|p| Point3::from(*p)).collect();
            let picture = painter
                .pictures(&layers, &positions, first_age.age_years, &[framing])
                .pop()
                .expect("one framing, one picture");
            pictures.push((k, frame.time_s, picture));
        }
        let peak_picture = pictures
            .iter()
            .find(|(k, _, _)| *k == peak)
            .map(|(_, _, p)| p.clone())
            .expect("the peak is drawn");
        if !peak_drawn {
            pictures.pop();
        }
        drawn.push(DrawnStrip {
            name: output.name.clone(),
            frames: pictures.into_iter().map(|(_, t, p)| (t, p)).collect(),
            peak: peak_picture,
            peak_time_s: output.frames[peak].time_s,
            peak_drawn,
            lines: line_count,
        });
    }
    drawn
}

/// An RGB picture as PNG bytes.
fn png_bytes(picture: &RgbImage) -> Vec<u8> {
    NamedImage {
        name: String::new(),
        pixels: Pixels::Rgb8(picture.clone()),
    }
    .png()
}

/// One age's named pictures (its portraits side by side, its close-ups, its albedo and height
/// layers), its contact-sheet row, and where the row's pictures are carried.
fn age_pictures(
    age_years: f64,
    faces: Vec<RgbImage>,
    close: Vec<(Closeup, RgbImage)>,
    layers: &LookLayers,
    plan: &RenderPlan,
) -> (
    Vec<NamedImage>,
    sheet::SheetRow,
    Vec<(String, crate::record::CellSource)>,
) {
    let tag = age_tag(age_years);
    let portraits = sheet::side_by_side(&faces);
    let mut cells = Vec::new();
    let mut x = 0;
    for (face, yaw) in faces.iter().zip(&plan.view_yaws_deg) {
        let crop_px = [x, 0, face.width(), face.height()];
        let topic = picture_topic(&format!("face.{tag}"));
        cells.push((
            format!("YAW {yaw}"),
            crate::record::CellSource::cut(topic, 0, &portraits, crop_px),
        ));
        x += face.width();
    }
    let mut images = vec![NamedImage {
        name: format!("face.{tag}"),
        pixels: Pixels::Rgb8(portraits),
    }];
    for (c, picture) in &close {
        let name = format!("closeup.{}.{tag}", c.as_str());
        cells.push((
            c.as_str().replace('_', " "),
            crate::record::CellSource::whole(picture_topic(&name), 0, picture),
        ));
        images.push(NamedImage {
            name,
            pixels: Pixels::Rgb8(picture.clone()),
        });
    }
    images.push(NamedImage {
        name: format!("texture.{tag}"),
        pixels: Pixels::Rgb8(colour_image(&layers.albedo)),
    });
    images.push(NamedImage {
        name: format!("height.{tag}"),
        pixels: grey16(&layers.height),
    });
    let mut pictures: Vec<(String, RgbImage)> = faces
        .into_iter()
        .zip(&plan.view_yaws_deg)
        .map(|(image, yaw)| (format!("YAW {yaw}"), image))
        .collect();
    pictures.extend(
        close
            .into_iter()
            .map(|(c, image)| (c.as_str().replace('_', " "), image)),
    );
    let row = sheet::SheetRow {
        label: format!("AGE {age_years}"),
        pictures,
    };
    (images, row, cells)
}

/// The furrow lookup grid's cells per side: one per four texels of the layers (about 2 mm
/// on a face at 1024²), at least 16.
fn furrow_cells(texture_resolution: usize) -> usize {
    (texture_resolution / 4).max(16)
}

/// `age70`, `age72.5`.
pub fn age_tag(age_years: f64) -> String {
    format!("age{age_years}")
}

fn colour_image(layer: &Layer<[f32; 3]>) -> RgbImage {
    let r = layer.resolution as u32;
    RgbImage::from_fn(r, r, |x, y| {
        Rgb(layer.texels[(y * r + x) as usize].map(render::encode_srgb))
    })
}

fn grey16(height: &Layer<f32>) -> Pixels {
    let r = height.resolution as u32;
    Pixels::Grey16 {
        width: r,
        height: r,
        values: height
            .texels
            .iter()
            .map(|&h| ((-h as f64) / HEIGHT_UNIT_M).round().clamp(0.0, 65535.0) as u16)
            .collect(),
    }
}

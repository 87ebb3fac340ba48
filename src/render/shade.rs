//! The realistic renderer: the face through a perspective camera ([`super::views::Framing`]),
//! its albedo from the colour layer, its shading normal bent by the wrinkle furrows and by
//! the skin's micro-relief, lit by a key, a fill and a rim light fixed to the camera, 2×2
//! supersampled. Deferred: one pass finds each sample's nearest fragment, a second shades each
//! sample once, rows in parallel; a sample's colour is a pure function of its fragment, so the
//! pixels do not depend on the thread count.
//!
//! **Skin shading.**
//! - *Relief.* n' = normalize(n − ∇ₛh_wrinkle − ∇ₛh_micro): the wrinkle furrows' gradient in
//!   UV through the UV tangent frame (below), the micro-relief ([`super::skin_relief`]) from its
//!   gradient in space at the rest position, the fibre directions of the muscles beneath giving the axis its
//!   dominant furrows run along (across the fibres), the face's lateral direction where no
//!   muscle lies beneath ([`furrow_axis`]).
//! - *Furrow light.* The wrinkle furrows ([`super::furrows`], evaluated per sample from the
//!   lines, in metres) give their horizon-based ambient occlusion and shadow each light whose
//!   direction falls below a horizon; light scattered under the skin fills a shadow by half of
//!   each channel's softening (red most), so creases shade warm; the lights being broad, the
//!   direct light also loses [`FURROW_OCCLUSION_DIRECT`] of the sky the furrow hides. The
//!   micro-relief gives its own visibility, of which the diffuse light keeps
//!   [`MICRO_OCCLUSION_DIFFUSE`] (light scattered under the skin fills furrows far narrower
//!   than its millimetre path). Visibility scales the
//!   ambient light fully, the direct light by 60 % of the micro-relief's part, the specular by
//!   its square.
//! - *Micro-relief per pixel.* The micro-relief is evaluated once per output pixel (at its
//!   first covered sample, in row-major order, with the pixel as its footprint) and its
//!   gradient and visibility shared by the pixel's 2×2 samples: its furrows narrower than a
//!   pixel are widened to the pixel's footprint ([`super::skin_relief`]), so the samples
//!   would resolve nothing finer of it, and it is the costliest part of a sample.
//! - *Diffuse.* Wrap lighting, max(0, (n·l + w)/(1 + w)), with a wider wrap for red than for
//!   green and blue, and each channel's normal softened toward the unbumped one by how far that
//!   colour scatters under the skin (red most), keeping only a part of the micro-relief's tilt
//!   (`micro_diffuse_tilt`: the scattering path is far wider than a micro-furrow, the
//!   specular sees the whole relief): a cheap stand-in for subsurface scattering that
//!   keeps the relief's detail in the green and blue and softens shadow edges to red.
//! - *Specular.* Kelemen & Szirmay-Kalos: ρₛ·F·D/|l + v|² per light times n·l, with D two
//!   Beckmann lobes (roughness 0.35 and 0.6, weights 0.75 and 0.25) and Schlick's Fresnel from
//!   F₀ = 0.028 (skin's index of refraction 1.4).
//!
//! **Bump mapping.** With height h(u, v) over the surface, the bumped surface's normal is, to
//! first order in the slope, n' = normalize(n − ∇ₛh) with ∇ₛh = h_u·∇u + h_v·∇v: h_u, h_v the
//! height's derivatives per unit of UV (the furrows' analytic ones; a layer's by central
//! differences in [`bumped_normal`]) and ∇u, ∇v the 3D gradients
//! of the texture coordinates over the surface (per metre) — the tangent frame, averaged from
//! the triangles to each vertex and interpolated.

use super::furrows::{FurrowField, FurrowLight};
use super::layers::{surface_gradient, Layer};
use super::skin_relief::{MicroRelief, ReliefSample};
use super::views::Framing;
use super::Canvas;
use crate::mesh::FaceMesh;
use image::RgbImage;
use nalgebra::{Point2, Point3, Vector3};

/// Per-vertex normals and tangent frames (∇u, ∇v, per metre) of the face at `positions`.
pub struct SurfaceFrames {
    pub normals: Vec<Vector3<f64>>,
    pub grad_u: Vec<Vector3<f64>>,
    pub grad_v: Vec<Vector3<f64>>,
}

impl SurfaceFrames {
    pub fn new(mesh: &FaceMesh, positions: &[Point3<f64>]) -> SurfaceFrames {
        let n = positions.len();
        let mut frames = SurfaceFrames {
            normals: vec![Vector3::zeros(); n],
            grad_u: vec![Vector3::zeros(); n],
            grad_v: vec![Vector3::zeros(); n],
        };
        let mut area_sum = vec![0.0; n];
        for (tri, uv) in mesh.triangle_vertices.iter().zip(&mesh.corner_texcoords) {
            let p = tri.map(|v| positions[v.index()]);
            // Area-weighted: the cross product's length is twice the area.
            let normal = (p[1] - p[0]).cross(&(p[2] - p[0]));
            let area = 0.5 * normal.norm();
            let gu = surface_gradient(p, uv.map(|t| t.x));
            let gv = surface_gradient(p, uv.map(|t| t.y));
            for v in tri {
                frames.normals[v.index()] += normal;
                area_sum[v.index()] += area;
                if let (Some(gu), Some(gv)) = (gu, gv) {
                    frames.grad_u[v.index()] += gu * area;
                    frames.grad_v[v.index()] += gv * area;
                }
            }
        }
        for (j, &area) in area_sum.iter().enumerate() {
            frames.normals[j] = frames.normals[j]
                .try_normalize(0.0)
                .unwrap_or_else(Vector3::z);
            if area > 0.0 {
                frames.grad_u[j] /= area;
                frames.grad_v[j] /= area;
            }
        }
        frames
    }
}

/// The bumped shading normal from the interpolated normal `n`, tangent frame (∇u, ∇v) and the
/// height layer at `uv`.
pub fn bumped_normal(
    n: Vector3<f64>,
    grad_u: Vector3<f64>,
    grad_v: Vector3<f64>,
    height: &Layer<f32>,
    uv: Point2<f64>,
) -> Vector3<f64> {
    let (h_u, h_v) = height.gradient_uv(uv);
    let surface_gradient = grad_u * h_u + grad_v * h_v;
    // Only the tangential part of ∇ₛh bends the normal.
    let tangential = surface_gradient - n * surface_gradient.dot(&n);
    (n - tangential).try_normalize(0.0).unwrap_or(n)
}

/// A light fixed to the camera: the direction toward it in the camera's frame (x right, y up,
/// z toward the viewer), and its irradiance relative to the key's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    pub toward: [f64; 3],
    pub intensity: f64,
}

/// How the picture is lit, and the skin's reflectance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Key (high, to the viewer's left), fill (low, to the right), rim (behind, to the right).
    pub lights: [Light; 3],
    pub ambient: f64,
    /// Kelemen–Szirmay-Kalos specular albedo ρₛ.
    pub specular: f64,
    /// Beckmann roughness and weight of the two specular lobes.
    pub lobes: [(f64, f64); 2],
    /// Fresnel reflectance at normal incidence.
    pub f0: f64,
    /// Wrap of the diffuse term per channel (R, G, B).
    pub wrap: [f64; 3],
    /// How far each channel's normal is softened toward the unbumped normal, 0 to 1.
    pub softening: [f64; 3],
    /// How much of the micro-relief's tilt each channel's diffuse normal keeps (R, G, B), 0 to
    /// 1: light enters the skin and leaves it about a millimetre away, far wider than a
    /// micro-furrow, so the diffuse light all but averages the micro-relief out while the
    /// light reflected at the surface (specular) sees all of it.
    pub micro_diffuse_tilt: [f64; 3],
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            lights: [
                Light {
                    toward: [-0.50, 0.55, 0.67],
                    intensity: 1.0,
                },
                Light {
                    toward: [0.75, 0.05, 0.66],
                    intensity: 0.32,
                },
                Light {
                    toward: [0.55, 0.40, -0.73],
                    intensity: 0.55,
                },
            ],
            ambient: 0.10,
            specular: 0.18,
            lobes: [(0.35, 0.75), (0.6, 0.25)],
            f0: 0.028,
            wrap: [0.30, 0.15, 0.10],
            softening: [0.55, 0.25, 0.15],
            micro_diffuse_tilt: [0.25, 0.4, 0.5],
        }
    }
}

const SUPERSAMPLE: usize = 2;
const BACKGROUND: [f32; 3] = [0.02, 0.02, 0.03];
/// The share of a furrow's sky occlusion the direct lights also lose (they are broad sources).
pub const FURROW_OCCLUSION_DIRECT: f64 = 0.5;
/// The share of the micro-relief's occlusion the diffuse light keeps (the rest is filled by
/// light scattered under the skin).
pub const MICRO_OCCLUSION_DIFFUSE: f64 = 0.35;

/// What the renderer draws: the face at `positions_m` with its layers.
pub struct FaceLook<'a> {
    pub mesh: &'a FaceMesh,
    /// Where the face is drawn.
    pub positions_m: &'a [Point3<f64>],
    /// Where the skin is at rest: the micro-relief belongs to the skin, so it is found there.
    pub rest_positions_m: &'a [Point3<f64>],
    pub albedo: &'a Layer<[f32; 3]>,
    /// The wrinkle furrows.
    pub furrows: &'a FurrowField,
    pub relief: MicroRelief,
    /// The fibre direction of the muscle beneath each vertex, if any.
    pub fibre_directions: &'a [Option<Vector3<f64>>],
    /// The face's lateral direction (its right-to-left side), if known: where no muscle lies
    /// beneath, the dominant furrows lean toward it ([`furrow_axis`]).
    pub lateral: Option<Vector3<f64>>,
}

/// How strongly the lateral direction orients the furrows where no muscle does, 0 to 1.
pub const LATERAL_ORIENTATION: f64 = 0.6;

/// The direction the dominant micro-furrows run at a point with normal `n`, and how strongly
/// (0 to 1): across the muscle fibres `fibre` (interpolated; its length says how much of the
/// point lies over a muscle), blended where it fades with the face's lateral direction, as
/// the relaxed skin tension lines of the forehead run. Axes are blended by their doubled
/// angle in the tangent plane, so opposite signs agree and the blend is smooth.
pub fn furrow_axis(
    n: Vector3<f64>,
    fibre: Vector3<f64>,
    lateral: Option<Vector3<f64>>,
) -> Option<(Vector3<f64>, f64)> {
    let held = fibre.norm().min(1.0);
    let across_fibres = n.cross(&fibre).try_normalize(1e-9);
    let Some(e1) = lateral.and_then(|l| (l - n * l.dot(&n)).try_normalize(1e-9)) else {
        return across_fibres.map(|a| (a, held));
    };
    let e2 = n.cross(&e1);
    let (mut x, mut y) = (LATERAL_ORIENTATION * (1.0 - held), 0.0);
    if let Some(a) = across_fibres {
        let angle = a.dot(&e2).atan2(a.dot(&e1));
        x += held * (2.0 * angle).cos();
        y += held * (2.0 * angle).sin();
    }
    let strength = x.hypot(y);
    if strength <= 1e-9 {
        return None;
    }
    let angle = 0.5 * y.atan2(x);
    Some((e1 * angle.cos() + e2 * angle.sin(), strength.min(1.0)))
}

/// The face as `framing` sees it.
pub fn render_view(look: &FaceLook<'_>, framing: &Framing, lighting: &Lighting) -> RgbImage {
    render_views(look, std::slice::from_ref(framing), lighting)
        .pop()
        .expect("one framing, one picture")
}

/// The face as each of `framings` sees it (the surface's frames found once for all of them).
pub fn render_views(
    look: &FaceLook<'_>,
    framings: &[Framing],
    lighting: &Lighting,
) -> Vec<RgbImage> {
    let frames = SurfaceFrames::new(look.mesh, look.positions_m);
    let corners: Vec<[Point3<f64>; 3]> = look
        .mesh
        .triangle_vertices
        .iter()
        .map(|t| t.map(|v| look.positions_m[v.index()]))
        .collect();
    framings
        .iter()
        .map(|framing| shaded_view(look, &frames, &corners, framing, lighting))
        .collect()
}

/// One view of the face whose surface frames and triangle corners are `frames`, `corners`.
fn shaded_view(
    look: &FaceLook<'_>,
    frames: &SurfaceFrames,
    corners: &[[Point3<f64>; 3]],
    framing: &Framing,
    lighting: &Lighting,
) -> RgbImage {
    let camera = framing.camera().scaled(SUPERSAMPLE);
    let lights = lighting.lights.map(|l| {
        (
            camera.to_world(Vector3::from(l.toward).normalize()),
            l.intensity,
        )
    });
    let (width, height) = (framing.width * SUPERSAMPLE, framing.height * SUPERSAMPLE);
    let mut canvas = Canvas::new(width, height, BACKGROUND);
    let visible = canvas.visible_fragments(&camera, corners);
    let sample_m = framing.pixel_m / SUPERSAMPLE as f64;
    // The micro-relief is found once per output pixel (at its first covered sample, with the
    // pixel as its footprint) and shared by the pixel's samples.
    canvas.par_shade_blocks(
        SUPERSAMPLE,
        |x, y, pixel_relief: &mut Option<ReliefSample>| {
            let (triangle, weights) = visible[y * width + x]?;
            let w = weights.map(f64::from);
            let tri = look.mesh.triangle_vertices[triangle as usize];
            let mix3 = |values: &[Vector3<f64>]| {
                values[tri[0].index()] * w[0]
                    + values[tri[1].index()] * w[1]
                    + values[tri[2].index()] * w[2]
            };
            let mix_points = |points: &[Point3<f64>]| {
                Point3::from(
                    points[tri[0].index()].coords * w[0]
                        + points[tri[1].index()].coords * w[1]
                        + points[tri[2].index()].coords * w[2],
                )
            };
            let uv_corners = look.mesh.corner_texcoords[triangle as usize];
            let uv = Point2::from(
                uv_corners[0].coords * w[0]
                    + uv_corners[1].coords * w[1]
                    + uv_corners[2].coords * w[2],
            );
            let p = mix_points(look.positions_m);
            let view = camera.toward_eye(p);
            let mut n = mix3(&frames.normals).try_normalize(0.0).unwrap_or(view);
            // Seen from behind (the inside of a lip or an eyelid): light the side facing the eye.
            if n.dot(&view) < 0.0 {
                n = -n;
            }
            let (grad_u, grad_v) = (mix3(&frames.grad_u), mix3(&frames.grad_v));
            let on_surface = |g: nalgebra::Vector2<f64>| {
                let v = grad_u * g.x + grad_v * g.y;
                v - n * v.dot(&n)
            };
            let furrow = look.furrows.sample(uv, sample_m);
            let wrinkled = (n - on_surface(furrow.gradient_uv))
                .try_normalize(0.0)
                .unwrap_or(n);
            let micro = *pixel_relief.get_or_insert_with(|| {
                let fibre = tri
                    .iter()
                    .zip(w)
                    .filter_map(|(v, wk)| look.fibre_directions[v.index()].map(|f| f * wk))
                    .fold(Vector3::zeros(), |a, b| a + b);
                let axis = furrow_axis(n, fibre, look.lateral);
                look.relief
                    .sample(mix_points(look.rest_positions_m), axis, framing.pixel_m)
            });
            let tangential = micro.gradient - n * micro.gradient.dot(&n);
            let bumped = (wrinkled - tangential).try_normalize(0.0).unwrap_or(n);
            let furrow_light = match on_surface(furrow.away_uv).try_normalize(1e-12) {
                Some(away) => FurrowLight::new(&furrow, n, away, bumped),
                None => FurrowLight::open(n),
            };
            // Light scattered under the skin fills a furrow far narrower than its path (about a
            // millimetre): the diffuse light keeps only part of the micro-relief's occlusion.
            let micro_diffuse = 1.0 - MICRO_OCCLUSION_DIFFUSE * (1.0 - micro.visibility);
            let visibility = furrow_light.visibility * micro_diffuse;
            let specular_visibility = furrow_light.visibility * micro.visibility;
            // The lights are broad: besides the shadow of their centre, a furrow's walls hide part
            // of their extent, as they hide part of the sky.
            let direct = (1.0 - 0.6 * (1.0 - micro_diffuse))
                * (1.0 - FURROW_OCCLUSION_DIRECT * (1.0 - furrow_light.visibility));
            let albedo = look.albedo.sample(uv).map(f64::from);
            let soft: [Vector3<f64>; 3] = std::array::from_fn(|k| {
                let diffuse_normal = wrinkled - tangential * lighting.micro_diffuse_tilt[k];
                (diffuse_normal * (1.0 - lighting.softening[k]) + n * lighting.softening[k])
                    .try_normalize(0.0)
                    .unwrap_or(n)
            });
            let mut diffuse = [lighting.ambient * visibility; 3];
            let mut specular = 0.0;
            for (l, intensity) in lights {
                let lit = furrow_light.unshadowed(l);
                for k in 0..3 {
                    let wrap = lighting.wrap[k];
                    let reached = lit + (1.0 - lit) * 0.5 * lighting.softening[k];
                    diffuse[k] += intensity
                        * direct
                        * reached
                        * ((soft[k].dot(&l) + wrap) / (1.0 + wrap)).max(0.0);
                }
                let lambert = bumped.dot(&l);
                if lambert > 0.0 {
                    specular += intensity
                        * lit
                        * lambert
                        * kelemen_szirmay_kalos(bumped, l, view, lighting);
                }
            }
            let specular = specular * specular_visibility * specular_visibility;
            Some(std::array::from_fn(|k| {
                (albedo[k] * diffuse[k] + specular) as f32
            }))
        },
    );
    canvas.downsample(SUPERSAMPLE)
}

/// The Kelemen–Szirmay-Kalos specular BRDF ρₛ·F·D/|l + v|² with two Beckmann lobes.
fn kelemen_szirmay_kalos(
    n: Vector3<f64>,
    l: Vector3<f64>,
    v: Vector3<f64>,
    lighting: &Lighting,
) -> f64 {
    let h = l + v;
    let length2 = h.norm_squared();
    if length2 <= 1e-12 {
        return 0.0;
    }
    let half = h / length2.sqrt();
    let cos = n.dot(&half);
    if cos <= 1e-6 {
        return 0.0;
    }
    let cos2 = cos * cos;
    let tan2 = (1.0 - cos2) / cos2;
    let d: f64 = lighting
        .lobes
        .iter()
        .map(|&(m, weight)| {
            weight * (-tan2 / (m * m)).exp() / (std::f64::consts::PI * m * m * cos2 * cos2)
        })
        .sum();
    let fresnel = lighting.f0 + (1.0 - lighting.f0) * (1.0 - half.dot(&v)).max(0.0).powi(5);
    lighting.specular * fresnel * d / length2
}

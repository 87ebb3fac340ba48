//! The realistic renderer: the face through a perspective camera, its albedo from the colour
//! layer, its shading normal bent by the height layer (bump mapping through per-vertex tangent
//! frames), Blinn–Phong from a key and a fill light fixed to the camera, 2×2 supersampled.
//!
//! **Bump mapping.** With height h(u, v) over the surface, the bumped surface's normal is, to
//! first order in the slope, n' = normalize(n − ∇ₛh) with ∇ₛh = h_u·∇u + h_v·∇v: h_u, h_v the
//! height layer's derivatives per unit of UV (central differences) and ∇u, ∇v the 3D gradients
//! of the texture coordinates over the surface (per metre) — the tangent frame, averaged from
//! the triangles to each vertex and interpolated.

use super::layers::{surface_gradient, Layer};
use super::{Camera, Canvas};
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

/// How the picture is lit and framed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Directions toward the key and fill lights in the camera's frame (x right, y up, z toward
    /// the viewer), and their intensities.
    pub key: ([f64; 3], f64),
    pub fill: ([f64; 3], f64),
    pub ambient: f64,
    /// Blinn–Phong specular weight and exponent (skin: a weak, broad highlight).
    pub specular: f64,
    pub shininess: f64,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            key: ([-0.45, 0.55, 0.70], 0.85),
            fill: ([0.60, 0.05, 0.80], 0.30),
            ambient: 0.10,
            specular: 0.05,
            shininess: 24.0,
        }
    }
}

const SUPERSAMPLE: usize = 2;
const BACKGROUND: [f32; 3] = [0.02, 0.02, 0.03];

/// What the renderer draws: the face at `positions` with its layers.
pub struct FaceLook<'a> {
    pub mesh: &'a FaceMesh,
    pub positions_m: &'a [Point3<f64>],
    pub albedo: &'a Layer<[f32; 3]>,
    pub height: &'a Layer<f32>,
}

/// The face seen turned by `yaw_deg`, framing `bounds`, `width` × `height` pixels.
pub fn render_face(
    look: &FaceLook<'_>,
    bounds: (Point3<f64>, Point3<f64>),
    yaw_deg: f64,
    width: usize,
    height: usize,
    lighting: &Lighting,
) -> RgbImage {
    let (lo, hi) = bounds;
    // A portrait distance: five times the framed height, so perspective is mild.
    let eye_distance = 5.0 * (hi.y - lo.y).max(hi.x - lo.x);
    let camera = Camera::framing(lo, hi, yaw_deg, width, height, 0.92)
        .with_perspective(eye_distance)
        .scaled(SUPERSAMPLE);
    let to_world = |d: [f64; 3]| camera.rotation.inverse() * Vector3::from(d).normalize();
    let key = (to_world(lighting.key.0), lighting.key.1);
    let fill = (to_world(lighting.fill.0), lighting.fill.1);
    let frames = SurfaceFrames::new(look.mesh, look.positions_m);
    let corners: Vec<[Point3<f64>; 3]> = look
        .mesh
        .triangle_vertices
        .iter()
        .map(|t| t.map(|v| look.positions_m[v.index()]))
        .collect();
    let mut canvas = Canvas::new(width * SUPERSAMPLE, height * SUPERSAMPLE, BACKGROUND);
    canvas.draw_triangles(&camera, &corners, |f| {
        let tri = look.mesh.triangle_vertices[f.triangle];
        let w = f.weights;
        let mix = |values: &[Vector3<f64>]| {
            values[tri[0].index()] * w[0]
                + values[tri[1].index()] * w[1]
                + values[tri[2].index()] * w[2]
        };
        let uv_corners = look.mesh.corner_texcoords[f.triangle];
        let uv = Point2::from(
            uv_corners[0].coords * w[0] + uv_corners[1].coords * w[1] + uv_corners[2].coords * w[2],
        );
        let p = Point3::from(
            corners[f.triangle][0].coords * w[0]
                + corners[f.triangle][1].coords * w[1]
                + corners[f.triangle][2].coords * w[2],
        );
        let view = camera.toward_eye(p);
        let mut n = mix(&frames.normals).try_normalize(0.0).unwrap_or(view);
        // Seen from behind (the inside of a lip or an eyelid): light the side facing the eye.
        if n.dot(&view) < 0.0 {
            n = -n;
        }
        let n = bumped_normal(n, mix(&frames.grad_u), mix(&frames.grad_v), look.height, uv);
        let albedo = look.albedo.sample(uv).map(f64::from);
        let mut diffuse = lighting.ambient;
        let mut specular = 0.0;
        for (l, intensity) in [key, fill] {
            let lambert = n.dot(&l);
            if lambert > 0.0 {
                diffuse += intensity * lambert;
                let half = (l + view).normalize();
                specular +=
                    intensity * lighting.specular * n.dot(&half).max(0.0).powf(lighting.shininess);
            }
        }
        std::array::from_fn(|k| (albedo[k] * diffuse + specular) as f32)
    });
    canvas.downsample(SUPERSAMPLE)
}

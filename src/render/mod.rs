//! Pictures: a small deterministic software rasterizer and the PNG files it produces.
//!
//! This module is the only place pixels become files. It draws with an orthographic or a
//! perspective camera (perspective-correct interpolation of texture coordinates and colours), a
//! z-buffer, 2×2 supersampling, and overlay lines; `overlay` shades with Lambert from a light
//! at the camera, [`shade`] with skin shading (relief, furrow occlusion and shadow, soft
//! diffuse, two-lobe specular) from the texture layers of [`layers`] and [`pigment`], the
//! wrinkle furrows of [`furrows`] and the micro-relief of [`skin_relief`], framed by [`views`]; [`strips`] chooses and draws expression frames;
//! [`crate::picture`] lays pictures out. Everything is computed in
//! a fixed order or per pixel, so the same inputs give the same pixels on any thread count.
//! (No rasterizer crate was taken: the ones on crates.io are GPU front ends or line/shape
//! drawers; a z-buffered triangle loop with a fill rule is a page of code.)

pub mod furrows;
pub mod layers;
pub mod noise;
mod overlay;
pub mod pigment;
pub mod shade;
pub mod skin_relief;
pub mod strips;
pub mod views;
pub mod wrinkles;

pub use overlay::{
    framing_bounds, render_muscle_overlay, render_scalar_field, FieldStyle, OverlayView,
    FRONT_AND_THREE_QUARTER,
};

use image::{Rgb, RgbImage};
use nalgebra::{Point2, Point3, Rotation3, Vector3};
use std::path::Path;

/// A linear-RGB picture being drawn, with its depth buffer.
pub struct Canvas {
    pub width: usize,
    pub height: usize,
    color: Vec<[f32; 3]>,
    depth: Vec<f64>,
}

/// Camera: world → image pixels (x right, y down) and depth (larger = nearer). Orthographic,
/// or perspective from an eye `eye_distance_m` in front of the framed centre.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    rotation: Rotation3<f64>,
    centre: Point3<f64>,
    /// At the centre's depth.
    pixels_per_metre: f64,
    width: usize,
    height: usize,
    /// Infinite for an orthographic camera.
    eye_distance_m: f64,
}

/// A projected point: its pixel, a depth that interpolates linearly across the screen (larger
/// = nearer), and 1/w, by which attributes are weighted for perspective-correct interpolation.
#[derive(Debug, Clone, Copy)]
pub struct Projected {
    pub pixel: Point2<f64>,
    pub depth: f64,
    pub inv_w: f64,
}

impl Camera {
    /// Looks at the mesh bounds from +Z, turned by `yaw_deg` about +Y (positive turns the face to
    /// the viewer's right), fitting the bounds' central `fill` fraction into the picture.
    pub fn framing(
        lo: Point3<f64>,
        hi: Point3<f64>,
        yaw_deg: f64,
        width: usize,
        height: usize,
        fill: f64,
    ) -> Camera {
        let rotation = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians());
        let centre = Point3::from((lo.coords + hi.coords) / 2.0);
        let extent = hi - lo;
        let horizontal = extent.x.max(extent.z);
        let scale = (width as f64 / horizontal).min(height as f64 / extent.y.max(1e-9)) * fill;
        Camera {
            rotation,
            centre,
            pixels_per_metre: scale,
            width,
            height,
            eye_distance_m: f64::INFINITY,
        }
    }

    /// Looks at `centre` from +Z turned by `yaw_deg` about +Y, `pixels_per_metre` at the
    /// centre's depth, `width` × `height` pixels, orthographic until [`Camera::with_perspective`].
    pub fn centred(
        centre: Point3<f64>,
        yaw_deg: f64,
        pixels_per_metre: f64,
        width: usize,
        height: usize,
    ) -> Camera {
        Camera {
            rotation: Rotation3::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians()),
            centre,
            pixels_per_metre,
            width,
            height,
            eye_distance_m: f64::INFINITY,
        }
    }

    /// A world vector in the camera's frame (x right, y up, z toward the viewer).
    pub fn to_camera(&self, vector: Vector3<f64>) -> Vector3<f64> {
        self.rotation * vector
    }

    /// A direction in the camera's frame (x right, y up, z toward the viewer) in the world.
    pub fn to_world(&self, direction: Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse() * direction
    }

    /// The same framing seen from an eye `eye_distance_m` in front of the centre (the centre's
    /// plane keeps its scale).
    pub fn with_perspective(self, eye_distance_m: f64) -> Camera {
        Camera {
            eye_distance_m,
            ..self
        }
    }

    /// Pixel position and depth of a world point.
    pub fn project(&self, p: Point3<f64>) -> (Point2<f64>, f64) {
        let q = self.project_full(p);
        (q.pixel, q.depth)
    }

    pub fn project_full(&self, p: Point3<f64>) -> Projected {
        let q = self.rotation * (p - self.centre);
        let (factor, depth, inv_w) = if self.eye_distance_m.is_finite() {
            let w = (self.eye_distance_m - q.z).max(1e-9);
            (self.eye_distance_m / w, 1.0 / w, 1.0 / w)
        } else {
            (1.0, q.z, 1.0)
        };
        Projected {
            pixel: Point2::new(
                self.width as f64 / 2.0 + q.x * self.pixels_per_metre * factor,
                self.height as f64 / 2.0 - q.y * self.pixels_per_metre * factor,
            ),
            depth,
            inv_w,
        }
    }

    /// The direction from `p` toward the eye (the view direction for specular light).
    pub fn toward_eye(&self, p: Point3<f64>) -> Vector3<f64> {
        if self.eye_distance_m.is_finite() {
            let eye = self.centre + self.toward_viewer() * self.eye_distance_m;
            (eye - p)
                .try_normalize(0.0)
                .unwrap_or_else(|| self.toward_viewer())
        } else {
            self.toward_viewer()
        }
    }

    /// The direction toward the camera, in world coordinates.
    pub fn toward_viewer(&self) -> Vector3<f64> {
        self.rotation.inverse() * Vector3::z()
    }

    pub fn scaled(&self, factor: usize) -> Camera {
        Camera {
            pixels_per_metre: self.pixels_per_metre * factor as f64,
            width: self.width * factor,
            height: self.height * factor,
            ..*self
        }
    }
}

/// What a fragment needs to shade itself: barycentric weights in its triangle (perspective
/// corrected), and its pixel.
pub struct Fragment {
    pub triangle: usize,
    pub weights: [f64; 3],
    pub x: usize,
    pub y: usize,
}

impl Canvas {
    pub fn new(width: usize, height: usize, background: [f32; 3]) -> Canvas {
        Canvas {
            width,
            height,
            color: vec![background; width * height],
            depth: vec![f64::NEG_INFINITY; width * height],
        }
    }

    /// Draws triangles `corners[t]` (world positions) front to back with the z-buffer; `shade`
    /// gives each covered pixel's colour. A pixel is covered when its centre lies inside the
    /// triangle or on a left/top edge (the usual fill rule, so shared edges are drawn once).
    pub fn draw_triangles(
        &mut self,
        camera: &Camera,
        corners: &[[Point3<f64>; 3]],
        mut shade: impl FnMut(&Fragment) -> [f32; 3],
    ) {
        for (t, triangle) in corners.iter().enumerate() {
            let projected = triangle.map(|p| camera.project_full(p));
            let [a, b, c] = projected.map(|q| q.pixel);
            let [za, zb, zc] = projected.map(|q| q.depth);
            let inv_w = projected.map(|q| q.inv_w);
            let (width, height) = (self.width, self.height);
            for_each_covered_pixel([a, b, c], width, height, |x, y, w| {
                let z = w[0] * za + w[1] * zb + w[2] * zc;
                let k = y * width + x;
                if z <= self.depth[k] {
                    return;
                }
                self.depth[k] = z;
                let weighted = [w[0] * inv_w[0], w[1] * inv_w[1], w[2] * inv_w[2]];
                let sum = weighted[0] + weighted[1] + weighted[2];
                self.color[k] = shade(&Fragment {
                    triangle: t,
                    weights: weighted.map(|x| x / sum),
                    x,
                    y,
                });
            });
        }
    }

    /// The nearest fragment of `corners` at every pixel (row-major; `None` where none covers
    /// it): the visibility pass of a deferred renderer, which then shades each pixel once.
    pub fn visible_fragments(
        &mut self,
        camera: &Camera,
        corners: &[[Point3<f64>; 3]],
    ) -> Vec<Option<(u32, [f32; 3])>> {
        let mut visible = vec![None; self.width * self.height];
        let width = self.width;
        self.draw_triangles(camera, corners, |f| {
            visible[f.y * width + f.x] = Some((f.triangle as u32, f.weights.map(|w| w as f32)));
            [0.0; 3]
        });
        visible
    }

    /// Fills every pixel's colour from `shade(x, y, state)`, in `block`×`block` tiles (the
    /// supersamples of one output pixel), block rows in parallel: `state` starts as
    /// `S::default()` in each tile and passes through its pixels in row-major order, so a tile
    /// can share work among its pixels; each tile is its own pure function, so the result does
    /// not depend on the thread count. The canvas's sides are multiples of `block`.
    pub fn par_shade_blocks<S: Default>(
        &mut self,
        block: usize,
        shade: impl Fn(usize, usize, &mut S) -> Option<[f32; 3]> + Sync,
    ) {
        use rayon::prelude::*;
        let width = self.width;
        assert!(
            block > 0 && width.is_multiple_of(block) && self.height.is_multiple_of(block),
            "canvas {}×{} is not made of {block}×{block} tiles",
            width,
            self.height
        );
        self.color
            .par_chunks_mut(width * block)
            .enumerate()
            .for_each(|(tile_row, rows)| {
                for tile_x in 0..width / block {
                    let mut state = S::default();
                    for dy in 0..block {
                        for dx in 0..block {
                            let (x, y) = (tile_x * block + dx, tile_row * block + dy);
                            if let Some(colour) = shade(x, y, &mut state) {
                                rows[dy * width + x] = colour;
                            }
                        }
                    }
                }
            });
    }

    /// Draws segments over everything (no depth test), `radius_px` thick.
    pub fn draw_segments(
        &mut self,
        camera: &Camera,
        segments: &[[Point3<f64>; 2]],
        color: [f32; 3],
        radius_px: f64,
    ) {
        for [p, q] in segments {
            let (a, _) = camera.project(*p);
            let (b, _) = camera.project(*q);
            let length = (b - a).norm();
            let steps = (length * 2.0).ceil().max(1.0) as usize;
            for s in 0..=steps {
                let c = a + (b - a) * (s as f64 / steps as f64);
                let r = radius_px.ceil() as isize;
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (x, y) = (c.x.floor() as isize + dx, c.y.floor() as isize + dy);
                        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
                            continue;
                        }
                        let centre = Point2::new(x as f64 + 0.5, y as f64 + 0.5);
                        if (centre - c).norm() <= radius_px {
                            self.color[y as usize * self.width + x as usize] = color;
                        }
                    }
                }
            }
        }
    }

    /// Averages `factor`×`factor` blocks into an 8-bit sRGB image.
    pub fn downsample(&self, factor: usize) -> RgbImage {
        let (w, h) = (self.width / factor, self.height / factor);
        let mut out = RgbImage::new(w as u32, h as u32);
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0.0f32; 3];
                for dy in 0..factor {
                    for dx in 0..factor {
                        let c = self.color[(y * factor + dy) * self.width + x * factor + dx];
                        for k in 0..3 {
                            sum[k] += c[k];
                        }
                    }
                }
                let n = (factor * factor) as f32;
                out.put_pixel(x as u32, y as u32, Rgb(sum.map(|s| encode_srgb(s / n))));
            }
        }
        out
    }
}

/// Calls `f(x, y, weights)` for every pixel of a `width` × `height` grid whose centre lies in
/// the triangle with pixel-space corners `corners` (barycentric weights in screen space), by
/// the top-left fill rule: a pixel on an edge shared by two triangles belongs to one of them.
pub(crate) fn for_each_covered_pixel(
    [a, b, c]: [Point2<f64>; 3],
    width: usize,
    height: usize,
    mut f: impl FnMut(usize, usize, [f64; 3]),
) {
    let area = (b - a).perp(&(c - a));
    if area.abs() < 1e-12 {
        return;
    }
    let x0 = a.x.min(b.x).min(c.x).floor().max(0.0) as usize;
    let x1 = (a.x.max(b.x).max(c.x).ceil().max(0.0) as usize).min(width);
    let y0 = a.y.min(b.y).min(c.y).floor().max(0.0) as usize;
    let y1 = (a.y.max(b.y).max(c.y).ceil().max(0.0) as usize).min(height);
    for y in y0..y1 {
        for x in x0..x1 {
            let p = Point2::new(x as f64 + 0.5, y as f64 + 0.5);
            let w = [
                (c - b).perp(&(p - b)) / area,
                (a - c).perp(&(p - c)) / area,
                (b - a).perp(&(p - a)) / area,
            ];
            if inside(w, [a, b, c], area) {
                f(x, y, w);
            }
        }
    }
}

/// Top-left fill rule: inside, or on an edge that is a top or a left edge.
fn inside(w: [f64; 3], [a, b, c]: [Point2<f64>; 3], area: f64) -> bool {
    let edges = [(b, c), (c, a), (a, b)];
    w.iter().zip(edges).all(|(&wk, (p, q))| {
        if wk > 0.0 {
            return true;
        }
        if wk < 0.0 {
            return false;
        }
        let d = if area > 0.0 { q - p } else { p - q };
        // In image coordinates (y down) with this orientation, a top edge is horizontal going
        // left and a left edge goes up.
        (d.y == 0.0 && d.x < 0.0) || d.y < 0.0
    })
}

pub fn decode_srgb(v: u8) -> f32 {
    let c = v as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

pub fn encode_srgb(linear: f32) -> u8 {
    let c = linear.clamp(0.0, 1.0);
    let s = if c <= 0.0031308 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// A colour texture in linear RGB, sampled bilinearly with OBJ texture coordinates (v up).
pub struct Texture {
    width: usize,
    height: usize,
    texels: Vec<[f32; 3]>,
}

impl Texture {
    pub fn load(path: &Path) -> Result<Texture, image::ImageError> {
        let rgb = image::open(path)?.to_rgb8();
        let (width, height) = (rgb.width() as usize, rgb.height() as usize);
        let lut: Vec<f32> = (0..=255u8).map(decode_srgb).collect();
        let texels = rgb.pixels().map(|p| p.0.map(|c| lut[c as usize])).collect();
        Ok(Texture {
            width,
            height,
            texels,
        })
    }

    pub fn sample(&self, uv: Point2<f64>) -> [f32; 3] {
        let cell = BilinearCell::at(uv, self.width, self.height);
        let (x0, y0, x1, y1) = (cell.x0, cell.y0, cell.x1, cell.y1);
        let (fx, fy) = (cell.fx as f32, cell.fy as f32);
        let at = |x: usize, y: usize| self.texels[y * self.width + x];
        std::array::from_fn(|k| {
            let top = at(x0, y0)[k] * (1.0 - fx) + at(x1, y0)[k] * fx;
            let bottom = at(x0, y1)[k] * (1.0 - fx) + at(x1, y1)[k] * fx;
            top * (1.0 - fy) + bottom * fy
        })
    }
}

/// The four texels around `uv` on a `width` × `height` grid (row 0 at v = 1, texel centres at
/// half-integers) and the weights between them: what every bilinear lookup here shares.
pub(crate) struct BilinearCell {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
    pub fx: f64,
    pub fy: f64,
}

impl BilinearCell {
    pub fn at(uv: Point2<f64>, width: usize, height: usize) -> BilinearCell {
        let x = (uv.x * width as f64 - 0.5).clamp(0.0, (width - 1) as f64);
        let y = ((1.0 - uv.y) * height as f64 - 0.5).clamp(0.0, (height - 1) as f64);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        BilinearCell {
            x0,
            y0,
            x1: (x0 + 1).min(width - 1),
            y1: (y0 + 1).min(height - 1),
            fx: x - x0 as f64,
            fy: y - y0 as f64,
        }
    }
}

/// Writes a PNG atomically (temporary file, then rename).
pub fn write_png(path: &Path, image: &RgbImage) -> std::io::Result<()> {
    let bytes = encode_png(
        image.as_raw(),
        image.width(),
        image.height(),
        image::ExtendedColorType::Rgb8,
    );
    crate::record::write_file_atomically(path, &bytes)
}

/// Pixels of `colour` (16-bit samples in native byte order) as PNG bytes, with the image
/// crate's fast deflate and adaptive filtering. zlib level 6 would leave the rendered pictures a
/// tenth smaller and the strips (much flat background) a third of their size, but costs about
/// 25 times the encoding time (11 s against 0.4 s for five of the default run's pictures): more
/// than the render of some of them, for a file 3 % smaller.
pub fn encode_png(
    pixels: &[u8],
    width: u32,
    height: u32,
    colour: image::ExtendedColorType,
) -> Vec<u8> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::ImageEncoder;
    let mut bytes = Vec::new();
    PngEncoder::new_with_quality(&mut bytes, CompressionType::Fast, FilterType::Adaptive)
        .write_image(pixels, width, height, colour)
        .expect("encoding a PNG into memory cannot fail");
    bytes
}

//! Texture layers in the face's UV space (§4 of the paper): base colour, wrinkle height (bump),
//! furrow shading and age colour, on a square grid of texels (row 0 at v = 1, as images are).
//!
//! **Wrinkle lines** come from the simulation (the plasticity stage's
//! [`crate::plasticity::lines`]: streamlines perpendicular to the life's compression, where the
//! permanent depth is); [`super::wrinkles`] draws them into the height layer.
//! **Profile**: a furrow of depth A and half-width w: h(x) = −A·½(1 + cos(π·x/w)) for |x| < w,
//! 0 elsewhere ([`furrow_profile`]). Height is 0 wherever no wrinkle line runs.

use super::pigment::{self, SkinMap};
use super::Texture;
use nalgebra::{Point2, Point3, Vector2, Vector3};

/// A square grid of texels over UV [0, 1]², row 0 at v = 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer<T> {
    pub resolution: usize,
    pub texels: Vec<T>,
}

impl<T: Copy> Layer<T> {
    pub fn filled(resolution: usize, value: T) -> Layer<T> {
        Layer {
            resolution,
            texels: vec![value; resolution * resolution],
        }
    }

    /// The UV coordinate of texel (x, y)'s centre.
    pub fn texel_uv(&self, x: usize, y: usize) -> Point2<f64> {
        texel_uv(self.resolution, x, y)
    }
}

/// The UV coordinate of texel (x, y)'s centre on a `resolution`² grid (row 0 at v = 1).
pub fn texel_uv(resolution: usize, x: usize, y: usize) -> Point2<f64> {
    let r = resolution as f64;
    Point2::new((x as f64 + 0.5) / r, 1.0 - (y as f64 + 0.5) / r)
}

impl<T: Copy + Send> Layer<T> {
    /// A layer whose texel (x, y) is `value(x, y)`, rows in parallel (each texel its own pure
    /// function, so the layer does not depend on the thread count).
    pub fn par_from_fn(resolution: usize, value: impl Fn(usize, usize) -> T + Sync) -> Layer<T> {
        use rayon::prelude::*;
        let rows: Vec<Vec<T>> = (0..resolution)
            .into_par_iter()
            .map(|y| (0..resolution).map(|x| value(x, y)).collect())
            .collect();
        Layer {
            resolution,
            texels: rows.concat(),
        }
    }
}

impl Layer<f32> {
    /// Bilinear sample at `uv` (clamped to the grid).
    pub fn sample(&self, uv: Point2<f64>) -> f64 {
        let r = self.resolution;
        let super::BilinearCell {
            x0,
            y0,
            x1,
            y1,
            fx,
            fy,
        } = super::BilinearCell::at(uv, r, r);
        let at = |x: usize, y: usize| self.texels[y * r + x] as f64;
        let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
        let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// ∂h/∂u and ∂h/∂v at `uv` by central differences one texel apart (per unit of UV).
    pub fn gradient_uv(&self, uv: Point2<f64>) -> (f64, f64) {
        let step = 1.0 / self.resolution as f64;
        let du = Vector2::new(step, 0.0);
        let dv = Vector2::new(0.0, step);
        (
            (self.sample(uv + du) - self.sample(uv - du)) / (2.0 * step),
            (self.sample(uv + dv) - self.sample(uv - dv)) / (2.0 * step),
        )
    }
}

impl Layer<[f32; 3]> {
    pub fn sample(&self, uv: Point2<f64>) -> [f32; 3] {
        let r = self.resolution;
        let cell = super::BilinearCell::at(uv, r, r);
        let (x0, y0, x1, y1) = (cell.x0, cell.y0, cell.x1, cell.y1);
        let (fx, fy) = (cell.fx as f32, cell.fy as f32);
        let at = |x: usize, y: usize| self.texels[y * r + x];
        std::array::from_fn(|k| {
            let top = at(x0, y0)[k] * (1.0 - fx) + at(x1, y0)[k] * fx;
            let bottom = at(x0, y1)[k] * (1.0 - fx) + at(x1, y1)[k] * fx;
            top * (1.0 - fy) + bottom * fy
        })
    }
}

/// Calls `f(x, y, weights)` for every texel whose centre lies in the UV triangle `uv` (the
/// rasterizer's fill rule, so a texel on a shared edge belongs to one triangle).
pub fn for_each_texel(
    uv: [Point2<f64>; 3],
    resolution: usize,
    mut f: impl FnMut(usize, usize, [f64; 3]),
) {
    let r = resolution as f64;
    let pixels = uv.map(|p| Point2::new(p.x * r, (1.0 - p.y) * r));
    super::for_each_covered_pixel(pixels, resolution, resolution, &mut f);
}

/// The 3D gradient (in the triangle's plane) of a function linear over the triangle with corner
/// values `f`, per metre; `None` for a degenerate triangle.
pub fn surface_gradient(p: [Point3<f64>; 3], f: [f64; 3]) -> Option<Vector3<f64>> {
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let (g11, g12, g22) = (e1.dot(&e1), e1.dot(&e2), e2.dot(&e2));
    let det = g11 * g22 - g12 * g12;
    if det <= 1e-30 * g11 * g22 {
        return None;
    }
    let (d1, d2) = (f[1] - f[0], f[2] - f[0]);
    let a = (g22 * d1 - g12 * d2) / det;
    let b = (g11 * d2 - g12 * d1) / det;
    Some(e1 * a + e2 * b)
}

/// The furrow's cross profile at distance `x_m` from its line: 1 on the line, 0 beyond `half`.
pub fn furrow_profile(x_m: f64, half_width_m: f64) -> f64 {
    let x = x_m.abs() / half_width_m;
    if x >= 1.0 {
        0.0
    } else {
        0.5 * (1.0 + (std::f64::consts::PI * x).cos())
    }
}

/// Which layers go into the colour, and how strongly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourLayers {
    /// Furrows darken the base by up to this fraction (at `FURROW_FULL_M` deep).
    pub furrow_darkening: f64,
    /// Uneven tone with age.
    pub age_tone: bool,
    /// Age spots (solar lentigines).
    pub age_spots: bool,
}

/// Furrow depth at which the furrow shading is full, m.
pub const FURROW_FULL_M: f64 = 0.2e-3;

/// A deterministic hash of a lattice point to [0, 1) (splitmix64).
fn hash01(x: i64, y: i64, seed: u64) -> f64 {
    let mut z = (x as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(seed.wrapping_mul(0x1656_67B1_9E37_79F9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1) with `cells` lattice cells across UV.
fn value_noise(uv: Point2<f64>, cells: f64, seed: u64) -> f64 {
    let (x, y) = (uv.x * cells, uv.y * cells);
    let (ix, iy) = (x.floor(), y.floor());
    let (fx, fy) = (x - ix, y - iy);
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (smooth(fx), smooth(fy));
    let (ix, iy) = (ix as i64, iy as i64);
    let n00 = hash01(ix, iy, seed);
    let n10 = hash01(ix + 1, iy, seed);
    let n01 = hash01(ix, iy + 1, seed);
    let n11 = hash01(ix + 1, iy + 1, seed);
    let top = n00 + (n10 - n00) * sx;
    let bottom = n01 + (n11 - n01) * sx;
    top + (bottom - top) * sy
}

/// Procedural skin, linear RGB: a base tone, blotchy redness and dark pores.
fn procedural_skin(uv: Point2<f64>) -> [f32; 3] {
    let base = [0.60f64, 0.44, 0.37];
    let blotch = value_noise(uv, 9.0, 1) - 0.5;
    let fine = value_noise(uv, 60.0, 2) - 0.5;
    let pore = value_noise(uv, 420.0, 3);
    let pore_dark = if pore > 0.82 {
        0.10 * (pore - 0.82) / 0.18
    } else {
        0.0
    };
    let shade = 1.0 + 0.06 * fine - pore_dark;
    [
        (base[0] * (1.0 + 0.08 * blotch) * shade) as f32,
        (base[1] * (1.0 - 0.04 * blotch) * shade) as f32,
        (base[2] * (1.0 - 0.04 * blotch) * shade) as f32,
    ]
}

/// The base colour: the face's texture resampled, or procedural skin without one.
pub fn base_colour(texture: Option<&Texture>, resolution: usize) -> Layer<[f32; 3]> {
    Layer::par_from_fn(resolution, |x, y| {
        let uv = texel_uv(resolution, x, y);
        match texture {
            Some(t) => t.sample(uv),
            None => procedural_skin(uv),
        }
    })
}

/// How much the age layers show at `age_years`: 0 up to 30, rising to 1 at 80.
pub fn age_strength(age_years: f64) -> f64 {
    ((age_years - 30.0) / 50.0).clamp(0.0, 1.0)
}

/// The albedo: the base with the furrows darkened and the age layers over it (see
/// [`super::pigment`]): a sallower, less even tone and lentigines on the face, sized on the skin
/// through `skin`'s metric.
pub fn compose_albedo(
    base: &Layer<[f32; 3]>,
    height: &Layer<f32>,
    layers: &ColourLayers,
    age_years: f64,
    skin: &SkinMap,
) -> Layer<[f32; 3]> {
    let r = base.resolution;
    let strength = age_strength(age_years);
    let spots = if layers.age_spots && strength > 0.0 {
        let found = pigment::lentigines(skin, age_years);
        Some(pigment::lentigo_layer(skin, &found))
    } else {
        None
    };
    Layer::par_from_fn(r, |x, y| {
        let k = y * r + x;
        let uv = base.texel_uv(x, y);
        let mut c = base.texels[k].map(f64::from);
        let depth = -(height.sample(uv));
        let furrow = 1.0 - layers.furrow_darkening * (depth / FURROW_FULL_M).clamp(0.0, 1.0);
        for v in &mut c {
            *v *= furrow;
        }
        let face = skin.face_weight[k] as f64;
        if layers.age_tone && strength > 0.0 {
            // Older skin is a little darker, yellower and less red (its dermal vessels thin
            // out), and less even: greyer toward its luminance, blue and red lowered against
            // green, more so on the sun-exposed face (see `pigment`).
            let exposure = strength * (0.5 + 0.5 * face);
            let luminance = 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
            for v in &mut c {
                *v += 0.15 * exposure * (luminance - *v);
            }
            pigment::darken_toward(&mut c, pigment::AGED_TONE_TINT, exposure);
            if let Some(p) = skin.positions_m[k] {
                let blotch = pigment::mottle(p) * strength * face;
                pigment::darken_toward(&mut c, pigment::MOTTLE_TINT, 0.7 * blotch);
                let flush = skin.flush_weight[k] as f64 * strength;
                let threads = pigment::telangiectasia(p);
                pigment::darken_toward(
                    &mut c,
                    pigment::REDNESS_TINT,
                    flush * (0.12 + 0.8 * threads),
                );
            }
        }
        if let Some(spots) = &spots {
            pigment::darken_toward(&mut c, pigment::LENTIGO_TINT, spots.texels[k] as f64);
        }
        c.map(|v| v as f32)
    })
}

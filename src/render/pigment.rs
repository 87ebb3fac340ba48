//! Skin colour that ages: the texture layers' metric, the sun-exposed face, solar lentigines and
//! uneven pigmentation, all placed in metres on the skin.
//!
//! **Metric.** Every texel of the UV layers knows the rest position it shows and its side on the
//! skin in metres: √(3D area / UV area) of the triangle that covers it, over the resolution
//! ([`SkinMap`]). Sizes below are metres on the skin, never texture units, so a spot is as large
//! on a face whose UV chart is cramped as on one whose chart is generous.
//!
//! **Where.** Lentigines and mottling grow on sun-exposed facial skin: [`FaceRegion`] is an oval
//! in the face's own frame spanned by its feature points (face sides, chin, forehead), in front
//! of the ears, and ends a centimetre above the forehead point (the hairline), so the scalp, ears
//! and neck keep their tone. Within it the sun's exposure is full from the cheekbones up
//! (forehead, temples, cheeks) and falls to 35 % toward the chin ([`FaceRegion::sun_exposure`]).
//! Without those feature points the whole surface counts as face.
//!
//! **Lentigines** (solar lentigines: flat brown macules, 2–10 mm, more with age and exposure).
//! Candidates sit one per UV cell of [`LENTIGO_CELLS`]² at a hashed place; a candidate becomes a
//! spot with probability density × the cell's area on the skin × the face weight × the sun
//! exposure there, so the spots per square metre of skin do not depend on the chart. Density rises with age; a spot
//! present at one age is present at every later age (same hash, rising threshold). Diameter is
//! log-normal (median [`LENTIGO_MEDIAN_DIAMETER_M`], σ = 0.45 in ln), clamped so the spot stays
//! within its neighbouring cells. A texel's distance to a spot is measured in 3D between rest
//! positions. Spots are irregular, as solar lentigines are: drawn out along a hashed direction
//! (long to short axis 1 to 2.2, same area), their outline roughened by two octaves of noise
//! scaled to the spot (±40 %), their darkness uneven inside (±25 %).
//!
//! **Tone.** With [`super::layers::age_strength`]: a sallower, less saturated tone, blotchy
//! hyperpigmentation (value noise at 7 and 2.5 mm) on the face, and on the cheeks and nose
//! ([`FaceRegion::flush_weight`]) a diffuse redness with fine threads of telangiectasia (the
//! thin level set of value noise at 2.5 mm, in patches of 6 mm: [`telangiectasia`]).
//!
//! Everything is a pure function of lattice hashes ([`super::noise`]): deterministic.

use super::layers::{for_each_texel, Layer};
use super::noise::{hash3, normal_deviate, smoothstep, value_noise3, value_noise3_vector};
use crate::mesh::FaceMesh;
use nalgebra::{Point2, Point3, Vector3};

/// Each texel's rest position on the skin and its size there.
#[derive(Debug, Clone, PartialEq)]
pub struct SkinMap {
    pub resolution: usize,
    /// The rest position a texel shows; `None` where no triangle's UV image covers it.
    pub positions_m: Vec<Option<Point3<f64>>>,
    /// The side of a texel on the skin, m (0 where uncovered).
    pub texel_m: Vec<f64>,
    /// How much a texel belongs to the sun-exposed face, 0 to 1.
    pub face_weight: Vec<f32>,
    /// How much a texel lies where the face flushes with age (cheeks, nose), 0 to 1.
    pub flush_weight: Vec<f32>,
    /// How exposed to the sun a texel's skin is ([`FaceRegion::sun_exposure`]; 1 without one).
    pub sun_exposure: Vec<f32>,
}

impl SkinMap {
    pub fn new(mesh: &FaceMesh, region: Option<&FaceRegion>, resolution: usize) -> SkinMap {
        let n = resolution * resolution;
        let mut positions_m = vec![None; n];
        let mut texel_m = vec![0.0; n];
        for (t, tri) in mesh.triangle_vertices.iter().enumerate() {
            let p = tri.map(|v| mesh.vertex_positions_m[v.index()]);
            let uv = mesh.corner_texcoords[t];
            let area_m2 = 0.5 * (p[1] - p[0]).cross(&(p[2] - p[0])).norm();
            let area_uv = 0.5 * (uv[1] - uv[0]).perp(&(uv[2] - uv[0])).abs();
            if area_uv <= 0.0 {
                continue;
            }
            let side_m = (area_m2 / area_uv).sqrt() / resolution as f64;
            for_each_texel(uv, resolution, |x, y, w| {
                let k = y * resolution + x;
                positions_m[k] = Some(Point3::from(
                    p[0].coords * w[0] + p[1].coords * w[1] + p[2].coords * w[2],
                ));
                texel_m[k] = side_m;
            });
        }
        let face_weight = positions_m
            .iter()
            .map(|p| match (p, region) {
                (None, _) => 0.0,
                (Some(_), None) => 1.0,
                (Some(p), Some(r)) => r.weight(*p) as f32,
            })
            .collect();
        let flush_weight = positions_m
            .iter()
            .map(|p| match (p, region) {
                (Some(p), Some(r)) => r.flush_weight(*p) as f32,
                _ => 0.0,
            })
            .collect();
        let sun_exposure = positions_m
            .iter()
            .map(|p| match (p, region) {
                (Some(p), Some(r)) => r.sun_exposure(*p) as f32,
                _ => 1.0,
            })
            .collect();
        SkinMap {
            resolution,
            positions_m,
            texel_m,
            face_weight,
            flush_weight,
            sun_exposure,
        }
    }

    fn texel_of(&self, uv: Point2<f64>) -> Option<usize> {
        let r = self.resolution as f64;
        let (x, y) = (uv.x * r, (1.0 - uv.y) * r);
        if !(0.0..r).contains(&x) || !(0.0..r).contains(&y) {
            return None;
        }
        Some(y as usize * self.resolution + x as usize)
    }
}

/// The sun-exposed face: an oval in the face's frame (lateral, up, forward) from its feature
/// points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceRegion {
    centre_m: Point3<f64>,
    lateral: Vector3<f64>,
    up: Vector3<f64>,
    forward: Vector3<f64>,
    half_width_m: f64,
    top_m: f64,
    bottom_m: f64,
    /// The nose tip's height above the centre (along `up`), m.
    nose_up_m: f64,
    nose_m: Point3<f64>,
    /// Skin the sun reaches little: under each brow (the upper lids) and the lips.
    sheltered: [Option<Shelter>; 3],
}

/// An oval of the face (in its lateral and up directions, about `centre_m`) the sun reaches
/// little: fully sheltered within 60 % of its half-axes, open again beyond them.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Shelter {
    centre_m: Point3<f64>,
    half_lateral_m: f64,
    half_up_m: f64,
}

/// How much of the sun a sheltered oval takes away at its middle.
const SHELTERED_SHARE: f64 = 0.85;

/// How far above the forehead feature point (MediaPipe's landmark 10, at the hairline) the face
/// still counts as face, m.
const ABOVE_FOREHEAD_M: f64 = 0.010;

impl FaceRegion {
    /// From the feature points `face side` (right and left), `chin`, `forehead` and `nose_tip`
    /// at their rest positions; `None` if one is missing or they are degenerate.
    pub fn from_features(points: &[(String, Point3<f64>)]) -> Option<FaceRegion> {
        let get = |name: &str| points.iter().find(|(n, _)| n == name).map(|(_, p)| *p);
        let (right, left) = (get("right_face_side")?, get("left_face_side")?);
        let (chin, forehead, nose) = (get("chin")?, get("forehead")?, get("nose_tip")?);
        let lateral = (left - right).try_normalize(1e-9)?;
        let rise = forehead - chin;
        let up = (rise - lateral * rise.dot(&lateral)).try_normalize(1e-9)?;
        let centre_m = Point3::from((left.coords + right.coords) / 2.0);
        let mut forward = lateral.cross(&up);
        if forward.dot(&(nose - centre_m)) < 0.0 {
            forward = -forward;
        }
        Some(FaceRegion {
            centre_m,
            lateral,
            up,
            forward,
            half_width_m: 0.5 * (left - right).norm(),
            top_m: (forehead - centre_m).dot(&up) + ABOVE_FOREHEAD_M,
            bottom_m: (chin - centre_m).dot(&up),
            nose_up_m: (nose - centre_m).dot(&up),
            nose_m: nose,
            sheltered: [
                Shelter::under_brow(&get, "right", up),
                Shelter::under_brow(&get, "left", up),
                Shelter::lips(&get, up),
            ],
        })
    }

    /// The face's lateral direction, from its right side to its left.
    pub fn lateral(&self) -> Vector3<f64> {
        self.lateral
    }

    /// 1 on the face, 0 off it, smooth over the last 15 % of the oval and the 2 cm in front of
    /// the face sides' plane.
    pub fn weight(&self, p: Point3<f64>) -> f64 {
        let d = p - self.centre_m;
        let (x, y, z) = (d.dot(&self.lateral), d.dot(&self.up), d.dot(&self.forward));
        let vertical = if y > 0.0 { self.top_m } else { -self.bottom_m };
        let r = ((x / self.half_width_m).powi(2) + (y / vertical.max(1e-6)).powi(2)).sqrt();
        (1.0 - smoothstep(0.85, 1.0, r)) * smoothstep(-0.005, 0.015, z)
    }

    /// How exposed to the sun the face is at `p`, 0.05 to 1: fully from the cheekbones up
    /// (forehead, temples, cheeks, nose), less toward the chin, which the brow and nose do not
    /// shade but which faces down, away from the sky (down to 35 %), and little under the brows
    /// (the upper lids, in the brow's shade) and on the lips (15 % at their middle), where
    /// solar lentigines are rare.
    pub fn sun_exposure(&self, p: Point3<f64>) -> f64 {
        let y = (p - self.centre_m).dot(&self.up) / (-self.bottom_m).max(1e-6);
        let open = 0.35 + 0.65 * smoothstep(-0.6, -0.1, y);
        let shade = self
            .sheltered
            .iter()
            .flatten()
            .map(|s| s.cover(p, self.lateral, self.up))
            .fold(0.0, f64::max);
        open * (1.0 - SHELTERED_SHARE * shade)
    }

    /// Where the face flushes with age (diffuse redness and telangiectasia): the cheeks, beside
    /// and a little below the nose tip's height, and the nose; 0 to 1, times the face weight.
    pub fn flush_weight(&self, p: Point3<f64>) -> f64 {
        let d = p - self.centre_m;
        let (x, y) = (d.dot(&self.lateral), d.dot(&self.up));
        let sigma = 0.22 * self.half_width_m;
        let cheek_x = x.abs() - 0.45 * self.half_width_m;
        let cheek_y = y - 0.6 * self.nose_up_m;
        let cheek = (-(cheek_x * cheek_x + cheek_y * cheek_y) / (2.0 * sigma * sigma)).exp();
        let nose_sigma = 0.16 * self.half_width_m;
        let nose = (-(p - self.nose_m).norm_squared() / (2.0 * nose_sigma * nose_sigma)).exp();
        cheek.max(nose) * self.weight(p)
    }
}

impl Shelter {
    /// The upper lid on `side` ("right" or "left"): between the eye and the middle of the brow,
    /// as wide as the eye and a little more; `None` without those feature points.
    fn under_brow(
        get: &impl Fn(&str) -> Option<Point3<f64>>,
        side: &str,
        up: Vector3<f64>,
    ) -> Option<Shelter> {
        let inner = get(&format!("{side}_eye_inner"))?;
        let outer = get(&format!("{side}_eye_outer"))?;
        let brow = get(&format!("{side}_brow_middle"))?;
        let eye = Point3::from((inner.coords + outer.coords) / 2.0);
        let rise_m = (brow - eye).dot(&up).abs();
        Some(Shelter {
            centre_m: eye + (brow - eye) * 0.5,
            half_lateral_m: 0.7 * (outer - inner).norm(),
            half_up_m: 0.75 * rise_m.max(5e-3),
        })
    }

    /// The lips: between the mouth corners, from the upper lip's feature point to the lower
    /// one's and a little beyond.
    fn lips(get: &impl Fn(&str) -> Option<Point3<f64>>, up: Vector3<f64>) -> Option<Shelter> {
        let (right, left) = (get("right_mouth_corner")?, get("left_mouth_corner")?);
        let (upper, lower) = (get("upper_lip")?, get("lower_lip")?);
        Some(Shelter {
            centre_m: Point3::from((upper.coords + lower.coords) / 2.0),
            half_lateral_m: 0.6 * (left - right).norm(),
            half_up_m: (1.2 * (upper - lower).dot(&up).abs()).max(6e-3),
        })
    }

    /// 1 within 60 % of the oval's half-axes, 0 beyond them, smooth between (in the face's
    /// lateral and up directions; depth ignored, the oval being a patch of the skin).
    fn cover(&self, p: Point3<f64>, lateral: Vector3<f64>, up: Vector3<f64>) -> f64 {
        let d = p - self.centre_m;
        let x = d.dot(&lateral) / self.half_lateral_m;
        let y = d.dot(&up) / self.half_up_m;
        1.0 - smoothstep(0.6, 1.0, (x * x + y * y).sqrt())
    }
}

/// UV cells per side holding one lentigo candidate each.
pub const LENTIGO_CELLS: usize = 96;
/// How many cells around its own a texel looks for spots (a spot may reach this far).
const LENTIGO_SEARCH_CELLS: i64 = 2;
/// Median lentigo diameter (of a round spot of the same area), m.
pub const LENTIGO_MEDIAN_DIAMETER_M: f64 = 3.5e-3;
/// The range of lentigo diameters drawn, m (solar lentigines: 1 mm to beyond a centimetre; the
/// smallest drawn a little above 1 mm, its ragged outline covering less than its disc).
const LENTIGO_DIAMETER_RANGE_M: (f64, f64) = (1.5e-3, 14e-3);
/// Lentigines per square metre of fully exposed skin at 80.
const LENTIGO_DENSITY_AT_80_PER_M2: f64 = 2500.0;
/// Lobes a spot is the union of (its main body and the buds that make its outline irregular).
const LENTIGO_LOBES: usize = 4;

/// One solar lentigo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lentigo {
    pub centre_m: Point3<f64>,
    /// Its size: about the radius of a round spot of the same area, m.
    pub radius_m: f64,
    /// Its darkness, 0 to 1, at this age.
    pub opacity: f64,
    /// The direction it is drawn out along (unit; its part along the skin shows) and how far,
    /// the ratio of its long axis to its short, ≥ 1.
    pub elongation: (Vector3<f64>, f64),
    /// The lobes beside the main body: each one's offset from the centre (m) and radius (m).
    lobes: [(Vector3<f64>, f64); LENTIGO_LOBES - 1],
    seed: u64,
}

/// How far lentigines have developed at `age_years`: 0 up to 35, 1 at 80.
fn lentigo_onset(age_years: f64) -> f64 {
    ((age_years - 35.0) / 45.0).clamp(0.0, 1.0)
}

/// A unit vector from four hashes of cell (ix, iy) starting at `salt`.
fn hashed_direction(ix: i64, iy: i64, salt: u64) -> Vector3<f64> {
    let h = |k: u64| hash3(ix, iy, 0, salt + k);
    Vector3::new(
        normal_deviate(h(0), h(1)),
        normal_deviate(h(2), h(3)),
        normal_deviate(h(4), h(5)),
    )
    .try_normalize(1e-9)
    .unwrap_or_else(Vector3::x)
}

/// The lentigines at `age_years`, one optional per UV cell (row-major, cell row 0 at v = 0).
pub fn lentigines(skin: &SkinMap, age_years: f64) -> Vec<Option<Lentigo>> {
    let cells = LENTIGO_CELLS;
    let onset = lentigo_onset(age_years);
    let density = LENTIGO_DENSITY_AT_80_PER_M2 * onset.powf(1.5);
    let mut out = vec![None; cells * cells];
    if density <= 0.0 {
        return out;
    }
    let cell_uv = 1.0 / cells as f64;
    for cy in 0..cells {
        for cx in 0..cells {
            let (ix, iy) = (cx as i64, cy as i64);
            let centre_uv = Point2::new(
                (cx as f64 + hash3(ix, iy, 0, 21)) * cell_uv,
                (cy as f64 + hash3(ix, iy, 0, 22)) * cell_uv,
            );
            let Some(k) = skin.texel_of(centre_uv) else {
                continue;
            };
            let Some(centre_m) = skin.positions_m[k] else {
                continue;
            };
            // The cell's side on the skin, from the texel metric at the candidate.
            let cell_m = skin.texel_m[k] * skin.resolution as f64 * cell_uv;
            let exposure = skin.sun_exposure[k] as f64;
            let chance = density * cell_m * cell_m * skin.face_weight[k] as f64 * exposure;
            if hash3(ix, iy, 0, 23) >= chance.min(1.0) {
                continue;
            }
            let z = normal_deviate(hash3(ix, iy, 0, 24), hash3(ix, iy, 0, 25));
            let (smallest, largest) = LENTIGO_DIAMETER_RANGE_M;
            let diameter_m =
                (LENTIGO_MEDIAN_DIAMETER_M * (0.55 * z).exp()).clamp(smallest, largest);
            let ratio = 1.0 + 0.9 * hash3(ix, iy, 0, 27);
            // The texels of the cells around must see all of it: its farthest reach at most
            // 95 % of the cells searched beyond its own.
            let limit =
                0.95 * LENTIGO_SEARCH_CELLS as f64 * cell_m / (ratio.sqrt() * LENTIGO_REACH);
            let radius_m = (0.5 * diameter_m).min(limit);
            // Buds round the main body, 0.35–0.6 of its radius across, centred 0.45–0.75 of it
            // out: the union's outline is lobed, as a lentigo's "moth-eaten" border is.
            let lobes = std::array::from_fn(|j| {
                let salt = 100 + 10 * j as u64;
                let reach = 0.45 + 0.3 * hash3(ix, iy, 0, salt + 7);
                let size = 0.35 + 0.25 * hash3(ix, iy, 0, salt + 8);
                (
                    hashed_direction(ix, iy, salt) * (reach * radius_m),
                    size * radius_m,
                )
            });
            // Spots differ from each other: some pale tan, some dark brown.
            let opacity = (0.3 + 0.6 * hash3(ix, iy, 0, 26)) * (0.55 + 0.45 * onset);
            out[cy * cells + cx] = Some(Lentigo {
                centre_m,
                radius_m,
                opacity,
                elongation: (hashed_direction(ix, iy, 28), ratio),
                lobes,
                seed: 30 + (cy * cells + cx) as u64,
            });
        }
    }
    out
}

/// The farthest a spot's outline reaches from its centre, in radii of its drawn-out main body:
/// a bud's offset and radius (0.75 + 0.6), stretched by the border's roughening (+30 %) and
/// the domain warp (0.3), plus the soft rim's 10 %.
const LENTIGO_REACH: f64 = (0.75 + 0.6) * 1.3 + 0.3 + 0.1;

/// How much of spot `spot` covers the skin at `p`: 1 inside, 0 outside, over a soft rim of
/// 35 % of its radius. The spot is the union of its main body (drawn out along its axis, same
/// area) and its buds; the point is first displaced by smooth noise at 60 % of the radius (up to
/// 0.3 radii: the outline winds), and the outline is roughened by noise at 20 % of the radius
/// (±30 %: a ragged, moth-eaten border), so spots are irregular blotches rather than disks.
pub fn lentigo_shape(spot: &Lentigo, p: Point3<f64>) -> f64 {
    let r = spot.radius_m;
    let delta = p - spot.centre_m;
    if delta.norm() > LENTIGO_REACH * r * spot.elongation.1.sqrt() {
        return 0.0;
    }
    let warp = value_noise3_vector(p, 0.6 * r, spot.seed + 3);
    let delta = delta + Vector3::from(warp.map(|w| 0.6 * r * (w - 0.5)));
    let (axis, ratio) = spot.elongation;
    let along = delta.dot(&axis);
    let across2 = (delta.norm_squared() - along * along).max(0.0);
    // Semi-axes r·√ratio along, r/√ratio across: the area of the round spot.
    let body = (across2 * ratio + along * along / ratio).sqrt() / r;
    let nearest = spot
        .lobes
        .iter()
        .map(|(offset, radius)| (delta - offset).norm() / radius)
        .fold(body, f64::min);
    let border = 0.7 + 0.6 * value_noise3(p, 0.2 * r, spot.seed + 7919);
    1.0 - smoothstep(0.75 * border, 1.1 * border, nearest)
}

/// The spot's darkness at `p` where it covers the skin: mottled inside, 0.5 to 1.3 times its
/// opacity (two octaves of noise at 45 % and 15 % of its radius), as a lentigo's pigment is
/// uneven.
fn lentigo_darkness(spot: &Lentigo, p: Point3<f64>) -> f64 {
    let cover = lentigo_shape(spot, p);
    if cover <= 0.0 {
        return 0.0;
    }
    let r = spot.radius_m;
    let mottle = 0.6 * value_noise3(p, 0.45 * r, spot.seed + 104_729)
        + 0.4 * value_noise3(p, 0.15 * r, spot.seed + 15_485_863);
    let inside = 0.5 + 0.8 * smoothstep(0.25, 0.75, mottle);
    (spot.opacity * inside).min(1.0) * cover
}

/// Per texel, the darkness the lentigines give it (coverage × opacity, the darkest spot's).
pub fn lentigo_layer(skin: &SkinMap, spots: &[Option<Lentigo>]) -> Layer<f32> {
    lentigo_field(skin, spots, lentigo_darkness)
}

/// Per texel, the largest shape coverage of any lentigo (without its opacity): what the size
/// of a spot is read from.
pub fn lentigo_shape_layer(skin: &SkinMap, spots: &[Option<Lentigo>]) -> Layer<f32> {
    lentigo_field(skin, spots, lentigo_shape)
}

fn lentigo_field(
    skin: &SkinMap,
    spots: &[Option<Lentigo>],
    value: impl Fn(&Lentigo, Point3<f64>) -> f64 + Sync,
) -> Layer<f32> {
    let r = skin.resolution;
    if spots.iter().all(Option::is_none) {
        return Layer::filled(r, 0.0f32);
    }
    let cells = LENTIGO_CELLS as i64;
    let around = -LENTIGO_SEARCH_CELLS..=LENTIGO_SEARCH_CELLS;
    Layer::par_from_fn(r, |x, y| {
        let k = y * r + x;
        let Some(p) = skin.positions_m[k] else {
            return 0.0;
        };
        let uv = super::layers::texel_uv(r, x, y);
        let (cx, cy) = (
            (uv.x * cells as f64).floor() as i64,
            (uv.y * cells as f64).floor() as i64,
        );
        let mut best = 0.0f64;
        for dy in around.clone() {
            for dx in around.clone() {
                let (nx, ny) = (cx + dx, cy + dy);
                if !(0..cells).contains(&nx) || !(0..cells).contains(&ny) {
                    continue;
                }
                if let Some(spot) = &spots[(ny * cells + nx) as usize] {
                    best = best.max(value(spot, p));
                }
            }
        }
        // Spots fade off the face with the region's own weight.
        (best * skin.face_weight[k] as f64) as f32
    })
}

/// Blotchy hyperpigmentation at `p`, 0 to 1 before age and face weight.
pub fn mottle(p: Point3<f64>) -> f64 {
    let m = 0.65 * value_noise3(p, 7e-3, 41) + 0.35 * value_noise3(p, 2.5e-3, 42);
    smoothstep(0.48, 0.82, m)
}

/// Fine red threads (telangiectasia) at `p`, 0 to 1: where value noise at 2.5 mm crosses its
/// middle (a thin winding level set, about 0.15 mm wide), in patches where noise at 6 mm is
/// high.
pub fn telangiectasia(p: Point3<f64>) -> f64 {
    let thread = 1.0 - smoothstep(0.0, 0.03, (value_noise3(p, 2.5e-3, 43) - 0.5).abs());
    thread * smoothstep(0.45, 0.75, value_noise3(p, 6e-3, 44))
}

/// Multiplies linear RGB `c` toward `tint` by `amount` (0: unchanged, 1: c × tint).
pub fn darken_toward(c: &mut [f64; 3], tint: [f64; 3], amount: f64) {
    for (k, t) in c.iter_mut().zip(tint) {
        *k *= 1.0 - amount * (1.0 - t);
    }
}

/// The aged tone relative to young skin at full age and exposure (linear RGB factors): a
/// little darker, red and blue lowered against green, so yellower and less red.
pub const AGED_TONE_TINT: [f64; 3] = [0.90, 0.94, 0.82];
/// Lentigo brown relative to the skin it lies on (linear RGB factors).
pub const LENTIGO_TINT: [f64; 3] = [0.66, 0.50, 0.38];
/// Redness relative to the skin (diffuse flush and telangiectasia).
pub const REDNESS_TINT: [f64; 3] = [1.0, 0.72, 0.74];
/// Mottled hyperpigmentation relative to the skin.
pub const MOTTLE_TINT: [f64; 3] = [0.82, 0.70, 0.58];

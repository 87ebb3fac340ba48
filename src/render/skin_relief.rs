//! Skin micro-relief: the fine network of furrows that divides the skin surface into polygons,
//! after the hierarchical skin-texture model the paper cites (Ishii, Yasuda, Yokoi and Toriwaki
//! 1993, "A generation model for human skin texture": primary furrows bounding polygons, which
//! secondary furrows subdivide) and the synthetic micro-structure texture of the paper's group:
//! with age the furrows deepen, the network coarsens, and the furrows that run one way (across
//! the pull of the muscles beneath, along the skin's tension lines) come to dominate, so the
//! pattern grows anisotropic. The skin's surface pattern is 20–200 µm deep (Bibb, *Medical
//! Modelling*, §6.17.3, after the profilometry it cites); the depths below stay in that range.
//!
//! **Network.** Two levels, each the cells of a Voronoi diagram of jittered points (one per
//! lattice cell of side `cell_m`) in 3D, cut by the skin: primary polygons about a millimetre
//! across at 80 (primary furrows 20–100 µm deep, spaced 0.2–1 mm: Bibb; Ishii et al.), secondary
//! ones about a third of that, shallower and narrower. The relief is a function of the rest
//! position, continuous across triangles and in metres by construction, independent of the
//! texture's resolution. A point's distance to its cell's border is its distance to the
//! bisector plane of the nearest and second-nearest feature points.
//!
//! **Irregular, as skin's network is.** Each border (each pair of neighbouring feature points)
//! has its own depth, 0.55 to 1.9 times the mean (a hash of the pair, mean 1), and its own width
//! (0.7 to 1.3 times the mean), so a few segments are deep and most are faint, and the polygons
//! read merged and broken rather than as an even crackle; along a border the depth also varies
//! smoothly (value noise, 0.7–1.3).
//!
//! **Direction.** With an `axis` (the direction the dominant furrows run) held by α =
//! `anisotropy` × how much of it holds, (a) the distances that find the cells count their part
//! along the axis less, d² = |Δ|² − β(Δ·a)² with β = [`ELONGATION`]·α, so the polygons are drawn
//! out along it (up to 1 : √(1 − β)), and (b) the depth of a border whose normal makes cosine c
//! with the axis is weighted by (1 − α·c²)² / (1 − α + 3α²/8), which keeps the mean depth over
//! directions and deepens the borders that run along the axis. Young skin (α small) is fine and
//! isotropic; old skin's primary furrows are deeper, longer and run one way. The two levels'
//! heights and gradients add; their visibilities multiply.
//!
//! **Furrow.** Profile (1 − x²)² over the half-width, a broad shallow groove (walls under 20° at
//! the mean depth), not a cut line.
//!
//! **Footprint.** A furrow narrower than the sampling can show is widened to 0.75 samples with
//! its depth scaled to keep its cross-section, and its occlusion scaled likewise, so a portrait
//! shows the network as the tone it gives while a close-up shows the furrows themselves.
//!
//! **Occlusion.** At the bottom of a groove of depth D and half-width w, the cosine-weighted sky
//! seen across the groove is w/√(w² + D²) (its walls' opening, in cross-section); the visibility
//! falls toward that value with the profile.

use super::noise::{hash3_bits, value_noise3};
use nalgebra::{Point3, Vector3};

/// One level of the furrow network.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FurrowNet {
    /// Lattice spacing of the network's feature points, m (polygons of about this size).
    pub cell_m: f64,
    /// Mean furrow depth, m.
    pub depth_m: f64,
    /// Furrow half-width, m.
    pub half_width_m: f64,
    /// 0: furrows equally deep every way; toward 1: only those along the axis.
    pub anisotropy: f64,
    /// The level's own hashes.
    pub seed: u64,
}

/// The micro-relief at one age: primary polygons subdivided by secondary ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MicroRelief {
    pub primary: FurrowNet,
    pub secondary: FurrowNet,
}

/// The micro-relief at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReliefSample {
    /// Height, m (≤ 0: in a furrow).
    pub height_m: f64,
    /// The height's gradient in space (metres per metre): its tangential part bends the normal.
    pub gradient: Vector3<f64>,
    /// The fraction of the ambient sky the point sees, 0 to 1.
    pub visibility: f64,
}

impl ReliefSample {
    const FLAT: ReliefSample = ReliefSample {
        height_m: 0.0,
        gradient: Vector3::new(0.0, 0.0, 0.0),
        visibility: 1.0,
    };
}

/// How far the micro-relief has aged: 0 at 20, 1 at 80.
pub fn relief_age(age_years: f64) -> f64 {
    ((age_years - 20.0) / 60.0).clamp(0.0, 1.0)
}

/// How much the cells' distances discount their part along the axis where the axis holds fully
/// (β at α = 1): polygons drawn out along it up to 1 : √(1 − β) ≈ 1 : 2.2.
pub const ELONGATION: f64 = 0.8;

impl MicroRelief {
    /// Young skin: a fine, shallow, isotropic network (primary furrows 20 µm deep on average and
    /// 300 µm wide round 0.55 mm polygons, secondary ones 5 µm deep round 0.25 mm ones); at 80:
    /// primary furrows 45 µm deep and 520 µm wide round 0.95 mm polygons drawn out along the
    /// axis, secondary ones 8 µm deep round 0.35 mm ones.
    pub fn at_age(age_years: f64) -> MicroRelief {
        let s = relief_age(age_years);
        MicroRelief {
            primary: FurrowNet {
                cell_m: 0.55e-3 + 0.40e-3 * s,
                depth_m: 20e-6 + 25e-6 * s,
                half_width_m: 150e-6 + 110e-6 * s,
                anisotropy: 0.05 + 0.90 * s,
                seed: 61,
            },
            secondary: FurrowNet {
                cell_m: 0.25e-3 + 0.10e-3 * s,
                depth_m: 5e-6 + 3e-6 * s,
                half_width_m: 45e-6 + 20e-6 * s,
                anisotropy: 0.05 + 0.30 * s,
                seed: 71,
            },
        }
    }

    /// The relief at rest position `p`; `axis` is the direction the dominant furrows run there
    /// and how much of it holds (0 to 1; none: isotropic); `sample_m` the sampling's spacing on
    /// the skin.
    pub fn sample(
        &self,
        p: Point3<f64>,
        axis: Option<(Vector3<f64>, f64)>,
        sample_m: f64,
    ) -> ReliefSample {
        let a = self.primary.sample(p, axis, sample_m);
        let b = self.secondary.sample(p, axis, sample_m);
        ReliefSample {
            height_m: a.height_m + b.height_m,
            gradient: a.gradient + b.gradient,
            visibility: a.visibility * b.visibility,
        }
    }
}

impl FurrowNet {
    /// This level's relief at rest position `p` (see [`MicroRelief::sample`]).
    pub fn sample(
        &self,
        p: Point3<f64>,
        axis: Option<(Vector3<f64>, f64)>,
        sample_m: f64,
    ) -> ReliefSample {
        let (unit_axis, alpha) = match axis {
            Some((a, held)) => (a, self.anisotropy * held.clamp(0.0, 1.0)),
            None => (Vector3::zeros(), 0.0),
        };
        let beta = ELONGATION * alpha;
        let metric = |v: Vector3<f64>| v - unit_axis * (beta * unit_axis.dot(&v));
        let [(c1, bits1), (c2, bits2)] =
            two_nearest_features(p, (self.cell_m, self.seed), &metric, beta);
        // The bisector plane of the metric: its normal is M(c2 − c1).
        let Some(normal) = metric(c2 - c1).try_normalize(1e-30) else {
            return ReliefSample::FLAT;
        };
        let midpoint = Point3::from((c1.coords + c2.coords) / 2.0);
        // p lies on c1's side, so this is ≥ 0; it grows away from the border along −normal.
        let border_distance = -(p - midpoint).dot(&normal);
        // The border's own depth and width: a hash of the pair, the same from either side.
        let pair = hash3_bits(bits1.wrapping_add(bits2) as i64, 0, 0, self.seed + 2);
        let unit = |shift: u32| ((pair >> shift) & 0xFFFF) as f64 / 65_536.0;
        let own_depth = 0.55 + 1.35 * unit(0).powi(2);
        let own_half_width_m = self.half_width_m * (0.7 + 0.6 * unit(16));
        let half = own_half_width_m.max(0.75 * sample_m);
        let x = border_distance / half;
        if x >= 1.0 {
            // Outside every furrow: nothing of the depth below matters.
            return ReliefSample::FLAT;
        }
        let weight = if alpha > 0.0 {
            let c = normal.dot(&unit_axis);
            (1.0 - alpha * c * c).powi(2) / (1.0 - alpha + 0.375 * alpha * alpha)
        } else {
            1.0
        };
        let along = 0.7 + 0.6 * value_noise3(p, 4.0 * self.cell_m, self.seed + 1);
        let depth = self.depth_m * own_depth * weight * along;
        let kept = own_half_width_m / half;
        let profile = (1.0 - x * x).powi(2);
        let slope = -4.0 * x * (1.0 - x * x);
        let height_m = -depth * kept * profile;
        // d(border_distance)/dp = −normal.
        let gradient = normal * (depth * kept * slope / half);
        let bottom = own_half_width_m / (own_half_width_m.powi(2) + depth * depth).sqrt();
        let visibility = 1.0 - (1.0 - bottom) * profile * kept;
        ReliefSample {
            height_m,
            gradient,
            visibility,
        }
    }
}

/// The nearest and second-nearest feature points to `p` under the distance |metric(Δ)·Δ|^½
/// (one jittered point per lattice cell of side `cell_m`, hashed with `seed`, searched over the
/// 27 cells around p's), each with its cell's hash bits. `metric` is I − β·a·aᵀ with β < 1: it
/// shortens distances along a by at most √(1 − β), which the search's bound allows for.
fn two_nearest_features(
    p: Point3<f64>,
    (cell_m, seed): (f64, u64),
    metric: &impl Fn(Vector3<f64>) -> Vector3<f64>,
    beta: f64,
) -> [(Point3<f64>, u64); 2] {
    let q = p.coords / cell_m;
    let (bx, by, bz) = (q.x.floor() as i64, q.y.floor() as i64, q.z.floor() as i64);
    let mut best = [(f64::INFINITY, Point3::origin(), 0u64); 2];
    // The metric shortens no distance below √(1 − β) of its length (along its axis).
    let shrink = 1.0 - beta;
    // A cell's point lies in the inner box [0.02, 0.98] of the cell (the jitter's range): the
    // squared distance from p to that box, shrunk by the metric's least factor, is a lower bound
    // on the point's. A cell whose bound is already beyond the second-nearest found cannot
    // change the answer, so it is skipped unhashed (with a margin far above rounding, so the
    // answer is the full search's, bit for bit). The own cell is searched first, so the bound
    // bites early; with distinct distances the two nearest do not depend on the order cells are
    // searched in.
    let gap = |f: f64, lo: f64| {
        let (a, b) = ((lo + JITTER_MIN) * cell_m, (lo + 1.0 - JITTER_MIN) * cell_m);
        if f < a {
            a - f
        } else if f > b {
            f - b
        } else {
            0.0
        }
    };
    const ORDER: [i64; 3] = [0, -1, 1];
    for dz in ORDER {
        let gz = gap(p.z, (bz + dz) as f64);
        for dy in ORDER {
            let gy = gap(p.y, (by + dy) as f64);
            for dx in ORDER {
                let gx = gap(p.x, (bx + dx) as f64);
                if (gx * gx + gy * gy + gz * gz) * shrink * (1.0 - 1e-9) > best[1].0 {
                    continue;
                }
                let (x, y, z) = (bx + dx, by + dy, bz + dz);
                let bits = hash3_bits(x, y, z, seed);
                let jitter = |shift: u32| {
                    JITTER_MIN
                        + (1.0 - 2.0 * JITTER_MIN) * ((bits >> shift) & 0x1F_FFFF) as f64
                            / 2.097152e6
                };
                let feature = Point3::new(
                    (x as f64 + jitter(0)) * cell_m,
                    (y as f64 + jitter(21)) * cell_m,
                    (z as f64 + jitter(42)) * cell_m,
                );
                let delta = feature - p;
                let d2 = metric(delta).dot(&delta);
                if d2 < best[0].0 {
                    best[1] = best[0];
                    best[0] = (d2, feature, bits);
                } else if d2 < best[1].0 {
                    best[1] = (d2, feature, bits);
                }
            }
        }
    }
    best.map(|(_, feature, bits)| (feature, bits))
}

/// The jitter keeps a feature point this far (in cells) inside its lattice cell.
const JITTER_MIN: f64 = 0.02;

/// The mean of `value` over the relief sampled on a flat square patch `side_m` wide at
/// `origin`, spanned by the unit vectors `e1`, `e2`, on an `n` × `n` grid, each sample as
/// resolved as at an infinitely fine footprint (for summaries and checks).
pub fn patch_mean<F: Fn(&ReliefSample) -> f64>(
    relief: &MicroRelief,
    origin: Point3<f64>,
    (e1, e2): (Vector3<f64>, Vector3<f64>),
    axis: Option<(Vector3<f64>, f64)>,
    side_m: f64,
    n: usize,
    value: F,
) -> f64 {
    let step = side_m / n as f64;
    let mut sum = 0.0;
    for j in 0..n {
        for i in 0..n {
            let p = origin + e1 * ((i as f64 + 0.5) * step) + e2 * ((j as f64 + 0.5) * step);
            sum += value(&relief.sample(p, axis, 0.0));
        }
    }
    sum / (n * n) as f64
}

//! Wrinkle lines synthesised from the life's fields: evenly spaced streamlines (after Jobard
//! and Lefer, "Creating evenly-spaced streamlines of arbitrary density", 1997) of the line
//! direction field ([`super::fields`]), where the permanent depth is.
//!
//! **Where lines start.** Seeds are the triangles' centroids in order of falling permanent depth
//! (the continuous field at the centroid), down to `seed_depth_m`; a seed closer than the
//! separation to a line already drawn is skipped. So the deepest furrows are drawn first and
//! every later line keeps its distance from them.
//!
//! **How they run.** From its seed a line is traced both ways in the face's UV chart with
//! midpoint (RK2) steps of `step_m` metres on the skin, along the eigenvector of the smaller
//! compression (perpendicular to the dominant compression: a fold's crest runs across the
//! direction the skin shortens). A line stops where the permanent depth falls below
//! `min_depth_m` or below `min_depth_of_seed` (one half) of its seed's depth, where the
//! compression is nearly isotropic (coherence
//! (κ₁ − κ₂)/(κ₁ + κ₂) below `min_coherence`: no direction to fold in), where it turns by more
//! than `max_turn_deg` in one step (a singular point of the field), where it leaves the chart,
//! or where it comes within half the separation of another line (or of itself, farther back).
//! Lines shorter than `min_length_bands` band sizes are dropped.
//!
//! **A furrow ends where it has grown shallow against itself.** With the absolute stop alone
//! a line is traced as far as any depth reaches, so a deep furrow runs on out of its region
//! across any skin whose own depth stays above the floor. Stopping also where the
//! depth falls below half the seed's (the furrow's deepest point, since seeds go deepest
//! first) ends it at its half depth, as a furrow's width is read at half its depth; a shallow
//! line seeded near the floor is still bounded by the floor.
//!
//! **The depth thresholds** (seed 132 µm, stop 66 µm) keep a line a wrinkle and not a part of
//! the skin's own relief lines (10–40 µm deep, 20 to 80 years: [`crate::render::skin_relief`]).
//! They were 30 and 15 µm when a(age) had its hand magnitude; when the magnitude rose by 4.4
//! (a lower bound, docs/calibration.md) they rose with it, so the network keeps the forms its
//! tests check — only deeper. A frame's expressive lines keep 30 and 15 µm
//! ([`LineSettings::expressive`]).
//!
//! **Spacing and form.** The separation is `spacing_bands` × the band size b of the skin at the
//! seed (the width of skin that folds into one wrinkle, §3.3.1; neighbouring folds lie a few
//! bands apart). Along a line of length L the depth is the field's, times a deterministic
//! low-frequency modulation (two sines of wavelengths 5·b and 13·b, phases hashed from the seed
//! triangle, ±30 % together), times a taper that rises from 0 over the first and last
//! min(0.4·L, 4·b); the half-width is b/2 times (0.55 + 0.45 × that taper): lines are narrower
//! and shallower towards their ends, as furrows are.
//!
//! Everything is in a fixed order (seeds sorted by depth then index, samples in arc order), so
//! the lines are bit-for-bit reproducible.

use super::fields::LineDirections;
use crate::geometry::barycentric_2d;
use crate::mesh::{FaceMesh, TriangleId, UvLocator};
use crate::record::CanonicalWriter;
use nalgebra::{Matrix2x3, Matrix3, Matrix3x2, Point2, Point3, Vector2, Vector3};
use std::collections::BTreeMap;

/// How lines are synthesised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineSettings {
    /// Step along a line on the skin, m.
    pub step_m: f64,
    /// A line stops where the permanent depth is below this, m.
    pub min_depth_m: f64,
    /// A line also stops where the depth falls below this fraction of its seed's: a furrow
    /// ends where it has grown shallow against its own deepest point, not only where the
    /// field falls below an absolute floor.
    pub min_depth_of_seed: f64,
    /// Lines start only where the depth is at least this, m.
    pub seed_depth_m: f64,
    /// Separation between neighbouring lines, in band sizes.
    pub spacing_bands: f64,
    /// Lines shorter than this many band sizes are dropped.
    pub min_length_bands: f64,
    /// Below this coherence of the compression the field has no direction.
    pub min_coherence: f64,
    /// The most a line turns in one step, degrees.
    pub max_turn_deg: f64,
    /// The longest line, m.
    pub max_length_m: f64,
}

impl Default for LineSettings {
    fn default() -> Self {
        LineSettings {
            step_m: 0.5e-3,
            min_depth_m: 66e-6,
            min_depth_of_seed: 0.5,
            seed_depth_m: 132e-6,
            spacing_bands: 2.5,
            min_length_bands: 2.0,
            min_coherence: 0.15,
            max_turn_deg: 30.0,
            max_length_m: 0.12,
        }
    }
}

impl LineSettings {
    /// For a frame's expressive bulge (the render's expression strips): the thresholds of 30
    /// and 15 µm the permanent lines had before their magnitude rose (module docs), since the
    /// bulge is simulated, not scaled by the aging's a.
    pub fn expressive() -> LineSettings {
        LineSettings {
            min_depth_m: 15e-6,
            seed_depth_m: 30e-6,
            ..LineSettings::default()
        }
    }

    pub fn encode_into(&self, w: &mut CanonicalWriter) {
        w.f64(self.step_m)
            .f64(self.min_depth_m)
            .f64(self.min_depth_of_seed)
            .f64(self.seed_depth_m)
            .f64(self.spacing_bands)
            .f64(self.min_length_bands)
            .f64(self.min_coherence)
            .f64(self.max_turn_deg)
            .f64(self.max_length_m);
    }
}

/// One point of a wrinkle line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineSample {
    /// On the face at rest, m.
    pub position_m: Point3<f64>,
    pub uv: Point2<f64>,
    /// The face triangle it lies in.
    pub triangle: u32,
    /// The furrow's depth here, m.
    pub depth_m: f64,
    /// Half the furrow's width here, m.
    pub half_width_m: f64,
}

/// One wrinkle line: its samples in order along it.
#[derive(Debug, Clone, PartialEq)]
pub struct WrinkleLine {
    pub samples: Vec<LineSample>,
}

impl WrinkleLine {
    /// Its length on the skin, m.
    pub fn length_m(&self) -> f64 {
        self.samples
            .windows(2)
            .map(|w| (w[1].position_m - w[0].position_m).norm())
            .sum()
    }
}

/// What a probe of the fields at one point of the chart finds.
struct Probe {
    triangle: usize,
    position_m: Point3<f64>,
    depth_m: f64,
    band_m: f64,
    /// The line direction on the skin (unit, 3D).
    direction: Vector3<f64>,
    /// The same direction in UV, per metre on the skin.
    direction_uv: Vector2<f64>,
    coherence: f64,
}

struct Tracer<'a> {
    mesh: &'a FaceMesh,
    locator: UvLocator,
    depth_vertex_m: &'a [f64],
    vertex_tensors: Vec<Matrix3<f64>>,
    band_m: &'a [f64],
    vertex_triangles: Vec<Vec<usize>>,
}

impl Tracer<'_> {
    fn inside(&self, t: usize, uv: Point2<f64>) -> Option<[f64; 3]> {
        let w = barycentric_2d(uv, self.mesh.corner_texcoords[t])?;
        w.iter().all(|&x| x >= -1e-9).then_some(w)
    }

    /// The triangle containing `uv`: `hint` or one around its corners first, else any.
    fn locate(&self, uv: Point2<f64>, hint: usize) -> Option<(usize, [f64; 3])> {
        if let Some(w) = self.inside(hint, uv) {
            return Some((hint, w));
        }
        for v in self.mesh.triangle_vertices[hint] {
            for &t in &self.vertex_triangles[v.index()] {
                if let Some(w) = self.inside(t, uv) {
                    return Some((t, w));
                }
            }
        }
        self.locator
            .locate(self.mesh, uv)
            .first()
            .map(|(t, w)| (t.index(), *w))
    }

    fn probe(&self, t: usize, w: [f64; 3]) -> Option<Probe> {
        let tri = self.mesh.triangle_vertices[t];
        let p = self.mesh.triangle_points(TriangleId(t as u32));
        let uv = self.mesh.corner_texcoords[t];
        let (a, b) = (p[1] - p[0], p[2] - p[0]);
        let uv_edges = nalgebra::Matrix2::new(
            uv[1].x - uv[0].x,
            uv[2].x - uv[0].x,
            uv[1].y - uv[0].y,
            uv[2].y - uv[0].y,
        );
        let jacobian = Matrix3x2::from_columns(&[a, b]) * uv_edges.try_inverse()?;
        let n = a.cross(&b).try_normalize(1e-300)?;
        let b1 = a.try_normalize(1e-300)?;
        let b2 = n.cross(&b1);
        let tensor = tri.iter().zip(w).fold(Matrix3::zeros(), |s, (v, wk)| {
            s + self.vertex_tensors[v.index()] * wk
        });
        let m = |x: &Vector3<f64>, y: &Vector3<f64>| x.dot(&(tensor * y));
        let (k1, k2, q) = crate::skin::symmetric_eigen(m(&b1, &b1), m(&b1, &b2), m(&b2, &b2));
        let coherence = if k1 > 0.0 {
            (k1 - k2.max(0.0)) / (k1 + k2.max(0.0))
        } else {
            0.0
        };
        let compression = b1 * q[0] + b2 * q[1];
        let direction = n.cross(&compression);
        let metric = jacobian.transpose() * jacobian;
        let pseudo_inverse: Matrix2x3<f64> = metric.try_inverse()? * jacobian.transpose();
        let direction_uv = pseudo_inverse * direction;
        let depth_m = tri
            .iter()
            .zip(w)
            .map(|(v, wk)| self.depth_vertex_m[v.index()] * wk)
            .sum();
        Some(Probe {
            triangle: t,
            position_m: crate::geometry::interpolate_3d(w, p),
            depth_m,
            band_m: self.band_m[t],
            direction,
            direction_uv,
            coherence,
        })
    }

    fn probe_at(&self, uv: Point2<f64>, hint: usize) -> Option<Probe> {
        let (t, w) = self.locate(uv, hint)?;
        self.probe(t, w)
    }
}

/// Samples of accepted lines, bucketed in cubes of the separation for neighbour queries.
struct Grid {
    cell_m: f64,
    cells: BTreeMap<(i64, i64, i64), Vec<Point3<f64>>>,
}

impl Grid {
    fn key(&self, p: &Point3<f64>) -> (i64, i64, i64) {
        let k = |x: f64| (x / self.cell_m).floor() as i64;
        (k(p.x), k(p.y), k(p.z))
    }

    fn insert(&mut self, p: Point3<f64>) {
        let key = self.key(&p);
        self.cells.entry(key).or_default().push(p);
    }

    /// Whether any stored point lies within `radius_m` (≤ the cell size) of `p`.
    fn near(&self, p: &Point3<f64>, radius_m: f64) -> bool {
        let (x, y, z) = self.key(p);
        let r2 = radius_m * radius_m;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(points) = self.cells.get(&(x + dx, y + dy, z + dz)) {
                        if points.iter().any(|q| (q - p).norm_squared() < r2) {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }
}

/// A traced point before the form is given: where, and the field's depth and band there.
#[derive(Clone, Copy)]
struct Traced {
    position_m: Point3<f64>,
    uv: Point2<f64>,
    triangle: usize,
    depth_m: f64,
    band_m: f64,
}

/// The wrinkle lines of one age's fields. `band_m` is each face triangle's band size.
pub fn synthesise_lines(
    mesh: &FaceMesh,
    depth_vertex_m: &[f64],
    directions: &LineDirections,
    band_m: &[f64],
    settings: &LineSettings,
) -> Vec<WrinkleLine> {
    let normals = mesh.vertex_normals();
    let vertex_tensors = (0..mesh.vertex_count())
        .map(|v| directions.tensor(v, normals[v]))
        .collect();
    let mut vertex_triangles = vec![Vec::new(); mesh.vertex_count()];
    for (t, tri) in mesh.triangle_vertices.iter().enumerate() {
        for v in tri {
            vertex_triangles[v.index()].push(t);
        }
    }
    let tracer = Tracer {
        mesh,
        locator: UvLocator::new(mesh),
        depth_vertex_m,
        vertex_tensors,
        band_m,
        vertex_triangles,
    };
    let third = [1.0 / 3.0; 3];
    let mut seeds: Vec<(f64, usize)> = (0..mesh.triangle_count())
        .map(|t| {
            let tri = mesh.triangle_vertices[t].map(|v| v.0);
            (
                crate::geometry::fields::interpolate(depth_vertex_m, tri, third),
                t,
            )
        })
        .filter(|&(d, t)| d >= settings.seed_depth_m && band_m[t] > 0.0)
        .collect();
    seeds.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let largest_band = band_m.iter().copied().fold(0.0, f64::max);
    let mut grid = Grid {
        cell_m: (settings.spacing_bands * largest_band).max(settings.step_m),
        cells: BTreeMap::new(),
    };
    let mut lines = Vec::new();
    for (_, seed) in seeds {
        let Some(start) = tracer.probe(seed, third) else {
            continue;
        };
        let separation_m = settings.spacing_bands * start.band_m;
        if start.coherence < settings.min_coherence || grid.near(&start.position_m, separation_m) {
            continue;
        }
        let uv0 = Point2::from(
            mesh.corner_texcoords[seed]
                .iter()
                .fold(Vector2::zeros(), |s, p| s + p.coords)
                / 3.0,
        );
        let first = Traced {
            position_m: start.position_m,
            uv: uv0,
            triangle: seed,
            depth_m: start.depth_m,
            band_m: start.band_m,
        };
        let forward = trace(
            &tracer,
            &grid,
            first,
            start.direction,
            separation_m,
            settings,
        );
        let backward = trace(
            &tracer,
            &grid,
            first,
            -start.direction,
            separation_m,
            settings,
        );
        let mut points: Vec<Traced> = backward.into_iter().rev().collect();
        points.push(first);
        points.extend(forward);
        let length_m: f64 = points
            .windows(2)
            .map(|w| (w[1].position_m - w[0].position_m).norm())
            .sum();
        if length_m < settings.min_length_bands * start.band_m {
            continue;
        }
        for p in &points {
            grid.insert(p.position_m);
        }
        lines.push(give_form(&points, length_m, seed));
    }
    lines
}

/// Traces from `first` (not included) along ±`heading`, until a stop condition.
fn trace(
    tracer: &Tracer<'_>,
    grid: &Grid,
    first: Traced,
    heading: Vector3<f64>,
    separation_m: f64,
    settings: &LineSettings,
) -> Vec<Traced> {
    let h = settings.step_m;
    let floor_m = settings
        .min_depth_m
        .max(settings.min_depth_of_seed * first.depth_m);
    let cos_turn = settings.max_turn_deg.to_radians().cos();
    let steps = (settings.max_length_m / h).ceil() as usize;
    let mut out: Vec<Traced> = Vec::new();
    let (mut at, mut heading) = (first, heading);
    let oriented = |p: &Probe, heading: &Vector3<f64>| {
        if p.direction.dot(heading) < 0.0 {
            (-p.direction, -p.direction_uv)
        } else {
            (p.direction, p.direction_uv)
        }
    };
    for _ in 0..steps {
        let Some(here) = tracer.probe_at(at.uv, at.triangle) else {
            break;
        };
        let (d1, uv1) = oriented(&here, &heading);
        let Some(mid) = tracer.probe_at(at.uv + uv1 * (0.5 * h), here.triangle) else {
            break;
        };
        let (d2, uv2) = oriented(&mid, &d1);
        let uv = at.uv + uv2 * h;
        let Some(next) = tracer.probe_at(uv, mid.triangle) else {
            break;
        };
        let (d3, _) = oriented(&next, &d2);
        let jumped = (next.position_m - at.position_m).norm() > 3.0 * h;
        let turned = d3.dot(&heading) < cos_turn;
        let faint = next.depth_m < floor_m || next.coherence < settings.min_coherence;
        let crowded = grid.near(&next.position_m, 0.5 * separation_m)
            || out
                .iter()
                .rev()
                .skip((2.0 * separation_m / h) as usize)
                .any(|p| (p.position_m - next.position_m).norm() < 0.5 * separation_m)
            || (out.len() as f64 * h > 2.0 * separation_m
                && (first.position_m - next.position_m).norm() < 0.5 * separation_m);
        if jumped || turned || faint || crowded {
            break;
        }
        at = Traced {
            position_m: next.position_m,
            uv,
            triangle: next.triangle,
            depth_m: next.depth_m,
            band_m: next.band_m,
        };
        heading = d3;
        out.push(at);
    }
    out
}

/// A deterministic value in [0, 1) from an index (splitmix64).
fn hash01(x: u64, salt: u64) -> f64 {
    let mut z = x
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(salt.wrapping_mul(0xC2B2_AE3D_27D4_EB4F));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Depth and width along the traced points: the field's depth, modulated and tapered.
fn give_form(points: &[Traced], length_m: f64, seed: usize) -> WrinkleLine {
    let tau = std::f64::consts::TAU;
    let (phase1, phase2) = (tau * hash01(seed as u64, 1), tau * hash01(seed as u64, 2));
    let mut arc_m = 0.0;
    let mut samples = Vec::with_capacity(points.len());
    for (k, p) in points.iter().enumerate() {
        if k > 0 {
            arc_m += (p.position_m - points[k - 1].position_m).norm();
        }
        let b = p.band_m;
        let taper_m = (0.4 * length_m).min(4.0 * b);
        let end_m = arc_m.min(length_m - arc_m).max(0.0);
        let x = (end_m / taper_m).min(1.0);
        let taper = x * x * (3.0 - 2.0 * x);
        let modulation = 1.0
            + 0.2 * (tau * arc_m / (5.0 * b) + phase1).sin()
            + 0.1 * (tau * arc_m / (13.0 * b) + phase2).sin();
        samples.push(LineSample {
            position_m: p.position_m,
            uv: p.uv,
            triangle: p.triangle as u32,
            depth_m: p.depth_m * modulation * taper,
            half_width_m: 0.5 * b * (0.55 + 0.45 * taper),
        });
    }
    WrinkleLine { samples }
}

/// Appends the lines' canonical bytes.
pub fn encode_lines_into(lines: &[WrinkleLine], w: &mut CanonicalWriter) {
    w.len(lines.len());
    for line in lines {
        w.len(line.samples.len());
        for s in &line.samples {
            w.point3(&s.position_m)
                .point2(&s.uv)
                .u32(s.triangle)
                .f64(s.depth_m)
                .f64(s.half_width_m);
        }
    }
}

/// Reads lines written by [`encode_lines_into`].
pub fn decode_lines(
    r: &mut crate::record::CanonicalReader<'_>,
) -> Result<Vec<WrinkleLine>, crate::record::DecodeError> {
    let n = r.count(8)?;
    let mut lines = Vec::with_capacity(n);
    for _ in 0..n {
        let m = r.count(60)?;
        let mut samples = Vec::with_capacity(m);
        for _ in 0..m {
            samples.push(LineSample {
                position_m: r.point3()?,
                uv: r.point2()?,
                triangle: r.u32()?,
                depth_m: r.f64()?,
                half_width_m: r.f64()?,
            });
        }
        lines.push(WrinkleLine { samples });
    }
    Ok(lines)
}

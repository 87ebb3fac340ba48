//! Interpolating B-spline patches: open (clamped) in both directions for linear muscles,
//! periodic in u for sphincters.
//!
//! A patch is built from a grid of key points `Q[i][j]` (i across the fibres = u, j along them
//! = v) and passes through every one of them (global interpolation, Piegl & Tiller §9.2.5).
//! Open directions use degree min(3, n − 1), chord-length parameters averaged over the grid and
//! knots by averaging (P&T eq. 9.8): the patch is clamped, so its edges are the interpolating
//! curves of the boundary rows and the v = 0 edge stays where its key points are. The periodic
//! direction uses a uniform cubic B-spline with parameters ūᵢ = i/n, so the closed patch is C²
//! everywhere including its seam. Parameters: u, v ∈ [0, 1] (u taken modulo 1 when periodic).

use nalgebra::{DMatrix, Point3, Vector3};

/// One parametric direction's basis: clamped knots of some degree, or uniform periodic cubic.
#[derive(Debug, Clone, PartialEq)]
pub enum Basis {
    Open { degree: usize, knots: Vec<f64> },
    PeriodicCubic { count: usize },
}

/// Non-zero basis functions at a parameter: control indices and values with first derivatives.
#[derive(Debug, Clone, Copy)]
struct BasisValues {
    indices: [usize; 4],
    values: [f64; 4],
    derivatives: [f64; 4],
    len: usize,
}

impl Basis {
    pub fn control_count(&self) -> usize {
        match self {
            Basis::Open { degree, knots } => knots.len() - degree - 1,
            Basis::PeriodicCubic { count } => *count,
        }
    }

    pub fn is_periodic(&self) -> bool {
        matches!(self, Basis::PeriodicCubic { .. })
    }

    fn evaluate(&self, t: f64) -> BasisValues {
        match self {
            Basis::Open { degree, knots } => open_basis(*degree, knots, t),
            Basis::PeriodicCubic { count } => periodic_cubic_basis(*count, t),
        }
    }
}

/// Knot span index for clamped knots (P&T A2.1), with t clamped to [0, 1].
fn find_span(degree: usize, knots: &[f64], t: f64) -> usize {
    let n = knots.len() - degree - 2;
    if t >= knots[n + 1] {
        return n;
    }
    if t <= knots[degree] {
        return degree;
    }
    let (mut low, mut high) = (degree, n + 1);
    let mut mid = (low + high) / 2;
    while t < knots[mid] || t >= knots[mid + 1] {
        if t < knots[mid] {
            high = mid;
        } else {
            low = mid;
        }
        mid = (low + high) / 2;
    }
    mid
}

/// Basis functions and first derivatives (P&T A2.3 for k = 1), degree ≤ 3.
fn open_basis(degree: usize, knots: &[f64], t: f64) -> BasisValues {
    let t = t.clamp(0.0, 1.0);
    let span = find_span(degree, knots, t);
    let p = degree;
    let mut ndu = [[0.0f64; 4]; 4];
    let mut left = [0.0f64; 4];
    let mut right = [0.0f64; 4];
    ndu[0][0] = 1.0;
    for j in 1..=p {
        left[j] = t - knots[span + 1 - j];
        right[j] = knots[span + j] - t;
        let mut saved = 0.0;
        for r in 0..j {
            ndu[j][r] = right[r + 1] + left[j - r];
            let temp = ndu[r][j - 1] / ndu[j][r];
            ndu[r][j] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        ndu[j][j] = saved;
    }
    let mut out = BasisValues {
        indices: [0; 4],
        values: [0.0; 4],
        derivatives: [0.0; 4],
        len: p + 1,
    };
    for r in 0..=p {
        out.indices[r] = span - p + r;
        out.values[r] = ndu[r][p];
        if p == 0 {
            continue;
        }
        // First derivative: p · (N_{r,p−1}/Δ_r − N_{r+1,p−1}/Δ_{r+1}), from the table's lower part.
        let mut d = 0.0;
        if r >= 1 {
            d += ndu[r - 1][p - 1] / ndu[p][r - 1];
        }
        if r < p {
            d -= ndu[r][p - 1] / ndu[p][r];
        }
        out.derivatives[r] = p as f64 * d;
    }
    out
}

/// Uniform periodic cubic B-spline with `count` control points, t ∈ [0, 1) wrapping.
fn periodic_cubic_basis(count: usize, t: f64) -> BasisValues {
    let x = t.rem_euclid(1.0) * count as f64;
    let segment = (x.floor() as usize).min(count - 1);
    let s = x - segment as f64;
    let (s2, s3) = (s * s, s * s * s);
    let values = [
        (1.0 - s).powi(3) / 6.0,
        (3.0 * s3 - 6.0 * s2 + 4.0) / 6.0,
        (-3.0 * s3 + 3.0 * s2 + 3.0 * s + 1.0) / 6.0,
        s3 / 6.0,
    ];
    let scale = count as f64; // d/dt = count · d/ds
    let derivatives = [
        -(1.0 - s).powi(2) / 2.0 * scale,
        (3.0 * s2 - 4.0 * s) / 2.0 * scale,
        (-3.0 * s2 + 2.0 * s + 1.0) / 2.0 * scale,
        s2 / 2.0 * scale,
    ];
    // Segment k is governed by control points k−1 … k+2 (mod count), so that the curve at
    // the parameter ūᵢ = i/count is (P_{i−1} + 4Pᵢ + P_{i+1}) / 6.
    let indices = [0, 1, 2, 3].map(|r| (segment + count + r - 1) % count);
    BasisValues {
        indices,
        values,
        derivatives,
        len: 4,
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PatchError {
    #[error("a patch needs at least 2 key points in each open direction and 3 around a closed one (got {across} × {along})")]
    TooFewPoints { across: usize, along: usize },
    #[error("rows of key points differ in length")]
    Ragged,
    #[error(
        "key points ({across}, {along}) and the next along the {direction} direction coincide"
    )]
    Coincident {
        across: usize,
        along: usize,
        direction: &'static str,
    },
    #[error("the interpolation system is singular")]
    Singular,
}

/// A tensor-product B-spline surface. Control points are stored u-major: index `i * nv + j`.
#[derive(Debug, Clone, PartialEq)]
pub struct BSplinePatch {
    pub u_basis: Basis,
    pub v_basis: Basis,
    pub control_points: Vec<Point3<f64>>,
    /// Parameters at which the key points are interpolated.
    pub u_parameters: Vec<f64>,
    pub v_parameters: Vec<f64>,
}

/// Averaged chord-length parameters over several polylines (P&T eq. 9.4–9.6).
fn chord_parameters(
    lines: &[Vec<Point3<f64>>],
    direction: &'static str,
    across_index: impl Fn(usize, usize) -> (usize, usize),
) -> Result<Vec<f64>, PatchError> {
    let n = lines[0].len();
    let mut parameters = vec![0.0; n];
    for (l, line) in lines.iter().enumerate() {
        let lengths: Vec<f64> = line.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        let total: f64 = lengths.iter().sum();
        if let Some(k) = lengths.iter().position(|&d| d <= 1e-12 * total.max(1e-300)) {
            let (across, along) = across_index(l, k);
            return Err(PatchError::Coincident {
                across,
                along,
                direction,
            });
        }
        let mut s = 0.0;
        for k in 1..n {
            s += lengths[k - 1] / total;
            parameters[k] += s / lines.len() as f64;
        }
    }
    parameters[n - 1] = 1.0;
    Ok(parameters)
}

/// Clamped knots by averaging (P&T eq. 9.8).
fn averaged_knots(degree: usize, parameters: &[f64]) -> Vec<f64> {
    let n = parameters.len();
    let mut knots = vec![0.0; degree + 1];
    for j in 1..n - degree {
        knots.push(parameters[j..j + degree].iter().sum::<f64>() / degree as f64);
    }
    knots.extend(std::iter::repeat_n(1.0, degree + 1));
    knots
}

/// Solves `A x = b` for each of several right-hand sides of points (one per column of b).
fn solve_points(
    a: DMatrix<f64>,
    rhs: &[Vec<Point3<f64>>],
) -> Result<Vec<Vec<Point3<f64>>>, PatchError> {
    let lu = a.lu();
    rhs.iter()
        .map(|points| {
            let n = points.len();
            let b = DMatrix::from_fn(n, 3, |r, c| points[r][c]);
            let x = lu.solve(&b).ok_or(PatchError::Singular)?;
            Ok((0..n)
                .map(|r| Point3::new(x[(r, 0)], x[(r, 1)], x[(r, 2)]))
                .collect())
        })
        .collect()
}

fn interpolation_matrix(basis: &Basis, parameters: &[f64]) -> DMatrix<f64> {
    let n = parameters.len();
    let mut a = DMatrix::zeros(n, n);
    for (r, &t) in parameters.iter().enumerate() {
        let b = basis.evaluate(t);
        for k in 0..b.len {
            a[(r, b.indices[k])] += b.values[k];
        }
    }
    a
}

impl BSplinePatch {
    /// The patch through `grid[i][j]` (i across = u, j along = v).
    pub fn interpolate(
        grid: &[Vec<Point3<f64>>],
        periodic_u: bool,
    ) -> Result<BSplinePatch, PatchError> {
        let nu = grid.len();
        let nv = grid.first().map_or(0, Vec::len);
        if grid.iter().any(|row| row.len() != nv) {
            return Err(PatchError::Ragged);
        }
        if nv < 2 || nu < if periodic_u { 3 } else { 2 } {
            return Err(PatchError::TooFewPoints {
                across: nu,
                along: nv,
            });
        }
        // Along v: each column i is a polyline over j.
        let v_parameters = chord_parameters(grid, "v", |l, k| (l, k))?;
        let v_degree = 3.min(nv - 1);
        let v_basis = Basis::Open {
            degree: v_degree,
            knots: averaged_knots(v_degree, &v_parameters),
        };
        let u_lines: Vec<Vec<Point3<f64>>> = (0..nv)
            .map(|j| (0..nu).map(|i| grid[i][j]).collect())
            .collect();
        let (u_basis, u_parameters) = if periodic_u {
            let mut closed = u_lines.clone();
            for line in &mut closed {
                line.push(line[0]);
            }
            // Coincident neighbours around the ring are still an error.
            chord_parameters(&closed, "u", |l, k| (k, l))?;
            (
                Basis::PeriodicCubic { count: nu },
                (0..nu).map(|i| i as f64 / nu as f64).collect(),
            )
        } else {
            let u_parameters = chord_parameters(&u_lines, "u", |l, k| (k, l))?;
            let u_degree = 3.min(nu - 1);
            (
                Basis::Open {
                    degree: u_degree,
                    knots: averaged_knots(u_degree, &u_parameters),
                },
                u_parameters,
            )
        };

        // Curves along v through each column, then along u through the intermediate points.
        let columns = solve_points(interpolation_matrix(&v_basis, &v_parameters), grid)?;
        let rows: Vec<Vec<Point3<f64>>> = (0..nv)
            .map(|j| (0..nu).map(|i| columns[i][j]).collect())
            .collect();
        let solved_rows = solve_points(interpolation_matrix(&u_basis, &u_parameters), &rows)?;
        let mut control_points = vec![Point3::origin(); nu * nv];
        for (j, row) in solved_rows.iter().enumerate() {
            for (i, p) in row.iter().enumerate() {
                control_points[i * nv + j] = *p;
            }
        }
        Ok(BSplinePatch {
            u_basis,
            v_basis,
            control_points,
            u_parameters,
            v_parameters,
        })
    }

    pub fn u_count(&self) -> usize {
        self.u_basis.control_count()
    }

    pub fn v_count(&self) -> usize {
        self.v_basis.control_count()
    }

    /// S(u, v), ∂S/∂u and ∂S/∂v.
    pub fn evaluate(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>, Vector3<f64>) {
        let bu = self.u_basis.evaluate(u);
        let bv = self.v_basis.evaluate(v);
        let nv = self.v_count();
        let mut s = Vector3::zeros();
        let mut su = Vector3::zeros();
        let mut sv = Vector3::zeros();
        for a in 0..bu.len {
            for b in 0..bv.len {
                let p = self.control_points[bu.indices[a] * nv + bv.indices[b]].coords;
                s += p * (bu.values[a] * bv.values[b]);
                su += p * (bu.derivatives[a] * bv.values[b]);
                sv += p * (bu.values[a] * bv.derivatives[b]);
            }
        }
        (Point3::from(s), su, sv)
    }

    pub fn point(&self, u: f64, v: f64) -> Point3<f64> {
        self.evaluate(u, v).0
    }

    /// The patch with every control point moved by `f` (contraction is such a map: B-splines
    /// are affine-invariant, so mapping control points maps the surface).
    pub fn map_control_points(
        &self,
        f: impl Fn(usize, usize, Point3<f64>) -> Point3<f64>,
    ) -> BSplinePatch {
        let nv = self.v_count();
        let mut out = self.clone();
        for (k, p) in out.control_points.iter_mut().enumerate() {
            *p = f(k / nv, k % nv, *p);
        }
        out
    }

    /// Control point (i, j).
    pub fn control(&self, i: usize, j: usize) -> Point3<f64> {
        self.control_points[i * self.v_count() + j]
    }

    /// The parameter point nearest to `x` and its distance, by a coarse sample and
    /// Gauss–Newton refinement. Open directions are clamped to [0, 1], the periodic one wraps.
    pub fn closest_point(&self, x: Point3<f64>) -> (f64, f64, f64) {
        const SAMPLES: usize = 16;
        let mut best = (0.0, 0.0, f64::INFINITY);
        let u_samples = if self.u_basis.is_periodic() {
            SAMPLES
        } else {
            SAMPLES - 1
        };
        for a in 0..=SAMPLES {
            for b in 0..=SAMPLES {
                let (u, v) = (a as f64 / u_samples as f64, b as f64 / SAMPLES as f64);
                let d = (self.point(u, v) - x).norm_squared();
                if d < best.2 {
                    best = (u, v, d);
                }
            }
        }
        let (mut u, mut v) = (best.0, best.1);
        for _ in 0..30 {
            let (s, su, sv) = self.evaluate(u, v);
            let r = s - x;
            let (a11, a12, a22) = (su.dot(&su), su.dot(&sv), sv.dot(&sv));
            let (g1, g2) = (su.dot(&r), sv.dot(&r));
            let det = a11 * a22 - a12 * a12;
            if det <= 0.0 {
                break;
            }
            let du = -(a22 * g1 - a12 * g2) / det;
            let dv = -(a11 * g2 - a12 * g1) / det;
            let new_u = if self.u_basis.is_periodic() {
                (u + du).rem_euclid(1.0)
            } else {
                (u + du).clamp(0.0, 1.0)
            };
            let new_v = (v + dv).clamp(0.0, 1.0);
            let step = (new_u - u).abs().max((new_v - v).abs());
            u = new_u;
            v = new_v;
            if step < 1e-13 {
                break;
            }
        }
        let distance = (self.point(u, v) - x).norm();
        (u, v, distance)
    }
}

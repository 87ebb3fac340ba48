//! A 2D thin-plate-spline warp (Bookstein 1989): the smoothest map (least bending energy) that
//! carries each source point exactly onto its target.
//!
//! f(p) = a₀ + a₁·x + a₂·y + Σᵢ wᵢ·U(|p − pᵢ|), U(r) = r²·ln r, solved per output coordinate from
//! the (n + 3)-square system [K P; Pᵀ 0]. With at least three non-collinear points the system is
//! regular; an affine map is reproduced exactly (all wᵢ = 0).

use nalgebra::{DMatrix, DVector, Point2};

#[derive(Debug, Clone, PartialEq)]
pub struct ThinPlateSpline {
    sources: Vec<Point2<f64>>,
    /// Per output coordinate: n kernel weights then a₀, a₁, a₂.
    coefficients: [Vec<f64>; 2],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WarpError {
    #[error("a warp needs at least 3 feature points, got {0}")]
    TooFewPoints(usize),
    #[error("the feature points are collinear or repeated, so the warp is undetermined")]
    Singular,
}

fn kernel(r2: f64) -> f64 {
    if r2 <= 0.0 {
        0.0
    } else {
        0.5 * r2 * r2.ln()
    }
}

impl ThinPlateSpline {
    pub fn fit(sources: &[Point2<f64>], targets: &[Point2<f64>]) -> Result<Self, WarpError> {
        let n = sources.len();
        assert_eq!(n, targets.len(), "one target per source");
        if n < 3 {
            return Err(WarpError::TooFewPoints(n));
        }
        let mut a = DMatrix::zeros(n + 3, n + 3);
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = kernel((sources[i] - sources[j]).norm_squared());
            }
            a[(i, n)] = 1.0;
            a[(i, n + 1)] = sources[i].x;
            a[(i, n + 2)] = sources[i].y;
            a[(n, i)] = 1.0;
            a[(n + 1, i)] = sources[i].x;
            a[(n + 2, i)] = sources[i].y;
        }
        let lu = a.lu();
        let mut coefficients = [Vec::new(), Vec::new()];
        for (k, out) in coefficients.iter_mut().enumerate() {
            let mut b = DVector::zeros(n + 3);
            for i in 0..n {
                b[i] = targets[i][k];
            }
            let x = lu.solve(&b).ok_or(WarpError::Singular)?;
            if x.iter().any(|v| !v.is_finite()) {
                return Err(WarpError::Singular);
            }
            *out = x.iter().copied().collect();
        }
        Ok(ThinPlateSpline {
            sources: sources.to_vec(),
            coefficients,
        })
    }

    pub fn apply(&self, p: Point2<f64>) -> Point2<f64> {
        let n = self.sources.len();
        let mut out = [0.0; 2];
        for (k, c) in self.coefficients.iter().enumerate() {
            let mut value = c[n] + c[n + 1] * p.x + c[n + 2] * p.y;
            for (i, s) in self.sources.iter().enumerate() {
                value += c[i] * kernel((p - s).norm_squared());
            }
            out[k] = value;
        }
        Point2::new(out[0], out[1])
    }
}

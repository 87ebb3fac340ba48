//! The map a muscle's anchors define: atlas coordinates → the face's texture coordinates, from
//! a few named feature points alone.
//!
//! The map is the similarity (rotation, uniform scale, translation; no reflection) that takes
//! the anchors onto the face's best in the least-squares sense: exact for two, and for more
//! the one whose scale the widest pairs dominate (the eyes' outer corners over their inner
//! ones), so one misplaced landmark moves the muscle less. Anchors that all coincide define no
//! map.

use nalgebra::{Matrix2, Point2, Vector2};

/// `p ↦ linear · p + offset`, `linear` a rotation times a scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchorMap {
    pub linear: Matrix2<f64>,
    pub offset: Vector2<f64>,
}

/// Anchors whose spread (root mean square distance from their centroid) is below this define
/// no map.
const DEGENERATE_SPREAD: f64 = 1e-9;

impl AnchorMap {
    /// The similarity taking `sources` onto `targets` (same length, at least 2) best; `None`
    /// when the sources coincide.
    pub fn fit(sources: &[Point2<f64>], targets: &[Point2<f64>]) -> Option<AnchorMap> {
        if sources.len() < 2 || sources.len() != targets.len() {
            return None;
        }
        let n = sources.len() as f64;
        let mean =
            |points: &[Point2<f64>]| points.iter().fold(Vector2::zeros(), |s, p| s + p.coords) / n;
        let (source_mean, target_mean) = (mean(sources), mean(targets));
        // Minimising Σ |(a + ib)·p − q|² over the centred points, as complex numbers.
        let (mut spread, mut dot, mut cross) = (0.0, 0.0, 0.0);
        for (s, t) in sources.iter().zip(targets) {
            let p = s.coords - source_mean;
            let q = t.coords - target_mean;
            spread += p.norm_squared();
            dot += p.dot(&q);
            cross += p.x * q.y - p.y * q.x;
        }
        if spread / n < DEGENERATE_SPREAD * DEGENERATE_SPREAD {
            return None;
        }
        let (a, b) = (dot / spread, cross / spread);
        let linear = Matrix2::new(a, -b, b, a);
        Some(AnchorMap {
            linear,
            offset: target_mean - linear * source_mean,
        })
    }

    pub fn apply(&self, p: Point2<f64>) -> Point2<f64> {
        Point2::from(self.linear * p.coords + self.offset)
    }
}

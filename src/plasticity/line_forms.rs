//! The forms of the wrinkle lines in the face's own frame: which region each line lies in, how
//! it is oriented, and, near the eyes, how it sits against the lateral canthus. This is what
//! the run records per region and what the tests check against the classic forms.
//!
//! **The face's frame** comes from its feature points (the anatomy stage's, carried to 3D on the
//! face at rest): x̂ from the right to the left outer eye corner (`right_eye_outer` →
//! `left_eye_outer`), ŷ from `chin` to `forehead` with its x̂ part removed. "Horizontal" and
//! "vertical" mean x̂ and ŷ; a line's orientation is the principal axis of its samples projected
//! on that plane (length-weighted), as an angle in [0°, 90°] from x̂.
//!
//! **Regions**: a line belongs to the region (of its samples' triangles, by the majority of
//! their corners) where most of its length lies. Periorbital lines are split by the eye nearer
//! to their centroid: those whose centroid lies lateral of that eye's lateral canthus are
//! crow's feet, the others lower-lid lines when below the eye's middle (between its corners)
//! and upper-lid lines above. Crow's feet are the lateral canthal lines, the lines that fan
//! from the outer eye corner over the skin lateral of it (Carruthers et al., "A validated
//! grading scale for crow's feet", Dermatol Surg 2008;34 Suppl 2:S173); lines whose middle lies
//! medial of the corner lie on the lids. (Before, the split was at the eye's middle, so lines
//! on the lateral half of each lid counted as crow's feet; [`LineForm`] keeps both distances so
//! either split can be reported.)
//! **Against the canthus**: a crow's foot's ray angle is the length-weighted mean angle between
//! each segment and the ray from the lateral canthus to the segment's middle (axial, in
//! [0°, 90°]); its lateral fraction is the share of its length beyond the canthus (farther from
//! the midline than the outer eye corner).

use super::WrinkleLine;
use crate::anatomy::{FeaturePair, Region};
use crate::mesh::{FaceMesh, UvLocator};
use nalgebra::{Point3, Vector3};
use std::collections::BTreeMap;

/// The face's frame and the two lateral canthi, on the face at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceFrame {
    pub origin: Point3<f64>,
    pub horizontal: Vector3<f64>,
    pub vertical: Vector3<f64>,
    pub right_canthus: Point3<f64>,
    pub left_canthus: Point3<f64>,
    pub right_inner: Point3<f64>,
    pub left_inner: Point3<f64>,
}

/// A feature point on the face at rest; `None` if missing or off the chart.
fn feature_point(
    mesh: &FaceMesh,
    locator: &UvLocator,
    features: &[FeaturePair],
    name: &str,
) -> Option<Point3<f64>> {
    let (_, _, uv) = features.iter().find(|(n, _, _)| n == name)?;
    let (t, w) = *locator.locate(mesh, *uv).first()?;
    Some(crate::geometry::interpolate_3d(w, mesh.triangle_points(t)))
}

impl FaceFrame {
    /// From the anatomy stage's feature points; `None` where one is missing.
    pub fn from_features(mesh: &FaceMesh, features: &[FeaturePair]) -> Option<FaceFrame> {
        let locator = UvLocator::new(mesh);
        let at = |name: &str| feature_point(mesh, &locator, features, name);
        let (right_canthus, left_canthus) = (at("right_eye_outer")?, at("left_eye_outer")?);
        let (chin, forehead) = (at("chin")?, at("forehead")?);
        let horizontal = (left_canthus - right_canthus).try_normalize(1e-12)?;
        let up = forehead - chin;
        let vertical = (up - horizontal * up.dot(&horizontal)).try_normalize(1e-12)?;
        Some(FaceFrame {
            origin: Point3::from((right_canthus.coords + left_canthus.coords) / 2.0),
            horizontal,
            vertical,
            right_canthus,
            left_canthus,
            right_inner: at("right_eye_inner")?,
            left_inner: at("left_eye_inner")?,
        })
    }

    /// (x, y) in the frame, m.
    pub fn plane(&self, p: &Point3<f64>) -> (f64, f64) {
        let d = p - self.origin;
        (d.dot(&self.horizontal), d.dot(&self.vertical))
    }
}

/// What a line's form is, for the classic places.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LineKind {
    /// A region other than the eyes'.
    Region(Region),
    CrowsFeet,
    LowerLid,
    UpperLid,
}

impl LineKind {
    pub fn as_str(self) -> &'static str {
        match self {
            LineKind::Region(r) => r.as_str(),
            LineKind::CrowsFeet => "crows_feet",
            LineKind::LowerLid => "lower_lid",
            LineKind::UpperLid => "upper_lid",
        }
    }
}

/// One line's form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineForm {
    pub kind: LineKind,
    pub length_m: f64,
    /// The principal axis's angle from the face's horizontal, degrees in [0, 90].
    pub angle_from_horizontal_deg: f64,
    /// Crow's feet: mean angle to the ray from the lateral canthus, degrees in [0, 90].
    pub canthus_ray_deg: f64,
    /// Crow's feet: the share of the length beyond the lateral canthus.
    pub lateral_fraction: f64,
    /// Periorbital lines: how far the centroid lies lateral of the nearer eye's lateral
    /// canthus (negative medial of it), m; 0 elsewhere.
    pub centroid_lateral_of_canthus_m: f64,
    /// Periorbital lines: how far the centroid lies lateral of the nearer eye's middle, m.
    pub centroid_lateral_of_eye_middle_m: f64,
    pub deepest_m: f64,
}

/// The form of every line, in line order.
pub fn line_forms(
    mesh: &FaceMesh,
    vertex_regions: &[Region],
    frame: &FaceFrame,
    lines: &[WrinkleLine],
) -> Vec<LineForm> {
    let triangle_regions = crate::skin::model::triangle_regions(mesh, vertex_regions);
    lines
        .iter()
        .map(|line| line_form(&triangle_regions, frame, line))
        .collect()
}

fn axial_angle_deg(dx: f64, dy: f64) -> f64 {
    let a = dy.atan2(dx).to_degrees().abs();
    if a > 90.0 {
        180.0 - a
    } else {
        a
    }
}

/// A segment in the face's plane: its ends (x, y) and its length on the skin, m.
type Segment = ((f64, f64), (f64, f64), f64);

fn line_form(triangle_regions: &[Region], frame: &FaceFrame, line: &WrinkleLine) -> LineForm {
    let mut by_region: BTreeMap<Region, f64> = BTreeMap::new();
    let (mut sxx, mut sxy, mut syy, mut total) = (0.0, 0.0, 0.0, 0.0);
    let (mut cx, mut cy) = (0.0, 0.0);
    let segments: Vec<Segment> = line
        .samples
        .windows(2)
        .map(|w| {
            let (a, b) = (frame.plane(&w[0].position_m), frame.plane(&w[1].position_m));
            (a, b, (w[1].position_m - w[0].position_m).norm())
        })
        .collect();
    for (w, &(a, b, length)) in line.samples.windows(2).zip(&segments) {
        *by_region
            .entry(triangle_regions[w[0].triangle as usize])
            .or_default() += length;
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let n = (dx * dx + dy * dy).sqrt().max(1e-300);
        sxx += length * dx * dx / (n * n);
        sxy += length * dx * dy / (n * n);
        syy += length * dy * dy / (n * n);
        cx += length * 0.5 * (a.0 + b.0);
        cy += length * 0.5 * (a.1 + b.1);
        total += length;
    }
    let total = total.max(1e-300);
    let (cx, cy) = (cx / total, cy / total);
    let (_, _, axis) = crate::skin::symmetric_eigen(sxx, sxy, syy);
    let region = by_region
        .iter()
        .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(a.0)))
        .map_or(Region::Cheek, |(r, _)| *r);
    let deepest_m = line.samples.iter().map(|s| s.depth_m).fold(0.0, f64::max);
    let mut form = LineForm {
        kind: LineKind::Region(region),
        length_m: total,
        angle_from_horizontal_deg: axial_angle_deg(axis[0], axis[1]),
        canthus_ray_deg: 0.0,
        lateral_fraction: 0.0,
        centroid_lateral_of_canthus_m: 0.0,
        centroid_lateral_of_eye_middle_m: 0.0,
        deepest_m,
    };
    if region != Region::Periorbital {
        return form;
    }
    let right = frame.plane(&frame.right_canthus);
    let left = frame.plane(&frame.left_canthus);
    let (rin, lin) = (
        frame.plane(&frame.right_inner),
        frame.plane(&frame.left_inner),
    );
    // The nearer eye, by the distance of the centroid from its corners' middle.
    let right_mid = (0.5 * (right.0 + rin.0), 0.5 * (right.1 + rin.1));
    let left_mid = (0.5 * (left.0 + lin.0), 0.5 * (left.1 + lin.1));
    let dist = |m: (f64, f64)| ((cx - m.0).powi(2) + (cy - m.1).powi(2)).sqrt();
    let (canthus, middle, lateral_sign) = if dist(right_mid) <= dist(left_mid) {
        (right, right_mid, -1.0)
    } else {
        (left, left_mid, 1.0)
    };
    form.centroid_lateral_of_canthus_m = (cx - canthus.0) * lateral_sign;
    form.centroid_lateral_of_eye_middle_m = (cx - middle.0) * lateral_sign;
    form.kind = if form.centroid_lateral_of_canthus_m > 0.0 {
        LineKind::CrowsFeet
    } else if cy < middle.1 {
        LineKind::LowerLid
    } else {
        LineKind::UpperLid
    };
    let (mut ray, mut lateral) = (0.0, 0.0);
    for &(a, b, length) in &segments {
        let mid = (0.5 * (a.0 + b.0), 0.5 * (a.1 + b.1));
        let (rx, ry) = (mid.0 - canthus.0, mid.1 - canthus.1);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let cos = (rx * dx + ry * dy).abs()
            / ((rx * rx + ry * ry).sqrt() * (dx * dx + dy * dy).sqrt()).max(1e-300);
        ray += length * cos.min(1.0).acos().to_degrees();
        if (mid.0 - canthus.0) * lateral_sign > 0.0 {
            lateral += length;
        }
    }
    form.canthus_ray_deg = ray / total;
    form.lateral_fraction = lateral / total;
    form
}

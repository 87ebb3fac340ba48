//! Stage `anatomy`: the atlas's muscle key points carried onto a face (§2.2 of the paper).
//!
//! Inputs: the [`Atlas`] (muscles drawn once in atlas coordinates), the face's [`Landmarks`]
//! (the atlas's feature points on this face) and the face mesh of stage `face`.
//! 1. A thin-plate-spline warp carries atlas coordinates onto the face's texture space; it maps
//!    each atlas feature point exactly onto the face's. A muscle that names its `anchors`
//!    follows the map those features alone define instead ([`AnchorMap`]): a muscle that arises
//!    from bone is placed by bone-fixed features, not pulled by every feature of the face
//!    (brow hair included).
//! 2. Each warped key point is located in the face's UV triangulation; its barycentric weights
//!    in that UV triangle, applied to the same triangle in 3D, give its position on the skin.
//!    A point in no UV triangle is an error naming the muscle and key point. A point in several
//!    (UV seams, UV folds) is accepted when they all give the same 3D point within 1 µm (shared
//!    edges and vertices), taking the lowest triangle id; otherwise it is an error — a silent
//!    choice between two places on the face would put a muscle in the wrong one.
//! 3. Region seeds are warped the same way; each vertex takes the region of the nearest seed
//!    in texture space (a seam vertex by its first corner's UV).
//!
//! Output (`skinage.anatomy.v2`): per muscle its key points on the skin (metres) with the unit
//! surface normal there (barycentric blend of vertex normals), a paired sphincter's canthi
//! mapped the same way (the warp takes a feature point onto the face's own landmark), and the
//! region of every vertex.

mod anchors;
mod atlas;
mod landmarks;
mod regions;

pub use anchors::AnchorMap;
pub use atlas::{Atlas, AtlasError, AtlasMuscle, MuscleId, MuscleKind, Side};
pub use landmarks::{
    known_topology, KnownTopology, Landmark, LandmarkError, Landmarks, Topology, KNOWN_TOPOLOGIES,
};
pub use regions::Region;

use crate::geometry::interpolate_3d;
use crate::geometry::tps::{ThinPlateSpline, WarpError};
use crate::mesh::{FaceMesh, TriangleId, UvLocator};
use crate::record::{CanonicalEncode, CanonicalWriter};
use nalgebra::{Point2, Point3, Vector3};
use std::path::PathBuf;

/// Positions closer than this are the same point of skin (a shared edge, a seam).
const SAME_POINT_M: f64 = 1e-6;

/// How far (in UV units) a mapped point may fall outside the face's UV chart and still be moved
/// to its nearest point: half an eye opening's width on the ICT-FaceKit layout (0.06). Farther
/// than this the point is off the face, an error.
const OPENING_RIM_UV: f64 = 0.03;

/// A point of the atlas carried onto the skin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    pub atlas_uv: Point2<f64>,
    pub face_uv: Point2<f64>,
    pub triangle: TriangleId,
    pub weights: [f64; 3],
    pub position_m: Point3<f64>,
    /// Unit outward surface normal.
    pub normal: Vector3<f64>,
}

/// One muscle on the face. `key_points[i][j]`: i across the fibres (u), j along them (v).
#[derive(Debug, Clone, PartialEq)]
pub struct MappedMuscle {
    pub id: MuscleId,
    pub name: String,
    pub kind: MuscleKind,
    pub side: Side,
    pub region: Region,
    pub key_points: Vec<Vec<SurfacePoint>>,
    pub centre: Option<SurfacePoint>,
    /// A paired sphincter's medial and lateral canthus on the skin (the atlas's `canthi`).
    pub canthi: Option<[SurfacePoint; 2]>,
}

/// A feature point: its name, its atlas position, its position on this face's texture.
pub type FeaturePair = (String, Point2<f64>, Point2<f64>);

/// The anatomy stage's output.
#[derive(Debug, Clone, PartialEq)]
pub struct AnatomyOutput {
    pub muscles: Vec<MappedMuscle>,
    /// Region of every vertex of the face.
    pub vertex_regions: Vec<Region>,
    /// Each feature point: name, atlas position, position on this face's texture.
    pub features: Vec<FeaturePair>,
}

#[derive(Debug, thiserror::Error)]
pub enum AnatomyError {
    #[error(transparent)]
    Atlas(#[from] AtlasError),
    #[error(transparent)]
    Landmark(#[from] LandmarkError),
    #[error("{landmarks}: the atlas feature point `{feature}` is not given for this face")]
    FeatureMissing { feature: String, landmarks: PathBuf },
    #[error("{landmarks}: muscle `{muscle}`: its anchors {} coincide on this face, so they define no map", anchors.join(", "))]
    DegenerateAnchors {
        landmarks: PathBuf,
        muscle: String,
        anchors: Vec<String>,
    },
    #[error("{landmarks}: the feature points do not define a warp: {source}")]
    Warp {
        landmarks: PathBuf,
        source: WarpError,
    },
    #[error("{face}: muscle `{muscle}`, {point}: atlas ({:.4}, {:.4}) maps to UV ({:.4}, {:.4}), which no triangle of the face covers (outside its UV chart)", atlas.x, atlas.y, uv.x, uv.y)]
    OutsideChart {
        face: PathBuf,
        muscle: String,
        point: String,
        atlas: Point2<f64>,
        uv: Point2<f64>,
    },
    #[error("{face}: muscle `{muscle}`, {point}: UV ({:.4}, {:.4}) lies in overlapping UV triangles {} and {}, {separation_m:.4} m apart on the face", uv.x, uv.y, first.0, second.0)]
    OverlappingUv {
        face: PathBuf,
        muscle: String,
        point: String,
        uv: Point2<f64>,
        first: TriangleId,
        second: TriangleId,
        separation_m: f64,
    },
}

/// The inputs of the anatomy stage.
pub struct AnatomyInputs<'a> {
    pub atlas: &'a Atlas,
    pub landmarks: &'a Landmarks,
    pub mesh: &'a FaceMesh,
    /// The face file, for messages.
    pub face_path: &'a std::path::Path,
}

struct SurfaceMapper<'a> {
    warp: ThinPlateSpline,
    locator: UvLocator,
    mesh: &'a FaceMesh,
    normals: Vec<Vector3<f64>>,
    face_path: &'a std::path::Path,
}

impl SurfaceMapper<'_> {
    fn map(
        &self,
        muscle: &str,
        point: String,
        atlas_uv: Point2<f64>,
        anchored: Option<&AnchorMap>,
    ) -> Result<SurfacePoint, AnatomyError> {
        let face_uv = match anchored {
            Some(map) => map.apply(atlas_uv),
            None => self.warp.apply(atlas_uv),
        };
        let mut hits = self.locator.locate(self.mesh, face_uv);
        if hits.is_empty() {
            // A point inside an eye or mouth opening of an open face belongs to its rim.
            hits.extend(self.locator.nearest(self.mesh, face_uv, OPENING_RIM_UV));
        }
        let Some(&(triangle, weights)) = hits.first() else {
            return Err(AnatomyError::OutsideChart {
                face: self.face_path.to_owned(),
                muscle: muscle.to_owned(),
                point,
                atlas: atlas_uv,
                uv: face_uv,
            });
        };
        let position_m = interpolate_3d(weights, self.mesh.triangle_points(triangle));
        for &(other, other_weights) in &hits[1..] {
            let other_position = interpolate_3d(other_weights, self.mesh.triangle_points(other));
            let separation_m = (other_position - position_m).norm();
            if separation_m > SAME_POINT_M {
                return Err(AnatomyError::OverlappingUv {
                    face: self.face_path.to_owned(),
                    muscle: muscle.to_owned(),
                    point,
                    uv: face_uv,
                    first: triangle,
                    second: other,
                    separation_m,
                });
            }
        }
        let [a, b, c] = self.mesh.triangle_vertices[triangle.index()];
        let blended = self.normals[a.index()] * weights[0]
            + self.normals[b.index()] * weights[1]
            + self.normals[c.index()] * weights[2];
        Ok(SurfacePoint {
            atlas_uv,
            face_uv,
            triangle,
            weights,
            position_m,
            normal: blended.try_normalize(0.0).unwrap_or_else(Vector3::z),
        })
    }
}

/// The atlas → face warp from the feature points both name.
pub fn feature_warp(
    atlas: &Atlas,
    landmarks: &Landmarks,
    mesh: &FaceMesh,
) -> Result<(ThinPlateSpline, Vec<FeaturePair>), AnatomyError> {
    let mut features = Vec::new();
    for (name, atlas_point) in &atlas.features {
        let face_point =
            landmarks
                .face_uv(name, mesh)?
                .ok_or_else(|| AnatomyError::FeatureMissing {
                    feature: name.clone(),
                    landmarks: landmarks.path.clone(),
                })?;
        features.push((name.clone(), *atlas_point, face_point));
    }
    let sources: Vec<Point2<f64>> = features.iter().map(|f| f.1).collect();
    let targets: Vec<Point2<f64>> = features.iter().map(|f| f.2).collect();
    let warp = ThinPlateSpline::fit(&sources, &targets).map_err(|source| AnatomyError::Warp {
        landmarks: landmarks.path.clone(),
        source,
    })?;
    Ok((warp, features))
}

/// The map `muscle`'s anchors define (their atlas positions onto this face's), if it names any.
fn anchor_map(
    muscle: &AtlasMuscle,
    features: &[FeaturePair],
    landmarks: &Landmarks,
) -> Result<Option<AnchorMap>, AnatomyError> {
    if muscle.anchors.is_empty() {
        return Ok(None);
    }
    let mut targets = Vec::with_capacity(muscle.anchors.len());
    for (name, _) in &muscle.anchors {
        let face =
            features
                .iter()
                .find(|f| &f.0 == name)
                .ok_or_else(|| AnatomyError::FeatureMissing {
                    feature: name.clone(),
                    landmarks: landmarks.path.clone(),
                })?;
        targets.push(face.2);
    }
    let sources: Vec<Point2<f64>> = muscle.anchors.iter().map(|a| a.1).collect();
    let degenerate = || AnatomyError::DegenerateAnchors {
        landmarks: landmarks.path.clone(),
        muscle: muscle.name.clone(),
        anchors: muscle.anchors.iter().map(|a| a.0.clone()).collect(),
    };
    let map = AnchorMap::fit(&sources, &targets).ok_or_else(degenerate)?;
    // The face's anchors all in one place would shrink the muscle to a point.
    if map.linear.determinant() <= 1e-12 {
        return Err(degenerate());
    }
    Ok(Some(map))
}

/// The first texture coordinate of each vertex, in triangle order.
fn first_vertex_texcoords(mesh: &FaceMesh) -> Vec<Point2<f64>> {
    let mut uvs = vec![None; mesh.vertex_count()];
    for (t, corners) in mesh.triangle_vertices.iter().zip(&mesh.corner_texcoords) {
        for k in 0..3 {
            uvs[t[k].index()].get_or_insert(corners[k]);
        }
    }
    uvs.into_iter()
        .map(|uv| uv.unwrap_or(Point2::origin()))
        .collect()
}

/// Runs the anatomy stage.
pub fn map_anatomy(inputs: &AnatomyInputs<'_>) -> Result<AnatomyOutput, AnatomyError> {
    let (warp, features) = feature_warp(inputs.atlas, inputs.landmarks, inputs.mesh)?;
    let mapper = SurfaceMapper {
        locator: UvLocator::new(inputs.mesh),
        normals: inputs.mesh.vertex_normals(),
        mesh: inputs.mesh,
        face_path: inputs.face_path,
        warp,
    };
    let mut muscles = Vec::with_capacity(inputs.atlas.muscles.len());
    for muscle in &inputs.atlas.muscles {
        let anchored = anchor_map(muscle, &features, inputs.landmarks)?;
        let anchored = anchored.as_ref();
        let mut key_points = Vec::with_capacity(muscle.grid.len());
        for (i, column) in muscle.grid.iter().enumerate() {
            let mut mapped = Vec::with_capacity(column.len());
            for (j, &p) in column.iter().enumerate() {
                mapped.push(mapper.map(
                    &muscle.name,
                    format!("key point ({i}, {j})"),
                    p,
                    anchored,
                )?);
            }
            key_points.push(mapped);
        }
        let centre = muscle
            .centre
            .map(|c| mapper.map(&muscle.name, "centre".into(), c, anchored))
            .transpose()?;
        let canthi = match muscle.canthi {
            Some([medial, lateral]) => Some([
                mapper.map(&muscle.name, "medial canthus".into(), medial, None)?,
                mapper.map(&muscle.name, "lateral canthus".into(), lateral, None)?,
            ]),
            None => None,
        };
        muscles.push(MappedMuscle {
            id: muscle.id,
            name: muscle.name.clone(),
            kind: muscle.kind,
            side: muscle.side,
            region: muscle.region,
            key_points,
            centre,
            canthi,
        });
    }
    let seeds: Vec<(Region, Point2<f64>)> = inputs
        .atlas
        .region_seeds
        .iter()
        .map(|&(region, p)| (region, mapper.warp.apply(p)))
        .collect();
    let vertex_regions = first_vertex_texcoords(inputs.mesh)
        .iter()
        .map(|uv| {
            seeds
                .iter()
                .min_by(|a, b| {
                    (a.1 - uv)
                        .norm_squared()
                        .total_cmp(&(b.1 - uv).norm_squared())
                })
                .map(|s| s.0)
                .unwrap_or(Region::Cheek)
        })
        .collect();
    Ok(AnatomyOutput {
        muscles,
        vertex_regions,
        features,
    })
}

fn encode_surface_point(w: &mut CanonicalWriter, p: &SurfacePoint) {
    w.point2(&p.atlas_uv).point2(&p.face_uv).u32(p.triangle.0);
    for x in p.weights {
        w.f64(x);
    }
    w.point3(&p.position_m);
    w.f64(p.normal.x).f64(p.normal.y).f64(p.normal.z);
}

impl CanonicalEncode for AnatomyOutput {
    fn canonical_bytes(&self) -> Vec<u8> {
        let mut w = CanonicalWriter::new("skinage.anatomy.v2");
        w.len(self.features.len());
        for (name, atlas, face) in &self.features {
            w.str(name).point2(atlas).point2(face);
        }
        w.len(self.muscles.len());
        for m in &self.muscles {
            w.u32(m.id.0 as u32)
                .str(&m.name)
                .str(m.kind.as_str())
                .str(m.side.as_str())
                .str(m.region.as_str());
            w.len(m.key_points.len()).len(m.key_points[0].len());
            for column in &m.key_points {
                for p in column {
                    encode_surface_point(&mut w, p);
                }
            }
            match &m.centre {
                Some(c) => {
                    w.u8(1);
                    encode_surface_point(&mut w, c);
                }
                None => {
                    w.u8(0);
                }
            }
            match &m.canthi {
                Some(canthi) => {
                    w.u8(1);
                    for c in canthi {
                        encode_surface_point(&mut w, c);
                    }
                }
                None => {
                    w.u8(0);
                }
            }
        }
        w.len(self.vertex_regions.len());
        for r in &self.vertex_regions {
            w.u8(r.index());
        }
        w.finish()
    }
}

//! A face's landmark file: where the atlas's feature points are on that face.
//!
//! ```toml
//! [features]
//! right_eye_outer = { vertex = 33 }          # a vertex id (0-based, file order of distinct `v`)
//! nose_tip = { uv = [0.5005, 0.6050] }       # or a texture coordinate
//! ```
//! A vertex on a UV seam has several texture coordinates; name it by `uv` instead.

use crate::mesh::{FaceMesh, VertexId};
use nalgebra::Point2;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(untagged)]
enum RawLandmark {
    Vertex { vertex: u32 },
    Uv { uv: [f64; 2] },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLandmarks {
    features: BTreeMap<String, RawLandmark>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Landmark {
    Vertex(VertexId),
    Uv(Point2<f64>),
}

/// A parsed landmark file, features sorted by name.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmarks {
    pub path: PathBuf,
    pub features: Vec<(String, Landmark)>,
}

#[derive(Debug, thiserror::Error)]
pub enum LandmarkError {
    #[error("{path}: cannot read the landmark file: {source}")]
    Unreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{path}: feature `{feature}`: {problem}")]
    BadFeature {
        path: PathBuf,
        feature: String,
        problem: String,
    },
}

impl Landmarks {
    pub fn load(path: &Path) -> Result<Landmarks, LandmarkError> {
        let text = std::fs::read_to_string(path).map_err(|source| LandmarkError::Unreadable {
            path: path.to_owned(),
            source,
        })?;
        Landmarks::parse(path, &text)
    }

    pub fn parse(path: &Path, text: &str) -> Result<Landmarks, LandmarkError> {
        let raw: RawLandmarks = toml::from_str(text).map_err(|e| LandmarkError::Syntax {
            path: path.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        let mut features = Vec::new();
        for (name, landmark) in raw.features {
            let landmark = match landmark {
                RawLandmark::Vertex { vertex } => Landmark::Vertex(VertexId(vertex)),
                RawLandmark::Uv { uv } if uv.iter().all(|x| x.is_finite()) => {
                    Landmark::Uv(Point2::new(uv[0], uv[1]))
                }
                RawLandmark::Uv { .. } => {
                    return Err(LandmarkError::BadFeature {
                        path: path.to_owned(),
                        feature: name,
                        problem: "the uv is not finite".into(),
                    })
                }
            };
            features.push((name, landmark));
        }
        Ok(Landmarks {
            path: path.to_owned(),
            features,
        })
    }

    /// The texture coordinate of feature `name` on `mesh`; `Ok(None)` if the file lacks it.
    pub fn face_uv(
        &self,
        name: &str,
        mesh: &FaceMesh,
    ) -> Result<Option<Point2<f64>>, LandmarkError> {
        let Some((_, landmark)) = self.features.iter().find(|(n, _)| n == name) else {
            return Ok(None);
        };
        let bad = |problem: String| LandmarkError::BadFeature {
            path: self.path.clone(),
            feature: name.to_owned(),
            problem,
        };
        match *landmark {
            Landmark::Uv(uv) => Ok(Some(uv)),
            Landmark::Vertex(v) => {
                if v.index() >= mesh.vertex_count() {
                    return Err(bad(format!(
                        "vertex {} of a face with {}",
                        v.0,
                        mesh.vertex_count()
                    )));
                }
                let mut uvs: Vec<Point2<f64>> = Vec::new();
                for (t, corners) in mesh.triangle_vertices.iter().zip(&mesh.corner_texcoords) {
                    for k in 0..3 {
                        if t[k] == v && !uvs.contains(&corners[k]) {
                            uvs.push(corners[k]);
                        }
                    }
                }
                match uvs.as_slice() {
                    [uv] => Ok(Some(*uv)),
                    [] => Err(bad(format!("vertex {} is in no triangle", v.0))),
                    _ => Err(bad(format!(
                        "vertex {} lies on a UV seam ({} texture coordinates); give `uv` instead",
                        v.0,
                        uvs.len()
                    ))),
                }
            }
        }
    }
}

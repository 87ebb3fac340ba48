//! Scene files: TOML → a validated [`Scene`].
//!
//! The raw structs mirror the file and reject unknown keys; [`Scene::load`] resolves paths
//! (relative to the scene file), checks ranges and fails naming the key. Stage code only ever
//! sees a `Scene`, so it never re-checks its input.
//!
//! ```toml
//! [scene]
//! name = "default"          # [a-z0-9_-]{1,64}: names output files
//! golden = false            # whether `golden check` runs it (later)
//!
//! [face]
//! mesh = "faces/lee_perry_smith/head.obj"
//! unit = "m"                # length unit of the file: "mm", "cm" or "m"
//! scale = 0.93              # extra factor for files without physical units (default 1)
//! texture = "faces/lee_perry_smith/lambertian.jpg"   # optional colour texture
//! landmarks = "faces/lee_perry_smith/landmarks.toml"  # feature points for the anatomy warp
//! subdivision = 0           # Loop subdivision levels, 0..=4 (0 = as loaded)
//!
//! [anatomy]                 # optional: without it the run stops after the face stage
//! atlas = "anatomy/atlas.toml"
//! ```

use crate::mesh::{LengthUnit, LoadOptions};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Highest Loop subdivision level a scene may ask for (×4 triangles per level).
pub const MAX_SUBDIVISION_LEVEL: u32 = 4;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    scene: RawSceneHeader,
    face: RawFace,
    anatomy: Option<RawAnatomy>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAnatomy {
    atlas: PathBuf,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSceneHeader {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    golden: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFace {
    mesh: PathBuf,
    unit: LengthUnit,
    scale: Option<f64>,
    texture: Option<PathBuf>,
    landmarks: Option<PathBuf>,
    subdivision: Option<u32>,
}

/// The face a scene runs on.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceSpec {
    pub mesh_path: PathBuf,
    pub texture_path: Option<PathBuf>,
    /// Where the atlas's feature points are on this face (needed by the anatomy stage).
    pub landmarks_path: Option<PathBuf>,
    pub load: LoadOptions,
    pub subdivision_levels: u32,
}

/// A validated scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub name: String,
    pub description: String,
    pub golden: bool,
    /// The scene file as read, byte for byte (it is attached to the run).
    pub source_bytes: Vec<u8>,
    pub source_path: PathBuf,
    pub face: FaceSpec,
    /// The anatomy atlas; without one the run stops after the face stage.
    pub atlas_path: Option<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: cannot read the scene file: {source}")]
    Unreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{path}: `{key}` = {value}: {expected}")]
    OutOfRange {
        path: PathBuf,
        key: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("{path}: `{key}` is required: {reason}")]
    Missing {
        path: PathBuf,
        key: &'static str,
        reason: &'static str,
    },
    #[error("{path}: `{key}` names {file}, which does not exist")]
    MissingFile {
        path: PathBuf,
        key: &'static str,
        file: PathBuf,
    },
}

fn valid_name(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let bytes = std::fs::read(path).map_err(|source| SceneError::Unreadable {
            path: path.to_owned(),
            source,
        })?;
        Scene::parse(path, bytes)
    }

    /// Validates scene text; relative file names resolve against `path`'s folder.
    pub fn parse(path: &Path, bytes: Vec<u8>) -> Result<Scene, SceneError> {
        let text = std::str::from_utf8(&bytes).map_err(|_| SceneError::Syntax {
            path: path.to_owned(),
            message: "the scene file is not UTF-8 text".into(),
        })?;
        let raw: RawScene = toml::from_str(text).map_err(|e| SceneError::Syntax {
            path: path.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        let out_of_range = |key, value: String, expected| SceneError::OutOfRange {
            path: path.to_owned(),
            key,
            value,
            expected,
        };
        if !valid_name(&raw.scene.name) {
            return Err(out_of_range(
                "scene.name",
                format!("{:?}", raw.scene.name),
                "1 to 64 characters of a-z, 0-9, '-' and '_'",
            ));
        }
        let scale = raw.face.scale.unwrap_or(1.0);
        if !(scale.is_finite() && scale > 0.0) {
            return Err(out_of_range(
                "face.scale",
                scale.to_string(),
                "a finite number above 0",
            ));
        }
        let subdivision_levels = raw.face.subdivision.unwrap_or(0);
        if subdivision_levels > MAX_SUBDIVISION_LEVEL {
            return Err(out_of_range(
                "face.subdivision",
                subdivision_levels.to_string(),
                "an integer from 0 to 4",
            ));
        }
        let folder = path.parent().unwrap_or(Path::new(""));
        let resolve = |key: &'static str, file: &Path| -> Result<PathBuf, SceneError> {
            let resolved = folder.join(file);
            if resolved.is_file() {
                Ok(resolved)
            } else {
                Err(SceneError::MissingFile {
                    path: path.to_owned(),
                    key,
                    file: resolved,
                })
            }
        };
        let face = FaceSpec {
            mesh_path: resolve("face.mesh", &raw.face.mesh)?,
            texture_path: raw
                .face
                .texture
                .as_deref()
                .map(|t| resolve("face.texture", t))
                .transpose()?,
            landmarks_path: raw
                .face
                .landmarks
                .as_deref()
                .map(|t| resolve("face.landmarks", t))
                .transpose()?,
            load: LoadOptions {
                unit: raw.face.unit,
                scale,
            },
            subdivision_levels,
        };
        let atlas_path = raw
            .anatomy
            .as_ref()
            .map(|a| resolve("anatomy.atlas", &a.atlas))
            .transpose()?;
        if atlas_path.is_some() && face.landmarks_path.is_none() {
            return Err(SceneError::Missing {
                path: path.to_owned(),
                key: "face.landmarks",
                reason: "the anatomy stage warps the atlas onto the face through its landmarks",
            });
        }
        Ok(Scene {
            name: raw.scene.name,
            description: raw.scene.description,
            golden: raw.scene.golden,
            source_bytes: bytes,
            source_path: path.to_owned(),
            face,
            atlas_path,
        })
    }

    /// The scene with its face replaced by another mesh (its texture dropped: a texture belongs
    /// to one UV layout). `unit` and `scale` default to the scene's. Landmarks: `landmarks`, or
    /// else `<stem>.landmarks.toml` beside the mesh; with neither, a scene with anatomy fails.
    pub fn with_face(
        mut self,
        mesh_path: PathBuf,
        unit: Option<LengthUnit>,
        scale: Option<f64>,
        landmarks: Option<PathBuf>,
    ) -> Result<Scene, SceneError> {
        if !mesh_path.is_file() {
            return Err(SceneError::MissingFile {
                path: self.source_path.clone(),
                key: "--face",
                file: mesh_path,
            });
        }
        if let Some(scale) = scale {
            if !(scale.is_finite() && scale > 0.0) {
                return Err(SceneError::OutOfRange {
                    path: self.source_path.clone(),
                    key: "--scale",
                    value: scale.to_string(),
                    expected: "a finite number above 0",
                });
            }
            self.face.load.scale = scale;
        }
        if let Some(unit) = unit {
            self.face.load.unit = unit;
        }
        let beside = mesh_path.with_extension("landmarks.toml");
        self.face.landmarks_path = match landmarks {
            Some(path) if path.is_file() => Some(path),
            Some(path) => {
                return Err(SceneError::MissingFile {
                    path: self.source_path.clone(),
                    key: "--landmarks",
                    file: path,
                })
            }
            None if beside.is_file() => Some(beside),
            None if self.atlas_path.is_some() => return Err(SceneError::Missing {
                path: self.source_path.clone(),
                key: "--landmarks",
                reason:
                    "the scene maps anatomy, and no <face>.landmarks.toml lies beside the new face",
            }),
            None => None,
        };
        self.face.mesh_path = mesh_path;
        self.face.texture_path = None;
        Ok(self)
    }
}

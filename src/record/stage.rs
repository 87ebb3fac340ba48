//! Stages as values: a typed id, a version, typed input labels, the record a run keeps of each
//! and the key that names it. These live in `record`, the floor every stage and the run file
//! share, so that reading and checking a run needs nothing from the runner.

use super::{CanonicalWriter, Sha256Digest};
use std::collections::BTreeMap;
use std::fmt;

/// The pipeline's stages, in pipeline order. Strings appear only through [`StageId::as_str`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum StageId {
    /// Load, weld, validate and refine the face mesh.
    Face,
    /// Carry the atlas's muscle key points onto the face.
    Anatomy,
    /// Build the muscle patches, connective ties and principal directions.
    Muscles,
    /// Simulate one expression (one record per expression, its name the instance).
    Expressions,
    /// Accumulate the permanent wrinkles of a life of expressions on aging skin.
    Plasticity,
    /// The face's soft-tissue descent under gravity at each age.
    Sagging,
    /// Texture layers and images of the face at each age.
    Render,
}

impl StageId {
    pub const ALL: [StageId; 7] = [
        StageId::Face,
        StageId::Anatomy,
        StageId::Muscles,
        StageId::Expressions,
        StageId::Plasticity,
        StageId::Sagging,
        StageId::Render,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            StageId::Face => "face",
            StageId::Anatomy => "anatomy",
            StageId::Muscles => "muscles",
            StageId::Expressions => "expressions",
            StageId::Plasticity => "plasticity",
            StageId::Sagging => "sagging",
            StageId::Render => "render",
        }
    }

    /// Bumped whenever the stage's output for the same inputs and parameters may change.
    pub fn version(self) -> u32 {
        match self {
            StageId::Face => 1,
            StageId::Anatomy => 3,
            StageId::Muscles => 2,
            StageId::Expressions => 9,
            StageId::Plasticity => 7,
            StageId::Sagging => 2,
            StageId::Render => 7,
        }
    }

    pub fn from_name(name: &str) -> Option<StageId> {
        StageId::ALL.into_iter().find(|s| s.as_str() == name)
    }
}

/// A stage record's name: the stage, and for per-item stages the item (`expressions.smile`).
pub fn stage_name(stage: StageId, instance: Option<&str>) -> String {
    match instance {
        Some(i) => format!("{}.{i}", stage.as_str()),
        None => stage.as_str().to_owned(),
    }
}

/// Splits a record name into its stage and instance.
pub fn parse_stage_name(name: &str) -> Option<(StageId, Option<String>)> {
    match name.split_once('.') {
        Some((stage, instance)) if !instance.is_empty() => {
            StageId::from_name(stage).map(|s| (s, Some(instance.to_owned())))
        }
        Some(_) => None,
        None => StageId::from_name(name).map(|s| (s, None)),
    }
}

/// An input file of a run, carried as an attachment named by its role (never by its path).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum InputRole {
    Scene,
    FaceMesh,
    FaceTexture,
    FaceLandmarks,
    AnatomyAtlas,
    ExpressionsLibrary,
    AgingLibrary,
    AgingTrends,
}

impl InputRole {
    pub const ALL: [InputRole; 8] = [
        InputRole::Scene,
        InputRole::FaceMesh,
        InputRole::FaceTexture,
        InputRole::FaceLandmarks,
        InputRole::AnatomyAtlas,
        InputRole::ExpressionsLibrary,
        InputRole::AgingLibrary,
        InputRole::AgingTrends,
    ];

    /// The attachment's name in the run file.
    pub fn as_str(self) -> &'static str {
        match self {
            InputRole::Scene => "scene",
            InputRole::FaceMesh => "face.mesh",
            InputRole::FaceTexture => "face.texture",
            InputRole::FaceLandmarks => "face.landmarks",
            InputRole::AnatomyAtlas => "anatomy.atlas",
            InputRole::ExpressionsLibrary => "expressions.library",
            InputRole::AgingLibrary => "aging.library",
            InputRole::AgingTrends => "aging.trends",
        }
    }

    pub fn from_name(name: &str) -> Option<InputRole> {
        InputRole::ALL.into_iter().find(|r| r.as_str() == name)
    }
}

/// Where one input of a stage comes from. Its text (`file:<role>`, `stage:<stage>`) is hashed
/// into the stage key and written to the run file; it is parsed back only by [`InputLabel::parse`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputLabel {
    /// An input file, carried as the attachment of this role.
    File(InputRole),
    /// An upstream stage's output (its record without an instance).
    Stage(StageId),
}

impl InputLabel {
    pub fn parse(text: &str) -> Option<InputLabel> {
        match text.split_once(':')? {
            ("file", role) => InputRole::from_name(role).map(InputLabel::File),
            ("stage", stage) => StageId::from_name(stage).map(InputLabel::Stage),
            _ => None,
        }
    }
}

impl fmt::Display for InputLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InputLabel::File(role) => write!(f, "file:{}", role.as_str()),
            InputLabel::Stage(stage) => write!(f, "stage:{}", stage.as_str()),
        }
    }
}

impl serde::Serialize for InputLabel {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

/// One input of a stage: a file or another stage's output, by content hash.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StageInput {
    pub label: InputLabel,
    pub sha256: Sha256Digest,
}

/// What a run records of one stage. Everything but `wall_s` and `timed_notes` is a function of
/// the inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct StageRecord {
    pub stage: StageId,
    /// The item of a per-item stage (an expression's name), else `None`.
    pub instance: Option<String>,
    pub version: u32,
    /// Canonical bytes of the stage's parameters (its own format tag first).
    pub parameters: Vec<u8>,
    pub inputs: Vec<StageInput>,
    /// SHA-256 of name, version, parameters and input hashes: equal keys mean reusable output.
    pub key: Sha256Digest,
    /// SHA-256 of the canonical output bytes.
    pub output: Sha256Digest,
    /// Element counts (vertices, triangles, …), by name.
    pub counts: BTreeMap<String, u64>,
    /// Survivable problems, one line each.
    pub warnings: Vec<String>,
    /// How the stage ran, where a reader needs to know why (the step used and what set it).
    pub notes: Vec<String>,
    /// How the stage ran where that depends on timings (a choice made by timing candidates, which
    /// changes only the speed): not reproducible, and left out of a reproducible run as
    /// `wall_s` is.
    pub timed_notes: Vec<String>,
    /// Wall-clock seconds the stage took; the one field that is not reproducible.
    pub wall_s: f64,
}

/// The stage key: what must match for an earlier output to be reused.
pub fn stage_key(
    stage_name: &str,
    version: u32,
    parameters: &[u8],
    inputs: &[StageInput],
) -> Sha256Digest {
    let mut w = CanonicalWriter::new("skinage.stage_key.v1");
    w.str(stage_name).u32(version).bytes_with_len(parameters);
    w.len(inputs.len());
    for input in inputs {
        w.str(&input.label.to_string()).digest(&input.sha256);
    }
    Sha256Digest::of(&w.finish())
}

impl StageRecord {
    pub fn parameters_sha256(&self) -> Sha256Digest {
        Sha256Digest::of(&self.parameters)
    }

    /// `face`, `muscles`, `expressions.smile`, …
    pub fn name(&self) -> String {
        stage_name(self.stage, self.instance.as_deref())
    }

    /// The topic carrying the canonical output bytes: `/<stage>[/<instance>]/canonical`.
    pub fn canonical_topic(&self) -> String {
        match &self.instance {
            Some(i) => format!("/{}/{i}/canonical", self.stage.as_str()),
            None => format!("/{}/canonical", self.stage.as_str()),
        }
    }
}

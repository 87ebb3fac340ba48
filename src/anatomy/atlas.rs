//! The anatomy atlas: facial muscles drawn once, in atlas coordinates.
//!
//! Atlas coordinates are the texture coordinates of the MediaPipe canonical face (u to the
//! image right = the subject's left, v up), a frontal layout symmetric about u = 0.5. The file
//! (`pipelines/anatomy/atlas.toml`) holds:
//! - `[features]`: named feature points `name = [u, v]`; a face's landmark file must name the
//!   same points on that face;
//! - `[regions]`: seed points per skin region `region = [[u, v], …]`; a vertex belongs to the
//!   region of the nearest seed (after the warp); seeds off the midline are mirrored too;
//! - `[[muscle]]`: `name`, `kind` (`linear` | `sphincter`), `side` (`right` — the left twin is
//!   its mirror image u → 1 − u — or `midline`), `region`, and `rows` of key points: row j is
//!   one step along the fibres (v), listing its points across them (u). For a linear muscle row
//!   0 is the bony attachment; a sphincter's rows are closed rings from the innermost outward,
//!   and its `centre = [u, v]` is the point it contracts toward. A paired sphincter round the
//!   eye may name its palpebral fissure, `canthi = ["right_eye_inner", "right_eye_outer"]`:
//!   the feature points at its medial and lateral canthus (the left twin takes the `left_`
//!   features of the same names). Its lids close toward that fissure
//!   and its lateral fibres sweep round that lateral canthus; without it both are taken from
//!   the rings, which on a face whose UV layout bends round the eye lie where the warp puts
//!   them, not where the eye is.
//! - A muscle may name the feature points that place it, `anchors = ["right_eye_inner",
//!   "left_eye_inner"]`: its key points then follow the similarity that takes those features
//!   alone onto the face's (exactly for two, best in least squares for more;
//!   [`super::AnchorMap`]) instead of the warp through every feature. A muscle that arises from bone
//!   names bone-fixed features (the canthi are tied to the orbit by the palpebral ligaments),
//!   not brow hair, whose place over the bone differs from face to face. The left twin takes
//!   the names with `right_` and `left_` swapped.

use super::Region;
use nalgebra::Point2;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MuscleKind {
    Linear,
    Sphincter,
}

impl MuscleKind {
    pub fn as_str(self) -> &'static str {
        match self {
            MuscleKind::Linear => "linear",
            MuscleKind::Sphincter => "sphincter",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Right,
    Left,
    Midline,
}

impl Side {
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
            Side::Midline => "midline",
        }
    }
}

/// Index of a muscle in the atlas (and in every stage output after it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct MuscleId(pub u16);

impl MuscleId {
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAtlas {
    atlas: RawHeader,
    features: BTreeMap<String, [f64; 2]>,
    regions: BTreeMap<Region, Vec<[f64; 2]>>,
    muscle: Vec<RawMuscle>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHeader {
    name: String,
    #[serde(default)]
    description: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMuscle {
    name: String,
    kind: MuscleKind,
    side: Side,
    region: Region,
    centre: Option<[f64; 2]>,
    canthi: Option<[String; 2]>,
    anchors: Option<Vec<String>>,
    rows: Vec<Vec<[f64; 2]>>,
}

/// One muscle of the atlas. `grid[i][j]`: i across the fibres (u), j along them (v).
#[derive(Debug, Clone, PartialEq)]
pub struct AtlasMuscle {
    pub id: MuscleId,
    pub name: String,
    pub kind: MuscleKind,
    pub side: Side,
    pub region: Region,
    pub centre: Option<Point2<f64>>,
    /// A paired sphincter's medial and lateral canthus (feature points), atlas coordinates.
    pub canthi: Option<[Point2<f64>; 2]>,
    /// The features that place this muscle (`anchors`), with their atlas positions; empty: the
    /// warp through every feature places it.
    pub anchors: Vec<(String, Point2<f64>)>,
    pub grid: Vec<Vec<Point2<f64>>>,
}

/// A validated atlas.
#[derive(Debug, Clone, PartialEq)]
pub struct Atlas {
    pub name: String,
    pub description: String,
    /// Feature points, sorted by name.
    pub features: Vec<(String, Point2<f64>)>,
    /// Region seeds, in region order then file order.
    pub region_seeds: Vec<(Region, Point2<f64>)>,
    /// Muscles in file order, each right-side muscle followed by its left twin.
    pub muscles: Vec<AtlasMuscle>,
}

#[derive(Debug, thiserror::Error)]
pub enum AtlasError {
    #[error("{path}: cannot read the atlas: {source}")]
    Unreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{path}: muscle `{muscle}`: {problem}")]
    BadMuscle {
        path: PathBuf,
        muscle: String,
        problem: String,
    },
    #[error("{path}: {problem}")]
    Invalid { path: PathBuf, problem: String },
}

fn point([u, v]: [f64; 2]) -> Point2<f64> {
    Point2::new(u, v)
}

fn mirror(p: Point2<f64>) -> Point2<f64> {
    Point2::new(1.0 - p.x, p.y)
}

/// Each region's seeds, and the mirror image of each seed off the midline (u = 0.5).
fn region_seeds(
    regions: &BTreeMap<Region, Vec<[f64; 2]>>,
) -> Result<Vec<(Region, Point2<f64>)>, String> {
    let finite = |p: &[f64; 2]| p.iter().all(|x| x.is_finite());
    let mut region_seeds = Vec::new();
    for (region, seeds) in regions {
        for seed in seeds {
            if !finite(seed) {
                return Err(format!(
                    "a seed of region `{}` is not finite",
                    region.as_str()
                ));
            }
            region_seeds.push((*region, point(*seed)));
            if (seed[0] - 0.5).abs() > 1e-9 {
                region_seeds.push((*region, mirror(point(*seed))));
            }
        }
    }
    if region_seeds.is_empty() {
        return Err("no region seeds".into());
    }
    Ok(region_seeds)
}

impl Atlas {
    pub fn load(path: &Path) -> Result<Atlas, AtlasError> {
        let text = std::fs::read_to_string(path).map_err(|source| AtlasError::Unreadable {
            path: path.to_owned(),
            source,
        })?;
        Atlas::parse(path, &text)
    }

    pub fn parse(path: &Path, text: &str) -> Result<Atlas, AtlasError> {
        let raw: RawAtlas = toml::from_str(text).map_err(|e| AtlasError::Syntax {
            path: path.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        let invalid = |problem: String| AtlasError::Invalid {
            path: path.to_owned(),
            problem,
        };
        let finite = |p: &[f64; 2]| p.iter().all(|x| x.is_finite());
        if raw.features.len() < 3 {
            return Err(invalid(format!(
                "{} feature points; the warp needs at least 3",
                raw.features.len()
            )));
        }
        if let Some((name, _)) = raw.features.iter().find(|(_, p)| !finite(p)) {
            return Err(invalid(format!("feature `{name}` is not a finite point")));
        }
        let features: Vec<(String, Point2<f64>)> = raw
            .features
            .iter()
            .map(|(name, p)| (name.clone(), point(*p)))
            .collect();
        let region_seeds = region_seeds(&raw.regions).map_err(invalid)?;

        let mut muscles = Vec::new();
        let mut names = std::collections::BTreeSet::new();
        for m in &raw.muscle {
            let bad = |problem: String| AtlasError::BadMuscle {
                path: path.to_owned(),
                muscle: m.name.clone(),
                problem,
            };
            if m.side == Side::Left {
                return Err(bad(
                    "give the right side (`side = \"right\"`); the left is its mirror image".into(),
                ));
            }
            let along = m.rows.len();
            let across = m.rows.first().map_or(0, Vec::len);
            let minimum_across = if m.kind == MuscleKind::Sphincter {
                3
            } else {
                2
            };
            if along < 2 || across < minimum_across {
                return Err(bad(format!(
                    "needs at least 2 rows of at least {minimum_across} key points, got {along} rows of {across}"
                )));
            }
            for (j, row) in m.rows.iter().enumerate() {
                if row.len() != across {
                    return Err(bad(format!(
                        "row {j} has {} key points where row 0 has {across}: a key point is missing",
                        row.len()
                    )));
                }
                if let Some(i) = row.iter().position(|p| !finite(p)) {
                    return Err(bad(format!("key point ({i}, {j}) is not finite")));
                }
            }
            let grid: Vec<Vec<Point2<f64>>> = (0..across)
                .map(|i| (0..along).map(|j| point(m.rows[j][i])).collect())
                .collect();
            check_grid(&grid, m.kind).map_err(bad)?;
            let centre = muscle_centre(m).map_err(bad)?;
            let canthi = muscle_canthi(m, &features, &bad)?;
            let anchors = muscle_anchors(m, &features, &bad)?;
            let twins: Vec<(String, Side, bool)> = match m.side {
                Side::Midline => vec![(m.name.clone(), Side::Midline, false)],
                _ => vec![
                    (format!("{}_right", m.name), Side::Right, false),
                    (format!("{}_left", m.name), Side::Left, true),
                ],
            };
            for (name, side, mirrored) in twins {
                if !names.insert(name.clone()) {
                    return Err(bad(format!("the name `{name}` is used twice")));
                }
                let map = |p: Point2<f64>| if mirrored { mirror(p) } else { p };
                muscles.push(AtlasMuscle {
                    id: MuscleId(muscles.len() as u16),
                    name,
                    kind: m.kind,
                    side,
                    region: m.region,
                    centre: centre.map(map),
                    canthi: canthi.map(|[right, left]| if mirrored { left } else { right }),
                    anchors: if mirrored {
                        anchors.1.clone()
                    } else {
                        anchors.0.clone()
                    },
                    grid: grid
                        .iter()
                        .map(|column| column.iter().map(|&p| map(p)).collect())
                        .collect(),
                });
            }
        }
        if muscles.is_empty() {
            return Err(invalid("no muscles".into()));
        }
        if muscles.len() > u16::MAX as usize {
            return Err(invalid("too many muscles".into()));
        }
        Ok(Atlas {
            name: raw.atlas.name,
            description: raw.atlas.description,
            features,
            region_seeds,
            muscles,
        })
    }
}

/// A paired sphincter's canthi, medial then lateral, for the right twin and the left: the named
/// features, and for the left twin the same names with `left_` for `right_` (its own landmarks,
/// not mirror images of the right's: a face's layout is symmetric only roughly).
fn muscle_canthi(
    m: &RawMuscle,
    features: &[(String, Point2<f64>)],
    bad: &dyn Fn(String) -> AtlasError,
) -> Result<Option<[[Point2<f64>; 2]; 2]>, AtlasError> {
    let find = |name: &str| {
        features
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| *p)
            .ok_or_else(|| bad(format!("`canthi` names `{name}`, which is not a feature")))
    };
    Ok(match (&m.canthi, m.kind, m.side) {
        (None, _, _) => None,
        (Some([medial, lateral]), MuscleKind::Sphincter, Side::Right) => {
            let left = |name: &str| match name.strip_prefix("right_") {
                Some(rest) => Ok(format!("left_{rest}")),
                None => Err(bad(format!(
                    "`canthi` names `{name}`: name the right side's (`right_…`) features"
                ))),
            };
            let right = [find(medial)?, find(lateral)?];
            let left = [find(&left(medial)?)?, find(&left(lateral)?)?];
            if (right[1] - right[0]).norm() < 1e-9 || (left[1] - left[0]).norm() < 1e-9 {
                return Err(bad("the two `canthi` coincide".into()));
            }
            Some([right, left])
        }
        (Some(_), _, _) => {
            return Err(bad(
                "only a paired sphincter (`kind = \"sphincter\"`, `side = \"right\"`) has `canthi`"
                    .into(),
            ))
        }
    })
}

/// A sphincter's `centre` (required, finite); a linear muscle has none.
fn muscle_centre(m: &RawMuscle) -> Result<Option<Point2<f64>>, String> {
    match (m.kind, m.centre) {
        (MuscleKind::Sphincter, Some(c)) if c.iter().all(|x| x.is_finite()) => Ok(Some(point(c))),
        (MuscleKind::Sphincter, _) => Err("a sphincter needs a finite `centre`".into()),
        (MuscleKind::Linear, None) => Ok(None),
        (MuscleKind::Linear, Some(_)) => {
            Err("a linear muscle has no `centre`: its attachment is row 0".into())
        }
    }
}

type Anchors = Vec<(String, Point2<f64>)>;

/// A muscle's anchors for the right twin (or the midline muscle) and for the left twin (`right_`
/// and `left_` swapped in each name): named features, at least two, that define a map.
fn muscle_anchors(
    m: &RawMuscle,
    features: &[(String, Point2<f64>)],
    bad: &dyn Fn(String) -> AtlasError,
) -> Result<(Anchors, Anchors), AtlasError> {
    let Some(names) = &m.anchors else {
        return Ok((Vec::new(), Vec::new()));
    };
    let find = |name: &str| {
        features
            .iter()
            .find(|(n, _)| n == name)
            .map(|(n, p)| (n.clone(), *p))
            .ok_or_else(|| bad(format!("`anchors` names `{name}`, which is not a feature")))
    };
    let swapped = |name: &str| match (name.strip_prefix("right_"), name.strip_prefix("left_")) {
        (Some(rest), _) => format!("left_{rest}"),
        (_, Some(rest)) => format!("right_{rest}"),
        _ => name.to_owned(),
    };
    let right: Anchors = names.iter().map(|n| find(n)).collect::<Result<_, _>>()?;
    let left: Anchors = names
        .iter()
        .map(|n| find(&swapped(n)))
        .collect::<Result<_, _>>()?;
    if right.len() < 2 {
        return Err(bad(format!(
            "`anchors` names {} feature; a map needs at least 2",
            right.len()
        )));
    }
    for anchors in [&right, &left] {
        let points: Vec<Point2<f64>> = anchors.iter().map(|a| a.1).collect();
        if super::anchors::AnchorMap::fit(&points, &points).is_none() {
            return Err(bad("the `anchors` coincide: they define no map".into()));
        }
    }
    Ok((right, left))
}

/// Coincident neighbours make the interpolation undefined; say which.
fn check_grid(grid: &[Vec<Point2<f64>>], kind: MuscleKind) -> Result<(), String> {
    const COINCIDENT: f64 = 1e-9;
    let (across, along) = (grid.len(), grid[0].len());
    for i in 0..across {
        for j in 0..along {
            if j + 1 < along && (grid[i][j + 1] - grid[i][j]).norm() < COINCIDENT {
                return Err(format!(
                    "key points ({i}, {j}) and ({i}, {}) coincide: the grid is degenerate",
                    j + 1
                ));
            }
            let next = match (i + 1 < across, kind) {
                (true, _) => Some(i + 1),
                (false, MuscleKind::Sphincter) => Some(0),
                (false, MuscleKind::Linear) => None,
            };
            if let Some(k) = next {
                if (grid[k][j] - grid[i][j]).norm() < COINCIDENT {
                    return Err(format!(
                        "key points ({i}, {j}) and ({k}, {j}) coincide: the grid is degenerate"
                    ));
                }
            }
        }
    }
    Ok(())
}

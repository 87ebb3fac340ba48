//! `skinage synth-faces`: a dataset of distinct plausible faces with the MediaPipe canonical
//! topology, for tests and benchmarks.
//!
//! Each face is the canonical face (centimetres, +y up, +z forward, nose tip near (0, −1.1, 7.5))
//! under a smooth random identity deformation: face width and length, brow height, nose
//! projection, cheek fullness, jaw width and chin length, each drawn uniformly from a range of
//! the order of adult variation (a few per cent, a few millimetres). Only `v` lines change, so
//! the UVs, the triangles and the MediaPipe landmark ids stay valid: every face gets a copy of
//! the canonical landmark file. The generator is splitmix64 seeded by (seed, face index), so the
//! same seed gives the same bytes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const CANONICAL_OBJ: &str = include_str!("../pipelines/faces/mediapipe/canonical_face_model.obj");
const CANONICAL_LANDMARKS: &str = include_str!("../pipelines/faces/mediapipe/landmarks.toml");

/// One face's identity: the deformation's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Identity {
    /// Scale factors of x and y.
    pub width: f64,
    pub length: f64,
    /// Displacements, cm.
    pub brow_cm: f64,
    pub nose_cm: f64,
    pub cheeks_cm: f64,
    /// Extra width of the lower face (factor − 1 at the jaw line).
    pub jaw: f64,
    pub chin_cm: f64,
}

struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn between(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

impl Identity {
    /// Face `index` of the dataset of `seed`.
    pub fn draw(seed: u64, index: u64) -> Identity {
        let mut rng = SplitMix(seed ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03));
        Identity {
            width: rng.between(0.93, 1.07),
            length: rng.between(0.94, 1.06),
            brow_cm: rng.between(-0.25, 0.25),
            nose_cm: rng.between(-0.3, 0.4),
            cheeks_cm: rng.between(-0.3, 0.3),
            jaw: rng.between(-0.08, 0.08),
            chin_cm: rng.between(-0.3, 0.3),
        }
    }

    /// The deformed position of canonical vertex (x, y, z), cm.
    pub fn apply(&self, [x, y, z]: [f64; 3]) -> [f64; 3] {
        let bump = |cx: f64, cy: f64, sigma: f64| {
            (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * sigma * sigma)).exp()
        };
        // The lower face (below the mouth, y < −3) widens with the jaw.
        let lower = ((-3.0 - y) / 5.0).clamp(0.0, 1.0);
        let lower = lower * lower * (3.0 - 2.0 * lower);
        let x2 = x * self.width * (1.0 + self.jaw * lower);
        let y2 = y * self.length + self.brow_cm * bump(0.0, 4.5, 3.0)
            - self.chin_cm * bump(0.0, -8.5, 2.0);
        let z2 = z
            + self.nose_cm * bump(0.0, 0.0, 1.4)
            + self.cheeks_cm * (bump(-4.2, -1.0, 2.0) + bump(4.2, -1.0, 2.0))
            + 0.4 * self.chin_cm * bump(0.0, -8.5, 2.0);
        [x2, y2, z2]
    }
}

/// The OBJ text of the canonical face under `identity` (every other line unchanged).
pub fn synthetic_obj(identity: &Identity, comment: &str) -> String {
    let mut out = format!("# {comment}\n");
    for line in CANONICAL_OBJ.lines() {
        let position = line.strip_prefix("v ").and_then(|rest| {
            let v: Vec<f64> = rest
                .split_whitespace()
                .map(|t| t.parse().ok())
                .collect::<Option<_>>()?;
            (v.len() == 3).then(|| [v[0], v[1], v[2]])
        });
        match position {
            Some(p) => {
                let [x, y, z] = identity.apply(p);
                let _ = writeln!(out, "v {x:?} {y:?} {z:?}");
            }
            None => {
                out += line;
                out.push('\n');
            }
        }
    }
    out
}

/// Writes `count` faces (`face_000.obj` and `face_000.landmarks.toml`, …) into `folder`.
pub fn write_dataset(folder: &Path, count: usize, seed: u64) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(folder)?;
    let mut written = Vec::new();
    for index in 0..count {
        let identity = Identity::draw(seed, index as u64);
        let stem = format!("face_{index:03}");
        let obj = folder.join(format!("{stem}.obj"));
        let comment = format!(
            "skinage synth-faces seed {seed} face {index}: MediaPipe canonical topology, centimetres; {identity:?}"
        );
        crate::record::write_file_atomically(&obj, synthetic_obj(&identity, &comment).as_bytes())?;
        crate::record::write_file_atomically(
            &folder.join(format!("{stem}.landmarks.toml")),
            CANONICAL_LANDMARKS.as_bytes(),
        )?;
        written.push(obj);
    }
    Ok(written)
}

//! Command-line types (clap). Dispatch lives in [`crate::app`], the commands in [`crate::commands`].

// The doc comments here are also clap's `--help` text, where `<scene>` and `<stem>` are
// placeholders for the user to read, not HTML tags.
#![allow(rustdoc::invalid_html_tags)]

use crate::mesh::LengthUnit;
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "skinage",
    version,
    about = "Estimate how a face ages by simulating its skin"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum UnitArg {
    Mm,
    Cm,
    M,
}

impl From<UnitArg> for LengthUnit {
    fn from(unit: UnitArg) -> Self {
        match unit {
            UnitArg::Mm => LengthUnit::Mm,
            UnitArg::Cm => LengthUnit::Cm,
            UnitArg::M => LengthUnit::M,
        }
    }
}

/// Another face for a scene (its texture is dropped: it belongs to another UV layout).
#[derive(Debug, Args)]
pub struct FaceOverride {
    /// Replace the scene's face mesh.
    #[arg(long)]
    pub face: Option<PathBuf>,
    /// Length unit of the --face file (default: the scene's).
    #[arg(long, value_enum, requires = "face")]
    pub unit: Option<UnitArg>,
    /// Extra scale of the --face file (default: the scene's).
    #[arg(long, requires = "face")]
    pub scale: Option<f64>,
    /// Landmark file of the --face mesh (default: FACE.landmarks.toml beside the mesh).
    #[arg(long, requires = "face")]
    pub landmarks: Option<PathBuf>,
}

/// Where `run` looks for stage results it need not recompute (see `skinage::cache`).
#[derive(Debug, Args)]
pub struct ReuseArgs {
    /// Keep and reuse stage results in this folder (default with no value: cache/ beside the
    /// run file). Checked writable before any work starts.
    #[arg(long, num_args = 0..=1, value_name = "DIR")]
    pub cache: Option<Option<PathBuf>>,
    /// The cache folder's size limit, MiB.
    #[arg(long, default_value_t = 4096, requires = "cache")]
    pub cache_limit_mib: u64,
    /// Reuse the stages of an earlier run file whose keys match (repeatable).
    #[arg(long, value_name = "RUN.mcap")]
    pub reuse: Vec<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum CacheAction {
    /// Remove entries, used longest ago first, until the folder holds at most --limit-mib.
    Prune {
        /// The cache folder.
        folder: PathBuf,
        #[arg(long, default_value_t = 4096)]
        limit_mib: u64,
    },
}

/// Folders besides the scene's own whose files a scene may name.
#[derive(Debug, Args)]
pub struct AllowedPaths {
    /// Let the scene name files inside DIR too (repeatable; also SKINAGE_ALLOW_PATH, a
    /// `:`-separated list); by default a scene's inputs must lie in the scene file's folder tree.
    #[arg(long = "allow-path", value_name = "DIR")]
    pub allow_path: Vec<PathBuf>,
}

impl AllowedPaths {
    /// The `--allow-path` folders and those of `SKINAGE_ALLOW_PATH` (a `:`-separated list).
    pub fn folders(self) -> Vec<PathBuf> {
        let mut folders = self.allow_path;
        if let Some(list) = std::env::var_os("SKINAGE_ALLOW_PATH") {
            folders.extend(std::env::split_paths(&list).filter(|p| !p.as_os_str().is_empty()));
        }
        folders
    }
}

/// How a run file is written: with or without wall times, its pictures exact or as previews.
#[derive(Debug, Args)]
pub struct RunFileArgs {
    /// Write no wall times into the run file, so that the same inputs give the same bytes on
    /// any machine and thread count (also SKINAGE_REPRODUCIBLE=1).
    #[arg(long)]
    pub reproducible: bool,
    /// How the run file carries the pictures: `preview` (JPEG; the exact pixels are the PNGs
    /// written beside the run) or `exact` (the lossless PNGs in the run too).
    #[arg(long, value_enum, default_value_t = PicturesArg::Preview)]
    pub pictures: PicturesArg,
}

/// `--pictures`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PicturesArg {
    Preview,
    Exact,
}

impl RunFileArgs {
    /// `--reproducible`, or SKINAGE_REPRODUCIBLE set to anything but empty or `0`.
    pub fn is_reproducible(&self) -> bool {
        self.reproducible
            || std::env::var_os("SKINAGE_REPRODUCIBLE").is_some_and(|v| !v.is_empty() && v != "0")
    }

    /// The options of the run files written.
    pub fn file_options(&self) -> crate::record::FileOptions {
        crate::record::FileOptions {
            reproducible: self.is_reproducible(),
            pictures: match self.pictures {
                PicturesArg::Preview => crate::record::Pictures::Preview,
                PicturesArg::Exact => crate::record::Pictures::Exact,
            },
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum GoldenAction {
    /// Compare every golden scene's stage hashes with golden/<scene>.json (exit 1 on a change).
    Check,
    /// Rewrite golden/<scene>.json from fresh runs and print what changed.
    Update,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scene through every stage and write one self-contained .mcap.
    Run {
        /// Scene file (TOML), e.g. pipelines/default.toml.
        scene: PathBuf,
        #[command(flatten)]
        face: FaceOverride,
        #[command(flatten)]
        allowed: AllowedPaths,
        /// Output run file (default: out/NAME.mcap, NAME the scene's name).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: all cores). Results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
        #[command(flatten)]
        reuse: ReuseArgs,
        #[command(flatten)]
        reproducible: RunFileArgs,
    },
    /// Keep a stage cache folder under a size limit (entries used longest ago go first).
    Cache {
        #[command(subcommand)]
        action: CacheAction,
    },
    /// Draw the face with its muscle patches, coloured by muscle (front and three-quarter views).
    Overlay {
        /// Scene file (TOML) with an `[anatomy]` section.
        scene: PathBuf,
        #[command(flatten)]
        face: FaceOverride,
        #[command(flatten)]
        allowed: AllowedPaths,
        /// Output PNG (default: out/NAME-muscles.png, NAME the scene's name).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// List a run's stages, counts and hashes; verify or export what it holds.
    Inspect {
        /// A run file written by `skinage run`.
        run: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Recompute every recorded hash from the recorded bytes; exit 1 naming the stage on a mismatch.
        #[arg(long)]
        verify: bool,
        /// Write each stage's recorded mesh as OBJ into this folder.
        #[arg(long)]
        export: Option<PathBuf>,
    },
    /// Re-execute a run from its own attachments; exit 0 only when every stage key and output
    /// hash matches, else 1 naming the first stage that differs.
    Reproduce {
        /// A run file written by `skinage run`.
        run: PathBuf,
    },
    /// Write a clean copy of everything intact in a damaged run file (the surviving records, a
    /// fresh summary, every CRC recomputed) and list what was lost; exit 0 when nothing was,
    /// 1 when something was.
    Recover {
        /// A run file written by `skinage run`, perhaps damaged.
        run: PathBuf,
        /// The copy to write (through a temporary file beside it); never the damaged file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run every face of a folder through a scene: one run file per face and a manifest
    /// (manifest.json and manifest.csv; manifest-shard-I-of-N.* for one shard of several); exit 1
    /// when some face failed (the others still run). With --merge, join shards' manifests.
    Batch {
        /// Scene file (TOML); its face is replaced by each face of the folder.
        scene: PathBuf,
        /// Folder of OBJ faces. Each takes <stem>.landmarks.toml beside it, else --landmarks,
        /// else the landmarks of its shipped topology (MediaPipe, ICT-FaceKit) when it has one.
        #[arg(long)]
        faces: PathBuf,
        /// Landmark file for the faces without one beside them.
        #[arg(long)]
        landmarks: Option<PathBuf>,
        #[command(flatten)]
        allowed: AllowedPaths,
        /// Folder for the run files and the manifest.
        #[arg(long)]
        out: PathBuf,
        /// Faces run at once (default: all cores). Results do not depend on it.
        #[arg(long)]
        jobs: Option<usize>,
        /// Take the faces whose index is I modulo N (I/N), to share a dataset between machines.
        #[arg(long, default_value = "0/1")]
        shard: crate::batch::Shard,
        /// Run nothing: join the shard manifests (manifest-shard-I-of-N.json) found in these
        /// folders into --out's manifest, failing with the faces named when one is missing,
        /// duplicated, or ran another scene or tool version.
        #[arg(long, num_args = 1.., value_name = "SHARD_DIR", conflicts_with_all = ["jobs", "shard"])]
        merge: Vec<PathBuf>,
        #[command(flatten)]
        reproducible: RunFileArgs,
    },
    /// Simulate one expression of a scene under a grid of accuracy settings against a reference
    /// (the scene's finest level, explicit at the stability limit) and write study.csv,
    /// study.md and pareto.png into the --out folder.
    Study {
        /// Scene file (TOML) with an `[expressions]` section; its `subdivision` is the finest
        /// level studied.
        scene: PathBuf,
        #[command(flatten)]
        allowed: AllowedPaths,
        /// Folder for the study's files.
        #[arg(long)]
        out: PathBuf,
        /// The expression to study (default: the first of the scene's run list).
        #[arg(long)]
        expression: Option<String>,
        /// Only these axes' rows, comma-separated (`assembled-step,quasi-static`; the
        /// reference, the default and the refinement series always run). Default: every axis.
        #[arg(long, value_delimiter = ',')]
        axes: Vec<String>,
        /// Worker threads (default: all cores); timings are for this many.
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Write a dataset of synthetic faces (MediaPipe topology, each with its landmark file).
    SynthFaces {
        #[arg(long)]
        count: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Fit the aging's plasticity degree a(age) to a measured-depth table (rows held out with
    /// `holdout = true` or --holdout-region are predicted, not fitted); writes trends.toml,
    /// calibration.md and calibration.png into --out.
    Calibrate {
        /// Scene file with an `[aging]` section, e.g. pipelines/aging.toml.
        scene: PathBuf,
        #[command(flatten)]
        allowed: AllowedPaths,
        /// Measured table (`[[row]]` of depths, `[[shape]]` ages), e.g.
        /// pipelines/aging/measured/wrinkles.toml.
        #[arg(long)]
        data: PathBuf,
        /// Folder for the fitted trends, the report and the plot.
        #[arg(long)]
        out: PathBuf,
        /// Hold out every row of this region (repeatable).
        #[arg(long = "holdout-region")]
        holdout_regions: Vec<String>,
        /// Worker threads (default: all cores). Results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Write one self-contained HTML page (no network; images inlined) of a run file, a batch
    /// folder or a study folder: pictures by age, expressions' peak frames and strips, the stage
    /// table; a batch's faces with thumbnails and failures; a study's plot. Exit 1 when some
    /// record was damaged (named on stderr and in the page, the rest still reported).
    Report {
        /// A run file (.mcap), a `skinage batch` output folder or a `skinage study` folder.
        input: PathBuf,
        /// The HTML file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Compare two runs stage by stage (exit 0 identical, 1 different).
    Diff { a: PathBuf, b: PathBuf },
    /// Guard the golden scenes of pipelines/ with their per-stage hashes in golden/.
    Golden {
        #[arg(value_enum)]
        action: GoldenAction,
        /// Folder of scene files.
        #[arg(long, default_value = "pipelines")]
        pipelines: PathBuf,
        /// Folder of golden files.
        #[arg(long, default_value = "golden")]
        golden: PathBuf,
    },
}

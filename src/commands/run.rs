//! `skinage run`: every stage of a scene, one run file, the pictures beside it, one line per stage.
//! While it runs, its progress goes to stderr ([`super::progress`]).

use super::common::{print_plan, print_stage_line, thread_pool};
use super::pictures;
use super::progress::ProgressDisplay;
use super::Outcome;
use crate::cache::{Reuse, StageCache};
use crate::cli::ReuseArgs;
use crate::pipeline;
use crate::record;
use crate::scene::Scene;
use anyhow::{Context, Result};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// The cache folder (opened, so checked writable) and the earlier runs, before any work.
fn reuse_sources(args: &ReuseArgs, out: &Path) -> Result<Reuse> {
    let mut reuse = Reuse::none();
    if let Some(folder) = &args.cache {
        let folder = folder.clone().unwrap_or_else(|| {
            out.parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."))
                .join("cache")
        });
        let limit = args.cache_limit_mib.saturating_mul(super::cache::MIB);
        reuse.cache = Some(StageCache::open(&folder, limit)?);
    }
    for path in &args.reuse {
        let run = record::read_run(path).with_context(|| format!("--reuse {}", path.display()))?;
        reuse.add_run(&run);
    }
    Ok(reuse)
}

/// Runs `scene` on `threads` workers into `out` (default `out/<scene>.mcap`), reusing what
/// `reuse` names, the file written with `options` (wall times, pictures).
pub fn execute(
    scene: &Scene,
    out: Option<PathBuf>,
    threads: Option<usize>,
    reuse: &ReuseArgs,
    options: record::FileOptions,
) -> Result<Outcome> {
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}.mcap", scene.name)));
    let pool = thread_pool(threads)?;
    let reuse = reuse_sources(reuse, &out)?;
    let display = ProgressDisplay::start(std::io::stderr().is_terminal());
    // The run file is written as the stages finish, renamed into place when the run is done.
    let products = pool.install(|| pipeline::run_products_into(scene, &reuse, &out, options));
    display.finish();
    let products = products?;
    let log = &products.log;
    let texture_path = scene.face.texture_path.as_deref();
    let mut written = pictures::write_expression_pictures(&products, texture_path, &out)?;
    written.extend(pictures::write_depth_pictures(
        &products,
        texture_path,
        &out,
    )?);
    written.extend(pictures::write_render_pictures(&products, &out)?);
    print_plan(&log.plan);
    for stage in &log.stages {
        print_stage_line(&stage.record);
    }
    println!("wrote {}", out.display());
    for picture in written {
        println!("wrote {}", picture.display());
    }
    Ok(Outcome::Success)
}

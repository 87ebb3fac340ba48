//! Dispatch: one match from the parsed command line to the command's module in
//! [`crate::commands`]; `main` maps the [`Outcome`] to an exit code.

use crate::cli::{Cli, Command};
use crate::commands::{
    self,
    common::{load_scene, load_scene_as_written},
};
use anyhow::Result;

pub use crate::commands::Outcome;

/// Runs the command `cli` names.
pub fn run(cli: Cli) -> Result<Outcome> {
    match cli.command {
        Command::Run {
            scene,
            face,
            allowed,
            out,
            threads,
            reuse,
            reproducible,
        } => commands::run::execute(
            &load_scene(&scene, face, allowed)?,
            out,
            threads,
            &reuse,
            reproducible.file_options(),
        ),
        Command::Cache { action } => commands::cache::execute(action),
        Command::Overlay {
            scene,
            face,
            allowed,
            out,
        } => commands::overlay::execute(&scene, &load_scene(&scene, face, allowed)?, out),
        Command::Inspect {
            run,
            json,
            verify,
            export,
        } => commands::inspect::execute(&run, json, verify, export.as_deref()),
        Command::Reproduce { run } => commands::reproduce::execute(&run),
        Command::Recover { run, out } => commands::recover::execute(&run, &out),
        Command::Batch {
            scene,
            faces,
            landmarks,
            allowed,
            out,
            jobs,
            shard,
            merge,
            reproducible,
        } if merge.is_empty() => commands::batch::execute(
            &commands::batch::batch_scene(&scene, landmarks, allowed)?,
            &faces,
            &out,
            jobs,
            shard,
            reproducible.file_options(),
        ),
        Command::Batch {
            scene,
            faces,
            out,
            merge,
            landmarks,
            allowed,
            ..
        } => commands::batch::execute_merge(
            &commands::batch::batch_scene(&scene, landmarks, allowed)?,
            &faces,
            &out,
            &merge,
        ),
        Command::SynthFaces { count, seed, out } => {
            commands::synth_faces::execute(count, seed, &out)
        }
        Command::Study {
            scene,
            allowed,
            out,
            expression,
            axes,
            threads,
        } => commands::study::execute(
            &load_scene_as_written(&scene, allowed)?,
            &out,
            expression.as_deref(),
            &axes,
            threads,
        ),
        Command::Calibrate {
            scene,
            allowed,
            data,
            out,
            holdout_regions,
            threads,
        } => commands::calibrate::execute(
            &load_scene_as_written(&scene, allowed)?,
            &data,
            &out,
            &holdout_regions,
            threads,
        ),
        Command::Report { input, out } => commands::report::execute(&input, &out),
        Command::Diff { a, b } => commands::diff::execute(&a, &b),
        Command::Golden {
            action,
            pipelines,
            golden,
        } => commands::golden::execute(action, &pipelines, &golden),
    }
}

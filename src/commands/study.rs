//! `skinage study`: one expression under a grid of accuracy settings against a reference; the
//! progress goes to stderr (a line per setting measured, and [`super::progress`]'s display of
//! the simulation under way), the files written to stdout.

use super::common::thread_pool;
use super::progress::ProgressDisplay;
use super::Outcome;
use crate::scene::Scene;
use crate::study::{run_study_of, write_study, Axis, StudyEvent};
use anyhow::Result;
use std::io::IsTerminal;
use std::path::Path;

/// Runs the study of `expression` (default: the scene's first) on the rows of `axes` (empty:
/// every axis) and writes its files into `out`.
pub fn execute(
    scene: &Scene,
    out: &Path,
    expression: Option<&str>,
    axes: &[String],
    threads: Option<usize>,
) -> Result<Outcome> {
    let axes = if axes.is_empty() {
        Axis::ALL.to_vec()
    } else {
        axes.iter()
            .map(|name| {
                Axis::parse(name).ok_or_else(|| {
                    let known: Vec<String> = Axis::ALL
                        .iter()
                        .map(|a| a.as_str().replace(' ', "-"))
                        .collect();
                    anyhow::anyhow!(
                        "--axes: unknown axis `{name}` (known: {})",
                        known.join(", ")
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?
    };
    let pool = thread_pool(threads)?;
    let display = ProgressDisplay::start(std::io::stderr().is_terminal());
    crate::progress::stage(&format!(
        "study of {}",
        expression.unwrap_or("the first expression")
    ));
    let study = pool.install(|| {
        run_study_of(scene, expression, &axes, |event| match event {
            StudyEvent::Planned {
                settings,
                reference,
                reference_steps_at_least,
            } => {
                display.plan_units(settings as u64);
                display.println(&format!(
                    "{settings} settings; the reference ({reference}) takes at least {reference_steps_at_least:.0} steps"
                ));
            }
            StudyEvent::Measured(row) => {
                display.unit_done();
                let outcome = match (&row.errors, &row.failure) {
                    (Some(e), _) => format!(
                        "position RMS {:.2} µm, bulge RMS {:.2} µm",
                        e.position_rms_m * 1e6,
                        e.bulge_rms_m * 1e6
                    ),
                    (None, failure) => format!("stopped: {}", failure.as_deref().unwrap_or("?")),
                };
                display.println(&format!(
                    "{:<44} {:>9.3} s {:>9} steps  {outcome}",
                    row.setting.label(),
                    row.wall_s,
                    row.steps
                ));
            }
        })
    });
    display.finish();
    for path in write_study(&study?, out)? {
        println!("wrote {}", path.display());
    }
    Ok(Outcome::Success)
}

//! Reusing a stage: look its key up ([`crate::cache::Reuse`]) before running it, rebuild the
//! typed output from the verified bytes of a hit, keep a fresh result for later runs, and say
//! in the plan which it was.
//!
//! A hit is pushed into the run as recorded (its record, canonical bytes and views), so the run
//! file and every hash are those of a fresh run; only `wall_s` is this run's (the seconds the
//! lookup and decoding took). A stage whose output cannot be rebuilt from its bytes (anatomy,
//! muscles, sagging: their outputs keep more than they hash) always runs.

use super::{record_finished_stage, timed, NamedImage, Pixels, RenderOutput, StageResult};
use crate::cache::{Lookup, Reuse};
use crate::record::{
    stage_key, stage_name, CanonicalEncode, Decision, RunLog, StageId, StageInput, StageLog,
};

/// A verified earlier result, its output rebuilt, not yet in the run.
pub(super) struct Reused<T> {
    stage: StageLog,
    from: String,
    pub output: T,
}

impl<T> Reused<T> {
    /// Records the reused stage as the run's next record and returns its output.
    pub fn record(self, log: &mut RunLog) -> T {
        let name = self.stage.record.name();
        let key = self.stage.record.key;
        log.stages.push(self.stage);
        set_plan(
            log,
            &name,
            Decision::Reused,
            format!("key {} found in {}", key.short(), self.from),
        );
        self.output
    }
}

/// Looks up stage `stage`.`instance` under the key of `parameters` and `inputs`: a verified
/// hit whose output `decode` rebuilds. A damaged entry is reported (stderr and the plan) and
/// `None` returned, as for a miss.
pub(super) fn look_up<T>(
    log: &mut RunLog,
    reuse: &Reuse,
    stage: StageId,
    instance: Option<&str>,
    parameters: &[u8],
    inputs: &[StageInput],
    decode: impl FnOnce(&StageLog) -> Option<T>,
) -> Option<Reused<T>> {
    if reuse.is_off() {
        return None;
    }
    let name = stage_name(stage, instance);
    let key = stage_key(&name, stage.version(), parameters, inputs);
    let (found, load_s) = timed(|| match reuse.find(&key, &name) {
        Lookup::Hit { stage, from } => match decode(&stage) {
            Some(output) => Ok(Some((*stage, from, output))),
            // A run that carries its pictures as previews holds no exact pixels to rebuild a
            // render from: the render runs again.
            None if crate::record::holds_previews(&stage.views) => Err((
                from,
                "its pictures are previews (JPEG), not the exact pixels".to_owned(),
            )),
            None => Err((from, "its output does not decode".to_owned())),
        },
        Lookup::Damaged { from, problem } => Err((from, problem)),
        Lookup::Miss => Ok(None),
    });
    match found {
        Ok(Some((mut stage, from, output))) => {
            stage.record.wall_s = load_s;
            Some(Reused {
                stage,
                from,
                output,
            })
        }
        Ok(None) => None,
        Err((from, problem)) => {
            eprintln!("cache: {from}: not used ({problem}); `{name}` is recomputed");
            set_plan(
                log,
                &name,
                Decision::Ran,
                format!("recomputed: the entry {from} was not used ({problem})"),
            );
            None
        }
    }
}

/// [`record_finished_stage`], keeping the fresh result for later runs (a failure to keep it is
/// reported and does not fail the run: the result is right either way).
pub(super) fn record_and_keep<T: CanonicalEncode, E>(
    log: &mut RunLog,
    reuse: &Reuse,
    stage: StageId,
    instance: Option<&str>,
    parameters: Vec<u8>,
    inputs: Vec<StageInput>,
    (result, computed_s): (Result<StageResult<T>, E>, f64),
) -> Result<T, E> {
    let output =
        record_finished_stage(log, stage, instance, parameters, inputs, result, computed_s)?;
    if let Some(fresh) = log.stages.last() {
        if let Err(e) = reuse.store(fresh) {
            eprintln!("cache: {e}; `{}` is not kept", fresh.record.name());
        }
    }
    Ok(output)
}

/// A stage looked up first, else run with `stage_fn` and kept.
#[allow(clippy::too_many_arguments)]
pub(super) fn reuse_or_run<T: CanonicalEncode, E>(
    log: &mut RunLog,
    reuse: &Reuse,
    stage: StageId,
    instance: Option<&str>,
    parameters: Vec<u8>,
    inputs: Vec<StageInput>,
    decode: impl FnOnce(&StageLog) -> Option<T>,
    stage_fn: impl FnOnce() -> Result<StageResult<T>, E>,
) -> Result<T, E> {
    if let Some(found) = look_up(log, reuse, stage, instance, &parameters, &inputs, decode) {
        return Ok(found.record(log));
    }
    crate::progress::stage(&super::stage_name(stage, instance));
    record_and_keep(
        log,
        reuse,
        stage,
        instance,
        parameters,
        inputs,
        timed(stage_fn),
    )
}

/// Sets the plan entry `name` (adding it where the plan has none).
fn set_plan(log: &mut RunLog, name: &str, decision: Decision, reason: String) {
    match log.plan.iter_mut().find(|e| e.name == name) {
        Some(entry) => {
            entry.decision = decision;
            entry.reason = reason;
        }
        None => log
            .plan
            .push(crate::record::PlanEntry::new(name, decision, reason)),
    }
}

/// The render output rebuilt from its recorded bytes and the PNGs its views carry.
pub(super) fn render_output(stage: &StageLog) -> Option<RenderOutput> {
    let pictures = crate::record::carried_pictures(&stage.canonical_output, &stage.views).ok()?;
    let mut images = Vec::with_capacity(pictures.len());
    for (name, width, height, format, bytes) in pictures {
        let pixels = match format.as_str() {
            "rgb8" => Pixels::Rgb8(image::RgbImage::from_raw(width, height, bytes)?),
            "grey16le" => Pixels::Grey16 {
                width,
                height,
                values: bytes
                    .chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]))
                    .collect(),
            },
            _ => return None,
        };
        images.push(NamedImage { name, pixels });
    }
    // Rebuilt exactly: the same canonical bytes.
    let output = RenderOutput { images };
    (output.canonical_bytes() == stage.canonical_output).then_some(output)
}

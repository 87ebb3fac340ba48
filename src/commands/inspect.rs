//! `skinage inspect`: a run's stages as a table or JSON; `--verify` recomputes every recorded hash
//! (findings on stderr, a difference when any), `--export` writes the recorded meshes as OBJ.
//! A run that breaks a rule of the format (a duplicate or unknown attachment, a record over its
//! limit) is still shown, each break listed as a `finding:` on stderr, and the outcome is a
//! difference; damage read around is listed the same way: a damaged summary alone loses nothing,
//! lost data (a damaged chunk, a truncated file) makes the outcome a difference, and `--verify`
//! reports the stages whose data was lost as unverified, never as ok.

use super::common::{print_plan, print_stage_line};
use super::Outcome;
use crate::mesh::FaceMesh;
use crate::pipeline::StageId;
use crate::record::{self, RecordError, RecordedRun, VerifyFinding};
use anyhow::{bail, Context, Result};
use std::path::Path;

/// Reads the run at `path` and prints, verifies and exports what was asked.
pub fn execute(path: &Path, json: bool, verify: bool, export: Option<&Path>) -> Result<Outcome> {
    let (run, findings) = match record::read_run_with_findings(path) {
        Ok(read) => read,
        Err(RecordError::CorruptChunk {
            path,
            offset,
            reason,
            topics,
        }) if verify => {
            let stages = stages_of_topics(&topics);
            let names: Vec<&str> = stages.iter().map(|s| s.as_str()).collect();
            eprintln!(
                "verify failed: {}: the chunk at byte {offset} holding the recorded data of stage(s) {} is damaged ({reason})",
                path.display(),
                names.join(", ")
            );
            return Ok(Outcome::DifferenceFound);
        }
        Err(e) => return Err(e.into()),
    };
    for finding in &findings {
        eprintln!("finding: {}: {finding}", path.display());
    }
    let broken = findings
        .iter()
        .any(|f| !f.is_recovered_damage() || f.is_data_loss());
    if json {
        println!("{}", serde_json::to_string_pretty(&inspect_json(&run))?);
    } else {
        println!("{}  ({})", run.path.display(), run.library);
        for (k, v) in &run.run_metadata {
            println!("  {k}: {v}");
        }
        print_plan(&run.plan);
        for record in &run.stages {
            print_stage_line(record);
        }
    }
    if let Some(folder) = export {
        export_meshes(&run, folder)?;
    }
    if verify {
        let findings: Vec<VerifyFinding> = record::verify_run(&run);
        let (unverified, failed): (Vec<_>, Vec<_>) =
            findings.iter().partition(|f| f.is_unverified());
        for finding in &failed {
            eprintln!("verify failed: {}: {finding}", run.path.display());
        }
        for finding in &unverified {
            eprintln!("unverified: {}: {finding}", run.path.display());
        }
        for note in record::picture_notes(&run) {
            eprintln!("note: {}: {note}", run.path.display());
        }
        if findings.is_empty() {
            eprintln!(
                "verify ok: {} stage(s), every output, key and input hash recomputes",
                run.stages.len()
            );
        } else if failed.is_empty() {
            let mut stages: Vec<&str> = unverified.iter().map(|f| f.stage()).collect();
            stages.dedup();
            eprintln!(
                "verify incomplete: every hash present recomputes, but {} of {} stage(s) could not be checked (data lost to damage): {}",
                stages.len(),
                run.stages.len(),
                stages.join(", ")
            );
        }
        if !findings.is_empty() {
            return Ok(Outcome::DifferenceFound);
        }
    }
    Ok(if broken {
        Outcome::DifferenceFound
    } else {
        Outcome::Success
    })
}

fn inspect_json(run: &RecordedRun) -> serde_json::Value {
    let stages: Vec<serde_json::Value> = run
        .stages
        .iter()
        .map(|s| {
            serde_json::json!({
                "name": s.name(),
                "version": s.version,
                "key": s.key.to_hex(),
                "output": s.output.to_hex(),
                "parameters_sha256": s.parameters_sha256().to_hex(),
                "inputs": s.inputs.iter().map(|i| serde_json::json!({"label": i.label, "sha256": i.sha256.to_hex()})).collect::<Vec<_>>(),
                "counts": s.counts,
                "warnings": s.warnings,
                "notes": s.notes,
                "timed_notes": s.timed_notes,
                "wall_s": s.wall_s,
            })
        })
        .collect();
    let attachments: Vec<serde_json::Value> = run
        .attachments
        .iter()
        .map(|a| {
            serde_json::json!({
                "name": a.name,
                "media_type": a.media_type,
                "bytes": a.data.len(),
                "sha256": record::Sha256Digest::of(&a.data).to_hex(),
            })
        })
        .collect();
    let mut topics: std::collections::BTreeMap<&str, (usize, &str, Option<&str>)> =
        std::collections::BTreeMap::new();
    for m in &run.messages {
        let entry =
            topics
                .entry(&m.topic)
                .or_insert((0, &m.message_encoding, m.schema_name.as_deref()));
        entry.0 += 1;
    }
    let topics: Vec<serde_json::Value> = topics
        .into_iter()
        .map(|(topic, (messages, encoding, schema))| {
            serde_json::json!({"topic": topic, "messages": messages, "encoding": encoding, "schema": schema})
        })
        .collect();
    serde_json::json!({
        "file": run.path.display().to_string(),
        "library": run.library,
        "run": run.run_metadata,
        "stages": stages,
        "attachments": attachments,
        "topics": topics,
        "damage": run.recovered.iter().map(|f| f.to_string()).collect::<Vec<_>>(),
        "plan": run.plan.iter().map(|e| serde_json::json!({"name": e.name, "decision": e.decision.as_str(), "reason": e.reason})).collect::<Vec<_>>(),
    })
}

/// The stages whose data live on the given topics (`/<stage>/...`).
fn stages_of_topics(topics: &[String]) -> Vec<StageId> {
    let mut stages: Vec<StageId> = topics
        .iter()
        .filter_map(|t| t.trim_start_matches('/').split('/').next())
        .filter_map(StageId::from_name)
        .collect();
    stages.sort();
    stages.dedup();
    stages
}

/// Writes `face.obj` (the recorded face) and, for every expression, one OBJ per recorded frame
/// (`expressions.<name>.frame<k>.obj`: the face's triangles and UVs at that frame's positions).
/// File names come from typed stage ids and validated expression names, never from raw strings.
fn export_meshes(run: &RecordedRun, folder: &Path) -> Result<()> {
    let Some(face_record) = run.stage(StageId::Face) else {
        return Ok(());
    };
    let face_topic = face_record.canonical_topic();
    let Some(face_message) = run.messages_on(&face_topic).next() else {
        return Ok(());
    };
    let face = FaceMesh::from_canonical(&face_message.data)
        .with_context(|| format!("{}: stage `face` output", run.path.display()))?;
    let write = |name: String, mesh: &FaceMesh, comment: String| -> Result<()> {
        let file = folder.join(name);
        record::write_file_atomically(&file, mesh.to_obj_text(&comment).as_bytes())
            .with_context(|| format!("cannot write {}", file.display()))?;
        println!("exported {}", file.display());
        Ok(())
    };
    write(
        "face.obj".into(),
        &face,
        format!(
            "skinage export of stage `face` (output {})",
            face_record.output
        ),
    )?;
    for record in run
        .stages
        .iter()
        .filter(|r| r.stage == StageId::Expressions)
    {
        let name = record.instance.clone().unwrap_or_default();
        if !name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
            || name.is_empty()
        {
            bail!(
                "{}: expression name {name:?} is not a plain name",
                run.path.display()
            );
        }
        let topic = record.canonical_topic();
        let Some(message) = run.messages_on(&topic).next() else {
            continue;
        };
        let output = crate::skin::ExpressionOutput::from_canonical(&message.data)
            .with_context(|| format!("{}: stage `{}` output", run.path.display(), record.name()))?;
        for (k, frame) in output.frames.iter().enumerate() {
            if frame.positions_m.len() != face.vertex_count() {
                bail!(
                    "{}: stage `{}` frame {k} has {} vertices, the face {}",
                    run.path.display(),
                    record.name(),
                    frame.positions_m.len(),
                    face.vertex_count()
                );
            }
            let mut mesh = face.clone();
            mesh.vertex_positions_m = frame
                .positions_m
                .iter()
                .map(|p| nalgebra::Point3::from(*p))
                .collect();
            let comment = format!(
                "skinage export of `{}` frame {k} at t = {} s",
                record.name(),
                frame.time_s
            );
            write(
                format!("expressions.{name}.frame{k:03}.obj"),
                &mesh,
                comment,
            )?;
        }
    }
    Ok(())
}

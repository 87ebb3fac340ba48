//! Run files: read back whole by the mcap crate's own reader, payloads compared one by one,
//! every CRC checked; `inspect --verify` passes on a good run and names the stage on a bad one.

mod common;

use common::*;
use mcap::read::{MessageStream, Options};
use skinage::mesh::FaceMesh;
use skinage::pipeline::{self, StageId};
use skinage::record::{self, read_run, verify_run, CanonicalEncode, Sha256Digest, VerifyFinding};
use skinage::scene::Scene;

fn canonical_scene() -> Scene {
    scene_until_muscles("canonical.toml")
}

#[test]
fn the_mcap_crate_reads_every_record_back_with_crcs_checked() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let scene = scene_until_muscles("default.toml");
    let log = pipeline::run(&scene).unwrap();
    record::write_run(&path, &log).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    // Messages, through the crate's stream reader with chunk CRC validation.
    let messages: Vec<_> =
        MessageStream::new_with_options(&bytes, Options::ValidateChunkCrcs.into())
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
    let face = log.stage(StageId::Face).unwrap();
    let canonical: Vec<_> = messages
        .iter()
        .filter(|m| m.channel.topic == "/face/canonical")
        .collect();
    assert_eq!(canonical.len(), 1);
    assert_eq!(canonical[0].data.as_ref(), face.canonical_output.as_slice());
    assert_eq!(Sha256Digest::of(&canonical[0].data), face.record.output);
    let decoded = FaceMesh::from_canonical(&canonical[0].data).unwrap();
    assert_eq!(
        decoded.canonical_bytes(),
        face.canonical_output,
        "bit-exact round trip"
    );
    let view: Vec<_> = messages
        .iter()
        .filter(|m| m.channel.topic == "/face/mesh")
        .collect();
    assert_eq!(view.len(), 1);
    assert_eq!(
        view[0].channel.schema.as_ref().unwrap().name,
        "foxglove.SceneUpdate"
    );
    let schema = view[0].channel.schema.as_ref().unwrap();
    assert_eq!(schema.encoding, "protobuf");
    assert_eq!(view[0].channel.message_encoding, "protobuf");
    // The schema record carries the descriptor set the message decodes with.
    use prost::Message as _;
    let descriptors = prost_types::FileDescriptorSet::decode(schema.data.as_ref()).unwrap();
    assert_eq!(
        descriptors.file.last().unwrap().name.as_deref(),
        Some("foxglove/SceneUpdate.proto")
    );
    let update =
        skinage::record::foxglove::proto::SceneUpdate::decode(view[0].data.as_ref()).unwrap();
    let triangles = &update.entities[0].triangles[0];
    assert_eq!(triangles.points.len(), decoded.vertex_count());
    assert_eq!(triangles.colors.len(), decoded.vertex_count());
    assert_eq!(triangles.indices.len(), 3 * decoded.triangle_count());
    // Positions as the view carries them: the mesh's on the 2⁻²⁰ m grid, within half a step.
    let grid_m = skinage::record::foxglove::VIEW_POSITION_GRID_M;
    for (p, q) in triangles.points.iter().zip(&decoded.vertex_positions_m) {
        for (carried, exact) in [(p.x, q.x), (p.y, q.y), (p.z, q.z)] {
            assert!((carried - exact).abs() <= 0.5 * grid_m);
            assert_eq!((carried / grid_m).fract(), 0.0);
        }
    }

    // Summary, attachments and metadata through the crate's indexed readers.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut names = Vec::new();
    for index in &summary.attachment_indexes {
        let attachment = mcap::read::attachment(&bytes, index).unwrap();
        let original = log
            .attachments
            .iter()
            .find(|a| a.name == attachment.name)
            .unwrap();
        // The text inputs are stored as zstd frames (`+zstd`), the pictures as they are.
        if original.media_type.starts_with("image/") {
            assert_eq!(attachment.media_type, original.media_type);
            assert_eq!(attachment.data.as_ref(), original.bytes.as_slice());
        } else {
            assert_eq!(
                attachment.media_type,
                format!("{}+zstd", original.media_type)
            );
            let data = zstd::stream::decode_all(attachment.data.as_ref()).unwrap();
            assert_eq!(data, original.bytes);
        }
        names.push(attachment.name.clone());
    }
    assert_eq!(
        names,
        [
            "scene",
            "face.mesh",
            "face.texture",
            "face.landmarks",
            "anatomy.atlas"
        ]
    );
    let metadata: Vec<String> = summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(&bytes, i).unwrap().name)
        .collect();
    // The plan last: a run written as it goes settles its plan at the end.
    assert_eq!(
        metadata,
        [
            "run",
            "stage.face",
            "stage.anatomy",
            "stage.muscles",
            "plan"
        ]
    );
    // Each stage's canonical output and its views: face 1 + 1, anatomy 1 + 1, muscles 1 + 3.
    assert_eq!(summary.stats.unwrap().message_count, 8);

    // And our own reader agrees.
    let recorded = read_run(&path).unwrap();
    assert_eq!(recorded.stages[0].output, face.record.output);
    assert_eq!(recorded.stages[0].counts, face.record.counts);
    assert!(verify_run(&recorded).is_empty());
    assert_eq!(recorded.library, "skinage 0.1.0");
}

/// A payload changed after hashing, written with valid CRCs: only the hash can tell.
#[test]
fn verify_recomputes_hashes_and_names_the_stage() {
    let dir = tempfile::tempdir().unwrap();
    let mut log = pipeline::run(&canonical_scene()).unwrap();
    log.stages[0].canonical_output[100] ^= 1;
    let path = dir.path().join("tampered.mcap");
    record::write_run(&path, &log).unwrap();
    let findings = verify_run(&read_run(&path).unwrap());
    assert!(
        matches!(
            findings.as_slice(),
            [VerifyFinding::OutputMismatch { stage, .. }] if stage == "face"
        ),
        "{findings:?}"
    );

    let mut log = pipeline::run(&canonical_scene()).unwrap();
    log.stages[0].record.parameters[20] ^= 1;
    record::write_run(&path, &log).unwrap();
    let findings = verify_run(&read_run(&path).unwrap());
    assert!(
        matches!(
            findings.as_slice(),
            [VerifyFinding::KeyMismatch { stage, .. }] if stage == "face"
        ),
        "{findings:?}"
    );

    let mut log = pipeline::run(&canonical_scene()).unwrap();
    log.attachments[1].bytes.push(b'\n');
    record::write_run(&path, &log).unwrap();
    let findings = verify_run(&read_run(&path).unwrap());
    assert!(
        matches!(
            findings.as_slice(),
            [VerifyFinding::InputMismatch { stage, .. }] if stage == "face"
        ),
        "{findings:?}"
    );

    let output = skinage(&["inspect", path.to_str().unwrap(), "--verify"]);
    assert_eq!(output.status.code(), Some(1));
    assert!(
        stderr(&output).contains("stage `face`"),
        "{}",
        stderr(&output)
    );
}

/// The CLI on a real file: `--verify` passes, then one byte inside the chunk that holds the
/// stage's payload is changed, and `--verify` fails naming the stage (its output lost, so
/// unverified).
#[test]
fn inspect_verify_fails_naming_the_stage_when_a_payload_byte_changes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let scene = pipelines().join("canonical.toml");
    let run = skinage(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        path.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let good = skinage(&["inspect", path.to_str().unwrap(), "--verify"]);
    assert_eq!(good.status.code(), Some(0), "{}", stderr(&good));
    assert!(stdout(&good).contains("face"));

    let mut bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let chunk = &summary.chunk_indexes[0];
    let middle = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    bytes[middle] ^= 0x40;
    let bad = dir.path().join("flipped.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let output = skinage(&["inspect", bad.to_str().unwrap(), "--verify"]);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    let message = stderr(&output);
    assert!(message.contains("face"), "{message}");
    assert!(message.contains("flipped.mcap"), "{message}");
    assert!(message.contains("unverified"), "{message}");
    // Without --verify the damage is a finding naming the chunk, and the run is shown.
    let output = skinage(&["inspect", bad.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(1));
    assert!(stderr(&output).contains("chunk"), "{}", stderr(&output));
    assert!(stdout(&output).contains("face"), "{}", stdout(&output));
}

#[test]
fn export_writes_the_recorded_mesh_as_obj() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let scene = pipelines().join("canonical_refined.toml");
    assert!(skinage(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        path.to_str().unwrap()
    ])
    .status
    .success());
    let export = dir.path().join("export");
    let output = skinage(&[
        "inspect",
        path.to_str().unwrap(),
        "--export",
        export.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let (mesh, _) = skinage::mesh::load_obj(
        &export.join("face.obj"),
        skinage::mesh::LoadOptions {
            unit: skinage::mesh::LengthUnit::M,
            scale: 1.0,
        },
    )
    .unwrap();
    let recorded = read_run(&path).unwrap();
    assert_eq!(mesh.canonical_digest(), recorded.stages[0].output);
    assert_eq!(mesh.triangle_count(), 14368);
}

#[test]
fn face_override_replaces_the_mesh_and_drops_the_texture() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let face = pipelines().join("faces/ict_facekit/ict_skin_random00.obj");
    let face = face.to_str().unwrap();
    // The default scene maps anatomy, and this face (an ICT face less its last triangle, so of
    // no shipped topology) has no landmark file: a clear error.
    let ict = std::fs::read_to_string(face).unwrap();
    let last_triangle = ict.rfind("\nf ").unwrap();
    let unknown = dir.path().join("unknown-topology.obj");
    std::fs::write(&unknown, &ict[..last_triangle + 1]).unwrap();
    let scene = pipelines().join("default.toml");
    let output = skinage(&[
        "run",
        scene.to_str().unwrap(),
        "--face",
        unknown.to_str().unwrap(),
        "--unit",
        "cm",
        "--out",
        path.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr(&output).contains("--landmarks"),
        "{}",
        stderr(&output)
    );
    // A face-only scene runs it, with the unit and scale given on the command line.
    let scene = dir.path().join("face-only.toml");
    std::fs::write(
        &scene,
        "[scene]\nname = \"face-only\"\n[face]\nmesh = \"x.obj\"\nunit = \"m\"\nscale = 0.5\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("x.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\n",
    )
    .unwrap();
    let args = [
        "run",
        scene.to_str().unwrap(),
        "--face",
        face,
        "--unit",
        "cm",
        "--scale",
        "1",
        "--out",
        path.to_str().unwrap(),
    ];
    let output = skinage(&args);
    assert!(output.status.success(), "{}", stderr(&output));
    let recorded = read_run(&path).unwrap();
    assert_eq!(recorded.stages.len(), 1);
    assert_eq!(recorded.stages[0].counts["triangles"], 22288);
    assert!(recorded.attachment("face.texture").is_none());
    assert_eq!(
        recorded.run_metadata["face_mesh_file"],
        "ict_skin_random00.obj"
    );
    let mesh =
        FaceMesh::from_canonical(&recorded.messages_on("/face/canonical").next().unwrap().data)
            .unwrap();
    let (lo, hi) = mesh.bounds_m();
    assert!(
        (hi.y - lo.y - 0.3321).abs() < 1e-3,
        "README: y −18.93 to 14.28 cm"
    );
}

/// A run file holding one attachment, stored as given (`media_type`, `data`), and the `run`
/// record a skinage reader needs.
fn run_file_with_attachment(media_type: &str, data: Vec<u8>) -> Vec<u8> {
    let mut writer = mcap::WriteOptions::new()
        .create(std::io::Cursor::new(Vec::new()))
        .unwrap();
    writer
        .attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: "face.mesh".into(),
            media_type: media_type.into(),
            data: std::borrow::Cow::Owned(data),
        })
        .unwrap();
    writer
        .write_metadata(&mcap::records::Metadata {
            name: "run".into(),
            metadata: [("format".to_owned(), "skinage.run.v1".to_owned())].into(),
        })
        .unwrap();
    writer.finish().unwrap();
    writer.into_inner().into_inner()
}

/// The frame's declared content size rewritten to `declared` (a 4-byte field: the frame is of
/// 64 KiB to 4 GiB).
fn with_declared_size(mut frame: Vec<u8>, declared: u32) -> Vec<u8> {
    let descriptor = frame[4];
    assert_eq!(descriptor >> 6, 2, "a 4-byte content size field");
    let single_segment = (descriptor >> 5) & 1 == 1;
    let dictionary_id_bytes = [0, 1, 2, 4][(descriptor & 3) as usize];
    let at = 5 + usize::from(!single_segment) + dictionary_id_bytes;
    frame[at..at + 4].copy_from_slice(&declared.to_le_bytes());
    frame
}

/// The OBJ travels as a zstd frame (`model/obj+zstd`) and reads back byte for byte; a frame
/// whose declared size is over the attachment limit is refused before anything is
/// decompressed, and one that declares less than it holds is refused too, naming the
/// attachment.
#[test]
fn a_compressed_attachment_reads_back_and_a_lying_size_is_refused() {
    let obj: Vec<u8> = (0..20_000)
        .flat_map(|k| format!("v {k} {} 0.5\n", k % 97).into_bytes())
        .collect();
    assert!(obj.len() > 1 << 16);
    let frame = zstd::bulk::compress(&obj, 3).unwrap();
    assert!(frame.len() < obj.len() / 4);
    let path = std::path::Path::new("forged.mcap");

    let honest = run_file_with_attachment("model/obj+zstd", frame.clone());
    let run = record::decode_run(path, &honest).unwrap();
    let attachment = run.attachment("face.mesh").unwrap();
    assert_eq!(attachment.data, obj);
    assert_eq!(attachment.media_type, "model/obj");

    let limit = record::MAX_ATTACHMENT_BYTES as u32;
    for (declared, says) in [(u32::MAX, "over the limit"), (limit + 1, "over the limit")] {
        let forged = run_file_with_attachment(
            "model/obj+zstd",
            with_declared_size(frame.clone(), declared),
        );
        let error = record::decode_run(path, &forged).unwrap_err().to_string();
        assert!(
            error.contains("face.mesh") && error.contains(says),
            "{error}"
        );
    }
    let short = run_file_with_attachment(
        "model/obj+zstd",
        with_declared_size(frame.clone(), obj.len() as u32 - 1),
    );
    let error = record::decode_run(path, &short).unwrap_err().to_string();
    assert!(error.contains("face.mesh"), "{error}");
    let not_zstd = run_file_with_attachment("model/obj+zstd", obj.clone());
    let error = record::decode_run(path, &not_zstd).unwrap_err().to_string();
    assert!(error.contains("not a zstd frame"), "{error}");
}

/// A run that carries its pictures as previews: JPEG on the picture topics, the exact PNGs
/// beside it. `inspect --verify` checks the PNGs' pixels against the render output's digests
/// (an altered one fails naming it); without them it checks the previews' sizes and says so,
/// without failing. `--reuse` of such a run renders again (its plan says why); every other
/// reusable stage is reused.
#[test]
fn a_run_with_preview_pictures_verifies_against_the_pngs_beside_it() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_aging_scene(128, [64, 72]);
    let out = dir.path().join("previews.mcap");
    let options = record::FileOptions {
        reproducible: true,
        pictures: record::Pictures::Preview,
    };
    let products =
        pipeline::run_products_into(&scene, &skinage::cache::Reuse::none(), &out, options).unwrap();
    let render = products.render.as_ref().unwrap();
    let written = pipeline::write_exact_pictures(render, &out).unwrap();
    assert_eq!(written.len(), render.images.len());

    let run = read_run(&out).unwrap();
    let carried: Vec<_> = run
        .messages
        .iter()
        .filter(|m| m.schema_name.as_deref() == Some("foxglove.CompressedImage"))
        .map(|m| {
            use prost::Message as _;
            let image = record::foxglove::proto::CompressedImage::decode(m.data.as_ref()).unwrap();
            (m.topic.clone(), image.format)
        })
        .collect();
    for (topic, format) in &carried {
        // The 16-bit height layer stays PNG: JPEG has no 16-bit grey.
        let expected = if topic.starts_with("/render/height/") {
            "png"
        } else {
            "jpeg"
        };
        assert_eq!(format, expected, "{topic}");
    }
    assert!(carried
        .iter()
        .any(|(t, _)| t.starts_with("/render/texture/")));
    assert!(verify_run(&run).is_empty(), "{:?}", verify_run(&run));
    let notes = record::picture_notes(&run);
    let all = render.images.len();
    assert!(
        notes[0].contains(&format!("{all} of {all} exact PNGs")),
        "{notes:?}"
    );

    // An exact PNG beside the run that is not the rendered picture fails, naming it.
    let face = record::beside_picture_path(&out, "face.age20").unwrap();
    let original = std::fs::read(&face).unwrap();
    let mut altered = image::load_from_memory(&original).unwrap().to_rgb8();
    altered.get_pixel_mut(0, 0).0[0] ^= 1;
    altered.save(&face).unwrap();
    let findings = verify_run(&run);
    assert!(
        matches!(&findings[..], [VerifyFinding::PixelsMismatch { image, .. }] if image == "face.age20"),
        "{findings:?}"
    );

    // Without the PNGs: the previews decode to the listed sizes; nothing fails.
    for path in &written {
        std::fs::remove_file(path).unwrap();
    }
    assert!(verify_run(&run).is_empty(), "{:?}", verify_run(&run));
    let notes = record::picture_notes(&run);
    assert!(
        notes[0].contains(&format!("0 of {all} exact PNGs")),
        "{notes:?}"
    );
    assert!(notes[1].contains("face.age20"), "{notes:?}");

    let mut reuse = skinage::cache::Reuse::none();
    reuse.add_run(&run);
    let again = pipeline::run_products_reusing(&scene, &reuse).unwrap();
    let plan = |name: &str| {
        again
            .log
            .plan
            .iter()
            .find(|e| e.name == name)
            .unwrap()
            .clone()
    };
    let render_entry = plan("render");
    assert_eq!(render_entry.decision, record::Decision::Ran);
    assert!(render_entry.reason.contains("previews"), "{render_entry:?}");
    assert_eq!(plan("plasticity").decision, record::Decision::Reused);
    assert_eq!(
        again.log.stage(StageId::Render).unwrap().record.output,
        run.stage(StageId::Render).unwrap().output
    );
}

//! `skinage report`: the page of a small aged run holds every picture the run carries (each a
//! decodable image of the size it states), every stage with its key and output hash, and no
//! fetch; a damaged chunk is named and the rest still reported; a batch folder gives a row per
//! face with its failure; a study folder its plot and table; bad input fails cleanly.

mod common;

use base64::Engine;
use common::*;
use std::path::{Path, PathBuf};

/// `pipelines/aging.toml` made small (unrefined face, 128² layers, 64×72 panels) with
/// raise_brows simulated at 5 frames a second and drawn as a strip of 3 frames, written into
/// `folder` with its inputs' paths made absolute.
fn small_aged_scene(folder: &Path, name: &str) -> PathBuf {
    let text = std::fs::read_to_string(pipelines().join("aging.toml"))
        .unwrap()
        .replace("name = \"aging\"", &format!("name = \"{name}\""))
        .replace("subdivision = 2", "subdivision = 0")
        .replace(
            "texture_resolution = 1024",
            "texture_resolution = 128\npanel_size = [64, 72]\n\
             portrait_mm_per_pixel = 2.5\ncloseup_mm_per_pixel = 1.0",
        );
    let mut out = String::new();
    for line in text.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        match line.split_once('=') {
            Some((_, value))
                if ["mesh", "landmarks", "atlas", "library", "trends"].contains(&key) =>
            {
                let relative = value.trim().trim_matches('"');
                out += &format!(
                    "{key} = {:?}\n",
                    pipelines().join(relative).display().to_string()
                );
            }
            _ => {
                out += line;
                out.push('\n');
            }
        }
    }
    out += &format!(
        "\n[render.expressions]\nframes = 3\n\n[expressions]\nlibrary = {:?}\n\
         run = [\"raise_brows\"]\nframe_rate_hz = 5\nsettle_s = 0.0\n",
        pipelines()
            .join("expressions/library.toml")
            .display()
            .to_string()
    );
    let path = folder.join(format!("{name}.toml"));
    std::fs::write(&path, out).unwrap();
    path
}

fn run_scene(scene: &Path, out: &Path) {
    let output = skinage(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
}

fn report(input: &Path, out: &Path) -> std::process::Output {
    skinage(&[
        "report",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

/// Every `<img>` of `page`: its alt text, stated width and height, and the data URI's bytes.
fn images(page: &str) -> Vec<(String, u32, u32, Vec<u8>)> {
    page.split("<img ")
        .skip(1)
        .map(|tag| {
            let attribute = |name: &str| {
                let start = tag.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
                tag[start..start + tag[start..].find('"').unwrap()].to_owned()
            };
            let src = attribute("src");
            let data = src
                .strip_prefix("data:image/jpeg;base64,")
                .expect("a data: URI");
            (
                attribute("alt"),
                attribute("width").parse().unwrap(),
                attribute("height").parse().unwrap(),
                base64::engine::general_purpose::STANDARD
                    .decode(data)
                    .unwrap(),
            )
        })
        .collect()
}

/// The `/render/` topics of a run that show the face: portraits and close-ups per age, the
/// contact sheet, the strips, and one peak frame per expression drawn (texture-space maps left
/// out), counted from the run file itself.
fn pictures_expected(run: &Path) -> usize {
    let run = skinage::record::read_run(run).unwrap();
    let mut topics: Vec<&str> = run.messages.iter().map(|m| m.topic.as_str()).collect();
    topics.sort();
    topics.dedup();
    let shown = |t: &&str| {
        t.starts_with("/render/face/")
            || t.starts_with("/render/closeup/")
            || t.starts_with("/render/strip/")
            || *t == "/render/contact_sheet"
            || t.starts_with("/render/frames/")
    };
    topics.into_iter().filter(shown).count()
}

#[test]
fn a_run_report_shows_every_picture_and_stage_and_a_damaged_chunk_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_aged_scene(dir.path(), "small");
    let run = dir.path().join("small.mcap");
    run_scene(&scene, &run);
    let page_path = dir.path().join("report.html");
    let output = report(&run, &page_path);
    assert!(output.status.success(), "{}", stderr(&output));
    let page = std::fs::read_to_string(&page_path).unwrap();
    for age in ["Age 30", "Age 50", "Age 70"] {
        assert!(page.contains(age), "{age} missing");
    }
    let recorded = skinage::record::read_run(&run).unwrap();
    for stage in &recorded.stages {
        assert!(
            page.contains(&format!("<code>{}</code>", stage.name())),
            "{}",
            stage.name()
        );
        assert!(
            page.contains(&stage.key.to_hex()),
            "key of {}",
            stage.name()
        );
        assert!(
            page.contains(&stage.output.to_hex()),
            "output of {}",
            stage.name()
        );
    }
    assert!(page.contains("raise brows at its peak"), "the peak frame");
    assert!(
        !page.contains("id=\"problems\""),
        "no problems in a sound run"
    );
    assert!(!page.contains("<script") && !page.contains("src=\"http"));
    let shown = images(&page);
    assert_eq!(shown.len(), pictures_expected(&run));
    for (alt, width, height, bytes) in &shown {
        let decoded = image::load_from_memory(bytes).unwrap_or_else(|e| panic!("{alt}: {e}"));
        assert_eq!(
            (decoded.width(), decoded.height()),
            (*width, *height),
            "{alt}"
        );
    }
    // The same run gives the same page.
    let again = dir.path().join("again.html");
    assert!(report(&run, &again).status.success());
    assert_eq!(std::fs::read(&again).unwrap(), page.as_bytes());

    // A byte flipped inside the chunk that holds the expression's frames.
    let mut bytes = std::fs::read(&run).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let frames_channel = summary
        .channels
        .values()
        .find(|c| c.topic == "/expressions/raise_brows/strain")
        .unwrap()
        .id;
    let chunk = summary
        .chunk_indexes
        .iter()
        .find(|c| c.message_index_offsets.contains_key(&frames_channel))
        .unwrap();
    let middle = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    bytes[middle] ^= 0x5a;
    let damaged = dir.path().join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let damaged_page_path = dir.path().join("damaged.html");
    let output = report(&damaged, &damaged_page_path);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    let message = stderr(&output);
    assert!(
        message.contains(&format!("bytes {}..", chunk.chunk_start_offset))
            && message.contains("/expressions/raise_brows/strain"),
        "{message}"
    );
    let damaged_page = std::fs::read_to_string(&damaged_page_path).unwrap();
    assert!(damaged_page.contains("id=\"problems\""));
    for stage in &recorded.stages {
        assert!(
            damaged_page.contains(&stage.key.to_hex()),
            "{} still listed",
            stage.name()
        );
    }
    assert!(
        !images(&damaged_page).is_empty(),
        "the pictures outside the damaged chunk are still shown"
    );
}

/// The contact sheet travels by reference (its layout, no PNG): composed from the pictures
/// the run carries, it is pixel for pixel the PNG `run` writes beside the run from the
/// render stage's own pixels, and `inspect --verify` checks it against the listed digest; a
/// layout whose recorded cut digest is altered does not compose.
#[test]
fn the_contact_sheet_composed_from_the_run_is_the_one_rendered() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_aged_scene(dir.path(), "sheet");
    let run_path = dir.path().join("sheet.mcap");
    // The exact pictures in the run: composed from previews, the sheet is a preview.
    let output = skinage(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        run_path.to_str().unwrap(),
        "--pictures",
        "exact",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let run = skinage::record::read_run(&run_path).unwrap();
    let layout = run
        .messages_on("/render/contact_sheet")
        .next()
        .expect("a layout on the sheet's topic");
    assert_eq!(
        layout.message_encoding,
        skinage::record::foxglove::LAYOUT_ENCODING
    );
    assert_eq!(layout.schema_name, None);
    let composed = skinage::record::compose_recorded(&run, &layout.data).unwrap();
    let rendered = image::open(dir.path().join("sheet-contact-sheet.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(composed.dimensions(), rendered.dimensions());
    assert!(composed == rendered, "the composed sheet differs");
    assert!(
        skinage::record::verify_run(&run).is_empty(),
        "{:?}",
        skinage::record::verify_run(&run)
    );

    let mut sheet = skinage::record::SheetLayout::from_bytes(&layout.data).unwrap();
    let (_, cells) = &mut sheet.rows[0];
    cells[0].1.pixels_sha256.0[0] ^= 1;
    let altered = sheet.to_bytes();
    let error = skinage::record::compose_recorded(&run, &altered).unwrap_err();
    assert!(error.contains("/render/face/"), "{error}");
}

#[test]
fn a_batch_report_has_a_row_per_face_with_its_failure() {
    let dir = tempfile::tempdir().unwrap();
    let faces = dir.path().join("faces");
    let synth = skinage(&[
        "synth-faces",
        "--count",
        "1",
        "--seed",
        "3",
        "--out",
        faces.to_str().unwrap(),
    ]);
    assert!(synth.status.success(), "{}", stderr(&synth));
    std::fs::write(faces.join("face_bad.obj"), "v 0 0 0\nf 1 1 1\n").unwrap();
    let scene = small_aged_scene(dir.path(), "batch");
    let out = dir.path().join("batch");
    let output = skinage(&[
        "batch",
        scene.to_str().unwrap(),
        "--faces",
        faces.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    let page_path = dir.path().join("batch.html");
    let output = report(&out, &page_path);
    assert!(output.status.success(), "{}", stderr(&output));
    let page = std::fs::read_to_string(&page_path).unwrap();
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let rows = page.matches("<tr><td><code>face_").count()
        + page.matches("<tr class=\"failed\"><td><code>face_").count();
    assert_eq!(rows, manifest["faces"].as_array().unwrap().len());
    let failed = &manifest["faces"][1];
    assert_eq!(failed["status"], "failed");
    let error = skinage::report::html::escape(failed["error"].as_str().unwrap());
    assert!(page.contains(&error), "the failure's error is shown");
    // The face that ran: its youngest (20) and oldest (70) portrait.
    let thumbnails = images(&page);
    assert_eq!(thumbnails.len(), 2);
    assert!(thumbnails
        .iter()
        .all(|(_, w, _, _)| *w <= skinage::report::THUMBNAIL_WIDTH_PX));
}

#[test]
fn a_study_report_shows_its_plot_and_table() {
    let dir = tempfile::tempdir().unwrap();
    let plot = image::RgbImage::from_fn(300, 200, |x, _| image::Rgb([x as u8, 90, 200]));
    plot.save(dir.path().join("pareto.png")).unwrap();
    std::fs::write(
        dir.path().join("study.csv"),
        "setting,wall_s\n\"explicit, fine\",1.5\nimplicit,0.25\n",
    )
    .unwrap();
    let page_path = dir.path().join("study.html");
    let output = report(dir.path(), &page_path);
    assert!(output.status.success(), "{}", stderr(&output));
    let page = std::fs::read_to_string(&page_path).unwrap();
    assert!(
        page.contains("<td>explicit, fine</td><td>1.5</td>"),
        "{page}"
    );
    assert!(page.contains("<td>implicit</td><td>0.25</td>"));
    let shown = images(&page);
    assert_eq!(shown.len(), 1);
    assert_eq!((shown[0].1, shown[0].2), (300, 200));
}

#[test]
fn bad_report_inputs_fail_naming_the_path_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report.html");
    let missing = dir.path().join("nothing.mcap");
    let output = report(&missing, &out);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr(&output).contains("nothing.mcap"),
        "{}",
        stderr(&output)
    );
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let output = report(&empty, &out);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr(&output).contains("neither a batch manifest"),
        "{}",
        stderr(&output)
    );
    assert!(!out.exists());
    // Not a run file at all: the page says so (nothing else could be read), exit 1.
    let text = dir.path().join("notes.mcap");
    std::fs::write(&text, "not mcap").unwrap();
    let output = report(&text, &out);
    assert_eq!(output.status.code(), Some(1));
    assert!(std::fs::read_to_string(&out)
        .unwrap()
        .contains("nothing could be read"));
}

//! `inspect --verify` for the pictures: the render stage's output lists each image's size,
//! pixel format and pixel digest (`skinage.render.v1`, written by the `render` stage); each is
//! carried on `/render/<name>` as a PNG, a JPEG preview ([`super::Pictures::Preview`]: its
//! exact pixels are the PNG beside the run, [`beside_picture_path`]), or by reference (a
//! [`View::Layout`] there, composed from the pictures it names: the contact sheet). A PNG, in
//! the run or beside it, must decode to exactly the listed pixels; a preview must decode to a
//! picture of the listed size.

use super::foxglove::{self, View};
use super::sheet_layout::SheetLayout;
use image::RgbImage;
use std::path::{Path, PathBuf};

use super::{CanonicalReader, DecodeError, RecordedRun, Sha256Digest, StageId, VerifyFinding};

/// `inspect --verify` for the render stage: every picture its output lists is carried as a PNG
/// on its topic, and decodes to pixels of the listed size, format and SHA-256.
pub fn render_pixel_findings(run: &RecordedRun) -> Vec<VerifyFinding> {
    let Some(record) = run.stage(StageId::Render) else {
        return Vec::new();
    };
    let stage = record.name();
    let finding = |image: &str, problem: String| VerifyFinding::PixelsMismatch {
        stage: stage.clone(),
        image: image.to_owned(),
        problem,
    };
    let output_topic = record.canonical_topic();
    let Some(message) = run.messages_on(&output_topic).next() else {
        return Vec::new(); // reported by the generic check
    };
    let listed = match listed_images(&message.data) {
        Ok(listed) => listed,
        Err(e) => return vec![finding("*", format!("the output does not decode: {e}"))],
    };
    let mut findings = Vec::new();
    for (name, width, height, format, digest) in listed {
        let topic = format!("/render/{}", name.replace('.', "/"));
        let Some(carried) = run.messages_on(&topic).next() else {
            findings.push(finding(&name, format!("no message on {topic}")));
            continue;
        };
        let beside = beside_picture_path(&run.path, &name)
            .filter(|path| path.is_file())
            .map(|path| {
                std::fs::read(&path)
                    .map_err(|e| format!("{}: cannot read: {e}", path.display()))
                    .and_then(|png| decoded_pixels(&png, &format))
            });
        if carried.message_encoding == foxglove::LAYOUT_ENCODING {
            let composed = compose_recorded(run, &carried.data).map(|sheet| {
                let (w, h) = sheet.dimensions();
                (w, h, sheet.into_raw())
            });
            let problem = match (beside, holds_recorded_previews(run)) {
                (Some(exact), _) => check_pixels(exact, width, height, &digest)
                    .or_else(|| check_size(composed, width, height)),
                (None, true) => check_size(composed, width, height),
                (None, false) => check_pixels(composed, width, height, &digest),
            };
            findings.extend(problem.map(|p| finding(&name, p)));
            continue;
        }
        let image = match View::decode(foxglove::Schema::CompressedImage, &carried.data) {
            Ok(View::Image(image)) => image,
            Ok(_) | Err(_) => {
                findings.push(finding(
                    &name,
                    format!("the message on {topic} is no foxglove.CompressedImage"),
                ));
                continue;
            }
        };
        let problem = if image.format == PREVIEW_FORMAT {
            // A preview: it must show a picture of the listed size; the exact pixels, where
            // they are beside the run, must be the listed ones.
            let shown = decoded_preview(&image.data).map(|p| (p.width(), p.height(), Vec::new()));
            let exact = beside.and_then(|exact| check_pixels(exact, width, height, &digest));
            exact.or_else(|| check_size(shown, width, height))
        } else {
            check_pixels(decoded_pixels(&image.data, &format), width, height, &digest)
        };
        findings.extend(problem.map(|p| finding(&name, p)));
    }
    findings
}

/// What `inspect --verify` says of a run's pictures beyond its findings: which are previews
/// checked for their size only, their exact PNGs not beside the run.
pub fn picture_notes(run: &RecordedRun) -> Vec<String> {
    let Some(record) = run.stage(StageId::Render) else {
        return Vec::new();
    };
    let Some(listed) = run
        .messages_on(&record.canonical_topic())
        .next()
        .and_then(|m| listed_images(&m.data).ok())
    else {
        return Vec::new();
    };
    if !holds_recorded_previews(run) {
        return Vec::new();
    }
    let (beside, missing): (Vec<_>, Vec<_>) = listed.iter().partition(|(name, ..)| {
        beside_picture_path(&run.path, name).is_some_and(|path| path.is_file())
    });
    let mut notes = vec![format!(
        "the run carries its pictures as previews (JPEG); {} of {} exact PNGs found beside it and checked",
        beside.len(),
        listed.len()
    )];
    if !missing.is_empty() {
        let names: Vec<&str> = missing.iter().map(|(name, ..)| name.as_str()).collect();
        notes.push(format!(
            "not beside the run, so checked for their size only: {}",
            names.join(", ")
        ));
    }
    notes
}

/// The `format` of a `foxglove.CompressedImage` preview.
const PREVIEW_FORMAT: &str = "jpeg";

/// Whether any of `views` is a picture's preview (its exact pixels not in them).
pub fn holds_previews(views: &[super::ViewMessage]) -> bool {
    views
        .iter()
        .any(|v| matches!(&v.view, View::Image(image) if image.format == PREVIEW_FORMAT))
}

/// Whether the run carries any picture as a preview.
fn holds_recorded_previews(run: &RecordedRun) -> bool {
    run.messages.iter().any(|m| {
        m.schema_name.as_deref() == Some(foxglove::Schema::CompressedImage.name())
            && matches!(
                View::decode(foxglove::Schema::CompressedImage, &m.data),
                Ok(View::Image(image)) if image.format == PREVIEW_FORMAT
            )
    })
}

/// The preview of a `foxglove.CompressedImage` PNG: an 8-bit picture (RGB or grey) as JPEG at
/// [`super::PREVIEW_JPEG_QUALITY`]; a 16-bit one (the height layer, whose values JPEG cannot
/// hold) and anything not PNG as it is.
pub(super) fn preview_image(
    image: &foxglove::proto::CompressedImage,
) -> Result<foxglove::proto::CompressedImage, String> {
    if image.format != "png" {
        return Ok(image.clone());
    }
    let decoded = decoded_image(&image.data, image::ImageFormat::Png)?;
    let mut jpeg = Vec::new();
    let mut encoder =
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, super::PREVIEW_JPEG_QUALITY);
    match decoded {
        image::DynamicImage::ImageRgb8(rgb) => encoder.encode_image(&rgb),
        image::DynamicImage::ImageLuma8(grey) => encoder.encode_image(&grey),
        _ => return Ok(image.clone()),
    }
    .map_err(|e| format!("cannot encode the JPEG: {e}"))?;
    Ok(foxglove::proto::CompressedImage {
        data: jpeg,
        format: PREVIEW_FORMAT.to_owned(),
        ..image.clone()
    })
}

/// The file stem's suffix of render picture `name` beside its run (`face.age20` →
/// `face-20`, `closeup.crow_feet.age60` → `closeup-crow-feet-60`, `contact_sheet` →
/// `contact-sheet`); `None` for a name of no known kind.
pub fn picture_file_stem(name: &str) -> Option<String> {
    let age = |age: &str| age.trim_start_matches("age").to_owned();
    Some(match name.split_once('.') {
        None => name.replace('_', "-"),
        Some(("face", tag)) => format!("face-{}", age(tag)),
        Some(("texture", tag)) => format!("texture-{}", age(tag)),
        Some(("height", tag)) => format!("height-{}", age(tag)),
        Some(("strip", expression)) => format!("strip-{}", expression.replace('_', "-")),
        Some(("closeup", rest)) => {
            let (view, tag) = rest.split_once('.')?;
            format!("closeup-{}-{}", view.replace('_', "-"), age(tag))
        }
        Some(_) => return None,
    })
}

/// Where `run` writes render picture `name` as its exact PNG: `<stem>-<what>.png` beside the
/// run file ([`picture_file_stem`]).
pub fn beside_picture_path(run: &Path, name: &str) -> Option<PathBuf> {
    let stem = run.file_stem()?.to_string_lossy().into_owned();
    let folder = run.parent().unwrap_or(Path::new("."));
    Some(folder.join(format!("{stem}-{}.png", picture_file_stem(name)?)))
}

/// What is wrong with a picture's size against the listed one.
fn check_size(
    decoded: Result<(u32, u32, Vec<u8>), String>,
    width: u32,
    height: u32,
) -> Option<String> {
    match decoded {
        Err(problem) => Some(problem),
        Ok((w, h, _)) => ((w, h) != (width, height))
            .then(|| format!("the preview is {w}×{h}, the output lists {width}×{height}")),
    }
}

/// What is wrong with pixels decoded (or composed) against the listed size and digest.
fn check_pixels(
    decoded: Result<(u32, u32, Vec<u8>), String>,
    width: u32,
    height: u32,
    digest: &Sha256Digest,
) -> Option<String> {
    match decoded {
        Err(problem) => Some(problem),
        Ok((w, h, _)) if (w, h) != (width, height) => Some(format!(
            "the picture is {w}×{h}, the output lists {width}×{height}"
        )),
        Ok((_, _, bytes)) => {
            let actual = Sha256Digest::of(&bytes);
            (actual != *digest).then(|| {
                format!(
                    "its pixels hash to {} but the output lists {}",
                    actual.short(),
                    digest.short()
                )
            })
        }
    }
}

/// The picture a [`View::Layout`] message (`layout`) of `run` describes, composed from the
/// pictures of `run` it names (each found on its topic at its stage time): exact from PNGs,
/// each cut checked against its digest; a preview (the cuts unchecked) from a run that carries
/// previews.
pub fn compose_recorded(run: &RecordedRun, layout: &[u8]) -> Result<RgbImage, String> {
    let layout =
        SheetLayout::from_bytes(layout).map_err(|e| format!("the layout does not decode: {e}"))?;
    let checked = !holds_recorded_previews(run);
    layout.compose_with(checked, |topic, stage_time_ns| {
        let message = run
            .messages_on(topic)
            .find(|m| m.log_time_ns.checked_sub(m.timeline_offset_ns) == Some(stage_time_ns))
            .ok_or_else(|| format!("no message on {topic} at {stage_time_ns} ns"))?;
        let view = View::decode(foxglove::Schema::CompressedImage, &message.data)
            .map_err(|e| format!("the message on {topic} does not decode: {e}"))?;
        rgb_of(&view, topic)
    })
}

/// The RGB8 pixels of an image view (a PNG, or a JPEG preview).
fn rgb_of(view: &View, topic: &str) -> Result<RgbImage, String> {
    let View::Image(image) = view else {
        return Err(format!("the view on {topic} is no image"));
    };
    if image.format == PREVIEW_FORMAT {
        return decoded_preview(&image.data);
    }
    let (w, h, bytes) = decoded_pixels(&image.data, "rgb8")?;
    RgbImage::from_raw(w, h, bytes)
        .ok_or_else(|| format!("{topic}: the pixels do not fill the picture"))
}

/// A picture as [`carried_pictures`] gives it: name, width, height, pixel format (`rgb8`,
/// `grey16le`) and raw pixels.
pub type CarriedPicture = (String, u32, u32, String, Vec<u8>);

/// The pictures of a render stage's output (`canonical`) decoded from the PNGs its `views`
/// carry: per image (name, width, height, format, raw pixels), each checked against the size
/// and pixel digest the output lists.
pub fn carried_pictures(
    canonical: &[u8],
    views: &[super::ViewMessage],
) -> Result<Vec<CarriedPicture>, String> {
    let listed =
        listed_images(canonical).map_err(|e| format!("the output does not decode: {e}"))?;
    let mut out = Vec::with_capacity(listed.len());
    for (name, width, height, format, digest) in listed {
        let topic = format!("/render/{}", name.replace('.', "/"));
        let view = views
            .iter()
            .find(|v| v.topic == topic)
            .ok_or_else(|| format!("{name}: no message on {topic}"))?;
        let (w, h, bytes) = match &view.view {
            View::Layout(layout) => {
                let layout = SheetLayout::from_bytes(layout)
                    .map_err(|e| format!("{name}: the layout does not decode: {e}"))?;
                let sheet = layout
                    .compose(|topic, stage_time_ns| {
                        let view = views
                            .iter()
                            .find(|v| v.topic == topic && v.log_time_ns == stage_time_ns)
                            .ok_or_else(|| format!("no view on {topic} at {stage_time_ns} ns"))?;
                        rgb_of(&view.view, topic)
                    })
                    .map_err(|p| format!("{name}: {p}"))?;
                let (w, h) = sheet.dimensions();
                (w, h, sheet.into_raw())
            }
            View::Image(image) => {
                decoded_pixels(&image.data, &format).map_err(|p| format!("{name}: {p}"))?
            }
            View::Scene(_) => return Err(format!("{name}: the view on {topic} is no image")),
        };
        if (w, h) != (width, height) || Sha256Digest::of(&bytes) != digest {
            return Err(format!(
                "{name}: the PNG's pixels are not those the output lists"
            ));
        }
        out.push((name, width, height, format, bytes));
    }
    Ok(out)
}

/// The (name, width, height, format, pixel digest) list of a render output.
type ListedImage = (String, u32, u32, String, Sha256Digest);

fn listed_images(bytes: &[u8]) -> Result<Vec<ListedImage>, DecodeError> {
    let mut r = CanonicalReader::new(bytes, "skinage.render.v1")?;
    let n = r.count(48)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let len = r.count(1)?;
        let name = r.utf8(len)?;
        let (width, height) = (r.u32()?, r.u32()?);
        let len = r.count(1)?;
        let format = r.utf8(len)?;
        out.push((name, width, height, format, r.digest()?));
    }
    r.finish()?;
    Ok(out)
}

/// A picture in `format` decoded; declared sizes are checked before the pixels are allocated.
fn decoded_image(bytes: &[u8], format: image::ImageFormat) -> Result<image::DynamicImage, String> {
    let mut reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), format);
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(1 << 30);
    reader.limits(limits);
    reader
        .decode()
        .map_err(|e| format!("the {format:?} picture does not decode: {e}"))
}

/// A JPEG preview decoded to RGB8.
fn decoded_preview(jpeg: &[u8]) -> Result<RgbImage, String> {
    Ok(decoded_image(jpeg, image::ImageFormat::Jpeg)?.to_rgb8())
}

/// A PNG decoded to (width, height, raw pixels in the listed format).
fn decoded_pixels(png: &[u8], format: &str) -> Result<(u32, u32, Vec<u8>), String> {
    let decoded = decoded_image(png, image::ImageFormat::Png)?;
    let (w, h) = (decoded.width(), decoded.height());
    let bytes = match format {
        "rgb8" => decoded.to_rgb8().into_raw(),
        "grey16le" => decoded
            .to_luma16()
            .into_raw()
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect(),
        other => return Err(format!("unknown pixel format {other:?}")),
    };
    Ok((w, h, bytes))
}

//! The contact sheet carried by reference. The contact sheet is made only of pictures the run
//! already carries, so a run file carries it as a [`SheetLayout`] (`skinage.sheet_layout.v1`):
//! per cell, the topic and stage time of the PNG it is cut from, the rectangle cut, and the
//! SHA-256 of the cut pixels; [`SheetLayout::compose`] draws the sheet again from them with
//! [`crate::picture::contact_sheet`], pixel for pixel (the render stage's output lists the sheet's
//! own pixel digest, which the composed sheet must match).

use super::{CanonicalReader, CanonicalWriter, DecodeError, Sha256Digest};
use crate::picture::{contact_sheet, SheetRow, SideColumn};
use image::imageops;
use image::RgbImage;

/// Where a contact-sheet cell's pixels are: a rectangle of the PNG carried on `topic` at
/// `stage_time_ns` (on its stage's clock), and the SHA-256 of the rectangle's RGB8 pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct CellSource {
    pub topic: String,
    pub stage_time_ns: u64,
    /// x, y, width, height, pixels.
    pub crop_px: [u32; 4],
    pub pixels_sha256: Sha256Digest,
}

impl CellSource {
    /// The whole of `picture`, carried on `topic` at `stage_time_ns`.
    pub fn whole(topic: impl Into<String>, stage_time_ns: u64, picture: &RgbImage) -> Self {
        CellSource::cut(
            topic,
            stage_time_ns,
            picture,
            [0, 0, picture.width(), picture.height()],
        )
    }

    /// The rectangle `crop_px` of `picture`, carried on `topic` at `stage_time_ns`.
    pub fn cut(
        topic: impl Into<String>,
        stage_time_ns: u64,
        picture: &RgbImage,
        crop_px: [u32; 4],
    ) -> Self {
        let [x, y, w, h] = crop_px;
        let cut = imageops::crop_imm(picture, x, y, w, h).to_image();
        CellSource {
            topic: topic.into(),
            stage_time_ns,
            crop_px,
            pixels_sha256: Sha256Digest::of(cut.as_raw()),
        }
    }
}

/// A contact sheet by reference: its row height, its rows (label; per cell its caption and
/// source) and its side column (caption; per picture its caption and source).
#[derive(Debug, Clone, PartialEq)]
pub struct SheetLayout {
    pub row_height_px: u32,
    pub rows: Vec<(String, Vec<(String, CellSource)>)>,
    pub side: Option<(String, Vec<(String, CellSource)>)>,
}

const LAYOUT_FORMAT: &str = "skinage.sheet_layout.v1";

impl SheetLayout {
    /// The layout's bytes: a length-prefixed format tag, little-endian integers, a u64 count
    /// before every sequence (the side column is a sequence of none or one).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = CanonicalWriter::new(LAYOUT_FORMAT);
        let cells = |w: &mut CanonicalWriter, cells: &[(String, CellSource)]| {
            w.len(cells.len());
            for (caption, source) in cells {
                w.str(caption).str(&source.topic).u64(source.stage_time_ns);
                for v in source.crop_px {
                    w.u32(v);
                }
                w.digest(&source.pixels_sha256);
            }
        };
        w.u32(self.row_height_px).len(self.rows.len());
        for (label, row) in &self.rows {
            w.str(label);
            cells(&mut w, row);
        }
        w.len(usize::from(self.side.is_some()));
        if let Some((caption, pictures)) = &self.side {
            w.str(caption);
            cells(&mut w, pictures);
        }
        w.finish()
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<SheetLayout, DecodeError> {
        let mut r = CanonicalReader::new(bytes, LAYOUT_FORMAT)?;
        fn text(r: &mut CanonicalReader<'_>) -> Result<String, DecodeError> {
            let len = r.count(1)?;
            r.utf8(len)
        }
        fn cells(r: &mut CanonicalReader<'_>) -> Result<Vec<(String, CellSource)>, DecodeError> {
            let n = r.count(8 + 8 + 8 + 16 + 32)?;
            let mut out = Vec::with_capacity(n);
            for _ in 0..n {
                let caption = text(r)?;
                let topic = text(r)?;
                let stage_time_ns = r.u64()?;
                let crop_px = [r.u32()?, r.u32()?, r.u32()?, r.u32()?];
                let pixels_sha256 = r.digest()?;
                out.push((
                    caption,
                    CellSource {
                        topic,
                        stage_time_ns,
                        crop_px,
                        pixels_sha256,
                    },
                ));
            }
            Ok(out)
        }
        let row_height_px = r.u32()?;
        let n = r.count(16)?;
        let mut rows = Vec::with_capacity(n);
        for _ in 0..n {
            let label = text(&mut r)?;
            rows.push((label, cells(&mut r)?));
        }
        let side = match r.count(16)? {
            0 => None,
            _ => Some((text(&mut r)?, cells(&mut r)?)),
        };
        r.finish()?;
        Ok(SheetLayout {
            row_height_px,
            rows,
            side,
        })
    }

    /// The sheet drawn from its cells' pictures: `fetch(topic, stage_time_ns)` gives the
    /// picture carried there; each cut must hash to its recorded digest.
    pub fn compose(
        &self,
        fetch: impl FnMut(&str, u64) -> Result<RgbImage, String>,
    ) -> Result<RgbImage, String> {
        self.compose_with(true, fetch)
    }

    /// [`SheetLayout::compose`], each cut checked against its digest only where `checked`
    /// (a sheet composed from previews is a preview: its cuts are not the exact pixels).
    pub fn compose_with(
        &self,
        checked: bool,
        mut fetch: impl FnMut(&str, u64) -> Result<RgbImage, String>,
    ) -> Result<RgbImage, String> {
        let mut cut = |(caption, source): &(String, CellSource)| {
            let picture = fetch(&source.topic, source.stage_time_ns)?;
            let [x, y, w, h] = source.crop_px;
            let fits = x.checked_add(w).is_some_and(|r| r <= picture.width())
                && y.checked_add(h).is_some_and(|b| b <= picture.height());
            if !fits || w == 0 || h == 0 {
                return Err(format!(
                    "{}: the cut {w}×{h} at ({x}, {y}) does not fit its {}×{} picture",
                    source.topic,
                    picture.width(),
                    picture.height()
                ));
            }
            let pixels = imageops::crop_imm(&picture, x, y, w, h).to_image();
            if checked && Sha256Digest::of(pixels.as_raw()) != source.pixels_sha256 {
                return Err(format!(
                    "{}: the cut's pixels are not those the layout lists",
                    source.topic
                ));
            }
            Ok((caption.clone(), pixels))
        };
        let rows = self
            .rows
            .iter()
            .map(|(label, cells)| {
                Ok(SheetRow {
                    label: label.clone(),
                    pictures: cells.iter().map(&mut cut).collect::<Result<_, String>>()?,
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let side = match &self.side {
            None => None,
            Some((caption, cells)) => Some(SideColumn {
                caption: caption.clone(),
                pictures: cells.iter().map(&mut cut).collect::<Result<_, String>>()?,
            }),
        };
        Ok(contact_sheet(&rows, self.row_height_px, side.as_ref()))
    }
}

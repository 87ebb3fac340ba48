//! Canonical bytes and their SHA-256.
//!
//! Every hashed value is written through [`CanonicalWriter`]: a length-prefixed format tag first,
//! then little-endian integers, `f64` as its IEEE-754 bits (`to_bits`, so −0.0 ≠ +0.0 and no
//! formatting is involved), length prefixes (u64) before every sequence and string. Sequences are
//! written in their defined order (ids ascending); nothing from a hash map, a path or a clock.
//! [`CanonicalReader`] decodes the same layout from untrusted bytes: every declared count is
//! checked against the bytes that remain before anything is allocated.

use nalgebra::{Point2, Point3};
use sha2::{Digest, Sha256};
use std::fmt;

/// A SHA-256 digest.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Sha256Digest(pub [u8; 32]);

impl Sha256Digest {
    pub fn of(bytes: &[u8]) -> Self {
        Sha256Digest(Sha256::digest(bytes).into())
    }

    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    pub fn from_hex(text: &str) -> Option<Self> {
        if text.len() != 64 || !text.is_ascii() {
            return None;
        }
        let mut out = [0u8; 32];
        for (k, byte) in out.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&text[2 * k..2 * k + 2], 16).ok()?;
        }
        Some(Sha256Digest(out))
    }

    /// The first 12 hex digits, for tables meant for people.
    pub fn short(&self) -> String {
        self.to_hex()[..12].to_owned()
    }
}

impl fmt::Display for Sha256Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_hex())
    }
}

impl fmt::Debug for Sha256Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Sha256Digest({})", self.short())
    }
}

/// A value with one canonical byte encoding.
pub trait CanonicalEncode {
    fn canonical_bytes(&self) -> Vec<u8>;

    fn canonical_digest(&self) -> Sha256Digest {
        Sha256Digest::of(&self.canonical_bytes())
    }
}

/// Builds canonical bytes. See the module docs for the layout.
pub struct CanonicalWriter {
    bytes: Vec<u8>,
}

impl CanonicalWriter {
    /// Starts an encoding with its format tag, e.g. `skinage.face_mesh.v1`.
    pub fn new(format: &str) -> Self {
        let mut writer = CanonicalWriter { bytes: Vec::new() };
        writer.str(format);
        writer
    }

    pub fn u8(&mut self, value: u8) -> &mut Self {
        self.bytes.push(value);
        self
    }

    pub fn u32(&mut self, value: u32) -> &mut Self {
        self.bytes.extend_from_slice(&value.to_le_bytes());
        self
    }

    pub fn u64(&mut self, value: u64) -> &mut Self {
        self.bytes.extend_from_slice(&value.to_le_bytes());
        self
    }

    pub fn f64(&mut self, value: f64) -> &mut Self {
        self.bytes.extend_from_slice(&value.to_bits().to_le_bytes());
        self
    }

    pub fn len(&mut self, count: usize) -> &mut Self {
        self.u64(count as u64)
    }

    pub fn str(&mut self, text: &str) -> &mut Self {
        self.bytes_with_len(text.as_bytes())
    }

    pub fn bytes_with_len(&mut self, bytes: &[u8]) -> &mut Self {
        self.len(bytes.len());
        self.bytes.extend_from_slice(bytes);
        self
    }

    pub fn digest(&mut self, digest: &Sha256Digest) -> &mut Self {
        self.bytes.extend_from_slice(&digest.0);
        self
    }

    pub fn point3(&mut self, p: &Point3<f64>) -> &mut Self {
        self.f64(p.x).f64(p.y).f64(p.z)
    }

    pub fn point2(&mut self, p: &Point2<f64>) -> &mut Self {
        self.f64(p.x).f64(p.y)
    }

    pub fn finish(self) -> Vec<u8> {
        self.bytes
    }
}

/// Canonical bytes that do not decode: truncated, a wrong tag, or counts past the end.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("canonical payload ({format}): {problem} at byte {offset}")]
pub struct DecodeError {
    pub format: String,
    pub offset: usize,
    pub problem: String,
}

/// Reads canonical bytes from an untrusted source.
pub struct CanonicalReader<'a> {
    bytes: &'a [u8],
    offset: usize,
    format: String,
}

impl<'a> CanonicalReader<'a> {
    /// Opens `bytes`, requiring the format tag `format`.
    pub fn new(bytes: &'a [u8], format: &str) -> Result<Self, DecodeError> {
        let mut reader = CanonicalReader {
            bytes,
            offset: 0,
            format: format.to_owned(),
        };
        let tag_len = reader.count(1)?;
        let tag = reader.take(tag_len)?;
        if tag != format.as_bytes() {
            return Err(reader.error(format!(
                "format tag `{}` where `{format}` was expected",
                String::from_utf8_lossy(tag)
            )));
        }
        Ok(reader)
    }

    fn error(&self, problem: impl Into<String>) -> DecodeError {
        DecodeError {
            format: self.format.clone(),
            offset: self.offset,
            problem: problem.into(),
        }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.bytes.len() - self.offset < n {
            return Err(self.error(format!(
                "{n} bytes needed, {} left",
                self.bytes.len() - self.offset
            )));
        }
        let out = &self.bytes[self.offset..self.offset + n];
        self.offset += n;
        Ok(out)
    }

    pub fn digest(&mut self) -> Result<Sha256Digest, DecodeError> {
        let mut d = [0u8; 32];
        d.copy_from_slice(self.take(32)?);
        Ok(Sha256Digest(d))
    }

    pub fn u32(&mut self) -> Result<u32, DecodeError> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    pub fn u64(&mut self) -> Result<u64, DecodeError> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    pub fn f64(&mut self) -> Result<f64, DecodeError> {
        Ok(f64::from_bits(self.u64()?))
    }

    /// A sequence length whose elements take at least `min_element_bytes` each; rejected when
    /// the remaining bytes cannot hold it, so a forged count never drives an allocation.
    pub fn count(&mut self, min_element_bytes: usize) -> Result<usize, DecodeError> {
        let declared = self.u64()?;
        let left = (self.bytes.len() - self.offset) as u64;
        if declared.saturating_mul(min_element_bytes.max(1) as u64) > left {
            return Err(self.error(format!(
                "declared count {declared} does not fit in the {left} bytes left"
            )));
        }
        Ok(declared as usize)
    }

    /// `len` bytes of UTF-8 text.
    pub fn utf8(&mut self, len: usize) -> Result<String, DecodeError> {
        let bytes = self.take(len)?;
        String::from_utf8(bytes.to_vec()).map_err(|_| self.error("text is not UTF-8"))
    }

    pub fn point3(&mut self) -> Result<Point3<f64>, DecodeError> {
        Ok(Point3::new(self.f64()?, self.f64()?, self.f64()?))
    }

    pub fn point2(&mut self) -> Result<Point2<f64>, DecodeError> {
        Ok(Point2::new(self.f64()?, self.f64()?))
    }

    /// Requires that every byte was read.
    pub fn finish(self) -> Result<(), DecodeError> {
        if self.offset != self.bytes.len() {
            return Err(self.error(format!("{} trailing bytes", self.bytes.len() - self.offset)));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digest_hex_round_trips_and_matches_a_known_vector() {
        // FIPS 180-2 test vector for "abc".
        let d = Sha256Digest::of(b"abc");
        assert_eq!(
            d.to_hex(),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(Sha256Digest::from_hex(&d.to_hex()), Some(d));
        assert_eq!(Sha256Digest::from_hex("zz"), None);
    }

    #[test]
    fn layout_is_little_endian_with_length_prefixes() {
        let mut w = CanonicalWriter::new("t");
        w.u32(1).f64(-0.0);
        let bytes = w.finish();
        let mut expected = vec![1, 0, 0, 0, 0, 0, 0, 0, b't', 1, 0, 0, 0];
        expected.extend_from_slice(&(-0.0f64).to_bits().to_le_bytes());
        assert_eq!(bytes, expected);
    }

    #[test]
    fn reader_rejects_forged_counts_and_wrong_tags() {
        let mut w = CanonicalWriter::new("t");
        w.u64(u64::MAX);
        let bytes = w.finish();
        let mut r = CanonicalReader::new(&bytes, "t").unwrap();
        assert!(r.count(8).is_err());
        assert!(CanonicalReader::new(&bytes, "other").is_err());
        assert!(CanonicalReader::new(&bytes[..3], "t").is_err());
    }
}

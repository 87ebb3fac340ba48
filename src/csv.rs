//! The little CSV the tool writes (manifests, study tables): RFC 4180 quoting.

/// `text` as one quoted CSV field (inner quotes doubled).
pub fn quoted(text: &str) -> String {
    format!("\"{}\"", text.replace('"', "\"\""))
}

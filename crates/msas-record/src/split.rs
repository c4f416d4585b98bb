//! Splitting a recording into numbered files (`--split-size`, `--split-duration`).
//!
//! A new file begins only between epochs, so every sample is in exactly one file and the
//! files, read one after the other, hold exactly what one unsplit file would.

use std::path::{Path, PathBuf};

/// When to begin a new file; both `None`: never.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Split {
    /// When the current file reaches this size, bytes.
    pub max_bytes: Option<u64>,
    /// When the current file spans this many seconds of recording.
    pub max_seconds: Option<u64>,
}

impl Split {
    /// Whether any limit is set.
    pub fn is_on(self) -> bool {
        self.max_bytes.is_some() || self.max_seconds.is_some()
    }

    /// Whether a file of `bytes` spanning `seconds` should be closed.
    pub fn due(self, bytes: u64, seconds: u64) -> bool {
        self.max_bytes.is_some_and(|m| bytes >= m) || self.max_seconds.is_some_and(|m| seconds >= m)
    }
}

/// Names the parts: `OUT.mcap` itself when not splitting, else `OUT-001.mcap`, `OUT-002.mcap`…
#[derive(Debug, Clone)]
pub struct PartNamer {
    base: PathBuf,
    split: bool,
}

impl PartNamer {
    /// Parts of `output`.
    pub fn new(output: &Path, split: Split) -> Self {
        PartNamer {
            base: output.to_owned(),
            split: split.is_on(),
        }
    }

    /// The path of part `n` (from 1).
    pub fn path(&self, n: u32) -> PathBuf {
        if !self.split {
            return self.base.clone();
        }
        let stem = self
            .base
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let ext = self
            .base
            .extension()
            .map(|e| format!(".{}", e.to_string_lossy()))
            .unwrap_or_default();
        self.base.with_file_name(format!("{stem}-{n:03}{ext}"))
    }
}

/// Parses a size such as `500M`, `2G`, `64k` or `1000000` (bytes; K, M, G are powers of 1024).
pub fn parse_size(text: &str) -> Option<u64> {
    let t = text.trim();
    let (digits, unit) = match t.char_indices().find(|(_, c)| !c.is_ascii_digit()) {
        Some((i, _)) => t.split_at(i),
        None => (t, ""),
    };
    let n: u64 = digits.parse().ok()?;
    let factor = match unit.trim().to_ascii_uppercase().trim_end_matches('B') {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        _ => return None,
    };
    n.checked_mul(factor).filter(|&v| v > 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_numbered_beside_the_output_and_sizes_parse() {
        let split = Split {
            max_bytes: Some(1),
            max_seconds: None,
        };
        let namer = PartNamer::new(Path::new("/data/run.mcap"), split);
        assert_eq!(namer.path(1), Path::new("/data/run-001.mcap"));
        assert_eq!(namer.path(12), Path::new("/data/run-012.mcap"));
        let whole = PartNamer::new(Path::new("run.mcap"), Split::default());
        assert_eq!(whole.path(1), Path::new("run.mcap"));
        assert_eq!(parse_size("500M"), Some(500 << 20));
        assert_eq!(parse_size("2G"), Some(2 << 30));
        assert_eq!(parse_size("64kB"), Some(64 << 10));
        assert_eq!(parse_size("1000"), Some(1000));
        assert_eq!(parse_size("ten"), None);
        assert_eq!(parse_size("0"), None);
        assert!(split.due(1, 0) && !Split::default().due(u64::MAX, u64::MAX));
    }
}

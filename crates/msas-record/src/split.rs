//! The files a recording is written to: each under `OUT.mcap.partial` until finished, and
//! numbered parts when splitting (`--split-size`, `--split-duration`).
//!
//! A new file begins only between epochs, so every sample is in exactly one file and the
//! files, read one after the other, hold exactly what one unsplit file would.

use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use msas_mcap::{partial_path, RecordingWriter, WriterOptions};

use crate::Error;

/// A file whose `flush` also asks the disk to keep what was written (`fdatasync`). The MCAP
/// writer flushes when a chunk is closed on demand (every epoch of a live recording), so a
/// power loss costs at most the last chunk; a conversion flushes only when it finishes.
#[derive(Debug)]
pub struct SyncedFile(pub File);

impl Write for SyncedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()?;
        self.0.sync_data()
    }
}

impl Seek for SyncedFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.0.seek(pos)
    }
}

/// The sink of one file.
pub type PartSink = BufWriter<SyncedFile>;

/// Starts the MCAP writer of a file, under its `.partial` name.
pub fn create_part(
    path: &Path,
    options: WriterOptions,
) -> Result<RecordingWriter<PartSink>, Error> {
    let file = File::create(partial_path(path)).map_err(|source| Error::Output {
        path: path.to_owned(),
        source,
    })?;
    Ok(RecordingWriter::new(
        BufWriter::with_capacity(1 << 20, SyncedFile(file)),
        &format!("msas-record {}", env!("CARGO_PKG_VERSION")),
        options,
    )?)
}

/// Puts a finished file's bytes on the disk (it keeps its `.partial` name).
pub fn sync_part(sink: PartSink, path: &Path) -> Result<(), Error> {
    let out_err = |source| Error::Output {
        path: path.to_owned(),
        source,
    };
    sink.into_inner()
        .map_err(|e| out_err(e.into_error()))?
        .0
        .sync_all()
        .map_err(out_err)
}

/// Gives a finished file its name.
pub fn publish_part(path: &Path) -> Result<(), Error> {
    std::fs::rename(partial_path(path), path).map_err(|source| Error::Output {
        path: path.to_owned(),
        source,
    })
}

/// Room kept in a part for what `finish` adds after the last epoch: the summary section
/// (schemas, channels, statistics, indexes) and the `msas.recording` metadata, bytes.
const SUMMARY_RESERVE_BYTES: u64 = 32 * 1024;

/// And per chunk (its index entry and message-index offsets in the summary), bytes.
const SUMMARY_BYTES_PER_CHUNK: u64 = 512;

/// The parts of one recording, and when the current one is due to end.
///
/// The first part is written under the output's plain name; when a second one begins, the
/// first is renamed `OUT-001.mcap`, so a recording that fits one part keeps its name.
#[derive(Debug)]
pub struct Parts {
    namer: PartNamer,
    split: Split,
    number: u32,
    current: PathBuf,
    started_ns: Option<u64>,
    last_size: u64,
    epochs: u64,
}

impl Parts {
    /// The parts of `output`, the first one current.
    pub fn new(output: &Path, split: Split) -> Self {
        let namer = PartNamer::new(output, split);
        Parts {
            current: output.to_owned(),
            namer,
            split,
            number: 1,
            started_ns: None,
            last_size: 0,
            epochs: 0,
        }
    }

    /// The file being written.
    pub fn current(&self) -> &Path {
        &self.current
    }

    /// Whether the size of the current file is needed to decide ([`Parts::due`]).
    pub fn splits_by_size(&self) -> bool {
        self.split.max_bytes.is_some()
    }

    /// Called after an epoch was written, with the current file's log-time span and, when
    /// splitting by size, its size so far: whether the file must end now, because the next
    /// epoch (taken to be as large as this one) and the summary would no longer fit
    /// `--split-size`, or because it spans `--split-duration`.
    pub fn due(&mut self, span_ns: Option<(u64, u64)>, size_bytes: Option<u64>) -> bool {
        if !self.split.is_on() {
            return false;
        }
        self.epochs += 1;
        if self.started_ns.is_none() {
            self.started_ns = span_ns.map(|s| s.0);
        }
        let seconds = match (self.started_ns, span_ns) {
            (Some(a), Some((_, b))) => (b.saturating_sub(a) + 1_000_000_000) / 1_000_000_000,
            _ => 0,
        };
        let predicted = size_bytes.map_or(0, |size| {
            let epoch = size.saturating_sub(self.last_size);
            self.last_size = size;
            size + epoch + SUMMARY_RESERVE_BYTES + SUMMARY_BYTES_PER_CHUNK * (self.epochs + 1)
        });
        self.split.due(predicted, seconds)
    }

    /// Moves on to the next part: returns the finished one's path and the new one's number.
    /// The first part, written under the plain name, is renamed `OUT-001` here.
    pub fn advance(&mut self) -> Result<(PathBuf, u32), Error> {
        if self.number == 1 {
            let first = self.namer.path(1);
            std::fs::rename(partial_path(&self.current), partial_path(&first)).map_err(
                |source| Error::Output {
                    path: first.clone(),
                    source,
                },
            )?;
            self.current = first;
        }
        self.number += 1;
        self.started_ns = None;
        self.last_size = 0;
        self.epochs = 0;
        let next = self.namer.path(self.number);
        Ok((std::mem::replace(&mut self.current, next), self.number))
    }
}

/// After an epoch: whether the converter's current file is to end (see [`Parts::due`]).
pub fn part_due<S: msas_mcap::MessageSink>(
    parts: &mut Parts,
    converter: &mut crate::convert::Converter<S>,
) -> Result<bool, Error> {
    let size = if parts.splits_by_size() {
        Some(converter.part_size_bytes()?)
    } else {
        None
    };
    Ok(parts.due(converter.part_time_span_ns(), size))
}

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

    /// Whether a file that would reach `bytes` with one more epoch, spanning `seconds`, should
    /// be closed.
    pub fn due(self, bytes: u64, seconds: u64) -> bool {
        self.max_bytes.is_some_and(|m| bytes > m) || self.max_seconds.is_some_and(|m| seconds >= m)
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
        assert!(split.due(2, 0) && !split.due(1, 0) && !Split::default().due(u64::MAX, u64::MAX));
    }
}

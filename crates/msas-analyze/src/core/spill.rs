//! A first-in, first-out queue of a recording's samples (time, sensor, value) for a pass
//! that can only hand them on once it has read the whole recording (the placement needs
//! every GNSS fix first): held in memory up to a bound, the older ones beyond it in an
//! anonymous scratch file (removed by the system when the queue is dropped), so memory does
//! not grow with the recording's length.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// One sample: log time, ns; sensor number; value.
pub type Sample = (u64, u16, f64);

/// Bytes of a sample in the scratch file.
const RECORD_BYTES: usize = 18;

/// Samples kept in memory before the queue writes them out (24 MB of them).
pub const MEMORY_SAMPLES: usize = 1 << 20;

/// See the module's doc.
#[derive(Debug)]
pub struct SpillQueue {
    /// The newest samples, not yet written out.
    memory: Vec<Sample>,
    /// The older ones, in order; with the folder it is made in.
    file: Option<BufWriter<File>>,
    dir: PathBuf,
    spilled: u64,
    bound: usize,
}

impl SpillQueue {
    /// An empty queue whose scratch file, once it needs one, is made in `dir`.
    pub fn new(dir: &Path) -> Self {
        SpillQueue::with_bound(dir, MEMORY_SAMPLES)
    }

    /// The same, holding at most `bound` samples in memory.
    pub fn with_bound(dir: &Path, bound: usize) -> Self {
        SpillQueue {
            memory: Vec::new(),
            file: None,
            dir: dir.to_path_buf(),
            spilled: 0,
            bound: bound.max(1),
        }
    }

    /// Samples in the queue.
    pub fn len(&self) -> u64 {
        self.spilled + self.memory.len() as u64
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Samples that went to the scratch file.
    pub fn spilled(&self) -> u64 {
        self.spilled
    }

    /// Adds a sample at the end.
    pub fn push(&mut self, sample: Sample) -> Result<()> {
        if self.memory.len() >= self.bound {
            self.write_out()?;
        }
        self.memory.push(sample);
        Ok(())
    }

    fn write_out(&mut self) -> Result<()> {
        let dir = &self.dir;
        let file = match &mut self.file {
            Some(f) => f,
            None => {
                let f = tempfile::tempfile_in(dir).map_err(|e| Error::io(dir, e))?;
                self.file.insert(BufWriter::with_capacity(1 << 20, f))
            }
        };
        for (t, sensor, value) in self.memory.drain(..) {
            let mut record = [0u8; RECORD_BYTES];
            record[..8].copy_from_slice(&t.to_le_bytes());
            record[8..10].copy_from_slice(&sensor.to_le_bytes());
            record[10..].copy_from_slice(&value.to_le_bytes());
            file.write_all(&record).map_err(|e| scratch_error(dir, e))?;
            self.spilled += 1;
        }
        Ok(())
    }

    /// Hands every sample to `visit` in the order pushed, and empties the queue.
    pub fn drain(&mut self, visit: &mut dyn FnMut(Sample)) -> Result<()> {
        if let Some(writer) = self.file.take() {
            let dir = &self.dir;
            let mut file = writer
                .into_inner()
                .map_err(|e| scratch_error(dir, e.into_error()))?;
            file.seek(SeekFrom::Start(0))
                .map_err(|e| scratch_error(dir, e))?;
            let mut reader = BufReader::with_capacity(1 << 20, file);
            let mut record = [0u8; RECORD_BYTES];
            for _ in 0..self.spilled {
                reader
                    .read_exact(&mut record)
                    .map_err(|e| scratch_error(dir, e))?;
                let t = u64::from_le_bytes(record[..8].try_into().unwrap_or_default());
                let sensor = u16::from_le_bytes(record[8..10].try_into().unwrap_or_default());
                let value = f64::from_le_bytes(record[10..].try_into().unwrap_or_default());
                visit((t, sensor, value));
            }
            self.spilled = 0;
        }
        for sample in self.memory.drain(..) {
            visit(sample);
        }
        Ok(())
    }
}

fn scratch_error(dir: &Path, e: std::io::Error) -> Error {
    Error::Data(format!("a scratch file in {}: {e}", dir.display()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn samples(n: u64) -> Vec<Sample> {
        (0..n)
            .map(|i| (1_000 + 5 * i, (i % 22) as u16, (i as f64).sqrt() - 7.25))
            .collect()
    }

    #[test]
    fn gives_back_every_sample_in_order_with_its_bits_whether_spilled_or_not() {
        let dir = tempfile::tempdir().unwrap();
        for (n, bound) in [(0, 4), (3, 4), (4, 4), (5, 4), (1_001, 7), (50, 1)] {
            let mut queue = SpillQueue::with_bound(dir.path(), bound);
            let input = samples(n);
            for s in &input {
                queue.push(*s).unwrap();
            }
            assert_eq!(queue.len(), n);
            assert_eq!(
                queue.spilled(),
                n.saturating_sub(1) / bound as u64 * bound as u64
            );
            let mut out = Vec::new();
            queue.drain(&mut |s| out.push(s)).unwrap();
            assert_eq!(out.len(), input.len());
            for (a, b) in out.iter().zip(&input) {
                assert_eq!((a.0, a.1, a.2.to_bits()), (b.0, b.1, b.2.to_bits()));
            }
            assert!(queue.is_empty());
        }
    }

    #[test]
    fn a_scratch_folder_that_does_not_exist_is_an_error_naming_it() {
        let mut queue = SpillQueue::with_bound(Path::new("/nonexistent/scratch"), 2);
        for s in samples(2) {
            queue.push(s).unwrap();
        }
        let e = queue.push((0, 0, 0.0)).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/scratch"), "{e}");
    }
}

//! Splitting the serial byte stream into lines, with resynchronisation at every line end.

use std::io::{self, Read};

/// Longest line accepted, bytes without the line end (CONTRACT §1).
pub use msas_wire::MAX_LINE_BYTES;

/// One line of the capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line<'a> {
    /// A line of at most [`MAX_LINE_BYTES`] bytes, without its line end; never empty.
    Text(&'a [u8]),
    /// A line that ran past [`MAX_LINE_BYTES`]; its bytes were dropped up to the next line end.
    TooLong,
}

/// Reads lines ended by CR, LF or CR LF from any byte source, in bounded memory.
///
/// Empty lines are skipped. A line longer than [`MAX_LINE_BYTES`] is reported as
/// [`Line::TooLong`] and reading resumes after its line end, so one bad line never costs the
/// next one.
#[derive(Debug)]
pub struct LineReader<R> {
    source: R,
    buffer: Vec<u8>,
    start: usize,
    end: usize,
    eof: bool,
    discarding: bool,
    bytes_consumed: u64,
}

const BUFFER_BYTES: usize = 256 * 1024;

impl<R: Read> LineReader<R> {
    /// Wraps a byte source.
    pub fn new(source: R) -> Self {
        LineReader {
            source,
            buffer: vec![0; BUFFER_BYTES],
            start: 0,
            end: 0,
            eof: false,
            discarding: false,
            bytes_consumed: 0,
        }
    }

    /// Bytes of the source consumed so far (for progress).
    pub fn bytes_consumed(&self) -> u64 {
        self.bytes_consumed
    }

    /// The next line, or `None` at the end of the source.
    ///
    /// Bytes after the last line end form a last line (a capture cut mid-line keeps its
    /// complete lines and offers the fragment, which the parser then judges).
    pub fn next_line(&mut self) -> io::Result<Option<Line<'_>>> {
        loop {
            let window = &self.buffer[self.start..self.end];
            if let Some(pos) = memchr::memchr2(b'\r', b'\n', window) {
                let line_start = self.start;
                self.start += pos + 1;
                self.bytes_consumed += pos as u64 + 1;
                if self.discarding {
                    self.discarding = false;
                    return Ok(Some(Line::TooLong));
                }
                if pos == 0 {
                    continue;
                }
                if pos > MAX_LINE_BYTES {
                    return Ok(Some(Line::TooLong));
                }
                return Ok(Some(Line::Text(&self.buffer[line_start..line_start + pos])));
            }
            // No line end in what is buffered.
            let pending = self.end - self.start;
            if pending > MAX_LINE_BYTES {
                // Drop the over-long line's bytes now; report it at its line end.
                self.bytes_consumed += pending as u64;
                self.start = self.end;
                self.discarding = true;
                continue;
            }
            if self.eof {
                if pending == 0 {
                    if self.discarding {
                        self.discarding = false;
                        return Ok(Some(Line::TooLong));
                    }
                    return Ok(None);
                }
                let line_start = self.start;
                self.start = self.end;
                self.bytes_consumed += pending as u64;
                if self.discarding {
                    self.discarding = false;
                    return Ok(Some(Line::TooLong));
                }
                return Ok(Some(Line::Text(
                    &self.buffer[line_start..line_start + pending],
                )));
            }
            self.fill()?;
        }
    }

    fn fill(&mut self) -> io::Result<()> {
        // Move the unfinished line to the front, then read after it.
        self.buffer.copy_within(self.start..self.end, 0);
        self.end -= self.start;
        self.start = 0;
        loop {
            match self.source.read(&mut self.buffer[self.end..]) {
                Ok(0) => {
                    self.eof = true;
                    return Ok(());
                }
                Ok(n) => {
                    self.end += n;
                    return Ok(());
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(input: &[u8]) -> Vec<Result<String, ()>> {
        let mut reader = LineReader::new(input);
        let mut out = Vec::new();
        while let Some(line) = reader.next_line().unwrap() {
            out.push(match line {
                Line::Text(t) => Ok(String::from_utf8_lossy(t).into_owned()),
                Line::TooLong => Err(()),
            });
        }
        assert_eq!(reader.bytes_consumed(), input.len() as u64);
        out
    }

    #[test]
    fn every_line_end_style_splits_and_empty_lines_vanish() {
        assert_eq!(
            lines(b"a\rb\nc\r\nd\r\n\r\n\ne"),
            vec![
                Ok("a".into()),
                Ok("b".into()),
                Ok("c".into()),
                Ok("d".into()),
                Ok("e".into())
            ]
        );
    }

    #[test]
    fn an_over_long_line_is_reported_once_and_the_next_line_survives() {
        let mut input = vec![b'x'; 1000];
        input.extend_from_slice(b"\rt12380011223344556677\r");
        assert_eq!(
            lines(&input),
            vec![Err(()), Ok("t12380011223344556677".into())]
        );
        let exactly = [b'y'; MAX_LINE_BYTES];
        assert_eq!(
            lines(&[&exactly[..], b"\n"].concat()),
            vec![Ok("y".repeat(128))]
        );
        assert_eq!(lines(&[&exactly[..], b"y\n"].concat()), vec![Err(())]);
    }

    #[test]
    fn lines_straddling_buffer_refills_are_whole() {
        let line = b"t0618001122334455667788\r";
        let input: Vec<u8> = line
            .iter()
            .copied()
            .cycle()
            .take(line.len() * 50_000)
            .collect();
        let out = lines(&input);
        assert_eq!(out.len(), 50_000);
        assert!(out
            .iter()
            .all(|l| l.as_deref() == Ok("t0618001122334455667788")));
    }
}

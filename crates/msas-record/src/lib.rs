//! Converts the MSAS controller's raw serial capture into one MCAP recording.
//!
//! The capture is the byte stream the array controller sends over USB (CONTRACT §1): SLCAN
//! lines for every CAN frame and NMEA sentences from the GNSS receiver. [`convert_file`] reads
//! it twice, streaming: a first pass finds the first NMEA time to anchor the epoch line to UTC,
//! the second decodes every frame (CONTRACT §2), stamps every sample on the 5 ms grid of its
//! epoch (CONTRACT §3) and writes the topics of CONTRACT §5 through [`msas_mcap`]. A bad line
//! is counted by reason and skipped; it never costs a good one.
//!
//! ```
//! use msas_record::{convert_file, ConvertFileOptions};
//! use msas_wire::{encode, nmea};
//! use msas_mcap::{messages::MagneticField, Recording};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let dir = tempfile::tempdir()?;
//! let capture = dir.path().join("capture.txt");
//! let mut text = String::new();
//! // Two samples of element 1's PNI, then the 2019-08-05 12:00:00 RMC of that epoch.
//! for counter in 0..2u16 {
//!     let [a, b] = encode::pni_payloads(counter, [760, -57, -1900]);
//!     text += &format!("{}\r{}\r", encode::frame_line(0x061, &a), encode::frame_line(0x081, &b));
//! }
//! text += &nmea::with_checksum("GPRMC,120000.00,A,4807.03800,N,01131.00000,E,0.0,,050819,,,A");
//! text += "\r\n";
//! std::fs::write(&capture, text)?;
//!
//! let output = dir.path().join("out.mcap");
//! let report = convert_file(&capture, &output, &ConvertFileOptions::default(), &mut |_| {})?;
//! assert_eq!(report.topic_counts["/msas/e01/pni"], 2);
//!
//! let recording = Recording::open(&output)?;
//! let samples: Vec<_> = recording.messages::<MagneticField>(&["/msas/e01/pni"])?.collect::<Result<_, _>>()?;
//! assert_eq!(samples[1].log_time_ns, 1_565_006_400_005_000_000); // 12:00:00.005 UTC
//! assert_eq!(samples[1].message.x, 760.0 / 38.0);
//! # Ok(()) }
//! ```
#![deny(missing_docs)]

pub mod classify;
#[cfg(feature = "app")]
pub mod cli;
pub mod command;
pub mod convert;
pub mod gnss;
pub mod info;
pub mod line;
#[cfg(feature = "app")]
pub mod live;
pub mod loss;
pub mod onboard;
pub mod report;
pub mod split;
pub mod time;

use std::cell::RefCell;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use msas_mcap::{ArrayConfig, WriterOptions};

use crate::classify::{classify, Classified};
use crate::convert::{ConvertOptions, Converter};
use crate::line::LineReader;
pub use crate::report::Report;
use crate::split::{create_part, part_due, publish_part, sync_part, Parts};
use crate::time::EpochTracker;
use msas_mcap::partial_path;

/// Everything that stops a conversion.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The capture cannot be opened.
    #[error("cannot open capture {path}")]
    OpenInput {
        /// The capture.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// Reading the capture failed part-way; the output holds everything read before.
    #[error("reading {path} failed after {bytes} bytes (the recording holds everything before)")]
    ReadInput {
        /// The capture.
        path: PathBuf,
        /// Bytes read before the failure.
        bytes: u64,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// The output cannot be created or written.
    #[error("cannot write {path}")]
    Output {
        /// The output.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// The output path cannot name a recording (a directory, or in a folder that is missing).
    #[error("output {path}: {reason}")]
    OutputPath {
        /// The output.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The capture has no CAN frame and no NMEA sentence.
    #[error("{path} holds no MSAS traffic: no SLCAN frame and no NMEA sentence in {lines} lines")]
    NoTraffic {
        /// The capture.
        path: PathBuf,
        /// Lines it had.
        lines: u64,
    },
    /// Writing the MCAP file failed.
    #[error(transparent)]
    Mcap(#[from] msas_mcap::Error),
    /// The serial port cannot be opened or used.
    #[error("serial port {port}: {reason}")]
    Port {
        /// The port.
        port: String,
        /// What went wrong.
        reason: String,
    },
    /// The live view cannot be served (the address is taken, say).
    #[error("{0}")]
    LiveView(String),
    /// The on-board tracker cannot start (its map or calibration is bad).
    #[error("--map: {0}")]
    OnBoard(String),
}

/// Checks, before any work, that `output` can name a file to be written: not a directory
/// (nor a path ending in `/`), and in a folder that exists.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// assert!(msas_record::check_output_path(&dir.path().join("out.mcap")).is_ok());
/// let err = msas_record::check_output_path(dir.path()).unwrap_err();
/// assert!(err.to_string().contains("is a directory"));
/// ```
pub fn check_output_path(output: &Path) -> Result<(), Error> {
    let bad = |reason: String| {
        Err(Error::OutputPath {
            path: output.to_owned(),
            reason,
        })
    };
    let text = output.as_os_str().to_string_lossy();
    if output.is_dir() || text.ends_with('/') || text.ends_with(std::path::MAIN_SEPARATOR) {
        return bad("is a directory; give a file name such as DIR/recording.mcap".to_owned());
    }
    match output.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(folder) if !folder.is_dir() => {
            bad(format!("folder {} does not exist", folder.display()))
        }
        _ => Ok(()),
    }
}

/// Checks, before any work, that recording into `output` (split or not) replaces nothing
/// unless `existing` says so: neither the file, nor its first numbered part, nor one of them
/// left unfinished (`.partial`, a recording that `recover` can still save) may exist.
///
/// ```
/// use msas_output::Existing;
/// let dir = tempfile::tempdir().unwrap();
/// let out = dir.path().join("drive.mcap");
/// std::fs::write(&out, "an earlier recording").unwrap();
/// let err = msas_record::check_outputs_free(&out, Default::default(), Existing::Refuse);
/// assert!(err.unwrap_err().to_string().contains("already exists"));
/// assert!(msas_record::check_outputs_free(&out, Default::default(), Existing::Replace).is_ok());
/// ```
pub fn check_outputs_free(
    output: &Path,
    split: split::Split,
    existing: msas_output::Existing,
) -> Result<(), Error> {
    if existing == msas_output::Existing::Replace {
        return Ok(());
    }
    let mut paths = vec![output.to_owned()];
    if split.is_on() {
        paths.push(split::PartNamer::new(output, split).path(1));
    }
    for path in paths {
        if path.exists() {
            return Err(Error::OutputPath {
                path,
                reason: "already exists: give another -o, or --force to replace it".to_owned(),
            });
        }
        let partial = msas_mcap::partial_path(&path);
        if partial.exists() {
            return Err(Error::OutputPath {
                path: partial,
                reason: "is a recording left unfinished: save it with `msas-record recover`, \
                         move it away, or give --force to replace it"
                    .to_owned(),
            });
        }
    }
    Ok(())
}

/// Options of [`convert_file`].
#[derive(Debug, Clone, Default)]
pub struct ConvertFileOptions {
    /// The array configuration; the default array when `None`.
    pub array: Option<ArrayConfig>,
    /// MCAP writer tuning.
    pub writer: WriterOptions,
    /// Roll over to numbered files.
    pub split: split::Split,
    /// What to do when the output exists already (by default: refuse).
    pub existing: msas_output::Existing,
    /// Track the train on a map while converting (`--map`).
    pub onboard: Option<onboard::OnBoardOptions>,
}

/// What [`convert_file_parts`] wrote.
#[derive(Debug, Clone)]
pub struct Converted {
    /// Counts over all files.
    pub report: Report,
    /// The files, in order (one unless splitting).
    pub files: Vec<PathBuf>,
    /// What the tracker did, with `--map`.
    pub onboard: Option<onboard::OnBoardReport>,
}

/// Which pass a [`Progress`] report belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Looking for the first NMEA time.
    Scan,
    /// Converting.
    Convert,
}

/// Progress of [`convert_file`], reported every few hundred kilobytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// The pass.
    pub phase: Phase,
    /// Bytes of the capture read in this pass.
    pub bytes: u64,
    /// Size of the capture.
    pub total_bytes: u64,
    /// Sensor frames decoded so far in this pass.
    pub frames: u64,
}

const PROGRESS_EVERY_BYTES: u64 = 512 * 1024;

fn open(path: &Path) -> Result<(File, u64), Error> {
    let file = File::open(path).map_err(|source| Error::OpenInput {
        path: path.to_owned(),
        source,
    })?;
    let meta = file.metadata().map_err(|source| Error::OpenInput {
        path: path.to_owned(),
        source,
    })?;
    if meta.is_dir() {
        return Err(Error::OpenInput {
            path: path.to_owned(),
            source: std::io::Error::other("is a directory"),
        });
    }
    Ok((file, meta.len()))
}

/// First pass: the UTC second of the start of the first epoch, from the first NMEA sentence
/// with a date and a time; `None` when the capture has none.
pub fn find_time_offset(
    source: impl Read,
    sync_hz: u32,
    progress: &mut dyn FnMut(u64, u64),
) -> std::io::Result<Option<i64>> {
    find_time_offset_until(source, sync_hz, progress, &mut || false)
}

/// [`find_time_offset`] that stops looking (`None`) as soon as `give_up` says so, which it
/// is asked before every line (a live recording waits only so long for GNSS).
pub fn find_time_offset_until(
    source: impl Read,
    sync_hz: u32,
    progress: &mut dyn FnMut(u64, u64),
    give_up: &mut dyn FnMut() -> bool,
) -> std::io::Result<Option<i64>> {
    let mut reader = LineReader::new(source);
    let mut tracker = EpochTracker::new(sync_hz, None);
    let mut next_report = PROGRESS_EVERY_BYTES;
    let mut frames = 0;
    while !give_up() {
        let Some(line) = reader.next_line()? else {
            break;
        };
        match classify(line) {
            Classified::Sensor(frame, _) => {
                frames += 1;
                tracker.on_counter(frame.counter);
            }
            Classified::Nmea(_, info) => {
                if let Some(utc) = tracker.utc_of(info.date_days, info.time_of_day_ns) {
                    tracker.anchor(utc);
                    return Ok(tracker.offset_s());
                }
            }
            Classified::Raw(..) | Classified::Rejected(_) => {}
        }
        if reader.bytes_consumed() >= next_report {
            next_report += PROGRESS_EVERY_BYTES;
            progress(reader.bytes_consumed(), frames);
        }
    }
    Ok(None)
}

/// Converts a capture file into an MCAP recording at `output`.
///
/// The file is written under a temporary name beside `output` and renamed when complete, so
/// a failed conversion never leaves a half file under the output's name, and an existing
/// output is replaced only by a finished one. When reading fails part-way, what was read is
/// still finished and kept, and the error says so.
pub fn convert_file(
    input: &Path,
    output: &Path,
    options: &ConvertFileOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Report, Error> {
    convert_file_parts(input, output, options, progress).map(|c| c.report)
}

/// [`convert_file`], splitting the recording into numbered files when `options.split` says
/// so (`OUT-001.mcap`, `OUT-002.mcap`, …, each begun between two epochs).
pub fn convert_file_parts(
    input: &Path,
    output: &Path,
    options: &ConvertFileOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Converted, Error> {
    let array = options.array.clone().unwrap_or_default();
    let (scan_file, total_bytes) = open(input)?;
    check_output_path(output)?;
    check_outputs_free(output, options.split, options.existing)?;
    let offset = find_time_offset(scan_file, array.sync_hz, &mut |bytes, frames| {
        progress(Progress {
            phase: Phase::Scan,
            bytes,
            total_bytes,
            frames,
        })
    })
    .map_err(|source| Error::ReadInput {
        path: input.to_owned(),
        bytes: 0,
        source,
    })?;
    let (file, _) = open(input)?;

    let onboard = match &options.onboard {
        Some(o) => Some(Rc::new(RefCell::new(onboard::OnBoard::start(
            o, &array, true,
        )?))),
        None => None,
    };
    let part = |path: &Path| -> Result<_, Error> {
        Ok(onboard::TrackingSink::new(
            create_part(path, options.writer)?,
            onboard.clone(),
        ))
    };
    let mut parts = Parts::new(output, options.split);
    let mut finished: Vec<PathBuf> = Vec::new();
    let result = (|| {
        let mut converter = Converter::new(
            part(parts.current())?,
            ConvertOptions {
                array,
                source: input.display().to_string(),
                time_offset_s: offset,
            },
        )?;
        let mut reader = LineReader::new(file);
        let mut next_report = PROGRESS_EVERY_BYTES;
        let mut read_error = None;
        loop {
            let epochs = converter.epochs_flushed();
            match reader.next_line() {
                Ok(Some(line)) => converter.push(classify(line))?,
                Ok(None) => break,
                Err(source) => {
                    read_error = Some(source);
                    break;
                }
            }
            if converter.epochs_flushed() != epochs && part_due(&mut parts, &mut converter)? {
                let (done, number) = parts.advance()?;
                let (sink, _) = converter.rollover(part(parts.current())?, number)?;
                sync_part(sink, &done)?;
                finished.push(done);
            }
            if reader.bytes_consumed() >= next_report {
                next_report += PROGRESS_EVERY_BYTES;
                progress(Progress {
                    phase: Phase::Convert,
                    bytes: reader.bytes_consumed(),
                    total_bytes,
                    frames: converter.counters().frames_decoded,
                });
            }
        }
        let bytes = reader.bytes_consumed();
        if let Some(o) = &onboard {
            o.borrow_mut().closing();
        }
        let (sink, report) = converter.finish()?;
        sync_part(sink, parts.current())?;
        finished.push(parts.current().to_owned());
        Ok((report, read_error.map(|e| (bytes, e))))
    })();
    let path = parts.current().to_owned();
    let discard = |files: &[PathBuf], current: &Path| {
        for f in files.iter().map(PathBuf::as_path).chain([current]) {
            let _ = std::fs::remove_file(partial_path(f));
        }
    };
    match result {
        Ok((report, read_error)) => {
            if !report.has_msas_traffic() && read_error.is_none() {
                discard(&finished, &path);
                return Err(Error::NoTraffic {
                    path: input.to_owned(),
                    lines: report.counters.lines,
                });
            }
            for f in &finished {
                publish_part(f)?;
            }
            match read_error {
                Some((bytes, source)) => Err(Error::ReadInput {
                    path: input.to_owned(),
                    bytes,
                    source,
                }),
                None => Ok(Converted {
                    report,
                    files: finished,
                    onboard: onboard.as_ref().map(|o| o.borrow().report()),
                }),
            }
        }
        Err(e) => {
            discard(&finished, &path);
            Err(e)
        }
    }
}

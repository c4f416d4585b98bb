//! Live recording from the array controller's serial port.
//!
//! Three threads: the **reader** drains the port into a bounded queue and does nothing else,
//! so a slow disk never stalls the port (when the queue is full it drops the bytes, counts
//! them and says so); the **converter** (the caller's thread) appends every byte to the raw
//! capture beside the recording, parses and converts exactly as a file conversion does, and
//! closes an MCAP chunk after every epoch, so that a killed recorder loses at most the last
//! second; a **status** callback is fed twice a second with rates, counts and warnings.
//!
//! The epoch line is anchored to UTC by the first dated NMEA sentence, as in a file
//! conversion: until it arrives (at most `gnss_wait`), the bytes are held and then converted
//! from the start, so the recording equals the offline conversion of the raw capture. When no
//! GNSS time arrives in time, the recording is on a relative time base.

use std::cell::RefCell;
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use msas_mcap::{ArrayConfig, WriterOptions};

use crate::classify::{classify, Classified};
use crate::command::nothing_yet;
use crate::convert::{ConvertOptions, Converter};
use crate::line::LineReader;
use crate::onboard::{OnBoard, TrackingSink};
use crate::report::Report;
use crate::split::{create_part, part_due, publish_part, sync_part, Parts, Split};
use crate::Error;
use msas_live::{LiveView, TeeSink};
use msas_mcap::partial_path;

/// Chunks of serial bytes the queue holds (each read is at most [`READ_BYTES`]).
const QUEUE_CHUNKS: usize = 4096;
/// Largest single read from the port.
const READ_BYTES: usize = 16 * 1024;
/// An element that sent frames before is silent after this long without one.
const SILENT_AFTER: Duration = Duration::from_secs(1);
/// GNSS is lost after this long without a sentence that states a position.
const GNSS_LOST_AFTER: Duration = Duration::from_secs(3);
/// Bits on the CAN bus of one standard data frame with 8 data bytes, with typical stuffing.
const BITS_PER_FRAME: f64 = 125.0;
/// The bus load above which the recorder warns.
const BUS_LOAD_WARNING: f64 = 0.9;

/// Options of a live recording.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// The array configuration.
    pub array: ArrayConfig,
    /// The MCAP file (or the base name of the parts when splitting).
    pub output: PathBuf,
    /// Where the raw bytes are kept as they arrive (a capture `msas-record` converts).
    pub raw_capture: Option<PathBuf>,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// How long to wait for the first GNSS time before recording on a relative time base.
    pub gnss_wait: Duration,
    /// Stop (finishing the file) when the disk has less than this free, bytes.
    pub min_free_bytes: u64,
    /// Roll over to numbered files.
    pub split: Split,
    /// CAN bit rate, for the bus load, bit/s.
    pub can_bitrate: f64,
    /// The port's name, for the recording's metadata.
    pub source: String,
    /// MCAP writer tuning.
    pub writer: WriterOptions,
    /// Serve the recording live to Foxglove on this host and port (CONTRACT §9).
    pub foxglove: Option<(String, u16)>,
    /// What to do when the output or the raw capture exists already.
    pub existing: msas_output::Existing,
    /// Track the train on a map while recording (`--map`, CONTRACT §11).
    pub onboard: Option<crate::onboard::OnBoardOptions>,
}

/// Why a live recording ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ending {
    /// Ctrl-C, SIGTERM or the end of `--duration-s`.
    Stopped,
    /// The port failed or vanished (USB unplugged).
    DeviceLost(String),
    /// The disk had less free space than the limit.
    DiskFull(u64),
}

/// What a live recording did.
#[derive(Debug)]
pub struct LiveReport {
    /// The conversion's report (counts over the whole recording).
    pub report: Report,
    /// Why it ended.
    pub ending: Ending,
    /// Bytes the reader had to drop because the converter fell behind.
    pub bytes_dropped: u64,
    /// Bytes received from the port.
    pub bytes_received: u64,
    /// The MCAP files written, in order.
    pub files: Vec<PathBuf>,
    /// The raw capture, if kept.
    pub raw_capture: Option<PathBuf>,
    /// What went wrong without costing the file anything (a topic the live view could not
    /// offer, a scan for the GNSS time cut short), one line each.
    pub warnings: Vec<String>,
    /// What the on-board tracker did, with `--map`.
    pub onboard: Option<crate::onboard::OnBoardReport>,
}

impl LiveReport {
    /// Whether data was lost on the way from the port to the file (not counting what the
    /// controller never sent): the device vanished, the disk filled or bytes were dropped.
    pub fn lost_data(&self) -> bool {
        self.bytes_dropped > 0 || self.ending != Ending::Stopped
    }
}

/// A snapshot for the status line.
#[derive(Debug, Clone, Default)]
pub struct Status {
    /// Time since the start.
    pub elapsed: Duration,
    /// Frames per second per element over the last interval.
    pub frames_per_s: BTreeMap<u8, f64>,
    /// All CAN frames per second.
    pub bus_frames_per_s: f64,
    /// Estimated bus load, 0 to 1.
    pub bus_load: f64,
    /// Counter gaps (dropped frames) so far.
    pub counter_gaps: u64,
    /// Incomplete samples so far.
    pub incomplete_samples: u64,
    /// Samples lost so far, all sensors (a frame lost or a counter skipped).
    pub samples_lost: u64,
    /// Lines rejected so far.
    pub lines_rejected: u64,
    /// Whether the last GNSS sentences state a fix.
    pub gnss_fix: bool,
    /// Satellites of the last GGA.
    pub satellites: Option<u32>,
    /// Bytes in the output files so far.
    pub file_bytes: u64,
    /// Bytes dropped by the reader.
    pub bytes_dropped: u64,
    /// Waiting for the first GNSS time.
    pub waiting_for_gnss: bool,
    /// The live view: its address, viewers connected, messages viewers did not get.
    pub live_view: Option<(String, usize, u64)>,
    /// New warnings since the last snapshot.
    pub warnings: Vec<String>,
}

/// Counters the converter thread keeps for the status line.
#[derive(Debug, Default)]
struct Tally {
    frames_by_element: BTreeMap<u8, u64>,
    all_frames: u64,
    last_fix: Option<Instant>,
    satellites: Option<u32>,
    any_gnss: bool,
}

impl Tally {
    fn note(&mut self, line: &Classified<'_>) {
        match line {
            Classified::Sensor(frame, _) => {
                *self.frames_by_element.entry(frame.element).or_insert(0) += 1;
                self.all_frames += 1;
            }
            Classified::Raw(..) => self.all_frames += 1,
            Classified::Nmea(_, info) => {
                self.any_gnss = true;
                if info.fix.is_some() {
                    self.last_fix = Some(Instant::now());
                }
                if info.satellites.is_some() {
                    self.satellites = info.satellites;
                }
            }
            Classified::Rejected(_) => {}
        }
    }
}

/// Builds the status snapshots and their warnings from successive tallies.
#[derive(Debug)]
struct Watch {
    started: Instant,
    last: Instant,
    last_frames: BTreeMap<u8, u64>,
    last_all: u64,
    last_seen: BTreeMap<u8, Instant>,
    silent: BTreeMap<u8, bool>,
    gnss_lost: bool,
    bus_warned: bool,
    dropped_warned: u64,
    can_bitrate: f64,
}

impl Watch {
    /// A warning when the reader dropped more bytes since the last one.
    fn dropped(&mut self, total: u64) -> Option<String> {
        if total <= self.dropped_warned {
            return None;
        }
        self.dropped_warned = total;
        Some(format!(
            "the recorder fell behind the port: {total} bytes dropped so far"
        ))
    }

    fn new(can_bitrate: f64) -> Self {
        let now = Instant::now();
        Watch {
            started: now,
            last: now,
            last_frames: BTreeMap::new(),
            last_all: 0,
            last_seen: BTreeMap::new(),
            silent: BTreeMap::new(),
            gnss_lost: false,
            bus_warned: false,
            dropped_warned: 0,
            can_bitrate,
        }
    }

    fn snapshot(
        &mut self,
        tally: &Tally,
        counters: Option<&crate::report::Counters>,
        now: Instant,
    ) -> Status {
        let dt = now.duration_since(self.last).as_secs_f64().max(1e-3);
        let mut status = Status {
            elapsed: now.duration_since(self.started),
            satellites: tally.satellites,
            ..Status::default()
        };
        for (&element, &count) in &tally.frames_by_element {
            let before = self.last_frames.get(&element).copied().unwrap_or(0);
            status
                .frames_per_s
                .insert(element, (count - before) as f64 / dt);
            if count > before {
                self.last_seen.insert(element, now);
                if self.silent.insert(element, false) == Some(true) {
                    status
                        .warnings
                        .push(format!("element {element} sends again"));
                }
            } else if let Some(&seen) = self.last_seen.get(&element) {
                if now.duration_since(seen) >= SILENT_AFTER
                    && self.silent.insert(element, true) != Some(true)
                {
                    status.warnings.push(format!(
                        "element {element} fell silent (no frame for {:.1} s)",
                        now.duration_since(seen).as_secs_f64()
                    ));
                }
            }
        }
        status.bus_frames_per_s = (tally.all_frames - self.last_all) as f64 / dt;
        status.bus_load = status.bus_frames_per_s * BITS_PER_FRAME / self.can_bitrate;
        if status.bus_load > BUS_LOAD_WARNING && !self.bus_warned {
            self.bus_warned = true;
            status.warnings.push(format!(
                "CAN bus load {:.0} % of {:.0} kbit/s: frames may be lost on the bus",
                100.0 * status.bus_load,
                self.can_bitrate / 1000.0
            ));
        } else if status.bus_load < 0.8 * BUS_LOAD_WARNING {
            self.bus_warned = false;
        }
        status.gnss_fix = tally
            .last_fix
            .is_some_and(|t| now.duration_since(t) < GNSS_LOST_AFTER);
        let started_long_ago = now.duration_since(self.started) > GNSS_LOST_AFTER;
        if !status.gnss_fix && started_long_ago && !self.gnss_lost {
            self.gnss_lost = true;
            status.warnings.push(if tally.any_gnss {
                "GNSS fix lost".to_owned()
            } else {
                "no GNSS sentence with a fix yet".to_owned()
            });
        } else if status.gnss_fix && self.gnss_lost {
            self.gnss_lost = false;
            status.warnings.push("GNSS fix regained".to_owned());
        }
        if let Some(c) = counters {
            status.counter_gaps = c.counter_gaps;
            status.incomplete_samples = c.incomplete_samples;
            status.samples_lost = c.samples_lost.values().sum();
            status.lines_rejected = c.lines_rejected();
        }
        self.last = now;
        self.last_frames = tally.frames_by_element.clone();
        self.last_all = tally.all_frames;
        status
    }
}

/// The serial bytes as the converter sees them: a `Read` over the queue that also keeps the
/// raw capture, remembers when each chunk arrived, and can replay what it has handed out.
struct QueueSource<'a> {
    queue: Receiver<Arrival>,
    current: Vec<u8>,
    position: usize,
    /// (absolute end offset, host receive ns) of the chunks not yet consumed.
    arrivals: Rc<RefCell<VecDeque<(u64, u64)>>>,
    offset: u64,
    raw: Option<BufWriter<File>>,
    raw_path: Option<PathBuf>,
    raw_error: Option<std::io::Error>,
    raw_synced: Instant,
    /// While scanning for the first GNSS time: everything handed out.
    replay: Option<Vec<u8>>,
    /// Called while waiting for bytes, about every 100 ms.
    idle: Rc<RefCell<dyn FnMut() + 'a>>,
}

impl Read for QueueSource<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        while self.position == self.current.len() {
            match self.queue.recv_timeout(Duration::from_millis(100)) {
                Ok((received_ns, bytes)) => {
                    if let (Some(raw), None) = (&mut self.raw, &self.raw_error) {
                        let mut kept = raw.write_all(&bytes);
                        // On the disk at least every second, like the recording.
                        if kept.is_ok() && self.raw_synced.elapsed() >= Duration::from_secs(1) {
                            self.raw_synced = Instant::now();
                            kept = raw.flush().and_then(|()| raw.get_ref().sync_data());
                        }
                        if let Err(e) = kept {
                            self.raw_error = Some(e);
                        }
                    }
                    self.offset += bytes.len() as u64;
                    self.arrivals
                        .borrow_mut()
                        .push_back((self.offset, received_ns));
                    self.current = bytes;
                    self.position = 0;
                }
                Err(RecvTimeoutError::Timeout) => (self.idle.borrow_mut())(),
                Err(RecvTimeoutError::Disconnected) => return Ok(0),
            }
            (self.idle.borrow_mut())();
        }
        let n = buf.len().min(self.current.len() - self.position);
        buf[..n].copy_from_slice(&self.current[self.position..self.position + n]);
        if let Some(replay) = &mut self.replay {
            replay.extend_from_slice(&buf[..n]);
        }
        self.position += n;
        Ok(n)
    }
}

fn host_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Serial bytes with the host time they were read at, ns.
type Arrival = (u64, Vec<u8>);

/// What the reader thread reports when it ends.
#[derive(Debug, Default)]
struct ReaderEnd {
    device_lost: Option<String>,
}

/// Starts the reader thread on `port`: bytes go into the queue until `stop` is set or the
/// port fails.
fn spawn_reader(
    mut port: Box<dyn Read + Send>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    received: Arc<AtomicU64>,
) -> std::io::Result<(Receiver<Arrival>, std::thread::JoinHandle<ReaderEnd>)> {
    let (sender, receiver) = sync_channel::<Arrival>(QUEUE_CHUNKS);
    let handle = std::thread::Builder::new()
        .name("serial-reader".to_owned())
        .spawn(move || {
            let mut buf = vec![0u8; READ_BYTES];
            let mut end = ReaderEnd::default();
            while !stop.load(Ordering::Relaxed) {
                match port.read(&mut buf) {
                    Ok(0) => {
                        end.device_lost = Some("the port closed (end of file)".to_owned());
                        break;
                    }
                    Ok(n) => {
                        received.fetch_add(n as u64, Ordering::Relaxed);
                        match sender.try_send((host_now_ns(), buf[..n].to_vec())) {
                            Ok(()) => {}
                            Err(TrySendError::Full(_)) => {
                                dropped.fetch_add(n as u64, Ordering::Relaxed);
                            }
                            Err(TrySendError::Disconnected(_)) => break,
                        }
                    }
                    Err(e) if nothing_yet(&e) => {}
                    Err(e) => {
                        end.device_lost = Some(e.to_string());
                        break;
                    }
                }
            }
            end
        })?;
    Ok((receiver, handle))
}

/// Opens a serial port for recording.
pub fn open_port(path: &str, baud: u32) -> Result<Box<dyn serialport::SerialPort>, Error> {
    serialport::new(path, baud)
        .timeout(Duration::from_millis(100))
        .open()
        .map_err(|e| Error::Port {
            port: path.to_owned(),
            reason: e.to_string(),
        })
}

/// Records from `port` until `stop` is set (by a signal handler), `--duration-s` passes, the
/// port fails, or the disk fills; the files are always finished.
pub fn record_live(
    port: Box<dyn Read + Send>,
    options: &LiveOptions,
    stop: Arc<AtomicBool>,
    status: &mut dyn FnMut(Status),
) -> Result<LiveReport, Error> {
    crate::check_output_path(&options.output)?;
    crate::check_outputs_free(&options.output, options.split, options.existing)?;
    if let Some(raw) = &options.raw_capture {
        if options.existing == msas_output::Existing::Refuse && raw.exists() {
            return Err(Error::OutputPath {
                path: raw.clone(),
                reason: "already exists (the raw bytes of an earlier recording): give another \
                         --raw-capture or -o, or --force to replace it"
                    .to_owned(),
            });
        }
    }
    // A bad map or calibration is said before the port is opened.
    let onboard = match &options.onboard {
        Some(o) => Some(Rc::new(RefCell::new(OnBoard::start(
            o,
            &options.array,
            false,
        )?))),
        None => None,
    };
    let view = match &options.foxglove {
        Some((host, port)) => Some(
            LiveView::start(
                concat!("msas-record ", env!("CARGO_PKG_VERSION")),
                host,
                *port,
            )
            .map_err(Error::LiveView)?,
        ),
        None => None,
    };
    if let Some(view) = &view {
        (status)(Status {
            live_view: Some((view.address().to_owned(), 0, 0)),
            ..Status::default()
        });
    }
    let dropped = Arc::new(AtomicU64::new(0));
    let received = Arc::new(AtomicU64::new(0));
    let (queue, reader) = spawn_reader(port, stop.clone(), dropped.clone(), received.clone())
        .map_err(|e| Error::Port {
            port: options.source.clone(),
            reason: format!("cannot start the reader thread: {e}"),
        })?;
    let raw = match &options.raw_capture {
        Some(path) => Some(BufWriter::new(File::create(path).map_err(|source| {
            Error::Output {
                path: path.clone(),
                source,
            }
        })?)),
        None => None,
    };
    let started = Instant::now();
    let tally = Rc::new(RefCell::new(Tally::default()));
    let watch = Rc::new(RefCell::new(Watch::new(options.can_bitrate)));
    let counters: Rc<RefCell<Option<crate::report::Counters>>> = Rc::new(RefCell::new(None));
    let files_so_far: Rc<RefCell<Vec<PathBuf>>> = Rc::new(RefCell::new(Vec::new()));
    let disk_full: Rc<RefCell<Option<u64>>> = Rc::new(RefCell::new(None));
    let waiting = Rc::new(RefCell::new(true));
    let last_status = Rc::new(RefCell::new(Instant::now()));
    let status_cell: Rc<RefCell<&mut dyn FnMut(Status)>> = Rc::new(RefCell::new(status));
    let idle = {
        let (tally, watch, counters) = (tally.clone(), watch.clone(), counters.clone());
        let (files, disk_full, waiting) =
            (files_so_far.clone(), disk_full.clone(), waiting.clone());
        let (last_status, stop, dropped) = (last_status.clone(), stop.clone(), dropped.clone());
        let (duration, min_free) = (options.duration, options.min_free_bytes);
        let output_dir = options
            .output
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let status_cell = status_cell.clone();
        let view_for_status = view.clone();
        move || {
            if duration.is_some_and(|d| started.elapsed() >= d) {
                stop.store(true, Ordering::Relaxed);
            }
            if last_status.borrow().elapsed() < Duration::from_millis(500) {
                return;
            }
            *last_status.borrow_mut() = Instant::now();
            if let Ok(free) = fs4::available_space(&output_dir) {
                if free < min_free && disk_full.borrow().is_none() {
                    *disk_full.borrow_mut() = Some(free);
                    stop.store(true, Ordering::Relaxed);
                }
            }
            let mut s = watch.borrow_mut().snapshot(
                &tally.borrow(),
                counters.borrow().as_ref(),
                Instant::now(),
            );
            s.file_bytes = files
                .borrow()
                .iter()
                .filter_map(|p| std::fs::metadata(p).ok())
                .map(|m| m.len())
                .sum();
            s.bytes_dropped = dropped.load(Ordering::Relaxed);
            s.waiting_for_gnss = *waiting.borrow();
            s.live_view = view_for_status
                .as_ref()
                .map(|v| (v.address().to_owned(), v.clients(), v.dropped()));
            if let Some(w) = watch.borrow_mut().dropped(s.bytes_dropped) {
                s.warnings.push(w);
            }
            (status_cell.borrow_mut())(s);
        }
    };
    let idle: Rc<RefCell<dyn FnMut() + '_>> = Rc::new(RefCell::new(idle));
    let arrivals = Rc::new(RefCell::new(VecDeque::new()));
    let mut source = QueueSource {
        queue,
        current: Vec::new(),
        position: 0,
        arrivals: arrivals.clone(),
        offset: 0,
        raw,
        raw_path: options.raw_capture.clone(),
        raw_error: None,
        raw_synced: Instant::now(),
        replay: Some(Vec::new()),
        idle: idle.clone(),
    };

    // Scan for the first GNSS time, holding the bytes (a port that fails meanwhile ends the
    // scan; the conversion then meets the same end).
    let mut warnings = Vec::new();
    let offset = crate::find_time_offset_until(
        &mut source,
        options.array.sync_hz,
        &mut |_, _| {},
        &mut || started.elapsed() >= options.gnss_wait,
    )
    .unwrap_or_else(|e| {
        warnings.push(format!(
            "the wait for the first GNSS time stopped ({e}); the recording begins on the time \
             it had"
        ));
        None
    });
    *waiting.borrow_mut() = false;
    let replay = source.replay.take().unwrap_or_default();

    let mut parts = Parts::new(&options.output, options.split);
    files_so_far
        .borrow_mut()
        .push(partial_path(parts.current()));
    let part = |path: &Path| -> Result<_, Error> {
        Ok(TrackingSink::new(
            TeeSink::new(create_part(path, options.writer)?, view.clone()),
            onboard.clone(),
        ))
    };
    let mut converter = Converter::new(
        part(parts.current())?,
        ConvertOptions {
            array: options.array.clone(),
            source: options.source.clone(),
            time_offset_s: offset,
        },
    )?;
    converter.set_chunk_per_epoch(true);
    // The tracker takes the samples as the live view does, as they come, not a second later.
    converter.set_live_preview(view.is_some() || onboard.is_some());
    let mut finished: Vec<PathBuf> = Vec::new();
    {
        let mut reader = LineReader::new(std::io::Cursor::new(replay).chain(&mut source));
        let mut lines_since = 0u32;
        loop {
            // The line starts after what was consumed so far: it arrived in the chunk that
            // holds that byte (lines are short; a chunk boundary inside one moves it by a
            // read, under a millisecond at full rate).
            let consumed = reader.bytes_consumed() + 1;
            let line = match reader.next_line() {
                Ok(Some(line)) => line,
                Ok(None) | Err(_) => break,
            };
            {
                let mut arrivals = arrivals.borrow_mut();
                while arrivals.len() > 1 && arrivals.front().is_some_and(|a| a.0 < consumed) {
                    arrivals.pop_front();
                }
                if let Some(&(_, ns)) = arrivals.front() {
                    converter.set_receive_time_ns(ns);
                }
            }
            let classified = classify(line);
            tally.borrow_mut().note(&classified);
            let epochs = converter.epochs_flushed();
            converter.push(classified)?;
            if converter.epochs_flushed() != epochs && part_due(&mut parts, &mut converter)? {
                let (done, number) = parts.advance()?;
                let (sink, _) = converter.rollover(part(parts.current())?, number)?;
                sync_part(sink, &done)?;
                publish_part(&done)?;
                let mut files = files_so_far.borrow_mut();
                files.pop();
                files.push(done.clone());
                files.push(partial_path(parts.current()));
                finished.push(done);
            }
            lines_since += 1;
            if lines_since >= 4096 {
                lines_since = 0;
                *counters.borrow_mut() = Some(converter.counters().clone());
                (idle.borrow_mut())();
            }
        }
    }
    if let Some(o) = &onboard {
        o.borrow_mut().closing();
    }
    let (sink, report) = converter.finish()?;
    sync_part(sink, parts.current())?;
    publish_part(parts.current())?;
    finished.push(parts.current().to_owned());
    if let Some(mut raw) = source.raw.take() {
        if let Err(e) = raw.flush() {
            source.raw_error.get_or_insert(e);
        }
    }
    if let (Some(e), Some(path)) = (source.raw_error.take(), source.raw_path.clone()) {
        return Err(Error::Output { path, source: e });
    }
    stop.store(true, Ordering::Relaxed);
    drop(source);
    // A reader that panicked stopped reading: what the port sent after it is lost.
    let end = reader.join().unwrap_or_else(|_| ReaderEnd {
        device_lost: Some("the serial reader failed (a bug); the port was read no further".into()),
    });
    let ending = if let Some(free) = *disk_full.borrow() {
        Ending::DiskFull(free)
    } else if let Some(reason) = end.device_lost {
        Ending::DeviceLost(reason)
    } else {
        Ending::Stopped
    };
    if let Some(view) = &view {
        warnings.extend(view.failures());
    }
    let onboard = onboard.map(|o| o.borrow().report());
    Ok(LiveReport {
        report,
        ending,
        bytes_dropped: dropped.load(Ordering::Relaxed),
        bytes_received: received.load(Ordering::Relaxed),
        files: finished,
        raw_capture: options.raw_capture.clone(),
        warnings,
        onboard,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_watch_warns_of_silent_elements_lost_gnss_and_a_full_bus() {
        let mut watch = Watch::new(1_000_000.0);
        let t0 = watch.started;
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let mut tally = Tally::default();
        // Two elements at 600 frames/s, a fix: no warning.
        tally.frames_by_element.insert(1, 300);
        tally.frames_by_element.insert(2, 300);
        tally.all_frames = 600;
        tally.last_fix = Some(at(400));
        tally.any_gnss = true;
        let s = watch.snapshot(&tally, None, at(500));
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        assert!((s.frames_per_s[&1] - 600.0).abs() < 1e-6);
        assert!((s.bus_load - 600.0 * 2.0 * BITS_PER_FRAME / 1e6).abs() < 1e-9);
        // Element 2 stops; after a second it is silent.
        *tally.frames_by_element.get_mut(&1).unwrap() += 300;
        tally.all_frames += 300;
        let s = watch.snapshot(&tally, None, at(1000));
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        *tally.frames_by_element.get_mut(&1).unwrap() += 600;
        tally.all_frames += 600;
        let s = watch.snapshot(&tally, None, at(1600));
        assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
        assert!(s.warnings[0].contains("element 2 fell silent"));
        // Said once, not every time.
        let s = watch.snapshot(&tally, None, at(2100));
        assert!(!s.warnings.iter().any(|w| w.contains("element 2")));
        // The fix is 3 s old: lost. The bus carries 8 000 frames/s: 100 % of 1 Mbit/s.
        *tally.frames_by_element.get_mut(&2).unwrap() += 4000;
        tally.all_frames += 4000;
        let s = watch.snapshot(&tally, None, at(2600));
        let text = s.warnings.join("; ");
        assert!(text.contains("element 2 sends again"), "{text}");
        assert!(text.contains("CAN bus load 100 %"), "{text}");
        let s = watch.snapshot(&tally, None, at(3500));
        assert!(
            s.warnings.iter().any(|w| w == "GNSS fix lost"),
            "{:?}",
            s.warnings
        );
        assert!(!s.gnss_fix);
        tally.last_fix = Some(at(3900));
        let s = watch.snapshot(&tally, None, at(4000));
        assert!(s.warnings.iter().any(|w| w == "GNSS fix regained"));
        assert_eq!(watch.dropped(0), None);
        assert!(watch
            .dropped(10)
            .is_some_and(|w| w.contains("10 bytes dropped")));
        assert_eq!(watch.dropped(10), None);
    }

    /// A port that sends `bytes` once, then panics on the next read (a bug in a driver).
    struct PanicsAfter(std::io::Cursor<Vec<u8>>);

    impl Read for PanicsAfter {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            match self.0.read(buf)? {
                0 => panic!("the port's driver failed on purpose"),
                n => Ok(n),
            }
        }
    }

    #[test]
    fn a_panicking_serial_reader_ends_the_recording_as_data_lost_and_keeps_what_came() {
        use msas_wire::{encode, nmea};
        let dir = tempfile::tempdir().unwrap();
        let mut text =
            nmea::with_checksum("GPRMC,120000.00,A,4807.03800,N,01131.00000,E,0.0,,050819,,,A");
        text += "\r\n";
        for counter in 0..200u16 {
            let [a, b] = encode::pni_payloads(counter, [760, -57, -1900]);
            text += &format!(
                "{}\r{}\r",
                encode::frame_line(0x061, &a),
                encode::frame_line(0x081, &b)
            );
        }
        let output = dir.path().join("live.mcap");
        let options = LiveOptions {
            array: ArrayConfig::default(),
            output: output.clone(),
            raw_capture: None,
            duration: Some(Duration::from_secs(20)),
            gnss_wait: Duration::from_secs(5),
            min_free_bytes: 0,
            split: Split::default(),
            can_bitrate: 1e6,
            source: "test".to_owned(),
            writer: WriterOptions::default(),
            foxglove: None,
            onboard: None,
            existing: msas_output::Existing::Refuse,
        };
        let port = Box::new(PanicsAfter(std::io::Cursor::new(text.into_bytes())));
        let report = record_live(
            port,
            &options,
            Arc::new(AtomicBool::new(false)),
            &mut |_| {},
        )
        .unwrap();
        match &report.ending {
            Ending::DeviceLost(reason) => {
                assert!(reason.contains("serial reader failed"), "{reason}")
            }
            other => panic!("ended {other:?}, not as data lost"),
        }
        let recording = msas_mcap::Recording::open(&output).unwrap();
        let samples = recording
            .messages::<msas_mcap::messages::MagneticField>(&["/msas/e01/pni"])
            .unwrap()
            .count();
        assert_eq!(
            samples, 200,
            "what the port sent before the panic is recorded"
        );
    }

    #[test]
    fn a_reader_whose_queue_is_full_drops_and_counts_instead_of_blocking() {
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(AtomicU64::new(0));
        let received = Arc::new(AtomicU64::new(0));
        // A port that never runs dry, and nobody taking from the queue.
        let (queue, reader) = spawn_reader(
            Box::new(std::io::repeat(b'x')),
            stop.clone(),
            dropped.clone(),
            received.clone(),
        )
        .unwrap();
        let deadline = Instant::now() + Duration::from_secs(20);
        while dropped.load(Ordering::Relaxed) == 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        stop.store(true, Ordering::Relaxed);
        let end = reader.join().unwrap();
        assert!(end.device_lost.is_none());
        let queued: u64 = queue.try_iter().map(|(_, b)| b.len() as u64).sum();
        let (got, lost) = (
            received.load(Ordering::Relaxed),
            dropped.load(Ordering::Relaxed),
        );
        assert!(lost > 0, "the reader went on reading");
        assert_eq!(
            queued + lost,
            got,
            "every byte read is queued or counted as dropped"
        );
    }
}

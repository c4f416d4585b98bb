//! Tracking on board (`msas-record … --map MAPDIR`, CONTRACT §11): the tracker of
//! `msas-track` runs on its own thread beside the conversion, on the samples as they are
//! converted, and its estimates (`/msas/localization`, `/msas/track`) go into the same
//! recording and, through the sink below it, to the live view.
//!
//! [`TrackingSink`] wraps the recording's sink: every message goes into the file first; a
//! copy of each the tracker reads (the map's magnetometers, the IMU, the GNSS fix and speed)
//! is offered to the tracker's thread through a bounded queue that never blocks: when it is
//! full the sample is skipped and counted, so the recording never waits for the tracker.
//! Each time a message is written, the estimates the tracker made meanwhile are written
//! after it. The tracker gets the messages in the order they are written, with the same
//! front end, reorder buffer and setup as `msas-analyze track`, so the rows equal those of
//! `msas-analyze track` on the finished recording with the same map, calibration, particles
//! and seed (unless samples were skipped, which the summary says).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::mpsc::{sync_channel, Receiver, Sender, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use msas_mcap::messages::{GnssVelocity, LocationFix, Vector3};
use msas_mcap::schemas::SchemaDef;
use msas_mcap::topics::{parse_sensor_topic, SensorKind, GNSS_FIX, GNSS_VELOCITY, TRACKER};
use msas_mcap::{ArrayConfig, ChannelId, MessageSink};
use msas_track::calibration::CalibrationFile;
use msas_track::config::TrackerConfig;
use msas_track::geo::LatLon;
use msas_track::map::Map;
use msas_track::sensors::{Family, SensorId};
use msas_track::tracker::{row_messages, FieldFront, Input, Reorder, Row, Tracker, TrackerSetup};
use serde::{Deserialize, Serialize};

use crate::Error;

/// Samples the queue to the tracker holds: about 14 s of the whole array at 200 Hz, so that
/// the second of samples the recorder holds until a GNSS time dates it, and a global search
/// of the tracker, pass without a loss.
const QUEUE_SAMPLES: usize = 65_536;

/// Converting a file, how long beyond the field filter's hold the tracker's inputs wait for
/// one of an earlier time, ns: the file gets an epoch (a second) at once, its GNSS fix after
/// its samples, later than the tracker's `gnss.fix_delay_s` would wait for it. (Live, the
/// tracker takes the samples as the live view is shown them, and the fix when its burst of
/// sentences is complete, within that delay.)
const EPOCH_HOLD_NS: u64 = 1_100_000_000;

/// What the on-board tracker is given.
#[derive(Debug, Clone)]
pub struct OnBoardOptions {
    /// MAPDIR (`msas-analyze map`).
    pub map: PathBuf,
    /// Calibration applied to the magnetometers before tracking (the recording keeps the raw
    /// readings).
    pub calibration: Option<PathBuf>,
    /// Particles (`msas-analyze track`'s default: 1000).
    pub particles: usize,
    /// Seed of the filter's random numbers (`track`'s default: 1).
    pub seed: u64,
    /// The tracker's settings (TOML, `msas-analyze track --config`'s); the defaults without.
    pub config: Option<PathBuf>,
}

impl OnBoardOptions {
    /// The defaults of `msas-analyze track` for a map.
    pub fn new(map: PathBuf) -> Self {
        OnBoardOptions {
            map,
            calibration: None,
            particles: 1000,
            seed: 1,
            config: None,
        }
    }
}

/// What the on-board tracker did, for the summary.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OnBoardReport {
    /// Estimates written into the recording.
    pub rows: u64,
    /// Samples the tracker did not get because it had fallen behind.
    pub skipped: u64,
    /// Time from the arrival of the sample that completed an estimate to the estimate's
    /// writing: median and 99th percentile, ms.
    pub latency_ms: Option<(f64, f64)>,
    /// The share of the recording's wall time the tracker's thread spent working.
    pub busy_share: f64,
    /// GNSS fixes that reached the tracker later than `gnss.fix_delay_s` after their time
    /// (used when they came, so the rows may differ from `track`'s).
    pub late_fixes: usize,
    /// The last estimate's status (`tracking`, `standstill`, `searching`, `lost`).
    pub last_status: Option<String>,
    /// The recording's time the tracker covered, s.
    pub span_s: f64,
    /// The error that stopped the tracker, if one did (the recording is complete anyway).
    pub failure: Option<String>,
}

/// A measurement for the tracker, as the recorder wrote it.
#[derive(Debug, Clone, Copy)]
enum What {
    /// A map sensor's raw field, µT.
    Field(usize, [f64; 3]),
    Accel(f64),
    Fix(LatLon),
    Speed(f64),
}

/// A sample offered to the tracker's thread.
#[derive(Debug)]
struct ToTracker {
    log_time_ns: u64,
    what: What,
    arrived: Instant,
}

/// An estimate and when the newest raw sample it rests on arrived.
type FromTracker = (Row, Instant);

/// Which of the tracker's inputs a channel feeds.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Feed {
    Field(usize),
    Imu,
    Fix,
    Speed,
}

/// The tracker's thread and the queues to and from it, shared by the parts of a split
/// recording.
#[derive(Debug)]
pub struct OnBoard {
    sender: Option<SyncSender<ToTracker>>,
    rows: Receiver<FromTracker>,
    thread: Option<JoinHandle<Result<(Duration, usize), String>>>,
    /// The map's sensors by topic.
    topics: BTreeMap<String, usize>,
    imu_topic: Option<String>,
    started: Option<Instant>,
    /// Recording live: an instant and the host's Unix time then, ns, which date an
    /// estimate's publish time (the host time at which the recorder had the newest sample it
    /// rests on).
    clock: Option<(Instant, u64)>,
    first_ns: Option<u64>,
    report: OnBoardReport,
    latencies_ms: Vec<f32>,
    /// The tracker stopped with an error.
    failed: Option<String>,
    /// A full queue waits for the tracker (a file's conversion) instead of skipping.
    wait: bool,
    /// The next sink to finish is the recording's last part.
    closing: bool,
}

impl OnBoard {
    /// Loads the map (and the calibration) and starts the tracker's thread; an unreadable map
    /// or calibration is an error before anything is recorded. `wait`: a full queue waits for
    /// the tracker (converting a file, which has no pace to keep) instead of skipping the
    /// sample (recording live, which never waits).
    pub fn start(options: &OnBoardOptions, array: &ArrayConfig, wait: bool) -> Result<Self, Error> {
        let bad = |what: msas_track::Error| {
            let mut text = what.to_string();
            let mut source = std::error::Error::source(&what);
            while let Some(cause) = source {
                text = format!("{text}: {cause}");
                source = cause.source();
            }
            Error::OnBoard(text)
        };
        // The settings first: a typo in them is found before the map is read.
        let config = match &options.config {
            Some(path) => TrackerConfig::load(path).map_err(bad)?,
            None => TrackerConfig::default(),
        };
        let map = Map::load(&options.map).map_err(bad)?;
        let sensors = map.sensor_ids().map_err(bad)?;
        let present: Vec<SensorId> = (1..=array.elements)
            .flat_map(|element| {
                [Family::Pni, Family::Kmx].map(|family| SensorId { element, family })
            })
            .collect();
        let calibration =
            CalibrationFile::load_checked(options.calibration.as_deref(), &present).map_err(bad)?;
        let cal = (sensors.iter())
            .map(|s| calibration.as_ref().map(|c| c.sensor(*s)))
            .collect();
        let front = FieldFront::new(array, cal).map_err(bad)?;
        let topics = (sensors.iter().enumerate())
            .map(|(k, s)| (s.topic(), k))
            .collect();
        let imu_topic = array
            .imu_element
            .map(|e| msas_mcap::topics::sensor_topic(e, SensorKind::Imu));
        let (sender, receiver) = sync_channel(QUEUE_SAMPLES);
        let (row_sender, rows) = std::sync::mpsc::channel();
        // The bins and rows start at the first sample, as on the finished recording.
        let setup = TrackerSetup {
            particles: options.particles,
            seed: options.seed,
            has_imu: imu_topic.is_some(),
            from_ns: 0,
            to_ns: u64::MAX,
            config,
        };
        let array = array.clone();
        let live = !wait;
        let thread = std::thread::Builder::new()
            .name("msas-track".to_owned())
            .spawn(move || run(&map, &array, front, setup, &receiver, &row_sender, live))
            .map_err(|e| Error::OnBoard(format!("cannot start the tracker's thread: {e}")))?;
        Ok(OnBoard {
            sender: Some(sender),
            rows,
            thread: Some(thread),
            topics,
            imu_topic,
            started: None,
            clock: (!wait).then(|| (Instant::now(), unix_now_ns())),
            first_ns: None,
            report: OnBoardReport::default(),
            latencies_ms: Vec::new(),
            failed: None,
            wait,
            closing: false,
        })
    }

    fn feed_of(&self, topic: &str) -> Option<Feed> {
        match topic {
            GNSS_FIX => Some(Feed::Fix),
            GNSS_VELOCITY => Some(Feed::Speed),
            t if Some(t) == self.imu_topic.as_deref() => Some(Feed::Imu),
            t => {
                let (_, kind) = parse_sensor_topic(t)?;
                (kind != SensorKind::Imu)
                    .then(|| self.topics.get(t).map(|&k| Feed::Field(k)))
                    .flatten()
            }
        }
    }

    fn offer(&mut self, log_time_ns: u64, what: What) {
        let Some(sender) = &self.sender else { return };
        let arrived = Instant::now();
        self.started.get_or_insert(arrived);
        let sample = ToTracker {
            log_time_ns,
            what,
            arrived,
        };
        if self.wait {
            if sender.send(sample).is_err() {
                self.sender = None;
            }
            return;
        }
        match sender.try_send(sample) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.report.skipped += 1,
            Err(TrySendError::Disconnected(_)) => self.sender = None,
        }
    }

    /// The estimates made so far, each with its publish time (live: the host time at which
    /// the recorder had the newest sample it rests on; converting a file: its log time, as
    /// every message's), and their latency now.
    fn take_rows(&mut self) -> Vec<(Row, u64)> {
        let now = Instant::now();
        let mut rows = Vec::new();
        while let Ok((row, arrived)) = self.rows.try_recv() {
            let ms = now.saturating_duration_since(arrived).as_secs_f64() * 1e3;
            self.latencies_ms.push(ms as f32);
            let publish_ns = match self.clock {
                Some((instant, unix_ns)) => {
                    let since = arrived.saturating_duration_since(instant).as_nanos();
                    unix_ns.saturating_add(u64::try_from(since).unwrap_or(u64::MAX))
                }
                None => row_messages(&row).0,
            };
            rows.push((row, publish_ns));
        }
        rows
    }

    /// Stops the tracker once it has taken every sample offered, and gives its last rows.
    fn stop(&mut self) -> Vec<(Row, u64)> {
        self.sender = None;
        let busy = match self.thread.take().map(JoinHandle::join) {
            Some(Ok(Ok((busy, late_fixes)))) => {
                self.report.late_fixes = late_fixes;
                busy
            }
            Some(Ok(Err(what))) => {
                self.failed = Some(what);
                Duration::ZERO
            }
            Some(Err(_)) => {
                self.failed = Some("the tracker's thread panicked".to_owned());
                Duration::ZERO
            }
            None => Duration::ZERO,
        };
        if let Some(started) = self.started {
            let wall = started.elapsed().as_secs_f64();
            if wall > 0.0 {
                self.report.busy_share = busy.as_secs_f64() / wall;
            }
        }
        self.take_rows()
    }

    /// Says that the next sink to finish is the recording's last (a part of a split
    /// recording passes the tracker on to the next): its finish waits for the tracker to take
    /// every sample offered and writes its last estimates.
    pub fn closing(&mut self) {
        self.closing = true;
    }

    /// What the tracker did (complete once the recording is finished).
    pub fn report(&self) -> OnBoardReport {
        let mut report = self.report.clone();
        report.failure = self.failed.clone();
        let mut sorted = self.latencies_ms.clone();
        sorted.sort_by(f32::total_cmp);
        if !sorted.is_empty() {
            let at = |q: f64| f64::from(sorted[((sorted.len() - 1) as f64 * q).round() as usize]);
            report.latency_ms = Some((at(0.5), at(0.99)));
        }
        report
    }
}

impl Drop for OnBoard {
    fn drop(&mut self) {
        // A recording that ends on an error still lets the thread end.
        self.sender = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The tracker's thread: samples in, rows out, until the queue closes. Gives the time it
/// spent working and the fixes that came late.
fn run(
    map: &Map,
    array: &ArrayConfig,
    mut front: FieldFront,
    setup: TrackerSetup,
    samples: &Receiver<ToTracker>,
    rows: &Sender<FromTracker>,
    live: bool,
) -> Result<(Duration, usize), String> {
    let mut busy = Duration::ZERO;
    let mut tracker = Tracker::new(map, array, setup).map_err(|e| e.to_string())?;
    // The tracker takes the samples in time order, as `msas-analyze track` reads the
    // finished recording, and a fix within `gnss.fix_delay_s` of its time, which it waits
    // for. Live the samples come as the view is shown them, the fix some 0.45 s after its
    // time: a sample waits for the field filter's delay only. Converting a file, the
    // recorder writes a second's samples when the next GNSS time dates them and the fix
    // after them, so every message is held until the second after it has been written.
    let hold_ns = if live {
        front.hold_ns()
    } else {
        front.hold_ns() + EPOCH_HOLD_NS
    };
    let mut order = Reorder::new(hold_ns);
    // When the newest raw sample whose field the tracker holds arrived: a row's latency
    // counts from it (the row cannot be made before the filter has that sample).
    let mut newest: Option<Instant> = None;
    let mut give = |t_ns: u64, (input, arrived): (Input, Instant)| {
        if matches!(input, Input::Norm { .. }) || newest.is_none() {
            newest = Some(arrived);
        }
        let since = newest.unwrap_or(arrived);
        tracker.push(t_ns, input, &mut |row| {
            let _ = rows.send((row, since));
        });
    };
    while let Ok(ToTracker {
        log_time_ns,
        what,
        arrived,
    }) = samples.recv()
    {
        let began = Instant::now();
        let item = match what {
            What::Field(k, b) => front.push(k, log_time_ns, b),
            What::Accel(a) => Some((log_time_ns, Input::Accel { forward_mps2: a })),
            What::Fix(at) => Some((log_time_ns, Input::Fix { at })),
            What::Speed(v) => Some((log_time_ns, Input::Speed { speed_mps: v })),
        };
        if let Some((t_ns, input)) = item {
            order.push(log_time_ns, t_ns, (input, arrived), &mut give);
        }
        busy += began.elapsed();
    }
    let began = Instant::now();
    order.finish(&mut give);
    busy += began.elapsed();
    Ok((busy, tracker.counts().late_fixes))
}

/// The host's Unix time, ns (0 before 1970).
fn unix_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

#[derive(Deserialize)]
struct ImuOnly {
    accel: Vector3,
}

#[derive(Deserialize)]
struct FieldOnly {
    x: f64,
    y: f64,
    z: f64,
}

/// A recording's sink with the tracker beside it (see the module's doc), or without one:
/// then every call goes straight to the sink below.
#[derive(Debug)]
pub struct TrackingSink<S> {
    inner: S,
    onboard: Option<Rc<RefCell<OnBoard>>>,
    /// Per channel of `inner` (by index): what it feeds.
    feeds: Vec<Option<Feed>>,
    /// The tracker's two channels in `inner`, once it has written a row.
    tracker_channels: Option<(ChannelId, ChannelId)>,
    /// A failure to write rows between two writes, given back at the next.
    failed_write: Option<msas_mcap::Error>,
}

impl<S: MessageSink> TrackingSink<S> {
    /// `inner`, with `onboard`'s tracker beside it when there is one.
    pub fn new(inner: S, onboard: Option<Rc<RefCell<OnBoard>>>) -> Self {
        TrackingSink {
            inner,
            onboard,
            feeds: Vec::new(),
            tracker_channels: None,
            failed_write: None,
        }
    }

    fn tap<T: Serialize>(&mut self, channel: ChannelId, log_time_ns: u64, message: &T) {
        let Some(onboard) = &self.onboard else { return };
        let mut onboard = onboard.borrow_mut();
        onboard.first_ns.get_or_insert(log_time_ns);
        let Some(Some(feed)) = self.feeds.get(usize::from(channel.index())).copied() else {
            return;
        };
        let Ok(value) = serde_json::to_value(message) else {
            return;
        };
        let what = match feed {
            Feed::Field(k) => serde_json::from_value::<FieldOnly>(value)
                .ok()
                .map(|f| What::Field(k, [f.x, f.y, f.z])),
            Feed::Imu => serde_json::from_value::<ImuOnly>(value)
                .ok()
                .map(|imu| What::Accel(imu.accel.x)),
            Feed::Fix => serde_json::from_value::<LocationFix>(value)
                .ok()
                .map(|fix| What::Fix(LatLon::from(&fix))),
            Feed::Speed => serde_json::from_value::<GnssVelocity>(value)
                .ok()
                .map(|v| What::Speed(v.speed_mps)),
        };
        if let Some(what) = what {
            onboard.offer(log_time_ns, what);
        }
    }

    fn write_rows(&mut self, rows: Vec<(Row, u64)>) -> msas_mcap::Result<()> {
        let Some(onboard) = self.onboard.clone() else {
            return Ok(());
        };
        if rows.is_empty() {
            return Ok(());
        }
        let (fix, estimate) = match self.tracker_channels {
            Some(ids) => ids,
            None => {
                let [(localization, fix_schema), (track, estimate_schema)] = TRACKER;
                let ids = (
                    self.inner.channel(localization, fix_schema)?,
                    self.inner.channel(track, estimate_schema)?,
                );
                self.tracker_channels = Some(ids);
                ids
            }
        };
        let mut onboard = onboard.borrow_mut();
        for (row, publish_ns) in rows {
            let (t_ns, location, track_estimate) = row_messages(&row);
            self.inner.write(fix, t_ns, publish_ns, &location)?;
            self.inner
                .write(estimate, t_ns, publish_ns, &track_estimate)?;
            onboard.report.rows += 1;
            let first_ns = onboard.first_ns.unwrap_or(t_ns);
            onboard.report.span_s = t_ns.saturating_sub(first_ns) as f64 / 1e9;
            onboard.report.last_status = Some(track_estimate.status);
        }
        Ok(())
    }

    fn after_write(&mut self) -> msas_mcap::Result<()> {
        if let Some(e) = self.failed_write.take() {
            return Err(e);
        }
        let rows = match &self.onboard {
            Some(onboard) => onboard.borrow_mut().take_rows(),
            None => return Ok(()),
        };
        self.write_rows(rows)
    }
}

impl<S: MessageSink> MessageSink for TrackingSink<S> {
    type Finished = S::Finished;

    fn channel(&mut self, topic: &str, schema: SchemaDef) -> msas_mcap::Result<ChannelId> {
        let id = self.inner.channel(topic, schema)?;
        let index = usize::from(id.index());
        if self.feeds.len() <= index {
            self.feeds.resize(index + 1, None);
        }
        self.feeds[index] = (self.onboard.as_ref()).and_then(|o| o.borrow().feed_of(topic));
        Ok(id)
    }

    fn write<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> msas_mcap::Result<()> {
        self.inner
            .write(channel, log_time_ns, publish_time_ns, message)?;
        self.tap(channel, log_time_ns, message);
        self.after_write()
    }

    fn write_unviewed<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> msas_mcap::Result<()> {
        // Shown to the live view, and so to the tracker, already.
        self.inner
            .write_unviewed(channel, log_time_ns, publish_time_ns, message)?;
        self.after_write()
    }

    fn view<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) {
        self.inner
            .view(channel, log_time_ns, publish_time_ns, message);
        // The file gets a second's samples at once, when the next GNSS time dates them; the
        // live view gets them as they come, and so does the tracker. Its estimates are
        // written as soon as they are made, between the previews too.
        self.tap(channel, log_time_ns, message);
        if self.failed_write.is_none() {
            if let Err(e) = self.after_write() {
                self.failed_write = Some(e);
            }
        }
    }

    fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> msas_mcap::Result<()> {
        self.inner.metadata(name, entries)
    }

    fn flush_chunk(&mut self) -> msas_mcap::Result<()> {
        self.after_write()?;
        self.inner.flush_chunk()
    }

    fn size_so_far(&mut self) -> msas_mcap::Result<u64> {
        self.inner.size_so_far()
    }

    fn message_counts(&self) -> BTreeMap<String, u64> {
        self.inner.message_counts()
    }

    fn time_span_ns(&self) -> Option<(u64, u64)> {
        self.inner.time_span_ns()
    }

    fn finish(mut self) -> msas_mcap::Result<Self::Finished> {
        let rows = match &self.onboard {
            Some(onboard) => {
                let mut onboard = onboard.borrow_mut();
                if onboard.closing {
                    onboard.stop()
                } else {
                    onboard.take_rows()
                }
            }
            None => Vec::new(),
        };
        self.write_rows(rows)?;
        self.inner.finish()
    }
}

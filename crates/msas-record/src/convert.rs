//! The streaming conversion: classified lines in, MCAP messages out, one epoch buffered at a
//! time so that memory stays bounded whatever the capture's length.

use std::collections::{BTreeMap, BTreeSet, HashMap};

use msas_mcap::messages::{
    covariance_type, Acceleration, CanFrame, GnssVelocity, Imu, LocationFix, Log, LogLevel,
    MagneticField, NmeaSentence, RecorderDiagnostics, Timestamp, Vector3,
};
use msas_mcap::metadata::{RecordingInfo, TimeBase, ARRAY_METADATA, ARRAY_METADATA_KEY};
use msas_mcap::topics::{self, sensor_topic, SensorKind};
use msas_mcap::{schemas, ArrayConfig, ChannelId, MessageSink};

use crate::classify::Classified;
use crate::gnss::{GnssInfo, SentenceKind};
use crate::loss::LossTracker;
use crate::report::{Counters, Report};
use crate::time::{Anchor, ClosedEpoch, EpochTracker};
use crate::Error;
use msas_wire::can::{join_xsens, Payload, SensorFrame, XsensVector};
use msas_wire::reject::Reject;
use msas_wire::slcan::SlcanFrame;

/// Epochs without any NMEA time after which GNSS counts as lost.
const GNSS_LOST_AFTER_EPOCHS: u64 = 3;
/// Live view: a sample is shown once the array is this many SYNC periods past it (a frame of
/// it may still come after a frame of the next sample from another element).
const PREVIEW_LAG_PERIODS: u64 = 2;
/// Live view: the GNSS sentences of a burst are shown once no sentence came for this many
/// SYNC periods (the burst of one second is complete).
const PREVIEW_GNSS_QUIET_PERIODS: u64 = 20;

/// Where the messages being written go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Route {
    /// The file and the live view.
    Both,
    /// The file only: the live view was shown them ahead.
    File,
    /// The live view only, ahead of the file.
    View,
}

/// Live view: what of the current epoch the view was shown ahead of the file.
#[derive(Debug, Clone, Copy, Default)]
struct Preview {
    /// The last extended counter whose samples were shown.
    done: Option<u64>,
    /// Items before this index hold no sensor frame newer than `done`.
    cursor: usize,
    /// Items before this index had their NMEA sentences shown.
    gnss_cursor: usize,
    /// The extended counter of the newest sentence not shown yet.
    gnss_pending: Option<u64>,
}

/// Something that happened at an extended counter of the current epoch.
#[derive(Debug)]
enum Item {
    Sensor(u64, SensorFrame),
    Raw(u64, SlcanFrame),
    Nmea {
        at: u64,
        sentence: String,
        info: GnssInfo,
        utc_ns: Option<i64>,
    },
    Log(u64, LogLevel, String),
}

/// One sample being put together from its frames.
#[derive(Debug)]
enum Slot {
    Kmx(u8, u64, u16, [i16; 3]),
    KmxAcc(u8, u64, u16, [i16; 3]),
    Pni {
        element: u8,
        at: u64,
        counter: u16,
        xy: Option<[i32; 2]>,
        z: Option<i32>,
    },
    Imu {
        element: u8,
        at: u64,
        counter: u16,
        accel: Halves,
        gyro: Halves,
    },
}

#[derive(Debug, Default, Clone, Copy)]
struct Halves {
    a: Option<(u32, u16)>,
    b: Option<(u16, u32)>,
}

impl Halves {
    fn joined(self) -> Option<[f32; 3]> {
        let ((x, yh), (yl, z)) = (self.a?, self.b?);
        Some(join_xsens(x, yh, yl, z))
    }
    fn is_empty(self) -> bool {
        self.a.is_none() && self.b.is_none()
    }
}

/// Options of one conversion.
#[derive(Debug, Clone)]
pub struct ConvertOptions {
    /// The array configuration (scales, elements, SYNC rate).
    pub array: ArrayConfig,
    /// Where the bytes came from (written into `msas.recording`).
    pub source: String,
    /// UTC second of the start of the first epoch, from the first pass; `None` makes the
    /// recording relative.
    pub time_offset_s: Option<i64>,
}

/// Converts classified lines into an MCAP recording.
pub struct Converter<S: MessageSink> {
    writer: S,
    array: ArrayConfig,
    source: String,
    time_base: TimeBase,
    period_ns: u64,
    tracker: EpochTracker,
    items: Vec<Item>,
    counters: Counters,
    sensor_channels: HashMap<(u8, SensorKind), ChannelId>,
    other_channels: HashMap<&'static str, ChannelId>,
    last_sample_index: [Option<u64>; 32],
    time_seen_in_epoch: bool,
    epochs_without_time: u64,
    gnss_lost: bool,
    foreign_elements: BTreeSet<u8>,
    slots: Vec<Slot>,
    slot_index: HashMap<u64, usize>,
    loss: LossTracker,
    /// Live recording: the host time the current line was received, ns.
    host_ns: Option<u64>,
    /// Live recording: per extended counter of the current epoch, when its first line came.
    received_ns: Vec<u64>,
    /// Close an MCAP chunk after every epoch (so that a killed recorder loses at most one).
    chunk_per_epoch: bool,
    epochs_flushed: u64,
    /// Live view: samples and fixes are shown as they complete, ahead of the file (which
    /// writes an epoch when it closes).
    preview: Option<Preview>,
    route: Route,
    /// Of a split recording: the current part's number, and what the finished parts held.
    part: Option<u32>,
    totals: BTreeMap<String, u64>,
    total_span_ns: Option<(u64, u64)>,
}

impl<S: MessageSink> std::fmt::Debug for Converter<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Converter")
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl<S: MessageSink> Converter<S> {
    /// Starts a recording on `writer` and writes the `msas.array` metadata.
    pub fn new(mut writer: S, options: ConvertOptions) -> Result<Self, Error> {
        let mut entries = BTreeMap::new();
        entries.insert(ARRAY_METADATA_KEY.to_owned(), options.array.to_json());
        writer.metadata(ARRAY_METADATA, entries)?;
        let time_base = if options.time_offset_s.is_some() {
            TimeBase::Utc
        } else {
            TimeBase::Relative
        };
        Ok(Converter {
            writer,
            period_ns: options.array.sample_period_ns(),
            tracker: EpochTracker::new(options.array.sync_hz, options.time_offset_s),
            array: options.array,
            source: options.source,
            time_base,
            // Buffers grow to an epoch's size on first use and are reused from then on.
            items: Vec::new(),
            counters: Counters::default(),
            sensor_channels: HashMap::new(),
            other_channels: HashMap::new(),
            last_sample_index: [None; 32],
            time_seen_in_epoch: false,
            epochs_without_time: 0,
            gnss_lost: false,
            foreign_elements: BTreeSet::new(),
            slots: Vec::new(),
            slot_index: HashMap::new(),
            loss: LossTracker::default(),
            host_ns: None,
            received_ns: Vec::new(),
            chunk_per_epoch: false,
            epochs_flushed: 0,
            preview: None,
            route: Route::Both,
            part: None,
            totals: BTreeMap::new(),
            total_span_ns: None,
        })
    }

    /// Closes an MCAP chunk after every epoch, so that everything up to the last second is
    /// on disk in complete chunks (live recording).
    pub fn set_chunk_per_epoch(&mut self, on: bool) {
        self.chunk_per_epoch = on;
    }

    /// Live view: shows every sample as soon as it is complete (a few SYNC periods after it)
    /// and every GNSS fix when its burst of sentences ends, through [`MessageSink::view`],
    /// instead of when the epoch closes and the file gets them (through
    /// [`MessageSink::write_unviewed`]). The file is the same either way; the view sees the
    /// same messages unless a frame of a sample comes later than that (the view misses that
    /// sample) or the epoch's own GNSS time corrects the counted time (the view had the
    /// counted one).
    pub fn set_live_preview(&mut self, on: bool) {
        self.preview = on.then(Preview::default);
    }

    /// Live recording: the host time at which the next lines were received. From the first
    /// call on, `publish_time` is the host time at which the first line of each sample's
    /// SYNC period arrived (instead of the sample's time).
    pub fn set_receive_time_ns(&mut self, host_ns: u64) {
        self.host_ns = Some(host_ns);
    }

    fn note_received(&mut self, ext: u64) {
        if let Some(now) = self.host_ns {
            while self.received_ns.len() as u64 <= ext.min(1 << 16) {
                self.received_ns.push(now);
            }
        }
    }

    /// The publish time of something at extended counter `at` with log time `log_ns`.
    fn publish_ns(&self, at: u64, log_ns: u64) -> u64 {
        match self.host_ns {
            None => log_ns,
            Some(now) => usize::try_from(at)
                .ok()
                .and_then(|i| self.received_ns.get(i))
                .copied()
                .unwrap_or(now),
        }
    }

    /// The counters so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Takes one classified line.
    pub fn push(&mut self, line: Classified<'_>) -> Result<(), Error> {
        self.counters.lines += 1;
        match line {
            Classified::Rejected(reject) => self.counters.rejected[reject.index()] += 1,
            Classified::Sensor(frame, raw) => self.push_sensor(frame, raw)?,
            Classified::Raw(frame, why) => {
                *self.counters.frames_raw.entry(why.name()).or_insert(0) += 1;
                let at = self.tracker.newest_counter();
                self.note_received(at);
                self.items.push(Item::Raw(at, frame));
            }
            Classified::Nmea(sentence, info) => self.push_nmea(sentence, info),
        }
        Ok(())
    }

    fn push_sensor(&mut self, frame: SensorFrame, raw: SlcanFrame) -> Result<(), Error> {
        let (ext, closed) = self.tracker.on_counter(frame.counter);
        if let Some(closed) = closed {
            self.flush_epoch(closed)?;
        }
        self.note_received(ext);
        if !self.array.has_element(frame.element) {
            if self.foreign_elements.insert(frame.element) {
                self.items.push(Item::Log(
                    ext,
                    LogLevel::Warning,
                    format!(
                        "frames from element {}, which the array configuration ({} elements) does not have, are kept raw on {}",
                        frame.element, self.array.elements, topics::CAN_RAW
                    ),
                ));
            }
            *self
                .counters
                .frames_raw
                .entry("element_not_in_array")
                .or_insert(0) += 1;
            self.items.push(Item::Raw(ext, raw));
            return Ok(());
        }
        self.counters.frames_decoded += 1;
        let index = self.tracker.rel_sec() * u64::from(self.array.sync_hz) + ext;
        let last = &mut self.last_sample_index[usize::from(frame.element)];
        match *last {
            Some(previous) if index > previous + 1 => {
                let missing = index - previous - 1;
                self.counters.counter_gaps += missing;
                self.loss.skipped(frame.element, missing);
                if missing >= u64::from(self.array.sync_hz / 10) {
                    self.items.push(Item::Log(
                        ext,
                        LogLevel::Warning,
                        format!(
                            "element {}: {missing} samples missing (counter jumped)",
                            frame.element
                        ),
                    ));
                }
                *last = Some(index);
            }
            Some(previous) if index <= previous => {}
            _ => *last = Some(index),
        }
        self.items.push(Item::Sensor(ext, frame));
        self.preview_ahead()
    }

    /// Live view: shows what completed since the last call.
    fn preview_ahead(&mut self) -> Result<(), Error> {
        let Some(preview) = self.preview else {
            return Ok(());
        };
        let newest = self.tracker.newest_counter();
        let start_ns = self.epoch_start_ns(self.tracker.rel_sec());
        if let Some(upto) = newest.checked_sub(PREVIEW_LAG_PERIODS) {
            if preview.done.is_none_or(|done| upto > done) {
                self.preview_samples(start_ns, upto)?;
            }
        }
        if preview
            .gnss_pending
            .is_some_and(|at| newest >= at + PREVIEW_GNSS_QUIET_PERIODS)
        {
            self.preview_gnss(start_ns)?;
        }
        Ok(())
    }

    /// Live view: shows the samples of the current epoch after the last shown up to
    /// extended counter `upto`.
    fn preview_samples(&mut self, start_ns: u64, upto: u64) -> Result<(), Error> {
        let Some(mut preview) = self.preview else {
            return Ok(());
        };
        let from = preview.done.map_or(0, |done| done + 1);
        let items = std::mem::take(&mut self.items);
        let pending = &items[preview.cursor.min(items.len())..];
        self.assemble(
            pending
                .iter()
                .filter(|i| matches!(i, Item::Sensor(at, _) if (from..=upto).contains(at))),
        );
        let newer = pending
            .iter()
            .position(|i| matches!(i, Item::Sensor(at, _) if *at > upto))
            .unwrap_or(pending.len());
        preview.cursor += newer;
        preview.done = Some(upto);
        self.preview = Some(preview);
        self.items = items;
        self.route = Route::View;
        let written = self.write_samples(start_ns);
        self.route = Route::Both;
        written
    }

    /// Live view: shows the GNSS sentences and fixes of the current epoch not shown yet.
    fn preview_gnss(&mut self, start_ns: u64) -> Result<(), Error> {
        let Some(mut preview) = self.preview else {
            return Ok(());
        };
        let items = std::mem::take(&mut self.items);
        let from = preview.gnss_cursor.min(items.len());
        self.route = Route::View;
        let written = self.write_gnss(&items[from..], start_ns);
        self.route = Route::Both;
        preview.gnss_cursor = items.len();
        preview.gnss_pending = None;
        self.preview = Some(preview);
        self.items = items;
        written
    }

    fn push_nmea(&mut self, sentence: &str, info: GnssInfo) {
        self.counters.nmea_sentences += 1;
        let at = self.tracker.newest_counter();
        self.note_received(at);
        let utc_ns = self.tracker.utc_of(info.date_days, info.time_of_day_ns);
        if let (Some(utc), TimeBase::Utc) = (utc_ns, self.time_base) {
            self.time_seen_in_epoch = true;
            match self.tracker.anchor(utc) {
                Anchor::First | Anchor::Agrees => {}
                Anchor::Corrected(by_s) => {
                    self.counters.time_corrections += 1;
                    self.items.push(Item::Log(
                        at,
                        LogLevel::Warning,
                        format!(
                            "GNSS time disagrees with the counted epochs by {by_s} s (frames or RST pulses lost?); following GNSS"
                        ),
                    ));
                }
            }
        }
        self.items.push(Item::Nmea {
            at,
            sentence: sentence.to_owned(),
            info,
            utc_ns,
        });
        if let Some(preview) = &mut self.preview {
            preview.gnss_pending = Some(at);
        }
    }

    fn channel(
        &mut self,
        topic: &'static str,
        schema: schemas::SchemaDef,
    ) -> Result<ChannelId, Error> {
        if let Some(&id) = self.other_channels.get(topic) {
            return Ok(id);
        }
        let id = self.writer.channel(topic, schema)?;
        self.other_channels.insert(topic, id);
        Ok(id)
    }

    fn write_other<T: serde::Serialize>(
        &mut self,
        topic: &'static str,
        schema: schemas::SchemaDef,
        (time_ns, at): (u64, u64),
        message: &T,
    ) -> Result<(), Error> {
        let channel = self.channel(topic, schema)?;
        let publish = self.publish_ns(at, time_ns);
        self.route_write(channel, (time_ns, publish), message)
    }

    fn route_write<T: serde::Serialize>(
        &mut self,
        channel: ChannelId,
        (time_ns, publish_ns): (u64, u64),
        message: &T,
    ) -> Result<(), Error> {
        match self.route {
            Route::Both => self.writer.write(channel, time_ns, publish_ns, message)?,
            Route::File => self
                .writer
                .write_unviewed(channel, time_ns, publish_ns, message)?,
            Route::View => self.writer.view(channel, time_ns, publish_ns, message),
        }
        Ok(())
    }

    fn write_sensor<T: serde::Serialize>(
        &mut self,
        element: u8,
        kind: SensorKind,
        (time_ns, at): (u64, u64),
        message: &T,
    ) -> Result<(), Error> {
        let channel = match self.sensor_channels.get(&(element, kind)) {
            Some(&c) => c,
            None => {
                let schema = match kind {
                    SensorKind::Pni | SensorKind::Kmx => schemas::MAGNETIC_FIELD,
                    SensorKind::KmxAcc => schemas::ACCELERATION,
                    SensorKind::Imu => schemas::IMU,
                };
                let c = self.writer.channel(&sensor_topic(element, kind), schema)?;
                self.sensor_channels.insert((element, kind), c);
                c
            }
        };
        let publish = self.publish_ns(at, time_ns);
        self.route_write(channel, (time_ns, publish), message)
    }

    /// Assembles the samples of the buffered epoch and writes everything it holds.
    fn flush_epoch(&mut self, closed: ClosedEpoch) -> Result<(), Error> {
        let start_ns = self.epoch_start_ns(closed.rel_sec);
        if let Some(preview) = self.preview {
            // What the view was not shown yet, then the file without the view.
            self.preview_samples(start_ns, u64::MAX)?;
            if preview.gnss_pending.is_some() {
                self.preview_gnss(start_ns)?;
            }
            self.preview = Some(Preview::default());
            self.route = Route::File;
        }
        let items = std::mem::take(&mut self.items);
        self.assemble(&items);
        self.write_samples(start_ns)?;
        self.write_gnss(&items, start_ns)?;
        self.route = Route::Both;
        for item in &items {
            match item {
                Item::Raw(at, frame) => {
                    let t = start_ns + at * self.period_ns;
                    let message = CanFrame {
                        timestamp: Timestamp::from_ns(t),
                        id: frame.id,
                        extended: frame.extended,
                        remote: frame.remote,
                        dlc: frame.dlc,
                        data: frame.data_hex(),
                    };
                    self.write_other(topics::CAN_RAW, schemas::CAN_FRAME, (t, *at), &message)?;
                }
                Item::Log(at, level, text) => {
                    let t = start_ns + at * self.period_ns;
                    let log = Log::new(t, *level, text);
                    self.write_other(topics::LOG, schemas::LOG, (t, *at), &log)?;
                }
                Item::Sensor(..) | Item::Nmea { .. } => {}
            }
        }
        let mut logs = Vec::new();
        if closed.seconds > 1 || closed.cut {
            let missed = closed.seconds - 1 + u64::from(closed.cut);
            self.counters.missed_rst += missed;
            logs.push((
                LogLevel::Warning,
                if closed.cut {
                    format!(
                        "RST missed: no RST for {} s (counter at {}); the epoch is closed here \
                         so that the recording's memory stays bounded",
                        closed.seconds, closed.max_counter
                    )
                } else {
                    format!(
                        "RST missed: the epoch ran {} s (counter reached {})",
                        closed.seconds, closed.max_counter
                    )
                },
            ));
        }
        if self.time_base == TimeBase::Utc {
            if self.time_seen_in_epoch {
                if self.gnss_lost {
                    logs.push((
                        LogLevel::Info,
                        format!(
                            "GNSS time regained after {} s without it",
                            self.epochs_without_time
                        ),
                    ));
                }
                self.gnss_lost = false;
                self.epochs_without_time = 0;
            } else {
                self.epochs_without_time += closed.seconds;
                if !self.gnss_lost && self.epochs_without_time >= GNSS_LOST_AFTER_EPOCHS {
                    self.gnss_lost = true;
                    logs.push((
                        LogLevel::Warning,
                        format!(
                            "GNSS time lost for {} s; counting epochs",
                            self.epochs_without_time
                        ),
                    ));
                }
            }
        }
        self.time_seen_in_epoch = false;
        for (level, text) in logs {
            self.write_other(
                topics::LOG,
                schemas::LOG,
                (start_ns, 0),
                &Log::new(start_ns, level, text),
            )?;
        }
        let diagnostics = RecorderDiagnostics {
            timestamp: Timestamp::from_ns(start_ns),
            frames_decoded: self.counters.frames_decoded,
            frames_raw: self.counters.frames_raw_total(),
            lines_rejected: self.counters.lines_rejected(),
            nmea_checksum_errors: self.counters.rejected[Reject::NmeaChecksum.index()],
            incomplete_samples: self.counters.incomplete_samples,
            counter_gaps: self.counters.counter_gaps,
            missed_rst: self.counters.missed_rst,
            samples_lost: self.loss.total(),
            samples_lost_by_sensor: self.counters.samples_lost.clone(),
        };
        self.write_other(
            topics::DIAGNOSTICS,
            schemas::RECORDER_DIAGNOSTICS,
            (start_ns, 0),
            &diagnostics,
        )?;
        // Hand the buffer back so its allocation is reused.
        self.items = items;
        self.items.clear();
        self.received_ns.clear();
        self.epochs_flushed += 1;
        if self.chunk_per_epoch {
            self.writer.flush_chunk()?;
        }
        Ok(())
    }

    fn epoch_start_ns(&self, rel_sec: u64) -> u64 {
        let rel = rel_sec as i64;
        let seconds = match (self.time_base, self.tracker.offset_s()) {
            (TimeBase::Utc, Some(offset)) => offset + rel,
            _ => rel,
        };
        (seconds.max(0) as u64) * 1_000_000_000
    }

    fn assemble<'a>(&mut self, items: impl IntoIterator<Item = &'a Item>) {
        self.slots.clear();
        self.slot_index.clear();
        for item in items {
            let Item::Sensor(at, f) = item else { continue };
            let (e, at, c) = (f.element, *at, f.counter);
            match f.payload {
                Payload::KmxMag(raw) => self.slots.push(Slot::Kmx(e, at, c, raw)),
                Payload::KmxAcc(raw) => self.slots.push(Slot::KmxAcc(e, at, c, raw)),
                Payload::PniXy(xy) => {
                    if let Slot::Pni { xy: slot, .. } = self.slot(e, 0, at, c) {
                        *slot = Some(xy);
                    }
                }
                Payload::PniZ(z) => {
                    if let Slot::Pni { z: slot, .. } = self.slot(e, 0, at, c) {
                        *slot = Some(z);
                    }
                }
                Payload::XsensA {
                    vector,
                    x_bits,
                    y_high,
                } => {
                    if let Some(halves) = self.xsens_halves(e, at, c, vector) {
                        halves.a = Some((x_bits, y_high));
                    }
                }
                Payload::XsensB {
                    vector,
                    y_low,
                    z_bits,
                } => {
                    if let Some(halves) = self.xsens_halves(e, at, c, vector) {
                        halves.b = Some((y_low, z_bits));
                    }
                }
            }
        }
    }

    /// The halves of one Xsens vector of a sample.
    fn xsens_halves(
        &mut self,
        element: u8,
        at: u64,
        counter: u16,
        vector: XsensVector,
    ) -> Option<&mut Halves> {
        match self.slot(element, 1, at, counter) {
            Slot::Imu { accel, gyro, .. } => Some(if vector == XsensVector::Accel {
                accel
            } else {
                gyro
            }),
            _ => None,
        }
    }

    /// The PNI (group 0) or Xsens (group 1) slot of a sample, created on first use.
    fn slot(&mut self, element: u8, group: u64, at: u64, counter: u16) -> &mut Slot {
        let key = (at << 6) | (u64::from(element) << 1) | group;
        let index = *self.slot_index.entry(key).or_insert_with(|| {
            self.slots.push(if group == 0 {
                Slot::Pni {
                    element,
                    at,
                    counter,
                    xy: None,
                    z: None,
                }
            } else {
                Slot::Imu {
                    element,
                    at,
                    counter,
                    accel: Halves::default(),
                    gyro: Halves::default(),
                }
            });
            self.slots.len() - 1
        });
        &mut self.slots[index]
    }

    fn write_samples(&mut self, start_ns: u64) -> Result<(), Error> {
        let scales = self.array.scales;
        let g = scales.kmx_acc_g_per_count * scales.standard_gravity_mps2;
        let slots = std::mem::take(&mut self.slots);
        for slot in &slots {
            let (element, at, kind, complete) = match *slot {
                Slot::Kmx(e, at, ..) => (e, at, SensorKind::Kmx, true),
                Slot::KmxAcc(e, at, ..) => (e, at, SensorKind::KmxAcc, true),
                Slot::Pni {
                    element, at, xy, z, ..
                } => (element, at, SensorKind::Pni, xy.is_some() && z.is_some()),
                Slot::Imu {
                    element, at, accel, ..
                } => (element, at, SensorKind::Imu, accel.joined().is_some()),
            };
            // What the view is shown ahead counts when the file gets it.
            let books = self.route != Route::View;
            if books {
                self.loss.sample(element, at, kind, complete);
            }
            match *slot {
                Slot::Kmx(element, at, counter, raw) => {
                    let t = start_ns + at * self.period_ns;
                    let s = scales.kmx_mag_ut_per_count;
                    let m = MagneticField::new(
                        Timestamp::from_ns(t),
                        element,
                        counter,
                        raw.map(|v| f64::from(v) * s),
                        raw.map(i32::from),
                    );
                    self.write_sensor(element, SensorKind::Kmx, (t, at), &m)?;
                }
                Slot::KmxAcc(element, at, counter, raw) => {
                    let t = start_ns + at * self.period_ns;
                    let m = Acceleration {
                        timestamp: Timestamp::from_ns(t),
                        element,
                        counter,
                        x: f64::from(raw[0]) * g,
                        y: f64::from(raw[1]) * g,
                        z: f64::from(raw[2]) * g,
                    };
                    self.write_sensor(element, SensorKind::KmxAcc, (t, at), &m)?;
                }
                Slot::Pni {
                    element,
                    at,
                    counter,
                    xy: Some([x, y]),
                    z: Some(z),
                } => {
                    let t = start_ns + at * self.period_ns;
                    let s = scales.pni_mag_ut_per_count;
                    let m = MagneticField::new(
                        Timestamp::from_ns(t),
                        element,
                        counter,
                        [f64::from(x) * s, f64::from(y) * s, f64::from(z) * s],
                        [x, y, z],
                    );
                    self.write_sensor(element, SensorKind::Pni, (t, at), &m)?;
                }
                Slot::Pni { .. } => self.counters.incomplete_samples += u64::from(books),
                Slot::Imu {
                    element,
                    at,
                    counter,
                    accel,
                    gyro,
                } => {
                    let joined_gyro = gyro.joined();
                    if joined_gyro.is_none() && !gyro.is_empty() {
                        self.counters.incomplete_samples += u64::from(books);
                    }
                    let Some(a) = accel.joined() else {
                        self.counters.incomplete_samples += u64::from(books);
                        continue;
                    };
                    let t = start_ns + at * self.period_ns;
                    let vector = |v: [f32; 3]| Vector3 {
                        x: f64::from(v[0]),
                        y: f64::from(v[1]),
                        z: f64::from(v[2]),
                    };
                    let m = Imu {
                        timestamp: Timestamp::from_ns(t),
                        element,
                        counter,
                        accel: vector(a),
                        gyro: joined_gyro.map(vector),
                    };
                    self.write_sensor(element, SensorKind::Imu, (t, at), &m)?;
                }
            }
        }
        self.slots = slots;
        if self.route == Route::View {
            return Ok(());
        }
        self.loss.end_epoch();
        if self.loss.take_changed() {
            self.counters.samples_lost = self.loss.by_sensor();
        }
        Ok(())
    }

    fn write_gnss(&mut self, items: &[Item], start_ns: u64) -> Result<(), Error> {
        // One fix per stated time, the best sentence winning: GGA, then GNS, then RMC.
        let rank = |k: Option<SentenceKind>| match k {
            Some(SentenceKind::Gga) => 3,
            Some(SentenceKind::Gns) => 2,
            Some(SentenceKind::Rmc) => 1,
            _ => 0,
        };
        let utc_mode = self.time_base == TimeBase::Utc;
        let mut fixes: BTreeMap<u64, (u8, u64, LocationFix)> = BTreeMap::new();
        let mut velocities: BTreeMap<u64, (u64, GnssVelocity)> = BTreeMap::new();
        let mut last_stated: Option<u64> = None;
        for item in items {
            let Item::Nmea {
                at,
                sentence,
                info,
                utc_ns,
            } = item
            else {
                continue;
            };
            let arrival = start_ns + at * self.period_ns;
            let stated = match (utc_mode, utc_ns) {
                (true, Some(u)) => Some((*u).max(0) as u64),
                _ => None,
            };
            if stated.is_some() {
                last_stated = stated;
            }
            self.write_other(
                topics::GNSS_NMEA,
                schemas::NMEA_SENTENCE,
                (arrival, *at),
                &NmeaSentence {
                    timestamp: Timestamp::from_ns(arrival),
                    sentence: sentence.clone(),
                },
            )?;
            if let Some(fix) = info.fix {
                let t = stated.unwrap_or(arrival);
                let r = rank(info.kind);
                if fixes.get(&t).is_none_or(|(best, _, _)| r > *best) {
                    let message = LocationFix {
                        timestamp: Timestamp::from_ns(t),
                        frame_id: "gnss".to_owned(),
                        latitude: fix.latitude_deg,
                        longitude: fix.longitude_deg,
                        altitude: fix.altitude_m.unwrap_or(0.0),
                        position_covariance: [0.0; 9],
                        position_covariance_type: covariance_type::UNKNOWN,
                    };
                    fixes.insert(t, (r, *at, message));
                }
            }
            if let Some(v) = info.velocity {
                // VTG states no time: it belongs to the fix of the last timed sentence.
                let t = stated.or(last_stated).unwrap_or(arrival);
                velocities.entry(t).or_insert((
                    *at,
                    GnssVelocity {
                        timestamp: Timestamp::from_ns(t),
                        speed_mps: v.speed_mps,
                        course_deg: v.course_deg,
                    },
                ));
            }
        }
        for (t, (_, at, fix)) in fixes {
            self.write_other(topics::GNSS_FIX, schemas::LOCATION_FIX, (t, at), &fix)?;
        }
        for (t, (at, v)) in velocities {
            self.write_other(topics::GNSS_VELOCITY, schemas::GNSS_VELOCITY, (t, at), &v)?;
        }
        Ok(())
    }

    /// Epochs written so far (a new file may begin after any of them).
    pub fn epochs_flushed(&self) -> u64 {
        self.epochs_flushed
    }

    /// The size of the current file so far, bytes: closes the chunk and waits for the writer
    /// thread (to decide on `--split-size`).
    pub fn part_size_bytes(&mut self) -> Result<u64, Error> {
        Ok(self.writer.size_so_far()?)
    }

    /// First and last log time written into the current file, ns.
    pub fn part_time_span_ns(&self) -> Option<(u64, u64)> {
        self.writer.time_span_ns()
    }

    /// Goes on in a new file (part `part` of a split recording) after the epoch just
    /// written: the current file is finished with its `msas.recording` record and returned
    /// with its report; the new one starts with the `msas.array` record. Nothing buffered is
    /// lost or written twice: the next epoch goes into the new file.
    pub fn rollover(&mut self, mut writer: S, part: u32) -> Result<(S::Finished, Report), Error> {
        let mut entries = BTreeMap::new();
        entries.insert(ARRAY_METADATA_KEY.to_owned(), self.array.to_json());
        writer.metadata(ARRAY_METADATA, entries)?;
        let old = std::mem::replace(&mut self.writer, writer);
        self.sensor_channels.clear();
        self.other_channels.clear();
        let finished = close_part(
            old,
            &self.source,
            self.time_base,
            &self.counters,
            Some(part - 1),
        )?;
        for (topic, n) in &finished.1.topic_counts {
            *self.totals.entry(topic.clone()).or_insert(0) += n;
        }
        self.total_span_ns = merge_spans(self.total_span_ns, finished.1.time_span_ns);
        self.part = Some(part);
        Ok(finished)
    }

    /// Writes the last epoch, the `msas.recording` metadata and the summary section. The
    /// report's counts cover every file of a split recording.
    pub fn finish(mut self) -> Result<(S::Finished, Report), Error> {
        if !self.items.is_empty() || self.tracker.newest_counter() > 0 {
            let closed = self.tracker.close();
            self.flush_epoch(closed)?;
        }
        let Converter {
            writer,
            source,
            time_base,
            counters,
            mut totals,
            total_span_ns,
            part,
            ..
        } = self;
        let (sink, mut report) = close_part(writer, &source, time_base, &counters, part)?;
        for (topic, n) in &report.topic_counts {
            *totals.entry(topic.clone()).or_insert(0) += n;
        }
        report.time_span_ns = merge_spans(total_span_ns, report.time_span_ns);
        report.topic_counts = totals;
        Ok((sink, report))
    }
}

fn merge_spans(a: Option<(u64, u64)>, b: Option<(u64, u64)>) -> Option<(u64, u64)> {
    match (a, b) {
        (Some((a0, a1)), Some((b0, b1))) => Some((a0.min(b0), a1.max(b1))),
        (x, None) | (None, x) => x,
    }
}

/// Finishes one file: its `msas.recording` record (with `part` when split), the summary.
fn close_part<S: MessageSink>(
    mut writer: S,
    source: &str,
    time_base: TimeBase,
    counters: &Counters,
    part: Option<u32>,
) -> Result<(S::Finished, Report), Error> {
    let report = Report {
        source: source.to_owned(),
        time_base,
        topic_counts: writer.message_counts(),
        counters: counters.clone(),
        time_span_ns: writer.time_span_ns(),
    };
    let info = RecordingInfo {
        source: source.to_owned(),
        time_base,
        recorder_version: format!("msas-record {}", env!("CARGO_PKG_VERSION")),
        counts: report.metadata_counts(),
    };
    let mut entries = info.to_entries();
    if let Some(part) = part {
        entries.insert("part".to_owned(), part.to_string());
    }
    writer.metadata(msas_mcap::metadata::RECORDING_METADATA, entries)?;
    let sink = writer.finish()?;
    Ok((sink, report))
}

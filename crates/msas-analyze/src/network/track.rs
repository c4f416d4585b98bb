//! `msas-analyze track` (CONTRACT §8): a recording read on its own thread, its
//! magnetometers' samples made the tracker's inputs ([`FieldFront`], [`Reorder`]), GNSS
//! withheld where asked, and [`msas_track::tracker::Tracker`] run over them.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use msas_mcap::messages::LocationFix;
use msas_mcap::topics::{sensor_topic, SensorKind, GNSS_FIX, GNSS_VELOCITY};
use serde::{Deserialize, Serialize};

use super::map::Map;
use crate::core::calfile::{CalibrationFile, SensorCalibration};
use crate::core::geo::LatLon;
use crate::core::samples::open_recording;
use crate::error::{decode, Error, Result};
pub use msas_track::config::TrackerConfig;
pub use msas_track::tracker::*;

/// How GNSS is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GnssUse {
    /// Where the recording has it (but in the outages).
    All,
    /// Not at all.
    None,
}

/// What `track` is asked.
#[derive(Debug, Clone)]
pub struct TrackOptions {
    /// The recording.
    pub recording: PathBuf,
    /// MAPDIR.
    pub map: PathBuf,
    /// Calibration to apply.
    pub calibration: Option<PathBuf>,
    /// How GNSS is used.
    pub gnss: GnssUse,
    /// GNSS withheld in these spans, Unix s.
    pub outages: Vec<(f64, f64)>,
    /// Particles.
    pub particles: usize,
    /// Seed of the filter's random numbers.
    pub seed: u64,
    /// Track from this time only, Unix s (a cold start there).
    pub start_unix_s: Option<f64>,
    /// Up to this time, Unix s.
    pub end_unix_s: Option<f64>,
    /// The tracker's settings.
    pub config: TrackerConfig,
    /// The file they were read from (`--config`), if any.
    pub config_file: Option<PathBuf>,
}

impl TrackOptions {
    /// The defaults for a recording and a map.
    pub fn new(recording: PathBuf, map: PathBuf) -> Self {
        TrackOptions {
            recording,
            map,
            calibration: None,
            gnss: GnssUse::All,
            outages: Vec::new(),
            particles: 1000,
            seed: 1,
            start_unix_s: None,
            end_unix_s: None,
            config: TrackerConfig::default(),
            config_file: None,
        }
    }

    fn withheld(&self, t_s: f64) -> bool {
        self.gnss == GnssUse::None || self.outages.iter().any(|&(a, b)| (a..=b).contains(&t_s))
    }
}

/// The tracker's settings of a TOML file (`track --config`); the error names the file and
/// the key.
pub fn read_config(path: &Path) -> Result<TrackerConfig> {
    Ok(TrackerConfig::load(path)?)
}

/// What the tracker produced.
#[derive(Debug, Clone)]
pub struct Tracked {
    /// The rows.
    pub rows: Vec<Row>,
    /// The GNSS fixes withheld from the filter: time, Unix s, and position.
    pub withheld: Vec<(f64, LatLon)>,
    /// The GNSS fixes given to the filter (whether it used them or not), as `withheld`.
    pub given: Vec<(f64, LatLon)>,
    /// The field norm the sensors saw, µT: the mean over the bins of the median sensor's
    /// (None without bins). Far above the Earth's 25-66 µT, something else dominates the
    /// field (a DC traction current, steel beside the array) and the signatures drown.
    pub mean_field_ut: Option<f64>,
    /// Samples read.
    pub samples: u64,
    /// Seconds of recording tracked.
    pub span_s: f64,
    /// Global searches run.
    pub searches: usize,
    /// Their wall time, mean and longest, ms.
    pub search_ms: Option<(f64, f64)>,
    /// The index of the map's signatures' build time, ms.
    pub index_ms: Option<f64>,
    /// The distance travelled to the first lock, as the tracker tells it back from the speed
    /// then (`msas_track::tracker::TrackerCounts::first_lock_m`).
    pub first_lock_m: Option<f64>,
    /// GNSS fixes the filter used.
    pub used_fixes: usize,
    /// GNSS fixes not used because they lie farther than `gnss.off_network_m` from every
    /// track.
    pub off_network_fixes: usize,
    /// Seconds in which the field was too strong to be used (`field.strong_field_ut`).
    pub strong_field_s: f64,
    /// The settings the tracker ran with.
    pub config: TrackerConfig,
}

/// What a caller is told while the tracker runs (the live view, `track --foxglove`).
pub trait Watch {
    /// The recording's GNSS fix at `log_time_ns`, as the recording holds it, whether or not
    /// it was withheld from the filter.
    fn fix(&mut self, log_time_ns: u64, fix: &LocationFix) {
        let _ = (log_time_ns, fix);
    }
    /// A row of `track.csv`, as soon as the filter made it.
    fn row(&mut self, row: &Row) {
        let _ = row;
    }
}

/// Nobody watching.
impl Watch for () {}

/// Runs the tracker over a recording; `progress(share done 0-1)`.
pub fn track(options: &TrackOptions, progress: &mut dyn FnMut(f64)) -> Result<(Map, Tracked)> {
    track_watched(options, progress, &mut ())
}

/// [`track`], telling `watch` every fix and row as it goes.
pub fn track_watched(
    options: &TrackOptions,
    progress: &mut dyn FnMut(f64),
    watch: &mut dyn Watch,
) -> Result<(Map, Tracked)> {
    options.check()?;
    // A panic in the filter or one of its workers is a bug; the caller gets it as an error
    // that says so, not a half-tracked result.
    let run = std::panic::AssertUnwindSafe(|| track_unguarded(options, progress, watch));
    std::panic::catch_unwind(run).unwrap_or_else(|panic| {
        let what = (panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        Err(Error::Data(format!(
            "the tracker failed ({what}): a bug, please report it with the recording and the map"
        )))
    })
}

impl TrackOptions {
    /// Checks the numbers a caller gives (the command line's `--particles`,
    /// `--gnss-outage`, `--from-s`/`--to-s`).
    pub fn check(&self) -> Result<()> {
        if !(10..=100_000).contains(&self.particles) {
            return Err(Error::Input(format!(
                "--particles must be 10 to 100000, not {}",
                self.particles
            )));
        }
        if let Some((a, b)) =
            (self.outages.iter()).find(|(a, b)| !(a.is_finite() && b.is_finite() && a < b))
        {
            return Err(Error::Input(format!(
                "--gnss-outage must be START_S,END_S (Unix seconds, start before end), not {a},{b}"
            )));
        }
        if let (Some(a), Some(b)) = (self.start_unix_s, self.end_unix_s) {
            if a.is_nan() || b.is_nan() || a >= b {
                return Err(Error::Input(format!(
                    "--from-s {a} is not before --to-s {b}"
                )));
            }
        }
        Ok(())
    }
}

/// The time options given lie within the recording's span (`first_ns`-`last_ns`; `--to-s`
/// may lie past its end): a time outside it is an error naming the span, and one that reads as seconds since the start
/// (smaller than the recording is long) says what it would be in Unix seconds.
fn check_span(
    recording: &Path,
    (first_ns, last_ns): (u64, u64),
    times: [(&str, Option<f64>); 2],
) -> Result<()> {
    let (first_s, last_s) = (first_ns as f64 / 1e9, last_ns as f64 / 1e9);
    for (option, value) in times {
        let Some(t) = value else { continue };
        // A span may end past the recording's end (it then runs to the end), not start there.
        let inside = match option {
            "--to-s" => t > first_s,
            _ => (first_s..=last_s).contains(&t),
        };
        if inside {
            continue;
        }
        let hint = if (0.0..=last_s - first_s).contains(&t) {
            format!(
                "; the times are Unix seconds: {t} s after the start is {:.1}",
                first_s + t
            )
        } else {
            String::new()
        };
        return Err(Error::Input(format!(
            "{}: {option} {t} lies outside the recording, Unix {first_s:.1}-{last_s:.1} s ({:.1} s long){hint}",
            recording.display(),
            last_s - first_s
        )));
    }
    Ok(())
}

fn track_unguarded(
    options: &TrackOptions,
    progress: &mut dyn FnMut(f64),
    watch: &mut dyn Watch,
) -> Result<(Map, Tracked)> {
    let map = Map::load(&options.map)?;
    let mut recording = open_recording(&options.recording)?;
    let present = crate::core::samples::require_magnetometers(&recording, &options.recording)?;
    let array = recording.array_config()?.unwrap_or_default();
    let calibration = CalibrationFile::load_checked(options.calibration.as_deref(), &present)?;
    // Every name parses (Map::load checked it): no sensor takes another's column.
    let map_sensors = map.sensor_ids()?;
    let slot: HashMap<String, usize> = map_sensors
        .iter()
        .enumerate()
        .filter(|(_, s)| present.contains(s))
        .map(|(i, s)| (s.topic(), i))
        .collect();
    if slot.is_empty() {
        return Err(Error::Input(format!(
            "{}: none of the map's sensors ({}) is in the recording",
            options.recording.display(),
            map.file.sensors.join(", ")
        )));
    }
    let cal: Vec<Option<SensorCalibration>> = map_sensors
        .iter()
        .map(|s| calibration.as_ref().map(|c| c.sensor(*s)))
        .collect();
    let imu_topic = recording
        .elements(SensorKind::Imu)
        .first()
        .map(|&e| sensor_topic(e, SensorKind::Imu));
    let (first_ns, last_ns) = recording.time_span_ns().unwrap_or((0, 0));
    check_span(
        &options.recording,
        (first_ns, last_ns),
        [
            ("--from-s", options.start_unix_s),
            ("--to-s", options.end_unix_s),
        ],
    )?;
    let from_ns = options
        .start_unix_s
        .map_or(first_ns, |s| ((s * 1e9) as u64).max(first_ns));
    let to_ns = options
        .end_unix_s
        .map_or(last_ns.saturating_add(1), |s| (s * 1e9) as u64);
    if from_ns >= to_ns.min(last_ns) {
        return Err(Error::Input(format!(
            "{}: the times asked for ({:.1}-{:.1}) hold nothing of the recording ({:.1}-{:.1}, Unix s)",
            options.recording.display(),
            from_ns as f64 / 1e9,
            to_ns as f64 / 1e9,
            first_ns as f64 / 1e9,
            last_ns as f64 / 1e9
        )));
    }
    let mut topics: Vec<String> = slot.keys().cloned().collect();
    topics.push(GNSS_FIX.to_owned());
    topics.push(GNSS_VELOCITY.to_owned());
    topics.extend(imu_topic.clone());
    let mut tracker = Tracker::new(
        &map,
        &array,
        TrackerSetup {
            particles: options.particles,
            seed: options.seed,
            has_imu: imu_topic.is_some(),
            from_ns,
            to_ns,
            config: options.config,
        },
    )?;
    let mut rows = Vec::new();
    let mut withheld = Vec::new();
    let mut given = Vec::new();
    let span = (to_ns.min(last_ns) - from_ns).max(1) as f64;
    let mut last_progress = 0.0;

    let (sender, receiver) = std::sync::mpsc::sync_channel::<Vec<(u64, Event)>>(16);
    let reader = Reader {
        path: options.recording.clone(),
        topics: topics.clone(),
        from_ns,
        to_ns,
        slot: slot.clone(),
        imu_topic: imu_topic.clone(),
        front: FieldFront::new(&array, cal)?,
    };
    let read = std::thread::spawn(move || reader.run(&sender));
    let mut fresh = Vec::new();
    for (t, event) in receiver.iter().flatten() {
        let t_s = t as f64 / 1e9;
        let input = match event {
            Event::Fix(message) => {
                watch.fix(t, &message);
                let fix = LatLon::from(&*message);
                if options.withheld(t_s) {
                    withheld.push((t_s, fix));
                    None
                } else {
                    given.push((t_s, fix));
                    Some(Input::Fix { at: fix })
                }
            }
            Event::Speed(v) => (!options.withheld(t_s)).then_some(Input::Speed { speed_mps: v }),
            Event::Accel(a) => Some(Input::Accel { forward_mps2: a }),
            Event::Norm(k, norm) => Some(Input::Norm {
                sensor: k,
                norm_ut: norm,
            }),
        };
        if let Some(input) = input {
            tracker.push(t, input, &mut |row| fresh.push(row));
            for row in fresh.drain(..) {
                watch.row(&row);
                rows.push(row);
            }
        }
        let done = (t - from_ns) as f64 / span;
        if done - last_progress > 0.01 {
            progress(done.min(1.0));
            last_progress = done;
        }
    }
    read.join()
        .unwrap_or_else(|_| Err(Error::Data("the reading thread panicked".to_owned())))?;
    progress(1.0);
    let counts = tracker.counts();
    drop(tracker);
    Ok((
        map,
        Tracked {
            rows,
            withheld,
            given,
            mean_field_ut: counts.mean_field_ut,
            samples: counts.samples,
            span_s: span / 1e9,
            searches: counts.searches,
            search_ms: counts.search_ms,
            index_ms: counts.index_ms,
            first_lock_m: counts.first_lock_m,
            used_fixes: counts.used_fixes,
            off_network_fixes: counts.off_network_fixes,
            strong_field_s: counts.strong_field_s,
            config: options.config,
        },
    ))
}

/// What the reading thread hands over: a message's time and its content.
#[derive(Debug, Clone)]
enum Event {
    /// A sensor's calibrated field norm, low-passed ([`super::field`]), µT, at the time of
    /// the sample at the filter's centre.
    Norm(usize, f64),
    /// The IMU's forward specific force, m/s².
    Accel(f64),
    /// A GNSS fix, as the recording holds it.
    Fix(Box<LocationFix>),
    /// A GNSS speed, m/s.
    Speed(f64),
}

/// Reads and decodes the recording on its own thread, so that decompression and JSON
/// overlap the filter.
struct Reader {
    path: PathBuf,
    topics: Vec<String>,
    from_ns: u64,
    to_ns: u64,
    slot: HashMap<String, usize>,
    imu_topic: Option<String>,
    /// Each map sensor's calibration and low-pass.
    front: FieldFront,
}

#[derive(Deserialize)]
struct FieldOnly {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Deserialize)]
struct ImuOnly {
    accel: msas_mcap::messages::Vector3,
}

impl Reader {
    fn run(mut self, sender: &std::sync::mpsc::SyncSender<Vec<(u64, Event)>>) -> Result<()> {
        let recording = msas_mcap::Recording::open(&self.path)?;
        let refs: Vec<&str> = self.topics.iter().map(String::as_str).collect();
        let mut messages = recording.raw_messages_between(&refs, self.from_ns, self.to_ns)?;
        let path = self.path.as_path();
        // The filtered norms come a filter's delay after their time: every event waits
        // until nothing earlier can come, so that the filter gets them in time order.
        let mut order = Reorder::new(self.front.hold_ns());
        let mut batch = Vec::with_capacity(4096);
        while let Some(m) = messages.next_raw()? {
            let (t_ns, event) = match &**m.topic {
                GNSS_FIX => (m.log_time_ns, Event::Fix(Box::new(decode(path, &m)?))),
                GNSS_VELOCITY => {
                    let v: msas_mcap::messages::GnssVelocity = decode(path, &m)?;
                    (m.log_time_ns, Event::Speed(v.speed_mps))
                }
                topic if Some(topic) == self.imu_topic.as_deref() => {
                    let imu: ImuOnly = decode(path, &m)?;
                    (m.log_time_ns, Event::Accel(imu.accel.x))
                }
                topic => {
                    let Some(&k) = self.slot.get(topic) else {
                        continue;
                    };
                    // The recorder's messages by the scanner of their shape, the rest
                    // (and every error) by serde.
                    let b = match msas_mcap::messages::magnetic_axes(m.data) {
                        Some(b) => b,
                        None => {
                            let f: FieldOnly = decode(path, &m)?;
                            [f.x, f.y, f.z]
                        }
                    };
                    let Some((centre_ns, Input::Norm { norm_ut, .. })) =
                        self.front.push(k, m.log_time_ns, b)
                    else {
                        continue;
                    };
                    (centre_ns, Event::Norm(k, norm_ut))
                }
            };
            order.push(m.log_time_ns, t_ns, event, &mut |t, e| batch.push((t, e)));
            if batch.len() >= 4096 {
                if sender.send(std::mem::take(&mut batch)).is_err() {
                    return Ok(());
                }
                batch.reserve(4096);
            }
        }
        order.finish(&mut |t, e| batch.push((t, e)));
        if !batch.is_empty() {
            let _ = sender.send(batch);
        }
        Ok(())
    }
}

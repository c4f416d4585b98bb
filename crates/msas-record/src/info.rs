//! `msas-record info REC.mcap`: what a user checks first after a day on the train, from a
//! recording alone: its time span and time base, each sensor's sample count and losses, how
//! much of it GNSS covers and where (the first and last fix, the extent, the points where the
//! route heads back), and the recorder's final counts (the `msas.recording` metadata).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use msas_mcap::messages::LocationFix;
use msas_mcap::metadata::{RecordingInfo, TimeBase, RECORDING_METADATA};
use msas_mcap::topics::{parse_sensor_topic, sensor_key, GNSS_FIX, GNSS_VELOCITY};
use msas_mcap::Recording;
use serde::Serialize;

use crate::report::format_time;

/// One sensor's samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorCount {
    /// `e01/pni`, `e06/imu`, ….
    pub sensor: String,
    /// Its topic.
    pub topic: String,
    /// Samples in the file.
    pub samples: u64,
    /// Samples the recorder counted lost (a frame missing, a counter skipped).
    pub lost: u64,
    /// lost / (samples + lost).
    pub lost_share: f64,
}

/// How much of the recording GNSS covers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GnssCoverage {
    /// `/gnss/fix` messages.
    pub fixes: u64,
    /// `/gnss/velocity` messages.
    pub velocities: u64,
    /// Share of the recording's whole seconds with at least one fix.
    pub covered_share: f64,
    /// The longest stretch without a fix, s (from the start, between fixes, or to the end).
    pub longest_gap_s: f64,
    /// The first fix, the place to give `msas-analyze localize --start` and the like.
    pub first_fix: Option<Place>,
    /// The last fix.
    pub last_fix: Option<Place>,
    /// The fixes' extent: south-west and north-east corners.
    pub extent: Option<[Place; 2]>,
    /// Where the recording heads back: the farthest point of each leg before the route
    /// comes [`TURN_BACK_M`] back towards where the leg began (the ends of repeated runs),
    /// at most [`MAX_TURNS`].
    pub turns: Vec<Place>,
}

/// A fix's place and time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Place {
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Seconds since the recording's first message.
    pub t_s: f64,
}

/// How far a route must come back towards the start of its leg for the leg's farthest point
/// to count as a turn, m: more than a standing receiver wanders.
pub const TURN_BACK_M: f64 = 30.0;

/// Turns kept (a recording driving back and forth all day has hundreds).
pub const MAX_TURNS: usize = 1000;

/// Finds [`GnssCoverage::turns`] as the fixes come, in bounded memory.
#[derive(Debug, Default)]
struct Turns {
    anchor: Option<Place>,
    farthest: Option<(Place, f64)>,
    turns: Vec<Place>,
}

impl Turns {
    fn push(&mut self, p: Place) {
        let Some(anchor) = self.anchor else {
            self.anchor = Some(p);
            return;
        };
        let d = distance_m(anchor, p);
        match self.farthest {
            Some((_, far_m)) if d <= far_m - TURN_BACK_M => {
                if let Some((turn, _)) = self.farthest.take() {
                    if self.turns.len() < MAX_TURNS {
                        self.turns.push(turn);
                    }
                    self.anchor = Some(turn);
                    self.farthest = Some((p, distance_m(turn, p)));
                }
            }
            Some((_, far_m)) if d <= far_m => {}
            _ => self.farthest = Some((p, d)),
        }
    }
}

/// The distance between two places, m (a local plane: recordings span kilometres).
fn distance_m(a: Place, b: Place) -> f64 {
    let north = (b.lat - a.lat) * 111_132.0;
    let east = (b.lon - a.lon) * 111_320.0 * (0.5 * (a.lat + b.lat)).to_radians().cos();
    north.hypot(east)
}

/// What `info` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Info {
    /// The recording.
    pub path: String,
    /// First and last log time, ns.
    pub first_log_time_ns: Option<u64>,
    /// Last log time, ns.
    pub last_log_time_ns: Option<u64>,
    /// last − first, s.
    pub duration_s: f64,
    /// `utc` or `relative` (from the recorder's metadata; `unknown` without it).
    pub time_base: String,
    /// Where the recording came from (capture file or port).
    pub source: String,
    /// `msas-record <version>`.
    pub recorder_version: String,
    /// Per sensor, in topic order.
    pub sensors: Vec<SensorCount>,
    /// GNSS.
    pub gnss: GnssCoverage,
    /// Messages per topic, every topic.
    pub topics: BTreeMap<String, u64>,
    /// The recorder's final counts (`frames_decoded`, `lines_rejected`, `samples_lost`, …).
    pub counts: BTreeMap<String, u64>,
}

/// Reads what [`Info`] reports from a recording: the summary section and the metadata, and
/// one pass over the GNSS fixes.
pub fn info(path: &Path) -> Result<Info, msas_mcap::Error> {
    let mut recording = Recording::open(path)?;
    let meta = recording
        .metadata(RECORDING_METADATA)?
        .and_then(|entries| RecordingInfo::from_entries(&entries));
    let counts = meta.as_ref().map(|m| m.counts.clone()).unwrap_or_default();
    let span = recording.time_span_ns();
    let topics: BTreeMap<String, u64> = recording
        .topics()
        .into_iter()
        .map(|t| (t.topic, t.message_count))
        .collect();
    let sensors = topics
        .iter()
        .filter_map(|(topic, &samples)| {
            let (element, kind) = parse_sensor_topic(topic)?;
            let sensor = sensor_key(element, kind);
            let lost = counts
                .get(&format!("samples_lost.{sensor}"))
                .copied()
                .unwrap_or(0);
            let all = samples + lost;
            Some(SensorCount {
                sensor,
                topic: topic.clone(),
                samples,
                lost,
                lost_share: if all > 0 {
                    lost as f64 / all as f64
                } else {
                    0.0
                },
            })
        })
        .collect();
    let gnss = gnss_coverage(&recording, span, &topics)?;
    Ok(Info {
        path: path.display().to_string(),
        first_log_time_ns: span.map(|s| s.0),
        last_log_time_ns: span.map(|s| s.1),
        duration_s: span.map_or(0.0, |(a, b)| (b - a) as f64 / 1e9),
        time_base: meta
            .as_ref()
            .map_or("unknown", |m| m.time_base.as_str())
            .to_owned(),
        source: meta.as_ref().map(|m| m.source.clone()).unwrap_or_default(),
        recorder_version: meta
            .as_ref()
            .map(|m| m.recorder_version.clone())
            .unwrap_or_default(),
        sensors,
        gnss,
        topics,
        counts,
    })
}

fn gnss_coverage(
    recording: &Recording,
    span: Option<(u64, u64)>,
    topics: &BTreeMap<String, u64>,
) -> Result<GnssCoverage, msas_mcap::Error> {
    let fixes = topics.get(GNSS_FIX).copied().unwrap_or(0);
    let velocities = topics.get(GNSS_VELOCITY).copied().unwrap_or(0);
    let Some((first, last)) = span else {
        return Ok(GnssCoverage {
            fixes,
            velocities,
            covered_share: 0.0,
            longest_gap_s: 0.0,
            first_fix: None,
            last_fix: None,
            extent: None,
            turns: Vec::new(),
        });
    };
    // Seconds with a fix, counted as the fixes come in time order: nothing is sized by the
    // span, which one mis-dated message (a receiver's week rollover) can stretch to years.
    let seconds = (last - first) / 1_000_000_000 + 1;
    let (mut covered, mut last_second) = (0u64, None);
    let (mut previous, mut longest) = (first, 0u64);
    let (mut first_fix, mut last_fix, mut extent) = (None, None, None::<[Place; 2]>);
    let mut turns = Turns::default();
    if fixes > 0 {
        for m in recording.messages::<LocationFix>(&[GNSS_FIX])? {
            let m = m?;
            let t = m.log_time_ns;
            let (lat, lon) = (m.message.latitude, m.message.longitude);
            if lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0 {
                let place = Place {
                    lat,
                    lon,
                    t_s: t.saturating_sub(first) as f64 / 1e9,
                };
                first_fix.get_or_insert(place);
                last_fix = Some(place);
                turns.push(place);
                let [sw, ne] = extent.get_or_insert([place, place]);
                (sw.lat, sw.lon) = (sw.lat.min(lat), sw.lon.min(lon));
                (ne.lat, ne.lon) = (ne.lat.max(lat), ne.lon.max(lon));
            }
            let second = t.saturating_sub(first) / 1_000_000_000;
            if second < seconds && last_second != Some(second) {
                covered += 1;
                last_second = Some(second);
            }
            longest = longest.max(t.saturating_sub(previous));
            previous = t;
        }
    }
    longest = longest.max(last.saturating_sub(previous));
    Ok(GnssCoverage {
        fixes,
        velocities,
        covered_share: covered as f64 / seconds as f64,
        longest_gap_s: longest as f64 / 1e9,
        first_fix,
        last_fix,
        extent,
        turns: turns.turns,
    })
}

impl Info {
    /// The report for the terminal.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "{}", self.path);
        let base = TimeBase::parse(&self.time_base).unwrap_or(TimeBase::Relative);
        let when = |ns: Option<u64>| ns.map_or_else(|| "-".to_owned(), |t| format_time(t, base));
        let _ = writeln!(
            out,
            "  time        {} to {} ({:.1} s, time base {})",
            when(self.first_log_time_ns),
            when(self.last_log_time_ns),
            self.duration_s,
            self.time_base
        );
        if !self.source.is_empty() {
            let _ = writeln!(
                out,
                "  source      {} ({})",
                self.source, self.recorder_version
            );
        }
        let _ = writeln!(
            out,
            "  GNSS        {} fixes, {} velocities; {:.1} % of the seconds with a fix, longest gap {:.1} s",
            self.gnss.fixes,
            self.gnss.velocities,
            100.0 * self.gnss.covered_share,
            self.gnss.longest_gap_s
        );
        let at = |p: &Place| format!("{:.6},{:.6} at {:.1} s", p.lat, p.lon, p.t_s);
        if let (Some(a), Some(b)) = (&self.gnss.first_fix, &self.gnss.last_fix) {
            let _ = writeln!(out, "  first fix   {} (LAT,LON)", at(a));
            let _ = writeln!(out, "  last fix    {}", at(b));
        }
        if let Some([sw, ne]) = &self.gnss.extent {
            let _ = writeln!(
                out,
                "  extent      {:.6},{:.6} to {:.6},{:.6} (south-west to north-east)",
                sw.lat, sw.lon, ne.lat, ne.lon
            );
        }
        if !self.gnss.turns.is_empty() {
            const SHOWN: usize = 10;
            let _ = writeln!(
                out,
                "  turns       {} (where the route heads back: run ends for --start/--end)",
                self.gnss.turns.len()
            );
            for p in self.gnss.turns.iter().take(SHOWN) {
                let _ = writeln!(out, "              {}", at(p));
            }
            if self.gnss.turns.len() > SHOWN {
                let _ = writeln!(
                    out,
                    "              … {} more in --json",
                    self.gnss.turns.len() - SHOWN
                );
            }
        }
        let _ = writeln!(
            out,
            "\n  {:<12} {:>10} {:>8} {:>8}",
            "sensor", "samples", "lost", "lost %"
        );
        for s in &self.sensors {
            let _ = writeln!(
                out,
                "  {:<12} {:>10} {:>8} {:>8.3}",
                s.sensor,
                s.samples,
                s.lost,
                100.0 * s.lost_share
            );
        }
        if !self.counts.is_empty() {
            let _ = writeln!(out, "\n  recorder's final counts");
            for (key, n) in &self.counts {
                if key.starts_with("samples_lost.") || key.ends_with("log_time_ns") {
                    continue;
                }
                let _ = writeln!(out, "  {key:<28} {n:>12}");
            }
        }
        out
    }
}

//! The magnetometers of a recording and the one streaming pass over their samples that every
//! analysis makes: a time window, the calibration applied, and what each sensor delivered of
//! it, so that a sensor that fell silent is a warning rather than a hole in a result.

use msas_mcap::Recording;

use super::calfile::{CalibrationFile, SensorCalibration};
use super::kinds::{Family, SensorId};
use crate::error::{Error, Result};

/// Every magnetometer with data, PNI first, by element.
pub fn magnetometers(recording: &Recording) -> Vec<SensorId> {
    let mut out = Vec::new();
    for family in Family::ALL {
        for element in recording.elements(family.kind()) {
            out.push(SensorId { element, family });
        }
    }
    out
}

/// The part of a `msas.MagneticField` message the analyses need; the other fields are
/// skipped while parsing, not built.
#[derive(Debug, serde::Deserialize)]
struct FieldOnly {
    x: f64,
    y: f64,
    z: f64,
}

/// What one pass reads.
#[derive(Debug, Clone, Copy)]
pub struct Pass<'a> {
    /// The sensors, in the order `visit` numbers them.
    pub sensors: &'a [SensorId],
    /// Log times `[from, to)`, ns; the whole recording when `None`.
    pub window_ns: Option<(u64, u64)>,
    /// Applied to every sample before `visit` sees it.
    pub calibration: Option<&'a CalibrationFile>,
    /// The sample period, ns (to tell how many samples the window should hold).
    pub period_ns: u64,
}

/// What each sensor delivered of a pass.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Samples read, per sensor.
    pub samples: Vec<u64>,
    /// Samples a sensor sending at every SYNC delivers in the window.
    pub expected: u64,
}

impl Coverage {
    /// Share of the expected samples that sensor `i` delivered, 0 to 1.
    pub fn share(&self, i: usize) -> f64 {
        if self.expected == 0 {
            return 1.0;
        }
        (self.samples[i] as f64 / self.expected as f64).min(1.0)
    }

    /// A warning for every sensor that delivered less than `min_share` of the window, in
    /// the words `what` (say "run 3") gives.
    pub fn warnings(&self, sensors: &[SensorId], min_share: f64, what: &str) -> Vec<String> {
        (0..sensors.len())
            .filter(|&i| self.share(i) < min_share)
            .map(|i| {
                format!(
                    "{}: {} of {} samples in {what} ({:.0} %)",
                    sensors[i].key(),
                    self.samples[i],
                    self.expected,
                    100.0 * self.share(i)
                )
            })
            .collect()
    }
}

/// The magnetometers' messages of a raw pass decoded: each message of a sensor's topic to
/// that sensor's number and its calibrated field; messages of other topics are the caller's.
/// Looks each message up by its channel (a table filled as channels first appear), not by
/// its topic's name.
#[derive(Debug)]
pub struct SampleDecoder {
    topics: Vec<String>,
    cal: Vec<Option<SensorCalibration>>,
    /// Per channel id: not seen yet (`None`), or the sensor it carries (`Some(None)`: none).
    by_channel: Vec<Option<Option<usize>>>,
}

impl SampleDecoder {
    /// A decoder for `sensors` (numbered in that order), with `calibration` applied.
    pub fn new(sensors: &[SensorId], calibration: Option<&CalibrationFile>) -> Self {
        SampleDecoder {
            topics: sensors.iter().map(|s| s.topic()).collect(),
            cal: (sensors.iter())
                .map(|s| calibration.map(|c| c.sensor(*s)))
                .collect(),
            by_channel: Vec::new(),
        }
    }

    /// The sensors' topics, in their order.
    pub fn topics(&self) -> &[String] {
        &self.topics
    }

    /// The sensor whose sample `m` is, `None` for a message of another topic.
    pub fn sensor_of(&mut self, m: &msas_mcap::RawMessage<'_>) -> Option<usize> {
        let id = usize::from(m.channel_id);
        if id >= self.by_channel.len() {
            self.by_channel.resize(id + 1, None);
        }
        *self.by_channel[id]
            .get_or_insert_with(|| self.topics.iter().position(|t| **t == **m.topic))
    }

    /// Sensor `sensor`'s field in `m`, µT, calibrated.
    pub fn field(
        &self,
        path: &std::path::Path,
        sensor: usize,
        m: &msas_mcap::RawMessage<'_>,
    ) -> Result<[f64; 3]> {
        // The recorder's messages read by the scanner of their shape; anything else (and
        // every error) by serde.
        let b = match msas_mcap::messages::magnetic_axes(m.data) {
            Some(b) => b,
            None => {
                let f: FieldOnly = serde_json::from_slice(m.data).map_err(|e| {
                    Error::Data(format!(
                        "{}: message on {} at {} ns: {e}",
                        path.display(),
                        m.topic,
                        m.log_time_ns
                    ))
                })?;
                [f.x, f.y, f.z]
            }
        };
        Ok(match self.cal.get(sensor) {
            Some(Some(c)) => c.apply(b),
            _ => b,
        })
    }
}

/// One pass over the samples of `pass.sensors` in time order: `visit(sensor index, log time
/// ns, field µT)` with the calibration applied. `progress` gets the number of messages read
/// so far. The chunks are decompressed once, whatever the number of sensors.
pub fn for_each_sample(
    recording: &Recording,
    pass: &Pass<'_>,
    progress: &mut dyn FnMut(u64),
    visit: &mut dyn FnMut(usize, u64, [f64; 3]),
) -> Result<Coverage> {
    let mut decoder = SampleDecoder::new(pass.sensors, pass.calibration);
    let refs: Vec<&str> = decoder.topics().iter().map(String::as_str).collect();
    let (from, to) = match pass.window_ns {
        Some(w) => w,
        None => recording
            .time_span_ns()
            .map_or((0, 0), |(a, b)| (a, b.saturating_add(1))),
    };
    let mut samples = vec![0u64; pass.sensors.len()];
    let mut read = 0u64;
    let path = recording.path();
    let mut messages = recording.raw_messages_between(&refs, from, to)?;
    while let Some(m) = messages.next_raw()? {
        let Some(i) = decoder.sensor_of(&m) else {
            return Err(Error::Data(format!("unexpected topic {}", m.topic)));
        };
        visit(i, m.log_time_ns, decoder.field(path, i, &m)?);
        samples[i] += 1;
        read += 1;
        if read.is_multiple_of(65_536) {
            progress(read);
        }
    }
    progress(read);
    let expected = if to > from && pass.period_ns > 0 {
        (to - from).div_ceil(pass.period_ns)
    } else {
        0
    };
    Ok(Coverage { samples, expected })
}

/// Runs `work` on the two halves of `items` in two threads, each with its own handle on the
/// recording at `path` (so each decompresses what it reads); `progress` gets the messages
/// both have read so far. A panicking thread is an error.
pub fn in_two_threads<I: Sync, T: Send>(
    path: &std::path::Path,
    items: &[I],
    work: impl Fn(&mut Recording, &[I], &mut dyn FnMut(u64)) -> Result<T> + Sync,
    progress: &mut dyn FnMut(u64),
) -> Result<(T, T)> {
    use std::sync::atomic::{AtomicU64, Ordering};
    let (first, second) = items.split_at(items.len().div_ceil(2));
    let read = AtomicU64::new(0);
    let run = |part: &[I], report: &mut dyn FnMut(u64)| -> Result<T> {
        let mut recording = Recording::open(path)?;
        let mut last = 0;
        work(&mut recording, part, &mut |n| {
            read.fetch_add(n.saturating_sub(last), Ordering::Relaxed);
            last = n;
            report(read.load(Ordering::Relaxed));
        })
    };
    let (a, b) = std::thread::scope(|scope| {
        let handle = scope.spawn(|| run(second, &mut |_| {}));
        let a = run(first, progress);
        let b = handle.join().unwrap_or_else(|_| {
            Err(Error::Data(format!(
                "a thread reading {} panicked",
                path.display()
            )))
        });
        (a, b)
    });
    progress(read.load(Ordering::Relaxed));
    Ok((a?, b?))
}

/// The magnetometers of a recording; an error naming it when it has none.
pub fn require_magnetometers(
    recording: &msas_mcap::Recording,
    path: &std::path::Path,
) -> crate::error::Result<Vec<SensorId>> {
    let sensors = magnetometers(recording);
    if sensors.is_empty() {
        return Err(crate::error::Error::Data(format!(
            "{}: no magnetometer data (no /msas/eNN/pni or /msas/eNN/kmx messages)",
            path.display()
        )));
    }
    Ok(sensors)
}

/// Opens a recording for an analysis: an MCAP file that `msas-record` wrote, with messages.
/// Anything else is refused with the reason (an empty file, one without MSAS topics).
pub fn open_recording(path: &std::path::Path) -> crate::error::Result<msas_mcap::Recording> {
    let recording = msas_mcap::Recording::open(path)?;
    let topics = recording.topics();
    let messages: u64 = topics.iter().map(|t| t.message_count).sum();
    if messages == 0 {
        return Err(crate::error::Error::Data(format!(
            "{} is an empty recording (no messages)",
            path.display()
        )));
    }
    if !topics
        .iter()
        .any(|t| t.topic.starts_with("/msas/") || t.topic.starts_with("/gnss/"))
    {
        return Err(crate::error::Error::Data(format!(
            "{} holds no MSAS topics (nothing on /msas/… or /gnss/…): not a recording of msas-record",
            path.display()
        )));
    }
    Ok(recording)
}

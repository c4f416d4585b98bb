//! The magnetometers of a recording and one streaming pass over their samples.

use std::collections::HashMap;

use msas_mcap::messages::MagneticField;
use msas_mcap::topics::{sensor_key, sensor_topic, SensorKind};
use msas_mcap::Recording;

use crate::error::{Error, Result};

/// A magnetometer family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// PNI RM3100.
    Pni,
    /// Kionix KMX62.
    Kmx,
}

impl Family {
    /// `pni` or `kmx`.
    pub fn name(self) -> &'static str {
        match self {
            Family::Pni => "pni",
            Family::Kmx => "kmx",
        }
    }

    fn kind(self) -> SensorKind {
        match self {
            Family::Pni => SensorKind::Pni,
            Family::Kmx => SensorKind::Kmx,
        }
    }
}

/// One magnetometer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SensorId {
    /// Element number.
    pub element: u8,
    /// Family.
    pub family: Family,
}

impl SensorId {
    /// `eNN/pni` or `eNN/kmx`, as in `calibration.json`.
    pub fn key(self) -> String {
        sensor_key(self.element, self.family.kind())
    }

    /// Its topic.
    pub fn topic(self) -> String {
        sensor_topic(self.element, self.family.kind())
    }

    /// Parses a key.
    pub fn parse(key: &str) -> Option<Self> {
        let (e, family) = key.strip_prefix('e')?.split_once('/')?;
        if e.len() != 2 {
            return None;
        }
        let element: u8 = e.parse().ok()?;
        let family = match family {
            "pni" => Family::Pni,
            "kmx" => Family::Kmx,
            _ => return None,
        };
        (element >= 1).then_some(SensorId { element, family })
    }
}

/// Every magnetometer with data, PNI first, by element.
pub fn magnetometers(recording: &Recording) -> Vec<SensorId> {
    let mut out = Vec::new();
    for family in [Family::Pni, Family::Kmx] {
        for element in recording.elements(family.kind()) {
            out.push(SensorId { element, family });
        }
    }
    out
}

/// One pass over the samples of `sensors` in time order: `visit(sensor index, log time ns,
/// field µT)`. `progress` gets the number of messages read so far.
pub fn for_each_sample(
    recording: &Recording,
    sensors: &[SensorId],
    progress: &mut dyn FnMut(u64),
    visit: &mut dyn FnMut(usize, u64, [f64; 3]),
) -> Result<()> {
    let topics: Vec<String> = sensors.iter().map(|s| s.topic()).collect();
    let index: HashMap<&str, usize> = topics
        .iter()
        .enumerate()
        .map(|(i, t)| (t.as_str(), i))
        .collect();
    let refs: Vec<&str> = topics.iter().map(String::as_str).collect();
    let mut read = 0u64;
    for message in recording.messages::<MagneticField>(&refs)? {
        let m = message?;
        let Some(&i) = index.get(&*m.topic) else {
            return Err(Error::Data(format!("unexpected topic {}", m.topic)));
        };
        visit(i, m.log_time_ns, m.message.field_ut());
        read += 1;
        if read.is_multiple_of(65_536) {
            progress(read);
        }
    }
    progress(read);
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        let s = SensorId {
            element: 7,
            family: Family::Kmx,
        };
        assert_eq!(s.key(), "e07/kmx");
        assert_eq!(s.topic(), "/msas/e07/kmx");
        assert_eq!(SensorId::parse("e07/kmx"), Some(s));
        for bad in ["e7/kmx", "e07/imu", "07/pni", "e00/pni", "e07"] {
            assert_eq!(SensorId::parse(bad), None, "{bad}");
        }
    }
}

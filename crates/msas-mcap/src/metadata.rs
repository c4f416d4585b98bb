//! The metadata records of an MSAS recording (CONTRACT §5).

use std::collections::BTreeMap;

/// Name of the record that holds the array configuration.
pub const ARRAY_METADATA: &str = "msas.array";
/// Key, in [`ARRAY_METADATA`], of the configuration as JSON text (`schemas/msas.ArrayConfig.json`).
pub const ARRAY_METADATA_KEY: &str = "json";
/// Name of the record that describes the recording.
pub const RECORDING_METADATA: &str = "msas.recording";

/// Which clock the log times of a recording follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeBase {
    /// UTC from the GNSS receiver's NMEA time, nanoseconds since the Unix epoch.
    Utc,
    /// No GNSS time in the capture: nanoseconds since the first epoch of the capture.
    Relative,
}

impl TimeBase {
    /// The value written in the `time_base` key.
    pub fn as_str(self) -> &'static str {
        match self {
            TimeBase::Utc => "utc",
            TimeBase::Relative => "relative",
        }
    }

    /// Parses the `time_base` value.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "utc" => Some(TimeBase::Utc),
            "relative" => Some(TimeBase::Relative),
            _ => None,
        }
    }
}

/// What the `msas.recording` record says: where the data came from and what the recorder saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingInfo {
    /// The capture file or serial port.
    pub source: String,
    /// The clock of the log times.
    pub time_base: TimeBase,
    /// `msas-record <version>`.
    pub recorder_version: String,
    /// Final counts (`frames_decoded`, `lines_rejected`, `rejected.<reason>`, …).
    pub counts: BTreeMap<String, u64>,
}

impl RecordingInfo {
    /// The record's string entries: `source`, `time_base`, `recorder_version` and one key per
    /// count.
    pub fn to_entries(&self) -> BTreeMap<String, String> {
        let mut entries = BTreeMap::new();
        entries.insert("source".to_owned(), self.source.clone());
        entries.insert("time_base".to_owned(), self.time_base.as_str().to_owned());
        entries.insert("recorder_version".to_owned(), self.recorder_version.clone());
        for (key, value) in &self.counts {
            entries.insert(key.clone(), value.to_string());
        }
        entries
    }

    /// Reads the record back; `None` when a required key is missing.
    pub fn from_entries(entries: &BTreeMap<String, String>) -> Option<Self> {
        let counts = entries
            .iter()
            .filter_map(|(k, v)| Some((k.clone(), v.parse::<u64>().ok()?)))
            .collect();
        Some(RecordingInfo {
            source: entries.get("source")?.clone(),
            time_base: TimeBase::parse(entries.get("time_base")?)?,
            recorder_version: entries.get("recorder_version")?.clone(),
            counts,
        })
    }
}

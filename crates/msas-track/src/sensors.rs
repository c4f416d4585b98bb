//! The names of the sensors a map holds: magnetometer families and sensors (element and
//! family), parsed from and written as the recording's keys (`e07/kmx`) and topics.

use std::fmt;

use msas_mcap::topics::{sensor_key, sensor_topic, SensorKind};
use serde::Serialize;

/// A magnetometer family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// PNI RM3100.
    Pni,
    /// Kionix KMX62.
    Kmx,
}

impl Family {
    /// Both, PNI first (the order of every table).
    pub const ALL: [Family; 2] = [Family::Pni, Family::Kmx];

    /// `pni` or `kmx`.
    pub fn name(self) -> &'static str {
        match self {
            Family::Pni => "pni",
            Family::Kmx => "kmx",
        }
    }

    /// White noise of one sample, µT, per axis: the "noise level" of thesis Table 2.1
    /// (±20 nT RM3100, ±500 nT KMX62), taken as 1 σ.
    pub fn noise_ut(self) -> f64 {
        match self {
            Family::Pni => 0.020,
            Family::Kmx => 0.500,
        }
    }

    /// The recording's sensor kind.
    pub fn kind(self) -> SensorKind {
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

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_keys_round_trip_and_bad_ones_are_refused() {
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

//! The array configuration (CONTRACT §4): geometry, scales and rates of one MSAS, as the
//! recorder decodes it, the simulator encodes it and the recording stores it.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::Scales;

const NANOS_PER_SEC: u64 = 1_000_000_000;

/// Why an array configuration is refused.
#[derive(Debug, thiserror::Error)]
pub enum ArrayError {
    /// Not the JSON of a configuration.
    #[error("{context}")]
    Json {
        /// Which text or file.
        context: String,
        /// What serde_json said.
        #[source]
        source: serde_json::Error,
    },
    /// The configuration is inconsistent.
    #[error("invalid array configuration: {0}")]
    Invalid(String),
    /// The file cannot be read.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
}

type Result<T> = std::result::Result<T, ArrayError>;

/// One array's configuration, as in `schemas/array.default.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArrayConfig {
    /// Number of elements, numbered 1..=elements from left to right.
    pub elements: u8,
    /// Lateral position of each element along the pole, metres, element 1 first.
    pub lateral_positions_m: Vec<f64>,
    /// Element that carries the Xsens IMU, if any.
    pub imu_element: Option<u8>,
    /// SYNC rate, Hz.
    pub sync_hz: u32,
    /// Traction-current fundamental, Hz.
    pub traction_hz: f64,
    /// Count-to-unit scales.
    pub scales: Scales,
}

impl Default for ArrayConfig {
    /// The shipped default: 11 elements from −1.0 m to +1.0 m, IMU on element 6, 200 Hz,
    /// 16.7 Hz traction current, the datasheet scales of CONTRACT §2.
    fn default() -> Self {
        ArrayConfig {
            elements: 11,
            lateral_positions_m: (0..11)
                .map(|i| f64::from(i - 5) * 0.2)
                .map(round6)
                .collect(),
            imu_element: Some(6),
            sync_hz: 200,
            traction_hz: 16.7,
            scales: Scales::default(),
        }
    }
}

fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

impl ArrayConfig {
    /// Parses and validates a configuration from JSON text.
    pub fn from_json(text: &str) -> Result<Self> {
        let config: ArrayConfig =
            serde_json::from_str(text).map_err(|source| ArrayError::Json {
                context: "array configuration".to_owned(),
                source,
            })?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| ArrayError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_json(&text).map_err(|e| match e {
            ArrayError::Json { source, .. } => ArrayError::Json {
                context: format!("{}", path.display()),
                source,
            },
            ArrayError::Invalid(reason) => {
                ArrayError::Invalid(format!("{}: {reason}", path.display()))
            }
            other => other,
        })
    }

    /// The configuration as pretty JSON (as written into the `msas.array` metadata record).
    pub fn to_json(&self) -> String {
        // Serialising plain numbers, strings and vectors cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks the invariants the recorder and the analysis rely on.
    pub fn validate(&self) -> Result<()> {
        let fail = |reason: String| Err(ArrayError::Invalid(reason));
        if self.elements == 0 || self.elements > 31 {
            return fail(format!(
                "elements must be 1 to 31 (5 identifier bits), not {}",
                self.elements
            ));
        }
        if self.lateral_positions_m.len() != usize::from(self.elements) {
            return fail(format!(
                "{} lateral positions given for {} elements",
                self.lateral_positions_m.len(),
                self.elements
            ));
        }
        if self.lateral_positions_m.iter().any(|p| !p.is_finite()) {
            return fail("lateral positions must be finite numbers".to_owned());
        }
        if let Some(imu) = self.imu_element {
            if imu == 0 || imu > self.elements {
                return fail(format!(
                    "imu_element {imu} is not an element of 1..={}",
                    self.elements
                ));
            }
        }
        if self.sync_hz == 0 || !NANOS_PER_SEC.is_multiple_of(u64::from(self.sync_hz)) {
            return fail(format!(
                "sync_hz {} must divide 1e9 so that sample times fall on whole nanoseconds",
                self.sync_hz
            ));
        }
        if !(self.traction_hz.is_finite() && self.traction_hz > 0.0) {
            return fail(format!(
                "traction_hz must be positive, not {}",
                self.traction_hz
            ));
        }
        let s = &self.scales;
        for (name, v) in [
            ("kmx_mag_ut_per_count", s.kmx_mag_ut_per_count),
            ("kmx_acc_g_per_count", s.kmx_acc_g_per_count),
            ("pni_mag_ut_per_count", s.pni_mag_ut_per_count),
            ("standard_gravity_mps2", s.standard_gravity_mps2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return fail(format!("scale {name} must be positive, not {v}"));
            }
        }
        Ok(())
    }

    /// Time between two samples, nanoseconds (5 000 000 at 200 Hz).
    pub fn sample_period_ns(&self) -> u64 {
        NANOS_PER_SEC / u64::from(self.sync_hz.max(1))
    }

    /// Lateral position of an element, metres, if it is part of the array.
    pub fn lateral_position_m(&self, element: u8) -> Option<f64> {
        let index = usize::from(element).checked_sub(1)?;
        self.lateral_positions_m.get(index).copied()
    }

    /// Whether an element number belongs to this array.
    pub fn has_element(&self, element: u8) -> bool {
        (1..=self.elements).contains(&element)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_default_file_is_the_default() {
        let parsed =
            ArrayConfig::from_json(include_str!("../../../schemas/array.default.json")).unwrap();
        assert_eq!(parsed, ArrayConfig::default());
        assert_eq!(parsed.sample_period_ns(), 5_000_000);
        assert_eq!(parsed.lateral_position_m(1), Some(-1.0));
        assert_eq!(parsed.lateral_position_m(11), Some(1.0));
        assert_eq!(parsed.lateral_position_m(12), None);
    }

    #[test]
    fn inconsistent_configurations_are_refused_with_the_reason() {
        let check = |edit: fn(&mut ArrayConfig), expect: &str| {
            let mut c = ArrayConfig::default();
            edit(&mut c);
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains(expect), "{err:?} does not say {expect:?}");
        };
        check(|c| c.elements = 0, "elements must be 1 to 31");
        check(
            |c| c.elements = 10,
            "11 lateral positions given for 10 elements",
        );
        check(|c| c.imu_element = Some(12), "imu_element 12");
        check(|c| c.sync_hz = 300, "sync_hz 300");
        check(|c| c.traction_hz = 0.0, "traction_hz");
        check(
            |c| c.scales.pni_mag_ut_per_count = -1.0,
            "pni_mag_ut_per_count",
        );
    }

    #[test]
    fn unknown_keys_are_refused() {
        let err = ArrayConfig::from_json(r#"{"elements": 1, "colour": 3}"#).unwrap_err();
        let source = std::error::Error::source(&err).map(|s| s.to_string());
        assert!(source.unwrap_or_default().contains("colour"), "{err:?}");
    }
}

//! `calibration.json` (CONTRACT §6): per sensor `A` (row-major) and `b`, applied as
//! m_real = A·m_sensor + b, with fit statistics beside them. Every analysis takes one with
//! `--calibration` and applies it on load.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::sensors::SensorId;

/// One sensor's calibration and how good it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorCalibration {
    /// Row-major 3×3 matrix.
    #[serde(rename = "A")]
    pub a: [[f64; 3]; 3],
    /// Offset, µT.
    pub b: [f64; 3],
    /// Fit statistics (absent in a hand-written file).
    #[serde(flatten)]
    pub stats: BTreeMap<String, serde_json::Value>,
}

impl SensorCalibration {
    /// The identity calibration.
    pub fn identity() -> Self {
        SensorCalibration {
            a: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            b: [0.0; 3],
            stats: BTreeMap::new(),
        }
    }

    /// m_real = A·m + b.
    pub fn apply(&self, m: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| {
            self.a[i][0] * m[0] + self.a[i][1] * m[1] + self.a[i][2] * m[2] + self.b[i]
        })
    }
}

/// A whole `calibration.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationFile {
    /// One entry per sensor, keyed `eNN/pni` … `eNN/kmx`.
    pub sensors: BTreeMap<String, SensorCalibration>,
    /// Everything else the file holds (method, poses, analyses).
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

impl CalibrationFile {
    /// Reads and checks a calibration file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file: CalibrationFile = serde_json::from_str(&text).map_err(|e| {
            Error::Input(format!(
                "{}: not a calibration file ({e}); expected {{\"sensors\": {{\"e01/pni\": {{\"A\": [[…],[…],[…]], \"b\": […]}}, …}}}}",
                path.display()
            ))
        })?;
        for (key, s) in &file.sensors {
            if SensorId::parse(key).is_none() {
                return Err(Error::Input(format!(
                    "{}: sensor {key:?} is not of the form eNN/pni or eNN/kmx",
                    path.display()
                )));
            }
            let finite = s.a.iter().flatten().chain(&s.b).all(|v| v.is_finite());
            if !finite {
                return Err(Error::Input(format!(
                    "{}: sensor {key} has a non-finite A or b",
                    path.display()
                )));
            }
        }
        if file.sensors.is_empty() {
            return Err(Error::Input(format!("{}: names no sensor", path.display())));
        }
        Ok(file)
    }

    /// Checks that every sensor the file names is in the recording.
    pub fn check_against(&self, present: &[SensorId], path: &Path) -> Result<()> {
        let missing: Vec<&str> = self
            .sensors
            .keys()
            .filter(|k| !present.iter().any(|s| s.key() == **k))
            .map(String::as_str)
            .collect();
        if missing.is_empty() {
            Ok(())
        } else {
            Err(Error::Input(format!(
                "{}: calibrates {} which the recording does not have",
                path.display(),
                missing.join(", ")
            )))
        }
    }

    /// The calibration `--calibration` names, if any, loaded and checked against the
    /// recording's sensors.
    pub fn load_checked(path: Option<&Path>, present: &[SensorId]) -> Result<Option<Self>> {
        let Some(path) = path else {
            return Ok(None);
        };
        let file = CalibrationFile::load(path)?;
        file.check_against(present, path)?;
        Ok(Some(file))
    }

    /// The calibration of a sensor; the identity when the file does not name it.
    pub fn sensor(&self, id: SensorId) -> SensorCalibration {
        self.sensors
            .get(&id.key())
            .cloned()
            .unwrap_or_else(SensorCalibration::identity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calibration.json");
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    #[test]
    fn a_calibration_is_applied_as_a_times_m_plus_b() {
        let (_d, path) = write(
            r#"{"sensors": {"e01/pni": {"A": [[1,0,0],[0,2,0],[0,0,1]], "b": [1,2,3], "poses_used": 42}}}"#,
        );
        let file = CalibrationFile::load(&path).unwrap();
        let id = SensorId::parse("e01/pni").unwrap();
        assert_eq!(file.sensor(id).apply([1.0, 1.0, 1.0]), [2.0, 4.0, 4.0]);
        assert_eq!(file.sensors["e01/pni"].stats["poses_used"], 42);
        let other = SensorId::parse("e02/kmx").unwrap();
        assert_eq!(file.sensor(other).apply([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);
        assert!(file.check_against(&[id], &path).is_ok());
        let err = file.check_against(&[other], &path).unwrap_err().to_string();
        assert!(
            err.contains("calibrates e01/pni which the recording does not have"),
            "{err}"
        );
    }

    #[test]
    fn malformed_files_are_refused_with_the_reason() {
        for (text, expect) in [
            ("[1, 2]", "not a calibration file"),
            (
                r#"{"sensors": {"e01/pni": {"A": [[1,0],[0,1]], "b": [0,0,0]}}}"#,
                "not a calibration file",
            ),
            (
                r#"{"sensors": {"pni1": {"A": [[1,0,0],[0,1,0],[0,0,1]], "b": [0,0,0]}}}"#,
                "not of the form",
            ),
            (r#"{"sensors": {}}"#, "names no sensor"),
        ] {
            let (_d, path) = write(text);
            let err = CalibrationFile::load(&path).unwrap_err().to_string();
            assert!(err.contains(expect), "{text}: {err}");
        }
    }
}

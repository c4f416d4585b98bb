//! The message types of CONTRACT §5, as serde structs whose JSON validates against the schema
//! files in `schemas/`.

use serde::{Deserialize, Serialize};

/// Nanoseconds in one second.
pub const NANOS_PER_SEC: u64 = 1_000_000_000;

/// A point in time as Foxglove writes it: whole seconds and nanoseconds.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Timestamp {
    /// Whole seconds (since the Unix epoch, or since the start of a relative recording).
    pub sec: u64,
    /// Nanoseconds within the second, 0..1e9.
    pub nsec: u32,
}

impl Timestamp {
    /// The timestamp of a time in nanoseconds.
    ///
    /// ```
    /// # use msas_mcap::messages::Timestamp;
    /// let t = Timestamp::from_ns(1_565_000_000_005_000_000);
    /// assert_eq!((t.sec, t.nsec), (1_565_000_000, 5_000_000));
    /// assert_eq!(t.as_ns(), 1_565_000_000_005_000_000);
    /// ```
    pub fn from_ns(time_ns: u64) -> Self {
        Timestamp {
            sec: time_ns / NANOS_PER_SEC,
            // The remainder is below 1e9 and so fits.
            nsec: (time_ns % NANOS_PER_SEC) as u32,
        }
    }

    /// The same time in nanoseconds.
    pub fn as_ns(self) -> u64 {
        self.sec * NANOS_PER_SEC + u64::from(self.nsec)
    }
}

/// Three components along the sensor's X, Y, Z axes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// X component.
    pub x: f64,
    /// Y component.
    pub y: f64,
    /// Z component.
    pub z: f64,
}

/// One magnetometer sample, `msas.MagneticField` (topics `/msas/eNN/pni`, `/msas/eNN/kmx`).
/// Recordings written before `norm` existed still read: their norm is computed from the axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "MagneticFieldFile")]
pub struct MagneticField {
    /// Sample time.
    pub timestamp: Timestamp,
    /// Element number, 1..=N.
    pub element: u8,
    /// The 16-bit sample counter as sent.
    pub counter: u16,
    /// X axis, µT, scaled, not calibrated.
    pub x: f64,
    /// Y axis, µT.
    pub y: f64,
    /// Z axis, µT.
    pub z: f64,
    /// |B| = √(x² + y² + z²), µT (what a plot of the field shows first).
    pub norm: f64,
    /// X, Y, Z in counts.
    pub raw: [i32; 3],
}

/// [`MagneticField`] as a file holds it: `norm` may be missing (older recordings).
#[derive(Deserialize)]
struct MagneticFieldFile {
    timestamp: Timestamp,
    element: u8,
    counter: u16,
    x: f64,
    y: f64,
    z: f64,
    norm: Option<f64>,
    raw: [i32; 3],
}

impl From<MagneticFieldFile> for MagneticField {
    fn from(f: MagneticFieldFile) -> Self {
        let mut m = MagneticField::new(f.timestamp, f.element, f.counter, [f.x, f.y, f.z], f.raw);
        if let Some(norm) = f.norm {
            m.norm = norm;
        }
        m
    }
}

impl MagneticField {
    /// A sample of the field `[x, y, z]`, µT, with its norm.
    pub fn new(
        timestamp: Timestamp,
        element: u8,
        counter: u16,
        [x, y, z]: [f64; 3],
        raw: [i32; 3],
    ) -> Self {
        MagneticField {
            timestamp,
            element,
            counter,
            x,
            y,
            z,
            norm: (x * x + y * y + z * z).sqrt(),
            raw,
        }
    }

    /// The field as a vector, µT.
    pub fn field_ut(&self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
}

/// One KMX62 accelerometer sample, `msas.Acceleration` (topic `/msas/eNN/kmx_acc`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Acceleration {
    /// Sample time.
    pub timestamp: Timestamp,
    /// Element number.
    pub element: u8,
    /// The 16-bit sample counter as sent.
    pub counter: u16,
    /// X axis, m/s².
    pub x: f64,
    /// Y axis, m/s².
    pub y: f64,
    /// Z axis, m/s².
    pub z: f64,
}

/// One Xsens sample, `msas.Imu` (topic `/msas/eNN/imu` of the IMU element).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    /// Sample time.
    pub timestamp: Timestamp,
    /// Element number.
    pub element: u8,
    /// The 16-bit sample counter as sent.
    pub counter: u16,
    /// Acceleration, m/s².
    pub accel: Vector3,
    /// Angular rate, rad/s, when the firmware sends it; absent from the message otherwise
    /// (older recordings wrote null, which reads the same).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro: Option<Vector3>,
}

/// Foxglove's position covariance types.
pub mod covariance_type {
    /// Unknown covariance (the array is then all zeros).
    pub const UNKNOWN: u8 = 0;
    /// Approximated covariance.
    pub const APPROXIMATED: u8 = 1;
}

/// A GNSS fix, exactly `foxglove.LocationFix` (topic `/gnss/fix`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocationFix {
    /// Time of the fix.
    pub timestamp: Timestamp,
    /// Frame of the antenna.
    pub frame_id: String,
    /// Latitude, degrees, north positive.
    pub latitude: f64,
    /// Longitude, degrees, east positive.
    pub longitude: f64,
    /// Altitude above mean sea level, metres (0 when the sentence has none).
    pub altitude: f64,
    /// ENU position covariance, m², row-major.
    pub position_covariance: [f64; 9],
    /// One of [`covariance_type`].
    pub position_covariance_type: u8,
}

/// The tracker's estimate, `msas.TrackEstimate` (topic `/msas/track`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackEstimate {
    /// Time of the estimate.
    pub timestamp: Timestamp,
    /// The track, empty while the filter cannot yet tell.
    pub track_id: String,
    /// Along the (most probable) track, m.
    pub along_m: f64,
    /// Signed speed, m/s: negative while the train moves backwards relative to its
    /// orientation on the track.
    pub speed_mps: f64,
    /// 1-σ along-track uncertainty, m.
    pub sigma_m: f64,
    /// What the filter knows: `tracking`, `standstill`, `searching` or `lost`.
    pub status: String,
}

/// GNSS speed and course over ground, `msas.GnssVelocity` (topic `/gnss/velocity`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GnssVelocity {
    /// Time of the fix the sentence states.
    pub timestamp: Timestamp,
    /// Speed over ground, m/s.
    pub speed_mps: f64,
    /// Course over ground, degrees from true north, when known; absent from the message
    /// otherwise (older recordings wrote null, which reads the same).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub course_deg: Option<f64>,
}

/// One NMEA sentence with a valid checksum, `msas.NmeaSentence` (topic `/gnss/nmea`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NmeaSentence {
    /// Estimated arrival time.
    pub timestamp: Timestamp,
    /// The sentence, `$` to checksum.
    pub sentence: String,
}

/// A CAN frame kept raw, `msas.CanFrame` (topic `/msas/can/raw`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CanFrame {
    /// Estimated arrival time.
    pub timestamp: Timestamp,
    /// CAN identifier.
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// Remote frame.
    pub remote: bool,
    /// Data length code.
    pub dlc: u8,
    /// Payload, lower-case hex.
    pub data: String,
}

/// Cumulative recorder statistics, `msas.RecorderDiagnostics` (topic `/msas/diagnostics`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecorderDiagnostics {
    /// Epoch start time.
    pub timestamp: Timestamp,
    /// CAN frames decoded into samples.
    pub frames_decoded: u64,
    /// CAN frames kept raw.
    pub frames_raw: u64,
    /// Input lines rejected, all reasons.
    pub lines_rejected: u64,
    /// NMEA sentences with a wrong checksum (also counted in `lines_rejected`).
    pub nmea_checksum_errors: u64,
    /// Samples missing a frame.
    pub incomplete_samples: u64,
    /// Sample counters skipped.
    pub counter_gaps: u64,
    /// RST pulses missed.
    pub missed_rst: u64,
    /// Samples not written, all sensors: a sensor's sample with a frame missing, whether its
    /// other frames came or not, and every sample of a skipped counter.
    #[serde(default)]
    pub samples_lost: u64,
    /// The same per sensor (`e01/pni`, `e01/kmx`, `e01/kmx_acc`, `e06/imu`), for every sensor
    /// the capture holds.
    #[serde(default)]
    pub samples_lost_by_sensor: std::collections::BTreeMap<String, u64>,
}

/// Foxglove's log levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
pub enum LogLevel {
    /// Informational.
    Info = 2,
    /// Something the user should look at.
    Warning = 3,
    /// Data were lost.
    Error = 4,
}

/// A human-readable log line, exactly `foxglove.Log` (topic `/msas/log`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Log {
    /// When it happened, on the recording's time base.
    pub timestamp: Timestamp,
    /// Foxglove log level (2 info, 3 warning, 4 error).
    pub level: u8,
    /// The message.
    pub message: String,
    /// The component that wrote it (`msas-record`).
    pub name: String,
    /// Source file (empty).
    pub file: String,
    /// Source line (0).
    pub line: u32,
}

impl Log {
    /// A log line from the recorder.
    pub fn new(time_ns: u64, level: LogLevel, message: impl Into<String>) -> Self {
        Log {
            timestamp: Timestamp::from_ns(time_ns),
            level: level as u8,
            message: message.into(),
            name: "msas-record".to_owned(),
            file: String::new(),
            line: 0,
        }
    }
}

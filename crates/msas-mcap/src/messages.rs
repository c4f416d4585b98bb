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

/// The `x`, `y`, `z` of a `msas.MagneticField` message's JSON, read by a scanner of the
/// plain shape the recorder writes (an object of numbers, nested objects and arrays of
/// numbers, keys without escapes) without building the rest: a reader of millions of
/// samples spends most of its time in a general parser otherwise. Gives `None` for anything
/// else (a string value, an escape, a key twice, a missing axis, JSON that is not valid),
/// for the caller to hand to `serde_json`, which then gives the same values or the error: a
/// value given is bit for bit the one `serde_json` gives.
pub fn magnetic_axes(json: &[u8]) -> Option<[f64; 3]> {
    recorder_axes(json).or_else(|| scanned_axes(json))
}

/// The axes of a message exactly as this crate's [`MagneticField`] serialises (its fields in
/// order, no space): literal keys compared, every number checked, nothing else looked for.
/// The fields that are integers are read as such: a fraction there fails the literal after
/// it, and the general scanner takes the message.
fn recorder_axes(json: &[u8]) -> Option<[f64; 3]> {
    let mut scan = Scan { s: json, i: 0 };
    scan.literal(br#"{"timestamp":{"sec":"#)?;
    scan.integer()?;
    scan.literal(br#","nsec":"#)?;
    scan.integer()?;
    scan.literal(br#"},"element":"#)?;
    scan.integer()?;
    scan.literal(br#","counter":"#)?;
    scan.integer()?;
    scan.literal(br#","x":"#)?;
    let x = scan.number()?;
    scan.literal(br#","y":"#)?;
    let y = scan.number()?;
    scan.literal(br#","z":"#)?;
    let z = scan.number()?;
    scan.literal(br#","norm":"#)?;
    scan.number()?;
    scan.literal(br#","raw":["#)?;
    scan.integer()?;
    scan.literal(b",")?;
    scan.integer()?;
    scan.literal(b",")?;
    scan.integer()?;
    scan.literal(b"]}")?;
    if scan.i != json.len() {
        return None;
    }
    Some([json_f64(x)?, json_f64(y)?, json_f64(z)?])
}

/// The axes of a message of any plain shape (see [`magnetic_axes`]).
fn scanned_axes(json: &[u8]) -> Option<[f64; 3]> {
    let mut scan = Scan { s: json, i: 0 };
    let mut axes = [None; 3];
    scan.ws();
    scan.eat(b'{')?;
    scan.ws();
    if scan.peek()? != b'}' {
        loop {
            let key = scan.key()?;
            scan.ws();
            scan.eat(b':')?;
            scan.ws();
            let axis = match key {
                b"x" => Some(0),
                b"y" => Some(1),
                b"z" => Some(2),
                _ => None,
            };
            match axis {
                Some(a) => {
                    let number = scan.number()?;
                    if axes[a].is_some() {
                        return None;
                    }
                    axes[a] = Some(json_f64(number)?);
                }
                None => scan.value(1)?,
            }
            scan.ws();
            match scan.next()? {
                b',' => scan.ws(),
                b'}' => break,
                _ => return None,
            }
        }
    } else {
        scan.i += 1;
    }
    scan.ws();
    if scan.i != json.len() {
        return None;
    }
    Some([axes[0]?, axes[1]?, axes[2]?])
}

/// A JSON number's value as `serde_json` (with `float_roundtrip`) gives it: correctly
/// rounded (the tests check the two agree bit for bit). Lexical's parser takes the bytes as
/// they are, with no UTF-8 check of text the scanner has seen to be digits.
fn json_f64(number: &[u8]) -> Option<f64> {
    lexical_core::parse(number).ok()
}

/// How many ASCII digits `bytes` starts with, eight bytes at a time (a number's end found
/// without a branch per digit, whose misprediction would cost more than the scan).
fn digit_run(bytes: &[u8]) -> usize {
    const HIGH: u64 = 0x8080_8080_8080_8080;
    let mut n = 0;
    while let Some(word) = bytes.get(n..n + 8) {
        let x = u64::from_le_bytes(word.try_into().unwrap_or([0; 8]));
        // Per byte, its high bit: set in `below` when the byte (its high bit cleared) is
        // under '0', in `above` when it is over '9', in `x` when it is not ASCII.
        let below = !((x | HIGH) - 0x3030_3030_3030_3030);
        let above = (x & !HIGH) + 0x4646_4646_4646_4646;
        let other = (below | above | x) & HIGH;
        if other != 0 {
            return n + (other.trailing_zeros() / 8) as usize;
        }
        n += 8;
    }
    n + bytes[n..].iter().take_while(|c| c.is_ascii_digit()).count()
}

/// The deepest nesting [`magnetic_axes`] follows (a message's timestamp is one level down).
const SCAN_DEPTH: usize = 8;

/// A cursor over JSON bytes for [`magnetic_axes`].
struct Scan<'a> {
    s: &'a [u8],
    i: usize,
}

impl<'a> Scan<'a> {
    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }

    fn next(&mut self) -> Option<u8> {
        let c = self.peek()?;
        self.i += 1;
        Some(c)
    }

    fn eat(&mut self, c: u8) -> Option<()> {
        (self.next()? == c).then_some(())
    }

    fn literal(&mut self, text: &[u8]) -> Option<()> {
        let end = self.i + text.len();
        (self.s.get(self.i..end)? == text).then(|| self.i = end)
    }

    fn ws(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t' | b'\n' | b'\r')) {
            self.i += 1;
        }
    }

    /// A key of printable ASCII without escapes, its bytes between the quotes.
    fn key(&mut self) -> Option<&'a [u8]> {
        self.eat(b'"')?;
        let rest = self.s.get(self.i..)?;
        let end = rest
            .iter()
            .position(|&c| c == b'"' || c == b'\\' || !(0x20..0x7f).contains(&c))?;
        if rest[end] != b'"' {
            return None;
        }
        self.i += end + 1;
        rest.get(..end)
    }

    /// A JSON integer (a number with neither fraction nor exponent), its bytes.
    fn integer(&mut self) -> Option<&'a [u8]> {
        let rest = self.s.get(self.i..)?;
        let sign = usize::from(rest.first() == Some(&b'-'));
        let n = match rest.get(sign)? {
            b'0' => sign + 1,
            b'1'..=b'9' => sign + 1 + digit_run(rest.get(sign + 1..)?),
            _ => return None,
        };
        self.i += n;
        rest.get(..n)
    }

    /// A JSON number (RFC 8259's grammar), its bytes.
    fn number(&mut self) -> Option<&'a [u8]> {
        let rest = self.s.get(self.i..)?;
        let digits = |from: usize| from + digit_run(rest.get(from..).unwrap_or_default());
        let mut n = usize::from(rest.first() == Some(&b'-'));
        match rest.get(n)? {
            b'0' => n += 1,
            b'1'..=b'9' => n = digits(n + 1),
            _ => return None,
        }
        if rest.get(n) == Some(&b'.') {
            let end = digits(n + 1);
            if end == n + 1 {
                return None;
            }
            n = end;
        }
        if matches!(rest.get(n), Some(b'e' | b'E')) {
            n += 1;
            if matches!(rest.get(n), Some(b'+' | b'-')) {
                n += 1;
            }
            let end = digits(n);
            if end == n {
                return None;
            }
            n = end;
        }
        self.i += n;
        rest.get(..n)
    }

    /// A value skipped: a number, or an object or array of such values.
    fn value(&mut self, depth: usize) -> Option<()> {
        if depth > SCAN_DEPTH {
            return None;
        }
        match self.peek()? {
            b'{' => {
                self.i += 1;
                self.ws();
                if self.peek()? == b'}' {
                    self.i += 1;
                    return Some(());
                }
                loop {
                    self.key()?;
                    self.ws();
                    self.eat(b':')?;
                    self.ws();
                    self.value(depth + 1)?;
                    self.ws();
                    match self.next()? {
                        b',' => self.ws(),
                        b'}' => return Some(()),
                        _ => return None,
                    }
                }
            }
            b'[' => {
                self.i += 1;
                self.ws();
                if self.peek()? == b']' {
                    self.i += 1;
                    return Some(());
                }
                loop {
                    self.value(depth + 1)?;
                    self.ws();
                    match self.next()? {
                        b',' => self.ws(),
                        b']' => return Some(()),
                        _ => return None,
                    }
                }
            }
            _ => self.number().map(|_| ()),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod axes_tests {
    use super::*;

    #[derive(Deserialize)]
    struct Axes {
        x: f64,
        y: f64,
        z: f64,
    }

    fn by_serde(json: &str) -> Option<[f64; 3]> {
        serde_json::from_str::<Axes>(json)
            .ok()
            .map(|a| [a.x, a.y, a.z])
    }

    fn bits(v: Option<[f64; 3]>) -> Option<[u64; 3]> {
        v.map(|a| a.map(f64::to_bits))
    }

    #[test]
    fn a_digit_run_ends_at_the_first_byte_that_is_no_digit() {
        for text in [
            "",
            "7",
            "0123456789",
            "12345678",
            "123456789012345678901,",
            "12a4",
        ] {
            for c in 0u8..=255 {
                let mut bytes = text.as_bytes().to_vec();
                bytes.push(c);
                bytes.extend_from_slice(b"99999999");
                let expected = bytes.iter().take_while(|c| c.is_ascii_digit()).count();
                assert_eq!(digit_run(&bytes), expected, "{bytes:?}");
            }
        }
    }

    #[test]
    fn the_recorders_messages_give_serdes_values_bit_for_bit() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for k in 0..20_000u64 {
            let r = next();
            // Values of every magnitude, sign and representation (integers too).
            let v = |r: u64| match r % 5 {
                0 => (r as i64 as f64) * 1e-15,
                1 => ((r >> 11) as f64) / 7.0 - 3e5,
                2 => f64::from_bits(r >> 2) % 1e6,
                3 => -((r % 1000) as f64),
                _ => (r % 97) as f64 * 0.01 - 0.0,
            };
            let m = MagneticField::new(
                Timestamp::from_ns(k * 5_000_000),
                (k % 11 + 1) as u8,
                (k % 65_536) as u16,
                [v(r), v(next()), v(next())],
                [r as i32, -(k as i32), 0],
            );
            let json = serde_json::to_string(&m).unwrap();
            let fast = magnetic_axes(json.as_bytes());
            assert!(recorder_axes(json.as_bytes()).is_some(), "{json}");
            assert_eq!(bits(scanned_axes(json.as_bytes())), bits(fast), "{json}");
            assert_eq!(bits(fast), bits(by_serde(&json)), "{json}");
            assert_eq!(fast.unwrap(), [m.x, m.y, m.z]);
        }
    }

    #[test]
    fn other_shapes_are_left_to_serde_and_nothing_invalid_is_accepted() {
        // Read by the scanner, as serde reads them.
        for json in [
            r#"{"x":1,"y":-0,"z":2.5e-3}"#,
            r#" { "z" : 1E+2 , "q" : [ ] , "y" : 0.1 , "x" : {"a":[1,[2]]} } "#,
            r#"{"a":{},"x":-0.0,"y":12345678901234567890123,"z":1}"#,
            // The recorder's shape with a fraction where it writes integers.
            r#"{"timestamp":{"sec":1,"nsec":0.5},"element":1,"counter":1e2,"x":1.0,"y":2.0,"z":3.0,"norm":4.0,"raw":[1,-2,3]}"#,
        ] {
            let fast = magnetic_axes(json.as_bytes());
            assert_eq!(bits(fast), bits(by_serde(json)), "{json}");
        }
        // Not valid JSON, or not a field: refused, as serde refuses them.
        for json in [
            "",
            "{",
            r#"{"x":1,"y":2}"#,
            r#"{"x":1,"y":2,"z":3,"x":4}"#,
            r#"{"x":1,"y":2,"z":3}x"#,
            r#"{"x":01,"y":2,"z":3}"#,
            r#"{"x":1.,"y":2,"z":3}"#,
            r#"{"x":1,"y":2,"z":3,}"#,
            r#"{"x":"1","y":2,"z":3}"#,
            r#"{"x":1,"y":2,"z":3,"raw":[1,2,]}"#,
            r#"{"x":NaN,"y":2,"z":3}"#,
            r#"{"timestamp":{"sec":01,"nsec":0},"element":1,"counter":1,"x":1.0,"y":2.0,"z":3.0,"norm":4.0,"raw":[1,2,3]}"#,
            r#"{"timestamp":{"sec":1,"nsec":0},"element":1,"counter":1,"x":1.0,"y":2.0,"z":3.0,"norm":4.0,"raw":[1,2,-]}"#,
        ] {
            assert_eq!(magnetic_axes(json.as_bytes()), None, "{json}");
            assert_eq!(by_serde(json), None, "{json}");
        }
        // Valid, but of a shape left to serde: None here, serde's value there.
        for json in [
            r#"{"x":1,"y":2,"z":3,"frame":"a"}"#,
            r#"{"\u0078":1,"y":2,"z":3}"#,
            r#"{"x":1,"y":2,"z":3,"ok":true,"n":null}"#,
            // serde reads a struct from an array of its fields too.
            r#"[1,2,3]"#,
        ] {
            assert_eq!(magnetic_axes(json.as_bytes()), None, "{json}");
            assert!(by_serde(json).is_some(), "{json}");
        }
    }
}

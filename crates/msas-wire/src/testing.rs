//! A deterministic test-pattern capture: the controller's byte stream for a chosen span of
//! time, with chosen faults, whose every value follows from its element and sample index.
//! Tests and benchmarks compare what the recorder decoded against [`value`], the independent
//! truth. (The physical simulator `msas-sim` builds realistic captures on the same encoder.)

use std::ops::Range;

use crate::can::msg;
use crate::encode::{self, ElementSample};
use crate::nmea::{nmea_angle, nmea_date, nmea_time, with_checksum};

/// What a generated line is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tag {
    /// A sensor frame.
    Frame {
        /// Element.
        element: u8,
        /// Message id.
        msg: u8,
        /// Sample index since the start of the first second (truth time = start + index × 5 ms).
        index: u64,
    },
    /// An NMEA sentence for this second.
    Nmea {
        /// Seconds since the start.
        second: u64,
    },
}

/// The pattern's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Pattern {
    /// UTC second of the first PPS.
    pub start_utc_s: i64,
    /// Length, seconds.
    pub seconds: u64,
    /// SYNC rate, Hz.
    pub sync_hz: u32,
    /// Elements that send.
    pub elements: Vec<u8>,
    /// The IMU element (sends Xsens acceleration).
    pub imu_element: Option<u8>,
    /// Samples of the first second that happened before the capture began.
    pub first_counter: u16,
    /// Seconds whose RST pulse did not arrive (the counter runs on).
    pub missed_rst: Vec<u64>,
    /// Whether the receiver sends NMEA at all.
    pub gnss: bool,
    /// Seconds during which no NMEA arrives.
    pub gnss_outage: Range<u64>,
    /// NMEA of a second arrives after the frames of this counter.
    pub nmea_after_counter: u16,
    /// Whether elements also send KMX62 accelerometer frames (msg 2).
    pub kmx_acc: bool,
    /// Whether the IMU element also sends angular rates (msgs 7, 8).
    pub gyro: bool,
}

impl Default for Pattern {
    fn default() -> Self {
        Pattern {
            start_utc_s: 1_565_006_400, // 2019-08-05 12:00:00 UTC
            seconds: 5,
            sync_hz: 200,
            elements: (1..=11).collect(),
            imu_element: Some(6),
            first_counter: 0,
            missed_rst: Vec::new(),
            gnss: true,
            gnss_outage: 0..0,
            nmea_after_counter: 40,
            kmx_acc: false,
            gyro: false,
        }
    }
}

/// The counts a frame of the pattern carries: a function of element, message and sample index
/// that exercises signs and the full width of every field.
pub fn value(element: u8, message: u8, index: u64) -> [i32; 3] {
    let i = index as i64;
    let e = i64::from(element);
    let wave = |period: i64, amplitude: i64, phase: i64| {
        let p = (i + phase).rem_euclid(period);
        // A triangle wave, exact in integers.
        let half = period / 2;
        let t = if p < half { p } else { period - p };
        (t * 2 * amplitude / half - amplitude) as i32
    };
    match message {
        msg::KMX_MAG => [
            wave(400, 30_000, e * 7),
            wave(300, 20_000, e * 11),
            wave(500, 32_000, e),
        ],
        msg::KMX_ACC => [
            wave(200, 16_000, e),
            wave(240, 1_000, 0),
            wave(100, 16_384, e),
        ],
        msg::PNI_XY | msg::PNI_Z => [
            wave(800, 8_000_000, e * 13),
            wave(600, 1_900, e * 3),
            wave(1_000, 2_000_000, e * 5),
        ],
        _ => [
            wave(200, 9_000, e),
            wave(260, 12_000, 5),
            wave(320, 3_000, e * 2),
        ],
    }
}

/// The Xsens acceleration of a sample, m/s².
pub fn xsens_value(index: u64) -> [f32; 3] {
    let [x, y, z] = value(6, msg::XSENS_ACC_A, index);
    [
        x as f32 / 1000.0,
        y as f32 / 1000.0 - 9.81,
        z as f32 / 1000.0,
    ]
}

/// The Xsens angular rate of a sample, rad/s.
pub fn gyro_value(index: u64) -> [f32; 3] {
    let [x, y, z] = value(6, msg::XSENS_GYRO_A, index);
    [x as f32 / 1e5, y as f32 / 1e5, z as f32 / 1e5]
}

fn sample_of(p: &Pattern, element: u8, index: u64) -> ElementSample {
    let v3 = |m| {
        let [x, y, z] = value(element, m, index);
        [x as i16, y as i16, z as i16]
    };
    let imu = p.imu_element == Some(element);
    ElementSample {
        kmx_mag: Some(v3(msg::KMX_MAG)),
        kmx_acc: p.kmx_acc.then(|| v3(msg::KMX_ACC)),
        pni: Some(value(element, msg::PNI_XY, index)),
        xsens_accel: imu.then(|| xsens_value(index)),
        xsens_gyro: (imu && p.gyro).then(|| gyro_value(index)),
    }
}

/// The NMEA sentences the receiver sends for second `second` (RMC, VTG, GGA).
pub fn nmea_for(p: &Pattern, second: u64) -> Vec<String> {
    let utc = p.start_utc_s + second as i64;
    let date_days = utc.div_euclid(86_400);
    let tod_ns = utc.rem_euclid(86_400) * 1_000_000_000;
    let time = nmea_time(tod_ns);
    let date = nmea_date(date_days);
    // 10 m/s north-east from Braunschweig, 1e-4 degrees a second.
    let lat = nmea_angle(52.3 + second as f64 * 1e-4, true);
    let lon = nmea_angle(10.5 + second as f64 * 1e-4, false);
    vec![
        with_checksum(&format!(
            "GPRMC,{time},A,{lat},{lon},19.438,45.0,{date},,,A"
        )),
        with_checksum("GPVTG,45.0,T,,M,19.438,N,36.000,K,A"),
        with_checksum(&format!(
            "GPGGA,{time},{lat},{lon},1,09,0.9,75.0,M,46.0,M,,"
        )),
    ]
}

/// Generates the capture, calling `emit` with every line (without line end) and its tag.
pub fn generate(p: &Pattern, mut emit: impl FnMut(&str, Tag)) {
    let hz = u64::from(p.sync_hz);
    let mut counter: u64 = u64::from(p.first_counter);
    for second in 0..p.seconds {
        if second > 0 && !p.missed_rst.contains(&second) {
            counter = 0;
        }
        let first = if second == 0 {
            u64::from(p.first_counter)
        } else {
            0
        };
        for sub in first..hz {
            let index = second * hz + sub;
            for &element in &p.elements {
                let sample = sample_of(p, element, index);
                for (m, line) in encode::element_lines(element, counter as u16, &sample) {
                    emit(
                        &line,
                        Tag::Frame {
                            element,
                            msg: m,
                            index,
                        },
                    );
                }
            }
            let nmea_due = p.gnss
                && !p.gnss_outage.contains(&second)
                && sub == u64::from(p.nmea_after_counter).max(first);
            if nmea_due {
                for sentence in nmea_for(p, second) {
                    emit(&sentence, Tag::Nmea { second });
                }
            }
            counter += 1;
        }
    }
}

/// The capture as bytes, lines ended by CR (frames) and CR LF (NMEA) as the controller sends.
pub fn capture_bytes(p: &Pattern) -> Vec<u8> {
    let mut out = Vec::new();
    generate(p, |line, tag| {
        out.extend_from_slice(line.as_bytes());
        out.extend_from_slice(match tag {
            Tag::Frame { .. } => b"\r",
            Tag::Nmea { .. } => b"\r\n",
        });
    });
    out
}

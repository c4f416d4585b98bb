//! The u-blox receiver's 1 Hz NMEA output: RMC, VTG and GGA for the fix at each PPS.

use msas_wire::nmea::{nmea_angle, nmea_date, nmea_time};
use msas_wire::nmea::{with_checksum, MPS_PER_KNOT};

/// What the receiver states for one second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    /// UTC second of the fix (the PPS).
    pub utc_s: i64,
    /// Latitude, degrees.
    pub latitude_deg: f64,
    /// Longitude, degrees.
    pub longitude_deg: f64,
    /// Altitude above mean sea level, m.
    pub altitude_m: f64,
    /// Speed over ground, m/s.
    pub speed_mps: f64,
    /// Course over ground, degrees; `None` when standing still.
    pub course_deg: Option<f64>,
}

/// The RMC, VTG and GGA sentences of a fix, with checksums, without line ends.
///
/// ```
/// use msas_sim::gnss::{sentences, GnssFix};
/// let s = sentences(&GnssFix {
///     utc_s: 1_565_006_400, latitude_deg: 48.0867, longitude_deg: 11.28,
///     altitude_m: 590.0, speed_mps: 10.0, course_deg: Some(90.0),
/// });
/// assert!(s[0].starts_with("$GPRMC,120000.00,A,4805.20200,N,01116.80000,E,19.438,90.0,050819"));
/// assert!(msas_wire::nmea::check_sentence(s[2].as_bytes()).is_ok());
/// ```
pub fn sentences(fix: &GnssFix) -> Vec<String> {
    let tod_ns = fix.utc_s.rem_euclid(86_400) * 1_000_000_000;
    let time = nmea_time(tod_ns);
    let date = nmea_date(fix.utc_s.div_euclid(86_400));
    let lat = nmea_angle(fix.latitude_deg, true);
    let lon = nmea_angle(fix.longitude_deg, false);
    let knots = fix.speed_mps.max(0.0) / MPS_PER_KNOT;
    let course = fix
        .course_deg
        .map(|c| format!("{:.1}", c.rem_euclid(360.0)))
        .unwrap_or_default();
    vec![
        with_checksum(&format!(
            "GPRMC,{time},A,{lat},{lon},{knots:.3},{course},{date},,,A"
        )),
        with_checksum(&format!(
            "GPVTG,{course},T,,M,{knots:.3},N,{:.3},K,A",
            fix.speed_mps.max(0.0) * 3.6
        )),
        with_checksum(&format!(
            "GPGGA,{time},{lat},{lon},1,12,0.8,{:.1},M,47.0,M,,",
            fix.altitude_m
        )),
    ]
}

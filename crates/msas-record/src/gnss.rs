//! The time, fix and velocity NMEA 0183 sentences carry, decoded with the `nmea` crate (RMC,
//! GGA, VTG, GNS, ZDA; any talker). Checksums are [`msas_wire::nmea`]'s.

use chrono::{Datelike, NaiveDate, NaiveTime, Timelike};

use msas_wire::nmea::MPS_PER_KNOT;
#[cfg(test)]
use msas_wire::nmea::{check_sentence, with_checksum};

const NANOS_PER_DAY: i64 = 86_400 * 1_000_000_000;

/// The sentence types this recorder decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SentenceKind {
    /// Recommended minimum: time, date, position, speed, course.
    Rmc,
    /// Fix data: time, position, altitude, quality.
    Gga,
    /// Course and speed.
    Vtg,
    /// Multi-constellation fix data.
    Gns,
    /// Time and date.
    Zda,
}

/// A position fix stated by a sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fix {
    /// Degrees, north positive.
    pub latitude_deg: f64,
    /// Degrees, east positive.
    pub longitude_deg: f64,
    /// Metres above mean sea level, when stated.
    pub altitude_m: Option<f64>,
}

/// A velocity stated by a sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Velocity {
    /// Speed over ground, m/s.
    pub speed_mps: f64,
    /// Course over ground, degrees, when stated.
    pub course_deg: Option<f64>,
}

/// What one valid sentence tells.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GnssInfo {
    /// Which decoded type it is; `None` for other or undecodable sentences.
    pub kind: Option<SentenceKind>,
    /// UTC time of day of the fix, ns since midnight.
    pub time_of_day_ns: Option<i64>,
    /// UTC date, days since 1970-01-01.
    pub date_days: Option<i64>,
    /// The position, when the sentence states a valid one.
    pub fix: Option<Fix>,
    /// The velocity, when stated.
    pub velocity: Option<Velocity>,
    /// Satellites used in the fix, when stated (GGA).
    pub satellites: Option<u32>,
}

fn time_of_day_ns(t: NaiveTime) -> i64 {
    i64::from(t.num_seconds_from_midnight()) * 1_000_000_000 + i64::from(t.nanosecond())
}

fn days_since_epoch(d: NaiveDate) -> i64 {
    // 719 163 days from 0001-01-01 (day 1 of the common era) to 1970-01-01.
    i64::from(d.num_days_from_ce()) - 719_163
}

/// UTC nanoseconds since the Unix epoch of a date and a time of day.
pub fn utc_ns(date_days: i64, time_of_day_ns: i64) -> i64 {
    date_days * NANOS_PER_DAY + time_of_day_ns
}

/// Decodes the time, fix and velocity of a sentence whose checksum was checked.
pub fn interpret(sentence: &str) -> GnssInfo {
    use nmea::ParseResult;
    let Ok(parsed) = nmea::parse_str(sentence) else {
        return GnssInfo::default();
    };
    let mut info = GnssInfo::default();
    match parsed {
        ParseResult::RMC(r) => {
            info.kind = Some(SentenceKind::Rmc);
            info.time_of_day_ns = r.fix_time.map(time_of_day_ns);
            info.date_days = r.fix_date.map(days_since_epoch);
            let valid = r.status_of_fix != nmea::sentences::rmc::RmcStatusOfFix::Invalid;
            if valid {
                if let (Some(lat), Some(lon)) = (r.lat, r.lon) {
                    info.fix = Some(Fix {
                        latitude_deg: lat,
                        longitude_deg: lon,
                        altitude_m: None,
                    });
                }
                info.velocity = r.speed_over_ground.map(|knots| Velocity {
                    speed_mps: f64::from(knots) * MPS_PER_KNOT,
                    course_deg: r.true_course.map(f64::from),
                });
            }
        }
        ParseResult::GGA(g) => {
            info.kind = Some(SentenceKind::Gga);
            info.time_of_day_ns = g.fix_time.map(time_of_day_ns);
            info.satellites = g.fix_satellites;
            let valid = g.fix_type.is_some_and(|t| t.is_valid());
            if let (true, Some(lat), Some(lon)) = (valid, g.latitude, g.longitude) {
                info.fix = Some(Fix {
                    latitude_deg: lat,
                    longitude_deg: lon,
                    altitude_m: g.altitude.map(f64::from),
                });
            }
        }
        ParseResult::GNS(g) => {
            info.kind = Some(SentenceKind::Gns);
            info.time_of_day_ns = g.fix_time.map(time_of_day_ns);
            if let (Some(lat), Some(lon)) = (g.lat, g.lon) {
                info.fix = Some(Fix {
                    latitude_deg: lat,
                    longitude_deg: lon,
                    altitude_m: g.alt.map(f64::from),
                });
            }
        }
        ParseResult::VTG(v) => {
            info.kind = Some(SentenceKind::Vtg);
            info.velocity = v.speed_over_ground.map(|knots| Velocity {
                speed_mps: f64::from(knots) * MPS_PER_KNOT,
                course_deg: v.true_course.map(f64::from),
            });
        }
        ParseResult::ZDA(z) => {
            info.kind = Some(SentenceKind::Zda);
            info.time_of_day_ns = z.utc_time.map(time_of_day_ns);
            info.date_days = z.utc_date().map(days_since_epoch);
        }
        _ => {}
    }
    info
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmc_gives_time_date_fix_and_speed() {
        let s =
            with_checksum("GNRMC,123519.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W,A");
        let info = interpret(check_sentence(s.as_bytes()).unwrap());
        assert_eq!(info.kind, Some(SentenceKind::Rmc));
        assert_eq!(
            info.time_of_day_ns,
            Some((12 * 3600 + 35 * 60 + 19) * 1_000_000_000)
        );
        // 1994-03-23 is day 8847 since 1970-01-01.
        assert_eq!(info.date_days, Some(8847));
        let fix = info.fix.unwrap();
        assert!((fix.latitude_deg - (48.0 + 7.038 / 60.0)).abs() < 1e-9);
        assert!((fix.longitude_deg - (11.0 + 31.0 / 60.0)).abs() < 1e-9);
        let v = info.velocity.unwrap();
        assert!((v.speed_mps - 22.4 * 1852.0 / 3600.0).abs() < 1e-5);
        assert!((v.course_deg.unwrap() - 84.4).abs() < 1e-4);
    }

    #[test]
    fn void_rmc_keeps_its_time_but_states_no_fix() {
        let s = with_checksum("GPRMC,000001.00,V,,,,,,,010120,,,N");
        let info = interpret(check_sentence(s.as_bytes()).unwrap());
        assert_eq!(info.time_of_day_ns, Some(1_000_000_000));
        assert_eq!(info.date_days, Some(18262));
        assert_eq!(info.fix, None);
    }

    #[test]
    fn gga_gns_vtg_zda() {
        let gga = with_checksum("GPGGA,123519,4807.038,S,01131.000,W,1,08,0.9,545.4,M,46.9,M,,");
        let info = interpret(&gga);
        let fix = info.fix.unwrap();
        assert!(fix.latitude_deg < 0.0 && fix.longitude_deg < 0.0);
        assert!((fix.altitude_m.unwrap() - 545.4).abs() < 1e-4);
        let no_fix = with_checksum("GPGGA,123519,,,,,0,00,99.9,,M,,M,,");
        assert_eq!(interpret(&no_fix).fix, None);
        let gns =
            with_checksum("GNGNS,014035.00,4332.69262,S,17235.48549,E,RR,13,0.9,25.63,11.24,,");
        assert!(interpret(&gns).fix.is_some());
        let vtg = with_checksum("GPVTG,054.7,T,034.4,M,005.5,N,010.2,K");
        let v = interpret(&vtg).velocity.unwrap();
        assert!((v.speed_mps - 5.5 * MPS_PER_KNOT).abs() < 1e-5);
        let zda = with_checksum("GPZDA,201530.00,04,07,2002,00,00");
        let info = interpret(&zda);
        assert_eq!(info.date_days, Some(11872));
        assert_eq!(
            info.time_of_day_ns,
            Some((20 * 3600 + 15 * 60 + 30) * 1_000_000_000)
        );
    }

    #[test]
    fn unknown_sentences_pass_the_checksum_but_decode_to_nothing() {
        let txt = with_checksum("GPTXT,01,01,02,u-blox ag - www.u-blox.com");
        assert!(check_sentence(txt.as_bytes()).is_ok());
        assert_eq!(interpret(&txt), GnssInfo::default());
    }
}

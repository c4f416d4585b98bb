//! NMEA 0183 framing as the GNSS receiver sends it through the controller (CONTRACT §1):
//! `$…*hh` with its XOR checksum, and the fields (time, date, angles) formatted as receivers
//! do. Decoding what a sentence says is the recorder's job.

use crate::reject::Reject;

/// Metres per second in one knot.
pub const MPS_PER_KNOT: f64 = 1852.0 / 3600.0;

/// Checks `$…*hh` and its checksum; returns the sentence as text.
///
/// ```
/// use msas_wire::nmea::check_sentence;
/// let ok = b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47";
/// assert!(check_sentence(ok).is_ok());
/// let bad = b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*48";
/// assert!(check_sentence(bad).is_err());
/// ```
pub fn check_sentence(line: &[u8]) -> Result<&str, Reject> {
    if line.iter().any(|b| !(b.is_ascii_graphic() || *b == b' ')) {
        return Err(Reject::NotAscii);
    }
    let Some(body_and_sum) = line.strip_prefix(b"$") else {
        return Err(Reject::UnknownStart);
    };
    let Some(star) = body_and_sum.iter().rposition(|&b| b == b'*') else {
        return Err(Reject::NmeaMalformed);
    };
    let (body, sum) = (&body_and_sum[..star], &body_and_sum[star + 1..]);
    let stated = match sum {
        [h, l] => match (hex(*h), hex(*l)) {
            (Some(h), Some(l)) => (h << 4) | l,
            _ => return Err(Reject::NmeaMalformed),
        },
        _ => return Err(Reject::NmeaMalformed),
    };
    if body.len() < 6 || body.contains(&b'$') {
        return Err(Reject::NmeaMalformed);
    }
    let computed = body.iter().fold(0u8, |acc, b| acc ^ b);
    if computed != stated {
        return Err(Reject::NmeaChecksum);
    }
    // All bytes were checked to be ASCII above.
    std::str::from_utf8(line).map_err(|_| Reject::NotAscii)
}

fn hex(b: u8) -> Option<u8> {
    (b as char).to_digit(16).map(|d| d as u8)
}

/// Formats a sentence with its checksum: `$` + body + `*hh` (no line end).
///
/// ```
/// use msas_wire::nmea::with_checksum;
/// assert_eq!(
///     with_checksum("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
///     "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47"
/// );
/// ```
pub fn with_checksum(body: &str) -> String {
    let sum = body.bytes().fold(0u8, |acc, b| acc ^ b);
    format!("${body}*{sum:02X}")
}

/// NMEA `hhmmss.ss` of a time of day in ns.
pub fn nmea_time(time_of_day_ns: i64) -> String {
    let centis = time_of_day_ns.rem_euclid(86_400_000_000_000) / 10_000_000;
    let (h, rest) = (centis / 360_000, centis % 360_000);
    let (m, rest) = (rest / 6000, rest % 6000);
    format!("{h:02}{m:02}{:02}.{:02}", rest / 100, rest % 100)
}

/// NMEA `ddmmyy` of a date in days since 1970-01-01.
pub fn nmea_date(date_days: i64) -> String {
    let date = chrono::DateTime::from_timestamp(date_days * 86_400, 0)
        .map(|t| t.date_naive())
        .unwrap_or_default();
    use chrono::Datelike;
    format!(
        "{:02}{:02}{:02}",
        date.day(),
        date.month(),
        date.year().rem_euclid(100)
    )
}

/// NMEA `ddmm.mmmmm,N` or `dddmm.mmmmm,E` of a latitude or longitude.
pub fn nmea_angle(degrees: f64, is_latitude: bool) -> String {
    let hemisphere = match (is_latitude, degrees < 0.0) {
        (true, false) => 'N',
        (true, true) => 'S',
        (false, false) => 'E',
        (false, true) => 'W',
    };
    let a = degrees.abs();
    let mut whole = a.trunc();
    let mut minutes = ((a - whole) * 60.0 * 1e5).round() / 1e5;
    if minutes >= 60.0 {
        whole += 1.0;
        minutes -= 60.0;
    }
    if is_latitude {
        format!("{:02}{:08.5},{hemisphere}", whole as u32, minutes)
    } else {
        format!("{:03}{:08.5},{hemisphere}", whole as u32, minutes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nmea_fields_are_formatted_as_receivers_do() {
        assert_eq!(
            nmea_time((12 * 3600 + 35 * 60 + 19) * 1_000_000_000 + 250_000_000),
            "123519.25"
        );
        assert_eq!(nmea_date(8847), "230394");
        assert_eq!(nmea_angle(48.1173, true), "4807.03800,N");
        assert_eq!(nmea_angle(-11.516666666, false), "01131.00000,W");
    }

    #[test]
    fn malformed_sentences_say_why() {
        assert_eq!(check_sentence(b"$GPGGA,1*4"), Err(Reject::NmeaMalformed));
        assert_eq!(check_sentence(b"$GPGGA,123519"), Err(Reject::NmeaMalformed));
        assert_eq!(check_sentence(b"$GPGGA,1*ZZ"), Err(Reject::NmeaMalformed));
        assert_eq!(check_sentence(b"$GPGGA,1\xB5*00"), Err(Reject::NotAscii));
        assert_eq!(
            check_sentence(b"$GPGGA,1$GPRMC*00"),
            Err(Reject::NmeaMalformed)
        );
    }
}

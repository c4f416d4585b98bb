//! Times for people. One rule across the analyses: tables and plots meant to be read give
//! seconds since the recording's start and say when that start was (UTC); CSV and JSON
//! files give Unix seconds.

/// A Unix time as ISO 8601 UTC to the second (`2019-08-05T12:00:00Z`); seconds as they are
/// when the time is not a date (a recording on a relative time base).
pub fn utc(unix_s: f64) -> String {
    match chrono::DateTime::from_timestamp(unix_s.floor() as i64, 0) {
        Some(t) if unix_s >= 86_400.0 * 365.0 => t.format("%Y-%m-%dT%H:%M:%SZ").to_string(),
        _ => format!("{unix_s:.1} s"),
    }
}

/// The label of a time axis or column in seconds since `start_unix_s`.
pub fn since_start(start_unix_s: f64) -> String {
    format!("s since the start, {}", utc(start_unix_s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_unix_time_reads_as_its_utc_date_and_a_relative_one_as_seconds() {
        // 2019-08-05 12:00:00 UTC: 18 113 days after 1970-01-01, and 12 h.
        assert_eq!(
            utc(18_113.0 * 86_400.0 + 43_200.0 + 0.7),
            "2019-08-05T12:00:00Z"
        );
        assert_eq!(utc(12.5), "12.5 s");
        assert_eq!(
            since_start(18_113.0 * 86_400.0),
            "s since the start, 2019-08-05T00:00:00Z"
        );
    }
}

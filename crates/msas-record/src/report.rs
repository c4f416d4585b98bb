//! The end-of-conversion report: the summary table on stderr and the final counts.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use msas_mcap::metadata::TimeBase;

use msas_wire::reject::Reject;

/// Cumulative counters of a conversion.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counters {
    /// Lines read (empty lines not counted).
    pub lines: u64,
    /// Sensor frames decoded.
    pub frames_decoded: u64,
    /// Frames kept raw, by reason.
    pub frames_raw: BTreeMap<&'static str, u64>,
    /// Lines rejected, by reason.
    pub rejected: [u64; Reject::ALL.len()],
    /// Valid NMEA sentences.
    pub nmea_sentences: u64,
    /// Samples missing a frame.
    pub incomplete_samples: u64,
    /// SYNC pulses for which an element sent no frame.
    pub counter_gaps: u64,
    /// Samples not written, per sensor (`e01/pni`): a frame of the sample lost, or the
    /// element's counter skipped.
    pub samples_lost: BTreeMap<String, u64>,
    /// RST pulses missed.
    pub missed_rst: u64,
    /// Times the GNSS time disagreed with the counted epochs.
    pub time_corrections: u64,
}

impl Counters {
    /// All rejected lines.
    pub fn lines_rejected(&self) -> u64 {
        self.rejected.iter().sum()
    }
    /// All frames kept raw.
    pub fn frames_raw_total(&self) -> u64 {
        self.frames_raw.values().sum()
    }
}

/// What a conversion produced.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Report {
    /// The capture.
    pub source: String,
    /// Clock of the log times.
    pub time_base: TimeBase,
    /// Messages written per topic.
    pub topic_counts: BTreeMap<String, u64>,
    /// The recorder's counters.
    pub counters: Counters,
    /// First and last log time, ns.
    pub time_span_ns: Option<(u64, u64)>,
}

impl Report {
    /// Messages written in all.
    pub fn messages(&self) -> u64 {
        self.topic_counts.values().sum()
    }

    /// Rejected lines of one reason.
    pub fn rejected(&self, reason: Reject) -> u64 {
        self.counters.rejected[reason.index()]
    }

    /// Whether the capture held any MSAS traffic (a CAN frame or an NMEA sentence).
    pub fn has_msas_traffic(&self) -> bool {
        self.counters.frames_decoded
            + self.counters.frames_raw_total()
            + self.counters.nmea_sentences
            > 0
    }

    /// The counts written into the `msas.recording` metadata.
    pub fn metadata_counts(&self) -> BTreeMap<String, u64> {
        let c = &self.counters;
        let mut m = BTreeMap::new();
        m.insert("lines".to_owned(), c.lines);
        m.insert("frames_decoded".to_owned(), c.frames_decoded);
        m.insert("frames_raw".to_owned(), c.frames_raw_total());
        m.insert("lines_rejected".to_owned(), c.lines_rejected());
        m.insert("nmea_sentences".to_owned(), c.nmea_sentences);
        m.insert("incomplete_samples".to_owned(), c.incomplete_samples);
        m.insert("counter_gaps".to_owned(), c.counter_gaps);
        m.insert("samples_lost".to_owned(), c.samples_lost.values().sum());
        for (sensor, n) in &c.samples_lost {
            m.insert(format!("samples_lost.{sensor}"), *n);
        }
        m.insert("missed_rst".to_owned(), c.missed_rst);
        m.insert("time_corrections".to_owned(), c.time_corrections);
        m.insert("messages".to_owned(), self.messages());
        for reason in Reject::ALL {
            m.insert(format!("rejected.{}", reason.name()), self.rejected(reason));
        }
        for (why, n) in &c.frames_raw {
            m.insert(format!("raw.{why}"), *n);
        }
        if let Some((first, last)) = self.time_span_ns {
            m.insert("first_log_time_ns".to_owned(), first);
            m.insert("last_log_time_ns".to_owned(), last);
        }
        m
    }

    /// The summary table for the terminal.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let width = self
            .topic_counts
            .keys()
            .map(String::len)
            .chain([28])
            .max()
            .unwrap_or(28);
        let _ = writeln!(out, "{:<width$}  {:>12}", "topic", "messages");
        let _ = writeln!(out, "{:-<width$}  {:->12}", "", "");
        for (topic, n) in &self.topic_counts {
            let _ = writeln!(out, "{topic:<width$}  {n:>12}");
        }
        let _ = writeln!(out, "{:<width$}  {:>12}", "all topics", self.messages());
        let _ = writeln!(out);
        let c = &self.counters;
        let _ = writeln!(out, "{:<width$}  {:>12}", "input", "count");
        let _ = writeln!(out, "{:-<width$}  {:->12}", "", "");
        let rows: Vec<(String, u64)> = [
            ("lines".to_owned(), c.lines),
            ("CAN frames decoded".to_owned(), c.frames_decoded),
            ("CAN frames kept raw".to_owned(), c.frames_raw_total()),
            ("NMEA sentences".to_owned(), c.nmea_sentences),
            ("lines rejected".to_owned(), c.lines_rejected()),
        ]
        .into_iter()
        .chain(
            Reject::ALL
                .iter()
                .filter(|r| self.rejected(**r) > 0)
                .map(|r| (format!("  rejected: {}", r.name()), self.rejected(*r))),
        )
        .chain(
            c.frames_raw
                .iter()
                .map(|(why, n)| (format!("  raw: {why}"), *n)),
        )
        .chain([
            ("incomplete samples".to_owned(), c.incomplete_samples),
            ("counter gaps".to_owned(), c.counter_gaps),
            ("samples lost".to_owned(), c.samples_lost.values().sum()),
        ])
        .chain(
            c.samples_lost
                .iter()
                .filter(|(_, n)| **n > 0)
                .map(|(sensor, n)| (format!("  lost: {sensor}"), *n)),
        )
        .chain([
            ("missed RST".to_owned(), c.missed_rst),
            ("GNSS time corrections".to_owned(), c.time_corrections),
        ])
        .collect();
        for (name, n) in rows {
            let _ = writeln!(out, "{name:<width$}  {n:>12}");
        }
        let _ = writeln!(out);
        let base = match self.time_base {
            TimeBase::Utc => "UTC (GNSS)",
            TimeBase::Relative => "relative (no GNSS time in the capture)",
        };
        let _ = writeln!(out, "time base: {base}");
        if let Some((first, last)) = self.time_span_ns {
            let _ = writeln!(
                out,
                "time span: {} to {} ({:.3} s)",
                format_time(first, self.time_base),
                format_time(last, self.time_base),
                (last - first) as f64 / 1e9
            );
        }
        out
    }
}

/// A log time for people: ISO 8601 UTC, or seconds on a relative time base.
pub fn format_time(time_ns: u64, base: TimeBase) -> String {
    match base {
        TimeBase::Relative => format!("{:.3} s", time_ns as f64 / 1e9),
        TimeBase::Utc => {
            let secs = (time_ns / 1_000_000_000) as i64;
            let millis = (time_ns % 1_000_000_000) / 1_000_000;
            match chrono::DateTime::from_timestamp(secs, 0) {
                Some(t) => format!("{}.{millis:03}Z", t.format("%Y-%m-%dT%H:%M:%S")),
                None => format!("{time_ns} ns"),
            }
        }
    }
}

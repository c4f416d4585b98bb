//! `msas-analyze export` (CONTRACT §10): recordings as tables for pandas, MATLAB, DuckDB and
//! Spark, one table per topic family, Hive-partitioned by recording
//! (`DIR/magnetic/recording=NAME/part-0.parquet`), so that a fleet's exports read as one
//! dataset.
//!
//! The export streams: each table's rows go to its writer in batches as the messages are read,
//! so memory is bounded by a batch and a Parquet row group per table, whatever the length of
//! the recording. A long recording is cut in time into as many stretches as there are cores
//! (at most four), each exported by a thread with a reader of its own into its own part file
//! (`part-0`, `part-1`, … in time order): every chunk is decompressed once, and the work is
//! shared evenly whatever the mix of topics.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use msas_mcap::Recording;
use msas_output::Existing;
use msas_table::{Format, TableWriter};

use crate::core::calfile::CalibrationFile;
use crate::core::kinds::{Family, SensorId};
use crate::core::samples::{magnetometers, open_recording};
use crate::error::{Error, Result};

pub mod tables;

use tables::Source;
pub use tables::Table;

/// Options of an export.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportOptions {
    /// The recordings, each a partition `recording=NAME` (its file name without `.mcap`).
    pub recordings: Vec<PathBuf>,
    /// Parquet or CSV.
    pub format: Format,
    /// Topic patterns (`*`, `?`, `[…]`); every topic when empty.
    pub topics: Vec<String>,
    /// Adds the calibrated field to `magnetic`.
    pub calibration: Option<PathBuf>,
    /// The dataset folder.
    pub output: PathBuf,
    /// What to do when a recording is in the dataset already (`--force`: replace its
    /// partitions); other recordings of the dataset are never touched.
    pub existing: msas_output::Existing,
    /// A recording with fewer messages than this per core is cut into fewer parts
    /// ([`MESSAGES_PER_PART`] by default).
    pub messages_per_part: u64,
}

/// One table of one recording, written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportedTable {
    /// The recording's partition name.
    pub recording: String,
    /// The table.
    pub table: Table,
    /// Rows written.
    pub rows: u64,
    /// The part files, in time order.
    pub parts: Vec<PathBuf>,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportReport {
    /// Every table written, by recording and table.
    pub tables: Vec<ExportedTable>,
    /// Messages exported.
    pub messages: u64,
    /// The recordings' summed duration, s.
    pub recorded_s: f64,
    /// Topics left out (no table holds them), and the like.
    pub warnings: Vec<String>,
}

/// Topic patterns, each checked: a malformed one is an error naming it.
fn patterns(topics: &[String]) -> Result<Vec<glob::Pattern>> {
    topics
        .iter()
        .map(|t| {
            glob::Pattern::new(t)
                .map_err(|e| Error::Input(format!("--topics {t:?} is not a pattern: {e}")))
        })
        .collect()
}

/// Runs the export. `progress` gets the messages exported so far and the total.
pub fn run(options: &ExportOptions, progress: &mut dyn FnMut(u64, u64)) -> Result<ExportReport> {
    if options.recordings.is_empty() {
        return Err(Error::Input("no recording to export".to_owned()));
    }
    let patterns = patterns(&options.topics)?;
    let selected = |topic: &str| patterns.is_empty() || patterns.iter().any(|p| p.matches(topic));
    // Open every recording first: a bad one (or two with one name) stops the export before
    // anything is written.
    let mut plans = Vec::new();
    let names = crate::core::output::partition_names(&options.recordings)?;
    let mut warnings = Vec::new();
    for (path, name) in options.recordings.iter().zip(names) {
        let recording = open_recording(path)?;
        let mut topics = Vec::new();
        for info in recording.topics() {
            if !selected(&info.topic) {
                continue;
            }
            if Table::of_topic(&info.topic).is_none() {
                warnings.push(format!(
                    "{}: topic {} ({}) is in no table, left out",
                    path.display(),
                    info.topic,
                    info.schema
                ));
                continue;
            }
            topics.push((info.topic, info.message_count));
        }
        if topics.is_empty() {
            return Err(Error::Input(format!(
                "{}: no topic matches --topics {}",
                path.display(),
                options.topics.join(",")
            )));
        }
        let calibration = match &options.calibration {
            Some(c)
                if topics
                    .iter()
                    .any(|(t, _)| Table::of_topic(t) == Some(Table::Magnetic)) =>
            {
                CalibrationFile::load_checked(Some(c), &magnetometers(&recording))?
            }
            _ => None,
        };
        let span_ns = recording.time_span_ns().unwrap_or((0, 0));
        let recorded_s = (span_ns.1 - span_ns.0) as f64 * 1e-9;
        plans.push(Plan {
            span_ns,
            path: path.clone(),
            name,
            topics,
            calibration,
            recorded_s,
        });
    }
    // A recording already in the dataset is refused before anything is exported.
    for plan in &plans {
        for table in plan.tables() {
            let partition = options
                .output
                .join(table.name())
                .join(format!("recording={}", plan.name));
            msas_output::check(&partition, options.existing)?;
        }
    }
    let total: u64 = (plans.iter().flat_map(|p| &p.topics)).map(|(_, n)| n).sum();
    let done = AtomicU64::new(0);
    let mut report = ExportReport {
        tables: Vec::new(),
        messages: 0,
        recorded_s: plans.iter().map(|p| p.recorded_s).sum(),
        warnings,
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    for plan in &plans {
        // The recording's tables are written beside the dataset and replace its earlier
        // partitions as a whole once all are complete: an interrupted export leaves them.
        let mut staged = msas_output::StagedDir::new(&options.output, Existing::Replace)?;
        for table in plan.tables() {
            staged.replace_whole(Path::new(table.name()).join(format!("recording={}", plan.name)));
        }
        let root = staged.path();
        let windows = plan.windows(cores, options.messages_per_part);
        let results: Vec<Result<Vec<ExportedTable>>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (windows.iter().enumerate().skip(1))
                .map(|(part, &window)| {
                    let done = &done;
                    scope.spawn(move || {
                        export_part(plan, part, window, options, root, done, &mut |_| {})
                    })
                })
                .collect();
            let mut results = vec![export_part(
                plan,
                0,
                windows[0],
                options,
                root,
                &done,
                &mut |n| progress(n, total),
            )];
            for handle in handles {
                results.push(handle.join().unwrap_or_else(|_| {
                    Err(Error::Data(format!(
                        "a thread exporting {} panicked",
                        plan.path.display()
                    )))
                }));
            }
            results
        });
        // Every part is closed: what was read is complete (a read error part-way keeps the
        // rows before it, and says so below).
        let results: Vec<Result<Vec<ExportedTable>>> = (results.into_iter())
            .map(|r| {
                r.map(|tables| {
                    (tables.into_iter())
                        .map(|mut t| {
                            t.parts = t.parts.iter().map(|p| staged.final_path(p)).collect();
                            t
                        })
                        .collect()
                })
            })
            .collect();
        staged.commit()?;
        for tables in results {
            for t in tables? {
                match (report.tables.iter_mut())
                    .find(|r| r.recording == t.recording && r.table == t.table)
                {
                    Some(r) => {
                        r.rows += t.rows;
                        r.parts.extend(t.parts);
                    }
                    None => report.tables.push(t),
                }
            }
        }
    }
    report.messages = done.load(Ordering::Relaxed);
    progress(report.messages, total);
    report
        .tables
        .sort_by(|x, y| (&x.recording, x.table).cmp(&(&y.recording, y.table)));
    Ok(report)
}

/// One recording's export.
#[derive(Debug)]
struct Plan {
    path: PathBuf,
    name: String,
    /// Topics exported, with their message counts.
    topics: Vec<(String, u64)>,
    calibration: Option<CalibrationFile>,
    recorded_s: f64,
    /// First and last log time, ns.
    span_ns: (u64, u64),
}

/// Messages below which a recording is exported by one thread (the threads' start-up and
/// extra files are not worth it).
pub const MESSAGES_PER_PART: u64 = 1_000_000;

impl Plan {
    /// The tables the recording's topics go into, each once.
    fn tables(&self) -> Vec<Table> {
        let mut tables: Vec<Table> = (self.topics.iter())
            .filter_map(|(t, _)| Table::of_topic(t))
            .collect();
        tables.sort();
        tables.dedup();
        tables
    }

    /// The log-time windows `[from, to)` of the parts, in time order: one per core (at most
    /// four) for a long recording.
    fn windows(&self, cores: usize, messages_per_part: u64) -> Vec<(u64, u64)> {
        let messages: u64 = self.topics.iter().map(|(_, n)| n).sum();
        let parts = (messages / messages_per_part.max(1)).clamp(1, cores.clamp(1, 4) as u64);
        let (first, last) = self.span_ns;
        let span = last - first + 1;
        (0..parts)
            .map(|k| {
                let from = first + (u128::from(span) * u128::from(k) / u128::from(parts)) as u64;
                let to = first + (u128::from(span) * u128::from(k + 1) / u128::from(parts)) as u64;
                (from, to)
            })
            .collect()
    }
}

/// Exports part `part` of a recording, the messages logged in `window` (ns, `[from, to)`),
/// with a reader of its own. On a read error the tables are still closed, so the rows before
/// it stay readable, and the error says how many there are.
fn export_part(
    plan: &Plan,
    part: usize,
    window: (u64, u64),
    options: &ExportOptions,
    root: &Path,
    done: &AtomicU64,
    progress: &mut dyn FnMut(u64),
) -> Result<Vec<ExportedTable>> {
    let tables = plan.tables();
    let recording = Recording::open(&plan.path)?;
    let calibrated = plan.calibration.is_some();
    let mut writers = Vec::new();
    for table in tables {
        let writer = TableWriter::create(
            root,
            table.name(),
            &plan.name,
            part,
            options.format,
            &table.columns(calibrated && table == Table::Magnetic),
        )
        .map_err(|e| Error::Data(e.to_string()))?;
        writers.push((table, writer));
    }
    let mut sources: HashMap<Arc<str>, (Source, usize)> = HashMap::new();
    let mut topics = Vec::new();
    for (topic, _) in &plan.topics {
        let Some(mut source) = Source::of_topic(topic) else {
            continue;
        };
        let Some(w) = writers.iter().position(|(t, _)| *t == source.table) else {
            continue;
        };
        if source.table == Table::Magnetic {
            let family = if source.label == "pni" {
                Family::Pni
            } else {
                Family::Kmx
            };
            let id = SensorId {
                element: source.element,
                family,
            };
            source.calibration = plan.calibration.as_ref().map(|c| c.sensor(id));
        }
        sources.insert(Arc::from(topic.as_str()), (source, w));
        topics.push(topic.as_str());
    }
    let outcome = (|| -> Result<()> {
        let mut messages = recording.raw_messages_between(&topics, window.0, window.1)?;
        let mut since_report = 0u64;
        while let Some(m) = messages.next_raw()? {
            let Some((source, w)) = sources.get(m.topic) else {
                return Err(Error::Data(format!("unexpected topic {}", m.topic)));
            };
            tables::append(
                &mut writers[*w].1,
                source,
                m.topic,
                m.log_time_ns,
                m.publish_time_ns,
                m.data,
            )?;
            since_report += 1;
            if since_report == 65_536 {
                let n = done.fetch_add(since_report, Ordering::Relaxed) + since_report;
                since_report = 0;
                progress(n);
            }
        }
        done.fetch_add(since_report, Ordering::Relaxed);
        Ok(())
    })();
    let mut written = Vec::new();
    let mut close_error = None;
    for (table, writer) in writers {
        match writer.finish() {
            Ok(summary) => written.push(ExportedTable {
                recording: plan.name.clone(),
                table,
                rows: summary.rows,
                parts: vec![summary.path],
            }),
            Err(e) => close_error = close_error.or(Some(Error::Data(e.to_string()))),
        }
    }
    if let Err(e) = outcome {
        let kept = (written.iter())
            .map(|t| format!("{} rows of {}", t.rows, t.table.name()))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(Error::Data(format!(
            "{e} (the rows before it are written: {kept})"
        )));
    }
    match close_error {
        Some(e) => Err(e),
        None => Ok(written),
    }
}

/// The summary printed at the end: a line per recording and table.
pub fn table(report: &ExportReport) -> String {
    use std::fmt::Write as _;
    let width = (report.tables.iter())
        .map(|t| t.recording.len())
        .max()
        .unwrap_or(9)
        .max(9);
    let mut out = format!(
        "{:<width$}  {:<13} {:>12} {:>6}  folder\n",
        "recording", "table", "rows", "parts"
    );
    for t in &report.tables {
        let folder = (t.parts.first())
            .and_then(|p| p.parent())
            .map_or(String::new(), |p| p.display().to_string());
        let _ = writeln!(
            out,
            "{:<width$}  {:<13} {:>12} {:>6}  {folder}",
            t.recording,
            t.table.name(),
            t.rows,
            t.parts.len(),
        );
    }
    out
}

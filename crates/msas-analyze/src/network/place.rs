//! `msas-analyze place` (CONTRACT §11): each survey recording's samples placed on the track
//! network, as `map` places them, written as a Hive-partitioned Parquet dataset
//! (`DATASET/placed/recording=NAME/part-0.parquet`, and what the map needs of the run
//! itself in `DATASET/runs/recording=NAME/part-0.parquet`), so that a fleet's recordings are
//! placed on as many machines as there are and the map is an aggregation over the dataset:
//! by `map --placed` ([`super::map::build_map_placed`]) or by `sql/map.sql` in DuckDB, Spark
//! SQL, Trino or DataFusion (then `map --cells`).
//!
//! Each recording is placed in one pass, its rows streamed into the table in batches, so
//! memory does not grow with its length; two recordings are placed at a time. A recording's
//! two partitions are written beside the dataset and replace their namesakes as a whole once
//! both are complete, as `export` does: an interrupted `place` leaves what was there.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use msas_output::Existing;
use msas_table::{Column, Format, Kind, TableWriter, Value};

use super::map::{on_two_threads, place_recording, read_network, PlacedRun};
use crate::core::calfile::CalibrationFile;
use crate::core::samples::{open_recording, require_magnetometers};
use crate::error::{Error, Result};

/// The table of placed samples.
pub const PLACED: &str = "placed";
/// The table of the runs' own facts (one row per sensor).
pub const RUNS: &str = "runs";

/// What `place` is asked.
#[derive(Debug, Clone)]
pub struct PlaceOptions {
    /// The survey recordings, each a partition `recording=NAME` (its file name without
    /// `.mcap`).
    pub recordings: Vec<PathBuf>,
    /// `tracks.geojson`.
    pub tracks: PathBuf,
    /// Calibration to apply.
    pub calibration: Option<PathBuf>,
    /// The dataset folder.
    pub output: PathBuf,
    /// What to do when a recording is in the dataset already (`--force`: replace its
    /// partitions); other recordings of the dataset are never touched.
    pub existing: Existing,
}

/// One recording placed.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedRecording {
    /// Its partition name.
    pub name: String,
    /// Samples written.
    pub rows: u64,
    /// Its GNSS fixes, and those matched onto a track.
    pub fixes: usize,
    /// Matched fixes.
    pub matched_fixes: usize,
    /// Its duration, s.
    pub recorded_s: f64,
    /// The part file of its samples.
    pub part: PathBuf,
}

/// What `place` wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaceReport {
    /// The recordings, in the order given.
    pub recordings: Vec<PlacedRecording>,
}

/// The placed table's columns (CONTRACT §11).
pub fn placed_columns() -> Vec<Column> {
    vec![
        Column::new("track_id", Kind::Str),
        Column::new("along_m", Kind::F64),
        Column::new("direction", Kind::I64),
        Column::new("sensor", Kind::Str),
        Column::new("norm_ut", Kind::F64),
        Column::new("log_time_ns", Kind::I64),
        // What the map's aggregation needs besides: the track's cells (a window at its
        // ends is cut short) and the σ of the run's placement where the IMU bridged it.
        Column::new("track_cells", Kind::I64),
        Column::new("bridge_sigma_m", Kind::OptF64),
    ]
}

/// The runs table's columns: one row per sensor of the recording.
pub fn runs_columns() -> Vec<Column> {
    vec![
        Column::new("path", Kind::Str),
        Column::new("fixes", Kind::I64),
        Column::new("matched_fixes", Kind::I64),
        Column::new("calibration", Kind::Str),
        Column::new("sensor", Kind::Str),
        Column::new("sensor_index", Kind::I64),
        Column::new("family", Kind::Str),
        Column::new("lateral_m", Kind::OptF64),
    ]
}

/// Places every recording; `progress(recordings done, of)`.
pub fn run(
    options: &PlaceOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<PlaceReport> {
    if options.recordings.is_empty() {
        return Err(Error::Input("no recording to place".to_owned()));
    }
    let network = read_network(&options.tracks)?;
    let tracks_name = options.tracks.display().to_string();
    let calibration = match &options.calibration {
        Some(c) => Some(CalibrationFile::load(c)?),
        None => None,
    };
    // Every recording opened and its name and partitions checked before anything is
    // placed: a bad one (or two with one name) stops `place` before it writes.
    let names = crate::core::output::partition_names(&options.recordings)?;
    let mut plans = Vec::new();
    for (path, name) in options.recordings.iter().zip(names) {
        let recording = open_recording(path)?;
        let sensors = require_magnetometers(&recording, path)?;
        if let (Some(c), Some(p)) = (&calibration, &options.calibration) {
            c.check_against(&sensors, p)?;
        }
        let span_ns = recording.time_span_ns().unwrap_or((0, 0));
        for table in [PLACED, RUNS] {
            let partition = msas_table::partition_dir(&options.output, table, &name)
                .map_err(|e| Error::Input(e.to_string()))?;
            msas_output::check(&partition, options.existing)?;
        }
        plans.push((name, path.clone(), (span_ns.1 - span_ns.0) as f64 * 1e-9));
    }
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let placed: Mutex<Vec<(usize, PlacedRecording)>> = Mutex::new(Vec::new());
    on_two_threads(&|| loop {
        let k = next.fetch_add(1, Ordering::Relaxed);
        let Some((name, path, recorded_s)) = plans.get(k) else {
            return Ok(());
        };
        let (rows, run, part) = place_one(
            &network,
            &tracks_name,
            name,
            path,
            calibration.as_ref(),
            options,
        )?;
        placed
            .lock()
            .map_err(|_| Error::Data("a place thread failed".into()))?
            .push((
                k,
                PlacedRecording {
                    name: name.clone(),
                    rows,
                    fixes: run.fixes,
                    matched_fixes: run.matched_fixes,
                    recorded_s: *recorded_s,
                    part,
                },
            ));
        progress(done.fetch_add(1, Ordering::Relaxed) + 1, plans.len());
    })?;
    let mut recordings = placed
        .into_inner()
        .map_err(|_| Error::Data("a place thread failed".into()))?;
    recordings.sort_by_key(|(k, _)| *k);
    Ok(PlaceReport {
        recordings: recordings.into_iter().map(|(_, r)| r).collect(),
    })
}

/// Places one recording into a staged copy of its two partitions, then swaps them in.
fn place_one(
    network: &super::Network,
    tracks_name: &str,
    name: &str,
    path: &Path,
    calibration: Option<&CalibrationFile>,
    options: &PlaceOptions,
) -> Result<(u64, PlacedRun, PathBuf)> {
    let table_error = |e: msas_table::Error| Error::Data(e.to_string());
    let mut staged = msas_output::StagedDir::new(&options.output, Existing::Replace)?;
    for table in [PLACED, RUNS] {
        staged.replace_whole(Path::new(table).join(format!("recording={name}")));
    }
    let mut table = TableWriter::create(
        staged.path(),
        PLACED,
        name,
        0,
        Format::Parquet,
        &placed_columns(),
    )
    .map_err(table_error)?;
    let cells: Vec<i64> = (network.tracks.iter())
        .map(|t| (t.length_m() / super::map::CELL_M).floor() as i64 + 1)
        .collect();
    // The sensors' names, made once each.
    let mut keys: Vec<(crate::core::kinds::SensorId, String)> = Vec::new();
    let mut failed: Option<msas_table::Error> = None;
    let scratch = staged.path().to_path_buf();
    let run = place_recording(
        network,
        tracks_name,
        path,
        calibration,
        &scratch,
        &mut |p| {
            if failed.is_some() {
                return;
            }
            let key = match keys.iter().position(|(s, _)| *s == p.sensor) {
                Some(i) => i,
                None => {
                    keys.push((p.sensor, p.sensor.key()));
                    keys.len() - 1
                }
            };
            let row = [
                Value::Str(&network.tracks[p.track].id),
                Value::F64(p.along_m),
                Value::I64(if p.direction > 0.0 { 1 } else { -1 }),
                Value::Str(&keys[key].1),
                Value::F64(p.norm_ut),
                Value::I64(p.log_time_ns as i64),
                Value::I64(cells[p.track]),
                Value::OptF64(p.imu_sigma_m),
            ];
            if let Err(e) = table.append(&row) {
                failed = Some(e);
            }
        },
    )?;
    if let Some(e) = failed {
        return Err(table_error(e));
    }
    let summary = table.finish().map_err(table_error)?;
    let mut runs = TableWriter::create(
        staged.path(),
        RUNS,
        name,
        0,
        Format::Parquet,
        &runs_columns(),
    )
    .map_err(table_error)?;
    let calibration_name = options
        .calibration
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    for (i, (sensor, lateral)) in run.sensors.iter().zip(&run.lateral_m).enumerate() {
        runs.append(&[
            Value::Str(&run.recording),
            Value::I64(run.fixes as i64),
            Value::I64(run.matched_fixes as i64),
            Value::Str(&calibration_name),
            Value::Str(&sensor.key()),
            Value::I64(i as i64),
            Value::Str(sensor.family.kind().suffix()),
            Value::OptF64(lateral.is_finite().then_some(*lateral)),
        ])
        .map_err(table_error)?;
    }
    runs.finish().map_err(table_error)?;
    let part = staged.final_path(&summary.path);
    staged.commit()?;
    Ok((summary.rows, run, part))
}

/// The summary table `place` prints.
pub fn table(report: &PlaceReport) -> String {
    use std::fmt::Write as _;
    let width = (report.recordings.iter())
        .map(|r| r.name.len())
        .max()
        .unwrap_or(9)
        .max(9);
    let mut out = format!(
        "{:<width$}  {:>7} {:>7} {:>14} {:>10}\n",
        "recording", "fixes", "matched", "samples placed", "recorded"
    );
    for r in &report.recordings {
        let _ = writeln!(
            out,
            "{:<width$}  {:>7} {:>7} {:>14} {:>6.1} min",
            r.name,
            r.fixes,
            r.matched_fixes,
            r.rows,
            r.recorded_s / 60.0
        );
    }
    out
}

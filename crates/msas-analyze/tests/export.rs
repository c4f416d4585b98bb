//! `msas-analyze export`: every value of the recording in the tables, whatever the number of
//! parts, in Parquet and CSV alike; bad input refused before anything is written; a read error
//! part-way keeps the rows before it readable.
#![allow(clippy::unwrap_used)]

mod common;
use common::contents;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::{
    Array, Float64Array, Int64Array, RecordBatch, StringArray, UInt16Array, UInt8Array,
};
use msas_analyze::export::{run, ExportOptions, Table};
use msas_mcap::messages::{GnssVelocity, MagneticField};
use msas_mcap::Recording;
use msas_table::Format;

fn testdata(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../testdata")
        .join(path)
}

fn record(capture: &str, dir: &Path, name: &str) -> PathBuf {
    let mcap = dir.join(format!("{name}.mcap"));
    msas_record::convert_file(&testdata(capture), &mcap, &Default::default(), &mut |_| {}).unwrap();
    mcap
}

fn options(recordings: Vec<PathBuf>, format: Format, output: &Path) -> ExportOptions {
    ExportOptions {
        recordings,
        format,
        topics: Vec::new(),
        calibration: None,
        output: output.to_owned(),
        existing: msas_output::Existing::Refuse,
        // Small enough that the test recordings are cut into parts.
        messages_per_part: 20_000,
    }
}

/// Every part of a table's partition, in part order, as record batches.
fn read_parquet(dir: &Path, table: &str, recording: &str) -> Vec<RecordBatch> {
    let mut parts: Vec<PathBuf> =
        std::fs::read_dir(dir.join(table).join(format!("recording={recording}")))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
    parts.sort_by_key(|p| {
        let name = p.file_stem().unwrap().to_string_lossy().into_owned();
        name.trim_start_matches("part-").parse::<usize>().unwrap()
    });
    let mut batches = Vec::new();
    for part in parts {
        let file = std::fs::File::open(&part).unwrap();
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .unwrap()
            .build()
            .unwrap();
        batches.extend(reader.map(|b| b.unwrap()));
    }
    batches
}

fn column<'a, T: 'static>(batch: &'a RecordBatch, name: &str) -> &'a T {
    batch
        .column_by_name(name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .as_any()
        .downcast_ref::<T>()
        .unwrap()
}

type Sample = (i64, u8, String, u16, [u64; 3], [i64; 3]);

fn magnetic_rows(batches: &[RecordBatch]) -> Vec<Sample> {
    let mut rows = Vec::new();
    for b in batches {
        let t = column::<Int64Array>(b, "log_time_ns");
        let e = column::<UInt8Array>(b, "element");
        let f = column::<StringArray>(b, "family");
        let c = column::<UInt16Array>(b, "counter");
        let xyz = ["x_ut", "y_ut", "z_ut"].map(|n| column::<Float64Array>(b, n));
        let raw = ["x_counts", "y_counts", "z_counts"].map(|n| column::<Int64Array>(b, n));
        let norm = column::<Float64Array>(b, "norm_ut");
        for k in 0..b.num_rows() {
            let v = xyz.map(|a| a.value(k));
            assert_eq!(
                norm.value(k),
                (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
            );
            rows.push((
                t.value(k),
                e.value(k),
                f.value(k).to_owned(),
                c.value(k),
                v.map(f64::to_bits),
                raw.map(|a| a.value(k)),
            ));
        }
    }
    rows
}

/// What the recording holds on the magnetometer topics, read with the MCAP reader.
fn magnetic_truth(mcap: &Path) -> Vec<Sample> {
    let recording = Recording::open(mcap).unwrap();
    let topics: Vec<String> = recording
        .topics()
        .into_iter()
        .map(|t| t.topic)
        .filter(|t| t.ends_with("/pni") || t.ends_with("/kmx"))
        .collect();
    let refs: Vec<&str> = topics.iter().map(String::as_str).collect();
    recording
        .messages::<MagneticField>(&refs)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let family = m.topic.rsplit('/').next().unwrap().to_owned();
            (
                m.log_time_ns as i64,
                m.message.element,
                family,
                m.message.counter,
                [m.message.x, m.message.y, m.message.z].map(f64::to_bits),
                m.message.raw.map(i64::from),
            )
        })
        .collect()
}

#[test]
fn every_magnetometer_sample_is_in_the_table_exactly_once_with_its_values() {
    let dir = tempfile::tempdir().unwrap();
    let drive = record("sim/drive/capture.txt", dir.path(), "drive");
    let sample = record("sample-drive.txt", dir.path(), "sample");
    let out = dir.path().join("dataset");
    let report = run(
        &options(vec![drive.clone(), sample.clone()], Format::Parquet, &out),
        &mut |_, _| {},
    )
    .unwrap();
    for (mcap, name) in [(&drive, "drive"), (&sample, "sample")] {
        let mut exported = magnetic_rows(&read_parquet(&out, "magnetic", name));
        let mut truth = magnetic_truth(mcap);
        assert!(truth.len() > 20_000, "{name}: {} samples", truth.len());
        exported.sort();
        truth.sort();
        assert_eq!(exported.len(), truth.len(), "{name}");
        assert!(exported == truth, "{name}: the values differ");
        let magnetic = report
            .tables
            .iter()
            .find(|t| t.recording == name && t.table == Table::Magnetic)
            .unwrap();
        assert_eq!(magnetic.rows as usize, truth.len());
    }
    // Every message of every table is counted once.
    let recorded: u64 = [&drive, &sample]
        .iter()
        .map(|p| {
            Recording::open(p)
                .unwrap()
                .topics()
                .iter()
                .map(|t| t.message_count)
                .sum::<u64>()
        })
        .sum();
    assert_eq!(report.messages, recorded);
    assert_eq!(report.tables.iter().map(|t| t.rows).sum::<u64>(), recorded);
}

#[test]
fn csv_holds_the_same_values_as_parquet_and_nulls_stay_null() {
    let dir = tempfile::tempdir().unwrap();
    let drive = record("sim/drive/capture.txt", dir.path(), "drive");
    let mut o = options(vec![drive.clone()], Format::Csv, &dir.path().join("csv"));
    o.messages_per_part = u64::MAX;
    run(&o, &mut |_, _| {}).unwrap();
    let text = std::fs::read_to_string(
        dir.path()
            .join("csv/gnss_velocity/recording=drive/part-0.csv"),
    )
    .unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("log_time_ns,speed_mps,course_deg"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let recording = Recording::open(&drive).unwrap();
    let truth: Vec<_> = recording
        .messages::<GnssVelocity>(&["/gnss/velocity"])
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(rows.len(), truth.len());
    for (row, m) in rows.iter().zip(&truth) {
        assert_eq!(row[0].parse::<u64>().unwrap(), m.log_time_ns);
        assert_eq!(row[1].parse::<f64>().unwrap(), m.message.speed_mps);
        match m.message.course_deg {
            Some(c) => assert_eq!(row[2].parse::<f64>().unwrap(), c),
            None => assert_eq!(row[2], ""),
        }
    }
    // The magnetic CSV parses back to the recording's exact values.
    let text = std::fs::read_to_string(dir.path().join("csv/magnetic/recording=drive/part-0.csv"))
        .unwrap();
    let mut exported: Vec<Sample> = text
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let x = |i: usize| f[i].parse::<f64>().unwrap().to_bits();
            let n = |i: usize| f[i].parse::<i64>().unwrap();
            (
                n(0),
                f[1].parse().unwrap(),
                f[2].to_owned(),
                f[3].parse().unwrap(),
                [x(4), x(5), x(6)],
                [n(8), n(9), n(10)],
            )
        })
        .collect();
    let mut truth = magnetic_truth(&drive);
    exported.sort();
    truth.sort();
    assert!(exported == truth);
}

#[test]
fn topics_select_tables_and_the_calibration_adds_its_columns() {
    let dir = tempfile::tempdir().unwrap();
    let drive = record("sim/drive/capture.txt", dir.path(), "drive");
    let calibration = dir.path().join("calibration.json");
    // e01/pni reads 2 µT too much on X and its Y is doubled.
    std::fs::write(
        &calibration,
        r#"{"sensors": {"e01/pni": {"A": [[1,0,0],[0,0.5,0],[0,0,1]], "b": [-2,0,0]}}}"#,
    )
    .unwrap();
    let out = dir.path().join("out");
    let mut o = options(vec![drive.clone()], Format::Parquet, &out);
    o.topics = vec!["/msas/e01/*".to_owned(), "/gnss/f?x".to_owned()];
    o.calibration = Some(calibration);
    let report = run(&o, &mut |_, _| {}).unwrap();
    let tables: Vec<Table> = report.tables.iter().map(|t| t.table).collect();
    assert_eq!(tables, [Table::Magnetic, Table::GnssFix]);
    let batches = read_parquet(&out, "magnetic", "drive");
    let mut elements = BTreeMap::new();
    for b in &batches {
        let e = column::<UInt8Array>(b, "element");
        let f = column::<StringArray>(b, "family");
        let [x, y, z] = ["x_ut", "y_ut", "z_ut"].map(|n| column::<Float64Array>(b, n));
        let [xc, yc, zc, nc] = ["x_cal_ut", "y_cal_ut", "z_cal_ut", "norm_cal_ut"]
            .map(|n| column::<Float64Array>(b, n));
        for k in 0..b.num_rows() {
            *elements
                .entry((e.value(k), f.value(k).to_owned()))
                .or_insert(0) += 1;
            let expect = if f.value(k) == "pni" {
                [x.value(k) - 2.0, 0.5 * y.value(k), z.value(k)]
            } else {
                [x.value(k), y.value(k), z.value(k)]
            };
            let got = [xc.value(k), yc.value(k), zc.value(k)];
            for i in 0..3 {
                assert!((got[i] - expect[i]).abs() < 1e-12, "{got:?} {expect:?}");
            }
            assert!((nc.value(k) - got.iter().map(|v| v * v).sum::<f64>().sqrt()).abs() < 1e-12);
        }
    }
    let keys: Vec<_> = elements.keys().cloned().collect();
    assert_eq!(keys, [(1, "kmx".to_owned()), (1, "pni".to_owned())]);
}

#[test]
fn bad_input_is_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let drive = record("sim/drive/capture.txt", dir.path(), "drive");
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    let twin = other.join("drive.mcap");
    std::fs::copy(&drive, &twin).unwrap();
    let out = dir.path().join("out");
    let check = |o: ExportOptions, expect: &str| {
        let e = run(&o, &mut |_, _| {}).unwrap_err().to_string();
        assert!(e.contains(expect), "{e}");
        assert!(!out.exists(), "{e}: wrote {}", out.display());
    };
    check(
        options(vec![drive.clone(), twin], Format::Parquet, &out),
        "would both be recording=drive",
    );
    let mut o = options(vec![drive.clone()], Format::Parquet, &out);
    o.topics = vec!["/msas/[e01".to_owned()];
    check(o, "is not a pattern");
    let mut o = options(vec![drive.clone()], Format::Parquet, &out);
    o.topics = vec!["/nothing/*".to_owned()];
    check(o, "no topic matches");
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    check(options(vec![empty], Format::Parquet, &out), "empty.mcap");
}

#[test]
fn a_damaged_chunk_stops_the_export_and_the_rows_before_it_stay_readable() {
    let dir = tempfile::tempdir().unwrap();
    let drive = record("sim/drive/capture.txt", dir.path(), "drive");
    let mut bytes = std::fs::read(&drive).unwrap();
    // Garble the middle of the data section: a chunk whose CRC (or compression) fails.
    let middle = bytes.len() / 2;
    for b in &mut bytes[middle..middle + 64] {
        *b ^= 0x5a;
    }
    let damaged = dir.path().join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let out = dir.path().join("out");
    let mut o = options(vec![damaged], Format::Parquet, &out);
    o.messages_per_part = u64::MAX;
    let e = run(&o, &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("the rows before it are written"), "{e}");
    let rows: usize = read_parquet(&out, "magnetic", "damaged")
        .iter()
        .map(|b| b.num_rows())
        .sum();
    let total = magnetic_truth(&drive).len();
    assert!(rows > total / 4 && rows < total, "{rows} of {total}");
}

#[test]
fn a_recording_already_in_the_dataset_is_refused_and_replaced_whole_only_with_force() {
    let dir = tempfile::tempdir().unwrap();
    let drive = record("sim/drive/capture.txt", dir.path(), "drive");
    let sample = record("sample-drive.txt", dir.path(), "sample");
    let out = dir.path().join("dataset");
    run(
        &options(vec![drive.clone(), sample], Format::Parquet, &out),
        &mut |_, _| {},
    )
    .unwrap();
    // A part that an earlier, longer export of the drive left.
    let stale = out.join("magnetic/recording=drive/part-9.parquet");
    std::fs::copy(out.join("magnetic/recording=drive/part-0.parquet"), &stale).unwrap();
    let before = contents(&out);

    let e = run(
        &options(vec![drive.clone()], Format::Parquet, &out),
        &mut |_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("recording=drive already exists") && e.contains("--force"),
        "{e}"
    );
    assert_eq!(
        contents(&out),
        before,
        "refused before anything was written"
    );

    let mut o = options(vec![drive.clone()], Format::Parquet, &out);
    o.existing = msas_output::Existing::Replace;
    run(&o, &mut |_, _| {}).unwrap();
    assert!(!stale.exists(), "the partition is replaced as a whole");
    assert_eq!(
        magnetic_rows(&read_parquet(&out, "magnetic", "drive")),
        magnetic_truth(&drive)
    );
    let after = contents(&out);
    for (name, bytes) in &before {
        if name.contains("recording=sample") {
            assert_eq!(
                after.get(name),
                Some(bytes),
                "{name}: another recording's file"
            );
        }
    }
    let hidden = std::fs::read_dir(dir.path())
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with('.')
        })
        .count();
    assert_eq!(hidden, 0, "no temporary folder left beside the dataset");
}

#[test]
fn an_export_killed_part_way_leaves_the_dataset_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let first = record("sim/drive/capture.txt", dir.path(), "drive");
    run(
        &options(vec![first.clone()], Format::Parquet, &out),
        &mut |_, _| {},
    )
    .unwrap();
    let mut before = contents(&out);
    // A longer recording of the same name, exported over it and killed while it writes.
    let again = dir.path().join("again");
    std::fs::create_dir(&again).unwrap();
    let longer = record("sample-drive.txt", &again, "drive");
    let mut killed_part_way = 0;
    for _ in 0..5 {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_msas-analyze"))
            .arg("export")
            .arg(&longer)
            .args(["--force", "-q", "-o"])
            .arg(&out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let started = std::time::Instant::now();
        // Wait until the export has begun writing beside the dataset.
        let staging = loop {
            let found = std::fs::read_dir(dir.path()).unwrap().find_map(|e| {
                let e = e.unwrap();
                let name = e.file_name().to_string_lossy().into_owned();
                name.starts_with(".dataset.partial").then(|| e.path())
            });
            if let Some(found) = found {
                if !contents(&found).is_empty() {
                    break Some(found);
                }
            }
            if child.try_wait().unwrap().is_some() || started.elapsed().as_secs() > 60 {
                break None;
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        };
        match child.try_wait().unwrap() {
            Some(status) => {
                // Done before it could be killed: the new export, whole.
                assert!(status.success());
                assert_eq!(
                    magnetic_rows(&read_parquet(&out, "magnetic", "drive")),
                    magnetic_truth(&longer)
                );
                let mut o = options(vec![first.clone()], Format::Parquet, &out);
                o.existing = msas_output::Existing::Replace;
                run(&o, &mut |_, _| {}).unwrap();
                before = contents(&out);
            }
            None => {
                child.kill().unwrap();
                child.wait().unwrap();
                assert!(staging.is_some());
                assert!(
                    contents(&out) == before,
                    "a killed export leaves the earlier one, whole"
                );
                killed_part_way += 1;
            }
        }
    }
    assert!(killed_part_way >= 1, "no export was killed while it wrote");
    // What was there before is still a dataset every reader takes.
    assert_eq!(
        magnetic_rows(&read_parquet(&out, "magnetic", "drive")),
        magnetic_truth(&first)
    );
}

//! Splitting a recording into numbered files: read one after the other they hold exactly what
//! the unsplit file holds, every sample once, and each is a complete recording on its own.
#![allow(clippy::unwrap_used)]

use msas_mcap::Recording;
use msas_record::split::Split;
use msas_record::{convert_file_parts, ConvertFileOptions};
use msas_wire::testing::{capture_bytes, Pattern};

mod common;
use common::messages;

#[test]
fn split_files_hold_every_sample_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture.txt");
    std::fs::write(
        &capture,
        capture_bytes(&Pattern {
            seconds: 12,
            ..Pattern::default()
        }),
    )
    .unwrap();
    let whole = dir.path().join("whole.mcap");
    let one = convert_file_parts(
        &capture,
        &whole,
        &ConvertFileOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(one.files, vec![whole.clone()]);
    let all = messages(&whole);

    for (split, parts) in [
        (
            Split {
                max_bytes: None,
                max_seconds: Some(5),
            },
            3,
        ),
        (
            Split {
                max_bytes: Some(300 * 1024),
                max_seconds: None,
            },
            0,
        ),
    ] {
        let out = dir.path().join("run.mcap");
        let options = ConvertFileOptions {
            split,
            ..ConvertFileOptions::default()
        };
        let converted = convert_file_parts(&capture, &out, &options, &mut |_| {}).unwrap();
        if parts > 0 {
            assert_eq!(converted.files.len(), parts, "{split:?}");
            assert_eq!(converted.files[0], dir.path().join("run-001.mcap"));
        } else {
            assert!(
                converted.files.len() > 2,
                "{split:?}: {:?}",
                converted.files
            );
        }
        let mut joined = Vec::new();
        let mut last_end = 0;
        for (i, file) in converted.files.iter().enumerate() {
            let mut recording = Recording::open(file).unwrap();
            assert!(recording.array_config().unwrap().is_some(), "{file:?}");
            let info = recording.metadata("msas.recording").unwrap().unwrap();
            assert_eq!(info["part"], (i + 1).to_string());
            let part = messages(file);
            let first = part.iter().map(|m| m.1).min().unwrap();
            assert!(first >= last_end, "parts follow each other in time");
            last_end = part.iter().map(|m| m.1).max().unwrap();
            joined.extend(part);
        }
        joined.sort();
        assert_eq!(
            joined.len(),
            all.len(),
            "{split:?}: nothing lost, nothing twice"
        );
        assert!(joined == all, "{split:?}: the same messages as one file");
        assert_eq!(
            converted.report.topic_counts["/msas/e01/pni"],
            12 * 200,
            "the report counts over all parts"
        );
        for f in &converted.files {
            std::fs::remove_file(f).unwrap();
        }
    }
}

#[test]
fn parts_stay_within_the_split_size_and_one_part_keeps_the_plain_name() {
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture.txt");
    std::fs::write(
        &capture,
        capture_bytes(&Pattern {
            seconds: 30,
            ..Pattern::default()
        }),
    )
    .unwrap();
    let whole = dir.path().join("whole.mcap");
    convert_file_parts(
        &capture,
        &whole,
        &ConvertFileOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    let whole_bytes = std::fs::metadata(&whole).unwrap().len();

    for max_bytes in [whole_bytes / 7, whole_bytes / 3] {
        let out = dir.path().join("run.mcap");
        let options = ConvertFileOptions {
            split: Split {
                max_bytes: Some(max_bytes),
                max_seconds: None,
            },
            ..ConvertFileOptions::default()
        };
        let converted = convert_file_parts(&capture, &out, &options, &mut |_| {}).unwrap();
        let sizes: Vec<u64> = converted
            .files
            .iter()
            .map(|f| std::fs::metadata(f).unwrap().len())
            .collect();
        assert!(sizes.len() >= 3, "{max_bytes}: {sizes:?}");
        for (i, size) in sizes.iter().enumerate() {
            assert!(
                *size <= max_bytes,
                "part {} of {sizes:?} over {max_bytes}",
                i + 1
            );
        }
        // Not split needlessly small: every part but the last holds at least half the limit.
        for size in &sizes[..sizes.len() - 1] {
            assert!(*size > max_bytes / 2, "{sizes:?} for {max_bytes}");
        }
        assert!(
            !out.exists(),
            "the parts are numbered, the plain name unused"
        );
        for f in &converted.files {
            std::fs::remove_file(f).unwrap();
        }
    }

    // A limit the recording never reaches: one file, under the plain name.
    let out = dir.path().join("small.mcap");
    let options = ConvertFileOptions {
        split: Split {
            max_bytes: Some(whole_bytes * 2),
            max_seconds: None,
        },
        ..ConvertFileOptions::default()
    };
    let converted = convert_file_parts(&capture, &out, &options, &mut |_| {}).unwrap();
    assert_eq!(converted.files, vec![out.clone()]);
    assert!(!dir.path().join("small-001.mcap").exists());
    assert_eq!(messages(&out), messages(&whole));
}

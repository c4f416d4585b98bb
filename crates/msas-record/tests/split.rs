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

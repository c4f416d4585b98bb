//! Recovery of files cut short: every message of every complete chunk comes back, nothing
//! else, and the result is a valid, indexed MCAP file.
#![allow(clippy::unwrap_used)]

use msas_mcap::messages::{NmeaSentence, Timestamp};
use msas_mcap::{recover, schemas, Recording, RecordingWriter, WriterOptions};

/// Writes 50 groups of 100 sentences on two topics, closing a chunk after each group.
fn write_file(path: &std::path::Path) -> Vec<(String, u64)> {
    let mut writer = RecordingWriter::new(
        std::fs::File::create(path).unwrap(),
        "test",
        WriterOptions::default(),
    )
    .unwrap();
    let a = writer
        .channel("/gnss/nmea", schemas::NMEA_SENTENCE)
        .unwrap();
    let b = writer.channel("/other", schemas::NMEA_SENTENCE).unwrap();
    let mut written = Vec::new();
    for group in 0..50u64 {
        for i in 0..100u64 {
            let t = 1_565_006_400_000_000_000 + (group * 100 + i) * 5_000_000;
            let (channel, topic) = if i % 3 == 0 {
                (b, "/other")
            } else {
                (a, "/gnss/nmea")
            };
            let sentence = format!("$GPTXT,{group},{i}*00");
            writer
                .write(
                    channel,
                    t,
                    t,
                    &NmeaSentence {
                        timestamp: Timestamp::from_ns(t),
                        sentence,
                    },
                )
                .unwrap();
            written.push((topic.to_owned(), t));
        }
        writer.flush_chunk().unwrap();
    }
    writer.finish().unwrap();
    written
}

fn read_back(path: &std::path::Path) -> Vec<(String, u64)> {
    let recording = Recording::open(path).unwrap();
    let mut out: Vec<(String, u64)> = recording
        .messages::<NmeaSentence>(&["/gnss/nmea", "/other"])
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.topic.to_string(), m.log_time_ns)
        })
        .collect();
    out.sort_by_key(|m| m.1);
    out
}

#[test]
fn a_file_cut_anywhere_gives_back_every_message_of_its_complete_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.mcap");
    let written = write_file(&whole);
    let bytes = std::fs::read(&whole).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    // Where each chunk ends, and how many messages the chunks up to it hold.
    let mut ends = Vec::new();
    let mut total = 0;
    for index in &summary.chunk_indexes {
        let counts = summary.read_message_indexes(&bytes, index).unwrap();
        total += counts.values().map(Vec::len).sum::<usize>();
        ends.push((
            (index.chunk_start_offset + index.chunk_length) as usize,
            total,
        ));
    }
    assert_eq!(ends.len(), 50, "one chunk per group");
    for cut in [
        ends[0].0 - 1,
        ends[0].0,
        ends[7].0 + 13,
        ends[30].0 + 4000,
        ends[49].0,
        bytes.len() - 9,
    ] {
        let broken = dir.path().join("broken.mcap");
        std::fs::write(&broken, &bytes[..cut]).unwrap();
        let fixed = dir.path().join("fixed.mcap");
        let complete = ends.iter().rfind(|(end, _)| *end <= cut).map_or(0, |e| e.1);
        if complete == 0 {
            let err = recover(&broken, &fixed, "test").unwrap_err();
            assert!(err.to_string().contains("nothing to recover"), "{err}");
            assert!(!fixed.exists() && !dir.path().join("fixed.mcap.partial").exists());
            continue;
        }
        let report = recover(&broken, &fixed, "test").unwrap();
        let got = read_back(&fixed);
        assert_eq!(got.len(), complete, "cut at {cut}");
        assert_eq!(
            &got[..],
            &written[..complete],
            "cut at {cut}: a prefix, in order"
        );
        let kept: u64 = report.topic_counts.values().sum();
        assert_eq!(kept as usize, complete);
        let mut info = Recording::open(&fixed).unwrap();
        let record = info.metadata("msas.recording").unwrap().unwrap();
        assert_eq!(record["recovered"], "true");
    }
}

#[test]
fn a_complete_file_is_copied_whole_and_garbage_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.mcap");
    let written = write_file(&whole);
    let fixed = dir.path().join("fixed.mcap");
    let report = recover(&whole, &fixed, "test").unwrap();
    assert!(report.was_complete);
    assert_eq!(read_back(&fixed), written);

    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"this is not an mcap file at all").unwrap();
    let err = recover(&junk, &dir.path().join("out.mcap"), "test").unwrap_err();
    assert!(err.to_string().contains("not an MCAP file"), "{err}");
    assert!(!dir.path().join("out.mcap").exists());
    assert!(!dir.path().join("out.mcap.partial").exists());
}

#[test]
fn a_stub_without_a_complete_chunk_is_an_error_not_an_empty_file() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.mcap");
    write_file(&whole);
    let bytes = std::fs::read(&whole).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let first = &summary.chunk_indexes[0];
    let first_chunk_end = (first.chunk_start_offset + first.chunk_length) as usize;
    for stub_len in [8, 100, 300, first_chunk_end - 1] {
        let stub = dir.path().join("stub.mcap.partial");
        std::fs::write(&stub, &bytes[..stub_len]).unwrap();
        let fixed = dir.path().join("fixed.mcap");
        let err = recover(&stub, &fixed, "test").unwrap_err();
        assert!(
            err.to_string().contains("nothing to recover"),
            "{stub_len} bytes: {err}"
        );
        assert!(!fixed.exists(), "{stub_len} bytes: no output");
    }
}

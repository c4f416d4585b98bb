//! A file's indexes are its own word about itself: a recording whose summary names a chunk
//! beyond its end, or one larger than any recording's, is refused on opening with one line,
//! before anything is allocated from it.
#![allow(clippy::unwrap_used)]

use msas_mcap::messages::{NmeaSentence, Timestamp};
use msas_mcap::{schemas, Recording, RecordingWriter, WriterOptions};

fn write_file(path: &std::path::Path) {
    let mut writer = RecordingWriter::new(
        std::fs::File::create(path).unwrap(),
        "test",
        WriterOptions::default(),
    )
    .unwrap();
    let a = writer
        .channel("/gnss/nmea", schemas::NMEA_SENTENCE)
        .unwrap();
    for i in 0..100u64 {
        let t = 1_565_006_400_000_000_000 + i * 5_000_000;
        let sentence = NmeaSentence {
            timestamp: Timestamp::from_ns(t),
            sentence: format!("$GPTXT,{i}*00"),
        };
        writer.write(a, t, t, &sentence).unwrap();
    }
    writer.finish().unwrap();
}

fn u64_at(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap())
}

/// The byte offset of the first chunk index record's `chunk_length` field, found by walking
/// the summary section from the footer (MCAP spec: footer = op, length, summary_start,
/// summary_offset_start, summary_crc; chunk index = op 0x08, length, message_start_time,
/// message_end_time, chunk_start_offset, chunk_length, …).
fn chunk_length_field(bytes: &[u8]) -> usize {
    let footer = bytes.len() - 8 - (1 + 8 + 8 + 8 + 4);
    assert_eq!(bytes[footer], 0x02, "footer opcode");
    let mut at = u64_at(bytes, footer + 9) as usize;
    while at < footer {
        let op = bytes[at];
        let len = u64_at(bytes, at + 1) as usize;
        if op == 0x08 {
            return at + 9 + 24;
        }
        at += 9 + len;
    }
    panic!("no chunk index in the summary");
}

fn patched(dir: &std::path::Path, name: &str, value: u64) -> std::path::PathBuf {
    let good = dir.join("good.mcap");
    write_file(&good);
    let mut bytes = std::fs::read(&good).unwrap();
    let field = chunk_length_field(&bytes);
    bytes[field..field + 8].copy_from_slice(&value.to_le_bytes());
    // No summary CRC (0: not checked), so that the patched summary is judged on its content.
    let footer = bytes.len() - 8 - (1 + 8 + 8 + 8 + 4);
    let crc = footer + 1 + 8 + 8 + 8;
    bytes[crc..crc + 4].copy_from_slice(&[0; 4]);
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

#[test]
fn a_chunk_index_beyond_the_end_of_the_file_is_refused_on_opening() {
    let dir = tempfile::tempdir().unwrap();
    let path = patched(dir.path(), "beyond.mcap", 1 << 40);
    let error = Recording::open(&path).unwrap_err().to_string();
    assert!(error.contains("beyond the end of the file"), "{error}");
    assert!(error.contains("beyond.mcap"), "{error}");
    assert_eq!(error.lines().count(), 1, "{error}");
}

#[test]
fn the_untouched_file_opens_and_reads() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.mcap");
    write_file(&good);
    let recording = Recording::open(&good).unwrap();
    assert_eq!(recording.message_count("/gnss/nmea"), 100);
}

#[test]
fn a_chunk_request_beyond_the_file_is_an_error_not_an_allocation() {
    // Found by the `recording` fuzz target: the reader asked for a chunk the file's size does
    // not back, and the buffer was grown to it (out of memory).
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz/chunk-request-beyond-the-file.bin");
    let Ok(recording) = Recording::open(&path) else {
        return;
    };
    let topics: Vec<String> = recording.topics().into_iter().map(|t| t.topic).collect();
    let refs: Vec<&str> = topics.iter().map(String::as_str).collect();
    let mut messages = recording.raw_messages(&refs).unwrap();
    let mut error = None;
    loop {
        match messages.next_raw() {
            Ok(Some(_)) => {}
            Ok(None) => break,
            Err(e) => {
                error = Some(e.to_string());
                break;
            }
        }
    }
    let error = error.expect("the damaged chunk is reported");
    assert!(error.contains("beyond the end of the file"), "{error}");
}

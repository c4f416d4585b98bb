//! The stream path on arbitrary bytes: line splitting, classification (SLCAN, NMEA), CAN
//! decoding, the time model and the assembly of every message, into an in-memory sink that
//! counts them (no MCAP writer thread, no JSON, so that a run takes microseconds). Nothing may
//! panic, and the conversion finishes with the counts the report gives.
#![no_main]

use std::io::Cursor;

use libfuzzer_sys::fuzz_target;
use msas_mcap::MemorySink;
use msas_record::classify::classify;
use msas_record::convert::{ConvertOptions, Converter};
use msas_record::line::LineReader;

fuzz_target!(|data: &[u8]| {
    let options = ConvertOptions {
        array: Default::default(),
        source: "fuzz".to_owned(),
        time_offset_s: Some(1_565_006_400),
    };
    let mut converter =
        Converter::new(MemorySink::counting(), options).expect("a converter on memory");
    let mut reader = LineReader::new(Cursor::new(data));
    while let Some(line) = reader.next_line().expect("reading memory cannot fail") {
        converter
            .push(classify(line))
            .expect("a bad line is counted, never an error");
    }
    let (seen, report) = converter.finish().expect("the conversion finishes");
    assert_eq!(seen.metadata, ["msas.array", "msas.recording"]);
    assert_eq!(seen.topic_counts, report.topic_counts);
});

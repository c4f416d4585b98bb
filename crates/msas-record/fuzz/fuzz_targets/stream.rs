//! The whole stream path on arbitrary bytes: line splitting, classification (SLCAN, NMEA),
//! CAN decoding, the time model and the MCAP writer. Nothing may panic, and the conversion
//! must finish with a valid file.
#![no_main]

use std::io::Cursor;

use libfuzzer_sys::fuzz_target;
use msas_mcap::{RecordingWriter, WriterOptions};
use msas_record::classify::classify;
use msas_record::convert::{ConvertOptions, Converter};
use msas_record::line::LineReader;

fuzz_target!(|data: &[u8]| {
    let Ok(writer) =
        RecordingWriter::new(Cursor::new(Vec::new()), "fuzz", WriterOptions::default())
    else {
        return;
    };
    let options = ConvertOptions {
        array: Default::default(),
        source: "fuzz".to_owned(),
        time_offset_s: Some(1_565_006_400),
    };
    let mut converter = Converter::new(writer, options).expect("a converter on memory");
    let mut reader = LineReader::new(Cursor::new(data));
    while let Some(line) = reader.next_line().expect("reading memory cannot fail") {
        converter
            .push(classify(line))
            .expect("a bad line is counted, never an error");
    }
    let (sink, _) = converter.finish().expect("the conversion finishes");
    assert!(sink.into_inner().starts_with(b"\x89MCAP0\r\n"));
});

//! Properties of the stream parser over generated input: arbitrary bytes never panic and
//! never stop a conversion, and a valid line is never lost next to garbage.
#![allow(clippy::unwrap_used)]

use std::io::Cursor;

use msas_mcap::{RecordingWriter, WriterOptions};
use msas_record::classify::{classify, Classified};
use msas_record::convert::{ConvertOptions, Converter};
use msas_record::line::LineReader;
use msas_wire::encode::{frame_line, pni_payloads};
use proptest::prelude::*;

/// Every frame the parser finds in `bytes`: (identifier, data).
fn frames(bytes: &[u8]) -> Vec<(u32, Vec<u8>)> {
    let mut reader = LineReader::new(Cursor::new(bytes));
    let mut out = Vec::new();
    while let Some(line) = reader.next_line().unwrap() {
        match classify(line) {
            Classified::Sensor(_, raw) | Classified::Raw(raw, _) => {
                out.push((raw.id, raw.payload().to_vec()))
            }
            Classified::Nmea(..) | Classified::Rejected(_) => {}
        }
    }
    out
}

fn is_subsequence(needle: &[(u32, Vec<u8>)], hay: &[(u32, Vec<u8>)]) -> bool {
    let mut it = hay.iter();
    needle.iter().all(|n| it.any(|h| h == n))
}

/// Garbage: any bytes, line ends included, as line noise and binary packets would be.
fn garbage() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>(), 0..300)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_bytes_never_panic_and_the_conversion_finishes(bytes in prop::collection::vec(any::<u8>(), 0..4000)) {
        let writer = RecordingWriter::new(Cursor::new(Vec::new()), "test", WriterOptions::default()).unwrap();
        let mut converter = Converter::new(writer, ConvertOptions {
            array: Default::default(),
            source: "fuzz".to_owned(),
            time_offset_s: Some(1_565_006_400),
        }).unwrap();
        let mut reader = LineReader::new(Cursor::new(&bytes));
        while let Some(line) = reader.next_line().unwrap() {
            converter.push(classify(line)).unwrap();
        }
        let (sink, report) = converter.finish().unwrap();
        prop_assert!(sink.into_inner().starts_with(b"\x89MCAP0\r\n"));
        prop_assert!(report.counters.lines <= bytes.len() as u64 + 1);
    }

    #[test]
    fn valid_lines_survive_any_garbage_between_them(
        samples in prop::collection::vec((1u8..=11, any::<u16>(), any::<[i16; 3]>()), 1..40),
        noise in prop::collection::vec(garbage(), 41),
        ends in prop::collection::vec(prop::sample::select(vec!["\r", "\n", "\r\n"]), 41),
    ) {
        let mut stream = Vec::new();
        let mut expected = Vec::new();
        for (i, &(element, counter, raw)) in samples.iter().enumerate() {
            // Garbage, then a line end (noise is cut off at a line end, as on the wire), then
            // a valid frame.
            stream.extend_from_slice(&noise[i]);
            stream.extend_from_slice(ends[i].as_bytes());
            let [a, _] = pni_payloads(counter, raw.map(i32::from));
            let id = u16::from(element) | (3 << 5);
            stream.extend_from_slice(frame_line(id, &a).as_bytes());
            stream.extend_from_slice(ends[i + 1].as_bytes());
            expected.push((u32::from(id), a.to_vec()));
        }
        stream.extend_from_slice(&noise[40]);
        let found = frames(&stream);
        prop_assert!(is_subsequence(&expected, &found), "expected {:?}\nfound {:?}", expected, found);
    }
}

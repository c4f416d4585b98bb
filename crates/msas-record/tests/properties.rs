//! Properties of the stream parser over generated input: traffic with damaged lines never
//! panics, never stops a conversion and counts every line once, and a valid line is never
//! lost next to garbage.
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

/// What a piece of generated traffic is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Piece {
    /// A valid sensor frame line.
    Frame,
    /// A valid NMEA sentence.
    Nmea,
    /// A frame line with one byte changed or cut short.
    Damaged,
}

/// Traffic as a controller with a bad cable sends it: valid frame lines and NMEA sentences,
/// and frame lines with one byte replaced or cut short, each ended by a line end.
fn piece() -> impl Strategy<Value = (Vec<u8>, Piece)> {
    let frame = (1u8..=11, any::<u16>(), any::<[i16; 3]>(), any::<bool>()).prop_map(
        |(element, counter, raw, second)| {
            let [a, b] = pni_payloads(counter, raw.map(i32::from));
            let base = if second { 4 } else { 3 };
            let id = u16::from(element) | (base << 5);
            frame_line(id, if second { &b } else { &a }).into_bytes()
        },
    );
    prop_oneof![
        frame.clone().prop_map(|mut f| {
            f.push(b'\r');
            (f, Piece::Frame)
        }),
        Just((
            msas_wire::nmea::with_checksum(
                "GPRMC,120000.00,A,4807.038,N,01131.000,E,0.0,,050819,,,A"
            )
            .into_bytes()
            .into_iter()
            .chain(*b"\r\n")
            .collect(),
            Piece::Nmea
        )),
        (
            frame,
            any::<prop::sample::Index>(),
            any::<u8>(),
            any::<bool>()
        )
            .prop_map(|(mut f, at, byte, cut)| {
                let i = at.index(f.len());
                if cut {
                    f.truncate(i);
                } else if byte != b'\r' && byte != b'\n' {
                    f[i] = byte;
                }
                f.push(b'\n');
                (f, Piece::Damaged)
            }),
    ]
}

/// Garbage: any bytes, line ends included, as line noise and binary packets would be.
fn garbage() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>(), 0..300)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn near_valid_traffic_never_panics_and_every_line_is_counted_once(
        pieces in prop::collection::vec(piece(), 0..200),
    ) {
        let bytes: Vec<u8> = pieces.iter().flat_map(|(b, _)| b.iter().copied()).collect();
        let intact = pieces.iter().filter(|(_, kind)| *kind == Piece::Frame).count() as u64;
        let writer = RecordingWriter::new(Cursor::new(Vec::new()), "test", WriterOptions::default()).unwrap();
        let mut converter = Converter::new(writer, ConvertOptions {
            array: Default::default(),
            source: "fuzz".to_owned(),
            time_offset_s: Some(1_565_006_400),
        }).unwrap();
        let mut reader = LineReader::new(Cursor::new(&bytes));
        let mut lines = 0u64;
        while let Some(line) = reader.next_line().unwrap() {
            lines += 1;
            converter.push(classify(line)).unwrap();
        }
        let (sink, report) = converter.finish().unwrap();
        prop_assert!(sink.into_inner().starts_with(b"\x89MCAP0\r\n"));
        let c = &report.counters;
        prop_assert_eq!(c.lines, lines);
        // Each line is a decoded frame, a raw frame, an NMEA sentence or a rejection.
        prop_assert_eq!(
            c.frames_decoded + c.frames_raw_total() + c.nmea_sentences + c.lines_rejected(),
            lines,
            "{:?}", c
        );
        // Every intact frame decodes; a damaged one may still be a frame (a flipped data
        // digit), never more than one.
        prop_assert!(c.frames_decoded >= intact, "{} of {intact} intact frames", c.frames_decoded);
        prop_assert!(c.frames_decoded + c.frames_raw_total() <= pieces.len() as u64);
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

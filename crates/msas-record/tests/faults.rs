//! Fault injection (CONTRACT §1): a capture with corrupted lines converts, every intact line is
//! decoded, and the diagnostics count exactly the rejected lines by reason.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::{BTreeMap, BTreeSet};

use common::{check_samples, convert_bytes, read_all};
use msas_mcap::messages::{CanFrame, NmeaSentence, RecorderDiagnostics};
use msas_wire::can::msg;
use msas_wire::reject::Reject;
use msas_wire::testing::{generate, Pattern, Tag};

const START_NS: u64 = 1_565_006_400 * 1_000_000_000;

/// (element, message id, sample index) of a frame.
type FrameKey = (u8, u8, u64);

#[derive(Debug, Clone, Copy)]
enum Fault {
    NonHex,
    Truncated,
    MergedWithNext,
    OverLong,
}

/// Builds the pattern capture with a fault at every `every`-th line, cycling through the
/// kinds, plus binary garbage and controller traffic between lines; returns the bytes, the
/// destroyed frames and the expected rejection counts.
fn corrupted_capture(
    p: &Pattern,
    every: usize,
) -> (Vec<u8>, BTreeSet<FrameKey>, BTreeMap<Reject, u64>) {
    let mut lines: Vec<(String, Tag)> = Vec::new();
    generate(p, |line, tag| lines.push((line.to_owned(), tag)));
    let kinds = [
        Fault::NonHex,
        Fault::Truncated,
        Fault::MergedWithNext,
        Fault::OverLong,
    ];
    let mut out = Vec::new();
    let mut destroyed = BTreeSet::new();
    let mut rejected: BTreeMap<Reject, u64> = BTreeMap::new();
    let mut i = 0;
    let mut fault_number = 0;
    let mut nmea_seen = 0;
    let lose = |tag: &Tag, destroyed: &mut BTreeSet<FrameKey>| {
        if let Tag::Frame {
            element,
            msg,
            index,
        } = *tag
        {
            destroyed.insert((element, msg, index));
        }
    };
    while i < lines.len() {
        let (line, tag) = &lines[i];
        let is_nmea = matches!(tag, Tag::Nmea { .. });
        if is_nmea {
            nmea_seen += 1;
        }
        if is_nmea && nmea_seen % 4 == 0 {
            // Flip the checksum's last digit.
            let mut bad = line.clone();
            let last = bad.pop().unwrap();
            bad.push(if last == '0' { '1' } else { '0' });
            out.extend_from_slice(bad.as_bytes());
            out.extend_from_slice(b"\r\n");
            *rejected.entry(Reject::NmeaChecksum).or_default() += 1;
            i += 1;
            continue;
        }
        if !is_nmea && i % every == every / 2 && i + 1 < lines.len() {
            let kind = kinds[fault_number % kinds.len()];
            fault_number += 1;
            match kind {
                Fault::NonHex => {
                    let mut bad = line.clone().into_bytes();
                    bad[8] = b'G';
                    out.extend_from_slice(&bad);
                    *rejected.entry(Reject::BadHex).or_default() += 1;
                }
                Fault::Truncated => {
                    out.extend_from_slice(&line.as_bytes()[..line.len() / 2]);
                    *rejected.entry(Reject::DlcMismatch).or_default() += 1;
                }
                Fault::MergedWithNext => {
                    // The line end between two frames is lost: one line, both frames gone.
                    let (next, next_tag) = &lines[i + 1];
                    out.extend_from_slice(line.as_bytes());
                    out.extend_from_slice(next.as_bytes());
                    assert!(matches!(next_tag, Tag::Frame { .. }));
                    lose(next_tag, &mut destroyed);
                    // The second frame's `t` is not a hex digit.
                    *rejected.entry(Reject::BadHex).or_default() += 1;
                    lose(tag, &mut destroyed);
                    out.push(b'\r');
                    i += 2;
                    continue;
                }
                Fault::OverLong => {
                    out.extend_from_slice(line.as_bytes());
                    out.extend_from_slice(&[b'A'; 200]);
                    *rejected.entry(Reject::TooLong).or_default() += 1;
                }
            }
            out.push(b'\r');
            lose(tag, &mut destroyed);
            i += 1;
            continue;
        }
        out.extend_from_slice(line.as_bytes());
        out.extend_from_slice(if is_nmea { b"\r\n" } else { b"\r" });
        if i % 997 == 0 {
            // A binary UBX packet without line-end bytes, then a controller frame.
            out.extend_from_slice(&[0xB5, 0x62, 0x01, 0x07, 0x5C, 0x00, 0xFF, 0x80, 0x00]);
            out.push(b'\n');
            *rejected.entry(Reject::NotAscii).or_default() += 1;
            out.extend_from_slice(b"t42B101\r");
        }
        i += 1;
    }
    (out, destroyed, rejected)
}

#[test]
fn every_intact_line_survives_and_every_rejection_is_counted_by_reason() {
    let p = Pattern {
        seconds: 4,
        ..Pattern::default()
    };
    let (bytes, destroyed, rejected) = corrupted_capture(&p, 101);
    assert!(
        destroyed.len() > 200,
        "the test corrupts enough: {}",
        destroyed.len()
    );
    let out = convert_bytes(&bytes);

    for reason in Reject::ALL {
        assert_eq!(
            out.report.rejected(reason),
            rejected.get(&reason).copied().unwrap_or(0),
            "rejected for {}",
            reason.name()
        );
    }
    // Every sample is there unless one of its frames was destroyed, and each has its value.
    let found = check_samples(&out.path, &p, START_NS);
    let mut incomplete = 0;
    let mut lost_by_sensor = std::collections::BTreeMap::new();
    for &element in &p.elements {
        for (suffix, frames) in [
            ("pni", &[msg::PNI_XY, msg::PNI_Z][..]),
            ("kmx", &[msg::KMX_MAG][..]),
        ] {
            let topic = format!("/msas/e{element:02}/{suffix}");
            let want: Vec<u64> = (0..800)
                .filter(|&i| {
                    let lost = frames
                        .iter()
                        .filter(|&&m| destroyed.contains(&(element, m, i)))
                        .count();
                    if lost > 0 && lost < frames.len() {
                        incomplete += 1;
                    }
                    lost == 0
                })
                .collect();
            assert_eq!(found[&topic], want, "{topic}");
            lost_by_sensor.insert(format!("e{element:02}/{suffix}"), 800 - want.len() as u64);
        }
    }
    let imu_want: Vec<u64> = (0..800)
        .filter(|&i| {
            let lost = [msg::XSENS_ACC_A, msg::XSENS_ACC_B]
                .iter()
                .filter(|&&m| destroyed.contains(&(6, m, i)))
                .count();
            if lost == 1 {
                incomplete += 1;
            }
            lost == 0
        })
        .collect();
    assert_eq!(found["/msas/e06/imu"], imu_want);
    lost_by_sensor.insert("e06/imu".to_owned(), 800 - imu_want.len() as u64);
    assert_eq!(out.report.counters.incomplete_samples, incomplete);
    // Every sample that did not make it is counted against its sensor: KMX samples whose one
    // frame was destroyed as much as PNI samples missing a half.
    assert!(lost_by_sensor.values().any(|n| *n > 0));
    assert_eq!(out.report.counters.samples_lost, lost_by_sensor);

    // The diagnostics topic ends with the same counts.
    let (_, last) = read_all::<RecorderDiagnostics>(&out.path, "/msas/diagnostics")
        .last()
        .cloned()
        .unwrap();
    assert_eq!(last.samples_lost_by_sensor, lost_by_sensor);
    assert_eq!(last.samples_lost, lost_by_sensor.values().sum::<u64>());
    assert_eq!(last.lines_rejected, rejected.values().sum::<u64>());
    assert_eq!(last.nmea_checksum_errors, rejected[&Reject::NmeaChecksum]);
    assert_eq!(last.incomplete_samples, incomplete);

    // Valid NMEA all kept; controller frames kept raw.
    let nmea = read_all::<NmeaSentence>(&out.path, "/gnss/nmea");
    assert_eq!(nmea.len() as u64, 12 - rejected[&Reject::NmeaChecksum]);
    let raw = read_all::<CanFrame>(&out.path, "/msas/can/raw");
    assert!(!raw.is_empty());
    assert!(raw.iter().all(|(_, f)| f.id == 0x42B && f.data == "01"));
    assert_eq!(
        out.report.counters.frames_raw["controller"],
        raw.len() as u64
    );
}

#[test]
fn random_binary_garbage_between_lines_never_costs_a_valid_line() {
    let p = Pattern {
        seconds: 2,
        elements: vec![1, 2],
        imu_element: None,
        ..Pattern::default()
    };
    let mut lines = Vec::new();
    generate(&p, |line, tag| lines.push((line.to_owned(), tag)));
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut bytes = Vec::new();
    for (line, _) in &lines {
        bytes.extend_from_slice(line.as_bytes());
        bytes.extend_from_slice(b"\r\n");
        // Garbage of any bytes, line ends included, always followed by a line end.
        for _ in 0..(next() % 40) {
            bytes.push((next() & 0xFF) as u8);
        }
        bytes.push(b'\n');
    }
    let out = convert_bytes(&bytes);
    let found = check_samples(&out.path, &p, START_NS);
    for (topic, indices) in found {
        assert_eq!(indices, (0..400).collect::<Vec<_>>(), "{topic}");
    }
    assert!(out.report.counters.lines_rejected() > 0);
}

#[test]
fn dropped_frames_are_counter_gaps_and_the_rest_keeps_its_time() {
    let p = Pattern {
        seconds: 3,
        ..Pattern::default()
    };
    let mut bytes = Vec::new();
    generate(&p, |line, tag| {
        // Element 4 sends nothing for 40 SYNC pulses across the RST at 1 s.
        if let Tag::Frame {
            element: 4, index, ..
        } = tag
        {
            if (180..220).contains(&index) {
                return;
            }
        }
        bytes.extend_from_slice(line.as_bytes());
        bytes.push(b'\r');
    });
    let out = convert_bytes(&bytes);
    assert_eq!(out.report.counters.counter_gaps, 40);
    assert_eq!(out.report.counters.incomplete_samples, 0);
    let found = check_samples(&out.path, &p, START_NS);
    let want: Vec<u64> = (0..600).filter(|i| !(180..220).contains(i)).collect();
    assert_eq!(found["/msas/e04/pni"], want);
    assert_eq!(found["/msas/e05/pni"], (0..600).collect::<Vec<_>>());
}

//! The time model (CONTRACT §3): every sample lands exactly on its 5 ms grid point, whatever
//! happened to the GNSS, the RST pulses or the counters.
#![allow(clippy::unwrap_used)]

mod common;

use common::{all_indices, check_samples, convert_bytes, read_all};
use msas_mcap::messages::{Log, RecorderDiagnostics};
use msas_mcap::metadata::{RecordingInfo, TimeBase, RECORDING_METADATA};
use msas_mcap::Recording;
use msas_wire::testing::{capture_bytes, Pattern};

const START_NS: u64 = 1_565_006_400 * 1_000_000_000;

fn logs(path: &std::path::Path) -> Vec<String> {
    read_all::<Log>(path, "/msas/log")
        .into_iter()
        .map(|(_, l)| l.message)
        .collect()
}

#[track_caller]
fn check_every_sample_exact(p: &Pattern, start_ns: u64) -> common::Converted {
    let out = convert_bytes(&capture_bytes(p));
    let found = check_samples(&out.path, p, start_ns);
    let want = all_indices(p);
    for (topic, indices) in &found {
        assert_eq!(indices, &want, "{topic} holds every sample, in order");
    }
    out
}

#[test]
fn a_clean_capture_is_on_the_utc_grid() {
    let p = Pattern::default();
    let out = check_every_sample_exact(&p, START_NS);
    assert_eq!(out.report.time_base, TimeBase::Utc);
    assert_eq!(
        out.report.time_span_ns,
        Some((START_NS, START_NS + 4_995_000_000))
    );
    assert!(logs(&out.path).is_empty(), "{:?}", logs(&out.path));
}

#[test]
fn a_gnss_outage_of_10_s_is_bridged_by_counting_epochs() {
    let p = Pattern {
        seconds: 16,
        gnss_outage: 3..13,
        ..Pattern::default()
    };
    let out = check_every_sample_exact(&p, START_NS);
    assert_eq!(out.report.counters.time_corrections, 0);
    let logs = logs(&out.path);
    assert!(
        logs.iter().any(|l| l.starts_with("GNSS time lost")),
        "{logs:?}"
    );
    assert!(
        logs.iter()
            .any(|l| l == "GNSS time regained after 10 s without it"),
        "{logs:?}"
    );
    // Fixes only where the receiver sent them.
    assert_eq!(out.report.topic_counts["/gnss/fix"], 6);
}

#[test]
fn a_missed_rst_lets_the_counter_run_past_199() {
    let p = Pattern {
        seconds: 6,
        missed_rst: vec![2],
        ..Pattern::default()
    };
    let out = check_every_sample_exact(&p, START_NS);
    assert_eq!(out.report.counters.missed_rst, 1);
    assert_eq!(out.report.counters.counter_gaps, 0);
    let logs = logs(&out.path);
    assert!(
        logs.iter()
            .any(|l| l == "RST missed: the epoch ran 2 s (counter reached 399)"),
        "{logs:?}"
    );
    let diagnostics = read_all::<RecorderDiagnostics>(&out.path, "/msas/diagnostics");
    assert_eq!(diagnostics.last().unwrap().1.missed_rst, 1);
}

#[test]
fn a_missed_rst_without_gnss_in_that_epoch_still_counts_right() {
    let p = Pattern {
        seconds: 6,
        missed_rst: vec![2, 3],
        gnss_outage: 1..5,
        ..Pattern::default()
    };
    let out = check_every_sample_exact(&p, START_NS);
    assert_eq!(out.report.counters.missed_rst, 2);
    assert_eq!(out.report.counters.time_corrections, 0);
}

#[test]
fn the_16_bit_counter_wraps_when_rst_is_missing_for_minutes() {
    let p = Pattern {
        seconds: 330,
        elements: vec![3],
        imu_element: None,
        missed_rst: (1..330).collect(),
        gnss_outage: 2..330,
        ..Pattern::default()
    };
    let out = check_every_sample_exact(&p, START_NS);
    assert_eq!(out.report.counters.missed_rst, 329);
}

#[test]
fn a_capture_starting_mid_epoch_keeps_the_first_samples_time() {
    let p = Pattern {
        first_counter: 137,
        ..Pattern::default()
    };
    let out = check_every_sample_exact(&p, START_NS);
    let pni = read_all::<msas_mcap::messages::MagneticField>(&out.path, "/msas/e01/pni");
    assert_eq!(pni[0].0, START_NS + 137 * 5_000_000);
    assert_eq!(pni[0].1.counter, 137);
}

#[test]
fn gnss_that_starts_late_still_anchors_the_earlier_epochs() {
    let p = Pattern {
        seconds: 8,
        gnss_outage: 0..5,
        ..Pattern::default()
    };
    check_every_sample_exact(&p, START_NS);
}

#[test]
fn a_capture_without_gnss_is_relative_from_zero_and_says_so() {
    let p = Pattern {
        gnss: false,
        first_counter: 20,
        ..Pattern::default()
    };
    let out = check_every_sample_exact(&p, 0);
    assert_eq!(out.report.time_base, TimeBase::Relative);
    let mut recording = Recording::open(&out.path).unwrap();
    let info =
        RecordingInfo::from_entries(&recording.metadata(RECORDING_METADATA).unwrap().unwrap())
            .unwrap();
    assert_eq!(info.time_base, TimeBase::Relative);
    assert_eq!(info.counts["frames_decoded"], 35 * 980);
    assert!(!out.report.topic_counts.contains_key("/gnss/fix"));
}

#[test]
fn kmx_accelerations_and_xsens_angular_rates_are_decoded_when_sent() {
    use msas_mcap::messages::{Acceleration, Imu};
    use msas_wire::can::msg;
    use msas_wire::testing::{gyro_value, value, xsens_value};
    let p = Pattern {
        seconds: 2,
        elements: vec![2, 6],
        kmx_acc: true,
        gyro: true,
        ..Pattern::default()
    };
    let out = convert_bytes(&capture_bytes(&p));
    let acc = read_all::<Acceleration>(&out.path, "/msas/e02/kmx_acc");
    assert_eq!(acc.len(), 400);
    let g_per_count = 9.80665 / 16384.0;
    for (t, a) in acc {
        let index = common::index_of(t, START_NS);
        let raw = value(2, msg::KMX_ACC, index).map(|v| f64::from(v as i16));
        assert_eq!([a.x, a.y, a.z], raw.map(|r| r * g_per_count));
    }
    let imu = read_all::<Imu>(&out.path, "/msas/e06/imu");
    assert_eq!(imu.len(), 400);
    for (t, m) in imu {
        let index = common::index_of(t, START_NS);
        let gyro = m.gyro.expect("angular rate present");
        assert_eq!([gyro.x, gyro.y, gyro.z], gyro_value(index).map(f64::from));
        assert_eq!(
            [m.accel.x, m.accel.y, m.accel.z],
            xsens_value(index).map(f64::from)
        );
    }
}

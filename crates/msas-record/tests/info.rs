//! `msas-record info`: what a recording holds, as the recorder counted it while writing.
#![allow(clippy::unwrap_used)]

use std::process::Command;

use msas_sim::capture::Faults;
use msas_sim::drive::DriveOptions;
use msas_sim::{simulate_to_dir, Scenario, SimOptions};

fn info(args: &[&std::ffi::OsStr]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_msas-record"))
        .arg("info")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

/// A drive with lost frames, a missed RST and a 20 s GNSS outage: `info` reports the counts
/// the recorder printed when it wrote the file, per sensor, and the outage.
#[test]
fn info_reports_the_counts_the_recorder_printed() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::Drive(DriveOptions {
        runs: 2,
        route_length_m: 120.0,
        ..DriveOptions::default()
    });
    let sim = SimOptions {
        faults: Faults {
            drop_rate: 0.002,
            missed_rst: 1,
            gnss_outages: vec![(10, 20)],
            ..Faults::default()
        },
        ..SimOptions::default()
    };
    let (written, truth) = simulate_to_dir(&scenario, &sim, dir.path()).unwrap();
    let mcap = dir.path().join("drive.mcap");
    let report =
        msas_record::convert_file(&written.capture, &mcap, &Default::default(), &mut |_| {})
            .unwrap();
    let (ok, stdout, stderr) = info(&[mcap.as_os_str(), "--json".as_ref()]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    // Per sensor: the samples written and the samples the recorder counted lost.
    let sensors = v["sensors"].as_array().unwrap();
    assert_eq!(
        sensors.len(),
        report
            .topic_counts
            .keys()
            .filter(|t| msas_mcap::topics::parse_sensor_topic(t).is_some())
            .count()
    );
    let mut lost_total = 0;
    for s in sensors {
        let topic = s["topic"].as_str().unwrap();
        assert_eq!(s["samples"], report.topic_counts[topic], "{topic}");
        let sensor = s["sensor"].as_str().unwrap();
        let lost = report
            .counters
            .samples_lost
            .get(sensor)
            .copied()
            .unwrap_or(0);
        assert_eq!(s["lost"], lost, "{sensor}");
        lost_total += lost;
    }
    assert!(lost_total > 0, "the faults cost samples");
    assert_eq!(
        v["counts"]["frames_decoded"],
        report.counters.frames_decoded
    );
    assert_eq!(
        v["counts"]["lines_rejected"],
        report.counters.lines_rejected()
    );
    assert_eq!(v["counts"]["samples_lost"], lost_total);
    let (first, last) = report.time_span_ns.unwrap();
    assert_eq!(v["first_log_time_ns"], first);
    assert_eq!(v["last_log_time_ns"], last);
    assert_eq!(v["time_base"], "utc");
    // GNSS: every fix, and the outage as the longest gap.
    assert_eq!(v["gnss"]["fixes"], report.topic_counts["/gnss/fix"]);
    let gap = v["gnss"]["longest_gap_s"].as_f64().unwrap();
    assert!((20.0..=22.0).contains(&gap), "longest gap {gap} s");
    let covered = v["gnss"]["covered_share"].as_f64().unwrap();
    let duration = v["duration_s"].as_f64().unwrap();
    let expect = 1.0 - 20.0 / duration.ceil();
    assert!((covered - expect).abs() < 0.03, "{covered} vs {expect}");
    // Where: the route's ends (the simulator's truth) lie in the extent, and the far end,
    // where every run heads back, is among the turns, within the receiver's error.
    let metres = |p: &serde_json::Value, lat: f64, lon: f64| {
        let north = (p["lat"].as_f64().unwrap() - lat) * 111_132.0;
        let east = (p["lon"].as_f64().unwrap() - lon) * 111_320.0 * lat.to_radians().cos();
        north.hypot(east)
    };
    let route = &truth.drive.as_ref().unwrap().paths[0];
    let [sw, ne] = [&v["gnss"]["extent"][0], &v["gnss"]["extent"][1]];
    for end in [route.start, route.end] {
        let (lat, lon) = (end.lat, end.lon);
        let inside = sw["lat"].as_f64().unwrap() <= lat + 1e-4
            && sw["lon"].as_f64().unwrap() <= lon + 1e-4
            && ne["lat"].as_f64().unwrap() >= lat - 1e-4
            && ne["lon"].as_f64().unwrap() >= lon - 1e-4;
        assert!(inside, "{end:?} outside {sw} - {ne}");
    }
    let turns = v["gnss"]["turns"].as_array().unwrap();
    assert!(
        (turns.iter()).any(|t| metres(t, route.end.lat, route.end.lon) < 15.0),
        "no turn near the route's end {:?}: {turns:?}",
        route.end
    );
    assert!(v["gnss"]["first_fix"]["t_s"].as_f64().unwrap() < 2.0);
    // The table says the same.
    let (ok, table, _) = info(&[mcap.as_os_str()]);
    assert!(ok);
    assert!(table.contains("2019-08-05T12:00:00.000Z"), "{table}");
    let line = |key: &str| {
        table
            .lines()
            .find(|l| l.split_whitespace().next() == Some(key))
            .map(|l| l.split_whitespace().last().unwrap().to_owned())
    };
    assert_eq!(
        line("frames_decoded"),
        Some(report.counters.frames_decoded.to_string()),
        "{table}"
    );
    assert_eq!(line("e03/pni").map(|_| ()), Some(()), "{table}");
    assert!(table.contains("first fix"), "{table}");
    assert!(table.contains("turns"), "{table}");
}

#[test]
fn info_on_something_that_is_not_a_recording_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("notes.mcap");
    std::fs::write(&bad, "not a recording").unwrap();
    let (ok, _, stderr) = info(&[bad.as_os_str()]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("notes.mcap"), "{stderr}");
}

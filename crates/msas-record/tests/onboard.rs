//! Tracking on board (CONTRACT §11): a simulated train's capture played into a
//! pseudo-terminal at the array's rate, `msas-record --port … --map MAPDIR --foxglove`
//! records it and tracks the train as it goes. Every estimate must reach the file (and the
//! live view, in the same write) while the train records, the samples must be those of an
//! offline conversion, and the estimates those of `msas-analyze track` on the finished
//! recording. An estimate is written within 100 ms (99th percentile) of the arrival of the
//! newest sample it rests on: the samples wait only for the field filter, and the GNSS fix,
//! whose sentence follows the samples of its second, is used `gnss.fix_delay_s` after its
//! time on board and afterwards alike.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use msas_analyze::network::map::{build_map, MapOptions};
use msas_analyze::network::output::row_messages;
use msas_analyze::network::track::{track, TrackOptions};
use msas_mcap::messages::TrackEstimate;
use msas_mcap::Recording;
use msas_record::{convert_file, ConvertFileOptions};
use msas_sim::network::{simulate_network, NetworkOptions};

mod common;

/// Seconds of the test run played live.
const LIVE_S: f64 = 60.0;

/// A 1.5 km network mapped from one survey run per route; gives the map, the first test
/// run's capture and how long it lasts, s.
fn world(dir: &Path) -> (PathBuf, PathBuf, f64) {
    let options = NetworkOptions {
        length_m: 1500.0,
        switch_m: 700.0,
        tunnel_m: (300.0, 1300.0),
        survey_runs: 1,
        test_runs: 1,
        ..NetworkOptions::default()
    };
    let sim = dir.join("sim");
    let written = simulate_network(&options, &Default::default(), &sim, &mut |_, _| {}).unwrap();
    let mut surveys = Vec::new();
    let mut test = None;
    for (run, folder) in written.info.runs.iter().zip(&written.runs) {
        if run.kind == "survey" {
            let mcap = folder.join("rec.mcap");
            let capture = folder.join("capture.txt");
            convert_file(&capture, &mcap, &ConvertFileOptions::default(), &mut |_| {}).unwrap();
            surveys.push(mcap);
        } else {
            let truth: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(folder.join("truth.json")).unwrap())
                    .unwrap();
            let times = truth["network"]["unix_time_s"].as_array().unwrap();
            let span_s = times.last().unwrap().as_f64().unwrap() - times[0].as_f64().unwrap();
            test.get_or_insert((folder.join("capture.txt"), span_s));
        }
    }
    let map = dir.join("map");
    build_map(
        &MapOptions {
            recordings: surveys,
            tracks: written.tracks.clone(),
            calibration: None,
            output: map.clone(),
            existing: msas_output::Existing::Refuse,
        },
        &|_, _| {},
    )
    .unwrap();
    let (capture, span_s) = test.unwrap();
    (map, capture, span_s)
}

/// The first `seconds` of a capture `total_s` long (whole lines, which SLCAN ends with CR),
/// with how long they span.
fn first_seconds(capture: &Path, total_s: f64, seconds: f64) -> (Vec<u8>, f64) {
    let bytes = std::fs::read(capture).unwrap();
    // The array sends at a steady rate: the bytes of a span are its share of the whole.
    let mut cut = ((bytes.len() as f64) * (seconds / total_s)).min(bytes.len() as f64) as usize;
    while cut < bytes.len() && !matches!(bytes[cut - 1], b'\r' | b'\n') {
        cut += 1;
    }
    (bytes[..cut].to_vec(), seconds.min(total_s))
}

#[test]
fn tracking_live_puts_every_estimate_in_the_file_as_it_goes_equal_to_track_afterwards() {
    let dir = tempfile::tempdir().unwrap();
    let (map, capture, total_s) = world(dir.path());
    let (bytes, seconds) = first_seconds(&capture, total_s, LIVE_S);
    let (master, slave, slave_path) = common::serial_pty();
    let output = dir.path().join("live.mcap");
    let child = Command::new(env!("CARGO_BIN_EXE_msas-record"))
        .arg("--port")
        .arg(&slave_path)
        .arg("-o")
        .arg(&output)
        .arg("--map")
        .arg(&map)
        .args(["--gnss-wait", "10", "--foxglove", "127.0.0.1:0"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let controller = common::Controller::start(master, bytes.clone(), seconds);
    drop(slave);
    let deadline = Instant::now() + Duration::from_secs(180);
    while controller.written() < bytes.len() {
        assert!(Instant::now() < deadline, "the controller could not write");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(2));
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGINT,
    )
    .unwrap();
    let out = child.wait_with_output().unwrap();
    controller.close();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(0), "{stderr}");

    // The tracker kept up, skipped nothing, used no fix late, and said how late its
    // estimates came: within 100 ms of the newest sample they rest on (99th percentile).
    let line = (stderr.lines())
        .find(|l| l.starts_with("tracked "))
        .unwrap_or_else(|| panic!("no tracker summary in: {stderr}"));
    assert!(!stderr.contains("skipped"), "{stderr}");
    assert!(!stderr.contains("later than"), "{stderr}");
    let p99_ms: f64 = line
        .split("p99 ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(p99_ms < 100.0, "{stderr}");
    eprintln!("{line}");

    // The samples are those of an offline conversion of the same bytes.
    let raw = std::fs::read(output.with_extension("capture.txt")).unwrap();
    assert_eq!(raw, bytes);
    let offline = dir.path().join("offline.mcap");
    let plain = dir.path().join("offline.txt");
    std::fs::write(&plain, &bytes).unwrap();
    convert_file(
        &plain,
        &offline,
        &ConvertFileOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    let sensors = |path: &Path| {
        let mut m = common::messages(path);
        m.retain(|(topic, ..)| topic.starts_with("/msas/e") || topic.starts_with("/gnss/"));
        m
    };
    assert!(sensors(&output) == sensors(&offline));

    // The estimates are those of `track` on the finished recording.
    let recording = Recording::open(&output).unwrap();
    let live: Vec<(u64, TrackEstimate)> = recording
        .messages::<TrackEstimate>(&["/msas/track"])
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.log_time_ns, m.message)
        })
        .collect();
    let (_, tracked) = track(&TrackOptions::new(output.clone(), map.clone()), &mut |_| {}).unwrap();
    let after: Vec<(u64, TrackEstimate)> = (tracked.rows.iter())
        .map(|r| {
            let (t_ns, _, estimate) = row_messages(r);
            (t_ns, estimate)
        })
        .collect();
    assert!(after.len() as f64 > 8.0 * seconds, "{} rows", after.len());
    assert_eq!(live.len(), after.len());
    assert!(live == after, "the live estimates equal those of track");
    // The train was found: the last estimate holds a place on a track.
    let last = &live.last().unwrap().1;
    assert_eq!(last.status, "tracking", "{last:?}");
}

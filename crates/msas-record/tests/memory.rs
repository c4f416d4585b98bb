//! The recorder's memory stays bounded whatever the capture: a dead RST line (the counter
//! never falls, so no epoch ever ends by itself) over ten minutes of the whole array's frames.
//! Its own test binary, so that the peak memory of the children it waits for is this
//! conversion's alone.
#![allow(clippy::unwrap_used)]

use std::io::Write as _;

use msas_mcap::Recording;
use msas_wire::testing::{generate, Pattern, Tag};

#[test]
fn a_dead_rst_line_over_ten_minutes_stays_under_200_mb_and_keeps_every_sample_time() {
    let seconds = 600;
    let pattern = Pattern {
        seconds,
        // The RST line dead from the first second on.
        missed_rst: (1..seconds).collect(),
        ..Pattern::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("dead-rst.txt");
    let mut file = std::io::BufWriter::new(std::fs::File::create(&capture).unwrap());
    let mut frames = 0u64;
    generate(&pattern, |line, tag| {
        file.write_all(line.as_bytes()).unwrap();
        file.write_all(match tag {
            Tag::Frame { .. } => {
                frames += 1;
                b"\r"
            }
            Tag::Nmea { .. } => b"\r\n",
        })
        .unwrap();
    });
    file.flush().unwrap();
    drop(file);
    assert!(frames > 2_600_000, "{frames} frames");

    let output = dir.path().join("dead-rst.mcap");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_msas-record"))
        .arg(&capture)
        .arg("-o")
        .arg(&output)
        .arg("--quiet")
        .status()
        .unwrap();
    assert!(status.success());
    let usage =
        nix::sys::resource::getrusage(nix::sys::resource::UsageWho::RUSAGE_CHILDREN).unwrap();
    let peak_mb = usage.max_rss() as f64 / 1024.0;
    eprintln!("msas-record on {frames} frames with the RST line dead: peak {peak_mb:.0} MB");
    assert!(peak_mb < 200.0, "peak memory {peak_mb:.0} MB");

    // Every sample, at its time: the first PPS plus 5 ms a sample.
    let recording = Recording::open(&output).unwrap();
    let mut times = Vec::new();
    let mut messages = recording.raw_messages(&["/msas/e01/pni"]).unwrap();
    while let Some(m) = messages.next_raw().unwrap() {
        times.push(m.log_time_ns);
    }
    assert_eq!(times.len() as u64, seconds * 200);
    let start_ns = pattern.start_utc_s as u64 * 1_000_000_000;
    for (k, t) in times.iter().enumerate() {
        assert_eq!(*t, start_ns + k as u64 * 5_000_000, "sample {k}");
    }
}

//! Bad recordings given to every command: one line that names the problem, a non-zero exit,
//! no panic, and nothing written where the results would go.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use msas_mcap::messages::{NmeaSentence, Timestamp};
use msas_mcap::{schemas, RecordingWriter, WriterOptions};

/// The bad inputs, each with what its error must say.
fn bad_inputs(dir: &Path) -> Vec<(&'static str, PathBuf, &'static str)> {
    let not_mcap = dir.join("notes.mcap");
    std::fs::write(&not_mcap, "hello, this is text").unwrap();

    // A real recording, cut in the middle (no summary, no footer).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/sim/station");
    let whole = dir.join("whole.mcap");
    msas_record::convert_file(
        &root.join("capture.txt"),
        &whole,
        &Default::default(),
        &mut |_| {},
    )
    .unwrap();
    let bytes = std::fs::read(&whole).unwrap();
    let truncated = dir.join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();

    // A valid MCAP file with other topics only.
    let foreign = dir.join("foreign.mcap");
    let mut writer = RecordingWriter::new(
        std::fs::File::create(&foreign).unwrap(),
        "test",
        WriterOptions::default(),
    )
    .unwrap();
    let channel = writer.channel("/chatter", schemas::NMEA_SENTENCE).unwrap();
    for i in 0..100u64 {
        let m = NmeaSentence {
            timestamp: Timestamp::from_ns(i),
            sentence: "hello".to_owned(),
        };
        writer.write(channel, i, i, &m).unwrap();
    }
    writer.finish().unwrap();

    // A valid MCAP file with nothing in it.
    let empty = dir.join("empty.mcap");
    RecordingWriter::new(
        std::fs::File::create(&empty).unwrap(),
        "test",
        WriterOptions::default(),
    )
    .unwrap()
    .finish()
    .unwrap();

    vec![
        ("not MCAP", not_mcap, "not an MCAP file"),
        ("truncated", truncated, "truncated"),
        ("no MSAS topics", foreign, "holds no MSAS topics"),
        ("empty", empty, "is an empty recording"),
    ]
}

fn commands(
    input: &Path,
    out: &Path,
    tracks: &Path,
) -> Vec<(&'static str, Vec<std::ffi::OsString>)> {
    let os = |s: &str| std::ffi::OsString::from(s);
    vec![
        (
            "map",
            vec![
                os("map"),
                input.into(),
                os("--tracks"),
                tracks.into(),
                os("-o"),
                out.into(),
                os("--quiet"),
            ],
        ),
        (
            "place",
            vec![
                os("place"),
                input.into(),
                os("--tracks"),
                tracks.into(),
                os("-o"),
                out.into(),
                os("--quiet"),
            ],
        ),
        (
            "calibrate",
            vec![
                os("calibrate"),
                input.into(),
                os("-o"),
                out.join("calibration.json").into(),
                os("--quiet"),
            ],
        ),
        (
            "localize",
            vec![
                os("localize"),
                input.into(),
                os("--start"),
                os("48.0867,11.28"),
                os("--end"),
                os("48.0869,11.2847"),
                os("-o"),
                out.into(),
                os("--quiet"),
            ],
        ),
        (
            "neighbor-train",
            vec![
                os("neighbor-train"),
                input.into(),
                os("-o"),
                out.into(),
                os("--quiet"),
            ],
        ),
        (
            "export",
            vec![
                os("export"),
                input.into(),
                os("-o"),
                out.into(),
                os("--quiet"),
            ],
        ),
    ]
}

#[test]
fn every_command_refuses_every_bad_recording_in_one_line_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // A network of one straight track, for the commands that place a recording on one.
    let tracks = dir.path().join("tracks.geojson");
    std::fs::write(
        &tracks,
        r#"{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"id":"A"},"geometry":{"type":"LineString","coordinates":[[11.28,48.0867],[11.2847,48.0869]]}}]}"#,
    )
    .unwrap();
    for (what, input, expect) in bad_inputs(dir.path()) {
        let out = dir.path().join(format!("out-{}", what.replace(' ', "-")));
        for (command, args) in commands(&input, &out, &tracks) {
            let result = Command::new(env!("CARGO_BIN_EXE_msas-analyze"))
                .args(&args)
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&result.stderr);
            let case = format!("{command} on a {what} file");
            assert_eq!(result.status.code(), Some(1), "{case}: {stderr}");
            assert!(!stderr.contains("panicked"), "{case}: {stderr}");
            assert_eq!(stderr.trim_end().lines().count(), 1, "{case}: {stderr}");
            assert!(
                stderr.starts_with("msas-analyze: error: "),
                "{case}: {stderr}"
            );
            assert!(
                stderr.contains(expect),
                "{case}: {expect:?} not in {stderr}"
            );
            assert!(!out.exists(), "{case}: {} was written", out.display());
        }
    }
}

#[test]
fn a_pace_too_slow_to_represent_is_one_line_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    for rate in ["1e-300", "-1", "NaN", "inf"] {
        let result = Command::new(env!("CARGO_BIN_EXE_msas-analyze"))
            .args([
                "track",
                "rec.mcap",
                "--map",
                "map",
                "--foxglove",
                "127.0.0.1:0",
            ])
            .arg(format!("--rate={rate}"))
            .arg("-o")
            .arg(dir.path().join("out"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert_eq!(result.status.code(), Some(1), "{rate}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{rate}: {stderr}");
        assert!(stderr.contains("--rate must be"), "{rate}: {stderr}");
    }
}

/// A program that calls the analyses' library, not the command line, meets the same checks
/// of its numbers: an error that names the option, not a panic or a division by zero.
#[test]
fn a_library_caller_gets_the_option_checks_the_command_line_has() {
    use msas_analyze::network::track::{track, TrackOptions};
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("rec.mcap");
    let few = TrackOptions {
        particles: 0,
        ..TrackOptions::new(mcap.clone(), dir.path().join("map"))
    };
    let e = track(&few, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("--particles must be 10 to 100000, not 0"), "{e}");
    let backwards = TrackOptions {
        start_unix_s: Some(20.0),
        end_unix_s: Some(10.0),
        ..TrackOptions::new(mcap.clone(), dir.path().join("map"))
    };
    let e = track(&backwards, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("is not before --to-s"), "{e}");
    let s = msas_sim::Scenario::Drive(msas_sim::drive::DriveOptions {
        route_length_m: 0.0,
        ..Default::default()
    });
    let e = msas_sim::simulate_to_dir(&s, &Default::default(), &dir.path().join("sim"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("--length-m must be 20 to 20000 m"), "{e}");
    assert!(!dir.path().join("sim").exists(), "nothing written");
}

//! The `msas-record` binary: a summary on success, one clear line and a non-zero exit on bad
//! input, and no output file left behind by a failed conversion.
#![allow(clippy::unwrap_used)]

mod common;

use std::process::Command;

use msas_wire::testing::{capture_bytes, Pattern};

fn record(args: &[&std::ffi::OsStr]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_msas-record"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn converting_prints_the_summary_table_and_writes_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("drive.txt");
    std::fs::write(&input, capture_bytes(&Pattern::default())).unwrap();
    let (ok, stderr) = record(&[input.as_os_str()]);
    assert!(ok, "{stderr}");
    assert!(dir.path().join("drive.mcap").exists());
    assert!(!dir.path().join("drive.mcap.partial").exists());
    for expect in [
        "/msas/e01/pni                         1000",
        "/msas/e06/imu                         1000",
        "CAN frames decoded                   35000",
        "lines rejected                           0",
        "time base: UTC (GNSS)",
        "time span: 2019-08-05T12:00:00.000Z to 2019-08-05T12:00:04.995Z (4.995 s)",
    ] {
        assert!(stderr.contains(expect), "{expect:?} not in\n{stderr}");
    }
}

#[test]
fn a_missing_capture_is_one_line_naming_it() {
    let (ok, stderr) = record(&["/nonexistent/capture.txt".as_ref()]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("msas-record: error: cannot open capture /nonexistent/capture.txt:"),
        "{stderr}"
    );
}

#[test]
fn an_unwritable_output_is_one_line_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("drive.txt");
    std::fs::write(&input, capture_bytes(&Pattern::default())).unwrap();
    let (ok, stderr) = record(&[
        input.as_os_str(),
        "-o".as_ref(),
        "/nonexistent-dir/out.mcap".as_ref(),
    ]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with(
            "msas-record: error: output /nonexistent-dir/out.mcap: folder /nonexistent-dir does not exist"
        ),
        "{stderr}"
    );
}

#[test]
fn a_capture_without_msas_traffic_is_refused_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("notes.txt");
    std::fs::write(&input, "hello\nthis is not a capture\n\u{1}\u{2}\n").unwrap();
    let out = dir.path().join("notes.mcap");
    let (ok, stderr) = record(&[input.as_os_str(), "-o".as_ref(), out.as_os_str()]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("holds no MSAS traffic"), "{stderr}");
    assert!(stderr.contains("in 3 lines"), "{stderr}");
    assert!(!out.exists());
    assert!(!dir.path().join("notes.mcap.partial").exists());
}

#[test]
fn a_map_that_cannot_be_read_is_one_line_and_nothing_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("drive.txt");
    std::fs::write(&input, capture_bytes(&Pattern::default())).unwrap();
    let out = dir.path().join("drive.mcap");
    let not_a_map = dir.path().join("no-map");
    std::fs::create_dir(&not_a_map).unwrap();
    let (ok, stderr) = record(&[
        input.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--map".as_ref(),
        not_a_map.as_os_str(),
    ]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("msas-record: error: --map: ")
            && stderr.contains("map.json")
            && stderr.contains("No such file"),
        "{stderr}"
    );
    assert!(!out.exists());
    assert!(!dir.path().join("drive.mcap.partial").exists());
    // So are the tracker's settings, read before the map.
    let settings = dir.path().join("tracker.toml");
    std::fs::write(&settings, "[status]\nlocked = 2.0\n").unwrap();
    let (ok, stderr) = record(&[
        input.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--map".as_ref(),
        not_a_map.as_os_str(),
        "--tracker-config".as_ref(),
        settings.as_os_str(),
    ]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("tracker.toml: setting status.locked is 2: it must lie in (0, 1]"),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn a_bad_array_configuration_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("drive.txt");
    std::fs::write(&input, capture_bytes(&Pattern::default())).unwrap();
    let array = dir.path().join("array.json");
    std::fs::write(&array, r#"{"elements": 3}"#).unwrap();
    let (ok, stderr) = record(&[input.as_os_str(), "--array".as_ref(), array.as_os_str()]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("array.json"), "{stderr}");
    assert!(stderr.contains("missing field"), "{stderr}");
}

#[test]
fn frames_of_elements_outside_a_smaller_array_are_kept_raw() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("drive.txt");
    let p = Pattern {
        elements: vec![1, 2, 3],
        imu_element: None,
        ..Pattern::default()
    };
    std::fs::write(&input, capture_bytes(&p)).unwrap();
    let mut config = msas_mcap::ArrayConfig {
        elements: 2,
        lateral_positions_m: vec![-0.5, 0.5],
        imu_element: None,
        ..Default::default()
    };
    config.traction_hz = 16.7;
    let array = dir.path().join("array.json");
    std::fs::write(&array, config.to_json()).unwrap();
    let (ok, stderr) = record(&[input.as_os_str(), "--array".as_ref(), array.as_os_str()]);
    assert!(ok, "{stderr}");
    assert!(
        stderr.contains("  raw: element_not_in_array           3000"),
        "{stderr}"
    );
    assert!(!stderr.contains("/msas/e03/"), "{stderr}");
    let mut recording = msas_mcap::Recording::open(&dir.path().join("drive.mcap")).unwrap();
    assert_eq!(recording.array_config().unwrap(), Some(config));
}

#[test]
fn a_directory_as_capture_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let (ok, stderr) = record(&[dir.path().as_os_str()]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("is a directory"), "{stderr}");
}

#[test]
fn a_directory_as_output_is_refused_before_converting_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("drive.txt");
    std::fs::write(&input, capture_bytes(&Pattern::default())).unwrap();
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let with_slash = format!("{}/", dir.path().join("new").display());
    for output in [out_dir.as_os_str(), with_slash.as_ref()] {
        let (ok, stderr) = record(&[input.as_os_str(), "-o".as_ref(), output]);
        assert!(!ok, "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains("is a directory"), "{stderr}");
        assert!(!stderr.contains("Not a directory"), "{stderr}");
    }
    // Nothing was converted: no part file beside the directory, the directory still empty.
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 2, "{left:?}");
    assert_eq!(std::fs::read_dir(&out_dir).unwrap().count(), 0);

    let (ok, stderr) = record(&[
        "recover".as_ref(),
        input.as_os_str(),
        "-o".as_ref(),
        out_dir.as_os_str(),
    ]);
    assert!(!ok && stderr.contains("is a directory"), "{stderr}");
}

#[test]
fn a_bad_live_view_address_is_one_line_before_the_port_is_opened() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("live.mcap");
    let (ok, stderr) = record(&[
        "--port".as_ref(),
        "/dev/this-port-does-not-exist".as_ref(),
        "--foxglove".as_ref(),
        "nowhere".as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("--foxglove \"nowhere\": give ADDR:PORT"),
        "{stderr}"
    );
}

#[test]
fn a_live_view_address_already_taken_is_one_line_and_leaves_no_file() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let (_master, _slave, path) = common::serial_pty();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("live.mcap");
    let address = format!("127.0.0.1:{port}");
    let (ok, stderr) = record(&[
        "--port".as_ref(),
        path.as_os_str(),
        "--foxglove".as_ref(),
        address.as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains(&format!("cannot serve the live view on {address}")),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn an_existing_file_is_never_replaced_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("drive.txt");
    std::fs::write(&input, capture_bytes(&Pattern::default())).unwrap();
    // Yesterday's recording, a text file given by mistake, a recording left unfinished.
    let yesterday = dir.path().join("drive-day1.mcap");
    std::fs::write(&yesterday, "the recording of day 1").unwrap();
    let notes = dir.path().join("notes.txt");
    std::fs::write(&notes, "field notes").unwrap();
    let unfinished = dir.path().join("live.mcap");
    std::fs::write(
        dir.path().join("live.mcap.partial"),
        "a killed live recording",
    )
    .unwrap();
    for (output, named) in [
        (&yesterday, "drive-day1.mcap: already exists"),
        (&notes, "notes.txt: already exists"),
        (
            &unfinished,
            "live.mcap.partial: is a recording left unfinished",
        ),
    ] {
        let (ok, stderr) = record(&[input.as_os_str(), "-o".as_ref(), output.as_os_str()]);
        assert!(!ok);
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains(named) && stderr.contains("--force"),
            "{stderr}"
        );
    }
    assert_eq!(
        std::fs::read_to_string(&yesterday).unwrap(),
        "the recording of day 1"
    );
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "field notes");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("live.mcap.partial")).unwrap(),
        "a killed live recording"
    );
    // The first numbered part of a split recording counts as the recording.
    let split = dir.path().join("split.mcap");
    std::fs::write(dir.path().join("split-001.mcap"), "part one").unwrap();
    let (ok, stderr) = record(&[
        input.as_os_str(),
        "-o".as_ref(),
        split.as_os_str(),
        "--split-duration-s".as_ref(),
        "2".as_ref(),
    ]);
    assert!(
        !ok && stderr.contains("split-001.mcap: already exists"),
        "{stderr}"
    );

    // --force replaces it with the new recording.
    let (ok, stderr) = record(&[
        input.as_os_str(),
        "-o".as_ref(),
        yesterday.as_os_str(),
        "--force".as_ref(),
    ]);
    assert!(ok, "{stderr}");
    let recording = msas_mcap::Recording::open(&yesterday).unwrap();
    assert!(recording
        .topics()
        .iter()
        .any(|t| t.topic == "/msas/e01/pni"));
}

#[test]
fn recover_does_not_replace_an_existing_file_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("live.mcap.partial");
    std::fs::write(&broken, "not much").unwrap();
    let fixed = dir.path().join("fixed.mcap");
    std::fs::write(&fixed, "an earlier repair").unwrap();
    let (ok, stderr) = record(&[
        "recover".as_ref(),
        broken.as_os_str(),
        "-o".as_ref(),
        fixed.as_os_str(),
    ]);
    assert!(
        !ok && stderr.contains("fixed.mcap already exists"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read_to_string(&fixed).unwrap(),
        "an earlier repair"
    );
}

#[test]
fn durations_too_long_to_represent_are_one_line_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("live.mcap");
    for (option, value) in [
        ("--duration-s", "1e300"),
        ("--duration-s", "NaN"),
        ("--gnss-wait-s", "inf"),
        ("--gnss-wait-s", "-1"),
    ] {
        let (ok, stderr) = record(&[
            "--port".as_ref(),
            "/nonexistent/tty".as_ref(),
            "-o".as_ref(),
            out.as_os_str(),
            format!("{option}={value}").as_ref(),
        ]);
        assert!(!ok, "{option} {value}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains(&format!("{option} must be")), "{stderr}");
    }
}

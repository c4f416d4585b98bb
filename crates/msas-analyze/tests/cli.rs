//! The `msas-analyze` binary: a table on success, one clear line on bad input.
#![allow(clippy::unwrap_used)]

use std::process::Command;

fn analyze(args: &[&std::ffi::OsStr]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_msas-analyze"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn calibrating_the_committed_session_prints_the_table() {
    let root =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/sim/calibration");
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("cal.mcap");
    msas_record::convert_file(
        &root.join("capture.txt"),
        &mcap,
        &Default::default(),
        &mut |_| {},
    )
    .unwrap();
    let out = dir.path().join("calibration.json");
    let (ok, stdout, stderr) = analyze(&[
        "calibrate".as_ref(),
        mcap.as_os_str(),
        "--reference".as_ref(),
        root.join("poses.csv").as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("e03/kmx   reference      8"), "{stdout}");
    assert!(stdout.contains("thesis Table 3.1"), "{stdout}");
    for f in [
        "calibration.json",
        "calibration.csv",
        "calibration-norm-before.svg",
        "calibration-norm-after.svg",
        "calibration-poses.svg",
    ] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
}

#[test]
fn bad_recordings_are_one_line_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let not_mcap = dir.path().join("notes.mcap");
    std::fs::write(&not_mcap, "hello").unwrap();
    let out = dir.path().join("calibration.json");
    for (input, expect) in [
        (not_mcap.as_os_str(), "not an MCAP file"),
        (
            "/nonexistent.mcap".as_ref(),
            "/nonexistent.mcap: No such file",
        ),
    ] {
        let (ok, _, stderr) =
            analyze(&["calibrate".as_ref(), input, "-o".as_ref(), out.as_os_str()]);
        assert!(!ok);
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains(expect), "{stderr}");
        assert!(!out.exists());
    }
}

#[test]
fn southern_and_western_coordinates_are_accepted() {
    let (ok, _, stderr) = analyze(&[
        "localize".as_ref(),
        "/nonexistent.mcap".as_ref(),
        "--start".as_ref(),
        "-33.9,-18.4".as_ref(),
        "--end".as_ref(),
        "-33.8,-18.5".as_ref(),
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("/nonexistent.mcap: No such file"),
        "{stderr}"
    );
}

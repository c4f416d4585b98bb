//! The `msas-sim` binary: files where it says, one clear line on bad arguments.
#![allow(clippy::unwrap_used)]

use std::process::Command;

fn sim(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_msas-sim"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_calibration_session_writes_capture_truth_and_poses() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cal");
    let (ok, stderr) = sim(&[
        "calibration",
        "--poses",
        "4",
        "--still-s",
        "1",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    for f in ["capture.txt", "truth.json", "poses.csv"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let poses = std::fs::read_to_string(out.join("poses.csv")).unwrap();
    assert!(poses.starts_with("unix_time_s,x_ut,y_ut,z_ut\n"));
    // One reference reading per pose, inside its still period, the pose's true field within
    // the reference fluxgate's noise (truth.json).
    let truth: msas_sim::truth::Truth =
        serde_json::from_str(&std::fs::read_to_string(out.join("truth.json")).unwrap()).unwrap();
    let calibration = truth.calibration.unwrap();
    let rows: Vec<Vec<f64>> = poses
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 4);
    assert_eq!(calibration.poses.len(), 4);
    let tolerance = 5.0 * calibration.reference_noise_ut.max(1e-3);
    for (row, pose) in rows.iter().zip(&calibration.poses) {
        assert!(
            (pose.start_unix_s..=pose.end_unix_s).contains(&row[0]),
            "{row:?} outside {pose:?}"
        );
        for axis in 0..3 {
            assert!(
                (row[1 + axis] - pose.field_ut[axis]).abs() < tolerance,
                "{row:?} against {pose:?}"
            );
        }
    }
}

#[test]
fn bad_faults_are_one_line() {
    let (ok, stderr) = sim(&["drive", "--faults", "drop=2", "-o", "/tmp/never"]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("drop takes a rate from 0 to 1"), "{stderr}");
    let (ok, stderr) = sim(&["drive", "--faults", "kinds=fire", "-o", "/tmp/never"]);
    assert!(
        !ok && stderr.contains("unknown corruption kind \"fire\""),
        "{stderr}"
    );
}

#[test]
fn a_dc_current_out_of_range_is_one_line_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("net");
    let out_s = out.to_str().unwrap();
    for (value, says) in [
        (
            "4000,1000",
            "traction currents must be 0 to 5000 A, low to high, not 4000-1000",
        ),
        ("1000", "--dc-traction-a"),
    ] {
        let (ok, stderr) = sim(&["network", "--dc-traction-a", value, "-o", out_s]);
        assert!(!ok);
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains(says), "{says}: {stderr}");
        assert!(!out.exists());
    }
}

#[test]
fn an_unwritable_output_is_one_line() {
    let (ok, stderr) = sim(&["calibration", "--poses", "2", "-o", "/proc/msas-sim-cannot"]);
    assert!(!ok);
    let last = stderr.lines().last().unwrap_or_default();
    assert!(
        last.starts_with("msas-sim: error: cannot write into /proc/msas-sim-cannot"),
        "{stderr}"
    );
}

#[test]
fn a_folder_that_is_not_empty_is_refused_unless_forced() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cal");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "calibration",
            "--poses",
            "2",
            "--still-s",
            "1",
            "-o",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        sim(&a)
    };
    let (ok, stderr) = args(&["-q"]);
    assert!(ok && stderr.is_empty(), "quiet: {stderr}");
    let first = std::fs::read(out.join("capture.txt")).unwrap();
    let (ok, stderr) = args(&["--seed", "9"]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("is not empty") && stderr.contains("--force"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(out.join("capture.txt")).unwrap(),
        first,
        "untouched"
    );
    let (ok, stderr) = args(&["--seed", "9", "--force", "-q"]);
    assert!(ok, "{stderr}");
    assert_ne!(
        std::fs::read(out.join("capture.txt")).unwrap(),
        first,
        "replaced"
    );
}

#[test]
fn a_usage_error_exits_with_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_msas-sim"))
        .args(["drive", "--no-such-option"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// Each option's help gives its default once: a default written into the text besides the
/// one clap prints reads as two.
#[test]
fn every_subcommand_help_states_each_default_once() {
    for sub in ["drive", "station", "network", "calibration"] {
        let out = Command::new(env!("CARGO_BIN_EXE_msas-sim"))
            .args([sub, "--help"])
            .output()
            .unwrap();
        assert!(out.status.success());
        let help = String::from_utf8_lossy(&out.stdout);
        // An option's block starts at its name (indented less than its text).
        let mut blocks: Vec<String> = Vec::new();
        for line in help.lines() {
            let indent = line.len() - line.trim_start().len();
            if indent < 8 && line.trim_start().starts_with('-') || blocks.is_empty() {
                blocks.push(String::new());
            }
            let block = blocks.last_mut().unwrap();
            block.push_str(line);
            block.push('\n');
        }
        assert!(blocks.len() > 3, "{help}");
        for option in &blocks {
            assert!(option.matches("default:").count() <= 1, "{sub}: {option}");
        }
    }
}

#[test]
fn a_bad_sensor_list_or_vehicle_is_one_line_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    for (args, expect) in [
        (
            &["--sensors", "e12/pni"][..],
            "--sensors: \"e12/pni\" is not",
        ),
        (
            &["--sensors", "e06/abc"][..],
            "--sensors: \"e06/abc\" is not",
        ),
        (&["--sensors", ","][..], "--sensors names no sensor"),
        (
            &["--vehicle", "bike"][..],
            "--vehicle must be car, train or walk",
        ),
    ] {
        let mut all = vec!["drive", "-o", out.to_str().unwrap()];
        all.extend_from_slice(args);
        let (ok, stderr) = sim(&all);
        assert!(!ok);
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains(expect), "{stderr}");
        assert!(!out.exists());
    }
}

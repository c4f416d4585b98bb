//! The `msas-analyze` binary: a table on success, one clear line on bad input.
#![allow(clippy::unwrap_used)]

mod common;
use common::contents;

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
    // --quiet: the summary on stdout, nothing on stderr but warnings.
    assert!(
        stderr.lines().all(|l| l.starts_with("warning: ")),
        "{stderr}"
    );
    assert!(stdout.contains("e03/kmx   reference      8"), "{stdout}");
    assert!(stdout.contains("thesis Table 3.1"), "{stdout}");
    // The calibration written is the session's true one (truth.json): every sensor's
    // correction of a reading of the Earth field's size agrees within 0.3 µT.
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("truth.json")).unwrap()).unwrap();
    let written: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("calibration.json")).unwrap(),
    )
    .unwrap();
    let sensors = truth["sensors"].as_object().unwrap();
    let fitted_keys: Vec<&String> = written["sensors"].as_object().unwrap().keys().collect();
    assert_eq!(fitted_keys, sensors.keys().collect::<Vec<_>>());
    let apply = |s: &serde_json::Value, m: [f64; 3]| -> Vec<f64> {
        (0..3)
            .map(|i| {
                (0..3)
                    .map(|j| s["A"][i][j].as_f64().unwrap() * m[j])
                    .sum::<f64>()
                    + s["b"][i].as_f64().unwrap()
            })
            .collect()
    };
    for (key, true_one) in sensors {
        let fitted = &written["sensors"][key];
        for m in [[48.0, 0.0, 0.0], [0.0, -48.0, 0.0], [20.0, 20.0, 40.0]] {
            let (want, got) = (apply(true_one, m), apply(fitted, m));
            let off = (0..3).map(|i| (want[i] - got[i]).abs()).fold(0.0, f64::max);
            assert!(off < 0.3, "{key} at {m:?}: {got:?} against {want:?}");
        }
    }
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
        (
            dir.path().as_os_str(),
            "is a folder, not a recording (give its files: ",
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
fn southern_and_western_coordinates_are_parsed_as_negative_degrees() {
    use clap::Parser as _;
    use msas_analyze::cli::{Cli, Command};
    let cli = Cli::try_parse_from([
        "msas-analyze",
        "localize",
        "rec.mcap",
        "--start",
        "-33.9,-18.4",
        "--end",
        "-33.8,-18.5",
    ])
    .unwrap();
    let Command::Localize { start, end, .. } = cli.command else {
        panic!("not localize: {:?}", cli.command);
    };
    assert_eq!((start.lat, start.lon), (-33.9, -18.4));
    assert_eq!((end.lat, end.lon), (-33.8, -18.5));
    // Through the binary, they pass to the recording, which is missing.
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

/// The committed simulated capture `name`, recorded into `dir`.
fn recorded(name: &str, dir: &std::path::Path) -> std::path::PathBuf {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/sim");
    let mcap = dir.join(format!("{name}.mcap"));
    msas_record::convert_file(
        &root.join(name).join("capture.txt"),
        &mcap,
        &Default::default(),
        &mut |_| {},
    )
    .unwrap();
    mcap
}

#[test]
fn poses_of_another_session_make_calibration_worse_and_stop_it_unless_kept() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = recorded("calibration", dir.path());
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/sim");
    // The right times, the wrong readings: each pose gets the next pose's reference.
    let csv = std::fs::read_to_string(root.join("calibration/poses.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    let mut wrong = vec![lines[0].to_owned()];
    for i in 1..lines.len() {
        let next = lines[if i + 1 < lines.len() { i + 1 } else { 1 }];
        let (time, _) = lines[i].split_once(',').unwrap();
        let (_, reading) = next.split_once(',').unwrap();
        wrong.push(format!("{time},{reading}"));
    }
    let poses = dir.path().join("wrong-poses.csv");
    std::fs::write(&poses, wrong.join("\n") + "\n").unwrap();
    let out = dir.path().join("calibration.json");
    let args = |keep_worse: bool| {
        let mut a = vec![
            "calibrate".as_ref(),
            mcap.as_os_str(),
            "--reference".as_ref(),
            poses.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "-q".as_ref(),
        ];
        if keep_worse {
            a.push("--keep-worse".as_ref());
        }
        analyze(&a)
    };
    let (ok, _, stderr) = args(false);
    assert!(!ok, "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("makes the norm error larger") && stderr.contains("--keep-worse"),
        "{stderr}"
    );
    assert!(!out.exists(), "nothing written");
    let (ok, _, stderr) = args(true);
    assert!(ok, "{stderr}");
    assert!(
        stderr.contains("warning: the calibration makes"),
        "{stderr}"
    );
    assert!(out.exists());
}

#[test]
fn nonsense_parameters_are_one_line_naming_the_value() {
    let dir = tempfile::tempdir().unwrap();
    let drive = recorded("drive", dir.path());
    let station = recorded("station", dir.path());
    let out = dir.path().join("out");
    let localize = |extra: &[&str]| {
        let mut a: Vec<&std::ffi::OsStr> = vec![
            "localize".as_ref(),
            drive.as_os_str(),
            "--start".as_ref(),
            "48.0867,11.28".as_ref(),
            "--end".as_ref(),
            "48.086762571400016,11.280529550416508".as_ref(),
            "-o".as_ref(),
            out.as_os_str(),
            "-q".as_ref(),
        ];
        a.extend(extra.iter().map(|s| std::ffi::OsStr::new(*s)));
        analyze(&a)
    };
    // The band's upper transition (10 % beyond 1/SHORT) must stay below the grid's Nyquist.
    for (extra, says) in [
        (
            &["--band", "0.2,25"][..],
            "--band 0.2,25: periods under 0.22 m cannot be matched on the 0.1 m grid",
        ),
        (
            &["--band", "0.5,25", "--match-step", "0.5"][..],
            "--band 0.5,25: periods under 1.10 m cannot be matched on the 0.5 m grid",
        ),
        (
            &["--match-step", "0.25"][..],
            "--match-step 0.25: give a multiple of the 0.1 m resampling step",
        ),
    ] {
        let (ok, _, stderr) = localize(extra);
        assert!(!ok, "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains(says), "{stderr}");
    }
    let neighbor = |recording: &std::path::Path, extra: &[&str]| {
        let mut a: Vec<&std::ffi::OsStr> = vec![
            "neighbor-train".as_ref(),
            recording.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "-q".as_ref(),
        ];
        a.extend(extra.iter().map(|s| std::ffi::OsStr::new(*s)));
        analyze(&a)
    };
    let (ok, _, stderr) = neighbor(&station, &["--traction-hz", "100"]);
    assert!(
        !ok && stderr.contains("--traction-hz 100: at or above the Nyquist frequency (100 Hz)"),
        "{stderr}"
    );
    let (ok, _, stderr) = neighbor(&drive, &[]);
    assert!(!ok, "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("moves (median GNSS speed")
            && stderr.contains("localize --exclude-disturbed"),
        "{stderr}"
    );
    assert!(!out.exists(), "nothing written");
}

#[test]
fn axis_is_one_option_for_both_analyses_and_usage_errors_exit_2() {
    let code = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_msas-analyze"))
            .args(args)
            .output()
            .unwrap()
    };
    // The old spelling is an alias: both reach the recording (which is missing).
    for option in ["--axis", "--component"] {
        let out = code(&[
            "localize",
            "/nonexistent.mcap",
            "--start",
            "1,1",
            "--end",
            "2,2",
            option,
            "z",
        ]);
        assert_eq!(out.status.code(), Some(1), "{option}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("No such file"));
    }
    let out = code(&[
        "localize", "/x.mcap", "--start", "1,1", "--end", "2,2", "--axis", "w",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--axis must be norm, x, y or z"));
    for args in [
        &["localize", "--no-such-option"][..],
        &["neighbor-train"][..],
        &["frobnicate"][..],
    ] {
        assert_eq!(code(args).status.code(), Some(2), "{args:?}");
    }
}

#[test]
fn map_and_track_refuse_bad_input_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = recorded("drive", dir.path());
    let geojson = dir.path().join("tracks.geojson");
    std::fs::write(&geojson, "{\"type\":\"FeatureCollection\",\"features\":[{\"type\":\"Feature\",\"geometry\":{\"type\":\"Point\",\"coordinates\":[11,48]},\"properties\":{\"id\":\"A\"}}]}").unwrap();
    let out = dir.path().join("map");
    let (ok, _, stderr) = analyze(&[
        "map".as_ref(),
        mcap.as_os_str(),
        "--tracks".as_ref(),
        geojson.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert!(!ok);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("feature 0 is not a LineString"), "{stderr}");
    assert!(!out.exists());
    let missing = dir.path().join("no-map");
    let misspelt = dir.path().join("misspelt.toml");
    std::fs::write(&misspelt, "[field]\nwindow = 40.0\n").unwrap();
    let misspelt = misspelt.to_str().unwrap();
    let out_of_range = dir.path().join("range.toml");
    std::fs::write(&out_of_range, "[gnss]\nsigma_m = 0\n").unwrap();
    let out_of_range = out_of_range.to_str().unwrap();
    for (extra, says) in [
        (
            vec!["--config", misspelt],
            "misspelt.toml: tracker settings: TOML parse error at line 2",
        ),
        (
            vec!["--config", out_of_range],
            "range.toml: setting gnss.sigma_m is 0",
        ),
        (
            vec!["--config", "/no/such.toml"],
            "/no/such.toml: cannot be read",
        ),
        (vec!["--gnss", "some"], "--gnss must be all or none"),
        (
            vec!["--gnss-outage", "5"],
            "--gnss-outage must be START_S,END_S",
        ),
        (
            vec!["--gnss-outage", "9,3"],
            "--gnss-outage must be START_S,END_S",
        ),
        (vec!["--particles", "1"], "--particles must be 10 to 100000"),
        (
            vec!["--foxglove", "nohost"],
            "--foxglove \"nohost\": give ADDR:PORT",
        ),
        (
            vec!["--foxglove", "127.0.0.1:0", "--rate=-2"],
            "--rate must be 0 (no pacing) or a factor from 0.001",
        ),
        (
            vec!["--rate", "2"],
            "--rate paces the live view: give --foxglove too",
        ),
        (vec![], "map.json"),
    ] {
        let mut args: Vec<&std::ffi::OsStr> = vec![
            "track".as_ref(),
            mcap.as_os_str(),
            "--map".as_ref(),
            missing.as_os_str(),
            "-o".as_ref(),
            dir.path().join("t").into_os_string().leak(),
            "--quiet".as_ref(),
        ];
        args.extend(extra.iter().map(|a| std::ffi::OsStr::new(*a)));
        let (ok, _, stderr) = analyze(&args);
        assert!(!ok);
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains(says), "{says}: {stderr}");
    }
}

#[test]
fn an_existing_output_is_refused_before_any_work_and_replaced_only_with_force() {
    let root =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/sim/calibration");
    let dir = tempfile::tempdir().unwrap();
    let mcap = recorded("calibration", dir.path());
    let poses = root.join("poses.csv");
    let out = dir.path().join("c.json");
    let calibrate = |extra: &[&str]| {
        let mut a: Vec<&std::ffi::OsStr> = vec![
            "calibrate".as_ref(),
            mcap.as_os_str(),
            "--reference".as_ref(),
            poses.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "-q".as_ref(),
        ];
        a.extend(extra.iter().map(std::ffi::OsStr::new));
        analyze(&a)
    };
    // A calibration of another day: kept, and so is every file beside it.
    std::fs::write(&out, "the calibration of another day\n").unwrap();
    let before = contents(dir.path());
    let (ok, stdout, stderr) = calibrate(&[]);
    assert!(!ok && stdout.is_empty(), "{stdout}{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("c.json already exists") && stderr.contains("--force"),
        "{stderr}"
    );
    assert_eq!(
        contents(dir.path()),
        before,
        "nothing written, nothing left"
    );
    // A sibling of the calibration counts as its output too.
    std::fs::remove_file(&out).unwrap();
    std::fs::write(dir.path().join("c.csv"), "mine\n").unwrap();
    let (ok, _, stderr) = calibrate(&[]);
    assert!(!ok && stderr.contains("c.csv already exists"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("c.csv")).unwrap(),
        "mine\n"
    );
    // With --force the calibration replaces them.
    let (ok, _, stderr) = calibrate(&["--force"]);
    assert!(ok, "{stderr}");
    let written = std::fs::read_to_string(&out).unwrap();
    assert!(written.contains("\"sensors\""), "{written}");
    assert!(std::fs::read_to_string(dir.path().join("c.csv"))
        .unwrap()
        .starts_with("sensor,method"));
    let hidden: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "no temporary file left: {hidden:?}");

    // A results folder holding anything is refused before the work, and kept.
    let results = dir.path().join("results");
    std::fs::create_dir(&results).unwrap();
    std::fs::write(results.join("notes.txt"), "mine\n").unwrap();
    let neighbor = |extra: &[&str]| {
        let mut a: Vec<&std::ffi::OsStr> = vec![
            "neighbor-train".as_ref(),
            mcap.as_os_str(),
            "-o".as_ref(),
            results.as_os_str(),
            "-q".as_ref(),
        ];
        a.extend(extra.iter().map(std::ffi::OsStr::new));
        analyze(&a)
    };
    let (ok, _, stderr) = neighbor(&[]);
    assert!(!ok && stderr.contains("results already exists"), "{stderr}");
    assert_eq!(
        contents(&results).into_iter().collect::<Vec<_>>(),
        vec![("notes.txt".to_owned(), b"mine\n".to_vec())]
    );
}

#[test]
fn the_help_summary_names_every_command() {
    let (ok, stdout, stderr) = analyze(&["--help".as_ref()]);
    assert!(ok, "{stderr}");
    let summary = stdout.split("Usage:").next().unwrap().to_lowercase();
    for job in [
        "calibration",
        "localization",
        "neighbouring-train",
        "openstreetmap",
        "map",
        "track",
        "export",
    ] {
        assert!(
            summary.contains(job),
            "the summary leaves out {job}: {summary}"
        );
    }
    // And every subcommand is listed with its line.
    for command in [
        "calibrate",
        "localize",
        "neighbor-train",
        "network",
        "map",
        "track",
        "export",
    ] {
        assert!(
            stdout.lines().any(|l| l.trim_start().starts_with(command)),
            "{command} is not listed: {stdout}"
        );
    }
}

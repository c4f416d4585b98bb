//! The localization benchmark on simulated drives: the thesis's findings, against the
//! simulator's truth.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use msas_analyze::cmd_localize::{run, Component, LocalizeOptions, LocalizeReport};
use msas_analyze::runs::{find_runs, LatLon, Track};
use msas_sim::drive::DriveOptions;
use msas_sim::truth::Truth;
use msas_sim::{simulate_to_dir, Scenario, SimOptions};

struct Drive {
    _dir: tempfile::TempDir,
    mcap: PathBuf,
    truth: Truth,
    out: PathBuf,
}

fn drive(runs: u32, length_m: f64) -> Drive {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::Drive(DriveOptions {
        runs,
        route_length_m: length_m,
        ..DriveOptions::default()
    });
    let (written, truth) = simulate_to_dir(&scenario, &SimOptions::default(), dir.path()).unwrap();
    let mcap = dir.path().join("drive.mcap");
    msas_record::convert_file(&written.capture, &mcap, &Default::default(), &mut |_| {}).unwrap();
    Drive {
        out: dir.path().join("results"),
        mcap,
        truth,
        _dir: dir,
    }
}

fn endpoints(truth: &Truth) -> (LatLon, LatLon) {
    let p = &truth.drive.as_ref().unwrap().paths[0];
    (
        LatLon {
            lat: p.start.lat,
            lon: p.start.lon,
        },
        LatLon {
            lat: p.end.lat,
            lon: p.end.lon,
        },
    )
}

fn options(d: &Drive, lengths: Vec<f64>) -> LocalizeOptions {
    let (start, end) = endpoints(&d.truth);
    LocalizeOptions {
        recording: d.mcap.clone(),
        calibration: None,
        start,
        end,
        radius_m: 10.0,
        reference_run: 1,
        lengths_m: lengths,
        thresholds_m: vec![2.5, 4.0],
        band_m: (5.0, 25.0),
        positions: 100,
        component: Component::Norm,
        exclude_disturbed: false,
        output: d.out.clone(),
    }
}

fn accuracy(
    report: &LocalizeReport,
    family: &str,
    method: &str,
    length: f64,
    threshold: f64,
) -> f64 {
    report
        .results
        .iter()
        .find(|r| {
            r.family == family
                && r.method == method
                && r.length_m == length
                && r.threshold_m == threshold
        })
        .unwrap_or_else(|| panic!("no result for {family} {method} {length} {threshold}"))
        .accuracy
}

#[test]
fn time_to_space_places_every_sample_within_half_a_metre_of_the_truth() {
    let d = drive(3, 150.0);
    let track = Track::read(&d.mcap).unwrap();
    let (start, end) = endpoints(&d.truth);
    let runs = find_runs(&track, start, end, 10.0).unwrap();
    let truth = d.truth.drive.as_ref().unwrap();
    assert_eq!(
        runs.len(),
        truth.runs.len(),
        "every run found, no passage back counted"
    );
    let t0 = d.truth.start_unix_ns;
    for (found, want) in runs.iter().zip(&truth.runs) {
        let d0 = track.distance_at(found.start_ns);
        let mut worst = 0.0f64;
        for index in want.start_index..=want.end_index {
            let t = t0 + index * d.truth.sample_period_ns;
            if t < found.start_ns || t > found.end_ns {
                continue;
            }
            let converted = track.distance_at(t) - d0;
            let true_s = f64::from(truth.samples.s_m[index as usize]);
            worst = worst.max((converted - true_s).abs());
        }
        assert!(
            worst < 0.5,
            "run {}: a sample is {worst:.3} m off",
            found.number
        );
        assert!(
            (found.length_m - 150.0).abs() < 1.0,
            "run length {}",
            found.length_m
        );
    }
}

/// The thesis's findings on the default scenario (10 runs of a 360 m route): multi-sensor L1
/// mode at least 95 % within 2.5 m at 30 m, L1 better than cross-correlation, fusion better
/// than a single sensor.
#[test]
fn the_default_drive_reproduces_the_thesis_findings() {
    let d = drive(10, 360.0);
    let report = run(&options(&d, vec![10.0, 25.0, 30.0]), &mut |_, _, _| {}).unwrap();
    assert_eq!(report.runs.len(), 10);
    for family in ["pni", "kmx"] {
        let mode30 = accuracy(&report, family, "l1-mode", 30.0, 2.5);
        assert!(mode30 >= 0.95, "{family} l1-mode at 30 m: {mode30}");
        for l in [10.0, 25.0, 30.0] {
            let single = accuracy(&report, family, "l1-single", l, 2.5);
            let best_l1 = ["l1-median", "l1-mode", "l1-joint"]
                .map(|m| accuracy(&report, family, m, l, 2.5))
                .into_iter()
                .fold(0.0, f64::max);
            assert!(
                best_l1 > single || best_l1 == 1.0,
                "{family} {l} m: fusion {best_l1} vs single {single}"
            );
            for x in ["xcorr-sum", "xcorr-max", "xcorr-median", "xcorr-mode"] {
                let xc = accuracy(&report, family, x, l, 2.5);
                assert!(
                    accuracy(&report, family, "l1-mode", l, 2.5) > xc + 0.2,
                    "{family} {l} m: l1-mode vs {x} {xc}"
                );
            }
        }
    }
    // Every estimate's error is measured against the GNSS positions on the same grid.
    assert!(report
        .estimates
        .iter()
        .all(|e| (e.error_m - (e.estimate_m - e.true_m)).abs() < 1e-9));
    for name in [
        "localization.json",
        "localization.csv",
        "estimates.csv",
        "runs.csv",
        "accuracy-vs-length-pni-2.5m.svg",
        "error-along-route-kmx.svg",
        "pni-vs-kmx-4m.svg",
    ] {
        assert!(d.out.join(name).exists(), "{name}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.out.join("localization.json")).unwrap())
            .unwrap();
    assert_eq!(json["reference_run"], 1);
    assert_eq!(json["runs"], 10);
    let first = &json["results"][0];
    for key in [
        "family",
        "method",
        "length_m",
        "threshold_m",
        "accuracy",
        "estimates",
    ] {
        assert!(!first[key].is_null(), "{key}");
    }
}

#[test]
fn bad_inputs_give_the_documented_errors() {
    let d = drive(2, 60.0);
    let fails = |o: LocalizeOptions, expect: &str| {
        let err = run(&o, &mut |_, _, _| {}).unwrap_err().to_string();
        assert!(err.contains(expect), "{err:?} does not say {expect:?}");
    };
    let far = LatLon {
        lat: 10.0,
        lon: 10.0,
    };
    fails(
        LocalizeOptions {
            start: far,
            ..options(&d, vec![10.0])
        },
        "never comes within 10 m of the start point",
    );
    fails(
        LocalizeOptions {
            end: far,
            ..options(&d, vec![10.0])
        },
        "never comes within 10 m of the end point",
    );
    fails(
        LocalizeOptions {
            reference_run: 3,
            ..options(&d, vec![10.0])
        },
        "--reference-run 3 does not exist",
    );
    fails(
        options(&d, vec![100.0]),
        "every signature length is longer than the shortest run",
    );
    let report = run(&options(&d, vec![10.0, 100.0]), &mut |_, _, _| {}).unwrap();
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("signature length 100 m skipped")),
        "{:?}",
        report.warnings
    );
    let bad = d.out.with_file_name("calibration.json");
    std::fs::write(
        &bad,
        r#"{"sensors": {"e12/pni": {"A": [[1,0,0],[0,1,0],[0,0,1]], "b": [0,0,0]}}}"#,
    )
    .unwrap();
    fails(
        LocalizeOptions {
            calibration: Some(bad.clone()),
            ..options(&d, vec![10.0])
        },
        "calibrates e12/pni which the recording does not have",
    );
    std::fs::write(&bad, "{}").unwrap();
    fails(
        LocalizeOptions {
            calibration: Some(bad),
            ..options(&d, vec![10.0])
        },
        "not a calibration file",
    );
    let one = drive(1, 60.0);
    fails(
        options(&one, vec![10.0]),
        "1 run(s) from the start to the end point",
    );
}

#[test]
fn exclude_disturbed_finds_the_passing_trains_on_their_side_and_reports_both_accuracies() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::Drive(DriveOptions {
        runs: 8,
        passing_trains: 7,
        ..DriveOptions::default()
    });
    let (written, truth) = simulate_to_dir(&scenario, &SimOptions::default(), dir.path()).unwrap();
    let mcap = dir.path().join("drive.mcap");
    msas_record::convert_file(&written.capture, &mcap, &Default::default(), &mut |_| {}).unwrap();
    let d = Drive {
        out: dir.path().join("results"),
        mcap,
        truth,
        _dir: dir,
    };
    let mut o = options(&d, vec![25.0]);
    o.positions = 40;
    o.exclude_disturbed = true;
    let report = run(&o, &mut |_, _, _| {}).unwrap();
    let x = report.exclusion.as_ref().unwrap();
    let passing = &d.truth.drive.as_ref().unwrap().passing;
    assert_eq!(passing.len(), 7);
    // A train is found when a stretch of its run overlaps where it was within 10 m.
    let found = passing
        .iter()
        .filter(|p| {
            x.stretches
                .iter()
                .any(|s| s.run == p.run as usize && s.from_m <= p.to_s_m && s.to_m >= p.from_s_m)
        })
        .count();
    assert!(found >= 5, "{found} of 7 trains found: {:?}", x.stretches);
    // The trains ran on the right: most stretches say so, and leave out the right-hand
    // sensors, not the far ones.
    let right = x.stretches.iter().filter(|s| s.side == "right").count();
    assert!(3 * right >= 2 * x.stretches.len(), "{:?}", x.stretches);
    for s in x.stretches.iter().filter(|s| s.side == "right") {
        assert!(
            s.dropped.iter().all(|k| k.as_str() > "e05"),
            "a right-side stretch drops a left sensor: {s:?}"
        );
    }
    // Both accuracies, over the same estimates.
    assert!(!x.disturbed.is_empty());
    assert_eq!(x.results_all_sensors.len(), report.results.len());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.out.join("localization.json")).unwrap())
            .unwrap();
    assert!(json["exclude_disturbed"]["stretches"].is_array());
    assert!(d.out.join("disturbed.csv").exists());
}

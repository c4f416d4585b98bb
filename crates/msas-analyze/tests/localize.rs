//! The localization benchmark on simulated drives: the thesis's findings, against the
//! simulator's truth.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use msas_analyze::core::kinds::SensorId;
use msas_analyze::localize::runs::{find_runs, LatLon, Track};
use msas_analyze::localize::{run, Component, LocalizeOptions, LocalizeReport};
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
    drive_from(
        DriveOptions {
            runs,
            route_length_m: length_m,
            ..DriveOptions::default()
        },
        |_, _| None,
    )
}

/// A simulated drive, recorded; `edit` may return a changed capture to record instead.
fn drive_from(options: DriveOptions, edit: impl FnOnce(&str, &Truth) -> Option<String>) -> Drive {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::Drive(options);
    let (written, truth) = simulate_to_dir(&scenario, &SimOptions::default(), dir.path()).unwrap();
    let mut capture = written.capture;
    if let Some(edited) = edit(&std::fs::read_to_string(&capture).unwrap(), &truth) {
        capture = dir.path().join("edited.txt");
        std::fs::write(&capture, edited).unwrap();
    }
    let mcap = dir.path().join("drive.mcap");
    msas_record::convert_file(&capture, &mcap, &Default::default(), &mut |_| {}).unwrap();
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
        match_step_m: 0.1,
        causal: false,
        scale_to_reference: true,
        filter: Default::default(),
        component: Component::Norm,
        exclude_disturbed: false,
        export: None,
        output: d.out.clone(),
        // The tests run the benchmark again and again into one folder.
        existing: msas_output::Existing::Replace,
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
            r.family.name() == family
                && r.method.name() == method
                && r.length_m == length
                && r.threshold_m == threshold
        })
        .unwrap_or_else(|| panic!("no result for {family} {method} {length} {threshold}"))
        .accuracy
}

#[test]
fn time_to_space_places_every_sample_within_half_a_metre_of_the_truth() {
    // The kind world: the GNSS speed exact but for its noise, so that what is measured is
    // the conversion, not the receiver.
    let d = drive_from(
        DriveOptions {
            runs: 3,
            route_length_m: 150.0,
            world: msas_sim::world::World::ideal(false),
            ..DriveOptions::default()
        },
        |_, _| None,
    );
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

/// A default drive (10 runs of the 360 m route in the default, thesis-difficulty world) with
/// seed `seed`, recorded, and benchmarked as the thesis did: calibrated (with the simulator's
/// true calibration), 25 and 30 m signatures, a 2.5 m threshold.
fn thesis_drive(seed: u64, world: msas_sim::world::World) -> (Drive, LocalizeReport) {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::Drive(DriveOptions {
        world,
        ..DriveOptions::default()
    });
    let sim = SimOptions {
        seed,
        ..SimOptions::default()
    };
    let (written, truth) = simulate_to_dir(&scenario, &sim, dir.path()).unwrap();
    let mcap = dir.path().join("drive.mcap");
    msas_record::convert_file(&written.capture, &mcap, &Default::default(), &mut |_| {}).unwrap();
    let sensors: serde_json::Map<String, serde_json::Value> = (truth.sensors.iter())
        .map(|(k, s)| (k.clone(), serde_json::json!({"A": s.a, "b": s.b})))
        .collect();
    let calibration = dir.path().join("calibration.json");
    std::fs::write(
        &calibration,
        serde_json::json!({ "sensors": sensors }).to_string(),
    )
    .unwrap();
    let d = Drive {
        out: dir.path().join("results"),
        mcap,
        truth,
        _dir: dir,
    };
    let o = thesis_options(&d);
    let report = run(&o, &mut |_, _, _| {}).unwrap();
    (d, report)
}

/// The thesis benchmark's options on a drive of [`thesis_drive`]: 25 and 30 m, 2.5 m, the
/// simulator's true calibration.
fn thesis_options(d: &Drive) -> LocalizeOptions {
    let mut o = options(d, vec![25.0, 30.0]);
    o.thresholds_m = vec![2.5];
    o.calibration = Some(d.out.with_file_name("calibration.json"));
    o
}

/// Share of the estimates of a family, method and length within `within_m`.
fn within(report: &LocalizeReport, family: &str, method: &str, length: f64, within_m: f64) -> f64 {
    let errors: Vec<f64> = (report.estimates.iter())
        .filter(|e| e.family.name() == family && e.method.name() == method && e.length_m == length)
        .map(|e| e.error_m.abs())
        .collect();
    errors.iter().filter(|e| **e <= within_m).count() as f64 / errors.len() as f64
}

/// The thesis's regime (chapter 4, Figures 4.4-4.8), over three seeds of the default world:
/// at 25 m and 2.5 m, PNI l1-single 0.74-0.86 and l1-mode 0.93-0.985; l1-mode at 30 m at least
/// 0.98; the KMX below the PNI alone; single sensors about 90 % within 15 m; the best
/// cross-correlation about half within 45 m. Fusion beats a single sensor and L1 beats
/// cross-correlation in every one of them. The ideal world is kinder on the same seeds.
#[test]
fn the_default_world_lands_in_the_thesis_regime_over_three_seeds() {
    let seeds = [1, 2, 3];
    let (drives, reports): (Vec<Drive>, Vec<LocalizeReport>) = std::thread::scope(|scope| {
        let handles: Vec<_> = seeds
            .iter()
            .map(|&seed| scope.spawn(move || thesis_drive(seed, msas_sim::world::World::CAR)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).unzip()
    });
    let mean = |f: &dyn Fn(&LocalizeReport) -> f64| {
        reports.iter().map(f).sum::<f64>() / reports.len() as f64
    };
    let single = mean(&|r| accuracy(r, "pni", "l1-single", 25.0, 2.5));
    let mode25 = mean(&|r| accuracy(r, "pni", "l1-mode", 25.0, 2.5));
    let mode30 = mean(&|r| accuracy(r, "pni", "l1-mode", 30.0, 2.5));
    let kmx_single = mean(&|r| accuracy(r, "kmx", "l1-single", 25.0, 2.5));
    let single15 = mean(&|r| within(r, "pni", "l1-single", 25.0, 15.0));
    let xcorr45 = mean(&|r| {
        ["xcorr-sum", "xcorr-max", "xcorr-median", "xcorr-mode"]
            .map(|m| within(r, "pni", m, 25.0, 45.0))
            .into_iter()
            .fold(0.0, f64::max)
    });
    let summary = format!(
        "PNI l1-single {single:.3}, l1-mode {mode25:.3}, l1-mode 30 m {mode30:.3}, KMX l1-single {kmx_single:.3}, \
         single within 15 m {single15:.3}, best xcorr within 45 m {xcorr45:.3}"
    );
    assert!((0.74..=0.86).contains(&single), "{summary}");
    assert!((0.93..=0.985).contains(&mode25), "{summary}");
    assert!(mode30 >= 0.98, "{summary}");
    assert!(kmx_single < single, "{summary}");
    assert!((0.78..=0.95).contains(&single15), "{summary}");
    assert!((0.35..=0.65).contains(&xcorr45), "{summary}");
    eprintln!("{summary}");
    for report in &reports {
        for family in ["pni", "kmx"] {
            for l in [25.0, 30.0] {
                let single = accuracy(report, family, "l1-single", l, 2.5);
                let mode = accuracy(report, family, "l1-mode", l, 2.5);
                assert!(
                    mode > single,
                    "{family} {l} m: fusion {mode} vs single {single}"
                );
                // The exact mode needs the sensors on one 0.1 m cell: it agrees less often
                // than the 1 m tolerance, yet more than a single sensor alone.
                let exact = accuracy(report, family, "l1-mode-exact", l, 2.5);
                assert!(
                    exact <= mode + 0.01 && exact > single,
                    "{family} {l} m: exact mode {exact}, mode {mode}, single {single}"
                );
                for x in ["xcorr-sum", "xcorr-max", "xcorr-median", "xcorr-mode"] {
                    let xc = accuracy(report, family, x, l, 2.5);
                    assert!(
                        mode > xc + 0.2,
                        "{family} {l} m: l1-mode {mode} vs {x} {xc}"
                    );
                }
            }
        }
    }
    // What a live system sees (--causal, the band-pass of the data up to each point): the
    // filter's end effect costs single sensors, the fusion still holds.
    let mut live = thesis_options(&drives[0]);
    live.causal = true;
    let causal = run(&live, &mut |_, _, _| {}).unwrap();
    let (c_single, c_mode30) = (
        accuracy(&causal, "pni", "l1-single", 25.0, 2.5),
        accuracy(&causal, "pni", "l1-mode", 30.0, 2.5),
    );
    let single_1 = accuracy(&reports[0], "pni", "l1-single", 25.0, 2.5);
    assert!(
        c_single < single_1 && c_single > 0.6 && c_mode30 >= 0.95,
        "causal l1-single {c_single} (whole run {single_1}), l1-mode 30 m {c_mode30}"
    );
    // The ideal world on the first seed: the signature alone, nearly every estimate right.
    let (_, ideal) = thesis_drive(1, msas_sim::world::World::ideal(false));
    let ideal_single = accuracy(&ideal, "pni", "l1-single", 25.0, 2.5);
    assert!(
        ideal_single > 0.9 && ideal_single > single + 0.05,
        "ideal {ideal_single} vs {summary}"
    );
    assert!(accuracy(&ideal, "pni", "l1-mode", 30.0, 2.5) >= 0.99);
}

/// The files say what the report says (on the default drive).
#[test]
fn the_result_files_say_what_the_report_says() {
    let d = drive(10, 360.0);
    let report = run(&options(&d, vec![10.0, 25.0, 30.0]), &mut |_, _, _| {}).unwrap();
    assert_eq!(report.runs.len(), 10);
    // The files say what the report says: every accuracy in localization.csv is the share
    // of the rows of estimates.csv of its family, method and length within the threshold.
    let estimates = std::fs::read_to_string(d.out.join("estimates.csv")).unwrap();
    let mut errors: std::collections::BTreeMap<(String, String, String), Vec<f64>> =
        Default::default();
    for line in estimates.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (true_m, estimate_m): (f64, f64) = (f[5].parse().unwrap(), f[6].parse().unwrap());
        errors
            .entry((f[0].to_owned(), f[1].to_owned(), f[3].to_owned()))
            .or_default()
            .push((estimate_m - true_m).abs());
    }
    let accuracy_csv = std::fs::read_to_string(d.out.join("localization.csv")).unwrap();
    let mut checked = 0;
    for line in accuracy_csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let threshold: f64 = f[3].parse().unwrap();
        let group = &errors[&(f[0].to_owned(), f[1].to_owned(), f[2].to_owned())];
        // estimates.csv rounds to 0.1 m: allow for estimates right at the threshold.
        let within = group.iter().filter(|e| **e <= threshold + 0.051).count();
        let clear = group.iter().filter(|e| **e <= threshold - 0.051).count();
        let stated: f64 = f[4].parse().unwrap();
        let n = group.len() as f64;
        assert!(
            stated <= within as f64 / n + 1e-6 && stated >= clear as f64 / n - 1e-6,
            "{line}: {clear}..{within} of {n}"
        );
        assert_eq!(f[5].parse::<usize>().unwrap(), group.len(), "{line}");
        checked += 1;
    }
    assert_eq!(
        checked,
        2 * 11 * 3 * 2,
        "families × methods × lengths × thresholds"
    );
    // report.html shows every figure inline and links every result file, all of which exist.
    let html = std::fs::read_to_string(d.out.join("report.html")).unwrap();
    let svgs: Vec<String> = std::fs::read_dir(&d.out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name.ends_with(".svg"))
        .collect();
    assert!(svgs.len() >= 8);
    assert_eq!(html.matches("<figure").count(), svgs.len());
    // Each figure inline (a figure of panels holds an SVG per panel inside its own).
    for name in &svgs {
        assert!(
            html.contains(&format!("<figure id=\"{name}\">\n<svg")),
            "{name} is not inline"
        );
    }
    for link in html.split("href=\"").skip(1) {
        let target = &link[..link.find('"').unwrap()];
        assert!(d.out.join(target).exists(), "report links {target}");
    }
    assert!(html.contains("Thesis Figure 4.4") && html.contains("l1-mode"));
    // PNI against KMX: a method has one colour in both families (PNI solid, KMX dashed).
    let pairs = std::fs::read_to_string(d.out.join("pni-vs-kmx-4m.svg")).unwrap();
    let colours = |dashed: bool| -> Vec<String> {
        pairs
            .lines()
            .filter(|l| l.starts_with("<polyline") && l.contains("stroke-dasharray") == dashed)
            .map(|l| {
                l.split("stroke=\"")
                    .nth(1)
                    .unwrap()
                    .split('"')
                    .next()
                    .unwrap()
                    .to_owned()
            })
            .collect()
    };
    assert_eq!(colours(false).len(), 4, "{pairs}");
    assert_eq!(colours(false), colours(true));
    // The figures are charts with data, not empty pages.
    for name in [
        "accuracy-vs-length-pni-2.5m.svg",
        "error-along-route-kmx-l1.svg",
        "error-along-route-pni-xcorr.svg",
        "pni-vs-kmx-4m.svg",
    ] {
        let svg = std::fs::read_to_string(d.out.join(name)).unwrap();
        assert!(
            svg.starts_with("<svg") || svg.starts_with("<?xml"),
            "{name}"
        );
        let marks = svg.matches("<circle").count() + svg.matches("<polyline").count();
        assert!(marks >= 5, "{name}: {marks} data marks");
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
    // Latitude and longitude given the wrong way round: the error says which point is meant.
    let o = options(&d, vec![10.0]);
    let swapped = LatLon {
        lat: o.start.lon,
        lon: o.start.lat,
    };
    fails(
        LocalizeOptions {
            start: swapped,
            ..options(&d, vec![10.0])
        },
        &format!(
            "(LAT and LON swapped? {:.6},{:.6} is on the track)",
            o.start.lat, o.start.lon
        ),
    );
    // The start and the end swapped benchmark the return legs, and the summary says so.
    let report = run(
        &LocalizeOptions {
            start: o.end,
            end: o.start,
            ..options(&d, vec![10.0])
        },
        &mut |_, _, _| {},
    )
    .unwrap();
    assert_eq!(report.other_way_runs, 2);
    let table = msas_analyze::localize::output::table(&report, &[2.5]);
    assert!(
        table.contains("runs from --start to --end; 2 the other way not benchmarked (swap"),
        "{table}"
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
    fails(
        LocalizeOptions {
            band_m: (5.0, 500.0),
            ..options(&d, vec![10.0])
        },
        "--band 5,500: 500 m is longer than the shortest run",
    );
    fails(
        LocalizeOptions {
            band_m: (0.8, 25.0),
            match_step_m: 0.5,
            ..options(&d, vec![10.0])
        },
        "--band 0.8,25: periods under 1.10 m cannot be matched on the 0.5 m grid",
    );
    fails(
        LocalizeOptions {
            match_step_m: 0.15,
            ..options(&d, vec![10.0])
        },
        "--match-step 0.15: give a multiple of the 0.1 m resampling step",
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
    let d = drive_from(
        DriveOptions {
            runs: 8,
            passing_trains: 7,
            ..DriveOptions::default()
        },
        |_, _| None,
    );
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
    let right = x
        .stretches
        .iter()
        .filter(|s| s.side.name() == "right")
        .count();
    assert!(3 * right >= 2 * x.stretches.len(), "{:?}", x.stretches);
    // A train on the right fades towards the left (thesis §5.2): what a right-side stretch
    // leaves out starts at the right end (element 10 or 11) and never reaches the far
    // quarter (elements 1 and 2).
    for s in x.stretches.iter().filter(|s| s.side.name() == "right") {
        let mut elements: Vec<u8> = (s.dropped.iter())
            .map(|k| SensorId::parse(k).unwrap().element)
            .collect();
        elements.sort_unstable();
        assert!(
            elements.last() >= Some(&10) && elements[0] >= 3,
            "a right-side stretch drops {elements:?}: {s:?}"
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

/// Drops every frame of one sensor in one run's stretch of the capture: the sample counter
/// of each SLCAN line tells its sample, counted from the start of the capture.
fn without_sensor_in_run(capture: &str, element: u8, msgs: &[u8], from: u64, to: u64) -> String {
    let ids: Vec<String> = msgs
        .iter()
        .map(|m| format!("{:03X}", (u16::from(*m) << 5) | u16::from(element)))
        .collect();
    let mut epoch = 0u64;
    let mut last_counter = None;
    let mut out = String::with_capacity(capture.len());
    for line in capture.split_inclusive('\r') {
        let body = line.trim_start_matches('\n');
        if body.len() >= 9
            && body.starts_with('t')
            && ids.iter().any(|id| body[1..4].eq_ignore_ascii_case(id))
        {
            let counter = u64::from_str_radix(&body[5..9], 16).unwrap();
            if body[1..4].eq_ignore_ascii_case(&ids[0]) {
                if last_counter.is_some_and(|c| counter < c) {
                    epoch += 1;
                }
                last_counter = Some(counter);
            }
            let index = epoch * 200 + counter;
            if (from..=to).contains(&index) {
                continue;
            }
        }
        out.push_str(line);
    }
    out
}

#[test]
fn a_sensor_missing_from_one_run_is_left_out_of_that_run_with_a_warning() {
    // Element 3's PNI (messages 3 and 4) sends nothing from the end of run 1 to the start
    // of run 3, so nothing during run 2 however far its ends reach.
    let d = drive_from(
        DriveOptions {
            runs: 3,
            route_length_m: 150.0,
            ..DriveOptions::default()
        },
        |capture, truth| {
            let runs = &truth.drive.as_ref().unwrap().runs;
            let (from, to) = (runs[0].end_index + 1, runs[2].start_index - 1);
            let cut = without_sensor_in_run(capture, 3, &[3, 4], from, to);
            assert!(cut.len() < capture.len());
            Some(cut)
        },
    );
    let mut o = options(&d, vec![25.0]);
    o.positions = 20;
    let report = run(&o, &mut |_, _, _| {}).unwrap();
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.starts_with("e03/pni: 0 % of its samples in run 2: left out")),
        "{:?}",
        report.warnings
    );
    // The family is all there: every method has its figures, on both runs.
    for method in ["l1-single", "l1-mode", "l1-joint", "xcorr-sum"] {
        let rows: Vec<_> = report
            .results
            .iter()
            .filter(|r| r.family.name() == "pni" && r.method.name() == method)
            .collect();
        assert_eq!(rows.len(), 2, "{method}: {rows:?}");
    }
    let singles = |run: usize| -> Vec<String> {
        report
            .estimates
            .iter()
            .filter(|e| e.run == run && e.method.name() == "l1-single" && e.family.name() == "pni")
            .map(|e| e.sensor.clone())
            .collect()
    };
    assert!(!singles(2).is_empty() && !singles(2).iter().any(|s| s == "e03/pni"));
    assert!(singles(3).iter().any(|s| s == "e03/pni"));
    // Ten of eleven sensors in run 2, all eleven in run 3, 20 positions each.
    assert_eq!(singles(2).len(), 10 * 20);
    assert_eq!(singles(3).len(), 11 * 20);
}

//! The neighbouring-train analysis on a simulated station stay: every transit found where
//! the truth has it, on the right side, with the decay across the array and the noise floors
//! the simulator's model gives.
#![allow(clippy::unwrap_used)]

use msas_analyze::neighbor::{run, NeighborOptions};
use msas_sim::station::StationOptions;
use msas_sim::{simulate_to_dir, Scenario, SimOptions};

/// A simulated stay, recorded and analysed: the folder, the options, the report and the truth.
fn analysed(
    stay: StationOptions,
) -> (
    tempfile::TempDir,
    NeighborOptions,
    msas_analyze::neighbor::NeighborReport,
    msas_sim::truth::StationTruth,
) {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::Station(stay);
    let (written, truth) = simulate_to_dir(&scenario, &SimOptions::default(), dir.path()).unwrap();
    let mcap = dir.path().join("station.mcap");
    msas_record::convert_file(&written.capture, &mcap, &Default::default(), &mut |_| {}).unwrap();
    let options = NeighborOptions {
        recording: mcap,
        calibration: None,
        axis: msas_analyze::core::kinds::Axis::X,
        traction_hz: None,
        export: None,
        output: dir.path().join("results"),
        existing: msas_output::Existing::Refuse,
    };
    let report = run(&options, &mut |_, _| {}).unwrap();
    // The summary is for people: transit starts in seconds since the recording's start
    // (the simulator's own start time), and that start as a UTC date in the heading.
    let start_s = truth.start_unix_ns as f64 / 1e9;
    assert!((report.start_unix_s - start_s).abs() < 0.01);
    let table = msas_analyze::neighbor::table(&report);
    assert!(
        table.starts_with("transits, start in s since the start, 20"),
        "{table}"
    );
    for (n, t) in report.transits.iter().enumerate() {
        let row = table
            .lines()
            .find(|l| l.split_whitespace().next() == Some(&(n + 1).to_string()))
            .unwrap();
        let shown: f64 = row.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert!((shown - (t.start_unix_s - start_s)).abs() < 0.06, "{row}");
    }
    (dir, options, report, truth.station.unwrap())
}

/// On a quiet platform (no environment interference) the decay across the array is the
/// noise-free truth's to 0.1.
#[test]
fn transits_decay_and_noise_floors_match_the_truth() {
    // Three trains: two passing on the right, the third stopping on the left.
    let (_dir, options, report, station) = analysed(StationOptions {
        duration_s: 480,
        trains: 3,
        interference_ut: 0.0,
    });
    assert_eq!(
        report.transits.len(),
        station.transits.len(),
        "every transit and no other: {:?}",
        report.transits
    );
    for (found, want) in report.transits.iter().zip(&station.transits) {
        assert!(
            (found.start_unix_s - want.start_unix_s).abs() <= 2.0,
            "start {} vs {}",
            found.start_unix_s,
            want.start_unix_s
        );
        assert!(
            (found.end_unix_s - want.end_unix_s).abs() <= 2.0,
            "end {} vs {}",
            found.end_unix_s,
            want.end_unix_s
        );
        assert_eq!(found.nearest_element, want.nearest_element);
        assert_eq!(found.side.name(), want.side);
        assert_eq!(
            found.normalized.len(),
            want.band_normalized.len(),
            "one per element"
        );
        for (got, expect) in found.normalized.iter().zip(&want.band_normalized) {
            assert!(
                (got - expect).abs() <= 0.1,
                "decay {:?} vs {:?}",
                found.normalized,
                want.band_normalized
            );
        }
        // The far end keeps 15–30 % of the near end, as the thesis found (75–85 % reduction).
        let far = if want.side == "right" {
            found.normalized[0]
        } else {
            found.normalized[10]
        };
        assert!((0.1..0.4).contains(&far), "far/near {far}");
    }
    assert!(
        station.transits.iter().any(|t| t.stopped)
            && station.transits.iter().any(|t| t.side == "left")
    );
    for (family, floor) in &report.noise_floor_ut {
        let expect = station.noise_floor_ut[*family];
        assert!(
            (floor / expect - 1.0).abs() <= 0.25,
            "{family} floor {floor} vs {expect}"
        );
    }
    for name in [
        "neighbor-train.json",
        "transits.csv",
        "norm-unfiltered.svg",
        "detection.svg",
        "spectrum-before.svg",
        "spectrum-after.svg",
        "transit-1.svg",
        "peaks.svg",
        "decay.svg",
    ] {
        assert!(options.output.join(name).exists(), "{name}");
    }
    // The detection figure shades every transit and draws every element of the family.
    let detection = std::fs::read_to_string(options.output.join("detection.svg")).unwrap();
    assert_eq!(
        detection.matches("<polyline").count(),
        report.elements.len()
    );
    assert!(detection.contains(">transit<"));
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(options.output.join("neighbor-train.json")).unwrap(),
    )
    .unwrap();
    for key in [
        "start_unix_s",
        "end_unix_s",
        "nearest_element",
        "peak_ut",
        "normalized",
    ] {
        assert!(!json["transits"][0][key].is_null(), "{key}");
    }
    assert!(json["noise_floor_ut"]["pni"].as_f64().unwrap() > 0.0);
}

/// The default platform has the thesis's noise (§5.2: PNI floor 0.05 µT): every transit is
/// still found, within 2.5 s of the noise-free truth (the noise lengthens or shortens the
/// weak ends), on its side, with the far end of the array at 10-40 % of the near end, and
/// the floors are the truth's.
#[test]
fn on_the_thesis_noisy_platform_every_transit_is_found() {
    let (_dir, _, report, station) = analysed(StationOptions {
        duration_s: 600,
        ..StationOptions::default()
    });
    assert_eq!(report.transits.len(), station.transits.len());
    for (found, want) in report.transits.iter().zip(&station.transits) {
        for (got, expect) in [
            (found.start_unix_s, want.start_unix_s),
            (found.end_unix_s, want.end_unix_s),
        ] {
            assert!((got - expect).abs() <= 2.5, "{got} vs {expect}");
        }
        assert_eq!(found.side.name(), want.side);
        let far = if want.side == "right" {
            found.normalized[0]
        } else {
            found.normalized[10]
        };
        assert!((0.1..0.4).contains(&far), "far/near {far}");
    }
    let pni = (report.noise_floor_ut.iter())
        .find(|(family, _)| *family == "pni")
        .map(|(_, floor)| *floor)
        .unwrap();
    assert!((0.04..=0.06).contains(&pni), "PNI floor {pni}");
    for (family, floor) in &report.noise_floor_ut {
        let expect = station.noise_floor_ut[*family];
        assert!(
            (floor / expect - 1.0).abs() <= 0.25,
            "{family} floor {floor} vs {expect}"
        );
    }
}

//! Localizing a train on the simulated railway network (issue targets, CONTRACT §8): the
//! map built from the survey runs, every test run tracked through a 60 s tunnel that holds
//! the switch, and cold starts without GNSS, all against the simulator's truth.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use msas_analyze::network::evaluate::{convergence_m, score_run, TruthRow};
use msas_analyze::network::map::{build_map, MapOptions};
use msas_analyze::network::track::{track, GnssUse, TrackOptions};
use msas_analyze::network::Network;
use msas_sim::network::{simulate_network, NetworkOptions, NetworkTruth};
use msas_sim::truth::Truth;
use msas_sim::SimOptions;

struct Scenario {
    _dir: tempfile::TempDir,
    map: PathBuf,
    tests: Vec<(PathBuf, NetworkTruth)>,
}

/// A 1.5 km network (a 1 km tunnel, the switch at 700 m), recorded and mapped.
fn scenario() -> Scenario {
    let dir = tempfile::tempdir().unwrap();
    let options = NetworkOptions {
        length_m: 1500.0,
        switch_m: 700.0,
        tunnel_m: (300.0, 1300.0),
        survey_runs: 2,
        test_runs: 2,
        ..NetworkOptions::default()
    };
    let sim = dir.path().join("sim");
    let written = simulate_network(&options, &SimOptions::default(), &sim, &mut |_, _| {}).unwrap();
    let mut surveys = Vec::new();
    let mut tests = Vec::new();
    for (run, folder) in written.info.runs.iter().zip(&written.runs) {
        let mcap = folder.join("rec.mcap");
        msas_record::convert_file(
            &folder.join("capture.txt"),
            &mcap,
            &Default::default(),
            &mut |_| {},
        )
        .unwrap();
        if run.kind == "survey" {
            surveys.push(mcap);
        } else {
            let truth: Truth =
                serde_json::from_str(&std::fs::read_to_string(folder.join("truth.json")).unwrap())
                    .unwrap();
            tests.push((mcap, truth.network.unwrap()));
        }
    }
    let map = dir.path().join("map");
    build_map(
        &MapOptions {
            recordings: surveys,
            tracks: written.tracks.clone(),
            calibration: None,
            output: map.clone(),
        },
        &|_, _| {},
    )
    .unwrap();
    Scenario {
        _dir: dir,
        map,
        tests,
    }
}

fn truth_rows(network: &Network, truth: &NetworkTruth) -> (Vec<TruthRow>, Option<f64>) {
    let travelled = truth.travelled_m();
    let rows = (0..truth.unix_time_s.len())
        .map(|i| TruthRow {
            unix_time_s: truth.unix_time_s[i],
            track: network.track_index(&truth.track_id[i]).unwrap(),
            along_m: truth.along_m[i],
            in_tunnel: truth.in_tunnel[i],
            travelled_m: travelled[i],
        })
        .collect();
    (rows, truth.switch_travelled_m())
}

fn network_of(map: &Path) -> Network {
    msas_analyze::network::map::Map::load(map)
        .unwrap()
        .file
        .network
}

#[test]
fn through_the_tunnel_the_position_holds_within_the_targets_and_the_switch_is_told() {
    let s = scenario();
    let network = network_of(&s.map);
    for (mcap, truth) in &s.tests {
        let (_, tracked) =
            track(&TrackOptions::new(mcap.clone(), s.map.clone()), &mut |_| {}).unwrap();
        let (rows, switch) = truth_rows(&network, truth);
        let mut score = score_run(&network, &tracked.rows, &rows, switch);
        // Only the worst rows in a failure's message.
        score.tunnel_errors.retain(|e| e.1 > 2.0);
        for (r, t) in tracked
            .rows
            .iter()
            .zip(&rows)
            .filter(|(r, _)| score.tunnel_errors.iter().any(|e| e.0 == r.unix_time_s))
            .take(5)
        {
            eprintln!("{r:?} truth {t:?}");
        }
        let tunnel_s = score.tunnel_rows as f64 / 10.0;
        assert!(tunnel_s >= 60.0, "{} s in the tunnel", tunnel_s);
        assert!(score.tunnel_rmse_m < 2.0, "{}: {score:?}", truth.route);
        assert!(score.tunnel_max_m < 5.0, "{}: {score:?}", truth.route);
        assert!(
            score.tunnel_within_2_sigma >= 0.9,
            "{}: {score:?}",
            truth.route
        );
        assert!(score.after_switch_rows > 500, "{score:?}");
        assert!(
            score.after_switch_right >= 0.99,
            "{}: {score:?}",
            truth.route
        );
    }
}

#[test]
fn a_cold_start_without_gnss_holds_within_5_m_after_100_m() {
    let s = scenario();
    let network = network_of(&s.map);
    let mut starts = 0;
    let mut held = 0;
    for (mcap, truth) in &s.tests {
        let (rows, _) = truth_rows(&network, truth);
        // Starts every 20 s while moving, each tracked over the next 150 m.
        let mut k = rows.iter().position(|r| r.travelled_m > 20.0).unwrap();
        while let Some(end) = rows[k..]
            .iter()
            .position(|r| r.travelled_m > rows[k].travelled_m + 150.0)
        {
            let options = TrackOptions {
                gnss: GnssUse::None,
                start_unix_s: Some(rows[k].unix_time_s),
                end_unix_s: Some(rows[k + end].unix_time_s),
                ..TrackOptions::new(mcap.clone(), s.map.clone())
            };
            let (_, tracked) = track(&options, &mut |_| {}).unwrap();
            let converged = convergence_m(&network, &tracked.rows, &rows, 5.0);
            starts += 1;
            held += usize::from(converged.is_some_and(|d| d <= 100.0));
            k += 200;
            if k >= rows.len() {
                break;
            }
        }
    }
    assert!(starts >= 10, "{starts} starts");
    assert!(
        held as f64 >= 0.95 * starts as f64,
        "{held} of {starts} held within 100 m"
    );
}

#[test]
fn a_30_s_gnss_outage_on_the_car_drive_stays_under_3_m_and_is_measured_against_the_withheld_fixes()
{
    use msas_analyze::network::output::against;
    use msas_sim::drive::DriveOptions;
    use msas_sim::{simulate_to_dir, Scenario};
    let dir = tempfile::tempdir().unwrap();
    let (written, truth) = simulate_to_dir(
        &Scenario::Drive(DriveOptions::default()),
        &SimOptions::default(),
        dir.path(),
    )
    .unwrap();
    let mcap = dir.path().join("drive.mcap");
    msas_record::convert_file(&written.capture, &mcap, &Default::default(), &mut |_| {}).unwrap();
    let map = dir.path().join("map");
    build_map(
        &MapOptions {
            recordings: vec![mcap.clone()],
            tracks: written.tracks.clone().unwrap(),
            calibration: None,
            output: map.clone(),
        },
        &|_, _| {},
    )
    .unwrap();
    // 30 s from 5 s into run 6 (runs last about 40 s).
    let drive = truth.drive.as_ref().unwrap();
    let run = &drive.runs[5];
    let start = truth.start_unix_ns as f64 / 1e9
        + run.start_index as f64 * truth.sample_period_ns as f64 / 1e9
        + 5.0;
    let options = TrackOptions {
        outages: vec![(start, start + 30.0)],
        ..TrackOptions::new(mcap, map.clone())
    };
    let (map, tracked) = track(&options, &mut |_| {}).unwrap();
    assert!(
        tracked.withheld.len() >= 29,
        "{} fixes withheld",
        tracked.withheld.len()
    );
    let error = against(&map.file.network, &tracked.rows, &tracked.withheld).unwrap();
    assert!(error.fixes >= 29, "{error:?}");
    assert!(error.rmse_m < 3.0, "{error:?}");
    assert!(error.track_agreement >= 0.95, "{error:?}");
}

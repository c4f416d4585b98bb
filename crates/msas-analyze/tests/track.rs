//! Localizing a train on the simulated railway network (issue targets, CONTRACT §8): the
//! map built from the survey runs, every test run tracked through a 60 s tunnel that holds
//! the switch, a stop of 30-120 s inside it and a reversal of 650 m back into it, cold
//! starts without GNSS (from standstill at a track's end too), and a recording of another
//! network that must never look certain, all against the simulator's truth.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use msas_analyze::network::map::{build_map, MapOptions};
use msas_analyze::network::output::row_messages;
use msas_analyze::network::track::{
    track, track_watched, GnssUse, Row, Status, TrackOptions, Watch,
};
use msas_analyze::network::Network;
use msas_mcap::messages::{LocationFix, TrackEstimate};
use msas_sim::network::{simulate_network, NetworkOptions, NetworkTruth};
use msas_sim::truth::Truth;
use msas_sim::SimOptions;

mod score;
use score::{after_switch_m, convergence_m, error_m, pairs, score_run, TruthRow};

/// See `a_cold_start_without_gnss_holds_within_5_m_after_200_m`: 24 of 26 hold on this
/// world now (scored by the strict oracle; over the benchmark's 77 starts 74 hold). The
/// floor is 0.85: 26 starts tell a rate to about ±5 %.
const COLD_START_FLOOR: f64 = 0.85;

struct Scenario {
    map: PathBuf,
    tests: Vec<(PathBuf, NetworkTruth)>,
}

/// A 1.5 km network (a 1 km tunnel, the switch at 700 m, a station throat's second
/// crossover 20 m beyond it), recorded and mapped: test-01
/// drives A-X-B and stops in the tunnel, test-02 drives A, stops in the tunnel, stops
/// beyond its east portal and backs 650 m into it. Simulated once for every test.
fn scenario() -> &'static Scenario {
    static SCENARIO: OnceLock<Scenario> = OnceLock::new();
    SCENARIO.get_or_init(|| simulated(&SimOptions::default()))
}

/// The same network in another world: other buried objects, another field.
fn other_network() -> &'static Scenario {
    static OTHER: OnceLock<Scenario> = OnceLock::new();
    OTHER.get_or_init(|| {
        simulated(&SimOptions {
            seed: 977,
            ..SimOptions::default()
        })
    })
}

/// Simulated into Cargo's scratch directory for integration tests, one folder per seed
/// made afresh each run: a world held in a `static` is never dropped, so a temporary
/// directory of its own would be left behind (600 MB) by every run of this suite.
fn simulated(sim_options: &SimOptions) -> Scenario {
    let dir =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("track-world-{}", sim_options.seed));
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    std::fs::create_dir_all(&dir).unwrap();
    // The simulator's default station throat (a second crossover Y, 20 m beyond X's
    // switch, mapped by survey runs of its own) stays in: on it the train leaving the
    // tunnel's stop was once lost (the window's history bent at the stop).
    let options = NetworkOptions {
        length_m: 1500.0,
        switch_m: 700.0,
        tunnel_m: (300.0, 1300.0),
        survey_runs: 2,
        test_runs: 2,
        ..NetworkOptions::default()
    };
    let sim = dir.join("sim");
    let written = simulate_network(&options, sim_options, &sim, &mut |_, _| {}).unwrap();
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
    let map = dir.join("map");
    build_map(
        &MapOptions {
            recordings: surveys,
            tracks: written.tracks.clone(),
            calibration: None,
            output: map.clone(),
            existing: msas_output::Existing::Refuse,
        },
        &|_, _| {},
    )
    .unwrap();
    Scenario { map, tests }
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

/// Each row with the truth at its time and its error ([`score::error_m`], strict: along the
/// true track, over the graph for a row that names another track).
fn errors<'a>(
    network: &Network,
    rows: &'a [Row],
    truth: &'a [TruthRow],
) -> Vec<(&'a Row, &'a TruthRow, f64)> {
    pairs(rows, truth)
        .map(|(r, t)| (r, t, error_m(network, r, t)))
        .collect()
}

fn tracked_with_truth(s: &Scenario, run: usize) -> (Network, Vec<Row>, Vec<TruthRow>) {
    let network = network_of(&s.map);
    let (mcap, truth) = &s.tests[run];
    let (_, tracked) = track(&TrackOptions::new(mcap.clone(), s.map.clone()), &mut |_| {}).unwrap();
    let (rows, _) = truth_rows(&network, truth);
    (network, tracked.rows, rows)
}

/// Tracking while recording (`msas-record … --map`, here converting the capture): the
/// recording holds the tracker's estimates, and they are those `track` gives on the
/// finished recording with the same map and settings, row for row and bit for bit.
#[test]
fn the_recorders_estimates_equal_those_of_track_on_the_finished_recording() {
    let s = scenario();
    let (mcap, _) = &s.tests[1];
    let capture = mcap.with_file_name("capture.txt");
    let dir = tempfile::tempdir().unwrap();
    let recorded = dir.path().join("onboard.mcap");
    let options = msas_record::ConvertFileOptions {
        onboard: Some(msas_record::onboard::OnBoardOptions::new(s.map.clone())),
        ..Default::default()
    };
    let converted =
        msas_record::convert_file_parts(&capture, &recorded, &options, &mut |_| {}).unwrap();
    let report = converted.onboard.unwrap();
    assert_eq!(
        report.skipped, 0,
        "a file's conversion waits for the tracker"
    );
    let recording = msas_mcap::Recording::open(&recorded).unwrap();
    let on_board: Vec<(u64, TrackEstimate)> = recording
        .messages::<TrackEstimate>(&["/msas/track"])
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.log_time_ns, m.message)
        })
        .collect();
    let fixes = recording
        .messages::<LocationFix>(&["/msas/localization"])
        .unwrap()
        .count();
    let (_, offline) = track(
        &TrackOptions::new(recorded.clone(), s.map.clone()),
        &mut |_| {},
    )
    .unwrap();
    let offline: Vec<(u64, TrackEstimate)> = (offline.rows.iter())
        .map(|r| {
            let (t_ns, _, estimate) = row_messages(r);
            (t_ns, estimate)
        })
        .collect();
    assert!(offline.len() > 1000, "{} rows", offline.len());
    assert_eq!(report.rows as usize, offline.len());
    assert_eq!(fixes, offline.len());
    assert_eq!(on_board.len(), offline.len());
    for (a, b) in on_board.iter().zip(&offline) {
        assert_eq!(a, b);
    }
    // The file's samples are those of a conversion without the tracker.
    let plain = msas_mcap::Recording::open(mcap).unwrap();
    let pni = |r: &msas_mcap::Recording| {
        r.messages::<serde_json::Value>(&["/msas/e06/pni"])
            .unwrap()
            .map(|m| m.unwrap().message)
            .collect::<Vec<_>>()
    };
    assert_eq!(pni(&recording), pni(&plain));
}

/// A panic inside the tracker (here a watcher's, on the first row) comes back as an error
/// that names it and says it is a bug: neither a crash of the caller nor half a result.
#[test]
fn a_panic_inside_the_tracker_is_an_error_that_says_it_is_a_bug() {
    struct Panics;
    impl Watch for Panics {
        fn row(&mut self, _: &Row) {
            panic!("the watcher failed on purpose");
        }
    }
    let s = scenario();
    let (mcap, truth) = &s.tests[0];
    let options = TrackOptions {
        end_unix_s: Some(truth.unix_time_s[0] + 20.0),
        ..TrackOptions::new(mcap.clone(), s.map.clone())
    };
    let error = track_watched(&options, &mut |_| {}, &mut Panics).unwrap_err();
    let text = error.to_string();
    assert!(
        text.contains("the watcher failed on purpose") && text.contains("a bug"),
        "{text}"
    );
}

#[test]
fn a_stop_in_the_tunnel_holds_the_place_and_says_standstill() {
    let s = scenario();
    let (network, rows, truth) = tracked_with_truth(s, 0);
    let paired = errors(&network, &rows, &truth);
    // Rows of the stop: inside the tunnel, the truth standing for a second before and after.
    let standing: Vec<_> = paired
        .iter()
        .enumerate()
        .filter(|(i, (_, t, _))| {
            t.in_tunnel
                && paired[i.saturating_sub(10)..(*i + 10).min(paired.len())]
                    .iter()
                    .all(|p| p.1.travelled_m == t.travelled_m)
        })
        .map(|(_, p)| p)
        .collect();
    assert!(standing.len() >= 250, "{} rows of the stop", standing.len());
    let said = standing
        .iter()
        .filter(|p| p.0.status == Status::Standstill)
        .count();
    assert!(
        said as f64 >= 0.95 * standing.len() as f64,
        "{said} of {} standing rows say standstill",
        standing.len()
    );
    let (lo, hi) = standing
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p.0.along_m), a.1.max(p.0.along_m))
        });
    assert!(
        hi - lo < 0.5,
        "the estimate moved {:.2} m while the train stood",
        hi - lo
    );
    for p in &standing {
        assert!(p.2 < 2.0, "{:?} against {:?}: {:.2} m off", p.0, p.1, p.2);
        if p.0.status == Status::Standstill {
            assert_eq!(p.0.speed_mps, 0.0, "{:?}", p.0);
        }
    }
    // And after it, through the rest of the tunnel.
    let worst = paired
        .iter()
        .filter(|p| p.1.in_tunnel)
        .max_by(|a, b| a.2.total_cmp(&b.2))
        .expect("rows in the tunnel");
    assert!(
        worst.2 < 5.0,
        "worst tunnel error {:.2} m: {:?} against {:?}",
        worst.2,
        worst.0,
        worst.1
    );
}

#[test]
fn a_reversal_is_tracked_backwards_with_a_negative_speed() {
    let s = scenario();
    let (network, rows, truth) = tracked_with_truth(s, 1);
    let paired = errors(&network, &rows, &truth);
    let truth_speed: std::collections::HashMap<i64, f64> = (s.tests[1].1.unix_time_s.iter())
        .zip(&s.tests[1].1.speed_mps)
        .map(|(t, v)| ((t * 10.0).round() as i64, *v))
        .collect();
    let backing: Vec<_> = paired
        .iter()
        .filter(|p| truth_speed[&((p.1.unix_time_s * 10.0).round() as i64)] < -1.0)
        .collect();
    assert!(backing.len() >= 600, "{} rows backing", backing.len());
    let in_tunnel: Vec<_> = backing.iter().filter(|p| p.1.in_tunnel).collect();
    assert!(
        in_tunnel.len() >= 400,
        "{} rows backing in the tunnel",
        in_tunnel.len()
    );
    for p in &backing {
        assert!(
            p.2 < 5.0,
            "backing: {:?} against {:?}, {:.1} m off",
            p.0,
            p.1,
            p.2
        );
        assert!(p.0.speed_mps < 0.0, "backing with speed {}", p.0.speed_mps);
        assert!(p.0.status.locked(), "{:?}", p.0);
    }
    let sq: f64 = in_tunnel.iter().map(|p| p.2 * p.2).sum();
    let rmse = (sq / in_tunnel.len() as f64).sqrt();
    assert!(rmse < 2.0, "backing through the tunnel: RMSE {rmse:.2} m");
}

/// Past the switch the train is on the branch or on the straight track, side by side for
/// the first metres: the filter knows where the train is before it knows which track, and
/// says so (locked, the track left empty until the field tells them apart), instead of
/// calling itself lost at every switch.
#[test]
fn passing_a_switch_the_filter_stays_locked_while_it_tells_the_tracks_apart() {
    let s = scenario();
    let (network, rows, truth) = tracked_with_truth(s, 0);
    let (_, switch) = truth_rows(&network, &s.tests[0].1);
    let switch = switch.expect("test-01 takes the crossover");
    let near: Vec<_> = pairs(&rows, &truth)
        .filter(|(_, t)| (switch - 10.0..switch + 50.0).contains(&t.travelled_m))
        .collect();
    assert!(near.len() >= 20, "{} rows at the switch", near.len());
    for (r, t) in &near {
        assert!(r.status.locked(), "at the switch: {r:?} against {t:?}");
        let e = error_m(&network, r, t);
        assert!(e < 2.0, "{e:.2} m off at the switch: {r:?} against {t:?}");
    }
    // From 50 m past each switch (the crossover's, then the throat's on B, which the
    // train passes straight) the track is named, for 50 m.
    let after = after_switch_m(&network, &truth);
    let since: std::collections::HashMap<i64, f64> = (truth.iter().zip(&after))
        .map(|(t, a)| ((t.unix_time_s * 10.0).round() as i64, *a))
        .collect();
    let judged: Vec<_> = pairs(&rows, &truth)
        .filter(|(_, t)| t.travelled_m > switch)
        .filter(|(_, t)| {
            let a = since[&((t.unix_time_s * 10.0).round() as i64)];
            (50.0..100.0).contains(&a)
        })
        .collect();
    assert!(judged.len() >= 20, "{} rows named", judged.len());
    for (r, t) in judged {
        assert_eq!(
            r.track_id.as_deref(),
            Some(network.tracks[t.track].id.as_str()),
            "the track is not named 50 m past a switch: {r:?} against {t:?}"
        );
    }
}

/// A cold start (no GNSS) at truth row `k`, tracked over the next 250 m travelled: the
/// distance after which it held within 5 m ([`convergence_m`]). None when the run ends
/// before 250 m.
fn cold_start(
    s: &Scenario,
    mcap: &Path,
    network: &Network,
    rows: &[TruthRow],
    k: usize,
) -> Option<Option<f64>> {
    let end = rows[k..]
        .iter()
        .position(|r| r.travelled_m > rows[k].travelled_m + 250.0)?;
    let options = TrackOptions {
        gnss: GnssUse::None,
        start_unix_s: Some(rows[k].unix_time_s),
        end_unix_s: Some(rows[k + end].unix_time_s),
        ..TrackOptions::new(mcap.to_path_buf(), s.map.clone())
    };
    let (_, tracked) = track(&options, &mut |_| {}).unwrap();
    Some(convergence_m(network, &tracked.rows, rows, 5.0))
}

/// Cold starts (no GNSS) where a train leaves a stop: the moment each stop of the test runs
/// ends (the one in the tunnel, the one before the reversal) and the train passes 1 m/s,
/// accelerating. A slow window is long in time, so the IMU's bias and the grade bend it; a
/// fast chance match elsewhere is tempting; and a search held to the speed of wrong
/// particles keeps them: each held a start like these away from the train.
#[test]
fn a_cold_start_leaving_a_stop_finds_the_train() {
    let s = scenario();
    let network = network_of(&s.map);
    let mut starts = 0;
    for (mcap, truth) in &s.tests {
        let (rows, _) = truth_rows(&network, truth);
        for k in 1..rows.len() {
            let (v0, v1) = (truth.speed_mps[k - 1].abs(), truth.speed_mps[k].abs());
            let stood = truth.speed_mps[k.saturating_sub(50)..k].contains(&0.0);
            if !(v0 < 1.0 && v1 >= 1.0 && stood) {
                continue;
            }
            let Some(converged) = cold_start(s, mcap, &network, &rows, k) else {
                continue;
            };
            starts += 1;
            assert!(
                converged.is_some_and(|d| d <= 200.0),
                "{}: leaving the stop at {:.1} (along {:.0} m on {}), held from {converged:?} m",
                truth.route,
                rows[k].unix_time_s,
                rows[k].along_m,
                network.tracks[rows[k].track].id
            );
        }
    }
    assert!(starts >= 2, "{starts} stops left");
}

#[test]
fn a_cold_start_standing_at_a_track_end_finds_the_train_and_never_sits_at_the_end() {
    let s = scenario();
    let network = network_of(&s.map);
    for (mcap, truth) in &s.tests {
        let (rows, _) = truth_rows(&network, truth);
        // From the first row: the train stands at A's first coordinate, a buffer stop.
        let end = rows.iter().position(|r| r.travelled_m > 300.0).unwrap();
        let options = TrackOptions {
            gnss: GnssUse::None,
            start_unix_s: Some(rows[0].unix_time_s),
            end_unix_s: Some(rows[end].unix_time_s),
            ..TrackOptions::new(mcap.clone(), s.map.clone())
        };
        let (_, tracked) = track(&options, &mut |_| {}).unwrap();
        let converged = convergence_m(&network, &tracked.rows, &rows, 5.0);
        assert!(
            converged.is_some_and(|d| d <= 200.0),
            "{}: held from {converged:?} m",
            truth.route
        );
        for (r, t, _) in errors(&network, &tracked.rows, &rows) {
            let length = network.tracks[r.best_track].length_m();
            let at_end = r.along_m < 2.0 || r.along_m > length - 2.0;
            let there = t.track == r.best_track && (t.along_m - r.along_m).abs() < 20.0;
            assert!(
                !(r.status.locked() && at_end && !there),
                "{}: {r:?} sits at a track end while the train is at {t:?}",
                truth.route
            );
        }
    }
}

#[test]
fn a_recording_of_another_network_is_never_certain_and_ends_without_a_place() {
    let s = scenario();
    let other = other_network();
    for (mcap, _) in &other.tests {
        let options = TrackOptions {
            gnss: GnssUse::None,
            ..TrackOptions::new(mcap.clone(), s.map.clone())
        };
        let (_, tracked) = track(&options, &mut |_| {}).unwrap();
        let certain = tracked
            .rows
            .iter()
            .filter(|r| r.status.locked() && r.sigma_m <= 2.5)
            .count();
        assert_eq!(
            certain,
            0,
            "{certain} of {} rows certain",
            tracked.rows.len()
        );
        let named = tracked.rows.iter().filter(|r| r.track_id.is_some()).count();
        assert_eq!(named, 0, "{named} rows name a track");
        assert!(!tracked.rows.last().unwrap().status.locked());
        assert!(!msas_analyze::network::output::warnings(&tracked).is_empty());
    }
}

#[test]
fn sigma_covers_the_error_without_a_floor() {
    let s = scenario();
    let (mut n, mut within) = (0usize, [0usize; 3]);
    for run in 0..s.tests.len() {
        let (network, rows, truth) = tracked_with_truth(s, run);
        for (r, _, e) in errors(&network, &rows, &truth) {
            n += 1;
            for (k, w) in within.iter_mut().enumerate() {
                *w += usize::from(e <= (k + 1) as f64 * r.sigma_m);
            }
        }
    }
    let share = |k: usize| within[k] as f64 / n as f64;
    assert!(n > 5000, "{n} rows");
    let shares = (share(0), share(1), share(2));
    eprintln!("σ covers 1σ/2σ/3σ {shares:.3?} of {n} rows");
    // The ranges are 60-76 / 90-98 / ≥ 99 %: what a Gaussian error with this σ
    // would give. On the world with every effect of the railway (another survey vehicle,
    // an ordinary receiver, grade, play, roll, passing trains, the station throat) this
    // world gives 73 / 97.5 / 99.8 % and the three of `cargo xtask bench track` 68 / 97 /
    // 99.8 %. Held here: never overconfident (2σ ≥ 90 %, 3σ ≥ 99 %), and not so wide that
    // it says nothing (1σ at most 92 %).
    assert!((0.60..=0.92).contains(&shares.0), "1σ/2σ/3σ {shares:.3?}");
    assert!(shares.1 >= 0.90, "1σ/2σ/3σ {shares:.3?}");
    assert!(shares.2 >= 0.99, "1σ/2σ/3σ {shares:.3?}");
}

/// Starts every 20 s of both test runs (at speed, standing in the tunnel, backing), each
/// tracked without GNSS over the next 250 m travelled: the share that holds within 5 m
/// from 200 m of travel on. The target is 95 % (over many worlds: `cargo xtask bench
/// track`); this is a floor below which a change has made cold starts worse.
#[test]
fn a_cold_start_without_gnss_holds_within_5_m_after_200_m() {
    let s = scenario();
    let network = network_of(&s.map);
    let mut starts = 0;
    let mut held = 0;
    for (mcap, truth) in &s.tests {
        let (rows, _) = truth_rows(&network, truth);
        // Starts every 20 s while moving, each tracked over the next 250 m.
        let mut k = rows.iter().position(|r| r.travelled_m > 20.0).unwrap();
        while let Some(converged) = cold_start(s, mcap, &network, &rows, k) {
            starts += 1;
            eprintln!(
                "cold start at {:.1}: held from {converged:?} m",
                rows[k].unix_time_s
            );
            held += usize::from(converged.is_some_and(|d| d <= 200.0));
            k += 200;
            if k >= rows.len() {
                break;
            }
        }
    }
    assert!(starts >= 10, "{starts} starts");
    eprintln!("{held} of {starts} held within 5 m from 200 m on");
    assert!(
        held as f64 >= COLD_START_FLOOR * starts as f64,
        "{held} of {starts} held within 5 m from 200 m on"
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
            existing: msas_output::Existing::Refuse,
        },
        &|_, _| {},
    )
    .unwrap();
    // 30 s from 20 s into run 6 (runs last about 40 s), on the outward lane, which the car
    // entered at a U-turn after a stop at the lane's end.
    let drive = truth.drive.as_ref().unwrap();
    let run = &drive.runs[5];
    let start = truth.start_unix_ns as f64 / 1e9
        + run.start_index as f64 * truth.sample_period_ns as f64 / 1e9
        + 20.0;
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
    // No switch joins the two lanes: the filter took the outward lane after the U-turn from
    // the field and the fixes. A row that does not hold it says so (it holds no place, and
    // its σ covers its error); every row that claims a place is within 3 m of the withheld
    // fix. (An outage that begins 5 s into the run, just after the U-turn, loses the car on
    // most filter seeds, with fixes used at once or 0.5 s late alike: docs/analysis.md.)
    let error = against(&map.file.network, &tracked.rows, &tracked.withheld).unwrap();
    assert!(error.fixes >= 25, "{error:?}");
    assert!(error.track_agreement >= 0.95, "{error:?}");
    let per_fix = msas_analyze::network::output::errors_over_time(
        &map.file.network,
        &tracked.rows,
        &tracked.withheld,
    );
    let (mut locked, mut squares) = (0usize, 0.0);
    for (t, e) in &per_fix {
        let row = (tracked.rows.iter())
            .min_by(|a, b| {
                (a.unix_time_s - t)
                    .abs()
                    .total_cmp(&(b.unix_time_s - t).abs())
            })
            .unwrap();
        if row.status.locked() {
            locked += 1;
            squares += e * e;
        } else {
            assert!(
                *e <= 3.0 * row.sigma_m,
                "{e} m off at σ {} m: {row:?}",
                row.sigma_m
            );
        }
    }
    let rmse_locked = (squares / locked.max(1) as f64).sqrt();
    assert!(
        locked + 5 >= per_fix.len(),
        "{locked} of {} rows hold a place",
        per_fix.len()
    );
    assert!(
        rmse_locked < 3.0,
        "RMSE {rmse_locked} m over the {locked} rows holding a place"
    );
    // The results folder: report.html shows σ, the error against the withheld fixes and the
    // map view inline (the fixes given and withheld, the estimate by σ), and links the rest.
    let out = dir.path().join("tracked");
    msas_analyze::network::output::write_outputs(
        &options,
        &map.file.network,
        &tracked,
        &out,
        msas_output::Existing::Refuse,
    )
    .unwrap();
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for figure in ["sigma.svg", "error.svg", "map.svg", "probabilities.svg"] {
        assert!(html.contains(figure), "{figure} not in the report");
    }
    for file in ["track.csv", "track.json", "probabilities.csv", "track.mcap"] {
        assert!(
            html.contains(&format!("href=\"{file}\"")),
            "{file} not linked"
        );
        assert!(out.join(file).exists());
    }
    // track.json holds every setting the run used, so that it can be repeated from it.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("track.json")).unwrap()).unwrap();
    let settings: msas_analyze::network::track::TrackerConfig =
        serde_json::from_value(summary["config"].clone()).unwrap();
    assert_eq!(settings, options.config);
    assert!(summary["config_file"].is_null());
    let map_svg = std::fs::read_to_string(out.join("map.svg")).unwrap();
    for series in ["GNSS fix", "GNSS fix withheld", "estimate, σ ≤ 1 m"] {
        assert!(
            map_svg.contains(&format!(">{series}<")),
            "{series} not on the map"
        );
    }
    assert!(std::fs::read_to_string(out.join("sigma.svg"))
        .unwrap()
        .contains("logarithmic"));
    // Seconds since the start where Unix seconds are meant are refused, with the span and
    // the time they would be; so is a span that ends before the recording begins.
    let map_dir = options.map.clone();
    let recording = options.recording.clone();
    let start_s = truth.start_unix_ns as f64 / 1e9;
    for (from, to, says) in [
        (
            Some(30.0),
            None,
            format!("30 s after the start is {:.1}", start_s + 30.0),
        ),
        (
            None,
            Some(60.0),
            "--to-s 60 lies outside the recording".to_owned(),
        ),
        (
            Some(start_s + 1e5),
            None,
            format!("lies outside the recording, Unix {start_s:.1}-"),
        ),
    ] {
        let asked = TrackOptions {
            start_unix_s: from,
            end_unix_s: to,
            ..TrackOptions::new(recording.clone(), map_dir.clone())
        };
        let e = track(&asked, &mut |_| {}).err().unwrap().to_string();
        assert!(e.contains(&says), "{says}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

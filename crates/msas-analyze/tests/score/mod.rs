//! The tracking tests' oracle: a tracking scored against a ground truth (the simulator's
//! `truth.json`), strictly. It lives outside the crate under test and shares none of its
//! scoring: the tests and `cargo xtask bench track` include this file.
//!
//! The error of a row is along the true track when the row is on it; when the row names
//! another track, the distance over the track graph (a row on the parallel track, 4 m
//! beside the train, is as far off as the graph says); only a row that names no track
//! (just past a switch, before the field tells the branches apart) is scored by the distance
//! in the plane to the true place, which is what such a row claims.

// Each includer (a test, the benchmark) uses a part of it.
#![allow(dead_code)]

use msas_analyze::network::output::error_stats;
use msas_analyze::network::track::Row;
use msas_analyze::network::{Network, Place};
use serde::Serialize;

/// The true place of the train at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthRow {
    /// Unix s.
    pub unix_time_s: f64,
    /// Track index in the network.
    pub track: usize,
    /// Along that track, m.
    pub along_m: f64,
    /// Whether it is in the tunnel.
    pub in_tunnel: bool,
    /// Distance travelled since the start of the truth, m.
    pub travelled_m: f64,
}

/// The error of a row against the truth at its time, m (see the module's doc).
pub fn error_m(network: &Network, row: &Row, truth: &TruthRow) -> f64 {
    let (here, there): (Place, Place) =
        ((row.best_track, row.along_m), (truth.track, truth.along_m));
    if row.best_track == truth.track {
        (row.along_m - truth.along_m).abs()
    } else if row.track_id.is_none() {
        plane_error_m(network, row, truth)
    } else {
        network.route_distance_m(here, there)
    }
}

/// The distance in the plane from a row's place to the true one, m: what a row claims when
/// its track is not scored.
fn plane_error_m(network: &Network, row: &Row, truth: &TruthRow) -> f64 {
    let p = network.tracks[row.best_track].point(row.along_m);
    let q = network.tracks[truth.track].point(truth.along_m);
    (p[0] - q[0]).hypot(p[1] - q[1])
}

/// Whether a row names the true track, or a track that is the same place there: at the end
/// of a crossover (within 0.5 m of a switch) it lies on both tracks.
fn track_right(network: &Network, row: &Row, truth: &TruthRow) -> bool {
    let Some(id) = &row.track_id else {
        return false;
    };
    if network.tracks[truth.track].id == *id {
        return true;
    }
    network.tracks[row.best_track].id == *id
        && network.route_distance_m((row.best_track, row.along_m), (truth.track, truth.along_m))
            < 0.5
}

/// The score of one run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RunScore {
    /// Rows compared inside the tunnel.
    pub tunnel_rows: usize,
    /// Along-track RMSE in the tunnel, m.
    pub tunnel_rmse_m: f64,
    /// Its 95th percentile, m.
    pub tunnel_p95_m: f64,
    /// Its largest, m.
    pub tunnel_max_m: f64,
    /// Share of tunnel rows whose error is within 2 σ.
    pub tunnel_within_2_sigma: f64,
    /// Rows from 50 m after the switch on.
    pub after_switch_rows: usize,
    /// Share of them with the right track.
    pub after_switch_right: f64,
    /// Along-track errors of every tunnel row, m.
    #[serde(skip)]
    pub tunnel_errors: Vec<(f64, f64, f64)>,
}

/// Pairs each row with the truth at the same 0.1 s (both in time order).
pub fn pairs<'a>(
    rows: &'a [Row],
    truth: &'a [TruthRow],
) -> impl Iterator<Item = (&'a Row, &'a TruthRow)> {
    let key = |t: f64| (t * 10.0).round() as i64;
    let mut k = 0;
    rows.iter().filter_map(move |r| {
        while k < truth.len() && key(truth[k].unix_time_s) < key(r.unix_time_s) {
            k += 1;
        }
        truth
            .get(k)
            .filter(|t| key(t.unix_time_s) == key(r.unix_time_s))
            .map(|t| (r, t))
    })
}

/// Scores a run; `switch_travelled_m` is where the truth passes its first switch. The track
/// is scored from 50 m after it on, but for the first 50 m after each switch passed later
/// (in a station throat the next switch lies 20 m on).
pub fn score_run(
    network: &Network,
    rows: &[Row],
    truth: &[TruthRow],
    switch_travelled_m: Option<f64>,
) -> RunScore {
    let mut score = RunScore::default();
    let mut errors = Vec::new();
    let mut within = 0usize;
    let mut right = 0usize;
    let after = after_switch_m(network, truth);
    let index = |t: &TruthRow| {
        truth
            .binary_search_by(|x| x.unix_time_s.total_cmp(&t.unix_time_s))
            .unwrap_or(0)
    };
    for (r, t) in pairs(rows, truth) {
        let e = error_m(network, r, t);
        if t.in_tunnel {
            errors.push(e);
            within += usize::from(e <= 2.0 * r.sigma_m);
            score.tunnel_errors.push((r.unix_time_s, e, r.sigma_m));
        }
        if switch_travelled_m.is_some_and(|s| t.travelled_m >= s + 50.0) && after[index(t)] >= 50.0
        {
            score.after_switch_rows += 1;
            right += usize::from(track_right(network, r, t));
        }
    }
    score.tunnel_rows = errors.len();
    if let Some((rmse, p95, max)) = error_stats(&errors) {
        (score.tunnel_rmse_m, score.tunnel_p95_m, score.tunnel_max_m) = (rmse, p95, max);
        score.tunnel_within_2_sigma = within as f64 / errors.len() as f64;
    }
    score.after_switch_right = right as f64 / score.after_switch_rows.max(1) as f64;
    score
}

/// How far the train travelled from the first row before the estimate held: from then on
/// every row within `tolerance_m` on the right track. None if it never did. In the first
/// [`UNDECIDED_AFTER_SWITCH_M`] after the train passed a switch a locked row at the right
/// place holds whichever track it names: there the straight track and the branch lie side
/// by side, and the field cannot yet tell them apart (the track is scored from there on, as
/// in [`score_run`]).
pub fn convergence_m(
    network: &Network,
    rows: &[Row],
    truth: &[TruthRow],
    tolerance_m: f64,
) -> Option<f64> {
    let after = after_switch_m(network, truth);
    let index = |t: &TruthRow| {
        truth
            .binary_search_by(|x| x.unix_time_s.total_cmp(&t.unix_time_s))
            .unwrap_or(0)
    };
    let paired: Vec<(&Row, &TruthRow)> = pairs(rows, truth).collect();
    let start = paired.first()?.1.travelled_m;
    let mut held_from = None;
    for (r, t) in &paired {
        let undecided = r.status.locked() && after[index(t)] < UNDECIDED_AFTER_SWITCH_M;
        // Where the track is not scored, neither is the way round over the graph to a track
        // named beside the true one: the place is judged in the plane.
        let near = if undecided {
            plane_error_m(network, r, t) <= tolerance_m
        } else {
            error_m(network, r, t) <= tolerance_m
        };
        let good = near && (track_right(network, r, t) || undecided);
        match (good, held_from) {
            (true, None) => held_from = Some(t.travelled_m - start),
            (false, _) => held_from = None,
            _ => {}
        }
    }
    held_from
}

/// How far past a switch the track is not yet scored, m.
pub const UNDECIDED_AFTER_SWITCH_M: f64 = 50.0;

/// Per truth row, the distance travelled since the train last passed a junction (onto
/// another track or past a switch on its own), m; infinite before the first.
pub fn after_switch_m(network: &Network, truth: &[TruthRow]) -> Vec<f64> {
    let mut last = f64::NEG_INFINITY;
    let mut out = Vec::with_capacity(truth.len());
    for (i, t) in truth.iter().enumerate() {
        if let Some(prev) = i.checked_sub(1).map(|k| &truth[k]) {
            let passed = prev.track != t.track
                || !network
                    .junctions_between(t.track, prev.along_m, t.along_m)
                    .is_empty();
            if passed {
                last = t.travelled_m;
            }
        }
        out.push(t.travelled_m - last);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use msas_analyze::network::track::Status;
    use msas_analyze::network::TrackLine;

    /// A, B 4 m to its right (south), X from A at 100 m to B at 140 m.
    fn two_tracks() -> Network {
        let a = TrackLine::new("A".into(), vec![[0.0, 0.0], [300.0, 0.0]]);
        let b = TrackLine::new("B".into(), vec![[0.0, -4.0], [300.0, -4.0]]);
        let x = TrackLine::new("X".into(), vec![[100.0, 0.0], [120.0, -2.0], [140.0, -4.0]]);
        Network::from_tracks([48.0, 11.0], vec![a, b, x])
    }

    /// The train drives A from 0 to 99 m, takes the crossover X (100 m on A) and runs on B
    /// to 290 m; one truth row per metre, one tracked row per truth row.
    fn through_the_crossover() -> (Network, Vec<TruthRow>) {
        let network = two_tracks();
        let x = network.tracks[2].length_m();
        let truth = (0..=250)
            .map(|i| {
                let d = f64::from(i);
                let (track, along_m) = if d < 100.0 {
                    (0, d)
                } else if d < 100.0 + x {
                    (2, d - 100.0)
                } else {
                    (1, 140.0 + d - 100.0 - x)
                };
                TruthRow {
                    unix_time_s: d,
                    track,
                    along_m,
                    in_tunnel: true,
                    travelled_m: d,
                }
            })
            .collect();
        (network, truth)
    }

    /// The tracked row at the truth's time: on `track` at the truth's place (beside it in
    /// the plane when that is another track), naming the track or not.
    fn row(network: &Network, t: &TruthRow, track: usize, named: bool) -> Row {
        let here = network.tracks[t.track].point(t.along_m);
        Row {
            unix_time_s: t.unix_time_s,
            track_id: named.then(|| network.tracks[track].id.clone()),
            along_m: network.tracks[track].project(here).along_m,
            lat: 0.0,
            lon: 0.0,
            speed_mps: 1.0,
            sigma_m: 0.5,
            gnss_used: false,
            status: Status::Tracking,
            probability: vec![0.0; 3],
            best_track: track,
        }
    }

    #[test]
    fn a_row_that_names_no_track_just_past_a_switch_still_holds() {
        let (network, truth) = through_the_crossover();
        // Right everywhere, but for 10 m past the switch: on A beside X, no track named.
        let rows: Vec<Row> = (truth.iter())
            .map(|t| {
                let undecided = t.track == 2 && t.along_m < 10.0;
                row(&network, t, if undecided { 0 } else { t.track }, !undecided)
            })
            .collect();
        assert_eq!(convergence_m(&network, &rows, &truth, 5.0), Some(0.0));
    }

    #[test]
    fn a_wrong_track_after_the_undecided_stretch_is_not_held() {
        let (network, truth) = through_the_crossover();
        // Named A beside X: held (the crossover is shorter than the undecided stretch).
        let beside: Vec<Row> = (truth.iter())
            .map(|t| row(&network, t, if t.track == 2 { 0 } else { t.track }, true))
            .collect();
        assert_eq!(convergence_m(&network, &beside, &truth, 5.0), Some(0.0));
        // Named A, 4 m beside B, 60-70 m past the crossover's end: held only after it.
        let wrong: Vec<Row> = (truth.iter())
            .map(|t| {
                let on_a = (200.0..=210.0).contains(&t.travelled_m);
                row(&network, t, if on_a { 0 } else { t.track }, true)
            })
            .collect();
        assert_eq!(convergence_m(&network, &wrong, &truth, 5.0), Some(211.0));
        // A row that is not locked is never held, switch or not.
        let mut unsure = beside.clone();
        for r in &mut unsure {
            r.status = Status::Lost;
            r.track_id = None;
        }
        assert_eq!(convergence_m(&network, &unsure, &truth, 5.0), None);
    }

    #[test]
    fn a_row_on_the_parallel_track_is_as_far_off_as_the_graph_says() {
        let (network, truth) = through_the_crossover();
        let t = &truth[250]; // on B at 250 - 100 - |X| + 140 m
        let beside = row(&network, t, 0, true); // named A, 4 m beside it
        let over_graph = network.route_distance_m((0, beside.along_m), (t.track, t.along_m));
        assert!(over_graph > 200.0, "{over_graph}");
        assert_eq!(error_m(&network, &beside, t), over_graph);
        // The same row naming no track claims only a place: 4 m off.
        let unnamed = row(&network, t, 0, false);
        assert!((error_m(&network, &unnamed, t) - 4.0).abs() < 1e-6);
        let on_b = row(&network, t, 1, true);
        assert!(error_m(&network, &on_b, t) < 1e-9);
    }
}

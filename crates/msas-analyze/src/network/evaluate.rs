//! Scores a tracking against a ground truth (the simulator's `truth.json`, or any other
//! source of the train's true track and place): the along-track error inside a tunnel, the
//! track after a switch, whether `sigma_m` is honest, how far a cold start travels before
//! it holds.

use serde::Serialize;

use super::track::Row;
use super::{Network, Place};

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

/// How far apart two places are, m: the shorter of the distance over the track graph (the
/// end of a crossover and the same point of the track it joins are 0 m apart) and the
/// distance in the plane (just past a switch, a place on the branch and one on the straight
/// track lie side by side, however far apart over the graph). Whether the track is right is
/// scored apart.
pub fn place_error(network: &Network, a: Place, b: Place) -> f64 {
    let graph = network.route_distance_m(a, b);
    let (p, q) = (
        network.tracks[a.0].point(a.1),
        network.tracks[b.0].point(b.1),
    );
    graph.min(super::dist(p, q))
}

/// Whether a row names the true track (or a track that is the same place there: the end of
/// a crossover lies on both tracks).
fn track_right(network: &Network, row: &Row, truth: &TruthRow) -> bool {
    let Some(id) = &row.track_id else {
        return false;
    };
    if network.tracks[truth.track].id == *id {
        return true;
    }
    row.best_track != truth.track
        && place_error(
            network,
            (row.best_track, row.along_m),
            (truth.track, truth.along_m),
        ) < 1.0
        && network.tracks[row.best_track].id == *id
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

/// RMSE, 95th percentile and largest of errors, m (None without any).
pub fn error_stats(errors: &[f64]) -> Option<(f64, f64, f64)> {
    if errors.is_empty() {
        return None;
    }
    let n = errors.len();
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    let max = errors.iter().copied().fold(0.0, f64::max);
    let mut sorted = errors.to_vec();
    sorted.sort_by(f64::total_cmp);
    let p95 = sorted[((n as f64 * 0.95).ceil() as usize).clamp(1, n) - 1];
    Some((rmse, p95, max))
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

/// Scores a run; `switch_travelled_m` is where the truth passes the switch.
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
    for (r, t) in pairs(rows, truth) {
        let e = place_error(network, (r.best_track, r.along_m), (t.track, t.along_m));
        if t.in_tunnel {
            errors.push(e);
            within += usize::from(e <= 2.0 * r.sigma_m);
            score.tunnel_errors.push((r.unix_time_s, e, r.sigma_m));
        }
        if switch_travelled_m.is_some_and(|s| t.travelled_m >= s + 50.0) {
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
/// every row within `tolerance_m` on the right track. None if it never did.
pub fn convergence_m(
    network: &Network,
    rows: &[Row],
    truth: &[TruthRow],
    tolerance_m: f64,
) -> Option<f64> {
    let paired: Vec<(&Row, &TruthRow)> = pairs(rows, truth).collect();
    let start = paired.first()?.1.travelled_m;
    let mut held_from = None;
    for (r, t) in &paired {
        let good = track_right(network, r, t)
            && place_error(network, (r.best_track, r.along_m), (t.track, t.along_m)) <= tolerance_m;
        match (good, held_from) {
            (true, None) => held_from = Some(t.travelled_m - start),
            (false, _) => held_from = None,
            _ => {}
        }
    }
    held_from
}

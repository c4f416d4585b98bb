//! Neighbouring-train disturbances in a moving recording, for `localize --exclude-disturbed`.
//!
//! On a platform the background is still, so the station analysis ([`crate::cmd_neighbor`])
//! can watch the 1–5 Hz band for anything at all. In motion that band is full of the route's
//! own signature. What a neighbouring train adds is what the route's map cannot explain: the
//! residual of a run's signature against the route's map at the same distance along the route
//! (the distance the run's own odometry gives, as it does for building the signatures). The
//! map is the median of the other runs' signatures, so that a train that disturbed one of
//! them, the reference run included, does not stand out in every other run.
//! On that residual the station analysis's criteria apply: a stretch where some sensor's
//! residual rises well above its own floor, the sensors move together (correlated residuals),
//! and the disturbance fades across the array from one end (the side of the other track,
//! thesis §5.2: to 15–25 % at the far end). The sensors on the near side are then left out of
//! the estimates whose signature window touches the stretch.

use serde::Serialize;

use crate::stats::{correlation, median, moving_rms};

/// Length of the residual's RMS window, m.
const WINDOW_M: f64 = 5.0;
/// A stretch begins where some sensor's residual RMS exceeds its floor this many times (the
/// station analysis's threshold too).
const ENTER_RATIO: f64 = 8.0;
/// …and lasts while the nearest sensor's stays above this.
const LEAVE_RATIO: f64 = 2.0;
/// Stretches closer than this merge, m.
const MERGE_M: f64 = 10.0;
/// Shorter stretches are ignored, m.
const MIN_M: f64 = 5.0;
/// The far end's excess over its floor must be at most this share of the near end's.
const FAR_SHARE: f64 = 0.6;
/// Median |correlation| of the residuals with the nearest sensor's, at least.
const MIN_COHERENCE: f64 = 0.5;
/// Sensors whose peak ratio reaches this share of the nearest one's are left out.
const DROP_SHARE: f64 = 0.7;

/// A stretch of one run that something off to one side disturbed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stretch {
    /// First bin of the run's signature grid.
    pub from_bin: usize,
    /// Last bin (inclusive).
    pub to_bin: usize,
    /// Index (into the sensors given) of the most disturbed sensor, at one end of the array.
    pub nearest: usize,
    /// Indices of the sensors to leave out in the stretch.
    pub dropped: Vec<usize>,
    /// The nearest sensor's largest residual RMS over its floor.
    pub peak_ratio: f64,
    /// Median |correlation| of the sensors' residuals with the nearest one's.
    pub coherence: f64,
}

/// The route's map for sensor `sensor` as run `run` should have seen it: per bin, the median
/// of the other runs' signatures (`per_run[run][sensor]`), as long as `run`'s.
pub fn median_map(per_run: &[Vec<Vec<f64>>], sensor: usize, run: usize) -> Vec<f64> {
    let n = per_run[run][sensor].len();
    let mut column = Vec::with_capacity(per_run.len());
    (0..n)
        .map(|i| {
            column.clear();
            column.extend(
                per_run
                    .iter()
                    .enumerate()
                    .filter(|(r, _)| *r != run)
                    .filter_map(|(_, sensors)| sensors[sensor].get(i).copied()),
            );
            if column.is_empty() {
                per_run[run][sensor][i]
            } else {
                median(column.clone())
            }
        })
        .collect()
}

/// Finds the disturbed stretches of a run. `query[k]` and `reference[k]` are sensor k's
/// signatures on a grid of `step_m`, in the order of the sensors across the array (element 1
/// first). Needs three sensors or more to see how a disturbance fades across the array;
/// with fewer, nothing is found.
pub fn detect(query: &[&[f64]], reference: &[&[f64]], step_m: f64) -> Vec<Stretch> {
    let sensors = query.len().min(reference.len());
    let n = (0..sensors)
        .map(|k| query[k].len().min(reference[k].len()))
        .min()
        .unwrap_or(0);
    let half = ((WINDOW_M / 2.0) / step_m).round().max(1.0) as usize;
    if sensors < 3 || n < 4 * half {
        return Vec::new();
    }
    let residual: Vec<Vec<f64>> = (0..sensors)
        .map(|k| (0..n).map(|i| query[k][i] - reference[k][i]).collect())
        .collect();
    let ratio: Vec<Vec<f64>> = residual
        .iter()
        .map(|d| {
            let rms = moving_rms(d, half, 1);
            let floor = median(rms.clone()).max(1e-12);
            rms.into_iter().map(|v| v / floor).collect()
        })
        .collect();
    let most = |i: usize| (0..sensors).map(|k| ratio[k][i]).fold(0.0, f64::max);
    // Candidate stretches: above ENTER somewhere, extended while above LEAVE.
    let (merge, min_len) = (
        (MERGE_M / step_m).round() as usize,
        (MIN_M / step_m).round() as usize,
    );
    let mut windows: Vec<(usize, usize)> = Vec::new();
    let mut i = 0;
    while i < n {
        if most(i) <= ENTER_RATIO {
            i += 1;
            continue;
        }
        let (mut a, mut b) = (i, i);
        while a > 0 && most(a - 1) > LEAVE_RATIO {
            a -= 1;
        }
        while b + 1 < n && most(b + 1) > LEAVE_RATIO {
            b += 1;
        }
        match windows.last_mut() {
            Some(last) if a <= last.1 + merge => last.1 = b,
            _ => windows.push((a, b)),
        }
        i = b + 1;
    }
    let excess = |r: f64| (r * r - 1.0).max(0.0).sqrt();
    let edge = (sensors / 4).max(1);
    windows
        .into_iter()
        .filter(|(a, b)| b - a + 1 >= min_len)
        .filter_map(|(a, b)| {
            let peaks: Vec<f64> = (0..sensors)
                .map(|k| ratio[k][a..=b].iter().copied().fold(0.0, f64::max))
                .collect();
            let nearest = (0..sensors).fold(0, |m, k| if peaks[k] > peaks[m] { k } else { m });
            // Off to one side: the most disturbed sensor is near an end, and the far end
            // sees much less.
            let far = if nearest < edge {
                sensors - 1
            } else if nearest >= sensors - edge {
                0
            } else {
                return None;
            };
            if excess(peaks[far]) > FAR_SHARE * excess(peaks[nearest]) {
                return None;
            }
            let coherence = median(
                (0..sensors)
                    .filter(|&k| k != nearest)
                    .map(|k| correlation(&residual[k][a..=b], &residual[nearest][a..=b]).abs())
                    .collect(),
            );
            if coherence < MIN_COHERENCE {
                return None;
            }
            let threshold = (DROP_SHARE * peaks[nearest]).max(ENTER_RATIO);
            Some(Stretch {
                from_bin: a,
                to_bin: b,
                nearest,
                dropped: (0..sensors).filter(|&k| peaks[k] >= threshold).collect(),
                peak_ratio: peaks[nearest],
                coherence,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A route signature for sensor k: waves of a few metres whose mix changes across the
    /// array, like the field of objects buried at different lateral offsets.
    fn route(k: usize, n: usize, run: u64) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let s = i as f64 * 0.5;
                let lateral = k as f64 * 0.2;
                (s / 7.0 + lateral).sin()
                    + 0.6 * (s / 3.1 - 2.0 * lateral).cos()
                    + 0.05 * ((i as u64 * 7919 + run * 104_729 + k as u64 * 31) % 101) as f64
                        / 101.0
            })
            .collect()
    }

    #[test]
    fn a_disturbance_fading_from_one_side_is_found_and_its_near_sensors_dropped() {
        let (n, sensors) = (720, 11);
        let reference: Vec<Vec<f64>> = (0..sensors).map(|k| route(k, n, 1)).collect();
        let mut query: Vec<Vec<f64>> = (0..sensors).map(|k| route(k, n, 2)).collect();
        // Bins 300–380 (150–190 m): a pattern common to the array, 1 at element 11 falling
        // to 0.2 at element 1 (distance cubed from a track 4 m to the right).
        for (k, q) in query.iter_mut().enumerate() {
            let d = 4.0 - (-1.0 + 0.2 * k as f64);
            let gain = (3.0f64 / d).powi(3);
            for (i, v) in q.iter_mut().enumerate().take(380).skip(300) {
                *v += 1.5 * gain * (i as f64 * 0.5 / 2.0).sin();
            }
        }
        let q: Vec<&[f64]> = query.iter().map(Vec::as_slice).collect();
        let r: Vec<&[f64]> = reference.iter().map(Vec::as_slice).collect();
        let found = detect(&q, &r, 0.5);
        assert_eq!(found.len(), 1, "{found:?}");
        let s = &found[0];
        assert!(s.from_bin >= 290 && s.from_bin <= 310, "{s:?}");
        assert!(s.to_bin >= 370 && s.to_bin <= 390, "{s:?}");
        assert_eq!(s.nearest, 10);
        assert!(s.dropped.contains(&10) && s.dropped.contains(&9));
        assert!(!s.dropped.contains(&0), "the far side stays: {s:?}");
    }

    #[test]
    fn an_undisturbed_run_and_a_disturbance_in_the_middle_of_the_array_find_nothing() {
        let (n, sensors) = (720, 11);
        let reference: Vec<Vec<f64>> = (0..sensors).map(|k| route(k, n, 1)).collect();
        let mut query: Vec<Vec<f64>> = (0..sensors).map(|k| route(k, n, 2)).collect();
        let q: Vec<&[f64]> = query.iter().map(Vec::as_slice).collect();
        let r: Vec<&[f64]> = reference.iter().map(Vec::as_slice).collect();
        assert!(detect(&q, &r, 0.5).is_empty());
        // Something under the middle of the array (an object not in the map): not a train on
        // the other track.
        for (k, q) in query.iter_mut().enumerate() {
            let gain = (-((k as f64 - 5.0) / 2.0).powi(2)).exp();
            for (i, v) in q.iter_mut().enumerate().take(380).skip(300) {
                *v += 1.5 * gain * (i as f64 * 0.5 / 2.0).sin();
            }
        }
        let q: Vec<&[f64]> = query.iter().map(Vec::as_slice).collect();
        assert!(detect(&q, &r, 0.5).is_empty());
    }

    #[test]
    fn fewer_than_three_sensors_cannot_tell_a_side() {
        let a = route(0, 400, 1);
        let b: Vec<f64> = a.iter().map(|v| v + 5.0).collect();
        assert!(detect(&[&a, &a], &[&b, &b], 0.5).is_empty());
    }
}

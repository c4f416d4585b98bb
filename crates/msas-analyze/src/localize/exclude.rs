//! Neighbouring-train disturbances in a moving recording, for `localize --exclude-disturbed`.
//!
//! On a platform the background is still, so the station analysis ([`crate::neighbor`])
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

use std::collections::BTreeMap;

use serde::Serialize;

use super::accuracy::accuracy_rows;
use super::estimate::BinRanges;
use super::runs::Run;
use super::signatures::Signatures;
use super::{DisturbedRow, DisturbedStretch, Estimate};
use crate::core::kinds::{Family, SensorId};
use crate::core::stats::{median, moving_rms};
use crate::core::transit::{self, THRESHOLDS};

/// Length of the residual's RMS window, m.
const WINDOW_M: f64 = 5.0;
/// Stretches closer than this merge, m.
const MERGE_M: f64 = 10.0;
/// Shorter stretches are ignored, m.
const MIN_M: f64 = 5.0;
/// The far end's excess over its floor must be at most this share of the near end's.
const FAR_SHARE: f64 = 0.6;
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
            median(&column).unwrap_or(per_run[run][sensor][i])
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
            let floor = median(&rms).unwrap_or(0.0).max(1e-12);
            rms.into_iter().map(|v| v / floor).collect()
        })
        .collect();
    let (merge, min_len) = (
        (MERGE_M / step_m).round() as usize,
        (MIN_M / step_m).round() as usize,
    );
    let windows = transit::stretches(&transit::largest(&ratio), &THRESHOLDS, merge, 0, 0);
    let excess = |r: f64| (r * r - 1.0).max(0.0).sqrt();
    let edge = (sensors / 4).max(1);
    let signals: Vec<&[f64]> = residual.iter().map(Vec::as_slice).collect();
    windows
        .into_iter()
        .filter(|(a, b)| b - a + 1 >= min_len)
        .filter_map(|(a, b)| {
            let peaks = transit::peaks(&ratio, a, b);
            let nearest = transit::nearest(&peaks);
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
            let coherence = transit::coherence(&signals, nearest, a, b + 1);
            if coherence < THRESHOLDS.min_coherence {
                return None;
            }
            let threshold = (DROP_SHARE * peaks[nearest]).max(THRESHOLDS.enter);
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

/// What [`find`] found: per run index, per sensor index, the bin ranges to leave the sensor
/// out of; and the stretches.
pub type Found = (BTreeMap<usize, Vec<BinRanges>>, Vec<DisturbedStretch>);

/// Looks for neighbouring-train disturbances in every run but the reference, family by
/// family, among the sensors usable in that run. Warnings go to `warnings`.
pub fn find(
    sig: &Signatures,
    sensors: &[SensorId],
    runs: &[Run],
    reference: usize,
    warnings: &mut Vec<String>,
) -> Found {
    let mut exclusions: BTreeMap<usize, Vec<BinRanges>> = BTreeMap::new();
    let mut stretches = Vec::new();
    for family in Family::ALL {
        for r in (0..runs.len()).filter(|&r| r != reference) {
            let members: Vec<usize> = (0..sensors.len())
                .filter(|&i| sensors[i].family == family && sig.usable(r, i))
                .collect();
            if members.is_empty() {
                continue;
            }
            if members.len() < 3 {
                warnings.push(format!(
                    "--exclude-disturbed needs three {family} sensors or more to tell a side \
                     (run {}): nothing left out",
                    runs[r].number
                ));
                continue;
            }
            let query: Vec<&[f64]> = members
                .iter()
                .map(|&i| sig.per_run[r][i].as_slice())
                .collect();
            let map: Vec<Vec<f64>> = members
                .iter()
                .map(|&i| median_map(&sig.per_run, i, r))
                .collect();
            let map: Vec<&[f64]> = map.iter().map(Vec::as_slice).collect();
            let found = detect(&query, &map, sig.step_m);
            if found.is_empty() {
                continue;
            }
            let per_sensor = exclusions
                .entry(r)
                .or_insert_with(|| vec![Vec::new(); sensors.len()]);
            for s in &found {
                for &k in &s.dropped {
                    per_sensor[members[k]].push((s.from_bin, s.to_bin));
                }
                stretches.push(DisturbedStretch {
                    family,
                    run: runs[r].number,
                    from_m: s.from_bin as f64 * sig.step_m,
                    to_m: s.to_bin as f64 * sig.step_m,
                    nearest_element: sensors[members[s.nearest]].element,
                    side: transit::side(s.nearest, members.len()),
                    dropped: s
                        .dropped
                        .iter()
                        .map(|&k| sensors[members[k]].key())
                        .collect(),
                    peak_ratio: s.peak_ratio,
                    coherence: s.coherence,
                });
            }
        }
    }
    (exclusions, stretches)
}

/// Accuracy, with and without the exclusion, of the estimates whose signature window touches a
/// disturbed stretch of their run.
pub fn disturbed_rows(
    excluded: &[Estimate],
    all_sensors: &[Estimate],
    stretches: &[DisturbedStretch],
    lengths: &[f64],
    thresholds: &[f64],
) -> Vec<DisturbedRow> {
    let touches = |e: &Estimate| {
        stretches.iter().any(|s| {
            s.family == e.family
                && s.run == e.run
                && s.from_m <= e.true_m
                && s.to_m >= e.true_m - e.length_m
        })
    };
    let pick = |set: &[Estimate]| -> Vec<Estimate> {
        set.iter()
            .filter(|e| e.method.is_fused() && touches(e))
            .cloned()
            .collect()
    };
    let with = accuracy_rows(&pick(excluded), lengths, thresholds);
    let without = accuracy_rows(&pick(all_sensors), lengths, thresholds);
    with.iter()
        .filter_map(|a| {
            let b = without.iter().find(|b| {
                (b.family, b.method, b.length_m, b.threshold_m)
                    == (a.family, a.method, a.length_m, a.threshold_m)
            })?;
            Some(DisturbedRow {
                family: a.family,
                method: a.method,
                length_m: a.length_m,
                threshold_m: a.threshold_m,
                accuracy_excluded: a.accuracy,
                accuracy_all_sensors: b.accuracy,
                estimates: a.estimates,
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

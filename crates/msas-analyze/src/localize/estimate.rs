//! The estimates of every run: each sensor's L1 and correlation scores at each position and
//! signature length, and the fusion of a family's sensors by every method (thesis §4.2).
//!
//! One worker thread per family (or per half of the runs when the recording has one family);
//! a worker that fails or panics is an error naming the family, never a missing table. A
//! sensor without a usable signature in a run (see [`Signatures::usable`]) is left out of that
//! run's estimates; one without one in the reference run is left out of every run's.
//! Memory is bounded by the window being matched: the L1 scores come from [`L1Rows`], which
//! keeps the whole table only when it is small, else the longest window's rows.

use std::collections::BTreeMap;

use rustfft::FftPlanner;

use super::matching::{argmax, argmin, confidence, mode, Correlator, L1Rows};
use super::runs::Run;
use super::signatures::Signatures;
use super::{Estimate, MATCH_STEP_M};
use crate::core::kinds::{Family, Method, SensorId};
use crate::core::stats::median;
use crate::error::{Error, Result};

/// Estimates within this distance agree (mode fusion), m.
const MODE_TOLERANCE_M: f64 = 1.0;

/// Bin ranges (inclusive) of a run's signature grid.
pub type BinRanges = Vec<(usize, usize)>;

/// What the matching of all runs works on.
#[derive(Debug, Clone, Copy)]
pub struct Matching<'a> {
    /// The signatures.
    pub sig: &'a Signatures,
    /// The sensors, in the signatures' order.
    pub sensors: &'a [SensorId],
    /// The runs.
    pub runs: &'a [Run],
    /// Index of the reference run.
    pub reference: usize,
    /// Signature lengths, m.
    pub lengths_m: &'a [f64],
    /// Estimates per run and length.
    pub positions: usize,
    /// Per run index, per sensor index: the bin ranges it is left out of.
    pub exclusions: &'a BTreeMap<usize, Vec<BinRanges>>,
    /// Also return the estimates with every sensor (for `--exclude-disturbed`).
    pub keep_all_sensors: bool,
}

/// Estimates of every run but the reference, with the exclusions applied, and (when asked)
/// the same with every sensor. `progress(done, parts)` after each worker.
pub fn estimate_all(
    m: &Matching<'_>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<(Vec<Estimate>, Vec<Estimate>)> {
    let families: Vec<Family> = Family::ALL
        .into_iter()
        .filter(|f| m.sensors.iter().any(|s| s.family == *f))
        .collect();
    let others: Vec<usize> = (0..m.runs.len()).filter(|&r| r != m.reference).collect();
    // Two cores: one worker per family, or two halves of the runs for a single family.
    let halves: Vec<&[usize]> = if families.len() == 1 {
        others.chunks(others.len().div_ceil(2).max(1)).collect()
    } else {
        vec![&others[..]]
    };
    let parts: Vec<(Family, &[usize])> = families
        .iter()
        .flat_map(|&f| halves.iter().map(move |h| (f, *h)))
        .collect();
    progress(0, parts.len() as u64);
    let results: Vec<Result<(Vec<Estimate>, Vec<Estimate>)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = parts
            .iter()
            .map(|&(family, part)| (family, scope.spawn(move || worker(m, family, part))))
            .collect();
        handles
            .into_iter()
            .map(|(family, h)| {
                h.join().unwrap_or_else(|panic| {
                    let why = panic
                        .downcast_ref::<&str>()
                        .map(|s| (*s).to_owned())
                        .or_else(|| panic.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "unknown cause".to_owned());
                    Err(Error::Data(format!(
                        "matching the {family} sensors failed: {why}"
                    )))
                })
            })
            .collect()
    });
    let (mut estimates, mut all_sensors) = (Vec::new(), Vec::new());
    for (done, result) in results.into_iter().enumerate() {
        let (mut part, mut plain) = result?;
        estimates.append(&mut part);
        all_sensors.append(&mut plain);
        progress(done as u64 + 1, parts.len() as u64);
    }
    let order = |a: &Estimate, b: &Estimate| {
        (a.family, a.run, a.length_m.to_bits(), a.true_m.to_bits()).cmp(&(
            b.family,
            b.run,
            b.length_m.to_bits(),
            b.true_m.to_bits(),
        ))
    };
    estimates.sort_by(order);
    all_sensors.sort_by(order);
    Ok((estimates, all_sensors))
}

/// One worker: the runs `part` of one family.
fn worker(
    m: &Matching<'_>,
    family: Family,
    part: &[usize],
) -> Result<(Vec<Estimate>, Vec<Estimate>)> {
    let (sig, reference) = (m.sig, m.reference);
    let members: Vec<usize> = (0..m.sensors.len())
        .filter(|&i| m.sensors[i].family == family && sig.usable(reference, i))
        .collect();
    let (mut out, mut all_sensors) = (Vec::new(), Vec::new());
    if members.is_empty() {
        return Ok((out, all_sensors));
    }
    let mut planner = FftPlanner::new();
    let mut correlators: Vec<Correlator> = members
        .iter()
        .map(|&i| Correlator::new(&sig.per_run[reference][i], &mut planner))
        .collect();
    for &r in part {
        let here: Vec<usize> = (0..members.len())
            .filter(|&k| sig.usable(r, members[k]))
            .collect();
        if here.is_empty() {
            continue;
        }
        let excluded = m.exclusions.get(&r);
        let longest = m
            .lengths_m
            .iter()
            .map(|l| (l / MATCH_STEP_M).round() as usize)
            .max()
            .unwrap_or(1);
        // One set of L1 rows per sensor for all lengths: the whole table when small, the
        // window's rows otherwise.
        let mut rows: Vec<L1Rows<'_>> = here
            .iter()
            .map(|&k| {
                let i = members[k];
                L1Rows::new(&sig.per_run[r][i], &sig.per_run[reference][i], longest)
            })
            .collect();
        for &length_m in m.lengths_m {
            let mut job = Job {
                family,
                members: &members,
                here: &here,
                sensors: m.sensors,
                sig,
                r,
                run: &m.runs[r],
                length_m,
                positions: m.positions,
                excluded: None,
            };
            let from = out.len();
            estimate_run(&job, &mut correlators, &mut rows, &mut out);
            if let Some(excluded) = excluded {
                all_sensors.extend(out.drain(from..));
                job.excluded = Some(excluded);
                estimate_run(&job, &mut correlators, &mut rows, &mut out);
            } else if m.keep_all_sensors {
                all_sensors.extend_from_slice(&out[from..]);
            }
        }
    }
    Ok((out, all_sensors))
}

/// What one call of [`estimate_run`] works on.
struct Job<'a> {
    family: Family,
    /// The family's sensors usable in the reference run (indices into `sensors`).
    members: &'a [usize],
    /// Those usable in this run too (indices into `members`).
    here: &'a [usize],
    sensors: &'a [SensorId],
    sig: &'a Signatures,
    r: usize,
    run: &'a Run,
    length_m: f64,
    positions: usize,
    /// Per sensor index: bin ranges of the run in which it is left out.
    excluded: Option<&'a Vec<BinRanges>>,
}

/// The scores of one position, summed or collected over the family's sensors.
#[derive(Default)]
struct Fusion {
    l1_sum: Vec<f64>,
    xc_sum: Vec<f64>,
    zn_sum: Vec<f64>,
    l1_each: Vec<f64>,
    xc_each: Vec<f64>,
    zn_each: Vec<f64>,
    xc_best: Option<(f64, usize)>,
}

fn add(sum: &mut Vec<f64>, v: &[f64]) {
    if sum.is_empty() {
        sum.extend_from_slice(v);
    } else {
        for (s, x) in sum.iter_mut().zip(v) {
            *s += x;
        }
    }
}

fn estimate_run(
    job: &Job<'_>,
    correlators: &mut [Correlator],
    rows: &mut [L1Rows<'_>],
    out: &mut Vec<Estimate>,
) {
    let Job {
        family,
        members,
        here,
        sensors,
        sig,
        r,
        run,
        length_m,
        positions,
        excluded,
    } = *job;
    let len = (length_m / MATCH_STEP_M).round() as usize;
    let n_run = here
        .iter()
        .map(|&k| sig.per_run[r][members[k]].len())
        .min()
        .unwrap_or(0);
    if len == 0 || n_run < len {
        return;
    }
    let (first, last) = (len - 1, n_run - 1);
    let count = positions.max(1);
    let ends: Vec<usize> = (0..count)
        .map(|p| {
            if count == 1 {
                last
            } else {
                first + ((last - first) as f64 * p as f64 / (count - 1) as f64).round() as usize
            }
        })
        .collect();
    let exclusion = (2.5 / MATCH_STEP_M) as usize;
    // Which of the sensors here take part in each position's estimate: all but those left
    // out of a stretch the signature window touches (all, should that leave none).
    let active: Vec<Vec<bool>> = ends
        .iter()
        .map(|&end| {
            let lo = end + 1 - len;
            let keep: Vec<bool> = here
                .iter()
                .map(|&k| {
                    excluded
                        .and_then(|e| e.get(members[k]))
                        .is_none_or(|ranges| !ranges.iter().any(|&(a, b)| a <= end && b >= lo))
                })
                .collect();
            if keep.iter().any(|&k| k) {
                keep
            } else {
                vec![true; here.len()]
            }
        })
        .collect();
    let mut push = |method: Method, sensor: String, end: usize, estimate: usize, conf: f64| {
        let true_m = end as f64 * MATCH_STEP_M;
        let estimate_m = estimate as f64 * MATCH_STEP_M;
        out.push(Estimate {
            family,
            method,
            sensor,
            length_m,
            run: run.number,
            true_m,
            estimate_m,
            error_m: estimate_m - true_m,
            confidence: conf,
        });
    };
    let mut l1 = Vec::new();
    let mut xc = [Vec::new(), Vec::new()];
    let mut zn = [Vec::new(), Vec::new()];
    let grid = |m: f64| (m / MATCH_STEP_M).round() as usize;
    let agreement = |each: &[f64], m: f64| {
        each.iter()
            .filter(|e| (*e - m).abs() <= MODE_TOLERANCE_M)
            .count() as f64
            / each.len().max(1) as f64
    };
    let by_median = |each: &[f64]| median(each).map(|m| (grid(m), agreement(each, m)));
    let by_mode = |each: &[f64]| mode(each, MODE_TOLERANCE_M).map(|(m, share)| (grid(m), share));
    let best = |scores: &[f64], lower_is_better: bool| {
        let j = if lower_is_better {
            argmin(scores)
        } else {
            argmax(scores)
        };
        j.map(|j| (j, confidence(scores, j, exclusion, lower_is_better)))
    };
    // Positions in order, two at a time (the correlations go in pairs), so that the L1 rows
    // only move forward.
    let order: Vec<usize> = (0..count).collect();
    for pair in order.chunks(2) {
        let mut fused: [Fusion; 2] = Default::default();
        for (h, &k) in here.iter().enumerate() {
            let i = members[k];
            for (slot, &p) in pair.iter().enumerate() {
                if !active[p][h] {
                    continue;
                }
                rows[h].scores(ends[p], len, &mut l1);
                add(&mut fused[slot].l1_sum, &l1);
                if let Some(j) = argmin(&l1) {
                    fused[slot].l1_each.push(j as f64 * MATCH_STEP_M);
                    push(
                        Method::L1Single,
                        sensors[i].key(),
                        ends[p],
                        j,
                        confidence(&l1, j, exclusion, true),
                    );
                }
            }
            let signal = &sig.per_run[r][i];
            let q1 = &signal[ends[pair[0]] + 1 - len..=ends[pair[0]]];
            let q2: &[f64] = match pair.get(1) {
                Some(&p2) => &signal[ends[p2] + 1 - len..=ends[p2]],
                None => &[],
            };
            let ([x1, x2], [z1, z2]) = (&mut xc, &mut zn);
            correlators[k].scores_pair(q1, q2, x1, z1, x2, z2);
            for (slot, &p) in pair.iter().enumerate() {
                if !active[p][h] {
                    continue;
                }
                let (x, z, f) = (&xc[slot], &zn[slot], &mut fused[slot]);
                add(&mut f.xc_sum, x);
                add(&mut f.zn_sum, z);
                if let Some(j) = argmax(x) {
                    f.xc_each.push(j as f64 * MATCH_STEP_M);
                    if f.xc_best.is_none_or(|(v, _)| x[j] > v) {
                        f.xc_best = Some((x[j], j));
                    }
                }
                if let Some(j) = argmax(z) {
                    f.zn_each.push(j as f64 * MATCH_STEP_M);
                }
            }
        }
        for (slot, &p) in pair.iter().enumerate() {
            let f = &fused[slot];
            let strongest = f
                .xc_best
                .map(|(_, j)| (j, agreement(&f.xc_each, j as f64 * MATCH_STEP_M)));
            for (method, estimate) in [
                (Method::L1Median, by_median(&f.l1_each)),
                (Method::L1Mode, by_mode(&f.l1_each)),
                (Method::L1Joint, best(&f.l1_sum, true)),
                (Method::XcorrSum, best(&f.xc_sum, false)),
                (Method::XcorrMax, strongest),
                (Method::XcorrMedian, by_median(&f.xc_each)),
                (Method::XcorrMode, by_mode(&f.xc_each)),
                (Method::ZnccSum, best(&f.zn_sum, false)),
                (Method::ZnccMode, by_mode(&f.zn_each)),
            ] {
                if let Some((estimate, conf)) = estimate {
                    push(method, String::new(), ends[p], estimate, conf);
                }
            }
        }
    }
}

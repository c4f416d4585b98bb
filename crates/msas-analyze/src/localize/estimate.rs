//! The estimates of every run: each sensor's L1 and correlation scores at each position and
//! signature length, and the fusion of a family's sensors by every method (thesis §4.2).
//!
//! One worker thread per family (or per half of the runs when the recording has one family);
//! a worker that fails or panics is an error naming the family, never a missing table. A
//! sensor without a usable signature in a run (see [`Signatures::usable`]) is left out of that
//! run's estimates; one without one in the reference run is left out of every run's.
//! Every length is matched at the same positions of a run (spread from the end of the
//! longest window to the end of the run), so the lengths compare on the same places and
//! one walk of a sensor's [`Scorer`] serves them all. The sensors are taken one after the
//! other and the fused scores summed per position and length, so the memory is the
//! positions × lengths × reference of the sums and one sensor's scorer, whatever the route.

use std::collections::BTreeMap;

use super::kernels;
use super::matching::{
    argmax, argmin, confidence, exact_mode, mode, query_stats, window_stats, Scorer, WindowScores,
};
use super::runs::Run;
use super::signatures::{causal_query, BandPass, FilterShape, Signatures};
use super::Estimate;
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
    /// Each position's signature filtered from the data up to it only (`--causal`), with
    /// this band.
    pub causal: Option<(f64, f64)>,
    /// The band-pass's shape.
    pub filter: FilterShape,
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
    let lens: Vec<usize> = m
        .lengths_m
        .iter()
        .map(|l| ((l / sig.step_m).round() as usize).max(1))
        .collect();
    // The reference windows' statistics for the ZNCC, per member and length, once.
    let stats: Vec<Vec<Vec<(f32, f32)>>> = members
        .iter()
        .map(|&i| {
            lens.iter()
                .map(|&len| window_stats(&sig.per_run[reference][i], len))
                .collect()
        })
        .collect();
    let mut filter = m
        .causal
        .map(|band| BandPass::with_shape(super::RESAMPLE_STEP_M, band, m.filter));
    for &r in part {
        let here: Vec<usize> = (0..members.len())
            .filter(|&k| sig.usable(r, members[k]))
            .collect();
        if here.is_empty() {
            continue;
        }
        let mut job = Job {
            family,
            members: &members,
            here: &here,
            sensors: m.sensors,
            sig,
            reference,
            r,
            run: &m.runs[r],
            lengths_m: m.lengths_m,
            lens: &lens,
            stats: &stats,
            positions: m.positions,
            excluded: None,
        };
        let from = out.len();
        estimate_run(&job, filter.as_mut(), &mut out);
        if let Some(excluded) = m.exclusions.get(&r) {
            all_sensors.extend(out.drain(from..));
            job.excluded = Some(excluded);
            estimate_run(&job, filter.as_mut(), &mut out);
        } else if m.keep_all_sensors {
            all_sensors.extend_from_slice(&out[from..]);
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
    reference: usize,
    r: usize,
    run: &'a Run,
    lengths_m: &'a [f64],
    /// The lengths in grid points.
    lens: &'a [usize],
    /// Per member, per length: the reference windows' mean and n·σ.
    stats: &'a [Vec<Vec<(f32, f32)>>],
    positions: usize,
    /// Per sensor index: bin ranges of the run in which it is left out.
    excluded: Option<&'a Vec<BinRanges>>,
}

/// The scores of one position and length, summed or collected over the family's sensors.
#[derive(Default)]
struct Fusion {
    l1_sum: Vec<f32>,
    xc_sum: Vec<f32>,
    zn_sum: Vec<f32>,
    l1_each: Vec<f64>,
    xc_each: Vec<f64>,
    zn_each: Vec<f64>,
    xc_best: Option<(f32, usize)>,
    /// Scratch: one sensor's ZNCC.
    z: Vec<f32>,
}

impl Fusion {
    /// Empty for the next position, keeping the buffers.
    fn clear(&mut self) {
        for v in [
            &mut self.l1_sum,
            &mut self.xc_sum,
            &mut self.zn_sum,
            &mut self.z,
        ] {
            v.clear();
        }
        for v in [&mut self.l1_each, &mut self.xc_each, &mut self.zn_each] {
            v.clear();
        }
        self.xc_best = None;
    }
}

/// One sensor's best windows at one position and length.
struct Best {
    l1: Option<usize>,
    xcorr: Option<usize>,
    zncc: Option<usize>,
}

/// Folds one sensor's scores at one position and length (windows of `len` points) into the
/// family's sums, in one pass that also finds the sensor's own best windows (the first on
/// ties, as [`argmin`] and [`argmax`]).
fn fold(f: &mut Fusion, s: &WindowScores, len: usize, query: &[f64], stats: &[(f32, f32)]) -> Best {
    let cols = s.l1.len();
    let none = Best {
        l1: None,
        xcorr: None,
        zncc: None,
    };
    if len == 0 || len > cols || len > query.len() || s.l1[len - 1].is_nan() {
        return none;
    }
    for sum in [&mut f.l1_sum, &mut f.xc_sum, &mut f.zn_sum] {
        if sum.is_empty() {
            sum.resize(cols, f32::NAN);
            sum[len - 1..].fill(0.0);
        }
    }
    let (q_mean, q_std) = query_stats(query, len);
    let q_inv = if q_std > 0.0 {
        (1.0 / q_std) as f32
    } else {
        0.0
    };
    let offset = (len as f64 * q_mean) as f32;
    // First the sums (no branch: vector instructions), then the three best windows.
    f.z.resize(cols, f32::NAN);
    let input = kernels::FoldInput {
        l1: &s.l1[len - 1..],
        dot: &s.dot[len - 1..],
        stats: &stats[len - 1..],
        offset,
        q_inv,
    };
    kernels::add_scores(
        &input,
        &mut f.l1_sum[len - 1..],
        &mut f.xc_sum[len - 1..],
        &mut f.zn_sum[len - 1..],
        &mut f.z[len - 1..],
    );
    let l1_best = argmin(&s.l1[len - 1..]);
    let xc_best = argmax(&s.dot[len - 1..]);
    let zn_best = argmax(&f.z[len - 1..]);
    let at = |j: Option<usize>| j.map(|j| j + len - 1);
    Best {
        l1: at(l1_best),
        xcorr: at(xc_best),
        zncc: at(zn_best),
    }
}

/// The ends of the estimated windows: `count` points spread from the end of the longest
/// window to the end of the run.
fn position_ends(longest: usize, n_run: usize, count: usize) -> Vec<usize> {
    let (first, last) = (longest - 1, n_run - 1);
    (0..count)
        .map(|p| {
            if count == 1 {
                last
            } else {
                first + ((last - first) as f64 * p as f64 / (count - 1) as f64).round() as usize
            }
        })
        .collect()
}

/// Every estimate of one run, all lengths at the same positions.
fn estimate_run(job: &Job<'_>, mut filter: Option<&mut BandPass>, out: &mut Vec<Estimate>) {
    let Job {
        family,
        members,
        here,
        sensors,
        sig,
        reference,
        r,
        run,
        lengths_m,
        lens,
        stats,
        positions,
        excluded,
    } = *job;
    let step = sig.step_m;
    let longest = lens.iter().copied().max().unwrap_or(0);
    let n_run = here
        .iter()
        .map(|&k| sig.per_run[r][members[k]].len())
        .min()
        .unwrap_or(0);
    if longest == 0 || n_run < longest {
        return;
    }
    let count = positions.max(1);
    let ends = position_ends(longest, n_run, count);
    let n_len = lens.len();
    // Which of the sensors here take part in each estimate (position p, length k): all but
    // those left out of a stretch the signature window touches (all, should that leave none).
    let active: Vec<Vec<bool>> = (0..count * n_len)
        .map(|pk| {
            let (end, len) = (ends[pk / n_len], lens[pk % n_len]);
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
    let exclusion = (2.5 / step).round() as usize;
    let causal_span_m = filter.as_ref().map_or(0.0, |f| {
        lengths_m.iter().copied().fold(0.0, f64::max) + 4.0 * f.long_m()
    });
    let mut push = |method: Method, sensor: String, pk: usize, estimate: usize, conf: f64| {
        let (end, length_m) = (ends[pk / n_len], lengths_m[pk % n_len]);
        let true_m = end as f64 * step;
        let estimate_m = estimate as f64 * step;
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
    // Each sensor's scorer lives through the run (the diagonal sums move forward with the
    // positions); the sums of one position stay in cache while every sensor adds to them.
    let mut scorers: Vec<Scorer<'_>> = here
        .iter()
        .map(|&k| {
            let i = members[k];
            let (x, y) = (&sig.per_run[r][i], &sig.per_run[reference][i]);
            if filter.is_some() {
                Scorer::for_queries(y, lens)
            } else {
                Scorer::for_run(x, y, lens, &ends)
            }
        })
        .collect();
    let mut scores = vec![WindowScores::default(); n_len];
    let grid = |m: f64| (m / step).round() as usize;
    let agreement = |each: &[f64], m: f64| {
        each.iter()
            .filter(|e| (*e - m).abs() <= MODE_TOLERANCE_M)
            .count() as f64
            / each.len().max(1) as f64
    };
    let by_median = |each: &[f64]| median(each).map(|m| (grid(m), agreement(each, m)));
    let by_mode = |each: &[f64]| mode(each, MODE_TOLERANCE_M).map(|(m, share)| (grid(m), share));
    let by_exact_mode = |each: &[f64]| exact_mode(each, step).map(|(m, share)| (grid(m), share));
    let best = |scores: &[f32], lower_is_better: bool| {
        let j = if lower_is_better {
            argmin(scores)
        } else {
            argmax(scores)
        };
        j.map(|j| (j, confidence(scores, j, exclusion, lower_is_better)))
    };
    let mut fused: Vec<Fusion> = (0..n_len).map(|_| Fusion::default()).collect();
    for (p, &end) in ends.iter().enumerate() {
        fused.iter_mut().for_each(Fusion::clear);
        for (h, &k) in here.iter().enumerate() {
            let i = members[k];
            let seen;
            let query: &[f64] = match filter.as_deref_mut() {
                Some(f) => {
                    seen = causal_query(sig, f, r, i, end, causal_span_m);
                    &seen
                }
                None => &sig.per_run[r][i][..=end],
            };
            scorers[h].scores(end, query, &mut scores);
            for (kl, s) in scores.iter().enumerate() {
                let pk = p * n_len + kl;
                if !active[pk][h] {
                    continue;
                }
                let f = &mut fused[kl];
                let best = fold(f, s, lens[kl], query, &stats[k][kl]);
                if let Some(j) = best.l1 {
                    f.l1_each.push(j as f64 * step);
                    let conf = confidence(&s.l1, j, exclusion, true);
                    push(Method::L1Single, sensors[i].key(), pk, j, conf);
                }
                if let Some(j) = best.xcorr {
                    f.xc_each.push(j as f64 * step);
                    if f.xc_best.is_none_or(|(v, _)| s.dot[j] > v) {
                        f.xc_best = Some((s.dot[j], j));
                    }
                }
                if let Some(j) = best.zncc {
                    f.zn_each.push(j as f64 * step);
                }
            }
        }
        for (kl, f) in fused.iter().enumerate() {
            let pk = p * n_len + kl;
            let strongest = f
                .xc_best
                .map(|(_, j)| (j, agreement(&f.xc_each, j as f64 * step)));
            for (method, estimate) in [
                (Method::L1Median, by_median(&f.l1_each)),
                (Method::L1Mode, by_mode(&f.l1_each)),
                (Method::L1ModeExact, by_exact_mode(&f.l1_each)),
                (Method::L1Joint, best(&f.l1_sum, true)),
                (Method::XcorrSum, best(&f.xc_sum, false)),
                (Method::XcorrMax, strongest),
                (Method::XcorrMedian, by_median(&f.xc_each)),
                (Method::XcorrMode, by_mode(&f.xc_each)),
                (Method::ZnccSum, best(&f.zn_sum, false)),
                (Method::ZnccMode, by_mode(&f.zn_each)),
            ] {
                if let Some((estimate, conf)) = estimate {
                    push(method, String::new(), pk, estimate, conf);
                }
            }
        }
    }
}

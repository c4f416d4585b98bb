//! `msas-analyze localize`: the localization benchmark of thesis chapter 4 on a recording of
//! repeated runs over one route.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use msas_mcap::Recording;
use rustfft::FftPlanner;
use serde::Serialize;

use crate::calfile::CalibrationFile;
use crate::error::{Error, Result};
use crate::matching::{argmax, argmin, confidence, median, mode, Correlator, L1Table};
use crate::plot::{Chart, Style};
use crate::runs::{find_runs, LatLon, Run, Track};
use crate::sensors::{require_magnetometers, Family, SensorId};
use crate::signature::{band_pass, Binner};

/// Which part of the field makes the signature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Component {
    /// The norm |B| (the thesis's choice: independent of the sensor's attitude).
    Norm,
    /// One axis.
    Axis(usize),
}

/// Options of the benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalizeOptions {
    /// The recording.
    pub recording: PathBuf,
    /// A calibration to apply on load.
    pub calibration: Option<PathBuf>,
    /// Start point of the route.
    pub start: LatLon,
    /// End point of the route.
    pub end: LatLon,
    /// Radius around start and end that a run must enter, m.
    pub radius_m: f64,
    /// The reference run, from 1.
    pub reference_run: usize,
    /// Signature lengths, m.
    pub lengths_m: Vec<f64>,
    /// Error thresholds, m.
    pub thresholds_m: Vec<f64>,
    /// Spatial periods kept, m.
    pub band_m: (f64, f64),
    /// Estimates per non-reference run.
    pub positions: usize,
    /// Signature component.
    pub component: Component,
    /// Leave out the sensors and stretches a neighbouring train disturbs (and report the
    /// accuracy without doing so beside it).
    pub exclude_disturbed: bool,
    /// Output folder.
    pub output: PathBuf,
}

/// The part of a `msas.MagneticField` message the signatures need; the other fields are
/// skipped while parsing, not built.
#[derive(Debug, serde::Deserialize)]
struct FieldOnly {
    x: f64,
    y: f64,
    z: f64,
}

/// Resampling step of the signatures, m (thesis §2.3.3).
pub const RESAMPLE_STEP_M: f64 = 0.1;
/// Step of the matching grid, m: the band-passed signatures hold no period under 5 m, so
/// every fifth 0.1 m sample carries all of them.
pub const MATCH_STEP_M: f64 = 0.5;
/// Estimates within this distance agree (mode fusion), m.
const MODE_TOLERANCE_M: f64 = 1.0;

/// The methods, in report order.
pub const METHODS: [&str; 10] = [
    "l1-single",
    "l1-median",
    "l1-mode",
    "l1-joint",
    "xcorr-sum",
    "xcorr-max",
    "xcorr-median",
    "xcorr-mode",
    "zncc-sum",
    "zncc-mode",
];

/// One accuracy figure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResultRow {
    /// `pni` or `kmx`.
    pub family: &'static str,
    /// Method name.
    pub method: &'static str,
    /// Signature length, m.
    pub length_m: f64,
    /// Error threshold, m.
    pub threshold_m: f64,
    /// Share of estimates with |error| ≤ threshold.
    pub accuracy: f64,
    /// Estimates behind it.
    pub estimates: usize,
}

/// One estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    /// Family.
    pub family: &'static str,
    /// Method.
    pub method: &'static str,
    /// Sensor, for single-sensor estimates.
    pub sensor: String,
    /// Signature length, m.
    pub length_m: f64,
    /// Run number.
    pub run: usize,
    /// True position along the route (GNSS), m.
    pub true_m: f64,
    /// Estimated position, m.
    pub estimate_m: f64,
    /// estimate − true, m.
    pub error_m: f64,
    /// How clearly the best match stands out, 0 to 1.
    pub confidence: f64,
}

/// A run in the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// The run.
    #[serde(flatten)]
    pub run: Run,
    /// Duration, s.
    pub duration_s: f64,
    /// Mean speed, m/s.
    pub mean_speed_mps: f64,
}

/// A stretch of a run that `--exclude-disturbed` found disturbed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DisturbedStretch {
    /// Family whose sensors found it.
    pub family: &'static str,
    /// Run number.
    pub run: usize,
    /// Start along the route, m.
    pub from_m: f64,
    /// End along the route, m.
    pub to_m: f64,
    /// The most disturbed element.
    pub nearest_element: u8,
    /// `left` (element 1's side) or `right`.
    pub side: &'static str,
    /// Sensors left out of the estimates whose signature touches the stretch.
    pub dropped: Vec<String>,
    /// The nearest sensor's residual RMS over its floor, at most.
    pub peak_ratio: f64,
    /// Median |correlation| of the residuals with the nearest sensor's.
    pub coherence: f64,
}

/// Accuracy of the estimates whose signature touches a disturbed stretch, with and without
/// leaving the disturbed sensors out.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DisturbedRow {
    /// `pni` or `kmx`.
    pub family: &'static str,
    /// Method name.
    pub method: &'static str,
    /// Signature length, m.
    pub length_m: f64,
    /// Error threshold, m.
    pub threshold_m: f64,
    /// Accuracy with the disturbed sensors left out.
    pub accuracy_excluded: f64,
    /// Accuracy with every sensor.
    pub accuracy_all_sensors: f64,
    /// Estimates behind it.
    pub estimates: usize,
}

/// What `--exclude-disturbed` did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Exclusion {
    /// The stretches found.
    pub stretches: Vec<DisturbedStretch>,
    /// Accuracy figures had every sensor been used.
    pub results_all_sensors: Vec<ResultRow>,
    /// The estimates touching a stretch, both ways.
    pub disturbed: Vec<DisturbedRow>,
}

/// What the benchmark found.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalizeReport {
    /// The runs.
    pub runs: Vec<RunReport>,
    /// The reference run.
    pub reference_run: usize,
    /// Accuracy figures.
    pub results: Vec<ResultRow>,
    /// Every estimate.
    pub estimates: Vec<Estimate>,
    /// Warnings (skipped lengths, families).
    pub warnings: Vec<String>,
    /// The lengths evaluated.
    pub lengths_m: Vec<f64>,
    /// With `--exclude-disturbed`, what was left out and what it changed.
    pub exclusion: Option<Exclusion>,
    /// Files written.
    pub written: Vec<PathBuf>,
}

/// The band-passed signatures of every run and sensor on the matching grid.
#[derive(Debug, Clone)]
pub struct Signatures {
    /// Per run, per sensor (same order as `sensors`).
    pub per_run: Vec<Vec<Vec<f64>>>,
    /// The sensors.
    pub sensors: Vec<SensorId>,
}

/// Reads the samples of every run and turns them into signatures: time to distance by the
/// GNSS speed, 0.1 m bins, band-pass, matching grid.
pub fn signatures(
    recording: &Recording,
    track: &Track,
    runs: &[Run],
    sensors: &[SensorId],
    calibration: Option<&CalibrationFile>,
    options: &LocalizeOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<Signatures> {
    let topics: Vec<String> = sensors.iter().map(|s| s.topic()).collect();
    let refs: Vec<&str> = topics.iter().map(String::as_str).collect();
    let index: BTreeMap<&str, usize> = refs.iter().enumerate().map(|(i, t)| (*t, i)).collect();
    let cal: Vec<_> = sensors
        .iter()
        .map(|s| calibration.map(|c| c.sensor(*s)))
        .collect();
    let mut per_run = Vec::new();
    let mut read = 0u64;
    for run in runs {
        let d0 = track.distance_at(run.start_ns);
        let mut bins: Vec<Binner> = sensors
            .iter()
            .map(|_| Binner::new(run.length_m, RESAMPLE_STEP_M))
            .collect();
        for m in recording.messages_between::<FieldOnly>(&refs, run.start_ns, run.end_ns + 1)? {
            let m = m?;
            let Some(&i) = index.get(&*m.topic) else {
                continue;
            };
            let mut b = [m.message.x, m.message.y, m.message.z];
            if let Some(c) = &cal[i] {
                b = c.apply(b);
            }
            let value = match options.component {
                Component::Norm => (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt(),
                Component::Axis(k) => b[k],
            };
            bins[i].add(track.distance_at(m.log_time_ns) - d0, value);
            read += 1;
            if read.is_multiple_of(65_536) {
                progress(read);
            }
        }
        let decimate = (MATCH_STEP_M / RESAMPLE_STEP_M).round() as usize;
        let signatures = bins
            .into_iter()
            .map(|b| {
                let resampled = b.finish().unwrap_or_default();
                let filtered = band_pass(
                    &resampled,
                    RESAMPLE_STEP_M,
                    options.band_m.0,
                    options.band_m.1,
                );
                filtered.iter().step_by(decimate).copied().collect()
            })
            .collect();
        per_run.push(signatures);
    }
    progress(read);
    Ok(Signatures {
        per_run,
        sensors: sensors.to_vec(),
    })
}

/// [`signatures`] with the runs shared between two threads, each with its own file handle.
fn parallel_signatures(
    track: &Track,
    runs: &[Run],
    sensors: &[SensorId],
    calibration: Option<&CalibrationFile>,
    options: &LocalizeOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<Signatures> {
    let split = runs.len().div_ceil(2);
    let (first, second) = runs.split_at(split);
    let read = std::sync::atomic::AtomicU64::new(0);
    let (a, b) = std::thread::scope(|scope| {
        let read = &read;
        let worker = move |part: &[Run]| -> Result<Signatures> {
            let recording = Recording::open(&options.recording)?;
            let mut last = 0;
            signatures(
                &recording,
                track,
                part,
                sensors,
                calibration,
                options,
                &mut |n| {
                    read.fetch_add(n - last, std::sync::atomic::Ordering::Relaxed);
                    last = n;
                },
            )
        };
        let handle = scope.spawn(move || worker(second));
        let a = worker(first);
        progress(read.load(std::sync::atomic::Ordering::Relaxed));
        let b = handle
            .join()
            .unwrap_or_else(|_| Err(Error::Data("a reading thread failed".to_owned())));
        (a, b)
    });
    let (mut a, b) = (a?, b?);
    a.per_run.extend(b.per_run);
    progress(read.load(std::sync::atomic::Ordering::Relaxed));
    Ok(a)
}

/// Runs the benchmark and writes its files.
pub fn run(
    options: &LocalizeOptions,
    progress: &mut dyn FnMut(&str, u64, u64),
) -> Result<LocalizeReport> {
    let recording = crate::sensors::open_recording(&options.recording)?;
    let track = Track::read(&options.recording)?;
    let runs = find_runs(&track, options.start, options.end, options.radius_m)?;
    if runs.len() < 2 {
        return Err(Error::Data(format!(
            "{} run(s) from the start to the end point: the benchmark needs at least two",
            runs.len()
        )));
    }
    if options.reference_run == 0 || options.reference_run > runs.len() {
        return Err(Error::Input(format!(
            "--reference-run {} does not exist: the recording has runs 1 to {}",
            options.reference_run,
            runs.len()
        )));
    }
    let mut sensors = require_magnetometers(&recording, &options.recording)?;
    let calibration = CalibrationFile::load_checked(options.calibration.as_deref(), &sensors)?;
    sensors.sort_by_key(|s| (s.family, s.element));
    let total: u64 = sensors
        .iter()
        .map(|s| recording.message_count(&s.topic()))
        .sum();
    let sig = parallel_signatures(
        &track,
        &runs,
        &sensors,
        calibration.as_ref(),
        options,
        &mut |n| progress("reading", n, total),
    )?;
    let reference = options.reference_run - 1;
    let mut warnings = Vec::new();
    // Per family and run: per member sensor, the bin ranges to leave it out of.
    let mut exclusions: BTreeMap<(Family, usize), Vec<BinRanges>> = BTreeMap::new();
    let mut stretches = Vec::new();
    if options.exclude_disturbed {
        for family in [Family::Pni, Family::Kmx] {
            let members: Vec<usize> = (0..sensors.len())
                .filter(|&i| sensors[i].family == family)
                .collect();
            if members.is_empty() {
                continue;
            }
            if members.len() < 3 {
                warnings.push(format!(
                    "--exclude-disturbed needs three {} sensors or more to tell a side: \
                     nothing left out",
                    family.name()
                ));
                continue;
            }
            for r in (0..runs.len()).filter(|&r| r != reference) {
                let query: Vec<&[f64]> = members
                    .iter()
                    .map(|&i| sig.per_run[r][i].as_slice())
                    .collect();
                let map: Vec<Vec<f64>> = members
                    .iter()
                    .map(|&i| crate::disturbance::median_map(&sig.per_run, i, r))
                    .collect();
                let map: Vec<&[f64]> = map.iter().map(Vec::as_slice).collect();
                let found = crate::disturbance::detect(&query, &map, MATCH_STEP_M);
                if found.is_empty() {
                    continue;
                }
                let mut per_member = vec![Vec::new(); members.len()];
                for s in &found {
                    for &k in &s.dropped {
                        per_member[k].push((s.from_bin, s.to_bin));
                    }
                    let element = sensors[members[s.nearest]].element;
                    stretches.push(DisturbedStretch {
                        family: family.name(),
                        run: runs[r].number,
                        from_m: s.from_bin as f64 * MATCH_STEP_M,
                        to_m: s.to_bin as f64 * MATCH_STEP_M,
                        nearest_element: element,
                        side: if s.nearest > members.len() / 2 {
                            "right"
                        } else {
                            "left"
                        },
                        dropped: s
                            .dropped
                            .iter()
                            .map(|&k| sensors[members[k]].key())
                            .collect(),
                        peak_ratio: s.peak_ratio,
                        coherence: s.coherence,
                    });
                }
                exclusions.insert((family, r), per_member);
            }
        }
    }
    let shortest = runs
        .iter()
        .map(|r| r.length_m)
        .fold(f64::INFINITY, f64::min);
    let lengths: Vec<f64> = options
        .lengths_m
        .iter()
        .copied()
        .filter(|&l| {
            let ok = l + MATCH_STEP_M <= shortest;
            if !ok {
                warnings.push(format!(
                    "signature length {l} m skipped: longer than the shortest run ({shortest:.1} m)"
                ));
            }
            ok
        })
        .collect();
    if lengths.is_empty() {
        return Err(Error::Input(format!(
            "every signature length is longer than the shortest run ({shortest:.1} m)"
        )));
    }
    let mut estimates = Vec::new();
    let families: Vec<Family> = {
        let mut f: Vec<Family> = sensors.iter().map(|s| s.family).collect();
        f.dedup();
        f
    };
    for family in [Family::Pni, Family::Kmx] {
        if !families.contains(&family) {
            warnings.push(format!(
                "no {} sensors in the recording: family left out",
                family.name()
            ));
        }
    }
    // One worker per family (two cores, two even parts); each holds the L1 tables of one
    // run at a time.
    let others: Vec<usize> = (0..runs.len()).filter(|&r| r != reference).collect();
    let halves: Vec<&[usize]> = if families.len() == 1 {
        others.chunks(others.len().div_ceil(2).max(1)).collect()
    } else {
        vec![&others[..]]
    };
    let parts: Vec<(Family, &[usize])> = families
        .iter()
        .flat_map(|&f| halves.iter().map(move |h| (f, *h)))
        .collect();
    progress("matching", 0, parts.len() as u64);
    let results: Vec<(Vec<Estimate>, Vec<Estimate>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = parts
            .iter()
            .map(|&(family, part)| {
                let (sig, sensors, runs, lengths) = (&sig, &sensors, &runs, &lengths);
                let exclusions = &exclusions;
                scope.spawn(move || {
                    let members: Vec<usize> = (0..sensors.len())
                        .filter(|&i| sensors[i].family == family)
                        .collect();
                    let mut planner = FftPlanner::new();
                    let mut correlators: Vec<Correlator> = members
                        .iter()
                        .map(|&i| Correlator::new(&sig.per_run[reference][i], &mut planner))
                        .collect();
                    let mut out = Vec::new();
                    let mut all_sensors = Vec::new();
                    let none = vec![Vec::new(); members.len()];
                    for &r in part {
                        let tables: Vec<L1Table> = members
                            .iter()
                            .map(|&i| L1Table::new(&sig.per_run[r][i], &sig.per_run[reference][i]))
                            .collect();
                        let excluded = exclusions.get(&(family, r));
                        for &length in lengths {
                            let mut job = Job {
                                family,
                                members: &members,
                                sensors,
                                sig,
                                r,
                                run: &runs[r],
                                length_m: length,
                                positions: options.positions,
                                tables: &tables,
                                excluded: &none,
                            };
                            let from = out.len();
                            estimate_run(&job, &mut correlators, &mut out);
                            if let Some(excluded) = excluded {
                                all_sensors.extend(out.drain(from..));
                                job.excluded = excluded;
                                estimate_run(&job, &mut correlators, &mut out);
                            } else if options.exclude_disturbed {
                                all_sensors.extend_from_slice(&out[from..]);
                            }
                        }
                    }
                    (out, all_sensors)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_default())
            .collect()
    });
    let mut all_sensors = Vec::new();
    for (mut part, mut plain) in results {
        estimates.append(&mut part);
        all_sensors.append(&mut plain);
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
    progress("matching", parts.len() as u64, parts.len() as u64);
    let results = accuracy_rows(&estimates, &lengths, &options.thresholds_m);
    let exclusion = options.exclude_disturbed.then(|| Exclusion {
        results_all_sensors: accuracy_rows(&all_sensors, &lengths, &options.thresholds_m),
        disturbed: disturbed_rows(
            &estimates,
            &all_sensors,
            &stretches,
            &lengths,
            &options.thresholds_m,
        ),
        stretches,
    });
    let run_reports: Vec<RunReport> = runs
        .iter()
        .map(|r| RunReport {
            run: *r,
            duration_s: r.duration_s(),
            mean_speed_mps: r.mean_speed_mps(),
        })
        .collect();
    let mut report = LocalizeReport {
        runs: run_reports,
        reference_run: options.reference_run,
        results,
        estimates,
        warnings,
        lengths_m: lengths,
        exclusion,
        written: Vec::new(),
    };
    report.written = write_outputs(options, &report)?;
    Ok(report)
}

/// Bin ranges (inclusive) of a run's signature grid.
type BinRanges = Vec<(usize, usize)>;

/// What one call of [`estimate_run`] works on.
struct Job<'a> {
    family: Family,
    members: &'a [usize],
    sensors: &'a [SensorId],
    sig: &'a Signatures,
    r: usize,
    run: &'a Run,
    length_m: f64,
    positions: usize,
    tables: &'a [L1Table],
    /// Per member: bin ranges of the run in which it is left out.
    excluded: &'a [BinRanges],
}

fn estimate_run(job: &Job<'_>, correlators: &mut [Correlator], out: &mut Vec<Estimate>) {
    let Job {
        family,
        members,
        sensors,
        sig,
        r,
        run,
        length_m,
        positions,
        tables,
        excluded,
    } = *job;
    let len = (length_m / MATCH_STEP_M).round() as usize;
    let n_run = sig.per_run[r][members[0]].len();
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
    // Which members take part in each position's estimate: all but those left out of a
    // stretch the signature window touches (all, should that leave none).
    let active: Vec<Vec<bool>> = ends
        .iter()
        .map(|&end| {
            let lo = end + 1 - len;
            let keep: Vec<bool> = excluded
                .iter()
                .map(|ranges| !ranges.iter().any(|&(a, b)| a <= end && b >= lo))
                .collect();
            if keep.iter().any(|&k| k) {
                keep
            } else {
                vec![true; members.len()]
            }
        })
        .collect();
    let mut l1_sum: Vec<Vec<f64>> = vec![Vec::new(); count];
    let mut xc_sum: Vec<Vec<f64>> = vec![Vec::new(); count];
    let mut zn_sum: Vec<Vec<f64>> = vec![Vec::new(); count];
    let mut l1_each: Vec<Vec<f64>> = vec![Vec::new(); count];
    let mut xc_each: Vec<Vec<f64>> = vec![Vec::new(); count];
    let mut zn_each: Vec<Vec<f64>> = vec![Vec::new(); count];
    let mut xc_best: Vec<Option<(f64, usize)>> = vec![None; count];
    let add = |sum: &mut Vec<f64>, v: &[f64]| {
        if sum.is_empty() {
            sum.extend_from_slice(v);
        } else {
            for (s, x) in sum.iter_mut().zip(v) {
                *s += x;
            }
        }
    };
    let mut push =
        |method: &'static str, sensor: String, end: usize, estimate: usize, conf: f64| {
            let true_m = end as f64 * MATCH_STEP_M;
            let estimate_m = estimate as f64 * MATCH_STEP_M;
            out.push(Estimate {
                family: family.name(),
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
    for (k, &i) in members.iter().enumerate() {
        let signal = &sig.per_run[r][i];
        for (p, &end) in ends.iter().enumerate() {
            if !active[p][k] {
                continue;
            }
            tables[k].scores(end, len, &mut l1);
            add(&mut l1_sum[p], &l1);
            if let Some(j) = argmin(&l1) {
                l1_each[p].push(j as f64 * MATCH_STEP_M);
                push(
                    "l1-single",
                    sensors[i].key(),
                    end,
                    j,
                    confidence(&l1, j, exclusion, true),
                );
            }
        }
        // Correlations two positions at a time.
        for pair in (0..count).collect::<Vec<_>>().chunks(2) {
            let q1 = &signal[ends[pair[0]] + 1 - len..=ends[pair[0]]];
            let q2: &[f64] = match pair.get(1) {
                Some(&p2) => &signal[ends[p2] + 1 - len..=ends[p2]],
                None => &[],
            };
            let ([x1, x2], [z1, z2]) = (&mut xc, &mut zn);
            correlators[k].scores_pair(q1, q2, x1, z1, x2, z2);
            for (slot, &p) in pair.iter().enumerate() {
                if !active[p][k] {
                    continue;
                }
                let (x, z) = (&xc[slot], &zn[slot]);
                add(&mut xc_sum[p], x);
                add(&mut zn_sum[p], z);
                if let Some(j) = argmax(x) {
                    xc_each[p].push(j as f64 * MATCH_STEP_M);
                    if xc_best[p].is_none_or(|(v, _)| x[j] > v) {
                        xc_best[p] = Some((x[j], j));
                    }
                }
                if let Some(j) = argmax(z) {
                    zn_each[p].push(j as f64 * MATCH_STEP_M);
                }
            }
        }
    }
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
    for (p, &end) in ends.iter().enumerate() {
        let strongest =
            xc_best[p].map(|(_, j)| (j, agreement(&xc_each[p], j as f64 * MATCH_STEP_M)));
        for (method, fused) in [
            ("l1-median", by_median(&l1_each[p])),
            ("l1-mode", by_mode(&l1_each[p])),
            ("l1-joint", best(&l1_sum[p], true)),
            ("xcorr-sum", best(&xc_sum[p], false)),
            ("xcorr-max", strongest),
            ("xcorr-median", by_median(&xc_each[p])),
            ("xcorr-mode", by_mode(&xc_each[p])),
            ("zncc-sum", best(&zn_sum[p], false)),
            ("zncc-mode", by_mode(&zn_each[p])),
        ] {
            if let Some((estimate, conf)) = fused {
                push(method, String::new(), end, estimate, conf);
            }
        }
    }
}

/// Accuracy, with and without the exclusion, of the estimates whose signature window touches a
/// disturbed stretch of their run.
fn disturbed_rows(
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
            .filter(|e| e.method != "l1-single" && touches(e))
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

/// Accuracy by family, method, length and threshold.
pub fn accuracy_rows(
    estimates: &[Estimate],
    lengths: &[f64],
    thresholds: &[f64],
) -> Vec<ResultRow> {
    let mut groups: BTreeMap<(&str, usize, u64), Vec<f64>> = BTreeMap::new();
    for e in estimates {
        let m = METHODS
            .iter()
            .position(|m| *m == e.method)
            .unwrap_or(METHODS.len());
        groups
            .entry((e.family, m, e.length_m.to_bits()))
            .or_default()
            .push(e.error_m.abs());
    }
    let mut rows = Vec::new();
    for family in ["pni", "kmx"] {
        for (m, method) in METHODS.iter().enumerate() {
            for &length in lengths {
                let Some(errors) = groups.get(&(family, m, length.to_bits())) else {
                    continue;
                };
                for &threshold in thresholds {
                    let within = errors.iter().filter(|e| **e <= threshold + 1e-9).count();
                    rows.push(ResultRow {
                        family,
                        method,
                        length_m: length,
                        threshold_m: threshold,
                        accuracy: within as f64 / errors.len() as f64,
                        estimates: errors.len(),
                    });
                }
            }
        }
    }
    rows
}

#[derive(Serialize)]
struct FileOut<'a> {
    reference_run: usize,
    runs: usize,
    run_details: &'a [RunReport],
    parameters: Parameters,
    results: &'a [ResultRow],
    #[serde(skip_serializing_if = "Option::is_none")]
    exclude_disturbed: Option<ExclusionOut<'a>>,
    warnings: &'a [String],
}

#[derive(Serialize)]
struct ExclusionOut<'a> {
    stretches: &'a [DisturbedStretch],
    results_all_sensors: &'a [ResultRow],
    disturbed_estimates: &'a [DisturbedRow],
}

#[derive(Serialize)]
struct Parameters {
    start: LatLon,
    end: LatLon,
    radius_m: f64,
    lengths_m: Vec<f64>,
    thresholds_m: Vec<f64>,
    band_m: [f64; 2],
    positions: usize,
    resample_step_m: f64,
    match_step_m: f64,
    component: String,
    calibration: Option<String>,
}

fn write_outputs(options: &LocalizeOptions, report: &LocalizeReport) -> Result<Vec<PathBuf>> {
    let mut out = crate::output::OutputDir::create(&options.output)?;
    let file = FileOut {
        reference_run: report.reference_run,
        runs: report.runs.len(),
        run_details: &report.runs,
        parameters: Parameters {
            start: options.start,
            end: options.end,
            radius_m: options.radius_m,
            lengths_m: report.lengths_m.clone(),
            thresholds_m: options.thresholds_m.clone(),
            band_m: [options.band_m.0, options.band_m.1],
            positions: options.positions,
            resample_step_m: RESAMPLE_STEP_M,
            match_step_m: MATCH_STEP_M,
            component: match options.component {
                Component::Norm => "norm".to_owned(),
                Component::Axis(k) => ["x", "y", "z"][k].to_owned(),
            },
            calibration: options
                .calibration
                .as_ref()
                .map(|p| p.display().to_string()),
        },
        results: &report.results,
        exclude_disturbed: report.exclusion.as_ref().map(|x| ExclusionOut {
            stretches: &x.stretches,
            results_all_sensors: &x.results_all_sensors,
            disturbed_estimates: &x.disturbed,
        }),
        warnings: &report.warnings,
    };
    let json = serde_json::to_string_pretty(&file)
        .map_err(|e| Error::Data(format!("cannot serialise the results: {e}")))?;
    out.write("localization.json", &(json + "\n"))?;
    let mut csv = String::from("family,method,length_m,threshold_m,accuracy,estimates\n");
    for r in &report.results {
        let _ = writeln!(
            csv,
            "{},{},{},{},{:.6},{}",
            r.family, r.method, r.length_m, r.threshold_m, r.accuracy, r.estimates
        );
    }
    out.write("localization.csv", &csv)?;
    let mut est = String::with_capacity(report.estimates.len() * 56);
    est.push_str("family,method,sensor,length_m,run,true_m,estimate_m,error_m,confidence\n");
    // Rounded, then printed shortest: the exact fixed-precision formatter is several times
    // slower, and these files have hundreds of thousands of rows.
    let r1 = |v: f64| (v * 10.0).round() / 10.0;
    for e in &report.estimates {
        let _ = writeln!(
            est,
            "{},{},{},{},{},{},{},{},{}",
            e.family,
            e.method,
            e.sensor,
            e.length_m,
            e.run,
            r1(e.true_m),
            r1(e.estimate_m),
            r1(e.error_m),
            (e.confidence * 1e4).round() / 1e4
        );
    }
    out.write("estimates.csv", &est)?;
    let mut runs_csv =
        String::from("run,start_unix_s,end_unix_s,length_m,duration_s,mean_speed_mps\n");
    for r in &report.runs {
        let _ = writeln!(
            runs_csv,
            "{},{:.3},{:.3},{:.2},{:.2},{:.3}",
            r.run.number,
            r.run.start_ns as f64 / 1e9,
            r.run.end_ns as f64 / 1e9,
            r.run.length_m,
            r.duration_s,
            r.mean_speed_mps
        );
    }
    out.write("runs.csv", &runs_csv)?;
    if let Some(x) = &report.exclusion {
        let mut csv = String::from(
            "family,run,from_m,to_m,nearest_element,side,dropped,peak_ratio,coherence\n",
        );
        for s in &x.stretches {
            let _ = writeln!(
                csv,
                "{},{},{:.1},{:.1},{},{},{},{:.2},{:.3}",
                s.family,
                s.run,
                s.from_m,
                s.to_m,
                s.nearest_element,
                s.side,
                s.dropped.join(" "),
                s.peak_ratio,
                s.coherence
            );
        }
        out.write("disturbed.csv", &csv)?;
    }
    for (name, svg) in plots(report, options) {
        out.write(&name, &svg)?;
    }
    Ok(out.finish())
}

fn accuracy(
    report: &LocalizeReport,
    family: &str,
    method: &str,
    length: f64,
    threshold: f64,
) -> Option<f64> {
    report
        .results
        .iter()
        .find(|r| {
            r.family == family
                && r.method == method
                && r.length_m == length
                && r.threshold_m == threshold
        })
        .map(|r| r.accuracy)
}

/// The length closest to 25 m (the thesis's figures use 25 m).
fn headline_length(lengths: &[f64]) -> f64 {
    lengths.iter().copied().fold(f64::NAN, |best, l| {
        if best.is_nan() || (l - 25.0).abs() < (best - 25.0).abs() {
            l
        } else {
            best
        }
    })
}

fn plots(report: &LocalizeReport, options: &LocalizeOptions) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let families: Vec<&str> = ["pni", "kmx"]
        .into_iter()
        .filter(|f| report.results.iter().any(|r| r.family == *f))
        .collect();
    let l25 = headline_length(&report.lengths_m);
    for &family in &families {
        // Figure 4.4: error along the route.
        let mut chart = Chart::new(
            format!(
                "{} localization error along the route, {l25} m signatures",
                family.to_uppercase()
            ),
            "position along the route (m)",
            "error (m)",
        );
        for method in METHODS.iter().filter(|m| **m != "l1-single") {
            let points = report
                .estimates
                .iter()
                .filter(|e| e.family == family && e.method == *method && e.length_m == l25)
                .map(|e| (e.true_m, e.error_m))
                .collect();
            chart = chart.with(*method, points, Style::Points);
        }
        out.push((format!("error-along-route-{family}.svg"), chart.to_svg()));
        // Figures 4.5 (2.5 m) and accuracy at every threshold asked for.
        for &threshold in &options.thresholds_m {
            let mut chart = Chart::new(
                format!(
                    "{} accuracy within {threshold} m against signature length",
                    family.to_uppercase()
                ),
                "signature length (m)",
                "correct estimates",
            );
            chart.y_range = Some((0.0, 1.0));
            for method in METHODS {
                let points = report
                    .lengths_m
                    .iter()
                    .filter_map(|&l| accuracy(report, family, method, l, threshold).map(|a| (l, a)))
                    .collect();
                let style = if method.starts_with("l1") {
                    Style::Line
                } else {
                    Style::Dashed
                };
                chart = chart.with(method, points, style);
            }
            out.push((
                format!("accuracy-vs-length-{family}-{threshold}m.svg"),
                chart.to_svg(),
            ));
        }
        // Figure 4.6: accuracy against the error threshold.
        let mut chart = Chart::new(
            format!(
                "{} accuracy against error threshold, {l25} m signatures",
                family.to_uppercase()
            ),
            "error threshold (m)",
            "correct estimates",
        );
        chart.y_range = Some((0.0, 1.0));
        for method in METHODS {
            let mut errors: Vec<f64> = report
                .estimates
                .iter()
                .filter(|e| e.family == family && e.method == method && e.length_m == l25)
                .map(|e| e.error_m.abs())
                .collect();
            if errors.is_empty() {
                continue;
            }
            errors.sort_by(f64::total_cmp);
            let points = (0..=100)
                .map(|i| {
                    let t = i as f64 * 0.5;
                    (
                        t,
                        errors.partition_point(|e| *e <= t + 1e-9) as f64 / errors.len() as f64,
                    )
                })
                .collect();
            let style = if method.starts_with("l1") {
                Style::Line
            } else {
                Style::Dashed
            };
            chart = chart.with(method, points, style);
        }
        out.push((
            format!("accuracy-vs-threshold-{family}.svg"),
            chart.to_svg(),
        ));
    }
    // Figures 4.7 and 4.8: PNI against KMX, L1 methods.
    if families.len() == 2 {
        for &threshold in &options.thresholds_m {
            let mut chart = Chart::new(
                format!("PNI against KMX within {threshold} m (L1 methods)"),
                "signature length (m)",
                "correct estimates",
            );
            chart.y_range = Some((0.0, 1.0));
            for family in ["pni", "kmx"] {
                for method in ["l1-single", "l1-median", "l1-mode", "l1-joint"] {
                    let points = report
                        .lengths_m
                        .iter()
                        .filter_map(|&l| {
                            accuracy(report, family, method, l, threshold).map(|a| (l, a))
                        })
                        .collect();
                    let style = if family == "pni" {
                        Style::Line
                    } else {
                        Style::Dashed
                    };
                    chart = chart.with(format!("{family} {method}"), points, style);
                }
            }
            out.push((format!("pni-vs-kmx-{threshold}m.svg"), chart.to_svg()));
        }
    }
    out
}

/// The summary tables printed at the end: accuracy (%) by method and length, per family and
/// threshold.
pub fn table(report: &LocalizeReport, thresholds: &[f64]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:>4} {:>9} {:>9} {:>10}",
        "run", "length m", "time s", "speed m/s"
    );
    for r in &report.runs {
        let marker = if r.run.number == report.reference_run {
            " (reference)"
        } else {
            ""
        };
        let _ = writeln!(
            out,
            "{:>4} {:>9.1} {:>9.1} {:>10.2}{marker}",
            r.run.number, r.run.length_m, r.duration_s, r.mean_speed_mps
        );
    }
    for family in ["pni", "kmx"] {
        for &threshold in thresholds {
            if !report.results.iter().any(|r| r.family == family) {
                continue;
            }
            let _ = writeln!(
                out,
                "\n{} accuracy within {threshold} m (% of estimates):",
                family.to_uppercase()
            );
            let _ = write!(out, "{:<13}", "length (m)");
            for l in &report.lengths_m {
                let _ = write!(out, "{l:>6}");
            }
            out.push('\n');
            for method in METHODS {
                let _ = write!(out, "{method:<13}");
                for &l in &report.lengths_m {
                    match accuracy(report, family, method, l, threshold) {
                        Some(a) => {
                            let _ = write!(out, "{:>6.1}", 100.0 * a);
                        }
                        None => {
                            let _ = write!(out, "{:>6}", "-");
                        }
                    }
                }
                out.push('\n');
            }
        }
    }
    if let Some(x) = &report.exclusion {
        out.push_str(&exclusion_table(report, x, thresholds));
    }
    for w in &report.warnings {
        let _ = writeln!(out, "warning: {w}");
    }
    out
}

/// What `--exclude-disturbed` found, and the accuracy of the estimates it changed.
fn exclusion_table(report: &LocalizeReport, x: &Exclusion, thresholds: &[f64]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\n{} disturbed stretch(es) found (sensors left out where a signature touches them):",
        x.stretches.len()
    );
    for s in &x.stretches {
        let _ = writeln!(
            out,
            "  {} run {:>3}: {:>6.1}–{:<6.1} m, {} side (element {}), {} sensor(s) left out",
            s.family,
            s.run,
            s.from_m,
            s.to_m,
            s.side,
            s.nearest_element,
            s.dropped.len()
        );
    }
    let Some(&threshold) = thresholds.first() else {
        return out;
    };
    let length = headline_length(&report.lengths_m);
    for family in ["pni", "kmx"] {
        let rows: Vec<&DisturbedRow> = x
            .disturbed
            .iter()
            .filter(|r| r.family == family && r.length_m == length && r.threshold_m == threshold)
            .collect();
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(
            out,
            "{} estimates touching them ({length} m, within {threshold} m): all sensors → \
             disturbed left out",
            family.to_uppercase()
        );
        for r in rows {
            let _ = writeln!(
                out,
                "  {:<13} {:>5.1}% → {:>5.1}%  ({} estimates)",
                r.method,
                100.0 * r.accuracy_all_sensors,
                100.0 * r.accuracy_excluded,
                r.estimates
            );
        }
    }
    out
}

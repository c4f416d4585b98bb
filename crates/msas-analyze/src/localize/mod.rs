//! `msas-analyze localize`: the localization benchmark of thesis chapter 4 on a recording of
//! repeated runs over one route.
//!
//! [`runs`] finds the runs in the GNSS track, [`signatures`] turns each run's samples into
//! band-passed signatures over distance, [`exclude`] finds what a neighbouring train
//! disturbed, [`estimate`] matches every run against the reference by every method
//! ([`matching`] holds the scores), [`accuracy`] counts the estimates within each threshold,
//! and [`output`] and [`plots`] write the files and figures. [`run`] ties them together.

use std::path::PathBuf;

use serde::Serialize;

use crate::core::calfile::CalibrationFile;
use crate::core::kinds::{Axis, Family, Method, Side};
use crate::core::samples::{open_recording, require_magnetometers};
use crate::error::{Error, Result};

pub mod accuracy;
pub mod estimate;
pub mod exclude;
mod kernels;
pub mod matching;
pub mod output;
mod plots;
pub mod runs;
pub mod signatures;

use runs::{find_runs, LatLon, Run, Track};

/// Which part of the field makes the signature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Component {
    /// The norm |B| (the thesis's choice: independent of the sensor's attitude).
    Norm,
    /// One axis.
    Axis(Axis),
}

impl Component {
    /// `norm`, `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        match self {
            Component::Norm => "norm",
            Component::Axis(a) => a.name(),
        }
    }

    /// The component of a name: `norm`, `x`, `y` or `z`.
    pub fn parse(name: &str) -> Option<Component> {
        if name.eq_ignore_ascii_case("norm") {
            return Some(Component::Norm);
        }
        Axis::parse(name).map(Component::Axis)
    }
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
    /// The band-pass's shape.
    pub filter: signatures::FilterShape,
    /// Estimates per non-reference run.
    pub positions: usize,
    /// Signature component.
    pub component: Component,
    /// Leave out the sensors and stretches a neighbouring train disturbs (and report the
    /// accuracy without doing so beside it).
    pub exclude_disturbed: bool,
    /// Step of the matching grid, m: a whole number of [`RESAMPLE_STEP_M`].
    pub match_step_m: f64,
    /// Each position's signature from the data up to that point only (what a live system
    /// sees), instead of from the whole run.
    pub causal: bool,
    /// Each run's GNSS distance scaled to the reference run's length (see
    /// [`signatures::scale_to_reference`]); off with `--causal`, which cannot know a run's
    /// length before its end.
    pub scale_to_reference: bool,
    /// Also write the data behind the figures as tables (the signatures), in this format.
    pub export: Option<msas_table::Format>,
    /// Output folder.
    pub output: PathBuf,
    /// What to do when the output exists already (`--force`: replace it).
    pub existing: msas_output::Existing,
}

/// Resampling step of the signatures, m (thesis §2.3.3).
pub const RESAMPLE_STEP_M: f64 = 0.1;
/// Step of the matching grid by default, m: the resampling step, as the thesis matches.
pub const MATCH_STEP_M: f64 = RESAMPLE_STEP_M;

/// One accuracy figure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResultRow {
    /// The family.
    pub family: Family,
    /// The method.
    pub method: Method,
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
    pub family: Family,
    /// Method.
    pub method: Method,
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
    /// The factor its GNSS distance was scaled by to the reference run's length (1 without
    /// scaling).
    pub distance_scale: f64,
}

/// A stretch of a run that `--exclude-disturbed` found disturbed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DisturbedStretch {
    /// Family whose sensors found it.
    pub family: Family,
    /// Run number.
    pub run: usize,
    /// Start along the route, m.
    pub from_m: f64,
    /// End along the route, m.
    pub to_m: f64,
    /// The most disturbed element.
    pub nearest_element: u8,
    /// Element 1's side (`left`) or the other.
    pub side: Side,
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
    /// The family.
    pub family: Family,
    /// The method.
    pub method: Method,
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
    /// Passages from the end point to the start point (not benchmarked: the return legs).
    pub other_way_runs: usize,
    /// Files written.
    pub written: Vec<PathBuf>,
}

impl LocalizeOptions {
    /// Checks the numbers a caller gives (the command line's `--band`, `--lengths`,
    /// `--thresholds`, `--radius`, `--positions`).
    pub fn check(&self) -> Result<()> {
        let (short, long) = self.band_m;
        if !(short > 0.0 && long > short && long.is_finite()) {
            return Err(Error::Input(
                "--band takes SHORT,LONG spatial periods in metres, SHORT < LONG".to_owned(),
            ));
        }
        if self.lengths_m.is_empty()
            || self.thresholds_m.is_empty()
            || (self.lengths_m.iter().chain(&self.thresholds_m))
                .any(|v| !(v.is_finite() && *v > 0.0))
        {
            return Err(Error::Input(
                "--lengths and --thresholds take positive numbers of metres".to_owned(),
            ));
        }
        if !(self.radius_m.is_finite() && self.radius_m > 0.0) || self.positions == 0 {
            return Err(Error::Input(
                "--radius must be positive and --positions at least 1".to_owned(),
            ));
        }
        Ok(())
    }
}

/// Runs the benchmark and writes its files.
pub fn run(
    options: &LocalizeOptions,
    progress: &mut dyn FnMut(&str, u64, u64),
) -> Result<LocalizeReport> {
    options.check()?;
    msas_output::check(&options.output, options.existing)?;
    check_step(options.match_step_m)?;
    check_band(options.band_m, options.match_step_m, f64::INFINITY)?;
    let recording = open_recording(&options.recording)?;
    let track = Track::read(&options.recording)?;
    let runs = find_runs(&track, options.start, options.end, options.radius_m)?;
    // The passages from the end point to the start point: the legs a swapped --start and
    // --end would benchmark instead, said so that nobody takes one for the other.
    let other_way_runs =
        find_runs(&track, options.end, options.start, options.radius_m).map_or(0, |r| r.len());
    if runs.len() < 2 {
        return Err(Error::Data(format!(
            "{} run(s) from the start to the end point: the benchmark needs at least two{}",
            runs.len(),
            if other_way_runs >= 2 {
                format!(" ({other_way_runs} from the end to the start: --start and --end swapped?)")
            } else {
                String::new()
            }
        )));
    }
    if options.reference_run == 0 || options.reference_run > runs.len() {
        return Err(Error::Input(format!(
            "--reference-run {} does not exist: the recording has runs 1 to {}",
            options.reference_run,
            runs.len()
        )));
    }
    let shortest = runs
        .iter()
        .map(|r| r.length_m)
        .fold(f64::INFINITY, f64::min);
    check_band(options.band_m, options.match_step_m, shortest)?;
    let mut sensors = require_magnetometers(&recording, &options.recording)?;
    let calibration = CalibrationFile::load_checked(options.calibration.as_deref(), &sensors)?;
    sensors.sort_by_key(|s| (s.family, s.element));
    let total: u64 = sensors
        .iter()
        .map(|s| recording.message_count(&s.topic()))
        .sum();
    let sig = signatures::parallel_signatures(
        &track,
        &runs,
        &sensors,
        calibration.as_ref(),
        options,
        &mut |n| progress("reading", n, total),
    )?;
    let reference = options.reference_run - 1;
    let mut warnings = sig.warnings(&runs, reference);
    let (exclusions, stretches) = if options.exclude_disturbed {
        exclude::find(&sig, &sensors, &runs, reference, &mut warnings)
    } else {
        Default::default()
    };
    let lengths: Vec<f64> = options
        .lengths_m
        .iter()
        .copied()
        .filter(|&l| {
            let ok = l + options.match_step_m <= shortest;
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
    for family in Family::ALL {
        if !sensors.iter().any(|s| s.family == family) {
            warnings.push(format!(
                "no {family} sensors in the recording: family left out"
            ));
        }
    }
    let matching = estimate::Matching {
        sig: &sig,
        sensors: &sensors,
        runs: &runs,
        reference,
        lengths_m: &lengths,
        positions: options.positions,
        exclusions: &exclusions,
        keep_all_sensors: options.exclude_disturbed,
        causal: options.causal.then_some(options.band_m),
        filter: options.filter,
    };
    let (estimates, all_sensors) = estimate::estimate_all(&matching, &mut |done, parts| {
        progress("matching", done, parts)
    })?;
    let results = accuracy::accuracy_rows(&estimates, &lengths, &options.thresholds_m);
    let exclusion = options.exclude_disturbed.then(|| Exclusion {
        results_all_sensors: accuracy::accuracy_rows(&all_sensors, &lengths, &options.thresholds_m),
        disturbed: exclude::disturbed_rows(
            &estimates,
            &all_sensors,
            &stretches,
            &lengths,
            &options.thresholds_m,
        ),
        stretches,
    });
    let scales = signatures::scale_to_reference(&runs, options);
    let run_reports: Vec<RunReport> = (runs.iter().enumerate())
        .map(|(i, r)| RunReport {
            run: *r,
            duration_s: r.duration_s(),
            mean_speed_mps: r.mean_speed_mps(),
            distance_scale: scales.as_ref().map_or(1.0, |s| s[i]),
        })
        .collect();
    for r in run_reports
        .iter()
        .filter(|r| (r.distance_scale - 1.0).abs() > 0.05)
    {
        warnings.push(format!(
            "run {} measured {:.1} m against the reference's {:.1} m: its distance scaled by {:.3} (another path between the points? --no-scale keeps its own)",
            r.run.number,
            r.run.length_m,
            r.run.length_m * r.distance_scale,
            r.distance_scale
        ));
    }
    let mut report = LocalizeReport {
        runs: run_reports,
        reference_run: options.reference_run,
        results,
        estimates,
        warnings,
        lengths_m: lengths,
        exclusion,
        other_way_runs,
        written: Vec::new(),
    };
    report.written = output::write_outputs(options, &report, &sig, &runs)?;
    Ok(report)
}

/// The matching grid must be a whole number of resampling steps, at most 1 m (the band's
/// shortest periods must still fit it).
fn check_step(step_m: f64) -> Result<()> {
    let steps = step_m / RESAMPLE_STEP_M;
    if !(steps.is_finite()
        && steps >= 0.999
        && (steps - steps.round()).abs() < 1e-6
        && step_m <= 1.0)
    {
        return Err(Error::Input(format!(
            "--match-step {step_m}: give a multiple of the {RESAMPLE_STEP_M} m resampling step, at most 1 m"
        )));
    }
    Ok(())
}

/// The band must hold periods the signature grid can carry (its upper transition below the
/// grid's Nyquist period, twice the step) and that fit the shortest run.
fn check_band((short_m, long_m): (f64, f64), step_m: f64, shortest_run_m: f64) -> Result<()> {
    let finest = 2.0 * step_m * (1.0 + signatures::EDGE_SHARE);
    if !(short_m.is_finite() && long_m.is_finite()) || short_m >= long_m {
        return Err(Error::Input(format!(
            "--band {short_m},{long_m}: give the shortest and the longest period kept, shortest first"
        )));
    }
    if short_m < finest - 1e-9 {
        return Err(Error::Input(format!(
            "--band {short_m},{long_m}: periods under {finest:.2} m cannot be matched on the {step_m} m grid (its filter edge must stay below twice the step)"
        )));
    }
    if long_m > shortest_run_m {
        return Err(Error::Input(format!(
            "--band {short_m},{long_m}: {long_m} m is longer than the shortest run ({shortest_run_m:.1} m)"
        )));
    }
    Ok(())
}

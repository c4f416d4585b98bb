//! `msas-analyze calibrate`: from a recording (and reference poses) to `calibration.json`, a
//! CSV summary, the plots of thesis Figure 3.2 and Table 3.1, and a summary table.

use std::path::PathBuf;

use msas_mcap::metadata::{RecordingInfo, TimeBase, RECORDING_METADATA};

use crate::calibrate::fit::{
    check_poses, fit_ellipsoid, fit_reference, leave_one_out, max_abs, norm_errors, poses_analysis,
    rms, Comparison, Fit, Method, PosesRow, SensorResult,
};
use crate::core::kinds::{Family, SensorId};
use crate::core::samples::{for_each_sample, open_recording, require_magnetometers, Pass};
use crate::error::{Error, Result};

pub mod fit;
mod output;
pub mod poses;

pub use output::table;
pub use poses::{read_poses, Pose};
use poses::{span_text, still_periods};

/// Options of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrateOptions {
    /// The recording.
    pub recording: PathBuf,
    /// Write the calibration even when it makes some sensor worse than uncalibrated.
    pub keep_worse: bool,
    /// What to do when the output (or a file beside it) exists already.
    pub existing: msas_output::Existing,
    /// Reference fluxgate readings (`poses.csv`); without it only the ellipsoid fit works.
    pub reference: Option<PathBuf>,
    /// The method.
    pub method: Method,
    /// Readings averaged per pose.
    pub readings_per_pose: usize,
    /// Field magnitude for the ellipsoid fit, µT; from the data when `None`.
    pub field_ut: Option<f64>,
    /// Random subsets per size in the poses analysis.
    pub draws: usize,
    /// Output `calibration.json`; the CSV and SVG files go beside it.
    pub output: PathBuf,
}

/// The result of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrateReport {
    /// Per sensor.
    pub sensors: Vec<SensorResult>,
    /// Table 3.1.
    pub poses_analysis: Vec<PosesRow>,
    /// The poses used.
    pub poses: Vec<Pose>,
    /// Field magnitude of the ellipsoid fit, µT.
    pub field_ut: f64,
    /// Sensors the calibration made worse (written with `keep_worse` only).
    pub warnings: Vec<String>,
    /// Files written.
    pub written: Vec<PathBuf>,
}

impl CalibrateOptions {
    /// Checks the numbers a caller gives (the command line's `--readings`, `--field-ut`).
    pub fn check(&self) -> Result<()> {
        if self.readings_per_pose == 0 {
            return Err(Error::Input(
                "--readings (readings per pose) must be at least 1".to_owned(),
            ));
        }
        if self.field_ut.is_some_and(|f| !(f.is_finite() && f > 0.0)) {
            return Err(Error::Input(
                "--field-ut (the Earth field) must be a positive number of µT".to_owned(),
            ));
        }
        Ok(())
    }
}

/// Runs a calibration and writes its files.
pub fn run(
    options: &CalibrateOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<CalibrateReport> {
    options.check()?;
    for path in output::files(&options.output) {
        msas_output::check(&path, options.existing)?;
    }
    let mut recording = open_recording(&options.recording)?;
    let sensors = require_magnetometers(&recording, &options.recording)?;
    let total: u64 = sensors
        .iter()
        .map(|s| recording.message_count(&s.topic()))
        .sum();
    let sync_hz = recording
        .array_config()?
        .map(|c| f64::from(c.sync_hz))
        .unwrap_or(200.0);
    let period_s = 1.0 / sync_hz;
    let poses: Vec<Pose> = match &options.reference {
        Some(path) => {
            let info = recording
                .metadata(RECORDING_METADATA)?
                .and_then(|m| RecordingInfo::from_entries(&m));
            if info.is_some_and(|i| i.time_base == TimeBase::Relative) {
                return Err(Error::Input(format!(
                    "{} has no GNSS time (relative time base): the reference poses' Unix times cannot be matched",
                    options.recording.display()
                )));
            }
            read_poses(path)?
        }
        None => {
            if options.method == Method::Reference {
                return Err(Error::Input(
                    "the reference method needs --reference poses.csv (or use --method ellipsoid)"
                        .to_owned(),
                ));
            }
            still_periods(&recording, sensors[0], sync_hz)?
                .into_iter()
                .map(|t| Pose {
                    unix_time_s: t,
                    reference_ut: None,
                })
                .collect()
        }
    };
    // Accumulate N readings around each pose, in one pass over all sensors.
    let half_s = options.readings_per_pose as f64 * period_s / 2.0;
    let windows: Vec<(f64, f64)> = poses
        .iter()
        .map(|p| (p.unix_time_s - half_s, p.unix_time_s + half_s))
        .collect();
    let mut sums = vec![vec![([0.0f64; 3], 0usize); windows.len()]; sensors.len()];
    let pass = Pass {
        sensors: &sensors,
        window_ns: None,
        calibration: None,
        period_ns: (period_s * 1e9) as u64,
    };
    for_each_sample(
        &recording,
        &pass,
        &mut |n| progress(n, total),
        &mut |i, t_ns, m| {
            let t = t_ns as f64 / 1e9;
            let k = windows.partition_point(|w| w.1 <= t);
            if let Some(&(lo, hi)) = windows.get(k) {
                if t >= lo && t < hi {
                    let (s, n) = &mut sums[i][k];
                    for (a, v) in s.iter_mut().zip(m) {
                        *a += v;
                    }
                    *n += 1;
                }
            }
        },
    )?;
    let needed = (options.readings_per_pose / 2).max(1);
    if sums.iter().all(|per| per.iter().all(|(_, n)| *n < needed)) {
        return Err(Error::Data(format!(
            "no reference pose matched the recording: none of the {} poses ({}) falls within its time span",
            poses.len(),
            span_text(&poses)
        )));
    }
    let reference: Vec<Option<[f64; 3]>> = poses.iter().map(|p| p.reference_ut).collect();
    let field_ut = match (options.field_ut, &options.reference) {
        (Some(f), _) => f,
        (None, Some(_)) => {
            let norms: Vec<f64> = reference.iter().flatten().map(|v| norm3(*v)).collect();
            norms.iter().sum::<f64>() / norms.len().max(1) as f64
        }
        (None, None) => median_pni_norm(&sensors, &sums, needed),
    };
    let mut results = Vec::new();
    let mut per_sensor_data = Vec::new();
    for (i, id) in sensors.iter().enumerate() {
        let used: Vec<usize> = (0..poses.len())
            .filter(|&k| sums[i][k].1 >= needed)
            .collect();
        if used.is_empty() {
            return Err(Error::Data(format!(
                "sensor {} has no data at the poses",
                id.key()
            )));
        }
        let means: Vec<[f64; 3]> = used
            .iter()
            .map(|&k| sums[i][k].0.map(|v| v / sums[i][k].1 as f64))
            .collect();
        check_poses(&means).map_err(|e| Error::Data(format!("sensor {}: {e}", id.key())))?;
        let refs: Option<Vec<[f64; 3]>> = used.iter().map(|&k| reference[k]).collect();
        let ref_norms: Vec<f64> = match &refs {
            Some(r) => r.iter().map(|v| norm3(*v)).collect(),
            None => vec![field_ut; means.len()],
        };
        let ellipsoid = match options.method {
            Method::Ellipsoid => Some(
                fit_ellipsoid(&means, field_ut)
                    .map_err(|e| Error::Data(format!("sensor {}: {e}", id.key())))?,
            ),
            Method::Reference => None,
        };
        let before = norm_errors(&Fit::identity(), &means, &ref_norms);
        let mut result = match (&refs, options.method) {
            (Some(r), Method::Reference) | (Some(r), Method::Ellipsoid) => {
                let fit = fit_reference(&means, r)
                    .map_err(|e| Error::Data(format!("sensor {}: {e}", id.key())))?;
                let residuals: Vec<f64> = means
                    .iter()
                    .zip(r)
                    .flat_map(|(m, t)| {
                        let c = fit.apply(*m);
                        (0..3).map(move |k| c[k] - t[k])
                    })
                    .collect();
                let after = norm_errors(&fit, &means, &ref_norms);
                let loo = leave_one_out(&means, r, &ref_norms);
                per_sensor_data.push((*id, means.clone(), r.clone()));
                SensorResult {
                    id: *id,
                    a: fit.a,
                    b: fit.b,
                    method: Method::Reference.name(),
                    poses_used: means.len(),
                    residual_rms_ut: Some(rms(&residuals) * 3f64.sqrt()),
                    norm_error_before_max_ut: max_abs(&before),
                    norm_error_before_rms_ut: rms(&before),
                    norm_error_after_max_ut: max_abs(&after),
                    norm_error_after_rms_ut: rms(&after),
                    leave_one_out_max_ut: loo.map(|l| l.0),
                    leave_one_out_rms_ut: loo.map(|l| l.1),
                    compared_with: None,
                    pose_means_ut: means.clone(),
                    pose_indices: used.clone(),
                }
            }
            (None, _) => {
                let Some(fit) = ellipsoid else {
                    return Err(Error::Input(
                        "the reference method needs reference poses".to_owned(),
                    ));
                };
                let after = norm_errors(&fit, &means, &ref_norms);
                SensorResult {
                    id: *id,
                    a: fit.a,
                    b: fit.b,
                    method: Method::Ellipsoid.name(),
                    poses_used: means.len(),
                    residual_rms_ut: None,
                    norm_error_before_max_ut: max_abs(&before),
                    norm_error_before_rms_ut: rms(&before),
                    norm_error_after_max_ut: max_abs(&after),
                    norm_error_after_rms_ut: rms(&after),
                    leave_one_out_max_ut: None,
                    leave_one_out_rms_ut: None,
                    compared_with: None,
                    pose_means_ut: means.clone(),
                    pose_indices: used.clone(),
                }
            }
        };
        // With a reference and --method ellipsoid the calibration written is the ellipsoid's,
        // and the reference fit of the same poses stands beside it for comparison.
        if let (Some(fit), Some(_)) = (ellipsoid, &refs) {
            let errors = norm_errors(&fit, &means, &ref_norms);
            result.compared_with = Some(Comparison {
                method: Method::Reference.name(),
                a: result.a,
                b: result.b,
                norm_error_max_ut: result.norm_error_after_max_ut,
                norm_error_rms_ut: result.norm_error_after_rms_ut,
            });
            result.a = fit.a;
            result.b = fit.b;
            result.method = Method::Ellipsoid.name();
            result.norm_error_after_max_ut = max_abs(&errors);
            result.norm_error_after_rms_ut = rms(&errors);
        }
        results.push(result);
    }
    let analysis = if per_sensor_data.is_empty() {
        Vec::new()
    } else {
        poses_analysis(&per_sensor_data, options.draws, 1)
    };
    let worse: Vec<String> = results
        .iter()
        .filter(|r| r.norm_error_after_rms_ut > r.norm_error_before_rms_ut)
        .map(|r| {
            format!(
                "{} ({:.3} → {:.3} µT)",
                r.id.key(),
                r.norm_error_before_rms_ut,
                r.norm_error_after_rms_ut
            )
        })
        .collect();
    let mut warnings = Vec::new();
    if !worse.is_empty() {
        let text = format!(
            "the calibration makes the norm error larger than without it for {} of {} sensors: {} \
             (are the reference poses those of this recording?)",
            worse.len(),
            results.len(),
            worse.join(", ")
        );
        if !options.keep_worse {
            return Err(Error::Data(format!(
                "{text}; nothing written (--keep-worse writes it anyway)"
            )));
        }
        warnings.push(text);
    }
    let written = output::write_outputs(options, &results, &analysis, &poses, field_ut)?;
    let mut report = CalibrateReport {
        sensors: results,
        poses_analysis: analysis,
        poses,
        field_ut,
        warnings,
        written,
    };
    output::write_report(options, &mut report)?;
    Ok(report)
}

fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn median_pni_norm(sensors: &[SensorId], sums: &[Vec<([f64; 3], usize)>], needed: usize) -> f64 {
    let family = if sensors.iter().any(|s| s.family == Family::Pni) {
        Family::Pni
    } else {
        Family::Kmx
    };
    let norms: Vec<f64> = sensors
        .iter()
        .zip(sums)
        .filter(|(s, _)| s.family == family)
        .flat_map(|(_, per)| {
            per.iter()
                .filter(|(_, n)| *n >= needed)
                .map(|(s, n)| norm3(s.map(|v| v / *n as f64)))
        })
        .collect();
    crate::core::stats::median(&norms).unwrap_or(48.0)
}

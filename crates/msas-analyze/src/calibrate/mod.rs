//! `msas-analyze calibrate`: from a recording (and reference poses) to `calibration.json`, a
//! CSV summary, the plots of thesis Figure 3.2 and Table 3.1, and a summary table.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use msas_mcap::metadata::{RecordingInfo, TimeBase, RECORDING_METADATA};
use msas_mcap::Recording;
use serde::Serialize;

use crate::calibrate::fit::{
    check_poses, families, fit_ellipsoid, fit_reference, leave_one_out, max_abs, norm_errors,
    poses_analysis, rms, Comparison, Fit, Method, PosesRow, SensorResult,
};
use crate::core::kinds::{Family, SensorId};
use crate::core::plot::{Chart, Style};
use crate::core::samples::{for_each_sample, open_recording, require_magnetometers, Pass};
use crate::error::{Error, Result};

pub mod fit;

/// Options of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrateOptions {
    /// The recording.
    pub recording: PathBuf,
    /// Write the calibration even when it makes some sensor worse than uncalibrated.
    pub force: bool,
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

/// One reference reading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Time of the reading, Unix s.
    pub unix_time_s: f64,
    /// The reference field, µT (absent for still periods found without a reference).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_ut: Option<[f64; 3]>,
}

/// Parses `poses.csv`: header `unix_time_s,x_ut,y_ut,z_ut`, one pose a line.
pub fn read_poses(path: &Path) -> Result<Vec<Pose>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == "unix_time_s,x_ut,y_ut,z_ut" => {}
        _ => {
            return Err(Error::Input(format!(
                "{}: the header must be unix_time_s,x_ut,y_ut,z_ut",
                path.display()
            )))
        }
    }
    let mut poses = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split(',')
            .map(|f| f.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .ok()
            .filter(|v: &Vec<f64>| v.len() == 4 && v.iter().all(|x| x.is_finite()))
            .ok_or_else(|| {
                Error::Input(format!(
                    "{}:{}: expected four numbers, got {line:?}",
                    path.display(),
                    i + 1
                ))
            })?;
        poses.push(Pose {
            unix_time_s: v[0],
            reference_ut: Some([v[1], v[2], v[3]]),
        });
    }
    poses.sort_by(|a, b| a.unix_time_s.total_cmp(&b.unix_time_s));
    Ok(poses)
}

/// Finds still periods from one sensor: 0.1 s block means that change less than a few times
/// the noise for at least a second; returns the centre time of each, Unix s.
fn still_periods(recording: &Recording, probe: SensorId, sync_hz: f64) -> Result<Vec<f64>> {
    let pass = Pass {
        sensors: &[probe],
        window_ns: None,
        calibration: None,
        period_ns: (1e9 / sync_hz) as u64,
    };
    let block = (sync_hz / 10.0).max(1.0) as usize;
    let limit = match probe.family {
        Family::Pni => 0.1,
        Family::Kmx => 0.7,
    };
    let mut blocks: Vec<(f64, [f64; 3])> = Vec::new();
    let mut acc = ([0.0; 3], 0usize, 0.0);
    for_each_sample(recording, &pass, &mut |_| {}, &mut |_, t, m| {
        for (a, v) in acc.0.iter_mut().zip(m) {
            *a += v;
        }
        acc.1 += 1;
        acc.2 += t as f64 / 1e9;
        if acc.1 == block {
            let n = block as f64;
            blocks.push((acc.2 / n, acc.0.map(|v| v / n)));
            acc = ([0.0; 3], 0, 0.0);
        }
    })?;
    let mut periods = Vec::new();
    let mut run_start = 0;
    let still = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt() < limit
    };
    for i in 1..=blocks.len() {
        let ends = i == blocks.len() || !still(&blocks[i - 1].1, &blocks[i].1);
        if ends {
            if i - run_start >= 10 {
                let mid = (blocks[run_start].0 + blocks[i - 1].0) / 2.0;
                periods.push(mid);
            }
            run_start = i;
        }
    }
    Ok(periods)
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
    /// Sensors the calibration made worse (written with `force` only).
    pub warnings: Vec<String>,
    /// Files written.
    pub written: Vec<PathBuf>,
}

#[derive(Serialize)]
struct FileOut<'a> {
    method: &'static str,
    readings_per_pose: usize,
    field_ut: f64,
    poses: &'a [Pose],
    sensors: BTreeMap<String, &'a SensorResult>,
    poses_analysis: &'a [PosesRow],
}

fn sibling(output: &Path, suffix: &str) -> PathBuf {
    let stem = output
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "calibration".to_owned());
    output.with_file_name(format!("{stem}{suffix}"))
}

/// Runs a calibration and writes its files.
pub fn run(
    options: &CalibrateOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<CalibrateReport> {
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
        if !options.force {
            return Err(Error::Data(format!(
                "{text}; nothing written (--force writes it anyway)"
            )));
        }
        warnings.push(text);
    }
    let written = write_outputs(options, &results, &analysis, &poses, field_ut)?;
    Ok(CalibrateReport {
        sensors: results,
        poses_analysis: analysis,
        poses,
        field_ut,
        warnings,
        written,
    })
}

fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn span_text(poses: &[Pose]) -> String {
    match (poses.first(), poses.last()) {
        (Some(a), Some(b)) => format!("Unix {:.1} s to {:.1} s", a.unix_time_s, b.unix_time_s),
        _ => "none".to_owned(),
    }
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

fn write_outputs(
    options: &CalibrateOptions,
    results: &[SensorResult],
    analysis: &[PosesRow],
    poses: &[Pose],
    field_ut: f64,
) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    if let Some(dir) = options
        .output
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let write = |path: &Path, text: &str, written: &mut Vec<PathBuf>| -> Result<()> {
        std::fs::write(path, text).map_err(|e| Error::io(path, e))?;
        written.push(path.to_owned());
        Ok(())
    };
    let file = FileOut {
        method: options.method.name(),
        readings_per_pose: options.readings_per_pose,
        field_ut,
        poses,
        sensors: results.iter().map(|r| (r.id.key(), r)).collect(),
        poses_analysis: analysis,
    };
    let json = serde_json::to_string_pretty(&file)
        .map_err(|e| Error::Data(format!("cannot serialise the calibration: {e}")))?;
    write(&options.output, &(json + "\n"), &mut written)?;

    let mut csv = String::from(
        "sensor,method,poses_used,norm_error_before_max_ut,norm_error_before_rms_ut,norm_error_after_max_ut,norm_error_after_rms_ut,leave_one_out_max_ut,residual_rms_ut\n",
    );
    for r in results {
        let opt = |v: Option<f64>| v.map(|x| format!("{x:.6}")).unwrap_or_default();
        let _ = writeln!(
            csv,
            "{},{},{},{:.6},{:.6},{:.6},{:.6},{},{}",
            r.id.key(),
            r.method,
            r.poses_used,
            r.norm_error_before_max_ut,
            r.norm_error_before_rms_ut,
            r.norm_error_after_max_ut,
            r.norm_error_after_rms_ut,
            opt(r.leave_one_out_max_ut),
            opt(r.residual_rms_ut)
        );
    }
    write(&sibling(&options.output, ".csv"), &csv, &mut written)?;

    // Thesis Figure 3.2: the norm of every sensor over the poses, before and after.
    for (suffix, title, after) in [
        ("-norm-before.svg", "Field norm before calibration", false),
        ("-norm-after.svg", "Field norm after calibration", true),
    ] {
        let mut chart = Chart::new(title, "pose", "|B| (µT)");
        for r in results {
            let fit = if after {
                Fit { a: r.a, b: r.b }
            } else {
                Fit::identity()
            };
            let points = r
                .pose_indices
                .iter()
                .zip(&r.pose_means_ut)
                .map(|(&k, m)| ((k + 1) as f64, norm3(fit.apply(*m))))
                .collect();
            let style = match r.id.family {
                Family::Pni => Style::Line,
                Family::Kmx => Style::Dashed,
            };
            chart = chart.with(r.id.key(), points, style);
        }
        let reference: Vec<(f64, f64)> = poses
            .iter()
            .enumerate()
            .filter_map(|(k, p)| p.reference_ut.map(|v| ((k + 1) as f64, norm3(v))))
            .collect();
        if !reference.is_empty() {
            chart = chart.with("reference", reference, Style::Points);
        }
        write(
            &sibling(&options.output, suffix),
            &chart.to_svg(),
            &mut written,
        )?;
    }
    // Thesis Table 3.1 as a plot: max error against the number of poses.
    if !analysis.is_empty() {
        let mut chart = Chart::new(
            "Max norm error against poses used (random subsets)",
            "poses used",
            "max |norm error| (µT)",
        );
        chart.log_y = true;
        let ids: Vec<SensorId> = results.iter().map(|r| r.id).collect();
        for family in families(&ids) {
            let points = analysis
                .iter()
                .filter_map(|row| {
                    row.max_error_ut
                        .get(family.name())
                        .map(|e| (row.poses as f64, *e))
                })
                .collect();
            chart = chart.with(family.name(), points, Style::Line);
        }
        write(
            &sibling(&options.output, "-poses.svg"),
            &chart.to_svg(),
            &mut written,
        )?;
    }
    Ok(written)
}

/// The summary table printed at the end.
pub fn table(report: &CalibrateReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<9} {:<10} {:>5}  {:>10} {:>10}  {:>10} {:>10}  {:>10}",
        "sensor",
        "method",
        "poses",
        "before max",
        "before rms",
        "after max",
        "after rms",
        "LOO max"
    );
    let _ = writeln!(out, "{}", "-".repeat(84));
    for r in &report.sensors {
        let loo = r
            .leave_one_out_max_ut
            .map(|v| format!("{v:>10.3}"))
            .unwrap_or_else(|| format!("{:>10}", "-"));
        let _ = writeln!(
            out,
            "{:<9} {:<10} {:>5}  {:>10.3} {:>10.3}  {:>10.3} {:>10.3}  {loo}",
            r.id.key(),
            r.method,
            r.poses_used,
            r.norm_error_before_max_ut,
            r.norm_error_before_rms_ut,
            r.norm_error_after_max_ut,
            r.norm_error_after_rms_ut
        );
    }
    let _ = writeln!(out, "(norm errors in µT; LOO = leave one pose out)");
    let compared: Vec<&SensorResult> = report
        .sensors
        .iter()
        .filter(|r| r.compared_with.is_some())
        .collect();
    if !compared.is_empty() {
        let _ = writeln!(
            out,
            "\nellipsoid (no reference) against the reference fit, after calibration:"
        );
        let _ = writeln!(
            out,
            "{:<9} {:>14} {:>14}",
            "sensor", "ellipsoid max", "reference max"
        );
        for r in compared {
            if let Some(c) = &r.compared_with {
                let _ = writeln!(
                    out,
                    "{:<9} {:>14.3} {:>14.3}",
                    r.id.key(),
                    r.norm_error_after_max_ut,
                    c.norm_error_max_ut
                );
            }
        }
    }
    if !report.poses_analysis.is_empty() {
        let _ = writeln!(
            out,
            "\nmax norm error against poses used (thesis Table 3.1):"
        );
        let fams: Vec<&String> = report.poses_analysis[0].max_error_ut.keys().collect();
        let _ = writeln!(
            out,
            "{:>6} {}",
            "poses",
            fams.iter().map(|f| format!("{f:>10}")).collect::<String>()
        );
        for row in &report.poses_analysis {
            let shown = [3, 4, 5, 11, 14, 34, 41, 42].contains(&row.poses)
                || row.poses == report.poses_analysis.last().map_or(0, |r| r.poses);
            if shown {
                let _ = writeln!(
                    out,
                    "{:>6} {}",
                    row.poses,
                    fams.iter()
                        .map(|f| format!(
                            "{:>10.3}",
                            row.max_error_ut.get(*f).copied().unwrap_or(f64::NAN)
                        ))
                        .collect::<String>()
                );
            }
        }
    }
    out
}

//! The calibration's files (`calibration.json`, the per-sensor CSV, the figures of thesis
//! Figure 3.2 and Table 3.1) and its table on the terminal.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use msas_output::StagedFile;
use serde::Serialize;

use super::fit::{families, Fit, PosesRow, SensorResult};
use super::{norm3, CalibrateOptions, CalibrateReport, Pose};
use crate::core::csv::Table;
use crate::core::kinds::{Family, SensorId};
use crate::core::plot::{small_multiples, Chart, Style};
use crate::core::report::{Figure, Report};
use crate::error::{Error, Result};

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

/// Every file a calibration writes: OUTPUT and beside it the CSV, the figures and the report.
pub(super) fn files(output: &Path) -> Vec<PathBuf> {
    let mut files = vec![output.to_owned()];
    for suffix in [
        ".csv",
        "-norm-before.svg",
        "-norm-after.svg",
        "-poses.svg",
        "-report.html",
    ] {
        files.push(sibling(output, suffix));
    }
    files
}

/// Writes the calibration and the files beside it, each under a temporary name until all are
/// written; the calibration itself is put in place last.
pub(super) fn write_outputs(
    options: &CalibrateOptions,
    results: &[SensorResult],
    analysis: &[PosesRow],
    poses: &[Pose],
    field_ut: f64,
) -> Result<Vec<PathBuf>> {
    let mut written: Vec<StagedFile> = Vec::new();
    let write = |path: &Path, text: &str, written: &mut Vec<StagedFile>| -> Result<()> {
        let staged = StagedFile::new(path, options.existing)?;
        staged.write(text)?;
        written.push(staged);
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

    let mut csv = Table::new([
        "sensor",
        "method",
        "poses_used",
        "norm_error_before_max_ut",
        "norm_error_before_rms_ut",
        "norm_error_after_max_ut",
        "norm_error_after_rms_ut",
        "leave_one_out_max_ut",
        "residual_rms_ut",
    ])?;
    for r in results {
        let opt = |v: Option<f64>| v.map(|x| format!("{x:.6}")).unwrap_or_default();
        csv.row([
            r.id.key(),
            r.method.to_string(),
            r.poses_used.to_string(),
            format!("{:.6}", r.norm_error_before_max_ut),
            format!("{:.6}", r.norm_error_before_rms_ut),
            format!("{:.6}", r.norm_error_after_max_ut),
            format!("{:.6}", r.norm_error_after_rms_ut),
            opt(r.leave_one_out_max_ut),
            opt(r.residual_rms_ut),
        ])?;
    }
    let csv = csv.finish()?;
    write(&sibling(&options.output, ".csv"), &csv, &mut written)?;

    // Thesis Figure 3.2: the norm of every sensor over the poses, before and after, one
    // panel per element (its PNI, its KMX and the reference), so that no line hides another.
    let reference: Vec<(f64, f64)> = poses
        .iter()
        .enumerate()
        .filter_map(|(k, p)| p.reference_ut.map(|v| ((k + 1) as f64, norm3(v))))
        .collect();
    let mut elements: Vec<u8> = results.iter().map(|r| r.id.element).collect();
    elements.sort_unstable();
    elements.dedup();
    for (suffix, title, after) in [
        ("-norm-before.svg", "Field norm before calibration", false),
        ("-norm-after.svg", "Field norm after calibration", true),
    ] {
        let mut panels: Vec<Chart> = elements
            .iter()
            .map(|&element| {
                let mut chart = Chart::new(format!("element {element}"), "pose", "|B| (µT)");
                for r in results.iter().filter(|r| r.id.element == element) {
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
                    chart = chart.with(r.id.family.name(), points, style);
                }
                if !reference.is_empty() {
                    chart = chart.with("reference", reference.clone(), Style::Points);
                }
                chart
            })
            .collect();
        // One scale for every panel, so that a sensor far off shows as far off.
        let values = panels
            .iter()
            .flat_map(|c| c.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)))
            .filter(|v| v.is_finite());
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        if lo < hi {
            let margin = 0.05 * (hi - lo);
            for panel in &mut panels {
                panel.y_range = Some((lo - margin, hi + margin));
            }
        }
        write(
            &sibling(&options.output, suffix),
            &small_multiples(title, &panels, 2),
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
    // The calibration (the first staged) last: once it is there, so is everything beside it.
    let mut paths = Vec::new();
    let mut staged = written.into_iter();
    let calibration = staged.next();
    for file in staged.chain(calibration) {
        paths.push(file.target().to_owned());
        file.commit()?;
    }
    paths.rotate_right(1);
    Ok(paths)
}

/// Writes `STEM-report.html` beside the calibration: the settings, the table, the warnings,
/// the figures written and links to the other files; adds it to `report.written`.
pub(super) fn write_report(options: &CalibrateOptions, report: &mut CalibrateReport) -> Result<()> {
    let mut figures = Vec::new();
    let mut files = Vec::new();
    for path in &report.written {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if path.extension().is_some_and(|e| e == "svg") {
            let svg = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
            let caption = if name.ends_with("-norm-before.svg") {
                "Thesis Figure 3.2 (left): the field norm of every sensor over the poses, before calibration"
            } else if name.ends_with("-norm-after.svg") {
                "Thesis Figure 3.2 (right): the same after calibration"
            } else {
                "Thesis Table 3.1 as a plot: the largest norm error against the number of poses used"
            };
            figures.push(Figure {
                file: name,
                svg,
                caption: caption.to_owned(),
            });
        } else {
            files.push(name);
        }
    }
    let page = Report {
        title: "Calibration".to_owned(),
        settings: vec![
            (
                "recording".to_owned(),
                options.recording.display().to_string(),
            ),
            ("method".to_owned(), options.method.name().to_owned()),
            (
                "reference".to_owned(),
                options
                    .reference
                    .as_ref()
                    .map_or("none (still periods)".to_owned(), |p| {
                        p.display().to_string()
                    }),
            ),
            (
                "readings per pose".to_owned(),
                options.readings_per_pose.to_string(),
            ),
            ("field".to_owned(), format!("{:.2} µT", report.field_ut)),
        ],
        table: table(report),
        warnings: report.warnings.clone(),
        figures,
        files,
    };
    let path = sibling(&options.output, "-report.html");
    let staged = StagedFile::new(&path, options.existing)?;
    staged.write(page.to_html())?;
    staged.commit()?;
    report.written.push(path);
    Ok(())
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

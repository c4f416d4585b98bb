//! The benchmark's files (`localization.json`/`.csv`, `estimates.csv`, `runs.csv`,
//! `disturbed.csv`) and its tables on the terminal.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde::Serialize;

use super::accuracy::{accuracy, headline_length};
use super::runs::{LatLon, Run};
use super::signatures::Signatures;
use super::{
    DisturbedRow, DisturbedStretch, Exclusion, LocalizeOptions, LocalizeReport, ResultRow,
    RunReport, RESAMPLE_STEP_M,
};
use crate::core::csv::Table;
use crate::core::kinds::{Family, Method};
use crate::error::{Error, Result};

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
    causal: bool,
    component: String,
    calibration: Option<String>,
}

pub(super) fn write_outputs(
    options: &LocalizeOptions,
    report: &LocalizeReport,
    signatures: &Signatures,
    runs: &[Run],
) -> Result<Vec<PathBuf>> {
    let mut out = crate::core::output::OutputDir::create(&options.output, options.existing)?;
    if let Some(format) = options.export {
        write_signatures(&mut out, options, format, signatures, runs)?;
    }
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
            match_step_m: signatures.step_m,
            causal: options.causal,
            component: options.component.name().to_owned(),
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
    let mut csv = Table::new([
        "family",
        "method",
        "length_m",
        "threshold_m",
        "accuracy",
        "estimates",
    ])?;
    for r in &report.results {
        csv.row([
            r.family.to_string(),
            r.method.to_string(),
            r.length_m.to_string(),
            r.threshold_m.to_string(),
            format!("{:.6}", r.accuracy),
            r.estimates.to_string(),
        ])?;
    }
    out.write("localization.csv", &csv.finish()?)?;
    let mut est = Table::new([
        "family",
        "method",
        "sensor",
        "length_m",
        "run",
        "true_m",
        "estimate_m",
        "error_m",
        "confidence",
    ])?;
    // Rounded, then printed shortest: the exact fixed-precision formatter is several times
    // slower, and these files have hundreds of thousands of rows.
    let r1 = |v: f64| ((v * 10.0).round() / 10.0).to_string();
    for e in &report.estimates {
        est.row([
            e.family.to_string(),
            e.method.to_string(),
            e.sensor.to_string(),
            e.length_m.to_string(),
            e.run.to_string(),
            r1(e.true_m),
            r1(e.estimate_m),
            r1(e.error_m),
            ((e.confidence * 1e4).round() / 1e4).to_string(),
        ])?;
    }
    out.write("estimates.csv", &est.finish()?)?;
    let mut runs_csv = Table::new([
        "run",
        "start_unix_s",
        "end_unix_s",
        "length_m",
        "duration_s",
        "mean_speed_mps",
        "distance_scale",
    ])?;
    for r in &report.runs {
        runs_csv.row([
            r.run.number.to_string(),
            format!("{:.3}", r.run.start_ns as f64 / 1e9),
            format!("{:.3}", r.run.end_ns as f64 / 1e9),
            format!("{:.2}", r.run.length_m),
            format!("{:.2}", r.duration_s),
            format!("{:.3}", r.mean_speed_mps),
            format!("{:.5}", r.distance_scale),
        ])?;
    }
    out.write("runs.csv", &runs_csv.finish()?)?;
    if let Some(x) = &report.exclusion {
        let mut csv = Table::new([
            "family",
            "run",
            "from_m",
            "to_m",
            "nearest_element",
            "side",
            "dropped",
            "peak_ratio",
            "coherence",
        ])?;
        for s in &x.stretches {
            csv.row([
                s.family.to_string(),
                s.run.to_string(),
                format!("{:.1}", s.from_m),
                format!("{:.1}", s.to_m),
                s.nearest_element.to_string(),
                s.side.name().to_owned(),
                s.dropped.join(" "),
                format!("{:.2}", s.peak_ratio),
                format!("{:.3}", s.coherence),
            ])?;
        }
        out.write("disturbed.csv", &csv.finish()?)?;
    }
    for (name, svg) in super::plots::plots(report, options) {
        out.figure(&name, &svg, &caption(&name))?;
    }
    let settings = vec![
        (
            "recording".to_owned(),
            options.recording.display().to_string(),
        ),
        (
            "start, end".to_owned(),
            format!(
                "{} {}, {} {}",
                options.start.lat, options.start.lon, options.end.lat, options.end.lon
            ),
        ),
        ("radius".to_owned(), format!("{} m", options.radius_m)),
        (
            "reference run".to_owned(),
            options.reference_run.to_string(),
        ),
        (
            "signature lengths".to_owned(),
            format!("{:?} m", report.lengths_m),
        ),
        (
            "error thresholds".to_owned(),
            format!("{:?} m", options.thresholds_m),
        ),
        (
            "band".to_owned(),
            format!("{}–{} m", options.band_m.0, options.band_m.1),
        ),
        (
            "positions per run".to_owned(),
            options.positions.to_string(),
        ),
        ("signature".to_owned(), options.component.name().to_owned()),
        (
            "calibration".to_owned(),
            options
                .calibration
                .as_ref()
                .map_or("none".to_owned(), |p| p.display().to_string()),
        ),
        (
            "exclude disturbed".to_owned(),
            options.exclude_disturbed.to_string(),
        ),
    ];
    out.report(
        "Localization benchmark",
        settings,
        table(report, &options.thresholds_m),
        &report.warnings,
    )?;
    out.finish()
}

/// What a figure shows and the thesis figure it corresponds to.
fn caption(name: &str) -> String {
    let what = if name.starts_with("error-along-route") {
        "Thesis Figure 4.4: the error of every fused estimate along the route"
    } else if name.starts_with("accuracy-vs-length") {
        "Thesis Figure 4.5: the share of estimates within the threshold against signature length"
    } else if name.starts_with("accuracy-vs-threshold") {
        "Thesis Figure 4.6: the share of estimates within each error threshold"
    } else if name.starts_with("pni-vs-kmx") {
        "Thesis Figures 4.7 and 4.8: PNI against KMX with the L1 methods"
    } else {
        "Figure"
    };
    what.to_owned()
}

/// The `signatures` table (CONTRACT §10): every run's band-passed signature of every sensor
/// on the matching grid, as the estimates matched it.
fn write_signatures(
    out: &mut crate::core::output::OutputDir,
    options: &LocalizeOptions,
    format: msas_table::Format,
    signatures: &Signatures,
    runs: &[Run],
) -> Result<()> {
    use msas_table::{Column, Kind, Value};
    let columns = [
        Column::new("run", Kind::U32),
        Column::new("family", Kind::Str),
        Column::new("element", Kind::U8),
        Column::new("distance_m", Kind::F64),
        Column::new("value_ut", Kind::F64),
    ];
    out.table(
        "signatures",
        &options.recording,
        format,
        &columns,
        |table| {
            for (r, run) in runs.iter().enumerate() {
                for (i, sensor) in signatures.sensors.iter().enumerate() {
                    for (k, v) in signatures.per_run[r][i].iter().enumerate() {
                        table.append(&[
                            Value::U32(run.number as u32),
                            Value::Str(sensor.family.name()),
                            Value::U8(sensor.element),
                            Value::F64(k as f64 * signatures.step_m),
                            Value::F64(*v),
                        ])?;
                    }
                }
            }
            Ok(())
        },
    )
}

/// The summary tables printed at the end: accuracy (%) by method and length, per family and
/// threshold.
pub fn table(report: &LocalizeReport, thresholds: &[f64]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:>4} {:>9} {:>9} {:>10} {:>7}",
        "run", "length m", "time s", "speed m/s", "scale"
    );
    for r in &report.runs {
        let marker = if r.run.number == report.reference_run {
            " (reference)"
        } else {
            ""
        };
        let _ = writeln!(
            out,
            "{:>4} {:>9.1} {:>9.1} {:>10.2} {:>7.4}{marker}",
            r.run.number, r.run.length_m, r.duration_s, r.mean_speed_mps, r.distance_scale
        );
    }
    let _ = writeln!(
        out,
        "{} runs from --start to --end; {} the other way not benchmarked{}",
        report.runs.len(),
        report.other_way_runs,
        if report.other_way_runs > 0 {
            " (swap --start and --end for those)"
        } else {
            ""
        }
    );
    for family in Family::ALL {
        for &threshold in thresholds {
            if !report.results.iter().any(|r| r.family == family) {
                continue;
            }
            let _ = writeln!(
                out,
                "\n{} accuracy within {threshold} m (% of estimates):",
                family.name().to_uppercase()
            );
            let _ = write!(out, "{:<13}", "length (m)");
            for l in &report.lengths_m {
                let _ = write!(out, "{l:>6}");
            }
            out.push('\n');
            for method in Method::ALL {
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
            s.side.name(),
            s.nearest_element,
            s.dropped.len()
        );
    }
    let Some(&threshold) = thresholds.first() else {
        return out;
    };
    let length = headline_length(&report.lengths_m);
    for family in Family::ALL {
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
            family.name().to_uppercase()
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

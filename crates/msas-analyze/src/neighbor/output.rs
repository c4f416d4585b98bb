//! The neighbouring-train analysis's files (`neighbor-train.json`, the CSVs, the figures of
//! thesis Figures 5.2-5.8) and its table on the terminal.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde::Serialize;

use super::stream::Kept;
use super::{NeighborOptions, NeighborReport, Transit};
use crate::core::csv::Table;
use crate::core::kinds::{SensorId, Side};
use crate::core::plot::{Chart, Style};
use crate::error::{Error, Result};

#[derive(Serialize)]
struct FileOut<'a> {
    axis: &'static str,
    traction_hz: f64,
    elements: &'a [u8],
    transits: &'a [Transit],
    noise_floor_ut: std::collections::BTreeMap<&'a str, f64>,
    traction_current_ut: std::collections::BTreeMap<&'a str, f64>,
    incoherent_rejected: usize,
}

#[allow(clippy::too_many_arguments)]
pub(super) fn write_outputs(
    options: &NeighborOptions,
    report: &NeighborReport,
    sensors: &[SensorId],
    members: &[usize],
    kept: &[Kept],
    stretches: &[(usize, Vec<Vec<f64>>)],
    fs: f64,
    t0: f64,
) -> Result<Vec<PathBuf>> {
    let mut out = crate::core::output::OutputDir::create(&options.output, options.existing)?;
    let file = FileOut {
        axis: options.axis.name(),
        traction_hz: report.traction_hz,
        elements: &report.elements,
        transits: &report.transits,
        noise_floor_ut: report.noise_floor_ut.iter().copied().collect(),
        traction_current_ut: report.traction_ut.iter().copied().collect(),
        incoherent_rejected: report.incoherent_rejected,
    };
    let json = serde_json::to_string_pretty(&file).map_err(|e| Error::Data(e.to_string()))?;
    out.write("neighbor-train.json", &(json + "\n"))?;
    if let Some(format) = options.export {
        let data = FigureData {
            sensors,
            members,
            kept,
            stretches,
            fs,
            t0,
        };
        data.write(&mut out, &options.recording, format)?;
    }
    let mut csv = Table::new([
        "transit",
        "start_unix_s",
        "end_unix_s",
        "nearest_element",
        "side",
        "element",
        "peak_ut",
        "normalized",
    ])?;
    for (n, t) in report.transits.iter().enumerate() {
        for (j, e) in report.elements.iter().enumerate() {
            csv.row([
                (n + 1).to_string(),
                format!("{:.2}", t.start_unix_s),
                format!("{:.2}", t.end_unix_s),
                t.nearest_element.to_string(),
                t.side.to_string(),
                e.to_string(),
                format!("{:.6}", t.peak_ut[j]),
                format!("{:.6}", t.normalized[j]),
            ])?;
        }
    }
    let csv = csv.finish()?;
    out.write("transits.csv", &csv)?;
    // Figure 5.2: the unfiltered norm with the transit windows. Each sensor's norm sits
    // 50-70 µT apart from the others' (its own offsets and the steel around it), so the
    // 1-2 µT of a transit vanish on one axis holding them all: each is drawn as its
    // deviation from its own moving median, which a transit of seconds does not move.
    let mut chart = Chart::new(
        format!(
            "Unfiltered field norm (1 s means) less its {}-s moving median, and transits",
            2 * NORM_MEDIAN_HALF_S + 1
        ),
        crate::core::time::since_start(t0),
        "|B| − moving median (µT)",
    );
    for &i in members {
        let points: Vec<(f64, f64)> = kept[i]
            .norm_per_s
            .iter()
            .enumerate()
            .filter(|(_, (_, c))| *c > 0)
            .map(|(s, (sum, c))| (s as f64, sum / f64::from(*c)))
            .collect();
        chart = chart.with(
            sensors[i].key(),
            less_moving_median(&points, NORM_MEDIAN_HALF_S),
            Style::Line,
        );
    }
    shade_transits(&mut chart, report, t0);
    out.figure(
        "norm-unfiltered.svg",
        &chart.to_svg(),
        "Thesis Figure 5.2: the unfiltered field norm (each sensor less its moving median), transits shaded",
    )?;
    // Beside Figure 5.2, what finds the transits: the filtered axis's moving RMS of the
    // detection family (its largest each second), on its own axis, transits shaded.
    let step = super::detect_step(fs);
    let per_s = (fs as usize / step).max(1);
    let mut chart = Chart::new(
        format!(
            "Filtered {} axis, moving RMS over 0.5 s (largest each second), and transits",
            report.axis
        ),
        crate::core::time::since_start(t0),
        "RMS (µT)",
    );
    for &i in members {
        // The first and last 10 s hold the filters' transients, which the detector does
        // not search either.
        let seconds = kept[i].rms_detect.len().div_ceil(per_s);
        let points = (kept[i].rms_detect.chunks(per_s).enumerate())
            .filter(|(s, _)| *s >= SETTLE_S && s + SETTLE_S < seconds)
            .map(|(s, c)| (s as f64, c.iter().copied().fold(f64::NAN, f64::max)))
            .collect();
        chart = chart.with(sensors[i].key(), points, Style::Line);
    }
    shade_transits(&mut chart, report, t0);
    out.figure(
        "detection.svg",
        &chart.to_svg(),
        "The signal the transits are found in: each element's filtered axis, its moving RMS",
    )?;
    // Figures 5.3 and 5.4: spectra of the nearest element of the first transit (or the last).
    let probe = report
        .transits
        .first()
        .and_then(|t| {
            members
                .iter()
                .copied()
                .find(|&i| sensors[i].element == t.nearest_element)
        })
        .unwrap_or(*members.last().unwrap_or(&0));
    for (name, (f, psd), title) in [
        (
            "spectrum-before.svg",
            &kept[probe].raw_spectrum,
            "before filtering",
        ),
        (
            "spectrum-after.svg",
            &kept[probe].filtered_spectrum,
            "after filtering",
        ),
    ] {
        let mut chart = Chart::new(
            format!("{} axis spectrum {title}", sensors[probe].key()),
            "frequency (Hz, logarithmic)",
            "PSD (µT²/Hz)",
        );
        chart.log_y = true;
        chart.log_x = true;
        // Eight decades below the peak: what the filters remove leaves the plot at the
        // bottom instead of lying on an artificial floor.
        let peak = psd.iter().copied().fold(0.0f64, f64::max).max(1e-30);
        chart.y_range = Some((peak * 1e-8, peak * 3.0));
        let points = f.iter().copied().zip(psd.iter().copied()).skip(1).collect();
        chart = chart.with("", points, Style::Line);
        let caption = if name.contains("before") {
            "Thesis Figure 5.3: the spectrum of the analysed axis before filtering"
        } else {
            "Thesis Figure 5.4: the spectrum after the filter chain"
        };
        out.figure(name, &chart.to_svg(), caption)?;
    }
    // Figure 5.5: the filtered axis of every element during each transit.
    for (n, (start, filtered)) in stretches.iter().enumerate() {
        let mut chart = Chart::new(
            format!("Transit {} (filtered)", n + 1),
            crate::core::time::since_start(t0),
            "µT",
        );
        for (&i, y) in members.iter().zip(filtered) {
            let points = (0..y.len())
                .step_by(4)
                .map(|k| ((start + k) as f64 / fs, y[k]))
                .collect();
            chart = chart.with(sensors[i].key(), points, Style::Line);
        }
        out.figure(
            &format!("transit-{}.svg", n + 1),
            &chart.to_svg(),
            &format!(
                "Thesis Figure 5.5: the filtered axis of every element during transit {}",
                n + 1
            ),
        )?;
    }
    // Figures 5.7 and 5.8: peak and normalised decay across the array.
    for (name, title, normalized) in [
        ("peaks.svg", "Peak disturbance per element", false),
        (
            "decay.svg",
            "Disturbance normalised to the nearest element",
            true,
        ),
    ] {
        let mut chart = Chart::new(
            title,
            "element",
            if normalized {
                "share of the nearest"
            } else {
                "µT"
            },
        );
        for (n, t) in report.transits.iter().enumerate() {
            let values = if normalized {
                &t.normalized
            } else {
                &t.peak_ut
            };
            let points = report
                .elements
                .iter()
                .zip(values)
                .map(|(e, v)| (f64::from(*e), *v))
                .collect();
            chart = chart.with(format!("transit {}", n + 1), points, Style::Line);
        }
        let caption = if normalized {
            "Thesis Figure 5.8: the disturbance across the array, normalised to the nearest element"
        } else {
            "Thesis Figure 5.7: the peak disturbance of every element"
        };
        out.figure(name, &chart.to_svg(), caption)?;
    }
    let settings = vec![
        (
            "recording".to_owned(),
            options.recording.display().to_string(),
        ),
        ("axis".to_owned(), options.axis.name().to_owned()),
        (
            "traction current".to_owned(),
            format!("{} Hz", report.traction_hz),
        ),
        (
            "calibration".to_owned(),
            options
                .calibration
                .as_ref()
                .map_or("none".to_owned(), |p| p.display().to_string()),
        ),
    ];
    out.report(
        "Neighbouring trains",
        settings,
        table(report),
        &report.warnings,
    )?;
    out.finish()
}

/// The transits as shaded stretches of a time chart (seconds since `t0`) with a legend
/// entry, not unlabelled lines.
fn shade_transits(chart: &mut Chart, report: &NeighborReport, t0: f64) {
    chart.bands = (report.transits.iter())
        .map(|t| (t.start_unix_s - t0, t.end_unix_s - t0))
        .collect();
    chart.bands_label = "transit".to_owned();
}

/// Seconds at either end of the detection figure left out: the filters' transients.
const SETTLE_S: usize = 10;

/// Half the window of Figure 5.2's moving median, s: a transit lasts 2-20 s.
const NORM_MEDIAN_HALF_S: usize = 30;

/// Each point less the median of the points within `half` places either side.
fn less_moving_median(points: &[(f64, f64)], half: usize) -> Vec<(f64, f64)> {
    let mut window = Vec::with_capacity(2 * half + 1);
    (0..points.len())
        .map(|k| {
            window.clear();
            let (lo, hi) = (k.saturating_sub(half), (k + half + 1).min(points.len()));
            window.extend(points[lo..hi].iter().map(|p| p.1));
            window.sort_by(f64::total_cmp);
            let median = window[window.len() / 2];
            (points[k].0, points[k].1 - median)
        })
        .collect()
}

/// The data behind the figures, as tables (CONTRACT §10).
struct FigureData<'a> {
    sensors: &'a [SensorId],
    members: &'a [usize],
    kept: &'a [Kept],
    stretches: &'a [(usize, Vec<Vec<f64>>)],
    fs: f64,
    t0: f64,
}

impl FigureData<'_> {
    /// `norm` (Figure 5.2: every sensor's field norm, 1 s means), `spectra` (Figures 5.3 and
    /// 5.4: every sensor's Welch spectrum of the axis before and after the filters) and
    /// `filtered` (Figure 5.5: the filtered axis of the detection family during each transit,
    /// every sample).
    fn write(
        &self,
        out: &mut crate::core::output::OutputDir,
        recording: &std::path::Path,
        format: msas_table::Format,
    ) -> Result<()> {
        use msas_table::{Column, Kind, Value};
        let sensor_columns = || {
            vec![
                Column::new("family", Kind::Str),
                Column::new("element", Kind::U8),
            ]
        };
        let mut columns = sensor_columns();
        columns.extend([
            Column::new("unix_s", Kind::F64),
            Column::new("norm_ut", Kind::F64),
            Column::new("samples", Kind::U32),
        ]);
        out.table("norm", recording, format, &columns, |table| {
            for (sensor, kept) in self.sensors.iter().zip(self.kept) {
                for (s, (sum, count)) in kept.norm_per_s.iter().enumerate() {
                    if *count > 0 {
                        table.append(&[
                            Value::Str(sensor.family.name()),
                            Value::U8(sensor.element),
                            Value::F64(self.t0 + s as f64),
                            Value::F64(sum / f64::from(*count)),
                            Value::U32(*count),
                        ])?;
                    }
                }
            }
            Ok(())
        })?;
        let mut columns = sensor_columns();
        columns.extend([
            Column::new("stage", Kind::Str),
            Column::new("frequency_hz", Kind::F64),
            Column::new("psd_ut2_per_hz", Kind::F64),
        ]);
        out.table("spectra", recording, format, &columns, |table| {
            for (sensor, kept) in self.sensors.iter().zip(self.kept) {
                for (stage, (f, psd)) in [
                    ("before", &kept.raw_spectrum),
                    ("after", &kept.filtered_spectrum),
                ] {
                    for (f, p) in f.iter().zip(psd) {
                        table.append(&[
                            Value::Str(sensor.family.name()),
                            Value::U8(sensor.element),
                            Value::Str(stage),
                            Value::F64(*f),
                            Value::F64(*p),
                        ])?;
                    }
                }
            }
            Ok(())
        })?;
        let mut columns = vec![Column::new("transit", Kind::U32)];
        columns.extend(sensor_columns());
        columns.extend([
            Column::new("unix_s", Kind::F64),
            Column::new("filtered_ut", Kind::F64),
        ]);
        out.table("filtered", recording, format, &columns, |table| {
            for (n, (start, filtered)) in self.stretches.iter().enumerate() {
                for (&i, y) in self.members.iter().zip(filtered) {
                    for (k, v) in y.iter().enumerate() {
                        table.append(&[
                            Value::U32(n as u32 + 1),
                            Value::Str(self.sensors[i].family.name()),
                            Value::U8(self.sensors[i].element),
                            Value::F64(self.t0 + (start + k) as f64 / self.fs),
                            Value::F64(*v),
                        ])?;
                    }
                }
            }
            Ok(())
        })
    }
}

/// The summary printed at the end.
pub fn table(report: &NeighborReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "transits, start in {} (transits.csv: Unix seconds)",
        crate::core::time::since_start(report.start_unix_s)
    );
    let _ = writeln!(
        out,
        "{:>3} {:>12} {:>8} {:>6} {:>8} {:>10} {:>9}",
        "#", "start (s)", "length", "side", "nearest", "peak µT", "far/near"
    );
    for (n, t) in report.transits.iter().enumerate() {
        let near = t.peak_ut.iter().fold(0.0f64, |m, v| m.max(*v));
        let far = if t.side == Side::Right {
            t.normalized.first()
        } else {
            t.normalized.last()
        };
        let _ = writeln!(
            out,
            "{:>3} {:>12.1} {:>7.1}s {:>6} {:>8} {:>10.3} {:>9.3}",
            n + 1,
            t.start_unix_s - report.start_unix_s,
            t.end_unix_s - t.start_unix_s,
            t.side,
            t.nearest_element,
            near,
            far.copied().unwrap_or(f64::NAN)
        );
    }
    for (family, v) in &report.noise_floor_ut {
        let _ = writeln!(
            out,
            "noise floor {family}: {v:.4} µT on the {} axis (filtered, outside transits)",
            report.axis
        );
    }
    for (family, v) in &report.traction_ut {
        let _ = writeln!(
            out,
            "traction current {family}: {v:.3} µT RMS on the {} axis at {} Hz and harmonics (unfiltered; the other axes carry their own)",
            report.axis,
            report.traction_hz
        );
    }
    if report.incoherent_rejected > 0 {
        let _ = writeln!(
            out,
            "{} disturbed stretches were not array-coherent (currents) and not counted",
            report.incoherent_rejected
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_transit_of_seconds_stands_out_of_its_moving_median_and_the_level_does_not() {
        // 60 µT with a slow drift, and a 1.5 µT transit of 5 s at 100-104 s.
        let points: Vec<(f64, f64)> = (0..200)
            .map(|s| {
                let t = f64::from(s);
                let transit = if (100..105).contains(&s) { 1.5 } else { 0.0 };
                (t, 60.0 + 0.01 * t + transit)
            })
            .collect();
        let d = less_moving_median(&points, NORM_MEDIAN_HALF_S);
        assert_eq!(d.len(), points.len());
        assert!((d[102].1 - 1.5).abs() < 0.05, "{:?}", d[102]);
        assert!(d[50].1.abs() < 0.05 && d[150].1.abs() < 0.05);
        assert_eq!(d[102].0, 102.0);
    }
}

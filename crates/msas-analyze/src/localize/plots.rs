//! The benchmark's figures (thesis Figures 4.4-4.8) as SVG.

use super::accuracy::{accuracy, headline_length};
use super::{LocalizeOptions, LocalizeReport};
use crate::core::kinds::{Family, Method};
use crate::core::plot::{small_multiples, Chart, Style};

/// The error axis of the error-along-route figure, ± m.
const ERROR_AXIS_M: f64 = 10.0;

pub(super) fn plots(report: &LocalizeReport, options: &LocalizeOptions) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let families: Vec<Family> = Family::ALL
        .into_iter()
        .filter(|f| report.results.iter().any(|r| r.family == *f))
        .collect();
    let l25 = headline_length(&report.lengths_m);
    for (&family, (kind, l1)) in families
        .iter()
        .flat_map(|f| [(f, ("l1", true)), (f, ("xcorr", false))])
    {
        // Figure 4.4: error along the route; the L1 methods and the correlations each a
        // figure of their own, and in it each method a panel of its own on one scale
        // (several point clouds on one axis hide one another).
        let title = format!(
            "{} localization error along the route, {l25} m signatures, {} methods",
            family.name().to_uppercase(),
            if l1 { "L1" } else { "correlation" }
        );
        let panels: Vec<Chart> = (Method::ALL.into_iter().enumerate())
            .filter(|(_, method)| method.is_l1() == l1)
            .map(|(colour, method)| {
                let name = if method.is_fused() {
                    method.name().to_owned()
                } else {
                    format!("{method} (each sensor)")
                };
                let mut chart = Chart::new(
                    name,
                    "position along the route (m)",
                    "error (m); beyond ±10 m on the edge",
                );
                // A clipped axis: the L1 methods' metre-scale errors stay readable, the
                // correlations' failures at hundreds of metres show as marks on the edges.
                chart.y_range = Some((-ERROR_AXIS_M, ERROR_AXIS_M));
                chart.mark_outside = true;
                if let Some(x) = &report.exclusion {
                    chart.bands = (x.stretches.iter())
                        .filter(|s| s.family == family)
                        .map(|s| (s.from_m, s.to_m))
                        .collect();
                    chart.bands_label = "disturbed (any run)".to_owned();
                }
                let points = (report.estimates.iter())
                    .filter(|e| e.family == family && e.method == method && e.length_m == l25)
                    .map(|e| (e.true_m, e.error_m))
                    .collect();
                // The panel's title names the method: no legend entry.
                chart.with_colour("", points, Style::Points, colour)
            })
            .collect();
        out.push((
            format!("error-along-route-{family}-{kind}.svg"),
            small_multiples(&title, &panels, 2),
        ));
    }
    for &family in &families {
        // Figures 4.5 (2.5 m) and accuracy at every threshold asked for.
        for &threshold in &options.thresholds_m {
            let mut chart = Chart::new(
                format!(
                    "{} accuracy within {threshold} m against signature length",
                    family.name().to_uppercase()
                ),
                "signature length (m)",
                "correct estimates (%)",
            );
            chart.y_range = Some((0.0, 100.0));
            for method in Method::ALL {
                let points = accuracy_by_length(report, family, method, threshold);
                chart = chart.with(method.name(), points, style_of(method));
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
                family.name().to_uppercase()
            ),
            "error threshold (m, logarithmic)",
            "correct estimates (%)",
        );
        chart.y_range = Some((0.0, 100.0));
        // The interesting part is the first few metres: a logarithmic threshold axis.
        chart.log_x = true;
        for method in Method::ALL {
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
            // 0.1 m to 100 m, 20 points a decade.
            let points = (0..=60)
                .map(|i| {
                    let t = 10f64.powf(-1.0 + f64::from(i) / 20.0);
                    let within = errors.partition_point(|e| *e <= t + 1e-9);
                    (t, 100.0 * within as f64 / errors.len() as f64)
                })
                .collect();
            chart = chart.with(method.name(), points, style_of(method));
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
                "correct estimates (%)",
            );
            chart.y_range = Some((0.0, 100.0));
            // A method in one colour for both families: PNI solid, KMX dashed.
            for family in Family::ALL {
                for (colour, method) in [
                    Method::L1Single,
                    Method::L1Median,
                    Method::L1Mode,
                    Method::L1Joint,
                ]
                .into_iter()
                .enumerate()
                {
                    let points = accuracy_by_length(report, family, method, threshold);
                    let style = if family == Family::Pni {
                        Style::Line
                    } else {
                        Style::Dashed
                    };
                    chart = chart.with_colour(format!("{family} {method}"), points, style, colour);
                }
            }
            out.push((format!("pni-vs-kmx-{threshold}m.svg"), chart.to_svg()));
        }
    }
    out
}

/// Accuracy against signature length, for the lengths estimated.
fn accuracy_by_length(
    report: &LocalizeReport,
    family: Family,
    method: Method,
    threshold: f64,
) -> Vec<(f64, f64)> {
    report
        .lengths_m
        .iter()
        .filter_map(|&l| accuracy(report, family, method, l, threshold).map(|a| (l, 100.0 * a)))
        .collect()
}

/// L1 methods solid, correlations dashed.
fn style_of(method: Method) -> Style {
    if method.is_l1() {
        Style::Line
    } else {
        Style::Dashed
    }
}

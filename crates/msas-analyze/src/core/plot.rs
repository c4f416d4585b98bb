//! Small SVG line and scatter charts, in the style of the thesis's figures: axes with ticks,
//! a title, a legend, one colour per series. Deterministic text output, no fonts needed.

use std::fmt::Write as _;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Connected line.
    Line,
    /// Dashed line.
    Dashed,
    /// Points only.
    Points,
}

/// One series of (x, y) points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend label (empty: not in the legend).
    pub label: String,
    /// The points; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
    /// The palette's colour (an index), else the series' place in the chart: series of one
    /// thing drawn twice (a method for two families) share a colour.
    pub colour: Option<usize>,
}

/// A chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    /// Title on top.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// The series.
    pub series: Vec<Series>,
    /// Fixed Y range, else from the data.
    pub y_range: Option<(f64, f64)>,
    /// With a fixed Y range: points outside it are drawn as triangles on the edge they
    /// passed, instead of disappearing.
    pub mark_outside: bool,
    /// Logarithmic Y axis.
    pub log_y: bool,
    /// Logarithmic X axis.
    pub log_x: bool,
    /// Shaded stretches of X (from, to), with one legend entry.
    pub bands: Vec<(f64, f64)>,
    /// The legend entry of the bands.
    pub bands_label: String,
    /// One metre (unit) per pixel on both axes, as a map needs: the shorter extent is
    /// widened about its middle (linear axes only).
    pub equal_aspect: bool,
}

const PALETTE: [&str; 12] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf", "#393b79", "#637939",
];

const WIDTH: f64 = 900.0;
const HEIGHT: f64 = 520.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 200.0;
const TOP: f64 = 50.0;
const BOTTOM: f64 = 60.0;

fn nice_step(span: f64) -> f64 {
    let raw = span / 6.0;
    let magnitude = 10f64.powf(raw.abs().max(1e-12).log10().floor());
    let f = raw / magnitude;
    let nice = if f < 1.5 {
        1.0
    } else if f < 3.0 {
        2.0
    } else if f < 7.0 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let step = nice_step(hi - lo);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + step * 1e-9 && out.len() < 20 {
        out.push(if t.abs() < step * 1e-9 { 0.0 } else { t });
        t += step;
    }
    out
}

/// Ticks of a logarithmic axis spanning log10 values `lo..hi`: 1, 2 and 5 times the powers of
/// ten inside it (only the powers when that would be too many), as log10 positions.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let decades = (hi - lo).max(0.0);
    let steps: &[f64] = if decades > 4.0 {
        &[1.0]
    } else {
        &[1.0, 2.0, 5.0]
    };
    let mut k = lo.floor() as i32;
    while f64::from(k) <= hi.ceil() && out.len() < 40 {
        for m in steps {
            let t = (m * 10f64.powi(k)).log10();
            if t >= lo - 1e-9 && t <= hi + 1e-9 {
                out.push(t);
            }
        }
        k += 1;
    }
    out
}

/// An axis's ticks over `lo..hi` (log10 values on a log axis), with their labels.
fn axis_ticks(lo: f64, hi: f64, log: bool) -> Vec<(f64, String)> {
    let positions = if log {
        log_ticks(lo, hi)
    } else {
        ticks(lo, hi)
    };
    let shown: Vec<f64> = (positions.iter())
        .map(|&t| if log { 10f64.powf(t) } else { t })
        .collect();
    positions.into_iter().zip(labels(&shown)).collect()
}

/// The labels of one axis's ticks, all in one format: plain decimals, or, when some tick
/// needs it (below 0.001 or from 100 000), scientific notation for every tick.
fn labels(values: &[f64]) -> Vec<String> {
    let scientific = values
        .iter()
        .any(|v| *v != 0.0 && !(1e-3..1e5).contains(&v.abs()));
    values
        .iter()
        .map(|&v| {
            if v == 0.0 {
                "0".to_owned()
            } else if scientific {
                // Shortest mantissa that shows the tick: 1e-4, 2e-4, 2.5e-4.
                let s = format!("{v:.2e}");
                let (mantissa, exponent) = s.split_once('e').unwrap_or((&s, "0"));
                let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
                format!("{mantissa}e{exponent}")
            } else {
                let s = format!("{v:.3}");
                s.trim_end_matches('0').trim_end_matches('.').to_owned()
            }
        })
        .collect()
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Chart {
    /// A chart with a title and axis labels, no series yet.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Chart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            y_range: None,
            mark_outside: false,
            log_y: false,
            log_x: false,
            bands: Vec::new(),
            bands_label: String::new(),
            equal_aspect: false,
        }
    }

    /// Adds a series.
    pub fn with(mut self, label: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        self.series.push(Series {
            label: label.into(),
            points,
            style,
            colour: None,
        });
        self
    }

    /// [`Chart::with`] in the palette's colour `colour`.
    pub fn with_colour(
        mut self,
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        style: Style,
        colour: usize,
    ) -> Self {
        self = self.with(label, points, style);
        if let Some(s) = self.series.last_mut() {
            s.colour = Some(colour);
        }
        self
    }

    /// The chart as an SVG document.
    pub fn to_svg(&self) -> String {
        // Only positive values reach a log axis (see `drawable`); no floor is made up.
        let transform_y = |y: f64| if self.log_y { y.log10() } else { y };
        let transform_x = |x: f64| if self.log_x { x.log10() } else { x };
        let drawable = |&(x, y): &(f64, f64)| {
            x.is_finite() && y.is_finite() && (!self.log_y || y > 0.0) && (!self.log_x || x > 0.0)
        };
        let finite: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(drawable)
            .map(|(x, y)| (transform_x(x), transform_y(y)))
            .collect();
        let (mut x0, mut x1) = finite
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.0), b.max(p.0))
            });
        let (mut y0, mut y1) = match self.y_range {
            Some((a, b)) if !self.log_y || a > 0.0 => (transform_y(a), transform_y(b)),
            Some((_, b)) => (transform_y(b) - 6.0, transform_y(b)),
            None => finite
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1), b.max(p.1))
                }),
        };
        if !x0.is_finite() {
            (x0, x1) = (0.0, 1.0);
        }
        if !y0.is_finite() {
            (y0, y1) = (0.0, 1.0);
        }
        if x1 - x0 < 1e-12 {
            x0 -= 0.5;
            x1 += 0.5;
        }
        if y1 - y0 < 1e-12 {
            y0 -= 0.5;
            y1 += 0.5;
        } else if self.y_range.is_none() {
            let pad = 0.05 * (y1 - y0);
            y0 -= pad;
            y1 += pad;
        }
        let plot_w = WIDTH - LEFT - RIGHT;
        let plot_h = HEIGHT - TOP - BOTTOM;
        if self.equal_aspect && !self.log_x && !self.log_y {
            let per_px = ((x1 - x0) / plot_w).max((y1 - y0) / plot_h);
            let (xm, ym) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            (x0, x1) = (xm - 0.5 * per_px * plot_w, xm + 0.5 * per_px * plot_w);
            (y0, y1) = (ym - 0.5 * per_px * plot_h, ym + 0.5 * per_px * plot_h);
        }
        let px = |x: f64| LEFT + (x - x0) / (x1 - x0) * plot_w;
        let py = |y: f64| TOP + plot_h - (y - y0) / (y1 - y0) * plot_h;
        let mut svg = String::new();
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="28" font-size="16" text-anchor="middle">{}</text>"#,
            LEFT + plot_w / 2.0,
            escape(&self.title)
        );
        let _ = writeln!(
            svg,
            r##"<rect x="{LEFT}" y="{TOP}" width="{plot_w}" height="{plot_h}" fill="none" stroke="#333"/>"##
        );
        for &(a, b) in &self.bands {
            let (xa, xb) = (
                px(transform_x(a)).max(LEFT),
                px(transform_x(b)).min(LEFT + plot_w),
            );
            if xb > xa {
                let _ = writeln!(
                    svg,
                    r##"<rect x="{xa:.1}" y="{TOP}" width="{:.1}" height="{plot_h}" fill="#f4c2c2" fill-opacity="0.5"/>"##,
                    xb - xa
                );
            }
        }
        for (t, text) in axis_ticks(x0, x1, self.log_x) {
            let x = px(t);
            let _ = writeln!(
                svg,
                r##"<line x1="{x:.1}" y1="{TOP}" x2="{x:.1}" y2="{:.1}" stroke="#ddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{text}</text>"##,
                TOP + plot_h,
                TOP + plot_h + 18.0,
            );
        }
        for (t, text) in axis_ticks(y0, y1, self.log_y) {
            let y = py(t);
            let _ = writeln!(
                svg,
                r##"<line x1="{LEFT}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{text}</text>"##,
                LEFT + plot_w,
                LEFT - 6.0,
                y + 4.0,
            );
        }
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            LEFT + plot_w / 2.0,
            HEIGHT - 15.0,
            escape(&self.x_label)
        );
        let _ = writeln!(
            svg,
            r#"<text x="20" y="{}" text-anchor="middle" transform="rotate(-90 20 {})">{}</text>"#,
            TOP + plot_h / 2.0,
            TOP + plot_h / 2.0,
            escape(&self.y_label)
        );
        let _ = writeln!(
            svg,
            r#"<clipPath id="plot"><rect x="{LEFT}" y="{TOP}" width="{plot_w}" height="{plot_h}"/></clipPath>"#
        );
        let mut legend_y = TOP + 10.0;
        let lx = LEFT + plot_w + 15.0;
        if !self.bands.is_empty() && !self.bands_label.is_empty() {
            let _ = writeln!(
                svg,
                r##"<rect x="{lx}" y="{:.1}" width="20" height="10" fill="#f4c2c2"/><text x="{}" y="{}">{}</text>"##,
                legend_y - 5.0,
                lx + 26.0,
                legend_y + 4.0,
                escape(&self.bands_label)
            );
            legend_y += 18.0;
        }
        let (top_y, bottom_y) = (TOP, TOP + plot_h);
        for (i, s) in self.series.iter().enumerate() {
            let colour = PALETTE[s.colour.unwrap_or(i) % PALETTE.len()];
            let points: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(drawable)
                .map(|(x, y)| (px(transform_x(x)), py(transform_y(y))))
                .collect();
            if self.mark_outside && self.y_range.is_some() {
                for &(x, y) in &points {
                    let (edge, tip) = if y < top_y {
                        (top_y + 7.0, top_y + 1.0)
                    } else if y > bottom_y {
                        (bottom_y - 7.0, bottom_y - 1.0)
                    } else {
                        continue;
                    };
                    let _ = writeln!(
                        svg,
                        r#"<polygon points="{:.1},{edge:.1} {:.1},{edge:.1} {x:.1},{tip:.1}" fill="none" stroke="{colour}"/>"#,
                        x - 4.0,
                        x + 4.0
                    );
                }
            }
            match s.style {
                Style::Line | Style::Dashed => {
                    let path: Vec<String> = points
                        .iter()
                        .map(|(x, y)| format!("{x:.1},{y:.1}"))
                        .collect();
                    let dash = if s.style == Style::Dashed {
                        r#" stroke-dasharray="6,4""#
                    } else {
                        ""
                    };
                    let _ = writeln!(
                        svg,
                        r#"<polyline clip-path="url(#plot)" fill="none" stroke="{colour}" stroke-width="1.5"{dash} points="{}"/>"#,
                        path.join(" ")
                    );
                }
                Style::Points => {
                    for (x, y) in &points {
                        let _ = writeln!(
                            svg,
                            r#"<circle clip-path="url(#plot)" cx="{x:.1}" cy="{y:.1}" r="2.5" fill="{colour}"/>"#
                        );
                    }
                }
            }
            if !s.label.is_empty() {
                // The swatch is drawn as the series is: a dot, a line or a dashed line.
                let swatch = match s.style {
                    Style::Points => format!(
                        r#"<circle cx="{}" cy="{legend_y}" r="3.5" fill="{colour}"/>"#,
                        lx + 10.0
                    ),
                    Style::Line | Style::Dashed => format!(
                        r#"<line x1="{lx}" y1="{legend_y}" x2="{}" y2="{legend_y}" stroke="{colour}" stroke-width="2.5"{}/>"#,
                        lx + 20.0,
                        if s.style == Style::Dashed {
                            r#" stroke-dasharray="6,4""#
                        } else {
                            ""
                        }
                    ),
                };
                let _ = writeln!(
                    svg,
                    r#"{swatch}<text x="{}" y="{}">{}</text>"#,
                    lx + 26.0,
                    legend_y + 4.0,
                    escape(&s.label)
                );
                legend_y += 18.0;
            }
        }
        svg.push_str("</svg>\n");
        svg
    }
}

/// How much a panel of [`small_multiples`] is shrunk from a full chart.
const PANEL_SCALE: f64 = 0.7;

/// The font size of a panel's text before it is shrunk: 12 px when drawn.
const PANEL_FONT: u32 = 17;

/// Charts side by side in one SVG, `columns` a row, under one title (small multiples). Each
/// panel keeps its own axes and legend; give them one `y_range` to compare them.
pub fn small_multiples(title: &str, charts: &[Chart], columns: usize) -> String {
    let columns = columns.max(1);
    let rows = charts.len().div_ceil(columns).max(1);
    let scale = PANEL_SCALE;
    let (cell_w, cell_h) = ((WIDTH * scale).round(), (HEIGHT * scale).round());
    let (width, height) = (cell_w * columns as f64, 40.0 + cell_h * rows as f64);
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        svg,
        r#"<text x="{}" y="26" font-size="18" text-anchor="middle">{}</text>"#,
        width / 2.0,
        escape(title)
    );
    for (k, chart) in charts.iter().enumerate() {
        let (x, y) = (
            cell_w * (k % columns) as f64,
            40.0 + cell_h * (k / columns) as f64,
        );
        // Each panel its own clip path, and placed in its cell; its text drawn larger by
        // as much as the panel is shrunk, so that it reads at the size of a full chart's.
        let panel = chart
            .to_svg()
            .replacen(
                r#"font-size="12">"#,
                &format!(r#"font-size="{PANEL_FONT}">"#),
                1,
            )
            .replacen(r#"y="28" font-size="16""#, r#"y="30" font-size="21""#, 1)
            .replace(r#"id="plot""#, &format!(r#"id="plot{k}""#))
            .replace("url(#plot)", &format!("url(#plot{k})"))
            .replacen(
                &format!(r#"width="{WIDTH}" height="{HEIGHT}""#),
                &format!(r#"x="{x}" y="{y}" width="{cell_w}" height="{cell_h}""#),
                1,
            );
        svg.push_str(&panel);
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chart_is_well_formed_svg_with_its_series_and_labels() {
        let svg = Chart::new("Norm <before>", "pose", "µT")
            .with(
                "e01/pni",
                vec![(1.0, 48.0), (2.0, 47.5), (3.0, f64::NAN)],
                Style::Line,
            )
            .with("reference", vec![(1.0, 48.0)], Style::Points)
            .to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("Norm &lt;before&gt;"));
        assert!(svg.contains(">e01/pni</text>") && svg.contains("<circle"));
        assert_eq!(svg.matches("<polyline").count(), 1);
    }

    #[test]
    fn points_outside_a_clipped_axis_are_marked_on_its_edge_and_bands_are_shaded() {
        let mut chart = Chart::new("errors", "m", "m")
            .with("l1", vec![(1.0, 0.5), (2.0, -0.5)], Style::Points)
            .with(
                "xcorr",
                vec![(1.5, 300.0), (2.5, -250.0), (3.0, 1.0)],
                Style::Points,
            );
        chart.y_range = Some((-10.0, 10.0));
        chart.mark_outside = true;
        chart.bands = vec![(1.2, 1.8)];
        chart.bands_label = "disturbed".to_owned();
        let svg = chart.to_svg();
        // Two failures beyond the axis: two triangles, one on each edge.
        assert_eq!(svg.matches("<polygon").count(), 2);
        assert!(
            svg.contains(">disturbed</text>") && svg.contains(r##"fill="#f4c2c2" fill-opacity"##)
        );
        // Legend swatches are dots for point series.
        assert_eq!(svg.matches(r#"r="3.5""#).count(), 2);
    }

    #[test]
    fn small_multiples_place_every_panel_in_its_cell_with_its_own_clip() {
        let charts: Vec<Chart> = (0..5)
            .map(|k| {
                Chart::new(format!("panel {k}"), "x", "y").with(
                    "a",
                    vec![(0.0, 1.0), (1.0, 2.0)],
                    Style::Line,
                )
            })
            .collect();
        let svg = small_multiples("All", &charts, 2);
        assert_eq!(svg.matches("<svg").count(), 6);
        for k in 0..5 {
            assert!(
                svg.contains(&format!(r#"id="plot{k}""#)) && svg.contains(&format!(">panel {k}<"))
            );
        }
        assert!(!svg.contains("url(#plot)"));
        // Three rows of two cells of 630 × 364 under a 40 px title, the panels' text drawn
        // at 17 × 0.7 ≈ 12 px.
        assert!(
            svg.starts_with(
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="1260" height="1132""#
            ),
            "{}",
            &svg[..120]
        );
        assert_eq!(svg.matches(r#"font-size="17">"#).count(), 5);
    }

    #[test]
    fn an_equal_aspect_chart_draws_a_metre_as_long_across_as_up() {
        let mut chart = Chart::new("map", "east (m)", "north (m)").with(
            "fixes",
            vec![(0.0, 0.0), (1000.0, 10.0)],
            Style::Points,
        );
        chart.equal_aspect = true;
        let svg = chart.to_svg();
        let at = |name: &str| -> Vec<f64> {
            svg.lines()
                .filter(|l| l.starts_with("<circle clip-path"))
                .map(|l| {
                    let v = l.split(&format!(" {name}=\"")).nth(1).unwrap();
                    v[..v.find('"').unwrap()].parse().unwrap()
                })
                .collect()
        };
        let (cx, cy) = (at("cx"), at("cy"));
        assert_eq!(cx.len(), 2);
        let across = (cx[1] - cx[0]) / 1000.0;
        let up = (cy[0] - cy[1]) / 10.0;
        assert!(
            (across - up).abs() < 0.03 * across,
            "{across} px/m across, {up} up"
        );
    }

    #[test]
    fn a_log_axis_has_ticks_at_1_2_5_times_powers_of_ten() {
        let t: Vec<f64> = log_ticks(-1.0, 1.0)
            .iter()
            .map(|v| 10f64.powf(*v))
            .collect();
        let want = [0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0];
        assert_eq!(t.len(), want.len());
        for (a, b) in t.iter().zip(want) {
            assert!((a - b).abs() < 1e-9, "{t:?}");
        }
    }

    #[test]
    fn an_axis_labels_its_ticks_in_one_format() {
        assert_eq!(labels(&[0.0, 0.5, 1.0, 1.5]), ["0", "0.5", "1", "1.5"]);
        assert_eq!(
            labels(&[1e-5, 1e-4, 1e-3, 0.01]),
            ["1e-5", "1e-4", "1e-3", "1e-2"]
        );
        assert_eq!(labels(&[2.5e-7, 1e-6]), ["2.5e-7", "1e-6"]);
    }

    #[test]
    fn ticks_are_round_numbers_inside_the_range() {
        assert_eq!(ticks(0.0, 10.0), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = ticks(47.3, 48.9);
        assert!(t.iter().all(|v| (47.3..=48.9).contains(v)) && t.len() >= 3);
    }
}

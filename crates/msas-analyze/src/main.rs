//! `msas-analyze`: analyses of MSAS recordings.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use msas_analyze::calibrate::fit::Method;
use msas_analyze::calibrate::{self, CalibrateOptions};
use msas_analyze::core::kinds::Axis;
use msas_analyze::localize::runs::LatLon;
use msas_analyze::localize::{self, Component, LocalizeOptions};
use msas_analyze::neighbor::{self, NeighborOptions};

/// Analyse MSAS recordings (MCAP files written by msas-record): sensor calibration,
/// signature extraction and localization, neighbouring-train disturbances.
///
/// Exit status: 0 done; 1 an error (one line says what), nothing written in place of the
/// output.
#[derive(Debug, Parser)]
#[command(name = "msas-analyze", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum MethodArg {
    /// Least squares against the reference fluxgate readings (thesis eq. 3.8).
    Reference,
    /// Ellipsoid fit from the constant field norm (no reference sensor needed).
    Ellipsoid,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Calibrate every magnetometer: m_real = A·m_sensor + b (thesis chapter 3).
    ///
    /// Writes OUTPUT (calibration.json) and beside it OUTPUT-stem.csv (per-sensor summary),
    /// -norm-before.svg and -norm-after.svg (thesis Figure 3.2) and -poses.svg (max error
    /// against the number of poses, Table 3.1).
    Calibrate {
        /// The recording of the calibration session.
        recording: PathBuf,
        /// Reference fluxgate readings: unix_time_s,x_ut,y_ut,z_ut, one per static pose.
        /// Without it, still periods are detected and the ellipsoid method is used.
        #[arg(long, value_name = "poses.csv")]
        reference: Option<PathBuf>,
        /// Calibration method [default: reference with --reference, else ellipsoid].
        #[arg(long, value_enum)]
        method: Option<MethodArg>,
        /// Readings averaged per pose.
        #[arg(long, default_value_t = 100)]
        readings: usize,
        /// Local field magnitude for the ellipsoid method, µT [default: from the data].
        #[arg(long)]
        field_ut: Option<f64>,
        /// Random subsets per size in the poses analysis.
        #[arg(long, default_value_t = 30)]
        draws: usize,
        /// Output file.
        #[arg(short, long, default_value = "calibration.json")]
        output: PathBuf,
        /// Write the calibration even if it makes a sensor's norm error larger than without
        /// it (which otherwise stops with exit 1: usually poses of another session).
        #[arg(long)]
        force: bool,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Localization benchmark (thesis chapter 4): split the recording into runs from the
    /// start to the end point, build every sensor's signature, and estimate the position of
    /// every run against the reference run with L1 and cross-correlation methods.
    ///
    /// Writes DIR/localization.json and .csv (accuracy by family, method, length and
    /// threshold), DIR/estimates.csv (every estimate with its error and confidence),
    /// DIR/runs.csv, and the plots of thesis Figures 4.4–4.8 as SVG.
    Localize {
        /// The recording of the runs.
        recording: PathBuf,
        /// Calibration to apply on load.
        #[arg(long, value_name = "calibration.json")]
        calibration: Option<PathBuf>,
        /// Start point of the route.
        #[arg(long, value_name = "LAT,LON", value_parser = parse_point, allow_hyphen_values = true)]
        start: LatLon,
        /// End point of the route.
        #[arg(long, value_name = "LAT,LON", value_parser = parse_point, allow_hyphen_values = true)]
        end: LatLon,
        /// Radius around the start and end points a run must enter, m.
        #[arg(long, default_value_t = 10.0)]
        radius: f64,
        /// The reference run (from 1).
        #[arg(long, default_value_t = 1)]
        reference_run: usize,
        /// Signature lengths, m.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "5,10,15,20,25,30,35,40,45,50"
        )]
        lengths: Vec<f64>,
        /// Error thresholds, m.
        #[arg(long, value_delimiter = ',', default_value = "2.5,4")]
        thresholds: Vec<f64>,
        /// Spatial periods kept by the band-pass, m.
        #[arg(long, value_delimiter = ',', default_value = "5,25", num_args = 1)]
        band: Vec<f64>,
        /// Estimates per non-reference run.
        #[arg(long, default_value_t = 100)]
        positions: usize,
        /// Signature component: norm, x, y or z.
        #[arg(long, default_value = "norm")]
        component: String,
        /// Leave out the sensors on the near side of a neighbouring train where it disturbs
        /// a run (a residual against the median of the other runs that fades across the
        /// array from one end), and report the accuracy with every sensor beside it.
        #[arg(long)]
        exclude_disturbed: bool,
        /// Output folder.
        #[arg(short, long, default_value = "localization")]
        output: PathBuf,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Neighbouring-train disturbances (thesis chapter 5) in a recording of the array still
    /// on a platform: the thesis's filter chain on one axis, transits found as
    /// array-coherent disturbances, their peak and decay across the array, noise floors.
    ///
    /// Writes DIR/neighbor-train.json, DIR/transits.csv and the plots of thesis Figures
    /// 5.2–5.8 as SVG (norm-unfiltered, spectrum-before/after, transit-N, peaks, decay).
    NeighborTrain {
        /// The recording.
        recording: PathBuf,
        /// Calibration to apply on load.
        #[arg(long, value_name = "calibration.json")]
        calibration: Option<PathBuf>,
        /// Axis analysed: x (along the track), y or z.
        #[arg(long, default_value = "x")]
        axis: String,
        /// Traction-current frequency, Hz [default: from the recording's array configuration].
        #[arg(long)]
        traction_hz: Option<f64>,
        /// Output folder.
        #[arg(short, long, default_value = "neighbor-train")]
        output: PathBuf,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
}

fn parse_point(text: &str) -> Result<LatLon, String> {
    LatLon::parse(text).ok_or_else(|| format!("{text:?} is not LAT,LON in degrees"))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("msas-analyze: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Runs an analysis behind a progress bar (`prefix` until the analysis names its phase).
fn with_bar<T>(
    quiet: bool,
    prefix: &str,
    analysis: impl FnOnce(&mut dyn FnMut(&str, u64, u64)) -> msas_analyze::Result<T>,
) -> anyhow::Result<T> {
    let progress = bar(quiet);
    progress.set_prefix(prefix.to_owned());
    let result = analysis(&mut |phase, n, total| {
        if !phase.is_empty() {
            progress.set_prefix(phase.to_owned());
        }
        progress.set_length(total);
        progress.set_position(n);
    });
    progress.finish_and_clear();
    Ok(result?)
}

/// Prints an analysis's warnings, one a line.
fn warn_all(warnings: &[String]) {
    for warning in warnings {
        eprintln!("warning: {warning}");
    }
}

fn bar(quiet: bool) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len} ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Calibrate {
            recording,
            reference,
            method,
            readings,
            field_ut,
            draws,
            output,
            force,
            quiet,
        } => {
            if readings == 0 {
                anyhow::bail!("--readings must be at least 1");
            }
            if field_ut.is_some_and(|f| !(f.is_finite() && f > 0.0)) {
                anyhow::bail!("--field-ut must be a positive number of µT");
            }
            let method = match (method, &reference) {
                (Some(MethodArg::Reference), _) => Method::Reference,
                (Some(MethodArg::Ellipsoid), _) | (None, None) => Method::Ellipsoid,
                (None, Some(_)) => Method::Reference,
            };
            let options = CalibrateOptions {
                recording,
                force,
                reference,
                method,
                readings_per_pose: readings,
                field_ut,
                draws,
                output,
            };
            let report = with_bar(quiet, "reading", |p| {
                calibrate::run(&options, &mut |n, total| p("", n, total))
            })?;
            warn_all(&report.warnings);
            print!("{}", calibrate::table(&report));
            for path in &report.written {
                eprintln!("wrote {}", path.display());
            }
            Ok(())
        }
        Command::Localize {
            recording,
            calibration,
            start,
            end,
            radius,
            reference_run,
            lengths,
            thresholds,
            band,
            positions,
            component,
            exclude_disturbed,
            output,
            quiet,
        } => {
            let band_m = match band.as_slice() {
                [a, b] if *a > 0.0 && b > a => (*a, *b),
                _ => {
                    anyhow::bail!("--band takes SHORT,LONG spatial periods in metres, SHORT < LONG")
                }
            };
            if lengths
                .iter()
                .chain(&thresholds)
                .any(|v| !(v.is_finite() && *v > 0.0))
            {
                anyhow::bail!("--lengths and --thresholds take positive numbers of metres");
            }
            if !(radius.is_finite() && radius > 0.0) || positions == 0 {
                anyhow::bail!("--radius must be positive and --positions at least 1");
            }
            let Some(component) = Component::parse(&component) else {
                anyhow::bail!("--component must be norm, x, y or z, not {component:?}");
            };
            let options = LocalizeOptions {
                recording,
                calibration,
                start,
                end,
                radius_m: radius,
                reference_run,
                lengths_m: lengths,
                thresholds_m: thresholds.clone(),
                band_m,
                positions,
                component,
                exclude_disturbed,
                output,
            };
            let report = with_bar(quiet, "reading", |p| localize::run(&options, p))?;
            print!("{}", localize::output::table(&report, &thresholds));
            eprintln!(
                "wrote {} files into {}",
                report.written.len(),
                options.output.display()
            );
            Ok(())
        }
        Command::NeighborTrain {
            recording,
            calibration,
            axis,
            traction_hz,
            output,
            quiet,
        } => {
            let Some(axis) = Axis::parse(&axis) else {
                anyhow::bail!("--axis must be x, y or z, not {axis:?}");
            };
            if traction_hz.is_some_and(|f| !(f.is_finite() && f > 1.0)) {
                anyhow::bail!("--traction-hz must be a frequency above 1 Hz");
            }
            let options = NeighborOptions {
                recording,
                calibration,
                axis,
                traction_hz,
                output,
            };
            let report = with_bar(quiet, "reading", |p| {
                neighbor::run(&options, &mut |n, total| p("", n, total))
            })?;
            warn_all(&report.warnings);
            print!("{}", neighbor::table(&report));
            eprintln!(
                "wrote {} files into {}",
                report.written.len(),
                options.output.display()
            );
            Ok(())
        }
    }
}

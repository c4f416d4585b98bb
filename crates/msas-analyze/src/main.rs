//! `msas-analyze`: analyses of MSAS recordings.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use msas_analyze::calibrate::Method;
use msas_analyze::cmd_calibrate::{self, CalibrateOptions};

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
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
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

fn bar(quiet: bool) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len} messages ({eta})")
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
                reference,
                method,
                readings_per_pose: readings,
                field_ut,
                draws,
                output,
            };
            let progress = bar(quiet);
            progress.set_prefix("reading");
            let report = cmd_calibrate::run(&options, &mut |n, total| {
                progress.set_length(total);
                progress.set_position(n);
            });
            progress.finish_and_clear();
            let report = report?;
            print!("{}", cmd_calibrate::table(&report));
            for path in &report.written {
                eprintln!("wrote {}", path.display());
            }
            Ok(())
        }
    }
}

//! `msas-record`: converts a raw MSAS serial capture into one MCAP recording.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use clap::Parser;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use msas_mcap::ArrayConfig;
use msas_record::{convert_file, ConvertFileOptions, Phase, Progress};

/// Convert the MSAS controller's raw serial capture (SLCAN CAN frames and NMEA sentences,
/// exactly the bytes read from its USB port) into one MCAP file with a channel per sensor and
/// for GNSS, which Foxglove opens with no setup.
///
/// Exit status: 0 converted; 1 error (the message says which, and no output is left behind,
/// except after a read error part-way, when the output holds everything read before it).
#[derive(Debug, Parser)]
#[command(name = "msas-record", version, about, long_about)]
struct Cli {
    /// The capture file.
    capture: PathBuf,
    /// The MCAP file to write [default: the capture's name with .mcap].
    #[arg(short, long, value_name = "OUT.mcap")]
    output: Option<PathBuf>,
    /// Array configuration (JSON, see schemas/array.default.json) [default: the shipped
    /// 11-element array].
    #[arg(long, value_name = "array.json")]
    array: Option<PathBuf>,
    /// Print no progress bar and no summary table.
    #[arg(short, long)]
    quiet: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("msas-record: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn default_output(capture: &Path) -> PathBuf {
    capture.with_extension("mcap")
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let array = cli
        .array
        .as_deref()
        .map(ArrayConfig::load)
        .transpose()
        .context("cannot use the array configuration")?;
    let output = cli
        .output
        .clone()
        .unwrap_or_else(|| default_output(&cli.capture));
    if output == cli.capture {
        anyhow::bail!(
            "the output {} would overwrite the capture; give another -o",
            output.display()
        );
    }
    let bar = if cli.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>9} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec} {msg} ({eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let started = Instant::now();
    let mut phase_started = Instant::now();
    let mut phase = Phase::Scan;
    let options = ConvertFileOptions {
        array,
        ..ConvertFileOptions::default()
    };
    let report = convert_file(&cli.capture, &output, &options, &mut |p: Progress| {
        if p.phase != phase {
            phase = p.phase;
            phase_started = Instant::now();
        }
        bar.set_length(p.total_bytes);
        bar.set_position(p.bytes);
        bar.set_prefix(match p.phase {
            Phase::Scan => "scanning",
            Phase::Convert => "recording",
        });
        let secs = phase_started.elapsed().as_secs_f64().max(1e-3);
        bar.set_message(format!(
            "{} frames, {:.0} frames/s",
            p.frames,
            p.frames as f64 / secs
        ));
    });
    bar.finish_and_clear();
    let report = report?;
    if !cli.quiet {
        eprint!("{}", report.table());
        eprintln!(
            "wrote {} in {:.2} s",
            output.display(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

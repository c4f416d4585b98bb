//! `msas-record`: records the MSAS controller's serial stream (a capture file or the live
//! port) into MCAP, recovers cut-short recordings, and sends commands to the controller.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use msas_mcap::ArrayConfig;
use msas_record::live::{self, Ending, LiveOptions, Status};
use msas_record::split::{parse_size, Split};
use msas_record::{command, ConvertFileOptions, Phase, Progress};

/// Exit status when the recording was finished but data was lost on the way (the device
/// vanished, the disk filled, or the recorder fell behind the port).
const EXIT_DATA_LOSS: u8 = 3;

/// Record the MSAS controller's serial stream (SLCAN CAN frames and NMEA sentences) into one
/// MCAP file with a channel per sensor and for GNSS, which Foxglove opens with no setup:
/// from a capture file (`msas-record CAPTURE`) or live from the port (`msas-record --port
/// /dev/ttyACM0 -o OUT.mcap`, until Ctrl-C, SIGTERM or --duration).
///
/// Exit status: 0 recorded; 1 error (the message says which; no output is left behind,
/// except after a read error part-way, when the output holds everything read before it);
/// 3 recorded and finished, but data was lost (the device vanished, the disk filled, or the
/// recorder fell behind the port).
#[derive(Debug, Parser)]
#[command(
    name = "msas-record",
    version,
    about,
    long_about,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The capture file to convert.
    #[arg(conflicts_with = "port", required_unless_present = "port")]
    capture: Option<PathBuf>,
    /// Record live from this serial port instead.
    #[arg(long, value_name = "DEVICE")]
    port: Option<String>,
    /// Baud rate of the port (USB serial ignores it).
    #[arg(long, default_value_t = 921_600, requires = "port")]
    baud: u32,
    /// The MCAP file to write [default for a capture: its name with .mcap; required live].
    #[arg(short, long, value_name = "OUT.mcap")]
    output: Option<PathBuf>,
    /// Array configuration (JSON, see schemas/array.default.json) [default: the shipped
    /// 11-element array].
    #[arg(long, value_name = "array.json")]
    array: Option<PathBuf>,
    /// Begin a new numbered file (OUT-001.mcap, OUT-002.mcap, …) at this size (500M, 2G, …).
    #[arg(long, value_name = "SIZE")]
    split_size: Option<String>,
    /// Begin a new numbered file after this many seconds of recording.
    #[arg(long, value_name = "SECONDS")]
    split_duration: Option<u64>,
    #[command(flatten)]
    live: LiveArgs,
    /// Print no progress bar and no summary table.
    #[arg(short, long, global = true)]
    quiet: bool,
}

#[derive(Debug, Args)]
struct LiveArgs {
    /// Live: stop after this many seconds.
    #[arg(long, value_name = "SECONDS", requires = "port")]
    duration: Option<f64>,
    /// Live: where to keep the raw bytes as they arrive [default: OUT with .capture.txt].
    #[arg(long, value_name = "PATH", requires = "port")]
    raw_capture: Option<PathBuf>,
    /// Live: do not keep the raw bytes.
    #[arg(long, requires = "port", conflicts_with = "raw_capture")]
    no_raw_capture: bool,
    /// Live: seconds to wait for the first GNSS time before recording on a relative time base.
    #[arg(long, default_value_t = 30.0, value_name = "SECONDS")]
    gnss_wait: f64,
    /// Live: finish and stop when the disk has less than this many MiB free.
    #[arg(long, default_value_t = 64, value_name = "MIB")]
    min_free_mib: u64,
    /// Live: CAN bit rate, for the bus load warning, bit/s.
    #[arg(long, default_value_t = 1_000_000)]
    can_bitrate: u32,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Rebuild a valid MCAP file from one cut short (recorder killed, power lost): every
    /// complete chunk is kept, which loses at most the last second of a live recording.
    Recover {
        /// The damaged file (a `.partial` left behind, say).
        broken: PathBuf,
        /// The repaired file.
        #[arg(short, long, value_name = "FIXED.mcap")]
        output: PathBuf,
    },
    /// Switch an element's LED with the CAN test message (thesis Figure 2.6): on, off, or on
    /// for a moment.
    Blink {
        #[command(flatten)]
        target: Target,
        /// on, off or blink (on, then off after --seconds).
        #[arg(long, default_value = "blink")]
        state: String,
        /// How long the LED stays on when blinking, s.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
    },
    /// Send a configuration instruction (one byte, thesis Figure 2.6) to an element.
    Configure {
        #[command(flatten)]
        target: Target,
        /// The instruction byte: decimal or 0x-prefixed hex.
        #[arg(long, value_parser = parse_byte)]
        instruction: u8,
    },
}

#[derive(Debug, Args)]
struct Target {
    /// The controller's serial port.
    #[arg(long, value_name = "DEVICE")]
    port: String,
    /// Baud rate.
    #[arg(long, default_value_t = 921_600)]
    baud: u32,
    /// The element, 1 to 31.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=31))]
    element: u8,
    /// How long to wait for the controller's echo, ms.
    #[arg(long, default_value_t = 1000)]
    ack_timeout_ms: u64,
    /// Fail (exit 1) when the controller does not echo the frame.
    #[arg(long)]
    require_ack: bool,
}

fn parse_byte(text: &str) -> Result<u8, String> {
    let parsed = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => text.parse::<u8>(),
    };
    parsed.map_err(|_| format!("{text:?} is not a byte (0 to 255, or 0x00 to 0xFF)"))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("msas-record: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> anyhow::Result<ExitCode> {
    match &cli.command {
        Some(Command::Recover { broken, output }) => return recover(broken, output, cli.quiet),
        Some(Command::Blink {
            target,
            state,
            seconds,
        }) => return blink(target, state, *seconds),
        Some(Command::Configure {
            target,
            instruction,
        }) => {
            let line = command::configure_line(target.element, *instruction);
            return send(target, &line, &format!("instruction 0x{instruction:02X}"));
        }
        None => {}
    }
    let array = cli
        .array
        .as_deref()
        .map(ArrayConfig::load)
        .transpose()
        .context("cannot use the array configuration")?;
    let split = Split {
        max_bytes: match &cli.split_size {
            Some(text) => Some(parse_size(text).with_context(|| {
                format!("--split-size {text:?}: give a size such as 500M or 2G")
            })?),
            None => None,
        },
        max_seconds: match cli.split_duration {
            Some(0) => anyhow::bail!("--split-duration must be at least 1 s"),
            other => other,
        },
    };
    match (&cli.port, &cli.capture) {
        (Some(port), _) => record_live(cli, port, array, split),
        (None, Some(capture)) => convert(cli, capture, array, split),
        (None, None) => anyhow::bail!("give a capture file or --port"),
    }
}

fn convert(
    cli: &Cli,
    capture: &Path,
    array: Option<ArrayConfig>,
    split: Split,
) -> anyhow::Result<ExitCode> {
    let output = cli
        .output
        .clone()
        .unwrap_or_else(|| capture.with_extension("mcap"));
    if output == capture {
        anyhow::bail!(
            "the output {} would overwrite the capture; give another -o",
            output.display()
        );
    }
    let bar = bar(cli.quiet);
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
        split,
        ..ConvertFileOptions::default()
    };
    let result = msas_record::convert_file_parts(capture, &output, &options, &mut |p: Progress| {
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
    let converted = result?;
    if !cli.quiet {
        eprint!("{}", converted.report.table());
        for file in &converted.files {
            eprintln!("wrote {}", file.display());
        }
        eprintln!("in {:.2} s", started.elapsed().as_secs_f64());
    }
    Ok(ExitCode::SUCCESS)
}

fn bar(quiet: bool) -> ProgressBar {
    if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr())
    }
}

/// Two lines: the recording's state, then every element's frames per second.
fn status_line(s: &Status) -> String {
    let gnss = if s.waiting_for_gnss {
        "waiting for GNSS time".to_owned()
    } else if s.gnss_fix {
        match s.satellites {
            Some(n) => format!("GNSS fix, {n} sats"),
            None => "GNSS fix".to_owned(),
        }
    } else {
        "no GNSS fix".to_owned()
    };
    let secs = s.elapsed.as_secs();
    let mut text = format!(
        "{:02}:{:02}:{:02} | bus {:.0} % | gaps {} | lost {} | rejected {} | {gnss} | {:.1} MB{}",
        secs / 3600,
        secs / 60 % 60,
        secs % 60,
        100.0 * s.bus_load,
        s.counter_gaps,
        s.samples_lost,
        s.lines_rejected,
        s.file_bytes as f64 / 1e6,
        if s.bytes_dropped > 0 {
            format!(" | DROPPED {} B", s.bytes_dropped)
        } else {
            String::new()
        }
    );
    text.push_str("\n  frames/s:");
    if s.frames_per_s.is_empty() {
        text.push_str(" none yet");
    }
    for (element, rate) in &s.frames_per_s {
        text.push_str(&format!(" e{element:02} {rate:.0}"));
    }
    text
}

fn record_live(
    cli: &Cli,
    port_name: &str,
    array: Option<ArrayConfig>,
    split: Split,
) -> anyhow::Result<ExitCode> {
    let Some(output) = cli.output.clone() else {
        anyhow::bail!("live recording needs -o OUT.mcap");
    };
    let raw_capture = if cli.live.no_raw_capture {
        None
    } else {
        Some(
            cli.live
                .raw_capture
                .clone()
                .unwrap_or_else(|| output.with_extension("capture.txt")),
        )
    };
    let duration = match cli.live.duration {
        Some(d) if !(d > 0.0 && d.is_finite()) => {
            anyhow::bail!("--duration must be a positive number of seconds")
        }
        other => other.map(Duration::from_secs_f64),
    };
    let options = LiveOptions {
        array: array.unwrap_or_default(),
        output: output.clone(),
        raw_capture,
        duration,
        gnss_wait: Duration::from_secs_f64(cli.live.gnss_wait.max(0.0)),
        min_free_bytes: cli.live.min_free_mib.saturating_mul(1 << 20),
        split,
        can_bitrate: f64::from(cli.live.can_bitrate.max(1)),
        source: port_name.to_owned(),
        writer: Default::default(),
    };
    let port = live::open_port(port_name, cli.baud)?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("cannot install the Ctrl-C handler")?;
    }
    let bar = if cli.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    if !cli.quiet {
        eprintln!(
            "recording {port_name} into {} (Ctrl-C to stop)",
            output.display()
        );
    }
    let started = Instant::now();
    let result = live::record_live(Box::new(port), &options, stop, &mut |s: Status| {
        for w in &s.warnings {
            bar.println(format!("warning: {w}"));
        }
        bar.set_message(status_line(&s));
        bar.tick();
    });
    bar.finish_and_clear();
    let report = result?;
    if !cli.quiet {
        eprint!("{}", report.report.table());
        eprintln!(
            "received {} bytes in {:.1} s",
            report.bytes_received,
            started.elapsed().as_secs_f64()
        );
        for file in &report.files {
            eprintln!("wrote {}", file.display());
        }
        if let Some(raw) = &report.raw_capture {
            eprintln!("raw capture {}", raw.display());
        }
    }
    match &report.ending {
        Ending::Stopped => {}
        Ending::DeviceLost(reason) => {
            eprintln!("msas-record: the port failed ({reason}); the recording is finished up to there")
        }
        Ending::DiskFull(free) => eprintln!(
            "msas-record: stopped with {} MiB left on the disk; the recording is finished up to there",
            free >> 20
        ),
    }
    if report.bytes_dropped > 0 {
        eprintln!(
            "msas-record: the recorder fell behind the port and dropped {} bytes",
            report.bytes_dropped
        );
    }
    Ok(if report.lost_data() {
        ExitCode::from(EXIT_DATA_LOSS)
    } else {
        ExitCode::SUCCESS
    })
}

fn recover(broken: &Path, output: &Path, quiet: bool) -> anyhow::Result<ExitCode> {
    if broken == output {
        anyhow::bail!("the repaired file must not overwrite the damaged one; give another -o");
    }
    msas_record::check_output_path(output)?;
    let report = msas_mcap::recover(
        broken,
        output,
        &format!("msas-record {}", env!("CARGO_PKG_VERSION")),
    )
    .with_context(|| format!("cannot recover {}", broken.display()))?;
    if !quiet {
        let messages: u64 = report.topic_counts.values().sum();
        eprintln!(
            "kept {messages} messages on {} topics, {} of {} bytes{}",
            report.topic_counts.len(),
            report.bytes_kept,
            report.bytes_total,
            match (&report.stopped_by, report.was_complete) {
                (_, true) => " (the file was complete)".to_owned(),
                (Some(why), _) => format!(" (then {why})"),
                (None, _) => String::new(),
            }
        );
        if let Some((a, b)) = report.time_span_ns {
            eprintln!(
                "from {:.3} to {:.3} (log time, s)",
                a as f64 / 1e9,
                b as f64 / 1e9
            );
        }
        eprintln!("wrote {}", output.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn open_target(target: &Target) -> anyhow::Result<Box<dyn serialport::SerialPort>> {
    Ok(live::open_port(&target.port, target.baud)?)
}

fn send(target: &Target, line: &str, what: &str) -> anyhow::Result<ExitCode> {
    let mut port = open_target(target)?;
    let echoed = command::send_and_confirm(
        &mut port,
        line,
        Duration::from_millis(target.ack_timeout_ms),
    )
    .with_context(|| format!("cannot talk to {}", target.port))?;
    if echoed {
        eprintln!(
            "element {}: {what} sent, echoed by the controller",
            target.element
        );
    } else if target.require_ack {
        anyhow::bail!(
            "element {}: {what} sent, but the controller did not echo it within {} ms",
            target.element,
            target.ack_timeout_ms
        );
    } else {
        eprintln!(
            "element {}: {what} sent (no echo within {} ms; this controller may not echo)",
            target.element, target.ack_timeout_ms
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn blink(target: &Target, state: &str, seconds: f64) -> anyhow::Result<ExitCode> {
    match state {
        "on" => send(target, &command::led_line(target.element, true), "LED on"),
        "off" => send(target, &command::led_line(target.element, false), "LED off"),
        "blink" => {
            if !(seconds >= 0.0 && seconds.is_finite()) {
                anyhow::bail!("--seconds must be zero or more");
            }
            send(target, &command::led_line(target.element, true), "LED on")?;
            std::thread::sleep(Duration::from_secs_f64(seconds));
            send(target, &command::led_line(target.element, false), "LED off")
        }
        other => anyhow::bail!("--state must be on, off or blink, not {other:?}"),
    }
}

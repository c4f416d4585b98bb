//! `msas-record`: records the MSAS controller's serial stream (a capture file or the live
//! port) into MCAP, recovers cut-short recordings, and sends commands to the controller.

use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::Parser as _;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use msas_mcap::ArrayConfig;
use msas_output::Existing;
use msas_record::cli::{Cli, Command, Target};
use msas_record::live::{self, Ending, LiveOptions, Status};
use msas_record::onboard::{OnBoardOptions, OnBoardReport};
use msas_record::split::{parse_size, Split};
use msas_record::{command, ConvertFileOptions, Phase, Progress};

/// Exit status when the recording was finished but data was lost on the way (the device
/// vanished, the disk filled, or the recorder fell behind the port).
const EXIT_DATA_LOSS: u8 = 3;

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
        Some(Command::Recover { broken, output }) => {
            return recover(broken, output, cli.quiet, cli.force)
        }
        Some(Command::Info { recording, json }) => {
            let info = msas_record::info::info(recording)
                .with_context(|| format!("cannot read {}", recording.display()))?;
            if *json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print!("{}", info.table());
            }
            return Ok(ExitCode::SUCCESS);
        }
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
            Some(0) => anyhow::bail!("--split-duration-s must be at least 1 s"),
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
        existing: Existing::from_force(cli.force),
        onboard: onboard_options(cli),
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
    if let Some(report) = &converted.onboard {
        onboard_summary(report, cli.quiet);
    }
    Ok(ExitCode::SUCCESS)
}

/// `--map` and `--calibration` as the tracker's options (`msas-analyze track`'s defaults
/// for the rest).
fn onboard_options(cli: &Cli) -> Option<OnBoardOptions> {
    cli.map.as_ref().map(|map| OnBoardOptions {
        calibration: cli.calibration.clone(),
        config: cli.tracker_config.clone(),
        ..OnBoardOptions::new(map.clone())
    })
}

/// What the on-board tracker did: a line (with --quiet only when it fell behind).
fn onboard_summary(report: &OnBoardReport, quiet: bool) {
    if !quiet {
        let latency = report.latency_ms.map_or(String::new(), |(median, p99)| {
            format!(", latency median {median:.1} ms, p99 {p99:.1} ms")
        });
        eprintln!(
            "tracked {} estimates over {:.1} s, last {}{latency}, tracker busy {:.1} % of the time",
            report.rows,
            report.span_s,
            report.last_status.as_deref().unwrap_or("none"),
            100.0 * report.busy_share
        );
    }
    if let Some(what) = &report.failure {
        eprintln!("warning: the tracker stopped: {what} (the recording is complete)");
    }
    if report.skipped > 0 {
        eprintln!(
            "warning: the tracker fell behind and skipped {} samples; its estimates differ from \
             `msas-analyze track` on the recording (which holds every sample)",
            report.skipped
        );
    }
    if report.late_fixes > 0 {
        eprintln!(
            "warning: {} GNSS fixes reached the tracker later than its gnss.fix_delay_s after \
             their time (a slow receiver or serial line?) and were used when they came; its \
             estimates may differ from `msas-analyze track` on the recording",
            report.late_fixes
        );
    }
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
    if let Some((_, viewers, dropped)) = &s.live_view {
        text.push_str(&format!(" | viewers {viewers}"));
        if *dropped > 0 {
            text.push_str(&format!(" ({dropped} messages not shown)"));
        }
    }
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
        Some(d) => match Duration::try_from_secs_f64(d) {
            Ok(duration) if d > 0.0 => Some(duration),
            _ => anyhow::bail!("--duration-s must be a positive number of seconds, not {d}"),
        },
        None => None,
    };
    let gnss_wait = match Duration::try_from_secs_f64(cli.live.gnss_wait) {
        Ok(wait) => wait,
        Err(_) => anyhow::bail!(
            "--gnss-wait-s must be zero or a positive number of seconds, not {}",
            cli.live.gnss_wait
        ),
    };
    let foxglove = match &cli.live.foxglove {
        Some(text) => Some(msas_live::parse_foxglove_arg(text).map_err(anyhow::Error::msg)?),
        None => None,
    };
    let options = LiveOptions {
        foxglove,
        array: array.unwrap_or_default(),
        output: output.clone(),
        raw_capture,
        duration,
        gnss_wait,
        min_free_bytes: cli.live.min_free_mib.saturating_mul(1 << 20),
        split,
        can_bitrate: f64::from(cli.live.can_bitrate.max(1)),
        source: port_name.to_owned(),
        writer: Default::default(),
        existing: Existing::from_force(cli.force),
        onboard: onboard_options(cli),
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
    let (mut announced, quiet) = (false, cli.quiet);
    let result = live::record_live(Box::new(port), &options, stop, &mut |s: Status| {
        if let (Some((address, _, _)), false) = (&s.live_view, announced) {
            announced = true;
            // Where to connect is said even with --quiet: without it the view is unusable.
            bar.suspend(|| {
                eprintln!(
                    "live view on ws://{address} (Foxglove: Open connection, Foxglove WebSocket)"
                )
            });
        }
        for w in &s.warnings {
            // A hidden bar (--quiet) prints nothing: warnings go to stderr all the same.
            if quiet {
                eprintln!("warning: {w}");
            } else {
                bar.println(format!("warning: {w}"));
            }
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
    for warning in &report.warnings {
        eprintln!("warning: {warning}");
    }
    if let Some(onboard) = &report.onboard {
        onboard_summary(onboard, cli.quiet);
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

fn recover(broken: &Path, output: &Path, quiet: bool, force: bool) -> anyhow::Result<ExitCode> {
    if broken == output {
        anyhow::bail!("the repaired file must not overwrite the damaged one; give another -o");
    }
    msas_record::check_output_path(output)?;
    msas_output::check(output, Existing::from_force(force))?;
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
            let Ok(blink) = Duration::try_from_secs_f64(seconds) else {
                anyhow::bail!("--duration-s must be zero or more seconds, not {seconds}");
            };
            send(target, &command::led_line(target.element, true), "LED on")?;
            std::thread::sleep(blink);
            send(target, &command::led_line(target.element, false), "LED off")
        }
        other => anyhow::bail!("--state must be on, off or blink, not {other:?}"),
    }
}

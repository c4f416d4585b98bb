//! The command line, as a clap definition: the binary parses it, and `cargo xtask` makes
//! shell completions and man pages from it.
#![allow(missing_docs)]

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Record the MSAS controller's serial stream (SLCAN CAN frames and NMEA sentences) into one
/// MCAP file with a channel per sensor and for GNSS, which Foxglove opens with no setup:
/// from a capture file (`msas-record CAPTURE`) or live from the port (`msas-record --port
/// /dev/ttyACM0 -o OUT.mcap`, until Ctrl-C, SIGTERM or --duration-s).
///
/// Exit status: 0 recorded; 1 error (the message says which; no output is left behind,
/// except after a read error part-way, when the output holds everything read before it);
/// 2 a usage error (unknown option, missing or malformed argument); 3 recorded and
/// finished, but data was lost (the device vanished, the disk filled, or the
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
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// The capture file to convert.
    #[arg(conflicts_with = "port", required_unless_present = "port")]
    pub capture: Option<PathBuf>,
    /// Record live from this serial port instead.
    #[arg(long, value_name = "DEVICE")]
    pub port: Option<String>,
    /// Baud rate of the port (USB serial ignores it).
    #[arg(long, default_value_t = 921_600, requires = "port")]
    pub baud: u32,
    /// The MCAP file to write [default for a capture: its name with .mcap; required live].
    #[arg(short, long, value_name = "OUT.mcap")]
    pub output: Option<PathBuf>,
    /// Array configuration (JSON, see schemas/array.default.json) [default: the shipped
    /// 11-element array].
    #[arg(long, value_name = "array.json")]
    pub array: Option<PathBuf>,
    /// Begin a new numbered file (OUT-001.mcap, OUT-002.mcap, …) at this size (500M, 2G, …).
    #[arg(long, value_name = "SIZE")]
    pub split_size: Option<String>,
    /// Begin a new numbered file after this many seconds of recording.
    #[arg(
        long = "split-duration-s",
        alias = "split-duration",
        value_name = "SECONDS"
    )]
    pub split_duration: Option<u64>,
    /// Track the train on this magnetic map (`msas-analyze map`'s MAPDIR) while recording:
    /// the estimates go into the recording as /msas/localization and /msas/track (and to the
    /// live view), equal to `msas-analyze track` on the finished recording; the recording
    /// never waits for the tracker.
    #[arg(long, value_name = "MAPDIR")]
    pub map: Option<PathBuf>,
    /// With --map: calibration.json applied to the magnetometers before tracking (the
    /// recording keeps the raw readings).
    #[arg(long, value_name = "calibration.json", requires = "map")]
    pub calibration: Option<PathBuf>,
    /// With --map: the tracker's settings (TOML, as `msas-analyze track --config`; keys left
    /// out keep their defaults).
    #[arg(long, value_name = "tracker.toml", requires = "map")]
    pub tracker_config: Option<PathBuf>,
    /// Replace an existing output (and, live, raw capture) instead of stopping before any
    /// work; an unfinished OUT.mcap.partial is replaced too.
    #[arg(long, global = true)]
    pub force: bool,
    #[command(flatten)]
    pub live: LiveArgs,
    /// Nothing on stderr but warnings, errors and a live view's address (no progress bar,
    /// no summary table).
    #[arg(short, long, global = true)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct LiveArgs {
    /// Live: stop after this many seconds.
    #[arg(
        long = "duration-s",
        alias = "duration",
        value_name = "SECONDS",
        requires = "port"
    )]
    pub duration: Option<f64>,
    /// Live: where to keep the raw bytes as they arrive [default: OUT with .capture.txt].
    #[arg(long, value_name = "PATH", requires = "port")]
    pub raw_capture: Option<PathBuf>,
    /// Live: do not keep the raw bytes.
    #[arg(long, requires = "port", conflicts_with = "raw_capture")]
    pub no_raw_capture: bool,
    /// Live: seconds to wait for the first GNSS time before recording on a relative time base.
    #[arg(
        long = "gnss-wait-s",
        alias = "gnss-wait",
        default_value_t = 30.0,
        value_name = "SECONDS"
    )]
    pub gnss_wait: f64,
    /// Live: serve the recording to Foxglove while it is written, over the Foxglove WebSocket
    /// protocol on ADDR:PORT (the loopback address unless another is given); a viewer that
    /// cannot keep up loses messages, the file none.
    #[arg(
        long,
        value_name = "ADDR:PORT",
        num_args = 0..=1,
        default_missing_value = msas_live::DEFAULT_ADDRESS,
        requires = "port"
    )]
    pub foxglove: Option<String>,
    /// Live: finish and stop when the disk has less than this many MiB free.
    #[arg(long, default_value_t = 64, value_name = "MIB")]
    pub min_free_mib: u64,
    /// Live: CAN bit rate, for the bus load warning, bit/s.
    #[arg(
        long = "can-bitrate-bps",
        alias = "can-bitrate",
        default_value_t = 1_000_000
    )]
    pub can_bitrate: u32,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// What a recording holds: its time span and time base, each sensor's samples and
    /// losses, how much of it GNSS covers, and the recorder's final counts.
    Info {
        /// The recording.
        recording: PathBuf,
        /// Print it as JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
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
        /// on, off or blink (on, then off after --duration-s).
        #[arg(long, default_value = "blink")]
        state: String,
        /// How long the LED stays on when blinking, s.
        #[arg(long = "duration-s", alias = "seconds", default_value_t = 2.0)]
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
pub struct Target {
    /// The controller's serial port.
    #[arg(long, value_name = "DEVICE")]
    pub port: String,
    /// Baud rate.
    #[arg(long, default_value_t = 921_600)]
    pub baud: u32,
    /// The element, 1 to 31.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=31))]
    pub element: u8,
    /// How long to wait for the controller's echo, ms.
    #[arg(long, default_value_t = 1000)]
    pub ack_timeout_ms: u64,
    /// Fail (exit 1) when the controller does not echo the frame.
    #[arg(long)]
    pub require_ack: bool,
}

pub fn parse_byte(text: &str) -> Result<u8, String> {
    let parsed = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => text.parse::<u8>(),
    };
    parsed.map_err(|_| format!("{text:?} is not a byte (0 to 255, or 0x00 to 0xFF)"))
}

//! `msas-sim`: simulates MSAS captures with ground truth.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use msas_mcap::ArrayConfig;
use msas_sim::calibration::CalibrationOptions;
use msas_sim::capture::Faults;
use msas_sim::drive::{DriveOptions, Vehicle};
use msas_sim::station::StationOptions;
use msas_sim::{simulate_to_dir, Scenario, SimOptions};

/// Simulate the Magnetic Sensor Array System: write the controller's serial capture
/// (DIR/capture.txt, ready for msas-record), the ground truth (DIR/truth.json) and, for a
/// calibration session, the reference fluxgate readings (DIR/poses.csv).
#[derive(Debug, Parser)]
#[command(name = "msas-sim", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    scenario: Command,
    /// Seed of every random choice; the same seed gives the same bytes.
    #[arg(long, default_value_t = 1, global = true)]
    seed: u64,
    /// Faults: drop=RATE,missed-rst=N,corrupt=RATE,kinds=hex+truncate+merge+garbage+checksum+overlong,gnss-outage=START+LEN
    #[arg(long, default_value = "", global = true)]
    faults: String,
    /// Array configuration (JSON) [default: the shipped 11-element array].
    #[arg(long, global = true)]
    array: Option<PathBuf>,
    /// Output folder.
    #[arg(short, long, global = true, default_value = "sim")]
    output: PathBuf,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Runs over a route (thesis chapter 4): start to end, back, again.
    Drive {
        /// Runs from start to end.
        #[arg(long, default_value_t = 10)]
        runs: u32,
        /// Route length, m.
        #[arg(long, default_value_t = 360.0)]
        length_m: f64,
        /// Vehicle: car or train.
        #[arg(long, default_value = "car")]
        vehicle: String,
        /// The route forks after about 130 m; every third run takes the branch.
        #[arg(long)]
        fork: bool,
        /// Trains on a neighbouring track 4 m to the right, one per run from run 2 on: every
        /// other one comes the other way, the others run the same way slowly and are
        /// overtaken.
        #[arg(long, default_value_t = 0)]
        passing_trains: u32,
    },
    /// The array still on a platform between two tracks (thesis chapter 5).
    Station {
        /// Length of the recording, s.
        #[arg(long, default_value_t = 1500)]
        duration_s: u64,
        /// Neighbouring trains passing.
        #[arg(long, default_value_t = 4)]
        trains: usize,
    },
    /// Still poses in an undisturbed field with a reference fluxgate (thesis chapter 3).
    Calibration {
        /// Number of poses.
        #[arg(long, default_value_t = 42)]
        poses: usize,
        /// Still time per pose, s.
        #[arg(long, default_value_t = 3.0)]
        still_s: f64,
        /// Turning time between poses, s.
        #[arg(long, default_value_t = 2.0)]
        turn_s: f64,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("msas-sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let faults = Faults::parse(&cli.faults).map_err(|e| anyhow::anyhow!("--faults: {e}"))?;
    let array = match &cli.array {
        Some(path) => ArrayConfig::load(path).context("cannot use the array configuration")?,
        None => ArrayConfig::default(),
    };
    let scenario = match &cli.scenario {
        Command::Drive {
            runs,
            length_m,
            vehicle,
            fork,
            passing_trains,
        } => {
            if !(20.0..=20_000.0).contains(length_m) {
                anyhow::bail!("--length-m must be 20 to 20000 m, not {length_m}");
            }
            Scenario::Drive(DriveOptions {
                runs: *runs,
                route_length_m: *length_m,
                vehicle: match vehicle.as_str() {
                    "car" => Vehicle::Car,
                    "train" => Vehicle::Train,
                    other => anyhow::bail!("--vehicle must be car or train, not {other:?}"),
                },
                fork: *fork,
                passing_trains: *passing_trains,
            })
        }
        Command::Station { duration_s, trains } => Scenario::Station(StationOptions {
            duration_s: *duration_s,
            trains: *trains,
        }),
        Command::Calibration {
            poses,
            still_s,
            turn_s,
        } => {
            if *poses == 0 || *still_s <= 0.0 || *turn_s < 0.0 {
                anyhow::bail!("calibration needs at least one pose and a positive still time");
            }
            Scenario::Calibration(CalibrationOptions {
                poses: *poses,
                still_s: *still_s,
                turn_s: *turn_s,
            })
        }
    };
    let options = SimOptions {
        seed: cli.seed,
        faults,
        array,
        ..SimOptions::default()
    };
    let started = Instant::now();
    eprintln!("simulating {} (seed {}) ...", scenario.name(), cli.seed);
    let (written, truth) = simulate_to_dir(&scenario, &options, &cli.output)
        .with_context(|| format!("cannot write into {}", cli.output.display()))?;
    let seconds = truth.samples as f64 * truth.sample_period_ns as f64 / 1e9;
    eprintln!(
        "{:.0} s of capture ({} samples) in {:.2} s",
        seconds,
        truth.samples,
        started.elapsed().as_secs_f64()
    );
    eprintln!("  capture: {}", written.capture.display());
    eprintln!("  truth:   {}", written.truth.display());
    if let Some(p) = &written.poses {
        eprintln!("  poses:   {}", p.display());
    }
    if let Some(d) = &truth.drive {
        let p = &d.paths[0];
        eprintln!(
            "  route start {:.6},{:.6} end {:.6},{:.6} ({} runs)",
            p.start.lat,
            p.start.lon,
            p.end.lat,
            p.end.lon,
            d.runs.len()
        );
    }
    Ok(())
}

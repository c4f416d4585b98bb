//! A physical simulator of the Magnetic Sensor Array System: captures byte-for-byte in the
//! controller's format (SLCAN frames and NMEA sentences, CONTRACT §1–3), made from a model of
//! the field, the vehicle, the sensors and the GNSS receiver, with the ground truth a test
//! needs.
//!
//! Three scenarios follow the thesis: [`drive`] (chapter 4: runs over a route whose buried
//! objects give every sensor its own signature), [`station`] (chapter 5: the array on a
//! platform, traction currents and neighbouring trains) and [`calibration`] (chapter 3: still
//! poses in an undisturbed field, with reference fluxgate readings). Faults can be injected
//! ([`capture::Faults`]). Everything follows from the seed: the same seed and version give the
//! same bytes.
//!
//! ```
//! use msas_sim::{simulate, Scenario, SimOptions};
//! use msas_sim::calibration::CalibrationOptions;
//!
//! let scenario = Scenario::Calibration(CalibrationOptions { poses: 2, still_s: 1.0, turn_s: 1.0, ..Default::default() });
//! let mut capture = Vec::new();
//! let out = simulate(&scenario, &SimOptions::default(), &mut capture, &mut |_, _| {}).unwrap();
//! assert_eq!(out.truth.samples, 800);
//! assert_eq!(out.truth.calibration.unwrap().poses.len(), 2);
//! assert!(capture.starts_with(b"t021"));
//! ```
#![deny(missing_docs)]

pub mod array;
pub mod calibration;
pub mod capture;
#[cfg(feature = "cli")]
pub mod cli;
mod consist;
pub mod drive;
pub mod field;
pub mod fixtures;
pub mod geometry;
pub mod gnss;
pub mod network;
mod railway;
pub mod region;
pub mod route;
pub mod sensors;
pub mod station;
pub mod truth;
pub mod world;

use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use msas_wire::ArrayConfig;
use rand::{RngExt as _, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::array::SimArray;
use crate::capture::{CaptureWriter, ElementReading, Faults};
use crate::truth::Truth;

/// A model that produces the readings of every sample and the GNSS fix of every second.
pub trait Model {
    /// Samples (SYNC pulses) in the capture.
    fn samples(&self) -> u64;
    /// The readings of sample `index`.
    fn reading(&mut self, index: u64, rng: &mut ChaCha8Rng) -> Vec<ElementReading>;
    /// The receiver's fix at the PPS of `second` (seconds from the start).
    fn fix(&self, second: u64, rng: &mut ChaCha8Rng) -> Option<gnss::GnssFix>;
}

/// Which scenario to simulate.
#[derive(Debug, Clone, PartialEq)]
pub enum Scenario {
    /// Runs over a route.
    Drive(drive::DriveOptions),
    /// A stay on a station platform.
    Station(station::StationOptions),
    /// A calibration session.
    Calibration(calibration::CalibrationOptions),
}

impl Scenario {
    /// Checks what a caller asks for against what the models support: a route of
    /// 20-20 000 m, a calibration of at least one pose with a positive still time.
    pub fn check(&self) -> Result<(), String> {
        match self {
            Scenario::Drive(d) if !(20.0..=20_000.0).contains(&d.route_length_m) => Err(format!(
                "--length-m must be 20 to 20000 m, not {}",
                d.route_length_m
            )),
            Scenario::Calibration(c)
                if c.poses == 0
                    || !(c.still_s > 0.0 && c.still_s.is_finite())
                    || c.turn_s.is_nan()
                    || c.turn_s < 0.0 =>
            {
                Err("calibration needs at least one pose and a positive still time".to_owned())
            }
            _ => Ok(()),
        }
    }

    /// `drive`, `station` or `calibration`.
    pub fn name(&self) -> &'static str {
        match self {
            Scenario::Drive(_) => "drive",
            Scenario::Station(_) => "station",
            Scenario::Calibration(_) => "calibration",
        }
    }
}

/// Options common to every scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Seed of every random choice.
    pub seed: u64,
    /// Faults to inject.
    pub faults: Faults,
    /// The array (elements, positions, IMU element, SYNC rate, traction frequency).
    pub array: ArrayConfig,
    /// UTC second of the first sample.
    pub start_utc_s: i64,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            seed: 1,
            faults: Faults::default(),
            array: ArrayConfig::default(),
            start_utc_s: 1_565_006_400, // 2019-08-05 12:00:00 UTC
        }
    }
}

/// What a simulation produced besides the capture.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// The ground truth.
    pub truth: Truth,
    /// The reference readings, for a calibration session.
    pub poses_csv: Option<String>,
    /// The route's lanes as a track network (GeoJSON), for a drive.
    pub tracks_geojson: Option<String>,
}

/// Simulates a scenario, writing the capture to `capture`; `observer` sees every sample's
/// readings as they are sent (before any fault).
pub fn simulate(
    scenario: &Scenario,
    options: &SimOptions,
    capture: impl Write,
    observer: &mut dyn FnMut(u64, &[ElementReading]),
) -> io::Result<Output> {
    scenario
        .check()
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let array = SimArray::new(&options.array, &mut rng);
    let sensors = array.truth();
    let sync_hz = options.array.sync_hz;
    let start = options.start_utc_s;
    let mut poses_csv = None;
    let mut tracks_geojson = None;
    let (mut model, mut truth): (Box<dyn Model>, Truth) = {
        let blank = Truth {
            scenario: scenario.name().to_owned(),
            seed: options.seed,
            generator: format!("msas-sim {}", env!("CARGO_PKG_VERSION")),
            start_unix_ns: (start.max(0) as u64) * 1_000_000_000,
            sample_period_ns: options.array.sample_period_ns(),
            samples: 0,
            sensors,
            earth_field_ut: drive::EARTH_FIELD_UT,
            faults: Default::default(),
            drive: None,
            station: None,
            calibration: None,
            network: None,
        };
        match scenario {
            Scenario::Drive(o) => {
                let m = drive::Drive::new(o, array, sync_hz, start, &mut rng);
                tracks_geojson = Some(m.tracks_geojson());
                let t = Truth {
                    drive: Some(m.truth()),
                    ..blank
                };
                (Box::new(m), t)
            }
            Scenario::Station(o) => {
                let m = station::Station::new(
                    o,
                    array,
                    options.array.traction_hz,
                    sync_hz,
                    start,
                    &mut rng,
                );
                let t = Truth {
                    station: Some(m.truth()?),
                    ..blank
                };
                (Box::new(m), t)
            }
            Scenario::Calibration(o) => {
                let m = calibration::Calibration::new(o, array, sync_hz, start, &mut rng);
                poses_csv = Some(m.poses_csv(&mut rng));
                let t = Truth {
                    calibration: Some(m.truth()),
                    ..blank
                };
                (Box::new(m), t)
            }
        }
    };
    let samples = model.samples();
    let faults = write_capture(model.as_mut(), options, capture, &mut rng, observer)?;
    truth.samples = samples;
    truth.faults = faults;
    Ok(Output {
        truth,
        poses_csv,
        tracks_geojson,
    })
}

/// Runs a model sample by sample into the controller's byte stream, with the faults of
/// `options`; `observer` sees every sample's readings as they are sent (before any fault).
pub(crate) fn write_capture(
    model: &mut dyn Model,
    options: &SimOptions,
    capture: impl Write,
    rng: &mut ChaCha8Rng,
    observer: &mut dyn FnMut(u64, &[ElementReading]),
) -> io::Result<capture::FaultTruth> {
    let sync_hz = options.array.sync_hz;
    let samples = model.samples();
    let seconds = samples / u64::from(sync_hz.max(1));
    let mut missed = Vec::new();
    while missed.len() < options.faults.missed_rst && seconds > 3 {
        let s = rng.random_range(2..seconds - 1);
        if !missed.contains(&s) {
            missed.push(s);
        }
    }
    missed.sort_unstable();
    let mut writer = CaptureWriter::new(capture, options.faults.clone(), sync_hz, missed);
    for index in 0..samples {
        let readings = model.reading(index, rng);
        observer(index, &readings);
        let m = &*model;
        writer.write_sample(&readings, rng, &mut |second, rng| {
            m.fix(second, rng)
                .map(|f| gnss::sentences(&f))
                .unwrap_or_default()
        })?;
    }
    let (_, faults) = writer.finish()?;
    Ok(faults)
}

/// The files a simulation writes into its output folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Written {
    /// `DIR/capture.txt`.
    pub capture: PathBuf,
    /// `DIR/truth.json`.
    pub truth: PathBuf,
    /// `DIR/poses.csv`, for a calibration session.
    pub poses: Option<PathBuf>,
    /// `DIR/tracks.geojson`, for a drive: its lanes as a track network.
    pub tracks: Option<PathBuf>,
}

/// Simulates into a folder: `capture.txt`, `truth.json` and, for a calibration session,
/// `poses.csv`.
pub fn simulate_to_dir(
    scenario: &Scenario,
    options: &SimOptions,
    dir: &Path,
) -> io::Result<(Written, Truth)> {
    scenario
        .check()
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
    std::fs::create_dir_all(dir)?;
    let capture = dir.join("capture.txt");
    let file = BufWriter::with_capacity(1 << 20, std::fs::File::create(&capture)?);
    let out = simulate(scenario, options, file, &mut |_, _| {})?;
    let truth_path = dir.join("truth.json");
    let json = serde_json::to_string(&out.truth).map_err(io::Error::other)?;
    std::fs::write(&truth_path, json + "\n")?;
    let poses = match &out.poses_csv {
        Some(csv) => {
            let p = dir.join("poses.csv");
            std::fs::write(&p, csv)?;
            Some(p)
        }
        None => None,
    };
    let tracks = match &out.tracks_geojson {
        Some(text) => {
            let p = dir.join("tracks.geojson");
            std::fs::write(&p, text.clone() + "\n")?;
            Some(p)
        }
        None => None,
    };
    Ok((
        Written {
            capture,
            truth: truth_path,
            poses,
            tracks,
        },
        out.truth,
    ))
}

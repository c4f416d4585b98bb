//! Where a train is on a track network, from its magnetic signature: the network
//! ([`network`]), the magnetic map's format ([`map`]) and the tracker ([`tracker`]), with
//! no input or output of their own. The tracker takes measurements in time order (a map
//! sensor's filtered field norm, the IMU's forward force, a GNSS fix or speed) and gives the
//! rows of `track.csv` (CONTRACT §8) as soon as their time has passed; reading a recording
//! (`msas-analyze track`) or a running array (`msas-record --map`) is the caller's.
//!
//! [`tracker::FieldFront`] makes a magnetometer's raw samples the tracker's inputs (its
//! calibration, [`calibration`], and the low-pass of [`field`]); [`tracker::Reorder`] puts
//! the filter's delayed outputs back into time order beside the other inputs.
//! Every constant of the model is a setting of [`config::TrackerConfig`], which a TOML file
//! may change (`docs/tracker.toml` lists each with its default and where it comes from).
//!
//! A train at 10 m/s on a 400 m track whose map one sensor holds; a fix at the start, then
//! the field alone:
//!
//! ```
//! use msas_track::map::{Map, MapFile, MapTrack, CELL_M, FORMAT};
//! use msas_track::network::{Network, TrackLine};
//! use msas_track::tracker::{Input, Status, Tracker, TrackerSetup};
//!
//! let field_ut = |x: f64| 48.0 + 0.6 * (x / 1.3).sin() + 0.5 * (x / 2.9).sin() + 0.4 * (x / 0.7).sin();
//! let line = TrackLine::new("A".into(), vec![[0.0, 0.0], [400.0, 0.0]]);
//! let network = Network::from_tracks([48.0, 11.0], vec![line]);
//! let cells = (400.0 / CELL_M) as usize + 1;
//! let mean: Vec<f32> = (0..cells).map(|c| field_ut(c as f64 * CELL_M) as f32).collect();
//! let file = MapFile {
//!     format: FORMAT.into(),
//!     spacing_m: CELL_M,
//!     sensors: vec!["e06/pni".into()],
//!     lateral_m: vec![0.0],
//!     tracks: vec![MapTrack {
//!         id: "A".into(),
//!         length_m: 400.0,
//!         cells,
//!         file: "track-000.f32".into(),
//!         runs: 3,
//!         covered: 1.0,
//!         placement_sigma_m: Vec::new(),
//!     }],
//!     runs: Vec::new(),
//!     calibration: None,
//!     network,
//! };
//! let map = Map { file, mean: vec![mean], spread: vec![vec![0.1; cells]] };
//!
//! let start_ns = 1_700_000_000_000_000_000;
//! let setup = TrackerSetup {
//!     particles: 300,
//!     seed: 1,
//!     has_imu: false,
//!     from_ns: start_ns,
//!     to_ns: u64::MAX,
//!     config: Default::default(), // or TrackerConfig::from_toml(text)?
//! };
//! let mut tracker = Tracker::new(&map, &Default::default(), setup)?;
//! let mut rows = Vec::new();
//! for i in 0..1200u64 {
//!     // 30 s of the sensor's norm at 40 Hz, a GNSS fix and speed each second of the first 5.
//!     let t_ns = start_ns + i * 25_000_000;
//!     let x_m = 20.0 + 10.0 * (i as f64 / 40.0);
//!     if i % 40 == 0 && i < 200 {
//!         let at = map.file.network.to_geodetic((0, x_m));
//!         tracker.push(t_ns, Input::Fix { at }, &mut |row| rows.push(row));
//!         tracker.push(t_ns, Input::Speed { speed_mps: 10.0 }, &mut |row| rows.push(row));
//!     }
//!     let norm = Input::Norm { sensor: 0, norm_ut: field_ut(x_m) };
//!     tracker.push(t_ns, norm, &mut |row| rows.push(row));
//! }
//! let last = rows.last().unwrap();
//! let truth_m = 20.0 + 10.0 * (last.unix_time_s - start_ns as f64 / 1e9);
//! assert!((last.along_m - truth_m).abs() < 2.0, "{} m, truth {truth_m} m", last.along_m);
//! assert_eq!((last.status, last.track_id.as_deref()), (Status::Tracking, Some("A")));
//! # Ok::<(), msas_track::Error>(())
//! ```
#![deny(missing_docs)]

pub mod calibration;
pub mod config;
mod error;
pub mod field;
pub mod geo;
mod index;
pub mod map;
pub mod network;
pub mod sensors;
pub mod tracker;

pub use error::{Error, Result};

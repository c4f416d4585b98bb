//! The analyses of MSAS recordings, one module tree per command: [`calibrate`] (thesis
//! chapter 3), [`localize`] (the localization benchmark, chapter 4), [`neighbor`] (the
//! neighbouring-train analysis, chapter 5) and [`export`] (recordings as Parquet or CSV
//! tables), on a shared [`core`]: the names of things, the
//! one pass over a recording's samples, `calibration.json`, statistics, the transit
//! detector, output folders and SVG charts.
//!
//! The command line (the `msas-analyze` binary and its argument parser, [`cli`]) is the
//! default feature `cli`; with `default-features = false` the library brings neither clap
//! nor indicatif nor anyhow along.
//!
//! ```
//! use msas_analyze::calibrate::fit::{fit_reference, Fit};
//! // Four poses and their reference readings; the sensor reads 2 µT too much on X.
//! let reference = [[48.0, 0.0, 0.0], [0.0, 48.0, 0.0], [0.0, 0.0, 48.0], [-30.0, -30.0, -20.0]];
//! let sensor = reference.map(|r| [r[0] + 2.0, r[1], r[2]]);
//! let fit = fit_reference(&sensor, &reference).unwrap();
//! assert!((fit.b[0] + 2.0).abs() < 1e-9);
//! ```
#![deny(missing_docs)]

pub mod calibrate;
#[cfg(feature = "cli")]
pub mod cli;
pub mod core;
mod error;
pub mod export;
pub mod localize;
pub mod neighbor;
pub mod network;

pub use error::{Error, Result};
/// The filters, from `msas-dsp`.
pub use msas_dsp as filter;

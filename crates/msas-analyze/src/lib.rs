//! The analyses of MSAS recordings: sensor calibration (thesis chapter 3), and the shared
//! pieces the localization benchmark and the neighbouring-train analysis build on (reading a
//! recording's magnetometers, applying `calibration.json`, SVG plots).
//!
//! ```
//! use msas_analyze::calibrate::{fit_reference, Fit};
//! // Four poses and their reference readings; the sensor reads 2 µT too much on X.
//! let reference = [[48.0, 0.0, 0.0], [0.0, 48.0, 0.0], [0.0, 0.0, 48.0], [-30.0, -30.0, -20.0]];
//! let sensor = reference.map(|r| [r[0] + 2.0, r[1], r[2]]);
//! let fit = fit_reference(&sensor, &reference).unwrap();
//! assert!((fit.b[0] + 2.0).abs() < 1e-9);
//! ```
#![deny(missing_docs)]

pub mod calfile;
pub mod calibrate;
pub mod cmd_calibrate;
pub mod cmd_localize;
pub mod cmd_neighbor;
pub mod disturbance;
mod error;
pub mod matching;
mod output;
pub mod plot;
pub mod runs;
pub mod sensors;
pub mod signature;
mod stats;

pub use error::{Error, Result};
/// The filters, from `msas-dsp`.
pub use msas_dsp as filter;

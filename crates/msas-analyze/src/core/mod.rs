//! What every analysis shares: the names of things ([`kinds`]), opening a recording and the
//! one pass over its samples ([`samples`]), a queue of samples that spills to a scratch file
//! ([`spill`]), `calibration.json` ([`calfile`]), places on the
//! Earth ([`geo`]), statistics
//! ([`stats`]), the transit detector ([`transit`]), the output folder ([`output`]), CSV
//! tables ([`csv`]), SVG charts ([`plot`]), `report.html` ([`report`]) and times for people
//! ([`time`]).

pub use msas_track::calibration as calfile;
pub mod csv;
pub use msas_track::geo;
pub mod kinds;
pub(crate) mod output;
pub mod plot;
pub mod report;
pub mod samples;
pub mod spill;
pub mod stats;
pub mod time;
pub mod transit;

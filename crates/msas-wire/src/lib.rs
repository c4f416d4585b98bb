//! The MSAS controller's wire format, without I/O.
//!
//! The controller forwards every CAN frame of the sensor bus and every NMEA sentence of the
//! GNSS receiver over one USB serial line (CONTRACT §1). A CAN frame is an SLCAN (Lawicel)
//! line, `tiiildd…` with an optional 4-digit timestamp, ended by CR; a GNSS sentence is NMEA
//! 0183, `$…*hh` with its XOR checksum, ended by CR LF; no line is longer than
//! [`MAX_LINE_BYTES`]. The 11-bit identifier of a frame is origin (1 bit, set for frames the
//! controller sends) | message (5 bits) | element (5 bits), as thesis Figure 2.6 lays it out;
//! every sensor payload starts with the element's big-endian 16-bit sample counter, followed
//! by the KMX62 (little-endian int16), PNI RM3100 (big-endian int24, X/Y and Z in two frames)
//! or Xsens (big-endian float32, a vector across two frames) values (CONTRACT §2). [`Scales`]
//! turn counts into µT and m/s².
//!
//! [`slcan`] parses lines into frames, [`can`] decodes identifiers and payloads, [`reject`]
//! names why a line is unusable, [`nmea`] checks and builds sentences, [`encode`] is the
//! inverse of the decoder (the simulator writes captures with it), and [`dbc`] describes the
//! bus for CAN tools. With the `testing` feature, [`testing`] generates a capture whose every
//! value is a known function of element and time.
//!
//! ```
//! use msas_wire::{can, encode, slcan};
//!
//! let [xy, _z] = encode::pni_payloads(7, [760, -57, -1900]);
//! let line = encode::frame_line(can::can_id(false, can::msg::PNI_XY, 1), &xy);
//! let frame = slcan::parse(line.as_bytes()).unwrap();
//! let decoded = can::decode(&frame).unwrap();
//! assert_eq!((decoded.element, decoded.counter), (1, 7));
//! ```
#![deny(missing_docs)]

pub mod array;
pub mod can;
pub mod dbc;
pub mod encode;
pub mod nmea;
pub mod reject;
mod scales;
pub mod slcan;
#[cfg(feature = "testing")]
pub mod testing;

pub use array::ArrayConfig;
pub use scales::Scales;

/// The longest line the controller sends, without its line end; a longer one is rejected.
pub const MAX_LINE_BYTES: usize = 128;

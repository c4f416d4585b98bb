//! Message types, JSON schemas, topic names, array configuration and the MCAP writer and
//! reader of the MSAS toolkit.
//!
//! Everything that `msas-record` writes and `msas-analyze` reads goes through this crate, so
//! the format of CONTRACT §5 is defined once: the serde structs in [`messages`] validate against
//! the schema files in `schemas/` (embedded by [`schemas`]), topic names come from [`topics`],
//! and [`RecordingWriter`] is the only place that chooses the MCAP options.
//!
//! Write a sample and read it back:
//!
//! ```
//! use msas_mcap::messages::{MagneticField, Timestamp};
//! use msas_mcap::topics::{sensor_topic, SensorKind};
//! use msas_mcap::{schemas, Recording, RecordingWriter, WriterOptions};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("one.mcap");
//! let topic = sensor_topic(3, SensorKind::Pni);
//! let sample = MagneticField::new(
//!     Timestamp::from_ns(1_000_005_000_000), 3, 1, [20.0, -1.5, 43.25], [760, -57, 1643],
//! );
//! let mut writer = RecordingWriter::new(std::fs::File::create(&path)?, "doc", WriterOptions::default())?;
//! let channel = writer.channel(&topic, schemas::MAGNETIC_FIELD)?;
//! writer.write(channel, sample.timestamp.as_ns(), sample.timestamp.as_ns(), &sample)?;
//! writer.finish()?;
//!
//! let recording = Recording::open(&path)?;
//! assert_eq!(recording.elements(SensorKind::Pni), vec![3]);
//! let read: Vec<_> = recording.messages::<MagneticField>(&[&topic])?.collect::<Result<_, _>>()?;
//! assert_eq!(read[0].message, sample);
//! assert_eq!(read[0].log_time_ns, 1_000_005_000_000);
//! # Ok(()) }
//! ```
#![deny(missing_docs)]

pub mod array;
mod error;
pub mod messages;
pub mod metadata;
mod reader;
pub mod recover;
pub mod schemas;
pub mod sink;
pub mod topics;
mod writer;

pub use array::ArrayConfig;
pub use error::{Error, Result};
pub use reader::{Decoded, Messages, RawMessage, RawMessages, Recording, TopicInfo};
pub use recover::{partial_path, recover, RecoverReport};
pub use sink::{ChannelId, MemoryReport, MemorySink, MessageSink};
pub use writer::{RecordingWriter, WriterOptions};

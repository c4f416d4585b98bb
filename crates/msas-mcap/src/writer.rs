//! The one place that opens an MCAP writer for MSAS recordings, with the options of CONTRACT §5:
//! chunked, zstd-compressed, with statistics, summary, chunk and message indexes and CRCs.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::schemas::{SchemaDef, MESSAGE_ENCODING, SCHEMA_ENCODING};

/// Tuning of the MCAP writer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterOptions {
    /// Target uncompressed chunk size, bytes.
    pub chunk_size_bytes: u64,
    /// zstd level (1 is fast and still compresses JSON samples about 8:1).
    pub zstd_level: u32,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            chunk_size_bytes: 1024 * 1024,
            zstd_level: 1,
        }
    }
}

/// A channel handle returned by [`RecordingWriter::channel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId(u16);

/// Writes JSON messages on named topics into an MCAP file.
///
/// Channels are created on first use, so a recording holds a channel for every stream that
/// actually had data and no empty ones.
pub struct RecordingWriter<W: Write + Seek> {
    inner: mcap::Writer<W>,
    schema_ids: BTreeMap<&'static str, u16>,
    sequences: Vec<u64>,
    topics: Vec<String>,
    time_span_ns: Option<(u64, u64)>,
    buffer: Vec<u8>,
}

impl<W: Write + Seek> std::fmt::Debug for RecordingWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingWriter")
            .field("channels", &self.sequences.len())
            .finish_non_exhaustive()
    }
}

impl<W: Write + Seek> RecordingWriter<W> {
    /// Starts an MCAP file on `sink`; `library` names the writing program and version.
    pub fn new(sink: W, library: &str, options: WriterOptions) -> Result<Self> {
        let inner = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.zstd_level)
            .chunk_size(Some(options.chunk_size_bytes))
            .library(library)
            .create(sink)
            .map_err(|e| Error::mcap("cannot start the MCAP file", e))?;
        Ok(RecordingWriter {
            inner,
            schema_ids: BTreeMap::new(),
            sequences: Vec::new(),
            topics: Vec::new(),
            time_span_ns: None,
            buffer: Vec::with_capacity(512),
        })
    }

    /// The channel of `topic` with messages of `schema`, created on first call.
    pub fn channel(&mut self, topic: &str, schema: SchemaDef) -> Result<ChannelId> {
        let schema_id = match self.schema_ids.get(schema.name) {
            Some(&id) => id,
            None => {
                let id = self
                    .inner
                    .add_schema(schema.name, SCHEMA_ENCODING, schema.json.as_bytes())
                    .map_err(|e| Error::mcap(format!("cannot add schema {}", schema.name), e))?;
                self.schema_ids.insert(schema.name, id);
                id
            }
        };
        let id = self
            .inner
            .add_channel(schema_id, topic, MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(|e| Error::mcap(format!("cannot add channel {topic}"), e))?;
        let index = usize::from(id);
        if self.sequences.len() <= index {
            self.sequences.resize(index + 1, 0);
            self.topics.resize(index + 1, String::new());
        }
        self.topics[index] = topic.to_owned();
        Ok(ChannelId(id))
    }

    /// Writes one message, serialised as JSON.
    pub fn write<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> Result<()> {
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, message).map_err(|source| Error::Json {
            context: "cannot serialise a message".to_owned(),
            source,
        })?;
        let sequence = match self.sequences.get_mut(usize::from(channel.0)) {
            Some(s) => {
                *s += 1;
                // Sequence numbers are 32-bit in MCAP and may wrap; the count does not.
                *s as u32
            }
            None => 0,
        };
        self.time_span_ns = Some(match self.time_span_ns {
            None => (log_time_ns, log_time_ns),
            Some((first, last)) => (first.min(log_time_ns), last.max(log_time_ns)),
        });
        let header = mcap::records::MessageHeader {
            channel_id: channel.0,
            sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.inner
            .write_to_known_channel(&header, &self.buffer)
            .map_err(|e| Error::mcap("cannot write a message", e))
    }

    /// Messages written so far on each topic (the sequence numbers count them).
    pub fn message_counts(&self) -> BTreeMap<String, u64> {
        let mut counts = BTreeMap::new();
        for (topic, &n) in self.topics.iter().zip(&self.sequences) {
            if !topic.is_empty() {
                *counts.entry(topic.clone()).or_insert(0) += n;
            }
        }
        counts
    }

    /// First and last log time written, ns.
    pub fn time_span_ns(&self) -> Option<(u64, u64)> {
        self.time_span_ns
    }

    /// Writes a metadata record (string keys and values).
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        self.inner
            .write_metadata(&mcap::records::Metadata {
                name: name.to_owned(),
                metadata: entries,
            })
            .map_err(|e| Error::mcap(format!("cannot write metadata {name}"), e))
    }

    /// Finishes the file: last chunk, summary section with statistics and indexes, footer.
    pub fn finish(mut self) -> Result<W> {
        self.inner
            .finish()
            .map_err(|e| Error::mcap("cannot finish the MCAP file", e))?;
        Ok(self.inner.into_inner())
    }
}

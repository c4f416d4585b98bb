//! Where a converter's messages go: [`MessageSink`] is what the recorder needs of an MCAP
//! writer, so that the same conversion can also run into [`MemorySink`], which serialises and
//! counts every message without a file or a writer thread (for fuzzing and for measuring the
//! conversion alone).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::schemas::SchemaDef;

/// A channel handle returned by [`MessageSink::channel`]: its index in the order channels
/// were created.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId(u16);

impl ChannelId {
    /// The channel with this index (in the order channels were created).
    pub fn from_index(index: u16) -> Self {
        ChannelId(index)
    }

    /// Its index.
    pub fn index(self) -> u16 {
        self.0
    }
}

/// The messages of a recording, going somewhere.
pub trait MessageSink {
    /// What [`MessageSink::finish`] gives back.
    type Finished;

    /// The channel of `topic` with messages of `schema`, created on first call.
    fn channel(&mut self, topic: &str, schema: SchemaDef) -> Result<ChannelId>;

    /// Serialises and writes one message.
    fn write<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> Result<()>;

    /// Writes one message into the file only, a live view having been shown it already by
    /// [`MessageSink::view`]. Without a live view, the same as [`MessageSink::write`].
    fn write_unviewed<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> Result<()> {
        self.write(channel, log_time_ns, publish_time_ns, message)
    }

    /// Shows one message to a live view only, ahead of the file (which gets it later through
    /// [`MessageSink::write_unviewed`]). Without a live view, nothing.
    fn view<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) {
        let _ = (channel, log_time_ns, publish_time_ns, message);
    }

    /// Writes a metadata record.
    fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()>;

    /// Closes the current chunk (a point the file can be recovered to).
    fn flush_chunk(&mut self) -> Result<()>;

    /// Closes the current chunk and returns the bytes written so far.
    fn size_so_far(&mut self) -> Result<u64>;

    /// Messages written per topic.
    fn message_counts(&self) -> BTreeMap<String, u64>;

    /// First and last log time written, ns.
    fn time_span_ns(&self) -> Option<(u64, u64)>;

    /// Finishes the recording.
    fn finish(self) -> Result<Self::Finished>;
}

/// A sink that keeps only counts: of messages per topic and, when made with
/// [`MemorySink::serialising`], of the bytes of their JSON as the file would hold it
/// (serialised into a buffer it reuses).
#[derive(Debug, Default)]
pub struct MemorySink {
    serialise: bool,
    topics: Vec<String>,
    counts: Vec<u64>,
    json: Vec<u8>,
    bytes: u64,
    metadata: Vec<String>,
    time_span_ns: Option<(u64, u64)>,
}

/// What a [`MemorySink`] saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MemoryReport {
    /// Messages per topic.
    pub topic_counts: BTreeMap<String, u64>,
    /// Bytes of JSON serialised.
    pub message_bytes: u64,
    /// Names of the metadata records, in order.
    pub metadata: Vec<String>,
}

impl MemorySink {
    /// Counts messages without serialising them (for fuzzing the stream path).
    pub fn counting() -> Self {
        MemorySink::default()
    }

    /// Serialises every message as the recorder's writer would, and counts its bytes.
    pub fn serialising() -> Self {
        MemorySink {
            serialise: true,
            ..MemorySink::default()
        }
    }
}

impl MessageSink for MemorySink {
    type Finished = MemoryReport;

    fn channel(&mut self, topic: &str, _schema: SchemaDef) -> Result<ChannelId> {
        let index = match self.topics.iter().position(|t| t == topic) {
            Some(i) => i,
            None => {
                self.topics.push(topic.to_owned());
                self.counts.push(0);
                self.topics.len() - 1
            }
        };
        u16::try_from(index)
            .map(ChannelId::from_index)
            .map_err(|_| {
                Error::mcap(
                    format!("cannot add channel {topic}"),
                    mcap::McapError::TooManyChannels,
                )
            })
    }

    fn write<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        _publish_time_ns: u64,
        message: &T,
    ) -> Result<()> {
        let Some(count) = self.counts.get_mut(usize::from(channel.index())) else {
            return Err(Error::mcap(
                "cannot write a message",
                mcap::McapError::UnknownChannel(0, channel.index()),
            ));
        };
        *count += 1;
        if self.serialise {
            self.json.clear();
            serde_json::to_writer(&mut self.json, message).map_err(|source| Error::Json {
                context: "cannot serialise a message".to_owned(),
                source,
            })?;
            self.bytes += self.json.len() as u64;
        }
        self.time_span_ns = Some(match self.time_span_ns {
            None => (log_time_ns, log_time_ns),
            Some((a, b)) => (a.min(log_time_ns), b.max(log_time_ns)),
        });
        Ok(())
    }

    fn metadata(&mut self, name: &str, _entries: BTreeMap<String, String>) -> Result<()> {
        self.metadata.push(name.to_owned());
        Ok(())
    }

    fn flush_chunk(&mut self) -> Result<()> {
        Ok(())
    }

    fn size_so_far(&mut self) -> Result<u64> {
        Ok(self.bytes)
    }

    fn message_counts(&self) -> BTreeMap<String, u64> {
        self.topics
            .iter()
            .cloned()
            .zip(self.counts.iter().copied())
            .collect()
    }

    fn time_span_ns(&self) -> Option<(u64, u64)> {
        self.time_span_ns
    }

    fn finish(self) -> Result<MemoryReport> {
        Ok(MemoryReport {
            topic_counts: self.message_counts(),
            message_bytes: self.bytes,
            metadata: self.metadata,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{NmeaSentence, Timestamp};

    #[test]
    fn a_memory_sink_counts_messages_per_topic_and_their_json_bytes() {
        let mut sink = MemorySink::serialising();
        let a = sink
            .channel("/gnss/nmea", crate::schemas::NMEA_SENTENCE)
            .unwrap();
        let b = sink
            .channel("/other", crate::schemas::NMEA_SENTENCE)
            .unwrap();
        assert_eq!(
            sink.channel("/gnss/nmea", crate::schemas::NMEA_SENTENCE)
                .unwrap(),
            a
        );
        let m = NmeaSentence {
            timestamp: Timestamp::from_ns(5),
            sentence: "$GPTXT*00".to_owned(),
        };
        // The message as CONTRACT §5 writes it: a Foxglove time, then the sentence.
        let json = r#"{"timestamp":{"sec":0,"nsec":5},"sentence":"$GPTXT*00"}"#;
        let json_len = json.len() as u64;
        for t in [30, 10, 20] {
            sink.write(a, t, t, &m).unwrap();
        }
        sink.write(b, 40, 40, &m).unwrap();
        sink.metadata("msas.array", BTreeMap::new()).unwrap();
        assert_eq!(sink.time_span_ns(), Some((10, 40)));
        assert_eq!(sink.size_so_far().unwrap(), 4 * json_len);
        let report = sink.finish().unwrap();
        assert_eq!(report.topic_counts["/gnss/nmea"], 3);
        assert_eq!(report.topic_counts["/other"], 1);
        assert_eq!(report.metadata, ["msas.array"]);
        let mut counting = MemorySink::counting();
        let c = counting
            .channel("/x", crate::schemas::NMEA_SENTENCE)
            .unwrap();
        counting.write(c, 1, 1, &m).unwrap();
        assert_eq!(counting.size_so_far().unwrap(), 0);
    }
}

//! The one place that opens an MCAP writer for MSAS recordings, with the options of CONTRACT §5:
//! chunked, zstd-compressed, with statistics, summary, chunk and message indexes and CRCs.
//!
//! Serialising messages and compressing chunks each take about half of a conversion's time, so
//! the MCAP writer runs on its own thread: [`RecordingWriter`] serialises messages into batches
//! on the caller's thread and hands them over a bounded queue (64 batches of 128 KiB), which
//! keeps memory bounded and both cores busy.

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::schemas::{SchemaDef, MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::sink::ChannelId;

/// Tuning of the MCAP writer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterOptions {
    /// Target uncompressed chunk size, bytes.
    pub chunk_size_bytes: u64,
    /// zstd level (1 is fast and still compresses JSON samples several times).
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

/// Messages serialised on the caller's thread, written on the writer's.
#[derive(Debug, Default)]
struct Batch {
    data: Vec<u8>,
    /// Channel, sequence, log time, publish time, end offset in `data`.
    messages: Vec<(u16, u32, u64, u64, usize)>,
}

const BATCH_BYTES: usize = 128 * 1024;
const QUEUE_BATCHES: usize = 64;

enum Command {
    Schema(u16, SchemaDef),
    Channel(u16, u16, String),
    Messages(Batch),
    Metadata(String, BTreeMap<String, String>),
    /// Close the chunk and flush the sink (a chunk boundary the file can be recovered to).
    Flush,
    /// Close the chunk and answer with the file's size so far.
    Size(SyncSender<u64>),
}

/// The sink, counting the file's size as the MCAP writer writes and seeks.
struct Counted<W> {
    inner: W,
    position: u64,
    size: Arc<AtomicU64>,
}

impl<W: Write> Write for Counted<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.position += n as u64;
        self.size.fetch_max(self.position, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for Counted<W> {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.position = self.inner.seek(pos)?;
        Ok(self.position)
    }
}

/// Writes JSON messages on named topics into an MCAP file.
///
/// Channels are created on first use, so a recording holds a channel for every stream that
/// actually had data and no empty ones.
pub struct RecordingWriter<W: Write + Seek + Send + 'static> {
    queue: Option<SyncSender<Command>>,
    thread: Option<JoinHandle<Result<W>>>,
    batch: Batch,
    schema_ids: BTreeMap<&'static str, u16>,
    channel_ids: BTreeMap<String, u16>,
    sequences: Vec<u64>,
    topics: Vec<String>,
    time_span_ns: Option<(u64, u64)>,
}

impl<W: Write + Seek + Send + 'static> std::fmt::Debug for RecordingWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingWriter")
            .field("channels", &self.topics)
            .finish_non_exhaustive()
    }
}

fn write_loop<W: Write + Seek>(
    mut inner: mcap::Writer<Counted<W>>,
    queue: Receiver<Command>,
    size: Arc<AtomicU64>,
) -> Result<W> {
    let empty = BTreeMap::new();
    for command in queue {
        match command {
            Command::Schema(id, schema) => {
                inner
                    .add_schema_with_id(id, schema.name, SCHEMA_ENCODING, schema.json.as_bytes())
                    .map_err(|e| Error::mcap(format!("cannot add schema {}", schema.name), e))?;
            }
            Command::Channel(id, schema_id, topic) => {
                inner
                    .add_channel_with_id(id, schema_id, &topic, MESSAGE_ENCODING, &empty)
                    .map_err(|e| Error::mcap(format!("cannot add channel {topic}"), e))?;
            }
            Command::Messages(batch) => {
                let mut start = 0;
                for &(channel_id, sequence, log_time, publish_time, end) in &batch.messages {
                    let header = mcap::records::MessageHeader {
                        channel_id,
                        sequence,
                        log_time,
                        publish_time,
                    };
                    inner
                        .write_to_known_channel(&header, &batch.data[start..end])
                        .map_err(|e| Error::mcap("cannot write a message", e))?;
                    start = end;
                }
            }
            Command::Metadata(name, metadata) => {
                inner
                    .write_metadata(&mcap::records::Metadata {
                        name: name.clone(),
                        metadata,
                    })
                    .map_err(|e| Error::mcap(format!("cannot write metadata {name}"), e))?;
            }
            Command::Flush => {
                inner
                    .flush()
                    .map_err(|e| Error::mcap("cannot close a chunk", e))?;
            }
            Command::Size(answer) => {
                inner
                    .flush()
                    .map_err(|e| Error::mcap("cannot close a chunk", e))?;
                // The caller may have given up waiting; nothing to do then.
                let _ = answer.send(size.load(Ordering::Relaxed));
            }
        }
    }
    inner
        .finish()
        .map_err(|e| Error::mcap("cannot finish the MCAP file", e))?;
    Ok(inner.into_inner().inner)
}

/// The MCAP writer options of every MSAS file (CONTRACT §5).
pub(crate) fn mcap_options(library: &str, options: WriterOptions) -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(options.zstd_level)
        // Compression already has a thread of its own; zstd's workers would only add
        // locking for the small writes of a message stream.
        .compression_threads(0)
        .chunk_size(Some(options.chunk_size_bytes))
        .library(library)
}

impl<W: Write + Seek + Send + 'static> RecordingWriter<W> {
    /// Starts an MCAP file on `sink`; `library` names the writing program and version.
    pub fn new(sink: W, library: &str, options: WriterOptions) -> Result<Self> {
        let size = Arc::new(AtomicU64::new(0));
        let counted = Counted {
            inner: sink,
            position: 0,
            size: size.clone(),
        };
        let inner = mcap_options(library, options)
            .create(counted)
            .map_err(|e| Error::mcap("cannot start the MCAP file", e))?;
        let (queue, receiver) = sync_channel(QUEUE_BATCHES);
        let thread = std::thread::Builder::new()
            .name("mcap-writer".to_owned())
            .spawn(move || write_loop(inner, receiver, size))
            .map_err(|e| Error::io("mcap writer thread", e))?;
        Ok(RecordingWriter {
            queue: Some(queue),
            thread: Some(thread),
            batch: Batch::default(),
            schema_ids: BTreeMap::new(),
            channel_ids: BTreeMap::new(),
            sequences: Vec::new(),
            topics: Vec::new(),
            time_span_ns: None,
        })
    }

    /// Hands a command to the writer thread; if that thread has stopped, its error.
    fn send(&mut self, command: Command) -> Result<()> {
        let sent = match &self.queue {
            Some(queue) => queue.send(command).is_ok(),
            None => false,
        };
        if sent {
            return Ok(());
        }
        self.queue = None;
        match self.join() {
            Err(e) => Err(e),
            Ok(_) => Err(Error::mcap(
                "the MCAP writer stopped",
                mcap::McapError::UnexpectedEof,
            )),
        }
    }

    fn join(&mut self) -> Result<W> {
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) | None => Err(Error::mcap(
                "the MCAP writer thread failed",
                mcap::McapError::UnexpectedEof,
            )),
        }
    }

    fn flush_batch(&mut self) -> Result<()> {
        if self.batch.messages.is_empty() {
            return Ok(());
        }
        let batch = std::mem::replace(
            &mut self.batch,
            Batch {
                data: Vec::with_capacity(BATCH_BYTES + 4096),
                messages: Vec::with_capacity(1024),
            },
        );
        self.send(Command::Messages(batch))
    }

    /// The channel of `topic` with messages of `schema`, created on first call.
    pub fn channel(&mut self, topic: &str, schema: SchemaDef) -> Result<ChannelId> {
        if let Some(&id) = self.channel_ids.get(topic) {
            return Ok(ChannelId::from_index(id));
        }
        let schema_id = match self.schema_ids.get(schema.name) {
            Some(&id) => id,
            None => {
                // Schema ids start at 1: 0 means "no schema" in MCAP.
                let id = self.schema_ids.len() as u16 + 1;
                self.schema_ids.insert(schema.name, id);
                self.send(Command::Schema(id, schema))?;
                id
            }
        };
        let id = u16::try_from(self.topics.len()).map_err(|_| {
            Error::mcap(
                format!("cannot add channel {topic}"),
                mcap::McapError::TooManyChannels,
            )
        })?;
        self.flush_batch()?;
        self.send(Command::Channel(id, schema_id, topic.to_owned()))?;
        self.channel_ids.insert(topic.to_owned(), id);
        self.topics.push(topic.to_owned());
        self.sequences.push(0);
        Ok(ChannelId::from_index(id))
    }

    /// Writes one message, serialised as JSON.
    pub fn write<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> Result<()> {
        let Some(count) = self.sequences.get_mut(usize::from(channel.index())) else {
            return Err(Error::mcap(
                "cannot write a message",
                mcap::McapError::UnknownChannel(0, channel.index()),
            ));
        };
        *count += 1;
        // Sequence numbers are 32-bit in MCAP and may wrap; the count does not.
        let sequence = *count as u32;
        serde_json::to_writer(&mut self.batch.data, message).map_err(|source| Error::Json {
            context: "cannot serialise a message".to_owned(),
            source,
        })?;
        self.batch.messages.push((
            channel.index(),
            sequence,
            log_time_ns,
            publish_time_ns,
            self.batch.data.len(),
        ));
        self.time_span_ns = Some(match self.time_span_ns {
            None => (log_time_ns, log_time_ns),
            Some((first, last)) => (first.min(log_time_ns), last.max(log_time_ns)),
        });
        if self.batch.data.len() >= BATCH_BYTES {
            self.flush_batch()?;
        }
        Ok(())
    }

    /// Messages written so far on each topic.
    pub fn message_counts(&self) -> BTreeMap<String, u64> {
        self.topics
            .iter()
            .cloned()
            .zip(self.sequences.iter().copied())
            .collect()
    }

    /// First and last log time written, ns.
    pub fn time_span_ns(&self) -> Option<(u64, u64)> {
        self.time_span_ns
    }

    /// Writes a metadata record (string keys and values).
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        self.flush_batch()?;
        self.send(Command::Metadata(name.to_owned(), entries))
    }

    /// Closes the current chunk and flushes the sink: everything written so far survives the
    /// process being killed, and [`crate::recover`] gets it back.
    pub fn flush_chunk(&mut self) -> Result<()> {
        self.flush_batch()?;
        self.send(Command::Flush)
    }

    /// Closes the current chunk, waits until the writer thread has written everything handed
    /// to it, and returns the size of the file so far, bytes (the summary section that
    /// [`finish`](Self::finish) adds is not yet in it).
    pub fn size_so_far(&mut self) -> Result<u64> {
        self.flush_batch()?;
        let (answer, size) = sync_channel(1);
        self.send(Command::Size(answer))?;
        match size.recv() {
            Ok(bytes) => Ok(bytes),
            Err(_) => {
                self.queue = None;
                self.join().and_then(|_| {
                    Err(Error::mcap(
                        "the MCAP writer stopped",
                        mcap::McapError::UnexpectedEof,
                    ))
                })
            }
        }
    }

    /// Finishes the file: last chunk, summary section with statistics and indexes, footer.
    pub fn finish(mut self) -> Result<W> {
        self.flush_batch()?;
        self.queue = None;
        self.join()
    }
}

impl<W: Write + Seek + Send + 'static> crate::sink::MessageSink for RecordingWriter<W> {
    type Finished = W;

    fn channel(&mut self, topic: &str, schema: SchemaDef) -> Result<ChannelId> {
        RecordingWriter::channel(self, topic, schema)
    }

    fn write<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> Result<()> {
        RecordingWriter::write(self, channel, log_time_ns, publish_time_ns, message)
    }

    fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        RecordingWriter::metadata(self, name, entries)
    }

    fn flush_chunk(&mut self) -> Result<()> {
        RecordingWriter::flush_chunk(self)
    }

    fn size_so_far(&mut self) -> Result<u64> {
        RecordingWriter::size_so_far(self)
    }

    fn message_counts(&self) -> BTreeMap<String, u64> {
        RecordingWriter::message_counts(self)
    }

    fn time_span_ns(&self) -> Option<(u64, u64)> {
        RecordingWriter::time_span_ns(self)
    }

    fn finish(self) -> Result<W> {
        RecordingWriter::finish(self)
    }
}

impl<W: Write + Seek + Send + 'static> Drop for RecordingWriter<W> {
    fn drop(&mut self) {
        // Dropped without finish (an error elsewhere): let the thread end; the file is left
        // unfinished, as a caller that did not finish it expects.
        self.queue = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{NmeaSentence, Timestamp};
    use std::io::{self, Cursor, SeekFrom};

    /// A sink that accepts `room` bytes, then fails like a full disk.
    #[derive(Debug)]
    struct FullDisk {
        inner: Cursor<Vec<u8>>,
        room: usize,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if self.inner.get_ref().len() + buf.len() > self.room {
                return Err(io::Error::new(io::ErrorKind::StorageFull, "disk full"));
            }
            self.inner.write(buf)
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    impl Seek for FullDisk {
        fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
            self.inner.seek(pos)
        }
    }

    #[test]
    fn a_failing_sink_is_an_error_not_a_panic_or_a_hang() {
        let sink = FullDisk {
            inner: Cursor::new(Vec::new()),
            room: 64 * 1024,
        };
        let mut writer = RecordingWriter::new(sink, "test", WriterOptions::default()).unwrap();
        let channel = writer
            .channel("/gnss/nmea", crate::schemas::NMEA_SENTENCE)
            .unwrap();
        let mut failed = None;
        for i in 0..200_000u64 {
            let message = NmeaSentence {
                timestamp: Timestamp::from_ns(i),
                sentence: format!(
                    "$GPTXT,{i:016x},{:x}*00",
                    i.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ),
            };
            if let Err(e) = writer.write(channel, i, i, &message) {
                failed = Some(e);
                break;
            }
        }
        let error = match failed {
            Some(e) => e,
            None => writer.finish().unwrap_err(),
        };
        let mut chain = error.to_string();
        let mut source = std::error::Error::source(&error);
        while let Some(s) = source {
            chain += &format!(": {s}");
            source = s.source();
        }
        assert!(chain.contains("disk full"), "{chain}");
    }

    #[test]
    fn counts_and_time_span_follow_what_was_written() {
        let mut writer =
            RecordingWriter::new(Cursor::new(Vec::new()), "test", WriterOptions::default())
                .unwrap();
        let a = writer.channel("/a", crate::schemas::NMEA_SENTENCE).unwrap();
        let b = writer.channel("/b", crate::schemas::NMEA_SENTENCE).unwrap();
        assert_eq!(
            writer.channel("/a", crate::schemas::NMEA_SENTENCE).unwrap(),
            a
        );
        let m = NmeaSentence {
            timestamp: Timestamp::default(),
            sentence: String::new(),
        };
        for t in [30, 10, 20] {
            writer.write(a, t, t, &m).unwrap();
        }
        writer.write(b, 5, 5, &m).unwrap();
        assert_eq!(writer.time_span_ns(), Some((5, 30)));
        let counts = writer.message_counts();
        assert_eq!((counts["/a"], counts["/b"]), (3, 1));
        let bytes = writer.finish().unwrap().into_inner();
        assert!(bytes.starts_with(mcap::MAGIC) && bytes.ends_with(mcap::MAGIC));
    }
}

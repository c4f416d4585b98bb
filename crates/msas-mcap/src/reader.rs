//! Reading MSAS recordings: the summary, the metadata, and a topic's messages in log-time
//! order, loading one chunk at a time so that files larger than memory can be read.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader};
use serde::de::DeserializeOwned;

use crate::array::ArrayConfig;
use crate::error::{Error, Result};
use crate::metadata::{ARRAY_METADATA, ARRAY_METADATA_KEY};
use crate::topics::{parse_sensor_topic, SensorKind};

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages on it.
    pub message_count: u64,
}

/// An MSAS recording opened for reading.
pub struct Recording {
    path: PathBuf,
    file: File,
    summary: mcap::Summary,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

/// One decoded message.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded<T> {
    /// Topic it was read from.
    pub topic: Arc<str>,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Publish time, ns.
    pub publish_time_ns: u64,
    /// The message.
    pub message: T,
}

impl Recording {
    /// Opens a recording and reads its summary section.
    pub fn open(path: &Path) -> Result<Self> {
        if path.is_dir() {
            return Err(Error::NotMsas {
                path: path.to_owned(),
                reason: format!(
                    "is a folder, not a recording (give its files: {}/*.mcap)",
                    path.display()
                ),
            });
        }
        let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
        let mut magic = [0u8; 8];
        let not_mcap = || Error::NotMsas {
            path: path.to_owned(),
            reason: "not an MCAP file (no MCAP magic at the start)".to_owned(),
        };
        match file.read_exact(&mut magic) {
            Ok(()) if magic == mcap::MAGIC => {}
            Ok(()) => return Err(not_mcap()),
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Err(not_mcap()),
            Err(e) => return Err(Error::io(path, e)),
        }
        let summary = read_summary(&mut file).map_err(|e| match e {
            Error::Mcap { source, .. } => Error::Mcap {
                context: format!(
                    "{}: the MCAP summary cannot be read (truncated or unfinished file? msas-record recover rebuilds one)",
                    path.display()
                ),
                source,
            },
            Error::Io { source, .. } => Error::io(path, source),
            other => other,
        })?;
        let Some(summary) = summary else {
            return Err(Error::NotMsas {
                path: path.to_owned(),
                reason: "the MCAP file has no summary section (truncated or unfinished file? msas-record recover rebuilds one)"
                    .to_owned(),
            });
        };
        let file_bytes = file.metadata().map_err(|e| Error::io(path, e))?.len();
        check_indexes(&summary, file_bytes).map_err(|reason| Error::NotMsas {
            path: path.to_owned(),
            reason: format!("{reason} (a damaged file? msas-record recover rebuilds one)"),
        })?;
        Ok(Recording {
            path: path.to_owned(),
            file,
            summary,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every channel with its message count, sorted by topic.
    pub fn topics(&self) -> Vec<TopicInfo> {
        let counts = self
            .summary
            .stats
            .as_ref()
            .map(|s| s.channel_message_counts.clone())
            .unwrap_or_default();
        let mut topics: Vec<TopicInfo> = self
            .summary
            .channels
            .values()
            .map(|c| TopicInfo {
                topic: c.topic.clone(),
                schema: c
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                message_count: counts.get(&c.id).copied().unwrap_or(0),
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        topics
    }

    /// Messages on a topic (0 when the topic is absent).
    pub fn message_count(&self, topic: &str) -> u64 {
        self.topics()
            .into_iter()
            .filter(|t| t.topic == topic)
            .map(|t| t.message_count)
            .sum()
    }

    /// The elements that have at least one message of `kind`, ascending.
    pub fn elements(&self, kind: SensorKind) -> Vec<u8> {
        let mut elements: Vec<u8> = self
            .topics()
            .into_iter()
            .filter(|t| t.message_count > 0)
            .filter_map(|t| parse_sensor_topic(&t.topic))
            .filter(|&(_, k)| k == kind)
            .map(|(e, _)| e)
            .collect();
        elements.sort_unstable();
        elements.dedup();
        elements
    }

    /// Whether any MSAS sensor topic holds messages.
    pub fn has_sensor_data(&self) -> bool {
        SensorKind::ALL
            .into_iter()
            .any(|k| !self.elements(k).is_empty())
    }

    /// First and last log time of the whole file, ns.
    pub fn time_span_ns(&self) -> Option<(u64, u64)> {
        let stats = self.summary.stats.as_ref()?;
        (stats.message_count > 0).then_some((stats.message_start_time, stats.message_end_time))
    }

    /// The names of the metadata records, in file order.
    pub fn metadata_names(&self) -> Vec<String> {
        self.summary
            .metadata_indexes
            .iter()
            .map(|m| m.name.clone())
            .collect()
    }

    /// The last metadata record called `name`, if any.
    pub fn metadata(&mut self, name: &str) -> Result<Option<BTreeMap<String, String>>> {
        let Some(index) = self
            .summary
            .metadata_indexes
            .iter()
            .rev()
            .find(|m| m.name == name)
            .cloned()
        else {
            return Ok(None);
        };
        let path = self.path.clone();
        let length = usize::try_from(index.length).map_err(|_| Error::NotMsas {
            path: path.clone(),
            reason: format!("metadata record {name} is too large"),
        })?;
        let mut record = vec![0u8; length];
        self.file
            .seek(SeekFrom::Start(index.offset))
            .and_then(|_| self.file.read_exact(&mut record))
            .map_err(|e| Error::io(&path, e))?;
        // A record is an opcode, a u64 length and the body.
        let body = record.get(9..).unwrap_or_default();
        match mcap::parse_record(mcap::records::op::METADATA, body) {
            Ok(mcap::records::Record::Metadata(m)) => Ok(Some(m.metadata)),
            Ok(_) => Ok(None),
            Err(e) => Err(Error::mcap(
                format!("{}: metadata record {name}", path.display()),
                e,
            )),
        }
    }

    /// The array configuration the recorder wrote (`msas.array`), if present.
    pub fn array_config(&mut self) -> Result<Option<ArrayConfig>> {
        let Some(entries) = self.metadata(ARRAY_METADATA)? else {
            return Ok(None);
        };
        let Some(json) = entries.get(ARRAY_METADATA_KEY) else {
            return Ok(None);
        };
        Ok(Some(ArrayConfig::from_json(json)?))
    }

    /// Iterates the messages of `topics` in log-time order, decoded as `T`.
    ///
    /// Only the chunks that hold those topics are read, one or a few at a time.
    pub fn messages<T: DeserializeOwned>(&self, topics: &[&str]) -> Result<Messages<T>> {
        self.messages_between(topics, 0, u64::MAX)
    }

    /// Like [`Recording::messages`], only the messages with `start_ns <= log time < end_ns`;
    /// chunks outside that span are not read.
    pub fn messages_between<T: DeserializeOwned>(
        &self,
        topics: &[&str],
        start_ns: u64,
        end_ns: u64,
    ) -> Result<Messages<T>> {
        Ok(Messages {
            path: self.path.clone(),
            raw: self.raw_messages_between(topics, start_ns, end_ns)?,
            done: false,
            _message: PhantomData,
        })
    }

    /// The messages of `topics` in log-time order, undecoded (the JSON bytes), for a reader
    /// that decodes each topic as its own type.
    pub fn raw_messages(&self, topics: &[&str]) -> Result<RawMessages> {
        self.raw_messages_between(topics, 0, u64::MAX)
    }

    /// Like [`Recording::raw_messages`], only the messages with `start_ns <= log time <
    /// end_ns`.
    pub fn raw_messages_between(
        &self,
        topics: &[&str],
        start_ns: u64,
        end_ns: u64,
    ) -> Result<RawMessages> {
        let mut options = IndexedReaderOptions::new()
            .include_topics(topics.iter().map(|t| t.to_string()))
            .with_order(mcap::sans_io::indexed_reader::ReadOrder::LogTime)
            .starting_at(start_ns);
        if end_ns != u64::MAX {
            options = options.ending_before(end_ns);
        }
        let reader = IndexedReader::new_with_options(&self.summary, options)
            .map_err(|e| Error::mcap(format!("{}: cannot index", self.path.display()), e))?;
        let file = self
            .file
            .try_clone()
            .map_err(|e| Error::io(&self.path, e))?;
        // The MCAP reader treats a filter that matches no channel as no filter at all.
        let any_channel = self
            .summary
            .channels
            .values()
            .any(|c| topics.contains(&c.topic.as_str()));
        let topics_by_channel = self
            .summary
            .channels
            .iter()
            .map(|(&id, c)| (id, Arc::<str>::from(c.topic.as_str())))
            .collect();
        let file_bytes = file.metadata().map_err(|e| Error::io(&self.path, e))?.len();
        Ok(RawMessages {
            path: self.path.clone(),
            file,
            reader,
            buffer: Vec::new(),
            file_bytes,
            topics_by_channel,
            done: !any_channel,
            message: Vec::new(),
            header: (0, 0, 0),
        })
    }
}

/// The largest chunk, compressed or not, that a recording may hold: the recorder closes a
/// chunk at about 1 MiB, other writers at a few MiB. Nothing larger is allocated on the word
/// of a file's index.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// Checks the summary's indexes against the file before anything is allocated from them:
/// every chunk and metadata record inside the file, no chunk larger than
/// [`MAX_CHUNK_BYTES`].
fn check_indexes(summary: &mcap::Summary, file_bytes: u64) -> std::result::Result<(), String> {
    let inside = |offset: u64, length: u64| {
        offset
            .checked_add(length)
            .is_some_and(|end| end <= file_bytes)
    };
    for chunk in &summary.chunk_indexes {
        if !inside(chunk.chunk_start_offset, chunk.chunk_length) {
            return Err(format!(
                "its index names a chunk at byte {} of {} bytes, beyond the end of the file",
                chunk.chunk_start_offset, chunk.chunk_length
            ));
        }
        if chunk.chunk_length > MAX_CHUNK_BYTES || chunk.uncompressed_size > MAX_CHUNK_BYTES {
            return Err(format!(
                "its index names a chunk of {} bytes ({} uncompressed), more than the {} MiB a recording's chunk may have",
                chunk.chunk_length,
                chunk.uncompressed_size,
                MAX_CHUNK_BYTES >> 20
            ));
        }
    }
    for m in &summary.metadata_indexes {
        if !inside(m.offset, m.length) {
            return Err(format!(
                "its index names metadata {} at byte {} of {} bytes, beyond the end of the file",
                m.name, m.offset, m.length
            ));
        }
    }
    Ok(())
}

fn read_summary(file: &mut File) -> Result<Option<mcap::Summary>> {
    let mut reader = SummaryReader::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| Error::mcap("summary", e))? {
            SummaryReadEvent::ReadRequest(need) => {
                let read = file
                    .read(reader.insert(need))
                    .map_err(|e| Error::io("", e))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).map_err(|e| Error::io("", e))?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// One message as stored: its topic, times and JSON bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawMessage<'a> {
    /// Topic it was read from.
    pub topic: &'a Arc<str>,
    /// Its channel's id in the file: a cheaper key than the topic for a reader that looks
    /// each message up (ids are the file's own, so not comparable across recordings).
    pub channel_id: u16,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Publish time, ns.
    pub publish_time_ns: u64,
    /// The message's JSON.
    pub data: &'a [u8],
}

/// Undecoded messages in log-time order, see [`Recording::raw_messages`]. Not an
/// [`Iterator`]: each message borrows the chunk it was read from until the next call.
pub struct RawMessages {
    path: PathBuf,
    file: File,
    reader: IndexedReader,
    buffer: Vec<u8>,
    /// The file's size: no chunk read may reach beyond it.
    file_bytes: u64,
    topics_by_channel: BTreeMap<u16, Arc<str>>,
    done: bool,
    /// The last message: its JSON, and channel, log and publish time.
    message: Vec<u8>,
    header: (u16, u64, u64),
}

impl std::fmt::Debug for RawMessages {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawMessages")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

/// The topic of a channel the summary does not name.
static NO_TOPIC: std::sync::LazyLock<Arc<str>> = std::sync::LazyLock::new(|| Arc::from(""));

impl RawMessages {
    /// The recording read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The next message, `None` after the last one. After an error, `None` follows.
    pub fn next_raw(&mut self) -> Result<Option<RawMessage<'_>>> {
        if self.done {
            return Ok(None);
        }
        loop {
            let Some(event) = self.reader.next_event() else {
                self.done = true;
                return Ok(None);
            };
            let event = match event {
                Ok(event) => event,
                Err(e) => {
                    self.done = true;
                    return Err(Error::mcap(self.path.display().to_string(), e));
                }
            };
            match event {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    // The request comes from the file's own index: nothing is allocated
                    // that the file does not hold.
                    let end = offset.checked_add(length as u64);
                    if length as u64 > MAX_CHUNK_BYTES || end.is_none_or(|e| e > self.file_bytes) {
                        self.done = true;
                        return Err(Error::NotMsas {
                            path: self.path.clone(),
                            reason: format!(
                                "its index names a chunk at byte {offset} of {length} bytes, beyond the end of the file or larger than a recording's (a damaged file? msas-record recover rebuilds one)"
                            ),
                        });
                    }
                    self.buffer.resize(length, 0);
                    let read = self
                        .file
                        .seek(SeekFrom::Start(offset))
                        .and_then(|_| self.file.read_exact(&mut self.buffer));
                    if let Err(e) = read {
                        self.done = true;
                        return Err(Error::io(&self.path, e));
                    }
                    if let Err(e) = self.reader.insert_chunk_record_data(offset, &self.buffer) {
                        self.done = true;
                        return Err(Error::mcap(self.path.display().to_string(), e));
                    }
                }
                IndexedReadEvent::Message { header, data } => {
                    // Copied out of the chunk: the borrow checker cannot yet let a loop
                    // return a borrow of the reader it polls (and a message is ~200 bytes).
                    self.message.clear();
                    self.message.extend_from_slice(data);
                    self.header = (header.channel_id, header.log_time, header.publish_time);
                    break;
                }
            }
        }
        let (channel, log_time_ns, publish_time_ns) = self.header;
        Ok(Some(RawMessage {
            topic: self.topics_by_channel.get(&channel).unwrap_or(&NO_TOPIC),
            channel_id: channel,
            log_time_ns,
            publish_time_ns,
            data: &self.message,
        }))
    }
}

/// Iterator over decoded messages, see [`Recording::messages`].
pub struct Messages<T> {
    /// The recording, for error messages (the raw reader is borrowed while one is made).
    path: PathBuf,
    raw: RawMessages,
    done: bool,
    _message: PhantomData<T>,
}

impl<T> std::fmt::Debug for Messages<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Messages")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl<T: DeserializeOwned> Messages<T> {
    fn next_inner(&mut self) -> Result<Option<Decoded<T>>> {
        let path = &self.path;
        let Some(m) = self.raw.next_raw()? else {
            return Ok(None);
        };
        let message = serde_json::from_slice(m.data).map_err(|source| Error::Json {
            context: format!(
                "{}: message on {} at {} ns",
                path.display(),
                m.topic,
                m.log_time_ns
            ),
            source,
        })?;
        Ok(Some(Decoded {
            topic: m.topic.clone(),
            log_time_ns: m.log_time_ns,
            publish_time_ns: m.publish_time_ns,
            message,
        }))
    }
}

impl<T: DeserializeOwned> Iterator for Messages<T> {
    type Item = Result<Decoded<T>>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.next_inner().transpose();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}

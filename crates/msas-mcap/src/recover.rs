//! Rebuilding a valid MCAP file from one that was cut short (the recorder killed, the power
//! lost): every schema, channel, metadata record and message of every complete chunk is
//! copied, in order, into a new file with a summary section; a chunk that is incomplete or
//! whose CRC fails is left out, and so is everything after it. With the recorder closing a
//! chunk every second, that loses at most the last second.
//!
//! Reads the damaged file as a stream (a chunk at a time), so memory does not grow with it.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::error::{Error, Result};
use crate::metadata::{RecordingInfo, TimeBase, RECORDING_METADATA};
use crate::writer::mcap_options;
use crate::WriterOptions;

/// What [`recover`] found and kept.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RecoverReport {
    /// Messages kept, per topic.
    pub topic_counts: BTreeMap<String, u64>,
    /// Bytes of the damaged file read up to the last record kept.
    pub bytes_kept: u64,
    /// Size of the damaged file.
    pub bytes_total: u64,
    /// Why reading stopped before the end, if it did (a cut chunk, a bad CRC).
    pub stopped_by: Option<String>,
    /// Whether the damaged file already had its summary (it was not damaged after all).
    pub was_complete: bool,
    /// First and last log time kept, ns.
    pub time_span_ns: Option<(u64, u64)>,
}

/// Copies everything intact of `input` into a new MCAP file at `output` (written as
/// `output.partial`, renamed when finished). A `msas.recording` record is added when the
/// damaged file lacks one (the recorder writes it last), saying that it was recovered.
pub fn recover(input: &Path, output: &Path, library: &str) -> Result<RecoverReport> {
    let mut file = File::open(input).map_err(|e| Error::io(input, e))?;
    let bytes_total = file.metadata().map_err(|e| Error::io(input, e))?.len();
    let mut magic = [0u8; 8];
    let got = read_full(&mut file, &mut magic).map_err(|e| Error::io(input, e))?;
    if got < mcap::MAGIC.len() || magic[..] != mcap::MAGIC[..] {
        return Err(Error::NotMsas {
            path: input.to_owned(),
            reason: "not an MCAP file (no MCAP magic at the start)".to_owned(),
        });
    }
    let partial = partial_path(output);
    let sink = File::create(&partial).map_err(|e| Error::io(&partial, e))?;
    let result = copy_intact(input, file, sink, library, bytes_total);
    match result {
        Ok((report, sink)) => {
            sink.sync_all().map_err(|e| Error::io(&partial, e))?;
            std::fs::rename(&partial, output).map_err(|e| Error::io(output, e))?;
            Ok(report)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&partial);
            Err(e)
        }
    }
}

/// `OUT.mcap.partial`: the name an MSAS file has until it is finished.
pub fn partial_path(output: &Path) -> PathBuf {
    let mut name = output.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    output.with_file_name(name)
}

fn read_full(file: &mut File, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match file.read(&mut buf[got..])? {
            0 => break,
            n => got += n,
        }
    }
    Ok(got)
}

fn copy_intact(
    input: &Path,
    mut file: File,
    sink: File,
    library: &str,
    bytes_total: u64,
) -> Result<(RecoverReport, File)> {
    let mut writer = mcap_options(library, WriterOptions::default())
        .create(BufWriter::with_capacity(1 << 20, sink))
        .map_err(|e| Error::mcap("cannot start the recovered file", e))?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true),
    );
    let mut report = RecoverReport {
        bytes_total,
        ..RecoverReport::default()
    };
    let mut read_bytes = mcap::MAGIC.len() as u64;
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut schemas_seen = std::collections::BTreeSet::new();
    let mut has_recording_info = false;
    let mut metadata_names = Vec::new();
    loop {
        let event = match reader.next_event() {
            None => break,
            Some(Ok(event)) => event,
            Some(Err(e)) => {
                report.stopped_by = Some(describe_stop(&e));
                break;
            }
        };
        match event {
            LinearReadEvent::ReadRequest(n) => {
                let buf = reader.insert(n);
                let got = file.read(buf).map_err(|e| Error::io(input, e))?;
                reader.notify_read(got);
                read_bytes += got as u64;
            }
            LinearReadEvent::Record { data, opcode } => {
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        report.stopped_by = Some(describe_stop(&e));
                        break;
                    }
                };
                match record {
                    Record::Schema { header, data } if schemas_seen.insert(header.id) => {
                        writer
                            .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                            .map_err(|e| Error::mcap("cannot copy a schema", e))?;
                    }
                    Record::Channel(channel) => {
                        if let std::collections::btree_map::Entry::Vacant(slot) =
                            topics.entry(channel.id)
                        {
                            writer
                                .add_channel_with_id(
                                    channel.id,
                                    channel.schema_id,
                                    &channel.topic,
                                    &channel.message_encoding,
                                    &channel.metadata,
                                )
                                .map_err(|e| Error::mcap("cannot copy a channel", e))?;
                            slot.insert(channel.topic.clone());
                        }
                    }
                    Record::Message { header, data } => {
                        let Some(topic) = topics.get(&header.channel_id) else {
                            continue;
                        };
                        writer
                            .write_to_known_channel(&header, &data)
                            .map_err(|e| Error::mcap("cannot copy a message", e))?;
                        *report.topic_counts.entry(topic.clone()).or_insert(0) += 1;
                        let t = header.log_time;
                        report.time_span_ns = Some(match report.time_span_ns {
                            None => (t, t),
                            Some((a, b)) => (a.min(t), b.max(t)),
                        });
                    }
                    Record::Metadata(metadata) => {
                        has_recording_info |= metadata.name == RECORDING_METADATA;
                        metadata_names.push(metadata.name.clone());
                        writer
                            .write_metadata(&metadata)
                            .map_err(|e| Error::mcap("cannot copy a metadata record", e))?;
                    }
                    Record::DataEnd(_) | Record::Footer(_) => {
                        report.was_complete = true;
                        break;
                    }
                    _ => {}
                }
                report.bytes_kept = read_bytes;
            }
        }
    }
    if report.topic_counts.is_empty() {
        return Err(Error::NotMsas {
            path: input.to_owned(),
            reason: format!(
                "nothing to recover: no complete chunk with a message in its {bytes_total} bytes{}",
                report
                    .stopped_by
                    .as_ref()
                    .map(|why| format!(" ({why})"))
                    .unwrap_or_default()
            ),
        });
    }
    if !has_recording_info {
        let utc = report
            .time_span_ns
            .is_some_and(|(first, _)| first > 946_684_800_000_000_000);
        let mut counts: BTreeMap<String, u64> = report
            .topic_counts
            .iter()
            .map(|(t, n)| (format!("messages{t}"), *n))
            .collect();
        counts.insert("recovered_bytes".to_owned(), report.bytes_kept);
        let info = RecordingInfo {
            source: format!("recovered from {}", input.display()),
            time_base: if utc {
                TimeBase::Utc
            } else {
                TimeBase::Relative
            },
            recorder_version: library.to_owned(),
            counts,
        };
        let mut entries = info.to_entries();
        entries.insert("recovered".to_owned(), "true".to_owned());
        writer
            .write_metadata(&mcap::records::Metadata {
                name: RECORDING_METADATA.to_owned(),
                metadata: entries,
            })
            .map_err(|e| Error::mcap("cannot write the recording record", e))?;
    }
    writer
        .finish()
        .map_err(|e| Error::mcap("cannot finish the recovered file", e))?;
    let sink = writer
        .into_inner()
        .into_inner()
        .map_err(|e| Error::io(PathBuf::from("recovered file"), e.into_error()))?;
    Ok((report, sink))
}

fn describe_stop(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc => {
            "the file ends in the middle of a record".to_owned()
        }
        mcap::McapError::BadChunkCrc { .. } => "a chunk's CRC does not match".to_owned(),
        other => other.to_string(),
    }
}

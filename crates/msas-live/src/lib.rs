//! The live view: messages served over the Foxglove WebSocket protocol while they are
//! written (CONTRACT §9), with Foxglove's own SDK (the `foxglove` crate's server), the same
//! topics and JSON schemas as the file. The recorder serves a recording as it records it,
//! the tracker its estimates as it makes them.
//!
//! The writer never waits for a viewer. [`TeeSink`] writes every message into the file;
//! what a writer shows ahead of the file (the recorder's samples and fixes as they complete,
//! through `MessageSink::view`, the file getting them with `write_unviewed` when the epoch
//! closes) and what it writes both ways is, only when some viewer is subscribed to the
//! topic, serialised again and offered to a bounded queue, dropped (and counted) when it is
//! full. [`LiveView::publish`] does the same for a message that goes to no file. A
//! forwarder thread hands the queue to the SDK, whose per-client queues drop the oldest
//! messages of a client that does not keep up. The file loses nothing either way.
//!
//! ```
//! use msas_live::LiveView;
//! use msas_mcap::messages::{Log, LogLevel};
//! use msas_mcap::{schemas, topics};
//!
//! # fn main() -> Result<(), String> {
//! let view = LiveView::start("example", "127.0.0.1", 0)?; // any free port
//! assert!(view.address().starts_with("127.0.0.1:"));
//! // Advertised on first use; with nobody subscribed, not even serialised.
//! view.publish(topics::LOG, schemas::LOG, 0, &Log::new(0, LogLevel::Info, "hello"));
//! assert_eq!((view.clients(), view.dropped()), (0, 0));
//! # Ok(())
//! # }
//! ```

#![deny(missing_docs)]

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use foxglove::{
    Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use msas_mcap::schemas::{SchemaDef, SCHEMA_ENCODING};
use msas_mcap::{ChannelId, MessageSink};
use serde::Serialize;

/// Messages waiting for the forwarder, at most (about 1 s of the array at full rate).
const QUEUE: usize = 16_384;
/// Messages the SDK keeps per client before it drops that client's oldest.
const CLIENT_BACKLOG: usize = 16_384;

/// What a message on its way to the viewers is.
type Item = (Arc<RawChannel>, u64, Vec<u8>);

/// A running live view.
pub struct LiveView {
    context: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    queue: Option<SyncSender<Item>>,
    forwarder: Option<JoinHandle<()>>,
    dropped: Arc<AtomicU64>,
    channels: Mutex<BTreeMap<String, Arc<RawChannel>>>,
    /// Topics whose channel could not be built, with why (each once).
    failed: Mutex<BTreeMap<String, String>>,
    address: String,
}

impl std::fmt::Debug for LiveView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveView")
            .field("address", &self.address)
            .finish_non_exhaustive()
    }
}

/// Where `--foxglove` without an address serves: the loopback address, Foxglove's port.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";

/// The `--foxglove ADDR:PORT` argument split, or the one-line error the binaries report.
pub fn parse_foxglove_arg(text: &str) -> Result<(String, u16), String> {
    parse_address(text)
        .ok_or_else(|| format!("--foxglove {text:?}: give ADDR:PORT, such as {DEFAULT_ADDRESS}"))
}

/// `HOST:PORT` split, the host without IPv6 brackets.
pub fn parse_address(text: &str) -> Option<(String, u16)> {
    let (host, port) = text.rsplit_once(':')?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return None;
    }
    Some((host.to_owned(), port.parse().ok()?))
}

impl LiveView {
    /// Starts the server `name` (as viewers see it) on `host:port` (port 0: any free port).
    pub fn start(name: &str, host: &str, port: u16) -> Result<Arc<Self>, String> {
        let context = Context::new();
        let server = WebSocketServer::new()
            .name(name)
            .context(&context)
            .bind(host, port)
            .message_backlog_size(CLIENT_BACKLOG)
            .start_blocking()
            .map_err(|e| format!("cannot serve the live view on {host}:{port}: {e}"))?;
        let address = if host.contains(':') {
            format!("[{host}]:{}", server.port())
        } else {
            format!("{host}:{}", server.port())
        };
        let (queue, receiver) = sync_channel::<Item>(QUEUE);
        let forwarder = std::thread::Builder::new()
            .name("live-view".to_owned())
            .spawn(move || {
                for (channel, log_time_ns, bytes) in receiver {
                    channel.log_with_meta(&bytes, PartialMetadata::with_log_time(log_time_ns));
                }
            })
            .map_err(|e| format!("cannot start the live view's thread: {e}"))?;
        Ok(Arc::new(LiveView {
            context,
            server: Some(server),
            queue: Some(queue),
            forwarder: Some(forwarder),
            dropped: Arc::new(AtomicU64::new(0)),
            channels: Mutex::new(BTreeMap::new()),
            failed: Mutex::new(BTreeMap::new()),
            address,
        }))
    }

    /// Where it listens, `HOST:PORT`.
    pub fn address(&self) -> &str {
        &self.address
    }

    /// Messages a viewer did not get because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Viewers connected.
    pub fn clients(&self) -> usize {
        self.server
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// Topics the viewers never got because their channel could not be built, each with why:
    /// the binaries print them as warnings when they finish.
    pub fn failures(&self) -> Vec<String> {
        let failed = self.failed.lock().unwrap_or_else(|e| e.into_inner());
        failed
            .iter()
            .map(|(topic, why)| format!("the live view could not offer {topic}: {why}"))
            .collect()
    }

    /// The channel of `topic`, advertised on first use with the file's schema; a channel that
    /// cannot be built is remembered in [`failures`](Self::failures) and not tried again.
    fn channel(&self, topic: &str, schema: SchemaDef) -> Option<Arc<RawChannel>> {
        let mut channels = self.channels.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(c) = channels.get(topic) {
            return Some(c.clone());
        }
        let mut failed = self.failed.lock().unwrap_or_else(|e| e.into_inner());
        if failed.contains_key(topic) {
            return None;
        }
        let built = self
            .context
            .channel_builder(topic)
            .message_encoding("json")
            .schema(Schema::new(
                schema.name,
                SCHEMA_ENCODING,
                schema.json.as_bytes().to_vec(),
            ))
            .build_raw();
        match built {
            Ok(channel) => {
                channels.insert(topic.to_owned(), channel.clone());
                Some(channel)
            }
            Err(e) => {
                failed.insert(topic.to_owned(), e.to_string());
                None
            }
        }
    }

    /// Offers one message on `topic` (advertised with `schema` on first use) to the viewers
    /// subscribed to it, never waiting: a message that goes to no file, or to one written
    /// elsewhere.
    pub fn publish<T: Serialize>(
        &self,
        topic: &str,
        schema: SchemaDef,
        log_time_ns: u64,
        message: &T,
    ) {
        if let Some(channel) = self.channel(topic, schema) {
            self.offer(&channel, log_time_ns, message);
        }
    }

    /// Offers one message to the viewers subscribed to its channel, never waiting.
    fn offer<T: Serialize>(&self, channel: &Arc<RawChannel>, log_time_ns: u64, message: &T) {
        if !channel.has_sinks() {
            return;
        }
        let Some(queue) = &self.queue else { return };
        let Ok(bytes) = serde_json::to_vec(message) else {
            return;
        };
        match queue.try_send((channel.clone(), log_time_ns, bytes)) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.queue = None;
        if let Some(f) = self.forwarder.take() {
            let _ = f.join();
        }
        if let Some(server) = self.server.take() {
            drop(server.stop());
        }
    }
}

/// A sink that writes into `inner` and offers every message to a live view.
#[derive(Debug)]
pub struct TeeSink<S> {
    inner: S,
    view: Option<Arc<LiveView>>,
    /// Per channel of `inner` (by index): the view's channel.
    live: Vec<Option<Arc<RawChannel>>>,
}

impl<S> TeeSink<S> {
    /// `inner`, and the view when there is one.
    pub fn new(inner: S, view: Option<Arc<LiveView>>) -> Self {
        TeeSink {
            inner,
            view,
            live: Vec::new(),
        }
    }
}

impl<S: MessageSink> MessageSink for TeeSink<S> {
    type Finished = S::Finished;

    fn channel(&mut self, topic: &str, schema: SchemaDef) -> msas_mcap::Result<ChannelId> {
        let id = self.inner.channel(topic, schema)?;
        if let Some(view) = &self.view {
            let index = usize::from(id.index());
            if self.live.len() <= index {
                self.live.resize(index + 1, None);
            }
            if self.live[index].is_none() {
                self.live[index] = view.channel(topic, schema);
            }
        }
        Ok(id)
    }

    fn write<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> msas_mcap::Result<()> {
        self.inner
            .write(channel, log_time_ns, publish_time_ns, message)?;
        if let (Some(view), Some(Some(live))) =
            (&self.view, self.live.get(usize::from(channel.index())))
        {
            view.offer(live, log_time_ns, message);
        }
        Ok(())
    }

    fn write_unviewed<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> msas_mcap::Result<()> {
        self.inner
            .write(channel, log_time_ns, publish_time_ns, message)
    }

    fn view<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        _publish_time_ns: u64,
        message: &T,
    ) {
        if let (Some(view), Some(Some(live))) =
            (&self.view, self.live.get(usize::from(channel.index())))
        {
            view.offer(live, log_time_ns, message);
        }
    }

    fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> msas_mcap::Result<()> {
        self.inner.metadata(name, entries)
    }

    fn flush_chunk(&mut self) -> msas_mcap::Result<()> {
        self.inner.flush_chunk()
    }

    fn size_so_far(&mut self) -> msas_mcap::Result<u64> {
        self.inner.size_so_far()
    }

    fn message_counts(&self) -> BTreeMap<String, u64> {
        self.inner.message_counts()
    }

    fn time_span_ns(&self) -> Option<(u64, u64)> {
        self.inner.time_span_ns()
    }

    fn finish(self) -> msas_mcap::Result<Self::Finished> {
        self.inner.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_split_into_host_and_port() {
        assert_eq!(
            parse_address("127.0.0.1:8765"),
            Some(("127.0.0.1".to_owned(), 8765))
        );
        assert_eq!(parse_address("[::1]:0"), Some(("::1".to_owned(), 0)));
        assert_eq!(parse_address("8765"), None);
        assert_eq!(parse_address(":8765"), None);
        assert_eq!(parse_address("host:port"), None);
    }
}

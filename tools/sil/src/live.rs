//! The live view: the recorder's channels served to the Foxglove app while the flight runs,
//! through the Foxglove SDK's WebSocket server (protocol `foxglove.websocket.v1`).
//!
//! Every channel of the recording ([`crate::recording::channels`]) is advertised with the same
//! topic, schema and encoding as in the file, and every message the recorder writes is sent to
//! the subscribed clients with the same bytes and log time, so the layout that opens a recording
//! (`tools/sil/lander.foxglove-layout.json`) opens the live view too.

use crate::recording::{self as rec, ChannelSpec};
use anyhow::{Context as _, Result, anyhow, bail};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The address `lander sil --live` serves on when none is given.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// Messages queued per client before the oldest are dropped (the SDK's policy for a client that
/// cannot keep up): 65,536, about 13 MB at the recording's mean message size, so that a client
/// on this machine keeps up with an unpaced run; at flight speed the queue stays near empty.
pub const BACKLOG: usize = 1 << 16;
/// How long the server stays up after the last message, with clients connected, so that they
/// receive what is queued for them (the end of the run and its summary).
pub const LINGER: Duration = Duration::from_secs(1);
/// The longest `--live-wait-s`: below the supervisor's start-up timeout, which the wait is part of.
pub const MAX_WAIT_S: f64 = 20.0;

/// Counts subscriptions, so the recorder can hold the flight until a client listens.
#[derive(Debug, Default)]
struct Subscriptions(AtomicUsize);

impl ServerListener for Subscriptions {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        self.0.fetch_add(1, Ordering::SeqCst);
    }
}

/// The running server and its channels.
pub struct Live {
    // Holds the channels' context alive for as long as the server serves them.
    _ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    channels: BTreeMap<&'static str, Arc<RawChannel>>,
    subscriptions: Arc<Subscriptions>,
}

impl std::fmt::Debug for Live {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Live").field("port", &self.port()).field("channels", &self.channels.len()).finish()
    }
}

fn schema_of(c: &ChannelSpec) -> Result<Schema> {
    let (encoding, data) = rec::schema_data(c)?;
    Ok(Schema::new(c.schema, encoding, data))
}

/// `HOST:PORT` split, the port a number (0: any free port).
pub fn parse_addr(addr: &str) -> Result<(String, u16)> {
    let (host, port) = addr.rsplit_once(':').ok_or_else(|| anyhow!("--live {addr:?}: expected HOST:PORT"))?;
    let port = port.parse::<u16>().map_err(|_| anyhow!("--live {addr:?}: the port must be 0 ..= 65535"))?;
    if host.is_empty() {
        bail!("--live {addr:?}: no host (127.0.0.1 serves this machine only, 0.0.0.0 every interface)");
    }
    Ok((host.trim_start_matches('[').trim_end_matches(']').to_owned(), port))
}

impl Live {
    /// Starts the server on `addr` (`HOST:PORT`) with every recording channel advertised.
    pub fn start(addr: &str) -> Result<Live> {
        let (host, port) = parse_addr(addr)?;
        let ctx = Context::new();
        let mut channels = BTreeMap::new();
        for c in rec::channels() {
            let ch = ChannelBuilder::new(c.topic)
                .context(&ctx)
                .message_encoding(c.encoding)
                .schema(schema_of(&c)?)
                .build_raw()
                .map_err(|e| anyhow!("advertising {}: {e}", c.topic))?;
            channels.insert(c.topic, ch);
        }
        let subscriptions = Arc::new(Subscriptions::default());
        let server = WebSocketServer::new()
            .name("lander sil")
            .bind(host, port)
            .context(&ctx)
            .listener(subscriptions.clone())
            .message_backlog_size(BACKLOG)
            .start_blocking()
            .map_err(|e| anyhow!("{e}"))
            .with_context(|| format!("starting the live view's WebSocket server on {addr}"))?;
        Ok(Live { _ctx: ctx, server: Some(server), channels, subscriptions })
    }

    /// The port served on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, WebSocketServerHandle::port)
    }

    /// Waits until a client has subscribed to at least one channel or `timeout` has passed;
    /// whether one did.
    pub fn wait_for_subscriber(&self, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while self.subscriptions.0.load(Ordering::SeqCst) == 0 {
            if t0.elapsed() >= timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        // A client subscribes to its channels one message at a time: give the rest a moment.
        std::thread::sleep(Duration::from_millis(200));
        true
    }

    /// Sends `data` on `topic` to the subscribed clients, stamped `log_time_ns` (ns since 1970).
    pub fn log(&self, topic: &str, data: &[u8], log_time_ns: u64) {
        if let Some(ch) = self.channels.get(topic) {
            ch.log_with_meta(data, PartialMetadata { log_time: Some(log_time_ns) });
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            if s.client_count() > 0 {
                std::thread::sleep(LINGER);
            }
            // Stops accepting, closes the clients' connections; the tasks finish on their own.
            s.stop().detach_all();
        }
    }
}

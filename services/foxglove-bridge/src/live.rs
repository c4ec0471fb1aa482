//! The live view: Foxglove's WebSocket server, fed from a running group's topics through
//! side subscribers (no listener: nothing in the loop waits for it or wakes it), on the same
//! channels as the MCAP export. It drains every topic every [`POLL`], so it may lag the loop
//! by that much; it never delays it. Run it on CPUs the loop does not use.

use crate::FoxgloveError;
use crate::channels::Channels;
use foxglove::{Context, WebSocketServer};
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::fault::Fault;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::Status;
use minslip_messages::terrain_map::TerrainMap;
use minslip_record::WallAnchor;
use minslip_transport::{Subscribe, Transport};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// How often the view drains the group's topics.
pub const POLL: Duration = Duration::from_millis(10);

/// What the server lets outside clients cost it (see [`foxglove::WebSocketServer`]'s
/// `message_backlog_bytes`, `max_connections`, `handshake_timeout`, `idle_timeout`,
/// `allowed_origins`).
#[derive(Debug, Clone, PartialEq)]
pub struct ClientLimits {
    /// Bytes of messages queued per client at most: past it, a slow client loses its oldest
    /// (a map or scene first, being the largest), counted.
    pub budget_bytes: usize,
    /// Connections at once at most (handshakes included); past it, `503` and closed.
    pub max_clients: usize,
    /// Longest handshake.
    pub handshake_timeout: Duration,
    /// Longest silence of a client (it is pinged at a third of this).
    pub idle_timeout: Duration,
    /// Web origins a browser may connect from, besides this machine's.
    pub allowed_origins: Vec<String>,
}

impl Default for ClientLimits {
    /// 8 MB per client (16 terrain maps), 8 clients, 10 s to shake hands, 30 s of silence.
    fn default() -> Self {
        Self {
            budget_bytes: 8 << 20,
            max_clients: 8,
            handshake_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(30),
            allowed_origins: Vec::new(),
        }
    }
}

/// What the view did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LiveStats {
    /// The port it served on.
    pub port: u16,
    /// Most clients connected at once.
    pub clients_max: usize,
    /// Messages logged per channel (a message with no subscribed client costs nothing).
    pub messages: BTreeMap<String, u64>,
    /// What outside clients cost the server: connections refused, failed accepts, timeouts,
    /// messages and bytes dropped for slow clients (each connected one's at the end).
    pub server: foxglove::websocket::ServerStats,
}

/// Serves group `t` (walker `body`) to Foxglove on `host:port` (0: any free port) until `stop`,
/// within `limits`; `on_start` hears the port once the server listens.
pub fn serve<T: Transport>(
    t: &T,
    body: crate::scene::Body,
    host: &str,
    port: u16,
    limits: ClientLimits,
    stop: &AtomicBool,
    on_start: impl FnOnce(u16),
) -> Result<LiveStats, FoxgloveError> {
    let mut raw = t.side_subscriber::<RawFrame>()?;
    let mut sensor = t.side_subscriber::<SensorSample>()?;
    let mut feet = t.side_subscriber::<FootEstimate>()?;
    let mut targets = t.side_subscriber::<LegTargets>()?;
    let mut setpoints = t.side_subscriber::<Setpoints>()?;
    let mut commands = t.side_subscriber::<AttitudeCommand>()?;
    let mut faults = t.side_subscriber::<Fault>()?;
    let mut loops = t.side_subscriber::<LoopStatus>()?;
    let mut status = t.side_subscriber::<Status>()?;
    let mut maps = t.side_subscriber::<TerrainMap>()?;
    let ctx = Context::new();
    let mut ch = Channels::new(&ctx, body);
    let server = WebSocketServer::new()
        .name("minslip")
        .context(&ctx)
        .bind(host, port)
        .message_backlog_bytes(limits.budget_bytes)
        .max_connections(limits.max_clients)
        .handshake_timeout(limits.handshake_timeout)
        .idle_timeout(limits.idle_timeout)
        .allowed_origins(limits.allowed_origins.iter().cloned())
        .start_blocking()?;
    let mut st = LiveStats {
        port: server.port(),
        ..LiveStats::default()
    };
    on_start(st.port);
    let anchor = WallAnchor::now();
    let at = |ns: u64| anchor.unix_of(ns);
    let mut seen_commands = BTreeSet::new();
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(POLL);
        st.clients_max = st.clients_max.max(server.client_count());
        while let Some(f) = raw.try_recv()? {
            ch.raw_frame(&f, at(f.env.stamps.tick_ns), f.env.stamps.tick_ns);
        }
        while let Some(s) = sensor.try_recv()? {
            ch.sensor_sample(&s, at(s.env.stamps.tick_ns));
        }
        while let Some(e) = feet.try_recv()? {
            ch.foot_estimate(&e, at(e.env.stamps.tick_ns));
        }
        while let Some(l) = targets.try_recv()? {
            ch.leg_targets(&l, at(l.env.stamps.tick_ns));
        }
        while let Some(s) = setpoints.try_recv()? {
            ch.setpoints(&s, at(s.env.stamps.tick_ns));
        }
        while let Some(c) = commands.try_recv()? {
            let first = seen_commands.insert(c.command_id);
            ch.attitude_command(&c, at(c.issued_ns), first);
        }
        while let Some(f) = faults.try_recv()? {
            ch.fault(&f, anchor.unix_of(minslip_transport::clock::monotonic_ns()));
        }
        while let Some(l) = loops.try_recv()? {
            ch.loop_status(&l, at(l.now_ns));
        }
        while let Some(s) = status.try_recv()? {
            ch.status(&s, at(s.now_ns));
        }
        // The newest map only, read in place.
        if let Some(m) = maps.take_latest()? {
            ch.terrain_map(&m, at(m.published_ns));
        }
    }
    st.messages = ch.counts();
    st.server = server.stats();
    st.clients_max = st.clients_max.max(st.server.clients_max);
    server.stop().wait_blocking();
    Ok(st)
}

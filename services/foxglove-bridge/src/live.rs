//! The live view: Foxglove's WebSocket server, fed from a running group's topics through
//! side subscribers (no listener: nothing in the loop waits for it or wakes it), on the same
//! channels as the MCAP export. It drains every topic every [`POLL`], so it may lag the loop
//! by that much; it never delays it. Run it on CPUs the loop does not use.
//!
//! With [`ClientLimits::commands`] (`--foxglove-commands`) a client may command an attitude:
//! the server advertises client publishing (JSON), and a message on [`COMMAND_TOPIC`] is a
//! command under the rules a zenoh ground station's are ([`minslip_node::ground`]: exactly
//! `pitch_deg`, `roll_deg`, optionally `request_id`; within +-45 deg; 1 KiB at most; 100 a
//! second), sent to the group as from `foxglove`; every command gets a status message back
//! whose text is the reply (`accepted`, `command_id`, the client's own `request_id`,
//! `refusal`, `reason`). The launcher takes commands only on a loopback address (the view
//! has no TLS), and browsers only from the allowed origins.

use crate::FoxgloveError;
use crate::channels::Channels;
use foxglove::websocket::{
    Capability, Client, ClientChannel, ServerListener, Status as ClientStatus, StatusLevel,
};
use foxglove::{Context, WebSocketServer};
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::attitude_command::source;
use minslip_messages::fault::Fault;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::Status;
use minslip_messages::terrain_map::TerrainMap;
use minslip_node::ground::{
    CommandError, CommandMsg, CommandReply, FOXGLOVE_COMMAND_BASE, MAX_PAYLOAD, RateLimit,
};
use minslip_record::WallAnchor;
use minslip_transport::Publish;
use minslip_transport::{Subscribe, Transport};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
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
    /// Whether clients may command an attitude (on [`COMMAND_TOPIC`]).
    pub commands: bool,
}

/// The topic a Foxglove client publishes attitude commands on (JSON).
pub const COMMAND_TOPIC: &str = "/minslip/command/attitude";

/// Commands waiting for the view's next drain at most; more are refused for the rate.
const COMMAND_QUEUE: usize = 256;

/// Takes the clients' messages off the server's threads to the view's loop (which owns the
/// group's publisher); what can be refused without it is refused here.
struct CommandListener {
    tx: SyncSender<(Client, Vec<u8>)>,
}

/// The reply to a command, as the status message a client gets.
fn send_reply(client: &Client, reply: &CommandReply) {
    let level = if reply.accepted {
        StatusLevel::Info
    } else {
        StatusLevel::Warning
    };
    let text = serde_json::to_string(reply).unwrap_or_else(|e| e.to_string());
    client.send_status(ClientStatus::new(level, text));
}

impl ServerListener for CommandListener {
    fn on_message_data(&self, client: Client, channel: &ClientChannel, payload: &[u8]) {
        let refuse = |e: CommandError| {
            let mut r = CommandReply::refused(&e);
            r.request_id = CommandMsg::request_id_of(payload);
            send_reply(&client, &r);
        };
        if channel.topic != COMMAND_TOPIC {
            return refuse(CommandError::Json(format!(
                "topic {}: minslip takes attitude commands on {COMMAND_TOPIC} only",
                channel.topic
            )));
        }
        if channel.encoding != "json" {
            return refuse(CommandError::Json(format!(
                "encoding {}: commands are JSON",
                channel.encoding
            )));
        }
        if payload.len() > MAX_PAYLOAD {
            return refuse(CommandError::TooLarge(payload.len()));
        }
        // A full queue is more than the rate lets through; a closed one, a view stopping.
        if let Err(TrySendError::Full((c, _))) =
            self.tx.try_send((client.clone(), payload.to_vec()))
        {
            send_reply(&c, &CommandReply::refused(&CommandError::Rate));
        }
    }
}

/// The commands of the view's clients: checked, rate-limited, sent to the group, replied to.
struct Commands<P> {
    rx: Receiver<(Client, Vec<u8>)>,
    publisher: P,
    rate: RateLimit,
}

impl<P: Publish<AttitudeCommand>> Commands<P> {
    /// Takes every command queued since the last call.
    fn drain(&mut self, st: &mut LiveStats) -> Result<(), FoxgloveError> {
        while let Ok((client, payload)) = self.rx.try_recv() {
            let now = minslip_transport::clock::monotonic_ns();
            let parsed = if self.rate.take(now) {
                CommandMsg::parse(&payload)
            } else {
                Err(CommandError::Rate)
            };
            let reply = match parsed {
                Ok(c) => {
                    let command_id = FOXGLOVE_COMMAND_BASE + st.commands_in;
                    self.publisher.publish(&AttitudeCommand {
                        command_id,
                        issued_ns: now,
                        pitch_rad: c.pitch_deg.to_radians(),
                        roll_rad: c.roll_deg.to_radians(),
                        source: source::FOXGLOVE,
                        steps: 0,
                    })?;
                    st.commands_in += 1;
                    CommandReply::accepted(&c, command_id)
                }
                Err(e) => {
                    st.commands_refused += 1;
                    let mut r = CommandReply::refused(&e);
                    r.request_id = CommandMsg::request_id_of(&payload);
                    r
                }
            };
            send_reply(&client, &reply);
        }
        Ok(())
    }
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
            commands: false,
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
    /// Clients' attitude commands sent to the group.
    pub commands_in: u64,
    /// Clients' attitude commands refused (each was replied to with the reason).
    pub commands_refused: u64,
    /// Connections between the view's subscribers and a publisher that could not be made
    /// (`Transport::failed_connections`): what they carried never reached the view.
    pub failed_connections: u64,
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
    let mut issued = t.side_subscriber::<AttitudeCommand>()?;
    let mut faults = t.side_subscriber::<Fault>()?;
    let mut loops = t.side_subscriber::<LoopStatus>()?;
    let mut status = t.side_subscriber::<Status>()?;
    let mut maps = t.side_subscriber::<TerrainMap>()?;
    let ctx = Context::new();
    let mut ch = Channels::new(&ctx, body);
    let mut server = WebSocketServer::new()
        .name("minslip")
        .context(&ctx)
        .bind(host, port)
        .message_backlog_bytes(limits.budget_bytes)
        .max_connections(limits.max_clients)
        .handshake_timeout(limits.handshake_timeout)
        .idle_timeout(limits.idle_timeout)
        .allowed_origins(limits.allowed_origins.iter().cloned());
    let mut commands = None;
    if limits.commands {
        let (tx, rx) = sync_channel(COMMAND_QUEUE);
        server = server
            .capabilities([Capability::ClientPublish])
            .supported_encodings(["json"])
            .listener(Arc::new(CommandListener { tx }));
        commands = Some(Commands {
            rx,
            publisher: t.publisher::<AttitudeCommand>()?,
            rate: RateLimit::default(),
        });
    }
    let server = server.start_blocking()?;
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
        if let Some(c) = &mut commands {
            c.drain(&mut st)?;
        }
        while let Some(c) = issued.try_recv()? {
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
    st.failed_connections = t.failed_connections();
    st.server = server.stats();
    st.clients_max = st.clients_max.max(st.server.clients_max);
    server.stop().wait_blocking();
    Ok(st)
}

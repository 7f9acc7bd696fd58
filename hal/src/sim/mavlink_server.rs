//! The sim's MAVLink endpoint, as ArduPilot SITL's UDP port: it listens on one address and
//! answers whoever sent to it last; HEARTBEAT at 1 Hz and the other streams at their
//! intervals go to that peer. Fault injection (loss, freeze) applies to both directions.

use super::faults::WireFaults;
use super::handlers::{self, Context, HandlerStats};
use super::inbound::{self, Inbound, InboundStats, RateLimitedLog};
use super::telemetry::{self, Streams};
use super::world::World;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, MavHeader, Message};
use std::io;
use std::net::{SocketAddr, UdpSocket};

/// System id of the simulated autopilot.
pub const SIM_SYSTEM_ID: u8 = 1;
/// Component id of the simulated autopilot (MAV_COMP_ID_AUTOPILOT1).
pub const SIM_COMPONENT_ID: u8 = 1;

/// Most datagrams read per [`MavlinkServer::poll`] (one poll per 2.5 ms step).
pub const MAX_DATAGRAMS_PER_POLL: usize = 256;

/// Counters of the outbound side.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OutboundStats {
    /// Datagrams sent.
    pub sent: u64,
    /// Datagrams dropped by fault injection.
    pub dropped_by_faults: u64,
    /// Datagrams the socket refused (peer gone, buffer full).
    pub send_errors: u64,
    /// Telemetry due while nobody had sent to the sim yet.
    pub no_peer: u64,
}

/// The UDP endpoint.
#[derive(Debug)]
pub struct MavlinkServer {
    socket: UdpSocket,
    peer: Option<SocketAddr>,
    sequence: u8,
    streams: Streams,
    inbound: InboundStats,
    handled: HandlerStats,
    outbound: OutboundStats,
    log: RateLimitedLog,
    faults: WireFaults,
    buf: Vec<u8>,
    pending: Vec<Inbound>,
    replies: Vec<MavMessage>,
    due: Vec<u32>,
}

impl MavlinkServer {
    /// Binds `addr` (non-blocking) with the given wire faults.
    pub fn bind(addr: SocketAddr, faults: WireFaults) -> io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_nonblocking(true)?;
        Ok(MavlinkServer {
            socket,
            peer: None,
            sequence: 0,
            streams: Streams::default(),
            inbound: InboundStats::default(),
            handled: HandlerStats::default(),
            outbound: OutboundStats::default(),
            log: RateLimitedLog::new(1.0),
            faults,
            buf: vec![0u8; 65_536],
            pending: Vec::with_capacity(16),
            replies: Vec::with_capacity(8),
            due: Vec::with_capacity(16),
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The peer telemetry goes to (the last sender).
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Wire faults, for run-time injection.
    pub fn faults_mut(&mut self) -> &mut WireFaults {
        &mut self.faults
    }

    /// Wire faults now.
    pub fn faults(&self) -> &WireFaults {
        &self.faults
    }

    /// Inbound counters.
    pub fn inbound_stats(&self) -> &InboundStats {
        &self.inbound
    }

    /// Handler counters.
    pub fn handler_stats(&self) -> &HandlerStats {
        &self.handled
    }

    /// Outbound counters.
    pub fn outbound_stats(&self) -> &OutboundStats {
        &self.outbound
    }

    /// Reads the datagrams waiting (at most [`MAX_DATAGRAMS_PER_POLL`], so a flood cannot
    /// stall the physics) and acts on them.
    pub fn poll(&mut self, world: &mut World) {
        for _ in 0..MAX_DATAGRAMS_PER_POLL {
            let (n, from) = match self.socket.recv_from(&mut self.buf) {
                Ok(x) => x,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                // An ICMP "port unreachable" from an earlier send to a peer that went away.
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::ConnectionRefused | io::ErrorKind::ConnectionReset
                    ) =>
                {
                    continue;
                }
                Err(e) => {
                    tracing::warn!(%e, "UDP receive failed");
                    break;
                }
            };
            if !self.faults.passes(world.time_s) {
                self.inbound.datagrams += 1;
                self.inbound.dropped_by_faults += 1;
                continue;
            }
            self.pending.clear();
            let pending = &mut self.pending;
            inbound::decode_datagram(&self.buf[..n], &mut self.inbound, |m| pending.push(m));
            if self.pending.is_empty() {
                continue;
            }
            if self.peer != Some(from) {
                tracing::info!(%from, "MAVLink peer");
            }
            self.peer = Some(from);
            let pending = std::mem::take(&mut self.pending);
            for m in &pending {
                if let Some(t) = m.message.target_system_id()
                    && t != 0
                    && t != SIM_SYSTEM_ID
                {
                    self.inbound.wrong_target += 1;
                    continue;
                }
                let mut replies = std::mem::take(&mut self.replies);
                replies.clear();
                let mut ctx = Context {
                    world: &mut *world,
                    streams: &mut self.streams,
                    stats: &mut self.handled,
                };
                handlers::handle(&mut ctx, &m.message, &mut |r| replies.push(r));
                for r in &replies {
                    self.send(r, world.time_s);
                }
                self.replies = replies;
            }
            self.pending = pending;
        }
        self.log.maybe_log(world.time_s, &self.inbound);
    }

    /// Sends the telemetry that is due and the autopilot's notices.
    pub fn publish(&mut self, world: &mut World) {
        let now = world.time_s;
        let mut due = std::mem::take(&mut self.due);
        due.clear();
        self.streams.due(now, |id| due.push(id));
        for &id in &due {
            let msg = if id == telemetry::ids::SYS_STATUS {
                Some(telemetry::sys_status(
                    world,
                    self.inbound.errors().min(u64::from(u16::MAX)) as u16,
                ))
            } else {
                telemetry::build(id, world)
            };
            if let Some(m) = msg {
                self.send(&m, now);
            }
        }
        self.due = due;
        if world.autopilot.take_home_changed() {
            // AP_AHRS::set_home: GCS_SEND_MESSAGE(MSG_HOME), GCS_SEND_MESSAGE(MSG_ORIGIN).
            for m in [
                telemetry::home_position(world),
                telemetry::gps_global_origin(world),
            ]
            .into_iter()
            .flatten()
            {
                self.send(&m, now);
            }
        }
        for n in world.autopilot.take_notices() {
            tracing::info!(text = %n.text, "autopilot");
            self.send(&telemetry::status_text(n.severity, &n.text), now);
        }
    }

    /// Sends one message to the peer (subject to wire faults).
    pub fn send(&mut self, msg: &MavMessage, now_s: f64) {
        let Some(peer) = self.peer else {
            self.outbound.no_peer += 1;
            return;
        };
        if !self.faults.passes(now_s) {
            self.outbound.dropped_by_faults += 1;
            return;
        }
        let header = MavHeader {
            system_id: u32::from(SIM_SYSTEM_ID),
            component_id: SIM_COMPONENT_ID,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, msg);
        match self.socket.send_to(raw.raw_bytes(), peer) {
            Ok(_) => self.outbound.sent += 1,
            Err(_) => self.outbound.send_errors += 1,
        }
    }
}

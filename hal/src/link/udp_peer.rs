//! `udpin` with one peer. rust-mavlink's own `udpin` transport takes its reply address
//! from every datagram it reads, before the frame's signature (or anything else) is
//! checked, so any host that can reach the port redirects our setpoints with one byte.
//! This transport reads each datagram itself (`recv_from`), answers only the pinned peer,
//! and ignores (and counts) datagrams from any other address.
//!
//! Who may be the peer ([`UdpPeer`], `--udp-peer`):
//! - `HOST:PORT`: that address only; the pin never moves. The only choice without
//!   signing: UDP source addresses are trivially forged on a shared Wi-Fi, so an unsigned
//!   pin that could move could be taken.
//! - `HOST` (signed links): the first pinning frame from any port of that host.
//! - none (signed links): the first pinning frame from anywhere.
//!
//! A pinning frame comes from the autopilot component (the configured system id,
//! component 1) and carries a valid signature with our key (an unsigned link pins its
//! configured address only). A signed pin **moves to another port of the same host**
//! when the pinned address has been silent for `repin_after` (the link-loss limit): a
//! mavlink-router, MAVProxy or SITL restart, or an autopilot reboot behind a router, sends
//! from a new ephemeral port. It never moves to another host: a signature proves who
//! wrote a frame, not where it came from, and a frame relayed from elsewhere would make
//! the relay a man in the middle. Each move is counted ([`PeerCounters::repins`]), and
//! nothing is sent to the new address until the link has acknowledged the move
//! ([`PeerCounters::repins_acknowledged`]): the link ends the session and forgets the
//! autopilot's state first, since the vehicle at the new address may not be the one it
//! flew.
//!
//! Before the pin nothing is sent (no destination) and only the pinning frame is handed
//! on. The peer lives in one atomic word, so the sending thread reads it without a lock.
//! IPv4 only: the autopilot links we know of (mavlink-router, MAVProxy, ArduPilot's own
//! UDP ports) are IPv4, and one word holds an IPv4 address and port.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::{MessageReadError, MessageWriteError};
use mavlink::{
    MAVLinkMessageRaw, MavConnection, MavHeader, MavlinkReader, MavlinkVersion, Message,
    SigningConfig, SigningData,
};
use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// MAVLink 2 incompatibility flag: the frame is signed.
const IFLAG_SIGNED: u8 = 0x01;
/// The autopilot's component id (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPID: u8 = 1;
/// Frames queued from one datagram (a datagram normally holds one).
const QUEUE: usize = 16;

/// Who may be the `udpin` peer (`--udp-peer`): a host, and optionally its port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UdpPeer {
    /// The autopilot's (or its router's) IPv4 address.
    pub ip: Ipv4Addr,
    /// The port, if fixed; `None` lets the pin move between ports of `ip`.
    pub port: Option<u16>,
}

impl UdpPeer {
    fn allows(&self, from: SocketAddrV4) -> bool {
        *from.ip() == self.ip && self.port.is_none_or(|p| p == from.port())
    }
}

impl std::str::FromStr for UdpPeer {
    type Err = String;

    /// `HOST` or `HOST:PORT`, HOST an IPv4 address.
    fn from_str(s: &str) -> Result<Self, String> {
        if let Ok(a) = s.parse::<SocketAddrV4>() {
            return Ok(UdpPeer {
                ip: *a.ip(),
                port: Some(a.port()),
            });
        }
        s.parse::<Ipv4Addr>()
            .map(|ip| UdpPeer { ip, port: None })
            .map_err(|_| format!("{s:?} is not IPV4 or IPV4:PORT"))
    }
}

impl std::fmt::Display for UdpPeer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.port {
            Some(p) => write!(f, "{}:{p}", self.ip),
            None => write!(f, "{}", self.ip),
        }
    }
}

/// An optional IPv4 address and port in one atomic word: bit 48 set when present, the
/// address in bits 16..48, the port in bits 0..16.
#[derive(Debug, Default)]
struct AtomicPeer(AtomicU64);

impl AtomicPeer {
    const SET: u64 = 1 << 48;

    fn store(&self, a: SocketAddrV4) {
        let word = Self::SET | (u64::from(a.ip().to_bits()) << 16) | u64::from(a.port());
        self.0.store(word, Ordering::Release);
    }

    fn load(&self) -> Option<SocketAddrV4> {
        let w = self.0.load(Ordering::Acquire);
        (w & Self::SET != 0)
            .then(|| SocketAddrV4::new(Ipv4Addr::from_bits((w >> 16) as u32), w as u16))
    }
}

/// Datagrams ignored because of where they came from, shared with the link.
#[derive(Debug, Default)]
pub struct PeerCounters {
    /// Datagrams from an address other than the pinned peer, or, before the pin, with no
    /// frame that may pin it.
    pub foreign_datagrams: AtomicU64,
    /// Times the pin moved to a new address after the pinned one fell silent.
    pub repins: AtomicU64,
    /// The `repins` the link has acted on (session ended, autopilot state forgotten);
    /// nothing is sent while it lags `repins`.
    pub repins_acknowledged: AtomicU64,
    /// Datagrams holding more than [`QUEUE`] frames: the frames past it were dropped.
    pub overfull_datagrams: AtomicU64,
}

struct Rx {
    buf: Box<[u8; 65_536]>,
    queue: std::collections::VecDeque<MAVLinkMessageRaw>,
    /// When a frame last came from the pinned peer.
    heard: Instant,
}

/// A `udpin` connection that talks to one peer only.
pub struct PinnedUdp {
    socket: UdpSocket,
    peer: AtomicPeer,
    /// Who may be the peer; `None`: anyone with a signed pinning frame.
    allowed: Option<UdpPeer>,
    /// Silence of the pinned peer after which another allowed address may pin.
    repin_after: Duration,
    target_system: u8,
    signing: Option<SigningData>,
    signed_pin: bool,
    version: MavlinkVersion,
    any_version: bool,
    sequence: AtomicU8,
    rx: Mutex<Rx>,
    counters: Arc<PeerCounters>,
}

impl PinnedUdp {
    /// Binds `listen` (an IPv4 address); `allowed` with a port pins that peer at once.
    /// `repin_after`: how long the pinned peer must be silent before another allowed
    /// address may take its place (the link-loss limit).
    pub fn bind(
        listen: &str,
        allowed: Option<UdpPeer>,
        repin_after: Duration,
        target_system: u8,
        counters: Arc<PeerCounters>,
    ) -> io::Result<PinnedUdp> {
        let socket = UdpSocket::bind(listen)?;
        if !socket.local_addr()?.is_ipv4() {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "udpin listens on an IPv4 address only",
            ));
        }
        let peer = AtomicPeer::default();
        if let Some(UdpPeer { ip, port: Some(p) }) = allowed {
            peer.store(SocketAddrV4::new(ip, p));
        }
        Ok(PinnedUdp {
            socket,
            peer,
            allowed,
            repin_after,
            target_system,
            signing: None,
            signed_pin: false,
            version: MavlinkVersion::V2,
            any_version: true,
            sequence: AtomicU8::new(0),
            rx: Mutex::new(Rx {
                buf: Box::new([0; 65_536]),
                queue: std::collections::VecDeque::with_capacity(QUEUE),
                heard: Instant::now(),
            }),
            counters,
        })
    }

    /// The pinned peer, if any.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer.load().map(SocketAddr::V4)
    }

    /// Whether a pinning frame from `from` may take the pin now: `from` is allowed, and
    /// nothing is pinned yet, or the pinned peer on the same host has been silent for
    /// `repin_after` (never when the configured peer names its port; never another host).
    fn may_pin(&self, from: SocketAddrV4, pinned: Option<SocketAddrV4>, heard: Instant) -> bool {
        if self.allowed.is_some_and(|a| !a.allows(from)) {
            return false;
        }
        match pinned {
            None => true,
            Some(p) => p != from && p.ip() == from.ip() && heard.elapsed() >= self.repin_after,
        }
    }

    /// Whether the link has acted on every move of the pin (sending waits until then).
    fn moves_acknowledged(&self) -> bool {
        self.counters.repins.load(Ordering::Acquire)
            == self.counters.repins_acknowledged.load(Ordering::Acquire)
    }

    /// Whether `raw` may pin the peer: a frame from the autopilot component signed with
    /// our key (the reader verified the signature of every signed frame it returned). An
    /// unsigned link is pinned by its configured address alone.
    fn pins(&self, raw: &MAVLinkMessageRaw) -> bool {
        self.signed_pin
            && raw.system_id() == u32::from(self.target_system)
            && raw.component_id() == AUTOPILOT_COMPID
            && matches!(raw, MAVLinkMessageRaw::V2(m) if m.incompatibility_flags() & IFLAG_SIGNED != 0)
    }

    fn read_datagram(&self, rx: &mut Rx) -> Result<(), MessageReadError> {
        let (n, from) = self.socket.recv_from(&mut rx.buf[..])?;
        let SocketAddr::V4(from) = from else {
            self.counters
                .foreign_datagrams
                .fetch_add(1, Ordering::Relaxed);
            return Ok(());
        };
        let pinned = self.peer.load();
        let from_peer = pinned == Some(from);
        if !from_peer && !self.may_pin(from, pinned, rx.heard) {
            self.counters
                .foreign_datagrams
                .fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        let mut reader = MavlinkReader::new(&rx.buf[..n]);
        let mut accepted = from_peer;
        let mut errors = None;
        // Each read consumes at least one byte (a frame, or a byte of garbage skipped),
        // so at most n + 1 reads per datagram. The queue is empty when a datagram is
        // read; frames past QUEUE are dropped and the datagram counted.
        for _ in 0..=n {
            let r = if self.any_version {
                reader.read_any_raw_message_signed::<MavMessage>(self.signing.as_ref())
            } else {
                reader.read_raw_message_signed::<MavMessage>(self.version, self.signing.as_ref())
            };
            if r.is_ok() && rx.queue.len() >= QUEUE {
                self.counters
                    .overfull_datagrams
                    .fetch_add(1, Ordering::Relaxed);
                break;
            }
            match r {
                Ok(raw) => {
                    if !accepted && self.pins(&raw) {
                        // A move is counted before the new peer is stored: a sender that
                        // sees the new peer (Acquire) then sees the move unacknowledged
                        // and sends nothing until the link has forgotten the old one.
                        if pinned.is_some() {
                            self.counters.repins.fetch_add(1, Ordering::Release);
                        }
                        self.peer.store(from);
                        accepted = true;
                        match pinned {
                            None => tracing::info!(peer = %from, "udpin: autopilot peer pinned"),
                            Some(old) => {
                                tracing::warn!(
                                    peer = %from,
                                    old = %old,
                                    silent_s = rx.heard.elapsed().as_secs_f64(),
                                    "udpin: the pinned peer fell silent; autopilot peer moved"
                                );
                            }
                        }
                    }
                    if accepted {
                        rx.heard = Instant::now();
                        rx.queue.push_back(raw);
                    }
                }
                Err(MessageReadError::Io(_)) => break,
                Err(e) => errors = Some(e),
            }
        }
        if !accepted {
            self.counters
                .foreign_datagrams
                .fetch_add(1, Ordering::Relaxed);
        }
        match errors {
            Some(e) if rx.queue.is_empty() => Err(e),
            _ => Ok(()),
        }
    }

    fn next_raw(&self, block: bool) -> Result<MAVLinkMessageRaw, MessageReadError> {
        let mut rx = self
            .rx
            .lock()
            .map_err(|_| io::Error::other("udpin receive state poisoned"))?;
        loop {
            if let Some(raw) = rx.queue.pop_front() {
                return Ok(raw);
            }
            if !block {
                self.socket.set_nonblocking(true)?;
                let r = self.read_datagram(&mut rx);
                self.socket.set_nonblocking(false)?;
                r?;
                return rx
                    .queue
                    .pop_front()
                    .ok_or_else(|| io::Error::from(io::ErrorKind::WouldBlock).into());
            }
            self.read_datagram(&mut rx)?;
        }
    }

    fn decode(raw: &MAVLinkMessageRaw) -> Result<(MavHeader, MavMessage), MessageReadError> {
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        let msg = MavMessage::parse(raw.version(), raw.message_id(), raw.payload())?;
        Ok((header, msg))
    }
}

impl MavConnection<MavMessage> for PinnedUdp {
    fn recv(&self) -> Result<(MavHeader, MavMessage), MessageReadError> {
        Self::decode(&self.next_raw(true)?)
    }

    fn recv_raw(&self) -> Result<MAVLinkMessageRaw, MessageReadError> {
        self.next_raw(true)
    }

    fn try_recv(&self) -> Result<(MavHeader, MavMessage), MessageReadError> {
        Self::decode(&self.next_raw(false)?)
    }

    fn send(&self, header: &MavHeader, data: &MavMessage) -> Result<usize, MessageWriteError> {
        let Some(peer) = self.peer.load() else {
            return Ok(0); // nobody to talk to yet, as rust-mavlink's udpin
        };
        if !self.moves_acknowledged() {
            return Ok(0); // the link has not yet forgotten the previous peer
        }
        let header = MavHeader {
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
            ..*header
        };
        let mut frame = [0u8; 300];
        let mut w: &mut [u8] = &mut frame;
        let n = mavlink::write_versioned_msg_signed(
            &mut w,
            self.version,
            header,
            data,
            self.signing.as_ref(),
        )?;
        Ok(self.socket.send_to(&frame[..n], peer)?)
    }

    fn send_raw(&self, data: &MAVLinkMessageRaw) -> Result<usize, MessageWriteError> {
        let Some(peer) = self.peer.load() else {
            return Ok(0);
        };
        if !self.moves_acknowledged() {
            return Ok(0);
        }
        let bytes = match data {
            MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
            MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
        };
        Ok(self.socket.send_to(bytes, peer)?)
    }

    fn set_protocol_version(&mut self, version: MavlinkVersion) {
        self.version = version;
    }

    fn protocol_version(&self) -> MavlinkVersion {
        self.version
    }

    fn set_allow_recv_any_version(&mut self, allow: bool) {
        self.any_version = allow;
    }

    fn allow_recv_any_version(&self) -> bool {
        self.any_version
    }

    fn setup_signing(&mut self, signing_data: Option<SigningConfig>) {
        self.signed_pin = signing_data.is_some();
        self.signing = signing_data.map(SigningData::from_config);
    }
}

//! `udpin` with one peer. rust-mavlink's own `udpin` transport takes its reply address
//! from every datagram it reads, before the frame's signature (or anything else) is
//! checked, so any host that can reach the port redirects our setpoints with one byte.
//! This transport reads each datagram itself (`recv_from`), keeps the source address only
//! once the peer is pinned, and ignores (and counts) datagrams from any other address.
//!
//! The peer is pinned by, in order of preference:
//! 1. a configured address (`LinkConfig::udp_peer`, `--udp-peer`): nothing else is read;
//! 2. with signing, the first frame from the autopilot component (the configured system
//!    id, component 1) that carries a valid signature with our key;
//! 3. without signing, the first HEARTBEAT from the autopilot component (weaker: anyone
//!    on the network who speaks first wins; configure the address or sign).
//!
//! Before the pin nothing is sent (no destination) and only the pinning frame is handed
//! on. The pin is never moved: an autopilot that changes address (a new DHCP lease)
//! needs a restart of the link, which is what a configured address would need anyway.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::{MessageReadError, MessageWriteError};
use mavlink::{
    MAVLinkMessageRaw, MavConnection, MavHeader, MavlinkReader, MavlinkVersion, Message,
    SigningConfig, SigningData,
};
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// MAVLink 2 incompatibility flag: the frame is signed.
const IFLAG_SIGNED: u8 = 0x01;
/// HEARTBEAT's message id.
const HEARTBEAT_ID: u32 = 0;
/// The autopilot's component id (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPID: u8 = 1;
/// Frames queued from one datagram (a datagram normally holds one).
const QUEUE: usize = 16;

/// Datagrams ignored because of where they came from, shared with the link.
#[derive(Debug, Default)]
pub struct PeerCounters {
    /// Datagrams from an address other than the pinned peer, or, before the pin, with no
    /// frame that may pin it.
    pub foreign_datagrams: AtomicU64,
}

struct Rx {
    buf: Box<[u8; 65_536]>,
    queue: std::collections::VecDeque<MAVLinkMessageRaw>,
}

/// A `udpin` connection that talks to one peer only.
pub struct PinnedUdp {
    socket: UdpSocket,
    peer: OnceLock<SocketAddr>,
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
    /// Binds `listen`; `peer` pins the peer at once.
    pub fn bind(
        listen: &str,
        peer: Option<SocketAddr>,
        target_system: u8,
        counters: Arc<PeerCounters>,
    ) -> io::Result<PinnedUdp> {
        let socket = UdpSocket::bind(listen)?;
        let pinned = OnceLock::new();
        if let Some(p) = peer {
            let _ = pinned.set(p);
        }
        Ok(PinnedUdp {
            socket,
            peer: pinned,
            target_system,
            signing: None,
            signed_pin: false,
            version: MavlinkVersion::V2,
            any_version: true,
            sequence: AtomicU8::new(0),
            rx: Mutex::new(Rx {
                buf: Box::new([0; 65_536]),
                queue: std::collections::VecDeque::with_capacity(QUEUE),
            }),
            counters,
        })
    }

    /// The pinned peer, if any.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer.get().copied()
    }

    /// Whether `raw` may pin the peer.
    fn pins(&self, raw: &MAVLinkMessageRaw) -> bool {
        if raw.system_id() != u32::from(self.target_system)
            || raw.component_id() != AUTOPILOT_COMPID
        {
            return false;
        }
        if self.signed_pin {
            // The reader verified the signature of every signed frame it returned.
            matches!(raw, MAVLinkMessageRaw::V2(m) if m.incompatibility_flags() & IFLAG_SIGNED != 0)
        } else {
            raw.message_id() == HEARTBEAT_ID
        }
    }

    fn read_datagram(&self, rx: &mut Rx) -> Result<(), MessageReadError> {
        let (n, from) = self.socket.recv_from(&mut rx.buf[..])?;
        let pinned = self.peer.get().copied();
        if pinned.is_some_and(|p| p != from) {
            self.counters
                .foreign_datagrams
                .fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        let mut reader = MavlinkReader::new(&rx.buf[..n]);
        let mut pinned_now = pinned.is_some();
        let mut errors = None;
        // Each read consumes at least one byte (a frame, or a byte of garbage skipped),
        // so at most n + 1 reads per datagram.
        for _ in 0..=n {
            if rx.queue.len() >= QUEUE {
                break;
            }
            let r = if self.any_version {
                reader.read_any_raw_message_signed::<MavMessage>(self.signing.as_ref())
            } else {
                reader.read_raw_message_signed::<MavMessage>(self.version, self.signing.as_ref())
            };
            match r {
                Ok(raw) => {
                    if !pinned_now && self.pins(&raw) {
                        let _ = self.peer.set(from);
                        pinned_now = true;
                        tracing::info!(peer = %from, "udpin: autopilot peer pinned");
                    }
                    if pinned_now {
                        rx.queue.push_back(raw);
                    }
                }
                Err(MessageReadError::Io(_)) => break,
                Err(e) => errors = Some(e),
            }
        }
        if !pinned_now {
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
        let Some(peer) = self.peer.get() else {
            return Ok(0); // nobody to talk to yet, as rust-mavlink's udpin
        };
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
        let Some(peer) = self.peer.get() else {
            return Ok(0);
        };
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

//! Connection strings as the ecosystem writes them → a rust-mavlink connection (MAVLink 2,
//! ardupilotmega dialect), with MAVLink 2 signing when a key is configured.
//!
//! | string | meaning |
//! | --- | --- |
//! | `serial:/dev/ttyAMA0:921600` | serial device and baud rate |
//! | `udpin:0.0.0.0:14550` | listen on UDP; answer one pinned peer ([`crate::link::udp_peer`]) |
//! | `udpout:127.0.0.1:14555` | send to a UDP address |
//! | `tcpout:host:5760` | connect to a TCP server |
//! | `tcpin:0.0.0.0:5760` | accept one TCP client |

use crate::link::udp_peer::{PeerCounters, PinnedUdp, UdpPeer};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavConnection, MavlinkVersion, SigningConfig};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

/// A blocking MAVLink connection shared by the receive thread and the sender.
pub type SharedConnection = dyn MavConnection<MavMessage> + Send + Sync;

/// Why a connection could not be opened or configured.
#[derive(Debug, thiserror::Error)]
pub enum ConnectionError {
    /// The string is not one of the documented forms.
    #[error(
        "connection string {given:?} is not serial:DEVICE:BAUD, udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT or tcpout:HOST:PORT"
    )]
    Syntax {
        /// What was given.
        given: String,
    },
    /// Opening failed (device missing, port in use, host unreachable …).
    #[error("cannot open {address}: {source} (check the device or address; the link retries)")]
    Open {
        /// The connection string.
        address: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// An unsigned `udpin` without a fixed peer address: whoever speaks first as the
    /// autopilot, or forges its address, would receive the setpoints.
    #[error(
        "{address} is unsigned: give --udp-peer HOST:PORT (the autopilot's fixed address) or a --signing-key"
    )]
    UnsignedUdpIn {
        /// The connection string.
        address: String,
    },
    /// The signing key file cannot be read.
    #[error("cannot read signing key {path}: {source}")]
    KeyFile {
        /// The key file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The signing key is not 64 hex digits.
    #[error("signing key {path} must hold exactly 64 hex digits (32 bytes), {detail}")]
    KeyFormat {
        /// The key file.
        path: String,
        /// What is wrong.
        detail: String,
    },
}

/// The transport a connection string names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// Serial device and baud rate.
    Serial {
        /// Device path.
        device: String,
        /// Baud rate, bit/s.
        baud: u32,
    },
    /// Listen on UDP at `HOST:PORT`.
    UdpIn(String),
    /// Send to UDP `HOST:PORT`.
    UdpOut(String),
    /// Accept one TCP client at `HOST:PORT`.
    TcpIn(String),
    /// Connect to TCP `HOST:PORT`.
    TcpOut(String),
}

fn host_port(rest: &str) -> Option<String> {
    let (host, port) = rest.rsplit_once(':')?;
    if host.is_empty() || port.parse::<u16>().is_err() {
        return None;
    }
    Some(rest.to_string())
}

impl Endpoint {
    /// Parses a connection string.
    pub fn parse(s: &str) -> Result<Self, ConnectionError> {
        let err = || ConnectionError::Syntax {
            given: s.to_string(),
        };
        let (scheme, rest) = s.split_once(':').ok_or_else(err)?;
        Ok(match scheme {
            "serial" => {
                let (device, baud) = rest.rsplit_once(':').ok_or_else(err)?;
                let baud: u32 = baud.parse().map_err(|_| err())?;
                if device.is_empty() || baud == 0 {
                    return Err(err());
                }
                Endpoint::Serial {
                    device: device.to_string(),
                    baud,
                }
            }
            "udpin" => Endpoint::UdpIn(host_port(rest).ok_or_else(err)?),
            "udpout" => Endpoint::UdpOut(host_port(rest).ok_or_else(err)?),
            "tcpin" => Endpoint::TcpIn(host_port(rest).ok_or_else(err)?),
            "tcpout" => Endpoint::TcpOut(host_port(rest).ok_or_else(err)?),
            _ => return Err(err()),
        })
    }

    /// The connection string again (rust-mavlink's syntax is the same).
    pub fn address(&self) -> String {
        match self {
            Endpoint::Serial { device, baud } => format!("serial:{device}:{baud}"),
            Endpoint::UdpIn(a) => format!("udpin:{a}"),
            Endpoint::UdpOut(a) => format!("udpout:{a}"),
            Endpoint::TcpIn(a) => format!("tcpin:{a}"),
            Endpoint::TcpOut(a) => format!("tcpout:{a}"),
        }
    }

    /// Whether the transport can vanish and needs re-opening (serial, TCP).
    pub fn reopens(&self) -> bool {
        matches!(
            self,
            Endpoint::Serial { .. } | Endpoint::TcpOut(_) | Endpoint::TcpIn(_)
        )
    }
}

/// A MAVLink 2 signing key (32 bytes).
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey(pub [u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(<secret>)")
    }
}

impl SigningKey {
    /// Parses 64 hex digits (surrounding whitespace ignored). `path` names the source in
    /// errors.
    pub fn from_hex(text: &str, path: &str) -> Result<Self, ConnectionError> {
        let hex = text.trim();
        let bad = |detail: String| ConnectionError::KeyFormat {
            path: path.to_string(),
            detail,
        };
        if hex.len() != 64 {
            return Err(bad(format!("found {} characters", hex.len())));
        }
        let mut key = [0u8; 32];
        for (i, b) in key.iter_mut().enumerate() {
            *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16)
                .map_err(|_| bad(format!("characters {}..{} are not hex", 2 * i, 2 * i + 2)))?;
        }
        Ok(SigningKey(key))
    }

    /// Reads a key file of 64 hex digits.
    pub fn load(path: &Path) -> Result<Self, ConnectionError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConnectionError::KeyFile {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_hex(&text, &path.display().to_string())
    }
}

/// Signing settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Signing {
    /// The shared secret.
    pub key: SigningKey,
    /// MAVLink 2 signing link id of this link. Default 0.
    pub link_id: u8,
    /// Accept unsigned inbound frames too (migration only; default false).
    pub accept_unsigned: bool,
}

/// How long one TCP send may block the link's main loop before it fails (counted as a TX
/// error, which the safety state machine answers). rust-mavlink's own TCP transport sets
/// no write timeout: a peer that stops reading (a wedged router, a dead Wi-Fi bridge whose
/// connection has not timed out) would block the loop in `send` for good once the socket
/// buffer is full. A partly written frame is resynchronised by the receiver's parser.
pub const TCP_WRITE_TIMEOUT: Duration = Duration::from_millis(5);

/// A TCP stream as rust-mavlink's connection, with the link's timeouts: reads time out
/// after 100 ms as rust-mavlink's own `tcpout` does, writes after [`TCP_WRITE_TIMEOUT`];
/// Nagle off (one frame, one segment).
fn tcp(stream: TcpStream) -> std::io::Result<mavlink::Connection<MavMessage>> {
    use mavlink::Connectable;
    stream.set_read_timeout(Some(Duration::from_millis(100)))?;
    stream.set_write_timeout(Some(TCP_WRITE_TIMEOUT))?;
    stream.set_nodelay(true)?;
    mavlink::TcpConfig::from_stream(stream)?.connect::<MavMessage>()
}

/// Who a `udpin` connection talks to (see [`crate::link::udp_peer`]).
#[derive(Debug, Clone, Default)]
pub struct UdpInPeer {
    /// Who may be the peer: a host and port (the only choice without signing), a host, or
    /// `None` (signed links only): the first address with a frame signed with our key.
    pub peer: Option<UdpPeer>,
    /// Silence of the pinned peer after which another allowed address may take its place
    /// (the link-loss limit). Unused when `peer` names a port.
    pub repin_after: Duration,
    /// The autopilot's system id.
    pub target_system: u8,
    /// Datagrams ignored for their source.
    pub counters: Arc<PeerCounters>,
}

/// Opens a MAVLink 2 connection to `endpoint`, signing outgoing frames and checking
/// inbound signatures when `signing` is set. A `udpin` endpoint talks only to the peer
/// `udp` pins.
pub fn open(
    endpoint: &Endpoint,
    signing: Option<&Signing>,
    udp: &UdpInPeer,
) -> Result<Box<SharedConnection>, ConnectionError> {
    let address = endpoint.address();
    let open_err = |source| ConnectionError::Open {
        address: address.clone(),
        source,
    };
    let mut conn: Box<SharedConnection> = match endpoint {
        Endpoint::UdpIn(_) if signing.is_none() && udp.peer.is_none_or(|p| p.port.is_none()) => {
            return Err(ConnectionError::UnsignedUdpIn { address });
        }
        Endpoint::UdpIn(listen) => Box::new(
            PinnedUdp::bind(
                listen,
                udp.peer,
                udp.repin_after,
                udp.target_system,
                udp.counters.clone(),
            )
            .map_err(open_err)?,
        ),
        Endpoint::TcpOut(a) => {
            let stream = TcpStream::connect(a).map_err(open_err)?;
            Box::new(tcp(stream).map_err(open_err)?)
        }
        Endpoint::TcpIn(a) => {
            let listener = TcpListener::bind(a).map_err(open_err)?;
            let (stream, from) = listener.accept().map_err(open_err)?;
            tracing::info!(peer = %from, "tcpin: autopilot connected");
            Box::new(tcp(stream).map_err(open_err)?)
        }
        _ => Box::new(mavlink::connect::<MavMessage>(&address).map_err(open_err)?),
    };
    conn.set_protocol_version(MavlinkVersion::V2);
    // Accept MAVLink 1 frames from old radios, reply in MAVLink 2.
    conn.set_allow_recv_any_version(true);
    if let Some(s) = signing {
        conn.setup_signing(Some(SigningConfig::new(
            s.key.0,
            s.link_id,
            true,
            s.accept_unsigned,
        )));
    }
    Ok(conn)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ecosystem_strings_parse() {
        assert_eq!(
            Endpoint::parse("serial:/dev/ttyAMA0:921600").unwrap(),
            Endpoint::Serial {
                device: "/dev/ttyAMA0".into(),
                baud: 921_600
            }
        );
        assert_eq!(
            Endpoint::parse("udpin:0.0.0.0:14550").unwrap(),
            Endpoint::UdpIn("0.0.0.0:14550".into())
        );
        assert_eq!(
            Endpoint::parse("udpout:127.0.0.1:14555").unwrap(),
            Endpoint::UdpOut("127.0.0.1:14555".into())
        );
        assert_eq!(
            Endpoint::parse("tcpout:host:5760").unwrap(),
            Endpoint::TcpOut("host:5760".into())
        );
        for s in [
            "serial:/dev/ttyAMA0:921600",
            "udpin:0.0.0.0:14550",
            "tcpout:host:5760",
        ] {
            assert_eq!(Endpoint::parse(s).unwrap().address(), s);
        }
    }

    #[test]
    fn bad_strings_are_named() {
        for s in [
            "",
            "udp:1.2.3.4:5",
            "udpin:1.2.3.4",
            "udpin::5",
            "udpout:h:99999",
            "serial:/dev/x",
            "serial:/dev/x:fast",
        ] {
            let e = Endpoint::parse(s).unwrap_err();
            assert!(e.to_string().contains(&format!("{s:?}")), "{e}");
        }
    }

    #[test]
    fn keys_are_64_hex_digits() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF\n";
        let k = SigningKey::from_hex(hex, "k").unwrap();
        assert_eq!(k.0[1], 0x11);
        assert_eq!(k.0[31], 0xff);
        assert!(
            SigningKey::from_hex("abcd", "k")
                .unwrap_err()
                .to_string()
                .contains("4 characters")
        );
        let bad = format!("zz{}", &hex[2..64]);
        assert!(
            SigningKey::from_hex(&bad, "k")
                .unwrap_err()
                .to_string()
                .contains("not hex")
        );
        assert_eq!(format!("{k:?}"), "SigningKey(<secret>)");
    }

    #[test]
    fn a_tcp_peer_that_stops_reading_makes_sends_fail_instead_of_blocking() {
        use mavlink::dialects::ardupilotmega::HEARTBEAT_DATA;
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let address = listener.local_addr().unwrap();
        // The peer accepts and then never reads.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let (s, _) = listener.accept().unwrap();
            let _ = rx.recv(); // hold the stream open until the test ends
            drop(s);
        });
        let conn = open(
            &Endpoint::TcpOut(address.to_string()),
            None,
            &UdpInPeer::default(),
        )
        .unwrap();
        // The sender on its own thread: it reports the first failed send. Without a write
        // timeout a send blocks once both socket buffers are full, and nothing is reported.
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let header = mavlink::MavHeader::default();
            let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
            for n in 0..10_000_000u64 {
                if let Err(e) = conn.send(&header, &hb) {
                    let _ = done_tx.send(Some((n, e.to_string())));
                    return;
                }
            }
            let _ = done_tx.send(None);
        });
        // A generous deadline: filling the buffers takes well under a second here.
        let r = done_rx.recv_timeout(Duration::from_secs(60));
        let _ = tx.send(());
        match r {
            Ok(Some((n, e))) => assert!(n > 0, "the first send failed: {e}"),
            Ok(None) => panic!("10 M sends to a peer that never reads all succeeded"),
            Err(_) => panic!("a send blocked for 60 s: no write timeout"),
        }
    }

    #[test]
    fn opening_a_missing_serial_device_is_an_error_not_a_panic() {
        let e = open(
            &Endpoint::parse("serial:/dev/does-not-exist-flightd:57600").unwrap(),
            None,
            &UdpInPeer::default(),
        );
        assert!(matches!(e, Err(ConnectionError::Open { .. })));
    }
}

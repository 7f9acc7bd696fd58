//! Who a `udpin` link talks to (issue #11 item 9). rust-mavlink's own `udpin` answers the
//! source of the last datagram it read, before checking anything in it: one datagram from
//! any host that reaches the port would redirect every setpoint. The link pins its peer
//! (a configured address, the only choice without signing; or the first frame signed with
//! our key, from the configured host if one is given) and ignores, and counts, datagrams
//! from anywhere else. A signed pin moves to a new port of the same host once the pinned
//! one has been silent for the link-loss limit (an autopilot or router restarted on a new
//! source port), and the link then starts over with a new autopilot.
//!
//! The real loop ([`LinkLoop::step`]) runs on the test thread against a fake ArduCopter
//! (`support::fake_copter`, a UDP socket on its own thread that sends first, as an autopilot configured to send to
//! the companion does: ArduPilot's `udpclient` / mavlink-router endpoint) hovering in
//! GUIDED; an attacker on another port sends frames to the link throughout. Waits poll
//! with a generous deadline; nothing is judged by wall-clock speed.

mod support;

use hal::link::connection::{Endpoint, Signing, SigningKey};
use hal::link::udp_peer::UdpPeer;
use hal::link::{LinkConfig, LinkLoop, now_s};
use hal::msg::{CommandKind, LinkCommand, SafetyState, Setpoint, VehicleStateMsg};
use mavlink::{SigningConfig, SigningData};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};
use support::daemon_ports::DaemonPorts;
use support::fake_copter::{FakeCopter, FakeCopterConfig, HOME, frame, guided_heartbeat};

const KEY: [u8; 32] = [9; 32];
const DEADLINE: Duration = Duration::from_secs(30);

/// How the link learns its peer in one case.
#[derive(Clone, Copy, PartialEq)]
enum Pin {
    /// `--udp-peer 127.0.0.1:PORT`, unsigned; the attacker speaks first.
    Configured,
    /// Signed, no `--udp-peer`: the first frame signed with our key.
    FirstSigned,
    /// Signed, `--udp-peer 127.0.0.1`: the first signed frame from that host.
    SignedHost,
}

/// The link's configuration for `pin`, listening on `link_addr`; `ap_addr` is the
/// autopilot's address.
fn config_for(pin: Pin, link_addr: SocketAddr, ap_addr: SocketAddr, instance: &str) -> LinkConfig {
    let mut config = LinkConfig::new(Endpoint::UdpIn(link_addr.to_string()));
    config.instance = instance.to_string();
    config.signing = (pin != Pin::Configured).then(|| Signing {
        key: SigningKey(KEY),
        link_id: 0,
        accept_unsigned: false,
    });
    let host = UdpPeer {
        ip: "127.0.0.1".parse().unwrap(),
        port: None,
    };
    config.udp_peer = match pin {
        Pin::Configured => Some(UdpPeer {
            port: Some(ap_addr.port()),
            ..host
        }),
        Pin::FirstSigned => None,
        Pin::SignedHost => Some(host),
    };
    config
}

/// The daemon's side of the link: its ports and what it has seen and done.
struct Daemon {
    ports: DaemonPorts,
    last: VehicleStateMsg,
    setpoints: u64,
    engaged: bool,
}

impl Daemon {
    fn new(instance: &str) -> Daemon {
        Daemon {
            ports: DaemonPorts::open(instance),
            last: VehicleStateMsg::unknown(),
            setpoints: 0,
            engaged: false,
        }
    }

    /// One step of the link, then the daemon's side: read the states, engage once the
    /// vehicle is up and the origin known, then publish a setpoint per step.
    fn step(&mut self, link: &mut LinkLoop) {
        link.step(now_s(), false);
        while let Some(s) = self.ports.states.receive().unwrap() {
            self.last = *s.payload();
        }
        if !self.engaged
            && self.last.takeoff_complete == 1
            && self.last.ekf_origin_age_s.is_finite()
        {
            let mut c = LinkCommand::new(1, CommandKind::Engage);
            c.session_id = 1;
            self.ports.commands.send_copy(c).unwrap();
            self.engaged = true;
        }
        if self.engaged {
            self.setpoints += 1;
            let k = self.setpoints;
            let sp = Setpoint::at_rest(k, 1, HOME, [k as f64 * 0.001, 0.0, 10.0], 0.0);
            self.ports.setpoints.send_copy(sp).unwrap();
        }
    }
}

/// The fake autopilot, sending to the link from the start (signed with [`KEY`] when
/// `signed`).
fn autopilot(socket: UdpSocket, link: SocketAddr, signed: bool) -> FakeCopter {
    FakeCopter::start(
        socket,
        FakeCopterConfig {
            link: Some(link),
            key: signed.then_some(KEY),
            targets_to: None,
        },
    )
}

/// The attacker: every 10 ms, a GUIDED heartbeat from system 1, component 1 (unsigned, or
/// signed with another key when the link signs), and a datagram of garbage.
fn attacker(socket: &UdpSocket, link: SocketAddr, signed: bool, seq: u8) {
    let wrong =
        signed.then(|| SigningData::from_config(SigningConfig::new([3; 32], 0, true, false)));
    let _ = socket.send_to(&frame(&guided_heartbeat(), wrong.as_ref(), seq), link);
    let _ = socket.send_to(&[0xfd, 0x01, 0x02], link);
}

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn spoofing_cannot_redirect(pin: Pin, name: &str) {
    let signed = pin != Pin::Configured;
    let link_addr: SocketAddr = format!("127.0.0.1:{}", free_port()).parse().unwrap();
    let ap_socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let ap_addr = ap_socket.local_addr().unwrap();
    let evil = UdpSocket::bind("127.0.0.1:0").unwrap();
    evil.set_nonblocking(true).unwrap();

    let instance = format!("udpin{}{name}", std::process::id());
    let mut link = LinkLoop::start(config_for(pin, link_addr, ap_addr, &instance)).unwrap();

    let mut evil_seq = 0u8;
    let mut spoof = |n: &mut u64| {
        attacker(&evil, link_addr, signed, evil_seq);
        evil_seq = evil_seq.wrapping_add(1);
        *n += 2;
    };
    let mut spoofed = 0u64;
    if pin == Pin::Configured {
        // Speaking first does not make the attacker the peer.
        spoof(&mut spoofed);
    }
    let ap = autopilot(ap_socket, link_addr, signed);
    let mut daemon = Daemon::new(&instance);
    let start = Instant::now();
    let mut evil_buf = [0u8; 512];
    let mut evil_got = 0u64;
    let mut targets_after_spoof = None;
    let mut last_spoof = Instant::now();
    loop {
        daemon.step(&mut link);
        while let Ok((_, _)) = evil.recv_from(&mut evil_buf) {
            evil_got += 1;
        }
        // The attacker keeps at it from the autopilot's first frame on.
        if ap.datagrams() > 0 && last_spoof.elapsed() >= Duration::from_millis(10) {
            spoof(&mut spoofed);
            last_spoof = Instant::now();
        }
        if daemon.last.safety() == Some(SafetyState::Streaming) && targets_after_spoof.is_none() {
            targets_after_spoof = Some(ap.targets());
        }
        if let Some(t0) = targets_after_spoof
            && ap.targets() >= t0 + 200
            && spoofed >= 40
        {
            break;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "{name}: the link never streamed 200 targets to the autopilot while spoofed \
             (autopilot received {} datagrams, {} targets; the attacker received {evil_got}): {:?}",
            ap.datagrams(),
            ap.targets(),
            daemon.last,
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    // One more publication for the counters.
    let until = Instant::now() + Duration::from_millis(200);
    while Instant::now() < until {
        daemon.step(&mut link);
        std::thread::sleep(Duration::from_millis(2));
    }
    while let Ok((_, _)) = evil.recv_from(&mut evil_buf) {
        evil_got += 1;
    }
    drop(ap);
    let last = daemon.last;

    assert_eq!(
        evil_got, 0,
        "{name}: the attacker received {evil_got} datagrams from the link"
    );
    assert_eq!(
        last.safety(),
        Some(SafetyState::Streaming),
        "{name}: {last:?}"
    );
    // Every attacker datagram the link read was counted (all of them but those still in
    // the socket when the last state was published).
    assert!(
        u64::from(last.foreign_datagrams) >= spoofed.saturating_sub(10),
        "{name}: {} foreign datagrams counted of {spoofed} sent",
        last.foreign_datagrams
    );
    // The autopilot's own datagrams are never foreign (its first signed frame pins).
    assert!(
        u64::from(last.foreign_datagrams) <= spoofed,
        "{name}: the autopilot's own datagrams were counted as foreign: {} of {spoofed}",
        last.foreign_datagrams
    );
}

/// What the link did after the autopilot moved.
struct Moved {
    /// Datagrams the link sent to the new address.
    datagrams: u64,
    /// Position targets among them.
    targets: u64,
    last: VehicleStateMsg,
}

/// The autopilot streams to the link from one port, falls silent there and comes back
/// from another (a mavlink-router or SITL restart: a new ephemeral source port) on host
/// `new_ip`; the daemon side keeps publishing its session's setpoints. What the link did
/// within `watch` of the move.
fn autopilot_moves(pin: Pin, name: &str, new_ip: &str, watch: Duration) -> Moved {
    let signed = pin != Pin::Configured;
    let link_addr: SocketAddr = format!("127.0.0.1:{}", free_port()).parse().unwrap();
    let old_socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let old_addr = old_socket.local_addr().unwrap();
    let instance = format!("udpmove{}{name}", std::process::id());
    let mut link = LinkLoop::start(config_for(pin, link_addr, old_addr, &instance)).unwrap();
    let mut daemon = Daemon::new(&instance);

    let old = autopilot(old_socket, link_addr, signed);
    let start = Instant::now();
    while !(daemon.last.safety() == Some(SafetyState::Streaming) && old.targets() >= 50) {
        daemon.step(&mut link);
        assert!(
            start.elapsed() < DEADLINE,
            "{name}: never streamed from the first port: {:?}",
            daemon.last
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(old);
    let new = autopilot(
        UdpSocket::bind(format!("{new_ip}:0")).unwrap(),
        link_addr,
        signed,
    );
    let moved = Instant::now();
    while moved.elapsed() < watch {
        daemon.step(&mut link);
        std::thread::sleep(Duration::from_millis(2));
    }
    let out = Moved {
        datagrams: new.datagrams(),
        targets: new.targets(),
        last: daemon.last,
    };
    drop(new);
    out
}

/// The pin moved: the link talks to the new port and hears the autopilot again, but as a
/// new autopilot: the session ended and none of its setpoints reached the new address.
fn assert_followed(m: &Moved) {
    let last = &m.last;
    assert!(
        m.datagrams > 0,
        "the link never answered the new port: {last:?}"
    );
    assert!(
        last.heartbeat_age_s < 1.0,
        "the link lost the autopilot: {last:?}"
    );
    assert!(
        last.foreign_datagrams > 0,
        "the silence was not waited out: {last:?}"
    );
    assert_eq!(
        m.targets, 0,
        "the old session's setpoints were flown at the new address: {last:?}"
    );
    assert_eq!(last.safety(), Some(SafetyState::Idle), "{last:?}");
}

#[test]
fn a_signed_pin_follows_the_autopilot_to_a_new_port_and_starts_over() {
    // The link-loss limit is 2 s: the new port is foreign until the old one has been
    // silent that long, then its next signed frame moves the pin.
    assert_followed(&autopilot_moves(
        Pin::FirstSigned,
        "signedmove",
        "127.0.0.1",
        Duration::from_secs(5),
    ));
}

#[test]
fn a_signed_pin_follows_a_new_port_of_the_configured_host() {
    assert_followed(&autopilot_moves(
        Pin::SignedHost,
        "hostmove",
        "127.0.0.1",
        Duration::from_secs(5),
    ));
}

#[test]
fn a_signed_pin_never_moves_to_another_host() {
    // 127.0.0.2 is another host on the loopback network. A signature proves who wrote
    // a frame, not where it came from: a relay must not become the peer.
    let m = autopilot_moves(
        Pin::FirstSigned,
        "otherhost",
        "127.0.0.2",
        Duration::from_secs(6),
    );
    assert_eq!(
        m.datagrams, 0,
        "the link answered another host: {:?}",
        m.last
    );
    assert!(
        m.last.heartbeat_age_s > 2.0,
        "the link heard the other host: {:?}",
        m.last
    );
}

#[test]
fn a_configured_port_is_never_left() {
    // Three link-loss limits of silence from the configured port: the new one is never
    // answered and every datagram from it is counted.
    let m = autopilot_moves(
        Pin::Configured,
        "fixed",
        "127.0.0.1",
        Duration::from_secs(6),
    );
    assert_eq!(
        m.datagrams, 0,
        "the link answered an address it was not given: {:?}",
        m.last
    );
    assert!(
        m.last.heartbeat_age_s > 2.0,
        "the link heard the new port: {:?}",
        m.last
    );
    assert!(m.last.foreign_datagrams > 0, "{:?}", m.last);
}

#[test]
fn an_unsigned_udpin_needs_a_fixed_peer_address() {
    for peer in [
        None,
        Some(UdpPeer {
            ip: "127.0.0.1".parse().unwrap(),
            port: None,
        }),
    ] {
        let mut config = LinkConfig::new(Endpoint::UdpIn(format!("127.0.0.1:{}", free_port())));
        config.instance = format!("udpbare{}", std::process::id());
        config.udp_peer = peer;
        let err = LinkLoop::start(config).err().expect("refused").to_string();
        assert!(err.contains("--udp-peer HOST:PORT"), "{err}");
    }
}

#[test]
fn a_spoofed_datagram_cannot_redirect_an_unsigned_udpin_link() {
    spoofing_cannot_redirect(Pin::Configured, "configured");
}

#[test]
fn a_spoofed_datagram_cannot_redirect_a_signed_udpin_link() {
    spoofing_cannot_redirect(Pin::FirstSigned, "signed");
}

#[test]
fn a_spoofed_datagram_cannot_redirect_a_signed_link_pinned_to_a_host() {
    spoofing_cannot_redirect(Pin::SignedHost, "signedhost");
}

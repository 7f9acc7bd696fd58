//! Who a `udpin` link talks to (issue #11 item 9). rust-mavlink's own `udpin` answers the
//! source of the last datagram it read, before checking anything in it: one datagram from
//! any host that reaches the port would redirect every setpoint. The link pins its peer
//! (a configured address, the first frame signed with our key, or the first autopilot
//! heartbeat from the configured host) and ignores, and counts, datagrams from anywhere
//! else; when the pinned peer falls silent for the link-loss limit (an autopilot or router
//! restarted on a new source port), the pin may move, unless the configured peer names
//! its port.
//!
//! The real loop ([`LinkLoop::step`]) runs on the test thread against a fake ArduCopter
//! (a UDP socket on its own thread that sends first, as an autopilot configured to send to
//! the companion does: ArduPilot's `udpclient` / mavlink-router endpoint) hovering in
//! GUIDED; an attacker on another port sends frames to the link throughout. Waits poll
//! with a generous deadline; nothing is judged by wall-clock speed.

use hal::link::connection::{Endpoint, Signing, SigningKey};
use hal::link::udp_peer::UdpPeer;
use hal::link::{LinkConfig, LinkLoop, bus, now_s};
use hal::msg::{CommandKind, GeoOrigin, LinkCommand, SafetyState, Setpoint, VehicleStateMsg};
use mavlink::dialects::ardupilotmega::{
    self as apm, COMMAND_ACK_DATA, EXTENDED_SYS_STATE_DATA, GPS_GLOBAL_ORIGIN_DATA, HEARTBEAT_DATA,
    HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MavMessage,
};
use mavlink::{MavHeader, MavlinkReader, SigningConfig, SigningData};
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

const HOME: GeoOrigin = GeoOrigin {
    lat_deg: 37.4275,
    lon_deg: -122.1702,
    alt_amsl_m: 30.0,
};
const KEY: [u8; 32] = [9; 32];
const DEADLINE: Duration = Duration::from_secs(30);

fn frame(msg: &MavMessage, signing: Option<&SigningData>, seq: u8) -> Vec<u8> {
    let mut buf = Vec::with_capacity(300);
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    };
    mavlink::write_v2_msg_signed(&mut buf, header, msg, signing).unwrap();
    buf
}

fn guided_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 4, // GUIDED
        mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        system_status: apm::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Datagrams one side received from the link.
#[derive(Default)]
struct Seen {
    datagrams: AtomicU64,
    targets: AtomicU64,
}

/// A fake ArduCopter on `socket`, sending to `link` from the start: hovering 10 m above
/// home (= the EKF origin) in GUIDED, armed, in the air; answers every COMMAND_LONG
/// with ACCEPTED and GPS_GLOBAL_ORIGIN requests with the origin.
fn autopilot(
    socket: UdpSocket,
    link: SocketAddr,
    signed: bool,
    seen: Arc<Seen>,
    stop: Arc<AtomicBool>,
) {
    socket
        .set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    let signing = signed.then(|| SigningData::from_config(SigningConfig::new(KEY, 0, true, false)));
    let mut seq: u8 = 0;
    let mut send = |msg: MavMessage| {
        let _ = socket.send_to(&frame(&msg, signing.as_ref(), seq), link);
        seq = seq.wrapping_add(1);
    };
    let (mut next_fast, mut next_slow) = (Instant::now(), Instant::now());
    let mut buf = [0u8; 2048];
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= next_fast {
            next_fast = now + Duration::from_millis(20);
            send(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                z: -10.0,
                ..Default::default()
            }));
        }
        if now >= next_slow {
            next_slow = now + Duration::from_millis(200);
            send(guided_heartbeat());
            send(MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                latitude: (HOME.lat_deg * 1e7).round() as i32,
                longitude: (HOME.lon_deg * 1e7).round() as i32,
                altitude: (HOME.alt_amsl_m * 1e3) as i32,
                q: [1.0, 0.0, 0.0, 0.0],
                ..Default::default()
            }));
            send(MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                landed_state: apm::MavLandedState::MAV_LANDED_STATE_IN_AIR,
                ..Default::default()
            }));
        }
        let Ok((n, _)) = socket.recv_from(&mut buf) else {
            continue;
        };
        seen.datagrams.fetch_add(1, Ordering::Relaxed);
        let mut reader = MavlinkReader::new(&buf[..n]);
        let Ok((_, msg)) = reader.read_any_message::<MavMessage>() else {
            continue;
        };
        match msg {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) => {
                seen.targets.fetch_add(1, Ordering::Relaxed);
            }
            MavMessage::COMMAND_LONG(c) => {
                if c.command == apm::MavCmd::MAV_CMD_REQUEST_MESSAGE && c.param1 == 49.0 {
                    send(MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
                        latitude: (HOME.lat_deg * 1e7).round() as i32,
                        longitude: (HOME.lon_deg * 1e7).round() as i32,
                        altitude: (HOME.alt_amsl_m * 1e3) as i32,
                        ..Default::default()
                    }));
                }
                send(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: c.command,
                    result: apm::MavResult::MAV_RESULT_ACCEPTED,
                }));
            }
            _ => {}
        }
    }
}

/// How the link learns its peer in one case.
#[derive(Clone, Copy, PartialEq)]
enum Pin {
    /// `--udp-peer 127.0.0.1`: the first heartbeat from the host (no signing).
    Host,
    /// The first frame signed with our key.
    FirstSigned,
    /// `--udp-peer 127.0.0.1:PORT`; the attacker speaks first.
    Configured,
}

/// The link's configuration for `pin`, listening on `link_addr`; `ap_addr` is the
/// autopilot's address.
fn config_for(pin: Pin, link_addr: SocketAddr, ap_addr: SocketAddr, instance: &str) -> LinkConfig {
    let mut config = LinkConfig::new(Endpoint::UdpIn(link_addr.to_string()));
    config.instance = instance.to_string();
    config.signing = (pin == Pin::FirstSigned).then(|| Signing {
        key: SigningKey(KEY),
        link_id: 0,
        accept_unsigned: false,
    });
    let host = UdpPeer {
        ip: "127.0.0.1".parse().unwrap(),
        port: None,
    };
    config.udp_peer = match pin {
        Pin::Host => Some(host),
        Pin::FirstSigned => None,
        Pin::Configured => Some(UdpPeer {
            port: Some(ap_addr.port()),
            ..host
        }),
    };
    config
}

/// The link's iceoryx2 services, seen from the daemon's side.
struct Daemon {
    _node: iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    publisher: iceoryx2::port::publisher::Publisher<iceoryx2::service::ipc::Service, Setpoint, ()>,
    commands:
        iceoryx2::port::publisher::Publisher<iceoryx2::service::ipc::Service, LinkCommand, ()>,
    states: iceoryx2::port::subscriber::Subscriber<
        iceoryx2::service::ipc::Service,
        VehicleStateMsg,
        (),
    >,
    last: VehicleStateMsg,
    setpoints: u64,
    engaged: bool,
}

impl Daemon {
    fn new(instance: &str) -> Daemon {
        let node = bus::node().unwrap();
        Daemon {
            publisher: bus::setpoint_service(&node, instance)
                .unwrap()
                .publisher_builder()
                .create()
                .unwrap(),
            commands: bus::link_command_service(&node, instance)
                .unwrap()
                .publisher_builder()
                .create()
                .unwrap(),
            states: bus::vehicle_state_service(&node, instance)
                .unwrap()
                .subscriber_builder()
                .create()
                .unwrap(),
            last: VehicleStateMsg::unknown(),
            setpoints: 0,
            engaged: false,
            _node: node,
        }
    }

    /// One step of the link, then the daemon's side: read the states, engage once the
    /// vehicle is up and the origin known, then publish a setpoint per step.
    fn step(&mut self, link: &mut LinkLoop) {
        link.step(now_s(), false);
        while let Some(s) = self.states.receive().unwrap() {
            self.last = *s.payload();
        }
        if !self.engaged
            && self.last.takeoff_complete == 1
            && self.last.ekf_origin_age_s.is_finite()
        {
            let mut c = LinkCommand::new(1, CommandKind::Engage);
            c.session_id = 1;
            self.commands.send_copy(c).unwrap();
            self.engaged = true;
        }
        if self.engaged {
            self.setpoints += 1;
            let k = self.setpoints;
            let sp = Setpoint::at_rest(k, 1, HOME, [k as f64 * 0.001, 0.0, 10.0], 0.0);
            self.publisher.send_copy(sp).unwrap();
        }
    }
}

/// A fake autopilot running on its own thread until dropped.
struct RunningAutopilot {
    seen: Arc<Seen>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl RunningAutopilot {
    fn start(socket: UdpSocket, link: SocketAddr, signed: bool) -> RunningAutopilot {
        let seen = Arc::new(Seen::default());
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (seen, stop) = (seen.clone(), stop.clone());
            std::thread::spawn(move || autopilot(socket, link, signed, seen, stop))
        };
        RunningAutopilot {
            seen,
            stop,
            thread: Some(thread),
        }
    }

    fn datagrams(&self) -> u64 {
        self.seen.datagrams.load(Ordering::Relaxed)
    }

    fn targets(&self) -> u64 {
        self.seen.targets.load(Ordering::Relaxed)
    }
}

impl Drop for RunningAutopilot {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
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
    let signed = pin == Pin::FirstSigned;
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
    let ap = RunningAutopilot::start(ap_socket, link_addr, signed);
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
    // Without signing the autopilot's datagrams before its first heartbeat cannot pin
    // the peer and are dropped too: its first LOCAL_POSITION_NED goes out just before it.
    let own = u64::from(pin == Pin::Host);
    assert!(
        u64::from(last.foreign_datagrams) <= spoofed + own,
        "{name}: the autopilot's own datagrams were counted as foreign: {} of {spoofed}",
        last.foreign_datagrams
    );
}

/// The autopilot streams to the link from one port, falls silent there and comes back
/// from another (a mavlink-router or SITL restart: a new ephemeral source port). Returns
/// the datagrams the link sent to the new port within `watch` after the move, and the
/// last vehicle state.
fn autopilot_moves(pin: Pin, name: &str, watch: Duration) -> (u64, VehicleStateMsg) {
    let signed = pin == Pin::FirstSigned;
    let link_addr: SocketAddr = format!("127.0.0.1:{}", free_port()).parse().unwrap();
    let old_socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let old_addr = old_socket.local_addr().unwrap();
    let instance = format!("udpmove{}{name}", std::process::id());
    let mut link = LinkLoop::start(config_for(pin, link_addr, old_addr, &instance)).unwrap();
    let mut daemon = Daemon::new(&instance);

    let old = RunningAutopilot::start(old_socket, link_addr, signed);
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
    let new = RunningAutopilot::start(UdpSocket::bind("127.0.0.1:0").unwrap(), link_addr, signed);
    let moved = Instant::now();
    while moved.elapsed() < watch {
        daemon.step(&mut link);
        std::thread::sleep(Duration::from_millis(2));
    }
    let got = new.datagrams();
    drop(new);
    (got, daemon.last)
}

#[test]
fn the_pin_follows_the_autopilot_to_a_new_port_of_the_configured_host_after_silence() {
    // The link-loss limit is 2 s: the new port is foreign until the old one has been
    // silent that long, then its next heartbeat moves the pin, and the link talks to it
    // and hears the autopilot again.
    let (got, last) = autopilot_moves(Pin::Host, "host", Duration::from_secs(5));
    assert!(got > 0, "the link never answered the new port: {last:?}");
    assert!(
        last.heartbeat_age_s < 1.0,
        "the link lost the autopilot: {last:?}"
    );
    assert!(
        last.foreign_datagrams > 0,
        "the silence was not waited out: {last:?}"
    );
}

#[test]
fn the_pin_follows_a_signed_autopilot_to_a_new_address_after_silence() {
    let (got, last) = autopilot_moves(Pin::FirstSigned, "signedmove", Duration::from_secs(5));
    assert!(got > 0, "the link never answered the new port: {last:?}");
    assert!(
        last.heartbeat_age_s < 1.0,
        "the link lost the autopilot: {last:?}"
    );
    assert!(
        last.foreign_datagrams > 0,
        "the silence was not waited out: {last:?}"
    );
}

#[test]
fn a_configured_port_is_never_left() {
    // Three link-loss limits of silence from the configured port: the new one is never
    // answered and every datagram from it is counted.
    let (got, last) = autopilot_moves(Pin::Configured, "fixed", Duration::from_secs(6));
    assert_eq!(
        got, 0,
        "the link answered an address it was not given: {last:?}"
    );
    assert!(
        last.heartbeat_age_s > 2.0,
        "the link heard the new port: {last:?}"
    );
    assert!(last.foreign_datagrams > 0, "{last:?}");
}

#[test]
fn an_unsigned_udpin_without_a_peer_is_refused() {
    let mut config = LinkConfig::new(Endpoint::UdpIn(format!("127.0.0.1:{}", free_port())));
    config.instance = format!("udpbare{}", std::process::id());
    let err = LinkLoop::start(config).err().expect("refused").to_string();
    assert!(err.contains("--udp-peer"), "{err}");
}

#[test]
fn a_spoofed_datagram_cannot_redirect_an_unsigned_udpin_link() {
    spoofing_cannot_redirect(Pin::Host, "hb");
}

#[test]
fn a_spoofed_datagram_cannot_redirect_a_signed_udpin_link() {
    spoofing_cannot_redirect(Pin::FirstSigned, "signed");
}

#[test]
fn a_configured_peer_is_the_only_one_even_when_the_attacker_speaks_first() {
    spoofing_cannot_redirect(Pin::Configured, "configured");
}

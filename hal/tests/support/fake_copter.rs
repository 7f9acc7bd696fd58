//! A fake ArduCopter for the link's tests and benchmark: a UDP socket on its own thread,
//! hovering 10 m above home (= the EKF origin) in GUIDED, armed, in the air. Every 20 ms
//! LOCAL_POSITION_NED, every 200 ms HEARTBEAT, HOME_POSITION and EXTENDED_SYS_STATE; it
//! answers every COMMAND_LONG with ACCEPTED and a GPS_GLOBAL_ORIGIN request (MAV_CMD_
//! REQUEST_MESSAGE 49) with the origin, and counts what the link sent.
//!
//! Used by `hal/tests/*.rs` (`mod support;`) and `hal/benches/link_latency.rs`
//! (`#[path]`): one fake, so the tests and the benchmark see the same autopilot.

#![allow(dead_code)] // each user takes what it needs

use mavlink::dialects::ardupilotmega::{
    self as apm, COMMAND_ACK_DATA, EXTENDED_SYS_STATE_DATA, GPS_GLOBAL_ORIGIN_DATA, HEARTBEAT_DATA,
    HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MavMessage,
};
use mavlink::{MavHeader, MavlinkReader, SigningConfig, SigningData};
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::Sender;
use std::time::{Duration, Instant};

/// Home and EKF origin of the fake.
pub const HOME: hal::msg::GeoOrigin = hal::msg::GeoOrigin {
    lat_deg: 37.4275,
    lon_deg: -122.1702,
    alt_amsl_m: 30.0,
};

/// What the fake decoded from the link.
#[derive(Default)]
pub struct Seen {
    /// Datagrams received.
    pub datagrams: AtomicU64,
    /// SET_POSITION_TARGET_LOCAL_NED frames.
    pub targets: AtomicU64,
    /// MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW commands (the default gimbal protocol).
    pub gimbal: AtomicU64,
    /// MAV_CMD_DO_DIGICAM_CONTROL commands.
    pub triggers: AtomicU64,
    /// MAVLink 2 frames whose signed flag was not what the fake expects.
    pub wrong_signing: AtomicU64,
}

/// How the fake is set up.
pub struct FakeCopterConfig {
    /// Where to send from the start (the link listens, `udpin`); `None`: to whoever sent
    /// the last datagram (the link sends first, `udpout`), nothing before.
    pub link: Option<SocketAddr>,
    /// Sign with this key, and expect the link's frames signed (unsigned when `None`).
    pub key: Option<[u8; 32]>,
    /// Each SET_POSITION_TARGET_LOCAL_NED as (CLOCK_MONOTONIC ns on receipt, its `y`).
    pub targets_to: Option<Sender<(u64, f32)>>,
}

/// The fake, running until dropped.
pub struct FakeCopter {
    /// What it decoded.
    pub seen: Arc<Seen>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl FakeCopter {
    /// Starts the fake on `socket`.
    pub fn start(socket: UdpSocket, config: FakeCopterConfig) -> FakeCopter {
        let seen = Arc::new(Seen::default());
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (seen, stop) = (seen.clone(), stop.clone());
            std::thread::spawn(move || run(socket, config, &seen, &stop))
        };
        FakeCopter {
            seen,
            stop,
            thread: Some(thread),
        }
    }

    /// Datagrams received so far.
    pub fn datagrams(&self) -> u64 {
        self.seen.datagrams.load(Ordering::Relaxed)
    }

    /// Position targets received so far.
    pub fn targets(&self) -> u64 {
        self.seen.targets.load(Ordering::Relaxed)
    }
}

impl Drop for FakeCopter {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A GUIDED, armed quadrotor's HEARTBEAT.
pub fn guided_heartbeat() -> MavMessage {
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

/// `msg` as a MAVLink 2 frame from system 1, component 1 (the autopilot).
pub fn frame(msg: &MavMessage, signing: Option<&SigningData>, seq: u8) -> Vec<u8> {
    let mut buf = Vec::with_capacity(300);
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    };
    mavlink::write_v2_msg_signed(&mut buf, header, msg, signing).unwrap();
    buf
}

fn origin() -> MavMessage {
    MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
        latitude: (HOME.lat_deg * 1e7).round() as i32,
        longitude: (HOME.lon_deg * 1e7).round() as i32,
        altitude: (HOME.alt_amsl_m * 1e3) as i32,
        ..Default::default()
    })
}

fn run(socket: UdpSocket, config: FakeCopterConfig, seen: &Seen, stop: &AtomicBool) {
    socket
        .set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    let signing = config
        .key
        .map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false)));
    let mut peer = config.link;
    let mut seq: u8 = 0;
    let mut send = |peer: Option<SocketAddr>, msg: MavMessage| {
        let Some(to) = peer else { return };
        let _ = socket.send_to(&frame(&msg, signing.as_ref(), seq), to);
        seq = seq.wrapping_add(1);
    };
    let (mut next_fast, mut next_slow) = (Instant::now(), Instant::now());
    let mut buf = [0u8; 2048];
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= next_fast {
            next_fast = now + Duration::from_millis(20);
            send(
                peer,
                MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    z: -10.0,
                    ..Default::default()
                }),
            );
        }
        if now >= next_slow {
            next_slow = now + Duration::from_millis(200);
            send(peer, guided_heartbeat());
            send(
                peer,
                MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                    latitude: (HOME.lat_deg * 1e7).round() as i32,
                    longitude: (HOME.lon_deg * 1e7).round() as i32,
                    altitude: (HOME.alt_amsl_m * 1e3) as i32,
                    q: [1.0, 0.0, 0.0, 0.0],
                    ..Default::default()
                }),
            );
            send(
                peer,
                MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                    landed_state: apm::MavLandedState::MAV_LANDED_STATE_IN_AIR,
                    ..Default::default()
                }),
            );
        }
        let Ok((n, from)) = socket.recv_from(&mut buf) else {
            continue;
        };
        let at_ns = hal::msg::monotonic_now_ns();
        seen.datagrams.fetch_add(1, Ordering::Relaxed);
        if config.link.is_none() {
            peer = Some(from);
        }
        // MAVLink 2 incompat_flags bit 0: the frame is signed.
        if buf[0] == 0xFD && (buf[2] & 1 == 1) != config.key.is_some() {
            seen.wrong_signing.fetch_add(1, Ordering::Relaxed);
        }
        let mut reader = MavlinkReader::new(&buf[..n]);
        let Ok((_, msg)) = reader.read_any_message::<MavMessage>() else {
            continue;
        };
        match msg {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) => {
                seen.targets.fetch_add(1, Ordering::Relaxed);
                if let Some(tx) = &config.targets_to {
                    let _ = tx.send((at_ns, t.y));
                }
            }
            MavMessage::COMMAND_LONG(c) => {
                match c.command {
                    apm::MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW => {
                        seen.gimbal.fetch_add(1, Ordering::Relaxed);
                    }
                    apm::MavCmd::MAV_CMD_DO_DIGICAM_CONTROL => {
                        seen.triggers.fetch_add(1, Ordering::Relaxed);
                    }
                    apm::MavCmd::MAV_CMD_REQUEST_MESSAGE if c.param1 == 49.0 => {
                        send(peer, origin());
                    }
                    _ => {}
                }
                send(
                    peer,
                    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                        command: c.command,
                        result: apm::MavResult::MAV_RESULT_ACCEPTED,
                        ..Default::default()
                    }),
                );
            }
            _ => {}
        }
    }
}

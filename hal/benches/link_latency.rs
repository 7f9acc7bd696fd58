//! Latency of the link's setpoint path, two ways:
//! - **in-link**: iceoryx2 setpoint sample received → its SET_POSITION_TARGET_LOCAL_NED
//!   datagram sent (the link's own probe; the target is p99 < 1 ms);
//! - **end-to-end**: setpoint published (its CLOCK_MONOTONIC stamp) → datagram received
//!   by a fake autopilot socket on localhost (adds the link's 0.5 ms poll and loopback).
//!
//! Run: `cargo bench -p hal --bench link_latency` (LINK_BENCH_SAMPLES, default 1000, at
//! 50 Hz like the follower).

use hal::frames::BASE_MODE_SAFETY_ARMED;
use hal::link::connection::Endpoint;
use hal::link::{LatencyRecorder, LinkConfig, bus, run};
use hal::msg::{CommandKind, CommandOutcome, GeoOrigin, LinkCommand, Setpoint, monotonic_now_ns};
use mavlink::dialects::ardupilotmega as apm;
use mavlink::{MavHeader, MavlinkReader};
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

const HOME: GeoOrigin = GeoOrigin {
    lat_deg: 37.4275,
    lon_deg: -122.1702,
    alt_amsl_m: 30.0,
};

fn encode(msg: &apm::MavMessage) -> Vec<u8> {
    let mut buf = Vec::new();
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    mavlink::write_v2_msg(&mut buf, header, msg).unwrap();
    buf
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i] as f64 * 1e-3
}

fn report(name: &str, mut v: Vec<u64>) {
    v.sort_unstable();
    println!(
        "{name}: n={} p50={:.1} µs p99={:.1} µs max={:.1} µs",
        v.len(),
        percentile(&v, 0.5),
        percentile(&v, 0.99),
        *v.last().unwrap() as f64 * 1e-3
    );
}

fn main() {
    let samples: usize = std::env::var("LINK_BENCH_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1000);
    let autopilot = UdpSocket::bind("127.0.0.1:0").unwrap();
    autopilot
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let port = autopilot.local_addr().unwrap().port();
    let instance = format!("bench{}", std::process::id());
    let probe = Arc::new(LatencyRecorder::new(samples + 16));
    let mut config = LinkConfig::new(Endpoint::UdpOut(format!("127.0.0.1:{port}")));
    config.instance = instance.clone();
    config.latency = Some(probe.clone());
    // This fake autopilot stops with the bench and will not answer BRAKE: do not wait for it.
    config.safety.stop_max_s = 0.5;
    let stop = Arc::new(AtomicBool::new(false));
    let link_stop = stop.clone();
    let link = std::thread::spawn(move || run(config, link_stop).unwrap());

    // Learn the link's address from its first datagram, then play ArduPilot in GUIDED.
    let mut buf = [0u8; 512];
    let (_, link_addr) = autopilot
        .recv_from(&mut buf)
        .or_else(|_| autopilot.recv_from(&mut buf))
        .expect("link sends");
    let tx = autopilot.try_clone().unwrap();
    let telemetry_stop = stop.clone();
    let telemetry = std::thread::spawn(move || {
        let hb = encode(&apm::MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            custom_mode: 4,
            mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: apm::MavModeFlag::from_bits_truncate(BASE_MODE_SAFETY_ARMED | 1),
            system_status: apm::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }));
        let home = encode(&apm::MavMessage::HOME_POSITION(apm::HOME_POSITION_DATA {
            latitude: (HOME.lat_deg * 1e7) as i32,
            longitude: (HOME.lon_deg * 1e7) as i32,
            altitude: (HOME.alt_amsl_m * 1e3) as i32,
            ..Default::default()
        }));
        let origin = encode(&apm::MavMessage::GPS_GLOBAL_ORIGIN(
            apm::GPS_GLOBAL_ORIGIN_DATA {
                latitude: (HOME.lat_deg * 1e7) as i32,
                longitude: (HOME.lon_deg * 1e7) as i32,
                altitude: (HOME.alt_amsl_m * 1e3) as i32,
            },
        ));
        // Hovering 10 m above home, take-off complete.
        let air = encode(&apm::MavMessage::EXTENDED_SYS_STATE(
            apm::EXTENDED_SYS_STATE_DATA {
                vtol_state: apm::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: apm::MavLandedState::MAV_LANDED_STATE_IN_AIR,
            },
        ));
        let local = encode(&apm::MavMessage::LOCAL_POSITION_NED(
            apm::LOCAL_POSITION_NED_DATA {
                z: -10.0,
                ..Default::default()
            },
        ));
        while !telemetry_stop.load(Ordering::Relaxed) {
            let _ = tx.send_to(&hb, link_addr);
            let _ = tx.send_to(&home, link_addr);
            let _ = tx.send_to(&origin, link_addr);
            let _ = tx.send_to(&air, link_addr);
            let _ = tx.send_to(&local, link_addr);
            std::thread::sleep(Duration::from_millis(200));
        }
    });

    let node = bus::node().unwrap();
    let publisher = bus::setpoint_service(&node, &instance)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    // Engage session 1 (retried until the link has the fake autopilot's telemetry).
    let commands = bus::link_command_service(&node, &instance)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let states = bus::vehicle_state_service(&node, &instance)
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let mut id = 0;
    'engage: loop {
        id += 1;
        let mut engage = LinkCommand::new(id, CommandKind::Engage);
        engage.session_id = 1;
        commands.send_copy(engage).unwrap();
        let deadline = monotonic_now_ns() + 500_000_000;
        while monotonic_now_ns() < deadline {
            while let Ok(Some(s)) = states.receive() {
                if s.payload().command(id).map(|r| r.outcome)
                    == Some(CommandOutcome::Accepted as u32)
                {
                    break 'engage;
                }
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(id < 60, "the link never accepted the engage");
    }
    let mut e2e = Vec::with_capacity(samples);
    let mut seq = 0u64;
    let warmup = 50;
    while e2e.len() < samples {
        seq += 1;
        let mut sp = Setpoint::at_rest(seq, 1, HOME, [seq as f64 % 1000.0, 0.0, 10.0], 0.0);
        sp.stamp_ns = monotonic_now_ns();
        publisher.send_copy(sp).unwrap();
        let want = (seq as f64 % 1000.0) as f32;
        let deadline = monotonic_now_ns() + 200_000_000;
        while monotonic_now_ns() < deadline {
            let Ok((n, _)) = autopilot.recv_from(&mut buf) else {
                continue;
            };
            let at = monotonic_now_ns();
            let mut reader = MavlinkReader::new(&buf[..n]);
            if let Ok((_, apm::MavMessage::SET_POSITION_TARGET_LOCAL_NED(t))) =
                reader.read_any_message::<apm::MavMessage>()
                && t.y == want
            {
                if seq > warmup {
                    e2e.push(at - sp.stamp_ns);
                }
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    stop.store(true, Ordering::Relaxed);
    telemetry.join().unwrap();
    link.join().unwrap();
    let in_link: Vec<u64> = probe.snapshot().into_iter().skip(warmup as usize).collect();
    report("in-link (sample received -> datagram sent)", in_link);
    report("end-to-end (published -> datagram received)", e2e);
}

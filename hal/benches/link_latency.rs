//! Latency of the link's setpoint path, two ways:
//! - **in-link**: iceoryx2 setpoint sample received → its SET_POSITION_TARGET_LOCAL_NED
//!   datagram sent (the link's own probe; the target is p99 < 1 ms);
//! - **end-to-end**: setpoint published (its CLOCK_MONOTONIC stamp) → datagram received
//!   by the fake autopilot (`tests/support/fake_copter.rs`) on localhost (adds the link's
//!   0.5 ms poll and loopback).
//!
//! Run: `cargo bench -p hal --bench link_latency` (LINK_BENCH_SAMPLES, default 1000, at
//! 50 Hz like the follower).

#[path = "../tests/support/daemon_ports.rs"]
mod daemon_ports;
#[path = "../tests/support/fake_copter.rs"]
mod fake_copter;

use daemon_ports::DaemonPorts;
use fake_copter::{FakeCopter, FakeCopterConfig, HOME};
use hal::link::connection::Endpoint;
use hal::link::{LatencyRecorder, LinkConfig, run};
use hal::msg::{CommandKind, CommandOutcome, LinkCommand, Setpoint, monotonic_now_ns};
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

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
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = socket.local_addr().unwrap().port();
    // The fake hovers in GUIDED and reports each target's arrival (CLOCK_MONOTONIC).
    let (targets_to, targets) = std::sync::mpsc::channel();
    let autopilot = FakeCopter::start(
        socket,
        FakeCopterConfig {
            link: None,
            key: None,
            targets_to: Some(targets_to),
        },
    );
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

    let ports = DaemonPorts::open(&instance);
    let (publisher, commands, states) = (&ports.setpoints, &ports.commands, &ports.states);
    // Engage session 1 (retried until the link has the fake autopilot's telemetry).
    let mut id = 0;
    'engage: loop {
        id += 1;
        let mut engage = LinkCommand::new(id, CommandKind::Engage);
        engage.session_id = 1;
        commands.send_copy(engage).unwrap();
        let deadline = monotonic_now_ns() + 500_000_000;
        let mut last = None;
        while monotonic_now_ns() < deadline {
            while let Ok(Some(s)) = states.receive() {
                if s.payload().command(id).map(|r| r.outcome)
                    == Some(CommandOutcome::Accepted as u32)
                {
                    break 'engage;
                }
                last = Some(*s.payload());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(
            id < 60,
            "the link never accepted the engage (autopilot received {} datagrams): {last:?}",
            autopilot.datagrams()
        );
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
        while let Ok((at, y)) = targets.recv_timeout(Duration::from_millis(200)) {
            if y == want {
                if seq > warmup {
                    e2e.push(at - sp.stamp_ns);
                }
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    stop.store(true, Ordering::Relaxed);
    link.join().unwrap();
    drop(autopilot);
    let in_link: Vec<u64> = probe.snapshot().into_iter().skip(warmup as usize).collect();
    report("in-link (sample received -> datagram sent)", in_link);
    report("end-to-end (published -> datagram received)", e2e);
}

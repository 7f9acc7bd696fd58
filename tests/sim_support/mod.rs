//! Helpers shared by the `sim_*` end-to-end tests: `flightd sim` as a child process with a
//! piped stdin console, and a UDP MAVLink peer that decodes with hal's inbound path.
#![allow(dead_code)]

use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

#[path = "../sim_console/mod.rs"]
mod sim_console;
pub use sim_console::{DEADLINE, SimConsole};

pub struct Sim {
    pub console: SimConsole,
    socket: UdpSocket,
    seq: u8,
}

impl Sim {
    pub fn spawn(extra: &[&str]) -> Sim {
        let port = UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let console = SimConsole::spawn(port, "37.4275,-122.1702,30", extra);
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket.connect(("127.0.0.1", port)).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        Sim {
            console,
            socket,
            seq: 0,
        }
    }

    /// Sends one line to the sim's console.
    pub fn console(&mut self, line: &str) {
        self.console.command(line);
    }

    /// The sim's `status` JSON.
    pub fn status(&mut self) -> serde_json::Value {
        self.console.status()
    }

    pub fn send(&mut self, msg: &MavMessage) {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: 255,
                component_id: 190,
                sequence: self.seq,
            },
            msg,
        );
        self.seq = self.seq.wrapping_add(1);
        self.socket.send(raw.raw_bytes()).unwrap();
    }

    pub fn send_raw(&mut self, bytes: &[u8]) {
        self.socket.send(bytes).unwrap();
    }

    pub fn heartbeat(&mut self) {
        self.send(&MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            mavtype: apm::MavType::MAV_TYPE_GCS,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
            ..apm::HEARTBEAT_DATA::DEFAULT
        }));
    }

    /// Receives messages (saying hello twice a second) until `pred` holds, up to DEADLINE.
    pub fn wait_for<T>(&mut self, what: &str, mut pred: impl FnMut(&MavMessage) -> Option<T>) -> T {
        let start = Instant::now();
        let mut last_hello = None::<Instant>;
        let mut buf = [0u8; 4096];
        while start.elapsed() < DEADLINE {
            if last_hello.is_none_or(|t| t.elapsed() > Duration::from_millis(500)) {
                self.heartbeat();
                last_hello = Some(Instant::now());
            }
            let Ok(n) = self.socket.recv(&mut buf) else {
                continue;
            };
            let mut found = None;
            let mut stats = hal::sim::inbound::InboundStats::default();
            hal::sim::inbound::decode_datagram(&buf[..n], &mut stats, |m| {
                if found.is_none() {
                    found = pred(&m.message);
                }
            });
            if let Some(x) = found {
                return x;
            }
        }
        panic!("timed out waiting for {what}");
    }
}

impl Sim {
    /// With `clock manual`: says hello, advances the sim `seconds` and returns every
    /// message it sent meanwhile (all sent before the console's answer).
    pub fn advance(&mut self, seconds: f64) -> Vec<MavMessage> {
        self.heartbeat();
        self.console.advance(seconds);
        self.received()
    }

    /// Every message already in the socket's queue, decoded.
    pub fn received(&mut self) -> Vec<MavMessage> {
        self.socket.set_nonblocking(true).unwrap();
        let mut out = vec![];
        let mut buf = [0u8; 4096];
        while let Ok(n) = self.socket.recv(&mut buf) {
            let mut stats = hal::sim::inbound::InboundStats::default();
            hal::sim::inbound::decode_datagram(&buf[..n], &mut stats, |m| out.push(m.message));
        }
        self.socket.set_nonblocking(false).unwrap();
        out
    }
}

/// time_boot_ms of the timestamped telemetry messages.
pub fn time_boot_ms(m: &MavMessage) -> Option<u32> {
    match m {
        MavMessage::GLOBAL_POSITION_INT(g) => Some(g.time_boot_ms),
        MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(l) => Some(l.time_boot_ms),
        _ => None,
    }
}

/// A COMMAND_LONG to the sim (system 1, component 1).
pub fn command_long(command: apm::MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

impl Sim {
    /// Sends `msg` (a command) until its COMMAND_ACK arrives; returns the result.
    pub fn command(&mut self, msg: MavMessage) -> apm::MavResult {
        let MavMessage::COMMAND_LONG(c) = &msg else {
            panic!("not a COMMAND_LONG")
        };
        let cmd = c.command;
        self.send(&msg);
        self.wait_for("COMMAND_ACK", |m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
            _ => None,
        })
    }
}

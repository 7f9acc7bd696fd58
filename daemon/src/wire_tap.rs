//! A UDP relay between the link and the simulated autopilot that notes when each setpoint
//! reaches the wire: the demo's measurement of the full stop's latency "to the MAVLink
//! socket" (`flightd demo --stops`), end to end through the real link.
//!
//! The link sends to the tap instead of the sim (`udpout`), the tap forwards every datagram
//! to the sim unchanged and the sim's answers back to the link. For each datagram from the
//! link that holds a SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT frame it records the
//! CLOCK_MONOTONIC ns it read it at (decoded by rust-mavlink). A demo, not the flight path:
//! it allocates freely.

use hal::msg::monotonic_now_ns;
use mavlink::MavlinkReader;
use mavlink::dialects::ardupilotmega::MavMessage;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The running tap; stopped when dropped.
pub struct WireTap {
    /// The address the link sends to.
    pub addr: SocketAddr,
    setpoints_ns: Arc<Mutex<Vec<u64>>>,
    quit: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

/// Whether the datagram `bytes` holds a position target (any MAVLink version).
pub fn holds_setpoint(bytes: &[u8]) -> bool {
    let mut reader = MavlinkReader::new(bytes);
    // Each read consumes at least a frame header: at most len/8 frames.
    for _ in 0..=bytes.len() / 8 {
        match reader.read_any_message::<MavMessage>() {
            Ok((
                _,
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)
                | MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_),
            )) => return true,
            Ok(_) | Err(mavlink::error::MessageReadError::Parse(_)) => {}
            Err(mavlink::error::MessageReadError::Io(_)) => return false,
        }
    }
    false
}

impl WireTap {
    /// A tap on a free localhost port relaying to the sim at `sim`: one thread per
    /// direction, so the sim's telemetry never delays reading what the link sent.
    pub fn start(sim: SocketAddr) -> Result<WireTap, String> {
        let err = |e: std::io::Error| format!("wire tap: {e}");
        let front = UdpSocket::bind("127.0.0.1:0").map_err(err)?;
        let back = UdpSocket::bind("127.0.0.1:0").map_err(err)?;
        back.connect(sim).map_err(err)?;
        let addr = front.local_addr().map_err(err)?;
        for s in [&front, &back] {
            s.set_read_timeout(Some(Duration::from_millis(50)))
                .map_err(err)?;
        }
        let (front_out, back_in) = (
            front.try_clone().map_err(err)?,
            back.try_clone().map_err(err)?,
        );
        let setpoints_ns = Arc::new(Mutex::new(Vec::new()));
        let quit = Arc::new(AtomicBool::new(false));
        let link: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
        let (seen, stop, to_link) = (setpoints_ns.clone(), quit.clone(), link.clone());
        let outbound = std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !stop.load(Ordering::Relaxed) {
                if let Ok((n, from)) = front.recv_from(&mut buf) {
                    let at = monotonic_now_ns();
                    *to_link.lock().unwrap_or_else(|e| e.into_inner()) = Some(from);
                    if holds_setpoint(&buf[..n]) {
                        seen.lock().unwrap_or_else(|e| e.into_inner()).push(at);
                    }
                    let _ = back.send(&buf[..n]);
                }
            }
        });
        let stop = quit.clone();
        let inbound = std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !stop.load(Ordering::Relaxed) {
                if let Ok(n) = back_in.recv(&mut buf) {
                    let to = *link.lock().unwrap_or_else(|e| e.into_inner());
                    if let Some(l) = to {
                        let _ = front_out.send_to(&buf[..n], l);
                    }
                }
            }
        });
        Ok(WireTap {
            addr,
            setpoints_ns,
            quit,
            threads: vec![outbound, inbound],
        })
    }

    /// When the first setpoint read at or after `ns` (CLOCK_MONOTONIC) reached the tap.
    pub fn first_setpoint_from(&self, ns: u64) -> Option<u64> {
        let seen = self.setpoints_ns.lock().unwrap_or_else(|e| e.into_inner());
        let i = seen.partition_point(|&t| t < ns);
        seen.get(i).copied()
    }
}

impl Drop for WireTap {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        HEARTBEAT_DATA, MavMessage, SET_POSITION_TARGET_LOCAL_NED_DATA,
    };
    use mavlink::{MavHeader, MavlinkVersion};

    fn frame(msg: &MavMessage) -> Vec<u8> {
        let mut out = Vec::new();
        mavlink::write_versioned_msg(
            &mut out,
            MavlinkVersion::V2,
            MavHeader {
                system_id: 255,
                component_id: 190,
                sequence: 0,
            },
            msg,
        )
        .unwrap();
        out
    }

    #[test]
    fn a_setpoint_is_found_behind_other_frames_and_nothing_else_counts() {
        let hb = frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        let sp = frame(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            SET_POSITION_TARGET_LOCAL_NED_DATA::default(),
        ));
        assert!(!holds_setpoint(&hb));
        assert!(holds_setpoint(&sp));
        assert!(holds_setpoint(&[hb.clone(), sp.clone()].concat()));
        assert!(!holds_setpoint(&[hb.clone(), hb.clone()].concat()));
        assert!(!holds_setpoint(&[0x55; 40]));
        assert!(!holds_setpoint(&[]));
    }

    #[test]
    fn the_tap_relays_both_ways_and_notes_setpoints_in_order() {
        let sim = UdpSocket::bind("127.0.0.1:0").unwrap();
        sim.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let tap = WireTap::start(sim.local_addr().unwrap()).unwrap();
        let link = UdpSocket::bind("127.0.0.1:0").unwrap();
        link.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let sp = frame(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            SET_POSITION_TARGET_LOCAL_NED_DATA::default(),
        ));
        let hb = frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        let before = monotonic_now_ns();
        link.send_to(&hb, tap.addr).unwrap();
        link.send_to(&sp, tap.addr).unwrap();
        let mut buf = [0u8; 512];
        let (n, from) = sim.recv_from(&mut buf).unwrap();
        assert_eq!(&buf[..n], &hb[..]);
        let n = sim.recv(&mut buf).unwrap();
        assert_eq!(&buf[..n], &sp[..]);
        // The sim's answer reaches the link.
        sim.send_to(b"answer", from).unwrap();
        let n = link.recv(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"answer");
        let at = tap.first_setpoint_from(before).expect("the setpoint noted");
        assert!(at >= before && at <= monotonic_now_ns());
        assert_eq!(tap.first_setpoint_from(at + 1), None, "only one setpoint");
    }
}

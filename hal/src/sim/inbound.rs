//! The sim's inbound decode path: MAVLink 1 and 2 frames out of UDP datagrams, with every
//! way a datagram can be bad counted (never a panic), and a rate-limited log of them.
//!
//! Frames are scanned by hand (not through a stream reader) so that a CRC error, an
//! unknown message id, a truncated frame or stray bytes are each seen and counted. Signed
//! MAVLink 2 frames are accepted without checking the signature: the sim, like ArduPilot
//! without a key, does not enforce signing.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

/// Longest datagram the sim accepts, bytes; longer ones are dropped whole and counted.
/// (A MAVLink 2 frame is at most 280 bytes; senders batch a few at most.)
pub const MAX_DATAGRAM_BYTES: usize = 2048;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const V2_HEADER: usize = 10;
const V1_HEADER: usize = 6;
const CHECKSUM: usize = 2;
const SIGNATURE: usize = 13;
const IFLAG_SIGNED: u8 = 0x01;

/// Counters of the inbound path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InboundStats {
    /// Datagrams received (before fault injection).
    pub datagrams: u64,
    /// Frames decoded into a message.
    pub frames_ok: u64,
    /// Frames whose checksum did not match.
    pub crc_errors: u64,
    /// Frames with a message id the ardupilotmega dialect does not define.
    pub unknown_ids: u64,
    /// Frames with a valid checksum whose payload did not decode (bad enum value …).
    pub malformed: u64,
    /// Frames cut off by the end of the datagram.
    pub truncated: u64,
    /// Bytes that were not part of any frame.
    pub garbage_bytes: u64,
    /// Datagrams longer than [`MAX_DATAGRAM_BYTES`].
    pub oversize: u64,
    /// Messages addressed to another system id.
    pub wrong_target: u64,
    /// MAVLink 2 frames with incompatibility flags the sim does not understand.
    pub bad_flags: u64,
    /// Datagrams dropped by fault injection (loss or freeze).
    pub dropped_by_faults: u64,
}

impl InboundStats {
    /// Sum of every error counter (for SYS_STATUS errors_comm and logs).
    pub fn errors(&self) -> u64 {
        self.crc_errors
            + self.unknown_ids
            + self.malformed
            + self.truncated
            + self.oversize
            + self.bad_flags
            + u64::from(self.garbage_bytes > 0)
    }
}

/// One decoded message with its header.
#[derive(Clone, Debug, PartialEq)]
pub struct Inbound {
    /// Sender's system id, component id and sequence number.
    pub header: MavHeader,
    /// MAVLink 1 or 2.
    pub version: MavlinkVersion,
    /// The message.
    pub message: MavMessage,
}

/// Decodes every frame of `datagram`, calling `on_message` for each good one and counting
/// the bad ones in `stats`.
pub fn decode_datagram(
    datagram: &[u8],
    stats: &mut InboundStats,
    mut on_message: impl FnMut(Inbound),
) {
    stats.datagrams += 1;
    if datagram.len() > MAX_DATAGRAM_BYTES {
        stats.oversize += 1;
        return;
    }
    let mut i = 0;
    while i < datagram.len() {
        let rest = &datagram[i..];
        let step = match rest[0] {
            STX_V2 => decode_v2(rest, stats, &mut on_message),
            STX_V1 => decode_v1(rest, stats, &mut on_message),
            _ => {
                stats.garbage_bytes += 1;
                1
            }
        };
        i += step;
    }
}

/// Decodes the MAVLink 2 frame at the start of `b`; returns how many bytes to advance.
fn decode_v2(b: &[u8], stats: &mut InboundStats, on_message: &mut impl FnMut(Inbound)) -> usize {
    if b.len() < V2_HEADER + CHECKSUM {
        stats.truncated += 1;
        return b.len();
    }
    let len = usize::from(b[1]);
    let iflags = b[2];
    if iflags & !IFLAG_SIGNED != 0 {
        stats.bad_flags += 1;
        return 1;
    }
    let frame_len = V2_HEADER
        + len
        + CHECKSUM
        + if iflags & IFLAG_SIGNED != 0 {
            SIGNATURE
        } else {
            0
        };
    if b.len() < frame_len {
        stats.truncated += 1;
        return b.len();
    }
    let id = u32::from(b[7]) | (u32::from(b[8]) << 8) | (u32::from(b[9]) << 16);
    if MavMessage::default_message_from_id(id).is_none() {
        stats.unknown_ids += 1;
        return frame_len;
    }
    let crc_at = V2_HEADER + len;
    let crc = u16::from_le_bytes([b[crc_at], b[crc_at + 1]]);
    if mavlink::calculate_crc(&b[1..crc_at], MavMessage::extra_crc(id)) != crc {
        stats.crc_errors += 1;
        return 1;
    }
    match MavMessage::parse(MavlinkVersion::V2, id, &b[V2_HEADER..crc_at]) {
        Ok(message) => {
            stats.frames_ok += 1;
            let header = MavHeader {
                system_id: u32::from(b[5]),
                component_id: b[6],
                sequence: b[4],
            };
            on_message(Inbound {
                header,
                version: MavlinkVersion::V2,
                message,
            });
        }
        Err(_) => stats.malformed += 1,
    }
    frame_len
}

/// Decodes the MAVLink 1 frame at the start of `b`; returns how many bytes to advance.
fn decode_v1(b: &[u8], stats: &mut InboundStats, on_message: &mut impl FnMut(Inbound)) -> usize {
    if b.len() < V1_HEADER + CHECKSUM {
        stats.truncated += 1;
        return b.len();
    }
    let len = usize::from(b[1]);
    let frame_len = V1_HEADER + len + CHECKSUM;
    if b.len() < frame_len {
        stats.truncated += 1;
        return b.len();
    }
    let id = u32::from(b[5]);
    if MavMessage::default_message_from_id(id).is_none() {
        stats.unknown_ids += 1;
        return frame_len;
    }
    let crc_at = V1_HEADER + len;
    let crc = u16::from_le_bytes([b[crc_at], b[crc_at + 1]]);
    if mavlink::calculate_crc(&b[1..crc_at], MavMessage::extra_crc(id)) != crc {
        stats.crc_errors += 1;
        return 1;
    }
    match MavMessage::parse(MavlinkVersion::V1, id, &b[V1_HEADER..crc_at]) {
        Ok(message) => {
            stats.frames_ok += 1;
            let header = MavHeader {
                system_id: u32::from(b[3]),
                component_id: b[4],
                sequence: b[2],
            };
            on_message(Inbound {
                header,
                version: MavlinkVersion::V1,
                message,
            });
        }
        Err(_) => stats.malformed += 1,
    }
    frame_len
}

/// Logs inbound errors at most once per interval, with the counters, so a flood of
/// garbage cannot flood the log.
#[derive(Clone, Debug)]
pub struct RateLimitedLog {
    interval_s: f64,
    last_logged_s: f64,
    last_errors: u64,
}

impl RateLimitedLog {
    /// At most one line every `interval_s` seconds.
    pub fn new(interval_s: f64) -> Self {
        RateLimitedLog {
            interval_s,
            last_logged_s: f64::NEG_INFINITY,
            last_errors: 0,
        }
    }

    /// Logs a warning if the error count grew and the interval has passed since the
    /// last line; returns whether it logged.
    pub fn maybe_log(&mut self, now_s: f64, stats: &InboundStats) -> bool {
        let errors = stats.errors() + stats.wrong_target;
        if errors == self.last_errors || now_s - self.last_logged_s < self.interval_s {
            return false;
        }
        tracing::warn!(
            new_errors = errors - self.last_errors,
            crc_errors = stats.crc_errors,
            unknown_ids = stats.unknown_ids,
            malformed = stats.malformed,
            truncated = stats.truncated,
            garbage_bytes = stats.garbage_bytes,
            oversize = stats.oversize,
            wrong_target = stats.wrong_target,
            bad_flags = stats.bad_flags,
            "bad inbound MAVLink"
        );
        self.last_errors = errors;
        self.last_logged_s = now_s;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
    use proptest::prelude::*;

    fn frame_v2(msg: &MavMessage) -> Vec<u8> {
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: 255,
                component_id: 190,
                sequence: 7,
            },
            msg,
        );
        raw.raw_bytes().to_vec()
    }

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            custom_mode: 4,
            ..apm::HEARTBEAT_DATA::DEFAULT
        })
    }

    fn decode(b: &[u8]) -> (Vec<Inbound>, InboundStats) {
        let mut stats = InboundStats::default();
        let mut out = Vec::new();
        decode_datagram(b, &mut stats, |m| out.push(m));
        (out, stats)
    }

    #[test]
    fn decodes_two_frames_in_one_datagram() {
        let mut d = frame_v2(&heartbeat());
        d.extend(frame_v2(&heartbeat()));
        let (msgs, stats) = decode(&d);
        assert_eq!(msgs.len(), 2);
        assert_eq!(stats.frames_ok, 2);
        assert_eq!(stats.errors(), 0);
        assert_eq!(msgs[0].header.system_id, 255);
        assert_eq!(msgs[0].header.component_id, 190);
        assert!(matches!(&msgs[0].message, MavMessage::HEARTBEAT(h) if h.custom_mode == 4));
    }

    #[test]
    fn counts_a_crc_error_and_still_finds_the_next_frame() {
        let mut bad = frame_v2(&heartbeat());
        let n = bad.len();
        bad[n - 1] ^= 0xFF;
        bad.extend(frame_v2(&heartbeat()));
        let (msgs, stats) = decode(&bad);
        assert_eq!(stats.crc_errors, 1);
        assert_eq!(msgs.len(), 1);
    }

    #[test]
    fn counts_unknown_ids_truncation_oversize_and_garbage() {
        let mut unknown = frame_v2(&heartbeat());
        unknown[7] = 0xFF;
        unknown[8] = 0xFF;
        unknown[9] = 0x7F;
        let (msgs, stats) = decode(&unknown);
        assert!(msgs.is_empty());
        assert_eq!(stats.unknown_ids, 1);

        let whole = frame_v2(&heartbeat());
        let (msgs, stats) = decode(&whole[..whole.len() - 3]);
        assert!(msgs.is_empty());
        assert_eq!(stats.truncated, 1);

        let (_, stats) = decode(&vec![0u8; MAX_DATAGRAM_BYTES + 1]);
        assert_eq!(stats.oversize, 1);

        let (msgs, stats) = decode(b"hello, autopilot");
        assert!(msgs.is_empty());
        assert_eq!(stats.garbage_bytes, 16);
    }

    #[test]
    fn decodes_mavlink_1() {
        let mut raw = mavlink::MAVLinkV1MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: 9,
                component_id: 1,
                sequence: 0,
            },
            &heartbeat(),
        );
        let (msgs, stats) = decode(raw.raw_bytes());
        assert_eq!(stats.frames_ok, 1);
        assert_eq!(msgs[0].version, MavlinkVersion::V1);
    }

    #[test]
    fn a_bad_enum_value_is_malformed_not_a_panic() {
        // COMMAND_LONG with command id 0xFFFF (no such MAV_CMD) and a correct checksum.
        let msg = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA::DEFAULT);
        let mut f = frame_v2(&msg);
        let len = usize::from(f[1]);
        // command is the u16 after the seven f32 params (offset 28 in the payload).
        if len >= 30 {
            f[V2_HEADER + 28] = 0xFF;
            f[V2_HEADER + 29] = 0xFF;
        } else {
            f.truncate(V2_HEADER + len);
            f.resize(V2_HEADER + 30, 0);
            f[1] = 30;
            f[V2_HEADER + 28] = 0xFF;
            f[V2_HEADER + 29] = 0xFF;
            f.extend([0, 0]);
        }
        let len = usize::from(f[1]);
        let crc = mavlink::calculate_crc(&f[1..V2_HEADER + len], MavMessage::extra_crc(76));
        f[V2_HEADER + len..V2_HEADER + len + 2].copy_from_slice(&crc.to_le_bytes());
        let (msgs, stats) = decode(&f);
        assert!(msgs.is_empty());
        assert_eq!(stats.malformed, 1, "{stats:?}");
    }

    #[test]
    fn rate_limited_log_logs_once_per_interval() {
        let mut log = RateLimitedLog::new(1.0);
        let mut stats = InboundStats {
            crc_errors: 1,
            ..InboundStats::default()
        };
        assert!(log.maybe_log(0.0, &stats));
        stats.crc_errors = 50;
        assert!(!log.maybe_log(0.5, &stats));
        assert!(log.maybe_log(1.1, &stats));
        assert!(!log.maybe_log(5.0, &stats), "nothing new to report");
    }

    proptest! {
        #[test]
        fn garbage_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..3000)) {
            let (msgs, stats) = decode(&bytes);
            prop_assert!(stats.frames_ok as usize == msgs.len());
        }

        #[test]
        fn corrupted_frames_never_panic(flip in 0usize..64, value: u8) {
            let mut f = frame_v2(&heartbeat());
            f.extend(frame_v2(&MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA::DEFAULT)));
            let i = flip % f.len();
            f[i] = value;
            let _ = decode(&f);
        }
    }
}

//! The inbound decode path on a byte stream: framing and decoding by rust-mavlink (any
//! MAVLink version, optionally checking signatures), then the link's own handling of each
//! frame (vehicle state, command acknowledgements). Shared by the property tests below and
//! the cargo-fuzz target `hal/fuzz/fuzz_targets/inbound_decode.rs`.

use crate::link::commands::Commands;
use crate::link::vehicle_state::VehicleState;
use crate::msg::VehicleStateMsg;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavlinkReader, MavlinkVersion, SigningData};

/// What one pass over a byte stream produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InboundStats {
    /// Frames decoded.
    pub frames: u64,
    /// Frames that framed but did not decode (unknown id, bad payload).
    pub errors: u64,
}

/// Decodes every frame in `data` and applies it to `state` and `commands`, as the link's
/// receive path and main loop do. Frames with bad CRCs or signatures are skipped by the
/// decoder. Never panics; ends when the bytes are used up.
pub fn decode_stream(
    data: &[u8],
    signing: Option<&SigningData>,
    state: &mut VehicleState,
    commands: &mut Commands,
) -> InboundStats {
    let mut stats = InboundStats::default();
    let mut reader = MavlinkReader::new(data);
    let mut out = VehicleStateMsg::unknown();
    // Each successful read consumes at least one frame header, so at most len/8 frames.
    for i in 0..=data.len() {
        let r = match signing {
            Some(s) => reader.read_message_signed::<MavMessage>(MavlinkVersion::V2, Some(s)),
            None => reader.read_any_message::<MavMessage>(),
        };
        let now = i as f64 * 0.01;
        match r {
            Ok((_, msg)) => {
                stats.frames += 1;
                if let MavMessage::COMMAND_ACK(ack) = &msg {
                    let _ = commands.on_ack(now, ack);
                }
                state.apply(now, &msg);
                state.fill(now, &mut out);
            }
            Err(MessageReadError::Io(_)) => break,
            Err(MessageReadError::Parse(_)) => stats.errors += 1,
        }
    }
    stats
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::commands::{CommandConfig, CommandRequest};
    use mavlink::MavHeader;
    use mavlink::dialects::ardupilotmega as apm;
    use proptest::prelude::*;

    fn frame(msg: &MavMessage) -> Vec<u8> {
        let mut v = Vec::new();
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        mavlink::write_v2_msg(&mut v, h, msg).unwrap();
        v
    }

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            custom_mode: 4,
            mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: apm::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn fresh() -> (VehicleState, Commands) {
        let mut c = Commands::new(CommandConfig::default(), 1, 1);
        c.start(0.0, 1, CommandRequest::Arm, true, &mut |_| {})
            .unwrap();
        (VehicleState::default(), c)
    }

    #[test]
    fn frames_are_found_between_garbage_and_bad_crcs_are_dropped() {
        let good = frame(&heartbeat());
        let mut bad = good.clone();
        let n = bad.len();
        bad[n - 1] ^= 0xff; // CRC
        let mut stream = vec![0x00, 0xfd, 0x13, 0x37];
        stream.extend(&bad);
        stream.extend(&good);
        stream.extend([0xfd, 0xff, 0x00]); // truncated header at the end
        let (mut s, mut c) = fresh();
        let stats = decode_stream(&stream, None, &mut s, &mut c);
        assert_eq!(stats.frames, 1);
        assert_eq!(s.custom_mode, 4);
    }

    #[test]
    fn unsigned_frames_are_rejected_when_signing_is_required() {
        let signing =
            SigningData::from_config(mavlink::SigningConfig::new([7; 32], 0, true, false));
        let (mut s, mut c) = fresh();
        let stats = decode_stream(&frame(&heartbeat()), Some(&signing), &mut s, &mut c);
        assert_eq!(stats.frames, 0);
        assert_eq!(s.heartbeat_s, None);
    }

    #[test]
    fn an_ack_in_the_stream_finishes_the_command() {
        let ack = MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
            command: apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            result: apm::MavResult::MAV_RESULT_ACCEPTED,
        });
        let (mut s, mut c) = fresh();
        decode_stream(&frame(&ack), None, &mut s, &mut c);
        assert_eq!(c.in_flight(), 0);
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(data in proptest::collection::vec(any::<u8>(), 0..2048)) {
            let (mut s, mut c) = fresh();
            let stats = decode_stream(&data, None, &mut s, &mut c);
            prop_assert!(stats.frames as usize <= data.len() / 12 + 1);
        }

        #[test]
        fn mutated_frames_never_panic(pos in 0usize..64, byte: u8, extra in proptest::collection::vec(any::<u8>(), 0..300)) {
            let mut data = frame(&heartbeat());
            let i = pos % data.len();
            data[i] = byte;
            data.extend(extra); // oversize / trailing junk
            let (mut s, mut c) = fresh();
            decode_stream(&data, None, &mut s, &mut c);
        }
    }
}

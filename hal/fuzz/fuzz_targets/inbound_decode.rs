//! Fuzz the link's inbound path: arbitrary bytes from the autopilot connection are framed
//! and decoded by rust-mavlink (any version, with and without a signing check), then
//! applied to the vehicle state and the command table exactly as the link does. Nothing
//! may panic or loop forever.
//!
//! Run: `cd hal/fuzz && cargo +nightly fuzz run inbound_decode`.
#![no_main]

use hal::link::commands::{CommandConfig, CommandRequest, Commands};
use hal::link::vehicle_state::VehicleState;
use libfuzzer_sys::fuzz_target;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavlinkReader, SigningConfig, SigningData};

fuzz_target!(|data: &[u8]| {
    let mut state = VehicleState::default();
    let mut commands = Commands::new(CommandConfig::default(), 1, 1);
    let _ = commands.start(0.0, 1, CommandRequest::Arm, true, &mut |_| {});
    let signing = SigningData::from_config(SigningConfig::new([7; 32], 0, true, false));
    for signed in [false, true] {
        let mut reader = MavlinkReader::new(data);
        // Each call consumes at least one byte or ends the stream, so this terminates.
        for i in 0..data.len() + 1 {
            let r = if signed {
                reader
                    .read_message_signed::<MavMessage>(mavlink::MavlinkVersion::V2, Some(&signing))
            } else {
                reader.read_any_message::<MavMessage>()
            };
            match r {
                Ok((_header, msg)) => {
                    let now = i as f64 * 0.01;
                    if let MavMessage::COMMAND_ACK(ack) = &msg {
                        let _ = commands.on_ack(now, ack);
                    }
                    state.apply(now, &msg);
                    let mut out = hal::msg::VehicleStateMsg::unknown();
                    state.fill(now, &mut out);
                }
                Err(mavlink::error::MessageReadError::Io(_)) => break,
                Err(_) => {}
            }
        }
    }
});

//! Fuzz the link's inbound path (`hal::link::inbound::decode_stream`): arbitrary bytes
//! from the autopilot connection are framed and decoded by rust-mavlink, unsigned and with
//! a signature check, then applied to the vehicle state and the command table exactly as
//! the link does. Nothing may panic or loop forever.
//!
//! Run: `cd hal/fuzz && cargo +nightly fuzz run inbound_decode`.
#![no_main]

use hal::link::commands::{CommandConfig, CommandRequest, Commands};
use hal::link::inbound::decode_stream;
use hal::link::vehicle_state::VehicleState;
use libfuzzer_sys::fuzz_target;
use mavlink::{SigningConfig, SigningData};

fuzz_target!(|data: &[u8]| {
    let signing = SigningData::from_config(SigningConfig::new([7; 32], 0, true, false));
    for check in [None, Some(&signing)] {
        let mut state = VehicleState::default();
        let mut commands = Commands::new(CommandConfig::default(), 1, 1);
        let _ = commands.start(0.0, 1, CommandRequest::Arm, true, &mut |_| {});
        decode_stream(data, check, &mut state, &mut commands);
    }
});

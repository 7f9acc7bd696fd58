//! Helpers shared by hal's integration tests (each test file is its own crate and takes
//! what it needs).

pub mod daemon_ports;
pub mod fake_copter;

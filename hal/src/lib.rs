//! hal: flightd's hardware abstraction — the MAVLink link to the autopilot, the simulated
//! autopilot and the iceoryx2 messages exchanged with the daemon.

pub mod frames;
pub mod link;
pub mod msg;
pub mod sim;

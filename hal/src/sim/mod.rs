//! `flightd sim`: the embedded simulated autopilot, an ArduPilot-Copter look-alike that
//! flies a rigid-body quadrotor and speaks MAVLink over UDP like ArduPilot SITL.

pub mod autopilot;
pub mod battery;
pub mod controller;
pub mod gimbal;
pub mod inbound;
pub mod physics;

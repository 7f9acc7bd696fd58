//! planner-core: the pure planning library of flightd.
//!
//! No I/O, no async, no threads it does not own. SI units everywhere (m, s, rad); planning
//! happens in a local ENU frame (x east, y north, z up) about the mission's origin.

pub mod airspace;
pub mod arclength;
pub mod chain;
pub mod dynamics;
pub mod easing;
pub mod feasibility;
pub mod flight_path;
pub mod geo;
pub mod mission;
pub mod path_stop;
pub mod plan_report;
pub mod planning;
pub mod retime;
pub mod s_curve;
pub mod scan;
pub mod shot;
pub mod spline;
pub mod time_scale;
pub mod trajectory;
pub mod transit;
pub mod vehicle;

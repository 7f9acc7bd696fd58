//! The fixture of the autopilot's unit tests: the sim's [`World`] (autopilot, controller
//! and rigid body, stepped in the sim's order by [`World::step`]) with its clock advanced
//! in fixed steps.

use crate::frames::CopterMode;
use crate::sim::physics::{BodyState, PhysicsSettings, RigidBody};
use crate::sim::world::{World, test_world};
use nalgebra::Vector3;
use planner_core::vehicle::Vehicle;

pub(super) const DT: f64 = 1.0 / 400.0;

/// A world with the vehicle at rest at the EKF origin, facing east (yaw 0), disarmed in
/// STABILIZE.
pub(super) fn bench() -> World {
    let mut w = test_world();
    w.body = RigidBody::new(
        &Vehicle::iris_plus(),
        PhysicsSettings::default(),
        BodyState::at_rest(Vector3::zeros(), 0.0),
    );
    w
}

/// [`bench`] after a GUIDED takeoff to 10 m and 10 s of flight.
pub(super) fn airborne_at_10m() -> World {
    let mut b = bench();
    b.autopilot.set_mode(CopterMode::Guided, &b.view()).unwrap();
    b.autopilot.arm(false).unwrap();
    let v = b.view();
    b.autopilot.takeoff(10.0, &v).unwrap();
    b.run(10.0);
    b
}

/// What the tests do with a world.
pub(super) trait Bench {
    /// Steps the world for `seconds` in steps of [`DT`].
    fn run(&mut self, seconds: f64);
    /// The true position, ENU, m.
    fn pos(&self) -> Vector3<f64>;
}

impl Bench for World {
    fn run(&mut self, seconds: f64) {
        let n = (seconds / DT).round() as usize;
        for _ in 0..n {
            self.step(DT);
        }
    }
    fn pos(&self) -> Vector3<f64> {
        self.body.state().position_enu_m
    }
}

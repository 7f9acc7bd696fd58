//! BRAKE and LOITER, as ArduCopter's mode_brake.cpp (ModeBrake) and mode_loiter.cpp
//! (ModeLoiter, without pilot input): both hold the point where the vehicle comes to rest,
//! planned with their own deceleration.

use super::{Autopilot, VehicleView};
use crate::sim::controller::{ControlCommand, TrackTarget};

impl Autopilot {
    /// Entering LOITER (ModeLoiter::init): the stopping point at the LOITER deceleration.
    pub(super) fn loiter_init(&mut self, view: &VehicleView) {
        self.stop_point = self.stopping_point(view, self.settings.loiter_decel_mps2)
    }

    /// Entering BRAKE (ModeBrake::init): the stopping point at the BRAKE deceleration.
    pub(super) fn brake_init(&mut self, view: &VehicleView) {
        self.stop_point = self.stopping_point(view, self.settings.brake_decel_mps2)
    }

    /// LOITER and BRAKE in flight (ModeLoiter::run, ModeBrake::run): hold the stopping
    /// point.
    pub(super) fn brake_loiter_command(&self, yaw: f64) -> ControlCommand {
        ControlCommand::Track(TrackTarget::hold(self.stop_point, yaw))
    }
}
#[cfg(test)]
mod tests {
    use super::super::GuidedTarget;
    use super::super::test_bench::{Bench, airborne_at_10m};
    use crate::frames::CopterMode;
    use nalgebra::Vector3;

    #[test]
    fn brake_stops_a_moving_vehicle_quickly() {
        let mut b = airborne_at_10m();
        let v = b.view();
        b.autopilot.set_guided_target(
            GuidedTarget {
                velocity_enu_mps: Some(Vector3::new(5.0, 0.0, 0.0)),
                ..GuidedTarget::default()
            },
            &v,
        );
        b.run(2.5);
        b.autopilot.set_mode(CopterMode::Brake, &b.view()).unwrap();
        b.run(5.0);
        assert!(b.body.state().velocity_enu_mps.norm() < 0.1);
        assert_eq!(b.autopilot.mode(), CopterMode::Brake);
    }
}

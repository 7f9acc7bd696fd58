//! RTL and LAND, as ArduCopter's mode_rtl.cpp (ModeRTL: climb to RTL_ALT, return,
//! land at home) and mode_land.cpp (ModeLand: descend at LAND_SPEED_HIGH, then
//! LAND_SPEED below LAND_ALT_LOW; without GPS a level descent).

use super::{Autopilot, VehicleView};
use crate::sim::controller::{ControlCommand, TrackTarget};
use nalgebra::{Vector2, Vector3};

/// RTL's phase (ModeRTL::SubMode).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum RtlPhase {
    Climb { z_goal: f64 },
    Return { carrot: Vector3<f64> },
    Land,
}

impl Autopilot {
    /// Entering RTL (ModeRTL::init): climb to RTL_ALT above home, or hold the present
    /// altitude if higher, over the stopping point.
    pub(super) fn rtl_init(&mut self, view: &VehicleView) {
        let p = view.position_enu_m;
        self.rtl = RtlPhase::Climb {
            z_goal: p.z.max(self.home_z_m() + self.settings.rtl_altitude_m),
        };
        self.stop_point = self.stopping_point(view, self.settings.loiter_decel_mps2);
    }

    pub(super) fn start_landing(&mut self, p: Vector3<f64>) {
        self.land_hold = p;
        self.land_carrot_z = p.z;
    }

    pub(super) fn rtl_command(
        &mut self,
        dt_s: f64,
        view: &VehicleView,
        yaw: f64,
    ) -> ControlCommand {
        let p = view.position_enu_m;
        match &mut self.rtl {
            RtlPhase::Climb { z_goal } => {
                let goal = Vector3::new(self.stop_point.x, self.stop_point.y, *z_goal);
                if (p.z - *z_goal).abs() < 0.5 {
                    self.rtl = RtlPhase::Return { carrot: goal };
                }
                ControlCommand::Track(TrackTarget::hold(goal, yaw))
            }
            RtlPhase::Return { carrot } => {
                let home = self.home_enu_m.unwrap_or_else(Vector3::zeros);
                let to_home = Vector2::new(home.x - carrot.x, home.y - carrot.y);
                let d = to_home.norm();
                let step = self.settings.rtl_speed_mps * dt_s;
                let (dir, vel) = if d > step {
                    let u = to_home / d;
                    (u * step, u * self.settings.rtl_speed_mps)
                } else {
                    (to_home, Vector2::zeros())
                };
                carrot.x += dir.x;
                carrot.y += dir.y;
                let c = *carrot;
                if d <= step && Vector2::new(p.x - home.x, p.y - home.y).norm() < 1.0 {
                    self.rtl = RtlPhase::Land;
                    self.start_landing(Vector3::new(home.x, home.y, p.z));
                }
                ControlCommand::Track(TrackTarget {
                    position_enu_m: Some(c),
                    velocity_enu_mps: Some(Vector3::new(vel.x, vel.y, 0.0)),
                    acceleration_enu_mps2: Vector3::zeros(),
                    yaw_rad: yaw,
                    yaw_rate_radps: 0.0,
                })
            }
            RtlPhase::Land => self.land_command(dt_s, yaw),
        }
    }

    pub(super) fn land_command(&mut self, dt_s: f64, yaw: f64) -> ControlCommand {
        let high = self.land_carrot_z > self.settings.land_alt_low_m;
        let rate = if high {
            self.settings.land_speed_high_mps
        } else {
            self.settings.land_speed_mps
        }
        .min(self.descent_max_mps);
        if !self.gps_ok {
            return ControlCommand::Level {
                climb_rate_mps: -rate,
                yaw_rad: yaw,
            };
        }
        self.land_carrot_z = (self.land_carrot_z - rate * dt_s).max(-1.0);
        ControlCommand::Track(TrackTarget {
            position_enu_m: Some(Vector3::new(
                self.land_hold.x,
                self.land_hold.y,
                self.land_carrot_z,
            )),
            velocity_enu_mps: Some(Vector3::new(0.0, 0.0, -rate)),
            acceleration_enu_mps2: Vector3::zeros(),
            yaw_rad: yaw,
            yaw_rate_radps: 0.0,
        })
    }
}
#[cfg(test)]
mod tests {
    use super::super::GuidedTarget;
    use super::super::test_bench::{Bench, airborne_at_10m};
    use super::*;
    use crate::frames::CopterMode;

    #[test]
    fn land_descends_and_disarms_on_touchdown() {
        let mut b = airborne_at_10m();
        b.autopilot.set_mode(CopterMode::Land, &b.view()).unwrap();
        b.run(30.0);
        assert_eq!(b.pos().z, 0.0);
        assert!(!b.autopilot.armed() && !b.autopilot.flying());
    }

    #[test]
    fn rtl_climbs_returns_and_lands_at_home() {
        let mut b = airborne_at_10m();
        let v = b.view();
        b.autopilot.set_guided_target(
            GuidedTarget {
                position_enu_m: Some(Vector3::new(20.0, 10.0, 10.0)),
                ..GuidedTarget::default()
            },
            &v,
        );
        b.run(15.0);
        b.autopilot.set_mode(CopterMode::Rtl, &b.view()).unwrap();
        let mut max_z: f64 = 0.0;
        for _ in 0..60 {
            b.run(1.0);
            max_z = max_z.max(b.pos().z);
        }
        assert!(max_z > 14.5, "climbed to RTL_ALT: {max_z}");
        assert!(b.pos().norm() < 0.5, "landed at home: {}", b.pos());
        assert!(!b.autopilot.armed());
    }
}

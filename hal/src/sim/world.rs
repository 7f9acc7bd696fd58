//! The simulated world: the rigid body, its controller and autopilot, the environment and
//! the geodetic frame of home, advanced together in fixed sim-time steps.

use super::autopilot::{Autopilot, AutopilotSettings, VehicleView};
use super::battery::BatterySettings;
use super::controller::{ControlCommand, ControlOutput, Controller, ControllerGains};
use super::physics::{BodyState, Environment, PhysicsSettings, RigidBody};
use nalgebra::Vector3;
use planner_core::geo::{Geodetic, LocalFrame};
use planner_core::vehicle::Vehicle;

/// Everything the sim integrates.
#[derive(Clone, Debug)]
pub struct World {
    /// The true rigid body.
    pub body: RigidBody,
    /// The cascaded controller.
    pub controller: Controller,
    /// The flight logic.
    pub autopilot: Autopilot,
    /// Wind.
    pub env: Environment,
    /// ENU frame about the EKF origin (on the ground at z = 0): where the autopilot was
    /// powered up and got its first fix. LOCAL_POSITION_NED and LOCAL_NED targets are
    /// about it; home is [`Autopilot::home_enu_m`].
    pub frame: LocalFrame,
    /// Sim time since start, s.
    pub time_s: f64,
    /// The last controller output.
    pub last_output: Option<ControlOutput>,
    /// The last command the autopilot gave.
    pub last_command: ControlCommand,
}

impl World {
    /// A world with `vehicle` resting at `launch`, facing north like a freshly booted SITL.
    /// The autopilot was powered up `power_up_offset_en_m` (east, north, m) away from
    /// `launch` and carried there: its EKF origin (and its home until arming) is at the
    /// power-up point, as on a vehicle switched on at the car and walked to the field.
    pub fn new(
        vehicle: &Vehicle,
        launch: Geodetic,
        battery_pct: f64,
        power_up_offset_en_m: [f64; 2],
    ) -> Result<Self, planner_core::geo::GeoError> {
        let launch_frame = LocalFrame::new(launch)?;
        let [e, n] = power_up_offset_en_m;
        let mut origin = launch_frame.to_geodetic(&Vector3::new(e, n, 0.0));
        // Flat ground: the origin at the launch point's height.
        origin.alt_m = launch.alt_m;
        let frame = LocalFrame::new(origin)?;
        let mut at = frame.to_enu(&launch);
        at.z = 0.0;
        let start = BodyState::at_rest(at, std::f64::consts::FRAC_PI_2);
        Ok(World {
            body: RigidBody::new(vehicle, PhysicsSettings::default(), start),
            controller: Controller::new(vehicle, ControllerGains::default()),
            autopilot: Autopilot::new(
                vehicle,
                AutopilotSettings::default(),
                BatterySettings::default(),
                battery_pct,
            ),
            env: Environment::default(),
            frame,
            time_s: 0.0,
            last_output: None,
            last_command: ControlCommand::MotorsOff,
        })
    }

    /// The autopilot's view of the true state.
    pub fn view(&self) -> VehicleView {
        VehicleView::of(self.body.state(), self.body.on_ground())
    }

    /// Advances by one fixed step of `dt_s` seconds.
    pub fn step(&mut self, dt_s: f64) {
        let thrust = self.body.state().motor_thrust_n.sum();
        let view = self.view();
        let cmd = self.autopilot.step(self.time_s + dt_s, dt_s, &view, thrust);
        let out = self.controller.step(dt_s, self.body.state(), &cmd);
        self.body.step(dt_s, &out.motor_thrust_n, &self.env);
        self.time_s += dt_s;
        self.last_output = Some(out);
        self.last_command = cmd;
    }

    /// Geodetic position of an ENU point (m about the EKF origin).
    pub fn to_geodetic(&self, enu: &Vector3<f64>) -> Geodetic {
        self.frame.to_geodetic(enu)
    }
}

/// Test fixture: an iris-plus at ArduPilot SITL's default home (CMAC), battery full.
#[cfg(test)]
pub(crate) fn test_world() -> World {
    World::new(
        &Vehicle::iris_plus(),
        Geodetic::new(-35.363261, 149.165230, 584.0),
        100.0,
        [0.0, 0.0],
    )
    .expect("the iris-plus preset is valid")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::CopterMode;

    #[test]
    fn a_world_takes_off_and_reports_its_geodetic_height() {
        let mut w = test_world();
        let v = w.view();
        w.autopilot.set_mode(CopterMode::Guided, &v).unwrap();
        w.autopilot.arm(false).unwrap();
        w.autopilot.takeoff(5.0, &v).unwrap();
        for _ in 0..400 * 6 {
            w.step(1.0 / 400.0);
        }
        let g = w.to_geodetic(&w.body.state().position_enu_m);
        assert!((g.alt_m - 589.0).abs() < 0.2, "{g:?}");
        assert!((w.time_s - 6.0).abs() < 1e-9);
    }

    #[test]
    fn powered_up_away_from_the_launch_point_home_moves_at_arming() {
        let launch = Geodetic::new(-35.363261, 149.165230, 584.0);
        let mut w = World::new(&Vehicle::iris_plus(), launch, 100.0, [30.0, -40.0]).unwrap();
        // The vehicle stands 50 m from the EKF origin, which is home until arming.
        let p = w.body.state().position_enu_m;
        assert!(
            (p.x + 30.0).abs() < 1e-3 && (p.y - 40.0).abs() < 1e-3,
            "{p}"
        );
        assert_eq!(w.autopilot.home_enu_m(), Some(Vector3::zeros()));
        let o = w.frame.origin();
        assert!(
            planner_core::geo::LocalFrame::new(launch)
                .unwrap()
                .to_enu(&o)
                .xy()
                .norm()
                > 49.9
        );
        w.step(1.0 / 400.0);
        assert!(w.autopilot.take_home_changed());
        let v = w.view();
        w.autopilot.set_mode(CopterMode::Guided, &v).unwrap();
        w.autopilot.arm(false).unwrap();
        let h = w.autopilot.home_enu_m().unwrap();
        assert!((h - p).norm() < 1e-6, "home {h} is the launch point {p}");
        assert!(w.autopilot.take_home_changed());
    }
}

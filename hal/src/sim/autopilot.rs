//! The flight logic of the simulated ArduCopter: modes, arming checks, GUIDED targets with
//! their type_mask semantics and the 3 s velocity/acceleration timeout, takeoff, LAND,
//! RTL, BRAKE, LOITER, the battery, the gimbal and camera triggers.
//!
//! Pure logic: [`Autopilot::step`] takes the sim time, the true vehicle state and returns
//! the [`ControlCommand`] for the controller. Everything is ENU about the EKF origin (m, s,
//! rad), as ArduCopter's own local frame: the origin is where the autopilot got its first
//! GPS fix (its power-up position), home is a separate point that moves at arming and on
//! DO_SET_HOME. The MAVLink layer converts frames before calling in.
//!
//! This file is the core (the mode switch of ArduCopter's mode.cpp, arming, failsafes,
//! the step); as in ArduCopter, each mode family has its own file in `autopilot/`:
//! `mode_guided.rs`, `mode_rtl_land.rs`, `mode_brake_loiter.rs`, with the yaw target in
//! `yaw.rs` and landing detection in `landing.rs`.

mod landing;
mod mode_brake_loiter;
mod mode_guided;
mod mode_rtl_land;
#[cfg(test)]
mod test_bench;
mod yaw;

pub use mode_guided::{GuidedTarget, LastTarget, TargetOutcome};

use super::battery::{Battery, BatterySettings};
use super::controller::ControlCommand;
use super::gimbal::{Gimbal, GimbalTarget};
use super::physics::BodyState;
use crate::frames::CopterMode;
use mode_guided::GuidedState;
use mode_rtl_land::RtlPhase;
use nalgebra::{Vector2, Vector3};
use planner_core::vehicle::Vehicle;
use yaw::YawMode;

/// Parameters of the flight logic, named after their ArduCopter counterparts.
#[derive(Clone, Debug, PartialEq)]
pub struct AutopilotSettings {
    /// GUID_TIMEOUT: a velocity or acceleration target older than this is dropped and the
    /// vehicle stops, s. Default 3.
    pub guided_timeout_s: f64,
    /// PILOT_SPEED_UP: climb rate of a takeoff, m/s. Default 2.5.
    pub takeoff_speed_mps: f64,
    /// RTL_ALT: lowest altitude an RTL returns at, m above home. Default 15.
    pub rtl_altitude_m: f64,
    /// WPNAV_SPEED: horizontal speed of an RTL, m/s. Default 5.
    pub rtl_speed_mps: f64,
    /// LAND_SPEED: final descent rate, m/s. Default 0.5.
    pub land_speed_mps: f64,
    /// LAND_SPEED_HIGH: descent rate above [`Self::land_alt_low_m`], m/s. Default 1.5.
    pub land_speed_high_mps: f64,
    /// LAND_ALT_LOW: altitude below which LAND slows to `land_speed_mps`, m. Default 10.
    pub land_alt_low_m: f64,
    /// DISARM_DELAY: armed on the ground without taking off for this long → disarm, s.
    /// Default 10.
    pub disarm_delay_s: f64,
    /// BATT_LOW: below this state of charge arming is refused and a warning sent, %.
    /// Default 15.
    pub battery_low_pct: f64,
    /// Time on the ground after which a flying vehicle counts as landed, s. Default 1.
    pub landed_detect_s: f64,
    /// Deceleration LOITER plans its stopping point with, m/s². Default 2.5.
    pub loiter_decel_mps2: f64,
    /// Deceleration BRAKE plans its stopping point with, m/s². Default 6.
    pub brake_decel_mps2: f64,
}

impl Default for AutopilotSettings {
    fn default() -> Self {
        AutopilotSettings {
            guided_timeout_s: 3.0,
            takeoff_speed_mps: 2.5,
            rtl_altitude_m: 15.0,
            rtl_speed_mps: 5.0,
            land_speed_mps: 0.5,
            land_speed_high_mps: 1.5,
            land_alt_low_m: 10.0,
            disarm_delay_s: 10.0,
            battery_low_pct: 15.0,
            landed_detect_s: 1.0,
            loiter_decel_mps2: 2.5,
            brake_decel_mps2: 6.0,
        }
    }
}

/// The part of the true state the flight logic sees (the sim's "EKF" is perfect).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleView {
    /// Position, ENU about the EKF origin, m.
    pub position_enu_m: Vector3<f64>,
    /// Velocity, ENU, m/s.
    pub velocity_enu_mps: Vector3<f64>,
    /// Heading, rad, ENU.
    pub yaw_rad: f64,
    /// Resting on the ground.
    pub on_ground: bool,
}

impl VehicleView {
    /// The view of a body state.
    pub fn of(state: &BodyState, on_ground: bool) -> Self {
        VehicleView {
            position_enu_m: state.position_enu_m,
            velocity_enu_mps: state.velocity_enu_mps,
            yaw_rad: state.yaw_rad(),
            on_ground,
        }
    }
}

/// Why a mode change was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ModeRefusal {
    /// The mode needs a position estimate and the GPS has no fix.
    #[error("mode {mode} needs a GPS fix: restore GPS or choose STABILIZE/LAND")]
    NeedsPosition {
        /// The mode asked for.
        mode: CopterMode,
    },
    /// The simulator does not implement that mode.
    #[error("mode {mode} is not simulated: use STABILIZE, GUIDED, LOITER, RTL, LAND or BRAKE")]
    NotSimulated {
        /// The mode asked for.
        mode: CopterMode,
    },
}

/// Why arming was refused (ArduPilot's pre-arm checks).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ArmRefusal {
    /// The mode does not allow arming (RTL, LAND, BRAKE).
    #[error("mode {mode} is not armable: switch to GUIDED, LOITER or STABILIZE first")]
    ModeNotArmable {
        /// The present mode.
        mode: CopterMode,
    },
    /// The mode needs a position and the GPS has no fix.
    #[error("GPS has no 3D fix, mode {mode} needs one: wait for GPS or arm in STABILIZE")]
    NoGpsFix {
        /// The present mode.
        mode: CopterMode,
    },
    /// The battery is below the low threshold.
    #[error(
        "battery at {remaining_pct:.0} % is below the {minimum_pct:.0} % needed to arm: charge or replace it"
    )]
    BatteryLow {
        /// State of charge, %.
        remaining_pct: f64,
        /// Threshold, %.
        minimum_pct: f64,
    },
}

/// Why disarming was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DisarmRefusal {
    /// Still flying: land first (or force with param2 = 21196).
    #[error("vehicle is flying: land first, or force-disarm")]
    Flying,
}

/// Why a takeoff was refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum TakeoffRefusal {
    /// Takeoff is a GUIDED command.
    #[error("takeoff needs GUIDED mode, vehicle is in {mode}")]
    NotGuided {
        /// The present mode.
        mode: CopterMode,
    },
    /// Arm first.
    #[error("vehicle is not armed: arm before takeoff")]
    NotArmed,
    /// Already in the air.
    #[error("vehicle is already flying")]
    AlreadyFlying,
    /// The altitude must be above home.
    #[error("takeoff altitude must be a finite height above home > 0 m, got {altitude_m}")]
    BadAltitude {
        /// The altitude given, m.
        altitude_m: f64,
    },
}

/// Severity of a [`Notice`], as STATUSTEXT grades it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    /// MAV_SEVERITY_INFO.
    Info,
    /// MAV_SEVERITY_WARNING.
    Warning,
    /// MAV_SEVERITY_CRITICAL.
    Critical,
}

/// Something the autopilot tells the ground (sent as STATUSTEXT).
#[derive(Clone, Debug, PartialEq)]
pub struct Notice {
    /// How serious.
    pub severity: Severity,
    /// The text (≤ 50 characters).
    pub text: String,
}

/// The simulated autopilot's flight logic.
#[derive(Clone, Debug)]
pub struct Autopilot {
    settings: AutopilotSettings,
    climb_max_mps: f64,
    descent_max_mps: f64,
    mode: CopterMode,
    armed: bool,
    flying: bool,
    armed_at_s: f64,
    takeoff_at_s: f64,
    on_ground_since_s: Option<f64>,
    guided: GuidedState,
    yaw: YawMode,
    rtl: RtlPhase,
    land_hold: Vector3<f64>,
    land_carrot_z: f64,
    stop_point: Vector3<f64>,
    battery: Battery,
    battery_warned: bool,
    gimbal: Gimbal,
    gps_ok: bool,
    triggers: u32,
    last_target: Option<LastTarget>,
    notices: Vec<Notice>,
    now_s: f64,
    /// Home, ENU about the EKF origin; `None` until the first GPS fix.
    home_enu_m: Option<Vector3<f64>>,
    /// The EKF origin is set (first GPS fix seen).
    origin_known: bool,
    /// Home (and so the origin) was set since the last [`Autopilot::take_home_changed`]:
    /// ArduPilot's AP_AHRS::set_home sends HOME_POSITION and GPS_GLOBAL_ORIGIN then.
    home_changed: bool,
    /// The vehicle's position at the last step (arming sets home there).
    position_enu_m: Vector3<f64>,
}

impl Autopilot {
    /// A disarmed autopilot in STABILIZE (ArduCopter's boot mode) for `vehicle`.
    pub fn new(
        vehicle: &Vehicle,
        settings: AutopilotSettings,
        battery: BatterySettings,
        battery_pct: f64,
    ) -> Self {
        Autopilot {
            settings,
            climb_max_mps: vehicle.climb_max_mps,
            descent_max_mps: vehicle.descent_max_mps,
            mode: CopterMode::Stabilize,
            armed: false,
            flying: false,
            armed_at_s: 0.0,
            takeoff_at_s: 0.0,
            on_ground_since_s: None,
            guided: GuidedState::Hold {
                position: Vector3::zeros(),
            },
            yaw: YawMode::Fixed(0.0),
            rtl: RtlPhase::Land,
            land_hold: Vector3::zeros(),
            land_carrot_z: 0.0,
            stop_point: Vector3::zeros(),
            battery: Battery::new(battery, battery_pct),
            battery_warned: false,
            gimbal: Gimbal::new(vehicle.gimbal_pitch_rad, 90f64.to_radians()),
            gps_ok: true,
            triggers: 0,
            last_target: None,
            notices: Vec::new(),
            now_s: 0.0,
            // Powered up at the EKF origin with a fix: origin and home set there, as
            // Copter::update_home_from_EKF does at the first fix.
            home_enu_m: Some(Vector3::zeros()),
            origin_known: true,
            home_changed: true,
            position_enu_m: Vector3::zeros(),
        }
    }

    /// Home, ENU about the EKF origin, m; `None` before the first GPS fix.
    pub fn home_enu_m(&self) -> Option<Vector3<f64>> {
        self.home_enu_m
    }

    /// Whether the EKF origin is set (GPS_GLOBAL_ORIGIN is only sent once it is).
    pub fn origin_known(&self) -> bool {
        self.origin_known
    }

    /// Height of home above the EKF origin, m (0 before home is set).
    pub fn home_z_m(&self) -> f64 {
        self.home_enu_m.map_or(0.0, |h| h.z)
    }

    /// Whether home was set since the last call (then HOME_POSITION and GPS_GLOBAL_ORIGIN
    /// are broadcast).
    pub fn take_home_changed(&mut self) -> bool {
        std::mem::take(&mut self.home_changed)
    }

    /// DO_SET_HOME / the console's `sethome`: home moves to `home_enu_m` (ENU about the
    /// EKF origin). Refused before the EKF origin is known.
    pub fn set_home(&mut self, home_enu_m: Vector3<f64>) -> bool {
        if !self.origin_known {
            return false;
        }
        self.home_enu_m = Some(home_enu_m);
        self.home_changed = true;
        true
    }

    /// Simulates a boot where the autopilot had no GPS fix yet: no EKF origin, no home.
    pub fn boot_without_fix(&mut self) {
        self.home_enu_m = None;
        self.origin_known = false;
        self.home_changed = false;
    }

    /// Flight mode now.
    pub fn mode(&self) -> CopterMode {
        self.mode
    }
    /// Motors armed.
    pub fn armed(&self) -> bool {
        self.armed
    }
    /// In the air (took off and has not landed since).
    pub fn flying(&self) -> bool {
        self.flying
    }
    /// GPS has a 3D fix.
    pub fn gps_ok(&self) -> bool {
        self.gps_ok
    }
    /// The battery.
    pub fn battery(&self) -> &Battery {
        &self.battery
    }
    /// The gimbal.
    pub fn gimbal(&self) -> &Gimbal {
        &self.gimbal
    }
    /// Camera triggers counted since start.
    pub fn triggers(&self) -> u32 {
        self.triggers
    }
    /// The last GUIDED target received.
    pub fn last_target(&self) -> Option<LastTarget> {
        self.last_target
    }
    /// Takes the notices produced since the last call.
    pub fn take_notices(&mut self) -> Vec<Notice> {
        std::mem::take(&mut self.notices)
    }

    fn notice(&mut self, severity: Severity, text: impl Into<String>) {
        let mut text = text.into();
        text.truncate(50);
        self.notices.push(Notice { severity, text });
    }

    /// Whether `mode` needs a position estimate (GPS).
    pub fn mode_needs_position(mode: CopterMode) -> bool {
        matches!(
            mode,
            CopterMode::Guided | CopterMode::Loiter | CopterMode::Rtl | CopterMode::Brake
        )
    }

    /// Changes the flight mode (GCS command, pilot switch or failsafe).
    pub fn set_mode(&mut self, mode: CopterMode, view: &VehicleView) -> Result<(), ModeRefusal> {
        if !matches!(
            mode,
            CopterMode::Stabilize
                | CopterMode::Guided
                | CopterMode::Loiter
                | CopterMode::Rtl
                | CopterMode::Land
                | CopterMode::Brake
        ) {
            return Err(ModeRefusal::NotSimulated { mode });
        }
        if Self::mode_needs_position(mode) && !self.gps_ok {
            return Err(ModeRefusal::NeedsPosition { mode });
        }
        if mode == self.mode {
            return Ok(());
        }
        self.enter(mode, view);
        Ok(())
    }

    fn enter(&mut self, mode: CopterMode, view: &VehicleView) {
        self.mode = mode;
        self.yaw = YawMode::Fixed(view.yaw_rad);
        match mode {
            CopterMode::Guided => self.guided_init(view),
            CopterMode::Loiter => self.loiter_init(view),
            CopterMode::Brake => self.brake_init(view),
            CopterMode::Rtl => self.rtl_init(view),
            CopterMode::Land => self.start_landing(view.position_enu_m),
            _ => {}
        }
    }

    /// Where the vehicle comes to rest braking at `decel` m/s² from its present velocity.
    fn stopping_point(&self, view: &VehicleView, decel: f64) -> Vector3<f64> {
        let v = view.velocity_enu_mps;
        let p = view.position_enu_m;
        let vxy = Vector2::new(v.x, v.y);
        let dxy = vxy * (vxy.norm() / (2.0 * decel));
        let dz = v.z * v.z.abs() / (2.0 * decel);
        Vector3::new(p.x + dxy.x, p.y + dxy.y, (p.z + dz).max(0.0))
    }

    /// Arms the motors after ArduPilot's pre-arm checks; `force` (param2 = 2989) skips
    /// them but not the position check: a forced arm runs `AP_Arming_Copter::
    /// mandatory_checks` ("mandatory checks that cannot be bypassed", AP_Arming_Copter.h),
    /// whose `mandatory_position_checks` refuses a mode that requires a position without
    /// one ("Need Position Estimate").
    pub fn arm(&mut self, force: bool) -> Result<(), ArmRefusal> {
        if self.armed {
            return Ok(());
        }
        if !matches!(
            self.mode,
            CopterMode::Stabilize | CopterMode::Guided | CopterMode::Loiter
        ) {
            return Err(ArmRefusal::ModeNotArmable { mode: self.mode });
        }
        if Self::mode_needs_position(self.mode) && !self.gps_ok {
            return Err(ArmRefusal::NoGpsFix { mode: self.mode });
        }
        if !force {
            let pct = self.battery.remaining_pct();
            if pct < self.settings.battery_low_pct {
                return Err(ArmRefusal::BatteryLow {
                    remaining_pct: pct,
                    minimum_pct: self.settings.battery_low_pct,
                });
            }
        }
        self.armed = true;
        self.flying = false;
        self.armed_at_s = self.now_s;
        // AP_Arming_Copter::arm: home (set, not locked) is reset to the current location.
        if self.home_enu_m.is_some() {
            self.set_home(self.position_enu_m);
        }
        self.notice(Severity::Info, "Arming motors");
        Ok(())
    }

    /// Disarms; refused in the air unless `force` (param2 = 21196).
    pub fn disarm(&mut self, force: bool) -> Result<(), DisarmRefusal> {
        if self.flying && !force {
            return Err(DisarmRefusal::Flying);
        }
        if self.armed {
            self.notice(Severity::Info, "Disarming motors");
        }
        self.armed = false;
        self.flying = false;
        Ok(())
    }

    /// GIMBAL_MANAGER_PITCHYAW / MOUNT_CONTROL: a fixed gimbal pitch, rad. AP_Mount only:
    /// the vehicle's yaw mode is left as it is (an ROI keeps the nose).
    pub fn set_gimbal_pitch(&mut self, pitch_rad: f64) {
        self.gimbal.set_target(GimbalTarget::Pitch(pitch_rad));
    }

    /// DO_DIGICAM_CONTROL / IMAGE_START_CAPTURE: one camera trigger.
    pub fn trigger_camera(&mut self) -> u32 {
        self.triggers += 1;
        self.triggers
    }

    /// Fault injection: GPS fix present or lost.
    pub fn set_gps(&mut self, ok: bool) {
        if self.gps_ok && !ok {
            self.notice(Severity::Critical, "GPS lost");
        }
        self.gps_ok = ok;
    }

    /// Fault injection: battery state of charge, %.
    pub fn set_battery_pct(&mut self, pct: f64) {
        self.battery.set_remaining_pct(pct);
        if pct >= self.settings.battery_low_pct {
            self.battery_warned = false;
        }
    }

    /// Advances the flight logic to sim time `now_s` (`dt_s` since the last step) with the
    /// true state `view` and the propellers' total thrust (for the battery); returns what
    /// the controller must do.
    pub fn step(
        &mut self,
        now_s: f64,
        dt_s: f64,
        view: &VehicleView,
        total_thrust_n: f64,
    ) -> ControlCommand {
        self.now_s = now_s;
        self.position_enu_m = view.position_enu_m;
        if self.gps_ok && !self.origin_known {
            // First fix: the EKF origin is set, home at the current location
            // (Copter::update_home_from_EKF). The sim keeps its frame's origin as the
            // EKF origin.
            self.origin_known = true;
            let p = view.position_enu_m;
            self.set_home(p);
        }
        self.battery.drain(dt_s, total_thrust_n);
        self.gimbal.step(dt_s, &view.position_enu_m);
        if self.battery.remaining_pct() < self.settings.battery_low_pct && !self.battery_warned {
            self.battery_warned = true;
            self.notice(
                Severity::Warning,
                format!("Battery low: {:.0}%", self.battery.remaining_pct()),
            );
        }
        if !self.gps_ok && self.flying && Self::mode_needs_position(self.mode) {
            self.notice(Severity::Critical, "EKF failsafe: no position, LAND");
            self.enter(CopterMode::Land, view);
        }
        self.update_yaw(dt_s, view);
        if !self.armed {
            return ControlCommand::MotorsOff;
        }
        self.detect_landing(view);
        if !self.armed {
            return ControlCommand::MotorsOff;
        }
        if !self.flying {
            if now_s - self.armed_at_s > self.settings.disarm_delay_s {
                self.armed = false;
                self.notice(Severity::Info, "Auto-disarm: not taken off");
                return ControlCommand::MotorsOff;
            }
            return ControlCommand::Idle;
        }
        let yaw = self.yaw_now(view);
        let yaw_rate = self.yaw_rate_now();
        match self.mode {
            CopterMode::Guided => self.guided_command(dt_s, view, yaw, yaw_rate),
            CopterMode::Loiter | CopterMode::Brake => self.brake_loiter_command(yaw),
            CopterMode::Rtl => self.rtl_command(dt_s, view, yaw),
            CopterMode::Land => self.land_command(dt_s, yaw),
            _ => ControlCommand::Level {
                climb_rate_mps: 0.0,
                yaw_rad: yaw,
            },
        }
    }
}
#[cfg(test)]
mod tests {
    use super::test_bench::{Bench, airborne_at_10m, bench};
    use super::*;

    #[test]
    fn disarmed_vehicle_stays_on_the_ground() {
        let mut b = bench();
        b.run(5.0);
        assert_eq!(b.pos(), Vector3::zeros());
        assert!(!b.autopilot.armed());
    }

    #[test]
    fn arming_checks_refuse_without_gps_and_with_low_battery() {
        let mut b = bench();
        b.autopilot.set_mode(CopterMode::Guided, &b.view()).unwrap();
        b.autopilot.set_gps(false);
        assert_eq!(
            b.autopilot.arm(false),
            Err(ArmRefusal::NoGpsFix {
                mode: CopterMode::Guided
            })
        );
        assert!(!b.autopilot.armed());
        // Forced too: the position check is one of ArduCopter's mandatory checks.
        assert_eq!(
            b.autopilot.arm(true),
            Err(ArmRefusal::NoGpsFix {
                mode: CopterMode::Guided
            })
        );
        assert!(!b.autopilot.armed());
        b.autopilot.set_gps(true);
        b.autopilot.set_battery_pct(10.0);
        assert!(matches!(
            b.autopilot.arm(false),
            Err(ArmRefusal::BatteryLow { .. })
        ));
        assert!(!b.autopilot.armed());
        // The battery check is not mandatory: a forced arm skips it.
        assert_eq!(b.autopilot.arm(true), Ok(()));
        assert!(b.autopilot.armed());
        b.autopilot.disarm(false).unwrap();
        b.autopilot.set_battery_pct(80.0);
        assert_eq!(b.autopilot.arm(false), Ok(()));
        assert!(b.autopilot.armed());
        // Modes that are not armable.
        let mut c = bench();
        c.autopilot.set_mode(CopterMode::Land, &c.view()).unwrap();
        assert_eq!(
            c.autopilot.arm(false),
            Err(ArmRefusal::ModeNotArmable {
                mode: CopterMode::Land
            })
        );
        // STABILIZE does not need GPS.
        let mut d = bench();
        d.autopilot.set_gps(false);
        assert_eq!(d.autopilot.arm(false), Ok(()));
    }

    #[test]
    fn gps_modes_are_refused_without_gps() {
        let mut b = bench();
        b.autopilot.set_gps(false);
        assert_eq!(
            b.autopilot.set_mode(CopterMode::Guided, &b.view()),
            Err(ModeRefusal::NeedsPosition {
                mode: CopterMode::Guided
            })
        );
        assert_eq!(b.autopilot.set_mode(CopterMode::Land, &b.view()), Ok(()));
        assert!(matches!(
            b.autopilot.set_mode(CopterMode::AltHold, &b.view()),
            Err(ModeRefusal::NotSimulated { .. })
        ));
    }

    #[test]
    fn gps_loss_in_flight_lands() {
        let mut b = airborne_at_10m();
        b.autopilot.set_gps(false);
        b.run(0.1);
        assert_eq!(b.autopilot.mode(), CopterMode::Land);
        b.run(30.0);
        assert_eq!(b.pos().z, 0.0);
        assert!(!b.autopilot.armed());
        assert!(
            b.autopilot
                .take_notices()
                .iter()
                .any(|n| n.text.contains("EKF failsafe"))
        );
    }

    #[test]
    fn auto_disarm_when_not_taking_off() {
        let mut b = bench();
        b.autopilot.arm(false).unwrap();
        b.run(9.0);
        assert!(b.autopilot.armed());
        b.run(2.0);
        assert!(!b.autopilot.armed());
    }

    #[test]
    fn battery_drains_while_flying() {
        let b = airborne_at_10m();
        let pct = b.autopilot.battery().remaining_pct();
        assert!(pct < 100.0 && pct > 98.0, "{pct}");
    }
}

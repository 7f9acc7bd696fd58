//! The flight logic of the simulated ArduCopter: modes, arming checks, GUIDED targets with
//! their type_mask semantics and the 3 s velocity/acceleration timeout, takeoff, LAND,
//! RTL, BRAKE, LOITER, the battery, the gimbal and camera triggers.
//!
//! Pure logic: [`Autopilot::step`] takes the sim time, the true vehicle state and returns
//! the [`ControlCommand`] for the controller. Everything is ENU about the EKF origin (m, s,
//! rad), as ArduCopter's own local frame: the origin is where the autopilot got its first
//! GPS fix (its power-up position), home is a separate point that moves at arming and on
//! DO_SET_HOME. The MAVLink layer converts frames before calling in.

use super::battery::{Battery, BatterySettings};
use super::controller::{ControlCommand, TrackTarget};
use super::gimbal::{Gimbal, GimbalTarget};
use super::physics::BodyState;
use crate::frames::{CopterMode, wrap_pi};
use nalgebra::{Vector2, Vector3};
use planner_core::vehicle::Vehicle;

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

/// A GUIDED target after frame conversion: ENU, the fields the type_mask left in use.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct GuidedTarget {
    /// Position, m.
    pub position_enu_m: Option<Vector3<f64>>,
    /// Velocity, m/s.
    pub velocity_enu_mps: Option<Vector3<f64>>,
    /// Acceleration, m/s².
    pub acceleration_enu_mps2: Option<Vector3<f64>>,
    /// Heading, rad, ENU.
    pub yaw_rad: Option<f64>,
    /// Heading rate, rad/s, counter-clockwise positive.
    pub yaw_rate_radps: Option<f64>,
    /// The type_mask asked for a force instead of an acceleration.
    pub force: bool,
}

/// What happened to a GUIDED target.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TargetOutcome {
    /// Flying it.
    Accepted,
    /// Not in GUIDED: ignored, as ArduPilot does.
    NotInGuided,
    /// Armed but landed (no takeoff yet): remembered, not flown, as ArduPilot does.
    Landed,
    /// Disarmed: ignored.
    NotArmed,
    /// The FORCE_SET bit is set: ArduPilot does not support force targets.
    ForceNotSupported,
    /// Position, velocity and acceleration all ignored: nothing to fly.
    NoMotionFields,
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

/// The last GUIDED target received, for inspection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LastTarget {
    /// Sim time it arrived, s.
    pub received_s: f64,
    /// The target.
    pub target: GuidedTarget,
    /// What was done with it.
    pub outcome: TargetOutcome,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum GuidedState {
    Hold {
        position: Vector3<f64>,
    },
    Takeoff {
        goal: Vector3<f64>,
        carrot_z: f64,
    },
    Position {
        position: Vector3<f64>,
        velocity: Vector3<f64>,
        acceleration: Vector3<f64>,
        updated_s: f64,
    },
    Velocity {
        velocity: Vector3<f64>,
        acceleration: Vector3<f64>,
        updated_s: f64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum YawMode {
    Fixed(f64),
    Rate { yaw: f64, rate: f64, updated_s: f64 },
    Roi { last: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum RtlPhase {
    Climb { z_goal: f64 },
    Return { carrot: Vector3<f64> },
    Land,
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

    /// A GUIDED take-off is climbing (ModeGuided::is_taking_off): EXTENDED_SYS_STATE
    /// reports MAV_LANDED_STATE_TAKEOFF.
    pub fn taking_off(&self) -> bool {
        self.mode == CopterMode::Guided
            && self.flying
            && matches!(self.guided, GuidedState::Takeoff { .. })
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
    /// The position GUIDED is holding or flying to now, when it has one (ENU, m).
    pub fn guided_position_target(&self) -> Option<Vector3<f64>> {
        match self.guided {
            GuidedState::Hold { position } | GuidedState::Position { position, .. } => {
                Some(position)
            }
            GuidedState::Takeoff { goal, .. } => Some(goal),
            GuidedState::Velocity { .. } => None,
        }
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
        let p = view.position_enu_m;
        self.mode = mode;
        self.yaw = YawMode::Fixed(view.yaw_rad);
        match mode {
            CopterMode::Guided => {
                self.guided = GuidedState::Hold {
                    position: self.stopping_point(view, self.settings.loiter_decel_mps2),
                };
            }
            CopterMode::Loiter => {
                self.stop_point = self.stopping_point(view, self.settings.loiter_decel_mps2)
            }
            CopterMode::Brake => {
                self.stop_point = self.stopping_point(view, self.settings.brake_decel_mps2)
            }
            CopterMode::Rtl => {
                self.rtl = RtlPhase::Climb {
                    z_goal: p.z.max(self.home_z_m() + self.settings.rtl_altitude_m),
                };
                self.stop_point = self.stopping_point(view, self.settings.loiter_decel_mps2);
            }
            CopterMode::Land => self.start_landing(p),
            _ => {}
        }
    }

    fn start_landing(&mut self, p: Vector3<f64>) {
        self.land_hold = p;
        self.land_carrot_z = p.z;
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

    /// Arms the motors after ArduPilot's pre-arm checks; `force` (param2 = 2989) skips them.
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
        if !force {
            if Self::mode_needs_position(self.mode) && !self.gps_ok {
                return Err(ArmRefusal::NoGpsFix { mode: self.mode });
            }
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

    /// MAV_CMD_NAV_TAKEOFF: climb to `altitude_m` above home at the takeoff speed.
    pub fn takeoff(&mut self, altitude_m: f64, view: &VehicleView) -> Result<(), TakeoffRefusal> {
        if self.mode != CopterMode::Guided {
            return Err(TakeoffRefusal::NotGuided { mode: self.mode });
        }
        if !self.armed {
            return Err(TakeoffRefusal::NotArmed);
        }
        if self.flying {
            return Err(TakeoffRefusal::AlreadyFlying);
        }
        if !altitude_m.is_finite() || altitude_m <= 0.0 {
            return Err(TakeoffRefusal::BadAltitude { altitude_m });
        }
        let p = view.position_enu_m;
        self.guided = GuidedState::Takeoff {
            goal: Vector3::new(p.x, p.y, self.home_z_m() + altitude_m),
            carrot_z: p.z,
        };
        self.flying = true;
        self.takeoff_at_s = self.now_s;
        self.on_ground_since_s = None;
        Ok(())
    }

    /// A SET_POSITION_TARGET_* after frame conversion.
    pub fn set_guided_target(&mut self, target: GuidedTarget, view: &VehicleView) -> TargetOutcome {
        let outcome = self.apply_target(&target, view);
        self.last_target = Some(LastTarget {
            received_s: self.now_s,
            target,
            outcome,
        });
        outcome
    }

    fn apply_target(&mut self, t: &GuidedTarget, view: &VehicleView) -> TargetOutcome {
        if self.mode != CopterMode::Guided {
            return TargetOutcome::NotInGuided;
        }
        if !self.armed {
            return TargetOutcome::NotArmed;
        }
        if t.force {
            return TargetOutcome::ForceNotSupported;
        }
        if t.position_enu_m.is_none()
            && t.velocity_enu_mps.is_none()
            && t.acceleration_enu_mps2.is_none()
        {
            return TargetOutcome::NoMotionFields;
        }
        if !self.flying {
            return TargetOutcome::Landed;
        }
        let now = self.now_s;
        // ModeGuided::set_yaw_state: yaw with its rate → AutoYaw ANGLE_RATE (the angle
        // advances by the rate between targets, until GUID_TIMEOUT stops it); yaw alone →
        // ANGLE_RATE with rate 0.
        match (t.yaw_rad, t.yaw_rate_radps) {
            (Some(y), Some(r)) => {
                self.yaw = YawMode::Rate {
                    yaw: wrap_pi(y),
                    rate: r,
                    updated_s: now,
                }
            }
            (Some(y), None) => self.yaw = YawMode::Fixed(wrap_pi(y)),
            (None, Some(r)) => {
                let yaw = self.yaw_now(view);
                self.yaw = YawMode::Rate {
                    yaw,
                    rate: r,
                    updated_s: now,
                }
            }
            (None, None) => {}
        }
        let acc = t.acceleration_enu_mps2.unwrap_or_else(Vector3::zeros);
        self.guided = match (t.position_enu_m, t.velocity_enu_mps) {
            (Some(p), v) => GuidedState::Position {
                position: p,
                velocity: v.unwrap_or_else(Vector3::zeros),
                acceleration: acc,
                updated_s: now,
            },
            (None, Some(v)) => GuidedState::Velocity {
                velocity: v,
                acceleration: acc,
                updated_s: now,
            },
            (None, None) => GuidedState::Velocity {
                velocity: view.velocity_enu_mps,
                acceleration: acc,
                updated_s: now,
            },
        };
        TargetOutcome::Accepted
    }

    /// An ROI: the gimbal points at `roi_enu_m`; `vehicle` (the vehicle's ROI, not one
    /// addressed to a mount) also turns the nose to it, as AutoYaw::set_roi does when the
    /// mount has no pan axis (the sim's has none). The next target with a yaw takes the
    /// yaw back (ModeGuided::set_yaw_state), as on ArduCopter.
    pub fn set_roi(&mut self, roi_enu_m: Vector3<f64>, vehicle: bool) {
        self.gimbal.set_target(GimbalTarget::Roi(roi_enu_m));
        if vehicle {
            let last = self.yaw_target();
            self.yaw = YawMode::Roi { last };
        }
    }

    /// MAV_CMD_DO_SET_ROI_NONE: a gimbal pointing at an ROI goes back to its default mode
    /// (AP_Mount_Backend::clear_roi_target: only from GPS point; a MAVLink pitch target
    /// stays); `vehicle` also ends a vehicle ROI (AutoYaw::set_roi of an empty location:
    /// its default mode; the nose holds its heading here).
    pub fn clear_roi(&mut self, view: &VehicleView, vehicle: bool) {
        if matches!(self.gimbal.target(), GimbalTarget::Roi(_)) {
            self.gimbal.set_target(GimbalTarget::Neutral);
        }
        if vehicle && matches!(self.yaw, YawMode::Roi { .. }) {
            self.yaw = YawMode::Fixed(view.yaw_rad);
        }
    }

    /// GIMBAL_MANAGER_PITCHYAW / MOUNT_CONTROL: a fixed gimbal pitch, rad. AP_Mount only:
    /// the vehicle's yaw mode is left as it is (an ROI keeps the nose).
    pub fn set_gimbal_pitch(&mut self, pitch_rad: f64) {
        self.gimbal.set_target(GimbalTarget::Pitch(pitch_rad));
    }

    /// Whether the nose is pointed at an ROI (AutoYaw ROI).
    pub fn yaw_is_roi(&self) -> bool {
        matches!(self.yaw, YawMode::Roi { .. })
    }

    /// The yaw the autopilot is steering to, rad ENU.
    pub fn yaw_target(&self) -> f64 {
        match self.yaw {
            YawMode::Fixed(y) | YawMode::Rate { yaw: y, .. } | YawMode::Roi { last: y } => y,
        }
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

    fn yaw_now(&self, view: &VehicleView) -> f64 {
        match self.yaw {
            YawMode::Fixed(y) => y,
            YawMode::Rate { yaw, .. } => yaw,
            YawMode::Roi { last } => {
                let _ = view;
                last
            }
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
        let yaw_rate = match self.yaw {
            YawMode::Rate { rate, .. } => rate,
            _ => 0.0,
        };
        match self.mode {
            CopterMode::Guided => self.guided_command(dt_s, view, yaw, yaw_rate),
            CopterMode::Loiter | CopterMode::Brake => {
                ControlCommand::Track(TrackTarget::hold(self.stop_point, yaw))
            }
            CopterMode::Rtl => self.rtl_command(dt_s, view, yaw),
            CopterMode::Land => self.land_command(dt_s, yaw),
            _ => ControlCommand::Level {
                climb_rate_mps: 0.0,
                yaw_rad: yaw,
            },
        }
    }

    fn update_yaw(&mut self, dt_s: f64, view: &VehicleView) {
        let timeout = self.settings.guided_timeout_s;
        let now = self.now_s;
        match &mut self.yaw {
            YawMode::Rate {
                yaw,
                rate,
                updated_s,
            } => {
                if now - *updated_s > timeout {
                    *rate = 0.0;
                }
                *yaw = wrap_pi(*yaw + *rate * dt_s);
            }
            YawMode::Roi { last } => {
                if let Some(roi) = self.gimbal.roi_enu_m() {
                    let d = roi - view.position_enu_m;
                    if d.x.hypot(d.y) > 1.0 {
                        *last = d.y.atan2(d.x);
                    }
                }
            }
            YawMode::Fixed(_) => {}
        }
    }

    fn detect_landing(&mut self, view: &VehicleView) {
        if !self.flying || self.now_s - self.takeoff_at_s < 2.0 {
            self.on_ground_since_s = None;
            return;
        }
        if !view.on_ground {
            self.on_ground_since_s = None;
            return;
        }
        let since = *self.on_ground_since_s.get_or_insert(self.now_s);
        if self.now_s - since >= self.settings.landed_detect_s {
            self.flying = false;
            self.on_ground_since_s = None;
            self.notice(Severity::Info, "Landed");
            if matches!(self.mode, CopterMode::Land | CopterMode::Rtl) {
                self.armed = false;
                self.notice(Severity::Info, "Disarming motors");
            } else {
                self.armed_at_s = self.now_s;
            }
        }
    }

    fn guided_command(
        &mut self,
        dt_s: f64,
        view: &VehicleView,
        yaw: f64,
        yaw_rate: f64,
    ) -> ControlCommand {
        let now = self.now_s;
        let timeout = self.settings.guided_timeout_s;
        let stop = self.stopping_point(view, self.settings.loiter_decel_mps2);
        let speed = self.settings.takeoff_speed_mps.min(self.climb_max_mps);
        let target = match &mut self.guided {
            GuidedState::Hold { position } => TrackTarget::hold(*position, yaw),
            GuidedState::Takeoff { goal, carrot_z } => {
                *carrot_z = (*carrot_z + speed * dt_s).min(goal.z);
                let climbing = *carrot_z < goal.z;
                let t = TrackTarget {
                    position_enu_m: Some(Vector3::new(goal.x, goal.y, *carrot_z)),
                    velocity_enu_mps: Some(Vector3::new(
                        0.0,
                        0.0,
                        if climbing { speed } else { 0.0 },
                    )),
                    acceleration_enu_mps2: Vector3::zeros(),
                    yaw_rad: yaw,
                    yaw_rate_radps: 0.0,
                };
                if (view.position_enu_m.z - goal.z).abs() < 0.1 {
                    self.guided = GuidedState::Hold { position: *goal };
                }
                t
            }
            GuidedState::Position {
                position,
                velocity,
                acceleration,
                updated_s,
            } => {
                if now - *updated_s > timeout {
                    *velocity = Vector3::zeros();
                    *acceleration = Vector3::zeros();
                }
                // ArduPilot advances the position target with the feed-forward between updates.
                *position += *velocity * dt_s + *acceleration * (0.5 * dt_s * dt_s);
                *velocity += *acceleration * dt_s;
                TrackTarget {
                    position_enu_m: Some(*position),
                    velocity_enu_mps: Some(*velocity),
                    acceleration_enu_mps2: *acceleration,
                    yaw_rad: yaw,
                    yaw_rate_radps: yaw_rate,
                }
            }
            GuidedState::Velocity {
                velocity,
                acceleration,
                updated_s,
            } => {
                if now - *updated_s > timeout {
                    self.guided = GuidedState::Hold { position: stop };
                    self.notice(Severity::Info, "Guided velocity target timed out: stopping");
                    TrackTarget::hold(stop, yaw)
                } else {
                    *velocity += *acceleration * dt_s;
                    let (v, a) = (self.descent_max_mps, self.climb_max_mps);
                    velocity.z = velocity.z.clamp(-v, a);
                    TrackTarget {
                        position_enu_m: None,
                        velocity_enu_mps: Some(*velocity),
                        acceleration_enu_mps2: *acceleration,
                        yaw_rad: yaw,
                        yaw_rate_radps: yaw_rate,
                    }
                }
            }
        };
        ControlCommand::Track(target)
    }

    fn rtl_command(&mut self, dt_s: f64, view: &VehicleView, yaw: f64) -> ControlCommand {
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

    fn land_command(&mut self, dt_s: f64, yaw: f64) -> ControlCommand {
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
    use super::super::controller::{Controller, ControllerGains};
    use super::super::physics::{Environment, PhysicsSettings, RigidBody};
    use super::*;

    const DT: f64 = 1.0 / 400.0;

    /// Autopilot + controller + physics with a fake clock advanced in fixed steps.
    struct Bench {
        ap: Autopilot,
        ctl: Controller,
        body: RigidBody,
        t: f64,
        thrust: f64,
    }

    impl Bench {
        fn new() -> Bench {
            let v = Vehicle::iris_plus();
            Bench {
                ap: Autopilot::new(
                    &v,
                    AutopilotSettings::default(),
                    BatterySettings::default(),
                    100.0,
                ),
                ctl: Controller::new(&v, ControllerGains::default()),
                body: RigidBody::new(
                    &v,
                    PhysicsSettings::default(),
                    BodyState::at_rest(Vector3::zeros(), 0.0),
                ),
                t: 0.0,
                thrust: 0.0,
            }
        }
        fn view(&self) -> VehicleView {
            VehicleView::of(self.body.state(), self.body.on_ground())
        }
        fn run(&mut self, seconds: f64) {
            let n = (seconds / DT).round() as usize;
            for _ in 0..n {
                self.t += DT;
                let view = self.view();
                let cmd = self.ap.step(self.t, DT, &view, self.thrust);
                let out = self.ctl.step(DT, self.body.state(), &cmd);
                self.body
                    .step(DT, &out.motor_thrust_n, &Environment::default());
                self.thrust = self.body.state().motor_thrust_n.sum();
            }
        }
        fn pos(&self) -> Vector3<f64> {
            self.body.state().position_enu_m
        }
        fn airborne_at_10m() -> Bench {
            let mut b = Bench::new();
            b.ap.set_mode(CopterMode::Guided, &b.view()).unwrap();
            b.ap.arm(false).unwrap();
            let v = b.view();
            b.ap.takeoff(10.0, &v).unwrap();
            b.run(10.0);
            b
        }
    }

    #[test]
    fn guided_takeoff_reaches_the_altitude_and_holds() {
        let b = Bench::airborne_at_10m();
        assert!(
            (b.pos() - Vector3::new(0.0, 0.0, 10.0)).norm() < 0.15,
            "{}",
            b.pos()
        );
        assert!(b.ap.flying() && b.ap.armed());
        assert_eq!(
            b.ap.guided_position_target(),
            Some(Vector3::new(0.0, 0.0, 10.0))
        );
    }

    #[test]
    fn disarmed_vehicle_stays_on_the_ground() {
        let mut b = Bench::new();
        b.run(5.0);
        assert_eq!(b.pos(), Vector3::zeros());
        assert!(!b.ap.armed());
    }

    #[test]
    fn arming_checks_refuse_without_gps_and_with_low_battery() {
        let mut b = Bench::new();
        b.ap.set_mode(CopterMode::Guided, &b.view()).unwrap();
        b.ap.set_gps(false);
        assert_eq!(
            b.ap.arm(false),
            Err(ArmRefusal::NoGpsFix {
                mode: CopterMode::Guided
            })
        );
        assert!(!b.ap.armed());
        b.ap.set_gps(true);
        b.ap.set_battery_pct(10.0);
        assert!(matches!(
            b.ap.arm(false),
            Err(ArmRefusal::BatteryLow { .. })
        ));
        assert!(!b.ap.armed());
        b.ap.set_battery_pct(80.0);
        assert_eq!(b.ap.arm(false), Ok(()));
        assert!(b.ap.armed());
        // Modes that are not armable.
        let mut c = Bench::new();
        c.ap.set_mode(CopterMode::Land, &c.view()).unwrap();
        assert_eq!(
            c.ap.arm(false),
            Err(ArmRefusal::ModeNotArmable {
                mode: CopterMode::Land
            })
        );
        // STABILIZE does not need GPS.
        let mut d = Bench::new();
        d.ap.set_gps(false);
        assert_eq!(d.ap.arm(false), Ok(()));
    }

    #[test]
    fn gps_modes_are_refused_without_gps() {
        let mut b = Bench::new();
        b.ap.set_gps(false);
        assert_eq!(
            b.ap.set_mode(CopterMode::Guided, &b.view()),
            Err(ModeRefusal::NeedsPosition {
                mode: CopterMode::Guided
            })
        );
        assert_eq!(b.ap.set_mode(CopterMode::Land, &b.view()), Ok(()));
        assert!(matches!(
            b.ap.set_mode(CopterMode::AltHold, &b.view()),
            Err(ModeRefusal::NotSimulated { .. })
        ));
    }

    #[test]
    fn takeoff_needs_guided_and_armed() {
        let mut b = Bench::new();
        let v = b.view();
        assert_eq!(
            b.ap.takeoff(10.0, &v),
            Err(TakeoffRefusal::NotGuided {
                mode: CopterMode::Stabilize
            })
        );
        b.ap.set_mode(CopterMode::Guided, &v).unwrap();
        assert_eq!(b.ap.takeoff(10.0, &v), Err(TakeoffRefusal::NotArmed));
        b.ap.arm(false).unwrap();
        assert!(matches!(
            b.ap.takeoff(-1.0, &v),
            Err(TakeoffRefusal::BadAltitude { .. })
        ));
    }

    #[test]
    fn velocity_target_times_out_after_3_s_and_the_vehicle_stops() {
        let mut b = Bench::airborne_at_10m();
        let v = b.view();
        let t = GuidedTarget {
            velocity_enu_mps: Some(Vector3::new(2.0, 0.0, 0.0)),
            ..GuidedTarget::default()
        };
        assert_eq!(b.ap.set_guided_target(t, &v), TargetOutcome::Accepted);
        b.run(2.5);
        let vx = b.body.state().velocity_enu_mps.x;
        assert!(
            (vx - 2.0).abs() < 0.2,
            "still flying the target before the timeout: vx = {vx}"
        );
        b.run(4.0);
        let s = b.body.state();
        assert!(
            s.velocity_enu_mps.norm() < 0.1,
            "stopped after the timeout: {}",
            s.velocity_enu_mps
        );
        let x_stopped = s.position_enu_m.x;
        b.run(2.0);
        assert!(
            (b.pos().x - x_stopped).abs() < 0.05,
            "holds where it stopped"
        );
        assert!(
            x_stopped > 5.0 && x_stopped < 8.5,
            "moved about 3 s × 2 m/s plus braking: {x_stopped}"
        );
    }

    #[test]
    fn position_targets_do_not_time_out_but_their_feed_forward_does() {
        let mut b = Bench::airborne_at_10m();
        let v = b.view();
        let t = GuidedTarget {
            position_enu_m: Some(Vector3::new(3.0, 4.0, 12.0)),
            velocity_enu_mps: Some(Vector3::new(0.5, 0.0, 0.0)),
            ..GuidedTarget::default()
        };
        assert_eq!(b.ap.set_guided_target(t, &v), TargetOutcome::Accepted);
        b.run(15.0);
        // Extrapolated with 0.5 m/s for 3 s, then the feed-forward is dropped and the
        // position target stays.
        let goal = Vector3::new(3.0 + 1.5, 4.0, 12.0);
        assert!((b.pos() - goal).norm() < 0.1, "{} vs {goal}", b.pos());
    }

    #[test]
    fn yaw_with_its_rate_advances_between_targets_until_the_guided_timeout() {
        // ModeGuided::set_yaw_state(use_yaw, use_yaw_rate) → AutoYaw ANGLE_RATE: the yaw
        // target moves on at the rate after the message (yaw_cd += rate · dt), and
        // posvelaccel_control_run holds it after GUID_TIMEOUT (3 s) without a target.
        let mut b = Bench::airborne_at_10m();
        let v = b.view();
        let t = GuidedTarget {
            position_enu_m: Some(b.pos()),
            yaw_rad: Some(0.0),
            yaw_rate_radps: Some(0.2),
            ..GuidedTarget::default()
        };
        assert_eq!(b.ap.set_guided_target(t, &v), TargetOutcome::Accepted);
        b.run(1.0);
        let after_1s = b.ap.yaw_target();
        assert!((after_1s - 0.2).abs() < 0.01, "yaw target {after_1s}");
        b.run(5.0);
        let held = b.ap.yaw_target();
        assert!(
            (held - 0.6).abs() < 0.02,
            "stops at GUID_TIMEOUT (3 s × 0.2 rad/s): {held}"
        );
        // Yaw alone: the angle, no rate.
        let v = b.view();
        let t = GuidedTarget {
            position_enu_m: Some(b.pos()),
            yaw_rad: Some(1.0),
            ..GuidedTarget::default()
        };
        b.ap.set_guided_target(t, &v);
        b.run(1.0);
        assert!((b.ap.yaw_target() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn type_mask_outcomes() {
        let mut b = Bench::new();
        let v = b.view();
        let t = GuidedTarget {
            position_enu_m: Some(Vector3::new(1.0, 0.0, 5.0)),
            ..GuidedTarget::default()
        };
        assert_eq!(b.ap.set_guided_target(t, &v), TargetOutcome::NotInGuided);
        b.ap.set_mode(CopterMode::Guided, &v).unwrap();
        assert_eq!(b.ap.set_guided_target(t, &v), TargetOutcome::NotArmed);
        b.ap.arm(false).unwrap();
        assert_eq!(b.ap.set_guided_target(t, &v), TargetOutcome::Landed);
        assert_eq!(
            b.ap.set_guided_target(GuidedTarget { force: true, ..t }, &v),
            TargetOutcome::ForceNotSupported
        );
        assert_eq!(
            b.ap.set_guided_target(
                GuidedTarget {
                    yaw_rad: Some(1.0),
                    ..GuidedTarget::default()
                },
                &v
            ),
            TargetOutcome::NoMotionFields
        );
        assert_eq!(
            b.ap.last_target().unwrap().outcome,
            TargetOutcome::NoMotionFields
        );
    }

    #[test]
    fn land_descends_and_disarms_on_touchdown() {
        let mut b = Bench::airborne_at_10m();
        b.ap.set_mode(CopterMode::Land, &b.view()).unwrap();
        b.run(30.0);
        assert_eq!(b.pos().z, 0.0);
        assert!(!b.ap.armed() && !b.ap.flying());
    }

    #[test]
    fn rtl_climbs_returns_and_lands_at_home() {
        let mut b = Bench::airborne_at_10m();
        let v = b.view();
        b.ap.set_guided_target(
            GuidedTarget {
                position_enu_m: Some(Vector3::new(20.0, 10.0, 10.0)),
                ..GuidedTarget::default()
            },
            &v,
        );
        b.run(15.0);
        b.ap.set_mode(CopterMode::Rtl, &b.view()).unwrap();
        let mut max_z: f64 = 0.0;
        for _ in 0..60 {
            b.run(1.0);
            max_z = max_z.max(b.pos().z);
        }
        assert!(max_z > 14.5, "climbed to RTL_ALT: {max_z}");
        assert!(b.pos().norm() < 0.5, "landed at home: {}", b.pos());
        assert!(!b.ap.armed());
    }

    #[test]
    fn brake_stops_a_moving_vehicle_quickly() {
        let mut b = Bench::airborne_at_10m();
        let v = b.view();
        b.ap.set_guided_target(
            GuidedTarget {
                velocity_enu_mps: Some(Vector3::new(5.0, 0.0, 0.0)),
                ..GuidedTarget::default()
            },
            &v,
        );
        b.run(2.5);
        b.ap.set_mode(CopterMode::Brake, &b.view()).unwrap();
        b.run(5.0);
        assert!(b.body.state().velocity_enu_mps.norm() < 0.1);
        assert_eq!(b.ap.mode(), CopterMode::Brake);
    }

    #[test]
    fn gps_loss_in_flight_lands() {
        let mut b = Bench::airborne_at_10m();
        b.ap.set_gps(false);
        b.run(0.1);
        assert_eq!(b.ap.mode(), CopterMode::Land);
        b.run(30.0);
        assert_eq!(b.pos().z, 0.0);
        assert!(!b.ap.armed());
        assert!(
            b.ap.take_notices()
                .iter()
                .any(|n| n.text.contains("EKF failsafe"))
        );
    }

    #[test]
    fn auto_disarm_when_not_taking_off() {
        let mut b = Bench::new();
        b.ap.arm(false).unwrap();
        b.run(9.0);
        assert!(b.ap.armed());
        b.run(2.0);
        assert!(!b.ap.armed());
    }

    #[test]
    fn roi_points_the_nose_and_the_gimbal() {
        let mut b = Bench::airborne_at_10m();
        b.ap.set_roi(Vector3::new(0.0, 10.0, 0.0), true);
        b.run(5.0);
        let yaw = b.body.state().yaw_rad();
        assert!(
            (wrap_pi(yaw - std::f64::consts::FRAC_PI_2)).abs() < 0.02,
            "yaw {yaw}"
        );
        assert!((b.ap.gimbal().pitch_rad() + std::f64::consts::FRAC_PI_4).abs() < 0.02);
        assert_eq!(b.ap.trigger_camera(), 1);
    }

    #[test]
    fn battery_drains_while_flying() {
        let b = Bench::airborne_at_10m();
        let pct = b.ap.battery().remaining_pct();
        assert!(pct < 100.0 && pct > 98.0, "{pct}");
    }
}

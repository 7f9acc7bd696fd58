//! The messages that cross the process boundary between the daemon and `flightd link`, on
//! iceoryx2 publish-subscribe services.
//!
//! Each message is a frozen, fixed-size `#[repr(C)]` contract with a `version` field; a
//! reader drops a message whose version it does not know. Positions are ENU (x east,
//! y north, z up) about a geodetic point the message carries (a setpoint's mission
//! origin; the vehicle state's EKF origin), so every message is self-contained.
//! docs/link.md is written from these definitions: a follower can be built from it. Times are CLOCK_MONOTONIC nanoseconds ([`monotonic_now_ns`]) so ages
//! can be measured across processes.
//!
//! | service | message | publisher | subscribers |
//! | --- | --- | --- | --- |
//! | `<instance>/setpoint` | [`Setpoint`] | the follower (daemon) | `flightd link` |
//! | `<instance>/vehicle-state` | [`VehicleStateMsg`] | `flightd link`, ≥ 20 Hz | daemon, logger, tests |
//! | `<instance>/link-command` | [`LinkCommand`] | daemon, tests | `flightd link` |

use iceoryx2::prelude::*;

/// Version of [`Setpoint`] this build writes and reads.
pub const SETPOINT_VERSION: u32 = 2;
/// Version of [`VehicleStateMsg`] this build writes and reads.
pub const VEHICLE_STATE_VERSION: u32 = 4;
/// Version of [`LinkCommand`] this build writes and reads.
pub const LINK_COMMAND_VERSION: u32 = 2;

/// The default instance name prefixed to every service name.
pub const DEFAULT_INSTANCE: &str = "flightd";

/// `<instance>/setpoint`.
pub fn setpoint_service_name(instance: &str) -> String {
    format!("{instance}/setpoint")
}

/// `<instance>/vehicle-state`.
pub fn vehicle_state_service_name(instance: &str) -> String {
    format!("{instance}/vehicle-state")
}

/// `<instance>/link-command`.
pub fn link_command_service_name(instance: &str) -> String {
    format!("{instance}/link-command")
}

/// CLOCK_MONOTONIC now, ns. Comparable between processes on the same machine.
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes into the timespec we own; CLOCK_MONOTONIC always
    // exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A geodetic point: the origin of the ENU frame a message's positions are in.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flightd::GeoOrigin")]
pub struct GeoOrigin {
    /// Latitude, degrees (WGS84).
    pub lat_deg: f64,
    /// Longitude, degrees (WGS84).
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_amsl_m: f64,
}

/// Bits of [`Setpoint::flags`].
pub mod setpoint_flags {
    /// Retired in version 2 (photos are counted by [`super::Setpoint::trigger_count`]);
    /// a setpoint with this bit is rejected.
    pub const RETIRED_CAMERA_TRIGGER: u32 = 1;
    /// Hold: the link sends a position-only target at `position_enu_m` (pause, full stop).
    pub const HOLD: u32 = 2;
    /// `look_at_enu_m` is valid: point the gimbal at it.
    pub const LOOK_AT_VALID: u32 = 4;
    /// `gimbal_pitch_rad` is valid: the gimbal pitch the plan wants.
    pub const GIMBAL_PITCH_VALID: u32 = 8;
    /// All bits this version defines.
    pub const KNOWN: u32 = HOLD | LOOK_AT_VALID | GIMBAL_PITCH_VALID;
}

/// One sample of the plan, published by the follower at its rate (50 Hz) on
/// `<instance>/setpoint`. The service takes **one** publisher: a second one fails to open.
///
/// The link forwards it only inside an engaged session ([`CommandKind::Engage`] with the
/// same `session_id`), while the autopilot is in GUIDED, airborne with its take-off
/// complete, the setpoint is fresh and within the configured limits. See docs/link.md.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flightd::Setpoint")]
pub struct Setpoint {
    /// [`SETPOINT_VERSION`].
    pub version: u32,
    /// [`setpoint_flags`] bits; unknown bits are rejected.
    pub flags: u32,
    /// Sequence number, increasing by one per published setpoint.
    pub seq: u64,
    /// CLOCK_MONOTONIC when published, ns ([`monotonic_now_ns`]). A stamp more than
    /// `future_tolerance_s` (5 ms) ahead of the link's clock is rejected.
    pub stamp_ns: u64,
    /// The session this setpoint belongs to: the `session_id` of the accepted
    /// [`CommandKind::Engage`]. Setpoints of any other session are rejected.
    pub session_id: u64,
    /// Photos asked for so far in this session (cumulative, starts at 0). Each increase
    /// by n takes n photos, so a trigger on a setpoint that a newer one superseded is
    /// not lost. Never decreases within a session.
    pub trigger_count: u64,
    /// Plan time of this sample, s.
    pub plan_time_s: f64,
    /// Geodetic origin of the ENU frame of every position below (the mission origin).
    pub origin: GeoOrigin,
    /// Target position, ENU about `origin`, m.
    pub position_enu_m: [f64; 3],
    /// Velocity feed-forward, ENU axes at `origin`, m/s.
    pub velocity_enu_mps: [f64; 3],
    /// Acceleration feed-forward, ENU axes at `origin`, m/s². Sent with local-ned only:
    /// ArduCopter ignores the acceleration of SET_POSITION_TARGET_GLOBAL_INT.
    pub acceleration_enu_mps2: [f64; 3],
    /// Yaw, rad, counter-clockwise from east.
    pub yaw_rad: f64,
    /// Yaw rate, rad/s, counter-clockwise seen from above: the yaw's feed-forward, sent
    /// with it (ArduCopter advances the yaw target at this rate until the next setpoint).
    /// Must be the derivative of `yaw_rad` (0 when not turning).
    pub yaw_rate_radps: f64,
    /// Point the camera looks at, ENU about `origin`, m (valid with `LOOK_AT_VALID`).
    pub look_at_enu_m: [f64; 3],
    /// Gimbal pitch, rad, 0 level, negative down (valid with `GIMBAL_PITCH_VALID`).
    pub gimbal_pitch_rad: f64,
}

impl Setpoint {
    /// A setpoint at rest at `position_enu_m` about `origin`, facing `yaw_rad`, in session
    /// `session_id`.
    pub fn at_rest(
        seq: u64,
        session_id: u64,
        origin: GeoOrigin,
        position_enu_m: [f64; 3],
        yaw_rad: f64,
    ) -> Self {
        Setpoint {
            version: SETPOINT_VERSION,
            flags: 0,
            seq,
            stamp_ns: monotonic_now_ns(),
            session_id,
            trigger_count: 0,
            plan_time_s: 0.0,
            origin,
            position_enu_m,
            velocity_enu_mps: [0.0; 3],
            acceleration_enu_mps2: [0.0; 3],
            yaw_rad,
            yaw_rate_radps: 0.0,
            look_at_enu_m: [0.0; 3],
            gimbal_pitch_rad: 0.0,
        }
    }

    /// Whether every bit of `flag` is set.
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag == flag
    }

    /// Checks what a reader must check before using the setpoint (the contract alone;
    /// the link's limits and session come on top).
    pub fn validate(&self) -> Result<(), SetpointError> {
        if self.version != SETPOINT_VERSION {
            return Err(SetpointError::Version {
                found: self.version,
            });
        }
        if self.flags & !setpoint_flags::KNOWN != 0 {
            return Err(SetpointError::Flags {
                seq: self.seq,
                flags: self.flags,
            });
        }
        let finite = self
            .position_enu_m
            .iter()
            .chain(&self.velocity_enu_mps)
            .chain(&self.acceleration_enu_mps2)
            .chain(&self.look_at_enu_m)
            .chain(&[
                self.yaw_rad,
                self.yaw_rate_radps,
                self.gimbal_pitch_rad,
                self.plan_time_s,
                self.origin.lat_deg,
                self.origin.lon_deg,
                self.origin.alt_amsl_m,
            ])
            .all(|v| v.is_finite());
        if !finite {
            return Err(SetpointError::NotFinite { seq: self.seq });
        }
        if !(-90.0..=90.0).contains(&self.origin.lat_deg)
            || !(-180.0..=180.0).contains(&self.origin.lon_deg)
        {
            return Err(SetpointError::Origin {
                lat_deg: self.origin.lat_deg,
                lon_deg: self.origin.lon_deg,
            });
        }
        Ok(())
    }
}

/// Why a received setpoint was rejected by [`Setpoint::validate`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetpointError {
    /// The writer speaks another version of the contract.
    #[error(
        "setpoint version {found} is not {SETPOINT_VERSION}: rebuild the publisher and the link from the same source"
    )]
    Version {
        /// Version found in the message.
        found: u32,
    },
    /// Flag bits this version does not define (bit 0, the retired camera trigger, too).
    #[error(
        "setpoint {seq} has unknown flag bits {flags:#x} (known: {:#x}; photos are counted by trigger_count)",
        setpoint_flags::KNOWN
    )]
    Flags {
        /// Sequence number of the rejected setpoint.
        seq: u64,
        /// The flags given.
        flags: u32,
    },
    /// A NaN or infinity in a numeric field.
    #[error("setpoint {seq} has a NaN or infinite field: the follower must publish finite values")]
    NotFinite {
        /// Sequence number of the rejected setpoint.
        seq: u64,
    },
    /// Origin outside the valid latitude/longitude ranges.
    #[error("setpoint origin lat {lat_deg}° lon {lon_deg}° is out of range (lat ±90°, lon ±180°)")]
    Origin {
        /// Latitude given, degrees.
        lat_deg: f64,
        /// Longitude given, degrees.
        lon_deg: f64,
    },
}

/// Why the link rejected a setpoint ([`VehicleStateMsg::last_reject_reason`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RejectReason {
    /// No setpoint rejected yet.
    None = 0,
    /// Another [`SETPOINT_VERSION`].
    Version = 1,
    /// Unknown flag bits.
    Flags = 2,
    /// A NaN or infinite field.
    NotFinite = 3,
    /// Origin latitude/longitude out of range.
    Origin = 4,
    /// Stamped more than `future_tolerance_s` ahead of the link's CLOCK_MONOTONIC.
    FutureStamp = 5,
    /// No session is engaged, or the setpoint's `session_id` is not the engaged one.
    NotEngaged = 6,
    /// The first setpoint of the session is farther than `engage_max_distance_m` from
    /// the vehicle.
    FarFirstSetpoint = 7,
    /// Velocity feed-forward faster than `max_speed_mps`.
    Speed = 8,
    /// Acceleration feed-forward above `max_acceleration_mps2`.
    Acceleration = 9,
    /// Position below `min_altitude_m` above home.
    AltitudeFloor = 10,
    /// The setpoint cannot be converted (EKF origin or home not known, invalid origin).
    Frame = 11,
    /// `trigger_count` went down within the session.
    TriggerCount = 12,
    /// Yaw-rate feed-forward above `max_yaw_rate_radps`.
    YawRate = 13,
}

impl RejectReason {
    /// Every reason.
    pub const ALL: [RejectReason; 14] = [
        RejectReason::None,
        RejectReason::Version,
        RejectReason::Flags,
        RejectReason::NotFinite,
        RejectReason::Origin,
        RejectReason::FutureStamp,
        RejectReason::NotEngaged,
        RejectReason::FarFirstSetpoint,
        RejectReason::Speed,
        RejectReason::Acceleration,
        RejectReason::AltitudeFloor,
        RejectReason::Frame,
        RejectReason::TriggerCount,
        RejectReason::YawRate,
    ];

    /// From the wire number, `None` if unknown.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u32 == v)
    }

    /// The reason of a [`SetpointError`].
    pub fn of(e: &SetpointError) -> Self {
        match e {
            SetpointError::Version { .. } => RejectReason::Version,
            SetpointError::Flags { .. } => RejectReason::Flags,
            SetpointError::NotFinite { .. } => RejectReason::NotFinite,
            SetpointError::Origin { .. } => RejectReason::Origin,
        }
    }
}

/// What the link is doing about setpoints ([`VehicleStateMsg::safety_state`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum SafetyState {
    /// No session engaged (or after a completed brake/loiter/release): the link sends no
    /// setpoint.
    Idle = 0,
    /// Fresh setpoints of the engaged session are forwarded to the autopilot.
    Streaming = 1,
    /// The last setpoint is older than 250 ms (or the EKF origin changed): a position hold
    /// at the vehicle's position was sent instead of repeating it.
    HoldStale = 2,
    /// No setpoint for 1 s, no fresh position for a hold, a send failure, or BrakeNow:
    /// BRAKE was commanded.
    Brake = 3,
    /// After BRAKE: LOITER was commanded; the session is over.
    Loiter = 4,
    /// The pilot (or anyone but the link) changed the mode away from GUIDED: the link
    /// stopped sending at once; the daemon must engage again.
    PilotOverride = 5,
    /// The follower asked for a hold (setpoint flag HOLD).
    HoldRequested = 6,
    /// A session is engaged; no setpoint of it has been forwarded yet.
    Engaged = 7,
}

impl SafetyState {
    /// Every state.
    pub const ALL: [SafetyState; 8] = [
        SafetyState::Idle,
        SafetyState::Streaming,
        SafetyState::HoldStale,
        SafetyState::Brake,
        SafetyState::Loiter,
        SafetyState::PilotOverride,
        SafetyState::HoldRequested,
        SafetyState::Engaged,
    ];

    /// From the wire number, `None` if unknown.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u32 == v)
    }

    /// Lower-case name for logs and JSON.
    pub const fn name(self) -> &'static str {
        match self {
            SafetyState::Idle => "idle",
            SafetyState::Streaming => "streaming",
            SafetyState::HoldStale => "hold-stale",
            SafetyState::Brake => "brake",
            SafetyState::Loiter => "loiter",
            SafetyState::PilotOverride => "pilot-override",
            SafetyState::HoldRequested => "hold-requested",
            SafetyState::Engaged => "engaged",
        }
    }
}

/// State of the autopilot connection ([`VehicleStateMsg::link_status`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum LinkStatus {
    /// No autopilot heartbeat has been seen yet.
    Connecting = 0,
    /// Autopilot heartbeats arrive.
    Connected = 1,
    /// No autopilot heartbeat for 2 s; the link keeps retrying.
    LinkLost = 2,
}

impl LinkStatus {
    /// From the wire number, `None` if unknown.
    pub fn from_u32(v: u32) -> Option<Self> {
        [
            LinkStatus::Connecting,
            LinkStatus::Connected,
            LinkStatus::LinkLost,
        ]
        .into_iter()
        .find(|s| *s as u32 == v)
    }
}

/// Age value of a field that was never received, s.
pub const NEVER_S: f64 = f64::INFINITY;

/// MAV_LANDED_STATE numbers of [`VehicleStateMsg::landed_state`].
pub mod landed_state {
    /// MAV_LANDED_STATE_UNDEFINED (also: EXTENDED_SYS_STATE never received).
    pub const UNDEFINED: u32 = 0;
    /// MAV_LANDED_STATE_ON_GROUND.
    pub const ON_GROUND: u32 = 1;
    /// MAV_LANDED_STATE_IN_AIR.
    pub const IN_AIR: u32 = 2;
    /// MAV_LANDED_STATE_TAKEOFF: ArduCopter is climbing in a NAV_TAKEOFF.
    pub const TAKEOFF: u32 = 3;
    /// MAV_LANDED_STATE_LANDING.
    pub const LANDING: u32 = 4;
}

/// Bits of [`VehicleStateMsg::failsafe_flags`]: what the autopilot's own telemetry says is
/// wrong.
pub mod failsafe_flags {
    /// HEARTBEAT system_status is MAV_STATE_CRITICAL (ArduPilot: a failsafe is active).
    pub const SYSTEM_CRITICAL: u32 = 1;
    /// HEARTBEAT system_status is MAV_STATE_EMERGENCY.
    pub const SYSTEM_EMERGENCY: u32 = 2;
    /// EKF_STATUS_REPORT lacks an absolute horizontal position (EKF_POS_HORIZ_ABS).
    pub const EKF_NO_POSITION: u32 = 4;
    /// GPS_RAW_INT has no 3-D fix.
    pub const GPS_NO_FIX: u32 = 8;
}

/// One command's outcome in [`VehicleStateMsg::recent_commands`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flightd::CommandReport")]
pub struct CommandReport {
    /// The caller's [`LinkCommand::id`] (0: an empty slot).
    pub id: u64,
    /// [`CommandKind`] as u32 (0 for an empty slot or an unknown kind).
    pub kind: u32,
    /// [`CommandOutcome`] as u32.
    pub outcome: u32,
    /// The autopilot's MAV_RESULT (0 accepted, 1 temporarily rejected, 2 denied,
    /// 3 unsupported, 4 failed, 5 in progress …); [`NO_MAV_RESULT`] when it did not
    /// answer or the command needed no MAVLink command.
    pub mav_result: u32,
    /// [`RefusalReason`] as u32 when `outcome` is Refused, else 0.
    pub refusal: u32,
}

/// [`CommandReport::mav_result`] when there is none.
pub const NO_MAV_RESULT: u32 = u32::MAX;

/// How many command outcomes [`VehicleStateMsg::recent_commands`] keeps.
pub const RECENT_COMMANDS: usize = 8;

/// The vehicle as the link knows it, published on `<instance>/vehicle-state` at ≥ 20 Hz
/// (history 1: a new subscriber gets the latest at once).
///
/// Every group of fields has its age (time since the autopilot last sent it, s;
/// [`NEVER_S`] if never). **The daemon must watch the age of this message itself**
/// (`stamp_ns` against its own CLOCK_MONOTONIC): the link publishes at ≥ 20 Hz whatever
/// the autopilot does, so a state older than 0.2 s means the link is not running.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flightd::VehicleStateMsg")]
pub struct VehicleStateMsg {
    /// [`VEHICLE_STATE_VERSION`].
    pub version: u32,
    /// [`LinkStatus`] as u32.
    pub link_status: u32,
    /// [`SafetyState`] as u32.
    pub safety_state: u32,
    /// ArduCopter custom mode number of the last autopilot heartbeat.
    pub custom_mode: u32,
    /// 1 when the autopilot reports armed, else 0.
    pub armed: u32,
    /// MAV_STATE of the last autopilot heartbeat.
    pub system_status: u32,
    /// CLOCK_MONOTONIC when published, ns.
    pub stamp_ns: u64,
    /// Sequence number of this message.
    pub seq: u64,
    /// Age of the last autopilot HEARTBEAT, s.
    pub heartbeat_age_s: f64,
    /// Home from HOME_POSITION (altitude AMSL): relative altitudes are above it. It moves
    /// at arming and on DO_SET_HOME; it is **not** the origin of `position_enu_m`.
    pub home: GeoOrigin,
    /// Age of HOME_POSITION, s.
    pub home_age_s: f64,
    /// The EKF origin from GPS_GLOBAL_ORIGIN (altitude AMSL): `position_enu_m`,
    /// `velocity_enu_mps` and `target_position_enu_m` are about it.
    pub ekf_origin: GeoOrigin,
    /// Age of GPS_GLOBAL_ORIGIN, s ([`NEVER_S`] until the autopilot answered; the link
    /// streams nothing before).
    pub ekf_origin_age_s: f64,
    /// Global position from GLOBAL_POSITION_INT (altitude AMSL).
    pub position_global: GeoOrigin,
    /// Altitude above home from GLOBAL_POSITION_INT, m.
    pub relative_alt_m: f64,
    /// Age of GLOBAL_POSITION_INT, s.
    pub global_position_age_s: f64,
    /// Position about `ekf_origin`, ENU, m (from LOCAL_POSITION_NED).
    pub position_enu_m: [f64; 3],
    /// Velocity, ENU, m/s (from LOCAL_POSITION_NED).
    pub velocity_enu_mps: [f64; 3],
    /// Age of LOCAL_POSITION_NED, s.
    pub local_position_age_s: f64,
    /// Roll, pitch (rad, NED body convention as ATTITUDE sends) and yaw (rad, ENU:
    /// counter-clockwise from east).
    pub attitude_rpy_rad: [f64; 3],
    /// Attitude as a unit quaternion w, x, y, z: the rotation from body FRD to NED axes
    /// (ATTITUDE's roll, pitch, yaw composed as yaw · pitch · roll).
    pub attitude_q_wxyz: [f64; 4],
    /// Body rates from ATTITUDE (roll, pitch, yaw rate in FRD body axes), rad/s.
    pub body_rates_radps: [f64; 3],
    /// Age of ATTITUDE, s.
    pub attitude_age_s: f64,
    /// The position the autopilot tracks now (POSITION_TARGET_LOCAL_NED), ENU about
    /// `ekf_origin`, m.
    pub target_position_enu_m: [f64; 3],
    /// The velocity the autopilot tracks now (POSITION_TARGET_LOCAL_NED), ENU, m/s.
    pub target_velocity_enu_mps: [f64; 3],
    /// Age of POSITION_TARGET_LOCAL_NED, s (ArduCopter sends it in GUIDED only).
    pub target_age_s: f64,
    /// Gimbal pitch from MOUNT_STATUS, rad (0 level, negative down).
    pub gimbal_pitch_rad: f64,
    /// Gimbal yaw from MOUNT_STATUS, rad, relative to the vehicle's nose, positive
    /// clockwise seen from above (as ArduPilot reports it).
    pub gimbal_yaw_rad: f64,
    /// Age of MOUNT_STATUS, s.
    pub gimbal_age_s: f64,
    /// Pack voltage, V (SYS_STATUS voltage_battery, or the sum of BATTERY_STATUS cells
    /// of battery 0 when SYS_STATUS has none).
    pub battery_voltage_v: f64,
    /// Battery remaining, % (negative when the autopilot does not know).
    pub battery_remaining_pct: f64,
    /// Age of SYS_STATUS / BATTERY_STATUS, s.
    pub battery_age_s: f64,
    /// GPS fix type (GPS_FIX_TYPE) from GPS_RAW_INT.
    pub gps_fix_type: u32,
    /// Satellites visible from GPS_RAW_INT (255 unknown).
    pub gps_satellites: u32,
    /// Age of GPS_RAW_INT, s.
    pub gps_age_s: f64,
    /// EKF_STATUS_REPORT flags.
    pub ekf_flags: u32,
    /// MAV_LANDED_STATE from EXTENDED_SYS_STATE ([`landed_state`]).
    pub landed_state: u32,
    /// Age of EXTENDED_SYS_STATE, s.
    pub landed_state_age_s: f64,
    /// Age of EKF_STATUS_REPORT, s.
    pub ekf_age_s: f64,
    /// 1 once the vehicle is airborne with its take-off finished (`landed_state` IN_AIR
    /// from a fresh EXTENDED_SYS_STATE), else 0. Setpoints are forwarded only then.
    pub takeoff_complete: u32,
    /// [`failsafe_flags`] bits.
    pub failsafe_flags: u32,
    /// The last STATUSTEXT, UTF-8, NUL-padded (50 bytes used).
    pub statustext: [u8; 56],
    /// MAV_SEVERITY of the last STATUSTEXT (0 emergency … 7 debug).
    pub statustext_severity: u32,
    /// STATUSTEXT messages received.
    pub statustext_count: u32,
    /// Age of the last STATUSTEXT, s.
    pub statustext_age_s: f64,
    /// The engaged session ([`CommandKind::Engage`]), 0 when none.
    pub session_id: u64,
    /// Sequence number of the last setpoint received (valid or not).
    pub last_setpoint_seq: u64,
    /// Age of the last accepted setpoint: now − the earlier of its stamp and its
    /// receive time, s.
    pub setpoint_age_s: f64,
    /// Setpoints forwarded to the autopilot.
    pub setpoints_sent: u64,
    /// Setpoints rejected (any [`RejectReason`]).
    pub setpoints_rejected: u64,
    /// Setpoints rejected because stamped in the future.
    pub future_stamps: u64,
    /// [`RejectReason`] of the last rejected setpoint, as u32.
    pub last_reject_reason: u32,
    /// `udpin` only: datagrams ignored because they did not come from the pinned
    /// autopilot address (or, before the pin, held no frame that may pin it). Saturates.
    pub foreign_datagrams: u32,
    /// Hold targets sent because setpoints went stale or the origin changed (events).
    pub stale_holds: u64,
    /// Times the pilot took over (mode away from GUIDED).
    pub pilot_overrides: u64,
    /// Times the autopilot link was lost.
    pub link_losses: u64,
    /// Times BRAKE was commanded by the link.
    pub brakes: u64,
    /// Photos asked for (sum of `trigger_count` increases).
    pub captures_requested: u64,
    /// Capture commands the autopilot acknowledged with MAV_RESULT_ACCEPTED.
    pub captures_taken: u64,
    /// Capture commands refused or unanswered.
    pub captures_failed: u64,
    /// MAVLink frames received and accepted.
    pub rx_frames: u64,
    /// Inbound frames rejected (malformed, unknown id, wrong system or component).
    pub rx_errors: u64,
    /// Inbound frames dropped because the main loop's queue was full.
    pub rx_dropped: u64,
    /// MAVLink sends that failed (socket errors, no connection).
    pub tx_errors: u64,
    /// Id of the last [`LinkCommand`] finished or refused.
    pub last_command_id: u64,
    /// [`CommandOutcome`] of it, as u32.
    pub last_command_outcome: u32,
    /// Padding, always 0.
    pub reserved1: u32,
    /// The last [`RECENT_COMMANDS`] command outcomes, newest first (pending ones
    /// included, updated when they finish).
    pub recent_commands: [CommandReport; RECENT_COMMANDS],
}

impl VehicleStateMsg {
    /// A message with nothing known yet: every age [`NEVER_S`].
    pub fn unknown() -> Self {
        VehicleStateMsg {
            version: VEHICLE_STATE_VERSION,
            link_status: LinkStatus::Connecting as u32,
            safety_state: SafetyState::Idle as u32,
            custom_mode: 0,
            armed: 0,
            system_status: 0,
            stamp_ns: 0,
            seq: 0,
            heartbeat_age_s: NEVER_S,
            home: GeoOrigin::default(),
            home_age_s: NEVER_S,
            ekf_origin: GeoOrigin::default(),
            ekf_origin_age_s: NEVER_S,
            position_global: GeoOrigin::default(),
            relative_alt_m: 0.0,
            global_position_age_s: NEVER_S,
            position_enu_m: [0.0; 3],
            velocity_enu_mps: [0.0; 3],
            local_position_age_s: NEVER_S,
            attitude_rpy_rad: [0.0; 3],
            attitude_q_wxyz: [1.0, 0.0, 0.0, 0.0],
            body_rates_radps: [0.0; 3],
            attitude_age_s: NEVER_S,
            target_position_enu_m: [0.0; 3],
            target_velocity_enu_mps: [0.0; 3],
            target_age_s: NEVER_S,
            gimbal_pitch_rad: 0.0,
            gimbal_yaw_rad: 0.0,
            gimbal_age_s: NEVER_S,
            battery_voltage_v: 0.0,
            battery_remaining_pct: -1.0,
            battery_age_s: NEVER_S,
            gps_fix_type: 0,
            gps_satellites: 255,
            gps_age_s: NEVER_S,
            ekf_flags: 0,
            landed_state: landed_state::UNDEFINED,
            landed_state_age_s: NEVER_S,
            ekf_age_s: NEVER_S,
            takeoff_complete: 0,
            failsafe_flags: 0,
            statustext: [0; 56],
            statustext_severity: 0,
            statustext_count: 0,
            statustext_age_s: NEVER_S,
            session_id: 0,
            last_setpoint_seq: 0,
            setpoint_age_s: NEVER_S,
            setpoints_sent: 0,
            setpoints_rejected: 0,
            future_stamps: 0,
            last_reject_reason: RejectReason::None as u32,
            foreign_datagrams: 0,
            stale_holds: 0,
            pilot_overrides: 0,
            link_losses: 0,
            brakes: 0,
            captures_requested: 0,
            captures_taken: 0,
            captures_failed: 0,
            rx_frames: 0,
            rx_errors: 0,
            rx_dropped: 0,
            tx_errors: 0,
            last_command_id: 0,
            last_command_outcome: CommandOutcome::None as u32,
            reserved1: 0,
            recent_commands: [CommandReport::default(); RECENT_COMMANDS],
        }
    }

    /// [`Self::link_status`] decoded.
    pub fn link(&self) -> Option<LinkStatus> {
        LinkStatus::from_u32(self.link_status)
    }

    /// [`Self::safety_state`] decoded.
    pub fn safety(&self) -> Option<SafetyState> {
        SafetyState::from_u32(self.safety_state)
    }

    /// [`Self::last_command_outcome`] decoded.
    pub fn command_outcome(&self) -> Option<CommandOutcome> {
        CommandOutcome::from_u32(self.last_command_outcome)
    }

    /// The report of command `id` among [`Self::recent_commands`], if still there.
    pub fn command(&self, id: u64) -> Option<CommandReport> {
        self.recent_commands
            .iter()
            .find(|r| r.id == id && id != 0)
            .copied()
    }

    /// [`Self::statustext`] up to its first NUL (lossy UTF-8).
    pub fn statustext(&self) -> String {
        let n = self
            .statustext
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(self.statustext.len());
        String::from_utf8_lossy(&self.statustext[..n]).into_owned()
    }

    /// Records a command outcome: updates the report of `id` if present, else pushes a
    /// new one at the front (the oldest falls off). Also sets `last_command_*`.
    pub fn record_command(&mut self, report: CommandReport) {
        if report.id == 0 {
            return;
        }
        self.last_command_id = report.id;
        self.last_command_outcome = report.outcome;
        if let Some(r) = self.recent_commands.iter_mut().find(|r| r.id == report.id) {
            *r = report;
            return;
        }
        self.recent_commands.copy_within(0..RECENT_COMMANDS - 1, 1);
        self.recent_commands[0] = report;
    }
}

/// What a [`LinkCommand`] asks the link to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandKind {
    /// Change flight mode to [`LinkCommand::custom_mode`]: only GUIDED, LOITER, BRAKE,
    /// RTL, SMART_RTL or LAND, and none during a brake or a pilot override.
    SetMode = 1,
    /// Arm the motors.
    Arm = 2,
    /// Take off to [`LinkCommand::altitude_m`] above home (GUIDED, armed).
    Takeoff = 3,
    /// Disarm; refused unless the vehicle is on the ground.
    Disarm = 4,
    /// Start session [`LinkCommand::session_id`] (≠ 0): from now on setpoints of that
    /// session are forwarded. Accepted only in GUIDED (fresh heartbeat), armed, take-off
    /// complete, EKF origin known, and not stopping or braking.
    Engage = 5,
    /// End session [`LinkCommand::session_id`]: nothing more is forwarded; the vehicle is
    /// left as [`LinkCommand::release_end`] says and the ROI is cleared.
    Release = 6,
    /// BRAKE now (the session ends), then LOITER once stopped, as the stale rule does.
    BrakeNow = 7,
}

impl CommandKind {
    /// Every kind.
    pub const ALL: [CommandKind; 7] = [
        CommandKind::SetMode,
        CommandKind::Arm,
        CommandKind::Takeoff,
        CommandKind::Disarm,
        CommandKind::Engage,
        CommandKind::Release,
        CommandKind::BrakeNow,
    ];

    /// From the wire number, `None` if unknown.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u32 == v)
    }
}

/// How [`CommandKind::Release`] leaves the vehicle ([`LinkCommand::release_end`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ReleaseEnd {
    /// Stay in GUIDED, holding where the vehicle is (a position-only target there).
    HoldInGuided = 0,
    /// Hand over to LOITER (MAV_CMD_DO_SET_MODE; its ACK is the command's outcome).
    Loiter = 1,
}

impl ReleaseEnd {
    /// From the wire number, `None` if unknown.
    pub fn from_u32(v: u32) -> Option<Self> {
        [ReleaseEnd::HoldInGuided, ReleaseEnd::Loiter]
            .into_iter()
            .find(|s| *s as u32 == v)
    }
}

/// How a command ended ([`CommandReport::outcome`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandOutcome {
    /// No command executed yet.
    None = 0,
    /// Done: the autopilot acknowledged with MAV_RESULT_ACCEPTED, or (engage, a release
    /// that holds) the link did it.
    Accepted = 1,
    /// The autopilot answered with another MAV_RESULT (in `mav_result`).
    Rejected = 2,
    /// No COMMAND_ACK after every retry.
    TimedOut = 3,
    /// The link refused to send it (reason in [`CommandReport::refusal`]).
    Refused = 4,
    /// Still waiting for the acknowledgement.
    Pending = 5,
    /// A mode command stopped waiting because the heartbeat showed another mode chosen
    /// by someone else (the pilot): the link never retries over the pilot.
    Superseded = 6,
}

impl CommandOutcome {
    /// From the wire number, `None` if unknown.
    pub fn from_u32(v: u32) -> Option<Self> {
        [
            CommandOutcome::None,
            CommandOutcome::Accepted,
            CommandOutcome::Rejected,
            CommandOutcome::TimedOut,
            CommandOutcome::Refused,
            CommandOutcome::Pending,
            CommandOutcome::Superseded,
        ]
        .into_iter()
        .find(|s| *s as u32 == v)
    }
}

/// Why the link refused a command ([`CommandReport::refusal`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RefusalReason {
    /// Not refused.
    None = 0,
    /// [`LinkCommand::version`] is not [`LINK_COMMAND_VERSION`].
    Version = 1,
    /// Unknown [`LinkCommand::kind`] or release end.
    UnknownKind = 2,
    /// A mode the daemon may not ask for (only GUIDED, LOITER, BRAKE, RTL, SMART_RTL,
    /// LAND), or an unknown mode number.
    ModeNotAllowed = 3,
    /// The link is braking or the pilot has the vehicle: no mode command now.
    BrakeOrOverride = 4,
    /// The link is stopping (SIGTERM).
    Stopping = 5,
    /// Disarm while flying.
    Flying = 6,
    /// Take-off altitude outside 0.5..=500 m.
    Altitude = 7,
    /// Too many commands waiting for an ACK.
    Busy = 8,
    /// Engage: not in GUIDED from a fresh heartbeat.
    NotGuided = 9,
    /// Engage: not armed, or the take-off is not complete (EXTENDED_SYS_STATE not IN_AIR).
    NotAirborne = 10,
    /// Engage: EKF origin (or home for global-int) not known.
    NoFrame = 11,
    /// Engage with session 0, or release of a session that is not engaged.
    Session = 12,
}

impl RefusalReason {
    /// From the wire number, `None` if unknown.
    pub fn from_u32(v: u32) -> Option<Self> {
        [
            RefusalReason::None,
            RefusalReason::Version,
            RefusalReason::UnknownKind,
            RefusalReason::ModeNotAllowed,
            RefusalReason::BrakeOrOverride,
            RefusalReason::Stopping,
            RefusalReason::Flying,
            RefusalReason::Altitude,
            RefusalReason::Busy,
            RefusalReason::NotGuided,
            RefusalReason::NotAirborne,
            RefusalReason::NoFrame,
            RefusalReason::Session,
        ]
        .into_iter()
        .find(|s| *s as u32 == v)
    }
}

/// A command for the link, on `<instance>/link-command`. Its outcome is published in
/// [`VehicleStateMsg::recent_commands`] under `id` (every command gets one, also one of
/// another version, as far as its `id` can be read).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flightd::LinkCommand")]
pub struct LinkCommand {
    /// [`LINK_COMMAND_VERSION`].
    pub version: u32,
    /// [`CommandKind`] as u32.
    pub kind: u32,
    /// Caller-chosen id (≠ 0), reported back in [`VehicleStateMsg::recent_commands`].
    pub id: u64,
    /// Session of `Engage` / `Release` (≠ 0).
    pub session_id: u64,
    /// ArduCopter custom mode for `SetMode`.
    pub custom_mode: u32,
    /// [`ReleaseEnd`] as u32 for `Release`.
    pub release_end: u32,
    /// Take-off altitude above home for `Takeoff`, m.
    pub altitude_m: f64,
}

impl LinkCommand {
    /// A command of `kind` with id `id`, other fields zero.
    pub fn new(id: u64, kind: CommandKind) -> Self {
        LinkCommand {
            version: LINK_COMMAND_VERSION,
            kind: kind as u32,
            id,
            session_id: 0,
            custom_mode: 0,
            release_end: ReleaseEnd::HoldInGuided as u32,
            altitude_m: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_have_fixed_sizes() {
        // Frozen layouts: a change here is a version bump.
        assert_eq!(std::mem::size_of::<GeoOrigin>(), 24);
        assert_eq!(
            std::mem::size_of::<Setpoint>(),
            4 + 4 + 8 + 8 + 8 + 8 + 8 + 24 + 4 * 24 + 16 + 8
        );
        assert_eq!(std::mem::size_of::<LinkCommand>(), 40);
        assert_eq!(std::mem::size_of::<CommandReport>(), 24);
        assert_eq!(std::mem::size_of::<VehicleStateMsg>() % 8, 0);
        assert_eq!(
            unsafe { <Setpoint as ZeroCopySend>::type_name() },
            "flightd::Setpoint"
        );
    }

    #[test]
    fn service_names_carry_the_instance() {
        assert_eq!(setpoint_service_name("t1"), "t1/setpoint");
        assert_eq!(
            vehicle_state_service_name("flightd"),
            "flightd/vehicle-state"
        );
        assert_eq!(link_command_service_name("x"), "x/link-command");
    }

    #[test]
    fn validation_names_what_is_wrong() {
        let origin = GeoOrigin {
            lat_deg: 37.4,
            lon_deg: -122.1,
            alt_amsl_m: 10.0,
        };
        let sp = Setpoint::at_rest(3, 7, origin, [1.0, 2.0, 3.0], 0.0);
        assert_eq!(sp.validate(), Ok(()));
        let mut bad = sp;
        bad.velocity_enu_mps[1] = f64::NAN;
        assert_eq!(bad.validate(), Err(SetpointError::NotFinite { seq: 3 }));
        let mut bad = sp;
        bad.version = 9;
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("version 9")
        );
        let mut bad = sp;
        bad.flags = setpoint_flags::RETIRED_CAMERA_TRIGGER;
        assert!(matches!(
            bad.validate(),
            Err(SetpointError::Flags { seq: 3, flags: 1 })
        ));
        assert_eq!(
            RejectReason::of(&bad.validate().unwrap_err()),
            RejectReason::Flags
        );
        let mut bad = sp;
        bad.origin.lat_deg = 91.0;
        assert!(matches!(bad.validate(), Err(SetpointError::Origin { .. })));
    }

    #[test]
    fn enums_round_trip_their_wire_numbers() {
        for s in SafetyState::ALL {
            assert_eq!(SafetyState::from_u32(s as u32), Some(s));
        }
        assert_eq!(SafetyState::from_u32(99), None);
        assert_eq!(LinkStatus::from_u32(2), Some(LinkStatus::LinkLost));
        assert_eq!(CommandKind::from_u32(3), Some(CommandKind::Takeoff));
        assert_eq!(CommandOutcome::from_u32(3), Some(CommandOutcome::TimedOut));
        assert_eq!(
            CommandOutcome::from_u32(6),
            Some(CommandOutcome::Superseded)
        );
        for k in CommandKind::ALL {
            assert_eq!(CommandKind::from_u32(k as u32), Some(k));
        }
        for r in RejectReason::ALL {
            assert_eq!(RejectReason::from_u32(r as u32), Some(r));
        }
        assert_eq!(RefusalReason::from_u32(12), Some(RefusalReason::Session));
        assert_eq!(ReleaseEnd::from_u32(1), Some(ReleaseEnd::Loiter));
        assert_eq!(ReleaseEnd::from_u32(2), None);
    }

    #[test]
    fn command_reports_keep_the_newest_and_update_in_place() {
        let mut m = VehicleStateMsg::unknown();
        let r = |id, outcome: CommandOutcome| CommandReport {
            id,
            kind: CommandKind::Arm as u32,
            outcome: outcome as u32,
            mav_result: NO_MAV_RESULT,
            refusal: 0,
        };
        for id in 1..=10 {
            m.record_command(r(id, CommandOutcome::Pending));
        }
        assert_eq!(m.recent_commands[0].id, 10);
        assert_eq!(m.recent_commands[RECENT_COMMANDS - 1].id, 3);
        assert_eq!(m.command(2), None, "fell off");
        m.record_command(r(5, CommandOutcome::Accepted));
        assert_eq!(
            m.command(5).unwrap().outcome,
            CommandOutcome::Accepted as u32
        );
        assert_eq!(m.recent_commands[0].id, 10, "updated in place");
        assert_eq!(m.last_command_id, 5);
        m.record_command(r(0, CommandOutcome::Accepted));
        assert_eq!(m.last_command_id, 5, "id 0 is not reported");
    }

    #[test]
    fn statustext_reads_up_to_the_nul() {
        let mut m = VehicleStateMsg::unknown();
        m.statustext[..6].copy_from_slice(b"PreArm");
        assert_eq!(m.statustext(), "PreArm");
    }

    #[test]
    fn monotonic_clock_advances() {
        let a = monotonic_now_ns();
        let b = monotonic_now_ns();
        assert!(a > 0 && b >= a);
    }
}

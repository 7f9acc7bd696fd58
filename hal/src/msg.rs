//! The messages that cross the process boundary between the daemon and `flightd link`, on
//! iceoryx2 publish-subscribe services.
//!
//! Each message is a frozen, fixed-size `#[repr(C)]` contract with a `version` field; a
//! reader drops a message whose version it does not know. Positions are ENU (x east,
//! y north, z up) about the geodetic origin each message carries, so every message is
//! self-contained. Times are CLOCK_MONOTONIC nanoseconds ([`monotonic_now_ns`]) so ages
//! can be measured across processes.
//!
//! | service | message | publisher | subscribers |
//! | --- | --- | --- | --- |
//! | `<instance>/setpoint` | [`Setpoint`] | the follower (daemon) | `flightd link` |
//! | `<instance>/vehicle-state` | [`VehicleStateMsg`] | `flightd link`, ≥ 20 Hz | daemon, logger, tests |
//! | `<instance>/link-command` | [`LinkCommand`] | daemon, tests | `flightd link` |

use iceoryx2::prelude::*;

/// Version of [`Setpoint`] this build writes and reads.
pub const SETPOINT_VERSION: u32 = 1;
/// Version of [`VehicleStateMsg`] this build writes and reads.
pub const VEHICLE_STATE_VERSION: u32 = 2;
/// Version of [`LinkCommand`] this build writes and reads.
pub const LINK_COMMAND_VERSION: u32 = 1;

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
    /// Take one photo when this setpoint is written (scans).
    pub const CAMERA_TRIGGER: u32 = 1;
    /// Hold: the link sends a position-only target at `position_enu_m` (pause, full stop).
    pub const HOLD: u32 = 2;
    /// `look_at_enu_m` is valid: point the gimbal at it.
    pub const LOOK_AT_VALID: u32 = 4;
    /// All bits this version defines.
    pub const KNOWN: u32 = CAMERA_TRIGGER | HOLD | LOOK_AT_VALID;
}

/// One sample of the plan, published by the follower at its rate (50 Hz).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flightd::Setpoint")]
pub struct Setpoint {
    /// [`SETPOINT_VERSION`].
    pub version: u32,
    /// [`setpoint_flags`] bits.
    pub flags: u32,
    /// Sequence number, increasing by one per published setpoint.
    pub seq: u64,
    /// CLOCK_MONOTONIC when published, ns ([`monotonic_now_ns`]).
    pub stamp_ns: u64,
    /// Plan time of this sample, s.
    pub plan_time_s: f64,
    /// Geodetic origin of the ENU frame of every position below.
    pub origin: GeoOrigin,
    /// Target position, ENU about `origin`, m.
    pub position_enu_m: [f64; 3],
    /// Velocity feed-forward, ENU, m/s.
    pub velocity_enu_mps: [f64; 3],
    /// Acceleration feed-forward, ENU, m/s².
    pub acceleration_enu_mps2: [f64; 3],
    /// Yaw, rad, counter-clockwise from east.
    pub yaw_rad: f64,
    /// Yaw rate, rad/s, counter-clockwise seen from above.
    pub yaw_rate_radps: f64,
    /// Point the camera looks at, ENU about `origin`, m (valid with `LOOK_AT_VALID`).
    pub look_at_enu_m: [f64; 3],
}

impl Setpoint {
    /// A setpoint at rest at `position_enu_m` about `origin`, facing `yaw_rad`.
    pub fn at_rest(seq: u64, origin: GeoOrigin, position_enu_m: [f64; 3], yaw_rad: f64) -> Self {
        Setpoint {
            version: SETPOINT_VERSION,
            flags: 0,
            seq,
            stamp_ns: monotonic_now_ns(),
            plan_time_s: 0.0,
            origin,
            position_enu_m,
            velocity_enu_mps: [0.0; 3],
            acceleration_enu_mps2: [0.0; 3],
            yaw_rad,
            yaw_rate_radps: 0.0,
            look_at_enu_m: [0.0; 3],
        }
    }

    /// Whether every bit of `flag` is set.
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag == flag
    }

    /// Checks what a reader must check before using the setpoint.
    pub fn validate(&self) -> Result<(), SetpointError> {
        if self.version != SETPOINT_VERSION {
            return Err(SetpointError::Version {
                found: self.version,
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

/// Why a received setpoint was rejected.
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

/// What the link is doing about setpoints ([`VehicleStateMsg::safety_state`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum SafetyState {
    /// No setpoint received yet (or after a completed brake/loiter): the link sends none.
    Idle = 0,
    /// Fresh setpoints are forwarded to the autopilot.
    Streaming = 1,
    /// The last setpoint is older than 250 ms: a position hold at the vehicle's position
    /// was sent instead of repeating it.
    HoldStale = 2,
    /// No setpoint for 1 s: BRAKE was commanded.
    Brake = 3,
    /// After BRAKE: LOITER was commanded; the link waits for fresh setpoints in GUIDED.
    Loiter = 4,
    /// The pilot (or anyone but the link) changed the mode away from GUIDED: the link
    /// stopped sending setpoints at once.
    PilotOverride = 5,
    /// The follower asked for a hold (setpoint flag HOLD).
    HoldRequested = 6,
}

impl SafetyState {
    /// Every state.
    pub const ALL: [SafetyState; 7] = [
        SafetyState::Idle,
        SafetyState::Streaming,
        SafetyState::HoldStale,
        SafetyState::Brake,
        SafetyState::Loiter,
        SafetyState::PilotOverride,
        SafetyState::HoldRequested,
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

/// The vehicle as the link knows it, published on `<instance>/vehicle-state` at ≥ 20 Hz.
/// Every group of fields has its age (time since the autopilot last sent it, s;
/// [`NEVER_S`] if never).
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
    /// The EKF origin from GPS_GLOBAL_ORIGIN (altitude AMSL): `position_enu_m` is about it.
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
    /// Body rates from ATTITUDE (roll, pitch, yaw rate in NED body axes), rad/s.
    pub body_rates_radps: [f64; 3],
    /// Age of ATTITUDE, s.
    pub attitude_age_s: f64,
    /// Battery voltage, V.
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
    /// Padding, always 0.
    pub reserved0: u32,
    /// Age of EKF_STATUS_REPORT, s.
    pub ekf_age_s: f64,
    /// Sequence number of the last setpoint received.
    pub last_setpoint_seq: u64,
    /// Age of the last setpoint received (its stamp to now), s.
    pub setpoint_age_s: f64,
    /// Setpoints forwarded to the autopilot.
    pub setpoints_sent: u64,
    /// Hold targets sent because setpoints went stale (count of events).
    pub stale_holds: u64,
    /// Times the pilot took over (mode away from GUIDED).
    pub pilot_overrides: u64,
    /// Times the autopilot link was lost.
    pub link_losses: u64,
    /// Times BRAKE was commanded because setpoints stopped.
    pub brakes: u64,
    /// MAVLink frames received and accepted.
    pub rx_frames: u64,
    /// Inbound frames rejected (CRC, malformed, unknown id, bad signature, wrong system).
    pub rx_errors: u64,
    /// Id of the last [`LinkCommand`] executed.
    pub last_command_id: u64,
    /// [`CommandOutcome`] of it, as u32.
    pub last_command_outcome: u32,
    /// Padding, always 0.
    pub reserved1: u32,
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
            body_rates_radps: [0.0; 3],
            attitude_age_s: NEVER_S,
            battery_voltage_v: 0.0,
            battery_remaining_pct: -1.0,
            battery_age_s: NEVER_S,
            gps_fix_type: 0,
            gps_satellites: 255,
            gps_age_s: NEVER_S,
            ekf_flags: 0,
            reserved0: 0,
            ekf_age_s: NEVER_S,
            last_setpoint_seq: 0,
            setpoint_age_s: NEVER_S,
            setpoints_sent: 0,
            stale_holds: 0,
            pilot_overrides: 0,
            link_losses: 0,
            brakes: 0,
            rx_frames: 0,
            rx_errors: 0,
            last_command_id: 0,
            last_command_outcome: CommandOutcome::None as u32,
            reserved1: 0,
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
}

/// What a [`LinkCommand`] asks the link to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandKind {
    /// Change flight mode to [`LinkCommand::custom_mode`].
    SetMode = 1,
    /// Arm the motors.
    Arm = 2,
    /// Take off to [`LinkCommand::altitude_m`] above home (GUIDED, armed).
    Takeoff = 3,
    /// Disarm; refused unless the vehicle is on the ground.
    Disarm = 4,
}

impl CommandKind {
    /// From the wire number, `None` if unknown.
    pub fn from_u32(v: u32) -> Option<Self> {
        [
            CommandKind::SetMode,
            CommandKind::Arm,
            CommandKind::Takeoff,
            CommandKind::Disarm,
        ]
        .into_iter()
        .find(|s| *s as u32 == v)
    }
}

/// How a command ended ([`VehicleStateMsg::last_command_outcome`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandOutcome {
    /// No command executed yet.
    None = 0,
    /// The autopilot acknowledged with MAV_RESULT_ACCEPTED.
    Accepted = 1,
    /// The autopilot answered with another MAV_RESULT (denied, failed, unsupported …).
    Rejected = 2,
    /// No COMMAND_ACK after every retry.
    TimedOut = 3,
    /// The link refused to send it (disarm while flying, unknown mode, bad altitude).
    Refused = 4,
    /// Still waiting for the acknowledgement.
    Pending = 5,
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
        ]
        .into_iter()
        .find(|s| *s as u32 == v)
    }
}

/// A command for the link to send to the autopilot with acknowledgement and retries.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flightd::LinkCommand")]
pub struct LinkCommand {
    /// [`LINK_COMMAND_VERSION`].
    pub version: u32,
    /// [`CommandKind`] as u32.
    pub kind: u32,
    /// Caller-chosen id, reported back in [`VehicleStateMsg::last_command_id`].
    pub id: u64,
    /// ArduCopter custom mode for `SetMode`.
    pub custom_mode: u32,
    /// Padding, always 0.
    pub reserved0: u32,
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
            custom_mode: 0,
            reserved0: 0,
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
            4 + 4 + 8 + 8 + 8 + 24 + 4 * 24 + 16
        );
        assert_eq!(std::mem::size_of::<LinkCommand>(), 32);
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
        let sp = Setpoint::at_rest(3, origin, [1.0, 2.0, 3.0], 0.0);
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
    }

    #[test]
    fn monotonic_clock_advances() {
        let a = monotonic_now_ns();
        let b = monotonic_now_ns();
        assert!(a > 0 && b >= a);
    }
}

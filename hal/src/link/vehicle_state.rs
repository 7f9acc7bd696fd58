//! What the link knows about the vehicle, from the autopilot's telemetry, with the time
//! every group of fields was last received so that each one's age is known.

use crate::frames::{BASE_MODE_SAFETY_ARMED, CopterMode, ned_to_enu, yaw_ned_to_enu};
use crate::msg::{GeoOrigin, NEVER_S, VehicleStateMsg, failsafe_flags, landed_state};
use mavlink::dialects::ardupilotmega::{
    EkfStatusFlags, GpsFixType, MavAutopilot, MavMessage, MavState,
};
use nalgebra::{UnitQuaternion, Vector3};

/// EXTENDED_SYS_STATE older than this no longer shows the vehicle airborne, s (ArduCopter
/// sends it at 1 Hz by default; the link asks for 2 Hz).
pub const LANDED_STATE_MAX_AGE_S: f64 = 3.0;

/// LOCAL_POSITION_NED older than this is no position to hold at, s (the link asks for
/// 25 Hz).
pub const POSITION_MAX_AGE_S: f64 = 0.5;

/// Telemetry of one autopilot. Times are monotonic seconds (`None`: never received).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleState {
    /// Custom mode of the last heartbeat.
    pub custom_mode: u32,
    /// Armed flag of the last heartbeat.
    pub armed: bool,
    /// MAV_STATE of the last heartbeat.
    pub system_status: u32,
    /// When the last autopilot heartbeat arrived, s.
    pub heartbeat_s: Option<f64>,
    /// Home (HOME_POSITION): relative altitudes are above it. Not the EKF origin.
    pub home: GeoOrigin,
    /// When HOME_POSITION arrived, s.
    pub home_s: Option<f64>,
    /// The EKF origin (GPS_GLOBAL_ORIGIN): LOCAL_POSITION_NED and LOCAL_NED targets are
    /// about it.
    pub ekf_origin: GeoOrigin,
    /// When GPS_GLOBAL_ORIGIN arrived, s.
    pub ekf_origin_s: Option<f64>,
    /// Global position, altitude AMSL.
    pub global: GeoOrigin,
    /// Altitude above home, m.
    pub relative_alt_m: f64,
    /// When GLOBAL_POSITION_INT arrived, s.
    pub global_s: Option<f64>,
    /// Position about the EKF origin, ENU, m (LOCAL_POSITION_NED).
    pub position_enu_m: Vector3<f64>,
    /// Velocity, ENU, m/s.
    pub velocity_enu_mps: Vector3<f64>,
    /// When LOCAL_POSITION_NED arrived, s.
    pub local_s: Option<f64>,
    /// Roll, pitch (rad, as ATTITUDE sends them) and ENU yaw (rad, CCW from east).
    pub attitude_rpy_rad: [f64; 3],
    /// ATTITUDE body rates, rad/s.
    pub body_rates_radps: [f64; 3],
    /// When ATTITUDE arrived, s.
    pub attitude_s: Option<f64>,
    /// Battery voltage, V.
    pub battery_voltage_v: f64,
    /// Battery remaining, %; negative when unknown.
    pub battery_remaining_pct: f64,
    /// When SYS_STATUS or BATTERY_STATUS arrived, s.
    pub battery_s: Option<f64>,
    /// GPS_FIX_TYPE.
    pub gps_fix_type: u32,
    /// Satellites visible.
    pub gps_satellites: u32,
    /// When GPS_RAW_INT arrived, s.
    pub gps_s: Option<f64>,
    /// EKF_STATUS_REPORT flags.
    pub ekf_flags: u32,
    /// When EKF_STATUS_REPORT arrived, s.
    pub ekf_s: Option<f64>,
    /// MAV_LANDED_STATE of EXTENDED_SYS_STATE.
    pub landed_state: u32,
    /// When EXTENDED_SYS_STATE arrived, s.
    pub landed_s: Option<f64>,
    /// Target position of POSITION_TARGET_LOCAL_NED, ENU about the EKF origin, m.
    pub target_position_enu_m: Vector3<f64>,
    /// Target velocity of POSITION_TARGET_LOCAL_NED, ENU, m/s.
    pub target_velocity_enu_mps: Vector3<f64>,
    /// When POSITION_TARGET_LOCAL_NED arrived, s.
    pub target_s: Option<f64>,
    /// Gimbal pitch and yaw from MOUNT_STATUS, rad.
    pub gimbal_pitch_yaw_rad: [f64; 2],
    /// When MOUNT_STATUS arrived, s.
    pub gimbal_s: Option<f64>,
    /// The last STATUSTEXT (NUL-padded), its severity, and how many arrived.
    pub statustext: [u8; 56],
    /// MAV_SEVERITY of the last STATUSTEXT.
    pub statustext_severity: u32,
    /// STATUSTEXT messages received.
    pub statustext_count: u32,
    /// When the last STATUSTEXT arrived, s.
    pub statustext_s: Option<f64>,
    /// SYS_STATUS gave a pack voltage (then BATTERY_STATUS cells are not summed over it).
    pub sys_status_voltage: bool,
}

impl Default for VehicleState {
    fn default() -> Self {
        VehicleState {
            custom_mode: 0,
            armed: false,
            system_status: 0,
            heartbeat_s: None,
            home: GeoOrigin::default(),
            home_s: None,
            ekf_origin: GeoOrigin::default(),
            ekf_origin_s: None,
            global: GeoOrigin::default(),
            relative_alt_m: 0.0,
            global_s: None,
            position_enu_m: Vector3::zeros(),
            velocity_enu_mps: Vector3::zeros(),
            local_s: None,
            attitude_rpy_rad: [0.0; 3],
            body_rates_radps: [0.0; 3],
            attitude_s: None,
            battery_voltage_v: 0.0,
            battery_remaining_pct: -1.0,
            battery_s: None,
            gps_fix_type: 0,
            gps_satellites: 255,
            gps_s: None,
            ekf_flags: 0,
            ekf_s: None,
            landed_state: landed_state::UNDEFINED,
            landed_s: None,
            target_position_enu_m: Vector3::zeros(),
            target_velocity_enu_mps: Vector3::zeros(),
            target_s: None,
            gimbal_pitch_yaw_rad: [0.0; 2],
            gimbal_s: None,
            statustext: [0; 56],
            statustext_severity: 0,
            statustext_count: 0,
            statustext_s: None,
            sys_status_voltage: false,
        }
    }
}

/// What an inbound message meant to the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Applied {
    /// A telemetry field group was updated.
    Telemetry,
    /// A GPS_GLOBAL_ORIGIN different from the one known before (not the first one).
    OriginChanged,
    /// An autopilot heartbeat.
    Heartbeat,
    /// Not telemetry this state keeps (COMMAND_ACK, STATUSTEXT, a GCS heartbeat …).
    Ignored,
}

fn age(now_s: f64, at: Option<f64>) -> f64 {
    at.map_or(NEVER_S, |t| (now_s - t).max(0.0))
}

impl VehicleState {
    /// Flight mode of the last heartbeat, `None` before one arrived or for a mode number
    /// this build does not know.
    pub fn mode(&self) -> Option<CopterMode> {
        self.heartbeat_s?;
        CopterMode::from_custom_mode(self.custom_mode)
    }

    /// Age of the last autopilot heartbeat, s; `None` if none ever.
    pub fn heartbeat_age_s(&self, now_s: f64) -> Option<f64> {
        self.heartbeat_s.map(|t| (now_s - t).max(0.0))
    }

    /// Whether the vehicle is on the ground: disarmed, or EXTENDED_SYS_STATE says
    /// MAV_LANDED_STATE_ON_GROUND (the autopilot's own land detector, not a height: the
    /// ground is rarely at the EKF origin's height).
    pub fn on_ground(&self) -> bool {
        !self.armed || (self.landed_s.is_some() && self.landed_state == landed_state::ON_GROUND)
    }

    /// Armed, and a fresh EXTENDED_SYS_STATE (at most [`LANDED_STATE_MAX_AGE_S`] old) says
    /// MAV_LANDED_STATE_IN_AIR: airborne with any take-off complete.
    pub fn airborne(&self, now_s: f64) -> bool {
        self.armed
            && self.landed_state == landed_state::IN_AIR
            && self
                .landed_s
                .is_some_and(|t| now_s - t <= LANDED_STATE_MAX_AGE_S)
    }

    /// LOCAL_POSITION_NED arrived at most [`POSITION_MAX_AGE_S`] ago.
    pub fn position_fresh(&self, now_s: f64) -> bool {
        self.local_s
            .is_some_and(|t| now_s - t <= POSITION_MAX_AGE_S)
    }

    /// [`failsafe_flags`] from the heartbeat, EKF and GPS.
    pub fn failsafe_flags(&self) -> u32 {
        let mut f = 0;
        if self.heartbeat_s.is_some() {
            if self.system_status == MavState::MAV_STATE_CRITICAL as u32 {
                f |= failsafe_flags::SYSTEM_CRITICAL;
            }
            if self.system_status == MavState::MAV_STATE_EMERGENCY as u32 {
                f |= failsafe_flags::SYSTEM_EMERGENCY;
            }
        }
        if self.ekf_s.is_some()
            && self.ekf_flags & EkfStatusFlags::EKF_POS_HORIZ_ABS.bits() as u32 == 0
        {
            f |= failsafe_flags::EKF_NO_POSITION;
        }
        if self.gps_s.is_some() && self.gps_fix_type < GpsFixType::GPS_FIX_TYPE_3D_FIX as u32 {
            f |= failsafe_flags::GPS_NO_FIX;
        }
        f
    }

    /// Applies one message from the autopilot received at `now_s`.
    pub fn apply(&mut self, now_s: f64, msg: &MavMessage) -> Applied {
        match msg {
            MavMessage::HEARTBEAT(hb) => {
                if hb.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID {
                    return Applied::Ignored;
                }
                self.custom_mode = hb.custom_mode;
                self.armed = hb.base_mode.bits() & BASE_MODE_SAFETY_ARMED != 0;
                self.system_status = hb.system_status as u32;
                self.heartbeat_s = Some(now_s);
                Applied::Heartbeat
            }
            MavMessage::GLOBAL_POSITION_INT(g) => {
                self.global = GeoOrigin {
                    lat_deg: g.lat as f64 * 1e-7,
                    lon_deg: g.lon as f64 * 1e-7,
                    alt_amsl_m: g.alt as f64 * 1e-3,
                };
                self.relative_alt_m = g.relative_alt as f64 * 1e-3;
                self.global_s = Some(now_s);
                if self.local_s.is_none() {
                    self.velocity_enu_mps =
                        ned_to_enu(&Vector3::new(g.vx as f64, g.vy as f64, g.vz as f64)) * 0.01;
                }
                Applied::Telemetry
            }
            MavMessage::LOCAL_POSITION_NED(l) => {
                self.position_enu_m = ned_to_enu(&Vector3::new(l.x as f64, l.y as f64, l.z as f64));
                self.velocity_enu_mps =
                    ned_to_enu(&Vector3::new(l.vx as f64, l.vy as f64, l.vz as f64));
                self.local_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::ATTITUDE(a) => {
                self.attitude_rpy_rad =
                    [a.roll as f64, a.pitch as f64, yaw_ned_to_enu(a.yaw as f64)];
                self.body_rates_radps =
                    [a.rollspeed as f64, a.pitchspeed as f64, a.yawspeed as f64];
                self.attitude_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::SYS_STATUS(s) => {
                // The pack voltage of the first battery (UINT16_MAX: not sent).
                if s.voltage_battery != u16::MAX {
                    self.battery_voltage_v = s.voltage_battery as f64 * 1e-3;
                    self.sys_status_voltage = true;
                }
                self.battery_remaining_pct = s.battery_remaining as f64;
                self.battery_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::BATTERY_STATUS(b) if b.id == 0 => {
                // With cell monitoring voltages[] are cells 1…10 (UINT16_MAX unused), so
                // the pack is their sum; SYS_STATUS's pack voltage wins when it has one.
                if !self.sys_status_voltage {
                    let cells = b.voltages.iter().filter(|v| **v != u16::MAX);
                    let mv: u32 = cells.map(|v| u32::from(*v)).sum();
                    if mv > 0 {
                        self.battery_voltage_v = f64::from(mv) * 1e-3;
                    }
                }
                self.battery_remaining_pct = b.battery_remaining as f64;
                self.battery_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::GPS_RAW_INT(g) => {
                self.gps_fix_type = g.fix_type as u32;
                self.gps_satellites = g.satellites_visible as u32;
                self.gps_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::HOME_POSITION(h) => {
                self.home = GeoOrigin {
                    lat_deg: h.latitude as f64 * 1e-7,
                    lon_deg: h.longitude as f64 * 1e-7,
                    alt_amsl_m: h.altitude as f64 * 1e-3,
                };
                self.home_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::EXTENDED_SYS_STATE(e) => {
                self.landed_state = e.landed_state as u32;
                self.landed_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::POSITION_TARGET_LOCAL_NED(t) => {
                self.target_position_enu_m =
                    ned_to_enu(&Vector3::new(t.x as f64, t.y as f64, t.z as f64));
                self.target_velocity_enu_mps =
                    ned_to_enu(&Vector3::new(t.vx as f64, t.vy as f64, t.vz as f64));
                self.target_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::MOUNT_STATUS(m) => {
                // pointing_a pitch, pointing_c yaw, centidegrees.
                self.gimbal_pitch_yaw_rad = [
                    (m.pointing_a as f64 * 0.01).to_radians(),
                    (m.pointing_c as f64 * 0.01).to_radians(),
                ];
                self.gimbal_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::STATUSTEXT(t) => {
                self.statustext = [0; 56];
                let text: &[u8] = &t.text[..];
                let n = text.len().min(50);
                self.statustext[..n].copy_from_slice(&text[..n]);
                self.statustext_severity = t.severity as u32;
                self.statustext_count = self.statustext_count.wrapping_add(1);
                self.statustext_s = Some(now_s);
                Applied::Telemetry
            }
            MavMessage::GPS_GLOBAL_ORIGIN(o) => {
                let origin = GeoOrigin {
                    lat_deg: o.latitude as f64 * 1e-7,
                    lon_deg: o.longitude as f64 * 1e-7,
                    alt_amsl_m: o.altitude as f64 * 1e-3,
                };
                let changed = self.ekf_origin_s.is_some() && origin != self.ekf_origin;
                self.ekf_origin = origin;
                self.ekf_origin_s = Some(now_s);
                if changed {
                    Applied::OriginChanged
                } else {
                    Applied::Telemetry
                }
            }
            MavMessage::EKF_STATUS_REPORT(e) => {
                self.ekf_flags = e.flags.bits() as u32;
                self.ekf_s = Some(now_s);
                Applied::Telemetry
            }
            _ => Applied::Ignored,
        }
    }

    /// Writes the telemetry part of the published message (ages at `now_s`). Counters
    /// and safety fields are the caller's.
    pub fn fill(&self, now_s: f64, m: &mut VehicleStateMsg) {
        m.custom_mode = self.custom_mode;
        m.armed = self.armed as u32;
        m.system_status = self.system_status;
        m.heartbeat_age_s = age(now_s, self.heartbeat_s);
        m.home = self.home;
        m.home_age_s = age(now_s, self.home_s);
        m.ekf_origin = self.ekf_origin;
        m.ekf_origin_age_s = age(now_s, self.ekf_origin_s);
        m.position_global = self.global;
        m.relative_alt_m = self.relative_alt_m;
        m.global_position_age_s = age(now_s, self.global_s);
        m.position_enu_m = self.position_enu_m.into();
        m.velocity_enu_mps = self.velocity_enu_mps.into();
        m.local_position_age_s = age(now_s, self.local_s);
        m.attitude_rpy_rad = self.attitude_rpy_rad;
        m.attitude_q_wxyz = self.attitude_q_wxyz();
        m.body_rates_radps = self.body_rates_radps;
        m.attitude_age_s = age(now_s, self.attitude_s);
        m.battery_voltage_v = self.battery_voltage_v;
        m.battery_remaining_pct = self.battery_remaining_pct;
        m.battery_age_s = age(now_s, self.battery_s);
        m.gps_fix_type = self.gps_fix_type;
        m.gps_satellites = self.gps_satellites;
        m.gps_age_s = age(now_s, self.gps_s);
        m.ekf_flags = self.ekf_flags;
        m.ekf_age_s = age(now_s, self.ekf_s);
        m.landed_state = self.landed_state;
        m.landed_state_age_s = age(now_s, self.landed_s);
        m.takeoff_complete = self.airborne(now_s) as u32;
        m.target_position_enu_m = self.target_position_enu_m.into();
        m.target_velocity_enu_mps = self.target_velocity_enu_mps.into();
        m.target_age_s = age(now_s, self.target_s);
        m.gimbal_pitch_rad = self.gimbal_pitch_yaw_rad[0];
        m.gimbal_yaw_rad = self.gimbal_pitch_yaw_rad[1];
        m.gimbal_age_s = age(now_s, self.gimbal_s);
        m.failsafe_flags = self.failsafe_flags();
        m.statustext = self.statustext;
        m.statustext_severity = self.statustext_severity;
        m.statustext_count = self.statustext_count;
        m.statustext_age_s = age(now_s, self.statustext_s);
    }

    /// The attitude as a unit quaternion (w, x, y, z), body FRD → NED, from ATTITUDE's
    /// roll, pitch and NED yaw.
    pub fn attitude_q_wxyz(&self) -> [f64; 4] {
        let [roll, pitch, yaw_enu] = self.attitude_rpy_rad;
        let yaw_ned = crate::frames::yaw_enu_to_ned(yaw_enu);
        let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw_ned);
        [q.w, q.i, q.j, q.k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega as apm;

    fn heartbeat(custom_mode: u32, armed: bool, autopilot: apm::MavAutopilot) -> MavMessage {
        MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            custom_mode,
            mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
            autopilot,
            base_mode: if armed {
                apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                    | apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            } else {
                apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            },
            system_status: apm::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    #[test]
    fn every_field_group_has_its_age() {
        let mut s = VehicleState::default();
        let mut m = VehicleStateMsg::unknown();
        s.fill(10.0, &mut m);
        assert_eq!(m.heartbeat_age_s, NEVER_S);
        assert_eq!(m.local_position_age_s, NEVER_S);
        assert_eq!(s.mode(), None);

        let hb = heartbeat(4, true, apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(s.apply(1.0, &hb), Applied::Heartbeat);
        let local = MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
            time_boot_ms: 0,
            x: 1.0,
            y: 2.0,
            z: -3.0,
            vx: 0.5,
            vy: 0.0,
            vz: -1.0,
        });
        assert_eq!(s.apply(2.0, &local), Applied::Telemetry);
        s.fill(2.5, &mut m);
        assert_eq!(m.heartbeat_age_s, 1.5);
        assert_eq!(m.local_position_age_s, 0.5);
        assert_eq!(m.attitude_age_s, NEVER_S);
        assert_eq!(m.armed, 1);
        assert_eq!(s.mode(), Some(CopterMode::Guided));
        // NED (1 north, 2 east, 3 up) → ENU (2, 1, 3).
        assert_eq!(m.position_enu_m, [2.0, 1.0, 3.0]);
        assert_eq!(m.velocity_enu_mps, [0.0, 0.5, 1.0]);
    }

    #[test]
    fn a_gcs_heartbeat_is_not_the_autopilot() {
        let mut s = VehicleState::default();
        let gcs = heartbeat(0, false, apm::MavAutopilot::MAV_AUTOPILOT_INVALID);
        assert_eq!(s.apply(1.0, &gcs), Applied::Ignored);
        assert_eq!(s.heartbeat_s, None);
    }

    #[test]
    fn global_position_and_home_are_scaled() {
        let mut s = VehicleState::default();
        s.apply(
            0.0,
            &MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
                time_boot_ms: 0,
                lat: 374_000_000,
                lon: -1_221_000_000,
                alt: 25_500,
                relative_alt: 10_250,
                vx: 100,
                vy: -200,
                vz: 50,
                hdg: 0,
            }),
        );
        assert!((s.global.lat_deg - 37.4).abs() < 1e-12);
        assert!((s.global.lon_deg + 122.1).abs() < 1e-12);
        assert_eq!(s.global.alt_amsl_m, 25.5);
        assert_eq!(s.relative_alt_m, 10.25);
        assert_eq!(s.velocity_enu_mps, Vector3::new(-2.0, 1.0, -0.5));
        s.apply(
            0.0,
            &MavMessage::HOME_POSITION(apm::HOME_POSITION_DATA {
                latitude: 374_000_000,
                longitude: -1_221_000_000,
                altitude: 15_000,
                ..Default::default()
            }),
        );
        assert_eq!(s.home.alt_amsl_m, 15.0);
    }

    #[test]
    fn the_ekf_origin_is_kept_apart_from_home_and_a_change_is_reported() {
        let mut s = VehicleState::default();
        let origin = |lat: i32| {
            MavMessage::GPS_GLOBAL_ORIGIN(apm::GPS_GLOBAL_ORIGIN_DATA {
                latitude: lat,
                longitude: -1_221_000_000,
                altitude: 12_500,
            })
        };
        assert_eq!(s.apply(1.0, &origin(374_000_000)), Applied::Telemetry);
        assert_eq!(s.ekf_origin.alt_amsl_m, 12.5);
        assert!((s.ekf_origin.lat_deg - 37.4).abs() < 1e-12);
        assert_eq!(s.home_s, None, "the origin is not home");
        assert_eq!(s.apply(2.0, &origin(374_000_000)), Applied::Telemetry);
        assert_eq!(s.apply(3.0, &origin(374_000_100)), Applied::OriginChanged);
        let mut m = VehicleStateMsg::unknown();
        s.fill(3.5, &mut m);
        assert_eq!(m.ekf_origin, s.ekf_origin);
        assert_eq!(m.ekf_origin_age_s, 0.5);
    }

    #[test]
    fn attitude_yaw_is_converted_to_enu() {
        let mut s = VehicleState::default();
        s.apply(
            0.0,
            &MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                yaw: 0.0,
                ..Default::default()
            }),
        );
        // Facing north: NED yaw 0 = ENU yaw π/2.
        assert!((s.attitude_rpy_rad[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }

    fn extended(landed: apm::MavLandedState) -> MavMessage {
        MavMessage::EXTENDED_SYS_STATE(apm::EXTENDED_SYS_STATE_DATA {
            vtol_state: apm::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: landed,
        })
    }

    #[test]
    fn landed_state_comes_from_extended_sys_state_not_a_height() {
        let mut s = VehicleState::default();
        assert!(s.on_ground());
        s.armed = true;
        // 5 m below the EKF origin (a take-off from a hill's foot) but flying.
        s.local_s = Some(0.0);
        s.position_enu_m = Vector3::new(0.0, 0.0, -5.0);
        s.apply(1.0, &extended(apm::MavLandedState::MAV_LANDED_STATE_IN_AIR));
        assert!(!s.on_ground());
        assert!(s.airborne(1.0));
        assert!(!s.airborne(1.0 + LANDED_STATE_MAX_AGE_S + 0.1), "stale");
        s.apply(
            2.0,
            &extended(apm::MavLandedState::MAV_LANDED_STATE_TAKEOFF),
        );
        assert!(!s.airborne(2.0), "NAV_TAKEOFF still climbing");
        assert!(!s.on_ground());
        s.apply(
            3.0,
            &extended(apm::MavLandedState::MAV_LANDED_STATE_ON_GROUND),
        );
        assert!(s.on_ground());
        let mut m = VehicleStateMsg::unknown();
        s.fill(3.0, &mut m);
        assert_eq!(m.landed_state, landed_state::ON_GROUND);
        assert_eq!(m.takeoff_complete, 0);
    }

    #[test]
    fn pack_voltage_is_not_cell_one() {
        let mut s = VehicleState::default();
        let mut voltages = [u16::MAX; 10];
        voltages[..4].copy_from_slice(&[4100, 4110, 4090, 4100]);
        let battery = |id| {
            MavMessage::BATTERY_STATUS(apm::BATTERY_STATUS_DATA {
                id,
                voltages,
                battery_remaining: 80,
                ..Default::default()
            })
        };
        s.apply(0.0, &battery(0));
        assert!(
            (s.battery_voltage_v - 16.4).abs() < 1e-9,
            "{}",
            s.battery_voltage_v
        );
        // Battery 1 is another pack: not mixed in.
        s.apply(0.1, &battery(1));
        assert!((s.battery_voltage_v - 16.4).abs() < 1e-9);
        // SYS_STATUS's pack voltage wins.
        s.apply(
            0.2,
            &MavMessage::SYS_STATUS(apm::SYS_STATUS_DATA {
                voltage_battery: 16_350,
                battery_remaining: 79,
                ..Default::default()
            }),
        );
        s.apply(0.3, &battery(0));
        assert!((s.battery_voltage_v - 16.35).abs() < 1e-9);
    }

    #[test]
    fn statustext_target_gimbal_quaternion_and_failsafes() {
        let mut s = VehicleState::default();
        let mut text = [0u8; 50];
        text[..14].copy_from_slice(b"PreArm: no GPS");
        s.apply(
            1.0,
            &MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
                severity: apm::MavSeverity::MAV_SEVERITY_CRITICAL,
                text: text.into(),
                ..Default::default()
            }),
        );
        s.apply(
            1.0,
            &MavMessage::POSITION_TARGET_LOCAL_NED(apm::POSITION_TARGET_LOCAL_NED_DATA {
                x: 1.0,
                y: 2.0,
                z: -3.0,
                vx: 0.5,
                ..Default::default()
            }),
        );
        s.apply(
            1.0,
            &MavMessage::MOUNT_STATUS(apm::MOUNT_STATUS_DATA {
                pointing_a: -4500,
                pointing_c: 1000,
                ..Default::default()
            }),
        );
        s.apply(
            1.0,
            &MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                yaw: std::f32::consts::FRAC_PI_2,
                ..Default::default()
            }),
        );
        s.apply(
            1.0,
            &MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
                fix_type: apm::GpsFixType::GPS_FIX_TYPE_2D_FIX,
                ..Default::default()
            }),
        );
        let mut m = VehicleStateMsg::unknown();
        s.fill(1.5, &mut m);
        assert_eq!(m.statustext(), "PreArm: no GPS");
        assert_eq!(m.statustext_severity, 2);
        assert_eq!(m.statustext_count, 1);
        assert_eq!(m.target_position_enu_m, [2.0, 1.0, 3.0]);
        assert_eq!(m.target_velocity_enu_mps, [0.0, 0.5, 0.0]);
        assert!((m.gimbal_pitch_rad + 45f64.to_radians()).abs() < 1e-12);
        assert!((m.gimbal_yaw_rad - 10f64.to_radians()).abs() < 1e-12);
        // Facing east (NED yaw π/2): a rotation of π/2 about NED z (down).
        let h = std::f64::consts::FRAC_PI_4;
        let q = m.attitude_q_wxyz;
        assert!(
            (q[0] - h.cos()).abs() < 1e-6 && (q[3] - h.sin()).abs() < 1e-6,
            "{q:?}"
        );
        assert_eq!(m.failsafe_flags, failsafe_flags::GPS_NO_FIX);
    }
}

//! Telemetry the sim publishes, as ArduPilot Copter does: the messages built from the
//! world (NED and global frames on the wire) and the per-message interval scheduler that
//! MAV_CMD_SET_MESSAGE_INTERVAL controls.

use super::autopilot::Severity;
use super::world::World;
use crate::frames::{
    BASE_MODE_CUSTOM_MODE_ENABLED, BASE_MODE_SAFETY_ARMED, CopterMode, deg_to_e7, enu_to_ned,
};
use mavlink::dialects::ardupilotmega as apm;
use mavlink::dialects::ardupilotmega::MavMessage;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Message ids of the streams the sim can publish.
pub mod ids {
    /// HEARTBEAT.
    pub const HEARTBEAT: u32 = 0;
    /// SYS_STATUS.
    pub const SYS_STATUS: u32 = 1;
    /// GPS_RAW_INT.
    pub const GPS_RAW_INT: u32 = 24;
    /// GPS_GLOBAL_ORIGIN (the EKF origin).
    pub const GPS_GLOBAL_ORIGIN: u32 = 49;
    /// ATTITUDE.
    pub const ATTITUDE: u32 = 30;
    /// LOCAL_POSITION_NED.
    pub const LOCAL_POSITION_NED: u32 = 32;
    /// GLOBAL_POSITION_INT.
    pub const GLOBAL_POSITION_INT: u32 = 33;
    /// POSITION_TARGET_LOCAL_NED (what GUIDED tracks).
    pub const POSITION_TARGET_LOCAL_NED: u32 = 85;
    /// VFR_HUD.
    pub const VFR_HUD: u32 = 74;
    /// BATTERY_STATUS.
    pub const BATTERY_STATUS: u32 = 147;
    /// MOUNT_STATUS (ArduPilot's gimbal report).
    pub const MOUNT_STATUS: u32 = 158;
    /// EKF_STATUS_REPORT.
    pub const EKF_STATUS_REPORT: u32 = 193;
    /// HOME_POSITION.
    pub const HOME_POSITION: u32 = 242;
    /// EXTENDED_SYS_STATE.
    pub const EXTENDED_SYS_STATE: u32 = 245;
}

/// Default interval of each stream, s (0 = off until requested), like a SITL with its
/// SRx_ stream rates at modest values. HEARTBEAT (1 Hz) can be re-timed but not disabled.
/// HOME_POSITION and GPS_GLOBAL_ORIGIN are in no SRx_ stream group: ArduPilot sends them
/// when home is set (AP_AHRS::set_home → MSG_HOME, MSG_ORIGIN), when asked
/// (MAV_CMD_REQUEST_MESSAGE) or at an interval a GCS set.
const DEFAULTS: [(u32, f64); 14] = [
    (ids::HEARTBEAT, 1.0),
    (ids::SYS_STATUS, 0.5),
    (ids::GPS_RAW_INT, 0.5),
    (ids::ATTITUDE, 0.25),
    (ids::LOCAL_POSITION_NED, 0.25),
    (ids::GLOBAL_POSITION_INT, 0.25),
    (ids::VFR_HUD, 0.5),
    (ids::BATTERY_STATUS, 1.0),
    (ids::MOUNT_STATUS, 1.0),
    (ids::EKF_STATUS_REPORT, 1.0),
    (ids::HOME_POSITION, 0.0),
    (ids::GPS_GLOBAL_ORIGIN, 0.0),
    (ids::POSITION_TARGET_LOCAL_NED, 0.0),
    (ids::EXTENDED_SYS_STATE, 1.0),
];

/// Result of a SET_MESSAGE_INTERVAL request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntervalOutcome {
    /// The stream now runs at the asked interval (or is off, or back at its default).
    Set,
    /// The sim does not publish that message id.
    UnknownMessage,
    /// HEARTBEAT cannot be switched off.
    Fixed,
}

/// Per-message interval scheduler.
#[derive(Clone, Debug)]
pub struct Streams {
    entries: [(u32, f64, f64); 14],
}

impl Default for Streams {
    fn default() -> Self {
        Streams {
            entries: DEFAULTS.map(|(id, interval)| (id, interval, 0.0)),
        }
    }
}

impl Streams {
    /// MAV_CMD_SET_MESSAGE_INTERVAL: `interval_us` > 0 sets, 0 restores the default,
    /// −1 disables.
    pub fn set_interval(
        &mut self,
        message_id: u32,
        interval_us: f64,
        now_s: f64,
    ) -> IntervalOutcome {
        if message_id == ids::HEARTBEAT && interval_us < 0.0 {
            return IntervalOutcome::Fixed;
        }
        let Some(i) = self.entries.iter().position(|e| e.0 == message_id) else {
            return IntervalOutcome::UnknownMessage;
        };
        let interval = if interval_us < 0.0 {
            0.0
        } else if interval_us == 0.0 {
            DEFAULTS[i].1
        } else {
            (interval_us * 1e-6).max(0.0025)
        };
        self.entries[i].1 = interval;
        self.entries[i].2 = now_s;
        IntervalOutcome::Set
    }

    /// The interval of `message_id`, s (0 = off), `None` when not published.
    pub fn interval_s(&self, message_id: u32) -> Option<f64> {
        self.entries.iter().find(|e| e.0 == message_id).map(|e| e.1)
    }

    /// Calls `send` with each message id due at `now_s` and schedules its next time.
    pub fn due(&mut self, now_s: f64, mut send: impl FnMut(u32)) {
        for e in self.entries.iter_mut() {
            if e.1 > 0.0 && now_s >= e.2 {
                send(e.0);
                // Keep the phase, but never burst to catch up after a freeze.
                e.2 = if now_s - e.2 > e.1 {
                    now_s + e.1
                } else {
                    e.2 + e.1
                };
            }
        }
    }
}

/// Whether the sim publishes message `id` at all (some only once their data exists).
pub fn publishes(id: u32) -> bool {
    DEFAULTS.iter().any(|d| d.0 == id)
}

/// Builds the message `id` from the world, `None` for ids the sim does not publish and for
/// HOME_POSITION / GPS_GLOBAL_ORIGIN before home / the EKF origin are set (ArduPilot's
/// send_home_position and send_gps_global_origin send nothing then).
pub fn build(id: u32, world: &World) -> Option<MavMessage> {
    Some(match id {
        ids::HEARTBEAT => heartbeat(world),
        ids::SYS_STATUS => sys_status(world, 0),
        ids::GPS_RAW_INT => gps_raw_int(world),
        ids::ATTITUDE => attitude(world),
        ids::LOCAL_POSITION_NED => local_position_ned(world),
        ids::GLOBAL_POSITION_INT => global_position_int(world),
        ids::VFR_HUD => vfr_hud(world),
        ids::BATTERY_STATUS => battery_status(world),
        ids::MOUNT_STATUS => mount_status(world),
        ids::EKF_STATUS_REPORT => ekf_status(world),
        ids::HOME_POSITION => home_position(world)?,
        ids::GPS_GLOBAL_ORIGIN => gps_global_origin(world)?,
        ids::POSITION_TARGET_LOCAL_NED => position_target_local_ned(world)?,
        ids::EXTENDED_SYS_STATE => extended_sys_state(world),
        _ => return None,
    })
}

fn time_boot_ms(world: &World) -> u32 {
    (world.time_s * 1000.0) as u32
}

/// HEARTBEAT as ArduCopter sends it: quadrotor, ArduPilot, custom mode = the Copter mode.
pub fn heartbeat(world: &World) -> MavMessage {
    let ap = &world.autopilot;
    let mut base =
        BASE_MODE_CUSTOM_MODE_ENABLED | apm::MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED.bits();
    if matches!(
        ap.mode(),
        CopterMode::Guided | CopterMode::Rtl | CopterMode::Land
    ) {
        base |= apm::MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED.bits();
    }
    if ap.armed() {
        base |= BASE_MODE_SAFETY_ARMED;
    }
    let status = if !ap.gps_ok() && ap.flying() {
        apm::MavState::MAV_STATE_CRITICAL
    } else if ap.armed() {
        apm::MavState::MAV_STATE_ACTIVE
    } else {
        apm::MavState::MAV_STATE_STANDBY
    };
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode: ap.mode().custom_mode(),
        mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: apm::MavModeFlag::from_bits_truncate(base),
        system_status: status,
        mavlink_version: 3,
    })
}

/// SYS_STATUS with the battery and the inbound error count.
pub fn sys_status(world: &World, errors_comm: u16) -> MavMessage {
    use apm::MavSysStatusSensor as S;
    let b = world.autopilot.battery();
    let present = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_SENSOR_BATTERY;
    let mut health = present;
    if !world.autopilot.gps_ok() {
        health.remove(S::MAV_SYS_STATUS_SENSOR_GPS);
    }
    MavMessage::SYS_STATUS(apm::SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: present,
        onboard_control_sensors_health: health,
        load: 200,
        voltage_battery: (b.voltage_v() * 1000.0) as u16,
        current_battery: (b.current_a() * 100.0) as i16,
        battery_remaining: b.remaining_pct().round() as i8,
        errors_comm,
        ..apm::SYS_STATUS_DATA::DEFAULT
    })
}

/// BATTERY_STATUS of the single pack.
pub fn battery_status(world: &World) -> MavMessage {
    let b = world.autopilot.battery();
    let mut voltages = [u16::MAX; 10];
    voltages[0] = (b.voltage_v() * 1000.0) as u16;
    MavMessage::BATTERY_STATUS(apm::BATTERY_STATUS_DATA {
        current_consumed: b.consumed_mah() as i32,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: (b.current_a() * 100.0) as i16,
        id: 0,
        battery_function: apm::MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: apm::MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: b.remaining_pct().round() as i8,
    })
}

/// GPS_RAW_INT: a 3D fix with 12 satellites, or no fix when GPS is lost.
pub fn gps_raw_int(world: &World) -> MavMessage {
    let s = world.body.state();
    let g = world.to_geodetic(&s.position_enu_m);
    let ok = world.autopilot.gps_ok();
    let v = s.velocity_enu_mps;
    let cog = v.x.atan2(v.y).to_degrees().rem_euclid(360.0);
    MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
        time_usec: (world.time_s * 1e6) as u64,
        lat: if ok { deg_to_e7(g.lat_deg) } else { 0 },
        lon: if ok { deg_to_e7(g.lon_deg) } else { 0 },
        alt: if ok { (g.alt_m * 1000.0) as i32 } else { 0 },
        eph: if ok { 70 } else { u16::MAX },
        epv: if ok { 120 } else { u16::MAX },
        vel: (v.x.hypot(v.y) * 100.0) as u16,
        cog: (cog * 100.0) as u16,
        fix_type: if ok {
            apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
        } else {
            apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
        },
        satellites_visible: if ok { 12 } else { 0 },
    })
}

/// The attitude as roll, pitch, yaw of body FRD in NED (rad), and the FRD body rates.
pub fn attitude_ned(world: &World) -> (f64, f64, f64, Vector3<f64>) {
    let s = world.body.state();
    // NED = P · ENU, FRD = D · FLU.
    let p = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let d = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let r = p * s.attitude.to_rotation_matrix().into_inner() * d;
    let (roll, pitch, yaw) = Rotation3::from_matrix_unchecked(r).euler_angles();
    let w = s.rate_body_radps;
    (roll, pitch, yaw, Vector3::new(w.x, -w.y, -w.z))
}

fn attitude(world: &World) -> MavMessage {
    let (roll, pitch, yaw, w) = attitude_ned(world);
    MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
        time_boot_ms: time_boot_ms(world),
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        rollspeed: w.x as f32,
        pitchspeed: w.y as f32,
        yawspeed: w.z as f32,
    })
}

/// LOCAL_POSITION_NED relative to the EKF origin (not home), as ArduPilot's
/// get_relative_position_NED_origin.
pub fn local_position_ned(world: &World) -> MavMessage {
    let s = world.body.state();
    let p = enu_to_ned(&s.position_enu_m);
    let v = enu_to_ned(&s.velocity_enu_mps);
    MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
        time_boot_ms: time_boot_ms(world),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
    })
}

/// GLOBAL_POSITION_INT: lat/lon, AMSL and relative altitude (mm), NED velocity (cm/s).
pub fn global_position_int(world: &World) -> MavMessage {
    let s = world.body.state();
    let g = world.to_geodetic(&s.position_enu_m);
    let v = enu_to_ned(&s.velocity_enu_mps);
    let (_, _, yaw, _) = attitude_ned(world);
    MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: time_boot_ms(world),
        lat: deg_to_e7(g.lat_deg),
        lon: deg_to_e7(g.lon_deg),
        alt: (g.alt_m * 1000.0).round() as i32,
        relative_alt: ((s.position_enu_m.z - world.autopilot.home_z_m()) * 1000.0).round() as i32,
        vx: (v.x * 100.0).round() as i16,
        vy: (v.y * 100.0).round() as i16,
        vz: (v.z * 100.0).round() as i16,
        hdg: ((yaw.to_degrees().rem_euclid(360.0) * 100.0).round() as u16) % 36000,
    })
}

fn vfr_hud(world: &World) -> MavMessage {
    let s = world.body.state();
    let g = world.to_geodetic(&s.position_enu_m);
    let (_, _, yaw, _) = attitude_ned(world);
    let v = s.velocity_enu_mps;
    let v_air = v - world.env.wind_enu_mps;
    let throttle = 100.0 * s.motor_thrust_n.sum() / (4.0 * 7.5);
    MavMessage::VFR_HUD(apm::VFR_HUD_DATA {
        airspeed: v_air.norm() as f32,
        groundspeed: v.x.hypot(v.y) as f32,
        alt: g.alt_m as f32,
        climb: v.z as f32,
        heading: yaw.to_degrees().rem_euclid(360.0) as i16,
        throttle: throttle.clamp(0.0, 100.0) as u16,
    })
}

/// MOUNT_STATUS: gimbal pitch, roll, yaw in centidegrees (roll 0, yaw with the vehicle).
pub fn mount_status(world: &World) -> MavMessage {
    MavMessage::MOUNT_STATUS(apm::MOUNT_STATUS_DATA {
        pointing_a: (world.autopilot.gimbal().pitch_rad().to_degrees() * 100.0).round() as i32,
        pointing_b: 0,
        pointing_c: 0,
        target_system: 0,
        target_component: 0,
    })
}

fn ekf_status(world: &World) -> MavMessage {
    use apm::EkfStatusFlags as F;
    let mut flags =
        F::EKF_ATTITUDE | F::EKF_VELOCITY_VERT | F::EKF_POS_VERT_ABS | F::EKF_POS_VERT_AGL;
    if world.autopilot.gps_ok() {
        flags |= F::EKF_VELOCITY_HORIZ
            | F::EKF_POS_HORIZ_REL
            | F::EKF_POS_HORIZ_ABS
            | F::EKF_PRED_POS_HORIZ_REL
            | F::EKF_PRED_POS_HORIZ_ABS;
    } else {
        flags |= F::EKF_CONST_POS_MODE;
    }
    let var = if world.autopilot.gps_ok() { 0.05 } else { 1.0 };
    MavMessage::EKF_STATUS_REPORT(apm::EKF_STATUS_REPORT_DATA {
        velocity_variance: var,
        pos_horiz_variance: var,
        pos_vert_variance: 0.05,
        compass_variance: 0.05,
        terrain_alt_variance: 0.0,
        flags,
    })
}

/// HOME_POSITION once home is set: latitude, longitude, altitude AMSL; x, y, z and the
/// approach vector zero, as GCS_MAVLINK::send_home_position sends them.
pub fn home_position(world: &World) -> Option<MavMessage> {
    let h = world.to_geodetic(&world.autopilot.home_enu_m()?);
    Some(MavMessage::HOME_POSITION(apm::HOME_POSITION_DATA {
        latitude: deg_to_e7(h.lat_deg),
        longitude: deg_to_e7(h.lon_deg),
        altitude: (h.alt_m * 1000.0).round() as i32,
        q: [1.0, 0.0, 0.0, 0.0],
        ..apm::HOME_POSITION_DATA::DEFAULT
    }))
}

/// POSITION_TARGET_LOCAL_NED in GUIDED only, as GCS_MAVLINK_Copter sends it: the
/// position GUIDED holds or flies to (velocity, acceleration and yaw ignored), about the
/// EKF origin.
pub fn position_target_local_ned(world: &World) -> Option<MavMessage> {
    let ap = &world.autopilot;
    if ap.mode() != CopterMode::Guided {
        return None;
    }
    let p = enu_to_ned(&ap.guided_position_target()?);
    use crate::frames::type_mask as tm;
    Some(MavMessage::POSITION_TARGET_LOCAL_NED(
        apm::POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: time_boot_ms(world),
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            type_mask: apm::PositionTargetTypemask::from_bits_truncate(
                tm::VELOCITY_IGNORE
                    | tm::ACCELERATION_IGNORE
                    | tm::YAW_IGNORE
                    | tm::YAW_RATE_IGNORE,
            ),
            coordinate_frame: apm::MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        },
    ))
}

/// GPS_GLOBAL_ORIGIN once the EKF origin is set (GCS_MAVLINK::send_gps_global_origin):
/// latitude, longitude × 10⁷, altitude AMSL mm.
pub fn gps_global_origin(world: &World) -> Option<MavMessage> {
    if !world.autopilot.origin_known() {
        return None;
    }
    let o = world.frame.origin();
    Some(MavMessage::GPS_GLOBAL_ORIGIN(apm::GPS_GLOBAL_ORIGIN_DATA {
        latitude: deg_to_e7(o.lat_deg),
        longitude: deg_to_e7(o.lon_deg),
        altitude: (o.alt_m * 1000.0).round() as i32,
    }))
}

fn extended_sys_state(world: &World) -> MavMessage {
    let ap = &world.autopilot;
    // GCS_MAVLINK_Copter::landed_state: land_complete, is_landing(), is_taking_off().
    let landed = if !ap.flying() {
        apm::MavLandedState::MAV_LANDED_STATE_ON_GROUND
    } else if ap.mode() == CopterMode::Land {
        apm::MavLandedState::MAV_LANDED_STATE_LANDING
    } else if ap.taking_off() {
        apm::MavLandedState::MAV_LANDED_STATE_TAKEOFF
    } else {
        apm::MavLandedState::MAV_LANDED_STATE_IN_AIR
    };
    MavMessage::EXTENDED_SYS_STATE(apm::EXTENDED_SYS_STATE_DATA {
        vtol_state: apm::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: landed,
    })
}

/// CAMERA_FEEDBACK for trigger number `index` (1-based), at the vehicle's position.
pub fn camera_feedback(world: &World, index: u32) -> MavMessage {
    let s = world.body.state();
    let g = world.to_geodetic(&s.position_enu_m);
    let (roll, pitch, yaw, _) = attitude_ned(world);
    MavMessage::CAMERA_FEEDBACK(apm::CAMERA_FEEDBACK_DATA {
        time_usec: (world.time_s * 1e6) as u64,
        lat: deg_to_e7(g.lat_deg),
        lng: deg_to_e7(g.lon_deg),
        alt_msl: g.alt_m as f32,
        alt_rel: (s.position_enu_m.z - world.autopilot.home_z_m()) as f32,
        roll: roll.to_degrees() as f32,
        pitch: pitch.to_degrees() as f32,
        yaw: yaw.to_degrees() as f32,
        foc_len: 0.0,
        img_idx: index as u16,
        target_system: 0,
        cam_idx: 0,
        flags: apm::CameraFeedbackFlags::CAMERA_FEEDBACK_PHOTO,
    })
}

/// STATUSTEXT for a notice.
pub fn status_text(severity: Severity, text: &str) -> MavMessage {
    let severity = match severity {
        Severity::Info => apm::MavSeverity::MAV_SEVERITY_INFO,
        Severity::Warning => apm::MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Critical => apm::MavSeverity::MAV_SEVERITY_CRITICAL,
    };
    let mut bytes = [0u8; 50];
    let n = text.len().min(50);
    bytes[..n].copy_from_slice(&text.as_bytes()[..n]);
    MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
        severity,
        text: bytes.into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::sim::world::test_world as world;

    #[test]
    fn heartbeat_carries_the_copter_mode_and_armed_flag() {
        let mut w = world();
        let v = w.view();
        w.autopilot.set_mode(CopterMode::Guided, &v).unwrap();
        w.autopilot.arm(false).unwrap();
        let MavMessage::HEARTBEAT(h) = heartbeat(&w) else {
            panic!()
        };
        assert_eq!(h.custom_mode, 4);
        assert!(h.base_mode.bits() & BASE_MODE_SAFETY_ARMED != 0);
        assert!(h.base_mode.bits() & BASE_MODE_CUSTOM_MODE_ENABLED != 0);
        assert_eq!(h.mavtype, apm::MavType::MAV_TYPE_QUADROTOR);
        assert_eq!(h.autopilot, apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    }

    #[test]
    fn positions_go_out_in_ned_and_global() {
        let mut w = world();
        let mut s = *w.body.state();
        s.position_enu_m = Vector3::new(10.0, 20.0, 30.0); // 10 m east, 20 m north, 30 m up
        s.velocity_enu_mps = Vector3::new(1.0, 2.0, 3.0);
        // Facing east (ENU yaw 0) → NED yaw +90°.
        s.attitude = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 0.0);
        w.body.set_state(s);
        let MavMessage::LOCAL_POSITION_NED(l) = local_position_ned(&w) else {
            panic!()
        };
        assert_eq!((l.x, l.y, l.z), (20.0, 10.0, -30.0));
        assert_eq!((l.vx, l.vy, l.vz), (2.0, 1.0, -3.0));
        let MavMessage::GLOBAL_POSITION_INT(g) = global_position_int(&w) else {
            panic!()
        };
        assert_eq!(g.relative_alt, 30_000);
        assert!((g.alt - 614_000).abs() <= 1);
        assert!(g.lat > deg_to_e7(-35.363261) && g.lon > deg_to_e7(149.165230));
        assert_eq!((g.vx, g.vy, g.vz), (200, 100, -300));
        assert_eq!(g.hdg, 9000);
        let (roll, pitch, yaw, _) = attitude_ned(&w);
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12);
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn nose_up_pitch_is_positive_in_ned() {
        let mut w = world();
        let mut s = *w.body.state();
        s.position_enu_m.z = 10.0;
        // Facing north (ENU yaw π/2), nose up 10°: in FLU a rotation about body +y by −10°.
        s.attitude =
            nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2)
                * nalgebra::UnitQuaternion::from_euler_angles(0.0, -10f64.to_radians(), 0.0);
        w.body.set_state(s);
        let (roll, pitch, yaw, _) = attitude_ned(&w);
        assert!(roll.abs() < 1e-9);
        assert!((pitch - 10f64.to_radians()).abs() < 1e-9, "pitch {pitch}");
        assert!(yaw.abs() < 1e-9, "yaw {yaw}");
    }

    #[test]
    fn intervals_can_be_set_disabled_and_restored() {
        let mut st = Streams::default();
        assert_eq!(
            st.set_interval(ids::GLOBAL_POSITION_INT, 50_000.0, 0.0),
            IntervalOutcome::Set
        );
        assert!((st.interval_s(ids::GLOBAL_POSITION_INT).unwrap() - 0.05).abs() < 1e-12);
        let mut count = 0;
        let mut t = 0.0;
        while t < 1.0 - 1e-9 {
            st.due(t, |id| count += usize::from(id == ids::GLOBAL_POSITION_INT));
            t += 0.0025;
        }
        assert_eq!(count, 20);
        assert_eq!(
            st.set_interval(ids::GLOBAL_POSITION_INT, -1.0, 1.0),
            IntervalOutcome::Set
        );
        assert_eq!(st.interval_s(ids::GLOBAL_POSITION_INT), Some(0.0));
        assert_eq!(
            st.set_interval(ids::GLOBAL_POSITION_INT, 0.0, 1.0),
            IntervalOutcome::Set
        );
        assert_eq!(st.interval_s(ids::GLOBAL_POSITION_INT), Some(0.25));
        assert_eq!(
            st.set_interval(9999, 1e5, 0.0),
            IntervalOutcome::UnknownMessage
        );
        assert_eq!(
            st.set_interval(ids::HEARTBEAT, -1.0, 0.0),
            IntervalOutcome::Fixed
        );
        assert_eq!(
            st.set_interval(ids::HEARTBEAT, 1e6, 0.0),
            IntervalOutcome::Set
        );
        for id in [0, 1, 24, 30, 32, 33, 49, 74, 147, 158, 193, 242, 245] {
            assert!(build(id, &world()).is_some(), "id {id}");
        }
        // Only in GUIDED.
        assert!(build(85, &world()).is_none());
        let mut w = world();
        let v = w.view();
        w.autopilot.set_mode(CopterMode::Guided, &v).unwrap();
        assert!(build(85, &w).is_some());
    }
}

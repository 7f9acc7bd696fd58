//! Setpoint → MAVLink: SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT (position + velocity +
//! acceleration feed-forward + yaw, or a position-only hold), the gimbal's region of
//! interest (DO_SET_ROI_LOCATION or GIMBAL_MANAGER_SET_PITCHYAW) and camera triggers
//! (DO_DIGICAM_CONTROL or IMAGE_START_CAPTURE). Pure encoding: no I/O, no allocation.

use crate::frames::{FrameLink, TargetFields, yaw_enu_to_ned};
use crate::msg::{GeoOrigin, Setpoint};
use mavlink::dialects::ardupilotmega::{
    COMMAND_LONG_DATA, GIMBAL_MANAGER_SET_PITCHYAW_DATA, GimbalManagerFlags, MavCmd, MavFrame,
    MavMessage, PositionTargetTypemask, SET_POSITION_TARGET_GLOBAL_INT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use nalgebra::Vector3;
use planner_core::geo::{GeoError, Geodetic};
use std::str::FromStr;

/// Which SET_POSITION_TARGET_* message carries the setpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TargetFrame {
    /// SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED about the EKF origin.
    #[default]
    LocalNed,
    /// SET_POSITION_TARGET_GLOBAL_INT in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT.
    GlobalInt,
}

/// How the gimbal is pointed at the look-at point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GimbalProtocol {
    /// COMMAND_LONG MAV_CMD_DO_SET_ROI_LOCATION (altitude relative to home).
    #[default]
    Roi,
    /// GIMBAL_MANAGER_SET_PITCHYAW (gimbal protocol v2), earth-frame yaw.
    GimbalV2,
}

/// How a photo is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CameraProtocol {
    /// COMMAND_LONG MAV_CMD_DO_DIGICAM_CONTROL, param5 = 1 (shoot).
    #[default]
    Digicam,
    /// COMMAND_LONG MAV_CMD_IMAGE_START_CAPTURE, one image.
    ImageCapture,
}

/// A configuration word that is not one of the documented choices.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} must be one of {choices}, got {given:?}")]
pub struct ChoiceError {
    /// Which setting.
    pub what: &'static str,
    /// The accepted words.
    pub choices: &'static str,
    /// What was given.
    pub given: String,
}

macro_rules! choice {
    ($t:ty, $what:literal, $choices:literal, { $($word:literal => $v:expr),* }) => {
        impl FromStr for $t {
            type Err = ChoiceError;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                match s {
                    $($word => Ok($v),)*
                    _ => Err(ChoiceError { what: $what, choices: $choices, given: s.to_string() }),
                }
            }
        }
    };
}

choice!(TargetFrame, "--target-frame", "local-ned, global-int", {
    "local-ned" => TargetFrame::LocalNed, "global-int" => TargetFrame::GlobalInt });
choice!(GimbalProtocol, "--gimbal", "roi, gimbal-v2", {
    "roi" => GimbalProtocol::Roi, "gimbal-v2" => GimbalProtocol::GimbalV2 });
choice!(CameraProtocol, "--camera", "digicam, image-capture", {
    "digicam" => CameraProtocol::Digicam, "image-capture" => CameraProtocol::ImageCapture });

/// Settings of the writer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WriterConfig {
    /// Target message.
    pub frame: TargetFrame,
    /// Gimbal protocol.
    pub gimbal: GimbalProtocol,
    /// Camera protocol.
    pub camera: CameraProtocol,
    /// Autopilot system id.
    pub target_system: u8,
    /// Autopilot component id.
    pub target_component: u8,
    /// An ROI is re-sent when the look-at point moved more than this, m. Default 0.5.
    pub roi_min_move_m: f64,
    /// …or when the last one is older than this, s. Default 1.0.
    pub roi_period_s: f64,
    /// GIMBAL_MANAGER_SET_PITCHYAW period, s. Default 0.1.
    pub gimbal_v2_period_s: f64,
}

impl Default for WriterConfig {
    fn default() -> Self {
        WriterConfig {
            frame: TargetFrame::LocalNed,
            gimbal: GimbalProtocol::Roi,
            camera: CameraProtocol::Digicam,
            target_system: 1,
            target_component: 1,
            roi_min_move_m: 0.5,
            roi_period_s: 1.0,
            gimbal_v2_period_s: 0.1,
        }
    }
}

/// The autopilot's reference points as its telemetry last reported them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AutopilotFrames {
    /// The EKF origin (GPS_GLOBAL_ORIGIN): origin of LOCAL_NED targets and of
    /// LOCAL_POSITION_NED.
    pub ekf_origin: Option<GeoOrigin>,
    /// Home (HOME_POSITION): relative altitudes (GLOBAL_RELATIVE_ALT_INT, ROI) are above it.
    pub home: Option<GeoOrigin>,
}

/// Why a setpoint could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum WriteError {
    /// No GPS_GLOBAL_ORIGIN from the autopilot yet: LOCAL_NED targets and
    /// LOCAL_POSITION_NED are about the EKF origin, so nothing can be sent before it is
    /// known.
    #[error(
        "EKF origin not known yet: the autopilot has not answered GPS_GLOBAL_ORIGIN (no GPS fix?)"
    )]
    NoEkfOrigin,
    /// No HOME_POSITION from the autopilot yet: relative altitudes (global-int targets,
    /// ROI) are above home.
    #[error("home position not known yet: the autopilot has not sent HOME_POSITION")]
    NoHome,
    /// The setpoint's origin or home is not a valid geodetic position.
    #[error("invalid origin or home: {0}")]
    Geo(#[from] GeoError),
}

fn geodetic(o: &GeoOrigin) -> Geodetic {
    Geodetic::new(o.lat_deg, o.lon_deg, o.alt_amsl_m)
}

/// Encodes setpoints for one autopilot; caches the frame conversion per (origin, home).
#[derive(Debug, Clone)]
pub struct SetpointWriter {
    config: WriterConfig,
    link: Option<FrameLink>,
    last_roi: Option<(f64, Vector3<f64>)>,
    last_gimbal_s: f64,
    image_seq: u32,
}

impl SetpointWriter {
    /// A writer with `config`.
    pub fn new(config: WriterConfig) -> Self {
        SetpointWriter {
            config,
            link: None,
            last_roi: None,
            last_gimbal_s: f64::NEG_INFINITY,
            image_seq: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &WriterConfig {
        &self.config
    }

    /// Sets the autopilot address.
    pub fn set_target(&mut self, target_system: u8, target_component: u8) {
        self.config.target_system = target_system;
        self.config.target_component = target_component;
    }

    /// Whether setpoints can be encoded with these reference points: local-ned needs the
    /// EKF origin, global-int also home (its stale hold converts LOCAL_POSITION_NED about
    /// the EKF origin to an altitude above home).
    pub fn ready(&self, frames: &AutopilotFrames) -> Result<(), WriteError> {
        frames.ekf_origin.ok_or(WriteError::NoEkfOrigin)?;
        if self.config.frame == TargetFrame::GlobalInt {
            frames.home.ok_or(WriteError::NoHome)?;
        }
        Ok(())
    }

    /// Home altitude AMSL for relative altitudes, m.
    fn home_alt(&self, frames: &AutopilotFrames) -> Result<f64, WriteError> {
        Ok(frames.home.ok_or(WriteError::NoHome)?.alt_amsl_m)
    }

    fn frame_link(
        &mut self,
        origin: &GeoOrigin,
        frames: &AutopilotFrames,
    ) -> Result<FrameLink, WriteError> {
        self.ready(frames)?;
        let local = geodetic(&frames.ekf_origin.ok_or(WriteError::NoEkfOrigin)?);
        let origin = geodetic(origin);
        match self.link {
            Some(l) if l.origin() == origin && l.ekf_origin() == local => Ok(l),
            _ => {
                let l = FrameLink::new(origin, local)?;
                self.link = Some(l);
                Ok(l)
            }
        }
    }

    /// SET_POSITION_TARGET_* for a streaming setpoint: position + velocity + acceleration +
    /// yaw (type_mask 2048), or position + yaw only when `hold` (type_mask 2552).
    pub fn position_target(
        &mut self,
        sp: &Setpoint,
        frames: &AutopilotFrames,
        hold: bool,
        time_boot_ms: u32,
    ) -> Result<MavMessage, WriteError> {
        let l = self.frame_link(&sp.origin, frames)?;
        let fields = if hold {
            TargetFields::POSITION_YAW
        } else {
            TargetFields::POS_VEL_ACC_YAW
        };
        let p = Vector3::from(sp.position_enu_m);
        let (v, a) = if hold {
            (Vector3::zeros(), Vector3::zeros())
        } else {
            (
                l.vector_to_ned(&Vector3::from(sp.velocity_enu_mps)),
                l.vector_to_ned(&Vector3::from(sp.acceleration_enu_mps2)),
            )
        };
        let yaw = l.yaw_to_ned(sp.yaw_rad);
        self.encode(&l, frames, &p, &v, &a, yaw, fields, time_boot_ms)
    }

    /// A position-only hold (with yaw) at `position_enu_m` about the EKF origin (where
    /// LOCAL_POSITION_NED puts the vehicle), in the configured target frame: what the link
    /// sends when setpoints go stale. `yaw_enu_rad` is the vehicle's current yaw.
    pub fn hold_at(
        &mut self,
        position_enu_m: &Vector3<f64>,
        yaw_enu_rad: f64,
        frames: &AutopilotFrames,
        time_boot_ms: u32,
    ) -> Result<MavMessage, WriteError> {
        let ekf = frames.ekf_origin.ok_or(WriteError::NoEkfOrigin)?;
        let l = self.frame_link(&ekf, frames)?;
        let z = Vector3::zeros();
        self.encode(
            &l,
            frames,
            position_enu_m,
            &z,
            &z,
            yaw_enu_to_ned(yaw_enu_rad),
            TargetFields::POSITION_YAW,
            time_boot_ms,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn encode(
        &self,
        l: &FrameLink,
        frames: &AutopilotFrames,
        p_enu: &Vector3<f64>,
        v_ned: &Vector3<f64>,
        a_ned: &Vector3<f64>,
        yaw_ned: f64,
        fields: TargetFields,
        time_boot_ms: u32,
    ) -> Result<MavMessage, WriteError> {
        let type_mask = PositionTargetTypemask::from_bits_truncate(fields.type_mask());
        Ok(match self.config.frame {
            TargetFrame::LocalNed => {
                let p = l.position_to_local_ned(p_enu);
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
                    time_boot_ms,
                    x: p.x as f32,
                    y: p.y as f32,
                    z: p.z as f32,
                    vx: v_ned.x as f32,
                    vy: v_ned.y as f32,
                    vz: v_ned.z as f32,
                    afx: a_ned.x as f32,
                    afy: a_ned.y as f32,
                    afz: a_ned.z as f32,
                    yaw: yaw_ned as f32,
                    yaw_rate: 0.0,
                    type_mask,
                    target_system: self.config.target_system,
                    target_component: self.config.target_component,
                    coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                })
            }
            TargetFrame::GlobalInt => {
                let g = l.position_to_global_int(p_enu, self.home_alt(frames)?);
                // Frame 6, the one ArduPilot and PX4 documents name for this message (the
                // XML marks it superseded by 3; ArduPilot accepts both).
                #[allow(deprecated)]
                let coordinate_frame = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
                MavMessage::SET_POSITION_TARGET_GLOBAL_INT(SET_POSITION_TARGET_GLOBAL_INT_DATA {
                    time_boot_ms,
                    lat_int: g.lat_int,
                    lon_int: g.lon_int,
                    alt: g.relative_alt_m as f32,
                    vx: v_ned.x as f32,
                    vy: v_ned.y as f32,
                    vz: v_ned.z as f32,
                    afx: a_ned.x as f32,
                    afy: a_ned.y as f32,
                    afz: a_ned.z as f32,
                    yaw: yaw_ned as f32,
                    yaw_rate: 0.0,
                    type_mask,
                    target_system: self.config.target_system,
                    target_component: self.config.target_component,
                    coordinate_frame,
                })
            }
        })
    }

    /// The gimbal command for this setpoint's look-at point, if one is due: ROI when the
    /// point moved or the last ROI is old; GIMBAL_MANAGER_SET_PITCHYAW at its period, aimed
    /// from `vehicle_enu_m` (about the EKF origin).
    pub fn gimbal(
        &mut self,
        now_s: f64,
        sp: &Setpoint,
        frames: &AutopilotFrames,
        vehicle_enu_m: &Vector3<f64>,
    ) -> Result<Option<MavMessage>, WriteError> {
        let l = self.frame_link(&sp.origin, frames)?;
        let look_home = l.position_to_local_enu(&Vector3::from(sp.look_at_enu_m));
        match self.config.gimbal {
            GimbalProtocol::Roi => {
                let due = match self.last_roi {
                    None => true,
                    Some((t, p)) => {
                        (p - look_home).norm() > self.config.roi_min_move_m
                            || now_s - t >= self.config.roi_period_s
                    }
                };
                if !due {
                    return Ok(None);
                }
                let g = l.position_to_global_int(
                    &Vector3::from(sp.look_at_enu_m),
                    self.home_alt(frames)?,
                );
                self.last_roi = Some((now_s, look_home));
                Ok(Some(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                    command: MavCmd::MAV_CMD_DO_SET_ROI_LOCATION,
                    param1: 0.0, // gimbal device id: all
                    param5: (g.lat_int as f64 * 1e-7) as f32,
                    param6: (g.lon_int as f64 * 1e-7) as f32,
                    param7: g.relative_alt_m as f32,
                    target_system: self.config.target_system,
                    target_component: self.config.target_component,
                    ..COMMAND_LONG_DATA::DEFAULT
                })))
            }
            GimbalProtocol::GimbalV2 => {
                if now_s - self.last_gimbal_s < self.config.gimbal_v2_period_s {
                    return Ok(None);
                }
                self.last_gimbal_s = now_s;
                let (pitch, yaw_ned) = pitch_yaw_towards(vehicle_enu_m, &look_home);
                Ok(Some(MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(
                    GIMBAL_MANAGER_SET_PITCHYAW_DATA {
                        flags: GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_YAW_LOCK
                            | GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME,
                        pitch: pitch as f32,
                        yaw: yaw_ned as f32,
                        pitch_rate: f32::NAN,
                        yaw_rate: f32::NAN,
                        target_system: self.config.target_system,
                        target_component: self.config.target_component,
                        gimbal_device_id: 0,
                    },
                )))
            }
        }
    }

    /// The MAV_CMD a capture is sent as (its COMMAND_ACKs are the captures' outcomes).
    pub fn camera_command(&self) -> MavCmd {
        match self.config.camera {
            CameraProtocol::Digicam => MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
            CameraProtocol::ImageCapture => MavCmd::MAV_CMD_IMAGE_START_CAPTURE,
        }
    }

    /// MAV_CMD_DO_SET_ROI_NONE: the gimbal (and, after an ROI, the vehicle's yaw) back to
    /// the autopilot's default. Sent when a session ends.
    pub fn roi_none(&mut self) -> MavMessage {
        self.last_roi = None;
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_DO_SET_ROI_NONE,
            target_system: self.config.target_system,
            target_component: self.config.target_component,
            ..COMMAND_LONG_DATA::DEFAULT
        })
    }

    /// The camera command for one photo.
    pub fn camera_trigger(&mut self) -> MavMessage {
        self.image_seq = self.image_seq.wrapping_add(1);
        let mut c = COMMAND_LONG_DATA {
            target_system: self.config.target_system,
            target_component: self.config.target_component,
            ..COMMAND_LONG_DATA::DEFAULT
        };
        match self.config.camera {
            CameraProtocol::Digicam => {
                c.command = MavCmd::MAV_CMD_DO_DIGICAM_CONTROL;
                c.param5 = 1.0; // shoot
                // param7 is the test-shot flag (1: not counted), not an identity: 0.
            }
            CameraProtocol::ImageCapture => {
                c.command = MavCmd::MAV_CMD_IMAGE_START_CAPTURE;
                c.param1 = 0.0; // all cameras
                c.param2 = 0.0; // no interval
                c.param3 = 1.0; // one image
                c.param4 = self.image_seq as f32; // sequence number
            }
        }
        MavMessage::COMMAND_LONG(c)
    }
}

/// Gimbal pitch (rad, negative down) and earth-frame NED yaw (rad, CW from north) that
/// look from `from_enu` at `to_enu` (both ENU about the same origin).
pub fn pitch_yaw_towards(from_enu: &Vector3<f64>, to_enu: &Vector3<f64>) -> (f64, f64) {
    let d = to_enu - from_enu;
    let horizontal = (d.x * d.x + d.y * d.y).sqrt();
    let pitch = d.z.atan2(horizontal);
    let yaw_enu = d.y.atan2(d.x);
    (pitch, yaw_enu_to_ned(yaw_enu))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::type_mask;
    use crate::msg::setpoint_flags;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    fn home() -> GeoOrigin {
        GeoOrigin {
            lat_deg: 37.4275,
            lon_deg: -122.1702,
            alt_amsl_m: 30.0,
        }
    }

    fn frames() -> AutopilotFrames {
        AutopilotFrames {
            ekf_origin: Some(home()),
            home: Some(home()),
        }
    }

    fn sp() -> Setpoint {
        let mut s = Setpoint::at_rest(1, 1, home(), [10.0, 20.0, 5.0], 0.0);
        s.velocity_enu_mps = [1.0, 2.0, 0.5];
        s.acceleration_enu_mps2 = [0.1, -0.2, 0.3];
        s.yaw_rad = FRAC_PI_2; // facing north
        s
    }

    #[test]
    fn local_ned_target_has_the_guided_mask_and_ned_values() {
        let mut w = SetpointWriter::new(WriterConfig::default());
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) =
            w.position_target(&sp(), &frames(), false, 42).unwrap()
        else {
            panic!("wrong message")
        };
        assert_eq!(m.type_mask.bits(), 2048);
        assert_eq!(m.type_mask.bits() | type_mask::YAW_IGNORE, 3072);
        assert_eq!(m.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!((m.x, m.y, m.z), (20.0, 10.0, -5.0));
        assert_eq!((m.vx, m.vy, m.vz), (2.0, 1.0, -0.5));
        assert_eq!((m.afx, m.afy, m.afz), (-0.2, 0.1, -0.3));
        assert!(m.yaw.abs() < 1e-6, "north is NED yaw 0");
        assert_eq!(
            (m.time_boot_ms, m.target_system, m.target_component),
            (42, 1, 1)
        );
    }

    #[test]
    fn hold_is_position_and_yaw_only() {
        let mut w = SetpointWriter::new(WriterConfig::default());
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) = w
            .hold_at(&Vector3::new(1.0, 2.0, 3.0), 0.0, &frames(), 0)
            .unwrap()
        else {
            panic!()
        };
        assert_eq!(m.type_mask.bits(), type_mask::POSITION_YAW);
        let f = TargetFields::from_type_mask(m.type_mask.bits());
        assert!(f.position && f.yaw && !f.velocity && !f.acceleration && !f.yaw_rate);
        assert_eq!((m.x, m.y, m.z), (2.0, 1.0, -3.0));
        assert!(
            (m.yaw as f64 - FRAC_PI_2).abs() < 1e-6,
            "east is NED yaw π/2"
        );
    }

    #[test]
    fn global_int_target() {
        let mut w = SetpointWriter::new(WriterConfig {
            frame: TargetFrame::GlobalInt,
            ..WriterConfig::default()
        });
        let mut s = sp();
        s.position_enu_m = [0.0, 0.0, 15.0];
        let MavMessage::SET_POSITION_TARGET_GLOBAL_INT(m) =
            w.position_target(&s, &frames(), false, 0).unwrap()
        else {
            panic!()
        };
        assert_eq!(
            m.coordinate_frame as u32, 6,
            "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT"
        );
        assert_eq!((m.lat_int, m.lon_int), (374_275_000, -1_221_702_000));
        assert!((m.alt - 15.0).abs() < 1e-4);
        assert_eq!(m.type_mask.bits(), 2048);
    }

    #[test]
    fn nothing_without_the_ekf_origin_and_global_int_needs_home() {
        let mut w = SetpointWriter::new(WriterConfig::default());
        let only_home = AutopilotFrames {
            ekf_origin: None,
            home: Some(home()),
        };
        assert_eq!(
            w.position_target(&sp(), &only_home, false, 0),
            Err(WriteError::NoEkfOrigin)
        );
        let only_origin = AutopilotFrames {
            ekf_origin: Some(home()),
            home: None,
        };
        assert!(w.position_target(&sp(), &only_origin, false, 0).is_ok());
        let mut g = SetpointWriter::new(WriterConfig {
            frame: TargetFrame::GlobalInt,
            ..WriterConfig::default()
        });
        assert_eq!(g.ready(&only_origin), Err(WriteError::NoHome));
        assert_eq!(
            g.position_target(&sp(), &only_origin, false, 0),
            Err(WriteError::NoHome)
        );
    }

    #[test]
    fn local_ned_is_about_the_ekf_origin_not_home() {
        // The autopilot was powered up 30 m east and 40 m south of home (the launch point,
        // the setpoints' origin): a setpoint at home is at NED (40, −30) about the origin.
        let ekf = planner_core::geo::LocalFrame::new(geodetic(&home()))
            .unwrap()
            .to_geodetic(&Vector3::new(30.0, -40.0, 0.0));
        let f = AutopilotFrames {
            ekf_origin: Some(GeoOrigin {
                lat_deg: ekf.lat_deg,
                lon_deg: ekf.lon_deg,
                alt_amsl_m: ekf.alt_m,
            }),
            home: Some(home()),
        };
        let mut w = SetpointWriter::new(WriterConfig::default());
        let mut s = sp();
        s.position_enu_m = [0.0, 0.0, 10.0];
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) =
            w.position_target(&s, &f, false, 0).unwrap()
        else {
            panic!()
        };
        assert!(
            (m.x - 40.0).abs() < 1e-3 && (m.y + 30.0).abs() < 1e-3,
            "{m:?}"
        );
        assert!((m.z + 10.0).abs() < 1e-3);
        // The hold is given about the EKF origin already (LOCAL_POSITION_NED): unchanged.
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(h) =
            w.hold_at(&Vector3::new(1.0, 2.0, 3.0), 0.0, &f, 0).unwrap()
        else {
            panic!()
        };
        assert!((h.x - 2.0).abs() < 1e-4 && (h.y - 1.0).abs() < 1e-4 && (h.z + 3.0).abs() < 1e-4);
    }

    #[test]
    fn global_int_hold_is_above_home() {
        // Home 4 m above the EKF origin (set in flight): a hold 10 m above the origin is
        // 6 m above home, at the origin's latitude and longitude.
        let mut h = home();
        h.alt_amsl_m += 4.0;
        let f = AutopilotFrames {
            ekf_origin: Some(home()),
            home: Some(h),
        };
        let mut w = SetpointWriter::new(WriterConfig {
            frame: TargetFrame::GlobalInt,
            ..WriterConfig::default()
        });
        let MavMessage::SET_POSITION_TARGET_GLOBAL_INT(m) = w
            .hold_at(&Vector3::new(0.0, 0.0, 10.0), 0.0, &f, 0)
            .unwrap()
        else {
            panic!()
        };
        assert_eq!((m.lat_int, m.lon_int), (374_275_000, -1_221_702_000));
        assert!((m.alt - 6.0).abs() < 1e-4, "{}", m.alt);
        assert_eq!(m.type_mask.bits(), type_mask::POSITION_YAW);
    }

    #[test]
    fn roi_is_rate_limited_and_relative_to_home() {
        let mut w = SetpointWriter::new(WriterConfig::default());
        let mut s = sp();
        s.flags |= setpoint_flags::LOOK_AT_VALID;
        s.look_at_enu_m = [0.0, 0.0, 2.0];
        let v = Vector3::zeros();
        let Some(MavMessage::COMMAND_LONG(c)) = w.gimbal(0.0, &s, &frames(), &v).unwrap() else {
            panic!()
        };
        assert_eq!(c.command, MavCmd::MAV_CMD_DO_SET_ROI_LOCATION);
        assert!((c.param5 as f64 - 37.4275).abs() < 1e-5);
        assert!((c.param7 - 2.0).abs() < 1e-4);
        assert_eq!(w.gimbal(0.1, &s, &frames(), &v).unwrap(), None);
        s.look_at_enu_m = [1.0, 0.0, 2.0];
        assert!(w.gimbal(0.2, &s, &frames(), &v).unwrap().is_some());
        assert!(w.gimbal(1.3, &s, &frames(), &v).unwrap().is_some());
    }

    #[test]
    fn gimbal_v2_points_down_and_along_the_bearing() {
        let (pitch, yaw) = pitch_yaw_towards(
            &Vector3::new(0.0, 0.0, 10.0),
            &Vector3::new(10.0, 10.0, 0.0),
        );
        assert!((pitch + (10.0f64).atan2(200f64.sqrt())).abs() < 1e-12);
        assert!((yaw - FRAC_PI_4).abs() < 1e-12, "north-east is NED yaw π/4");
        let mut w = SetpointWriter::new(WriterConfig {
            gimbal: GimbalProtocol::GimbalV2,
            ..WriterConfig::default()
        });
        let s = sp();
        let v = Vector3::new(0.0, 0.0, 10.0);
        let Some(MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(g)) =
            w.gimbal(0.0, &s, &frames(), &v).unwrap()
        else {
            panic!()
        };
        assert!(
            g.flags
                .contains(GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_YAW_LOCK)
        );
        assert!(g.pitch < 0.0);
        assert_eq!(w.gimbal(0.05, &s, &frames(), &v).unwrap(), None);
    }

    #[test]
    fn camera_commands() {
        let mut w = SetpointWriter::new(WriterConfig::default());
        let MavMessage::COMMAND_LONG(c) = w.camera_trigger() else {
            panic!()
        };
        assert_eq!(
            (c.command, c.param5),
            (MavCmd::MAV_CMD_DO_DIGICAM_CONTROL, 1.0)
        );
        let mut w = SetpointWriter::new(WriterConfig {
            camera: CameraProtocol::ImageCapture,
            ..WriterConfig::default()
        });
        let MavMessage::COMMAND_LONG(c) = w.camera_trigger() else {
            panic!()
        };
        assert_eq!(
            (c.command, c.param3, c.param4),
            (MavCmd::MAV_CMD_IMAGE_START_CAPTURE, 1.0, 1.0)
        );
        let MavMessage::COMMAND_LONG(c) = w.camera_trigger() else {
            panic!()
        };
        assert_eq!(c.param4, 2.0);
    }

    #[test]
    fn choices_parse_and_name_the_flag() {
        assert_eq!(
            "global-int".parse::<TargetFrame>(),
            Ok(TargetFrame::GlobalInt)
        );
        assert_eq!(
            "gimbal-v2".parse::<GimbalProtocol>(),
            Ok(GimbalProtocol::GimbalV2)
        );
        assert_eq!(
            "image-capture".parse::<CameraProtocol>(),
            Ok(CameraProtocol::ImageCapture)
        );
        let e = "ned".parse::<TargetFrame>().unwrap_err();
        assert!(e.to_string().contains("--target-frame") && e.to_string().contains("local-ned"));
    }
}

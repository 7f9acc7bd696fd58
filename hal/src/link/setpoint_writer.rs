//! Setpoint → MAVLink: SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT (position + velocity +
//! acceleration feed-forward + yaw, or a position-only hold), the gimbal's region of
//! interest (DO_SET_ROI_LOCATION or GIMBAL_MANAGER_SET_PITCHYAW) and camera triggers
//! (DO_DIGICAM_CONTROL or IMAGE_START_CAPTURE). Pure encoding: no I/O, no allocation.

use crate::frames::{FrameLink, TargetFields, yaw_enu_to_ned};
use crate::msg::{GeoOrigin, Setpoint, setpoint_flags};
use mavlink::dialects::ardupilotmega::{
    COMMAND_INT_DATA, COMMAND_LONG_DATA, GIMBAL_MANAGER_SET_PITCHYAW_DATA, GimbalManagerFlags,
    MavCmd, MavFrame, MavMessage, PositionTargetTypemask, SET_POSITION_TARGET_GLOBAL_INT_DATA,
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
///
/// Never a DO_SET_ROI_LOCATION addressed to no gimbal (param1 = 0): ArduCopter hands that
/// one to the vehicle (GCS_Common.cpp `handle_command_do_set_roi_location` →
/// GCS_MAVLINK_Copter `handle_command_do_set_roi` → autoyaw.cpp `AutoYaw::set_roi`), which
/// turns the nose to the ROI whenever the mount has no pan axis and fights the streamed
/// yaw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GimbalProtocol {
    /// COMMAND_LONG MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: the setpoint's gimbal pitch (or the
    /// pitch towards the look-at point), yaw 0 in the body frame (the camera looks along
    /// the nose, which the streamed yaw steers). AP_Mount only; never the vehicle's yaw.
    #[default]
    Pitch,
    /// COMMAND_INT MAV_CMD_DO_SET_ROI_LOCATION, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (6), lat/lon
    /// × 10⁷, param1 = `gimbal_device_id`: AP_Mount only (ArduPilot with
    /// `handle_command_do_set_roi_location`; older firmware ignores param1 and takes the
    /// vehicle's yaw as above).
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
choice!(GimbalProtocol, "--gimbal", "pitch, roi, gimbal-v2", {
    "pitch" => GimbalProtocol::Pitch, "roi" => GimbalProtocol::Roi, "gimbal-v2" => GimbalProtocol::GimbalV2 });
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
    /// The gimbal ROI and pitch commands address: 1..=6 the autopilot's mount instance
    /// (MNTn), or a MAVLink gimbal's component id. Never 0 (that ROI is the vehicle's).
    /// Default 1.
    pub gimbal_device_id: u8,
    /// A pitch command is re-sent when the pitch changed more than this, rad. Default
    /// 0.5° (and every `roi_period_s`).
    pub pitch_min_change_rad: f64,
}

impl Default for WriterConfig {
    fn default() -> Self {
        WriterConfig {
            frame: TargetFrame::LocalNed,
            gimbal: GimbalProtocol::Pitch,
            camera: CameraProtocol::Digicam,
            target_system: 1,
            target_component: 1,
            roi_min_move_m: 0.5,
            roi_period_s: 1.0,
            gimbal_v2_period_s: 0.1,
            gimbal_device_id: 1,
            pitch_min_change_rad: 0.5f64.to_radians(),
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
    last_pitch: Option<(f64, f64)>,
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
            last_pitch: None,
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
    /// yaw + yaw rate (type_mask 0: ArduCopter's ModeGuided::set_yaw_state takes the yaw
    /// with its rate, AutoYaw ANGLE_RATE, and integrates the rate between setpoints), or
    /// position + yaw only when `hold` (type_mask 2552).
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
            TargetFields {
                yaw_rate: true,
                ..TargetFields::POS_VEL_ACC_YAW
            }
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
        // CCW seen from above (ENU) → clockwise (NED); the frames' small rotation about
        // the vertical does not change a rate.
        let yaw_rate = if hold {
            0.0
        } else {
            crate::frames::yaw_rate_enu_to_ned(sp.yaw_rate_radps)
        };
        self.encode(
            &l,
            frames,
            &p,
            &v,
            &a,
            (yaw, yaw_rate),
            fields,
            time_boot_ms,
        )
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
            (yaw_enu_to_ned(yaw_enu_rad), 0.0),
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
        (yaw_ned, yaw_rate_ned): (f64, f64),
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
                    yaw_rate: yaw_rate_ned as f32,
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
                    yaw_rate: yaw_rate_ned as f32,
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
        let look_at = sp.flags & setpoint_flags::LOOK_AT_VALID != 0;
        let pitch_given = sp.flags & setpoint_flags::GIMBAL_PITCH_VALID != 0;
        let usable = match self.config.gimbal {
            GimbalProtocol::Pitch => look_at || pitch_given,
            GimbalProtocol::Roi | GimbalProtocol::GimbalV2 => look_at,
        };
        if !usable {
            return Ok(None);
        }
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
                // COMMAND_INT: lat/lon × 10⁷ (a COMMAND_LONG's f32 degrees step ≈ 1 m here).
                #[allow(deprecated)]
                let frame = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
                Ok(Some(MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                    command: MavCmd::MAV_CMD_DO_SET_ROI_LOCATION,
                    frame,
                    param1: f32::from(self.gimbal_device_id()),
                    x: g.lat_int,
                    y: g.lon_int,
                    z: g.relative_alt_m as f32,
                    target_system: self.config.target_system,
                    target_component: self.config.target_component,
                    ..COMMAND_INT_DATA::DEFAULT
                })))
            }
            GimbalProtocol::Pitch => {
                let pitch = if pitch_given {
                    sp.gimbal_pitch_rad
                } else {
                    pitch_yaw_towards(vehicle_enu_m, &look_home).0
                };
                let due = match self.last_pitch {
                    None => true,
                    Some((t, p)) => {
                        (p - pitch).abs() > self.config.pitch_min_change_rad
                            || now_s - t >= self.config.roi_period_s
                    }
                };
                if !due {
                    return Ok(None);
                }
                self.last_pitch = Some((now_s, pitch));
                Ok(Some(self.pitch_command(pitch)))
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

    /// The gimbal id the commands address (0 is refused: it means the vehicle's ROI).
    fn gimbal_device_id(&self) -> u8 {
        self.config.gimbal_device_id.max(1)
    }

    /// MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW (COMMAND_LONG): `pitch_rad` (0 level, negative
    /// down), yaw 0 in the body frame (flags 0: no YAW_LOCK), rates NaN, param7 the gimbal.
    /// AP_Mount::handle_command_do_gimbal_manager_pitchyaw takes angles only when pitch
    /// and yaw are both given (degrees).
    fn pitch_command(&self, pitch_rad: f64) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
            param1: pitch_rad.to_degrees() as f32,
            param2: 0.0,
            param3: f32::NAN,
            param4: f32::NAN,
            param5: 0.0,
            param6: 0.0,
            param7: f32::from(self.gimbal_device_id()),
            target_system: self.config.target_system,
            target_component: self.config.target_component,
            confirmation: 0,
        })
    }

    /// What ends the session's gimbal targeting, if anything was sent: for `roi`,
    /// MAV_CMD_DO_SET_ROI_NONE (COMMAND_INT, param1 the gimbal: only the mount's ROI is
    /// cleared and the mount goes back to its default mode, AP_Mount_Backend::
    /// clear_roi_target); for `pitch`, the gimbal back level ahead (the mount stays in
    /// MAVLink targeting; a pilot's gimbal stick puts it in RC targeting by itself,
    /// AP_Mount_Backend::set_rctargeting_on_rcinput_change — a MOUNT_CONFIGURE to RC
    /// targeting would instead jump the camera to the middle of the RC range, −35° with
    /// the default limits); `gimbal-v2` needs nothing (its targets are re-sent at 10 Hz or
    /// not at all).
    pub fn release_gimbal(&mut self) -> Option<MavMessage> {
        match self.config.gimbal {
            GimbalProtocol::Roi => {
                self.last_roi.take()?;
                #[allow(deprecated)]
                let frame = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
                Some(MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                    command: MavCmd::MAV_CMD_DO_SET_ROI_NONE,
                    frame,
                    param1: f32::from(self.gimbal_device_id()),
                    target_system: self.config.target_system,
                    target_component: self.config.target_component,
                    ..COMMAND_INT_DATA::DEFAULT
                }))
            }
            GimbalProtocol::Pitch => {
                self.last_pitch.take()?;
                Some(self.pitch_command(0.0))
            }
            GimbalProtocol::GimbalV2 => None,
        }
    }

    /// Whether `cmd` is one of the gimbal commands this protocol sends.
    pub fn is_gimbal_command(&self, cmd: MavCmd) -> bool {
        match self.config.gimbal {
            GimbalProtocol::Roi => matches!(
                cmd,
                MavCmd::MAV_CMD_DO_SET_ROI_LOCATION | MavCmd::MAV_CMD_DO_SET_ROI_NONE
            ),
            GimbalProtocol::Pitch => matches!(cmd, MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW),
            GimbalProtocol::GimbalV2 => false,
        }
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
        s.yaw_rate_radps = 0.25; // turning left (CCW)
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
        // Everything in use: position, velocity, acceleration, yaw and its rate.
        assert_eq!(m.type_mask.bits(), 0);
        assert_eq!(
            m.type_mask.bits() | type_mask::YAW_IGNORE | type_mask::YAW_RATE_IGNORE,
            3072
        );
        // The yaw-rate feed-forward, clockwise as NED counts it.
        assert!((m.yaw_rate + 0.25).abs() < 1e-6, "{}", m.yaw_rate);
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
        assert_eq!(m.type_mask.bits(), 0);
        assert!((m.yaw_rate + 0.25).abs() < 1e-6);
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
    fn roi_is_a_command_int_for_the_gimbal_rate_limited_and_relative_to_home() {
        let mut w = SetpointWriter::new(WriterConfig {
            gimbal: GimbalProtocol::Roi,
            ..WriterConfig::default()
        });
        let mut s = sp();
        s.flags |= setpoint_flags::LOOK_AT_VALID;
        s.look_at_enu_m = [0.0, 0.0, 2.0];
        let v = Vector3::zeros();
        let Some(MavMessage::COMMAND_INT(c)) = w.gimbal(0.0, &s, &frames(), &v).unwrap() else {
            panic!("not a COMMAND_INT")
        };
        assert_eq!(c.command, MavCmd::MAV_CMD_DO_SET_ROI_LOCATION);
        assert_eq!(c.frame as u32, 6, "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT");
        // param1 addresses the gimbal: 0 would hand the ROI to the vehicle's yaw.
        assert_eq!(c.param1, 1.0);
        // Degrees × 10⁷, no f32 rounding (an f32 of 37.4275° is off by ~0.2 m, of
        // -122.17° by ~0.4 m: steps of ~1 m as the point moves).
        assert_eq!((c.x, c.y), (374_275_000, -1_221_702_000));
        assert!((c.z - 2.0).abs() < 1e-4);
        assert_eq!(w.gimbal(0.1, &s, &frames(), &v).unwrap(), None);
        s.look_at_enu_m = [1.0, 0.0, 2.0];
        assert!(w.gimbal(0.2, &s, &frames(), &v).unwrap().is_some());
        assert!(w.gimbal(1.3, &s, &frames(), &v).unwrap().is_some());
        // Released: the mount's ROI cleared, addressed to the gimbal too; only once.
        let Some(MavMessage::COMMAND_INT(n)) = w.release_gimbal() else {
            panic!("no ROI_NONE")
        };
        assert_eq!(n.command, MavCmd::MAV_CMD_DO_SET_ROI_NONE);
        assert_eq!(n.param1, 1.0);
        assert_eq!(w.release_gimbal(), None);
        // A configured 0 is not sent (it is the vehicle's ROI).
        let mut z = SetpointWriter::new(WriterConfig {
            gimbal: GimbalProtocol::Roi,
            gimbal_device_id: 0,
            ..WriterConfig::default()
        });
        let Some(MavMessage::COMMAND_INT(c)) = z.gimbal(0.0, &s, &frames(), &v).unwrap() else {
            panic!()
        };
        assert_eq!(c.param1, 1.0);
    }

    #[test]
    fn the_default_gimbal_command_is_a_pitch_that_leaves_the_vehicle_yaw_alone() {
        let mut w = SetpointWriter::new(WriterConfig::default());
        let mut s = sp();
        let v = Vector3::new(0.0, 0.0, 10.0);
        // Neither a look-at point nor a pitch: nothing.
        assert_eq!(w.gimbal(0.0, &s, &frames(), &v).unwrap(), None);
        s.flags |= setpoint_flags::GIMBAL_PITCH_VALID;
        s.gimbal_pitch_rad = -0.5;
        let Some(MavMessage::COMMAND_LONG(c)) = w.gimbal(0.0, &s, &frames(), &v).unwrap() else {
            panic!()
        };
        assert_eq!(c.command, MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW);
        assert!((c.param1 as f64 - (-0.5f64).to_degrees()).abs() < 1e-4);
        // Yaw 0 in the body frame (no YAW_LOCK flag): both angles given, as AP_Mount needs.
        assert_eq!((c.param2, c.param5), (0.0, 0.0));
        assert!(c.param3.is_nan() && c.param4.is_nan());
        assert_eq!(c.param7, 1.0);
        // Re-sent when the pitch changes by more than 0.5°, or after 1 s.
        assert_eq!(w.gimbal(0.1, &s, &frames(), &v).unwrap(), None);
        s.gimbal_pitch_rad = -0.52;
        assert!(w.gimbal(0.2, &s, &frames(), &v).unwrap().is_some());
        assert_eq!(w.gimbal(0.3, &s, &frames(), &v).unwrap(), None);
        assert!(w.gimbal(1.3, &s, &frames(), &v).unwrap().is_some());
        // A look-at point without a pitch: the pitch towards it from the vehicle.
        let mut l = SetpointWriter::new(WriterConfig::default());
        let mut t = sp();
        t.flags |= setpoint_flags::LOOK_AT_VALID;
        t.look_at_enu_m = [10.0, 0.0, 0.0];
        let Some(MavMessage::COMMAND_LONG(c)) = l.gimbal(0.0, &t, &frames(), &v).unwrap() else {
            panic!()
        };
        assert!((c.param1 + 45.0).abs() < 1e-3, "{}", c.param1);
        // Released: level again.
        let Some(MavMessage::COMMAND_LONG(r)) = w.release_gimbal() else {
            panic!()
        };
        assert_eq!(r.command, MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW);
        assert_eq!(r.param1, 0.0);
        assert_eq!(w.release_gimbal(), None);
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
        let mut s = sp();
        s.flags |= setpoint_flags::LOOK_AT_VALID;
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

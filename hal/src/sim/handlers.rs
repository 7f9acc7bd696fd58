//! What the sim does with each inbound MAVLink message, as ArduCopter does: COMMAND_LONG /
//! COMMAND_INT with COMMAND_ACK, SET_MODE, SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT
//! (frames converted to ENU about the EKF origin, type_mask honoured), gimbal and camera messages.
//!
//! ArduPilot still accepts the superseded SET_MODE, DO_SET_ROI, DO_MOUNT_CONTROL and
//! GET_HOME_POSITION, and so does the sim.
#![allow(deprecated)]

use super::autopilot::{GuidedTarget, TargetOutcome};
use super::telemetry::{self, IntervalOutcome, Streams};
use super::world::World;
use crate::frames::{CopterMode, TargetFields, ned_to_enu, yaw_ned_to_enu, yaw_rate_ned_to_enu};
use mavlink::dialects::ardupilotmega as apm;
use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame, MavMessage, MavResult};
use nalgebra::Vector3;
use planner_core::geo::Geodetic;

/// ArduPilot's magic param2 of COMPONENT_ARM_DISARM that skips the pre-arm checks.
pub const FORCE_ARM_MAGIC: f32 = 2989.0;
/// ArduPilot's magic param2 that disarms even in flight.
pub const FORCE_DISARM_MAGIC: f32 = 21196.0;

/// Counters of what the handlers did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HandlerStats {
    /// Commands answered with COMMAND_ACK.
    pub commands: u64,
    /// Position targets received.
    pub targets: u64,
    /// Position targets in a coordinate frame the sim does not support.
    pub unsupported_frames: u64,
    /// Messages the sim has no use for.
    pub ignored: u64,
    /// type_mask of the last SET_POSITION_TARGET_* received.
    pub last_type_mask: Option<u16>,
    /// MAV_FRAME number of the last SET_POSITION_TARGET_* received.
    pub last_frame: Option<u32>,
    /// Message id of the last SET_POSITION_TARGET_* (84 LOCAL_NED, 86 GLOBAL_INT).
    pub last_target_message_id: Option<u32>,
}

/// State the handlers need besides the world.
pub struct Context<'a> {
    /// The simulated world.
    pub world: &'a mut World,
    /// The telemetry scheduler.
    pub streams: &'a mut Streams,
    /// Counters.
    pub stats: &'a mut HandlerStats,
}

/// Handles one message; `reply` is called with each message to send back.
pub fn handle(ctx: &mut Context<'_>, message: &MavMessage, reply: &mut impl FnMut(MavMessage)) {
    match message {
        MavMessage::COMMAND_LONG(c) => {
            let p = [
                c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
            ];
            let result = command(ctx, c.command, p, None, reply);
            ack(ctx, c.command, result, reply);
        }
        MavMessage::COMMAND_INT(c) => {
            let p = [
                c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
            ];
            let loc = Some((c.frame, c.x, c.y, c.z));
            let result = command(ctx, c.command, p, loc, reply);
            ack(ctx, c.command, result, reply);
        }
        MavMessage::SET_MODE(m) => {
            let result = if m.base_mode.bits() & crate::frames::BASE_MODE_CUSTOM_MODE_ENABLED == 0 {
                MavResult::MAV_RESULT_UNSUPPORTED
            } else {
                set_mode(ctx, m.custom_mode)
            };
            ack(ctx, MavCmd::MAV_CMD_DO_SET_MODE, result, reply);
        }
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) => {
            let target = local_target(ctx.world, t);
            fly_target(
                ctx,
                84,
                t.type_mask.bits(),
                t.coordinate_frame as u32,
                target,
            );
        }
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(t) => {
            let target = global_target(ctx.world, t);
            fly_target(
                ctx,
                86,
                t.type_mask.bits(),
                t.coordinate_frame as u32,
                target,
            );
        }
        // AP_Mount::handle_gimbal_manager_set_pitchyaw: angles (rad) when pitch and yaw are
        // both given; the vehicle's yaw is not touched.
        MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(g) => {
            if g.pitch.is_finite() && !g.yaw.is_nan() {
                ctx.world.autopilot.set_gimbal_pitch(f64::from(g.pitch));
            }
        }
        MavMessage::HEARTBEAT(_) => {}
        _ => ctx.stats.ignored += 1,
    }
}

/// Counts a SET_POSITION_TARGET_* (message id, type_mask, frame) and hands its decoded
/// target to GUIDED; `None` is a frame the simulator does not support.
fn fly_target(
    ctx: &mut Context<'_>,
    message_id: u32,
    type_mask: u16,
    frame: u32,
    target: Option<GuidedTarget>,
) {
    ctx.stats.targets += 1;
    ctx.stats.last_type_mask = Some(type_mask);
    ctx.stats.last_frame = Some(frame);
    ctx.stats.last_target_message_id = Some(message_id);
    match target {
        Some(target) => {
            let view = ctx.world.view();
            log_outcome(ctx.world.autopilot.set_guided_target(target, &view));
        }
        None => ctx.stats.unsupported_frames += 1,
    }
}

fn log_outcome(outcome: TargetOutcome) {
    if outcome != TargetOutcome::Accepted {
        tracing::debug!(?outcome, "position target not flown");
    }
}

fn ack(
    ctx: &mut Context<'_>,
    command: MavCmd,
    result: MavResult,
    reply: &mut impl FnMut(MavMessage),
) {
    ctx.stats.commands += 1;
    reply(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
        command,
        result,
    }));
}

fn set_mode(ctx: &mut Context<'_>, custom_mode: u32) -> MavResult {
    let Some(mode) = CopterMode::from_custom_mode(custom_mode) else {
        return MavResult::MAV_RESULT_FAILED;
    };
    let view = ctx.world.view();
    match ctx.world.autopilot.set_mode(mode, &view) {
        Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
        Err(e) => {
            tracing::info!(%e, "mode change refused");
            MavResult::MAV_RESULT_FAILED
        }
    }
}

/// A COMMAND_LONG / COMMAND_INT. `location` is COMMAND_INT's frame, x, y, z.
fn command(
    ctx: &mut Context<'_>,
    cmd: MavCmd,
    p: [f32; 7],
    location: Option<(MavFrame, i32, i32, f32)>,
    reply: &mut impl FnMut(MavMessage),
) -> MavResult {
    use MavResult::*;
    let view = ctx.world.view();
    let ap = &mut ctx.world.autopilot;
    match cmd {
        MavCmd::MAV_CMD_DO_SET_MODE => set_mode(ctx, p[1] as u32),
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
            if p[0] >= 0.5 {
                match ap.arm(p[1] == FORCE_ARM_MAGIC) {
                    Ok(()) => MAV_RESULT_ACCEPTED,
                    Err(e) => {
                        reply(telemetry::status_text(
                            super::autopilot::Severity::Critical,
                            &format!("PreArm: {e}"),
                        ));
                        MAV_RESULT_FAILED
                    }
                }
            } else {
                match ap.disarm(p[1] == FORCE_DISARM_MAGIC) {
                    Ok(()) => MAV_RESULT_ACCEPTED,
                    Err(_) => MAV_RESULT_FAILED,
                }
            }
        }
        MavCmd::MAV_CMD_NAV_TAKEOFF => match ap.takeoff(f64::from(p[6]), &view) {
            Ok(()) => MAV_RESULT_ACCEPTED,
            Err(e) => {
                tracing::info!(%e, "takeoff refused");
                MAV_RESULT_FAILED
            }
        },
        MavCmd::MAV_CMD_NAV_LAND => set_mode(ctx, CopterMode::Land.custom_mode()),
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => set_mode(ctx, CopterMode::Rtl.custom_mode()),
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            let now = ctx.world.time_s;
            match ctx.streams.set_interval(p[0] as u32, f64::from(p[1]), now) {
                IntervalOutcome::Set => MAV_RESULT_ACCEPTED,
                IntervalOutcome::Fixed => MAV_RESULT_DENIED,
                IntervalOutcome::UnknownMessage => MAV_RESULT_UNSUPPORTED,
            }
        }
        // GCS_MAVLINK::handle_command_request_message: accepted for any message it can
        // send; HOME_POSITION / GPS_GLOBAL_ORIGIN go out only once set.
        MavCmd::MAV_CMD_REQUEST_MESSAGE if telemetry::publishes(p[0] as u32) => {
            if let Some(m) = telemetry::build(p[0] as u32, ctx.world) {
                reply(m);
            }
            MAV_RESULT_ACCEPTED
        }
        MavCmd::MAV_CMD_REQUEST_MESSAGE => MAV_RESULT_UNSUPPORTED,
        MavCmd::MAV_CMD_GET_HOME_POSITION => {
            if let Some(m) = telemetry::home_position(ctx.world) {
                reply(m);
            }
            MAV_RESULT_ACCEPTED
        }
        // DO_SET_HOME: param1 = 1 current location, else params 5–7 (lat, lon, alt AMSL).
        MavCmd::MAV_CMD_DO_SET_HOME => {
            let home = if p[0] == 1.0 {
                Some(view.position_enu_m)
            } else {
                let g = Geodetic::new(f64::from(p[4]), f64::from(p[5]), f64::from(p[6]));
                g.validate().ok().map(|_| ctx.world.frame.to_enu(&g))
            };
            match home {
                Some(h) if ctx.world.autopilot.set_home(h) => MAV_RESULT_ACCEPTED,
                _ => MAV_RESULT_FAILED,
            }
        }
        // GCS_MAVLINK::handle_command_do_set_roi (legacy DO_SET_ROI: param1 is a mode, not
        // a gimbal): always the vehicle's ROI.
        MavCmd::MAV_CMD_DO_SET_ROI => {
            let Some(roi) = roi_location(ctx.world, p, location) else {
                return MAV_RESULT_DENIED;
            };
            // GCS_MAVLINK_Copter::handle_command_do_set_roi → AutoYaw::set_roi: the
            // sim's gimbal has no pan axis (has_pan_control false), so the nose turns.
            ctx.world.autopilot.set_roi(roi, true);
            MAV_RESULT_ACCEPTED
        }
        // GCS_MAVLINK::handle_command_do_set_roi_location: param1 NaN or 0 → the vehicle's
        // ROI as above (ROI_NONE: AutoYaw back to its default, mount ROI cleared); any
        // other param1 addresses one mount only (AP_Mount::handle_command_do_set_roi) and
        // never touches the vehicle's yaw.
        MavCmd::MAV_CMD_DO_SET_ROI_LOCATION | MavCmd::MAV_CMD_DO_SET_ROI_NONE => {
            if p[0].is_infinite() {
                return MAV_RESULT_DENIED;
            }
            let vehicle = p[0].is_nan() || p[0] == 0.0;
            let roi = if cmd == MavCmd::MAV_CMD_DO_SET_ROI_LOCATION {
                let Some(roi) = roi_location(ctx.world, p, location) else {
                    return MAV_RESULT_DENIED;
                };
                Some(roi)
            } else {
                None
            };
            if !vehicle {
                if p[0] < 0.0 || p[0] > 255.0 || p[0] != p[0].floor() {
                    return MAV_RESULT_DENIED;
                }
                if !is_sim_gimbal(p[0]) {
                    return MAV_RESULT_FAILED;
                }
            }
            let ap = &mut ctx.world.autopilot;
            match roi {
                Some(roi) => ap.set_roi(roi, vehicle),
                None => ap.clear_roi(&view, vehicle),
            }
            MAV_RESULT_ACCEPTED
        }
        MavCmd::MAV_CMD_DO_MOUNT_CONTROL => {
            if !p[0].is_finite() {
                return MAV_RESULT_DENIED;
            }
            ap.set_gimbal_pitch(f64::from(p[0]).to_radians());
            MAV_RESULT_ACCEPTED
        }
        // AP_Mount::handle_command_do_gimbal_manager_pitchyaw: gimbal id in param7 (z),
        // flags in param5 (x); angles (deg) only when pitch and yaw are both given, else
        // rates, else (all NaN) the yaw lock alone; never the vehicle's yaw.
        MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW => {
            if !is_sim_gimbal(p[6]) && p[6] != 0.0 {
                return MAV_RESULT_FAILED;
            }
            let (pitch, yaw, pitch_rate, yaw_rate) = (p[0], p[1], p[2], p[3]);
            if !pitch.is_nan() && !yaw.is_nan() {
                ap.set_gimbal_pitch(f64::from(pitch).to_radians());
                MAV_RESULT_ACCEPTED
            } else if !pitch_rate.is_nan() && !yaw_rate.is_nan() {
                // Rate targets are not simulated: refused rather than faked.
                MAV_RESULT_UNSUPPORTED
            } else if pitch.is_nan() && yaw.is_nan() && pitch_rate.is_nan() && yaw_rate.is_nan() {
                MAV_RESULT_ACCEPTED
            } else {
                MAV_RESULT_FAILED
            }
        }
        MavCmd::MAV_CMD_DO_DIGICAM_CONTROL => {
            // param5 = 1: shoot.
            if p[4] == 1.0 {
                let n = ap.trigger_camera();
                reply(telemetry::camera_feedback(ctx.world, n));
            }
            MAV_RESULT_ACCEPTED
        }
        MavCmd::MAV_CMD_IMAGE_START_CAPTURE => {
            // One image per command (param3 = 1, the single-shot form the link sends).
            let n = ap.trigger_camera();
            reply(telemetry::camera_feedback(ctx.world, n));
            MAV_RESULT_ACCEPTED
        }
        _ => MAV_RESULT_UNSUPPORTED,
    }
}

/// Whether a gimbal id names the sim's one mount: instance 1 (MNT1) or its MAVLink
/// component id (MAV_COMP_ID_GIMBAL, 154), as AP_Mount::mount_device_from_mavlink_gimbal_id
/// resolves them (0, the primary, is the caller's business).
fn is_sim_gimbal(id: f32) -> bool {
    id == 1.0 || id == 154.0
}

/// The ROI of a DO_SET_ROI_LOCATION in ENU about home. COMMAND_LONG carries lat, lon in
/// degrees and the altitude above home (params 5–7); COMMAND_INT carries degrees × 10⁷ and
/// the altitude in its frame.
fn roi_location(
    world: &World,
    p: [f32; 7],
    location: Option<(MavFrame, i32, i32, f32)>,
) -> Option<Vector3<f64>> {
    let home = home_geodetic(world);
    let g = match location {
        Some((frame, x, y, z)) => {
            let alt = altitude_in_frame(frame, f64::from(z), home.alt_m)?;
            Geodetic::new(f64::from(x) * 1e-7, f64::from(y) * 1e-7, alt)
        }
        None => Geodetic::new(
            f64::from(p[4]),
            f64::from(p[5]),
            home.alt_m + f64::from(p[6]),
        ),
    };
    g.validate().ok()?;
    Some(world.frame.to_enu(&g))
}

/// Home as a geodetic point (the EKF origin before home is set): relative altitudes are
/// above it.
fn home_geodetic(world: &World) -> Geodetic {
    match world.autopilot.home_enu_m() {
        Some(h) => world.to_geodetic(&h),
        None => world.frame.origin(),
    }
}

/// An altitude given in a global `frame` as a height in home's system (AMSL), m.
#[allow(deprecated)]
fn altitude_in_frame(frame: MavFrame, alt: f64, home_alt_m: f64) -> Option<f64> {
    match frame {
        MavFrame::MAV_FRAME_GLOBAL | MavFrame::MAV_FRAME_GLOBAL_INT => Some(alt),
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
        | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        // Flat terrain at home's height.
        | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
        | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT => Some(home_alt_m + alt),
        _ => None,
    }
}

/// Rotates a body-frame (FRD, heading `yaw_ned`) vector into NED; z unchanged.
fn body_to_ned(v: Vector3<f64>, yaw_ned: f64) -> Vector3<f64> {
    let (s, c) = yaw_ned.sin_cos();
    Vector3::new(v.x * c - v.y * s, v.x * s + v.y * c, v.z)
}

fn vector_fields(
    fields: &TargetFields,
    vel: [f32; 3],
    acc: [f32; 3],
    rotate: Option<f64>,
) -> (Option<Vector3<f64>>, Option<Vector3<f64>>) {
    let to_enu = |a: [f32; 3]| {
        let v = Vector3::new(f64::from(a[0]), f64::from(a[1]), f64::from(a[2]));
        let ned = match rotate {
            Some(yaw) => body_to_ned(v, yaw),
            None => v,
        };
        ned_to_enu(&ned)
    };
    (
        fields.velocity.then(|| to_enu(vel)),
        fields.acceleration.then(|| to_enu(acc)),
    )
}

/// SET_POSITION_TARGET_LOCAL_NED → an ENU target, `None` for unsupported frames.
pub fn local_target(
    world: &World,
    t: &apm::SET_POSITION_TARGET_LOCAL_NED_DATA,
) -> Option<GuidedTarget> {
    let fields = TargetFields::from_type_mask(t.type_mask.bits());
    let view = world.view();
    let yaw_ned_now = crate::frames::yaw_enu_to_ned(view.yaw_rad);
    let offset = Vector3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z));
    #[allow(deprecated)]
    let (position, rotate, yaw_relative) = match t.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => (ned_to_enu(&offset), None, false),
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => {
            (view.position_enu_m + ned_to_enu(&offset), None, false)
        }
        MavFrame::MAV_FRAME_BODY_NED | MavFrame::MAV_FRAME_BODY_FRD => (
            view.position_enu_m + ned_to_enu(&body_to_ned(offset, yaw_ned_now)),
            Some(yaw_ned_now),
            false,
        ),
        MavFrame::MAV_FRAME_BODY_OFFSET_NED => (
            view.position_enu_m + ned_to_enu(&body_to_ned(offset, yaw_ned_now)),
            Some(yaw_ned_now),
            true,
        ),
        _ => return None,
    };
    let (velocity, acceleration) =
        vector_fields(&fields, [t.vx, t.vy, t.vz], [t.afx, t.afy, t.afz], rotate);
    let yaw_ned = f64::from(t.yaw);
    Some(GuidedTarget {
        position_enu_m: fields.position.then_some(position),
        velocity_enu_mps: velocity,
        acceleration_enu_mps2: acceleration,
        yaw_rad: fields.yaw.then(|| {
            if yaw_relative {
                yaw_ned_to_enu(yaw_ned_now + yaw_ned)
            } else {
                yaw_ned_to_enu(yaw_ned)
            }
        }),
        yaw_rate_radps: fields
            .yaw_rate
            .then(|| yaw_rate_ned_to_enu(f64::from(t.yaw_rate))),
        force: fields.force,
    })
}

/// SET_POSITION_TARGET_GLOBAL_INT → an ENU target, `None` for unsupported frames.
pub fn global_target(
    world: &World,
    t: &apm::SET_POSITION_TARGET_GLOBAL_INT_DATA,
) -> Option<GuidedTarget> {
    let fields = TargetFields::from_type_mask(t.type_mask.bits());
    let home = home_geodetic(world);
    let alt = altitude_in_frame(t.coordinate_frame, f64::from(t.alt), home.alt_m)?;
    let position = if fields.position {
        let g = Geodetic::new(
            f64::from(t.lat_int) * 1e-7,
            f64::from(t.lon_int) * 1e-7,
            alt,
        );
        g.validate().ok()?;
        Some(world.frame.to_enu(&g))
    } else {
        None
    };
    let (velocity, acceleration) =
        vector_fields(&fields, [t.vx, t.vy, t.vz], [t.afx, t.afy, t.afz], None);
    Some(GuidedTarget {
        position_enu_m: position,
        velocity_enu_mps: velocity,
        acceleration_enu_mps2: acceleration,
        yaw_rad: fields.yaw.then(|| yaw_ned_to_enu(f64::from(t.yaw))),
        yaw_rate_radps: fields
            .yaw_rate
            .then(|| yaw_rate_ned_to_enu(f64::from(t.yaw_rate))),
        force: fields.force,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::type_mask;

    use crate::sim::world::test_world as world;

    /// A fresh world with its stream settings and handler counters.
    struct Fixture {
        world: World,
        streams: Streams,
        stats: HandlerStats,
    }

    impl Fixture {
        fn new() -> Self {
            Fixture {
                world: world(),
                streams: Streams::default(),
                stats: HandlerStats::default(),
            }
        }

        fn ctx(&mut self) -> Context<'_> {
            Context {
                world: &mut self.world,
                streams: &mut self.streams,
                stats: &mut self.stats,
            }
        }
    }

    fn run(ctx: &mut Context<'_>, m: MavMessage) -> Vec<MavMessage> {
        let mut out = Vec::new();
        handle(ctx, &m, &mut |r| out.push(r));
        out
    }

    fn long(cmd: MavCmd, p: [f32; 7]) -> MavMessage {
        MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: cmd,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        })
    }

    fn ack_of(out: &[MavMessage]) -> MavResult {
        out.iter()
            .find_map(|m| match m {
                MavMessage::COMMAND_ACK(a) => Some(a.result),
                _ => None,
            })
            .expect("an ACK")
    }

    #[test]
    fn arming_acks_reflect_the_checks() {
        let mut fixture = Fixture::new();
        let mut ctx = fixture.ctx();
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_ACCEPTED);
        ctx.world.autopilot.set_gps(false);
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_FAILED);
        assert!(r.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_))));
        assert!(!ctx.world.autopilot.armed());
        ctx.world.autopilot.set_gps(true);
        ctx.world.autopilot.set_battery_pct(5.0);
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_FAILED);
        ctx.world.autopilot.set_battery_pct(90.0);
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_ACCEPTED);
        assert!(ctx.world.autopilot.armed());
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 10.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_ACCEPTED);
        assert!(ctx.world.autopilot.flying());
        // Disarm in flight refused, unknown commands unsupported.
        let r = run(
            &mut ctx,
            long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_FAILED);
        let r = run(&mut ctx, long(MavCmd::MAV_CMD_DO_CHANGE_SPEED, [0.0; 7]));
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_UNSUPPORTED);
    }

    #[test]
    fn local_ned_targets_convert_to_enu_and_honour_the_type_mask() {
        let w = world();
        let t = apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 10.0, // north
            y: 5.0,  // east
            z: -20.0,
            vx: 1.0,
            vy: 2.0,
            vz: -0.5,
            afx: 0.1,
            afy: 0.2,
            afz: 0.3,
            yaw: 0.0, // facing north
            yaw_rate: 0.5,
            type_mask: apm::PositionTargetTypemask::from_bits_truncate(type_mask::POS_VEL_ACC_YAW),
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..apm::SET_POSITION_TARGET_LOCAL_NED_DATA::DEFAULT
        };
        let g = local_target(&w, &t).unwrap();
        assert_eq!(g.position_enu_m, Some(Vector3::new(5.0, 10.0, 20.0)));
        assert_eq!(g.velocity_enu_mps, Some(Vector3::new(2.0, 1.0, 0.5)));
        let a = g.acceleration_enu_mps2.unwrap();
        assert!((a - Vector3::new(0.2, 0.1, -0.3)).norm() < 1e-6);
        assert!((g.yaw_rad.unwrap() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(g.yaw_rate_radps, None, "yaw rate bit set in 2048");
        let hold = apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
            type_mask: apm::PositionTargetTypemask::from_bits_truncate(type_mask::POSITION_ONLY),
            ..t
        };
        let g = local_target(&w, &hold).unwrap();
        assert!(
            g.position_enu_m.is_some()
                && g.velocity_enu_mps.is_none()
                && g.acceleration_enu_mps2.is_none()
        );
        assert!(g.yaw_rad.is_none() && g.yaw_rate_radps.is_none());
        let bad = apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
            coordinate_frame: MavFrame::MAV_FRAME_MISSION,
            ..t
        };
        assert!(local_target(&w, &bad).is_none());
    }

    #[test]
    fn body_offset_targets_rotate_with_the_heading() {
        let w = world(); // facing north at boot
        let t = apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 3.0, // 3 m forward
            y: 1.0, // 1 m right
            type_mask: apm::PositionTargetTypemask::from_bits_truncate(type_mask::POSITION_ONLY),
            coordinate_frame: MavFrame::MAV_FRAME_BODY_OFFSET_NED,
            ..apm::SET_POSITION_TARGET_LOCAL_NED_DATA::DEFAULT
        };
        let p = local_target(&w, &t).unwrap().position_enu_m.unwrap();
        assert!((p - Vector3::new(1.0, 3.0, 0.0)).norm() < 1e-9, "{p}");
    }

    #[test]
    fn global_relative_targets_land_at_their_enu_point() {
        let w = world();
        let goal = Vector3::new(30.0, -40.0, 12.0);
        let g = w.frame.to_geodetic(&goal);
        #[allow(deprecated)]
        let t = apm::SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int: crate::frames::deg_to_e7(g.lat_deg),
            lon_int: crate::frames::deg_to_e7(g.lon_deg),
            alt: 12.0,
            type_mask: apm::PositionTargetTypemask::from_bits_truncate(type_mask::POSITION_YAW),
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..apm::SET_POSITION_TARGET_GLOBAL_INT_DATA::DEFAULT
        };
        let p = global_target(&w, &t).unwrap().position_enu_m.unwrap();
        assert!((p - goal).norm() < 0.02, "{p}");
    }

    #[test]
    fn gimbal_v2_pitch_is_reflected_in_mount_status() {
        let mut fixture = Fixture::new();
        let mut ctx = fixture.ctx();
        let m = MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(apm::GIMBAL_MANAGER_SET_PITCHYAW_DATA {
            pitch: -0.5,
            yaw: 0.0, // AP_Mount takes angles only with both pitch and yaw
            target_system: 1,
            target_component: 1,
            ..apm::GIMBAL_MANAGER_SET_PITCHYAW_DATA::DEFAULT
        });
        assert!(run(&mut ctx, m).is_empty(), "no ACK for a message");
        for _ in 0..400 {
            ctx.world.step(1.0 / 400.0);
        }
        assert!((ctx.world.autopilot.gimbal().pitch_rad() + 0.5).abs() < 1e-6);
        let MavMessage::MOUNT_STATUS(ms) = telemetry::mount_status(ctx.world) else {
            panic!()
        };
        assert_eq!(ms.pointing_a, (-0.5f64.to_degrees() * 100.0).round() as i32);
    }

    /// The autopilot's reference points in the link's terms.
    fn link_frames(w: &World) -> crate::link::setpoint_writer::AutopilotFrames {
        let geo = |g: Geodetic| crate::msg::GeoOrigin {
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_amsl_m: g.alt_m,
        };
        crate::link::setpoint_writer::AutopilotFrames {
            ekf_origin: Some(geo(w.frame.origin())),
            home: Some(geo(home_geodetic(w))),
        }
    }

    #[test]
    fn the_links_gimbal_commands_point_the_gimbal_and_leave_the_vehicles_yaw_alone() {
        use crate::link::setpoint_writer::{GimbalProtocol, SetpointWriter, WriterConfig};
        use crate::msg::{Setpoint, setpoint_flags};
        for protocol in [
            GimbalProtocol::Pitch,
            GimbalProtocol::Roi,
            GimbalProtocol::GimbalV2,
        ] {
            let mut fixture = Fixture::new();
            let mut ctx = fixture.ctx();
            let frames = link_frames(ctx.world);
            let origin = frames.home.unwrap();
            let mut sp = Setpoint::at_rest(1, 1, origin, [0.0, 0.0, 10.0], 0.0);
            sp.flags |= setpoint_flags::LOOK_AT_VALID | setpoint_flags::GIMBAL_PITCH_VALID;
            sp.look_at_enu_m = [20.0, 0.0, 0.0];
            sp.gimbal_pitch_rad = -0.4;
            let mut w = SetpointWriter::new(WriterConfig {
                gimbal: protocol,
                ..WriterConfig::default()
            });
            let before = ctx.world.autopilot.gimbal().target();
            let m = w
                .gimbal(0.0, &sp, &frames, &Vector3::new(0.0, 0.0, 10.0))
                .unwrap()
                .expect("a gimbal command");
            let r = run(&mut ctx, m);
            if !r.is_empty() {
                assert_eq!(ack_of(&r), MavResult::MAV_RESULT_ACCEPTED, "{protocol:?}");
            }
            assert_ne!(
                ctx.world.autopilot.gimbal().target(),
                before,
                "{protocol:?}: the gimbal was not pointed"
            );
            assert!(
                !ctx.world.autopilot.yaw_is_roi(),
                "{protocol:?}: the gimbal command took the vehicle's yaw (AutoYaw ROI)"
            );
            if let Some(m) = w.release_gimbal() {
                let r = run(&mut ctx, m);
                assert_eq!(ack_of(&r), MavResult::MAV_RESULT_ACCEPTED, "{protocol:?}");
                // Released: an ROI is cleared to the default mode; a pitch target is
                // level (the mount stays in MAVLink targeting until a gimbal stick moves).
                let g = ctx.world.autopilot.gimbal();
                match protocol {
                    GimbalProtocol::Roi => {
                        assert_eq!(g.target().mount_mode_name(), "RC_TARGETING")
                    }
                    _ => assert_eq!(g.wanted_pitch_rad(&Vector3::zeros()), 0.0, "{protocol:?}"),
                }
            }
        }
        // ROI_NONE leaves a MAVLink pitch target alone (clear_roi_target changes the mode
        // only from GPS point).
        let mut fixture = Fixture::new();
        let mut ctx = fixture.ctx();
        run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                [-30.0, 0.0, f32::NAN, f32::NAN, 0.0, 0.0, 1.0],
            ),
        );
        run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_DO_SET_ROI_NONE,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(
            ctx.world.autopilot.gimbal().target().mount_mode_name(),
            "MAVLINK_TARGETING"
        );
        // What the sim models (GCS_Common.cpp handle_command_do_set_roi_location, param1 0
        // → the vehicle's ROI): the link's old command, a COMMAND_LONG ROI addressed to no
        // gimbal, does take the yaw.
        let mut fixture = Fixture::new();
        let mut ctx = fixture.ctx();
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_DO_SET_ROI_LOCATION,
                [0.0, 0.0, 0.0, 0.0, 37.4277, -122.1702, 0.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_ACCEPTED);
        assert!(ctx.world.autopilot.yaw_is_roi());
        // A pitch command does not end it (AP_Mount only); ROI_NONE does.
        run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                [-10.0, 0.0, f32::NAN, f32::NAN, 0.0, 0.0, 1.0],
            ),
        );
        assert!(ctx.world.autopilot.yaw_is_roi());
        run(&mut ctx, long(MavCmd::MAV_CMD_DO_SET_ROI_NONE, [0.0; 7]));
        assert!(!ctx.world.autopilot.yaw_is_roi());
        // An ROI for a gimbal the autopilot does not have fails.
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_DO_SET_ROI_LOCATION,
                [7.0, 0.0, 0.0, 0.0, 37.4277, -122.1702, 0.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_FAILED);
    }

    #[test]
    fn roi_and_triggers_are_reflected() {
        let mut fixture = Fixture::new();
        let mut ctx = fixture.ctx();
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_DO_SET_ROI_LOCATION,
                [0.0, 0.0, 0.0, 0.0, -35.3632, 149.1653, 0.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_ACCEPTED);
        assert!(ctx.world.autopilot.gimbal().roi_enu_m().is_some());
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
                [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_ACCEPTED);
        assert!(
            r.iter()
                .any(|m| matches!(m, MavMessage::CAMERA_FEEDBACK(f) if f.img_idx == 1))
        );
        run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_IMAGE_START_CAPTURE,
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(ctx.world.autopilot.triggers(), 2);
        let r = run(
            &mut ctx,
            long(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [33.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(ack_of(&r), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(ctx.streams.interval_s(33), Some(0.02));
    }
}

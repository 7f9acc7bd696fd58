//! GUIDED, as ArduCopter's mode_guided.cpp (ModeGuided): takeoff, SET_POSITION_TARGET_*
//! targets with their type_mask semantics and the GUID_TIMEOUT of velocity and
//! acceleration targets.

use super::yaw::YawMode;
use super::{Autopilot, Severity, TakeoffRefusal, VehicleView};
use crate::frames::{CopterMode, wrap_pi};
use crate::sim::controller::{ControlCommand, TrackTarget};
use nalgebra::Vector3;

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

/// GUIDED's sub-mode (ModeGuided::SubMode) with its target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum GuidedState {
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

impl Autopilot {
    /// Entering GUIDED (ModeGuided::init): hold the stopping point.
    pub(super) fn guided_init(&mut self, view: &VehicleView) {
        self.guided = GuidedState::Hold {
            position: self.stopping_point(view, self.settings.loiter_decel_mps2),
        };
    }

    /// A GUIDED take-off is climbing (ModeGuided::is_taking_off): EXTENDED_SYS_STATE
    /// reports MAV_LANDED_STATE_TAKEOFF.
    pub fn taking_off(&self) -> bool {
        self.mode == CopterMode::Guided
            && self.flying
            && matches!(self.guided, GuidedState::Takeoff { .. })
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

    pub(super) fn guided_command(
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
}
#[cfg(test)]
mod tests {
    use super::super::test_bench::{Bench, airborne_at_10m, bench};
    use super::*;

    #[test]
    fn guided_takeoff_reaches_the_altitude_and_holds() {
        let b = airborne_at_10m();
        assert!(
            (b.pos() - Vector3::new(0.0, 0.0, 10.0)).norm() < 0.15,
            "{}",
            b.pos()
        );
        assert!(b.autopilot.flying() && b.autopilot.armed());
        assert_eq!(
            b.autopilot.guided_position_target(),
            Some(Vector3::new(0.0, 0.0, 10.0))
        );
    }

    #[test]
    fn takeoff_needs_guided_and_armed() {
        let mut b = bench();
        let v = b.view();
        assert_eq!(
            b.autopilot.takeoff(10.0, &v),
            Err(TakeoffRefusal::NotGuided {
                mode: CopterMode::Stabilize
            })
        );
        b.autopilot.set_mode(CopterMode::Guided, &v).unwrap();
        assert_eq!(b.autopilot.takeoff(10.0, &v), Err(TakeoffRefusal::NotArmed));
        b.autopilot.arm(false).unwrap();
        assert!(matches!(
            b.autopilot.takeoff(-1.0, &v),
            Err(TakeoffRefusal::BadAltitude { .. })
        ));
    }

    #[test]
    fn velocity_target_times_out_after_3_s_and_the_vehicle_stops() {
        let mut b = airborne_at_10m();
        let v = b.view();
        let t = GuidedTarget {
            velocity_enu_mps: Some(Vector3::new(2.0, 0.0, 0.0)),
            ..GuidedTarget::default()
        };
        assert_eq!(
            b.autopilot.set_guided_target(t, &v),
            TargetOutcome::Accepted
        );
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
        let mut b = airborne_at_10m();
        let v = b.view();
        let t = GuidedTarget {
            position_enu_m: Some(Vector3::new(3.0, 4.0, 12.0)),
            velocity_enu_mps: Some(Vector3::new(0.5, 0.0, 0.0)),
            ..GuidedTarget::default()
        };
        assert_eq!(
            b.autopilot.set_guided_target(t, &v),
            TargetOutcome::Accepted
        );
        b.run(15.0);
        // Extrapolated with 0.5 m/s for 3 s, then the feed-forward is dropped and the
        // position target stays.
        let goal = Vector3::new(3.0 + 1.5, 4.0, 12.0);
        assert!((b.pos() - goal).norm() < 0.1, "{} vs {goal}", b.pos());
    }

    #[test]
    fn type_mask_outcomes() {
        let mut b = bench();
        let v = b.view();
        let t = GuidedTarget {
            position_enu_m: Some(Vector3::new(1.0, 0.0, 5.0)),
            ..GuidedTarget::default()
        };
        assert_eq!(
            b.autopilot.set_guided_target(t, &v),
            TargetOutcome::NotInGuided
        );
        b.autopilot.set_mode(CopterMode::Guided, &v).unwrap();
        assert_eq!(
            b.autopilot.set_guided_target(t, &v),
            TargetOutcome::NotArmed
        );
        b.autopilot.arm(false).unwrap();
        assert_eq!(b.autopilot.set_guided_target(t, &v), TargetOutcome::Landed);
        assert_eq!(
            b.autopilot
                .set_guided_target(GuidedTarget { force: true, ..t }, &v),
            TargetOutcome::ForceNotSupported
        );
        assert_eq!(
            b.autopilot.set_guided_target(
                GuidedTarget {
                    yaw_rad: Some(1.0),
                    ..GuidedTarget::default()
                },
                &v
            ),
            TargetOutcome::NoMotionFields
        );
        assert_eq!(
            b.autopilot.last_target().unwrap().outcome,
            TargetOutcome::NoMotionFields
        );
    }
}

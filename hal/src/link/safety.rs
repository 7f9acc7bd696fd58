//! The link's safety rules as a pure state machine: `step(inputs) -> outputs`, no clock,
//! no I/O, so it is tested with a fake clock.
//!
//! Rules (decided here, not upstream):
//! - **Sessions.** Nothing is forwarded outside a session: the daemon engages one
//!   ([`SessionRequest::Engage`]) while the autopilot is in GUIDED (fresh heartbeat),
//!   airborne with its take-off complete and the frames known; it ends with a release or a
//!   brake. After a pilot override, a brake or a stop the daemon must engage again.
//! - **Modes.** Only a fresh GUIDED heartbeat (no older than
//!   [`SafetyConfig::link_lost_after_s`]) is "ours": any other mode number in a fresh
//!   heartbeat, known to this build or not (AVOID_ADSB, GUIDED_NOGPS, FOLLOW …), is the
//!   pilot's or the autopilot's own, and the link stops sending at once
//!   ([`SafetyState::PilotOverride`]). BRAKE is commanded only from a fresh GUIDED
//!   heartbeat, LOITER only from a fresh BRAKE heartbeat.
//! - **Stale setpoints.** A setpoint older than [`SafetyConfig::stale_after_s`] (250 ms)
//!   is never repeated: the link sends a position-only hold at the vehicle's current
//!   position (position targets do not time out in GUIDED) — if that position is fresh;
//!   without a fresh position it commands BRAKE at once. The same happens when a send or
//!   an encoding fails, when the EKF origin changes, or when the vehicle is no longer
//!   airborne. A hold that cannot be sent brakes.
//! - No setpoint for [`SafetyConfig::brake_after_s`] (1 s): BRAKE, and once the vehicle has
//!   slowed down (or after [`SafetyConfig::brake_max_s`]) LOITER.
//! - While the heartbeat is missing (link lost) fresh setpoints of a streaming session
//!   keep being forwarded (ArduPilot ignores them outside GUIDED), but no session starts
//!   and no mode is commanded.
//! - No autopilot heartbeat for [`SafetyConfig::link_lost_after_s`] (2 s): report
//!   [`LinkStatus::LinkLost`]; the connection keeps retrying.
//! - A stop request (SIGTERM, SIGINT) while the link flies the vehicle: a position hold
//!   where the vehicle is, BRAKE, then LOITER as above; no new streaming. The process may
//!   exit once the link no longer flies the vehicle ([`StopStatus::Safe`]), or after
//!   [`SafetyConfig::stop_max_s`] at the latest ([`StopStatus::GaveUp`]; the hold target
//!   stands, and position targets do not time out in GUIDED).
//! - There is no output that terminates the flight.

use crate::frames::CopterMode;
use crate::msg::{LinkStatus, RefusalReason, ReleaseEnd, SafetyState};

/// Thresholds of the safety rules. Defaults are the figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyConfig {
    /// A setpoint older than this is stale and never repeated, s. Default 0.25.
    pub stale_after_s: f64,
    /// No setpoint for this long commands BRAKE, s. Default 1.0.
    pub brake_after_s: f64,
    /// In BRAKE, LOITER is commanded once the speed is below this, m/s. Default 0.3.
    pub brake_settled_speed_mps: f64,
    /// In BRAKE, LOITER is commanded after this long at the latest, s. Default 3.0.
    pub brake_max_s: f64,
    /// The hold target is re-sent at this period while holding (UDP may drop one), s.
    /// Default 0.5.
    pub hold_resend_period_s: f64,
    /// No autopilot heartbeat for this long is a lost link, and mode decisions never rest
    /// on a heartbeat older than this, s. Default 2.0.
    pub link_lost_after_s: f64,
    /// After a stop request, the link exits at the latest this long after it, even if
    /// BRAKE and LOITER were not confirmed, s. Default 10.0: BRAKE for at most
    /// `brake_max_s`, then a LOITER command's four 1-s attempts, with room to spare.
    pub stop_max_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            stale_after_s: 0.25,
            brake_after_s: 1.0,
            brake_settled_speed_mps: 0.3,
            brake_max_s: 3.0,
            hold_resend_period_s: 0.5,
            link_lost_after_s: 2.0,
            stop_max_s: 10.0,
        }
    }
}

/// A session command of the daemon, decided by the state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionRequest {
    /// Start forwarding setpoints of `session`.
    Engage {
        /// The session id (≠ 0).
        session: u64,
    },
    /// Stop forwarding setpoints of `session`, leaving the vehicle as `end` says.
    Release {
        /// The session id.
        session: u64,
        /// Hold in GUIDED or hand over to LOITER.
        end: ReleaseEnd,
    },
    /// BRAKE now.
    BrakeNow,
}

/// How a [`SessionRequest`] ended at this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestResult {
    /// Done by the link itself.
    Done,
    /// Refused, with the reason.
    Refused(RefusalReason),
    /// Answered by [`SafetyOutputs::command_mode`]: its ACK is the request's outcome.
    ModeCommand,
}

/// What the state machine sees at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyInputs {
    /// Monotonic time of this step, s.
    pub now_s: f64,
    /// Age of the newest admitted setpoint (now − the later of its stamp and its receive
    /// time), s; `None` if none in this session.
    pub setpoint_age_s: Option<f64>,
    /// An admitted setpoint arrived since the previous step.
    pub new_setpoint: bool,
    /// The newest setpoint carries the HOLD flag.
    pub setpoint_hold: bool,
    /// Custom mode number of the last autopilot heartbeat; `None` before the first one.
    pub custom_mode: Option<u32>,
    /// Age of the last autopilot heartbeat, s; `None` before the first one.
    pub heartbeat_age_s: Option<f64>,
    /// Horizontal + vertical speed of the vehicle, m/s.
    pub speed_mps: f64,
    /// The vehicle's position (LOCAL_POSITION_NED) is fresh enough to hold at.
    pub position_fresh: bool,
    /// Armed and airborne with the take-off complete (a fresh EXTENDED_SYS_STATE says
    /// MAV_LANDED_STATE_IN_AIR).
    pub airborne: bool,
    /// The process was asked to stop (SIGTERM, SIGINT); stays `true` once set.
    pub stop_requested: bool,
    /// The reference points setpoints are converted about are known (EKF origin; home too
    /// for global-int).
    pub frame_ready: bool,
    /// The EKF origin changed since the previous step.
    pub frame_changed: bool,
    /// A target sent at the previous step could not be encoded or sent.
    pub send_failed: bool,
    /// A session command of the daemon to decide now.
    pub request: Option<SessionRequest>,
}

/// What to send about setpoints at this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointAction {
    /// Send nothing.
    None,
    /// Forward the newest setpoint (position + velocity + acceleration + yaw + yaw rate).
    Forward,
    /// Capture the vehicle's current position now and send a position-only hold there.
    HoldHere,
    /// Re-send the hold target captured by the last `HoldHere`.
    HoldResend,
    /// Send a position-only target at the newest setpoint's position (its HOLD flag).
    HoldAtSetpoint,
}

/// Events of one step, each `true` only at the step it happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SafetyEvents {
    /// Setpoints went stale; a hold was sent.
    pub stale_hold: bool,
    /// The pilot took over.
    pub pilot_override: bool,
    /// BRAKE was commanded (or, with no fresh GUIDED heartbeat, is due once one comes).
    pub brake: bool,
    /// The hold had no fresh position to hold at: BRAKE instead (`brake` is set too).
    pub brake_no_position: bool,
    /// LOITER was commanded after BRAKE.
    pub loiter: bool,
    /// The heartbeat was lost.
    pub link_lost: bool,
    /// The heartbeat came back after a loss.
    pub link_recovered: bool,
    /// The stop request was first seen.
    pub stop_requested: bool,
    /// A stop request reached the link while it flew the vehicle: a hold here was sent
    /// and BRAKE commanded (`brake` is set too).
    pub stop_brake: bool,
    /// The EKF origin changed (or the frames are not known) while the link flew the
    /// vehicle: a hold here was sent.
    pub frame_hold: bool,
    /// A send or an encoding failed while the link flew the vehicle: a hold was sent (or
    /// BRAKE when already holding).
    pub send_failure: bool,
    /// The vehicle is no longer airborne while streaming: a hold was sent.
    pub not_airborne: bool,
    /// A session was engaged.
    pub engaged: bool,
    /// The session was released.
    pub released: bool,
}

/// Whether the process may exit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopStatus {
    /// No stop was requested.
    Running,
    /// A stop was requested and the link still flies the vehicle: keep running (BRAKE,
    /// then LOITER).
    Stopping,
    /// A stop was requested and the link does not fly the vehicle (idle, LOITER, the
    /// pilot's mode): exit once the commands in flight have finished.
    Safe,
    /// [`SafetyConfig::stop_max_s`] passed since the stop request: exit now.
    GaveUp,
}

/// The decisions of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyOutputs {
    /// State after this step.
    pub state: SafetyState,
    /// Link status after this step.
    pub link: LinkStatus,
    /// What to send about setpoints.
    pub setpoint: SetpointAction,
    /// A mode to command now (sent once, with retries, by the command layer).
    pub command_mode: Option<CopterMode>,
    /// How this step's [`SafetyInputs::request`] ended.
    pub request: Option<RequestResult>,
    /// What happened at this step.
    pub events: SafetyEvents,
    /// Whether the process may exit.
    pub stop: StopStatus,
}

/// The safety state machine.
#[derive(Debug, Clone)]
pub struct Safety {
    config: SafetyConfig,
    state: SafetyState,
    link: LinkStatus,
    entered_s: f64,
    last_hold_sent_s: f64,
    /// When the stop request was first seen, s.
    stop_requested_s: Option<f64>,
    /// The engaged session.
    session: Option<u64>,
    /// In [`SafetyState::Brake`]: BRAKE was commanded (not only due).
    brake_commanded: bool,
}

/// What one step decides, gathered as it goes.
struct Step {
    ev: SafetyEvents,
    action: SetpointAction,
    command_mode: Option<CopterMode>,
    request: Option<RequestResult>,
}

/// The heartbeat as the rules read it.
#[derive(Debug, Clone, Copy)]
struct Heartbeat {
    /// The mode of a fresh heartbeat; `None` when there is none.
    mode: Option<u32>,
}

impl Heartbeat {
    fn guided(self) -> bool {
        self.mode == Some(CopterMode::Guided.custom_mode())
    }
    fn brake(self) -> bool {
        self.mode == Some(CopterMode::Brake.custom_mode())
    }
    /// A fresh heartbeat in any mode but GUIDED, known to this build or not.
    fn not_ours(self) -> bool {
        self.mode.is_some() && !self.guided()
    }
}

impl Safety {
    /// A machine in [`SafetyState::Idle`], link [`LinkStatus::Connecting`].
    pub fn new(config: SafetyConfig) -> Self {
        Safety {
            config,
            state: SafetyState::Idle,
            link: LinkStatus::Connecting,
            entered_s: 0.0,
            last_hold_sent_s: f64::NEG_INFINITY,
            stop_requested_s: None,
            session: None,
            brake_commanded: false,
        }
    }

    /// Current state.
    pub fn state(&self) -> SafetyState {
        self.state
    }

    /// Current link status.
    pub fn link(&self) -> LinkStatus {
        self.link
    }

    /// The configuration in use.
    pub fn config(&self) -> &SafetyConfig {
        &self.config
    }

    /// The engaged session, if any.
    pub fn session(&self) -> Option<u64> {
        self.session
    }

    /// Whether the link is flying the vehicle: streaming setpoints to it, holding it in
    /// GUIDED, or braking it.
    pub fn flying(&self) -> bool {
        matches!(
            self.state,
            SafetyState::Streaming
                | SafetyState::HoldRequested
                | SafetyState::HoldStale
                | SafetyState::Brake
        )
    }

    /// Whether the link is braking or the pilot has the vehicle: the daemon may command
    /// no mode then.
    pub fn braking_or_overridden(&self) -> bool {
        matches!(self.state, SafetyState::Brake | SafetyState::PilotOverride)
    }

    /// The autopilot at the other end may not be the one the session flew (a `udpin`
    /// pin that moved to a new address): the session ends with nothing due (no BRAKE, no
    /// LOITER; the vehicle keeps the last target it has), and the link status starts
    /// over. A stop request stands.
    pub fn forget_autopilot(&mut self, now_s: f64) {
        self.session = None;
        self.brake_commanded = false;
        self.link = LinkStatus::Connecting;
        self.enter(SafetyState::Idle, now_s);
    }

    fn enter(&mut self, state: SafetyState, now_s: f64) {
        self.state = state;
        self.entered_s = now_s;
    }

    /// BRAKE: commanded at once from a fresh GUIDED heartbeat, else due as soon as one
    /// comes. The session ends.
    fn brake(&mut self, i: &SafetyInputs, hb: Heartbeat, s: &mut Step) {
        self.enter(SafetyState::Brake, i.now_s);
        self.session = None;
        s.ev.brake = true;
        self.brake_commanded = hb.guided();
        if self.brake_commanded {
            s.command_mode = Some(CopterMode::Brake);
        }
    }

    /// A position hold where the vehicle is, when its position is fresh; otherwise a
    /// position-only target at the newest setpoint and BRAKE. The position-only target is
    /// sent even when BRAKE must wait for a fresh GUIDED heartbeat: ArduCopter's
    /// pos+vel+acc target keeps moving along its velocity until GUID_TIMEOUT
    /// (`ModeGuided::posvelaccel_control_run`), a position target does not
    /// (`ModeGuided::pos_control_run`).
    fn hold_or_brake(&mut self, i: &SafetyInputs, hb: Heartbeat, s: &mut Step) {
        if i.position_fresh {
            self.enter(SafetyState::HoldStale, i.now_s);
            s.action = SetpointAction::HoldHere;
            self.last_hold_sent_s = i.now_s;
        } else {
            s.ev.brake_no_position = true;
            s.action = SetpointAction::HoldAtSetpoint;
            self.brake(i, hb, s);
        }
    }

    /// The hold when a session ends or changes while flying: where the vehicle is when its
    /// position is fresh, else at the newest setpoint (never no target at all).
    fn hold_on_handover(&mut self, i: &SafetyInputs, s: &mut Step) {
        if !self.flying() {
            return;
        }
        if i.position_fresh {
            s.action = SetpointAction::HoldHere;
            self.last_hold_sent_s = i.now_s;
        } else {
            s.action = SetpointAction::HoldAtSetpoint;
        }
    }

    fn override_by_pilot(&mut self, i: &SafetyInputs, s: &mut Step) {
        self.enter(SafetyState::PilotOverride, i.now_s);
        self.session = None;
        s.ev.pilot_override = true;
    }

    fn decide_request(&mut self, i: &SafetyInputs, hb: Heartbeat, stopping: bool, s: &mut Step) {
        let Some(req) = i.request else { return };
        use RefusalReason as R;
        let result = match req {
            SessionRequest::Engage { .. } if stopping => RequestResult::Refused(R::Stopping),
            SessionRequest::Engage { session: 0 } => RequestResult::Refused(R::Session),
            SessionRequest::Engage { .. } if self.state == SafetyState::Brake => {
                RequestResult::Refused(R::BrakeOrOverride)
            }
            SessionRequest::Engage { .. } if !hb.guided() => RequestResult::Refused(R::NotGuided),
            SessionRequest::Engage { .. } if !i.airborne => RequestResult::Refused(R::NotAirborne),
            SessionRequest::Engage { .. } if !i.frame_ready => RequestResult::Refused(R::NoFrame),
            SessionRequest::Engage { session } => {
                // Switching sessions mid-flight: hold until the new one streams.
                self.hold_on_handover(i, s);
                self.session = Some(session);
                self.enter(SafetyState::Engaged, i.now_s);
                s.ev.engaged = true;
                RequestResult::Done
            }
            SessionRequest::Release { session, .. } if self.session != Some(session) => {
                RequestResult::Refused(R::Session)
            }
            SessionRequest::Release { end, .. } => {
                self.session = None;
                s.ev.released = true;
                match end {
                    ReleaseEnd::HoldInGuided => {
                        self.hold_on_handover(i, s);
                        self.enter(SafetyState::Idle, i.now_s);
                        RequestResult::Done
                    }
                    ReleaseEnd::Loiter if hb.guided() => {
                        self.enter(SafetyState::Loiter, i.now_s);
                        s.command_mode = Some(CopterMode::Loiter);
                        RequestResult::ModeCommand
                    }
                    ReleaseEnd::Loiter => {
                        self.enter(SafetyState::Idle, i.now_s);
                        RequestResult::Refused(R::NotGuided)
                    }
                }
            }
            SessionRequest::BrakeNow if stopping => RequestResult::Refused(R::Stopping),
            SessionRequest::BrakeNow if !hb.guided() => RequestResult::Refused(R::NotGuided),
            SessionRequest::BrakeNow => {
                self.brake(i, hb, s);
                RequestResult::ModeCommand
            }
        };
        s.request = Some(result);
    }

    /// Advances the machine by one step.
    pub fn step(&mut self, i: &SafetyInputs) -> SafetyOutputs {
        let c = self.config;
        let mut s = Step {
            ev: SafetyEvents::default(),
            action: SetpointAction::None,
            command_mode: None,
            request: None,
        };

        // Link health.
        let link = match i.heartbeat_age_s {
            None => LinkStatus::Connecting,
            Some(age) if age > c.link_lost_after_s => LinkStatus::LinkLost,
            Some(_) => LinkStatus::Connected,
        };
        if link == LinkStatus::LinkLost && self.link != LinkStatus::LinkLost {
            s.ev.link_lost = true;
        }
        if link == LinkStatus::Connected && self.link == LinkStatus::LinkLost {
            s.ev.link_recovered = true;
        }
        self.link = link;
        let hb = Heartbeat {
            mode: i.custom_mode.filter(|_| link == LinkStatus::Connected),
        };

        let age = i.setpoint_age_s.unwrap_or(f64::INFINITY);
        let fresh = age <= c.stale_after_s;
        if i.stop_requested && self.stop_requested_s.is_none() {
            self.stop_requested_s = Some(i.now_s);
            s.ev.stop_requested = true;
        }
        let stopping = self.stop_requested_s.is_some();

        // A mode someone else chose ends the session first: a request handled in the same
        // step must not hide it.
        let overridden = match self.state {
            SafetyState::Engaged
            | SafetyState::Streaming
            | SafetyState::HoldRequested
            | SafetyState::HoldStale => hb.not_ours(),
            // BRAKE is the mode we asked for; anything else (RTL, LAND, LOITER from the
            // sticks …) is someone else's.
            SafetyState::Brake => hb.not_ours() && !hb.brake(),
            SafetyState::Idle | SafetyState::Loiter | SafetyState::PilotOverride => false,
        };
        if overridden {
            self.override_by_pilot(i, &mut s);
        }
        self.decide_request(i, hb, stopping, &mut s);
        if s.request.is_none() {
            self.apply_rules(i, hb, fresh, age, stopping, &mut s);
        }

        let stop = match self.stop_requested_s {
            None => StopStatus::Running,
            Some(t) if i.now_s - t >= c.stop_max_s => StopStatus::GaveUp,
            Some(_) if self.flying() => StopStatus::Stopping,
            Some(_) => StopStatus::Safe,
        };
        SafetyOutputs {
            state: self.state,
            link: self.link,
            setpoint: s.action,
            command_mode: s.command_mode,
            request: s.request,
            events: s.ev,
            stop,
        }
    }

    fn apply_rules(
        &mut self,
        i: &SafetyInputs,
        hb: Heartbeat,
        fresh: bool,
        age: f64,
        stopping: bool,
        s: &mut Step,
    ) {
        let c = self.config;
        match self.state {
            SafetyState::Idle | SafetyState::Loiter | SafetyState::PilotOverride => {}
            SafetyState::Engaged => {
                if stopping {
                    self.session = None;
                    self.enter(SafetyState::Idle, i.now_s);
                } else if hb.guided() && fresh && i.new_setpoint && i.frame_ready && i.airborne {
                    s.action = self.streaming_action(i);
                }
            }
            SafetyState::Streaming | SafetyState::HoldRequested | SafetyState::HoldStale
                if stopping =>
            {
                s.ev.stop_brake = true;
                if i.position_fresh {
                    s.action = SetpointAction::HoldHere;
                    self.last_hold_sent_s = i.now_s;
                }
                self.brake(i, hb, s);
            }
            SafetyState::Streaming | SafetyState::HoldRequested => {
                if i.send_failed {
                    s.ev.send_failure = true;
                    self.hold_or_brake(i, hb, s);
                } else if i.frame_changed || !i.frame_ready {
                    s.ev.frame_hold = true;
                    self.hold_or_brake(i, hb, s);
                } else if !i.airborne {
                    s.ev.not_airborne = true;
                    self.hold_or_brake(i, hb, s);
                } else if !fresh {
                    s.ev.stale_hold = true;
                    self.hold_or_brake(i, hb, s);
                } else {
                    s.action = self.streaming_action(i);
                }
            }
            SafetyState::HoldStale => {
                if i.send_failed {
                    // The hold itself could not be sent.
                    s.ev.send_failure = true;
                    self.brake(i, hb, s);
                } else if i.frame_changed {
                    s.ev.frame_hold = true;
                    self.hold_or_brake(i, hb, s);
                } else if fresh && i.new_setpoint && i.frame_ready && i.airborne {
                    self.enter(SafetyState::Streaming, i.now_s);
                    s.action = self.streaming_action(i);
                } else if age > c.brake_after_s {
                    self.brake(i, hb, s);
                } else if i.now_s - self.last_hold_sent_s >= c.hold_resend_period_s {
                    s.action = SetpointAction::HoldResend;
                    self.last_hold_sent_s = i.now_s;
                }
            }
            SafetyState::Brake => {
                let elapsed = i.now_s - self.entered_s;
                if !self.brake_commanded && hb.guided() {
                    // BRAKE was due while no fresh GUIDED heartbeat could justify it.
                    self.brake_commanded = true;
                    self.entered_s = i.now_s;
                    s.command_mode = Some(CopterMode::Brake);
                } else if hb.brake()
                    && (i.speed_mps < c.brake_settled_speed_mps || elapsed >= c.brake_max_s)
                {
                    self.enter(SafetyState::Loiter, i.now_s);
                    s.ev.loiter = true;
                    s.command_mode = Some(CopterMode::Loiter);
                }
            }
        }
    }

    fn streaming_action(&mut self, i: &SafetyInputs) -> SetpointAction {
        if i.setpoint_hold {
            self.state = SafetyState::HoldRequested;
            if i.new_setpoint {
                return SetpointAction::HoldAtSetpoint;
            }
            return SetpointAction::None;
        }
        self.state = SafetyState::Streaming;
        if i.new_setpoint {
            SetpointAction::Forward
        } else {
            SetpointAction::None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GUIDED: u32 = 4;
    const BRAKE: u32 = 17;
    const LOITER: u32 = 5;

    /// A fake world: a clock, a publisher that stamps setpoints, an autopilot mode.
    struct World {
        safety: Safety,
        now: f64,
        last_stamp: Option<f64>,
        pending: bool,
        hold: bool,
        mode: Option<u32>,
        last_heartbeat: Option<f64>,
        speed: f64,
        stop: bool,
        frame_ready: bool,
        frame_changed: bool,
        position_fresh: bool,
        airborne: bool,
        send_failed: bool,
        request: Option<SessionRequest>,
    }

    impl World {
        /// Airborne in GUIDED with session 1 engaged.
        fn new() -> Self {
            let mut w = World::idle();
            let o = w.request(SessionRequest::Engage { session: 1 });
            assert_eq!(o.request, Some(RequestResult::Done));
            w
        }
        /// Airborne in GUIDED, nothing engaged.
        fn idle() -> Self {
            World {
                safety: Safety::new(SafetyConfig::default()),
                now: 0.0,
                last_stamp: None,
                pending: false,
                hold: false,
                mode: Some(GUIDED),
                last_heartbeat: Some(0.0),
                speed: 2.0,
                stop: false,
                frame_ready: true,
                frame_changed: false,
                position_fresh: true,
                airborne: true,
                send_failed: false,
                request: None,
            }
        }
        fn request(&mut self, r: SessionRequest) -> SafetyOutputs {
            self.request = Some(r);
            self.step(0.001)
        }
        fn publish(&mut self) {
            self.last_stamp = Some(self.now);
            self.pending = true;
        }
        fn step(&mut self, dt: f64) -> SafetyOutputs {
            self.now += dt;
            let inputs = SafetyInputs {
                now_s: self.now,
                setpoint_age_s: self.last_stamp.map(|s| self.now - s),
                new_setpoint: std::mem::take(&mut self.pending),
                setpoint_hold: self.hold,
                custom_mode: self.mode,
                heartbeat_age_s: self.last_heartbeat.map(|h| self.now - h),
                speed_mps: self.speed,
                position_fresh: self.position_fresh,
                airborne: self.airborne,
                stop_requested: self.stop,
                frame_ready: self.frame_ready,
                frame_changed: std::mem::take(&mut self.frame_changed),
                send_failed: std::mem::take(&mut self.send_failed),
                request: self.request.take(),
            };
            self.safety.step(&inputs)
        }
        fn heartbeat(&mut self) {
            self.last_heartbeat = Some(self.now);
        }
        /// Streams at 50 Hz for `seconds`, heartbeats included.
        fn stream(&mut self, seconds: f64) -> Vec<SafetyOutputs> {
            let n = (seconds / 0.02).round() as usize;
            (0..n)
                .map(|_| {
                    self.publish();
                    self.heartbeat();
                    self.step(0.02)
                })
                .collect()
        }
    }

    #[test]
    fn fresh_setpoints_are_forwarded_once_each() {
        let mut w = World::new();
        let outs = w.stream(1.0);
        assert!(outs.iter().all(|o| o.setpoint == SetpointAction::Forward));
        assert_eq!(w.safety.state(), SafetyState::Streaming);
        // A step without a new setpoint sends nothing: setpoints are never repeated.
        let o = w.step(0.01);
        assert_eq!(o.setpoint, SetpointAction::None);
    }

    #[test]
    fn nothing_is_forwarded_before_engage() {
        let mut w = World::idle();
        let outs = w.stream(0.5);
        assert!(outs.iter().all(|o| o.setpoint == SetpointAction::None));
        assert_eq!(w.safety.state(), SafetyState::Idle);
        let o = w.request(SessionRequest::Engage { session: 9 });
        assert_eq!(o.request, Some(RequestResult::Done));
        assert!(o.events.engaged);
        assert_eq!(w.safety.session(), Some(9));
        assert_eq!(w.safety.state(), SafetyState::Engaged);
        assert_eq!(w.stream(0.02)[0].setpoint, SetpointAction::Forward);
    }

    #[test]
    fn engage_is_refused_unless_guided_airborne_and_framed() {
        let refused = |setup: &dyn Fn(&mut World), why: RefusalReason| {
            let mut w = World::idle();
            setup(&mut w);
            let o = w.request(SessionRequest::Engage { session: 1 });
            assert_eq!(o.request, Some(RequestResult::Refused(why)));
            assert_eq!(w.safety.session(), None);
            // …and nothing is forwarded afterwards.
            assert!(
                w.stream(0.2)
                    .iter()
                    .all(|o| o.setpoint == SetpointAction::None)
            );
        };
        refused(&|w| w.mode = Some(LOITER), RefusalReason::NotGuided);
        // A GUIDED heartbeat older than the link-loss limit is not "in GUIDED".
        refused(
            &|w| {
                w.last_heartbeat = Some(-2.5);
            },
            RefusalReason::NotGuided,
        );
        // On the ground or still climbing in NAV_TAKEOFF (EXTENDED_SYS_STATE TAKEOFF).
        refused(&|w| w.airborne = false, RefusalReason::NotAirborne);
        refused(&|w| w.frame_ready = false, RefusalReason::NoFrame);
        refused(&|w| w.stop = true, RefusalReason::Stopping);
        let mut w = World::idle();
        assert_eq!(
            w.request(SessionRequest::Engage { session: 0 }).request,
            Some(RequestResult::Refused(RefusalReason::Session))
        );
    }

    #[test]
    fn stale_setpoint_becomes_a_hold_within_250_ms_then_brake_then_loiter() {
        let mut w = World::new();
        w.stream(1.0);
        let stop = w.last_stamp.unwrap();
        let mut hold_at = None;
        let mut brake_at = None;
        let mut loiter_at = None;
        let mut resends = 0;
        for _ in 0..1000 {
            let o = w.step(0.005);
            assert_ne!(o.setpoint, SetpointAction::Forward);
            if o.setpoint == SetpointAction::HoldHere {
                assert!(o.events.stale_hold);
                hold_at = Some(w.now - stop);
            }
            if o.setpoint == SetpointAction::HoldResend {
                resends += 1;
            }
            if o.command_mode == Some(CopterMode::Brake) {
                assert!(o.events.brake);
                brake_at = Some(w.now - stop);
                w.mode = Some(BRAKE);
            }
            if o.command_mode == Some(CopterMode::Loiter) {
                loiter_at = Some(w.now - stop);
                w.mode = Some(LOITER);
            }
            if brake_at.is_some() && w.now - stop > 1.5 {
                w.speed = 0.1;
            }
            w.heartbeat();
        }
        let hold_at = hold_at.expect("hold sent");
        assert!(hold_at > 0.25 && hold_at <= 0.255 + 1e-9, "{hold_at}");
        let brake_at = brake_at.expect("brake commanded");
        assert!(brake_at > 1.0 && brake_at <= 1.005 + 1e-9, "{brake_at}");
        assert!(resends >= 1, "hold re-sent while waiting for the brake");
        let loiter_at = loiter_at.expect("loiter commanded");
        assert!(loiter_at > 1.5 && loiter_at < 1.6, "{loiter_at}");
        assert_eq!(w.safety.state(), SafetyState::Loiter);
        assert_eq!(w.safety.session(), None, "the brake ended the session");
    }

    #[test]
    fn a_stale_hold_without_a_fresh_position_brakes_at_once() {
        let mut w = World::new();
        w.stream(0.5);
        w.position_fresh = false;
        let mut first = None;
        for _ in 0..100 {
            let o = w.step(0.005);
            w.heartbeat();
            if o.events.brake {
                first = Some(o);
                break;
            }
            assert_eq!(
                o.setpoint,
                SetpointAction::None,
                "no hold at an old position"
            );
        }
        let o = first.expect("BRAKE");
        assert!(o.events.brake_no_position);
        assert_eq!(o.command_mode, Some(CopterMode::Brake));
        assert_eq!(
            o.setpoint,
            SetpointAction::HoldAtSetpoint,
            "a position-only target at the newest setpoint stops the pos+vel+acc drift"
        );
        assert_eq!(w.safety.state(), SafetyState::Brake);
    }

    #[test]
    fn a_downlink_loss_still_sends_a_position_target_before_brake_can_go() {
        // Telemetry stops (no position, no heartbeat) while the follower stops publishing:
        // BRAKE needs a fresh GUIDED heartbeat, so it waits; the position-only target at the
        // newest setpoint must go out anyway, or ArduCopter keeps flying the last pos+vel+acc
        // target along its velocity until GUID_TIMEOUT.
        let mut w = World::new();
        w.stream(0.5);
        w.position_fresh = false;
        // The follower goes on for 2.2 s after the last heartbeat, then stops too.
        for _ in 0..110 {
            w.publish();
            w.step(0.02);
        }
        let mut hold = None;
        for _ in 0..200 {
            let o = w.step(0.02);
            if o.setpoint != SetpointAction::None {
                hold = Some(o);
                break;
            }
        }
        let o = hold.expect("a target once the setpoints went stale");
        assert_eq!(o.setpoint, SetpointAction::HoldAtSetpoint);
        assert!(o.events.brake && o.events.brake_no_position);
        assert_eq!(
            o.command_mode, None,
            "no BRAKE on a heartbeat older than the link-loss limit"
        );
        assert_eq!(w.safety.state(), SafetyState::Brake);
    }

    #[test]
    fn a_failed_send_holds_and_a_failed_hold_brakes() {
        let mut w = World::new();
        w.stream(0.2);
        w.send_failed = true;
        let o = w.stream(0.02).pop().unwrap();
        assert!(o.events.send_failure);
        assert_eq!(o.setpoint, SetpointAction::HoldHere);
        w.send_failed = true;
        let o = w.step(0.005);
        assert!(o.events.send_failure && o.events.brake);
        assert_eq!(o.command_mode, Some(CopterMode::Brake));
    }

    #[test]
    fn brake_gives_way_to_loiter_after_the_timeout_even_if_still_moving() {
        let mut w = World::new();
        w.stream(0.2);
        let mut commanded = vec![];
        for _ in 0..1000 {
            let o = w.step(0.01);
            if let Some(m) = o.command_mode {
                commanded.push((m, w.now));
                w.mode = Some(m.custom_mode());
            }
            w.heartbeat();
        }
        assert_eq!(commanded.len(), 2);
        assert_eq!(commanded[0].0, CopterMode::Brake);
        assert_eq!(commanded[1].0, CopterMode::Loiter);
        let dt = commanded[1].1 - commanded[0].1;
        assert!((dt - 3.0).abs() < 0.011, "{dt}");
    }

    #[test]
    fn loiter_only_from_a_fresh_brake_heartbeat() {
        // The BRAKE command is lost: the autopilot stays in GUIDED (holding the last
        // target). The link never jumps to LOITER over it.
        let mut w = World::new();
        w.stream(0.2);
        for _ in 0..1000 {
            let o = w.step(0.01);
            assert_ne!(o.command_mode, Some(CopterMode::Loiter));
            w.heartbeat();
        }
        assert_eq!(w.safety.state(), SafetyState::Brake);
        // BRAKE shows up, but the heartbeat then goes silent: still no LOITER.
        w.mode = Some(BRAKE);
        w.heartbeat();
        w.speed = 0.1;
        w.last_heartbeat = Some(w.now - 2.5);
        assert_eq!(w.step(0.01).command_mode, None);
        w.heartbeat();
        assert_eq!(w.step(0.01).command_mode, Some(CopterMode::Loiter));
    }

    #[test]
    fn brake_waits_for_a_fresh_guided_heartbeat() {
        let mut w = World::new();
        w.stream(0.5);
        // The heartbeat (and everything) stops: setpoints go stale, no position.
        w.position_fresh = false;
        let lost = w.now;
        let mut o = w.step(0.3);
        assert!(o.events.brake);
        assert_eq!(
            o.command_mode,
            Some(CopterMode::Brake),
            "heartbeat still fresh"
        );
        let mut w = World::new();
        w.stream(0.5);
        w.last_heartbeat = Some(lost - 2.5);
        w.position_fresh = false;
        o = w.step(0.3);
        assert!(o.events.brake);
        assert_eq!(o.command_mode, None, "no BRAKE on a stale heartbeat");
        w.heartbeat();
        assert_eq!(w.step(0.01).command_mode, Some(CopterMode::Brake));
    }

    #[test]
    fn a_late_setpoint_ends_the_hold() {
        let mut w = World::new();
        w.stream(0.5);
        for _ in 0..60 {
            w.step(0.005);
        }
        assert_eq!(w.safety.state(), SafetyState::HoldStale);
        w.publish();
        let o = w.step(0.005);
        assert_eq!(o.setpoint, SetpointAction::Forward);
        assert_eq!(w.safety.state(), SafetyState::Streaming);
    }

    #[test]
    fn a_stale_setpoint_that_arrives_late_is_never_forwarded() {
        let mut w = World::new();
        w.stream(0.5);
        // The publisher stamped it 0.3 s ago (stuck in a queue): never forward it.
        w.last_stamp = Some(w.now - 0.3);
        w.pending = true;
        let o = w.step(0.001);
        assert_eq!(o.setpoint, SetpointAction::HoldHere);
    }

    #[test]
    fn pilot_mode_change_stops_setpoints_and_ends_the_session() {
        let mut w = World::new();
        w.stream(0.5);
        w.mode = Some(LOITER);
        w.publish();
        let o = w.step(0.02);
        assert!(o.events.pilot_override);
        assert_eq!(o.setpoint, SetpointAction::None);
        assert_eq!(o.state, SafetyState::PilotOverride);
        assert_eq!(w.safety.session(), None);
        // Still streaming upstream: nothing is sent while the pilot has it, not even
        // BRAKE when setpoints later stop.
        for _ in 0..200 {
            let o = w.stream(0.02).pop().unwrap();
            assert_eq!(o.setpoint, SetpointAction::None);
            assert_eq!(o.command_mode, None);
        }
        for _ in 0..300 {
            let o = w.step(0.01);
            assert_eq!(o.command_mode, None);
        }
        // Back in GUIDED (pilot's choice) with fresh setpoints: nothing until the daemon
        // engages again.
        w.mode = Some(GUIDED);
        assert!(
            w.stream(0.5)
                .iter()
                .all(|o| o.setpoint == SetpointAction::None)
        );
        w.request(SessionRequest::Engage { session: 2 });
        assert_eq!(w.stream(0.02)[0].setpoint, SetpointAction::Forward);
    }

    #[test]
    fn an_unknown_mode_number_is_not_guided() {
        // 19 AVOID_ADSB, 20 GUIDED_NOGPS, 22 FLOWHOLD, 23 FOLLOW, 26 AUTO_RTL, 13 SPORT …
        for mode in [19, 20, 22, 23, 24, 26, 13, 99] {
            let mut w = World::new();
            w.stream(0.3);
            w.mode = Some(mode);
            let o = w.stream(0.02).pop().unwrap();
            assert!(o.events.pilot_override, "mode {mode}");
            assert_eq!(o.setpoint, SetpointAction::None);
            // The autopilot's own mode is never met with BRAKE or LOITER.
            for _ in 0..400 {
                assert_eq!(w.step(0.01).command_mode, None, "mode {mode}");
                w.heartbeat();
            }
        }
    }

    #[test]
    fn pilot_override_during_the_hold_and_the_brake() {
        let mut w = World::new();
        w.stream(0.2);
        for _ in 0..60 {
            w.step(0.005);
        }
        assert_eq!(w.safety.state(), SafetyState::HoldStale);
        w.mode = Some(CopterMode::Rtl.custom_mode());
        assert!(w.step(0.005).events.pilot_override);

        let mut w = World::new();
        w.stream(0.2);
        while w.safety.state() != SafetyState::Brake {
            w.step(0.01);
            w.heartbeat();
        }
        // Our own BRAKE is not an override…
        w.mode = Some(BRAKE);
        assert!(!w.step(0.01).events.pilot_override);
        // …the pilot's LAND is.
        w.mode = Some(CopterMode::Land.custom_mode());
        assert!(w.step(0.01).events.pilot_override);
    }

    #[test]
    fn heartbeat_loss_after_2_s_and_recovery() {
        let mut w = World::new();
        w.stream(0.5);
        let last = w.last_heartbeat.unwrap();
        let mut lost_at = None;
        for _ in 0..400 {
            w.publish();
            let o = w.step(0.01);
            if o.events.link_lost {
                lost_at = Some(w.now - last);
            }
            // Setpoints keep flowing to the autopilot while its heartbeat is missing.
            assert_eq!(o.setpoint, SetpointAction::Forward);
        }
        let lost_at = lost_at.expect("link lost reported");
        assert!(lost_at > 2.0 && lost_at <= 2.01 + 1e-9, "{lost_at}");
        assert_eq!(w.safety.link(), LinkStatus::LinkLost);
        w.heartbeat();
        let o = w.step(0.01);
        assert!(o.events.link_recovered);
        assert_eq!(o.link, LinkStatus::Connected);
    }

    #[test]
    fn connecting_until_the_first_heartbeat() {
        let mut w = World::idle();
        w.last_heartbeat = None;
        w.mode = None;
        assert_eq!(
            w.request(SessionRequest::Engage { session: 1 }).request,
            Some(RequestResult::Refused(RefusalReason::NotGuided))
        );
        w.publish();
        let o = w.step(0.01);
        assert_eq!(o.link, LinkStatus::Connecting);
        assert_eq!(o.setpoint, SetpointAction::None);
    }

    #[test]
    fn nothing_is_streamed_before_the_ekf_origin_and_a_change_holds() {
        let mut w = World::new();
        w.frame_ready = false;
        let outs = w.stream(0.5);
        assert!(outs.iter().all(|o| o.setpoint == SetpointAction::None));
        assert_eq!(w.safety.state(), SafetyState::Engaged);
        w.frame_ready = true;
        assert_eq!(w.stream(0.02)[0].setpoint, SetpointAction::Forward);
        // The origin moves under a streaming link: hold where the vehicle is, even though
        // a fresh setpoint arrives at that very step.
        w.frame_changed = true;
        let o = w.stream(0.02).pop().unwrap();
        assert_eq!(o.setpoint, SetpointAction::HoldHere);
        assert!(o.events.frame_hold);
        assert_eq!(o.state, SafetyState::HoldStale);
        // The next fresh setpoint (converted about the new origin) resumes.
        assert_eq!(w.stream(0.02)[0].setpoint, SetpointAction::Forward);
    }

    #[test]
    fn nothing_is_forwarded_while_not_airborne() {
        let mut w = World::new();
        w.stream(0.2);
        w.airborne = false;
        let o = w.stream(0.02).pop().unwrap();
        assert!(o.events.not_airborne);
        assert_eq!(o.setpoint, SetpointAction::HoldHere);
        assert!(
            w.stream(0.2)
                .iter()
                .all(|o| o.setpoint != SetpointAction::Forward)
        );
    }

    #[test]
    fn release_holds_or_hands_over_to_loiter() {
        let mut w = World::new();
        w.stream(0.2);
        assert_eq!(
            w.request(SessionRequest::Release {
                session: 5,
                end: ReleaseEnd::HoldInGuided
            })
            .request,
            Some(RequestResult::Refused(RefusalReason::Session))
        );
        let o = w.request(SessionRequest::Release {
            session: 1,
            end: ReleaseEnd::HoldInGuided,
        });
        assert_eq!(o.request, Some(RequestResult::Done));
        assert_eq!(o.setpoint, SetpointAction::HoldHere);
        assert_eq!(o.command_mode, None);
        assert!(
            w.stream(0.5)
                .iter()
                .all(|o| o.setpoint == SetpointAction::None && o.command_mode.is_none())
        );
        assert_eq!(w.safety.state(), SafetyState::Idle);

        let mut w = World::new();
        w.stream(0.2);
        let o = w.request(SessionRequest::Release {
            session: 1,
            end: ReleaseEnd::Loiter,
        });
        assert_eq!(o.request, Some(RequestResult::ModeCommand));
        assert_eq!(o.command_mode, Some(CopterMode::Loiter));
        assert!(
            w.stream(0.5)
                .iter()
                .all(|o| o.setpoint == SetpointAction::None)
        );
    }

    #[test]
    fn brake_now_brakes_and_ends_the_session() {
        let mut w = World::new();
        w.stream(0.2);
        let o = w.request(SessionRequest::BrakeNow);
        assert_eq!(o.request, Some(RequestResult::ModeCommand));
        assert_eq!(o.command_mode, Some(CopterMode::Brake));
        assert!(o.events.brake);
        assert_eq!(w.safety.session(), None);
        assert!(
            w.stream(0.2)
                .iter()
                .all(|o| o.setpoint == SetpointAction::None)
        );
        // Not over the pilot.
        let mut w = World::new();
        w.mode = Some(LOITER);
        assert_eq!(
            w.request(SessionRequest::BrakeNow).request,
            Some(RequestResult::Refused(RefusalReason::NotGuided))
        );
    }

    #[test]
    fn hold_flag_sends_position_only_targets_at_the_setpoint() {
        let mut w = World::new();
        w.stream(0.2);
        w.hold = true;
        let outs = w.stream(0.2);
        assert!(
            outs.iter()
                .all(|o| o.setpoint == SetpointAction::HoldAtSetpoint)
        );
        assert_eq!(w.safety.state(), SafetyState::HoldRequested);
        w.hold = false;
        assert_eq!(w.stream(0.02)[0].setpoint, SetpointAction::Forward);
    }

    #[test]
    fn stop_while_streaming_holds_here_brakes_then_loiters_then_is_safe() {
        let mut w = World::new();
        w.stream(1.0);
        w.stop = true;
        w.publish();
        let o = w.step(0.005);
        assert_eq!(o.setpoint, SetpointAction::HoldHere, "a hold where it is");
        assert_eq!(o.command_mode, Some(CopterMode::Brake));
        assert!(o.events.stop_requested && o.events.stop_brake && o.events.brake);
        assert_eq!(o.stop, StopStatus::Stopping);
        w.mode = Some(BRAKE);
        // The daemon keeps publishing: nothing more is forwarded.
        let mut loiter = false;
        for k in 0..100 {
            if k == 50 {
                w.speed = 0.1;
            }
            let o = w.stream(0.01).pop().unwrap();
            assert_ne!(o.setpoint, SetpointAction::Forward);
            if o.command_mode == Some(CopterMode::Loiter) {
                loiter = true;
                w.mode = Some(LOITER);
            }
            assert_eq!(
                o.stop,
                if loiter {
                    StopStatus::Safe
                } else {
                    StopStatus::Stopping
                }
            );
        }
        assert!(loiter, "LOITER once slower than 0.3 m/s");
        assert_eq!(w.safety.state(), SafetyState::Loiter);
    }

    #[test]
    fn stop_while_idle_is_safe_at_once_and_never_starts_streaming() {
        let mut w = World::new();
        w.stop = true;
        let outs = w.stream(0.5);
        assert!(outs.iter().all(|o| o.setpoint == SetpointAction::None
            && o.command_mode.is_none()
            && o.stop == StopStatus::Safe));
        assert_eq!(w.safety.state(), SafetyState::Idle);
    }

    #[test]
    fn stop_during_a_pilot_override_leaves_the_pilot_alone() {
        let mut w = World::new();
        w.stream(0.5);
        w.mode = Some(LOITER);
        w.stop = true;
        let o = w.step(0.01);
        assert!(o.events.pilot_override);
        assert_eq!(o.command_mode, None);
        assert_eq!(o.stop, StopStatus::Safe);
    }

    #[test]
    fn stop_gives_up_after_stop_max_s() {
        let mut w = World::new();
        w.stream(0.5);
        w.stop = true;
        let start = w.now;
        let mut gave_up_at = None;
        // An autopilot that never leaves GUIDED (BRAKE lost): the link brakes, never
        // LOITERs over GUIDED, and the deadline ends the wait.
        for _ in 0..1200 {
            let o = w.step(0.01);
            if o.stop == StopStatus::GaveUp && gave_up_at.is_none() {
                gave_up_at = Some(w.now - start);
            }
            w.heartbeat();
        }
        // The request is first seen at the first step, 0.01 s after `start`.
        let t = gave_up_at.expect("gave up") - 0.01;
        assert!((10.0 - 1e-9..10.011).contains(&t), "{t}");
    }

    #[test]
    fn a_request_in_the_same_step_does_not_hide_a_pilot_override() {
        // Found by the property test below: a LOITER heartbeat arriving with a BrakeNow
        // request was not seen as an override, and once the link was lost the session's
        // setpoints were forwarded again (a pilot switching back to GUIDED would have had
        // the vehicle fly them without a new engage).
        let mut w = World::new();
        w.stream(0.1);
        w.mode = Some(LOITER);
        w.heartbeat();
        let o = w.request(SessionRequest::BrakeNow);
        assert!(o.events.pilot_override, "{o:?}");
        assert_eq!(
            o.request,
            Some(RequestResult::Refused(RefusalReason::NotGuided))
        );
        assert_eq!(w.safety.state(), SafetyState::PilotOverride);
        assert_eq!(w.safety.session(), None);
        // The heartbeat goes missing, a stale one says GUIDED: nothing is forwarded.
        w.mode = Some(GUIDED);
        w.now += 3.0;
        w.publish();
        assert_eq!(w.step(0.0).setpoint, SetpointAction::None);
    }

    #[test]
    fn never_commands_anything_but_brake_and_loiter() {
        // Drive the machine through random inputs; the only modes it ever commands are
        // BRAKE and LOITER (never a termination, never a disarm), BRAKE only from a fresh
        // GUIDED heartbeat, LOITER only from a fresh BRAKE one or a release; it forwards
        // only inside a session.
        use proptest::prelude::*;
        proptest!(|(steps in proptest::collection::vec((0.0..0.5f64, any::<bool>(), 0usize..8, any::<bool>(), 0u8..40, 0u8..12, any::<bool>()), 1..300))| {
            let mut s = Safety::new(SafetyConfig::default());
            let mut stop = false;
            let modes = [4, 5, 17, 6, 9, 0, 19, 26];
            let mut now = 0.0;
            let mut stamp: Option<f64> = None;
            // The mode of the last fresh heartbeat: streaming goes on through a link loss.
            let mut last_fresh_mode = None;
            for (dt, publish, mode, hb, stop_draw, req, fresh_pos) in steps {
                now += dt;
                if hb {
                    last_fresh_mode = Some(modes[mode]);
                }
                if publish { stamp = Some(now); }
                // A stop request arrives at a random step and stays.
                stop |= stop_draw == 0;
                let request = match req {
                    0 => Some(SessionRequest::Engage { session: 1 }),
                    1 => Some(SessionRequest::Release { session: 1, end: ReleaseEnd::Loiter }),
                    2 => Some(SessionRequest::BrakeNow),
                    _ => None,
                };
                let o = s.step(&SafetyInputs {
                    now_s: now,
                    setpoint_age_s: stamp.map(|t| now - t),
                    new_setpoint: publish,
                    setpoint_hold: false,
                    custom_mode: Some(modes[mode]),
                    heartbeat_age_s: Some(if hb { 0.0 } else { 3.0 }),
                    speed_mps: 1.0,
                    position_fresh: fresh_pos,
                    airborne: true,
                    stop_requested: stop,
                    frame_ready: true,
                    frame_changed: false,
                    send_failed: false,
                    request,
                });
                match o.command_mode {
                    Some(CopterMode::Brake) => prop_assert!(hb && modes[mode] == 4),
                    Some(CopterMode::Loiter) => prop_assert!(hb && (modes[mode] == 17 || (req == 1 && modes[mode] == 4))),
                    Some(m) => prop_assert!(false, "commanded {m}"),
                    None => {}
                }
                if o.setpoint == SetpointAction::Forward {
                    prop_assert_eq!(last_fresh_mode, Some(4));
                    prop_assert!(stamp.map(|t| now - t).unwrap() <= 0.25);
                    prop_assert!(s.session().is_some());
                    // After a stop request nothing is streamed.
                    prop_assert!(!stop);
                }
                if o.setpoint == SetpointAction::HoldHere {
                    prop_assert!(fresh_pos, "a hold needs a fresh position");
                }
                prop_assert_eq!(o.stop == StopStatus::Running, !stop);
                if o.stop == StopStatus::Safe {
                    prop_assert!(!s.flying());
                }
            }
        });
    }
}

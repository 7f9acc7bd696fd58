//! The link's safety rules as a pure state machine: `step(inputs) -> outputs`, no clock,
//! no I/O, so it is tested with a fake clock.
//!
//! Rules (decided here, not upstream):
//! - A setpoint older than [`SafetyConfig::stale_after_s`] (250 ms) is never repeated: the
//!   link sends a position-only hold target at the vehicle's current position (position
//!   targets do not time out in GUIDED) and reports [`SafetyState::HoldStale`].
//! - No setpoint for [`SafetyConfig::brake_after_s`] (1 s): command BRAKE, and once the
//!   vehicle has slowed down (or after [`SafetyConfig::brake_max_s`]) command LOITER.
//! - Mode away from GUIDED that the link did not command: stop sending setpoints at once
//!   and report [`SafetyState::PilotOverride`].
//! - No autopilot heartbeat for [`SafetyConfig::link_lost_after_s`] (2 s): report
//!   [`LinkStatus::LinkLost`]; the connection keeps retrying.
//! - Nothing is streamed before the autopilot's frames are known (the EKF origin for
//!   local-ned, also home for global-int): ArduCopter reads LOCAL_NED targets about its
//!   EKF origin, and a target converted about anything else is off by the difference. A
//!   change of the EKF origin while the link flies the vehicle holds it where it is
//!   ([`SafetyState::HoldStale`], as stale setpoints do); fresh setpoints, converted about
//!   the new origin, resume.
//! - A stop request (SIGTERM, SIGINT) while the link flies the vehicle: a position hold
//!   where the vehicle is, BRAKE, then LOITER as above; no new streaming. The process may
//!   exit once the link no longer flies the vehicle ([`StopStatus::Safe`]), or after
//!   [`SafetyConfig::stop_max_s`] at the latest ([`StopStatus::GaveUp`]; the hold target
//!   stands, and position targets do not time out in GUIDED).
//! - There is no output that terminates the flight.

use crate::frames::CopterMode;
use crate::msg::{LinkStatus, SafetyState};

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
    /// No autopilot heartbeat for this long is a lost link, s. Default 2.0.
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

/// What the state machine sees at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyInputs {
    /// Monotonic time of this step, s.
    pub now_s: f64,
    /// Age of the newest valid setpoint (now − its publish stamp), s; `None` if none ever.
    pub setpoint_age_s: Option<f64>,
    /// A setpoint arrived since the previous step.
    pub new_setpoint: bool,
    /// The newest setpoint carries the HOLD flag.
    pub setpoint_hold: bool,
    /// Flight mode of the last autopilot heartbeat; `None` before the first one.
    pub mode: Option<CopterMode>,
    /// Age of the last autopilot heartbeat, s; `None` before the first one.
    pub heartbeat_age_s: Option<f64>,
    /// Horizontal + vertical speed of the vehicle, m/s.
    pub speed_mps: f64,
    /// The process was asked to stop (SIGTERM, SIGINT); stays `true` once set.
    pub stop_requested: bool,
    /// The reference points setpoints are converted about are known (EKF origin; home too
    /// for global-int).
    pub frame_ready: bool,
    /// The EKF origin changed since the previous step.
    pub frame_changed: bool,
}

/// What to send about setpoints at this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointAction {
    /// Send nothing.
    None,
    /// Forward the newest setpoint (position + velocity + acceleration + yaw).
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
    /// BRAKE was commanded.
    pub brake: bool,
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
    /// The EKF origin changed while the link flew the vehicle: a hold here was sent.
    pub frame_hold: bool,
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

    fn enter(&mut self, state: SafetyState, now_s: f64) {
        self.state = state;
        self.entered_s = now_s;
    }

    /// Advances the machine by one step.
    pub fn step(&mut self, i: &SafetyInputs) -> SafetyOutputs {
        let c = self.config;
        let mut ev = SafetyEvents::default();
        let mut action = SetpointAction::None;
        let mut command_mode = None;

        // Link health.
        let link = match i.heartbeat_age_s {
            None => LinkStatus::Connecting,
            Some(age) if age > c.link_lost_after_s => LinkStatus::LinkLost,
            Some(_) => LinkStatus::Connected,
        };
        if link == LinkStatus::LinkLost && self.link != LinkStatus::LinkLost {
            ev.link_lost = true;
        }
        if link == LinkStatus::Connected && self.link == LinkStatus::LinkLost {
            ev.link_recovered = true;
        }
        self.link = link;

        let age = i.setpoint_age_s.unwrap_or(f64::INFINITY);
        let fresh = age <= c.stale_after_s;
        let guided = i.mode == Some(CopterMode::Guided);
        // A known mode that is not GUIDED while the link is flying the vehicle.
        let left_guided = matches!(i.mode, Some(m) if m != CopterMode::Guided);
        if i.stop_requested && self.stop_requested_s.is_none() {
            self.stop_requested_s = Some(i.now_s);
            ev.stop_requested = true;
        }
        let stopping = self.stop_requested_s.is_some();

        match self.state {
            SafetyState::Idle | SafetyState::Loiter | SafetyState::PilotOverride => {
                if guided && fresh && i.new_setpoint && !stopping && i.frame_ready {
                    self.enter(SafetyState::Streaming, i.now_s);
                    action = self.streaming_action(i);
                }
            }
            SafetyState::Streaming | SafetyState::HoldRequested | SafetyState::HoldStale
                if stopping && !left_guided =>
            {
                self.enter(SafetyState::Brake, i.now_s);
                ev.stop_brake = true;
                ev.brake = true;
                action = SetpointAction::HoldHere;
                self.last_hold_sent_s = i.now_s;
                command_mode = Some(CopterMode::Brake);
            }
            SafetyState::Streaming | SafetyState::HoldRequested => {
                if left_guided {
                    self.enter(SafetyState::PilotOverride, i.now_s);
                    ev.pilot_override = true;
                } else if i.frame_changed || !i.frame_ready {
                    self.enter(SafetyState::HoldStale, i.now_s);
                    ev.frame_hold = true;
                    action = SetpointAction::HoldHere;
                    self.last_hold_sent_s = i.now_s;
                } else if !fresh {
                    self.enter(SafetyState::HoldStale, i.now_s);
                    ev.stale_hold = true;
                    action = SetpointAction::HoldHere;
                    self.last_hold_sent_s = i.now_s;
                } else {
                    action = self.streaming_action(i);
                }
            }
            SafetyState::HoldStale => {
                if left_guided {
                    self.enter(SafetyState::PilotOverride, i.now_s);
                    ev.pilot_override = true;
                } else if fresh && i.new_setpoint && i.frame_ready && !i.frame_changed {
                    self.enter(SafetyState::Streaming, i.now_s);
                    action = self.streaming_action(i);
                } else if i.frame_changed {
                    action = SetpointAction::HoldHere;
                    ev.frame_hold = true;
                    self.last_hold_sent_s = i.now_s;
                } else if age > c.brake_after_s {
                    self.enter(SafetyState::Brake, i.now_s);
                    ev.brake = true;
                    command_mode = Some(CopterMode::Brake);
                } else if i.now_s - self.last_hold_sent_s >= c.hold_resend_period_s {
                    action = SetpointAction::HoldResend;
                    self.last_hold_sent_s = i.now_s;
                }
            }
            SafetyState::Brake => {
                let in_brake = i.mode == Some(CopterMode::Brake);
                let elapsed = i.now_s - self.entered_s;
                if left_guided && !in_brake {
                    // Someone else chose a mode (RTL, LAND, LOITER from the sticks …).
                    self.enter(SafetyState::PilotOverride, i.now_s);
                    ev.pilot_override = true;
                } else if (in_brake && i.speed_mps < c.brake_settled_speed_mps)
                    || elapsed >= c.brake_max_s
                {
                    self.enter(SafetyState::Loiter, i.now_s);
                    ev.loiter = true;
                    command_mode = Some(CopterMode::Loiter);
                }
            }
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
            setpoint: action,
            command_mode,
            events: ev,
            stop,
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

    /// A fake world: a clock, a publisher that stamps setpoints, an autopilot mode.
    struct World {
        safety: Safety,
        now: f64,
        last_stamp: Option<f64>,
        pending: bool,
        hold: bool,
        mode: Option<CopterMode>,
        last_heartbeat: Option<f64>,
        speed: f64,
        stop: bool,
        frame_ready: bool,
        frame_changed: bool,
    }

    impl World {
        fn new() -> Self {
            World {
                safety: Safety::new(SafetyConfig::default()),
                now: 0.0,
                last_stamp: None,
                pending: false,
                hold: false,
                mode: Some(CopterMode::Guided),
                last_heartbeat: Some(0.0),
                speed: 2.0,
                stop: false,
                frame_ready: true,
                frame_changed: false,
            }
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
                mode: self.mode,
                heartbeat_age_s: self.last_heartbeat.map(|h| self.now - h),
                speed_mps: self.speed,
                stop_requested: self.stop,
                frame_ready: self.frame_ready,
                frame_changed: std::mem::take(&mut self.frame_changed),
            };
            self.safety.step(&inputs)
        }
        /// Heartbeats every 1 s up to now.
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
    fn nothing_is_sent_before_guided_and_a_setpoint() {
        let mut w = World::new();
        w.mode = Some(CopterMode::Stabilize);
        let outs = w.stream(0.5);
        assert!(outs.iter().all(|o| o.setpoint == SetpointAction::None));
        assert_eq!(w.safety.state(), SafetyState::Idle);
        w.mode = Some(CopterMode::Guided);
        let o = w.step(0.01);
        assert_eq!(o.setpoint, SetpointAction::None, "no new setpoint yet");
        w.publish();
        assert_eq!(w.step(0.01).setpoint, SetpointAction::Forward);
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
                w.mode = Some(CopterMode::Brake);
            }
            if o.command_mode == Some(CopterMode::Loiter) {
                loiter_at = Some(w.now - stop);
                w.mode = Some(CopterMode::Loiter);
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
                w.mode = Some(m);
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
    fn pilot_mode_change_stops_setpoints_at_once() {
        let mut w = World::new();
        w.stream(0.5);
        w.mode = Some(CopterMode::Loiter);
        w.publish();
        let o = w.step(0.02);
        assert!(o.events.pilot_override);
        assert_eq!(o.setpoint, SetpointAction::None);
        assert_eq!(o.state, SafetyState::PilotOverride);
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
        // Back in GUIDED (pilot's choice) with fresh setpoints: streaming resumes.
        w.mode = Some(CopterMode::Guided);
        let o = w.stream(0.02).pop().unwrap();
        assert_eq!(o.setpoint, SetpointAction::Forward);
    }

    #[test]
    fn pilot_override_during_the_hold_and_the_brake() {
        let mut w = World::new();
        w.stream(0.2);
        for _ in 0..60 {
            w.step(0.005);
        }
        assert_eq!(w.safety.state(), SafetyState::HoldStale);
        w.mode = Some(CopterMode::Rtl);
        assert!(w.step(0.005).events.pilot_override);

        let mut w = World::new();
        w.stream(0.2);
        while w.safety.state() != SafetyState::Brake {
            w.step(0.01);
            w.heartbeat();
        }
        // Our own BRAKE is not an override…
        w.mode = Some(CopterMode::Brake);
        assert!(!w.step(0.01).events.pilot_override);
        // …the pilot's LAND is.
        w.mode = Some(CopterMode::Land);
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
    fn nothing_is_streamed_before_the_ekf_origin_and_a_change_holds() {
        let mut w = World::new();
        w.frame_ready = false;
        let outs = w.stream(0.5);
        assert!(outs.iter().all(|o| o.setpoint == SetpointAction::None));
        assert_eq!(w.safety.state(), SafetyState::Idle);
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
    fn connecting_until_the_first_heartbeat() {
        let mut w = World::new();
        w.last_heartbeat = None;
        w.mode = None;
        w.publish();
        let o = w.step(0.01);
        assert_eq!(o.link, LinkStatus::Connecting);
        assert_eq!(o.setpoint, SetpointAction::None);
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
        w.mode = Some(CopterMode::Brake);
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
                w.mode = Some(CopterMode::Loiter);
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
        w.mode = Some(CopterMode::Loiter);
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
        // An autopilot that never leaves GUIDED nor slows down: BRAKE, LOITER after 3 s,
        // safe from then on. The deadline is what ends the run loop's wait for mode
        // commands still unanswered (a lost link).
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
    fn never_commands_anything_but_brake_and_loiter() {
        // Drive the machine through random inputs; the only modes it ever commands are
        // BRAKE and LOITER (never a termination, never a disarm).
        use proptest::prelude::*;
        proptest!(|(steps in proptest::collection::vec((0.0..0.5f64, any::<bool>(), 0usize..6, any::<bool>(), 0u8..40), 1..300))| {
            let mut s = Safety::new(SafetyConfig::default());
            let mut stop = false;
            let modes = [CopterMode::Guided, CopterMode::Loiter, CopterMode::Brake, CopterMode::Rtl, CopterMode::Land, CopterMode::Stabilize];
            let mut now = 0.0;
            let mut stamp: Option<f64> = None;
            for (dt, publish, mode, hb, stop_draw) in steps {
                now += dt;
                if publish { stamp = Some(now); }
                // A stop request arrives at a random step and stays.
                stop |= stop_draw == 0;
                let o = s.step(&SafetyInputs {
                    now_s: now,
                    setpoint_age_s: stamp.map(|t| now - t),
                    new_setpoint: publish,
                    setpoint_hold: false,
                    mode: Some(modes[mode]),
                    heartbeat_age_s: Some(if hb { 0.0 } else { 3.0 }),
                    speed_mps: 1.0,
                    stop_requested: stop,
                    frame_ready: true,
                    frame_changed: false,
                });
                if let Some(m) = o.command_mode {
                    prop_assert!(m == CopterMode::Brake || m == CopterMode::Loiter);
                }
                if o.setpoint == SetpointAction::Forward {
                    prop_assert_eq!(modes[mode], CopterMode::Guided);
                    prop_assert!(stamp.map(|t| now - t).unwrap() <= 0.25);
                    // After a stop request nothing is streamed.
                    prop_assert!(!stop);
                }
                prop_assert_eq!(o.stop == StopStatus::Running, !stop);
                if o.stop == StopStatus::Safe {
                    prop_assert!(!s.flying());
                }
            }
        });
    }
}

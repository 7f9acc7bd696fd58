//! COMMAND_LONG with acknowledgement, retries and timeouts: set mode, arm, take off, and
//! disarm (on the ground only). A fixed table of in-flight commands, no allocation.
//!
//! A mode command never undoes the pilot: its retries stop as soon as the autopilot's
//! heartbeat shows the mode reached (done, even if the ACK was lost) or a mode that is
//! neither the one asked for nor the one when it was sent (someone else chose it:
//! [`CommandOutcome::Superseded`]).
//!
//! There is deliberately no way to build MAV_CMD_DO_FLIGHTTERMINATION (or a forced disarm)
//! here: the link never terminates a flight.

use crate::frames::{BASE_MODE_CUSTOM_MODE_ENABLED, CopterMode};
use crate::msg::{CommandOutcome, RefusalReason};
use mavlink::dialects::ardupilotmega::{COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavResult};

/// A command the link can send.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CommandRequest {
    /// MAV_CMD_DO_SET_MODE with the ArduCopter custom mode.
    SetMode(CopterMode),
    /// MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1.
    Arm,
    /// MAV_CMD_COMPONENT_ARM_DISARM, param1 = 0 (never forced); only on the ground.
    Disarm,
    /// MAV_CMD_NAV_TAKEOFF to this altitude above home, m (param 7).
    Takeoff {
        /// Altitude above home, m.
        altitude_m: f64,
    },
}

/// Why a command was not sent at all.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CommandRefusal {
    /// Disarm was asked while the vehicle is flying.
    #[error("disarm refused: the vehicle is not on the ground (land first)")]
    DisarmInFlight,
    /// Take-off altitude outside 0.5 m ..= 500 m or not finite.
    #[error("take-off altitude {altitude_m} m is outside 0.5..=500 m")]
    TakeoffAltitude {
        /// The altitude asked, m.
        altitude_m: f64,
    },
    /// Every slot of the table holds a command waiting for its ACK.
    #[error("{MAX_IN_FLIGHT} commands are already waiting for an acknowledgement: retry later")]
    Busy,
}

impl CommandRefusal {
    /// The refusal as the contract numbers it.
    pub fn reason(&self) -> RefusalReason {
        match self {
            CommandRefusal::DisarmInFlight => RefusalReason::Flying,
            CommandRefusal::TakeoffAltitude { .. } => RefusalReason::Altitude,
            CommandRefusal::Busy => RefusalReason::Busy,
        }
    }
}

/// Retry policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandConfig {
    /// Time to wait for a COMMAND_ACK before re-sending, s. Default 1.0 (ArduPilot answers
    /// within a few ms; a dropped datagram is the usual cause of silence).
    pub ack_timeout_s: f64,
    /// Sends in total before giving up. Default 4.
    pub attempts: u8,
    /// How long MAV_RESULT_IN_PROGRESS extends the wait, s. Default 5.0.
    pub in_progress_timeout_s: f64,
}

impl Default for CommandConfig {
    fn default() -> Self {
        CommandConfig {
            ack_timeout_s: 1.0,
            attempts: 4,
            in_progress_timeout_s: 5.0,
        }
    }
}

/// How many commands can wait for an ACK at once.
pub const MAX_IN_FLIGHT: usize = 8;

#[derive(Debug, Clone)]
struct InFlight {
    id: u64,
    request: CommandRequest,
    packet: COMMAND_LONG_DATA,
    deadline_s: f64,
    sent: u8,
    /// The autopilot's custom mode when the command was started.
    mode_at_start: Option<u32>,
}

/// A command that finished, for the caller to report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finished {
    /// Caller's id (0 for the link's own safety commands).
    pub id: u64,
    /// What it was.
    pub request: CommandRequest,
    /// How it ended.
    pub outcome: CommandOutcome,
    /// The autopilot's MAV_RESULT, if it answered.
    pub result: Option<MavResult>,
}

/// The table of commands waiting for acknowledgement.
#[derive(Debug, Clone)]
pub struct Commands {
    config: CommandConfig,
    target_system: u8,
    target_component: u8,
    slots: [Option<InFlight>; MAX_IN_FLIGHT],
    /// The custom mode of the last autopilot heartbeat.
    mode: Option<u32>,
}

/// The COMMAND_LONG for a request (confirmation 0).
pub fn command_long(
    request: CommandRequest,
    target_system: u8,
    target_component: u8,
) -> COMMAND_LONG_DATA {
    let mut c = COMMAND_LONG_DATA {
        target_system,
        target_component,
        confirmation: 0,
        ..COMMAND_LONG_DATA::DEFAULT
    };
    match request {
        CommandRequest::SetMode(mode) => {
            c.command = MavCmd::MAV_CMD_DO_SET_MODE;
            c.param1 = BASE_MODE_CUSTOM_MODE_ENABLED as f32;
            c.param2 = mode.custom_mode() as f32;
        }
        CommandRequest::Arm => {
            c.command = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
            c.param1 = 1.0;
        }
        CommandRequest::Disarm => {
            c.command = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
            c.param1 = 0.0;
            c.param2 = 0.0; // never 21196 (forced)
        }
        CommandRequest::Takeoff { altitude_m } => {
            c.command = MavCmd::MAV_CMD_NAV_TAKEOFF;
            c.param7 = altitude_m as f32;
        }
    }
    c
}

/// Which waiting commands [`Commands::cancel`] ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Which {
    /// The mode commands (DO_SET_MODE).
    Modes,
    /// Every command.
    All,
}

impl Commands {
    /// An empty table addressing the autopilot (`target_system`, `target_component`).
    pub fn new(config: CommandConfig, target_system: u8, target_component: u8) -> Self {
        Commands {
            config,
            target_system,
            target_component,
            slots: [const { None }; MAX_IN_FLIGHT],
            mode: None,
        }
    }

    /// An autopilot heartbeat in `custom_mode`: mode commands that see their mode reached
    /// finish as accepted, those that see another mode chosen by someone else finish as
    /// superseded — neither is sent again.
    pub fn on_heartbeat(&mut self, custom_mode: u32, finished: &mut dyn FnMut(Finished)) {
        self.mode = Some(custom_mode);
        for slot in self.slots.iter_mut() {
            let Some(f) = slot else { continue };
            let CommandRequest::SetMode(asked) = f.request else {
                continue;
            };
            let outcome = if custom_mode == asked.custom_mode() {
                CommandOutcome::Accepted
            } else if f.mode_at_start.is_some_and(|m| m != custom_mode) {
                CommandOutcome::Superseded
            } else {
                continue;
            };
            finished(Finished {
                id: f.id,
                request: f.request,
                outcome,
                result: None,
            });
            *slot = None;
        }
    }

    /// Cancels the commands still waiting — only the mode commands (`Which::Modes`: the
    /// pilot took over) or all of them (`Which::All`: the autopilot at the other end
    /// changed): reported as superseded, never re-sent.
    pub fn cancel(&mut self, which: Which, finished: &mut dyn FnMut(Finished)) {
        for slot in self.slots.iter_mut() {
            let Some(f) = slot else { continue };
            if which == Which::Modes && !matches!(f.request, CommandRequest::SetMode(_)) {
                continue;
            }
            finished(Finished {
                id: f.id,
                request: f.request,
                outcome: CommandOutcome::Superseded,
                result: None,
            });
            *slot = None;
        }
        if which == Which::All {
            self.mode = None;
        }
    }

    /// Changes the autopilot address (learned from its heartbeat).
    pub fn set_target(&mut self, target_system: u8, target_component: u8) {
        self.target_system = target_system;
        self.target_component = target_component;
    }

    /// Commands still waiting.
    pub fn in_flight(&self) -> usize {
        self.slots.iter().filter(|s| s.is_some()).count()
    }

    /// Starts a command at `now_s`; returns the packet to send now. A command of the same
    /// MAV_CMD still waiting is superseded (reported as finished through `superseded`).
    /// `on_ground` gates disarm.
    pub fn start(
        &mut self,
        now_s: f64,
        id: u64,
        request: CommandRequest,
        on_ground: bool,
        superseded: &mut dyn FnMut(Finished),
    ) -> Result<COMMAND_LONG_DATA, CommandRefusal> {
        match request {
            CommandRequest::Disarm if !on_ground => return Err(CommandRefusal::DisarmInFlight),
            CommandRequest::Takeoff { altitude_m }
                if !(altitude_m.is_finite() && (0.5..=500.0).contains(&altitude_m)) =>
            {
                return Err(CommandRefusal::TakeoffAltitude { altitude_m });
            }
            _ => {}
        }
        let packet = command_long(request, self.target_system, self.target_component);
        // Same MAV_CMD in flight: the newer request replaces it (ACKs cannot tell them apart).
        let mut free = None;
        for (i, slot) in self.slots.iter_mut().enumerate() {
            match slot {
                Some(f) if f.packet.command == packet.command => {
                    superseded(Finished {
                        id: f.id,
                        request: f.request,
                        outcome: CommandOutcome::Refused,
                        result: None,
                    });
                    *slot = None;
                    free = Some(i);
                }
                None if free.is_none() => free = Some(i),
                _ => {}
            }
        }
        let i = free.ok_or(CommandRefusal::Busy)?;
        self.slots[i] = Some(InFlight {
            id,
            request,
            packet: packet.clone(),
            deadline_s: now_s + self.config.ack_timeout_s,
            sent: 1,
            mode_at_start: self.mode,
        });
        Ok(packet)
    }

    /// Matches a COMMAND_ACK; returns the command it finished, if any.
    pub fn on_ack(&mut self, now_s: f64, ack: &COMMAND_ACK_DATA) -> Option<Finished> {
        let slot = self
            .slots
            .iter_mut()
            .find(|s| matches!(s, Some(f) if f.packet.command == ack.command))?;
        let f = slot.as_mut()?;
        if ack.result == MavResult::MAV_RESULT_IN_PROGRESS {
            f.deadline_s = now_s + self.config.in_progress_timeout_s;
            f.sent = self.config.attempts; // wait, do not re-send
            return None;
        }
        let done = Finished {
            id: f.id,
            request: f.request,
            outcome: if ack.result == MavResult::MAV_RESULT_ACCEPTED {
                CommandOutcome::Accepted
            } else {
                CommandOutcome::Rejected
            },
            result: Some(ack.result),
        };
        *slot = None;
        Some(done)
    }

    /// Re-sends commands whose ACK is late (`send` gets each packet, confirmation
    /// incremented) and reports those out of attempts through `finished`.
    pub fn poll(
        &mut self,
        now_s: f64,
        send: &mut dyn FnMut(&COMMAND_LONG_DATA),
        finished: &mut dyn FnMut(Finished),
    ) {
        for slot in self.slots.iter_mut() {
            let Some(f) = slot else { continue };
            if now_s < f.deadline_s {
                continue;
            }
            if f.sent >= self.config.attempts {
                finished(Finished {
                    id: f.id,
                    request: f.request,
                    outcome: CommandOutcome::TimedOut,
                    result: None,
                });
                *slot = None;
                continue;
            }
            f.packet.confirmation = f.packet.confirmation.saturating_add(1);
            f.sent += 1;
            f.deadline_s = now_s + self.config.ack_timeout_s;
            send(&f.packet);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ack(command: MavCmd, result: MavResult) -> COMMAND_ACK_DATA {
        COMMAND_ACK_DATA { command, result }
    }

    #[test]
    fn packets_carry_the_documented_params() {
        let c = command_long(CommandRequest::SetMode(CopterMode::Brake), 1, 1);
        assert_eq!(c.command, MavCmd::MAV_CMD_DO_SET_MODE);
        assert_eq!((c.param1, c.param2), (1.0, 17.0));
        let c = command_long(CommandRequest::Takeoff { altitude_m: 12.0 }, 1, 1);
        assert_eq!(c.command, MavCmd::MAV_CMD_NAV_TAKEOFF);
        assert_eq!(c.param7, 12.0);
        let c = command_long(CommandRequest::Arm, 1, 1);
        assert_eq!(
            (c.command, c.param1),
            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        );
        let c = command_long(CommandRequest::Disarm, 7, 3);
        assert_eq!(
            (c.param1, c.param2, c.target_system, c.target_component),
            (0.0, 0.0, 7, 3)
        );
    }

    #[test]
    fn no_request_builds_flight_termination() {
        for r in [
            CommandRequest::SetMode(CopterMode::Land),
            CommandRequest::Arm,
            CommandRequest::Disarm,
            CommandRequest::Takeoff { altitude_m: 5.0 },
        ] {
            let c = command_long(r, 1, 1);
            assert_ne!(c.command, MavCmd::MAV_CMD_DO_FLIGHTTERMINATION);
            assert_ne!(c.param2, 21196.0, "never a forced disarm");
        }
    }

    #[test]
    fn ack_finishes_the_command() {
        let mut t = Commands::new(CommandConfig::default(), 1, 1);
        t.start(0.0, 7, CommandRequest::Arm, true, &mut |_| panic!())
            .unwrap();
        assert_eq!(t.in_flight(), 1);
        assert_eq!(
            t.on_ack(
                0.1,
                &ack(MavCmd::MAV_CMD_NAV_TAKEOFF, MavResult::MAV_RESULT_ACCEPTED)
            ),
            None
        );
        let f = t
            .on_ack(
                0.1,
                &ack(
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    MavResult::MAV_RESULT_DENIED,
                ),
            )
            .unwrap();
        assert_eq!((f.id, f.outcome), (7, CommandOutcome::Rejected));
        assert_eq!(t.in_flight(), 0);
    }

    #[test]
    fn retries_then_times_out() {
        let mut t = Commands::new(CommandConfig::default(), 1, 1);
        t.start(
            0.0,
            3,
            CommandRequest::SetMode(CopterMode::Guided),
            true,
            &mut |_| {},
        )
        .unwrap();
        let mut sent = vec![];
        let mut done = vec![];
        let mut now = 0.0;
        while now < 10.0 {
            now += 0.1;
            t.poll(now, &mut |p| sent.push(p.confirmation), &mut |f| {
                done.push((f, now))
            });
        }
        assert_eq!(
            sent,
            vec![1, 2, 3],
            "3 re-sends after the first, confirmation counting up"
        );
        assert_eq!(done.len(), 1);
        assert_eq!(done[0].0.outcome, CommandOutcome::TimedOut);
        assert!((done[0].1 - 4.0).abs() < 0.11, "{}", done[0].1);
    }

    #[test]
    fn in_progress_waits_without_resending() {
        let mut t = Commands::new(CommandConfig::default(), 1, 1);
        t.start(
            0.0,
            1,
            CommandRequest::Takeoff { altitude_m: 10.0 },
            true,
            &mut |_| {},
        )
        .unwrap();
        assert!(
            t.on_ack(
                0.1,
                &ack(
                    MavCmd::MAV_CMD_NAV_TAKEOFF,
                    MavResult::MAV_RESULT_IN_PROGRESS
                )
            )
            .is_none()
        );
        let mut sent = 0;
        t.poll(3.0, &mut |_| sent += 1, &mut |_| {
            panic!("still in progress")
        });
        assert_eq!(sent, 0);
        let f = t.on_ack(
            3.5,
            &ack(MavCmd::MAV_CMD_NAV_TAKEOFF, MavResult::MAV_RESULT_ACCEPTED),
        );
        assert_eq!(f.unwrap().outcome, CommandOutcome::Accepted);
    }

    #[test]
    fn disarm_in_flight_and_bad_altitudes_are_refused() {
        let mut t = Commands::new(CommandConfig::default(), 1, 1);
        assert_eq!(
            t.start(0.0, 1, CommandRequest::Disarm, false, &mut |_| {}),
            Err(CommandRefusal::DisarmInFlight)
        );
        assert!(
            t.start(0.0, 1, CommandRequest::Disarm, true, &mut |_| {})
                .is_ok()
        );
        for alt in [0.0, -5.0, f64::NAN, 1e4] {
            assert!(matches!(
                t.start(
                    0.0,
                    2,
                    CommandRequest::Takeoff { altitude_m: alt },
                    true,
                    &mut |_| {}
                ),
                Err(CommandRefusal::TakeoffAltitude { .. })
            ));
        }
    }

    #[test]
    fn a_newer_mode_change_supersedes_the_pending_one() {
        let mut t = Commands::new(CommandConfig::default(), 1, 1);
        t.start(
            0.0,
            1,
            CommandRequest::SetMode(CopterMode::Brake),
            true,
            &mut |_| {},
        )
        .unwrap();
        let mut superseded = vec![];
        let p = t
            .start(
                0.2,
                2,
                CommandRequest::SetMode(CopterMode::Loiter),
                true,
                &mut |f| superseded.push(f.id),
            )
            .unwrap();
        assert_eq!(p.param2, 5.0);
        assert_eq!(superseded, vec![1]);
        assert_eq!(t.in_flight(), 1);
    }

    #[test]
    fn a_lost_ack_does_not_undo_the_pilots_mode() {
        // GUIDED; the link commands BRAKE; the ACK is lost and the pilot flips to LOITER
        // before the retry: the retry must not happen.
        let mut t = Commands::new(CommandConfig::default(), 1, 1);
        t.on_heartbeat(CopterMode::Guided.custom_mode(), &mut |_| panic!());
        t.start(
            0.0,
            0,
            CommandRequest::SetMode(CopterMode::Brake),
            true,
            &mut |_| {},
        )
        .unwrap();
        t.on_heartbeat(CopterMode::Guided.custom_mode(), &mut |_| {
            panic!("no change yet")
        });
        let mut done = vec![];
        t.on_heartbeat(CopterMode::Loiter.custom_mode(), &mut |f| done.push(f));
        assert_eq!(done.len(), 1);
        assert_eq!(done[0].outcome, CommandOutcome::Superseded);
        let mut resent = 0;
        t.poll(5.0, &mut |_| resent += 1, &mut |_| {
            panic!("finished already")
        });
        assert_eq!(resent, 0, "BRAKE re-sent over the pilot's LOITER");
    }

    #[test]
    fn a_mode_seen_reached_ends_the_retries_without_the_ack() {
        let mut t = Commands::new(CommandConfig::default(), 1, 1);
        t.on_heartbeat(CopterMode::Guided.custom_mode(), &mut |_| {});
        t.start(
            0.0,
            4,
            CommandRequest::SetMode(CopterMode::Brake),
            true,
            &mut |_| {},
        )
        .unwrap();
        let mut done = vec![];
        t.on_heartbeat(CopterMode::Brake.custom_mode(), &mut |f| done.push(f));
        assert_eq!((done[0].id, done[0].outcome), (4, CommandOutcome::Accepted));
        assert_eq!(t.in_flight(), 0);
        // A pilot override cancels what is left.
        t.start(
            1.0,
            5,
            CommandRequest::SetMode(CopterMode::Loiter),
            true,
            &mut |_| {},
        )
        .unwrap();
        t.start(1.0, 6, CommandRequest::Arm, true, &mut |_| {})
            .unwrap();
        let mut cancelled = vec![];
        t.cancel(Which::Modes, &mut |f| cancelled.push((f.id, f.outcome)));
        assert_eq!(cancelled, vec![(5, CommandOutcome::Superseded)]);
        assert_eq!(t.in_flight(), 1, "arm still waits");
    }

    #[test]
    fn the_table_is_bounded() {
        let mut t = Commands::new(CommandConfig::default(), 1, 1);
        // Only 3 distinct MAV_CMDs exist among requests, so the table never fills from
        // requests alone; fill it by hand to check the refusal path.
        for slot in t.slots.iter_mut() {
            *slot = Some(InFlight {
                id: 0,
                request: CommandRequest::Arm,
                packet: command_long(CommandRequest::Arm, 1, 1),
                deadline_s: 10.0,
                sent: 1,
                mode_at_start: None,
            });
        }
        for slot in t.slots.iter_mut() {
            slot.as_mut().unwrap().packet.command = MavCmd::MAV_CMD_DO_SET_HOME;
        }
        assert_eq!(
            t.start(0.0, 1, CommandRequest::Arm, true, &mut |_| {}),
            Err(CommandRefusal::Busy)
        );
    }
}

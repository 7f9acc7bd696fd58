//! The flight thread's port to the link: the newest vehicle state and link commands with
//! their outcomes (`docs/link.md`, "A flight, step by step").
//!
//! Not used by the follower: it publishes setpoints only. Blocking waits here poll every
//! 20 ms and give up at their deadline, calling back between polls so a flight can react
//! to an abort while it waits.

use hal::link::bus;
use hal::msg::{
    CommandKind, CommandOutcome, CommandReport, LinkCommand, LinkStatus, VEHICLE_STATE_VERSION,
    VehicleStateMsg, monotonic_now_ns,
};
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// A vehicle state older than this means the link is not alive (`docs/link.md`).
pub const ALIVE_WITHIN_S: f64 = 0.2;

/// The ports.
pub struct LinkPort {
    _node: Node<ipc::Service>,
    state: iceoryx2::port::subscriber::Subscriber<ipc::Service, VehicleStateMsg, ()>,
    commands: iceoryx2::port::publisher::Publisher<ipc::Service, LinkCommand, ()>,
    newest: Option<(Instant, VehicleStateMsg)>,
    next_id: u64,
}

/// How a command ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CommandEnd {
    /// Accepted by the link (and the autopilot where it asks it).
    Accepted,
    /// Any other outcome, with its report.
    Failed(CommandReport),
    /// No outcome before the deadline.
    NoAnswer,
    /// The caller's check asked to stop waiting.
    Interrupted(&'static str),
}

impl LinkPort {
    /// Opens the ports of `instance`.
    pub fn open(instance: &str) -> Result<LinkPort, String> {
        let node = bus::node().map_err(|e| e.to_string())?;
        let state = bus::vehicle_state_service(&node, instance)
            .map_err(|e| e.to_string())?
            .subscriber_builder()
            .create()
            .map_err(|e| format!("vehicle-state subscriber: {e:?}"))?;
        let commands = bus::link_command_service(&node, instance)
            .map_err(|e| e.to_string())?
            .publisher_builder()
            .create()
            .map_err(|e| format!("link-command publisher: {e:?}"))?;
        // Ids unique across daemon restarts, so a report of an earlier run is never taken
        // for ours.
        let next_id = (monotonic_now_ns() / 1000) | 1;
        Ok(LinkPort {
            _node: node,
            state,
            commands,
            newest: None,
            next_id,
        })
    }

    /// Takes in every vehicle state received; returns the newest if it is fresh.
    pub fn poll(&mut self) -> Option<VehicleStateMsg> {
        while let Ok(Some(sample)) = self.state.receive() {
            let m = *sample.payload();
            if m.version == VEHICLE_STATE_VERSION {
                self.newest = Some((Instant::now(), m));
            }
        }
        self.fresh()
    }

    /// The newest vehicle state, if younger than [`ALIVE_WITHIN_S`] by its stamp and by
    /// when it arrived.
    pub fn fresh(&self) -> Option<VehicleStateMsg> {
        let (at, m) = self.newest?;
        (self.age_s() < ALIVE_WITHIN_S && at.elapsed().as_secs_f64() < ALIVE_WITHIN_S).then_some(m)
    }

    /// Age of the newest vehicle state, s (∞ none).
    pub fn age_s(&self) -> f64 {
        match &self.newest {
            None => f64::INFINITY,
            Some((at, m)) => (monotonic_now_ns().saturating_sub(m.stamp_ns) as f64 * 1e-9)
                .max(at.elapsed().as_secs_f64()),
        }
    }

    /// Waits up to `limit` for a fresh state with the link connected to the autopilot.
    pub fn wait_connected(&mut self, limit: Duration) -> Option<VehicleStateMsg> {
        let end = Instant::now() + limit;
        loop {
            if let Some(m) = self.poll()
                && m.link() == Some(LinkStatus::Connected)
            {
                return Some(m);
            }
            if Instant::now() >= end {
                return self.fresh();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Sends a command (its `id` is filled in); returns the id.
    pub fn send(&mut self, mut cmd: LinkCommand) -> Result<u64, String> {
        cmd.id = self.next_id;
        self.next_id += 2;
        self.commands
            .send_copy(cmd)
            .map_err(|e| format!("link-command publish: {e:?}"))?;
        Ok(cmd.id)
    }

    /// Sends `cmd` and waits up to `limit` for its outcome; `interrupt` is called between
    /// polls and ends the wait when it returns a reason.
    pub fn command(
        &mut self,
        cmd: LinkCommand,
        limit: Duration,
        interrupt: &mut dyn FnMut(Option<&VehicleStateMsg>) -> Option<&'static str>,
    ) -> Result<CommandEnd, String> {
        let id = self.send(cmd)?;
        let end = Instant::now() + limit;
        loop {
            let state = self.poll();
            if let Some(r) = state.as_ref().and_then(|m| m.command(id)) {
                match CommandOutcome::from_u32(r.outcome) {
                    Some(CommandOutcome::Accepted) => return Ok(CommandEnd::Accepted),
                    Some(CommandOutcome::Pending) | Some(CommandOutcome::None) => {}
                    _ => return Ok(CommandEnd::Failed(r)),
                }
            }
            if let Some(why) = interrupt(state.as_ref()) {
                return Ok(CommandEnd::Interrupted(why));
            }
            if Instant::now() >= end {
                return Ok(CommandEnd::NoAnswer);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// A link command of `kind` (id filled in by [`LinkPort::send`]).
pub fn command(kind: CommandKind) -> LinkCommand {
    LinkCommand::new(0, kind)
}

//! Camera captures as events, not edges: the follower counts the photos it wants
//! ([`crate::msg::Setpoint::trigger_count`]), the link owes one capture command per step
//! of the count (so a trigger on a setpoint that a newer one superseded is not lost),
//! sends them a few at a time and matches each COMMAND_ACK of the capture command, oldest
//! first. A capture is never re-sent (a retry could take a second photo); one without an
//! ACK within the timeout counts as failed. Pure bookkeeping, fixed size, no allocation.

/// How many capture commands may wait for their ACK at once.
pub const MAX_CAPTURES_IN_FLIGHT: usize = 8;

/// Captures owed at most: a trigger count that jumps further (a follower bug, or a count
/// carried over from another session) is counted as requested, and the photos past this
/// as failed, instead of a burst of thousands of photos.
pub const MAX_CAPTURES_OWED: u64 = 64;

/// Capture commands sent in one step of the link's loop at most, so a backlog never
/// holds up the setpoint path.
pub const MAX_CAPTURES_PER_STEP: usize = 2;

/// What [`Captures`] reports at one call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CaptureCounts {
    /// Photos asked for (increases of the trigger count).
    pub requested: u64,
    /// Capture commands acknowledged with MAV_RESULT_ACCEPTED.
    pub taken: u64,
    /// Capture commands refused, or unanswered within the timeout.
    pub failed: u64,
}

/// The captures owed and in flight.
#[derive(Debug, Clone)]
pub struct Captures {
    ack_timeout_s: f64,
    /// The trigger count of the last setpoint seen in this session.
    seen: u64,
    /// Captures asked for and not sent yet.
    owed: u64,
    /// ACK deadlines of the captures sent, oldest first (a ring).
    deadlines: [f64; MAX_CAPTURES_IN_FLIGHT],
    head: usize,
    len: usize,
    counts: CaptureCounts,
}

impl Captures {
    /// No capture owed; an unanswered capture fails after `ack_timeout_s`.
    pub fn new(ack_timeout_s: f64) -> Self {
        Captures {
            ack_timeout_s,
            seen: 0,
            owed: 0,
            deadlines: [0.0; MAX_CAPTURES_IN_FLIGHT],
            head: 0,
            len: 0,
            counts: CaptureCounts::default(),
        }
    }

    /// A new session starts counting at 0.
    pub fn start_session(&mut self) {
        self.seen = 0;
    }

    /// The autopilot changed (a `udpin` pin that moved): the captures owed and in flight
    /// are failed, none is sent to the new vehicle.
    pub fn abandon(&mut self) {
        self.counts.failed = self
            .counts
            .failed
            .saturating_add(self.owed)
            .saturating_add(self.len as u64);
        self.owed = 0;
        self.len = 0;
        self.seen = 0;
    }

    /// The trigger count of an accepted setpoint of the session: what it adds is owed.
    pub fn on_setpoint(&mut self, trigger_count: u64) {
        if trigger_count > self.seen {
            let new = trigger_count - self.seen;
            let owed = self.owed.saturating_add(new).min(MAX_CAPTURES_OWED);
            self.counts.requested = self.counts.requested.saturating_add(new);
            self.counts.failed = self.counts.failed.saturating_add(new - (owed - self.owed));
            self.owed = owed;
            self.seen = trigger_count;
        }
    }

    /// The trigger count of the last setpoint seen in this session.
    pub fn seen(&self) -> u64 {
        self.seen
    }

    /// Whether a capture should be sent now (owed, and room to wait for its ACK); if so
    /// it is counted as in flight from `now_s`.
    pub fn take_due(&mut self, now_s: f64) -> bool {
        if self.owed == 0 || self.len == MAX_CAPTURES_IN_FLIGHT {
            return false;
        }
        self.owed -= 1;
        let i = (self.head + self.len) % MAX_CAPTURES_IN_FLIGHT;
        self.deadlines[i] = now_s + self.ack_timeout_s;
        self.len += 1;
        true
    }

    /// A capture could not be sent at all: it failed.
    pub fn send_failed(&mut self) {
        if self.len > 0 {
            self.len -= 1;
            self.counts.failed += 1;
        }
    }

    /// A COMMAND_ACK of the capture command: the oldest capture in flight is taken
    /// (`accepted`) or failed. `false` when none was waiting (an ACK that is not ours).
    pub fn on_ack(&mut self, accepted: bool) -> bool {
        if self.len == 0 {
            return false;
        }
        self.head = (self.head + 1) % MAX_CAPTURES_IN_FLIGHT;
        self.len -= 1;
        if accepted {
            self.counts.taken += 1;
        } else {
            self.counts.failed += 1;
        }
        true
    }

    /// Fails the captures whose ACK is overdue at `now_s`.
    pub fn poll(&mut self, now_s: f64) {
        while self.len > 0 && now_s >= self.deadlines[self.head] {
            self.head = (self.head + 1) % MAX_CAPTURES_IN_FLIGHT;
            self.len -= 1;
            self.counts.failed += 1;
        }
    }

    /// Counts so far.
    pub fn counts(&self) -> CaptureCounts {
        self.counts
    }

    /// Captures owed and not sent yet.
    pub fn owed(&self) -> u64 {
        self.owed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triggers_on_superseded_setpoints_are_all_captured() {
        // The follower asks for a photo on setpoints 2, 3 and 5 (count 1, 2, 3), but the
        // link only sees setpoints 1, 4 and 6 (2, 3, 5 were superseded in the queue):
        // every photo is still taken.
        let mut c = Captures::new(1.0);
        c.start_session();
        for count in [0, 2, 3] {
            c.on_setpoint(count);
        }
        assert_eq!(c.counts().requested, 3);
        let mut sent = 0;
        while c.take_due(0.0) {
            sent += 1;
        }
        assert_eq!(sent, 3);
        for _ in 0..3 {
            assert!(c.on_ack(true));
        }
        assert_eq!(c.counts().taken, 3);
        assert!(!c.on_ack(true), "no capture left to match");
    }

    #[test]
    fn a_huge_jump_of_the_trigger_count_owes_a_bounded_number_of_captures() {
        let mut c = Captures::new(1.0);
        c.start_session();
        c.on_setpoint(u64::MAX / 2);
        let counts = c.counts();
        assert_eq!(counts.requested, u64::MAX / 2);
        assert_eq!(counts.failed, u64::MAX / 2 - MAX_CAPTURES_OWED);
        // Even if every send fails, the owed captures run out.
        let mut attempts = 0;
        while c.take_due(0.0) {
            c.send_failed();
            attempts += 1;
            assert!(
                attempts <= MAX_CAPTURES_OWED,
                "the owed captures never run out"
            );
        }
        assert_eq!(attempts, MAX_CAPTURES_OWED);
        assert_eq!(c.counts().failed, u64::MAX / 2);
    }

    #[test]
    fn a_burst_is_sent_a_few_at_a_time_and_unanswered_ones_fail() {
        let mut c = Captures::new(1.0);
        c.on_setpoint(20);
        let mut sent = 0;
        while c.take_due(0.0) {
            sent += 1;
        }
        assert_eq!(sent, MAX_CAPTURES_IN_FLIGHT);
        assert_eq!(c.owed(), 20 - MAX_CAPTURES_IN_FLIGHT as u64);
        assert!(c.on_ack(false));
        c.poll(0.5);
        assert_eq!(c.counts().failed, 1);
        c.poll(1.0);
        assert_eq!(c.counts().failed, MAX_CAPTURES_IN_FLIGHT as u64);
        assert!(c.take_due(1.0), "room again");
        c.send_failed();
        assert_eq!(c.counts().failed, MAX_CAPTURES_IN_FLIGHT as u64 + 1);
    }

    #[test]
    fn a_new_session_counts_from_zero_and_repeats_add_nothing() {
        let mut c = Captures::new(1.0);
        c.on_setpoint(4);
        c.on_setpoint(4);
        assert_eq!(c.counts().requested, 4);
        c.start_session();
        c.on_setpoint(1);
        assert_eq!(c.counts().requested, 5);
        assert_eq!(c.seen(), 1);
    }

    #[test]
    fn abandoned_captures_are_failed_and_never_sent() {
        let mut c = Captures::new(1.0);
        c.start_session();
        c.on_setpoint(3);
        assert!(c.take_due(0.0)); // one in flight, two owed
        c.abandon();
        assert_eq!(c.counts().failed, 3);
        assert_eq!(c.owed(), 0);
        assert!(!c.take_due(0.1));
        assert!(!c.on_ack(true), "no capture waits for an ACK");
    }
}

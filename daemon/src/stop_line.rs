//! The stop line: the daemon-wide full-stop latch and the follower's wake-up word.
//!
//! One [`StopLine`] per daemon, shared (an `Arc`) by the safety listener, the flights and
//! the follower thread. Raising it latches the full stop and wakes the follower at once —
//! not at its next tick — so the first setpoint of the stop ramp leaves within the same
//! wake-up. The follower sleeps on the line's sequence word with a Linux futex
//! (`FUTEX_WAIT_BITSET`, an absolute CLOCK_MONOTONIC deadline, so a wake-up does not shift
//! its schedule); anything that changes what the follower should do (the latch, the
//! operator's target) bumps the word and wakes it. Atomics and one system call: nothing
//! here allocates, blocks on I/O or takes a lock.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

/// The full-stop latch and the follower's wake-up word.
#[derive(Debug, Default)]
pub struct StopLine {
    full_stop: AtomicBool,
    sequence: AtomicU32,
    /// CLOCK_MONOTONIC ns of what raised the line last (a datagram's receipt), 0: never.
    raised_at_ns: AtomicU64,
}

impl StopLine {
    /// A line not raised.
    pub fn new() -> StopLine {
        StopLine::default()
    }

    /// Latches the full stop and wakes the follower; `cause_ns` is when its cause arrived
    /// (CLOCK_MONOTONIC ns, e.g. the datagram's receipt), from which the follower measures
    /// its full-stop latency.
    pub fn raise(&self, cause_ns: u64) {
        self.raised_at_ns.store(cause_ns.max(1), Ordering::Release);
        self.full_stop.store(true, Ordering::Release);
        self.wake();
    }

    /// When the cause of the last raise arrived, CLOCK_MONOTONIC ns (0: never raised).
    pub fn raised_at_ns(&self) -> u64 {
        self.raised_at_ns.load(Ordering::Acquire)
    }

    /// Clears the latch (RESUME, or the operator starting a new flight) and wakes the
    /// follower.
    pub fn clear(&self) {
        self.full_stop.store(false, Ordering::Release);
        self.wake();
    }

    /// Whether the full stop is latched.
    pub fn is_raised(&self) -> bool {
        self.full_stop.load(Ordering::Acquire)
    }

    /// Wakes the follower thread now (a new target for it).
    pub fn wake(&self) {
        self.sequence.fetch_add(1, Ordering::AcqRel);
        // SAFETY: FUTEX_WAKE on a live, aligned u32 owned by `self`; no other pointer is
        // read. A futex word private to this process.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                self.sequence.as_ptr(),
                libc::FUTEX_WAKE | libc::FUTEX_PRIVATE_FLAG,
                i32::MAX,
            );
        }
    }

    /// The wake-up word now: read it before looking at what to do, then pass it to
    /// [`StopLine::sleep_until`], so a wake-up in between is not missed.
    pub fn sequence(&self) -> u32 {
        self.sequence.load(Ordering::Acquire)
    }

    /// Sleeps until `deadline_ns` on CLOCK_MONOTONIC (absolute) or until the word moves
    /// past `seen`. `true` when woken (the word moved), `false` at the deadline.
    pub fn sleep_until(&self, seen: u32, deadline_ns: u64) -> bool {
        let ts = libc::timespec {
            tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
        };
        loop {
            if self.sequence() != seen {
                return true;
            }
            // SAFETY: FUTEX_WAIT_BITSET on a live, aligned u32 owned by `self`, with a
            // valid absolute timespec (CLOCK_MONOTONIC: FUTEX_CLOCK_REALTIME not set).
            let r = unsafe {
                libc::syscall(
                    libc::SYS_futex,
                    self.sequence.as_ptr(),
                    libc::FUTEX_WAIT_BITSET | libc::FUTEX_PRIVATE_FLAG,
                    seen,
                    &ts as *const libc::timespec,
                    std::ptr::null::<u32>(),
                    libc::FUTEX_BITSET_MATCH_ANY,
                )
            };
            if r == 0 {
                // Woken (or spuriously): the loop looks at the word again.
                continue;
            }
            match std::io::Error::last_os_error().raw_os_error() {
                Some(libc::ETIMEDOUT) => return false,
                // EAGAIN: the word had already moved; EINTR: a signal.
                Some(libc::EAGAIN) | Some(libc::EINTR) => continue,
                // Anything else (not expected on Linux): a plain sleep keeps the schedule.
                _ => {
                    sleep_plain(&ts);
                    return self.sequence() != seen;
                }
            }
        }
    }
}

/// `clock_nanosleep` to the absolute CLOCK_MONOTONIC time `ts` (retried on EINTR).
fn sleep_plain(ts: &libc::timespec) {
    // SAFETY: a valid timespec; no remaining-time output with TIMER_ABSTIME.
    while unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            ts,
            std::ptr::null_mut(),
        )
    } == libc::EINTR
    {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use hal::msg::monotonic_now_ns;
    use std::sync::Arc;

    #[test]
    fn a_deadline_passes_without_a_wake_up() {
        let line = StopLine::new();
        let seen = line.sequence();
        let deadline = monotonic_now_ns() + 20_000_000;
        assert!(!line.sleep_until(seen, deadline));
        assert!(monotonic_now_ns() >= deadline, "slept to the deadline");
    }

    #[test]
    fn a_wake_up_before_the_sleep_is_not_missed() {
        let line = StopLine::new();
        let seen = line.sequence();
        line.raise(monotonic_now_ns());
        // An hour away: only the moved word can end this sleep.
        assert!(line.sleep_until(seen, monotonic_now_ns() + 3_600_000_000_000));
        assert!(line.is_raised());
    }

    #[test]
    fn raise_wakes_a_sleeping_thread_and_clear_unlatches() {
        let line = Arc::new(StopLine::new());
        let seen = line.sequence();
        let sleeper = {
            let line = line.clone();
            std::thread::spawn(move || {
                line.sleep_until(seen, monotonic_now_ns() + 3_600_000_000_000)
            })
        };
        line.raise(monotonic_now_ns());
        assert!(
            sleeper.join().unwrap(),
            "woken, not timed out after an hour"
        );
        line.clear();
        assert!(!line.is_raised());
        assert_eq!(line.sequence(), seen.wrapping_add(2));
    }
}

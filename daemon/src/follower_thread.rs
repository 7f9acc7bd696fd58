//! The follower thread: runs [`Follower`] at a fixed rate and publishes its setpoints on
//! `<instance>/setpoint`.
//!
//! A dedicated OS thread (not a tokio task) sleeps to absolute deadlines on CLOCK_MONOTONIC
//! (so a late wake-up does not shift the next one) on the [`StopLine`]'s futex word, so a
//! full stop or a new target wakes it at once and the first setpoint of the stop ramp
//! leaves within that wake-up (an extra step, off the schedule). It asks for SCHED_FIFO
//! when the daemon may (and logs one clear line when it may not), and talks to the rest of
//! the daemon through atomics only: the target (fly, pause, stop), the full-stop latch and
//! a quit flag in, the state, plan time, counters and period statistics out. A latched
//! full stop flies as a pause the operator cannot lift: the vehicle comes to rest along
//! the path and holds until the latch is cleared. Nothing in
//! its loop allocates (the iceoryx2 publish aside, see `docs/flight.md`), blocks on I/O or
//! takes a lock another thread holds.

use crate::follower::Follower;
use crate::follower::{FollowerState, Leg, MAX_LEGS, Target};
use crate::stop_line::StopLine;
use hal::link::bus;
use hal::msg::{GeoOrigin, monotonic_now_ns};
use planner_core::time_scale::RampLimits;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

/// Settings of the follower (config `[follower]`).
#[derive(Clone, Debug, PartialEq)]
pub struct FollowerSettings {
    /// Setpoint rate, Hz (default 50).
    pub rate_hz: f64,
    /// SCHED_FIFO priority to ask for, 1..=99; 0: do not ask (default 50).
    pub rt_priority: i32,
    /// iceoryx2 instance of the link.
    pub instance: String,
}

/// Period deviation histogram: buckets of [`JITTER_BUCKET_NS`], the last one open-ended.
pub const JITTER_BUCKETS: usize = 200;
/// Width of a jitter bucket, ns (50 µs: 200 buckets span 10 ms).
pub const JITTER_BUCKET_NS: u64 = 50_000;

/// What the follower thread shares with the daemon: atomics only.
#[derive(Debug)]
pub struct FollowerShared {
    target: AtomicU32,
    quit: AtomicBool,
    ended: AtomicBool,
    state: AtomicU32,
    leg: AtomicU32,
    plan_time_bits: AtomicU64,
    time_scale_bits: AtomicU64,
    trigger_count: AtomicU64,
    published: AtomicU64,
    publish_errors: AtomicU64,
    overruns: AtomicU64,
    early_wakes: AtomicU64,
    full_stop_latency_ns: AtomicU64,
    full_stop_received_ns: AtomicU64,
    max_jitter_ns: AtomicU64,
    max_work_ns: AtomicU64,
    period_sum_ns: AtomicU64,
    periods: AtomicU64,
    jitter: [AtomicU64; JITTER_BUCKETS],
    leg_started_ns: [AtomicU64; MAX_LEGS],
    /// 0 not asked, 1 SCHED_FIFO granted, 2 refused.
    realtime: AtomicU32,
    line: Arc<StopLine>,
}

impl FollowerShared {
    fn new(line: Arc<StopLine>) -> FollowerShared {
        FollowerShared {
            line,
            target: AtomicU32::new(Target::Fly as u32),
            quit: AtomicBool::new(false),
            ended: AtomicBool::new(false),
            state: AtomicU32::new(FollowerState::Flying as u32),
            leg: AtomicU32::new(0),
            plan_time_bits: AtomicU64::new(0),
            time_scale_bits: AtomicU64::new(1f64.to_bits()),
            trigger_count: AtomicU64::new(0),
            published: AtomicU64::new(0),
            publish_errors: AtomicU64::new(0),
            overruns: AtomicU64::new(0),
            early_wakes: AtomicU64::new(0),
            full_stop_latency_ns: AtomicU64::new(0),
            full_stop_received_ns: AtomicU64::new(0),
            max_jitter_ns: AtomicU64::new(0),
            max_work_ns: AtomicU64::new(0),
            period_sum_ns: AtomicU64::new(0),
            periods: AtomicU64::new(0),
            jitter: std::array::from_fn(|_| AtomicU64::new(0)),
            leg_started_ns: std::array::from_fn(|_| AtomicU64::new(0)),
            realtime: AtomicU32::new(0),
        }
    }

    /// Sets the target (level-triggered; a stop stays a stop) and wakes the thread, so
    /// it acts on it now rather than at its next tick.
    pub fn set_target(&self, t: Target) {
        self.target.store(t as u32, Ordering::Release);
        self.line.wake();
    }

    /// The target last set.
    pub fn target(&self) -> Target {
        Target::from_u32(self.target.load(Ordering::Acquire))
    }

    /// What the thread flies to: the target, a pause at least while the full stop is
    /// latched.
    pub fn effective_target(&self) -> Target {
        match self.target() {
            Target::Fly if self.line.is_raised() => Target::Pause,
            t => t,
        }
    }

    /// Whether the thread has ended (quit, or failed to start).
    pub fn ended(&self) -> bool {
        self.ended.load(Ordering::Acquire)
    }

    /// A snapshot for `/status`.
    pub fn snapshot(&self) -> FollowerSnapshot {
        let counts: Vec<u64> = self
            .jitter
            .iter()
            .map(|c| c.load(Ordering::Relaxed))
            .collect();
        let total: u64 = counts.iter().sum();
        let quantile = |q: f64| -> Option<f64> {
            if total == 0 {
                return None;
            }
            let want = (q * total as f64).ceil().max(1.0) as u64;
            let mut seen = 0;
            for (i, c) in counts.iter().enumerate() {
                seen += c;
                if seen >= want {
                    // The upper edge of the bucket: never an underestimate.
                    return Some(((i as u64 + 1) * JITTER_BUCKET_NS) as f64 * 1e-3);
                }
            }
            None
        };
        let periods = self.periods.load(Ordering::Relaxed);
        FollowerSnapshot {
            state: FollowerState::from_u32(self.state.load(Ordering::Relaxed))
                .unwrap_or(FollowerState::Flying),
            leg: self.leg.load(Ordering::Relaxed) as usize,
            plan_time_s: f64::from_bits(self.plan_time_bits.load(Ordering::Relaxed)),
            time_scale: f64::from_bits(self.time_scale_bits.load(Ordering::Relaxed)),
            trigger_count: self.trigger_count.load(Ordering::Relaxed),
            published: self.published.load(Ordering::Relaxed),
            publish_errors: self.publish_errors.load(Ordering::Relaxed),
            overruns: self.overruns.load(Ordering::Relaxed),
            early_wakes: self.early_wakes.load(Ordering::Relaxed),
            full_stop_latency_us: match self.full_stop_latency_ns.load(Ordering::Relaxed) {
                0 => None,
                ns => Some(ns as f64 * 1e-3),
            },
            full_stop_received_ns: match self.full_stop_received_ns.load(Ordering::Relaxed) {
                0 => None,
                ns => Some(ns),
            },
            period_mean_ms: (periods > 0)
                .then(|| self.period_sum_ns.load(Ordering::Relaxed) as f64 / periods as f64 * 1e-6),
            jitter_p50_us: quantile(0.5),
            jitter_p99_us: quantile(0.99),
            jitter_max_us: (total > 0)
                .then(|| self.max_jitter_ns.load(Ordering::Relaxed) as f64 * 1e-3),
            work_max_us: (total > 0)
                .then(|| self.max_work_ns.load(Ordering::Relaxed) as f64 * 1e-3),
            realtime: match self.realtime.load(Ordering::Relaxed) {
                1 => Some(true),
                2 => Some(false),
                _ => None,
            },
            leg_started_ns: std::array::from_fn(|i| {
                let v = self.leg_started_ns[i].load(Ordering::Relaxed);
                (v != 0).then_some(v)
            }),
        }
    }
}

/// The follower as `/status` shows it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FollowerSnapshot {
    /// What it does.
    #[serde(serialize_with = "state_name")]
    pub state: FollowerState,
    /// Leg flown (0 first).
    pub leg: usize,
    /// Plan time in the leg, s.
    pub plan_time_s: f64,
    /// Time scale λ (1 full speed, 0 at rest).
    pub time_scale: f64,
    /// Images asked for so far.
    pub trigger_count: u64,
    /// Setpoints published.
    pub published: u64,
    /// Publishes that failed.
    pub publish_errors: u64,
    /// Wake-ups later than a whole period (the missed deadline is skipped).
    pub overruns: u64,
    /// Steps off the schedule: woken by a full stop or a new target.
    pub early_wakes: u64,
    /// The last full stop: from its cause's arrival (the datagram's receipt) to the first
    /// setpoint of the stop published, µs (`null`: none during this flight).
    pub full_stop_latency_us: Option<f64>,
    /// When that stop's cause arrived (the datagram's receipt), CLOCK_MONOTONIC ns.
    pub full_stop_received_ns: Option<u64>,
    /// Mean period, ms.
    pub period_mean_ms: Option<f64>,
    /// Median |period − nominal|, µs (upper edge of its 50 µs bucket).
    pub jitter_p50_us: Option<f64>,
    /// 99th percentile of |period − nominal|, µs (upper bucket edge).
    pub jitter_p99_us: Option<f64>,
    /// Largest |period − nominal|, µs.
    pub jitter_max_us: Option<f64>,
    /// Longest step (wake-up to the end of the publish), µs: a long period with a short
    /// step is a late wake-up (the scheduler, or a virtual machine's host), not our work.
    pub work_max_us: Option<f64>,
    /// Whether SCHED_FIFO was granted (`null`: not asked for).
    pub realtime: Option<bool>,
    /// When each leg started, CLOCK_MONOTONIC ns.
    pub leg_started_ns: [Option<u64>; MAX_LEGS],
}

fn state_name<S: serde::Serializer>(s: &FollowerState, ser: S) -> Result<S::Ok, S::Error> {
    ser.serialize_str(s.name())
}

/// A running follower thread; dropping it quits the thread and waits for it.
pub struct FollowerThread {
    shared: Arc<FollowerShared>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl FollowerThread {
    /// Starts flying `legs` about `origin` in link session `session_id`, held while `line`
    /// is raised; `limits` are the vehicle's ([`crate::follower::Follower::new`]). Returns
    /// once the publisher exists (or with why it could not be made).
    pub fn start(
        legs: Vec<Leg>,
        origin: GeoOrigin,
        session_id: u64,
        limits: RampLimits,
        settings: &FollowerSettings,
        line: Arc<StopLine>,
    ) -> Result<FollowerThread, String> {
        if !(settings.rate_hz.is_finite() && (1.0..=1000.0).contains(&settings.rate_hz)) {
            return Err(format!(
                "follower.rate_hz {} is not in 1..=1000",
                settings.rate_hz
            ));
        }
        let shared = Arc::new(FollowerShared::new(line));
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
        let thread = {
            let shared = shared.clone();
            let settings = settings.clone();
            std::thread::Builder::new()
                .name("follower".into())
                .spawn(move || {
                    run(
                        legs, origin, session_id, limits, &settings, &shared, ready_tx,
                    );
                    shared.ended.store(true, Ordering::Release);
                })
                .map_err(|e| format!("cannot start the follower thread: {e}"))?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(FollowerThread {
                shared,
                thread: Some(thread),
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => {
                let _ = thread.join();
                Err("the follower thread ended before it was ready".into())
            }
        }
    }

    /// The shared state.
    pub fn shared(&self) -> &Arc<FollowerShared> {
        &self.shared
    }
}

impl Drop for FollowerThread {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::Release);
        self.shared.line.wake();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Asks for SCHED_FIFO at `priority`; whether it was granted.
fn ask_realtime(priority: i32) -> bool {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: sched_setscheduler on the calling thread (pid 0) with a valid parameter.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}

fn run(
    legs: Vec<Leg>,
    origin: GeoOrigin,
    session_id: u64,
    limits: RampLimits,
    settings: &FollowerSettings,
    shared: &FollowerShared,
    ready: std::sync::mpsc::SyncSender<Result<(), String>>,
) {
    let publisher = bus::node()
        .and_then(|node| {
            let service = bus::setpoint_service(&node, &settings.instance)?;
            Ok((node, service))
        })
        .map_err(|e| e.to_string())
        .and_then(|(node, service)| {
            service
                .publisher_builder()
                .create()
                .map(|p| (node, service, p))
                .map_err(|e| {
                    format!(
                        "setpoint publisher on {}/setpoint: {e:?} (is another follower flying?)",
                        settings.instance
                    )
                })
        });
    let (_node, _service, publisher) = match publisher {
        Ok(p) => p,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    if settings.rt_priority > 0 {
        if ask_realtime(settings.rt_priority) {
            shared.realtime.store(1, Ordering::Relaxed);
            tracing::info!(
                priority = settings.rt_priority,
                "follower runs with SCHED_FIFO"
            );
        } else {
            shared.realtime.store(2, Ordering::Relaxed);
            tracing::warn!(
                priority = settings.rt_priority,
                "follower: SCHED_FIFO not permitted (needs CAP_SYS_NICE or LimitRTPRIO); it runs at normal priority, its period jitter is in /status"
            );
        }
    }
    let period_ns = (1e9 / settings.rate_hz) as u64;
    let start = monotonic_now_ns();
    let mut follower = Follower::new(legs, origin, session_id, start, limits);
    let _ = ready.send(Ok(()));
    let mut deadline = start;
    let mut last_wake: Option<u64> = None;
    let mut scheduled = true;
    // The raise last measured (its cause's CLOCK_MONOTONIC ns).
    let mut measured_raise = shared.line.raised_at_ns();
    loop {
        if shared.quit.load(Ordering::Acquire) {
            return;
        }
        // Read before the target: a wake-up after this point ends the coming sleep.
        let seen = shared.line.sequence();
        let now = monotonic_now_ns();
        // Periods are measured between scheduled wake-ups only.
        if scheduled {
            if let Some(prev) = last_wake {
                record_period(shared, now - prev, period_ns);
            }
            last_wake = Some(now);
        } else {
            last_wake = None;
        }
        let (sp, info) = follower.step(now, shared.effective_target());
        if publisher.send_copy(sp).is_ok() {
            shared.published.fetch_add(1, Ordering::Relaxed);
        } else {
            shared.publish_errors.fetch_add(1, Ordering::Relaxed);
        }
        shared.state.store(info.state as u32, Ordering::Relaxed);
        shared.leg.store(info.leg as u32, Ordering::Relaxed);
        shared
            .plan_time_bits
            .store(info.plan_time_s.to_bits(), Ordering::Relaxed);
        shared
            .time_scale_bits
            .store(info.time_scale.to_bits(), Ordering::Relaxed);
        shared
            .trigger_count
            .store(sp.trigger_count, Ordering::Relaxed);
        for i in 0..MAX_LEGS {
            if let Some(t) = follower.leg_started_ns(i) {
                shared.leg_started_ns[i].store(t, Ordering::Relaxed);
            }
        }
        let after = monotonic_now_ns();
        shared.max_work_ns.fetch_max(after - now, Ordering::Relaxed);
        // The first setpoint that no longer flies on after a full stop: the stop ramp's
        // first (or the rest's, when already at rest).
        let raised = shared.line.raised_at_ns();
        if raised != measured_raise
            && shared.line.is_raised()
            && !matches!(info.state, FollowerState::Flying | FollowerState::Resuming)
        {
            measured_raise = raised;
            shared
                .full_stop_received_ns
                .store(raised, Ordering::Relaxed);
            shared
                .full_stop_latency_ns
                .store(after.saturating_sub(raised).max(1), Ordering::Relaxed);
        }
        if scheduled {
            deadline += period_ns;
            if after >= deadline + period_ns {
                // More than a whole period late: skip the missed deadlines.
                shared.overruns.fetch_add(1, Ordering::Relaxed);
                deadline = after + period_ns - (after - deadline) % period_ns;
            }
        }
        scheduled = !shared.line.sleep_until(seen, deadline);
        if !scheduled {
            shared.early_wakes.fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn record_period(shared: &FollowerShared, period: u64, nominal: u64) {
    let dev = period.abs_diff(nominal);
    let bucket = ((dev / JITTER_BUCKET_NS) as usize).min(JITTER_BUCKETS - 1);
    shared.jitter[bucket].fetch_add(1, Ordering::Relaxed);
    shared.max_jitter_ns.fetch_max(dev, Ordering::Relaxed);
    shared.period_sum_ns.fetch_add(period, Ordering::Relaxed);
    shared.periods.fetch_add(1, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner_core::dynamics::Dynamics;
    use planner_core::flight_path::FlightPath;
    use planner_core::transit::{Transit, TransitSettings};
    use planner_core::vehicle::Vehicle;
    use std::time::{Duration, Instant};

    /// Polls `f` every ms for up to 30 s (a bound on a hung test, not a timing claim).
    fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
        let deadline = Instant::now() + Duration::from_secs(30);
        while !f() {
            assert!(Instant::now() < deadline, "never: {what}");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn a_full_stop_wakes_the_thread_between_its_ticks_and_resume_lifts_it() {
        let d = Dynamics::new(&Vehicle::preset("iris-plus").unwrap()).unwrap();
        let a = nalgebra::Vector3::new(0.0, 0.0, 10.0);
        let b = nalgebra::Vector3::new(200.0, 0.0, 10.0);
        let look = nalgebra::Vector3::new(100.0, 50.0, 0.0);
        let transit = Transit::plan(a, look, b, look, 10.0, &TransitSettings::default());
        let legs = vec![Leg {
            path: FlightPath::plan(&d, &transit, None, &[]).unwrap(),
            triggers: false,
        }];
        let origin = GeoOrigin {
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_amsl_m: 400.0,
        };
        // One step a second: only a wake-up can make a second step come early.
        let settings = FollowerSettings {
            rate_hz: 1.0,
            rt_priority: 0,
            instance: format!("flightd-test-wake-{}", std::process::id()),
        };
        let line = Arc::new(StopLine::new());
        let limits =
            RampLimits::for_vehicle(&planner_core::vehicle::Vehicle::preset("iris-plus").unwrap());
        let t = FollowerThread::start(legs, origin, 9, limits, &settings, line.clone()).unwrap();
        let shared = t.shared().clone();
        wait_for("the first step", || shared.snapshot().published >= 1);
        line.raise(monotonic_now_ns());
        wait_for("the stop ramp and its latency", || {
            let snap = shared.snapshot();
            snap.state == FollowerState::Stopping && snap.full_stop_latency_us.is_some()
        });
        let snap = shared.snapshot();
        assert_eq!(snap.early_wakes, 1, "{snap:?}");
        assert_eq!(shared.effective_target(), Target::Pause);
        assert_eq!(
            shared.target(),
            Target::Fly,
            "the operator's target is kept"
        );
        line.clear();
        assert_eq!(shared.effective_target(), Target::Fly);
        drop(t);
        assert!(shared.ended());
    }

    #[test]
    fn jitter_quantiles_are_bucket_upper_edges() {
        let s = FollowerShared::new(Arc::new(StopLine::new()));
        for _ in 0..98 {
            record_period(&s, 20_000_000 + 10_000, 20_000_000);
        }
        record_period(&s, 20_000_000 - 120_000, 20_000_000);
        record_period(&s, 20_000_000 + 3_000_000, 20_000_000);
        let snap = s.snapshot();
        assert_eq!(snap.jitter_p50_us, Some(50.0));
        assert_eq!(
            snap.jitter_p99_us,
            Some(150.0),
            "the 99th of 100 is the 120 µs one"
        );
        assert_eq!(snap.jitter_max_us, Some(3000.0));
        let mean = snap.period_mean_ms.unwrap();
        assert!((mean - 20.0386).abs() < 1e-6, "{mean}");
    }

    #[test]
    fn a_deviation_beyond_the_histogram_lands_in_the_last_bucket() {
        let s = FollowerShared::new(Arc::new(StopLine::new()));
        record_period(&s, 1_000_000_000, 20_000_000);
        assert_eq!(s.jitter[JITTER_BUCKETS - 1].load(Ordering::Relaxed), 1);
        assert_eq!(s.snapshot().jitter_max_us, Some(980_000.0));
    }
}

//! The full-stop safety listener (`../shared/spec/safety-channel.md`): FDS1 datagrams over
//! UDP on a thread of its own — never the tokio runtime — so a stop arrives when the API
//! is hung, the planner holds every core, or the Wi-Fi drops packets.
//!
//! For each datagram, in this order:
//!
//! 1. Receive with a bounded timeout (100 ms, shorter when the dead-man is due), so the
//!    thread notices [`SafetyListener`] being dropped and the dead-man firing.
//! 2. Judge it ([`Gate::judge`]): length, magic, command, reserved bytes, tag (constant
//!    time), then the counter against the high-water mark. A refusal is counted by reason,
//!    logged at most once per 5 s with the counts ([`RefusalLog`]), and never answered.
//! 3. Act, persisting the high-water mark (temp file, fsync, rename, fsync directory):
//!    - FULL_STOP: raise the [`StopLine`] (latch and wake the follower), call the handler, acknowledge, **then** persist — on
//!      a second thread (`safety-state`), so neither this stop nor one arriving during the
//!      write waits for the disk; a replayed stop only stops;
//!    - RESUME: persist **first**, then clear the latch, call the handler, acknowledge — a
//!      RESUME that cannot be persisted is not acted on (nor answered), so no restart can
//!      make an old RESUME count again;
//!    - PING: feed the dead-man, call the handler, acknowledge, persist on the second
//!      thread (so a replayed old PING cannot keep the dead-man quiet after a restart).
//! 4. Acknowledge to the sender's address: the same layout, command | 0x80, the same
//!    counter, our time, tagged with the same key.
//!
//! The dead-man ([`DeadMan`], off unless configured) raises a FULL_STOP when no PING came
//! for its timeout while the daemon says a flight is `armed`. The latch, the dead-man and
//! the refusal log are plain state with a fake-clock `step`, unit-tested without threads.

use crate::safety_datagram::{
    Command, Datagram, Direction, Refusal, RefusalKind, SafetyKey, check_counter,
};
use crate::stop_line::StopLine;
use std::io::Write as _;
use std::net::{SocketAddr, UdpSocket};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The listener's default UDP port (clear of MAVLink's 14550/14555).
pub const DEFAULT_PORT: u16 = 14600;
/// Longest a receive blocks before the thread looks at its stop flag and the dead-man.
const POLL: Duration = Duration::from_millis(100);
/// At most one refusal report per this interval.
pub const REFUSAL_LOG_INTERVAL: Duration = Duration::from_secs(5);

/// What the listener tells the daemon.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SafetyEvent {
    /// Bring the vehicle to rest along the path and hold; the latch is already set.
    FullStop(StopCause),
    /// Release the latch (already cleared).
    Resume { counter: u64, from: SocketAddr },
    /// A liveness probe.
    Ping { counter: u64, from: SocketAddr },
}

/// Why a full stop was raised.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StopCause {
    /// An authenticated FULL_STOP datagram.
    Datagram { counter: u64, from: SocketAddr },
    /// No PING for `silent_for` while armed.
    DeadMan { silent_for: Duration },
}

/// The daemon's reaction to events, called on the listener thread: it must return
/// quickly (wake the follower, set a flag), never block on the network or a lock the API
/// holds for long.
pub type SafetyHandler = Arc<dyn Fn(SafetyEvent) + Send + Sync>;

/// What the listener needs.
#[derive(Clone, Debug)]
pub struct ListenerSettings {
    /// UDP address to bind.
    pub bind: SocketAddr,
    /// The pre-shared key.
    pub key: SafetyKey,
    /// Where the replay high-water mark is kept.
    pub state_file: PathBuf,
    /// Dead-man timeout; `None` = off.
    pub dead_man: Option<Duration>,
    /// The daemon's full-stop latch, raised by FULL_STOP and the dead-man, cleared by
    /// RESUME.
    pub line: Arc<StopLine>,
}

/// A listener that cannot start.
#[derive(Debug, thiserror::Error)]
pub enum ListenerError {
    /// The state file exists but cannot be read or used.
    #[error(
        "safety state file {path}: {detail} (it holds the replay high-water mark; remove it only together with changing the key)"
    )]
    State { path: PathBuf, detail: String },
    /// The UDP address cannot be bound.
    #[error("safety.bind {addr}: cannot bind: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    /// The thread cannot be spawned.
    #[error("cannot start the safety listener thread: {0}")]
    Thread(std::io::Error),
}

// ---------------------------------------------------------------------------------------
// Pure parts.

/// Authentication and replay: the key and the highest counter accepted with it.
#[derive(Debug)]
pub struct Gate {
    key: SafetyKey,
    high_water: u64,
}

impl Gate {
    /// A gate that accepts counters above `high_water`.
    pub fn new(key: SafetyKey, high_water: u64) -> Self {
        Gate { key, high_water }
    }

    /// The datagram if it is an authentic request with a fresh counter.
    pub fn judge(&self, bytes: &[u8]) -> Result<Datagram, Refusal> {
        let d = Datagram::decode(bytes, Direction::Request, &self.key)?;
        check_counter(d.counter, self.high_water)?;
        Ok(d)
    }

    /// Records `counter` as accepted.
    pub fn commit(&mut self, counter: u64) {
        self.high_water = self.high_water.max(counter);
    }

    /// The highest counter accepted.
    pub fn high_water(&self) -> u64 {
        self.high_water
    }

    /// The signed acknowledgement of `d`, stamped `now_unix_ms`.
    pub fn ack(&self, d: &Datagram, now_unix_ms: u64) -> [u8; 56] {
        d.ack(now_unix_ms).encode(&self.key)
    }
}

/// The optional dead-man: fires once per silence — no PING for `timeout` since the later
/// of the last PING and the arming — while armed.
#[derive(Debug)]
pub struct DeadMan {
    timeout: Duration,
    last_ping: Option<Instant>,
    /// The start of the silence it last fired for.
    fired_for: Option<Instant>,
}

impl DeadMan {
    /// A dead-man with `timeout`.
    pub fn new(timeout: Duration) -> Self {
        DeadMan {
            timeout,
            last_ping: None,
            fired_for: None,
        }
    }

    /// A PING arrived.
    pub fn ping(&mut self, now: Instant) {
        self.last_ping = Some(now);
    }

    fn silence_start(&self, armed_at: Instant) -> Instant {
        match self.last_ping {
            Some(p) if p > armed_at => p,
            _ => armed_at,
        }
    }

    /// `Some(silence)` when it must raise a full stop now; `armed_at` is when the current
    /// flight was armed (`None`: not armed).
    pub fn step(&mut self, now: Instant, armed_at: Option<Instant>) -> Option<Duration> {
        let since = self.silence_start(armed_at?);
        let silent = now.saturating_duration_since(since);
        if silent >= self.timeout && self.fired_for != Some(since) {
            self.fired_for = Some(since);
            Some(silent)
        } else {
            None
        }
    }

    /// When it would fire next, if armed and not already fired for this silence.
    pub fn deadline(&self, armed_at: Option<Instant>) -> Option<Instant> {
        let since = self.silence_start(armed_at?);
        (self.fired_for != Some(since)).then_some(since + self.timeout)
    }
}

/// Refusals since the last report, and the last one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RefusalReport {
    /// Count by [`RefusalKind::index`].
    pub counts: [u64; RefusalKind::ALL.len()],
    /// The most recent refusal and its source.
    pub last: (Refusal, SocketAddr),
}

/// Rate-limits the refusal log to one report per interval, carrying the counts.
#[derive(Debug)]
pub struct RefusalLog {
    interval: Duration,
    last_report: Option<Instant>,
    pending: [u64; RefusalKind::ALL.len()],
    last: Option<(Refusal, SocketAddr)>,
}

impl RefusalLog {
    /// One report per `interval` at most.
    pub fn new(interval: Duration) -> Self {
        RefusalLog {
            interval,
            last_report: None,
            pending: [0; RefusalKind::ALL.len()],
            last: None,
        }
    }

    /// Counts a refusal; a report when one is due.
    pub fn record(&mut self, r: Refusal, from: SocketAddr, now: Instant) -> Option<RefusalReport> {
        self.pending[r.kind().index()] += 1;
        self.last = Some((r, from));
        self.due(now)
    }

    /// A report of the pending refusals if there are any and the interval has passed.
    pub fn due(&mut self, now: Instant) -> Option<RefusalReport> {
        let ready = self
            .last_report
            .is_none_or(|t| now.saturating_duration_since(t) >= self.interval);
        if !ready {
            return None;
        }
        let last = self.last.take()?;
        self.last_report = Some(now);
        Some(RefusalReport {
            counts: std::mem::take(&mut self.pending),
            last,
        })
    }
}

// ---------------------------------------------------------------------------------------
// The state file.

/// The replay high-water mark on disk: JSON `{"version":1,"key_id":…,"high_water":N}`.
#[derive(Debug, Clone)]
pub struct StateFile {
    path: PathBuf,
    key_id: String,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct StateRecord {
    version: u32,
    key_id: String,
    high_water: u64,
}

impl StateFile {
    /// The state of the key named `key_id` (see [`SafetyKey::id`]) at `path`.
    pub fn new(path: &Path, key_id: String) -> Self {
        StateFile {
            path: path.into(),
            key_id,
        }
    }

    /// The stored high-water mark: 0 when the file is absent or belongs to another key
    /// (counters are per key); an unreadable or malformed file is an error.
    pub fn load(&self) -> Result<u64, ListenerError> {
        let bad = |detail: String| ListenerError::State {
            path: self.path.clone(),
            detail,
        };
        let text = match std::fs::read_to_string(&self.path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
            Err(e) => return Err(bad(e.to_string())),
        };
        let r: StateRecord = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if r.version != 1 {
            return Err(bad(format!("version {} is not 1", r.version)));
        }
        if r.key_id != self.key_id {
            tracing::warn!(
                file = %self.path.display(),
                stored_key = %r.key_id,
                key = %self.key_id,
                "safety state belongs to another key: counters start afresh for this one"
            );
            return Ok(0);
        }
        Ok(r.high_water)
    }

    /// Durably replaces the stored mark: temp file, fsync, rename, fsync the directory.
    pub fn store(&self, high_water: u64) -> std::io::Result<()> {
        let text = serde_json::to_string(&StateRecord {
            version: 1,
            key_id: self.key_id.clone(),
            high_water,
        })
        .expect("state serialises");
        let mut tmp = self.path.clone().into_os_string();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            .open(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.write_all(b"\n")?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, &self.path)?;
        let dir = match self.path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        std::fs::File::open(dir)?.sync_all()
    }
}

// ---------------------------------------------------------------------------------------
// The thread and its handle.

/// Accepted datagrams by command.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct AcceptedCounts {
    pub full_stop: u64,
    pub resume: u64,
    pub ping: u64,
}

/// Refused datagrams by reason (see [`Refusal`]).
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RefusedCounts {
    pub length: u64,
    pub magic: u64,
    pub command: u64,
    pub reserved: u64,
    pub tag: u64,
    pub replayed: u64,
}

/// A snapshot of the listener for `GET /status`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SafetyCounters {
    /// The bound UDP address.
    pub bind: SocketAddr,
    /// Fingerprint of the key ([`SafetyKey::id`]).
    pub key_id: String,
    /// Whether a full stop is latched.
    pub full_stop: bool,
    /// Whether the daemon has armed the dead-man (a flight is on).
    pub armed: bool,
    /// Dead-man timeout, s (`null`: off).
    pub dead_man_s: Option<f64>,
    /// Accepted datagrams by command.
    pub accepted: AcceptedCounts,
    /// Refused datagrams by reason.
    pub refused: RefusedCounts,
    /// Full stops the dead-man raised.
    pub dead_man_stops: u64,
    /// The highest counter accepted (the persisted high-water mark).
    pub last_counter: u64,
    /// Accepted datagrams whose high-water mark could not be persisted (RESUMEs among them
    /// were not acted on).
    pub state_write_failures: u64,
}

/// What the thread and the handle share; atomics only, so neither waits for the other.
struct Shared {
    /// The latch.
    line: Arc<StopLine>,
    /// 0 = disarmed, else 1 + ms since `epoch` at arming.
    armed_at: AtomicU64,
    epoch: Instant,
    /// Tells the receiving thread to stop.
    stop: AtomicBool,
    /// Tells the persisting thread to write what is pending and stop: set only once the
    /// receiving thread has ended, so a mark it handed over last is never lost.
    persist_stop: AtomicBool,
    accepted: [AtomicU64; 3],
    refused: [AtomicU64; RefusalKind::ALL.len()],
    dead_man_stops: AtomicU64,
    high_water: AtomicU64,
    state_write_failures: AtomicU64,
}

impl Shared {
    fn armed_at(&self) -> Option<Instant> {
        match self.armed_at.load(Ordering::Acquire) {
            0 => None,
            v => Some(self.epoch + Duration::from_millis(v - 1)),
        }
    }
}

/// The running listener; dropping it stops the thread (within 100 ms).
pub struct SafetyListener {
    shared: Arc<Shared>,
    local_addr: SocketAddr,
    key_id: String,
    dead_man: Option<Duration>,
    /// The receiving thread, then the persisting one.
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for SafetyListener {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SafetyListener")
            .field("local_addr", &self.local_addr)
            .field("key_id", &self.key_id)
            .finish_non_exhaustive()
    }
}

fn unix_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

impl SafetyListener {
    /// Loads the high-water mark, binds, and starts the thread.
    pub fn start(
        settings: ListenerSettings,
        handler: SafetyHandler,
    ) -> Result<Self, ListenerError> {
        let key_id = settings.key.id();
        let state = StateFile::new(&settings.state_file, key_id.clone());
        let high_water = state.load()?;
        if let Some(dir) = settings
            .state_file
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
        {
            std::fs::create_dir_all(dir).map_err(|e| ListenerError::State {
                path: settings.state_file.clone(),
                detail: format!("cannot create {}: {e}", dir.display()),
            })?;
        }
        let socket = UdpSocket::bind(settings.bind).map_err(|source| ListenerError::Bind {
            addr: settings.bind,
            source,
        })?;
        let local_addr = socket.local_addr().map_err(|source| ListenerError::Bind {
            addr: settings.bind,
            source,
        })?;
        let shared = Arc::new(Shared {
            line: settings.line.clone(),
            armed_at: AtomicU64::new(0),
            epoch: Instant::now(),
            stop: AtomicBool::new(false),
            persist_stop: AtomicBool::new(false),
            accepted: Default::default(),
            refused: Default::default(),
            dead_man_stops: AtomicU64::new(0),
            high_water: AtomicU64::new(high_water),
            state_write_failures: AtomicU64::new(0),
        });
        let writer = Arc::new(StateWriter {
            file: Mutex::new((state, high_water)),
            pending: AtomicU64::new(high_water),
        });
        let (w, sh) = (writer.clone(), shared.clone());
        let persister = std::thread::Builder::new()
            .name("safety-state".into())
            .spawn(move || persist_loop(&w, &sh))
            .map_err(ListenerError::Thread)?;
        let mut worker = Worker {
            socket,
            gate: Gate::new(settings.key, high_water),
            writer,
            persister: persister.thread().clone(),
            shared: shared.clone(),
            handler,
            dead_man: settings.dead_man.map(DeadMan::new),
            log: RefusalLog::new(REFUSAL_LOG_INTERVAL),
        };
        let thread = match std::thread::Builder::new()
            .name("safety".into())
            .spawn(move || worker.run())
        {
            Ok(t) => t,
            Err(e) => {
                shared.persist_stop.store(true, Ordering::Release);
                persister.thread().unpark();
                let _ = persister.join();
                return Err(ListenerError::Thread(e));
            }
        };
        tracing::info!(
            addr = %local_addr,
            key_id = %key_id,
            high_water,
            dead_man_s = settings.dead_man.map(|d| d.as_secs_f64()),
            "safety listener started"
        );
        Ok(SafetyListener {
            shared,
            local_addr,
            key_id,
            dead_man: settings.dead_man,
            threads: vec![thread, persister],
        })
    }

    /// The bound address (its port when `bind` asked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// Whether a full stop is latched.
    pub fn full_stop(&self) -> bool {
        self.shared.line.is_raised()
    }

    /// Arms (a flight is on: the dead-man counts from now) or disarms the dead-man.
    pub fn set_armed(&self, armed: bool) {
        let v = if armed {
            self.shared.epoch.elapsed().as_millis() as u64 + 1
        } else {
            0
        };
        self.shared.armed_at.store(v, Ordering::Release);
    }

    /// The counters for `/status`.
    pub fn counters(&self) -> SafetyCounters {
        let s = &self.shared;
        let a = |c: Command| s.accepted[c as usize - 1].load(Ordering::Relaxed);
        let r = |k: RefusalKind| s.refused[k.index()].load(Ordering::Relaxed);
        SafetyCounters {
            bind: self.local_addr,
            key_id: self.key_id.clone(),
            full_stop: self.full_stop(),
            armed: s.armed_at().is_some(),
            dead_man_s: self.dead_man.map(|d| d.as_secs_f64()),
            accepted: AcceptedCounts {
                full_stop: a(Command::FullStop),
                resume: a(Command::Resume),
                ping: a(Command::Ping),
            },
            refused: RefusedCounts {
                length: r(RefusalKind::Length),
                magic: r(RefusalKind::Magic),
                command: r(RefusalKind::Command),
                reserved: r(RefusalKind::Reserved),
                tag: r(RefusalKind::Tag),
                replayed: r(RefusalKind::Replayed),
            },
            dead_man_stops: s.dead_man_stops.load(Ordering::Relaxed),
            last_counter: s.high_water.load(Ordering::Relaxed),
            state_write_failures: s.state_write_failures.load(Ordering::Relaxed),
        }
    }
}

impl Drop for SafetyListener {
    /// Stops the receiving thread, then (once it has ended) the persisting one, which
    /// writes the last mark handed over first.
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        for (i, t) in self.threads.drain(..).enumerate() {
            if i == 1 {
                self.shared.persist_stop.store(true, Ordering::Release);
            }
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// The thread's state.
struct Worker {
    socket: UdpSocket,
    gate: Gate,
    writer: Arc<StateWriter>,
    /// The thread that persists after FULL_STOP and PING.
    persister: std::thread::Thread,
    shared: Arc<Shared>,
    handler: SafetyHandler,
    dead_man: Option<DeadMan>,
    log: RefusalLog,
}

impl Worker {
    fn run(&mut self) {
        // Larger than a datagram so that a padded one is seen as too long, not cut to 56.
        let mut buf = [0u8; 2048];
        while !self.shared.stop.load(Ordering::Acquire) {
            let armed_at = self.shared.armed_at();
            let mut wait = POLL;
            if let Some(d) = self.dead_man.as_ref().and_then(|dm| dm.deadline(armed_at)) {
                wait = wait.min(d.saturating_duration_since(Instant::now()));
            }
            let _ = self
                .socket
                .set_read_timeout(Some(wait.max(Duration::from_millis(1))));
            // Receive before judging the dead-man, so a PING already queued counts.
            match self.socket.recv_from(&mut buf) {
                Ok((n, from)) => self.handle(&buf[..n], from),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::Interrupted
                            // An ICMP error for an earlier ack; nothing to do.
                            | std::io::ErrorKind::ConnectionRefused
                    ) => {}
                Err(e) => {
                    tracing::error!("safety: receive failed: {e}");
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
            let now = Instant::now();
            if let Some(dm) = &mut self.dead_man
                && let Some(silent_for) = dm.step(now, self.shared.armed_at())
            {
                self.shared.line.raise(hal::msg::monotonic_now_ns());
                (self.handler)(SafetyEvent::FullStop(StopCause::DeadMan { silent_for }));
                self.shared.dead_man_stops.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(
                    silent_ms = silent_for.as_millis() as u64,
                    "safety: dead-man full stop (no PING while armed)"
                );
            }
            if let Some(report) = self.log.due(now) {
                log_refusals(&report);
            }
        }
        // What was refused since the last report is not lost at shutdown.
        if let Some(report) = self.log.due(Instant::now() + REFUSAL_LOG_INTERVAL) {
            log_refusals(&report);
        }
    }

    fn handle(&mut self, bytes: &[u8], from: SocketAddr) {
        let received_ns = hal::msg::monotonic_now_ns();
        let d = match self.gate.judge(bytes) {
            Ok(d) => d,
            Err(r) => {
                self.shared.refused[r.kind().index()].fetch_add(1, Ordering::Relaxed);
                if let Some(report) = self.log.record(r, from, Instant::now()) {
                    log_refusals(&report);
                }
                return;
            }
        };
        let received = Instant::now();
        let counter = d.counter;
        let accepted = &self.shared.accepted[d.command as usize - 1];
        match d.command {
            Command::FullStop => {
                self.gate.commit(counter);
                self.shared.line.raise(received_ns);
                (self.handler)(SafetyEvent::FullStop(StopCause::Datagram { counter, from }));
                accepted.fetch_add(1, Ordering::Relaxed);
                // The mark is handed over before the answer, so a sender that reads the
                // counters after its acknowledgement sees it; the write follows.
                self.persist_later();
                self.answer(&d, from);
                tracing::warn!(
                    counter,
                    %from,
                    acted_us = received.elapsed().as_micros() as u64,
                    "safety: FULL_STOP accepted and latched"
                );
            }
            Command::Resume => {
                if let Err(e) = self.writer.write_now(counter) {
                    self.shared
                        .state_write_failures
                        .fetch_add(1, Ordering::Relaxed);
                    tracing::error!(
                        counter,
                        %from,
                        file = %self.writer.path().display(),
                        "safety: RESUME not acted on: cannot persist its counter: {e}"
                    );
                    return;
                }
                self.gate.commit(counter);
                self.shared.high_water.store(counter, Ordering::Relaxed);
                self.shared.line.clear();
                (self.handler)(SafetyEvent::Resume { counter, from });
                accepted.fetch_add(1, Ordering::Relaxed);
                self.answer(&d, from);
                tracing::warn!(counter, %from, "safety: RESUME accepted; latch cleared");
            }
            Command::Ping => {
                self.gate.commit(counter);
                if let Some(dm) = &mut self.dead_man {
                    dm.ping(received);
                }
                (self.handler)(SafetyEvent::Ping { counter, from });
                accepted.fetch_add(1, Ordering::Relaxed);
                self.persist_later();
                self.answer(&d, from);
                tracing::debug!(counter, %from, "safety: PING accepted");
            }
        }
    }

    fn answer(&self, d: &Datagram, to: SocketAddr) {
        let ack = self.gate.ack(d, unix_ms());
        if let Err(e) = self.socket.send_to(&ack, to) {
            tracing::warn!(%to, "safety: cannot send the acknowledgement: {e}");
        }
    }

    /// Hands the gate's mark to the persisting thread (after acting: FULL_STOP, PING), so
    /// the receiving thread never waits for the disk on their account; until it is on
    /// disk the in-memory mark refuses replays.
    fn persist_later(&self) {
        let hw = self.gate.high_water();
        self.shared.high_water.store(hw, Ordering::Relaxed);
        self.writer.pending.fetch_max(hw, Ordering::AcqRel);
        self.persister.unpark();
    }
}

/// The state file, the mark last written to it, and the mark waiting to be written. The
/// file is only ever rewritten with a higher mark than it holds.
struct StateWriter {
    file: Mutex<(StateFile, u64)>,
    pending: AtomicU64,
}

impl StateWriter {
    fn path(&self) -> PathBuf {
        self.lock().0.path.clone()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, (StateFile, u64)> {
        self.file.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Durably writes `hw` unless the file already holds as much.
    fn write_now(&self, hw: u64) -> std::io::Result<()> {
        let mut g = self.lock();
        if hw > g.1 {
            g.0.store(hw)?;
            g.1 = hw;
        }
        Ok(())
    }

    fn written(&self) -> u64 {
        self.lock().1
    }
}

/// The persisting thread: writes the pending mark whenever it rises (woken by the
/// receiving thread), and once more when the listener stops. A failed write is logged
/// and counted, and tried again when the mark next rises.
fn persist_loop(w: &StateWriter, shared: &Shared) {
    let mut failed_at = 0;
    loop {
        let stopping = shared.persist_stop.load(Ordering::Acquire);
        let p = w.pending.load(Ordering::Acquire);
        if p > w.written() && p > failed_at {
            match w.write_now(p) {
                Ok(()) => failed_at = 0,
                Err(e) => {
                    failed_at = p;
                    shared.state_write_failures.fetch_add(1, Ordering::Relaxed);
                    tracing::error!(
                        file = %w.path().display(),
                        "safety: cannot persist the replay high-water mark {p}: {e}"
                    );
                }
            }
        }
        if stopping {
            return;
        }
        std::thread::park_timeout(POLL);
    }
}

fn log_refusals(r: &RefusalReport) {
    let c = |k: RefusalKind| r.counts[k.index()];
    tracing::warn!(
        length = c(RefusalKind::Length),
        magic = c(RefusalKind::Magic),
        command = c(RefusalKind::Command),
        reserved = c(RefusalKind::Reserved),
        tag = c(RefusalKind::Tag),
        replayed = c(RefusalKind::Replayed),
        last_from = %r.last.1,
        last = %r.last.0,
        "safety: refused datagrams (not answered) since the last report"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key() -> SafetyKey {
        SafetyKey::from_bytes([0x5a; 32])
    }

    fn addr() -> SocketAddr {
        "127.0.0.1:9".parse().unwrap()
    }

    #[test]
    fn the_gate_accepts_each_counter_once_and_only_above_the_mark() {
        let mut g = Gate::new(key(), 10);
        let b = |c| Datagram::request(Command::FullStop, c, 0).encode(&key());
        assert_eq!(
            g.judge(&b(10)).unwrap_err(),
            Refusal::Replayed {
                counter: 10,
                high_water: 10
            }
        );
        let d = g.judge(&b(11)).unwrap();
        g.commit(d.counter);
        assert_eq!(g.judge(&b(11)).unwrap_err().kind(), RefusalKind::Replayed);
        assert!(g.judge(&b(12)).is_ok());
        g.commit(5);
        assert_eq!(g.high_water(), 11);
        let ack = g.ack(&d, 3);
        let a = Datagram::decode(&ack, Direction::Ack, &key()).unwrap();
        assert_eq!(
            (a.command, a.counter, a.time_unix_ms),
            (Command::FullStop, 11, 3)
        );
    }

    #[test]
    fn the_dead_man_fires_once_per_silence_and_only_while_armed() {
        let t0 = Instant::now();
        let s = Duration::from_secs;
        let mut dm = DeadMan::new(s(2));
        assert_eq!(dm.step(t0 + s(10), None), None);
        assert_eq!(dm.deadline(None), None);
        let armed = Some(t0 + s(10));
        assert_eq!(dm.deadline(armed), Some(t0 + s(12)));
        assert_eq!(dm.step(t0 + s(11), armed), None);
        dm.ping(t0 + s(11));
        assert_eq!(dm.step(t0 + s(12), armed), None);
        assert_eq!(dm.step(t0 + s(13), armed), Some(s(2)));
        assert_eq!(dm.step(t0 + s(14), armed), None, "fires once");
        assert_eq!(dm.deadline(armed), None);
        dm.ping(t0 + s(15));
        assert_eq!(dm.step(t0 + s(16), armed), None);
        assert_eq!(dm.step(t0 + s(18), armed), Some(s(3)), "a new silence");
        assert_eq!(dm.step(t0 + s(30), None), None, "disarmed");
        // A ping before arming does not count: the silence starts at the arming.
        let re = Some(t0 + s(40));
        assert_eq!(dm.step(t0 + s(41), re), None);
        assert_eq!(dm.step(t0 + s(42), re), Some(s(2)));
    }

    #[test]
    fn refusals_are_reported_at_most_once_per_interval_with_their_counts() {
        let t0 = Instant::now();
        let mut log = RefusalLog::new(Duration::from_secs(5));
        let first = log.record(Refusal::Tag, addr(), t0).unwrap();
        assert_eq!(first.counts[RefusalKind::Tag.index()], 1);
        for i in 0..10_000u64 {
            let r = if i % 2 == 0 {
                Refusal::Length { len: 3 }
            } else {
                Refusal::Magic
            };
            let at = t0 + Duration::from_micros(400 * i);
            assert_eq!(log.record(r, addr(), at), None, "{i}");
        }
        assert_eq!(log.due(t0 + Duration::from_millis(4999)), None);
        let second = log.due(t0 + Duration::from_secs(5)).unwrap();
        assert_eq!(second.counts[RefusalKind::Length.index()], 5000);
        assert_eq!(second.counts[RefusalKind::Magic.index()], 5000);
        assert_eq!(second.counts[RefusalKind::Tag.index()], 0);
        assert_eq!(second.last.0, Refusal::Magic);
        assert_eq!(
            log.due(t0 + Duration::from_secs(20)),
            None,
            "nothing pending"
        );
        assert!(
            log.record(Refusal::Reserved, addr(), t0 + Duration::from_secs(21))
                .is_some()
        );
    }

    #[test]
    fn the_state_file_round_trips_is_per_key_and_malformed_is_an_error() {
        let dir = test_dir("state");
        let path = dir.join("sub/state");
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let s = StateFile::new(&path, key().id());
        assert_eq!(s.load().unwrap(), 0, "absent");
        s.store(77).unwrap();
        assert_eq!(s.load().unwrap(), 77);
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(
            StateFile::new(&path, "other".into()).load().unwrap(),
            0,
            "another key's state"
        );
        std::fs::write(&path, "{not json").unwrap();
        let e = s.load().unwrap_err().to_string();
        assert!(e.contains(&path.display().to_string()), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn test_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "flightd-safety-{name}-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A listener on a free localhost port recording its events.
    fn listener(
        state: &Path,
        dead_man: Option<Duration>,
    ) -> (SafetyListener, Arc<Mutex<Vec<SafetyEvent>>>) {
        let events = Arc::new(Mutex::new(Vec::new()));
        let e = events.clone();
        let l = SafetyListener::start(
            ListenerSettings {
                bind: "127.0.0.1:0".parse().unwrap(),
                key: key(),
                state_file: state.into(),
                dead_man,
                line: Arc::new(StopLine::new()),
            },
            Arc::new(move |ev| e.lock().unwrap().push(ev)),
        )
        .unwrap();
        (l, events)
    }

    /// Sends `bytes` and returns the answer, if one comes within `wait`.
    fn send(l: &SafetyListener, bytes: &[u8], wait: Duration) -> Option<Vec<u8>> {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        s.set_read_timeout(Some(wait)).unwrap();
        s.send_to(bytes, l.local_addr()).unwrap();
        let mut buf = [0u8; 128];
        s.recv(&mut buf).ok().map(|n| buf[..n].to_vec())
    }

    fn ack_of(answer: Option<Vec<u8>>) -> Datagram {
        Datagram::decode(&answer.expect("an answer"), Direction::Ack, &key()).unwrap()
    }

    fn wait_for(mut f: impl FnMut() -> bool) {
        let t = Instant::now();
        while !f() {
            assert!(t.elapsed() < LONG, "timed out waiting");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    const SHORT: Duration = Duration::from_millis(300);
    const LONG: Duration = Duration::from_secs(5);

    #[test]
    fn stop_latches_resume_clears_replays_are_refused_across_restarts() {
        let dir = test_dir("listener");
        let state = dir.join("state");
        let (l, events) = listener(&state, None);
        let req = |c, n| Datagram::request(c, n, 1).encode(&key());

        let a = ack_of(send(&l, &req(Command::FullStop, 100), LONG));
        assert_eq!(
            (a.command, a.direction, a.counter),
            (Command::FullStop, Direction::Ack, 100)
        );
        assert!(l.full_stop());
        // Persisted right after the answer.
        wait_for(|| StateFile::new(&state, key().id()).load().unwrap() == 100);
        // Replays, an older counter, a wrong key, junk: no answer.
        assert_eq!(send(&l, &req(Command::FullStop, 100), SHORT), None);
        assert_eq!(send(&l, &req(Command::Resume, 99), SHORT), None);
        let other = SafetyKey::from_bytes([1; 32]);
        let forged = Datagram::request(Command::Resume, 200, 1).encode(&other);
        assert_eq!(send(&l, &forged, SHORT), None);
        assert_eq!(send(&l, &req(Command::Resume, 101)[..40], SHORT), None);
        assert!(l.full_stop(), "still latched");

        let a = ack_of(send(&l, &req(Command::Resume, 101), LONG));
        assert_eq!((a.command, a.counter), (Command::Resume, 101));
        assert!(!l.full_stop());
        let a = ack_of(send(&l, &req(Command::Ping, 102), LONG));
        assert_eq!((a.command, a.counter), (Command::Ping, 102));

        let c = l.counters();
        assert_eq!(
            c.accepted,
            AcceptedCounts {
                full_stop: 1,
                resume: 1,
                ping: 1
            }
        );
        assert_eq!(
            c.refused,
            RefusedCounts {
                length: 1,
                tag: 1,
                replayed: 2,
                ..Default::default()
            }
        );
        assert_eq!(c.last_counter, 102);
        assert_eq!(c.dead_man_s, None);
        let json = serde_json::to_value(&c).unwrap();
        assert_eq!(json["refused"]["replayed"], 2);
        assert_eq!(json["accepted"]["full_stop"], 1);
        {
            let ev = events.lock().unwrap();
            let from = match &ev[0] {
                SafetyEvent::FullStop(StopCause::Datagram { counter: 100, from }) => *from,
                e => panic!("{e:?}"),
            };
            assert!(matches!(ev[1], SafetyEvent::Resume { counter: 101, .. }));
            assert!(matches!(ev[2], SafetyEvent::Ping { counter: 102, .. }));
            assert_eq!(ev.len(), 3);
            assert_eq!(from.ip(), l.local_addr().ip());
        }
        drop(l);

        // A restart remembers the mark.
        let (l, events) = listener(&state, None);
        assert_eq!(l.counters().last_counter, 102);
        assert_eq!(send(&l, &req(Command::Resume, 101), SHORT), None);
        assert_eq!(send(&l, &req(Command::Ping, 102), SHORT), None);
        assert_eq!(l.counters().refused.replayed, 2);
        assert!(events.lock().unwrap().is_empty());
        assert_eq!(
            ack_of(send(&l, &req(Command::FullStop, 103), LONG)).counter,
            103
        );
        l.shared.line.clear();
        assert!(!l.full_stop());
        drop(l);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_stop_acts_before_persisting_and_a_resume_only_after() {
        let dir = test_dir("persist-order");
        let state = dir.join("state");
        let (l, events) = listener(&state, None);
        let req = |c, n| Datagram::request(c, n, 1).encode(&key());
        assert!(send(&l, &req(Command::Ping, 1), LONG).is_some());
        wait_for(|| StateFile::new(&state, key().id()).load().unwrap() == 1);
        // From now on the state file cannot be replaced: its path is a non-empty directory.
        std::fs::remove_file(&state).unwrap();
        std::fs::create_dir(&state).unwrap();
        std::fs::write(state.join("x"), "").unwrap();

        // The stop is acted on and answered although it cannot be persisted …
        assert_eq!(
            ack_of(send(&l, &req(Command::FullStop, 2), LONG)).counter,
            2
        );
        assert!(l.full_stop());
        // … a resume is neither acted on nor answered …
        assert_eq!(send(&l, &req(Command::Resume, 3), SHORT), None);
        assert!(
            l.full_stop(),
            "a resume that cannot be persisted does not release"
        );
        wait_for(|| l.counters().state_write_failures == 2);
        let c = l.counters();
        assert_eq!(c.accepted.resume, 0);
        assert_eq!(c.last_counter, 2);
        // … until the disk works again; then the very same datagram is accepted.
        std::fs::remove_dir_all(&state).unwrap();
        assert_eq!(ack_of(send(&l, &req(Command::Resume, 3), LONG)).counter, 3);
        assert!(!l.full_stop());
        assert_eq!(StateFile::new(&state, key().id()).load().unwrap(), 3);
        let n = events.lock().unwrap().len();
        assert_eq!(n, 3, "ping, stop, resume");
        drop(l);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_dead_man_stops_when_pings_stop_while_armed() {
        let dir = test_dir("dead-man");
        let (l, events) = listener(&dir.join("state"), Some(Duration::from_millis(400)));
        let req = |n| Datagram::request(Command::Ping, n, 1).encode(&key());
        std::thread::sleep(Duration::from_millis(600));
        assert!(!l.full_stop(), "not armed: no dead-man");
        l.set_armed(true);
        for n in 1..=6 {
            assert!(send(&l, &req(n), LONG).is_some());
            std::thread::sleep(Duration::from_millis(150));
        }
        assert!(!l.full_stop(), "pings keep it quiet");
        let t = Instant::now();
        while !l.full_stop() {
            assert!(
                t.elapsed() < Duration::from_secs(3),
                "the dead-man never fired"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(
            t.elapsed() < Duration::from_millis(800),
            "{:?}",
            t.elapsed()
        );
        let c = l.counters();
        assert_eq!(c.dead_man_stops, 1);
        assert!(c.armed);
        assert!(matches!(
            events.lock().unwrap().last(),
            Some(SafetyEvent::FullStop(StopCause::DeadMan { .. }))
        ));
        std::thread::sleep(Duration::from_millis(600));
        assert_eq!(l.counters().dead_man_stops, 1, "once per silence");
        l.set_armed(false);
        drop(l);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! `flightd link`: owns the connection to the autopilot and is the last line of safety.
//!
//! Two threads, no locks shared with anything outside this process:
//! - the **receive thread** blocks on the MAVLink connection and hands decoded frames to
//!   the main loop through a bounded, pre-allocated channel (re-opening serial/TCP
//!   transports that vanish);
//! - the **main loop** runs named steps: receive telemetry, poll setpoints (admitted by
//!   [`admission`]), poll link commands, step the [`safety`] state machine, apply its
//!   outputs, log its events, retry commands, periodic sends, publish the vehicle state.
//!   Its setpoint path (receive → admit → encode → send) does not allocate, does not take
//!   a lock another thread holds for long, and does no blocking I/O other than the
//!   datagram `send` itself. [`run`] steps a [`LinkLoop`] every 0.5 ms; the allocation
//!   test and this module's tests step the same loop themselves.

pub mod admission;
pub mod bus;
pub mod captures;
pub mod commands;
pub mod connection;
pub mod inbound;
pub mod safety;
pub mod setpoint_writer;
pub mod udp_peer;
pub mod vehicle_state;

use crate::frames::CopterMode;
use crate::msg::{
    CommandKind, CommandOutcome, CommandReport, LINK_COMMAND_VERSION, LinkCommand, NO_MAV_RESULT,
    RefusalReason, RejectReason, ReleaseEnd, Setpoint, VehicleStateMsg, monotonic_now_ns,
    setpoint_flags,
};
use admission::{Admission, AdmissionConfig, AdmissionContext};
use captures::Captures;
use commands::{CommandConfig, CommandRequest, Commands, Finished};
use connection::{ConnectionError, Endpoint, SharedConnection, Signing};
use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState,
    MavType,
};
use mavlink::error::MessageReadError;
use nalgebra::Vector3;
use safety::{
    RequestResult, Safety, SafetyConfig, SafetyInputs, SafetyOutputs, SessionRequest,
    SetpointAction, StopStatus,
};
use setpoint_writer::{AutopilotFrames, SetpointWriter, WriterConfig};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, RwLock};
use std::time::Duration;
use vehicle_state::{Applied, VehicleState};

/// Everything `flightd link` needs to run.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    /// Where the autopilot is.
    pub endpoint: Endpoint,
    /// Prefix of the iceoryx2 service names. Default `flightd`.
    pub instance: String,
    /// Our MAVLink system id. Default 1 (same system as the autopilot).
    pub sysid: u8,
    /// Our MAVLink component id. Default 191 (MAV_COMP_ID_ONBOARD_COMPUTER).
    pub compid: u8,
    /// The autopilot's system id; frames from other systems are counted and dropped.
    /// Default 1.
    pub target_system: u8,
    /// Setpoint, gimbal and camera encoding.
    pub writer: WriterConfig,
    /// MAVLink 2 signing; `None` sends unsigned frames.
    pub signing: Option<Signing>,
    /// Safety thresholds.
    pub safety: SafetyConfig,
    /// Limits every setpoint must respect.
    pub admission: AdmissionConfig,
    /// Command retries.
    pub commands: CommandConfig,
    /// Vehicle-state publication rate, Hz. Default 25 (≥ 20 required).
    pub state_rate_hz: f64,
    /// Optional probe of the setpoint path (receive → datagram sent), for benchmarks.
    pub latency: Option<Arc<LatencyRecorder>>,
    /// `udpin` only: the autopilot's address, `HOST` (any port; the pin moves to a new
    /// port after the link-loss limit of silence) or `HOST:PORT` (fixed). Datagrams from
    /// anywhere else are ignored (`foreign_datagrams`). `None` (signed links only) pins
    /// the first frame from the autopilot component signed with our key. An unsigned
    /// `udpin` without it is refused.
    pub udp_peer: Option<udp_peer::UdpPeer>,
    /// Optional count of main-loop steps (one atomic increment per step), for a watchdog
    /// that checks the loop still runs (`flightd link` pings systemd's by it).
    pub loop_count: Option<Arc<std::sync::atomic::AtomicU64>>,
}

/// Records setpoint-path latencies (iceoryx2 sample received → MAVLink datagram sent, ns)
/// into a fixed ring without allocating or locking.
#[derive(Debug)]
pub struct LatencyRecorder {
    samples: Box<[AtomicU64]>,
    count: AtomicU64,
}

impl LatencyRecorder {
    /// A ring of `capacity` samples.
    pub fn new(capacity: usize) -> Self {
        LatencyRecorder {
            samples: (0..capacity.max(1)).map(|_| AtomicU64::new(0)).collect(),
            count: AtomicU64::new(0),
        }
    }

    /// Adds one latency, ns.
    pub fn record(&self, ns: u64) {
        let i = self.count.fetch_add(1, Ordering::Relaxed) as usize % self.samples.len();
        self.samples[i].store(ns, Ordering::Relaxed);
    }

    /// Samples recorded so far (all of them, also those the ring overwrote).
    pub fn count(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }

    /// The samples still in the ring, ns.
    pub fn snapshot(&self) -> Vec<u64> {
        let n = (self.count() as usize).min(self.samples.len());
        self.samples[..n]
            .iter()
            .map(|a| a.load(Ordering::Relaxed))
            .collect()
    }
}

impl LinkConfig {
    /// Defaults for `endpoint`.
    pub fn new(endpoint: Endpoint) -> Self {
        LinkConfig {
            endpoint,
            instance: crate::msg::DEFAULT_INSTANCE.to_string(),
            sysid: 1,
            compid: 191,
            target_system: 1,
            writer: WriterConfig::default(),
            signing: None,
            safety: SafetyConfig::default(),
            admission: AdmissionConfig::default(),
            commands: CommandConfig::default(),
            state_rate_hz: 25.0,
            latency: None,
            udp_peer: None,
            loop_count: None,
        }
    }
}

/// Why the link could not start.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The autopilot connection could not be opened.
    #[error(transparent)]
    Connection(#[from] ConnectionError),
    /// iceoryx2 failed.
    #[error(transparent)]
    Bus(#[from] bus::BusError),
    /// The configuration is inconsistent.
    #[error("invalid link configuration: {0}")]
    Config(String),
}

/// Telemetry streams requested with MAV_CMD_SET_MESSAGE_INTERVAL: (message id, period s).
pub const STREAMS: [(u32, f64); 12] = [
    (0, 1.0),   // HEARTBEAT (the autopilot sends it anyway)
    (33, 0.04), // GLOBAL_POSITION_INT, 25 Hz
    (32, 0.04), // LOCAL_POSITION_NED, 25 Hz
    (30, 0.04), // ATTITUDE, 25 Hz
    (1, 0.5),   // SYS_STATUS, 2 Hz
    (147, 1.0), // BATTERY_STATUS, 1 Hz
    (24, 0.2),  // GPS_RAW_INT, 5 Hz
    (242, 1.0), // HOME_POSITION, 1 Hz
    (193, 0.5), // EKF_STATUS_REPORT, 2 Hz
    (245, 0.5), // EXTENDED_SYS_STATE (landed state), 2 Hz
    (85, 0.2),  // POSITION_TARGET_LOCAL_NED (what GUIDED tracks), 5 Hz
    (158, 0.5), // MOUNT_STATUS (gimbal), 2 Hz
];

/// Message id of GPS_GLOBAL_ORIGIN.
pub const GPS_GLOBAL_ORIGIN_ID: u32 = 49;

/// MAV_CMD_REQUEST_MESSAGE for message `id` (param1). ArduPilot sends GPS_GLOBAL_ORIGIN on
/// this request and when home or the origin is set (GCS_Common.cpp); it is in no stream.
pub fn request_message(target_system: u8, target_component: u8, id: u32) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        param1: id as f32,
        target_system,
        target_component,
        ..COMMAND_LONG_DATA::DEFAULT
    }
}

/// The SET_MESSAGE_INTERVAL command for one stream (param1 id, param2 interval µs).
pub fn message_interval(
    target_system: u8,
    target_component: u8,
    id: u32,
    period_s: f64,
) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        param1: id as f32,
        param2: (period_s * 1e6) as f32,
        target_system,
        target_component,
        ..COMMAND_LONG_DATA::DEFAULT
    }
}

/// Our HEARTBEAT: an onboard controller, never a GCS, so the autopilot's own GCS failsafe
/// keeps watching the ground station.
pub fn our_heartbeat() -> HEARTBEAT_DATA {
    HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    }
}

/// One decoded inbound frame.
struct Frame {
    header: MavHeader,
    msg: MavMessage,
    /// COMMAND_ACK only: its target_system and target_component (MAVLink 2 extension
    /// fields the ardupilotmega dialect of rust-mavlink decodes only with its
    /// `mav2-message-extensions` feature, read here from the raw payload; 0 when absent).
    ack_target: (u8, u8),
}

/// Whether a heartbeat is an ArduPilot vehicle's own (not a GCS, gimbal, camera,
/// companion or other peripheral that reports in the same system).
fn is_copter(hb: &HEARTBEAT_DATA) -> bool {
    hb.autopilot == MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
        && !matches!(
            hb.mavtype,
            MavType::MAV_TYPE_GCS
                | MavType::MAV_TYPE_GIMBAL
                | MavType::MAV_TYPE_CAMERA
                | MavType::MAV_TYPE_ONBOARD_CONTROLLER
                | MavType::MAV_TYPE_ADSB
                | MavType::MAV_TYPE_ANTENNA_TRACKER
                | MavType::MAV_TYPE_FLARM
                | MavType::MAV_TYPE_SERVO
                | MavType::MAV_TYPE_ODID
                | MavType::MAV_TYPE_BATTERY
                | MavType::MAV_TYPE_CHARGING_STATION
                | MavType::MAV_TYPE_LOG
                | MavType::MAV_TYPE_OSD
                | MavType::MAV_TYPE_IMU
                | MavType::MAV_TYPE_GPS
                | MavType::MAV_TYPE_WINCH
                | MavType::MAV_TYPE_GENERIC
        )
}

/// COMMAND_ACK's message id.
const COMMAND_ACK_ID: u32 = 77;

/// Decodes a raw frame; COMMAND_ACK's target fields (payload bytes 8 and 9: command u16,
/// result u8, then the extensions progress u8, result_param2 i32, target_system u8,
/// target_component u8; MAVLink 2 trims trailing zero bytes) come from the payload.
fn decode_raw(raw: &mavlink::MAVLinkMessageRaw) -> Result<Frame, mavlink::error::ParserError> {
    use mavlink::Message;
    let msg = MavMessage::parse(raw.version(), raw.message_id(), raw.payload())?;
    let p = raw.payload();
    let ack_target = if raw.message_id() == COMMAND_ACK_ID {
        (
            p.get(8).copied().unwrap_or(0),
            p.get(9).copied().unwrap_or(0),
        )
    } else {
        (0, 0)
    };
    Ok(Frame {
        header: MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        },
        msg,
        ack_target,
    })
}

/// Counters the receive thread updates.
#[derive(Debug, Default)]
pub struct RxCounters {
    /// Frames decoded and handed over.
    pub frames: AtomicU64,
    /// Frames that failed to decode (unknown id, malformed payload) or I/O errors.
    pub errors: AtomicU64,
    /// Frames dropped because the main loop's queue was full.
    pub dropped: AtomicU64,
}

/// Rate limiter for logs: at most one line per `period_s` per kind.
#[derive(Debug, Clone, Copy)]
struct LogLimit {
    next_s: f64,
    period_s: f64,
    suppressed: u64,
}

impl LogLimit {
    fn new(period_s: f64) -> Self {
        LogLimit {
            next_s: f64::NEG_INFINITY,
            period_s,
            suppressed: 0,
        }
    }
    /// Whether to log now; the count of suppressed lines since the last one.
    fn allow(&mut self, now_s: f64) -> Option<u64> {
        if now_s >= self.next_s {
            self.next_s = now_s + self.period_s;
            let s = self.suppressed;
            self.suppressed = 0;
            Some(s)
        } else {
            self.suppressed += 1;
            None
        }
    }
}

type ConnSlot = Arc<RwLock<Option<Arc<SharedConnection>>>>;

fn receive_thread(
    endpoint: Endpoint,
    signing: Option<Signing>,
    udp: connection::UdpInPeer,
    slot: ConnSlot,
    tx: SyncSender<Frame>,
    counters: Arc<RxCounters>,
    stop: Arc<AtomicBool>,
) {
    let mut log = LogLimit::new(5.0);
    while !stop.load(Ordering::Relaxed) {
        let conn = slot.read().map(|g| g.clone()).unwrap_or(None);
        let Some(conn) = conn else {
            match connection::open(&endpoint, signing.as_ref(), &udp) {
                Ok(c) => {
                    tracing::info!(address = %endpoint.address(), "autopilot connection re-opened");
                    if let Ok(mut g) = slot.write() {
                        *g = Some(Arc::from(c));
                    }
                }
                Err(e) => {
                    if let Some(n) = log.allow(now_s()) {
                        tracing::warn!(error = %e, suppressed = n, "cannot open the autopilot connection, retrying");
                    }
                    std::thread::sleep(Duration::from_millis(500));
                }
            }
            continue;
        };
        match conn
            .recv_raw()
            .and_then(|raw| decode_raw(&raw).map_err(Into::into))
        {
            Ok(frame) => {
                counters.frames.fetch_add(1, Ordering::Relaxed);
                if let Err(TrySendError::Full(_)) = tx.try_send(frame) {
                    counters.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(MessageReadError::Parse(e)) => {
                counters.errors.fetch_add(1, Ordering::Relaxed);
                if let Some(n) = log.allow(now_s()) {
                    tracing::warn!(error = %e, suppressed = n, "undecodable MAVLink frame dropped");
                }
            }
            Err(MessageReadError::Io(e)) => {
                let transient = matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                        | std::io::ErrorKind::ConnectionRefused
                );
                if !transient {
                    counters.errors.fetch_add(1, Ordering::Relaxed);
                }
                if let Some(n) = log.allow(now_s()) {
                    tracing::warn!(error = %e, suppressed = n, "MAVLink receive error");
                }
                if !transient
                    && endpoint.reopens()
                    && let Ok(mut g) = slot.write()
                {
                    *g = None;
                }
                if !transient || e.kind() == std::io::ErrorKind::ConnectionRefused {
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        }
    }
}

/// A periodic send: due every `period_s`, never in a burst after a pause.
#[derive(Debug, Clone, Copy)]
struct Ticker {
    next_s: f64,
    period_s: f64,
}

impl Ticker {
    fn new(start_s: f64, period_s: f64) -> Self {
        Ticker {
            next_s: start_s,
            period_s,
        }
    }

    /// Whether it is due at `now_s`; if so the next time is scheduled.
    fn due(&mut self, now_s: f64) -> bool {
        if now_s < self.next_s {
            return false;
        }
        self.next_s += self.period_s;
        if self.next_s < now_s {
            self.next_s = now_s + self.period_s;
        }
        true
    }
}

/// The newest admitted setpoint and when it was received.
#[derive(Debug, Clone, Copy)]
struct Latest {
    sp: Setpoint,
    received_ns: u64,
}

/// A session command waiting for the safety step, with the caller's id.
/// When a setpoint counts from for its age, CLOCK_MONOTONIC ns: the earlier of its stamp
/// and its receipt. A stamp in the past (published long ago, read late) ages it from the
/// stamp; one ahead of the receipt (within the future tolerance; beyond it the setpoint
/// is rejected) from the receipt, so no stamp makes a setpoint look younger than it is.
fn setpoint_time_ns(l: &Latest) -> u64 {
    l.sp.stamp_ns.min(l.received_ns)
}

#[derive(Debug, Clone, Copy)]
struct PendingRequest {
    id: u64,
    kind: CommandKind,
    request: SessionRequest,
}

/// The link process state owned by the main loop.
struct Link {
    config: LinkConfig,
    slot: ConnSlot,
    counters: Arc<RxCounters>,
    header: MavHeader,
    target_component: u8,
    state: VehicleState,
    safety: Safety,
    commands: Commands,
    writer: SetpointWriter,
    admission: Admission,
    captures: Captures,
    out: VehicleStateMsg,
    latest: Option<Latest>,
    /// The session the admission state (`first_of_session`, captures) belongs to.
    admitted_session: Option<u64>,
    first_of_session: bool,
    new_setpoint: bool,
    received_ns: u64,
    hold_position: Vector3<f64>,
    hold_yaw: f64,
    start_s: f64,
    tx_log: LogLimit,
    sp_log: LogLimit,
    /// Gimbal commands the autopilot did not accept (logged, rate-limited).
    gimbal_log: LogLimit,
    wrong_system: u64,
    /// Frames of our system from a component other than the autopilot, or heartbeats that
    /// are not the identified autopilot's.
    wrong_component: u64,
    /// The autopilot's MAV_TYPE and autopilot id, from its first heartbeat.
    autopilot_identity: Option<(MavType, MavAutopilot)>,
    /// COMMAND_ACKs addressed to another system or component.
    foreign_acks: u64,
    /// Datagrams a `udpin` connection ignored for their source, and its pin's moves.
    peer_counters: Arc<udp_peer::PeerCounters>,
    /// The pin moves acted on ([`Link::forget_autopilot`]).
    peer_moves: u64,
    streams_requested_s: f64,
    streams_received: bool,
    origin_requested_s: f64,
    origin_changed: bool,
    send_failed: bool,
    request: Option<PendingRequest>,
    /// A gimbal target (ROI or pitch) was sent and not released yet.
    roi_sent: bool,
    heartbeat: Ticker,
    state_ticker: Ticker,
}

impl Link {
    fn time_boot_ms(&self, now: f64) -> u32 {
        ((now - self.start_s) * 1e3) as u32
    }

    /// Sends one message; a failure is counted, logged (rate-limited) and returned.
    fn send(&mut self, now: f64, msg: &MavMessage) -> bool {
        let conn = match self.slot.read() {
            Ok(g) => g.clone(),
            Err(_) => None,
        };
        let Some(conn) = conn else {
            self.out.tx_errors += 1;
            return false;
        };
        match conn.send(&self.header, msg) {
            Ok(_) => true,
            Err(e) => {
                self.out.tx_errors += 1;
                if let Some(n) = self.tx_log.allow(now) {
                    tracing::warn!(error = %e, suppressed = n, "MAVLink send failed");
                }
                false
            }
        }
    }

    /// A `udpin` pin that moved to a new address (udp_peer.rs): the vehicle there may not
    /// be the one the session flew. The session ends with nothing due (no BRAKE, no
    /// LOITER, no command retried: the vehicle keeps its last target and its own
    /// failsafes), everything known about the autopilot is forgotten (identity, modes,
    /// EKF origin, home, position: a new session needs them fresh), and only then may
    /// the connection send to the new address.
    fn follow_peer_moves(&mut self, now: f64) {
        let moves = self.peer_counters.repins.load(Ordering::Acquire);
        if moves == self.peer_moves {
            return;
        }
        tracing::warn!(
            session = ?self.safety.session(),
            "the autopilot's address changed: session ended, the autopilot's state forgotten"
        );
        self.safety.forget_autopilot(now);
        self.state = VehicleState::default();
        self.autopilot_identity = None;
        self.cancel_commands(commands::Which::All);
        let _ = self.writer.release_gimbal(); // the new peer's gimbal was never ours
        self.roi_sent = false;
        self.captures.abandon();
        self.latest = None;
        self.admitted_session = None;
        self.first_of_session = true;
        self.streams_requested_s = f64::NEG_INFINITY;
        self.streams_received = false;
        self.origin_requested_s = f64::NEG_INFINITY;
        self.peer_moves = moves;
        self.peer_counters
            .repins_acknowledged
            .store(moves, Ordering::Release);
    }

    /// Cancels `which` waiting commands and reports each (on the stack: no allocation).
    fn cancel_commands(&mut self, which: commands::Which) {
        let mut done = [None; commands::MAX_IN_FLIGHT];
        let mut n = 0;
        self.commands.cancel(which, &mut |f| {
            done[n] = Some(f);
            n += 1;
        });
        for f in done.into_iter().flatten() {
            self.report(f);
        }
    }

    fn send_command(&mut self, now: f64, c: &COMMAND_LONG_DATA) {
        self.send(now, &MavMessage::COMMAND_LONG(c.clone()));
    }

    /// The autopilot's reference points as known now.
    fn frames(&self) -> AutopilotFrames {
        AutopilotFrames {
            ekf_origin: self.state.ekf_origin_s.map(|_| self.state.ekf_origin),
            home: self.state.home_s.map(|_| self.state.home),
        }
    }

    /// Asks for GPS_GLOBAL_ORIGIN: every 1 s until it is known, then every 10 s (it is
    /// also broadcast whenever home is set).
    fn request_origin(&mut self, now: f64) {
        let period = if self.state.ekf_origin_s.is_some() {
            10.0
        } else {
            1.0
        };
        if self.state.heartbeat_s.is_none() || now - self.origin_requested_s < period {
            return;
        }
        self.origin_requested_s = now;
        let c = request_message(
            self.config.target_system,
            self.target_component,
            GPS_GLOBAL_ORIGIN_ID,
        );
        self.send_command(now, &c);
    }

    fn request_streams(&mut self, now: f64) {
        for (id, period) in STREAMS {
            let c = message_interval(self.config.target_system, self.target_component, id, period);
            self.send_command(now, &c);
        }
        self.streams_requested_s = now;
    }

    /// Publishes the outcome of the daemon's command `id` (0: the link's own, not
    /// published).
    fn publish_outcome(
        &mut self,
        id: u64,
        kind: Option<CommandKind>,
        outcome: CommandOutcome,
        mav_result: u32,
        refusal: RefusalReason,
    ) {
        self.out.record_command(CommandReport {
            id,
            kind: kind.map_or(0, |k| k as u32),
            outcome: outcome as u32,
            mav_result,
            refusal: refusal as u32,
        });
    }

    fn report(&mut self, f: Finished) {
        let kind = match f.request {
            CommandRequest::SetMode(_) => None,
            CommandRequest::Arm => Some(CommandKind::Arm),
            CommandRequest::Disarm => Some(CommandKind::Disarm),
            CommandRequest::Takeoff { .. } => Some(CommandKind::Takeoff),
        };
        // A mode command answers a SetMode, a release to LOITER or a BrakeNow: keep the
        // kind the daemon sent.
        let kind = kind.or_else(|| {
            self.out
                .command(f.id)
                .and_then(|r| CommandKind::from_u32(r.kind))
        });
        self.publish_outcome(
            f.id,
            kind,
            f.outcome,
            f.result.map_or(NO_MAV_RESULT, |r| r as u32),
            RefusalReason::None,
        );
        tracing::info!(id = f.id, request = ?f.request, outcome = ?f.outcome, result = ?f.result, "command finished");
    }

    /// Refuses the daemon's command `id` with `why`.
    fn refuse(&mut self, id: u64, kind: Option<CommandKind>, why: RefusalReason) {
        tracing::warn!(id, ?kind, reason = ?why, "link command refused");
        self.publish_outcome(id, kind, CommandOutcome::Refused, NO_MAV_RESULT, why);
    }

    fn start_command(&mut self, now: f64, id: u64, kind: Option<CommandKind>, req: CommandRequest) {
        let on_ground = self.state.on_ground();
        let mut superseded = [None; commands::MAX_IN_FLIGHT];
        let mut n = 0;
        let r = self.commands.start(now, id, req, on_ground, &mut |f| {
            if n < superseded.len() {
                superseded[n] = Some(f);
                n += 1;
            }
        });
        for f in superseded.into_iter().flatten() {
            self.report(f);
        }
        match r {
            Ok(packet) => {
                self.publish_outcome(
                    id,
                    kind,
                    CommandOutcome::Pending,
                    NO_MAV_RESULT,
                    RefusalReason::None,
                );
                self.send_command(now, &packet);
            }
            Err(refusal) => {
                tracing::warn!(id, request = ?req, %refusal, "command refused");
                self.refuse(id, kind, refusal.reason());
            }
        }
    }

    fn on_frame(&mut self, now: f64, header: MavHeader, msg: &MavMessage, ack_target: (u8, u8)) {
        if header.system_id != u32::from(self.config.target_system) {
            self.wrong_system += 1;
            return;
        }
        // Only the autopilot itself: a gimbal, camera or companion of the same system
        // sends heartbeats too (MAV_TYPE_GIMBAL in custom_mode 0 would read as STABILIZE).
        if header.component_id != udp_peer::AUTOPILOT_COMPID {
            self.wrong_component += 1;
            return;
        }
        if let MavMessage::HEARTBEAT(hb) = msg {
            match self.autopilot_identity {
                None if is_copter(hb) => {
                    self.autopilot_identity = Some((hb.mavtype, hb.autopilot));
                    tracing::info!(mav_type = ?hb.mavtype, autopilot = ?hb.autopilot, "autopilot identified");
                }
                Some(id) if id == (hb.mavtype, hb.autopilot) => {}
                // Another airframe is another vehicle: never taken over mid-session (a
                // `udpin` pin that moves forgets the identity with the session).
                _ => {
                    self.wrong_component += 1;
                    return;
                }
            }
        }
        if let MavMessage::COMMAND_ACK(ack) = msg {
            // ArduPilot addresses its ACK to the sender of the command (GCS_Common.cpp,
            // handle_command_long / handle_command_int: msg.sysid, msg.compid); an ACK
            // for another component's command is not ours. Absent (0, 0): a sender that
            // does not fill them (MAVLink 1, old firmware) is taken as before.
            if ack_target != (0, 0) && ack_target != (self.config.sysid, self.config.compid) {
                self.foreign_acks += 1;
                return;
            }
            if ack.command == self.writer.camera_command()
                && self.captures.on_ack(
                    ack.result == mavlink::dialects::ardupilotmega::MavResult::MAV_RESULT_ACCEPTED,
                )
            {
                return;
            }
            if self.writer.is_gimbal_command(ack.command)
                && ack.result != mavlink::dialects::ardupilotmega::MavResult::MAV_RESULT_ACCEPTED
                && let Some(n) = self.gimbal_log.allow(now)
            {
                // Gimbal commands are re-sent, not retried: a refusal (no mount, a gimbal
                // id it does not have) is only reported.
                tracing::warn!(command = ?ack.command, result = ?ack.result, suppressed = n, "gimbal command not accepted");
            }
            if let Some(f) = self.commands.on_ack(now, ack) {
                self.report(f);
            }
            return;
        }
        let before = (self.state.custom_mode, self.state.armed);
        let applied = self.state.apply(now, msg);
        if applied == Applied::Heartbeat && before != (self.state.custom_mode, self.state.armed) {
            tracing::info!(
                custom_mode = self.state.custom_mode,
                armed = self.state.armed,
                compid = header.component_id,
                "autopilot mode"
            );
        }
        if applied == Applied::OriginChanged {
            self.origin_changed = true;
            let o = self.state.ekf_origin;
            tracing::warn!(
                lat = o.lat_deg,
                lon = o.lon_deg,
                alt_amsl = o.alt_amsl_m,
                "EKF origin changed: holding"
            );
        }
        if applied == Applied::Heartbeat {
            let mut done = [None; commands::MAX_IN_FLIGHT];
            let mut n = 0;
            self.commands
                .on_heartbeat(self.state.custom_mode, &mut |f| {
                    done[n] = Some(f);
                    n += 1;
                });
            for f in done.into_iter().flatten() {
                self.report(f);
            }
        }
        if matches!(msg, MavMessage::LOCAL_POSITION_NED(_)) {
            self.streams_received = true;
        }
    }

    /// A command from the daemon. Session commands wait for the safety step; the others
    /// go out now. Once `stopping`, every one is refused: a mode command would replace our
    /// BRAKE or LOITER (the same MAV_CMD).
    fn on_link_command(&mut self, now: f64, c: &LinkCommand, stopping: bool) {
        let kind = CommandKind::from_u32(c.kind);
        if c.version != LINK_COMMAND_VERSION {
            tracing::warn!(
                version = c.version,
                id = c.id,
                "link command of another version"
            );
            return self.refuse(c.id, None, RefusalReason::Version);
        }
        if stopping {
            return self.refuse(c.id, kind, RefusalReason::Stopping);
        }
        let Some(kind) = kind else {
            return self.refuse(c.id, None, RefusalReason::UnknownKind);
        };
        let request = match kind {
            CommandKind::SetMode => {
                let allowed = [
                    CopterMode::Guided,
                    CopterMode::Loiter,
                    CopterMode::Brake,
                    CopterMode::Rtl,
                    CopterMode::SmartRtl,
                    CopterMode::Land,
                ];
                let Some(m) =
                    CopterMode::from_custom_mode(c.custom_mode).filter(|m| allowed.contains(m))
                else {
                    return self.refuse(c.id, Some(kind), RefusalReason::ModeNotAllowed);
                };
                if self.safety.braking_or_overridden() {
                    return self.refuse(c.id, Some(kind), RefusalReason::BrakeOrOverride);
                }
                return self.start_command(now, c.id, Some(kind), CommandRequest::SetMode(m));
            }
            CommandKind::Arm => {
                return self.start_command(now, c.id, Some(kind), CommandRequest::Arm);
            }
            CommandKind::Disarm => {
                return self.start_command(now, c.id, Some(kind), CommandRequest::Disarm);
            }
            CommandKind::Takeoff => {
                let req = CommandRequest::Takeoff {
                    altitude_m: c.altitude_m,
                };
                return self.start_command(now, c.id, Some(kind), req);
            }
            CommandKind::Engage => SessionRequest::Engage {
                session: c.session_id,
            },
            CommandKind::Release => match ReleaseEnd::from_u32(c.release_end) {
                Some(end) => SessionRequest::Release {
                    session: c.session_id,
                    end,
                },
                None => return self.refuse(c.id, Some(kind), RefusalReason::UnknownKind),
            },
            CommandKind::BrakeNow => SessionRequest::BrakeNow,
        };
        self.request = Some(PendingRequest {
            id: c.id,
            kind,
            request,
        });
    }

    /// Step: telemetry and acknowledgements from the receive thread.
    fn receive_telemetry(&mut self, now: f64, rx: &Receiver<Frame>) {
        while let Ok(f) = rx.try_recv() {
            // A move of the pin counted while this step runs is acted on before the new
            // peer's first frame (the receive thread counts it before queueing any).
            self.follow_peer_moves(now);
            self.on_frame(now, f.header, &f.msg, f.ack_target);
        }
    }

    /// Step: keep the newest admitted setpoint; count and publish the rejected ones.
    fn poll_setpoints(&mut self, now: f64, sub: &SetpointSubscriber) {
        self.new_setpoint = false;
        if self.admitted_session != self.safety.session() {
            self.admitted_session = self.safety.session();
            self.first_of_session = true;
            self.latest = None;
            self.captures.start_session();
        }
        loop {
            match sub.receive() {
                Ok(Some(sample)) => {
                    let received_ns = monotonic_now_ns();
                    let sp = *sample.payload();
                    self.out.last_setpoint_seq = sp.seq;
                    self.admit(now, sp, received_ns);
                }
                Ok(None) => break,
                Err(e) => {
                    if let Some(n) = self.sp_log.allow(now) {
                        tracing::warn!(error = ?e, suppressed = n, "setpoint receive failed");
                    }
                    break;
                }
            }
        }
    }

    fn admit(&mut self, now: f64, sp: Setpoint, received_ns: u64) {
        let frames = self.frames();
        let cx = AdmissionContext {
            received_ns,
            session: self.safety.session(),
            first_of_session: self.first_of_session,
            last_trigger_count: self.captures.seen(),
            ekf_origin: frames.ekf_origin,
            home: frames.home,
            vehicle_enu_m: self
                .state
                .position_fresh(now)
                .then_some(self.state.position_enu_m),
        };
        match self.admission.check(&sp, &cx) {
            Ok(()) => {
                if self
                    .latest
                    .is_none_or(|l| sp.seq > l.sp.seq || sp.stamp_ns > l.sp.stamp_ns)
                {
                    self.latest = Some(Latest { sp, received_ns });
                    self.new_setpoint = true;
                    self.received_ns = received_ns;
                    self.first_of_session = false;
                    self.captures.on_setpoint(sp.trigger_count);
                }
            }
            Err(reason) => {
                self.out.setpoints_rejected += 1;
                self.out.last_reject_reason = reason as u32;
                if reason == RejectReason::FutureStamp {
                    self.out.future_stamps += 1;
                }
                if let Some(n) = self.sp_log.allow(now) {
                    let a = self.admission.config();
                    tracing::warn!(
                        seq = sp.seq,
                        session = sp.session_id,
                        ?reason,
                        total = self.out.setpoints_rejected,
                        suppressed = n,
                        max_speed_mps = a.max_speed_mps,
                        max_acceleration_mps2 = a.max_acceleration_mps2,
                        min_altitude_m = a.min_altitude_m,
                        engage_max_distance_m = a.engage_max_distance_m,
                        future_tolerance_s = a.future_tolerance_s,
                        "setpoint rejected"
                    );
                }
            }
        }
    }

    /// Step: link commands from the daemon (at most one session command per step; the
    /// rest wait in the subscriber's queue).
    fn poll_commands(&mut self, now: f64, sub: &CommandSubscriber, stopping: bool) {
        while self.request.is_none() {
            match sub.receive() {
                Ok(Some(sample)) => {
                    let c = *sample.payload();
                    self.on_link_command(now, &c, stopping);
                }
                _ => break,
            }
        }
    }

    /// Step: the safety state machine.
    fn step_safety(&mut self, now: f64, stop_requested: bool) -> SafetyOutputs {
        let now_ns = monotonic_now_ns();
        let inputs = SafetyInputs {
            now_s: now,
            setpoint_age_s: self
                .latest
                .map(|l| now_ns.saturating_sub(setpoint_time_ns(&l)) as f64 * 1e-9),
            new_setpoint: self.new_setpoint,
            setpoint_hold: self.latest.is_some_and(|l| l.sp.has(setpoint_flags::HOLD)),
            custom_mode: self.state.heartbeat_s.map(|_| self.state.custom_mode),
            heartbeat_age_s: self.state.heartbeat_age_s(now),
            speed_mps: self.state.velocity_enu_mps.norm(),
            position_fresh: self.state.position_fresh(now),
            airborne: self.state.airborne(now),
            stop_requested,
            frame_ready: self.writer.ready(&self.frames()).is_ok(),
            frame_changed: std::mem::take(&mut self.origin_changed),
            send_failed: std::mem::take(&mut self.send_failed),
            request: self.request.map(|r| r.request),
        };
        self.safety.step(&inputs)
    }

    /// Step: what the safety step decided goes out.
    fn apply(&mut self, now: f64, o: &SafetyOutputs) {
        match o.setpoint {
            SetpointAction::None => {}
            SetpointAction::Forward => {
                if let Some(l) = self.latest {
                    self.forward(now, &l.sp, false);
                    if let Some(probe) = &self.config.latency {
                        probe.record(monotonic_now_ns().saturating_sub(self.received_ns));
                    }
                }
            }
            SetpointAction::HoldAtSetpoint => {
                if let Some(l) = self.latest {
                    self.forward(now, &l.sp, true);
                }
            }
            SetpointAction::HoldHere => {
                self.hold_position = self.state.position_enu_m;
                self.hold_yaw = self.state.attitude_rpy_rad[2];
                self.hold(now);
            }
            SetpointAction::HoldResend => self.hold(now),
        }
        // Captures owed go out while the session flies, a few per step; a failed send
        // ends this step's captures (the next step tries again).
        if matches!(o.state, crate::msg::SafetyState::Streaming) {
            for _ in 0..captures::MAX_CAPTURES_PER_STEP {
                if !self.captures.take_due(now) {
                    break;
                }
                let m = self.writer.camera_trigger();
                if !self.send(now, &m) {
                    self.captures.send_failed();
                    break;
                }
            }
        }
        self.captures.poll(now);
        let counts = self.captures.counts();
        self.out.captures_requested = counts.requested;
        self.out.captures_taken = counts.taken;
        self.out.captures_failed = counts.failed;

        let request = self.request.take();
        if o.events.pilot_override {
            self.cancel_commands(commands::Which::Modes);
        }
        if (o.events.released || o.events.pilot_override || o.events.brake) && self.roi_sent {
            self.clear_roi(now);
        }
        let (id, kind) = match (&request, o.request) {
            (Some(r), Some(RequestResult::ModeCommand)) => (r.id, Some(r.kind)),
            _ => (0, None),
        };
        if let Some(mode) = o.command_mode {
            self.start_command(now, id, kind, CommandRequest::SetMode(mode));
        }
        match (request, o.request) {
            (Some(r), Some(RequestResult::Done)) => self.publish_outcome(
                r.id,
                Some(r.kind),
                CommandOutcome::Accepted,
                NO_MAV_RESULT,
                RefusalReason::None,
            ),
            (Some(r), Some(RequestResult::Refused(why))) => self.refuse(r.id, Some(r.kind), why),
            _ => {}
        }
    }

    fn forward(&mut self, now: f64, sp: &Setpoint, hold: bool) {
        let frames = self.frames();
        match self
            .writer
            .position_target(sp, &frames, hold, self.time_boot_ms(now))
        {
            Ok(m) => {
                if self.send(now, &m) {
                    self.out.setpoints_sent += 1;
                } else {
                    self.send_failed = true;
                }
            }
            Err(e) => {
                self.send_failed = true;
                if let Some(n) = self.sp_log.allow(now) {
                    tracing::warn!(error = %e, suppressed = n, seq = sp.seq, "setpoint not sent");
                }
                return;
            }
        }
        if sp.has(setpoint_flags::LOOK_AT_VALID) || sp.has(setpoint_flags::GIMBAL_PITCH_VALID) {
            let vehicle = self.state.position_enu_m;
            if let Ok(Some(m)) = self.writer.gimbal(now, sp, &frames, &vehicle) {
                self.roi_sent = true;
                self.send(now, &m);
            }
        }
    }

    fn clear_roi(&mut self, now: f64) {
        if let Some(m) = self.writer.release_gimbal() {
            self.send(now, &m);
        }
        self.roi_sent = false;
    }

    fn hold(&mut self, now: f64) {
        let frames = self.frames();
        match self.writer.hold_at(
            &self.hold_position,
            self.hold_yaw,
            &frames,
            self.time_boot_ms(now),
        ) {
            Ok(m) => {
                if !self.send(now, &m) {
                    self.send_failed = true;
                }
            }
            Err(e) => {
                self.send_failed = true;
                if let Some(n) = self.sp_log.allow(now) {
                    tracing::warn!(error = %e, suppressed = n, "hold target not sent");
                }
            }
        }
    }

    /// Step: log what happened and count it.
    fn log_events(&mut self, now: f64, o: &SafetyOutputs) {
        let ev = o.events;
        let c = *self.safety.config();
        if ev.stop_requested {
            tracing::info!(safety = ?o.state, "stop requested");
        }
        if ev.engaged {
            tracing::info!(session = ?self.safety.session(), "session engaged");
        }
        if ev.released {
            tracing::info!("session released");
        }
        if ev.stale_hold || ev.frame_hold || ev.send_failure || ev.not_airborne {
            if o.setpoint == SetpointAction::HoldHere {
                self.out.stale_holds += 1;
            }
            let p = self.hold_position;
            let why = if ev.stale_hold {
                "setpoints stale"
            } else if ev.frame_hold {
                "EKF origin changed"
            } else if ev.send_failure {
                "send failed"
            } else {
                "not airborne"
            };
            tracing::warn!(
                why,
                stale_after_s = c.stale_after_s,
                x = p.x,
                y = p.y,
                z = p.z,
                "holding at the current position"
            );
        }
        if ev.pilot_override {
            self.out.pilot_overrides += 1;
            tracing::warn!(
                custom_mode = self.state.custom_mode,
                "pilot override: setpoints stopped; engage again to resume"
            );
        }
        if ev.brake {
            self.out.brakes += 1;
            if ev.stop_brake {
                tracing::warn!("stop requested while flying: holding here, BRAKE");
            } else if ev.brake_no_position {
                tracing::warn!("no fresh position to hold at: BRAKE");
            } else {
                tracing::warn!(brake_after_s = c.brake_after_s, "no setpoint: BRAKE");
            }
        }
        if ev.loiter {
            tracing::warn!("braked: LOITER");
        }
        if ev.link_lost {
            self.out.link_losses += 1;
            tracing::error!(
                link_lost_after_s = c.link_lost_after_s,
                "autopilot heartbeat lost: link lost, retrying"
            );
        }
        if ev.link_recovered {
            tracing::info!("autopilot heartbeat back: link recovered");
            self.request_streams(now);
        }
    }

    /// Step: command retries and timeouts.
    fn poll_retries(&mut self, now: f64) {
        let mut resend = [const { None }; commands::MAX_IN_FLIGHT];
        let mut done = [None; commands::MAX_IN_FLIGHT];
        let (mut nr, mut nd) = (0, 0);
        self.commands.poll(
            now,
            &mut |p| {
                resend[nr] = Some(p.clone());
                nr += 1;
            },
            &mut |f| {
                done[nd] = Some(f);
                nd += 1;
            },
        );
        for p in resend.into_iter().flatten() {
            self.send_command(now, &p);
        }
        for f in done.into_iter().flatten() {
            self.report(f);
        }
    }

    /// Step: heartbeat at 1 Hz, stream requests until telemetry flows, the origin request.
    fn periodic(&mut self, now: f64) {
        if self.heartbeat.due(now) {
            let hb = MavMessage::HEARTBEAT(our_heartbeat());
            self.send(now, &hb);
        }
        let streams_due = if self.streams_received { 30.0 } else { 2.0 };
        if self.state.heartbeat_s.is_some() && now - self.streams_requested_s >= streams_due {
            self.request_streams(now);
        }
        self.request_origin(now);
    }

    /// Step: the vehicle state at its rate.
    fn publish_state(&mut self, now: f64, publisher: &StatePublisher) {
        if !self.state_ticker.due(now) {
            return;
        }
        self.state.fill(now, &mut self.out);
        self.out.stamp_ns = monotonic_now_ns();
        self.out.seq += 1;
        self.out.link_status = self.safety.link() as u32;
        self.out.safety_state = self.safety.state() as u32;
        self.out.session_id = self.safety.session().unwrap_or(0);
        self.out.rx_frames = self.counters.frames.load(Ordering::Relaxed);
        self.out.rx_errors = self.counters.errors.load(Ordering::Relaxed)
            + self.wrong_system
            + self.wrong_component
            + self.foreign_acks;
        self.out.foreign_datagrams = self
            .peer_counters
            .foreign_datagrams
            .load(Ordering::Relaxed)
            .min(u64::from(u32::MAX)) as u32;
        self.out.rx_dropped = self.counters.dropped.load(Ordering::Relaxed);
        self.out.setpoint_age_s = match self.latest {
            Some(l) => monotonic_now_ns().saturating_sub(setpoint_time_ns(&l)) as f64 * 1e-9,
            None => crate::msg::NEVER_S,
        };
        if let Err(e) = publisher.send_copy(self.out)
            && let Some(n) = self.tx_log.allow(now)
        {
            tracing::warn!(error = ?e, suppressed = n, "vehicle-state publish failed");
        }
    }

    /// Whether the loop may end now.
    fn should_exit(&self, o: &SafetyOutputs) -> bool {
        match o.stop {
            StopStatus::Running | StopStatus::Stopping => false,
            StopStatus::Safe if self.commands.in_flight() > 0 => false,
            StopStatus::Safe => {
                tracing::info!(safety = ?self.safety.state(), "stopped");
                true
            }
            StopStatus::GaveUp => {
                tracing::error!(
                    safety = ?self.safety.state(),
                    commands_in_flight = self.commands.in_flight(),
                    "stopped without BRAKE/LOITER confirmed; the last hold target stands"
                );
                true
            }
        }
    }
}

type SetpointSubscriber =
    iceoryx2::port::subscriber::Subscriber<iceoryx2::prelude::ipc::Service, Setpoint, ()>;
type CommandSubscriber =
    iceoryx2::port::subscriber::Subscriber<iceoryx2::prelude::ipc::Service, LinkCommand, ()>;
type StatePublisher =
    iceoryx2::port::publisher::Publisher<iceoryx2::prelude::ipc::Service, VehicleStateMsg, ()>;

/// Runs the link until `stop` is set (by SIGTERM or SIGINT in `flightd link`). A vehicle
/// the link is flying is first brought to rest: a position hold where it is, BRAKE, then
/// LOITER, at most [`SafetyConfig::stop_max_s`] (see [`safety`]). Returns only on a
/// start-up failure or after the stop.
pub fn run(config: LinkConfig, stop: Arc<AtomicBool>) -> Result<(), LinkError> {
    let mut link = LinkLoop::start(config)?;
    loop {
        if link.step(now_s(), stop.load(Ordering::Relaxed)) {
            return Ok(());
        }
        // The safety state machine also runs on a clock: wake at least every 0.5 ms.
        std::thread::sleep(Duration::from_micros(500));
    }
}

/// The link's main loop with its ports, connection and receive thread. [`run`] steps it
/// every 0.5 ms with the monotonic clock; tests step the same loop themselves (the
/// allocation test on its own thread, unit tests with a clock of their own).
pub struct LinkLoop {
    link: Link,
    rx: Receiver<Frame>,
    sp_sub: SetpointSubscriber,
    cmd_sub: CommandSubscriber,
    vs_pub: StatePublisher,
    rx_stop: Arc<AtomicBool>,
    // Dropped after the ports above (fields drop in declaration order).
    _node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
}

impl LinkLoop {
    /// Opens the services, the connection and the receive thread; the loop's clock starts
    /// at [`now_s`].
    pub fn start(config: LinkConfig) -> Result<Self, LinkError> {
        Self::start_at(config, now_s())
    }

    /// [`LinkLoop::start`] with the loop's clock starting at `start` (s): the heartbeat,
    /// time_boot_ms and the vehicle-state ticker count from it.
    pub fn start_at(config: LinkConfig, start: f64) -> Result<Self, LinkError> {
        if !(config.state_rate_hz >= 20.0 && config.state_rate_hz <= 1000.0) {
            return Err(LinkError::Config(format!(
                "vehicle-state rate {} Hz must be in 20..=1000",
                config.state_rate_hz
            )));
        }
        config.admission.validate().map_err(LinkError::Config)?;
        let node = bus::node()?;
        let sp_service = bus::setpoint_service(&node, &config.instance)?;
        let vs_service = bus::vehicle_state_service(&node, &config.instance)?;
        let cmd_service = bus::link_command_service(&node, &config.instance)?;
        let sp_sub = sp_service
            .subscriber_builder()
            .create()
            .map_err(|e| LinkError::Config(format!("setpoint subscriber: {e:?}")))?;
        let cmd_sub = cmd_service
            .subscriber_builder()
            .create()
            .map_err(|e| LinkError::Config(format!("link-command subscriber: {e:?}")))?;
        let vs_pub = vs_service
            .publisher_builder()
            .create()
            .map_err(|e| LinkError::Config(format!("vehicle-state publisher: {e:?}")))?;

        let udp = connection::UdpInPeer {
            peer: config.udp_peer,
            repin_after: Duration::from_secs_f64(config.safety.link_lost_after_s),
            target_system: config.target_system,
            counters: Arc::new(udp_peer::PeerCounters::default()),
        };
        let conn = connection::open(&config.endpoint, config.signing.as_ref(), &udp)?;
        let slot: ConnSlot = Arc::new(RwLock::new(Some(Arc::from(conn))));
        let counters = Arc::new(RxCounters::default());
        let (tx, rx): (SyncSender<Frame>, Receiver<Frame>) = sync_channel(1024);
        // The receive thread runs until the main loop ends, not until `stop`:
        // acknowledgements and telemetry are still needed while the vehicle is brought to
        // rest.
        let rx_stop = Arc::new(AtomicBool::new(false));
        {
            let (endpoint, signing, udp, slot, counters, stop) = (
                config.endpoint.clone(),
                config.signing.clone(),
                udp.clone(),
                slot.clone(),
                counters.clone(),
                rx_stop.clone(),
            );
            std::thread::Builder::new()
                .name("link-rx".into())
                .spawn(move || receive_thread(endpoint, signing, udp, slot, tx, counters, stop))
                .map_err(|e| LinkError::Config(format!("cannot start the receive thread: {e}")))?;
        }
        tracing::info!(address = %config.endpoint.address(), instance = %config.instance, sysid = config.sysid, compid = config.compid, "flightd link running");

        let link = Link {
            header: MavHeader {
                system_id: u32::from(config.sysid),
                component_id: config.compid,
                sequence: 0,
            },
            target_component: 1,
            state: VehicleState::default(),
            safety: Safety::new(config.safety),
            commands: Commands::new(config.commands, config.target_system, 1),
            writer: SetpointWriter::new(WriterConfig {
                target_system: config.target_system,
                ..config.writer
            }),
            admission: Admission::new(config.admission),
            captures: Captures::new(config.commands.ack_timeout_s),
            out: VehicleStateMsg::unknown(),
            latest: None,
            admitted_session: None,
            first_of_session: true,
            new_setpoint: false,
            received_ns: 0,
            hold_position: Vector3::zeros(),
            hold_yaw: 0.0,
            start_s: start,
            tx_log: LogLimit::new(5.0),
            sp_log: LogLimit::new(5.0),
            gimbal_log: LogLimit::new(5.0),
            wrong_system: 0,
            wrong_component: 0,
            autopilot_identity: None,
            foreign_acks: 0,
            peer_counters: udp.counters.clone(),
            peer_moves: 0,
            streams_requested_s: f64::NEG_INFINITY,
            streams_received: false,
            origin_requested_s: f64::NEG_INFINITY,
            origin_changed: false,
            send_failed: false,
            request: None,
            roi_sent: false,
            heartbeat: Ticker::new(start, 1.0),
            state_ticker: Ticker::new(start, 1.0 / config.state_rate_hz),
            slot,
            counters,
            config,
        };
        Ok(LinkLoop {
            link,
            rx,
            sp_sub,
            cmd_sub,
            vs_pub,
            rx_stop,
            _node: node,
        })
    }

    /// One pass of the main loop at `now` (s on the loop's clock; [`run`] passes
    /// [`now_s`]), with `stop_requested` once SIGTERM or SIGINT came. Returns whether the
    /// loop may end (the stop is complete).
    pub fn step(&mut self, now: f64, stop_requested: bool) -> bool {
        let link = &mut self.link;
        link.follow_peer_moves(now);
        link.receive_telemetry(now, &self.rx);
        link.poll_setpoints(now, &self.sp_sub);
        link.poll_commands(now, &self.cmd_sub, stop_requested);
        let o = link.step_safety(now, stop_requested);
        link.apply(now, &o);
        link.log_events(now, &o);
        link.poll_retries(now);
        link.periodic(now);
        link.publish_state(now, &self.vs_pub);
        if let Some(c) = &link.config.loop_count {
            c.fetch_add(1, Ordering::Relaxed);
        }
        link.should_exit(&o)
    }
}

impl Drop for LinkLoop {
    fn drop(&mut self) {
        self.rx_stop.store(true, Ordering::Relaxed);
    }
}

/// CLOCK_MONOTONIC now, s: the clock [`run`] steps the loop with.
pub fn now_s() -> f64 {
    monotonic_now_ns() as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    //! The real loop ([`LinkLoop`]: the receive thread on a real UDP connection, the main
    //! loop's steps) against a plain UDP socket playing the autopilot. Steps run on the
    //! test's own clock where intervals are checked; waits for the receive thread poll
    //! with a generous deadline and judge nothing by wall-clock speed.
    use super::*;
    use mavlink::dialects::ardupilotmega::LOCAL_POSITION_NED_DATA;
    use mavlink::{MavlinkReader, SigningConfig, SigningData};
    use std::net::{SocketAddr, UdpSocket};
    use std::time::Instant;

    const DEADLINE: Duration = Duration::from_secs(20);
    const KEY: [u8; 32] = [0x5a; 32];

    /// A fake autopilot: sends frames from system `sysid`, signed with `key` or not,
    /// to the address the link's first datagram came from.
    struct Peer {
        socket: UdpSocket,
        link: Option<SocketAddr>,
        seq: u8,
    }

    impl Peer {
        fn new() -> Peer {
            let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
            socket.set_nonblocking(true).unwrap();
            Peer {
                socket,
                link: None,
                seq: 0,
            }
        }

        fn address(&self) -> String {
            self.socket.local_addr().unwrap().to_string()
        }

        /// Every frame that arrived, decoded (learns the link's address).
        fn receive(&mut self) -> Vec<MavMessage> {
            let mut out = vec![];
            let mut buf = [0u8; 2048];
            while let Ok((n, from)) = self.socket.recv_from(&mut buf) {
                self.link = Some(from);
                let mut reader = MavlinkReader::new(&buf[..n]);
                if let Ok((_, m)) = reader.read_any_message::<MavMessage>() {
                    out.push(m);
                }
            }
            out
        }

        fn send(&mut self, sysid: u8, key: Option<[u8; 32]>, msg: &MavMessage) {
            self.send_as(sysid, 1, key, msg);
        }

        fn send_as(&mut self, sysid: u8, compid: u8, key: Option<[u8; 32]>, msg: &MavMessage) {
            let signing =
                key.map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false)));
            let header = MavHeader {
                system_id: u32::from(sysid),
                component_id: compid,
                sequence: self.seq,
            };
            self.seq = self.seq.wrapping_add(1);
            let mut buf = Vec::new();
            mavlink::write_v2_msg_signed(&mut buf, header, msg, signing.as_ref()).unwrap();
            let to = self.link.expect("the link has sent a datagram");
            self.socket.send_to(&buf, to).unwrap();
        }
    }

    fn guided_heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: CopterMode::Guided.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    fn start(peer: &Peer, name: &str, signing: Option<Signing>) -> (LinkLoop, f64) {
        let mut config = LinkConfig::new(Endpoint::UdpOut(peer.address()));
        config.instance = format!("unit{}{name}", std::process::id());
        config.signing = signing;
        let t0 = now_s();
        (LinkLoop::start_at(config, t0).unwrap(), t0)
    }

    /// Steps the loop at `now` until the peer has the link's address (the first step
    /// sends a heartbeat).
    fn meet(link: &mut LinkLoop, peer: &mut Peer, now: f64) {
        let start = Instant::now();
        while peer.link.is_none() {
            link.step(now, false);
            peer.receive();
            assert!(start.elapsed() < DEADLINE, "no datagram from the link");
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Steps the loop at `now` until `done` holds on it, or DEADLINE.
    fn step_until(link: &mut LinkLoop, now: f64, what: &str, done: impl Fn(&Link) -> bool) {
        let start = Instant::now();
        loop {
            link.step(now, false);
            if done(&link.link) {
                return;
            }
            assert!(start.elapsed() < DEADLINE, "timed out waiting for {what}");
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Steps the loop at `now` for 300 ms of wall-clock time: what a frame the receive
    /// path drops looks like is nothing happening (the positive controls that follow
    /// show a taken frame arrives well within it).
    fn step_a_while(link: &mut LinkLoop, now: f64) {
        let start = Instant::now();
        while start.elapsed() < Duration::from_millis(300) {
            link.step(now, false);
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn signing(accept_unsigned: bool) -> Option<Signing> {
        Some(Signing {
            key: connection::SigningKey(KEY),
            link_id: 0,
            accept_unsigned,
        })
    }

    #[test]
    fn the_receive_path_takes_only_frames_signed_with_our_key() {
        let mut peer = Peer::new();
        let (mut link, t0) = start(&peer, "sigreq", signing(false));
        meet(&mut link, &mut peer, t0);
        // Unsigned, then signed with another key: dropped by the receive path's decoder.
        peer.send(1, None, &guided_heartbeat());
        peer.send(1, Some([0x33; 32]), &guided_heartbeat());
        step_a_while(&mut link, t0);
        assert_eq!(
            link.link.state.heartbeat_s, None,
            "a frame without our signature was taken"
        );
        assert_eq!(link.link.counters.frames.load(Ordering::Relaxed), 0);
        // Positive control: the same heartbeat signed with the key is taken.
        peer.send(1, Some(KEY), &guided_heartbeat());
        step_until(&mut link, t0, "the signed heartbeat", |l| {
            l.state.heartbeat_s.is_some()
        });
        assert_eq!(
            link.link.state.custom_mode,
            CopterMode::Guided.custom_mode()
        );
        assert_eq!(link.link.counters.frames.load(Ordering::Relaxed), 1);
    }

    #[test]
    fn accept_unsigned_takes_unsigned_frames_beside_signed_ones() {
        let mut peer = Peer::new();
        let (mut link, t0) = start(&peer, "sigopt", signing(true));
        meet(&mut link, &mut peer, t0);
        peer.send(1, None, &guided_heartbeat());
        step_until(&mut link, t0, "the unsigned heartbeat", |l| {
            l.state.heartbeat_s.is_some()
        });
        peer.send(
            1,
            Some(KEY),
            &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                z: -10.0,
                ..Default::default()
            }),
        );
        step_until(&mut link, t0, "the signed position", |l| l.streams_received);
        // Outgoing frames stay signed (incompat_flags bit 0) with the option.
        link.step(t0 + 1.0, false);
        std::thread::sleep(Duration::from_millis(20));
        let mut buf = [0u8; 512];
        let mut signed = 0;
        while let Ok((n, _)) = peer.socket.recv_from(&mut buf) {
            assert!(
                n > 10 && buf[0] == 0xFD && buf[2] & 1 == 1,
                "an unsigned frame went out"
            );
            signed += 1;
        }
        assert!(signed > 0);
    }

    #[test]
    fn frames_from_another_system_are_dropped_and_counted() {
        let mut peer = Peer::new();
        let (mut link, t0) = start(&peer, "sysid", None);
        meet(&mut link, &mut peer, t0);
        peer.send(2, None, &guided_heartbeat());
        step_until(&mut link, t0, "the frame of system 2", |l| {
            l.wrong_system == 1
        });
        assert_eq!(
            link.link.state.heartbeat_s, None,
            "system 2's heartbeat was applied"
        );
        // Published in rx_errors.
        link.step(t0 + 0.1, false);
        assert!(link.link.out.rx_errors >= 1, "{:?}", link.link.out);
        // Positive control: system 1's heartbeat is applied.
        peer.send(1, None, &guided_heartbeat());
        step_until(&mut link, t0 + 0.1, "system 1's heartbeat", |l| {
            l.state.heartbeat_s.is_some()
        });
        assert_eq!(link.link.wrong_system, 1);
    }

    fn heartbeat_of(mavtype: MavType, autopilot: MavAutopilot, mode: CopterMode) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: mode.custom_mode(),
            mavtype,
            autopilot,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    #[test]
    fn only_the_autopilot_component_is_the_vehicle_and_commands_stay_addressed_to_it() {
        let mut peer = Peer::new();
        let (mut link, t0) = start(&peer, "compid", None);
        meet(&mut link, &mut peer, t0);
        peer.send(1, None, &guided_heartbeat());
        step_until(&mut link, t0, "the autopilot's heartbeat", |l| {
            l.state.heartbeat_s.is_some()
        });
        // Component 1 with another identity (a GCS or a second autopilot program
        // misconfigured onto the same ids) is not the identified autopilot either.
        peer.send(
            1,
            None,
            &heartbeat_of(
                MavType::MAV_TYPE_GCS,
                MavAutopilot::MAV_AUTOPILOT_INVALID,
                CopterMode::Loiter,
            ),
        );
        step_until(&mut link, t0, "the impostor's heartbeat counted", |l| {
            l.wrong_component == 1
        });
        // Then a MAVLink gimbal of the same system (component 154, custom_mode 0 = STABILIZE):
        // not the vehicle's mode, and not whom commands go to.
        peer.send_as(
            1,
            154,
            None,
            &heartbeat_of(
                MavType::MAV_TYPE_GIMBAL,
                MavAutopilot::MAV_AUTOPILOT_INVALID,
                CopterMode::Stabilize,
            ),
        );
        step_until(&mut link, t0, "the gimbal's heartbeat counted", |l| {
            l.wrong_component == 2
        });
        assert_eq!(
            link.link.state.custom_mode,
            CopterMode::Guided.custom_mode(),
            "another component's heartbeat changed the vehicle's mode"
        );
        assert_eq!(
            link.link.autopilot_identity,
            Some((
                MavType::MAV_TYPE_QUADROTOR,
                MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
            ))
        );
        // Telemetry of another component (a gimbal's position-like message) is not the
        // vehicle's either.
        peer.send_as(
            1,
            154,
            None,
            &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                z: -50.0,
                ..Default::default()
            }),
        );
        step_until(&mut link, t0, "the gimbal's position counted", |l| {
            l.wrong_component == 3
        });
        assert!(
            !link.link.streams_received,
            "another component's LOCAL_POSITION_NED was taken"
        );
        // A command goes to component 1.
        peer.receive();
        let node = bus::node().unwrap();
        let commands = bus::link_command_service(&node, &link.link.config.instance)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        commands
            .send_copy(LinkCommand::new(3, CommandKind::Arm))
            .unwrap();
        let start = Instant::now();
        let arm = loop {
            link.step(t0 + 0.1, false);
            if let Some(c) = peer.receive().into_iter().find_map(|m| match m {
                MavMessage::COMMAND_LONG(c)
                    if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM =>
                {
                    Some(c)
                }
                _ => None,
            }) {
                break c;
            }
            assert!(start.elapsed() < DEADLINE, "no arm command went out");
            std::thread::sleep(Duration::from_millis(2));
        };
        assert_eq!((arm.target_system, arm.target_component), (1, 1));
        // Published in rx_errors.
        link.step(t0 + 0.2, false);
        assert!(link.link.out.rx_errors >= 2, "{:?}", link.link.out);
    }

    /// A COMMAND_ACK frame with its MAVLink 2 extension fields (target_system,
    /// target_component), which rust-mavlink's COMMAND_ACK_DATA does not carry without
    /// `mav2-message-extensions`: serialised by hand.
    fn ack_frame(command: MavCmd, seq: u8, target: (u8, u8)) -> Vec<u8> {
        use mavlink::MessageData;
        let c = command as u16;
        let payload = [
            c as u8,
            (c >> 8) as u8,
            mavlink::dialects::ardupilotmega::MavResult::MAV_RESULT_ACCEPTED as u8,
            0,
            0,
            0,
            0,
            0,
            target.0,
            target.1,
        ];
        let mut f = vec![0xFD, payload.len() as u8, 0, 0, seq, 1, 1, 77, 0, 0];
        f.extend_from_slice(&payload);
        let crc = mavlink::calculate_crc(
            &f[1..],
            mavlink::dialects::ardupilotmega::COMMAND_ACK_DATA::EXTRA_CRC,
        );
        f.extend_from_slice(&crc.to_le_bytes());
        f
    }

    #[test]
    fn an_ack_addressed_to_another_component_does_not_finish_our_command() {
        let mut peer = Peer::new();
        let (mut link, t0) = start(&peer, "acktarget", None);
        meet(&mut link, &mut peer, t0);
        peer.send(1, None, &guided_heartbeat());
        step_until(&mut link, t0, "the heartbeat", |l| {
            l.state.heartbeat_s.is_some()
        });
        let node = bus::node().unwrap();
        let commands = bus::link_command_service(&node, &link.link.config.instance)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        commands
            .send_copy(LinkCommand::new(4, CommandKind::Arm))
            .unwrap();
        link.step(t0 + 0.1, false);
        assert_eq!(link.link.commands.in_flight(), 1);
        let to = peer.link.unwrap();
        // ArduPilot answers each sender's command to that sender: this ACK is for the
        // GCS's (255, 190) ARM, not ours.
        let gcs = ack_frame(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1, (255, 190));
        peer.socket.send_to(&gcs, to).unwrap();
        step_until(&mut link, t0 + 0.1, "the GCS's ACK counted", |l| {
            l.foreign_acks == 1
        });
        assert_eq!(
            link.link.commands.in_flight(),
            1,
            "another component's ACK finished our command"
        );
        assert_eq!(
            link.link.out.command(4).map(|r| r.outcome),
            Some(CommandOutcome::Pending as u32)
        );
        // Positive control: the ACK addressed to us (1, 191) finishes it.
        let ours = ack_frame(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 2, (1, 191));
        peer.socket.send_to(&ours, to).unwrap();
        step_until(&mut link, t0 + 0.1, "our ACK", |l| {
            l.commands.in_flight() == 0
        });
        assert_eq!(
            link.link.out.command(4).map(|r| r.outcome),
            Some(CommandOutcome::Accepted as u32)
        );
    }

    /// The SET_MESSAGE_INTERVAL requests in `msgs`: (message id, interval µs).
    fn interval_requests(msgs: &[MavMessage]) -> Vec<(u32, f32)> {
        msgs.iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_LONG(c)
                    if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL =>
                {
                    Some((c.param1 as u32, c.param2))
                }
                _ => None,
            })
            .collect()
    }

    #[test]
    fn streams_are_requested_again_at_once_after_a_link_recovery() {
        // docs/link.md, "What it sends": the streams are re-requested every 30 s once
        // LOCAL_POSITION_NED flows "and after a link recovery" (an autopilot that rebooted
        // forgot them), not only at the next 30 s mark. On the test's clock.
        use crate::msg::LinkStatus;
        let mut peer = Peer::new();
        let (mut link, t0) = start(&peer, "streamsback", None);
        meet(&mut link, &mut peer, t0);
        peer.send(1, None, &guided_heartbeat());
        step_until(&mut link, t0, "the heartbeat", |l| {
            l.state.heartbeat_s.is_some()
        });
        peer.send(
            1,
            None,
            &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA::default()),
        );
        step_until(&mut link, t0, "the position", |l| l.streams_received);
        let first = interval_requests(&peer.receive()).len();
        assert_eq!(first, 12, "the first batch, at the first heartbeat");
        // Heartbeats every second for 5 s: no batch (the next is due 30 s after the first).
        let mut now = t0;
        for _ in 0..5 {
            now += 1.0;
            peer.send(1, None, &guided_heartbeat());
            step_until(&mut link, now, "a heartbeat", |l| {
                l.state.heartbeat_s == Some(now)
            });
            assert_eq!(interval_requests(&peer.receive()), vec![], "at {now} s");
        }
        // 3 s of silence: the link is lost (2 s limit); still no batch.
        now += 3.0;
        link.step(now, false);
        assert_eq!(link.link.safety.link(), LinkStatus::LinkLost);
        assert_eq!(link.link.out.link_losses, 1);
        assert_eq!(interval_requests(&peer.receive()), vec![]);
        // The heartbeat comes back 8 s after the first batch: all twelve are asked for
        // again in the step that takes it.
        now += 0.1;
        peer.send(1, None, &guided_heartbeat());
        step_until(&mut link, now, "the heartbeat after the loss", |l| {
            l.state.heartbeat_s == Some(now)
        });
        assert_eq!(link.link.safety.link(), LinkStatus::Connected);
        let mut again = interval_requests(&peer.receive());
        again.sort_by_key(|e| e.0);
        let ids: Vec<u32> = again.iter().map(|e| e.0).collect();
        assert_eq!(
            ids,
            [0, 1, 24, 30, 32, 33, 85, 147, 158, 193, 242, 245],
            "requests after the recovery: {again:?}"
        );
        // And the next batch is 30 s after that one, not after the first (each step
        // takes its heartbeat: no second loss).
        for _ in 0..295 {
            now += 0.1;
            peer.send(1, None, &guided_heartbeat());
            step_until(&mut link, now, "a heartbeat", |l| {
                l.state.heartbeat_s == Some(now)
            });
            if !interval_requests(&peer.receive()).is_empty() {
                panic!("a batch {:.1} s after the recovery's", now - (t0 + 8.1));
            }
        }
    }

    #[test]
    fn streams_are_requested_every_2_s_until_position_flows_then_every_30_s() {
        // docs/link.md, "What it sends": these twelve messages at these intervals, µs.
        let mut expected: Vec<(u32, f32)> = vec![
            (0, 1e6),
            (33, 4e4),
            (32, 4e4),
            (30, 4e4),
            (1, 5e5),
            (147, 1e6),
            (24, 2e5),
            (242, 1e6),
            (193, 5e5),
            (245, 5e5),
            (85, 2e5),
            (158, 5e5),
        ];
        expected.sort_by_key(|e| e.0);
        let mut peer = Peer::new();
        let (mut link, t0) = start(&peer, "streams", None);
        meet(&mut link, &mut peer, t0);
        // Nothing is requested before the autopilot's first heartbeat.
        for _ in 0..5 {
            link.step(t0 + 0.5, false);
        }
        assert!(interval_requests(&peer.receive()).is_empty());
        peer.send(1, None, &guided_heartbeat());
        step_until(&mut link, t0 + 0.5, "the heartbeat", |l| {
            l.state.heartbeat_s.is_some()
        });
        // The loop's clock from here on is the test's: 0.1 s per step.
        let mut batches: Vec<f64> = vec![];
        let mut record = |link: &mut LinkLoop, peer: &mut Peer, now: f64| {
            link.step(now, false);
            let mut got = interval_requests(&peer.receive());
            if !got.is_empty() {
                got.sort_by_key(|e| e.0);
                assert_eq!(got, expected, "a batch of requests at {:.1} s", now - t0);
                batches.push(now - t0);
            }
        };
        let mut now = t0 + 0.5;
        // The heartbeat's step above sent the first batch; drain it.
        assert_eq!(interval_requests(&peer.receive()).len(), expected.len());
        // Three more batches 2 s apart (a step later when the sum of 0.1 s steps rounds
        // below 2 s: 2.1 s apart at worst).
        while now < t0 + 6.85 {
            now += 0.1;
            record(&mut link, &mut peer, now);
        }
        // LOCAL_POSITION_NED flows: the next batch only 30 s after the last one.
        peer.send(
            1,
            None,
            &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA::default()),
        );
        step_until(&mut link, now, "the position", |l| l.streams_received);
        while now < t0 + 40.0 {
            now += 0.1;
            record(&mut link, &mut peer, now);
        }
        // Steps are 0.1 s apart: a batch is due in the first step ≥ its time.
        let first = 0.5;
        let gaps: Vec<f64> = std::iter::once(first)
            .chain(batches.iter().copied())
            .collect::<Vec<_>>()
            .windows(2)
            .map(|w| w[1] - w[0])
            .collect();
        assert_eq!(gaps.len(), 4, "batches at {batches:?} s after the start");
        for (gap, want) in gaps.iter().zip([2.0, 2.0, 2.0, 30.0]) {
            assert!(
                *gap >= want - 1e-6 && *gap < want + 0.1 + 1e-6,
                "batches at {batches:?} s after the start (the first at {first} s)"
            );
        }
    }

    #[test]
    fn link_commands_are_refused_once_the_stop_is_requested() {
        let mut peer = Peer::new();
        let (mut link, t0) = start(&peer, "stopcmd", None);
        meet(&mut link, &mut peer, t0);
        let node = bus::node().unwrap();
        let commands = bus::link_command_service(&node, &link.link.config.instance)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        let mut arm = LinkCommand::new(7, CommandKind::Arm);
        commands.send_copy(arm).unwrap();
        link.step(t0 + 0.1, false);
        let before = link.link.out.command(7).expect("an outcome for id 7");
        assert_eq!(before.outcome, CommandOutcome::Pending as u32, "{before:?}");
        // SIGTERM came: the same command is refused, Stopping, and nothing is sent.
        peer.receive();
        arm.id = 8;
        commands.send_copy(arm).unwrap();
        link.step(t0 + 0.2, true);
        let after = link.link.out.command(8).expect("an outcome for id 8");
        assert_eq!(after.outcome, CommandOutcome::Refused as u32, "{after:?}");
        assert_eq!(after.refusal, RefusalReason::Stopping as u32, "{after:?}");
        assert!(
            !peer.receive().iter().any(|m| matches!(
                m,
                MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
            )),
            "an arm command went out after the stop"
        );
    }
}

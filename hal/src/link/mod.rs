//! `flightd link`: owns the connection to the autopilot and is the last line of safety.
//!
//! Two threads, no locks shared with anything outside this process:
//! - the **receive thread** blocks on the MAVLink connection and hands decoded frames to
//!   the main loop through a bounded, pre-allocated channel (re-opening serial/TCP
//!   transports that vanish);
//! - the **main loop** polls the iceoryx2 setpoint and command subscribers, applies
//!   telemetry, steps the [`safety`] state machine and writes MAVLink. Its setpoint path
//!   (receive → encode → send) does not allocate, does not take a lock another thread holds
//!   for long, and does no blocking I/O other than the datagram `send` itself.

pub mod bus;
pub mod commands;
pub mod connection;
pub mod inbound;
pub mod safety;
pub mod setpoint_writer;
pub mod vehicle_state;

use crate::frames::CopterMode;
use crate::msg::{
    CommandKind, CommandOutcome, LINK_COMMAND_VERSION, LinkCommand, Setpoint, VehicleStateMsg,
    monotonic_now_ns, setpoint_flags,
};
use commands::{CommandConfig, CommandRequest, Commands, Finished};
use connection::{ConnectionError, Endpoint, SharedConnection, Signing};
use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState,
    MavType,
};
use mavlink::error::MessageReadError;
use nalgebra::Vector3;
use safety::{Safety, SafetyConfig, SafetyInputs, SetpointAction, StopStatus};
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
    /// Command retries.
    pub commands: CommandConfig,
    /// Vehicle-state publication rate, Hz. Default 25 (≥ 20 required).
    pub state_rate_hz: f64,
    /// Optional probe of the setpoint path (receive → datagram sent), for benchmarks.
    pub latency: Option<Arc<LatencyRecorder>>,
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
            commands: CommandConfig::default(),
            state_rate_hz: 25.0,
            latency: None,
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
pub const STREAMS: [(u32, f64); 9] = [
    (0, 1.0),   // HEARTBEAT (the autopilot sends it anyway)
    (33, 0.04), // GLOBAL_POSITION_INT, 25 Hz
    (32, 0.04), // LOCAL_POSITION_NED, 25 Hz
    (30, 0.04), // ATTITUDE, 25 Hz
    (1, 0.5),   // SYS_STATUS, 2 Hz
    (147, 1.0), // BATTERY_STATUS, 1 Hz
    (24, 0.2),  // GPS_RAW_INT, 5 Hz
    (242, 1.0), // HOME_POSITION, 1 Hz
    (193, 0.5), // EKF_STATUS_REPORT, 2 Hz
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

type Frame = (MavHeader, MavMessage);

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

fn now_s() -> f64 {
    monotonic_now_ns() as f64 * 1e-9
}

type ConnSlot = Arc<RwLock<Option<Arc<SharedConnection>>>>;

fn receive_thread(
    endpoint: Endpoint,
    signing: Option<Signing>,
    slot: ConnSlot,
    tx: SyncSender<Frame>,
    counters: Arc<RxCounters>,
    stop: Arc<AtomicBool>,
) {
    let mut log = LogLimit::new(5.0);
    while !stop.load(Ordering::Relaxed) {
        let conn = slot.read().map(|g| g.clone()).unwrap_or(None);
        let Some(conn) = conn else {
            match connection::open(&endpoint, signing.as_ref()) {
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
        match conn.recv() {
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
    out: VehicleStateMsg,
    latest: Option<Setpoint>,
    hold_position: Vector3<f64>,
    hold_yaw: f64,
    start_s: f64,
    tx_errors: u64,
    tx_log: LogLimit,
    sp_log: LogLimit,
    wrong_system: u64,
    streams_requested_s: f64,
    streams_received: bool,
    origin_requested_s: f64,
    origin_changed: bool,
}

impl Link {
    fn time_boot_ms(&self, now: f64) -> u32 {
        ((now - self.start_s) * 1e3) as u32
    }

    fn send(&mut self, now: f64, msg: &MavMessage) -> bool {
        let conn = match self.slot.read() {
            Ok(g) => g.clone(),
            Err(_) => None,
        };
        let Some(conn) = conn else { return false };
        match conn.send(&self.header, msg) {
            Ok(_) => true,
            Err(e) => {
                self.tx_errors += 1;
                if let Some(n) = self.tx_log.allow(now) {
                    tracing::warn!(error = %e, suppressed = n, "MAVLink send failed");
                }
                false
            }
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

    fn report(&mut self, f: Finished) {
        if f.id != 0 {
            self.out.last_command_id = f.id;
            self.out.last_command_outcome = f.outcome as u32;
        }
        tracing::info!(id = f.id, request = ?f.request, outcome = ?f.outcome, result = ?f.result, "command finished");
    }

    fn start_command(&mut self, now: f64, id: u64, req: CommandRequest) {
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
                if id != 0 {
                    self.out.last_command_id = id;
                    self.out.last_command_outcome = CommandOutcome::Pending as u32;
                }
                self.send_command(now, &packet);
            }
            Err(refusal) => {
                tracing::warn!(id, request = ?req, %refusal, "command refused");
                if id != 0 {
                    self.refuse(id);
                }
            }
        }
    }

    fn on_frame(&mut self, now: f64, header: MavHeader, msg: &MavMessage) {
        if header.system_id != u32::from(self.config.target_system) {
            self.wrong_system += 1;
            return;
        }
        if let MavMessage::COMMAND_ACK(ack) = msg {
            if let Some(f) = self.commands.on_ack(now, ack) {
                self.report(f);
            }
            return;
        }
        let applied = self.state.apply(now, msg);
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
        if applied == Applied::Heartbeat && header.component_id != self.target_component {
            self.target_component = header.component_id;
            self.commands
                .set_target(self.config.target_system, header.component_id);
            self.writer
                .set_target(self.config.target_system, header.component_id);
        }
        if matches!(msg, MavMessage::LOCAL_POSITION_NED(_)) {
            self.streams_received = true;
        }
    }

    /// Publishes that the daemon's command `id` was refused.
    fn refuse(&mut self, id: u64) {
        self.out.last_command_id = id;
        self.out.last_command_outcome = CommandOutcome::Refused as u32;
    }

    /// A command from the daemon. Once `stopping`, every one is refused: a mode command
    /// would replace our BRAKE or LOITER (the same MAV_CMD).
    fn on_link_command(&mut self, now: f64, c: &LinkCommand, stopping: bool) {
        if c.version != LINK_COMMAND_VERSION {
            tracing::warn!(
                version = c.version,
                "link command of another version ignored"
            );
            return;
        }
        if stopping {
            tracing::warn!(id = c.id, kind = c.kind, "link command refused: stopping");
            self.refuse(c.id);
            return;
        }
        let req = match CommandKind::from_u32(c.kind) {
            Some(CommandKind::SetMode) => match CopterMode::from_custom_mode(c.custom_mode) {
                Some(m) => CommandRequest::SetMode(m),
                None => return self.refuse(c.id),
            },
            Some(CommandKind::Arm) => CommandRequest::Arm,
            Some(CommandKind::Disarm) => CommandRequest::Disarm,
            Some(CommandKind::Takeoff) => CommandRequest::Takeoff {
                altitude_m: c.altitude_m,
            },
            None => return self.refuse(c.id),
        };
        self.start_command(now, c.id, req);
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
                }
            }
            Err(e) => {
                if let Some(n) = self.sp_log.allow(now) {
                    tracing::warn!(error = %e, suppressed = n, seq = sp.seq, "setpoint not sent");
                }
                return;
            }
        }
        if sp.has(setpoint_flags::LOOK_AT_VALID) {
            let vehicle = self.state.position_enu_m;
            if let Ok(Some(m)) = self.writer.gimbal(now, sp, &frames, &vehicle) {
                self.send(now, &m);
            }
        }
        if sp.has(setpoint_flags::CAMERA_TRIGGER) && !hold {
            let m = self.writer.camera_trigger();
            self.send(now, &m);
        }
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
                self.send(now, &m);
            }
            Err(e) => {
                if let Some(n) = self.sp_log.allow(now) {
                    tracing::warn!(error = %e, suppressed = n, "hold target not sent");
                }
            }
        }
    }

    fn fill_out(&mut self, now: f64) {
        self.state.fill(now, &mut self.out);
        self.out.stamp_ns = monotonic_now_ns();
        self.out.seq += 1;
        self.out.link_status = self.safety.link() as u32;
        self.out.safety_state = self.safety.state() as u32;
        self.out.rx_frames = self.counters.frames.load(Ordering::Relaxed);
        self.out.rx_errors = self.counters.errors.load(Ordering::Relaxed) + self.wrong_system;
        if let Some(sp) = &self.latest {
            self.out.last_setpoint_seq = sp.seq;
            self.out.setpoint_age_s =
                (monotonic_now_ns().saturating_sub(sp.stamp_ns)) as f64 * 1e-9;
        }
    }
}

/// Runs the link until `stop` is set (by SIGTERM or SIGINT in `flightd link`). A vehicle
/// the link is flying is first brought to rest: a position hold where it is, BRAKE, then
/// LOITER, at most [`SafetyConfig::stop_max_s`] (see [`safety`]). Returns only on a
/// start-up failure or after the stop.
pub fn run(config: LinkConfig, stop: Arc<AtomicBool>) -> Result<(), LinkError> {
    if !(config.state_rate_hz >= 20.0 && config.state_rate_hz <= 1000.0) {
        return Err(LinkError::Config(format!(
            "vehicle-state rate {} Hz must be in 20..=1000",
            config.state_rate_hz
        )));
    }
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

    let conn = connection::open(&config.endpoint, config.signing.as_ref())?;
    let slot: ConnSlot = Arc::new(RwLock::new(Some(Arc::from(conn))));
    let counters = Arc::new(RxCounters::default());
    let (tx, rx): (SyncSender<Frame>, Receiver<Frame>) = sync_channel(1024);
    // The receive thread runs until the main loop ends, not until `stop`: acknowledgements
    // and telemetry are still needed while the vehicle is brought to rest.
    let rx_stop = Arc::new(AtomicBool::new(false));
    {
        let (endpoint, signing, slot, counters, stop) = (
            config.endpoint.clone(),
            config.signing.clone(),
            slot.clone(),
            counters.clone(),
            rx_stop.clone(),
        );
        std::thread::Builder::new()
            .name("link-rx".into())
            .spawn(move || receive_thread(endpoint, signing, slot, tx, counters, stop))
            .map_err(|e| LinkError::Config(format!("cannot start the receive thread: {e}")))?;
    }
    tracing::info!(address = %config.endpoint.address(), instance = %config.instance, sysid = config.sysid, compid = config.compid, "flightd link running");

    let start = now_s();
    let mut link = Link {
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
        out: VehicleStateMsg::unknown(),
        latest: None,
        hold_position: Vector3::zeros(),
        hold_yaw: 0.0,
        start_s: start,
        tx_errors: 0,
        tx_log: LogLimit::new(5.0),
        sp_log: LogLimit::new(5.0),
        wrong_system: 0,
        streams_requested_s: f64::NEG_INFINITY,
        streams_received: false,
        origin_requested_s: f64::NEG_INFINITY,
        origin_changed: false,
        slot,
        counters,
        config,
    };

    let state_period = 1.0 / link.config.state_rate_hz;
    let mut next_heartbeat = start;
    let mut next_state = start;
    let mut invalid_setpoints = 0u64;

    loop {
        let now = now_s();
        let stop_requested = stop.load(Ordering::Relaxed);

        // 1. Telemetry and acknowledgements.
        while let Ok((h, m)) = rx.try_recv() {
            link.on_frame(now, h, &m);
        }

        // 2. Setpoints: keep the newest valid one.
        let mut new_setpoint = false;
        let mut received_ns = 0;
        loop {
            match sp_sub.receive() {
                Ok(Some(sample)) => {
                    received_ns = monotonic_now_ns();
                    let sp = *sample.payload();
                    match sp.validate() {
                        Ok(()) => {
                            if link
                                .latest
                                .is_none_or(|l| sp.seq > l.seq || sp.stamp_ns > l.stamp_ns)
                            {
                                link.latest = Some(sp);
                                new_setpoint = true;
                            }
                        }
                        Err(e) => {
                            invalid_setpoints += 1;
                            if let Some(n) = link.sp_log.allow(now) {
                                tracing::warn!(error = %e, total = invalid_setpoints, suppressed = n, "setpoint rejected");
                            }
                        }
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    if let Some(n) = link.sp_log.allow(now) {
                        tracing::warn!(error = ?e, suppressed = n, "setpoint receive failed");
                    }
                    break;
                }
            }
        }

        // 3. Commands from the daemon.
        while let Ok(Some(sample)) = cmd_sub.receive() {
            let c = *sample.payload();
            link.on_link_command(now, &c, stop_requested);
        }

        // 4. Safety.
        let now_ns = monotonic_now_ns();
        let inputs = SafetyInputs {
            now_s: now,
            setpoint_age_s: link
                .latest
                .map(|sp| now_ns.saturating_sub(sp.stamp_ns) as f64 * 1e-9),
            new_setpoint,
            setpoint_hold: link.latest.is_some_and(|sp| sp.has(setpoint_flags::HOLD)),
            mode: link.state.mode(),
            heartbeat_age_s: link.state.heartbeat_age_s(now),
            speed_mps: link.state.velocity_enu_mps.norm(),
            stop_requested,
            frame_ready: link.writer.ready(&link.frames()).is_ok(),
            frame_changed: std::mem::take(&mut link.origin_changed),
        };
        let o = link.safety.step(&inputs);
        match o.setpoint {
            SetpointAction::None => {}
            SetpointAction::Forward => {
                if let Some(sp) = link.latest {
                    link.forward(now, &sp, false);
                    if let Some(probe) = &link.config.latency {
                        probe.record(monotonic_now_ns().saturating_sub(received_ns));
                    }
                }
            }
            SetpointAction::HoldAtSetpoint => {
                if let Some(sp) = link.latest {
                    link.forward(now, &sp, true);
                }
            }
            SetpointAction::HoldHere => {
                link.hold_position = link.state.position_enu_m;
                link.hold_yaw = link.state.attitude_rpy_rad[2];
                link.hold(now);
            }
            SetpointAction::HoldResend => link.hold(now),
        }
        if let Some(mode) = o.command_mode {
            link.start_command(now, 0, CommandRequest::SetMode(mode));
        }
        let ev = o.events;
        if ev.stop_requested {
            tracing::info!(safety = ?o.state, "stop requested");
        }
        if ev.stale_hold {
            link.out.stale_holds += 1;
            let p = link.hold_position;
            tracing::warn!(
                x = p.x,
                y = p.y,
                z = p.z,
                "setpoints stale: holding at the current position"
            );
        }
        if ev.frame_hold {
            link.out.stale_holds += 1;
            tracing::warn!("EKF origin changed while flying: holding at the current position");
        }
        if ev.pilot_override {
            link.out.pilot_overrides += 1;
            tracing::warn!(mode = ?link.state.mode(), "pilot override: setpoints stopped");
        }
        if ev.brake {
            link.out.brakes += 1;
            if ev.stop_brake {
                tracing::warn!("stop requested while flying: holding here, BRAKE");
            } else {
                tracing::warn!("no setpoint for 1 s: BRAKE");
            }
        }
        if ev.loiter {
            tracing::warn!("braked: LOITER");
        }
        if ev.link_lost {
            link.out.link_losses += 1;
            tracing::error!("autopilot heartbeat lost for 2 s: link lost, retrying");
        }
        if ev.link_recovered {
            tracing::info!("autopilot heartbeat back: link recovered");
            link.request_streams(now);
        }

        // 5. Retries.
        {
            let mut resend = [const { None }; commands::MAX_IN_FLIGHT];
            let mut done = [None; commands::MAX_IN_FLIGHT];
            let (mut nr, mut nd) = (0, 0);
            link.commands.poll(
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
                link.send_command(now, &p);
            }
            for f in done.into_iter().flatten() {
                link.report(f);
            }
        }

        // 6. Heartbeat at 1 Hz; stream requests until telemetry flows.
        if now >= next_heartbeat {
            next_heartbeat += 1.0;
            if next_heartbeat < now {
                next_heartbeat = now + 1.0;
            }
            let hb = MavMessage::HEARTBEAT(our_heartbeat());
            link.send(now, &hb);
        }
        let streams_due = if link.streams_received { 30.0 } else { 2.0 };
        if link.state.heartbeat_s.is_some() && now - link.streams_requested_s >= streams_due {
            link.request_streams(now);
        }
        link.request_origin(now);

        // 7. Vehicle state at ≥ 20 Hz.
        if now >= next_state {
            next_state += state_period;
            if next_state < now {
                next_state = now + state_period;
            }
            link.fill_out(now);
            if let Err(e) = vs_pub.send_copy(link.out)
                && let Some(n) = link.tx_log.allow(now)
            {
                tracing::warn!(error = ?e, suppressed = n, "vehicle-state publish failed");
            }
        }

        // 8. Exit once stopped and safe (with the last mode command answered).
        match o.stop {
            StopStatus::Running | StopStatus::Stopping => {}
            StopStatus::Safe if link.commands.in_flight() > 0 => {}
            StopStatus::Safe => {
                tracing::info!(safety = ?link.safety.state(), "stopped");
                break;
            }
            StopStatus::GaveUp => {
                tracing::error!(
                    safety = ?link.safety.state(),
                    commands_in_flight = link.commands.in_flight(),
                    "stopped without BRAKE/LOITER confirmed; the last hold target stands"
                );
                break;
            }
        }

        // The safety state machine also runs on a clock: wake at least every 0.5 ms.
        std::thread::sleep(Duration::from_micros(500));
    }
    rx_stop.store(true, Ordering::Relaxed);
    Ok(())
}

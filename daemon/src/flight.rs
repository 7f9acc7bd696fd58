//! Flights: the preflight checks, take-off, the transit, the plan, the end, and what ends a
//! flight early (a pilot taking over, the operator, a failsafe).
//!
//! One flight at a time. [`Flights::start`] runs the preflight on a thread of the flight
//! and returns its refusals (nothing moves then) or the flight's first status. The flight
//! thread then sequences the link (`docs/link.md`, "A flight, step by step"): GUIDED, arm
//! and take off when on the ground; the transit, planned from where the vehicle hovers to
//! the plan's first pose and checked like any plan; engage a link session and start the
//! follower on the legs [transit, plan]; watch the link at 20 Hz; at the end release the
//! session and do the configured end. Its status, phase by phase, is in `/status` and on
//! the SSE stream (`docs/flight.md`).

use crate::config::{FailsafeAction, FlightConfig, FlightEnd};
use crate::follower::{FollowerState, Leg, Target};
use crate::follower_thread::{FollowerSettings, FollowerShared, FollowerSnapshot, FollowerThread};
use crate::link_port::{CommandEnd, LinkPort, command};
use crate::safety_listener::SafetyListener;
use crate::stop_line::StopLine;
use hal::msg::{
    CommandKind, GeoOrigin, LinkStatus, ReleaseEnd, SafetyState, VehicleStateMsg, failsafe_flags,
};
use nalgebra::Vector3;
use planner_core::airspace::{self, Airspace, AirspaceReport};
use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{self, FeasibilitySettings};
use planner_core::flight_path::FlightPath;
use planner_core::geo::{Geodetic, LocalFrame};
use planner_core::trajectory::Trajectory;
use planner_core::transit::{Transit, TransitSettings};
use planner_core::vehicle::Vehicle;
use serde::{Deserialize, Serialize};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;

/// ArduCopter's GUIDED, RTL and LAND mode numbers.
const GUIDED: u32 = 4;
const RTL: u32 = 6;
const LAND: u32 = 9;
/// A vehicle state older than this during a flight means the link process is gone; the
/// flight ends (the link, if alive, holds the vehicle by its own rules), s.
const LINK_SILENT_S: f64 = 1.0;
/// The link must be streaming the follower's setpoints this long after it starts, s.
const STREAMING_WITHIN_S: f64 = 1.0;
/// Why the flight holds while the full stop is latched.
const LATCHED: &str = "full stop latched (safety channel): holding on the path until RESUME (`flightd resume`) or an abort";

/// What to fly.
#[derive(Clone, Debug)]
pub struct FlightRequest {
    /// Plan id.
    pub plan_id: String,
    /// Mission name.
    pub mission: String,
    /// `shot` or `scan`.
    pub kind: &'static str,
    /// Whether the plan report says the vehicle can fly it (every vehicle and airspace limit
    /// holds; the framing aside).
    pub feasible: bool,
    /// The plan's framing warning, when its camera would look past the gimbal's range
    /// somewhere (`None`: the framing holds).
    pub framing: Option<FramingWarning>,
    /// The operator accepts the framing warning (`accept_framing_warning` of the start
    /// request): without it a plan with one is refused (check `framing`).
    pub accept_framing_warning: bool,
    /// The path of the plan.
    pub path: FlightPath,
    /// The vehicle the plan was made for.
    pub vehicle: Vehicle,
    /// Where the mission may fly (checked again against the real home before flying).
    pub airspace: Airspace,
}

/// A plan's framing warning, summed from its report's `framing` (`docs/plan-report.md`):
/// where the camera would look past the gimbal's pitch range, the plan is flown with the
/// gimbal held at its stop.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FramingWarning {
    /// Intervals where the gimbal is held at its stop.
    pub intervals: usize,
    /// Their total time, s.
    pub held_s: f64,
    /// The largest angle between the look the shot wants and the look flown, deg.
    pub off_max_deg: f64,
}

impl FramingWarning {
    /// The warning of a plan report (the JSON of `flightd plan --json`): `None` when its
    /// `framing` is empty or absent (a scan's report, whose looks are kept in the gimbal's
    /// range by the planner).
    pub fn of_report(report: &serde_json::Value) -> Option<FramingWarning> {
        let framing = report.get("framing")?.as_array()?;
        if framing.is_empty() {
            return None;
        }
        let num = |f: &serde_json::Value, k: &str| f.get(k).and_then(serde_json::Value::as_f64);
        Some(FramingWarning {
            intervals: framing.len(),
            held_s: framing.iter().filter_map(|f| num(f, "held_s")).sum(),
            off_max_deg: framing
                .iter()
                .filter_map(|f| num(f, "off_max_deg"))
                .fold(0.0, f64::max),
        })
    }
}

/// Where the flight is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    /// Checking.
    Preflight,
    /// GUIDED, arm, take off.
    Takeoff,
    /// Flying to the plan's first pose.
    Transit,
    /// Flying a shot.
    Shot,
    /// Flying a scan.
    Scan,
    /// Releasing the session and doing the configured end.
    End,
    /// Ended: the plan was flown.
    Completed,
    /// Ended: stopped along the path (operator stop or a failsafe) and released.
    Stopped,
    /// Ended early: the pilot took over, the operator aborted, or something failed.
    Aborted,
    /// The preflight refused it; nothing moved.
    Refused,
}

impl Phase {
    fn ended(self) -> bool {
        matches!(
            self,
            Phase::Completed | Phase::Stopped | Phase::Aborted | Phase::Refused
        )
    }
}

/// One preflight check that failed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Refusal {
    /// Which check: `plan`, `framing`, `link`, `gps`, `ekf-origin`, `home`, `battery`,
    /// `first-pose`, `floor`, `mode`, `ramps`, `flight`.
    pub check: &'static str,
    /// Why, with the numbers.
    pub reason: String,
}

/// A phase flown.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PhaseRecord {
    /// Its name.
    pub name: Phase,
    /// When it started, s after the flight started.
    pub start_s: f64,
    /// How long it lasted, s (so far, while it runs).
    pub duration_s: f64,
}

/// Images of a flight.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Images {
    /// Planned.
    pub planned: usize,
    /// Capture commands the link sent.
    pub requested: u64,
    /// Acknowledged by the autopilot.
    pub acknowledged: u64,
    /// Refused or unanswered.
    pub failed: u64,
}

/// A flight as `/status`, `GET /flight` and the SSE stream show it.
#[derive(Clone, Debug, Serialize)]
pub struct FlightStatus {
    /// Flight id (counts up from 1 in each daemon run).
    pub id: u64,
    /// The plan flown.
    pub plan_id: String,
    /// Mission name.
    pub mission: String,
    /// `shot` or `scan`.
    pub kind: &'static str,
    /// Where it is.
    pub phase: Phase,
    /// Why it ended as it did (refused, aborted, stopped), or what it is waiting for.
    pub reason: Option<String>,
    /// Preflight refusals.
    pub refusals: Vec<Refusal>,
    /// The phases so far.
    pub phases: Vec<PhaseRecord>,
    /// Link session id (0 before engaging).
    pub session_id: u64,
    /// The plan's duration, s.
    pub plan_duration_s: f64,
    /// The transit's duration (s) and length (m), once planned.
    pub transit_duration_s: Option<f64>,
    /// m.
    pub transit_length_m: Option<f64>,
    /// Fraction of the plan flown (0 to 1).
    pub progress: f64,
    /// The follower, while it runs and after.
    pub follower: Option<FollowerSnapshot>,
    /// Images.
    pub images: Images,
    /// Origin of the plan's positions (the mission's, or home when it has none).
    pub origin: Option<Geodetic>,
}

impl FlightStatus {
    fn new(id: u64, req: &FlightRequest) -> FlightStatus {
        FlightStatus {
            id,
            plan_id: req.plan_id.clone(),
            mission: req.mission.clone(),
            kind: req.kind,
            phase: Phase::Preflight,
            reason: None,
            refusals: Vec::new(),
            phases: vec![PhaseRecord {
                name: Phase::Preflight,
                start_s: 0.0,
                duration_s: 0.0,
            }],
            session_id: 0,
            plan_duration_s: req.path.duration_s(),
            transit_duration_s: None,
            transit_length_m: None,
            progress: 0.0,
            follower: None,
            images: Images {
                planned: req.path.triggers_s.len(),
                ..Images::default()
            },
            origin: req.path.origin,
        }
    }
}

/// An operator's command to a running flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlightCommand {
    /// Come to rest on the path and hold.
    Pause,
    /// Resume after a pause.
    Resume,
    /// Come to rest on the path, then release: the flight ends.
    Stop,
    /// End at once: the link brakes (BRAKE, then LOITER once stopped).
    Abort,
}

/// What the API and the flight thread share.
struct Shared {
    status: Mutex<FlightStatus>,
    commands: Mutex<mpsc::Sender<FlightCommand>>,
    started: Instant,
}

/// Settings of flights.
#[derive(Clone, Debug)]
pub struct FlightSettings {
    /// `[flight]`.
    pub flight: FlightConfig,
    /// The follower's.
    pub follower: FollowerSettings,
    /// The daemon's full-stop latch (the safety channel raises it).
    pub line: Arc<StopLine>,
    /// The safety listener, told when a flight is on (for its dead-man).
    pub safety: Option<Arc<SafetyListener>>,
}

/// The daemon's flights: at most one runs.
pub struct Flights {
    settings: FlightSettings,
    current: Mutex<Option<Arc<Shared>>>,
    next_id: std::sync::atomic::AtomicU64,
    events: broadcast::Sender<FlightStatus>,
}

/// Why a flight command was not taken.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    /// The preflight refused; nothing moved.
    #[error("preflight refused the flight: {}", .0.iter().map(|r| format!("{}: {}", r.check, r.reason)).collect::<Vec<_>>().join("; "))]
    Refused(Vec<Refusal>),
    /// No flight is running.
    #[error("no flight is running")]
    NoFlight,
    /// A resume while the full stop is latched: only the safety channel's RESUME lifts it.
    #[error("{LATCHED}")]
    Latched,
    /// The flight thread could not be started.
    #[error("{0}")]
    Internal(String),
}

impl Flights {
    /// The flights of a daemon.
    pub fn new(settings: FlightSettings) -> Flights {
        Flights {
            settings,
            current: Mutex::new(None),
            next_id: std::sync::atomic::AtomicU64::new(1),
            events: broadcast::channel(64).0,
        }
    }

    /// Flight status changes (phase changes and every second while flying).
    pub fn subscribe(&self) -> broadcast::Receiver<FlightStatus> {
        self.events.subscribe()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Option<Arc<Shared>>> {
        self.current.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The current (or last) flight.
    pub fn status(&self) -> Option<FlightStatus> {
        self.lock().as_ref().map(|s| {
            let mut st = lock(&s.status).clone();
            if let Some(last) = st.phases.last_mut()
                && !st.phase.ended()
            {
                last.duration_s = s.started.elapsed().as_secs_f64() - last.start_s;
            }
            st
        })
    }

    /// Starts flying `req` (blocking: the preflight waits up to 2 s for a fresh vehicle
    /// state; call it off the async workers). Refusals come back as
    /// [`FlightError::Refused`].
    pub fn start(&self, req: FlightRequest) -> Result<FlightStatus, FlightError> {
        let mut current = self.lock();
        if let Some(c) = current.as_ref() {
            let phase = lock(&c.status).phase;
            if !phase.ended() {
                return Err(FlightError::Refused(vec![Refusal {
                    check: "flight",
                    reason: format!("flight {} is in phase {phase:?}", lock(&c.status).id),
                }]));
            }
        }
        if self.settings.line.is_raised() {
            // The spec: a new start from the operator API lifts the latch.
            tracing::warn!("a new flight lifts the latched full stop");
            self.settings.line.clear();
        }
        let id = self
            .next_id
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let (tx, rx) = mpsc::channel();
        let shared = Arc::new(Shared {
            status: Mutex::new(FlightStatus::new(id, &req)),
            commands: Mutex::new(tx),
            started: Instant::now(),
        });
        let (ready_tx, ready_rx) = mpsc::sync_channel(1);
        {
            let shared = shared.clone();
            let settings = self.settings.clone();
            let events = self.events.clone();
            std::thread::Builder::new()
                .name(format!("flight-{id}"))
                .spawn(move || {
                    let mut f = FlightRun {
                        req,
                        settings,
                        shared,
                        events,
                        commands: rx,
                        paused: false,
                    };
                    f.run(ready_tx);
                })
                .map_err(|e| {
                    FlightError::Internal(format!("cannot start the flight thread: {e}"))
                })?;
        }
        *current = Some(shared.clone());
        drop(current);
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(lock(&shared.status).clone()),
            Ok(Err(refusals)) => Err(FlightError::Refused(refusals)),
            Err(_) => Err(FlightError::Internal(
                "the flight thread ended during the preflight".into(),
            )),
        }
    }

    /// The running flight's id and its follower's published setpoints while it flies
    /// (transit, shot or scan): for the watchdog, which wants the count to grow.
    pub fn flying_follower(&self) -> Option<(u64, u64)> {
        let current = self.lock();
        let st = lock(&current.as_ref()?.status);
        let flying = matches!(st.phase, Phase::Transit | Phase::Shot | Phase::Scan);
        let published = st.follower.as_ref()?.published;
        flying.then_some((st.id, published))
    }

    /// Sends an operator command to the running flight.
    pub fn command(&self, c: FlightCommand) -> Result<FlightStatus, FlightError> {
        let current = self.lock();
        let Some(s) = current.as_ref() else {
            return Err(FlightError::NoFlight);
        };
        if lock(&s.status).phase.ended() {
            return Err(FlightError::NoFlight);
        }
        if c == FlightCommand::Resume && self.settings.line.is_raised() {
            return Err(FlightError::Latched);
        }
        lock(&s.commands)
            .send(c)
            .map_err(|_| FlightError::NoFlight)?;
        Ok(lock(&s.status).clone())
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A transit planned and checked, and where the vehicle was when it was planned (ENU m).
struct PlannedTransit {
    transit: Transit,
    path: FlightPath,
    from: Vector3<f64>,
}

/// How the flying part ended.
enum Ending {
    /// Every leg flown.
    Finished,
    /// Stopped along the path (why), then do `then`.
    Stopped(String, FailsafeAction),
    /// Ended at once (why); `brake`: ask the link to brake (false when the pilot or the
    /// link already ended the session).
    Aborted(String, bool),
}

struct FlightRun {
    req: FlightRequest,
    settings: FlightSettings,
    shared: Arc<Shared>,
    events: broadcast::Sender<FlightStatus>,
    commands: mpsc::Receiver<FlightCommand>,
    paused: bool,
}

impl FlightRun {
    fn update(&self, f: impl FnOnce(&mut FlightStatus)) {
        let snapshot = {
            let mut st = lock(&self.shared.status);
            f(&mut st);
            st.clone()
        };
        let _ = self.events.send(snapshot);
    }

    fn elapsed_s(&self) -> f64 {
        self.shared.started.elapsed().as_secs_f64()
    }

    fn enter(&self, phase: Phase, reason: Option<String>) {
        let now = self.elapsed_s();
        if phase.ended() {
            match &reason {
                Some(r) => {
                    tracing::warn!(flight = self.shared_id(), ?phase, reason = %r, "flight ended")
                }
                None => tracing::info!(flight = self.shared_id(), ?phase, "flight ended"),
            }
        } else {
            tracing::info!(flight = self.shared_id(), ?phase, "flight phase");
        }
        self.update(|st| {
            if let Some(last) = st.phases.last_mut() {
                last.duration_s = now - last.start_s;
            }
            if !phase.ended() {
                st.phases.push(PhaseRecord {
                    name: phase,
                    start_s: now,
                    duration_s: 0.0,
                });
            }
            st.phase = phase;
            if reason.is_some() {
                st.reason = reason;
            }
        });
    }

    fn shared_id(&self) -> u64 {
        lock(&self.shared.status).id
    }

    fn run(&mut self, ready: mpsc::SyncSender<Result<(), Vec<Refusal>>>) {
        let mut link = match LinkPort::open(&self.settings.follower.instance) {
            Ok(l) => l,
            Err(e) => {
                let r = vec![Refusal {
                    check: "link",
                    reason: format!("cannot open the link's services: {e}"),
                }];
                self.refuse(&r);
                let _ = ready.send(Err(r));
                return;
            }
        };
        let state = link.wait_connected(Duration::from_secs(2));
        let origin = match self.preflight(state.as_ref()) {
            Ok(origin) => origin,
            Err(r) => {
                self.refuse(&r);
                let _ = ready.send(Err(r));
                return;
            }
        };
        let _ = ready.send(Ok(()));
        if let Some(l) = &self.settings.safety {
            l.set_armed(true);
        }
        let state = state.expect("the preflight needs a vehicle state");
        let captures_before = (
            state.captures_requested,
            state.captures_taken,
            state.captures_failed,
        );
        let (phase, reason) = match self.fly(&mut link, origin) {
            Ok(p) => p,
            Err(e) => (Phase::Aborted, Some(e)),
        };
        if let Some(l) = &self.settings.safety {
            l.set_armed(false);
        }
        if let Some(s) = link.poll() {
            self.update(|st| {
                st.images.requested = s.captures_requested - captures_before.0;
                st.images.acknowledged = s.captures_taken - captures_before.1;
                st.images.failed = s.captures_failed - captures_before.2;
            });
        }
        self.enter(phase, reason);
    }

    fn refuse(&self, refusals: &[Refusal]) {
        self.update(|st| st.refusals = refusals.to_vec());
        self.enter(
            Phase::Refused,
            Some(
                refusals
                    .iter()
                    .map(|r| format!("{}: {}", r.check, r.reason))
                    .collect::<Vec<_>>()
                    .join("; "),
            ),
        );
    }

    /// The preflight checks; the origin of the flight when every one passes.
    fn preflight(&self, state: Option<&VehicleStateMsg>) -> Result<GeoOrigin, Vec<Refusal>> {
        let mut r = Vec::new();
        let cfg = &self.settings.flight;
        let path = &self.req.path;
        if !self.req.feasible {
            refuse(
                &mut r,
                "plan",
                "the plan is infeasible (see its report's violations); re-plan it".into(),
            );
        }
        if let Some(w) = &self.req.framing {
            if self.req.accept_framing_warning {
                tracing::warn!(
                    plan = %self.req.plan_id,
                    held_s = w.held_s,
                    off_max_deg = w.off_max_deg,
                    "framing warning accepted by the operator: the gimbal is held at its stop"
                );
            } else {
                refuse(
                    &mut r,
                    "framing",
                    format!(
                        "the camera would look past the gimbal's range for {:.1} s over {} interval(s), the look off by up to {:.1}° \
                         (see the plan report's framing); flown, the gimbal is held at its stop there. \
                         To fly it so, start again with \"accept_framing_warning\": true",
                        w.held_s, w.intervals, w.off_max_deg
                    ),
                );
            }
        }
        if let Some(bad) = path.ramps.iter().find(|x| !x.feasible) {
            refuse(
                &mut r,
                "ramps",
                format!(
                    "no stop or resume ramp up to 24 s keeps the vehicle's limits from plan time {:.1} s: the plan could not be paused there",
                    bad.t_s
                ),
            );
        }
        let Some(s) = state else {
            refuse(
                &mut r,
                "link",
                "no vehicle state from the link within 2 s (is `flightd link` running?)".into(),
            );
            return Err(r);
        };
        if s.link() != Some(LinkStatus::Connected) {
            refuse(
                &mut r,
                "link",
                format!(
                    "the link has no autopilot (last heartbeat {:.1} s ago)",
                    s.heartbeat_age_s
                ),
            );
        }
        if s.gps_fix_type < 3 || !(s.gps_age_s < 2.0) {
            refuse(
                &mut r,
                "gps",
                format!(
                    "GPS fix type {} ({} satellites, {:.1} s old); a 3-D fix is needed",
                    s.gps_fix_type, s.gps_satellites, s.gps_age_s
                ),
            );
        }
        if s.failsafe_flags & failsafe_flags::EKF_NO_POSITION != 0 {
            refuse(&mut r, "gps", "the EKF has no absolute position".into());
        }
        if !s.ekf_origin_age_s.is_finite() {
            refuse(
                &mut r,
                "ekf-origin",
                "the autopilot has not reported its EKF origin".into(),
            );
        }
        if !s.home_age_s.is_finite() {
            refuse(&mut r, "home", "the autopilot has not reported home".into());
        }
        if s.battery_remaining_pct < 0.0 {
            refuse(&mut r, "battery", "the battery level is unknown".into());
        }
        let airborne = s.armed != 0 && s.takeoff_complete != 0;
        if s.armed != 0 && s.custom_mode != GUIDED {
            refuse(
                &mut r,
                "mode",
                format!(
                    "the vehicle is armed in mode {} (the pilot's); switch to GUIDED to fly a plan",
                    s.custom_mode
                ),
            );
        } else if s.armed != 0 && !airborne {
            refuse(
                &mut r,
                "mode",
                "the vehicle is armed but not in the air (taking off or landing)".into(),
            );
        }
        if s.session_id != 0 || SafetyState::from_u32(s.safety_state) != Some(SafetyState::Idle) {
            let name = SafetyState::from_u32(s.safety_state).map_or("unknown", |x| x.name());
            refuse(
                &mut r,
                "mode",
                format!("the link is busy (session {}, state {name})", s.session_id),
            );
        }
        if !r.is_empty() {
            return Err(r);
        }
        // Home and the flight's origin are known from here on.
        let home = Geodetic::new(s.home.lat_deg, s.home.lon_deg, s.home.alt_amsl_m);
        let origin = path.origin.unwrap_or(home);
        let frame = LocalFrame::new(origin).map_err(|e| {
            vec![Refusal {
                check: "home",
                reason: format!("the flight's origin is unusable: {e}"),
            }]
        })?;
        let home_z = frame.to_enu(&home).z;
        let vehicle = frame.to_enu(&Geodetic::new(
            s.position_global.lat_deg,
            s.position_global.lon_deg,
            s.position_global.alt_amsl_m,
        ));
        let first = Vector3::from(path.start().position_m);
        let d = (first - vehicle).xy().norm();
        if !(d <= cfg.max_first_pose_distance_m) {
            refuse(
                &mut r,
                "first-pose",
                format!(
                    "the plan's first pose is {d:.0} m from the vehicle; at most {:.0} m (flight.max_first_pose_distance_m)",
                    cfg.max_first_pose_distance_m
                ),
            );
        }
        // The battery: take-off, transit out, the plan, the way home and a minute spare,
        // at the configured use per minute, above the reserve.
        let minutes = (flight_overhead_s(cfg, vehicle, first, home_z, s.armed != 0)
            + path.duration_s())
            / 60.0
            + 1.0;
        let need = cfg.battery_reserve_pct + cfg.battery_use_pct_per_min * minutes;
        if s.battery_remaining_pct >= 0.0 && s.battery_remaining_pct < need {
            refuse(
                &mut r,
                "battery",
                format!(
                    "{:.0} % left; the flight needs {need:.0} % (reserve {:.0} % + {:.1} min × {:.1} %/min with take-off, transit and return, flight.battery_*)",
                    s.battery_remaining_pct,
                    cfg.battery_reserve_pct,
                    minutes,
                    cfg.battery_use_pct_per_min
                ),
            );
        }
        // The airspace about the real home (a plan is made before home is known).
        let home_enu = frame.to_enu(&home);
        if let Some(why) = airspace_breach(&self.req.airspace, path, &home_enu) {
            refuse(
                &mut r,
                "airspace",
                format!("the plan {why}; change the mission's airspace or its keyframes"),
            );
        }
        if !r.is_empty() {
            return Err(r);
        }
        Ok(GeoOrigin {
            lat_deg: origin.lat_deg,
            lon_deg: origin.lon_deg,
            alt_amsl_m: origin.alt_m,
        })
    }

    /// Takes off if needed, plans and checks the transit, engages, flies, ends. Returns the
    /// final phase and its reason.
    fn fly(
        &mut self,
        link: &mut LinkPort,
        origin: GeoOrigin,
    ) -> Result<(Phase, Option<String>), String> {
        let cfg = self.settings.flight.clone();
        let frame = LocalFrame::new(Geodetic::new(
            origin.lat_deg,
            origin.lon_deg,
            origin.alt_amsl_m,
        ))
        .map_err(|e| e.to_string())?;
        self.update(|st| {
            st.origin = Some(frame.origin());
        });
        let state = link.poll().ok_or("the link went silent")?;
        if !(state.armed != 0 && state.takeoff_complete != 0) {
            self.enter(Phase::Takeoff, None);
            if let Some(end) = self.take_off(link, cfg.takeoff_height_m)? {
                return Ok(end);
            }
        }
        // The transit starts where the vehicle hovers: planned, then planned again if the
        // vehicle drifted more than 1 m meanwhile (the link refuses a first setpoint 2 m
        // away).
        let mut planned = self.plan_transit(link, &frame)?;
        for _ in 0..2 {
            let Ok(t) = &planned else { break };
            let now = self.vehicle_position(link, &frame)?;
            if (now - t.from).norm() <= 1.0 {
                break;
            }
            planned = self.plan_transit(link, &frame)?;
        }
        let PlannedTransit {
            transit,
            path: transit_path,
            ..
        } = match planned {
            Ok(t) => t,
            Err(why) => return Ok((Phase::Aborted, Some(why))),
        };
        self.update(|st| {
            st.transit_duration_s = Some(transit.duration());
            st.transit_length_m = Some(transit.length_m());
        });

        // Engage a session, then start the follower on [transit, plan]. Setpoints the link
        // refuses from here on abort the flight.
        let rejected_before = link
            .poll()
            .ok_or("the link went silent")?
            .setpoints_rejected;
        let session_id = (hal::msg::monotonic_now_ns() / 1000) | 1;
        let mut engage = command(CommandKind::Engage);
        engage.session_id = session_id;
        match link.command(engage, Duration::from_secs(2), &mut |_| None)? {
            CommandEnd::Accepted => {}
            other => {
                return Ok((
                    Phase::Aborted,
                    Some(format!("the link did not engage: {}", describe(&other))),
                ));
            }
        }
        self.update(|st| st.session_id = session_id);
        let legs = vec![
            Leg {
                path: transit_path,
                triggers: false,
            },
            Leg {
                path: self.req.path.clone(),
                triggers: true,
            },
        ];
        let follower = match FollowerThread::start(
            legs,
            origin,
            session_id,
            planner_core::time_scale::RampLimits::for_vehicle(&self.req.vehicle),
            &self.settings.follower,
            self.settings.line.clone(),
        ) {
            Ok(f) => f,
            Err(e) => {
                self.release(link, session_id);
                return Ok((
                    Phase::Aborted,
                    Some(format!("the follower did not start: {e}")),
                ));
            }
        };
        self.enter(Phase::Transit, None);
        let ending = self.watch(link, follower.shared(), session_id, rejected_before);
        self.update(|st| st.follower = Some(follower.shared().snapshot()));
        self.enter(Phase::End, None);
        let outcome = match ending {
            Ending::Finished => {
                self.release(link, session_id);
                drop(follower);
                self.end_with(link, cfg.end);
                (Phase::Completed, None)
            }
            Ending::Stopped(why, then) => {
                self.release(link, session_id);
                drop(follower);
                match then {
                    FailsafeAction::Rtl => self.end_with(link, FlightEnd::Rtl),
                    FailsafeAction::Land => self.end_with(link, FlightEnd::Land),
                    FailsafeAction::Stop | FailsafeAction::Continue => {}
                }
                (Phase::Stopped, Some(why))
            }
            Ending::Aborted(why, brake) => {
                // At speed a hold at the vehicle's position would overshoot and come back;
                // BRAKE stops it as fast as ArduCopter can, then the link hands over to
                // LOITER.
                if brake && !self.brake(link) {
                    self.stop_without_brake(link, follower.shared(), session_id);
                }
                drop(follower);
                (Phase::Aborted, Some(why))
            }
        };
        Ok(outcome)
    }

    /// Plans the transit from where the vehicle hovers to the plan's first pose and checks
    /// it (limits, ramps, airspace), slowing it up to 3.4 times. `Ok(Err(why))` when it
    /// cannot be flown.
    fn plan_transit(
        &self,
        link: &mut LinkPort,
        frame: &LocalFrame,
    ) -> Result<Result<PlannedTransit, String>, String> {
        let cfg = self.settings.flight.clone();
        let state = link.poll().ok_or("the link went silent after take-off")?;
        let home = Geodetic::new(
            state.home.lat_deg,
            state.home.lon_deg,
            state.home.alt_amsl_m,
        );
        let home_z = frame.to_enu(&home).z;
        let vehicle = frame.to_enu(&Geodetic::new(
            state.position_global.lat_deg,
            state.position_global.lon_deg,
            state.position_global.alt_amsl_m,
        ));
        let yaw = state.attitude_rpy_rad[2];
        let start = self.req.path.start();
        let goal = Vector3::from(start.position_m);
        let horizontal = (goal - vehicle).xy().norm();
        // A transit that only climbs or descends needs no cruise height.
        let cruise_z = if horizontal < 1.0 {
            vehicle.z.max(goal.z)
        } else {
            home_z + cfg.transit_height_m
        };
        let transit = Transit::plan(
            vehicle,
            vehicle + 20.0 * Vector3::new(yaw.cos(), yaw.sin(), 0.0),
            goal,
            Vector3::from(start.look_at_m),
            cruise_z,
            &TransitSettings {
                horizontal_speed_mps: cfg.transit_speed_mps,
                vertical_speed_mps: cfg.transit_vertical_speed_mps,
                acceleration_mps2: cfg.transit_acceleration_mps2,
                ..TransitSettings::default()
            },
        );
        let dynamics = Dynamics::new(&self.req.vehicle).map_err(|e| e.to_string())?;
        // A transit the vehicle cannot fly (a heavy vehicle, tight limits) is slowed down
        // and checked again, up to 3.4 times its length.
        let checked =
            |t: &Transit| -> Result<(feasibility::FeasibilityReport, FlightPath), String> {
                let check = feasibility::check(&dynamics, t, &FeasibilitySettings::default())
                    .map_err(|e| format!("transit check: {e}"))?;
                let path = FlightPath::plan(&dynamics, t, Some(frame.origin()), &[])
                    .map_err(|e| format!("transit path: {e}"))?;
                Ok((check, path))
            };
        let flyable = |c: &feasibility::FeasibilityReport, p: &FlightPath| {
            c.feasible && p.ramps.iter().all(|r| r.feasible)
        };
        let mut transit = transit;
        let (mut check, mut transit_path) = checked(&transit)?;
        for _ in 0..3 {
            if flyable(&check, &transit_path) {
                break;
            }
            transit = transit.slowed(1.5);
            (check, transit_path) = checked(&transit)?;
        }
        if !check.feasible {
            let v = &check.violations[0];
            return Ok(Err(format!(
                "the transit breaks {} between {:.1} s and {:.1} s even slowed 3.4 times; nothing was engaged (lower flight.transit_speed_mps, transit_vertical_speed_mps or transit_acceleration_mps2)",
                v.quantity, v.t_start, v.t_end
            )));
        }
        if let Some(bad) = transit_path.ramps.iter().find(|x| !x.feasible) {
            return Ok(Err(format!(
                "no stop ramp up to 24 s keeps the vehicle's limits on the transit from {:.1} s: it could not be stopped there; nothing was engaged (lower flight.transit_speed_mps or transit_acceleration_mps2)",
                bad.t_s
            )));
        }
        // The transit leaves from where the vehicle hovers, which may be below the floor
        // just after take-off: its floor is the lower of the two.
        let transit_airspace = Airspace {
            floor_m: self
                .req
                .airspace
                .floor_m
                .min(vehicle.z - home_z - 0.5)
                .min(cfg.takeoff_height_m - 0.5),
            fence: self.req.airspace.fence.clone(),
        };
        let home_enu = frame.to_enu(&home);
        if let Some(why) = airspace_breach(&transit_airspace, &transit_path, &home_enu) {
            return Ok(Err(format!("the transit {why}; nothing was engaged")));
        }
        Ok(Ok(PlannedTransit {
            transit,
            path: transit_path,
            from: vehicle,
        }))
    }

    /// The vehicle's position now, ENU about `frame`'s origin, m.
    fn vehicle_position(
        &self,
        link: &mut LinkPort,
        frame: &LocalFrame,
    ) -> Result<Vector3<f64>, String> {
        let s = link.poll().ok_or("the link went silent")?;
        Ok(frame.to_enu(&Geodetic::new(
            s.position_global.lat_deg,
            s.position_global.lon_deg,
            s.position_global.alt_amsl_m,
        )))
    }

    /// GUIDED, arm, take off to `height_m` above home and wait until airborne. `Some` when
    /// the flight ended during it.
    fn take_off(
        &mut self,
        link: &mut LinkPort,
        height_m: f64,
    ) -> Result<Option<(Phase, Option<String>)>, String> {
        let mut set_mode = command(CommandKind::SetMode);
        set_mode.custom_mode = GUIDED;
        let mut takeoff = command(CommandKind::Takeoff);
        takeoff.altitude_m = height_m;
        for (what, cmd, limit) in [
            ("GUIDED", set_mode, 6),
            ("arm", command(CommandKind::Arm), 6),
            ("take-off", takeoff, 6),
        ] {
            if let Some(why) = self.full_stop_during_takeoff() {
                self.disarm_on_ground(link);
                return Ok(Some((Phase::Aborted, Some(why.into()))));
            }
            let end = link.command(cmd, Duration::from_secs(limit), &mut |_| {
                self.operator_abort()
            })?;
            match end {
                // The heartbeat (1 Hz) shows the mode after the ACK: wait for it, so a later
                // mode other than GUIDED is someone else's.
                CommandEnd::Accepted if what == "GUIDED" => {
                    let deadline = Instant::now() + Duration::from_secs(3);
                    while link.poll().is_none_or(|s| s.custom_mode != GUIDED) {
                        if Instant::now() >= deadline {
                            return Ok(Some((
                                Phase::Aborted,
                                Some(
                                    "GUIDED was accepted but the heartbeat never showed it".into(),
                                ),
                            )));
                        }
                        std::thread::sleep(Duration::from_millis(20));
                    }
                }
                CommandEnd::Accepted => {}
                CommandEnd::Interrupted(why) => {
                    self.disarm_on_ground(link);
                    return Ok(Some((Phase::Aborted, Some(why.into()))));
                }
                other => {
                    self.disarm_on_ground(link);
                    return Ok(Some((
                        Phase::Aborted,
                        Some(format!("{what}: {}", describe(&other))),
                    )));
                }
            }
        }
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut seen_armed = false;
        loop {
            // In the air the take-off climbs on to its height and holds there (GUIDED):
            // the abort only ends the sequence; on the ground the motors stop.
            if let Some(why) = self
                .operator_abort()
                .or_else(|| self.full_stop_during_takeoff())
            {
                self.disarm_on_ground(link);
                return Ok(Some((Phase::Aborted, Some(why.into()))));
            }
            if let Some(s) = link.poll() {
                if s.armed != 0 && s.takeoff_complete != 0 {
                    return Ok(None);
                }
                // The heartbeat (1 Hz) shows the arming late: a disarm counts once the
                // vehicle was seen armed.
                seen_armed |= s.armed != 0;
                if seen_armed && s.armed == 0 {
                    return Ok(Some((
                        Phase::Aborted,
                        Some("the vehicle disarmed during take-off".into()),
                    )));
                }
                if s.custom_mode != GUIDED {
                    return Ok(Some((
                        Phase::Aborted,
                        Some(format!("mode changed to {} during take-off", s.custom_mode)),
                    )));
                }
            }
            if Instant::now() >= deadline {
                self.disarm_on_ground(link);
                return Ok(Some((
                    Phase::Aborted,
                    Some("not airborne 60 s after the take-off command".into()),
                )));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// A latched full stop during take-off.
    fn full_stop_during_takeoff(&self) -> Option<&'static str> {
        self.settings
            .line
            .is_raised()
            .then_some("full stop (safety channel) during take-off")
    }

    /// Disarms when the vehicle is still on the ground (the link refuses otherwise, and
    /// ArduCopter refuses a disarm in the air): a take-off that failed leaves no motors
    /// spinning.
    fn disarm_on_ground(&self, link: &mut LinkPort) {
        let on_ground = link.poll().is_some_and(|s| {
            use hal::msg::landed_state::{ON_GROUND, UNDEFINED};
            s.armed != 0
                && (s.landed_state == ON_GROUND
                    || (s.landed_state == UNDEFINED && s.takeoff_complete == 0))
        });
        if !on_ground {
            return;
        }
        match link.command(
            command(CommandKind::Disarm),
            Duration::from_secs(3),
            &mut |_| None,
        ) {
            Ok(CommandEnd::Accepted) => {
                tracing::info!("take-off abandoned: disarmed on the ground")
            }
            Ok(other) => {
                tracing::warn!(outcome = describe(&other), "disarm after a failed take-off")
            }
            Err(e) => tracing::warn!(error = %e, "disarm after a failed take-off"),
        }
    }

    /// An operator abort or stop during take-off.
    fn operator_abort(&self) -> Option<&'static str> {
        match self.commands.try_recv() {
            Ok(FlightCommand::Abort) | Ok(FlightCommand::Stop) => {
                Some("the operator ended the flight")
            }
            _ => None,
        }
    }

    /// Watches the link and the operator while the follower flies.
    fn watch(
        &mut self,
        link: &mut LinkPort,
        follower: &Arc<FollowerShared>,
        session: u64,
        rejected_before: u64,
    ) -> Ending {
        let cfg = self.settings.flight.clone();
        let mut stopping: Option<(String, FailsafeAction)> = None;
        let mut low_battery_seen = false;
        let mut link_loss_seen = false;
        let mut last_event = Instant::now();
        let mut phase = Phase::Transit;
        let started = Instant::now();
        let mut streamed = false;
        loop {
            std::thread::sleep(Duration::from_millis(50));
            // The operator.
            while let Ok(c) = self.commands.try_recv() {
                match c {
                    FlightCommand::Pause if stopping.is_none() => {
                        self.paused = true;
                        follower.set_target(Target::Pause);
                    }
                    FlightCommand::Resume if stopping.is_none() => {
                        self.paused = false;
                        follower.set_target(Target::Fly);
                    }
                    FlightCommand::Stop => {
                        stopping.get_or_insert((
                            "the operator stopped the flight".into(),
                            FailsafeAction::Stop,
                        ));
                        follower.set_target(Target::Stop);
                    }
                    FlightCommand::Abort => {
                        return Ending::Aborted(
                            "the operator aborted the flight (the link brakes)".into(),
                            true,
                        );
                    }
                    _ => {}
                }
            }
            // The link.
            let state = link.poll();
            match &state {
                None if link.age_s() > LINK_SILENT_S => {
                    return Ending::Aborted(
                        format!(
                            "no vehicle state from the link for {:.1} s: the link process is gone or hung (it holds or brakes the vehicle by itself)",
                            link.age_s()
                        ),
                        false,
                    );
                }
                None => {}
                Some(s) => {
                    let safety = SafetyState::from_u32(s.safety_state);
                    let pilot = safety == Some(SafetyState::PilotOverride);
                    if pilot
                        || (s.session_id == session
                            && s.custom_mode != GUIDED
                            && s.heartbeat_age_s < 2.0)
                    {
                        return Ending::Aborted(
                            format!("the pilot took over (mode {})", s.custom_mode),
                            false,
                        );
                    }
                    // The link forwards what the follower sends: it streams within a second,
                    // and no setpoint of the session is refused.
                    streamed |= safety == Some(SafetyState::Streaming);
                    if s.session_id == session && s.setpoints_rejected > rejected_before {
                        return Ending::Aborted(
                            format!(
                                "the link refused {} setpoint(s) of the flight (last reason {}): the link brakes",
                                s.setpoints_rejected - rejected_before,
                                reject_name(s.last_reject_reason)
                            ),
                            true,
                        );
                    }
                    if s.session_id == session
                        && !streamed
                        && started.elapsed().as_secs_f64() > STREAMING_WITHIN_S
                    {
                        let name = safety.map_or("unknown", |x| x.name());
                        return Ending::Aborted(
                            format!(
                                "the link is not streaming the follower's setpoints {STREAMING_WITHIN_S} s after it started (state {name}, last refusal {}): the link brakes",
                                reject_name(s.last_reject_reason)
                            ),
                            true,
                        );
                    }
                    if s.session_id != session {
                        let name = safety.map_or("unknown", |x| x.name());
                        return Ending::Aborted(
                            format!(
                                "the link ended the session (state {name}; stale holds {}, brakes {})",
                                s.stale_holds, s.brakes
                            ),
                            false,
                        );
                    }
                    if s.link() == Some(LinkStatus::LinkLost) && !link_loss_seen {
                        link_loss_seen = true;
                        self.failsafe(
                            &mut stopping,
                            follower,
                            cfg.on_link_loss,
                            "the link lost the autopilot",
                        );
                    }
                    if s.battery_remaining_pct >= 0.0
                        && s.battery_remaining_pct < cfg.battery_reserve_pct
                        && !low_battery_seen
                    {
                        low_battery_seen = true;
                        let why = format!(
                            "battery {:.0} % is below the reserve of {:.0} %",
                            s.battery_remaining_pct, cfg.battery_reserve_pct
                        );
                        self.failsafe(&mut stopping, follower, cfg.on_low_battery, &why);
                    }
                }
            }
            // The follower.
            let snap = follower.snapshot();
            if follower.ended() {
                return Ending::Aborted("the follower thread ended".into(), true);
            }
            let now_phase = if snap.leg == 0 {
                Phase::Transit
            } else if self.req.kind == "scan" {
                Phase::Scan
            } else {
                Phase::Shot
            };
            if now_phase != phase {
                phase = now_phase;
                self.enter(phase, None);
            }
            let plan_duration = self.req.path.duration_s();
            let paused = self.paused;
            let images = snap.trigger_count;
            let status_now = {
                let mut st = lock(&self.shared.status);
                st.progress = if snap.leg >= 1 && plan_duration > 0.0 {
                    (snap.plan_time_s / plan_duration).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                st.follower = Some(snap.clone());
                const PAUSED: &str = "paused by the operator";
                if paused {
                    st.reason = Some(PAUSED.into());
                } else if st.reason.as_deref() == Some(PAUSED) {
                    st.reason = None;
                }
                if self.settings.line.is_raised() && stopping.is_none() {
                    st.reason = Some(LATCHED.into());
                } else if st.reason.as_deref() == Some(LATCHED) {
                    st.reason = None;
                }
                if let Some((why, _)) = &stopping {
                    st.reason = Some(why.clone());
                }
                if let Some(s) = &state {
                    st.images.requested = images.min(s.captures_requested);
                }
                st.clone()
            };
            if last_event.elapsed() >= Duration::from_secs(1) {
                last_event = Instant::now();
                let _ = self.events.send(status_now);
            }
            match snap.state {
                // At the end with the full stop latched: hold there (no end, no RTL) until
                // RESUME, or the operator's stop or abort.
                FollowerState::Finished if !self.settings.line.is_raised() => {
                    return Ending::Finished;
                }
                FollowerState::Stopped => {
                    let (why, then) = stopping
                        .take()
                        .unwrap_or(("stopped".into(), FailsafeAction::Stop));
                    return Ending::Stopped(why, then);
                }
                _ => {}
            }
        }
    }

    fn failsafe(
        &self,
        stopping: &mut Option<(String, FailsafeAction)>,
        follower: &FollowerShared,
        action: FailsafeAction,
        why: &str,
    ) {
        tracing::warn!(?action, why, "flight failsafe");
        if action == FailsafeAction::Continue {
            return;
        }
        stopping.get_or_insert((why.to_string(), action));
        follower.set_target(Target::Stop);
    }

    /// Releases the session (the link holds position in GUIDED).
    fn release(&self, link: &mut LinkPort, session: u64) {
        let mut c = command(CommandKind::Release);
        c.session_id = session;
        c.release_end = ReleaseEnd::HoldInGuided as u32;
        match link.command(c, Duration::from_secs(2), &mut |_| None) {
            Ok(CommandEnd::Accepted) => {}
            Ok(other) => tracing::warn!(outcome = describe(&other), "release"),
            Err(e) => tracing::warn!(error = %e, "release"),
        }
    }

    /// BRAKE now (the session ends; the link hands over to LOITER once stopped). Whether
    /// ArduCopter took it (it refuses BRAKE without a position estimate, and a build may
    /// leave the mode out).
    fn brake(&self, link: &mut LinkPort) -> bool {
        match link.command(
            command(CommandKind::BrakeNow),
            Duration::from_secs(2),
            &mut |_| None,
        ) {
            Ok(CommandEnd::Accepted) => true,
            Ok(other) => {
                tracing::warn!(outcome = describe(&other), "brake refused");
                false
            }
            Err(e) => {
                tracing::warn!(error = %e, "brake");
                false
            }
        }
    }

    /// When BRAKE was refused: the follower stops along the path (its checked ramp, at
    /// most 30 s), then the session is released with a hold in GUIDED. Dropping the
    /// follower at once would leave ArduCopter flying its last target on along its
    /// velocity until GUID_TIMEOUT.
    fn stop_without_brake(&self, link: &mut LinkPort, follower: &FollowerShared, session: u64) {
        follower.set_target(Target::Stop);
        let deadline = Instant::now() + Duration::from_secs(30);
        while follower.snapshot().state != FollowerState::Stopped
            && !follower.ended()
            && Instant::now() < deadline
        {
            std::thread::sleep(Duration::from_millis(50));
        }
        self.release(link, session);
    }

    /// The end of a flight: hover (nothing to do), RTL or LAND — only while the vehicle is
    /// still in GUIDED: another mode is the pilot's or an ArduCopter failsafe's (one that
    /// acts changes the mode), and stays theirs. The heartbeat's CRITICAL state is not a
    /// reason to skip it: ArduCopter reports CRITICAL for any failsafe that has triggered,
    /// a low battery with no action among them (`vehicle_system_status`), which is exactly
    /// when flightd's own RTL is wanted.
    fn end_with(&self, link: &mut LinkPort, end: FlightEnd) {
        let mode = match end {
            FlightEnd::Hover => return,
            FlightEnd::Rtl => RTL,
            FlightEnd::Land => LAND,
        };
        match link.poll() {
            Some(s) if s.custom_mode == GUIDED => {}
            Some(s) => {
                let why = format!(
                    "the end ({end:?}) was not commanded: the vehicle is in mode {}, no longer the flight's",
                    s.custom_mode
                );
                tracing::warn!("{why}");
                self.update(|st| st.reason = Some(why));
                return;
            }
            None => {
                tracing::warn!("the end ({end:?}) was not commanded: no vehicle state");
                return;
            }
        }
        let mut c = command(CommandKind::SetMode);
        c.custom_mode = mode;
        match link.command(c, Duration::from_secs(6), &mut |_| None) {
            Ok(CommandEnd::Accepted) => {}
            Ok(other) => {
                let why = format!("the end ({end:?}) was not accepted: {}", describe(&other));
                tracing::warn!("{why}");
                self.update(|st| st.reason = Some(why));
            }
            Err(e) => tracing::warn!(error = %e, "end of flight"),
        }
    }
}

/// How `path` leaves `airspace` about `home_enu` (its worst violation), if it does.
fn airspace_breach(
    airspace: &Airspace,
    path: &FlightPath,
    home_enu: &Vector3<f64>,
) -> Option<String> {
    let samples = path
        .samples
        .iter()
        .map(|s| (s.t_s, Vector3::from(s.position_m)));
    let report: AirspaceReport = match airspace::check_positions(airspace, samples, home_enu) {
        Ok(r) => r,
        Err(e) => return Some(format!("cannot be checked against the airspace: {e}")),
    };
    report.worst_violation().map(|v| {
        format!(
            "goes {} ({}: worst {:.1} m, limit {:.1} m) between {:.1} s and {:.1} s, about the home the autopilot reports",
            v.quantity.breach(),
            v.quantity,
            v.worst,
            v.limit,
            v.t_start,
            v.t_end
        )
    })
}

/// The time a flight adds to its plan, s: the climb to the take-off height (on the
/// ground), the transit out to `first` and the way back home at the transit speeds, both
/// at the transit height.
fn flight_overhead_s(
    cfg: &FlightConfig,
    vehicle: Vector3<f64>,
    first: Vector3<f64>,
    home_z: f64,
    airborne: bool,
) -> f64 {
    let climb = if airborne {
        0.0
    } else {
        cfg.takeoff_height_m / cfg.transit_vertical_speed_mps
    };
    let cruise = home_z + cfg.transit_height_m;
    let leg = |a: Vector3<f64>, b: Vector3<f64>| {
        (a - b).xy().norm() / cfg.transit_speed_mps
            + ((cruise - a.z).abs() + (cruise - b.z).abs()) / cfg.transit_vertical_speed_mps
    };
    let home = Vector3::new(vehicle.x, vehicle.y, home_z);
    climb + leg(vehicle, first) + leg(first, home)
}

/// A [`hal::msg::RejectReason`] number by name.
fn reject_name(v: u32) -> String {
    hal::msg::RejectReason::ALL
        .into_iter()
        .find(|r| *r as u32 == v)
        .map_or_else(|| format!("#{v}"), |r| format!("{r:?}"))
}

fn refuse(r: &mut Vec<Refusal>, check: &'static str, reason: String) {
    r.push(Refusal { check, reason });
}

fn describe(end: &CommandEnd) -> String {
    match end {
        CommandEnd::Accepted => "accepted".into(),
        CommandEnd::NoAnswer => "no answer from the link".into(),
        CommandEnd::Interrupted(why) => (*why).into(),
        CommandEnd::Failed(r) => format!(
            "outcome {} (mav_result {}, refusal {})",
            r.outcome, r.mav_result, r.refusal
        ),
    }
}

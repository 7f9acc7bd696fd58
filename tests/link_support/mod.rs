//! Helpers shared by the `link_*` end-to-end tests: free ports, child processes killed on
//! drop, an iceoryx2 setpoint publisher and a vehicle-state watcher.
#![allow(dead_code)]

use hal::link::bus;
use hal::msg::{GeoOrigin, LinkCommand, Setpoint, VehicleStateMsg};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[path = "../sim_console/mod.rs"]
mod sim_console;
pub use sim_console::{DEADLINE, Guard, SimConsole};

/// A UDP port that was free a moment ago on 127.0.0.1.
pub fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A unique iceoryx2 instance name for one test.
pub fn instance(test: &str) -> String {
    format!("t{}{}", std::process::id(), test)
}

/// The `flightd` binary under test.
pub fn flightd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_flightd"))
}

/// Starts `flightd link` on `mavlink` with extra args.
pub fn spawn_link(mavlink: &str, instance: &str, extra: &[&str]) -> Guard {
    let child = flightd()
        .args(["link", "--mavlink", mavlink, "--instance", instance])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn flightd link");
    Guard(child)
}

/// `flightd sim` with a piped stdin for fault injection and `status`.
pub type Sim = SimConsole;

pub const HOME: GeoOrigin = GeoOrigin {
    lat_deg: 37.4275,
    lon_deg: -122.1702,
    alt_amsl_m: 30.0,
};

/// Starts `flightd sim` at [`HOME`] listening on `port`.
pub fn spawn_sim(port: u16) -> Sim {
    spawn_sim_with(port, &[])
}

/// Starts `flightd sim` at [`HOME`] listening on `port`, with extra arguments
/// (`--power-up-offset E,N` …).
pub fn spawn_sim_with(port: u16, extra: &[&str]) -> Sim {
    SimConsole::spawn(
        port,
        &format!("{},{},{}", HOME.lat_deg, HOME.lon_deg, HOME.alt_amsl_m),
        extra,
    )
}

/// A position the sim's `status` reports (`pos_geo`: lat, lon, alt AMSL) as ENU about
/// [`HOME`], m.
pub fn geo_about_home(v: &serde_json::Value) -> [f64; 3] {
    let g: Vec<f64> = serde_json::from_value(v.clone()).expect("[lat, lon, alt]");
    let home = planner_core::geo::LocalFrame::new(planner_core::geo::Geodetic::new(
        HOME.lat_deg,
        HOME.lon_deg,
        HOME.alt_amsl_m,
    ))
    .unwrap();
    home.to_enu(&planner_core::geo::Geodetic::new(g[0], g[1], g[2]))
        .into()
}

/// Distance between two points, m.
pub fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Publishes setpoints on `<instance>/setpoint` at 50 Hz from a thread until stopped.
pub struct Publisher {
    stop: Arc<AtomicBool>,
    pub sent: Arc<AtomicU64>,
    pub target: Arc<Mutex<Setpoint>>,
    /// Added to every stamp (wrapping), ns: a publisher on another clock stamps in the
    /// future; `0u64.wrapping_sub(d)` stamps d ns in the past.
    pub stamp_offset_ns: Arc<AtomicU64>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Publisher {
    pub fn start(instance: &str, first: Setpoint) -> Publisher {
        let stop = Arc::new(AtomicBool::new(false));
        let sent = Arc::new(AtomicU64::new(0));
        let target = Arc::new(Mutex::new(first));
        let offset = Arc::new(AtomicU64::new(0));
        let (s, n, t, o, inst) = (
            stop.clone(),
            sent.clone(),
            target.clone(),
            offset.clone(),
            instance.to_string(),
        );
        let handle = std::thread::spawn(move || {
            let node = bus::node().unwrap();
            let service = bus::setpoint_service(&node, &inst).unwrap();
            let publisher = service.publisher_builder().create().unwrap();
            let mut seq = 0;
            while !s.load(Ordering::Relaxed) {
                seq += 1;
                let mut sp = *t.lock().unwrap();
                sp.seq = seq;
                // Wrapping: an offset of 0 − d stamps d ns in the past.
                sp.stamp_ns = hal::msg::monotonic_now_ns().wrapping_add(o.load(Ordering::Relaxed));
                publisher.send_copy(sp).unwrap();
                n.fetch_add(1, Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(20));
            }
        });
        Publisher {
            stop,
            sent,
            target,
            stamp_offset_ns: offset,
            handle: Some(handle),
        }
    }

    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            h.join().unwrap();
        }
    }
}

impl Drop for Publisher {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Subscribes to `<instance>/vehicle-state` and link commands.
pub struct Watcher {
    _node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    sub: iceoryx2::port::subscriber::Subscriber<
        iceoryx2::prelude::ipc::Service,
        VehicleStateMsg,
        (),
    >,
    cmd: iceoryx2::port::publisher::Publisher<iceoryx2::prelude::ipc::Service, LinkCommand, ()>,
    pub last: Option<VehicleStateMsg>,
    pub received: u64,
    /// States never received (gaps in `seq`: the buffer overflowed).
    pub lost: u64,
    next_id: u64,
}

impl Watcher {
    pub fn new(instance: &str) -> Watcher {
        let node = bus::node().unwrap();
        let sub = bus::vehicle_state_service(&node, instance)
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
        let cmd = bus::link_command_service(&node, instance)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        Watcher {
            _node: node,
            sub,
            cmd,
            last: None,
            received: 0,
            lost: 0,
            next_id: 0,
        }
    }

    /// Takes every queued state; `last` is the newest.
    pub fn drain(&mut self) {
        while self.next_state().is_some() {}
    }

    /// Takes the oldest queued state (`last` becomes it), if any. States the link
    /// published while the subscriber's buffer (64, ≈ 2.5 s at 25 Hz) was full are lost:
    /// they show as a gap in `seq`, counted in `lost`.
    fn next_state(&mut self) -> Option<VehicleStateMsg> {
        let s = *self.sub.receive().ok()??.payload();
        if let Some(prev) = self.last
            && s.seq > prev.seq + 1
        {
            self.lost += s.seq - prev.seq - 1;
        }
        self.last = Some(s);
        self.received += 1;
        Some(s)
    }

    /// Waits until `pred` holds on a state, panicking with `what` after DEADLINE.
    /// `pred` sees the newest state already taken, then **every** queued state in the
    /// order published, so a state that lasted one 1 Hz heartbeat is not missed when
    /// this thread was starved for a while; the first state that satisfies it is returned
    /// and becomes `last` (later ones stay queued for the next wait).
    pub fn wait_for(
        &mut self,
        what: &str,
        pred: impl FnMut(&VehicleStateMsg) -> bool,
    ) -> VehicleStateMsg {
        self.wait_for_within(what, DEADLINE, pred)
    }

    /// [`Watcher::wait_for`] with its own deadline.
    pub fn wait_for_within(
        &mut self,
        what: &str,
        deadline: Duration,
        mut pred: impl FnMut(&VehicleStateMsg) -> bool,
    ) -> VehicleStateMsg {
        let start = Instant::now();
        if let Some(s) = self.last
            && pred(&s)
        {
            return s;
        }
        loop {
            while let Some(s) = self.next_state() {
                if pred(&s) {
                    return s;
                }
            }
            assert!(
                start.elapsed() < deadline,
                "timed out waiting for {what} ({} states lost to a full buffer); last state {:?}",
                self.lost,
                self.last
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Sends a link command and waits for its outcome.
    pub fn command(&mut self, c: LinkCommand) -> hal::msg::CommandOutcome {
        let r = self.command_report(c);
        hal::msg::CommandOutcome::from_u32(r.outcome).unwrap()
    }

    /// Sends a link command and waits for its full report (outcome, MAV_RESULT, reason).
    pub fn command_report(&mut self, mut c: LinkCommand) -> hal::msg::CommandReport {
        self.next_id += 1;
        c.id = self.next_id + 1000;
        let id = c.id;
        self.cmd.send_copy(c).unwrap();
        let s = self.wait_for("command outcome", |s| {
            s.command(id).is_some_and(|r| {
                !matches!(
                    hal::msg::CommandOutcome::from_u32(r.outcome),
                    Some(hal::msg::CommandOutcome::Pending) | None
                )
            })
        });
        s.command(id).unwrap()
    }

    /// Engages `session`, retrying while the link refuses because it is not ready yet
    /// (telemetry still arriving); panics after DEADLINE.
    pub fn engage(&mut self, session: u64) {
        // A state from the link means its command subscriber exists (created first): a
        // command published before would be lost.
        self.wait_for("a vehicle state from the link", |_| true);
        let start = Instant::now();
        loop {
            let mut c = LinkCommand::new(0, hal::msg::CommandKind::Engage);
            c.session_id = session;
            let r = self.command_report(c);
            if r.outcome == hal::msg::CommandOutcome::Accepted as u32 {
                return;
            }
            assert!(
                start.elapsed() < DEADLINE,
                "engage refused: {r:?}; last state {:?}",
                self.last
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

/// The session the tests engage.
pub const SESSION: u64 = 42;

/// A setpoint of [`SESSION`] at rest at `position_enu_m` about [`HOME`].
pub fn setpoint_at(position_enu_m: [f64; 3], yaw_rad: f64) -> Setpoint {
    Setpoint::at_rest(0, SESSION, HOME, position_enu_m, yaw_rad)
}

//! `flightd demo`: the simulated autopilot, the link and the daemon as three processes on
//! localhost (as systemd would run them on the companion computer), with the example
//! missions and scene in the store; prints the URL and the token and serves until Ctrl-C,
//! then stops all three (the daemon, then the link — which brings a flying vehicle to a
//! hold — then the sim).

use crate::api::accept_mission;
use crate::store::{Kind, Meta, Quotas, Store, content_id};
use clap::Args;
use planner_core::mission::VehiclePresets;
use planner_core::scan::{Scene, SceneLimits};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitCode, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Arguments of `flightd demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Address of the operator API.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8080")]
    pub serve: SocketAddr,
    /// Directory for the demo's config, token and store (kept afterwards); default a fresh
    /// temporary directory, removed at exit.
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
    /// Fly this mission (a flightd mission or a Horus shot) through the API, print the
    /// measurements and stop: the sim's vehicle starts on the ground below the plan's first
    /// pose (at the mission's origin when it has one).
    #[arg(long, value_name = "MISSION")]
    pub fly: Option<PathBuf>,
    /// The scene of a scan flown with --fly (PLY or OBJ).
    #[arg(long, value_name = "FILE", requires = "fly")]
    pub scene: Option<PathBuf>,
    /// With --fly: print the measurements as one line of JSON.
    #[arg(long, requires = "fly")]
    pub json: bool,
    /// With --fly: send a signed FULL_STOP this many seconds into the shot or scan, wait
    /// until the vehicle is at rest, measure the stop, RESUME and finish.
    #[arg(long, value_name = "S", requires = "fly")]
    pub stop_at: Option<f64>,
    /// With --stop-at: N bad datagrams (right magic and length, wrong tag: each costs the
    /// listener an HMAC) sent as fast as the socket takes them, the FULL_STOP halfway
    /// through; the refusals and the stop's latency are in the JSON.
    #[arg(long, value_name = "N", requires = "stop_at", default_value_t = 0)]
    pub flood: usize,
    /// With --stop-at: after that stop and its RESUME, go on stopping and resuming until N
    /// full stops in all (or the plan's end), each sent between two of the follower's ticks
    /// as seen on the wire, and report the latency from each datagram's receipt to the
    /// first setpoint on the MAVLink wire (a relay between the link and the sim notes
    /// when each reaches it): p50, p99, max.
    #[arg(long, value_name = "N", requires = "stop_at", default_value_t = 1)]
    pub stops: usize,
    /// With --fly: accept the plan's framing warning when starting the flight (the look
    /// past the gimbal's range somewhere: the gimbal is held at its stop there), as an
    /// operator does by ticking the box on the page; without it such a plan is refused at
    /// preflight by the `framing` check.
    #[arg(long, requires = "fly")]
    pub accept_framing_warning: bool,
    /// Wind in the sim, E,N,U m/s.
    #[arg(long, value_name = "E,N,U", allow_hyphen_values = true)]
    pub wind: Option<String>,
}

/// The example missions loaded into the demo's store (file name, contents).
const EXAMPLE_MISSIONS: [(&str, &str); 3] = [
    (
        "tower-orbit.json",
        include_str!("../../examples/shots/tower-orbit.json"),
    ),
    (
        "tower-flyover.json",
        include_str!("../../examples/shots/tower-flyover.json"),
    ),
    (
        "shed-scan.json",
        include_str!("../../examples/scans/shed-scan.json"),
    ),
];

/// The origin of the example missions (`examples/shots`, `examples/scans`): where the sim's
/// vehicle starts when the demo serves.
const EXAMPLES_HOME: planner_core::geo::Geodetic = planner_core::geo::Geodetic {
    lat_deg: 37.427475,
    lon_deg: -122.170251,
    alt_m: 32.0,
};

/// The example scenes (name, contents).
const EXAMPLE_SCENES: [(&str, &str); 1] = [(
    "shed-coarse",
    include_str!("../../examples/scenes/shed-coarse.obj"),
)];

/// A child process of the demo.
struct Proc {
    name: &'static str,
    child: Child,
    stdin: Option<ChildStdin>,
}

impl Proc {
    fn spawn(name: &'static str, cmd: &mut Command) -> Result<Proc, String> {
        let mut child = cmd
            .spawn()
            .map_err(|e| format!("cannot start flightd {name}: {e}"))?;
        let stdin = child.stdin.take();
        Ok(Proc { name, child, stdin })
    }

    /// Asks the process to stop (SIGTERM, or `quit` on the sim's console) and waits up to
    /// `grace`, then kills it. True when it ended by itself with status 0.
    fn stop(&mut self, grace: Duration) -> bool {
        if let Ok(Some(status)) = self.child.try_wait() {
            eprintln!("flightd demo: {} had already ended ({status})", self.name);
            return false;
        }
        match self.stdin.as_mut() {
            Some(stdin) => {
                let _ = stdin.write_all(b"quit\n").and_then(|()| stdin.flush());
            }
            // SAFETY: kill(2) on our own child's pid.
            None => unsafe {
                libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
            },
        }
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.success();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        eprintln!(
            "flightd demo: {} did not stop within {:.0} s; killing it",
            self.name,
            grace.as_secs_f64()
        );
        let _ = self.child.kill();
        let _ = self.child.wait();
        false
    }
}

/// Waits for a line on a child's stdout that `pick` accepts, for up to `limit`; `pick` sees
/// every line until then, so it can keep what earlier lines said.
fn wait_for_line<T: Send + 'static>(
    out: std::process::ChildStdout,
    limit: Duration,
    mut pick: impl FnMut(&str) -> Option<T> + Send + 'static,
) -> Result<T, String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut sent = false;
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            if !sent && let Some(v) = pick(&line) {
                let _ = tx.send(v);
                sent = true;
            }
            // Keep draining so the child never blocks on a full pipe.
        }
    });
    rx.recv_timeout(limit)
        .map_err(|_| format!("no start-up line within {:.0} s", limit.as_secs_f64()))
}

/// Stores the example missions and scenes; returns (name, id) of each.
fn load_examples(store_dir: &Path) -> Result<Vec<(String, String)>, String> {
    let quotas = Quotas {
        max_bytes: 1 << 30,
        max_count: [10_000, 200, 10_000, 10_000],
    };
    let (store, _) = Store::open(store_dir, quotas).map_err(|e| e.to_string())?;
    let presets = VehiclePresets::builtin();
    let mut loaded = Vec::new();
    for (name, text) in EXAMPLE_SCENES {
        Scene::from_bytes(text.as_bytes(), &SceneLimits::default())
            .map_err(|e| format!("example scene {name}: {e}"))?;
        let mut details = BTreeMap::new();
        details.insert("example".into(), true.into());
        let meta = Meta {
            id: content_id(text.as_bytes()),
            kind: Kind::Scene,
            name: name.into(),
            format: "obj".into(),
            bytes: 0,
            created_unix_ms: 0,
            details,
        };
        let (m, _) = store
            .put(meta, text.as_bytes())
            .map_err(|e| e.to_string())?;
        loaded.push((format!("scene {name}"), m.id));
    }
    for (file, text) in EXAMPLE_MISSIONS {
        let (meta, canonical) = accept_mission(text.as_bytes(), &presets)
            .map_err(|e| format!("example {file}: {e:?}"))?;
        let (m, _) = store.put(meta, &canonical).map_err(|e| e.to_string())?;
        loaded.push((format!("mission {}", m.name), m.id));
    }
    Ok(loaded)
}

/// Runs `flightd demo`.
pub fn run(args: DemoArgs) -> ExitCode {
    match demo(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("flightd demo: {e}");
            ExitCode::FAILURE
        }
    }
}

fn demo(args: &DemoArgs) -> Result<bool, String> {
    let (dir, temporary) = match &args.dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("flightd-demo-{}", std::process::id())),
            true,
        ),
    };
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let result = run_in(args, &dir);
    if temporary {
        let _ = std::fs::remove_dir_all(&dir);
    }
    result
}

fn run_in(args: &DemoArgs, dir: &Path) -> Result<bool, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find my executable: {e}"))?;
    let instance = format!("demo-{}", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).map_err(|e| e.to_string())?;
    }

    let examples = load_examples(&dir.join("store"))?;
    let config = dir.join("flightd.toml");
    // The safety channel on a free localhost port (the daemon binds port 0 and prints the
    // one it took), its key created by the daemon.
    std::fs::write(
        &config,
        format!(
            "# Written by flightd demo.\n[store]\ndir = \"store\"\n\n[api]\nbind = \"{}\"\ntoken_file = \"token\"\n\n[link]\ninstance = \"{instance}\"\n\n[safety]\nbind = \"127.0.0.1:0\"\nkey_file = \"safety.key\"\nstate_file = \"safety.state\"\n",
            args.serve
        ),
    )
    .map_err(|e| format!("cannot write {}: {e}", config.display()))?;

    let fly = match &args.fly {
        Some(m) => Some(crate::demo_fly::read_mission(m)?),
        None => None,
    };
    // Serving, the sim's vehicle waits at the example missions' origin, so the operator can
    // fly them from the web UI; with --fly, on the ground below the mission's first pose.
    let home = fly.as_ref().map_or(EXAMPLES_HOME, |f| f.home);
    let truth = dir.join("truth.jsonl");
    let mut sim_args = vec![
        "sim".to_string(),
        "--mavlink".into(),
        // Port 0: the sim takes a free port and names it on its `ready` line.
        "udpin:127.0.0.1:0".into(),
        "--home".into(),
        format!("{},{},{}", home.lat_deg, home.lon_deg, home.alt_m),
    ];
    if fly.is_some() {
        sim_args.extend(["--truth-log".into(), truth.display().to_string()]);
    }
    if let Some(w) = &args.wind {
        sim_args.extend(["--wind".into(), w.clone()]);
    }
    let mut procs: Vec<Proc> = Vec::new();
    let mut tap = None;
    let started = (|| {
        let mut sim = Proc::spawn(
            "sim",
            Command::new(&exe)
                .args(&sim_args)
                .stdin(Stdio::piped())
                .stdout(Stdio::piped()),
        )?;
        let out = sim.child.stdout.take().expect("piped");
        procs.push(sim);
        let sim_addr: std::net::SocketAddr = wait_for_line(out, Duration::from_secs(20), |l| {
            l.trim().strip_prefix(hal::sim::READY_LINE)?.parse().ok()
        })
        .map_err(|e| format!("sim: {e}"))?;
        // With --stops, the link talks to the sim through the wire tap.
        if args.stops > 1 {
            tap = Some(crate::wire_tap::WireTap::start(sim_addr)?);
        }
        let port = tap.as_ref().map_or(sim_addr.port(), |t| t.addr.port());
        procs.push(Proc::spawn(
            "link",
            Command::new(&exe)
                .args([
                    "link",
                    "--mavlink",
                    &format!("udpout:127.0.0.1:{port}"),
                    "--instance",
                    &instance,
                ])
                .stdin(Stdio::null()),
        )?);
        let mut daemon = Proc::spawn(
            "daemon",
            Command::new(&exe)
                .arg("daemon")
                .arg("--config")
                .arg(&config)
                .stdin(Stdio::null())
                .stdout(Stdio::piped()),
        )?;
        let out = daemon.child.stdout.take().expect("piped");
        procs.push(daemon);
        // The daemon names its safety channel before its API.
        let mut safety = None;
        wait_for_line(out, Duration::from_secs(20), move |l| {
            if let Some(a) = l.strip_prefix(crate::daemon::SAFETY_LINE) {
                safety = a.trim().parse::<std::net::SocketAddr>().ok();
            }
            let addr = l.strip_prefix(crate::daemon::API_LINE)?;
            Some(safety.map(|s| (format!("http://{addr}"), s)))
        })
        .map_err(|e| format!("daemon: {e}"))?
        .ok_or_else(|| {
            "daemon: it named its API but no safety channel before it, though the demo's \
             config turns the channel on (a bug: see the daemon's log above)"
                .to_string()
        })
    })();
    let (url, safety) = match started {
        Ok(started) => started,
        Err(e) => {
            for p in procs.iter_mut().rev() {
                p.stop(Duration::from_secs(12));
            }
            return Err(e);
        }
    };
    let token = std::fs::read_to_string(dir.join("token"))
        .map_err(|e| format!("cannot read the token: {e}"))?;
    let token = token.trim();
    if let Some(file) = &fly {
        let stop = args.stop_at.map(|at_s| crate::demo_fly::StopAt {
            at_s,
            to: safety,
            key: dir.join("safety.key"),
            flood: args.flood,
            repeat: args.stops,
            tap: tap.as_ref(),
        });
        let result = crate::demo_fly::fly(
            &url,
            token,
            file,
            args.scene.as_deref(),
            &truth,
            home,
            stop.as_ref(),
            args.accept_framing_warning,
        );
        let mut clean = true;
        for (p, grace) in procs.iter_mut().rev().zip([5, 15, 5]) {
            clean &= p.stop(Duration::from_secs(grace));
        }
        let report = result?;
        if args.json {
            println!("{report}");
        } else {
            println!(
                "{}",
                serde_json::to_string_pretty(&report).expect("a report serialises")
            );
        }
        return Ok(clean && report["completed"] == true);
    }
    let pids: Vec<String> = procs
        .iter()
        .map(|p| format!("{} {}", p.name, p.child.id()))
        .collect();
    println!("flightd demo: running {} (pids)", pids.join(", "));
    for (what, id) in &examples {
        println!("flightd demo: {what}: {id}");
    }
    println!("flightd demo: serving {url}");
    println!("flightd demo: token {token}");
    println!("flightd demo: web UI  {url}/  (open it in a browser and log in with the token)");
    println!("flightd demo: try  curl -H 'Authorization: Bearer {token}' {url}/missions");
    println!(
        "flightd demo: full stop  flightd stop --to {safety} --key {}",
        dir.join("safety.key").display()
    );
    println!("flightd demo: Ctrl-C stops all three");
    let _ = std::io::stdout().flush();

    let mut crashed = None;
    while !stop.load(Ordering::Relaxed) && crashed.is_none() {
        for p in procs.iter_mut() {
            if let Ok(Some(status)) = p.child.try_wait() {
                crashed = Some(format!("{} ended unexpectedly ({status})", p.name));
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    if let Some(c) = &crashed {
        eprintln!("flightd demo: {c}; stopping the others");
    }
    // Daemon first (nothing new is asked of the link), then the link (it holds a flying
    // vehicle and hands over to LOITER, up to 10 s), then the sim.
    let mut clean = crashed.is_none();
    for (p, grace) in procs.iter_mut().rev().zip([5, 15, 5]) {
        clean &= p.stop(Duration::from_secs(grace));
    }
    println!(
        "flightd demo: stopped{}",
        if clean { "" } else { " (not cleanly)" }
    );
    Ok(clean)
}

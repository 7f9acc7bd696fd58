//! `flightd daemon`: the operator API, the store and the planning jobs, wired together.
//!
//! Start-up: read and check the config (exit 2 naming the field when it is wrong), open the
//! store (cleaning what a kill left), read or create the token, start the safety listener
//! when `[safety] key_file` is set (printing `flightd daemon: safety channel on udp://ADDR`),
//! bind the API, print `flightd daemon: listening on http://ADDR` on stdout, serve until
//! SIGTERM or SIGINT.
//! Nothing flies at start: the daemon only plans until a flight is started through the API.

use crate::api::{self, AppState};
use crate::config::Config;
use crate::flight::{FlightSettings, Flights};
use crate::follower_thread::FollowerSettings;
use crate::jobs::{JobSettings, Jobs};
use crate::link_monitor::LinkMonitor;
use crate::safety_datagram::SafetyKey;
use crate::safety_listener::{ListenerSettings, SafetyEvent, SafetyHandler, SafetyListener};
use crate::stop_line::StopLine;
use crate::store::{Quotas, Store};
use clap::Args;
use std::io::Write as _;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What the daemon prints on stdout, before the address, once its safety channel listens
/// (`flightd demo` and the tests read the address from it).
pub const SAFETY_LINE: &str = "flightd daemon: safety channel on udp://";
/// What it prints, before the address, once its API listens.
pub const API_LINE: &str = "flightd daemon: listening on http://";

/// Arguments of `flightd daemon`.
#[derive(Args, Debug)]
pub struct DaemonArgs {
    /// Configuration file (see config/flightd.toml and docs/config.md).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Check the configuration and exit: 0 when usable, 2 naming the field and reason.
    #[arg(long)]
    pub check_config: bool,
}

/// Exit status of a configuration or start-up error.
const EXIT_CONFIG: u8 = 2;

/// Runs `flightd daemon`.
pub fn run(args: DaemonArgs) -> ExitCode {
    let started = Instant::now();
    let config = match Config::load(&args.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("flightd daemon: {e}");
            return ExitCode::from(EXIT_CONFIG);
        }
    };
    if args.check_config {
        println!("flightd daemon: config {} is valid", args.config.display());
        return ExitCode::SUCCESS;
    }
    crate::logging::init("flightd-daemon");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .max_blocking_threads(8)
        .thread_name("api")
        .enable_all()
        .build()
        .expect("building the tokio runtime");
    match runtime.block_on(serve(config, &args.config, started)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("flightd daemon: {e}");
            ExitCode::from(EXIT_CONFIG)
        }
    }
}

/// Reads the token file, or creates it (mode 0600, 32 random bytes in hex) when absent.
/// A file readable by group or others is refused, naming it and its mode.
pub fn load_or_create_token(path: &Path) -> Result<String, String> {
    match std::fs::metadata(path) {
        Ok(meta) => {
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(format!(
                    "token file {} has mode {mode:04o}: it must be readable by the daemon's user only (chmod 600 {})",
                    path.display(),
                    path.display()
                ));
            }
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read token file {}: {e}", path.display()))?;
            let token = text.trim().to_string();
            if token.len() < 16 || !token.chars().all(|c| c.is_ascii_graphic()) {
                return Err(format!(
                    "token file {} must hold one token of at least 16 printable characters",
                    path.display()
                ));
            }
            Ok(token)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)
                    .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
            }
            let mut raw = [0u8; 32];
            getrandom::fill(&mut raw).map_err(|e| format!("no randomness for the token: {e}"))?;
            let token: String = raw.iter().map(|b| format!("{b:02x}")).collect();
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(0o600)
                .open(path)
                .map_err(|e| format!("cannot create token file {}: {e}", path.display()))?;
            f.write_all(format!("{token}\n").as_bytes())
                .and_then(|()| f.sync_all())
                .map_err(|e| format!("cannot write token file {}: {e}", path.display()))?;
            tracing::info!(file = %path.display(), "created a new API token (mode 0600)");
            Ok(token)
        }
        Err(e) => Err(format!("cannot read token file {}: {e}", path.display())),
    }
}

/// Starts the safety listener when `[safety] key_file` is set (creating the key when
/// absent), with `handler` for its events; `None` (and a warning) when it is not set.
pub fn start_safety(
    config: &crate::config::SafetyConfig,
    line: Arc<StopLine>,
    handler: SafetyHandler,
) -> Result<Option<Arc<SafetyListener>>, String> {
    let Some(key_file) = &config.key_file else {
        tracing::warn!(
            "safety channel off ([safety] key_file is not set): no signed full stop over UDP"
        );
        return Ok(None);
    };
    let (key, created) = SafetyKey::load_or_create(key_file).map_err(|e| e.to_string())?;
    if created {
        tracing::info!(
            file = %key_file.display(),
            "created a new safety key (mode 0600): copy it to the operator's machine for `flightd stop`"
        );
    }
    let listener = SafetyListener::start(
        ListenerSettings {
            bind: config.bind,
            key,
            state_file: config.state_file.clone(),
            dead_man: (config.dead_man_s > 0.0).then(|| Duration::from_secs_f64(config.dead_man_s)),
            line,
        },
        handler,
    )
    .map_err(|e| e.to_string())?;
    println!("{SAFETY_LINE}{}", listener.local_addr());
    let _ = std::io::stdout().flush();
    Ok(Some(Arc::new(listener)))
}

/// The handler of safety events: the listener has already raised or cleared the
/// [`StopLine`] (which the follower flies by, woken at once), so this only logs.
fn log_safety_event(event: SafetyEvent) {
    match event {
        SafetyEvent::Ping { .. } => tracing::debug!(?event, "safety event"),
        _ => tracing::warn!(?event, "safety event"),
    }
}

async fn serve(config: Config, config_path: &Path, started: Instant) -> Result<(), String> {
    let quotas = Quotas {
        max_bytes: config.store.max_bytes,
        max_count: [
            config.store.max_missions,
            config.store.max_scenes,
            config.store.max_plans,
            config.store.max_plans,
        ],
    };
    let (store, recovery) = Store::open(&config.store.dir, quotas)
        .map_err(|e| format!("cannot open the store: {e}"))?;
    let usage = store.usage();
    tracing::info!(
        dir = %config.store.dir.display(),
        missions = usage.missions,
        scenes = usage.scenes,
        plans = usage.plans,
        temporary_files_removed = recovery.temporary_files_removed,
        partial_objects_removed = recovery.partial_objects_removed,
        stray_files_removed = recovery.stray_files_removed,
        "store opened"
    );
    let token = load_or_create_token(&config.api.token_file)?;
    let line = Arc::new(StopLine::new());
    let safety = start_safety(&config.safety, line.clone(), Arc::new(log_safety_event))?;
    let store = Arc::new(store);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = Jobs::new(
        JobSettings {
            exe: std::env::current_exe().map_err(|e| format!("cannot find my executable: {e}"))?,
            config: Some(
                std::fs::canonicalize(config_path).unwrap_or_else(|_| config_path.to_path_buf()),
            ),
            max_jobs: config.planner.jobs(cores),
            max_queued: config.planner.max_queued_jobs,
            time_limit: Duration::from_secs_f64(config.planner.time_limit_s),
            max_memory_bytes: config.planner.max_memory_mib << 20,
            reserved_cores: config.planner.reserved_cores,
            threads: config.planner.planner_threads(cores),
            max_report_bytes: 256 << 20,
        },
        store.clone(),
    );
    let flights = Arc::new(Flights::new(FlightSettings {
        flight: config.flight.clone(),
        follower: FollowerSettings {
            rate_hz: config.follower.rate_hz,
            rt_priority: config.follower.rt_priority,
            instance: config.link.instance.clone(),
        },
        line,
        safety: safety.clone(),
    }));
    let state = Arc::new(AppState {
        store,
        jobs,
        flights,
        link: LinkMonitor::start(&config.link.instance),
        presets: config.presets(),
        token_digest: api::token_digest(&token),
        max_mission_bytes: config.api.max_mission_bytes,
        max_scene_bytes: config.api.max_scene_bytes,
        started,
        recovery,
        safety,
    });
    drop(token);
    let listener = listen(config.api.bind)
        .map_err(|e| format!("api.bind {}: cannot listen: {e}", config.api.bind))?;
    let addr = listener
        .local_addr()
        .map_err(|e| format!("api.bind: {e}"))?;
    tracing::info!(%addr, ready_ms = started.elapsed().as_millis() as u64, "API listening");
    println!("{API_LINE}{addr}");
    let _ = std::io::stdout().flush();
    start_watchdog(&state.flights);
    crate::service::ready(&format!("API on http://{addr}"));
    let app = api::router(state, config.api.max_concurrent_requests);
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown_signal())
        .await
        .map_err(|e| format!("API server failed: {e}"))?;
    tracing::info!("stopped");
    Ok(())
}

/// systemd's watchdog (`systemd/flightd.service`): pinged while the API's runtime runs (a
/// task beats every 250 ms) and, during a flight, while the follower keeps publishing.
fn start_watchdog(flights: &Arc<Flights>) {
    let beat = Arc::new(std::sync::atomic::AtomicU64::new(0));
    {
        let beat = beat.clone();
        tokio::spawn(async move {
            let mut every = tokio::time::interval(Duration::from_millis(250));
            loop {
                every.tick().await;
                beat.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        });
    }
    let mut runtime = crate::service::advancing("the API runtime's beat", beat);
    let flights = flights.clone();
    let mut last_flight: Option<(u64, u64)> = None;
    crate::service::start_watchdog(
        "daemon",
        Box::new(move || {
            runtime()?;
            let now = flights.flying_follower();
            let stuck = now.is_some() && now == last_flight;
            last_flight = now;
            if stuck {
                return Err("the follower published no setpoint since the last check".into());
            }
            Ok(())
        }),
    );
}

async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    let mut term = signal(SignalKind::terminate()).expect("SIGTERM handler");
    let mut int = signal(SignalKind::interrupt()).expect("SIGINT handler");
    tokio::select! {
        _ = term.recv() => tracing::info!("SIGTERM: stopping"),
        _ = int.recv() => tracing::info!("SIGINT: stopping"),
    }
}

/// Connections the kernel queues for the API before they are accepted.
/// `TcpListener::bind` asks for 128 (std's value): 200 clients connecting at once (phones
/// reconnecting after a Wi-Fi drop, the `daemon_bench` load) overflow that, and each
/// dropped SYN costs its client a 1 s retransmission.
const API_BACKLOG: u32 = 1024;

/// The API's listening socket on `addr`, with [`API_BACKLOG`].
fn listen(addr: std::net::SocketAddr) -> std::io::Result<tokio::net::TcpListener> {
    let socket = match addr {
        std::net::SocketAddr::V4(_) => tokio::net::TcpSocket::new_v4()?,
        std::net::SocketAddr::V6(_) => tokio::net::TcpSocket::new_v6()?,
    };
    socket.set_reuseaddr(true)?;
    socket.bind(addr)?;
    socket.listen(API_BACKLOG)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn token_is_created_0600_then_read_back_and_loose_modes_are_refused() {
        let dir = std::env::temp_dir().join(format!("flightd-token-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("sub/token");
        let t = load_or_create_token(&path).unwrap();
        assert_eq!(t.len(), 64);
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(load_or_create_token(&path).unwrap(), t);
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = load_or_create_token(&path).unwrap_err();
        assert!(e.contains("0644") && e.contains("chmod 600"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn three_hundred_clients_connecting_at_once_are_all_queued() {
        // Nothing accepts: the kernel completes a handshake only for what the backlog
        // holds, and a connect beyond it waits (SYN retransmissions) until it times out.
        // With std's backlog of 128 the 130th connect would time out.
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let listener = rt
            .block_on(async { listen("127.0.0.1:0".parse().unwrap()) })
            .unwrap();
        let addr = listener.local_addr().unwrap();
        let clients: Vec<_> = (0..300)
            .map(|i| {
                std::net::TcpStream::connect_timeout(&addr, std::time::Duration::from_secs(10))
                    .unwrap_or_else(|e| panic!("connection {i} was not queued: {e}"))
            })
            .collect();
        assert_eq!(clients.len(), 300);
    }
}

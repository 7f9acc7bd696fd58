//! `flightd sim`: the embedded simulated autopilot, an ArduPilot-Copter look-alike that
//! flies a rigid-body quadrotor and speaks MAVLink over UDP like ArduPilot SITL.
//!
//! Pieces, one idea each: [`physics`] (rigid body, RK4), [`controller`] (cascaded
//! position → attitude → rate → mixer), [`autopilot`] (modes and flight logic),
//! [`battery`], [`gimbal`], [`world`] (all of them stepped together), [`inbound`] (decode
//! and count), [`handlers`] (what each message does), [`telemetry`] (what is published),
//! [`mavlink_server`] (the UDP endpoint), [`faults`] (loss, freeze, the stdin console),
//! [`truth_log`]. [`run`] is the real-time loop of the `flightd sim` process.
//!
//! The process prints `ready udp://IP:PORT` on stdout once it listens (the address it
//! bound, so a caller can ask for port 0), and afterwards only the answers to its console
//! commands; logs go to stderr.

/// What the sim prints on stdout, before the address it bound, once it listens.
pub const READY_LINE: &str = "ready udp://";

pub mod autopilot;
pub mod battery;
pub mod controller;
pub mod faults;
pub mod gimbal;
pub mod handlers;
pub mod inbound;
pub mod mavlink_server;
pub mod physics;
pub mod telemetry;
pub mod truth_log;
pub mod world;

use faults::{ConsoleCommand, SimClock, WireFaults};
use mavlink_server::MavlinkServer;
use nalgebra::Vector3;
use planner_core::geo::{GeoError, Geodetic};
use planner_core::vehicle::{Vehicle, VehicleError};
use serde_json::json;
use std::io::{self, BufRead, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use truth_log::TruthLog;
use world::World;

/// Physics and control rate of the sim, Hz (ArduCopter's main loop rate).
pub const SIM_RATE_HZ: f64 = 400.0;

/// Everything `flightd sim` is started with.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// UDP address to listen on.
    pub listen: SocketAddr,
    /// Home: where the vehicle starts, on the ground (altitude AMSL, m): the launch point,
    /// home from arming on.
    pub home: Geodetic,
    /// Where the autopilot was powered up, east and north of `home`, m: its EKF origin
    /// (and its home until arming). `[0, 0]`: powered up at the launch point.
    pub power_up_offset_en_m: [f64; 2],
    /// Truth log path (JSON lines), if any.
    pub truth_log: Option<PathBuf>,
    /// Random packet loss, percent, both directions.
    pub loss_pct: f64,
    /// Wind, ENU (east, north, up), m/s.
    pub wind_enu_mps: [f64; 3],
    /// Battery state of charge at start, percent.
    pub battery_pct: f64,
    /// Start without a GPS fix.
    pub gps_loss: bool,
    /// The simulated vehicle.
    pub vehicle: Vehicle,
}

/// Why the sim could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// `--mavlink` is not `udpin:IP:PORT`.
    #[error("--mavlink {given:?}: {reason}; write it as udpin:IP:PORT, e.g. udpin:127.0.0.1:14550")]
    BadConnection {
        /// The string given.
        given: String,
        /// What is wrong.
        reason: String,
    },
    /// The UDP port could not be bound.
    #[error("cannot listen on {addr}: {source}; is another sim or SITL using the port?")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: io::Error,
    },
    /// `--home` is out of range.
    #[error("--home: {0}")]
    Home(#[from] GeoError),
    /// The vehicle model is invalid.
    #[error("--vehicle: {0}")]
    Vehicle(#[from] VehicleError),
    /// The truth log could not be written.
    #[error("truth log {path}: {source}")]
    TruthLog {
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: io::Error,
    },
    /// stdout is gone (the parent closed it).
    #[error("stdout: {0}")]
    Stdout(io::Error),
}

/// Parses `udpin:IP:PORT` into the address to listen on.
pub fn parse_udpin(s: &str) -> Result<SocketAddr, SimError> {
    let bad = |reason: &str| SimError::BadConnection {
        given: s.to_string(),
        reason: reason.to_string(),
    };
    let Some(rest) = s.strip_prefix("udpin:") else {
        return Err(bad(
            "the sim only listens (udpin:), like ArduPilot SITL's UDP port",
        ));
    };
    rest.parse::<SocketAddr>()
        .map_err(|e| bad(&format!("not an IP:PORT ({e})")))
}

/// Parses three comma-separated numbers (`LAT,LON,ALT`, `E,N,U`).
pub fn parse_triple(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [a, b, c] = parts.as_slice() else {
        return Err(format!("expected three comma-separated numbers, got {s:?}"));
    };
    let num = |x: &str| {
        x.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{x:?} is not a finite number"))
    };
    Ok([num(a)?, num(b)?, num(c)?])
}

/// Parses two comma-separated numbers (`E,N`).
pub fn parse_pair(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [a, b] = parts.as_slice() else {
        return Err(format!("expected two comma-separated numbers, got {s:?}"));
    };
    let num = |x: &str| {
        x.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{x:?} is not a finite number"))
    };
    Ok([num(a)?, num(b)?])
}

/// The one JSON line the `status` console command prints.
pub fn status_json(world: &World, server: &MavlinkServer) -> serde_json::Value {
    let s = world.body.state();
    let ap = &world.autopilot;
    let v3 = |v: &Vector3<f64>| json!([v.x, v.y, v.z]);
    let roi = ap.gimbal().roi_enu_m().map(|r| {
        let g = world.to_geodetic(&r);
        json!([g.lat_deg, g.lon_deg, g.alt_m])
    });
    let h = server.handler_stats();
    let last_target = ap.last_target().map(|l| {
        json!({
            "message_id": h.last_target_message_id,
            "type_mask": h.last_type_mask,
            "frame": h.last_frame,
            "t": l.received_s,
            "outcome": format!("{:?}", l.outcome),
            "pos_enu": l.target.position_enu_m.as_ref().map(v3),
            "vel_enu": l.target.velocity_enu_mps.as_ref().map(v3),
            "acc_enu": l.target.acceleration_enu_mps2.as_ref().map(v3),
            "yaw_rad": l.target.yaw_rad,
            "yaw_rate_radps": l.target.yaw_rate_radps,
        })
    });
    let i = server.inbound_stats();
    let geo = |v: &Vector3<f64>| {
        let g = world.to_geodetic(v);
        json!([g.lat_deg, g.lon_deg, g.alt_m])
    };
    let origin = world.frame.origin();
    json!({
        "t": world.time_s,
        "pos_geo": geo(&s.position_enu_m),
        "home_geo": ap.home_enu_m().as_ref().map(geo),
        "ekf_origin_geo": [origin.lat_deg, origin.lon_deg, origin.alt_m],
        "mode": ap.mode().name(),
        "armed": ap.armed(),
        "flying": ap.flying(),
        "pos_enu": v3(&s.position_enu_m),
        "vel_enu": v3(&s.velocity_enu_mps),
        "yaw_rad": s.yaw_rad(),
        "triggers": ap.triggers(),
        "gimbal_pitch_deg": ap.gimbal().pitch_rad().to_degrees(),
        "gimbal_mode": ap.gimbal().target().mount_mode_name(),
        "roi": roi,
        "last_target": last_target,
        "battery_pct": ap.battery().remaining_pct(),
        "gps": ap.gps_ok(),
        "wind_enu": v3(&world.env.wind_enu_mps),
        "loss_pct": server.faults().loss_pct(),
        "frozen": server.faults().frozen(world.time_s),
        "peer": server.peer().map(|p| p.to_string()),
        "targets_received": h.targets,
        "commands_acked": h.commands,
        "inbound": {
            "datagrams": i.datagrams, "frames_ok": i.frames_ok, "crc_errors": i.crc_errors,
            "unknown_ids": i.unknown_ids, "malformed": i.malformed, "truncated": i.truncated,
            "garbage_bytes": i.garbage_bytes, "oversize": i.oversize, "wrong_target": i.wrong_target,
            "bad_flags": i.bad_flags, "dropped_by_faults": i.dropped_by_faults,
        },
    })
}

fn apply_console(
    cmd: ConsoleCommand,
    world: &mut World,
    server: &mut MavlinkServer,
) -> Result<bool, SimError> {
    match cmd {
        ConsoleCommand::Loss(p) => server.faults_mut().set_loss_pct(p),
        ConsoleCommand::Freeze(s) => server.faults_mut().freeze(world.time_s, s),
        ConsoleCommand::Mode(m) => {
            let view = world.view();
            if let Err(e) = world.autopilot.set_mode(m, &view) {
                tracing::warn!(%e, "pilot mode change refused");
            }
        }
        ConsoleCommand::Battery(p) => world.autopilot.set_battery_pct(p),
        ConsoleCommand::Gps(on) => world.autopilot.set_gps(on),
        ConsoleCommand::Wind(w) => world.env.wind_enu_mps = w,
        ConsoleCommand::SetHome => {
            let p = world.body.state().position_enu_m;
            if !world.autopilot.set_home(p) {
                tracing::warn!("sethome refused: no EKF origin yet");
            }
        }
        ConsoleCommand::Status => {
            let line = status_json(world, server).to_string();
            let mut out = io::stdout().lock();
            writeln!(out, "{line}")
                .and_then(|_| out.flush())
                .map_err(SimError::Stdout)?;
        }
        ConsoleCommand::Quit => return Ok(true),
        // The clock is the run loop's own (see `run`).
        ConsoleCommand::Clock(_) | ConsoleCommand::Advance(_) => {}
    }
    Ok(false)
}

/// Runs the sim in real time until `quit` on stdin (or the process is killed).
pub fn run(config: SimConfig) -> Result<(), SimError> {
    config.vehicle.validate()?;
    let mut world = World::new(
        &config.vehicle,
        config.home,
        config.battery_pct,
        config.power_up_offset_en_m,
    )?;
    world.env.wind_enu_mps = Vector3::from(config.wind_enu_mps);
    if config.gps_loss {
        world.autopilot.set_gps(false);
        world.autopilot.boot_without_fix();
        world.autopilot.take_notices();
    }
    let mut truth = match &config.truth_log {
        Some(path) => Some(TruthLog::create(path).map_err(|source| SimError::TruthLog {
            path: path.clone(),
            source,
        })?),
        None => None,
    };
    let mut server =
        MavlinkServer::bind(config.listen, WireFaults::new(config.loss_pct)).map_err(|source| {
            SimError::Bind {
                addr: config.listen,
                source,
            }
        })?;
    let local = server.local_addr().map_err(|source| SimError::Bind {
        addr: config.listen,
        source,
    })?;
    tracing::info!(%local, home = ?config.home, vehicle = %config.vehicle.name, "sim listening");

    let (tx, rx) = mpsc::channel::<String>();
    std::thread::Builder::new()
        .name("sim-console".into())
        .spawn(move || {
            let stdin = io::stdin();
            for line in stdin.lock().lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        })
        .map_err(SimError::Stdout)?;
    {
        let mut out = io::stdout().lock();
        writeln!(out, "{READY_LINE}{local}")
            .and_then(|_| out.flush())
            .map_err(SimError::Stdout)?;
    }

    let dt = 1.0 / SIM_RATE_HZ;
    // Wall clock: sim time is `steps_at_start` steps at `start`, then follows the wall
    // clock. Manual: it moves only by the console's `advance`.
    let mut start = Instant::now();
    let mut steps_at_start: u64 = 0;
    let mut clock = SimClock::Wall;
    if let Some(t) = truth.as_mut() {
        t.set_clock(crate::msg::monotonic_now_ns());
    }
    let mut steps: u64 = 0;
    let step = |world: &mut World, truth: &mut Option<TruthLog>| -> Result<(), SimError> {
        world.step(dt);
        if let Some(t) = truth.as_mut() {
            t.record(world).map_err(|source| SimError::TruthLog {
                path: config.truth_log.clone().unwrap_or_default(),
                source,
            })?;
        }
        Ok(())
    };
    loop {
        if clock == SimClock::Wall {
            // Catch up with the wall clock in fixed steps; the step itself never changes.
            let due = steps_at_start + (start.elapsed().as_secs_f64() / dt) as u64;
            while steps < due {
                step(&mut world, &mut truth)?;
                steps += 1;
            }
        }
        server.poll(&mut world);
        server.publish(&mut world);
        while let Ok(line) = rx.try_recv() {
            match ConsoleCommand::parse(&line) {
                Ok(Some(ConsoleCommand::Clock(c))) => {
                    clock = c;
                    start = Instant::now();
                    steps_at_start = steps;
                    tracing::info!(clock = ?c, t = world.time_s, "sim clock");
                }
                Ok(Some(ConsoleCommand::Advance(seconds))) => {
                    if clock == SimClock::Manual {
                        // Each step as the wall-clock loop runs it when it keeps up: the
                        // step, then the inbound traffic, then the telemetry due.
                        for _ in 0..(seconds / dt).round() as u64 {
                            step(&mut world, &mut truth)?;
                            steps += 1;
                            server.poll(&mut world);
                            server.publish(&mut world);
                        }
                    } else {
                        tracing::warn!(
                            "advance needs clock manual: sim time follows the wall clock"
                        );
                    }
                    let mut out = io::stdout().lock();
                    writeln!(out, "advanced {}", world.time_s)
                        .and_then(|_| out.flush())
                        .map_err(SimError::Stdout)?;
                }
                Ok(Some(cmd)) => {
                    if apply_console(cmd, &mut world, &mut server)? {
                        tracing::info!("quit");
                        return Ok(());
                    }
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(%e, "console"),
            }
        }
        match clock {
            SimClock::Wall => {
                let next =
                    start + Duration::from_secs_f64((steps + 1 - steps_at_start) as f64 * dt);
                let now = Instant::now();
                if next > now {
                    std::thread::sleep(next - now);
                }
            }
            SimClock::Manual => std::thread::sleep(Duration::from_micros(200)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_connection_and_triples() {
        assert_eq!(
            parse_udpin("udpin:127.0.0.1:14550").unwrap(),
            "127.0.0.1:14550".parse().unwrap()
        );
        assert!(matches!(
            parse_udpin("udpout:127.0.0.1:1"),
            Err(SimError::BadConnection { .. })
        ));
        assert!(parse_udpin("udpin:localhost").is_err());
        assert_eq!(
            parse_triple("-35.36,149.16, 584").unwrap(),
            [-35.36, 149.16, 584.0]
        );
        assert!(parse_triple("1,2").is_err());
        assert!(parse_triple("1,x,3").is_err());
        assert_eq!(parse_pair("30,-40").unwrap(), [30.0, -40.0]);
        assert!(parse_pair("30").is_err());
    }
}

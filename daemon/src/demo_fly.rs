//! `flightd demo --fly MISSION`: flies one mission through the daemon's API against the
//! simulated autopilot and measures it.
//!
//! The demo's processes run as in `flightd demo`; this module is the operator's side: it
//! uploads the mission (and the scan's scene), plans it, starts the flight, waits for it to
//! end and measures the tracking error from the sim's truth log — the simulator's true
//! position against the planned position at the same plan time, over the shot or scan only
//! (from when the follower started the plan leg, at full speed: the demo neither pauses
//! nor stops).

use crate::stop_bound;
use planner_core::flight_path::FlightPath;
use planner_core::geo::{Geodetic, LocalFrame};
use planner_core::mission::{Mission, VehiclePresets, parse_mission};
use serde_json::{Value, json};
use std::path::Path;
use std::time::{Duration, Instant};

/// Default home of the simulator (ArduPilot SITL's CMAC).
pub const SIM_DEFAULT_HOME: Geodetic = Geodetic {
    lat_deg: -35.363261,
    lon_deg: 149.165230,
    alt_m: 584.0,
};

/// The mission, read before anything starts: where the sim's vehicle is put.
pub struct FlyPlanFile {
    /// The bytes uploaded.
    pub bytes: Vec<u8>,
    /// The mission.
    pub mission: Mission,
    /// Home of the sim: on the ground below the plan's first pose when the mission has an
    /// origin (the ground at the origin's altitude, or at the lowest look-at point when that
    /// is lower), else the sim's default home.
    pub home: Geodetic,
}

/// Reads and validates the mission and works out the sim's home.
pub fn read_mission(path: &Path) -> Result<FlyPlanFile, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let text = String::from_utf8_lossy(&bytes);
    let mission = parse_mission(&text, &VehiclePresets::builtin())
        .map_err(|e| format!("{}: {e}", path.display()))?;
    // The ground: the origin's height, or lower when the shot looks at points below it
    // (Horus shots put their origin at the first camera, their look-at points on the
    // ground and the buildings).
    let (origin, first, ground_z) = match &mission {
        Mission::Shot(m) => (
            m.origin,
            m.keyframes[0].look_from,
            m.keyframes.iter().map(|k| k.look_at.z).fold(0.0, f64::min),
        ),
        Mission::Scan(m) => (m.origin, m.root, 0.0),
    };
    let home = match origin {
        Some(o) => {
            let frame = LocalFrame::new(o).map_err(|e| format!("origin: {e}"))?;
            let g = frame.to_geodetic(&nalgebra::Vector3::new(first.x, first.y, ground_z));
            Geodetic::new(g.lat_deg, g.lon_deg, o.alt_m + ground_z)
        }
        None => SIM_DEFAULT_HOME,
    };
    Ok(FlyPlanFile {
        bytes,
        mission,
        home,
    })
}

/// `--stop-at`: a signed FULL_STOP `at_s` seconds into the plan leg, to the safety
/// channel at `to` with the key in `key`.
pub struct StopAt<'a> {
    /// Plan time of the stop, s.
    pub at_s: f64,
    /// The daemon's safety channel.
    pub to: std::net::SocketAddr,
    /// The key file (the daemon creates it at start).
    pub key: std::path::PathBuf,
    /// Bad datagrams around the stop (`--flood`): the stop goes halfway through them.
    pub flood: usize,
    /// Full stops in all (`--stops`): after the first, stop and resume again until this
    /// many, measured on the wire through `tap`.
    pub repeat: usize,
    /// The relay between the link and the sim (with `repeat` > 1).
    pub tap: Option<&'a crate::wire_tap::WireTap>,
}

/// Sends `n` datagrams of the right magic, command and length with a wrong tag to `to` (each one
/// an HMAC the listener computes and refuses) from another thread, as fast as the socket
/// takes them; returns when half are out, with the thread (joined: the number sent).
fn flood(to: std::net::SocketAddr, n: usize) -> Result<std::thread::JoinHandle<usize>, String> {
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").map_err(|e| format!("flood: {e}"))?;
    let (half_tx, half_rx) = std::sync::mpsc::channel();
    let sender = std::thread::spawn(move || {
        let mut d = [0u8; crate::safety_datagram::DATAGRAM_LEN];
        d[..4].copy_from_slice(&crate::safety_datagram::MAGIC);
        // A valid command, so the listener gets as far as the tag.
        d[4] = crate::safety_datagram::Command::FullStop.byte();
        let mut sent = 0;
        for i in 0..n {
            d[8..16].copy_from_slice(&(i as u64).to_le_bytes());
            if socket.send_to(&d, to).is_ok() {
                sent += 1;
            }
            if i == n / 2 {
                let _ = half_tx.send(());
            }
        }
        sent
    });
    let _ = half_rx.recv();
    Ok(sender)
}

/// Sends `command` over the safety channel and waits for its acknowledgement (2 s);
/// CLOCK_MONOTONIC ns just before the send.
fn signed(stop: &StopAt, command: crate::safety_datagram::Command) -> Result<u64, String> {
    use crate::stop_cmd;
    let key = crate::safety_datagram::SafetyKey::load(&stop.key).map_err(|e| e.to_string())?;
    let first =
        stop_cmd::reserve_counters(&stop_cmd::counter_path(&stop.key), 10, stop_cmd::unix_ms())?;
    let sent_ns = hal::msg::monotonic_now_ns();
    match stop_cmd::send(command, stop.to, &key, first, 10, Duration::from_secs(2))
        .map_err(|e| format!("safety channel: {e}"))?
    {
        stop_cmd::SendOutcome::Acknowledged { .. } => Ok(sent_ns),
        stop_cmd::SendOutcome::NoAck { attempts } => Err(format!(
            "safety channel: no acknowledgement of {command:?} after {attempts} attempts"
        )),
    }
}

/// `--stops`: after the first stop and its RESUME, `at.repeat − 1` more full stops, each
/// sent between two of the follower's ticks (2–17 ms after a setpoint reached the wire), so
/// that no setpoint from before the stop is still on its way through the link; each waits
/// for rest and RESUMEs. Per stop, from the datagram's receipt (the daemon's CLOCK_MONOTONIC
/// stamp) to the first setpoint the tap then saw on the wire, and to the follower's publish.
/// Ends early when the flight leaves its last leg's flying.
fn repeated_stops(api: &Api, at: &StopAt, tap: &crate::wire_tap::WireTap) -> Result<Value, String> {
    let (mut wire_ms, mut daemon_ms) = (Vec::new(), Vec::new());
    for i in 1..at.repeat {
        // Flying again, for a while.
        let flying = poll_flight(
            api,
            Duration::from_secs(60),
            Duration::from_millis(20),
            |f| {
                f["follower"]["state"] == "finished"
                    || f["follower"]["state"] == "flying" && f["follower"]["leg"] == 1
            },
        )?;
        if !matches!(flying, Ok(f) if f["follower"]["state"] == "flying") {
            return Ok(stop_stats(&wire_ms, &daemon_ms));
        }
        std::thread::sleep(Duration::from_millis(300 + (i as u64 * 137) % 600));
        // Between two ticks: a setpoint on the wire, then 2–17 ms.
        let since = hal::msg::monotonic_now_ns();
        let tick_by = Instant::now() + Duration::from_secs(1);
        while tap.first_setpoint_from(since).is_none() && Instant::now() < tick_by {
            std::thread::sleep(Duration::from_micros(200));
        }
        std::thread::sleep(Duration::from_millis(2 + (i as u64 * 7) % 16));
        signed(at, crate::safety_datagram::Command::FullStop)?;
        let f = poll_flight(
            api,
            Duration::from_secs(60),
            Duration::from_millis(20),
            |f| f["follower"]["state"] == "paused" || f["follower"]["state"] == "finished",
        )?
        .map_err(|f| format!("stop {i} did not come to rest: {f}"))?;
        let received = f["follower"]["full_stop_received_ns"].as_u64();
        let daemon = f["follower"]["full_stop_latency_us"].as_f64();
        if let (Some(r), Some(d)) = (received, daemon) {
            let wire = tap
                .first_setpoint_from(r)
                .ok_or(format!("stop {i}: no setpoint on the wire after it"))?;
            wire_ms.push((wire - r) as f64 * 1e-6);
            daemon_ms.push(d * 1e-3);
        }
        std::thread::sleep(Duration::from_millis(300));
        signed(at, crate::safety_datagram::Command::Resume)?;
    }
    Ok(stop_stats(&wire_ms, &daemon_ms))
}

/// Polls `/flight` every `every` until `done` holds of it (`Ok`), or until `within` has
/// passed (`Err` with the last one seen).
fn poll_flight(
    api: &Api,
    within: Duration,
    every: Duration,
    done: impl Fn(&Value) -> bool,
) -> Result<Result<Value, Value>, String> {
    let by = Instant::now() + within;
    loop {
        let f = api.ok("GET", "/flight", None)?;
        if done(&f) {
            return Ok(Ok(f));
        }
        if Instant::now() > by {
            return Ok(Err(f));
        }
        std::thread::sleep(every);
    }
}

/// p50, p99 and max of the stops' latencies (ms), and the samples.
fn stop_stats(wire_ms: &[f64], daemon_ms: &[f64]) -> Value {
    let stats = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            v.get(((p * v.len() as f64).ceil() as usize).saturating_sub(1))
                .copied()
        };
        json!({ "p50": q(0.5), "p99": q(0.99), "max": v.last() })
    };
    json!({
        "n": wire_ms.len(),
        "to_wire_ms": stats(wire_ms),
        "to_publish_ms": stats(daemon_ms),
        "to_wire_samples_ms": wire_ms,
    })
}

/// One truth-log line of the vehicle: CLOCK_MONOTONIC ns, position and velocity ENU about
/// the sim's EKF origin.
struct TruthLine {
    mono_ns: u64,
    pos: nalgebra::Vector3<f64>,
    vel: nalgebra::Vector3<f64>,
}

fn truth_lines(truth: &Path) -> Result<Vec<TruthLine>, String> {
    let text = std::fs::read_to_string(truth)
        .map_err(|e| format!("cannot read the truth log {}: {e}", truth.display()))?;
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v.get("capture").is_none())
        .filter_map(|v| {
            let p: [f64; 3] = serde_json::from_value(v["pos_enu"].clone()).ok()?;
            let u: [f64; 3] = serde_json::from_value(v["vel_enu"].clone()).ok()?;
            Some(TruthLine {
                mono_ns: v["mono_ns"].as_u64()?,
                pos: p.into(),
                vel: u.into(),
            })
        })
        .collect())
}

/// What a full stop did, from the truth log: the vehicle's speed when the datagram left,
/// the time to below 0.2 m/s, the distance flown meanwhile, the rest position's distance
/// to the path, and the bounds of [`stop_bound`]: on a straight line from that speed (and
/// from that acceleration), and along the path from where the vehicle was (the nearest
/// point of the path to the truth position at the datagram, within 1 s before and 3 s
/// after plan time `near_plan_time_s`).
#[allow(clippy::too_many_arguments)]
fn measure_stop(
    truth: &Path,
    path: &FlightPath,
    sent_ns: u64,
    resumed_ns: u64,
    near_plan_time_s: f64,
    sim_ekf_origin: Geodetic,
    flight_origin: Geodetic,
    vehicle: &planner_core::vehicle::Vehicle,
) -> Result<Value, String> {
    let lines = truth_lines(truth)?;
    let sim = LocalFrame::new(sim_ekf_origin).map_err(|e| e.to_string())?;
    let plan = LocalFrame::new(flight_origin).map_err(|e| e.to_string())?;
    let span: Vec<&TruthLine> = lines
        .iter()
        .filter(|l| l.mono_ns >= sent_ns && l.mono_ns <= resumed_ns)
        .collect();
    let first = span.first().ok_or("no truth line after the stop")?;
    let v0 = first.vel.norm();
    // The vehicle's acceleration along its motion when the datagram left: over the 0.1 s of
    // truth before it.
    let before = lines
        .iter()
        .rev()
        .find(|l| l.mono_ns + 100_000_000 <= first.mono_ns);
    let a0 = match before {
        Some(b) if v0 > 0.0 => {
            let dt = (first.mono_ns - b.mono_ns) as f64 * 1e-9;
            (first.vel - b.vel).dot(&first.vel) / (v0 * dt)
        }
        _ => 0.0,
    };
    // At rest: the first line from which the speed stays below 0.2 m/s until the resume.
    let rest = (0..span.len())
        .rev()
        .take_while(|&i| span[i].vel.norm() < 0.2)
        .last()
        .ok_or("the vehicle was not at rest before the resume")?;
    let distance: f64 = span[..=rest]
        .windows(2)
        .map(|w| (w[1].pos - w[0].pos).norm())
        .sum();
    let in_plan = |l: &TruthLine| plan.to_enu(&sim.to_geodetic(&l.pos));
    let nearest = |p: nalgebra::Vector3<f64>, from: f64, to: f64| {
        let n = ((to - from) / 0.005).ceil().max(1.0) as usize;
        (0..=n)
            .map(|k| from + (to - from) * k as f64 / n as f64)
            .map(|t| {
                (
                    t,
                    (nalgebra::Vector3::from(path.at(t).position_m) - p).norm(),
                )
            })
            .fold((from, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
    };
    let to_path = nearest(in_plan(span[rest]), 0.0, path.duration_s()).1;
    let a_max = planner_core::vehicle::GRAVITY_MPS2 * vehicle.tilt_max_rad.tan();
    let jerk = planner_core::time_scale::AUTOPILOT_JERK_MPS3;
    let bound = stop_bound::shortest_stop_m(v0, a_max, jerk);
    let from_state = stop_bound::shortest_stop_from_m(v0, a0, a_max, jerk);
    // Along the path: from the nearest plan time at the truth's speed.
    let (tau0, _) = nearest(
        in_plan(first),
        (near_plan_time_s - 1.0).max(0.0),
        (near_plan_time_s + 3.0).min(path.duration_s()),
    );
    let plan_speed = nalgebra::Vector3::from(path.at(tau0).velocity_mps).norm();
    let along = (plan_speed > 0.0)
        .then(|| {
            stop_bound::shortest_stop_along(
                |t| path.derivatives(t),
                tau0,
                v0 / plan_speed,
                stop_bound::StopLimits {
                    accel_xy_mps2: a_max,
                    jerk_mps3: jerk,
                },
            )
        })
        .flatten();
    let ratio = |b: f64| if b > 0.0 { distance / b } else { f64::NAN };
    Ok(json!({
        "speed_at_stop_mps": v0,
        "acceleration_at_stop_mps2": a0,
        "shortest_stop_from_state_m": from_state,
        "stop_distance_ratio_from_state": ratio(from_state),
        "stop_time_s": (span[rest].mono_ns - sent_ns) as f64 * 1e-9,
        "stop_distance_m": distance,
        "stopped_distance_to_path_m": to_path,
        "shortest_stop_distance_m": bound,
        "stop_distance_ratio": ratio(bound),
        "stop_started_at_plan_time_s": tau0,
        "shortest_stop_along_path_m": along.map(|a| a.distance_m),
        "shortest_stop_along_path_s": along.map(|a| a.duration_s),
        "shortest_stop_along_path_unmet_s": along.map(|a| a.unmet_s),
        "stop_distance_ratio_along_path": along.map(|a| ratio(a.distance_m)),
    }))
}

/// A client of the daemon's API.
struct Api {
    url: String,
    auth: String,
    agent: ureq::Agent,
}

impl Api {
    fn new(url: &str, token: &str) -> Api {
        Api {
            url: url.trim_end_matches('/').to_string(),
            auth: format!("Bearer {token}"),
            agent: ureq::Agent::config_builder()
                .http_status_as_error(false)
                .timeout_global(Some(Duration::from_secs(60)))
                .build()
                .into(),
        }
    }

    fn call(&self, method: &str, path: &str, body: Option<&[u8]>) -> Result<(u16, Value), String> {
        let url = format!("{}{path}", self.url);
        let result = if method == "GET" {
            self.agent
                .get(&url)
                .header("Authorization", &self.auth)
                .call()
        } else {
            self.agent
                .post(&url)
                .header("Authorization", &self.auth)
                .send(body.unwrap_or(b""))
        };
        let mut resp = result.map_err(|e| format!("{method} {path}: {e}"))?;
        let status = resp.status().as_u16();
        let bytes = resp
            .body_mut()
            .with_config()
            .limit(256 << 20)
            .read_to_vec()
            .map_err(|e| format!("{method} {path}: {e}"))?;
        let value = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
        Ok((status, value))
    }

    fn ok(&self, method: &str, path: &str, body: Option<&[u8]>) -> Result<Value, String> {
        let (status, v) = self.call(method, path, body)?;
        if (200..300).contains(&status) {
            Ok(v)
        } else {
            Err(format!("{method} {path}: {status} {v}"))
        }
    }
}

/// Flies `req` through the API at `url` and measures it. `truth` is the sim's truth log,
/// `sim_ekf_origin` the sim's EKF origin (its home at power-up); `accept_framing_warning`
/// goes with the start request.
#[allow(clippy::too_many_arguments)]
pub fn fly(
    url: &str,
    token: &str,
    file: &FlyPlanFile,
    scene: Option<&Path>,
    truth: &Path,
    sim_ekf_origin: Geodetic,
    stop: Option<&StopAt>,
    accept_framing_warning: bool,
) -> Result<Value, String> {
    let api = Api::new(url, token);
    if let (Mission::Scan(m), Some(scene)) = (&file.mission, scene) {
        let bytes =
            std::fs::read(scene).map_err(|e| format!("cannot read {}: {e}", scene.display()))?;
        api.ok("POST", &format!("/scenes?name={}", m.scene), Some(&bytes))?;
    }
    let mission = api.ok("POST", "/missions", Some(&file.bytes))?;
    let mission_id = mission["id"].as_str().ok_or("no mission id")?.to_string();
    let job = api.ok("POST", &format!("/missions/{mission_id}/plan"), Some(b"{}"))?;
    let job_id = job["id"].as_u64().ok_or("no job id")?;
    let plan_id = job["plan_id"].as_str().ok_or("no plan id")?.to_string();
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let j = api.ok("GET", &format!("/jobs/{job_id}"), None)?;
        match j["state"].as_str() {
            Some("done") => break,
            Some("queued" | "running") => {}
            _ => return Err(format!("planning failed: {j}")),
        }
        if Instant::now() > deadline {
            return Err("planning took more than 600 s".into());
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let (_, path_json) = api.call("GET", &format!("/plans/{plan_id}/path"), None)?;
    let path = FlightPath::from_json(&path_json.to_string())
        .map_err(|e| format!("the plan's flight path: {e}"))?;

    // The link needs a few seconds after start for the autopilot's fix, home and origin.
    let ready_by = Instant::now() + Duration::from_secs(60);
    loop {
        let st = api.ok("GET", "/status", None)?;
        let l = &st["link"]["state"];
        if st["link"]["alive"] == true
            && l["link_status"] == "connected"
            && l["gps_fix_type"].as_u64().unwrap_or(0) >= 3
            && l["home_known"] == true
            && l["ekf_origin_known"] == true
        {
            break;
        }
        if Instant::now() > ready_by {
            return Err(format!(
                "the link was not ready within 60 s: {}",
                st["link"]
            ));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let (status, started) = api.call(
        "POST",
        "/flights",
        Some(
            json!({ "plan_id": plan_id, "accept_framing_warning": accept_framing_warning })
                .to_string()
                .as_bytes(),
        ),
    )?;
    if status != 201 {
        return Ok(json!({ "completed": false, "refused": started }));
    }
    let flight_deadline = Instant::now() + Duration::from_secs_f64(path.duration_s() + 600.0);
    // --stop-at: (datagram sent, RESUME sent), CLOCK_MONOTONIC ns, and the flight then.
    let mut stopped: Option<(u64, u64, Value)> = None;
    let flight = loop {
        std::thread::sleep(Duration::from_millis(if stop.is_some() { 20 } else { 250 }));
        let f = api.ok("GET", "/flight", None)?;
        if let Some(at) = stop
            && stopped.is_none()
            && f["follower"]["leg"] == 1
            && f["follower"]["plan_time_s"].as_f64().unwrap_or(0.0) >= at.at_s
        {
            let flooding = if at.flood > 0 {
                Some(flood(at.to, at.flood)?)
            } else {
                None
            };
            let sent = signed(at, crate::safety_datagram::Command::FullStop)?;
            let flood_sent = flooding.map(|f| f.join().unwrap_or(0));
            // At rest on the path, then 2 s of holding.
            let held = poll_flight(
                &api,
                Duration::from_secs(60),
                Duration::from_millis(50),
                |f| f["follower"]["state"] == "paused",
            )?
            .map_err(|f| format!("the full stop did not come to rest: {f}"))?;
            std::thread::sleep(Duration::from_secs(4));
            let resumed = signed(at, crate::safety_datagram::Command::Resume)?;
            let mut held = held;
            if let Some(n) = flood_sent {
                held["flood"] = json!({
                    "sent": n,
                    "refused": api.ok("GET", "/status", None)?["safety"]["refused"],
                });
            }
            if let (true, Some(tap)) = (at.repeat > 1, at.tap) {
                held["stops"] = repeated_stops(&api, at, tap)?;
            }
            stopped = Some((sent, resumed, held));
        }
        if matches!(
            f["phase"].as_str(),
            Some("completed" | "stopped" | "aborted" | "refused")
        ) {
            break f;
        }
        if Instant::now() > flight_deadline {
            let _ = api.call("POST", "/flight/stop", None);
            return Err(format!("the flight did not end in time: {f}"));
        }
    };
    let plan_leg_start = flight["follower"]["leg_started_ns"][1].as_u64();
    // With a stop the plan's timing is no longer wall time: tracked up to the stop.
    let tracking = match plan_leg_start {
        Some(t0) => tracking_error(
            truth,
            &path,
            t0,
            stopped.as_ref().map(|s| s.0),
            sim_ekf_origin,
            flight_origin(&flight)?,
        )?,
        None => None,
    };
    let phases: Vec<Value> = flight["phases"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|p| json!({ "name": p["name"], "duration_s": p["duration_s"] }))
                .collect()
        })
        .unwrap_or_default();
    let duration: f64 = flight["phases"]
        .as_array()
        .map(|a| a.iter().filter_map(|p| p["duration_s"].as_f64()).sum())
        .unwrap_or(0.0);
    let mut out = json!({
        "completed": flight["phase"] == "completed",
        "phase": flight["phase"],
        "reason": flight["reason"],
        "phases": phases,
        "tracking_error_mean_m": tracking.map(|t| t.0),
        "tracking_error_max_m": tracking.map(|t| t.1),
        "tracking_samples": tracking.map(|t| t.2),
        "duration_s": duration,
        "plan_id": plan_id,
        "follower": flight["follower"],
    });
    if let Some((sent, resumed, held)) = &stopped {
        let vehicle = match &file.mission {
            Mission::Shot(m) => &m.vehicle,
            Mission::Scan(m) => &m.vehicle,
        };
        let mut m = measure_stop(
            truth,
            &path,
            *sent,
            *resumed,
            stop.map_or(0.0, |s| s.at_s),
            sim_ekf_origin,
            flight_origin(&flight)?,
            vehicle,
        )?;
        m["full_stop_latency_ms"] = held["follower"]["full_stop_latency_us"]
            .as_f64()
            .map(|us| us * 1e-3)
            .into();
        m["stopped_at_plan_time_s"] = held["follower"]["plan_time_s"].clone();
        if !held["flood"].is_null() {
            m["flood"] = held["flood"].clone();
        }
        if !held["stops"].is_null() {
            m["stops"] = held["stops"].clone();
        }
        out["stop"] = m;
    }
    if let Mission::Scan(m) = &file.mission {
        out["images_planned"] = flight["images"]["planned"].clone();
        out["images_captured"] = flight["images"]["acknowledged"].clone();
        out["images_failed"] = flight["images"]["failed"].clone();
        if let Some(scene) = scene {
            let (planned, flown, logged) = scan_coverage(
                m,
                scene,
                &path,
                truth,
                sim_ekf_origin,
                flight_origin(&flight)?,
            )?;
            out["coverage_planned"] = planned.into();
            out["coverage_flown"] = flown.into();
            out["captures_logged"] = logged.into();
        }
    }
    Ok(out)
}

/// The coverage (sr, the plan's own coverage model) of the planned images — the path's
/// pose at each image time, looking at its look-at point — and of the images the sim took:
/// the camera's pose at each capture in the truth log (position; look from the vehicle's
/// yaw and the gimbal's pitch). Also the number of captures logged.
fn scan_coverage(
    m: &planner_core::mission::ScanMission,
    scene: &Path,
    path: &FlightPath,
    truth: &Path,
    sim_ekf_origin: Geodetic,
    flight_origin: Geodetic,
) -> Result<(f64, f64, usize), String> {
    use planner_core::scan::coverage::CameraPose;
    use planner_core::scan::{ScanContext, ScanProblem, ScanSettings, Scene, SceneLimits};
    let bytes =
        std::fs::read(scene).map_err(|e| format!("cannot read {}: {e}", scene.display()))?;
    let scene = Scene::from_bytes(&bytes, &SceneLimits::default()).map_err(|e| e.to_string())?;
    let settings = ScanSettings::default();
    let ctx = ScanContext::prepare(&ScanProblem::from_mission(m), &scene, &settings)
        .map_err(|e| format!("coverage model: {e}"))?;
    let planned: Vec<CameraPose> = path
        .triggers_s
        .iter()
        .map(|&t| {
            let p = path.at(t);
            let from = nalgebra::Vector3::from(p.position_m);
            let look = (nalgebra::Vector3::from(p.look_at_m) - from).normalize();
            CameraPose {
                position: from,
                look,
            }
        })
        .collect();
    let sim = LocalFrame::new(sim_ekf_origin).map_err(|e| e.to_string())?;
    let plan = LocalFrame::new(flight_origin).map_err(|e| e.to_string())?;
    let text = std::fs::read_to_string(truth)
        .map_err(|e| format!("cannot read the truth log {}: {e}", truth.display()))?;
    let flown: Vec<CameraPose> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v.get("capture").is_some())
        .filter_map(|v| {
            let p: [f64; 3] = serde_json::from_value(v["pos_enu"].clone()).ok()?;
            let [w, x, y, z]: [f64; 4] = serde_json::from_value(v["att_q_wxyz"].clone()).ok()?;
            let pitch = v["gimbal_pitch_rad"].as_f64()?;
            // Body FLU → ENU: the heading of body x.
            let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
            let position = plan.to_enu(&sim.to_geodetic(&nalgebra::Vector3::from(p)));
            let look = nalgebra::Vector3::new(
                pitch.cos() * yaw.cos(),
                pitch.cos() * yaw.sin(),
                pitch.sin(),
            );
            Some(CameraPose { position, look })
        })
        .collect();
    Ok((
        ctx.coverage_of_poses(&planned),
        ctx.coverage_of_poses(&flown),
        flown.len(),
    ))
}

fn flight_origin(flight: &Value) -> Result<Geodetic, String> {
    serde_json::from_value(flight["origin"].clone())
        .map_err(|e| format!("the flight has no origin: {e}"))
}

/// Mean, max (m) and count of |truth − plan| over the truth-log lines of the plan leg.
fn tracking_error(
    truth: &Path,
    path: &FlightPath,
    plan_start_ns: u64,
    until_ns: Option<u64>,
    sim_ekf_origin: Geodetic,
    flight_origin: Geodetic,
) -> Result<Option<(f64, f64, usize)>, String> {
    let sim = LocalFrame::new(sim_ekf_origin).map_err(|e| e.to_string())?;
    let plan = LocalFrame::new(flight_origin).map_err(|e| e.to_string())?;
    let end_ns =
        (plan_start_ns + (path.duration_s() * 1e9) as u64).min(until_ns.unwrap_or(u64::MAX));
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for l in truth_lines(truth)? {
        if l.mono_ns < plan_start_ns || l.mono_ns > end_ns {
            continue;
        }
        let truth_in_plan = plan.to_enu(&sim.to_geodetic(&l.pos));
        let tau = (l.mono_ns - plan_start_ns) as f64 * 1e-9;
        let planned = nalgebra::Vector3::from(path.at(tau).position_m);
        let e = (truth_in_plan - planned).norm();
        sum += e;
        max = max.max(e);
        n += 1;
    }
    Ok((n > 0).then(|| (sum / n as f64, max, n)))
}

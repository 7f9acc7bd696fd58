//! `flightd demo --fly MISSION`: flies one mission through the daemon's API against the
//! simulated autopilot and measures it.
//!
//! The demo's processes run as in `flightd demo`; this module is the operator's side: it
//! uploads the mission (and the scan's scene), plans it, starts the flight, waits for it to
//! end and measures the tracking error from the sim's truth log — the simulator's true
//! position against the planned position at the same plan time, over the shot or scan only
//! (from when the follower started the plan leg, at full speed: the demo neither pauses
//! nor stops).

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
/// `sim_ekf_origin` the sim's EKF origin (its home at power-up).
pub fn fly(
    url: &str,
    token: &str,
    file: &FlyPlanFile,
    scene: Option<&Path>,
    truth: &Path,
    sim_ekf_origin: Geodetic,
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
        Some(json!({ "plan_id": plan_id }).to_string().as_bytes()),
    )?;
    if status != 201 {
        return Ok(json!({ "completed": false, "refused": started }));
    }
    let flight_deadline = Instant::now() + Duration::from_secs_f64(path.duration_s() + 600.0);
    let flight = loop {
        std::thread::sleep(Duration::from_millis(250));
        let f = api.ok("GET", "/flight", None)?;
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
    let tracking = match plan_leg_start {
        Some(t0) => tracking_error(truth, &path, t0, sim_ekf_origin, flight_origin(&flight)?)?,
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
    let vis = ctx.visibility();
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
    let threads = settings.worker_threads();
    Ok((
        planner_core::scan::camera_path::coverage_of_poses(&vis, &planned, threads),
        planner_core::scan::camera_path::coverage_of_poses(&vis, &flown, threads),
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
    sim_ekf_origin: Geodetic,
    flight_origin: Geodetic,
) -> Result<Option<(f64, f64, usize)>, String> {
    let text = std::fs::read_to_string(truth)
        .map_err(|e| format!("cannot read the truth log {}: {e}", truth.display()))?;
    let sim = LocalFrame::new(sim_ekf_origin).map_err(|e| e.to_string())?;
    let plan = LocalFrame::new(flight_origin).map_err(|e| e.to_string())?;
    let end_ns = plan_start_ns + (path.duration_s() * 1e9) as u64;
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<Value>(line) else {
            continue;
        };
        if v.get("capture").is_some() {
            continue;
        }
        let (Some(mono), Some(p)) = (v["mono_ns"].as_u64(), v["pos_enu"].as_array()) else {
            continue;
        };
        if mono < plan_start_ns || mono > end_ns || p.len() != 3 {
            continue;
        }
        let enu = nalgebra::Vector3::new(
            p[0].as_f64().unwrap_or(f64::NAN),
            p[1].as_f64().unwrap_or(f64::NAN),
            p[2].as_f64().unwrap_or(f64::NAN),
        );
        let truth_in_plan = plan.to_enu(&sim.to_geodetic(&enu));
        let tau = (mono - plan_start_ns) as f64 * 1e-9;
        let planned = nalgebra::Vector3::from(path.at(tau).position_m);
        let e = (truth_in_plan - planned).norm();
        sum += e;
        max = max.max(e);
        n += 1;
    }
    Ok((n > 0).then(|| (sum / n as f64, max, n)))
}

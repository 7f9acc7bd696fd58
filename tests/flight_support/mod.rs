//! Helpers of the flight tests: the three processes of a vehicle (`flightd sim` with a truth
//! log, `flightd link`, `flightd daemon`) on localhost, and the operator's API calls.
#![allow(dead_code)]

#[path = "../daemon_support/mod.rs"]
mod daemon_support;
#[path = "../sim_console/mod.rs"]
mod sim_console;

pub use daemon_support::{Daemon, Resp, flightd, horus, repo, test_dir};
pub use sim_console::{Guard, SimConsole};

use planner_core::flight_path::FlightPath;
use planner_core::geo::{Geodetic, LocalFrame};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Where the tests' simulated vehicle starts: the example shots' origin.
pub const HOME: Geodetic = Geodetic {
    lat_deg: 37.427475,
    lon_deg: -122.170251,
    alt_m: 32.0,
};

/// The sim, the link and the daemon of one test.
pub struct Stack {
    pub dir: PathBuf,
    pub sim: SimConsole,
    pub link: Guard,
    pub daemon: Daemon,
    pub instance: String,
    pub truth: PathBuf,
}

impl Stack {
    /// Starts the three with the sim at `home` (extra sim arguments `sim_extra`) and the
    /// daemon's config `extra` appended.
    pub fn start(test: &str, home: Geodetic, sim_extra: &[&str], extra: &str) -> Stack {
        let dir = test_dir(test);
        let instance = format!("tf{}{test}", std::process::id());
        let truth = dir.join("truth.jsonl");
        let mut args = vec!["--truth-log", truth.to_str().unwrap()];
        args.extend_from_slice(sim_extra);
        let sim = SimConsole::spawn(
            0,
            &format!("{},{},{}", home.lat_deg, home.lon_deg, home.alt_m),
            &args,
        );
        let port = sim.port;
        let link = Guard(
            flightd()
                .args([
                    "link",
                    "--mavlink",
                    &format!("udpout:127.0.0.1:{port}"),
                    "--instance",
                    &instance,
                ])
                .env("RUST_LOG", "warn")
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .spawn()
                .expect("flightd link starts"),
        );
        std::fs::write(
            dir.join("flightd.toml"),
            format!(
                "[store]\ndir = \"store\"\n\n[api]\nbind = \"127.0.0.1:0\"\ntoken_file = \"token\"\n\n[link]\ninstance = \"{instance}\"\n\n{extra}"
            ),
        )
        .unwrap();
        let daemon = Daemon::start(&dir);
        Stack {
            dir,
            sim,
            link,
            daemon,
            instance,
            truth,
        }
    }

    /// Restarts the daemon on the same store (after [`Daemon::kill`]).
    pub fn restart_daemon(&mut self) {
        self.daemon = Daemon::start(&self.dir);
    }

    /// Waits until the link reports the autopilot connected with a fix, home and origin.
    pub fn wait_link_ready(&self) {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let st = self.daemon.req("GET", "/status", None).json();
            let l = &st["link"]["state"];
            if st["link"]["alive"] == true
                && l["link_status"] == "connected"
                && l["gps_fix_type"].as_u64().unwrap_or(0) >= 3
                && l["home_known"] == true
                && l["ekf_origin_known"] == true
            {
                return;
            }
            assert!(Instant::now() < deadline, "link not ready: {}", st["link"]);
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Uploads and plans `mission`; returns the plan id and its flight path.
    pub fn plan(&self, mission: &Path) -> (String, FlightPath) {
        let bytes = std::fs::read(mission).unwrap();
        let m = self.daemon.req("POST", "/missions", Some(&bytes));
        assert!(m.status == 200 || m.status == 201, "{}", m.text());
        let id = m.json()["id"].as_str().unwrap().to_string();
        let job = self
            .daemon
            .req("POST", &format!("/missions/{id}/plan"), Some(b"{}"))
            .json();
        let j = self.daemon.wait_job(job["id"].as_u64().unwrap());
        assert_eq!(j["state"], "done", "{j}");
        let plan_id = j["plan_id"].as_str().unwrap().to_string();
        let path = self
            .daemon
            .req("GET", &format!("/plans/{plan_id}/path"), None);
        assert_eq!(path.status, 200, "{}", path.text());
        (plan_id, FlightPath::from_json(&path.text()).unwrap())
    }

    /// `POST /flights`.
    pub fn start_flight(&self, plan_id: &str) -> Resp {
        self.daemon.req(
            "POST",
            "/flights",
            Some(format!("{{\"plan_id\": \"{plan_id}\"}}").as_bytes()),
        )
    }

    /// `GET /flight`.
    pub fn flight(&self) -> Value {
        self.daemon.req("GET", "/flight", None).json()
    }

    /// Polls the flight until `pred` holds (panics after `limit`).
    pub fn wait_flight(&self, what: &str, limit: Duration, pred: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + limit;
        loop {
            let f = self.flight();
            if pred(&f) {
                return f;
            }
            assert!(
                Instant::now() < deadline,
                "timed out waiting for {what}: {f}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Polls the flight until it has ended (completed, stopped or aborted).
    pub fn wait_ended(&self, what: &str, limit: Duration) -> Value {
        self.wait_flight(what, limit, |f| {
            matches!(
                f["phase"].as_str(),
                Some("completed" | "stopped" | "aborted")
            )
        })
    }

    /// The truth log's position lines: (CLOCK_MONOTONIC ns, position ENU about `home`, m).
    pub fn truth(&self) -> Vec<(u64, [f64; 3])> {
        std::fs::read_to_string(&self.truth)
            .unwrap()
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter(|v| v.get("capture").is_none())
            .filter_map(|v| {
                let p: [f64; 3] = serde_json::from_value(v["pos_enu"].clone()).ok()?;
                Some((v["mono_ns"].as_u64()?, p))
            })
            .collect()
    }

    /// The truth log's capture lines.
    pub fn captures(&self) -> Vec<Value> {
        std::fs::read_to_string(&self.truth)
            .unwrap()
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter(|v| v.get("capture").is_some())
            .collect()
    }
}

/// A position ENU about `from` (m) in ENU about `to`.
pub fn reframe(p: [f64; 3], from: Geodetic, to: Geodetic) -> [f64; 3] {
    let a = LocalFrame::new(from).unwrap();
    let b = LocalFrame::new(to).unwrap();
    b.to_enu(&a.to_geodetic(&nalgebra::Vector3::from(p))).into()
}

/// Distance from `p` to the path's positions (sampled every 5 ms of plan time), m.
pub fn distance_to_path(path: &FlightPath, p: [f64; 3]) -> f64 {
    let n = (path.duration_s() / 0.005).ceil() as usize;
    (0..=n)
        .map(|k| {
            let q = path.at(k as f64 * 0.005).position_m;
            ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// `flightd demo --fly MISSION --json EXTRA…`: the one line of JSON it prints.
pub fn demo_fly(mission: &Path, extra: &[&str]) -> Value {
    let out = flightd()
        .args(["demo", "--serve", "127.0.0.1:0", "--fly"])
        .arg(mission)
        .arg("--json")
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .output()
        .expect("flightd demo runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or("");
    serde_json::from_str(line).unwrap_or_else(|e| {
        panic!(
            "demo --fly printed no JSON ({e}; {}): {stdout}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

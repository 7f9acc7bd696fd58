//! Measures the daemon's performance figures of `docs/PERFORMANCE.md`: cold start to a
//! `/health` answer with a store of 1 000 missions, idle RSS, and `GET /status` latency
//! under 200 concurrent clients while a scan plan runs.
//!
//!     cargo build --release -p flightd
//!     cargo run --release -p flightd --example daemon_bench [-- target/release/flightd]
//!
//! Every request goes to 127.0.0.1 only; the load is bounded (200 clients × 50 requests)
//! and ends by itself.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const ORBIT: &str = include_str!("../../examples/shots/tower-orbit.json");
const SHED_SCAN: &str = include_str!("../../examples/scans/shed-scan.json");
const SHED_OBJ: &str = include_str!("../../examples/scenes/shed-coarse.obj");

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(60)))
        .build()
        .into()
}

struct Daemon {
    child: Child,
    url: String,
    token: String,
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start(exe: &Path, dir: &Path) -> (Daemon, Duration) {
    let t0 = Instant::now();
    let mut child = Command::new(exe)
        .arg("daemon")
        .arg("--config")
        .arg(dir.join("flightd.toml"))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .spawn()
        .expect("the daemon starts");
    let out = child.stdout.take().unwrap();
    let mut line = String::new();
    BufReader::new(out).read_line(&mut line).unwrap();
    let url = line
        .trim()
        .strip_prefix("flightd daemon: listening on ")
        .expect("listening line")
        .to_string();
    let a = agent();
    loop {
        if let Ok(r) = a.get(&format!("{url}/health")).call()
            && r.status() == 200
        {
            break;
        }
    }
    let ready = t0.elapsed();
    let token = std::fs::read_to_string(dir.join("token"))
        .unwrap()
        .trim()
        .to_string();
    (Daemon { child, url, token }, ready)
}

fn post(a: &ureq::Agent, d: &Daemon, path: &str, body: &[u8]) -> (u16, serde_json::Value) {
    let mut r = a
        .post(&format!("{}{path}", d.url))
        .header("Authorization", &format!("Bearer {}", d.token))
        .send(body)
        .unwrap();
    let s = r.status().as_u16();
    (
        s,
        serde_json::from_slice(&r.body_mut().read_to_vec().unwrap()).unwrap(),
    )
}

fn rss_kib(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches(" kB").trim().parse().ok())
        .unwrap_or(0)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn main() {
    let exe = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/release/flightd".into()),
    );
    let dir = std::env::temp_dir().join(format!("flightd-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("flightd.toml"),
        "[store]\ndir = \"store\"\n[api]\nbind = \"127.0.0.1:0\"\ntoken_file = \"token\"\n[link]\ninstance = \"bench\"\n",
    )
    .unwrap();
    let a = agent();

    // A store of 1 000 missions.
    let (d, _) = start(&exe, &dir);
    for i in 0..1000 {
        let body = ORBIT.replace("\"tower-orbit\"", &format!("\"orbit-{i}\""));
        let (s, _) = post(&a, &d, "/missions", body.as_bytes());
        assert_eq!(s, 201);
    }
    drop(d);
    let mut starts = Vec::new();
    for _ in 0..10 {
        let (d, ready) = start(&exe, &dir);
        starts.push(ready.as_secs_f64() * 1e3);
        drop(d);
    }
    starts.sort_by(f64::total_cmp);
    println!(
        "cold start to /health with 1000 missions: min {:.1} ms, median {:.1} ms, max {:.1} ms (10 starts)",
        starts[0],
        percentile(&starts, 0.5),
        starts[starts.len() - 1]
    );

    let (d, _) = start(&exe, &dir);
    std::thread::sleep(Duration::from_secs(2));
    println!("idle RSS with 1000 missions: {} KiB", rss_kib(d.child.id()));

    // A scan plan keeps a core busy while 200 clients ask for /status.
    post(&a, &d, "/scenes?name=shed-coarse", SHED_OBJ.as_bytes());
    let big = SHED_SCAN
        .replace("\"grid_spacing_m\": 4.0", "\"grid_spacing_m\": 2.0")
        .replace("\"distance_m\": 160", "\"distance_m\": 600");
    let (_, m) = post(&a, &d, "/missions", big.as_bytes());
    let id = m["id"].as_str().unwrap().to_string();
    let (s, job) = post(
        &a,
        &d,
        &format!("/missions/{id}/plan"),
        br#"{"compare": true}"#,
    );
    assert_eq!(s, 202);
    let job_id = job["id"].as_u64().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    // Closed loop: 200 client threads, each asking again as soon as it is answered (the
    // daemon's throughput; the latency is the queue, by Little's law).
    let clients: Vec<_> = (0..200)
        .map(|_| {
            let (url, token) = (d.url.clone(), d.token.clone());
            std::thread::spawn(move || {
                let a = agent();
                let mut lat = Vec::with_capacity(50);
                for _ in 0..50u32 {
                    let t = Instant::now();
                    let mut r = a
                        .get(&format!("{url}/status"))
                        .header("Authorization", &format!("Bearer {token}"))
                        .call()
                        .unwrap();
                    let _ = r.body_mut().read_to_vec().unwrap();
                    assert_eq!(r.status(), 200);
                    lat.push(t.elapsed().as_secs_f64() * 1e3);
                }
                lat
            })
        })
        .collect();
    let t0 = Instant::now();
    let lat: Vec<f64> = clients
        .into_iter()
        .flat_map(|c| c.join().unwrap())
        .collect();
    report(
        &a,
        &d,
        job_id,
        "200 client threads x 50 back to back",
        lat,
        t0.elapsed(),
    );
    // Paced: 200 keep-alive connections on one event-loop thread (a light client, so the
    // load generator does not take the cores it measures), each asking every 100 ms
    // (2 000 requests/s); latency counted from when the request was due, so a stalled
    // daemon is not hidden by requests that were never sent.
    let t0 = Instant::now();
    let lat = paced_status(&d.url, &d.token, 200, 50, Duration::from_millis(100));
    report(
        &a,
        &d,
        job_id,
        "200 connections x 50 every 100 ms each",
        lat,
        t0.elapsed(),
    );
    drop(d);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Prints the latency percentiles of `lat` (ms) over `wall` and the scan job's state.
fn report(
    a: &ureq::Agent,
    d: &Daemon,
    job_id: u64,
    label: &str,
    mut lat: Vec<f64>,
    wall: Duration,
) {
    lat.sort_by(f64::total_cmp);
    let mut r = a
        .get(&format!("{}/jobs/{job_id}", d.url))
        .header("Authorization", &format!("Bearer {}", d.token))
        .call()
        .unwrap();
    let j: serde_json::Value =
        serde_json::from_slice(&r.body_mut().read_to_vec().unwrap()).unwrap();
    println!(
        "GET /status, {label}, scan plan job {} after: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms ({} requests, {:.0} requests/s)",
        j["state"],
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat[lat.len() - 1],
        lat.len(),
        lat.len() as f64 / wall.as_secs_f64()
    );
}

/// `clients` keep-alive HTTP/1.1 connections to `url` (`http://127.0.0.1:PORT`) on one
/// thread, each sending `GET /status` every `every` for `requests` requests; returns every
/// latency (response complete − request due), ms.
fn paced_status(
    url: &str,
    token: &str,
    clients: usize,
    requests: u32,
    every: Duration,
) -> Vec<f64> {
    use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
    let addr = url.trim_start_matches("http://").to_string();
    let request =
        format!("GET /status HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n\r\n");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async move {
        let start = tokio::time::Instant::now() + Duration::from_millis(200);
        let tasks: Vec<_> = (0..clients)
            .map(|c| {
                let (addr, request) = (addr.clone(), request.clone());
                // Spread the clients over the period so the load is even.
                let offset = every * c as u32 / clients as u32;
                tokio::spawn(async move {
                    let stream = tokio::net::TcpStream::connect(&addr).await.unwrap();
                    stream.set_nodelay(true).unwrap();
                    let (r, mut w) = stream.into_split();
                    let mut r = BufReader::new(r);
                    let mut lat = Vec::with_capacity(requests as usize);
                    let mut line = String::new();
                    let mut body = Vec::new();
                    for k in 0..requests {
                        let due = start + offset + every * k;
                        tokio::time::sleep_until(due).await;
                        w.write_all(request.as_bytes()).await.unwrap();
                        let mut length = 0usize;
                        let mut status_ok = false;
                        loop {
                            line.clear();
                            r.read_line(&mut line).await.unwrap();
                            if line.starts_with("HTTP/1.1 ") {
                                status_ok = line.starts_with("HTTP/1.1 200");
                            }
                            if let Some(v) =
                                line.to_ascii_lowercase().strip_prefix("content-length:")
                            {
                                length = v.trim().parse().unwrap();
                            }
                            if line == "\r\n" {
                                break;
                            }
                        }
                        body.resize(length, 0);
                        r.read_exact(&mut body).await.unwrap();
                        assert!(status_ok, "GET /status was not 200");
                        let ms = (tokio::time::Instant::now() - due).as_secs_f64() * 1e3;
                        if ms > 50.0 {
                            eprintln!(
                                "slow: client {c} request {k} {ms:.1} ms at {:.3} s",
                                (due - start).as_secs_f64()
                            );
                        }
                        lat.push(ms);
                    }
                    lat
                })
            })
            .collect();
        let mut all = Vec::new();
        for t in tasks {
            all.extend(t.await.unwrap());
        }
        all
    })
}

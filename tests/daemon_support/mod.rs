//! Helpers of the daemon's end-to-end tests: a `flightd daemon` child on a random localhost
//! port with its own store, killed when dropped, and a small HTTP client.
#![allow(dead_code)]

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

/// The `flightd` binary under test.
pub fn flightd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_flightd"))
}

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shared Horus shot files.
pub fn horus(name: &str) -> PathBuf {
    let p = repo().join("../shared/data/horus-shots").join(name);
    assert!(
        p.is_file(),
        "{} must exist (../shared beside the checkout)",
        p.display()
    );
    p
}

/// A fresh directory for one test.
pub fn test_dir(test: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "flightd-daemon-{test}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes a daemon config into `dir` (store `dir/store`, token `dir/token`, port 0) with
/// `extra` TOML appended (tables other than `[store]`, `[api]` and `[link]`).
pub fn write_config(dir: &Path, extra: &str) -> PathBuf {
    let path = dir.join("flightd.toml");
    std::fs::write(
        &path,
        format!(
            "[store]\ndir = \"store\"\n\n[api]\nbind = \"127.0.0.1:0\"\ntoken_file = \"token\"\n\n[link]\ninstance = \"td{}\"\n\n{extra}",
            std::process::id()
        ),
    )
    .unwrap();
    path
}

/// A running daemon; killed (SIGKILL) when dropped.
pub struct Daemon {
    /// The child.
    pub child: Child,
    /// `http://127.0.0.1:PORT`.
    pub url: String,
    /// The bearer token.
    pub token: String,
    /// The test's directory.
    pub dir: PathBuf,
    /// The safety channel's UDP address, when `[safety] key_file` is set.
    pub safety: Option<std::net::SocketAddr>,
}

impl Daemon {
    /// Starts `flightd daemon --config dir/flightd.toml` and waits for its listening line.
    pub fn start(dir: &Path) -> Daemon {
        let mut child = flightd()
            .arg("daemon")
            .arg("--config")
            .arg(dir.join("flightd.toml"))
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .expect("flightd daemon starts");
        let out = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut safety = None;
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if let Some(a) = line.strip_prefix("flightd daemon: safety channel on udp://") {
                    safety = a.parse().ok();
                }
                if let Some(u) = line.strip_prefix("flightd daemon: listening on ") {
                    let _ = tx.send((u.to_string(), safety));
                }
            }
        });
        let (url, safety) = match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(u) => u,
            Err(_) => {
                let _ = child.kill();
                let status = child.wait().unwrap();
                panic!("the daemon did not start listening ({status})");
            }
        };
        let token = std::fs::read_to_string(dir.join("token"))
            .unwrap()
            .trim()
            .to_string();
        Daemon {
            child,
            url,
            token,
            dir: dir.to_path_buf(),
            safety,
        }
    }

    /// SIGKILL and reap.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// A request with the token.
    pub fn req(&self, method: &str, path: &str, body: Option<&[u8]>) -> Resp {
        request(
            method,
            &format!("{}{path}", self.url),
            Some(&self.token),
            body,
        )
    }

    /// A request without a token.
    pub fn req_anon(&self, method: &str, path: &str) -> Resp {
        request(method, &format!("{}{path}", self.url), None, None)
    }

    /// Waits for a job to end (polling `/jobs/ID`), returning its last state.
    pub fn wait_job(&self, id: u64) -> Value {
        let deadline = std::time::Instant::now() + Duration::from_secs(600);
        loop {
            let j = self.req("GET", &format!("/jobs/{id}"), None).json();
            let state = j["state"].as_str().unwrap().to_string();
            if !matches!(state.as_str(), "queued" | "running") {
                return j;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "job {id} never ended: {j}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A response: status and body.
#[derive(Debug)]
pub struct Resp {
    /// HTTP status.
    pub status: u16,
    /// Body bytes.
    pub body: Vec<u8>,
}

impl Resp {
    /// The body as JSON.
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "status {}: body is not JSON ({e}): {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }

    /// The body as text.
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
}

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(120)))
        .build()
        .into()
}

/// One HTTP request; transport errors panic, every status is returned.
pub fn request(method: &str, url: &str, token: Option<&str>, body: Option<&[u8]>) -> Resp {
    try_request(method, url, token, body).unwrap_or_else(|e| panic!("{method} {url}: {e}"))
}

/// One HTTP request; transport errors are returned.
pub fn try_request(
    method: &str,
    url: &str,
    token: Option<&str>,
    body: Option<&[u8]>,
) -> Result<Resp, ureq::Error> {
    let agent = agent();
    let auth = token.map(|t| format!("Bearer {t}"));
    let mut resp = match method {
        "GET" | "DELETE" => {
            let mut r = if method == "GET" {
                agent.get(url)
            } else {
                agent.delete(url)
            };
            if let Some(a) = &auth {
                r = r.header("Authorization", a);
            }
            r.call()?
        }
        _ => {
            let mut r = agent.post(url);
            if let Some(a) = &auth {
                r = r.header("Authorization", a);
            }
            r.send(body.unwrap_or(b""))?
        }
    };
    let status = resp.status().as_u16();
    let body = resp
        .body_mut()
        .with_config()
        .limit(512 << 20)
        .read_to_vec()?;
    Ok(Resp { status, body })
}

/// Sends only the head of a POST announcing `content_length` bytes and returns the status
/// line of the answer: a server that refuses a body by its announced size answers before
/// the body is sent.
pub fn post_head_only(url: &str, path: &str, token: &str, content_length: usize) -> String {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(url.trim_start_matches("http://")).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    write!(
        s,
        "POST {path} HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {token}\r\nContent-Length: {content_length}\r\n\r\n"
    )
    .unwrap();
    let mut buf = [0u8; 512];
    let n = s.read(&mut buf).unwrap();
    String::from_utf8_lossy(&buf[..n])
        .lines()
        .next()
        .unwrap_or("")
        .to_string()
}

/// The report with its wall-clock measurements (`solve_ms`, `stage_ms` values) blanked: the
/// rest must be byte for byte equal between two runs of the same plan.
pub fn without_timings(report: &[u8]) -> String {
    let text = String::from_utf8_lossy(report);
    let mut out = String::with_capacity(text.len());
    let mut in_stage_ms = false;
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with("\"stage_ms\"") {
            in_stage_ms = !t.ends_with("{}") && !t.ends_with("{},");
            out.push_str(line);
        } else if in_stage_ms {
            if t.starts_with('}') {
                in_stage_ms = false;
                out.push_str(line);
            } else {
                let key = t.split(':').next().unwrap_or("");
                out.push_str(&format!("{key}: <ms>"));
            }
        } else if t.starts_with("\"solve_ms\"") {
            out.push_str("\"solve_ms\": <ms>");
        } else {
            out.push_str(line);
        }
        out.push('\n');
    }
    out
}

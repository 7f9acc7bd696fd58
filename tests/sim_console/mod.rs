//! `flightd sim` as a child process of a test: killed and reaped on drop, with its stdin
//! console (fault injection, `status`) piped. Shared by the `link_*` and `sim_*` tests.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::Duration;

/// Generous deadline for anything that waits on another process (CI: 2 loaded cores).
pub const DEADLINE: Duration = Duration::from_secs(30);

/// Kills and reaps the child when dropped.
pub struct Guard(pub Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A running `flightd sim` and its console.
pub struct SimConsole {
    /// The UDP port it listens on (the one it was given, or the free one it took for 0).
    pub port: u16,
    pub guard: Guard,
    stdin: ChildStdin,
    lines: Receiver<String>,
}

impl SimConsole {
    /// Starts `flightd sim --mavlink udpin:127.0.0.1:PORT --home HOME EXTRA…` and waits for
    /// its `ready` line. `home` is `LAT,LON,ALT`; port 0 lets the sim take a free port
    /// (no race with other tests for one picked in advance).
    pub fn spawn(port: u16, home: &str, extra: &[&str]) -> SimConsole {
        let mut child = Command::new(env!("CARGO_BIN_EXE_flightd"))
            .args([
                "sim",
                "--mavlink",
                &format!("udpin:127.0.0.1:{port}"),
                "--home",
                home,
            ])
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn flightd sim");
        let stdin = child.stdin.take().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let ready = rx.recv_timeout(DEADLINE).expect("sim prints ready");
        let port = ready
            .trim()
            .strip_prefix("ready udp://127.0.0.1:")
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| panic!("not a ready line: {ready}"));
        SimConsole {
            port,
            guard: Guard(child),
            stdin,
            lines: rx,
        }
    }

    /// Sends one console line (`freeze 3`, `mode LOITER`, …).
    pub fn command(&mut self, line: &str) {
        writeln!(self.stdin, "{line}").unwrap();
        self.stdin.flush().unwrap();
    }

    /// `advance SECONDS` (with `clock manual`): returns once the sim has run them and
    /// handled the traffic, with the sim time it reached, s.
    pub fn advance(&mut self, seconds: f64) -> f64 {
        self.command(&format!("advance {seconds}"));
        let line = self.lines.recv_timeout(DEADLINE).expect("advance answer");
        line.strip_prefix("advanced ")
            .and_then(|t| t.trim().parse().ok())
            .unwrap_or_else(|| panic!("not an advance answer: {line}"))
    }

    /// The sim's `status` JSON.
    pub fn status(&mut self) -> serde_json::Value {
        self.command("status");
        let line = self.lines.recv_timeout(DEADLINE).expect("status answer");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("status is not JSON ({e}): {line}"))
    }
}

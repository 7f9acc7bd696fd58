//! `flightd demo`, as the README runs it: sim, link and daemon as three processes, the
//! example missions served, and all three stopped on SIGTERM.

#[path = "daemon_support/mod.rs"]
mod daemon_support;

use daemon_support::*;
use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::{Duration, Instant};

fn alive(pid: i32) -> bool {
    // A zombie still answers kill(0): look at its state.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| !s.split(' ').nth(2).is_some_and(|st| st == "Z"))
        .unwrap_or(false)
}

#[test]
fn demo_serves_the_example_missions_and_stops_all_three_processes() {
    let dir = test_dir("demo");
    let mut demo = flightd()
        .args(["demo", "--serve", "127.0.0.1:0", "--dir"])
        .arg(&dir)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let out = demo.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            let _ = tx.send(line);
        }
    });
    let (mut url, mut token, mut pids) = (None, None, Vec::new());
    let deadline = Instant::now() + Duration::from_secs(120);
    while url.is_none() || token.is_none() {
        let line = rx
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .expect("the demo prints its URL and token");
        if let Some(u) = line.strip_prefix("flightd demo: serving ") {
            url = Some(u.to_string());
        } else if let Some(t) = line.strip_prefix("flightd demo: token ") {
            token = Some(t.to_string());
        } else if let Some(p) = line.strip_prefix("flightd demo: running ") {
            for part in p.trim_end_matches(" (pids)").split(", ") {
                pids.push(part.split(' ').nth(1).unwrap().parse::<i32>().unwrap());
            }
        }
    }
    let (url, token) = (url.unwrap(), token.unwrap());
    assert_eq!(pids.len(), 3, "sim, link and daemon");
    assert_eq!(
        request("GET", &format!("{url}/health"), None, None).status,
        200
    );
    let missions = request("GET", &format!("{url}/missions"), Some(&token), None).json();
    let mut names: Vec<&str> = missions["missions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["shed-scan", "tower-flyover", "tower-orbit"]);
    let scenes = request("GET", &format!("{url}/scenes"), Some(&token), None).json();
    assert_eq!(scenes["scenes"][0]["name"], "shed-coarse");
    // The daemon sees the link's vehicle state.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let s = request("GET", &format!("{url}/status"), Some(&token), None).json();
        if s["link"]["alive"] == true && s["link"]["state"]["link_status"] == "connected" {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the link never showed as alive: {s}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }

    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(demo.id() as i32, libc::SIGTERM) };
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(s) = demo.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "the demo did not stop");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status}");
    for pid in pids {
        assert!(!alive(pid), "process {pid} still runs");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

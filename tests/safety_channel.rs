//! End-to-end tests of the full-stop safety channel: the real `flightd daemon` with a
//! `[safety]` table, the real `flightd stop|resume|ping`, and datagrams this test builds,
//! captures and replays itself over localhost UDP. The datagram layout and tag are
//! computed here independently of the daemon's code (`hmac` + `sha2` directly).

#[path = "daemon_support/mod.rs"]
mod daemon_support;

use daemon_support::*;
use hmac::{KeyInit, Mac};
use std::io::{BufRead, BufReader, Read};
use std::net::{SocketAddr, UdpSocket};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const KEY_HEX: &str = "4f6e6520737461636b206f6620626c6f636b733a2073746f70207468656d2121";
const WRONG_HEX: &str = "0000000000000000000000000000000000000000000000000000000000000001";
const NO_ANSWER: Duration = Duration::from_millis(700);

fn key_bytes(hex: &str) -> Vec<u8> {
    (0..32)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

/// A datagram as the spec lays it out.
fn datagram(key_hex: &str, command: u8, counter: u64) -> Vec<u8> {
    let mut b = Vec::with_capacity(56);
    b.extend_from_slice(b"FDS1");
    b.extend_from_slice(&[command, 0, 0, 0]);
    b.extend_from_slice(&counter.to_le_bytes());
    b.extend_from_slice(&1_700_000_000_000u64.to_le_bytes());
    let mut m = hmac::Hmac::<sha2::Sha256>::new_from_slice(&key_bytes(key_hex)).unwrap();
    m.update(&b);
    b.extend_from_slice(&m.finalize().into_bytes());
    b
}

/// Whether `answer` is an acknowledgement of `command` with `counter`, tagged with `key`.
fn is_ack(key_hex: &str, answer: &[u8], command: u8, counter: u64) -> bool {
    if answer.len() != 56
        || answer[..8] != [b'F', b'D', b'S', b'1', command | 0x80, 0, 0, 0]
        || answer[8..16] != counter.to_le_bytes()
    {
        return false;
    }
    let mut m = hmac::Hmac::<sha2::Sha256>::new_from_slice(&key_bytes(key_hex)).unwrap();
    m.update(&answer[..24]);
    m.verify_slice(&answer[24..]).is_ok()
}

/// Sends `bytes` to `to` from a fresh socket; the answer, if one comes within `wait`.
fn exchange(to: SocketAddr, bytes: &[u8], wait: Duration) -> Option<Vec<u8>> {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_read_timeout(Some(wait)).unwrap();
    s.send_to(bytes, to).unwrap();
    let mut buf = [0u8; 256];
    s.recv(&mut buf).ok().map(|n| buf[..n].to_vec())
}

fn write_key(dir: &Path, name: &str, hex: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, format!("{hex}\n")).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
    p
}

const SAFETY: &str =
    "[safety]\nbind = \"127.0.0.1:0\"\nkey_file = \"safety.key\"\nstate_file = \"safety.state\"\n";

/// `flightd daemon` with its safety channel: the API URL and the safety address from
/// its start-up lines; killed when dropped.
struct SafeDaemon {
    child: Child,
    url: String,
    token: String,
    udp: SocketAddr,
}

impl SafeDaemon {
    fn start(dir: &Path) -> SafeDaemon {
        let mut child = flightd()
            .arg("daemon")
            .arg("--config")
            .arg(dir.join("flightd.toml"))
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let out = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                let _ = tx.send(line);
            }
        });
        let (mut url, mut udp) = (None, None);
        let deadline = Instant::now() + Duration::from_secs(60);
        while url.is_none() {
            let left = deadline.saturating_duration_since(Instant::now());
            let Ok(line) = rx.recv_timeout(left) else {
                let _ = child.kill();
                panic!("the daemon did not start ({:?})", child.wait());
            };
            if let Some(a) = line.strip_prefix("flightd daemon: safety channel on udp://") {
                udp = Some(a.parse().unwrap());
            }
            if let Some(u) = line.strip_prefix("flightd daemon: listening on ") {
                url = Some(u.to_string());
            }
        }
        let token = std::fs::read_to_string(dir.join("token"))
            .unwrap()
            .trim()
            .to_string();
        SafeDaemon {
            child,
            url: url.unwrap(),
            token,
            udp: udp.expect("the safety line comes before the API's"),
        }
    }

    fn safety_status(&self) -> serde_json::Value {
        let r = request(
            "GET",
            &format!("{}/status", self.url),
            Some(&self.token),
            None,
        );
        assert_eq!(r.status, 200);
        r.json()["safety"].clone()
    }
}

impl Drop for SafeDaemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn send_cmd(verb: &str, to: SocketAddr, key: &Path, timeout_s: &str) -> Output {
    flightd()
        .args([verb, "--to", &to.to_string(), "--key"])
        .arg(key)
        .args(["--timeout-s", timeout_s])
        .output()
        .unwrap()
}

/// A UDP relay in front of the daemon that records every datagram the sender sends and
/// forwards answers back: how the test captures what `flightd stop` really sent.
fn relay(to: SocketAddr) -> (SocketAddr, Arc<Mutex<Vec<Vec<u8>>>>) {
    let front = UdpSocket::bind("127.0.0.1:0").unwrap();
    let back = UdpSocket::bind("127.0.0.1:0").unwrap();
    back.connect(to).unwrap();
    let addr = front.local_addr().unwrap();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let s = seen.clone();
    std::thread::spawn(move || {
        front
            .set_read_timeout(Some(Duration::from_millis(20)))
            .unwrap();
        back.set_read_timeout(Some(Duration::from_millis(20)))
            .unwrap();
        let mut client = None;
        let mut buf = [0u8; 256];
        let end = Instant::now() + Duration::from_secs(30);
        while Instant::now() < end {
            if let Ok((n, from)) = front.recv_from(&mut buf) {
                client = Some(from);
                s.lock().unwrap().push(buf[..n].to_vec());
                let _ = back.send(&buf[..n]);
            }
            if let (Ok(n), Some(c)) = (back.recv(&mut buf), client) {
                let _ = front.send_to(&buf[..n], c);
            }
        }
    });
    (addr, seen)
}

fn state_high_water(dir: &Path) -> u64 {
    let text = std::fs::read_to_string(dir.join("safety.state")).unwrap_or_default();
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| v["high_water"].as_u64())
        .unwrap_or(0)
}

#[test]
fn a_signed_stop_is_acknowledged_and_replays_wrong_keys_and_junk_are_not() {
    let dir = test_dir("safety");
    write_config(&dir, SAFETY);
    let key = write_key(&dir, "safety.key", KEY_HEX);
    let d = SafeDaemon::start(&dir);

    // flightd stop through a capturing relay: exit 0, the round trip printed.
    let (front, seen) = relay(d.udp);
    let out = send_cmd("stop", front, &key, "3");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{:?}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("FULL_STOP acknowledged")
            && stdout.contains("round trip")
            && stdout.contains(" ms"),
        "{stdout}"
    );
    let captured = seen.lock().unwrap()[0].clone();
    assert_eq!(captured.len(), 56);
    assert_eq!(&captured[..5], b"FDS1\x01");
    let counter = u64::from_le_bytes(captured[8..16].try_into().unwrap());
    let counter_file = dir.join("safety.key.counter");
    let mode = std::fs::metadata(&counter_file)
        .unwrap()
        .permissions()
        .mode()
        & 0o777;
    assert_eq!(mode, 0o600);
    let stored: u64 = std::fs::read_to_string(&counter_file)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(stored >= counter);

    let s = d.safety_status();
    assert_eq!(s["full_stop"], true, "{s}");
    assert_eq!(s["accepted"]["full_stop"], 1, "{s}");
    assert_eq!(s["last_counter"], counter, "{s}");

    // The captured datagram replayed: no answer.
    assert_eq!(exchange(d.udp, &captured, NO_ANSWER), None);
    // Truncated, padded, a flipped bit, a wrong key: no answer.
    let fresh = datagram(KEY_HEX, 3, stored + 1_000);
    assert_eq!(exchange(d.udp, &fresh[..55], NO_ANSWER), None);
    let mut padded = fresh.clone();
    padded.push(0);
    assert_eq!(exchange(d.udp, &padded, NO_ANSWER), None);
    let mut flipped = fresh.clone();
    flipped[20] ^= 0x10;
    assert_eq!(exchange(d.udp, &flipped, NO_ANSWER), None);
    assert_eq!(
        exchange(d.udp, &datagram(WRONG_HEX, 3, stored + 1_000), NO_ANSWER),
        None
    );
    // … and the untouched one is answered with a signed ack of its counter.
    let ack = exchange(d.udp, &fresh, Duration::from_secs(5)).expect("an ack");
    assert!(is_ack(KEY_HEX, &ack, 3, stored + 1_000), "{ack:?}");

    // flightd stop with the wrong key: no ack, exit 1, within its timeout.
    let wrong = write_key(&dir, "wrong.key", WRONG_HEX);
    let t = Instant::now();
    let out = send_cmd("stop", d.udp, &wrong, "1");
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(t.elapsed() < Duration::from_secs(5));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no authenticated acknowledgement"),
        "{out:?}"
    );

    let stderr = String::from_utf8_lossy(&out.stderr);
    let attempts: u64 = stderr
        .split(" datagrams sent")
        .next()
        .and_then(|h| h.rsplit('(').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!((4..=5).contains(&attempts), "{stderr}");

    let s = d.safety_status();
    assert_eq!(s["refused"]["replayed"], 1, "{s}");
    assert_eq!(s["refused"]["length"], 2, "{s}");
    // The flipped bit, the wrong-key datagram and each wrong-key attempt of `stop`.
    assert_eq!(s["refused"]["tag"], 2 + attempts, "{s}");
    assert_eq!(s["refused"]["magic"], 0, "{s}");
    assert_eq!(s["accepted"]["ping"], 1, "{s}");

    // resume and ping work; each invocation takes fresh counters.
    let out = send_cmd("resume", d.udp, &key, "3");
    assert!(out.status.success(), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("RESUME acknowledged"));
    let out = send_cmd("ping", d.udp, &key, "3");
    assert!(out.status.success(), "{out:?}");
    let s = d.safety_status();
    assert_eq!(s["full_stop"], false, "{s}");
    assert_eq!(s["accepted"]["resume"], 1, "{s}");
    assert_eq!(s["accepted"]["ping"], 2, "{s}");
    let last: u64 = s["last_counter"].as_u64().unwrap();
    assert!(last > stored + 1_000, "{s}");

    // A restart still refuses the old counters, and the sender goes on. (A PING is
    // persisted just after its ack: wait for it before the SIGKILL.)
    let t = Instant::now();
    while state_high_water(&dir) != last {
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "never persisted {last}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(d);
    let d = SafeDaemon::start(&dir);
    assert_eq!(d.safety_status()["last_counter"], last);
    assert_eq!(exchange(d.udp, &captured, NO_ANSWER), None);
    assert_eq!(exchange(d.udp, &fresh, NO_ANSWER), None);
    assert_eq!(d.safety_status()["refused"]["replayed"], 2);
    let out = send_cmd("stop", d.udp, &key, "3");
    assert!(out.status.success(), "{out:?}");
    assert_eq!(d.safety_status()["full_stop"], true);
    drop(d);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_key_readable_by_others_stops_the_daemon_naming_the_file_and_mode() {
    let dir = test_dir("safety-mode");
    write_config(&dir, SAFETY);
    let key = write_key(&dir, "safety.key", KEY_HEX);
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let mut child = flightd()
        .arg("daemon")
        .arg("--config")
        .arg(dir.join("flightd.toml"))
        .env("RUST_LOG", "off")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains(&key.display().to_string()) && err.contains("0644"),
        "{err}"
    );
    // The sender refuses it too, with exit 2.
    let out = send_cmd("stop", "127.0.0.1:9".parse().unwrap(), &key, "1");
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("0644"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_arguments_exit_2_and_no_listener_exits_1() {
    let dir = test_dir("safety-args");
    let key = write_key(&dir, "k", KEY_HEX);
    for (args, needle) in [
        (vec!["stop", "--to", "127.0.0.1:x"], "port"),
        (
            vec!["ping", "--to", "127.0.0.1", "--timeout-s", "0"],
            "timeout",
        ),
        (
            vec!["resume", "--to", "127.0.0.1", "--timeout-s", "61"],
            "timeout",
        ),
    ] {
        let out = flightd()
            .args(&args)
            .arg("--key")
            .arg(&key)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {out:?}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(needle),
            "{out:?}"
        );
    }
    let out = send_cmd(
        "stop",
        "127.0.0.1:9".parse().unwrap(),
        &dir.join("missing"),
        "1",
    );
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    // Nobody listens on that port: no ack, exit 1.
    let free = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap();
    let out = send_cmd("ping", free, &key, "0.5");
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_good_stop_gets_through_a_flood_of_ten_thousand_bad_datagrams() {
    let dir = test_dir("safety-flood");
    write_config(&dir, SAFETY);
    let key = write_key(&dir, "safety.key", KEY_HEX);
    let d = SafeDaemon::start(&dir);
    // 10 000 datagrams with the right magic, command and length and a wrong key's tag
    // (each one an HMAC the listener computes before refusing it), as fast as one socket
    // sends them; the signed FULL_STOP goes once half of them are out.
    let sent = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let (to, count) = (d.udp, sent.clone());
    let flood = std::thread::spawn(move || {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        let bad = datagram(WRONG_HEX, 1, 5);
        for _ in 0..10_000 {
            // A full kernel buffer drops the datagram; the flood goes on.
            let _ = s.send_to(&bad, to);
            count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
    });
    while sent.load(std::sync::atomic::Ordering::Relaxed) < 5_000 {
        std::thread::yield_now();
    }
    let out = send_cmd("stop", d.udp, &key, "10");
    flood.join().unwrap();
    assert!(
        out.status.success(),
        "{:?}\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("FULL_STOP acknowledged"));
    // The stop is latched, and the flood was read and refused (by its tag), not just
    // dropped unread: every one the kernel queued is counted once the queue drains.
    let t = Instant::now();
    let s = loop {
        let s = d.safety_status();
        let tag = s["refused"]["tag"].as_u64().unwrap();
        let again = d.safety_status()["refused"]["tag"].as_u64().unwrap();
        if tag == again && tag > 0 || t.elapsed() > Duration::from_secs(30) {
            break s;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_eq!(s["full_stop"], true, "{s}");
    assert_eq!(s["accepted"]["full_stop"], 1, "{s}");
    let tag = s["refused"]["tag"].as_u64().unwrap();
    assert!((1..=10_000).contains(&tag), "{s}");
    assert_eq!(s["refused"]["magic"], 0, "{s}");
    assert_eq!(s["refused"]["length"], 0, "{s}");
    eprintln!("flood: {tag} of 10 000 refused by their tag, the rest dropped by the kernel");
    drop(d);
    std::fs::remove_dir_all(&dir).unwrap();
}

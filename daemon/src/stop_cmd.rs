//! `flightd stop|resume|ping --to HOST[:PORT] --key FILE [--timeout-s S]`: the sender of
//! the safety channel (`../shared/spec/safety-channel.md`, `docs/safety-channel.md`).
//!
//! 1. Read the key (64 hex digits, a file only its owner may read) and resolve the target
//!    (port 14600 unless given).
//! 2. Reserve one counter per attempt in `FILE.counter` beside the key (locked, written
//!    and fsync'd before the first send): the first is max(stored + 1, Unix ms × 1000), so
//!    consecutive invocations never reuse a counter and a lost counter file does not
//!    either (as long as the clock does not go back by more than the lost counters).
//! 3. Send a fresh datagram every 200 ms — each attempt with the next reserved counter,
//!    since the listener refuses a counter it has seen — until an acknowledgement tagged
//!    with the key, naming the command and one of the counters sent, arrives, or the
//!    timeout (default 3 s) passes.
//! 4. Print the round-trip time of the acknowledged attempt. Exit 0 only on an
//!    authenticated acknowledgement, 1 when none came, 2 on bad arguments or key.

use crate::safety_datagram::{Command, DATAGRAM_LEN, Datagram, Direction, SafetyKey};
use crate::safety_listener::DEFAULT_PORT;
use clap::Args;
use std::io::{Read as _, Seek as _, Write as _};
use std::net::{IpAddr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Time between attempts.
const RETRY: Duration = Duration::from_millis(200);
/// Longest `--timeout-s`.
const MAX_TIMEOUT_S: f64 = 60.0;
/// Exit status when no authenticated acknowledgement came.
const EXIT_NO_ACK: u8 = 1;
/// Exit status of bad arguments or key.
const EXIT_USAGE: u8 = 2;

/// Arguments of `flightd stop`, `resume` and `ping`.
#[derive(Args, Debug)]
pub struct SendArgs {
    /// The vehicle's safety listener: HOST[:PORT] (port 14600 unless given; IPv6 as
    /// [ADDR]:PORT).
    #[arg(long, value_name = "HOST[:PORT]")]
    pub to: String,
    /// The shared key file (64 hex digits, mode 0600); counters are kept in FILE.counter.
    #[arg(long, value_name = "FILE")]
    pub key: PathBuf,
    /// Give up after this many seconds without an acknowledgement (0 < S <= 60).
    #[arg(long, value_name = "S", default_value_t = 3.0)]
    pub timeout_s: f64,
}

/// The counter file beside a key: `FILE.counter`.
pub fn counter_path(key: &Path) -> PathBuf {
    let mut p = key.as_os_str().to_owned();
    p.push(".counter");
    PathBuf::from(p)
}

/// Resolves `HOST[:PORT]`, `[V6]:PORT` or a bare IPv6 address; the port defaults to
/// [`DEFAULT_PORT`].
pub fn parse_target(to: &str) -> Result<SocketAddr, String> {
    if let Ok(a) = to.parse::<SocketAddr>() {
        if a.port() == 0 {
            return Err(format!("--to {to:?}: port 0 is not 1 to 65535"));
        }
        return Ok(a);
    }
    if let Ok(ip) = to.parse::<IpAddr>() {
        return Ok(SocketAddr::new(ip, DEFAULT_PORT));
    }
    let (host, port) = match to.rsplit_once(':') {
        Some((h, p)) if !h.contains(':') => {
            let port = p
                .parse::<u16>()
                .ok()
                .filter(|&p| p != 0)
                .ok_or_else(|| format!("--to {to:?}: port {p:?} is not 1 to 65535"))?;
            (h, port)
        }
        Some(_) => return Err(format!("--to {to:?}: write an IPv6 address as [ADDR]:PORT")),
        None => (to, DEFAULT_PORT),
    };
    if host.is_empty() {
        return Err(format!("--to {to:?}: no host"));
    }
    (host, port)
        .to_socket_addrs()
        .map_err(|e| format!("--to {to:?}: cannot resolve {host:?}: {e}"))?
        .next()
        .ok_or_else(|| format!("--to {to:?}: {host:?} has no address"))
}

/// Reserves `n` consecutive counters in the counter file `path` (created 0600), returning
/// the first: max(stored + 1, `now_unix_ms` × 1000). The file is locked while read and
/// rewritten, and holds the last counter reserved, fsync'd before this returns. A file
/// that does not hold a number is overwritten (the clock term keeps counters fresh).
pub fn reserve_counters(path: &Path, n: u64, now_unix_ms: u64) -> Result<u64, String> {
    let err =
        |what: &str, e: std::io::Error| format!("counter file {}: {what}: {e}", path.display());
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o600)
        .open(path)
        .map_err(|e| err("cannot open", e))?;
    // SAFETY: flock on a file descriptor this function owns; released when `f` closes.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX) } != 0 {
        return Err(err("cannot lock", std::io::Error::last_os_error()));
    }
    let mut text = String::new();
    f.read_to_string(&mut text)
        .map_err(|e| err("cannot read", e))?;
    let stored = match text.trim() {
        "" => 0,
        t => t.parse::<u64>().unwrap_or_else(|_| {
            eprintln!(
                "flightd: counter file {} does not hold a number; starting from the clock",
                path.display()
            );
            0
        }),
    };
    let first = stored
        .checked_add(1)
        .map(|s| s.max(now_unix_ms.saturating_mul(1000)))
        .ok_or_else(|| format!("counter file {}: the counter is exhausted", path.display()))?;
    let last = first
        .checked_add(n.saturating_sub(1))
        .ok_or_else(|| format!("counter file {}: the counter is exhausted", path.display()))?;
    f.set_len(0).map_err(|e| err("cannot truncate", e))?;
    f.rewind().map_err(|e| err("cannot rewind", e))?;
    f.write_all(format!("{last}\n").as_bytes())
        .and_then(|()| f.sync_all())
        .map_err(|e| err("cannot write", e))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| err("cannot sync its directory", e))?;
    Ok(first)
}

pub fn unix_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// The outcome of a send.
#[derive(Debug, PartialEq)]
pub enum SendOutcome {
    /// An authenticated acknowledgement of the attempt with `counter`.
    Acknowledged {
        counter: u64,
        attempt: u64,
        round_trip: Duration,
    },
    /// None came before the timeout.
    NoAck { attempts: u64 },
}

/// Sends `command` to `to` with counters `first..first + attempts`, one every 200 ms,
/// until an authenticated acknowledgement of one of them arrives or `timeout` passes.
/// Answers that are not such an acknowledgement are ignored.
pub fn send(
    command: Command,
    to: SocketAddr,
    key: &SafetyKey,
    first: u64,
    attempts: u64,
    timeout: Duration,
) -> std::io::Result<SendOutcome> {
    let bind: SocketAddr = if to.is_ipv4() {
        "0.0.0.0:0".parse().expect("address")
    } else {
        "[::]:0".parse().expect("address")
    };
    let socket = UdpSocket::bind(bind)?;
    // Only datagrams from the target are received.
    socket.connect(to)?;
    let start = Instant::now();
    let end = start + timeout;
    let mut sent_at: Vec<Instant> = Vec::with_capacity(attempts as usize);
    let mut buf = [0u8; 2 * DATAGRAM_LEN];
    while Instant::now() < end {
        let attempt = sent_at.len() as u64;
        if attempt < attempts {
            let d = Datagram::request(command, first + attempt, unix_ms());
            sent_at.push(Instant::now());
            match socket.send(&d.encode(key)) {
                Ok(_) => {}
                // ICMP from an earlier attempt, or no route yet: retry at the next turn.
                Err(e) if is_transient(&e) => {}
                Err(e) => return Err(e),
            }
        }
        // The next attempt's time; once all are sent, the end.
        let next = if (sent_at.len() as u64) < attempts {
            (start + RETRY * sent_at.len() as u32).min(end)
        } else {
            end
        };
        while let Some(wait) = next
            .checked_duration_since(Instant::now())
            .filter(|w| !w.is_zero())
        {
            socket.set_read_timeout(Some(wait))?;
            let n = match socket.recv(&mut buf) {
                Ok(n) => n,
                Err(e) if is_transient(&e) => {
                    if !matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) {
                        // No listener there (yet): do not spin on the ICMP error.
                        std::thread::sleep(wait.min(Duration::from_millis(20)));
                    }
                    continue;
                }
                Err(e) => return Err(e),
            };
            let Ok(ack) = Datagram::decode(&buf[..n], Direction::Ack, key) else {
                continue;
            };
            let Some(i) = ack
                .counter
                .checked_sub(first)
                .filter(|&i| i < sent_at.len() as u64)
            else {
                continue;
            };
            if ack.command != command {
                continue;
            }
            return Ok(SendOutcome::Acknowledged {
                counter: ack.counter,
                attempt: i + 1,
                round_trip: sent_at[i as usize].elapsed(),
            });
        }
    }
    Ok(SendOutcome::NoAck {
        attempts: sent_at.len() as u64,
    })
}

fn is_transient(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock
            | std::io::ErrorKind::TimedOut
            | std::io::ErrorKind::Interrupted
            | std::io::ErrorKind::ConnectionRefused
            | std::io::ErrorKind::NetworkUnreachable
            | std::io::ErrorKind::HostUnreachable
    )
}

/// Runs `flightd stop|resume|ping`.
pub fn run(command: Command, args: SendArgs) -> ExitCode {
    let verb = match command {
        Command::FullStop => "stop",
        Command::Resume => "resume",
        Command::Ping => "ping",
    };
    let usage = |msg: String| {
        eprintln!("flightd {verb}: {msg}");
        ExitCode::from(EXIT_USAGE)
    };
    let t = args.timeout_s;
    if !(t.is_finite() && t > 0.0 && t <= MAX_TIMEOUT_S) {
        return usage(format!(
            "--timeout-s must be in (0, {MAX_TIMEOUT_S}] seconds, got {t}"
        ));
    }
    let timeout = Duration::from_secs_f64(t);
    let key = match SafetyKey::load(&args.key) {
        Ok(k) => k,
        Err(e) => return usage(e.to_string()),
    };
    let to = match parse_target(&args.to) {
        Ok(a) => a,
        Err(e) => return usage(e),
    };
    let attempts = (timeout.as_millis() as u64)
        .div_ceil(RETRY.as_millis() as u64)
        .max(1);
    let counters = counter_path(&args.key);
    let first = match reserve_counters(&counters, attempts, unix_ms()) {
        Ok(c) => c,
        // A stop is never held back by the disk: the clock term alone gives a counter no
        // earlier invocation used unless the clock went back.
        Err(e) if command == Command::FullStop => {
            eprintln!("flightd stop: {e}; sending with counters from the clock");
            unix_ms().saturating_mul(1000)
        }
        Err(e) => return usage(e),
    };
    match send(command, to, &key, first, attempts, timeout) {
        Ok(SendOutcome::Acknowledged {
            counter,
            attempt,
            round_trip,
        }) => {
            println!(
                "flightd {verb}: {} acknowledged by {to}: round trip {:.2} ms (counter {counter}, attempt {attempt})",
                command.name(),
                round_trip.as_secs_f64() * 1e3
            );
            ExitCode::SUCCESS
        }
        Ok(SendOutcome::NoAck { attempts }) => {
            eprintln!(
                "flightd {verb}: no authenticated acknowledgement from {to} within {t} s ({attempts} datagrams sent): is the daemon's [safety] listener there, with the same key?"
            );
            ExitCode::from(EXIT_NO_ACK)
        }
        Err(e) => {
            eprintln!("flightd {verb}: cannot send to {to}: {e}");
            ExitCode::from(EXIT_NO_ACK)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn targets_default_to_port_14600() {
        let a = |s: &str| parse_target(s).unwrap();
        assert_eq!(a("127.0.0.1"), "127.0.0.1:14600".parse().unwrap());
        assert_eq!(a("127.0.0.1:9"), "127.0.0.1:9".parse().unwrap());
        assert_eq!(a("::1"), "[::1]:14600".parse().unwrap());
        assert_eq!(a("[::1]:5"), "[::1]:5".parse().unwrap());
        assert_eq!(a("localhost:7").port(), 7);
        assert_eq!(a("localhost").port(), DEFAULT_PORT);
        for bad in [
            "127.0.0.1:x",
            "127.0.0.1:0",
            "127.0.0.1:70000",
            ":5",
            "fe80::1:x:y:",
        ] {
            assert!(parse_target(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn counters_never_repeat_across_invocations_nor_after_losing_the_file() {
        let dir = std::env::temp_dir().join(format!("flightd-counter-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let key = dir.join("safety.key");
        let path = counter_path(&key);
        assert_eq!(path, dir.join("safety.key.counter"));
        let now = 1_750_000_000_000;
        let a = reserve_counters(&path, 15, now).unwrap();
        assert_eq!(a, now * 1000);
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(
            std::fs::read_to_string(&path).unwrap().trim(),
            (a + 14).to_string()
        );
        // Same millisecond, even a clock that went back: after the reserved block.
        assert_eq!(reserve_counters(&path, 3, now).unwrap(), a + 15);
        assert_eq!(reserve_counters(&path, 1, now - 10_000).unwrap(), a + 18);
        // A later clock jumps ahead.
        assert_eq!(
            reserve_counters(&path, 1, now + 1).unwrap(),
            (now + 1) * 1000
        );
        // A lost or garbled file: the clock term still exceeds every counter used before
        // (each invocation uses at most 300 counters per ms of its own).
        std::fs::write(&path, "garbage").unwrap();
        assert_eq!(
            reserve_counters(&path, 1, now + 2).unwrap(),
            (now + 2) * 1000
        );
        std::fs::remove_file(&path).unwrap();
        assert_eq!(
            reserve_counters(&path, 1, now + 3).unwrap(),
            (now + 3) * 1000
        );
        std::fs::write(&path, format!("{}\n", u64::MAX)).unwrap();
        assert!(
            reserve_counters(&path, 1, now)
                .unwrap_err()
                .contains("exhausted")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn only_an_authenticated_ack_of_a_sent_counter_counts() {
        let key = SafetyKey::from_bytes([3; 32]);
        let wrong = SafetyKey::from_bytes([4; 32]);
        let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
        let to = peer.local_addr().unwrap();
        // A peer that first answers with junk, a wrong-key ack, an ack of another command
        // and of an unsent counter, then with the right ack of the second attempt.
        let k = key.clone();
        let t = std::thread::spawn(move || {
            let mut buf = [0u8; 128];
            let (n, from) = peer.recv_from(&mut buf).unwrap();
            let d = Datagram::decode(&buf[..n], Direction::Request, &k).unwrap();
            assert_eq!(d.command, Command::Ping);
            peer.send_to(b"junk", from).unwrap();
            peer.send_to(&d.ack(1).encode(&wrong), from).unwrap();
            let other = Datagram::request(Command::FullStop, d.counter, 0).ack(1);
            peer.send_to(&other.encode(&k), from).unwrap();
            let unsent = Datagram::request(Command::Ping, d.counter + 100, 0).ack(1);
            peer.send_to(&unsent.encode(&k), from).unwrap();
            let (n, from) = peer.recv_from(&mut buf).unwrap();
            let d2 = Datagram::decode(&buf[..n], Direction::Request, &k).unwrap();
            assert_eq!(
                d2.counter,
                d.counter + 1,
                "each attempt has its own counter"
            );
            peer.send_to(&d2.ack(2).encode(&k), from).unwrap();
        });
        let out = send(Command::Ping, to, &key, 500, 10, Duration::from_secs(3)).unwrap();
        t.join().unwrap();
        match out {
            SendOutcome::Acknowledged {
                counter, attempt, ..
            } => assert_eq!((counter, attempt), (501, 2)),
            o => panic!("{o:?}"),
        }
        // Nobody there: no ack, every attempt sent, the timeout kept.
        let silent = UdpSocket::bind("127.0.0.1:0").unwrap();
        let t0 = Instant::now();
        let out = send(
            Command::FullStop,
            silent.local_addr().unwrap(),
            &key,
            1,
            3,
            Duration::from_millis(600),
        )
        .unwrap();
        assert_eq!(out, SendOutcome::NoAck { attempts: 3 });
        let e = t0.elapsed();
        assert!(
            e >= Duration::from_millis(590) && e < Duration::from_millis(900),
            "{e:?}"
        );
    }
}

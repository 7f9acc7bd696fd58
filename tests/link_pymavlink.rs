//! Independent peer: pymavlink plays the autopilot and decodes what `flightd link` sends
//! (heartbeat identity, SET_MESSAGE_INTERVAL, the GPS_GLOBAL_ORIGIN request,
//! SET_POSITION_TARGET_LOCAL_NED values about the EKF origin and type_mask), unsigned and
//! MAVLink 2 signed. Needs python3 with pymavlink==2.4.50 (CI
//! installs it); fails with a clear message when it is missing.

mod link_support;

use link_support::*;
use std::process::{Command, Stdio};

const PEER: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/pymavlink/link_peer.py"
);

fn require_pymavlink() {
    let out = Command::new("python3")
        .args(["-c", "import pymavlink; print(pymavlink.__file__)"])
        .env("MAVLINK20", "1")
        .output();
    match out {
        Ok(o) if o.status.success() => {}
        Ok(o) => panic!(
            "pymavlink is not installed for python3 (pip install pymavlink==2.4.50; .ci/run does): {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => {
            panic!("python3 is not available ({e}); CI installs python3 and pymavlink==2.4.50")
        }
    }
}

fn run_peer(name: &str, key: Option<&str>) -> serde_json::Value {
    require_pymavlink();
    let port = free_udp_port();
    let inst = instance(name);
    // ENU (east 3, north 4, up 10) about home = NED (4, 3, −10); ENU yaw 0 (east) = NED π/2.
    let mut py = Command::new("python3");
    py.arg(PEER)
        .args([
            "--port",
            &port.to_string(),
            "--expect-ned",
            "4,3,-10",
            "--expect-yaw",
            "1.5707963",
        ])
        .env("MAVLINK20", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    if let Some(k) = key {
        py.args(["--key", k]);
    }
    let peer = py.spawn().expect("spawn python3 link_peer.py");
    // Give the peer a moment to bind before the link sends (it retries at 1 Hz anyway).
    std::thread::sleep(std::time::Duration::from_millis(300));
    let mut extra: Vec<String> = vec![];
    let key_file;
    if let Some(k) = key {
        key_file = std::env::temp_dir().join(format!("{inst}.key"));
        std::fs::write(&key_file, k).unwrap();
        extra.push("--signing-key".into());
        extra.push(key_file.display().to_string());
    }
    let extra_refs: Vec<&str> = extra.iter().map(|s| s.as_str()).collect();
    let _link = spawn_link(&format!("udpout:127.0.0.1:{port}"), &inst, &extra_refs);
    let _publisher = Publisher::start(&inst, setpoint_at([3.0, 4.0, 10.0], 0.0));
    // The link forwards nothing before a session is engaged (and engage waits for the
    // peer's GUIDED heartbeat, its EKF origin and its EXTENDED_SYS_STATE).
    let mut watcher = Watcher::new(&inst);
    watcher.engage(SESSION);
    let out = peer.wait_with_output().expect("peer finished");
    let text = String::from_utf8_lossy(&out.stdout);
    let report: serde_json::Value = serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("peer printed no JSON ({e}): {text}"));
    assert!(
        out.status.success(),
        "pymavlink peer found problems: {}",
        report["errors"]
    );
    report
}

#[test]
fn pymavlink_decodes_heartbeat_streams_and_setpoints() {
    let r = run_peer("pyplain", None);
    assert_eq!(r["heartbeat"]["type"], 18);
    assert_eq!(r["heartbeat"]["compid"], 191);
    assert_eq!(
        r["target"]["type_mask"], 0,
        "pos, vel, acc, yaw and yaw rate all used"
    );
    assert_eq!(r["target"]["frame"], 1);
    // The peer's EKF origin is ~35 m from home: the target is about the origin.
    assert!(r["origin_requests"].as_u64().unwrap() >= 1);
    assert_eq!(r["targets_before_origin"], 0);
    // Without a key every frame is unsigned and decodes.
    assert!(r["unsigned_frames"].as_u64().unwrap() > 0, "{r}");
    assert_eq!(r["signed_frames"], 0, "{r}");
    assert_eq!(r["bad_data"], 0, "{r}");
}

#[test]
fn pymavlink_validates_the_signature_of_a_signed_link() {
    let key = "0f1e2d3c4b5a69788796a5b4c3d2e1f000112233445566778899aabbccddeeff";
    let r = run_peer("pysigned", Some(key));
    // The peer accepts unsigned frames (allow_unsigned_callback) so that they are counted
    // rather than dropped as BAD_DATA before the count.
    assert_eq!(r["unsigned_frames"], 0, "{r}");
    assert!(r["signed_frames"].as_u64().unwrap() > 0, "{r}");
    assert_eq!(r["bad_data"], 0, "{r}");
    assert!(r["goodsig"].as_u64().unwrap() > 0, "{r}");
    assert_eq!(r["badsig"], 0, "{r}");
}

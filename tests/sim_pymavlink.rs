//! pymavlink (an independent MAVLink implementation) against the real `flightd sim` over
//! UDP on localhost: tests/pymavlink/sim_commands.py decodes what the sim publishes and
//! checks that it obeys mode changes, arming, takeoff, a LOCAL_NED target and LOITER.
//! CI installs pymavlink 2.4.50; without python3 or pymavlink this test fails (on purpose).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Kills and reaps the child when dropped.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn pymavlink_commands_the_sim_and_decodes_its_telemetry() {
    let probe = Command::new("python3")
        .args(["-c", "import pymavlink; print(pymavlink.__version__)"])
        .env("MAVLINK20", "1")
        .output();
    match probe {
        Err(e) => panic!("python3 is required for this test (CI installs it): {e}"),
        Ok(o) if !o.status.success() => panic!(
            "pymavlink is required for this test (pip install pymavlink==2.4.50): {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        Ok(_) => {}
    }
    let port = free_udp_port();
    let mut child = Command::new(env!("CARGO_BIN_EXE_flightd"))
        .args([
            "sim",
            "--mavlink",
            &format!("udpin:127.0.0.1:{port}"),
            "--home",
            "-35.363261,149.165230,584",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn flightd sim");
    let stdout = child.stdout.take().unwrap();
    let _sim = Guard(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let ready = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("the sim prints ready");
    assert_eq!(ready.trim(), format!("ready udp://127.0.0.1:{port}"));

    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/pymavlink/sim_commands.py"
    );
    let out = Command::new("python3")
        .arg(script)
        .arg(port.to_string())
        .env("MAVLINK20", "1")
        .output()
        .expect("run python3");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "pymavlink peer failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.lines().any(|l| l.trim() == "OK"), "{stdout}");
}

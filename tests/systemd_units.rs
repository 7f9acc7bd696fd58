//! The systemd units in `systemd/`: `systemd-analyze verify` passes with no warning (the
//! units' `/usr/bin/flightd` pointed at the binary under test, both units together, since
//! each names the other), and `systemd-analyze security --offline=yes` rates each at 2.5
//! or lower (`docs/install.md` records the scores). `.ci/run` installs systemd's tools
//! when they are missing.

use std::path::{Path, PathBuf};
use std::process::Command;

const UNITS: [&str; 2] = ["flightd-link.service", "flightd.service"];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The units with ExecStart= on the binary under test, in a fresh directory.
fn staged(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("flightd-units-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let exe = env!("CARGO_BIN_EXE_flightd");
    for u in UNITS {
        let text = std::fs::read_to_string(repo().join("systemd").join(u)).unwrap();
        assert!(text.contains("ExecStart=/usr/bin/flightd "), "{u}");
        std::fs::write(dir.join(u), text.replace("/usr/bin/flightd", exe)).unwrap();
    }
    dir
}

#[test]
fn the_units_verify_without_a_warning() {
    let dir = staged("verify");
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .args(UNITS.map(|u| dir.join(u)))
        .output()
        .expect("systemd-analyze runs (.ci/run installs systemd)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // verify exits 0 on unknown keys and misplaced settings; it only warns.
    let ours: Vec<&str> = stderr
        .lines()
        .filter(|l| UNITS.iter().any(|u| l.contains(u)))
        .collect();
    assert!(ours.is_empty(), "{ours:#?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn each_unit_is_rated_2_5_or_lower_by_systemd_analyze_security() {
    let dir = staged("security");
    for u in UNITS {
        let out = Command::new("systemd-analyze")
            .args(["security", "--offline=yes", "--no-pager"])
            .arg(dir.join(u))
            .output()
            .expect("systemd-analyze runs");
        let text = String::from_utf8_lossy(&out.stdout);
        let line = text
            .lines()
            .find(|l| l.contains("Overall exposure level"))
            .unwrap_or_else(|| panic!("{u}: {text}"));
        let score: f64 = line
            .split(':')
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{line}"));
        assert!(score <= 2.5, "{u}: {line}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

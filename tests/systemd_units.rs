//! The systemd units in `systemd/`: `systemd-analyze verify` passes with no warning (the
//! units' `/usr/bin/flightd` pointed at the binary under test, both units together, since
//! each names the other), and `systemd-analyze security --offline=yes` rates each at 2.5
//! or lower (`docs/install.md` records the scores). `.ci/run` installs systemd's tools
//! when they are missing. The Debian package (`scripts/package-deb`, cargo-deb) carries
//! the binary, both units, the config as a conffile and the maintainer scripts.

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

fn dpkg_deb(args: &[&str], deb: &Path) -> String {
    let out = Command::new("dpkg-deb")
        .args(args)
        .arg(deb)
        .output()
        .expect("dpkg-deb runs");
    assert!(
        out.status.success(),
        "dpkg-deb {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn the_debian_package_carries_the_binary_units_config_and_maintainer_scripts() {
    let dir = std::env::temp_dir().join(format!("flightd-deb-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // The binary under test, packaged without a build (a release build is what
    // `scripts/package-deb` makes for a vehicle).
    let out = Command::new(repo().join("scripts/package-deb"))
        .args(["--dev", "--output"])
        .arg(&dir)
        .output()
        .expect("scripts/package-deb runs (.ci/run installs cargo-deb)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let deb = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "deb"))
        .expect("a .deb in the output directory");

    let control = dpkg_deb(&["-f"], &deb);
    assert!(control.contains("Package: flightd\n"), "{control}");
    let depends = control
        .lines()
        .find(|l| l.starts_with("Depends: "))
        .unwrap_or("");
    assert!(
        depends.contains("adduser") && depends.contains("libc6"),
        "{control}"
    );

    // Paths and modes.
    let listing = dpkg_deb(&["-c"], &deb);
    let entry = |path: &str| {
        listing
            .lines()
            .find(|l| l.ends_with(path))
            .unwrap_or_else(|| panic!("{path} not in the package:\n{listing}"))
            .to_string()
    };
    assert!(entry("./usr/bin/flightd").starts_with("-rwxr-xr-x"));
    assert!(entry("./etc/flightd/flightd.toml").starts_with("-rw-r--r--"));
    let unit_dir = if listing.contains("./usr/lib/systemd/system/") {
        "usr/lib/systemd/system"
    } else {
        "lib/systemd/system"
    };
    for u in UNITS {
        assert!(entry(&format!("./{unit_dir}/{u}")).starts_with("-rw-r--r--"));
    }

    // The files themselves: the units as in systemd/, a config the daemon accepts with the
    // safety channel on.
    let root = dir.join("root");
    let x = Command::new("dpkg-deb")
        .arg("-x")
        .arg(&deb)
        .arg(&root)
        .status()
        .unwrap();
    assert!(x.success());
    for u in UNITS {
        assert_eq!(
            std::fs::read(root.join(unit_dir).join(u)).unwrap(),
            std::fs::read(repo().join("systemd").join(u)).unwrap(),
            "{u}"
        );
    }
    let config = root.join("etc/flightd/flightd.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    assert!(
        text.lines()
            .any(|l| l == r#"key_file = "/var/lib/flightd/safety.key""#),
        "{text}"
    );
    let check = Command::new(env!("CARGO_BIN_EXE_flightd"))
        .args(["daemon", "--check-config", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );

    // Control files: the conffile, and maintainer scripts that create the user, enable the
    // units and parse as sh.
    let ctl = dir.join("control");
    let e = Command::new("dpkg-deb")
        .arg("-e")
        .arg(&deb)
        .arg(&ctl)
        .status()
        .unwrap();
    assert!(e.success());
    assert_eq!(
        std::fs::read_to_string(ctl.join("conffiles"))
            .unwrap()
            .trim(),
        "/etc/flightd/flightd.toml"
    );
    let postinst = std::fs::read_to_string(ctl.join("postinst")).unwrap();
    assert!(postinst.contains("adduser --system --group"), "{postinst}");
    assert!(postinst.contains("adduser flightd dialout"), "{postinst}");
    for u in UNITS {
        assert!(
            postinst.contains(&format!("enable {u}")) || postinst.contains(&format!("'{u}'")),
            "{u} not enabled:\n{postinst}"
        );
    }
    assert!(!postinst.contains("#DEBHELPER#"), "{postinst}");
    // An upgrade must not restart a link or a daemon that may be flying.
    assert!(!postinst.contains("restart"), "{postinst}");
    let postrm = std::fs::read_to_string(ctl.join("postrm")).unwrap();
    assert!(postrm.contains("rm -rf /var/lib/flightd"), "{postrm}");
    for script in ["postinst", "postrm", "prerm"] {
        let path = ctl.join(script);
        if script != "prerm" || path.exists() {
            let sh = Command::new("sh").arg("-n").arg(&path).status().unwrap();
            assert!(sh.success(), "{script} does not parse");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

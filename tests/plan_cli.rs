//! End-to-end tests of `flightd plan`: the real binary on real files.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn flightd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_flightd"))
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn horus_dir() -> PathBuf {
    let d = repo().join("../shared/data/horus-shots");
    assert!(
        d.is_dir(),
        "the Horus shots must be at {} (../shared beside the checkout)",
        d.display()
    );
    d
}

fn plan(args: &[&str]) -> Output {
    flightd()
        .arg("plan")
        .args(args)
        .output()
        .expect("flightd runs")
}

fn json_of(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}): {}\nstderr: {}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

fn write_tmp(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("flightd-plan-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn example_shot_plans_with_the_documented_report() {
    let ex = repo().join("examples/shots/tower-flyover.json");
    let out = plan(&[ex.to_str().unwrap(), "--json", "--samples"]);
    let code = out.status.code().unwrap();
    assert!(
        code == 0 || code == 3,
        "exit {code}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = json_of(&out);
    for key in [
        "name",
        "kind",
        "duration_s",
        "feasible",
        "max",
        "limits",
        "violations",
        "samples",
        "retime",
    ] {
        assert!(r.get(key).is_some(), "report lacks {key}: {r}");
    }
    assert_eq!(r["name"], "tower-flyover");
    assert_eq!(r["kind"], "shot");
    assert_eq!(r["feasible"].as_bool().unwrap(), code == 0);
    let s = &r["samples"][0];
    for key in [
        "t",
        "p",
        "v",
        "a",
        "look_at",
        "yaw_rad",
        "thrust_n",
        "gimbal_pitch_deg",
    ] {
        assert!(s.get(key).is_some(), "sample lacks {key}");
    }
    assert_eq!(s["thrust_n"].as_array().unwrap().len(), 4);
    // Every sample's propeller thrusts add up to m·‖a + g·ẑ‖ (no wind in the model).
    let m = 1.282;
    for sample in r["samples"].as_array().unwrap() {
        let a: Vec<f64> = sample["a"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let want = m * (a[0] * a[0] + a[1] * a[1] + (a[2] + 9.80665).powi(2)).sqrt();
        let got: f64 = sample["thrust_n"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .sum();
        assert!(
            (got - want).abs() < 1e-6 * want,
            "t = {}: {got} vs {want}",
            sample["t"]
        );
    }
    let p = s["p"].as_array().unwrap();
    assert_eq!(
        (
            p[0].as_f64().unwrap(),
            p[1].as_f64().unwrap(),
            p[2].as_f64().unwrap()
        ),
        (0.0, -60.0, 20.0)
    );
    for key in [
        "method",
        "original_duration_s",
        "duration_s",
        "stretch_duration_s",
        "fastest_duration_s",
        "objective",
        "max_sdot_deviation",
        "iterations",
        "solve_ms",
        "feasible",
    ] {
        assert!(r["retime"].get(key).is_some(), "retime lacks {key}");
    }
}

#[test]
fn human_summary_says_the_verdict() {
    let ex = repo().join("examples/shots/tower-flyover.json");
    let out = plan(&[ex.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("FEASIBLE"), "{text}");
    assert!(
        text.contains("thrust_max[0]") && text.contains("speed_horizontal"),
        "{text}"
    );
}

#[test]
fn retime_off_is_accepted_and_reports_the_design() {
    let ex = repo().join("examples/shots/tower-flyover.json");
    let out = plan(&[ex.to_str().unwrap(), "--json", "--retime", "off"]);
    let r = json_of(&out);
    assert_eq!(r["duration_s"].as_f64().unwrap(), 25.0);
    assert_eq!(
        out.status.code().unwrap() == 0,
        r["feasible"].as_bool().unwrap()
    );
}

/// Every Horus shot imports and plans: exit 0 (feasible) or 3 (infeasible), never 2.
#[test]
fn every_horus_shot_plans() {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(horus_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            names.push(path);
        }
    }
    names.sort();
    assert!(
        names.len() >= 40,
        "expected the Horus shot collection, found {}",
        names.len()
    );
    let mut lines = Vec::new();
    for path in &names {
        let out = plan(&[
            path.to_str().unwrap(),
            "--json",
            "--retime",
            "off",
            "--dt",
            "0.05",
        ]);
        let code = out.status.code().unwrap();
        assert!(
            code == 0 || code == 3,
            "{}: exit {code}: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let r = json_of(&out);
        assert_eq!(
            r["feasible"].as_bool().unwrap(),
            code == 0,
            "{}",
            path.display()
        );
        assert!(r["duration_s"].as_f64().unwrap() > 0.0);
        lines.push(format!(
            "{:<45} {:>7.1} s  {}",
            path.file_name().unwrap().to_string_lossy(),
            r["duration_s"].as_f64().unwrap(),
            if code == 0 { "feasible" } else { "infeasible" }
        ));
    }
    println!("{}", lines.join("\n"));
}

#[test]
fn bad_input_exits_2_and_names_the_field() {
    let cases = [
        ("missing.json", None, "cannot read"),
        ("syntax.json", Some("{\"format\": "), "line"),
        (
            "times.json",
            Some(
                r#"{"format":"flightd/mission@1","kind":"shot","name":"x","keyframes":[{"t":0,"look_from":[0,0,10],"look_at":[5,0,0]},{"t":0,"look_from":[5,0,10],"look_at":[5,0,0]}]}"#,
            ),
            "keyframes[1].t",
        ),
        (
            "unknown.json",
            Some(
                r#"{"format":"flightd/mission@1","kind":"shot","name":"x","colour":1,"keyframes":[]}"#,
            ),
            "colour",
        ),
    ];
    for (name, text, needle) in cases {
        let path = match text {
            Some(t) => write_tmp(name, t),
            None => std::env::temp_dir().join("flightd-definitely-missing.json"),
        };
        let out = plan(&[path.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{name}: {err}");
        assert!(out.stdout.is_empty(), "{name}: nothing on stdout");
    }
    let ex = repo().join("examples/shots/tower-flyover.json");
    let out = plan(&[ex.to_str().unwrap(), "--dt", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--dt"));
}

/// A 6 × 6 × 6 m box on the ground as an OBJ file.
fn box_obj() -> String {
    let mut s = String::new();
    for (x, y, z) in [
        (-3, -3, 0),
        (3, -3, 0),
        (3, 3, 0),
        (-3, 3, 0),
        (-3, -3, 6),
        (3, -3, 6),
        (3, 3, 6),
        (-3, 3, 6),
    ] {
        s.push_str(&format!("v {x} {y} {z}\n"));
    }
    for f in [
        [5, 6, 7],
        [5, 7, 8], // top
        [1, 2, 6],
        [1, 6, 5], // south
        [2, 3, 7],
        [2, 7, 6], // east
        [3, 4, 8],
        [3, 8, 7], // north
        [4, 1, 5],
        [4, 5, 8], // west
    ] {
        s.push_str(&format!("f {} {} {}\n", f[0], f[1], f[2]));
    }
    s
}

const SCAN: &str = r#"{
  "format": "flightd/mission@1", "kind": "scan", "name": "box",
  "scene": "box-coarse",
  "scan_region": {"min": [-4, -4, 0], "max": [4, 4, 8]},
  "flight_region": {"min": [-12, -12, 0], "max": [12, 12, 16]},
  "grid_spacing_m": 4.0, "budget": {"distance_m": 120}, "speed_mps": 2.0,
  "image_interval_m": 3.5, "root": [-12, -12, 16], "safety_margin_m": 2.0
}"#;

#[test]
fn scan_mission_plans_and_compares_with_the_baselines() {
    let mission = write_tmp("box-scan.json", SCAN);
    let scene = write_tmp("box.obj", &box_obj());
    let out = plan(&[
        mission.to_str().unwrap(),
        "--scene",
        scene.to_str().unwrap(),
        "--compare",
        "--json",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = json_of(&out);
    assert_eq!(r["kind"], "scan");
    let p = &r["report"]["plan"];
    assert_eq!(p["closed"], true);
    assert!(p["length_m"].as_f64().unwrap() <= 120.0 + 1e-6);
    assert!(p["coverage_along_path"].as_f64().unwrap() > 0.0);
    assert!(p["coverage_along_path"].as_f64().unwrap() <= p["coverage_max"].as_f64().unwrap());
    // Flyable: in free space, feasible for the vehicle, a duration and its stops reported.
    assert_eq!(p["flight"]["status"], "feasible", "{}", p["flight"]);
    assert!(p["flight"]["duration_s"].as_f64().unwrap() > 0.0);
    assert!(p["flight"]["stops"].as_u64().is_some());
    assert!(p["flight"]["turned_looks"].as_u64().is_some());
    for b in ["overhead", "random", "next_best_view"] {
        assert!(
            r["report"]["baselines"][b]["length_m"].as_f64().unwrap() <= 120.0 + 1e-6,
            "{b}"
        );
    }
}

#[test]
fn scan_mission_without_a_scene_says_to_give_one() {
    let mission = write_tmp("box-scan-noscene.json", SCAN);
    let out = plan(&[mission.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--scene"));
}

#[test]
fn scan_human_summary_names_coverage_and_stages() {
    let mission = write_tmp("box-scan-text.json", SCAN);
    let scene = write_tmp("box-text.obj", &box_obj());
    let out = plan(&[
        mission.to_str().unwrap(),
        "--scene",
        scene.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("scan \"box\""), "{text}");
    assert!(
        text.contains("with images along the path")
            && text.contains("stops at sharp turns")
            && text.contains("stages:"),
        "{text}"
    );
}

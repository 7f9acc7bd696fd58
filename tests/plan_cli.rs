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
        "verdict",
        "max",
        "limits",
        "violations",
        "framing",
        "samples",
        "retime",
    ] {
        assert!(r.get(key).is_some(), "report lacks {key}: {r}");
    }
    assert_eq!(r["name"], "tower-flyover");
    assert_eq!(r["kind"], "shot");
    assert_eq!(r["feasible"].as_bool().unwrap(), code == 0);
    // Retimed, the flyover keeps the vehicle's limits; its look rises above the gimbal's
    // 0° stop early on (framing), which the vehicle flies with the gimbal held there.
    assert_eq!(
        r["verdict"], "flyable_with_framing_warning",
        "{}",
        r["framing"]
    );
    assert_eq!(code, 0);
    assert_eq!(
        r["violations"].as_array().unwrap().len(),
        0,
        "{}",
        r["violations"]
    );
    for f in r["framing"].as_array().unwrap() {
        assert_eq!(f["quantity"], "gimbal_pitch_max", "{f}");
        let (t0, t1) = (f["t_start"].as_f64().unwrap(), f["t_end"].as_f64().unwrap());
        let held = f["held_s"].as_f64().unwrap();
        assert!(held > 0.0 && held <= t1 - t0 + 1e-9, "{f}");
        assert!(f["off_max_deg"].as_f64().unwrap() > 0.0, "{f}");
        assert_eq!(
            (f["limit"].as_f64(), f["unit"].as_str()),
            (Some(0.0), Some("deg"))
        );
    }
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

/// The verdict of a shot summary's first line, `shot "NAME" on PRESET: VERDICT, 12.34 s`.
fn shot_verdict(text: &str) -> &str {
    let first = text.lines().next().unwrap_or_default();
    let (_, rest) = first
        .split_once(": ")
        .unwrap_or_else(|| panic!("no verdict in {first:?}"));
    rest.split(',').next().unwrap()
}

/// The exit status a verdict must come with.
fn exit_of(verdict: &str) -> i32 {
    match verdict {
        "FEASIBLE" | "FLYABLE WITH A FRAMING WARNING" => 0,
        "INFEASIBLE" => 3,
        v => panic!("unknown verdict {v:?}"),
    }
}

#[test]
fn human_summary_says_the_verdict() {
    // Retimed, the orbit is feasible: the verdict and the exit status say so together.
    let orbit = repo().join("examples/shots/tower-orbit.json");
    let out = plan(&[orbit.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.starts_with("shot \"tower-orbit\" on iris-plus: "),
        "{text}"
    );
    assert_eq!(shot_verdict(&text), "FEASIBLE", "{text}");
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert!(
        text.contains("thrust_max[0]") && text.contains("speed_horizontal"),
        "{text}"
    );
    // As designed (no retime) it breaks a limit: INFEASIBLE, exit status 3.
    let out = plan(&[orbit.to_str().unwrap(), "--retime", "off"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(shot_verdict(&text), "INFEASIBLE", "{text}");
    assert_eq!(out.status.code(), Some(exit_of("INFEASIBLE")), "{text}");
    assert!(text.contains("<< over the limit"), "{text}");
    // The flyover's gimbal pitch leaves its range, which no timing fixes: framing, not
    // flight — flyable (exit status 0) with the gimbal held at its stop.
    let flyover = repo().join("examples/shots/tower-flyover.json");
    let out = plan(&[flyover.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        shot_verdict(&text),
        "FLYABLE WITH A FRAMING WARNING",
        "{text}"
    );
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert!(
        text.contains("gimbal_pitch_max") && text.contains("<< past the gimbal's range (framing)"),
        "{text}"
    );
    assert!(
        text.contains("no limit of the vehicle or the airspace is broken"),
        "{text}"
    );
    let held = text
        .lines()
        .find(|l| l.trim_start().starts_with("gimbal_pitch_max") && l.contains(" held "))
        .unwrap_or_else(|| panic!("no framing line: {text}"));
    assert!(held.contains("look off by up to"), "{held}");
}

/// A 20 m line east in `t` s at 20 m looking at points 30 m north and 25 m up: 9.46° above
/// the IRIS+'s 0° gimbal stop all along.
fn looking_up(t: f64) -> PathBuf {
    write_tmp(
        &format!("up-{t}.json"),
        &format!(
            r#"{{"format": "flightd/mission@1", "kind": "shot", "name": "up", "keyframes": [
                {{"t": 0, "look_from": [0, 0, 20], "look_at": [0, 30, 25]}},
                {{"t": {t}, "look_from": [20, 0, 20], "look_at": [20, 30, 25]}}]}}"#
        ),
    )
}

#[test]
fn the_exit_status_follows_the_vehicle_limits_and_the_framing_is_reported_apart() {
    let off = (5.0f64 / 30.0).atan().to_degrees();
    // Slow: only the framing is off, all 10 s: exit status 0, flown as designed.
    let out = plan(&[looking_up(10.0).to_str().unwrap(), "--json"]);
    let r = json_of(&out);
    assert_eq!(out.status.code(), Some(0), "{r}");
    assert_eq!(
        (r["feasible"].as_bool(), r["verdict"].as_str()),
        (Some(true), Some("flyable_with_framing_warning"))
    );
    assert_eq!(r["retime"]["method"], "none");
    let f = &r["framing"][0];
    assert!((f["held_s"].as_f64().unwrap() - 10.0).abs() < 1e-6, "{f}");
    assert!(
        (f["off_max_deg"].as_f64().unwrap() - off).abs() < 1e-4,
        "{f}"
    );
    // Too fast for the IRIS+ with the retime off: a vehicle limit is broken, exit status 3,
    // the framing still reported apart.
    let fast = looking_up(3.0);
    let out = plan(&[fast.to_str().unwrap(), "--json", "--retime", "off"]);
    let r = json_of(&out);
    assert_eq!(out.status.code(), Some(3), "{r}");
    assert_eq!(
        (r["feasible"].as_bool(), r["verdict"].as_str()),
        (Some(false), Some("infeasible"))
    );
    let violations = r["violations"].as_array().unwrap();
    assert!(!violations.is_empty());
    assert!(
        violations
            .iter()
            .all(|v| !v["quantity"].as_str().unwrap().starts_with("gimbal")),
        "{r}"
    );
    assert_eq!(r["framing"].as_array().unwrap().len(), 1, "{r}");
    // Retimed, the vehicle flies it (exit status 0); the look is off as much as before.
    let out = plan(&[fast.to_str().unwrap(), "--json"]);
    let r = json_of(&out);
    assert_eq!(out.status.code(), Some(0), "{r}");
    assert_eq!(r["verdict"], "flyable_with_framing_warning");
    assert!(r["duration_s"].as_f64().unwrap() > 3.0);
    assert!(
        (r["framing"][0]["off_max_deg"].as_f64().unwrap() - off).abs() < 1e-4,
        "{r}"
    );
}

/// On every Horus shot, as designed, the summary's verdict and the exit status agree.
#[test]
fn summary_verdicts_match_the_exit_status() {
    let mut seen = [0usize; 2];
    for name in [
        "NJ_TowerTilt.json",
        "rd_ap.json",
        "JH_hvac.json",
        "testCornercase.json",
    ] {
        let path = horus_dir().join(name);
        let out = plan(&[path.to_str().unwrap(), "--retime", "off", "--dt", "0.05"]);
        let text = String::from_utf8_lossy(&out.stdout);
        let verdict = shot_verdict(&text);
        assert_eq!(out.status.code(), Some(exit_of(verdict)), "{name}: {text}");
        seen[usize::from(verdict == "INFEASIBLE")] += 1;
    }
    assert!(
        seen[0] > 0 && seen[1] > 0,
        "both verdicts among the shots: {seen:?}"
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
    // The plan's geometry (docs/plan-report.md): the flown path's keyframes (no samples
    // without --samples), its images, grid nodes and per-sample coverage.
    assert_eq!(p["path"]["source"], "trajectory");
    assert!(
        p["path"].get("samples").is_none(),
        "samples only with --samples"
    );
    assert!(!p["path"]["keyframes"].as_array().unwrap().is_empty());
    assert_eq!(
        p["images"].as_array().unwrap().len() as u64,
        p["flight"]["triggers"].as_u64().unwrap()
    );
    assert!(!p["grid_nodes"].as_array().unwrap().is_empty());
    assert!(p["surface_samples"].as_array().unwrap().len() <= 2000);
    // Each baseline's path and images, the gains adding up to its coverage.
    for b in ["overhead", "random", "next_best_view"] {
        let base = &r["report"]["baselines"][b];
        assert_eq!(base["path"]["source"], "camera_path", "{b}");
        let gains: f64 = base["images"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i["gain_sr"].as_f64().unwrap())
            .sum();
        let along = base["coverage_along_path"].as_f64().unwrap();
        assert!(
            (gains - along).abs() <= 1e-9 * along.max(1.0),
            "{b}: {gains} vs {along}"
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

/// Runs `flightd plan ARGS` and kills it if it is still running after `guard`: a guard
/// against a hang turning into a stuck suite, far above the time a refusal takes (it
/// asserts nothing about speed).
fn plan_guarded(args: &[&str], guard: std::time::Duration) -> Output {
    let mut child = flightd()
        .arg("plan")
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("flightd runs");
    let start = std::time::Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > guard {
            child.kill().expect("kill");
            let _ = child.wait();
            panic!("flightd plan {args:?} still ran after {guard:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

const HANG_GUARD: std::time::Duration = std::time::Duration::from_secs(120);

/// A shot document with `keyframes` (JSON array text) and `name`.
fn shot_doc(name: &str, keyframes: &str) -> String {
    format!(
        r#"{{"format":"flightd/mission@1","kind":"shot","name":{},"keyframes":{keyframes}}}"#,
        serde_json::to_string(name).unwrap()
    )
}

/// Asserts exit status 2, nothing on stdout, and every `needle` in the one-line message.
#[track_caller]
fn refused(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(out.stdout.is_empty(), "nothing on stdout: {err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

#[test]
fn a_shot_whose_keyframes_lie_1e7_s_apart_is_refused_by_validation() {
    let path = write_tmp(
        "far-apart.json",
        &shot_doc(
            "far-apart",
            r#"[{"t":0,"look_from":[0,0,10],"look_at":[5,30,0]},{"t":1e7,"look_from":[50,0,10],"look_at":[55,30,0]}]"#,
        ),
    );
    let out = plan_guarded(&[path.to_str().unwrap()], HANG_GUARD);
    refused(
        &out,
        &["far-apart.json: keyframes[1].t: ", "10000000 s", "1800 s"],
    );
}

#[test]
fn a_100000_character_name_is_refused() {
    let name = "n".repeat(100_000);
    let path = write_tmp(
        "long-name.json",
        &shot_doc(
            &name,
            r#"[{"t":0,"look_from":[0,0,10],"look_at":[5,30,0]},{"t":10,"look_from":[20,0,10],"look_at":[25,30,0]}]"#,
        ),
    );
    let out = plan(&[path.to_str().unwrap()]);
    refused(
        &out,
        &["long-name.json: name: is 100000 characters long", "256"],
    );
}

#[test]
fn a_10000_keyframe_shot_is_refused() {
    let keyframes: Vec<String> = (0..10_000)
        .map(|i| {
            format!(
                r#"{{"t":{},"look_from":[{},0,10],"look_at":[{},30,0]}}"#,
                i as f64 * 0.1,
                i as f64 * 0.1,
                i as f64 * 0.1
            )
        })
        .collect();
    let path = write_tmp(
        "many-keyframes.json",
        &shot_doc("many", &format!("[{}]", keyframes.join(","))),
    );
    let out = plan_guarded(&[path.to_str().unwrap()], HANG_GUARD);
    refused(
        &out,
        &[
            "many-keyframes.json: keyframes: ",
            "at most 1000 keyframes",
            "10000",
        ],
    );
}

#[test]
fn the_sample_limit_names_dt() {
    // 25 s every 0.1 ms: 250 001 samples, more than the 180 001 accepted.
    let ex = repo().join("examples/shots/tower-flyover.json");
    let out = plan_guarded(&[ex.to_str().unwrap(), "--dt", "0.0001"], HANG_GUARD);
    refused(&out, &["250001 samples", "180001", "use a larger --dt"]);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("step_s"));
    let out = plan(&[ex.to_str().unwrap(), "--retime-samples", "1000000"]);
    refused(&out, &["--retime-samples", "[4, 1000]"]);
    let out = plan(&[ex.to_str().unwrap(), "--threads", "1000"]);
    refused(&out, &["--threads", "[0, 256]", "1000"]);
}

#[test]
fn a_scan_on_one_and_two_threads_reports_the_same_plan() {
    let mission = write_tmp("box-scan-threads.json", SCAN);
    let scene = write_tmp("box-threads.obj", &box_obj());
    let report = |threads: &str| {
        let out = plan(&[
            mission.to_str().unwrap(),
            "--scene",
            scene.to_str().unwrap(),
            "--compare",
            "--json",
            "--threads",
            threads,
        ]);
        assert_eq!(out.status.code(), Some(0), "{out:?}");
        let mut r = json_of(&out);
        // Wall-clock figures only.
        r["report"]["plan"]["stage_ms"] = Value::Null;
        r["report"]["plan"]["flight"]["retime"]["solve_ms"] = Value::Null;
        r
    };
    assert_eq!(report("1"), report("2"));
}

/// Parses every stderr line as a progress object; returns (stage, fraction) in order.
fn progress_lines(out: &Output) -> Vec<(String, f64)> {
    String::from_utf8_lossy(&out.stderr)
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l)
                .unwrap_or_else(|e| panic!("stderr line {l:?} is not JSON: {e}"));
            let obj = v.as_object().unwrap();
            assert_eq!(obj.len(), 2, "{l}");
            (
                v["stage"].as_str().unwrap().to_string(),
                v["fraction"].as_f64().unwrap(),
            )
        })
        .collect()
}

/// Stages appear in `order`, each starting at 0 and ending at 1 with fractions rising.
#[track_caller]
fn check_progress(lines: &[(String, f64)], order: &[&str]) {
    let mut stages: Vec<&str> = Vec::new();
    for (stage, f) in lines {
        assert!((0.0..=1.0).contains(f), "{stage} {f}");
        if stages.last() != Some(&stage.as_str()) {
            assert_eq!(*f, 0.0, "{stage} starts at 0: {lines:?}");
            stages.push(stage);
        }
    }
    assert_eq!(stages, order, "{lines:?}");
    for w in lines.windows(2) {
        if w[0].0 == w[1].0 {
            assert!(w[1].1 >= w[0].1, "{lines:?}");
        } else {
            assert_eq!(w[0].1, 1.0, "{} ends at 1: {lines:?}", w[0].0);
        }
    }
    assert_eq!(lines.last().unwrap().1, 1.0);
}

/// The report without its wall-clock measurements (`solve_ms`, `stage_ms`).
fn without_timings(mut v: Value) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(m) => {
                m.remove("solve_ms");
                m.remove("stage_ms");
                m.values_mut().for_each(strip);
            }
            Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

#[test]
fn shot_progress_goes_to_stderr_as_json_lines() {
    let ex = repo().join("examples/shots/tower-orbit.json");
    let with = plan(&[ex.to_str().unwrap(), "--json", "--progress-json"]);
    assert_eq!(
        with.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&with.stderr)
    );
    let lines = progress_lines(&with);
    assert_eq!(
        lines,
        ["design", "retime", "check"]
            .iter()
            .flat_map(|s| [(s.to_string(), 0.0), (s.to_string(), 1.0)])
            .collect::<Vec<_>>()
    );
    // The same report as without progress (but for the retime's measured time).
    let without = plan(&[ex.to_str().unwrap(), "--json"]);
    assert!(without.stderr.is_empty());
    assert_eq!(
        without_timings(json_of(&with)),
        without_timings(json_of(&without))
    );
    // Bad input: the error is a JSON line too.
    let out = plan(&[ex.to_str().unwrap(), "--dt", "0", "--progress-json"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    let v: Value = serde_json::from_str(err.trim_end()).unwrap();
    assert!(
        v["error"].as_str().unwrap().starts_with("--dt must be"),
        "{err}"
    );
}

#[test]
fn scan_progress_names_every_stage() {
    let mission = write_tmp("box-scan-progress.json", SCAN);
    let scene = write_tmp("box-progress.obj", &box_obj());
    let out = plan(&[
        mission.to_str().unwrap(),
        "--scene",
        scene.to_str().unwrap(),
        "--compare",
        "--json",
        "--progress-json",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let lines = progress_lines(&out);
    check_progress(
        &lines,
        &[
            "occupancy",
            "ground_set",
            "samples",
            "visibility_coverage",
            "greedy",
            "local_search",
            "orienteering_milp",
            "tour_search",
            "images",
            "trajectory",
            "baselines",
        ],
    );
    // Loops report inside their stage.
    for stage in ["local_search", "tour_search", "images", "baselines"] {
        assert!(
            lines
                .iter()
                .any(|(s, f)| s == stage && *f > 0.0 && *f < 1.0),
            "{stage}: {lines:?}"
        );
    }
    // Every stage timed in the report was reported.
    let r = json_of(&out);
    for stage in r["report"]["plan"]["stage_ms"].as_object().unwrap().keys() {
        let reported = if stage == "retime" {
            "trajectory"
        } else {
            stage
        };
        assert!(lines.iter().any(|(s, _)| s == reported), "{stage}");
    }
    assert_eq!(r["feasible"], true);
}

//! End-to-end tests of `flightd daemon`: the real binary, real HTTP on a random localhost
//! port, its own store in a temporary directory.

#[path = "daemon_support/mod.rs"]
mod daemon_support;

use daemon_support::*;
use serde_json::Value;
use std::io::{BufRead, BufReader, Read};
use std::time::Duration;

const SHED_SCAN: &str = include_str!("../examples/scans/shed-scan.json");
const SHED_OBJ: &str = include_str!("../examples/scenes/shed-coarse.obj");

fn listing(d: &Daemon) -> (Value, Value, Value) {
    (
        d.req("GET", "/missions", None).json(),
        d.req("GET", "/scenes", None).json(),
        d.req("GET", "/plans", None).json(),
    )
}

#[test]
fn health_needs_no_token_and_everything_else_does() {
    let dir = test_dir("auth");
    write_config(&dir, "");
    let d = Daemon::start(&dir);
    let h = d.req_anon("GET", "/health");
    assert_eq!(h.status, 200);
    assert_eq!(h.json()["status"], "ok");
    for path in [
        "/status",
        "/missions",
        "/scenes",
        "/jobs",
        "/plans",
        "/events",
    ] {
        let r = d.req_anon("GET", path);
        assert_eq!(r.status, 401, "{path}: {}", r.text());
        assert!(r.text().contains("Authorization: Bearer"), "{path}");
        let wrong = request(
            "GET",
            &format!("{}{path}", d.url),
            Some("0000000000000000000000000000000000000000000000000000000000000000"),
            None,
        );
        assert_eq!(wrong.status, 401, "{path}");
    }
    let up = request(
        "POST",
        &format!("{}/missions", d.url),
        None,
        Some(SHED_SCAN.as_bytes()),
    );
    assert_eq!(up.status, 401);
    assert_eq!(
        d.req("GET", "/missions", None).json()["missions"],
        Value::Array(vec![])
    );
    // The token file is the daemon's user's only, and the token is in no log line.
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(dir.join("token"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o600);
    let status = d.req("GET", "/status", None);
    assert_eq!(status.status, 200);
    assert!(!status.text().contains(&d.token));
}

fn check_config(path: &std::path::Path) -> (Option<i32>, String) {
    let out = flightd()
        .args(["daemon", "--check-config", "--config"])
        .arg(path)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn check_config_names_the_bad_field() {
    let dir = test_dir("config");
    let (code, err) = check_config(&write_config(&dir, "[planner]\ntime_limit_s = -3\n"));
    assert_eq!(code, Some(2));
    assert!(err.contains("planner.time_limit_s"), "{err}");
    let (code, err) = check_config(&write_config(&dir, "[planner]\ntime_limt_s = 3\n"));
    assert_eq!(code, Some(2));
    assert!(err.contains("time_limt_s"), "{err}");
    let (code, err) = check_config(&repo().join("config/flightd.toml"));
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn a_horus_shot_plans_to_the_same_report_as_the_command_line() {
    let dir = test_dir("horus");
    write_config(&dir, "");
    let d = Daemon::start(&dir);
    let file = horus("NJ_TowerTilt.json");
    let bytes = std::fs::read(&file).unwrap();
    let up = d.req("POST", "/missions", Some(&bytes));
    assert_eq!(up.status, 201, "{}", up.text());
    let meta = up.json();
    assert_eq!(meta["format"], "horus-shot");
    assert_eq!(meta["details"]["kind"], "shot");
    let id = meta["id"].as_str().unwrap().to_string();
    // The same document again is the same object.
    let again = d.req("POST", "/missions", Some(&bytes));
    assert_eq!(again.status, 200);
    assert_eq!(again.json()["id"], id);

    let job = d.req("POST", &format!("/missions/{id}/plan"), Some(b"{}"));
    assert_eq!(job.status, 202, "{}", job.text());
    let job = d.wait_job(job.json()["id"].as_u64().unwrap());
    assert_eq!(job["state"], "done", "{job}");
    let report = d.req(
        "GET",
        &format!("/plans/{}", job["plan_id"].as_str().unwrap()),
        None,
    );
    assert_eq!(report.status, 200);

    let cli = flightd()
        .arg("plan")
        .arg(&file)
        .arg("--json")
        .output()
        .unwrap();
    let code = cli.status.code().unwrap();
    assert_eq!(job["feasible"], code == 0, "exit {code}");
    assert_eq!(
        without_timings(&report.body),
        without_timings(&cli.stdout),
        "the API's report is the command line's --json"
    );
    let listed = d.req("GET", "/plans", None).json();
    assert_eq!(listed["plans"][0]["details"]["mission_id"], id);
}

/// Uploads `mission` and plans it; the finished job.
fn planned(d: &Daemon, mission: &str) -> Value {
    let up = d.req("POST", "/missions", Some(mission.as_bytes()));
    assert!(up.status == 200 || up.status == 201, "{}", up.text());
    let id = up.json()["id"].as_str().unwrap().to_string();
    let job = d.req("POST", &format!("/missions/{id}/plan"), Some(b"{}"));
    assert_eq!(job.status, 202, "{}", job.text());
    let job = d.wait_job(job.json()["id"].as_u64().unwrap());
    assert_eq!(job["state"], "done", "{job}");
    job
}

/// The checks of a refused `POST /flights` (409 `preflight`).
fn refused_checks(d: &Daemon, body: &str) -> Vec<(String, String)> {
    let r = d.req("POST", "/flights", Some(body.as_bytes()));
    assert_eq!(r.status, 409, "{}", r.text());
    let body = r.json();
    assert_eq!(body["error"], "preflight", "{body}");
    body["refusals"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| {
            (
                x["check"].as_str().unwrap().to_string(),
                x["reason"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn a_framing_warning_must_be_accepted_in_the_start_request() {
    let dir = test_dir("framing");
    write_config(&dir, "");
    let d = Daemon::start(&dir);
    // A slow line looking 9.46° above the IRIS+'s 0° gimbal stop all along: the vehicle
    // flies it (the job is feasible), with the gimbal held at its stop.
    let up = shot_with(
        r#"{"t": 0, "look_from": [0, 0, 20], "look_at": [0, 30, 25]},
           {"t": 10, "look_from": [20, 0, 20], "look_at": [20, 30, 25]}"#,
    );
    let job = planned(&d, &up);
    assert_eq!(job["feasible"], true, "{job}");
    let plan_id = job["plan_id"].as_str().unwrap().to_string();
    let plans = d.req("GET", "/plans", None).json();
    let meta = plans["plans"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["id"] == plan_id.as_str())
        .unwrap()
        .clone();
    let framing = &meta["details"]["framing"];
    assert_eq!(framing["intervals"], 1, "{meta}");
    assert!(
        (framing["held_s"].as_f64().unwrap() - 10.0).abs() < 1e-6,
        "{meta}"
    );
    let off = (5.0f64 / 30.0).atan().to_degrees();
    assert!(
        (framing["off_max_deg"].as_f64().unwrap() - off).abs() < 1e-4,
        "{meta}"
    );

    // Not accepted: refused, naming what to accept (no link runs here, so `link` is
    // refused too; the plan itself is not).
    let checks = refused_checks(&d, &format!(r#"{{"plan_id": "{plan_id}"}}"#));
    let names: Vec<&str> = checks.iter().map(|(c, _)| c.as_str()).collect();
    assert!(
        names.contains(&"framing") && !names.contains(&"plan"),
        "{checks:?}"
    );
    let (_, why) = checks.iter().find(|(c, _)| c == "framing").unwrap();
    assert!(
        why.contains("\"accept_framing_warning\": true") && why.contains("10.0 s"),
        "{why}"
    );
    // Accepted: the framing is no longer a refusal.
    let checks = refused_checks(
        &d,
        &format!(r#"{{"plan_id": "{plan_id}", "accept_framing_warning": true}}"#),
    );
    assert!(checks.iter().all(|(c, _)| c != "framing"), "{checks:?}");
    assert!(checks.iter().any(|(c, _)| c == "link"), "{checks:?}");

    // A plan whose framing holds has no warning to accept.
    let down = shot_with(
        r#"{"t": 0, "look_from": [0, 0, 20], "look_at": [0, 30, 0]},
           {"t": 10, "look_from": [20, 0, 20], "look_at": [20, 30, 0]}"#,
    );
    let job = planned(&d, &down);
    assert_eq!(job["feasible"], true, "{job}");
    let plan_id = job["plan_id"].as_str().unwrap();
    let checks = refused_checks(&d, &format!(r#"{{"plan_id": "{plan_id}"}}"#));
    assert!(checks.iter().all(|(c, _)| c != "framing"), "{checks:?}");
}

#[test]
fn a_scan_plans_with_progress_on_the_event_stream_and_a_cancelled_job_leaves_nothing() {
    let dir = test_dir("scan");
    write_config(&dir, "");
    let d = Daemon::start(&dir);
    let scene = d.req(
        "POST",
        "/scenes?name=shed-coarse",
        Some(SHED_OBJ.as_bytes()),
    );
    assert_eq!(scene.status, 201, "{}", scene.text());
    assert_eq!(scene.json()["details"]["triangles"], 10);
    let m = d.req("POST", "/missions", Some(SHED_SCAN.as_bytes()));
    assert_eq!(m.status, 201, "{}", m.text());
    let id = m.json()["id"].as_str().unwrap().to_string();

    // Listen to the event stream before starting the job.
    let events = std::thread::spawn({
        let (url, token) = (d.url.clone(), d.token.clone());
        move || {
            let mut stream =
                std::net::TcpStream::connect(url.trim_start_matches("http://")).unwrap();
            use std::io::Write;
            write!(
                stream,
                "GET /events HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {token}\r\nAccept: text/event-stream\r\n\r\n"
            )
            .unwrap();
            stream
                .set_read_timeout(Some(Duration::from_secs(300)))
                .unwrap();
            let mut job_events = Vec::new();
            let mut event = String::new();
            for line in BufReader::new(stream).lines() {
                let line = line.unwrap();
                if let Some(e) = line.strip_prefix("event: ") {
                    event = e.to_string();
                } else if let Some(data) = line.strip_prefix("data: ")
                    && event == "job"
                {
                    let j: Value = serde_json::from_str(data).unwrap();
                    let done = j["state"] == "done" || j["state"] == "failed";
                    job_events.push(j);
                    if done {
                        break;
                    }
                }
            }
            job_events
        }
    });
    std::thread::sleep(Duration::from_millis(300));
    let job = d.req("POST", &format!("/missions/{id}/plan"), None);
    assert_eq!(job.status, 202, "{}", job.text());
    let job_id = job.json()["id"].as_u64().unwrap();
    let job = d.wait_job(job_id);
    assert_eq!(job["state"], "done", "{job}");
    let events = events.join().unwrap();
    let states: Vec<&str> = events
        .iter()
        .map(|e| e["state"].as_str().unwrap())
        .collect();
    assert!(
        states.contains(&"running") && states.last() == Some(&"done"),
        "{states:?}"
    );
    let stages: Vec<&str> = events.iter().filter_map(|e| e["stage"].as_str()).collect();
    assert!(
        !stages.is_empty(),
        "progress with stages on the stream: {events:?}"
    );
    let fractions: Vec<f64> = events
        .iter()
        .map(|e| e["fraction"].as_f64().unwrap())
        .collect();
    assert!(fractions.iter().all(|f| (0.0..=1.0).contains(f)));
    let report = d
        .req(
            "GET",
            &format!("/plans/{}", job["plan_id"].as_str().unwrap()),
            None,
        )
        .json();
    assert_eq!(report["kind"], "scan");
    assert!(
        report["report"]["plan"]["coverage_along_path"]
            .as_f64()
            .unwrap()
            > 0.0
    );

    // Cancel a second plan (with baselines, so it runs longer) at once: nothing is stored.
    let before = listing(&d);
    let job = d.req(
        "POST",
        &format!("/missions/{id}/plan"),
        Some(br#"{"compare": true}"#),
    );
    assert_eq!(job.status, 202);
    let job_id = job.json()["id"].as_u64().unwrap();
    let c = d.req("DELETE", &format!("/jobs/{job_id}"), None);
    assert_eq!(c.status, 200);
    let job = d.wait_job(job_id);
    assert_eq!(job["state"], "cancelled", "{job}");
    assert_eq!(listing(&d), before, "a cancelled job leaves nothing behind");
    let leftovers: Vec<_> = std::fs::read_dir(dir.join("store/plans"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().starts_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

fn shot_with(keyframes: &str) -> String {
    format!(
        r#"{{"format": "flightd/mission@1", "kind": "shot", "name": "t", "keyframes": [{keyframes}]}}"#
    )
}

#[test]
fn bad_uploads_are_refused_with_the_path_and_change_nothing() {
    let dir = test_dir("bad");
    write_config(&dir, "");
    let d = Daemon::start(&dir);
    let good = d.req("POST", "/missions", Some(SHED_SCAN.as_bytes()));
    assert_eq!(good.status, 201);
    let before = listing(&d);

    let many: Vec<String> = (0..10_000)
        .map(|i| format!(r#"{{"t":{i},"look_from":[{i},0,10],"look_at":[{i},10,0]}}"#))
        .collect();
    let cases: Vec<(&str, String, &str)> = vec![
        ("malformed JSON", "{\"format\": ".into(), "format"),
        (
            "unknown field",
            SHED_SCAN.replace("\"speed_mps\"", "\"sped_mps\""),
            "sped_mps",
        ),
        (
            "wrong type",
            SHED_SCAN.replace("\"grid_spacing_m\": 4.0", "\"grid_spacing_m\": \"four\""),
            "grid_spacing_m",
        ),
        ("10 000 keyframes", shot_with(&many.join(",")), "keyframes"),
        (
            "keyframes 10^7 s apart",
            shot_with(
                r#"{"t": 0, "look_from": [0, 0, 10], "look_at": [0, 10, 0]},
                   {"t": 10000000, "look_from": [5, 0, 10], "look_at": [5, 10, 0]}"#,
            ),
            "keyframes[1].t",
        ),
        (
            "a 100 000-character name",
            SHED_SCAN.replace("\"shed-scan\"", &format!("\"{}\"", "n".repeat(100_000))),
            "name",
        ),
    ];
    for (what, body, path) in &cases {
        let r = d.req("POST", "/missions", Some(body.as_bytes()));
        let j = r.json();
        if r.status == 413 {
            assert_eq!(
                *what, "10 000 keyframes",
                "only the huge shot may exceed the limit"
            );
            continue;
        }
        assert_eq!(r.status, 400, "{what}: {j}");
        let msg = j["message"].as_str().unwrap();
        assert!(
            j["path"].as_str().is_some_and(|p| p.starts_with(path)) || msg.contains(path),
            "{what}: {j}"
        );
        // Worded exactly as `flightd plan` words it.
        let f = dir.join("case.json");
        std::fs::write(&f, body).unwrap();
        let cli = flightd().arg("plan").arg(&f).output().unwrap();
        assert_eq!(cli.status.code(), Some(2), "{what}");
        let cli_err = String::from_utf8_lossy(&cli.stderr);
        assert!(
            cli_err.contains(msg),
            "{what}: CLI said {cli_err:?}, API said {msg:?}"
        );
    }

    let status = post_head_only(&d.url, "/missions", &d.token, (1 << 20) + 1);
    assert!(status.starts_with("HTTP/1.1 413"), "{status}");
    let status = post_head_only(&d.url, "/scenes?name=big", &d.token, (64 << 20) + 1);
    assert!(status.starts_with("HTTP/1.1 413"), "{status}");

    let lying_ply = b"ply\nformat ascii 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n";
    let r = d.req("POST", "/scenes?name=liar", Some(lying_ply));
    assert_eq!(r.status, 400, "{}", r.text());
    assert!(r.json()["message"].as_str().unwrap().starts_with("scene:"));
    let r = d.req("POST", "/scenes?name=bad%20name", Some(SHED_OBJ.as_bytes()));
    assert_eq!(r.status, 400, "{}", r.text());
    let r = d.req(
        "POST",
        &format!("/missions/{}/plan", good.json()["id"].as_str().unwrap()),
        Some(br#"{"dt_s": 7}"#),
    );
    assert_eq!(r.status, 400, "{}", r.text());
    assert!(r.text().contains("dt_s"));
    let r = d.req("GET", "/missions/../../etc/passwd", None);
    assert_eq!(r.status, 404);
    let r = d.req("GET", "/missions/0123456789abcdef0123456789abcdef", None);
    assert_eq!(r.status, 404);

    assert_eq!(listing(&d), before, "refused uploads change nothing");
}

/// Stores the shed scene and [`long_scan`] in `d`; the mission's id.
fn store_long_scan(d: &Daemon) -> String {
    d.req(
        "POST",
        "/scenes?name=shed-coarse",
        Some(SHED_OBJ.as_bytes()),
    );
    let m = d.req("POST", "/missions", Some(long_scan().as_bytes()));
    assert_eq!(m.status, 201, "{}", m.text());
    m.json()["id"].as_str().unwrap().to_string()
}

/// The shed scan over a wide flight region at a fine grid: with the baselines, far more
/// than a second of planning.
fn long_scan() -> String {
    SHED_SCAN
        .replace("\"grid_spacing_m\": 4.0", "\"grid_spacing_m\": 1.0")
        .replace(
            "[-12, -12, 0], \"max\": [12, 12, 16]",
            "[-40, -40, 0], \"max\": [40, 40, 30]",
        )
        .replace("\"root\": [-12, -12, 16]", "\"root\": [-40, -40, 30]")
        .replace("\"distance_m\": 160", "\"distance_m\": 1500")
}

#[test]
fn a_job_past_its_time_limit_is_ended_and_the_daemon_stays_responsive() {
    let dir = test_dir("limit");
    write_config(&dir, "[planner]\ntime_limit_s = 1\nmax_jobs = 2\n");
    let d = Daemon::start(&dir);
    let id = store_long_scan(&d);
    let a = d
        .req(
            "POST",
            &format!("/missions/{id}/plan"),
            Some(br#"{"compare": true}"#),
        )
        .json();
    let b = d
        .req(
            "POST",
            &format!("/missions/{id}/plan"),
            Some(br#"{"compare": true, "dt_s": 0.05}"#),
        )
        .json();
    // While both plan, the daemon answers.
    let mut answered = 0;
    for _ in 0..10 {
        let h = d.req_anon("GET", "/health");
        assert_eq!(h.status, 200);
        let s = d.req("GET", "/status", None);
        assert_eq!(s.status, 200);
        answered += 1;
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(answered, 10);
    for j in [a, b] {
        let end = d.wait_job(j["id"].as_u64().unwrap());
        assert_eq!(end["state"], "timed-out", "{end}");
        assert!(
            end["error"]
                .as_str()
                .unwrap()
                .contains("planner.time_limit_s")
        );
    }
    assert_eq!(
        d.req("GET", "/plans", None).json()["plans"],
        Value::Array(vec![])
    );
    let s = d.req("GET", "/status", None).json();
    assert_eq!(s["jobs"]["by_state"]["timed_out"], 2, "{s}");
}

/// The pids of `pid`'s children (Linux: every thread's `children` list).
fn children_of(pid: u32) -> Vec<u32> {
    let mut out = vec![];
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return out;
    };
    for t in tasks.flatten() {
        if let Ok(c) = std::fs::read_to_string(t.path().join("children")) {
            out.extend(c.split_whitespace().filter_map(|p| p.parse::<u32>().ok()));
        }
    }
    out
}

/// Whether `pid` is still a live process (a zombie counts as gone).
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        !s.rsplit(')')
            .next()
            .unwrap_or("")
            .trim_start()
            .starts_with('Z')
    })
}

#[test]
fn a_planner_does_not_outlive_a_daemon_killed_with_sigkill() {
    // systemd's final stop, the OOM killer or a crash: the daemon drops nothing, so
    // kill_on_drop cannot end its planners; the parent-death signal does.
    let dir = test_dir("orphan");
    write_config(&dir, "");
    let mut d = Daemon::start(&dir);
    let id = store_long_scan(&d);
    let job = d
        .req(
            "POST",
            &format!("/missions/{id}/plan"),
            Some(br#"{"compare": true}"#),
        )
        .json();
    let daemon = d.child.id();
    let start = std::time::Instant::now();
    let is_planner = |p: &u32| {
        std::fs::read(format!("/proc/{p}/cmdline"))
            .is_ok_and(|c| c.split(|&b| b == 0).nth(1) == Some(b"plan".as_slice()))
    };
    let planners = loop {
        let c: Vec<u32> = children_of(daemon).into_iter().filter(is_planner).collect();
        if !c.is_empty() {
            break c;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the job never started a planner: {job}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    d.kill();
    let start = std::time::Instant::now();
    while planners.iter().any(|&p| alive(p)) {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "planner {planners:?} still running after the daemon was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn kill_9_during_uploads_keeps_every_acknowledged_mission_and_no_partial_one() {
    let dir = test_dir("kill9");
    write_config(&dir, "");
    let mut acknowledged: Vec<String> = Vec::new();
    let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let mut n = 0;
    for round in 0..50 {
        let mut d = Daemon::start(&dir);
        // Everything acknowledged before is there, byte for byte what was sent.
        let listed = d.req("GET", "/missions", None).json();
        let ids: Vec<&str> = listed["missions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["id"].as_str().unwrap())
            .collect();
        for id in &acknowledged {
            assert!(ids.contains(&id.as_str()), "round {round}: {id} lost");
            let m = d.req("GET", &format!("/missions/{id}"), None);
            assert_eq!(m.status, 200, "round {round}: {id}");
        }
        let status = d.req("GET", "/status", None).json();
        assert_eq!(status["store"]["missions"], ids.len(), "{status}");
        // Upload from a thread and kill the daemon at a random moment.
        let (url, token) = (d.url.clone(), d.token.clone());
        let start = n;
        let uploader = std::thread::spawn(move || {
            let mut acked = Vec::new();
            for i in start..start + 40 {
                let body = SHED_SCAN.replace("\"shed-scan\"", &format!("\"kill9-{i}\""));
                match try_request(
                    "POST",
                    &format!("{url}/missions"),
                    Some(&token),
                    Some(body.as_bytes()),
                ) {
                    Ok(r) if r.status == 201 => {
                        acked.push(r.json()["id"].as_str().unwrap().to_string())
                    }
                    Ok(r) => panic!("upload refused: {} {}", r.status, r.text()),
                    Err(_) => break,
                }
            }
            acked
        });
        std::thread::sleep(Duration::from_micros(next() % 60_000));
        d.kill();
        acknowledged.extend(uploader.join().unwrap());
        n += 40;
    }
    // Last open: every file in the store is a complete object.
    let d = Daemon::start(&dir);
    let listed = d.req("GET", "/missions", None).json();
    let missions = listed["missions"].as_array().unwrap();
    assert!(missions.len() >= acknowledged.len());
    assert!(
        acknowledged.len() > 20,
        "the kills left too few uploads to check: {}",
        acknowledged.len()
    );
    for m in missions {
        let id = m["id"].as_str().unwrap();
        let mut f = std::fs::File::open(dir.join(format!("store/missions/{id}.json"))).unwrap();
        let mut bytes = Vec::new();
        f.read_to_end(&mut bytes).unwrap();
        let v: Value = serde_json::from_slice(&bytes).expect("a stored mission is whole");
        assert!(v["name"].as_str().unwrap().starts_with("kill9-"));
    }
    for e in std::fs::read_dir(dir.join("store/missions")).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.starts_with(".tmp"), "{name} left behind");
    }
}

/// One journal entry of the native protocol: `KEY=value` lines, or `KEY\n`, a 64-bit
/// little-endian length and the bytes for a value with newlines (systemd's
/// "Native Journal Protocol").
fn journal_fields(mut d: &[u8]) -> std::collections::HashMap<String, String> {
    let mut fields = std::collections::HashMap::new();
    while let Some(nl) = d.iter().position(|&b| b == b'\n') {
        let line = &d[..nl];
        if let Some(eq) = line.iter().position(|&b| b == b'=') {
            let key = String::from_utf8_lossy(&line[..eq]).into_owned();
            fields.insert(key, String::from_utf8_lossy(&line[eq + 1..]).into_owned());
            d = &d[nl + 1..];
        } else {
            let key = String::from_utf8_lossy(line).into_owned();
            let len = u64::from_le_bytes(d[nl + 1..nl + 9].try_into().unwrap()) as usize;
            let value = &d[nl + 9..nl + 9 + len];
            fields.insert(key, String::from_utf8_lossy(value).into_owned());
            d = &d[nl + 9 + len + 1..];
        }
    }
    fields
}

/// Starts the daemon in `dir` with stderr to `dir/stderr` and `JOURNAL_STREAM` naming that
/// file or not; returns the child and the address it listens on.
fn daemon_logging_to(dir: &std::path::Path, journal_stream: bool) -> (std::process::Child, String) {
    use std::os::unix::fs::MetadataExt;
    let stderr = std::fs::File::create(dir.join("stderr")).unwrap();
    let meta = stderr.metadata().unwrap();
    let mut cmd = flightd();
    cmd.arg("daemon")
        .arg("--config")
        .arg(dir.join("flightd.toml"))
        .env("RUST_LOG", "info")
        .env_remove("JOURNAL_STREAM")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(stderr);
    if journal_stream {
        cmd.env("JOURNAL_STREAM", format!("{}:{}", meta.dev(), meta.ino()));
    }
    let mut child = cmd.spawn().unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    for line in out.lines() {
        if let Some(u) = line
            .unwrap()
            .strip_prefix("flightd daemon: listening on http://")
        {
            return (child, u.to_string());
        }
    }
    panic!("the daemon did not start listening");
}

#[test]
fn under_systemd_the_log_goes_to_the_journal_with_its_fields_and_elsewhere_as_plain_text() {
    use std::os::unix::net::UnixDatagram;
    let dir = test_dir("journal");
    write_config(&dir, "");
    let socket = std::path::Path::new("/run/systemd/journal/socket");
    // Without a journald on this machine (CI's container) the test plays journald on its
    // socket; with one, it reads the entry back with journalctl.
    let fake = if socket.exists() {
        None
    } else {
        // The directories this test creates, removed afterwards (innermost first).
        let made: Vec<&std::path::Path> = socket
            .ancestors()
            .skip(1)
            .take(2)
            .filter(|d| !d.exists())
            .collect();
        std::fs::create_dir_all(socket.parent().unwrap()).unwrap();
        let s = UnixDatagram::bind(socket).expect("bind the journal's socket (run as root)");
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        Some((s, made))
    };
    let (mut child, addr) = daemon_logging_to(&dir, true);
    let listening = |f: &std::collections::HashMap<String, String>| {
        f.get("MESSAGE").map(String::as_str) == Some("API listening")
    };
    let entry = match &fake {
        Some((s, _)) => {
            let mut buf = vec![0u8; 65536];
            loop {
                let n = s.recv(&mut buf).expect("a journal entry within 20 s");
                let f = journal_fields(&buf[..n]);
                if listening(&f) {
                    break f;
                }
            }
        }
        None => {
            let pid = child.id();
            let mut found = None;
            for _ in 0..50 {
                let out = std::process::Command::new("journalctl")
                    .args(["-o", "json", "--no-pager", &format!("_PID={pid}")])
                    .output()
                    .expect("journalctl runs");
                found = String::from_utf8_lossy(&out.stdout)
                    .lines()
                    .filter_map(|l| serde_json::from_str::<Value>(l).ok())
                    .map(|v| {
                        let o = v.as_object().cloned().unwrap_or_default();
                        o.into_iter()
                            .map(|(k, v)| (k, v.as_str().unwrap_or_default().to_string()))
                            .collect::<std::collections::HashMap<_, _>>()
                    })
                    .find(listening);
                if found.is_some() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(200));
            }
            found.expect("the daemon's entry in the journal")
        }
    };
    let _ = child.kill();
    let _ = child.wait();
    if let Some((_, made)) = fake {
        let _ = std::fs::remove_file(socket);
        for d in made {
            let _ = std::fs::remove_dir(d);
        }
    }
    // Structured fields journalctl filters on: `journalctl -t flightd-daemon F_ADDR=…`.
    assert_eq!(entry["SYSLOG_IDENTIFIER"], "flightd-daemon", "{entry:?}");
    assert_eq!(entry["F_ADDR"], addr, "{entry:?}");
    assert!(entry.contains_key("F_READY_MS"), "{entry:?}");
    assert_eq!(
        entry["PRIORITY"], "5",
        "info is journald's notice: {entry:?}"
    );
    assert!(entry["TARGET"].starts_with("flightd"), "{entry:?}");
    let text = std::fs::read_to_string(dir.join("stderr")).unwrap();
    assert!(
        !text.contains("API listening"),
        "also written as text: {text}"
    );

    // stderr a file and no JOURNAL_STREAM (or one naming another stream): plain text,
    // no colour codes, no iceoryx2 banner.
    let (mut child, _) = daemon_logging_to(&dir, false);
    let _ = child.kill();
    let _ = child.wait();
    let text = std::fs::read_to_string(dir.join("stderr")).unwrap();
    assert!(text.contains("API listening"), "{text}");
    assert!(!text.contains('\u{1b}'), "escape codes in a file: {text:?}");
    assert!(!text.contains("No config file"), "{text}");
}

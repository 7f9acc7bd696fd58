//! Flights end to end: the real `flightd sim`, `flightd link` and `flightd daemon` processes
//! on localhost, MAVLink over UDP, the operator API over HTTP. Each test flies in real time
//! (the sim steps with the wall clock), so the assertions are about where the vehicle went,
//! never about how long anything took.
//!
//! A flight mostly waits for the vehicle: a stack takes well under a tenth of a core. The
//! tests therefore run with their own harness (libtest-mimic: the same command line and
//! output as `cargo test`'s), [`FLIGHTS_AT_ONCE`] at a time unless `--test-threads` says
//! otherwise; libtest's default, one per core, left this file at a quarter of CI's time.

mod flight_support;

use flight_support::*;
use planner_core::flight_path::FlightPath;
use std::time::Duration;

fn example(name: &str) -> std::path::PathBuf {
    repo().join("examples/shots").join(name)
}

fn phase_names(report: &serde_json::Value) -> Vec<String> {
    report["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_string())
        .collect()
}

/// One flight of [`fly_all`]: the mission, extra `flightd demo --fly` arguments, and the
/// tracking-error limits (mean, max), m.
type Tracked<'a> = (std::path::PathBuf, &'a [&'a str], f64, f64);

/// Flies every mission with its own `flightd demo --fly` (sim, link and daemon) at the same
/// time, and checks each completed with a tracking error under its limits. A stack takes
/// well under a tenth of a core, so concurrent flights cost CI the time of one, not the sum.
fn fly_all(flights: &[Tracked]) {
    let reports: Vec<serde_json::Value> = std::thread::scope(|scope| {
        let running: Vec<_> = flights
            .iter()
            .map(|(mission, extra, _, _)| scope.spawn(move || demo_fly(mission, extra)))
            .collect();
        running.into_iter().map(|r| r.join().unwrap()).collect()
    });
    for ((mission, extra, mean_limit, max_limit), r) in flights.iter().zip(&reports) {
        let name = format!("{} {extra:?}", mission.display());
        assert_eq!(r["completed"], true, "{name}: {r}");
        assert_eq!(
            phase_names(r),
            ["preflight", "takeoff", "transit", "shot", "end"],
            "{name}: {r}"
        );
        let mean = r["tracking_error_mean_m"].as_f64().unwrap();
        let max = r["tracking_error_max_m"].as_f64().unwrap();
        // One truth line every 20 ms of the shot.
        let samples = r["tracking_samples"].as_f64().unwrap();
        let shot_s = r["phases"][3]["duration_s"].as_f64().unwrap();
        assert!(
            samples > 0.8 * shot_s / 0.02,
            "{name}: {samples} samples over {shot_s} s: {r}"
        );
        assert!(
            mean < *mean_limit && max < *max_limit,
            "{name}: mean {mean} m, max {max} m: {r}"
        );
        eprintln!("{name}: tracking mean {mean:.3} m, max {max:.3} m over {shot_s:.1} s");
    }
}

fn the_example_orbit_and_horus_shots_are_tracked_in_calm_air_and_in_wind() {
    let calm: &[&str] = &[];
    let mut flights: Vec<Tracked> = vec![
        (example("tower-orbit.json"), calm, 0.3, 1.0),
        (example("tower-orbit.json"), &["--wind", "5,0,0"], 0.5, 1.5),
        // Retimed, in a cross wind.
        (
            horus("MISSIONPLANNER_Shot2.json"),
            &["--wind", "0,5,0"],
            0.5,
            1.5,
        ),
    ];
    for shot in [
        "MISSIONPLANNER_Shot1.json",
        "MISSIONPLANNER_Shot2.json",
        "ANH_NightTe1.json",
        "trent.json",
        "trent_shot2.json",
    ] {
        flights.push((horus(shot), calm, 0.3, 1.0));
    }
    fly_all(&flights);
}

/// The flyover's look rises above the gimbal's stop (framing, not flight): the vehicle can
/// fly it. Without `--accept-framing-warning` the preflight refuses it by the `framing`
/// check, naming what to accept (the plan itself is not refused); with it, it is flown to
/// the end.
fn a_framing_warning_is_refused_at_preflight_unless_accepted() {
    let flyover = example("tower-flyover.json");
    let accepted = std::thread::scope(|scope| {
        let accepted = scope.spawn(|| demo_fly(&flyover, &["--accept-framing-warning"]));
        check_framing_refusal(demo_fly(&flyover, &[]));
        accepted.join().unwrap()
    });
    assert_eq!(accepted["completed"], true, "{accepted}");
    assert_eq!(
        phase_names(&accepted),
        ["preflight", "takeoff", "transit", "shot", "end"],
        "{accepted}"
    );
}

/// `r` (a `flightd demo --fly` report) was refused at preflight by the `framing` check
/// alone.
fn check_framing_refusal(r: serde_json::Value) {
    assert_eq!(r["completed"], false, "{r}");
    let refusals = r["refused"]["refusals"].as_array().unwrap();
    let framing = refusals
        .iter()
        .find(|x| x["check"] == "framing")
        .unwrap_or_else(|| panic!("{r}"));
    assert!(
        framing["reason"]
            .as_str()
            .unwrap()
            .contains("accept_framing_warning"),
        "{r}"
    );
    assert!(refusals.iter().all(|x| x["check"] != "plan"), "{r}");
}

/// With the follower at rest in `f` (a `GET /flight`), lets the vehicle settle for 3 s,
/// then checks every true position of the next 2 s is on the path (< 0.3 m) and near where
/// the follower rests (< 0.5 m). Returns that plan time, s.
fn holds_on_the_path(s: &Stack, f: &serde_json::Value, path: &FlightPath) -> f64 {
    let tau = f["follower"]["plan_time_s"].as_f64().unwrap();
    std::thread::sleep(Duration::from_secs(3));
    let origin: planner_core::geo::Geodetic = serde_json::from_value(f["origin"].clone()).unwrap();
    let from = planner_core::geo::Geodetic::new(HOME.lat_deg, HOME.lon_deg, HOME.alt_m);
    let since = hal::msg::monotonic_now_ns();
    std::thread::sleep(Duration::from_secs(2));
    let held: Vec<[f64; 3]> = s
        .truth()
        .into_iter()
        .filter(|(t, _)| *t >= since)
        .map(|(_, p)| reframe(p, from, origin))
        .collect();
    assert!(held.len() > 50, "{} truth lines while at rest", held.len());
    let at = path.at(tau).position_m;
    for p in &held {
        let d = distance_to_path(path, *p);
        assert!(d < 0.3, "{d} m off the path while at rest at {p:?}");
        let to_rest: f64 = (0..3).map(|i| (p[i] - at[i]).powi(2)).sum::<f64>().sqrt();
        assert!(to_rest < 0.5, "{to_rest} m from where the follower rests");
    }
    tau
}

fn a_pause_rests_on_the_path_holds_and_resume_finishes_the_shot() {
    let s = Stack::start("pause", HOME, &[], "");
    s.wait_link_ready();
    let (plan, path) = s.plan(&example("tower-orbit.json"));
    let r = s.start_flight(&plan);
    assert_eq!(r.status, 201, "{}", r.text());
    s.wait_flight("the shot to be 6 s in", Duration::from_secs(120), |f| {
        f["phase"] == "shot" && f["follower"]["plan_time_s"].as_f64().unwrap_or(0.0) > 6.0
    });
    let paused = s.daemon.req("POST", "/flight/pause", None);
    assert_eq!(paused.status, 200, "{}", paused.text());
    let f = s.wait_flight("the follower to rest", Duration::from_secs(60), |f| {
        f["follower"]["state"] == "paused"
    });
    assert_eq!(f["reason"], "paused by the operator");
    holds_on_the_path(&s, &f, &path);
    let resumed = s.daemon.req("POST", "/flight/resume", None);
    assert_eq!(resumed.status, 200, "{}", resumed.text());
    let end = s.wait_ended("the flight to end", Duration::from_secs(120));
    assert_eq!(end["phase"], "completed", "{end}");
    assert_eq!(end["progress"], 1.0);
}

/// Runs `flightd VERB --to ADDR --key KEY` (stop, resume) and asserts it was acknowledged.
fn signed(verb: &str, to: std::net::SocketAddr, key: &std::path::Path) {
    let out = flightd()
        .args([verb, "--to", &to.to_string(), "--key"])
        .arg(key)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "flightd {verb}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn a_signed_full_stop_rests_on_the_path_holds_through_api_resume_and_resume_finishes() {
    let s = Stack::start(
        "fullstop",
        HOME,
        &[],
        "[safety]\nbind = \"127.0.0.1:0\"\nkey_file = \"safety.key\"\nstate_file = \"safety.state\"\n",
    );
    let udp = s.daemon.safety.expect("the safety channel is on");
    let key = s.dir.join("safety.key");
    s.wait_link_ready();
    let (plan, path) = s.plan(&example("tower-orbit.json"));
    let r = s.start_flight(&plan);
    assert_eq!(r.status, 201, "{}", r.text());
    s.wait_flight("the shot to be 6 s in", Duration::from_secs(120), |f| {
        f["phase"] == "shot" && f["follower"]["plan_time_s"].as_f64().unwrap_or(0.0) > 6.0
    });
    signed("stop", udp, &key);
    let f = s.wait_flight("the follower to rest", Duration::from_secs(60), |f| {
        f["follower"]["state"] == "paused"
    });
    assert!(
        f["reason"]
            .as_str()
            .unwrap()
            .starts_with("full stop latched"),
        "{f}"
    );
    // Woken at once: the stop ramp's first setpoint left off the follower's schedule.
    assert!(f["follower"]["early_wakes"].as_u64().unwrap() >= 1, "{f}");
    // The operator API cannot lift the latch.
    let resumed = s.daemon.req("POST", "/flight/resume", None);
    assert_eq!(resumed.status, 409, "{}", resumed.text());
    assert_eq!(
        resumed.json()["error"],
        "full-stop-latched",
        "{}",
        resumed.text()
    );
    let tau = holds_on_the_path(&s, &f, &path);
    assert_eq!(
        s.flight()["follower"]["plan_time_s"].as_f64().unwrap(),
        tau,
        "held"
    );
    signed("resume", udp, &key);
    let end = s.wait_ended("the flight to end", Duration::from_secs(120));
    assert_eq!(end["phase"], "completed", "{end}");
    assert_eq!(end["progress"], 1.0);
}

/// `flightd demo --fly` of the example orbit with a signed FULL_STOP 4 s in (its tight part:
/// the centripetal acceleration takes up to 4.9 of the 5.66 m/s² the tilt allows), 8 s in
/// (its gentle part) and 16 s in (while the plan speeds up at 4 m/s² out of its mid-orbit
/// rest), all at once: each rests on the path, within 1.25 × the shortest stop the
/// vehicle's limits allow along the path from the state the datagram found it in
/// (`stop_bound::shortest_stop_along`), and the RESUME finishes the shot.
fn a_full_stop_on_the_orbit_is_within_a_quarter_of_the_shortest_along_its_path() {
    let orbit = example("tower-orbit.json");
    let reports: Vec<serde_json::Value> = std::thread::scope(|scope| {
        let runs: Vec<_> = ["4", "8", "16"]
            .map(|at| {
                let orbit = &orbit;
                scope.spawn(move || demo_fly(orbit, &["--stop-at", at]))
            })
            .into_iter()
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    for (at, r) in ["4", "8", "16"].iter().zip(&reports) {
        check_full_stop(&format!("stop at {at}"), r, 6.0);
    }
}

/// The full stop of a `flightd demo --fly --stop-at` report `r`: from faster than
/// `min_speed` m/s, within 1.25 × the shortest stop along the path from the vehicle's
/// state (and not far below it: a broken yardstick), at rest less than 0.3 m from the
/// path, and the flight completed after the RESUME.
fn check_full_stop(what: &str, r: &serde_json::Value, min_speed: f64) {
    assert_eq!(r["completed"], true, "{what}: {r}");
    let stop = &r["stop"];
    let number = |k: &str| {
        stop[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{what}: no {k}: {r}"))
    };
    let ratio = number("stop_distance_ratio_along_path");
    let to_path = number("stopped_distance_to_path_m");
    eprintln!(
        "{what}: {:.2} m from {:.2} m/s, {ratio:.3} × the shortest along the path \
         ({:.2} m, {:.2} s; {:.3} × the straight-line bound), in {:.2} s, {to_path:.3} m off",
        number("stop_distance_m"),
        number("speed_at_stop_mps"),
        number("shortest_stop_along_path_m"),
        number("shortest_stop_along_path_s"),
        number("stop_distance_ratio"),
        number("stop_time_s"),
    );
    assert!(number("speed_at_stop_mps") > min_speed, "{what}: {r}");
    assert!(ratio <= 1.25, "{what}: {ratio}: {r}");
    // The yardstick itself: the bound takes ArduCopter's limits as exact, the simulated
    // vehicle is held to them only approximately (0.998 measured at 16 s), but a bound far
    // above what was flown would be a broken bound, not a good stop.
    assert!(
        ratio > 0.9,
        "{what}: {ratio}: the bound is above the flown stop: {r}"
    );
    assert!(to_path < 0.3, "{what}: {to_path} m off the path: {r}");
}

fn a_pilot_mode_change_mid_flight_aborts_the_flight() {
    let mut s = Stack::start("pilot", HOME, &[], "");
    s.wait_link_ready();
    let (plan, _) = s.plan(&example("tower-orbit.json"));
    assert_eq!(s.start_flight(&plan).status, 201);
    s.wait_flight("the shot", Duration::from_secs(120), |f| {
        f["phase"] == "shot"
    });
    s.sim.command("mode LOITER");
    let f = s.wait_flight("the abort", Duration::from_secs(10), |f| {
        f["phase"] == "aborted"
    });
    let reason = f["reason"].as_str().unwrap();
    assert!(reason.contains("pilot took over"), "{f}");
    // The daemon sent nothing after: the sim stays in LOITER.
    std::thread::sleep(Duration::from_secs(1));
    assert_eq!(s.sim.status()["mode"], "LOITER");
}

fn a_low_battery_stops_along_the_path_and_returns_to_launch() {
    let mut s = Stack::start("battery", HOME, &[], "");
    s.wait_link_ready();
    let (plan, _) = s.plan(&example("tower-orbit.json"));
    assert_eq!(s.start_flight(&plan).status, 201);
    s.wait_flight("the shot", Duration::from_secs(120), |f| {
        f["phase"] == "shot"
    });
    s.sim.command("battery 20");
    let f = s.wait_ended("the stop", Duration::from_secs(60));
    assert_eq!(f["phase"], "stopped", "{f}");
    assert!(f["reason"].as_str().unwrap().contains("battery"), "{f}");
    assert_eq!(f["follower"]["state"], "stopped");
    // flight.on_low_battery = "rtl" (the default).
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while s.sim.status()["mode"] != "RTL" {
        assert!(std::time::Instant::now() < deadline, "{}", s.sim.status());
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn a_lost_autopilot_link_ends_the_flight_in_the_links_brake() {
    let mut s = Stack::start("linkloss", HOME, &[], "");
    s.wait_link_ready();
    let (plan, _) = s.plan(&example("tower-orbit.json"));
    let r = s.start_flight(&plan);
    assert_eq!(r.status, 201, "{}", r.text());
    s.wait_flight("the shot to be 4 s in", Duration::from_secs(120), |f| {
        f["phase"] == "shot" && f["follower"]["plan_time_s"].as_f64().unwrap_or(0.0) > 4.0
    });
    // Nothing crosses the wire either way for 6 s. The link is the last line of safety:
    // with no fresh position it cannot hold where the vehicle is, so it holds at the newest
    // setpoint and commands BRAKE (sent once the autopilot answers again), ending the
    // session before the daemon's own `on_link_loss` (at the link's 2 s LinkLost) acts.
    s.sim.command("freeze 6");
    let f = s.wait_ended("the end of the flight", Duration::from_secs(60));
    assert_eq!(f["phase"], "aborted", "{f}");
    assert!(
        f["reason"]
            .as_str()
            .unwrap()
            .starts_with("the link ended the session (state brake"),
        "{f}"
    );
    assert!(f["progress"].as_f64().unwrap() < 1.0, "{f}");
    // Once the wire is back the vehicle brakes, then loiters.
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    loop {
        let mode = s.sim.status()["mode"].clone();
        if mode == "BRAKE" || mode == "LOITER" {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "{}", s.sim.status());
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn preflight_refusals_are_named_and_nothing_moves() {
    // No GPS fix.
    let mut s = Stack::start("nofix", HOME, &["--gps-loss"], "");
    let (plan, _) = s.plan(&example("tower-orbit.json"));
    std::thread::sleep(Duration::from_secs(3));
    let r = s.start_flight(&plan);
    assert_eq!(r.status, 409, "{}", r.text());
    let body = r.json();
    assert_eq!(body["error"], "preflight");
    let checks: Vec<&str> = body["refusals"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["check"].as_str().unwrap())
        .collect();
    assert!(checks.contains(&"gps"), "{body}");
    let st = s.sim.status();
    assert_eq!(st["armed"], false, "{st}");
    assert_eq!(s.flight()["phase"], "refused");

    // A first pose far from the vehicle: home 2 km from the mission's origin.
    let far = planner_core::geo::Geodetic::new(HOME.lat_deg + 0.018, HOME.lon_deg, HOME.alt_m);
    let mut s = Stack::start("far", far, &[], "");
    s.wait_link_ready();
    let (plan, _) = s.plan(&example("tower-orbit.json"));
    let r = s.start_flight(&plan);
    assert_eq!(r.status, 409, "{}", r.text());
    let body = r.json();
    let first = &body["refusals"][0];
    assert_eq!(first["check"], "first-pose", "{body}");
    assert!(
        first["reason"]
            .as_str()
            .unwrap()
            .contains("m from the vehicle")
    );
    assert_eq!(s.sim.status()["armed"], false);

    // Outside the fence: a 100 m cylinder about home, which is 150 m north of the
    // mission's origin. Planned about the origin the orbit (30 m about it) is inside;
    // about the real home it is 120 m out or more.
    let north = planner_core::geo::Geodetic::new(
        HOME.lat_deg + 150.0 / 111_320.0,
        HOME.lon_deg,
        HOME.alt_m,
    );
    let mut s = Stack::start("fence", north, &[], "");
    s.wait_link_ready();
    let mut m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(example("tower-orbit.json")).unwrap()).unwrap();
    m["name"] = "tower-orbit-fenced".into();
    m["airspace"] = serde_json::json!({"fence": {"radius_m": 100.0, "ceiling_m": 60.0}});
    let fenced = s.dir.join("fenced.json");
    std::fs::write(&fenced, serde_json::to_vec(&m).unwrap()).unwrap();
    let (plan, _) = s.plan(&fenced);
    let r = s.start_flight(&plan);
    assert_eq!(r.status, 409, "{}", r.text());
    let body = r.json();
    let refusals = body["refusals"].as_array().unwrap();
    let fence = refusals
        .iter()
        .find(|x| x["check"] == "airspace")
        .unwrap_or_else(|| panic!("{body}"));
    assert!(
        fence["reason"].as_str().unwrap().contains("fence_outside"),
        "{body}"
    );
    assert_eq!(s.sim.status()["armed"], false);
}

fn a_killed_daemon_leaves_the_link_holding_and_a_restart_moves_nothing() {
    let mut s = Stack::start("kill", HOME, &[], "");
    s.wait_link_ready();
    let (plan, _) = s.plan(&example("tower-orbit.json"));
    assert_eq!(s.start_flight(&plan).status, 201);
    s.wait_flight("the shot", Duration::from_secs(120), |f| {
        f["phase"] == "shot" && f["follower"]["plan_time_s"].as_f64().unwrap_or(0.0) > 3.0
    });
    let killed_at = hal::msg::monotonic_now_ns();
    s.daemon.kill();
    // The link's rules: a position hold 250 ms after the last setpoint, BRAKE after 1 s.
    let mut watcher = Watcher::new(&s.instance);
    let held = watcher.wait_for("the link's hold", Duration::from_secs(5), |m| {
        m.stale_holds > 0 || m.brakes > 0
    });
    // The rules in their order: the hold first, on a stale setpoint, not yet the BRAKE.
    // (How soon after the kill depends on the scheduler, not on the rules: the link here is
    // not SCHED_FIFO and shares the machine with other flights.)
    let age = held.stamp_ns.saturating_sub(killed_at) as f64 * 1e-9;
    assert!(
        held.stale_holds > 0 && held.brakes == 0 && held.setpoint_age_s >= 0.25,
        "{age} s after the kill: {held:?}"
    );
    // The vehicle comes to rest.
    std::thread::sleep(Duration::from_secs(6));
    let before = s.truth().last().unwrap().1;
    s.restart_daemon();
    let plans = s.daemon.req("GET", "/plans", None).json();
    assert_eq!(plans["plans"].as_array().unwrap().len(), 1, "{plans}");
    assert_eq!(s.daemon.req("GET", "/flight", None).status, 404);
    std::thread::sleep(Duration::from_secs(3));
    let after = s.truth().last().unwrap().1;
    let moved: f64 = (0..3)
        .map(|i| (after[i] - before[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(moved < 0.5, "moved {moved} m after the restart");
    watcher.drain();
    assert_eq!(
        watcher.last.unwrap().session_id,
        0,
        "no session after a restart"
    );
}

/// A vehicle-state watcher on the link's iceoryx2 service.
struct Watcher {
    _node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    sub: iceoryx2::port::subscriber::Subscriber<
        iceoryx2::prelude::ipc::Service,
        hal::msg::VehicleStateMsg,
        (),
    >,
    last: Option<hal::msg::VehicleStateMsg>,
}

impl Watcher {
    fn new(instance: &str) -> Watcher {
        let node = hal::link::bus::node().unwrap();
        let sub = hal::link::bus::vehicle_state_service(&node, instance)
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
        Watcher {
            _node: node,
            sub,
            last: None,
        }
    }

    fn drain(&mut self) {
        while let Ok(Some(s)) = self.sub.receive() {
            self.last = Some(*s.payload());
        }
    }

    fn wait_for(
        &mut self,
        what: &str,
        limit: Duration,
        pred: impl Fn(&hal::msg::VehicleStateMsg) -> bool,
    ) -> hal::msg::VehicleStateMsg {
        let deadline = std::time::Instant::now() + limit;
        loop {
            while let Ok(Some(s)) = self.sub.receive() {
                let m = *s.payload();
                self.last = Some(m);
                if pred(&m) {
                    return m;
                }
            }
            assert!(
                std::time::Instant::now() < deadline,
                "timed out waiting for {what}: {:?}",
                self.last
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// The example scan flown with a signed FULL_STOP 30 s in (at 1.9 m/s, the plan itself
/// slowing from 2 to 1.5 m/s: the path stop lands that braking too), every planned image
/// captured after the RESUME, the coverage kept.
fn the_example_scan_stops_within_a_quarter_of_the_shortest_and_then_captures_every_image() {
    let scene = repo().join("examples/scenes/shed-coarse.obj");
    let r = demo_fly(
        &repo().join("examples/scans/shed-scan.json"),
        &["--scene", scene.to_str().unwrap(), "--stop-at", "30"],
    );
    check_full_stop("the scan's stop at 30", &r, 1.5);
    assert_eq!(
        phase_names(&r),
        ["preflight", "takeoff", "transit", "scan", "end"],
        "{r}"
    );
    let planned = r["images_planned"].as_u64().unwrap();
    assert!(planned > 10, "{r}");
    assert_eq!(r["images_captured"].as_u64(), Some(planned), "{r}");
    assert_eq!(r["images_failed"].as_u64(), Some(0), "{r}");
    assert_eq!(r["captures_logged"].as_u64(), Some(planned), "{r}");
    let (cp, cf) = (
        r["coverage_planned"].as_f64().unwrap(),
        r["coverage_flown"].as_f64().unwrap(),
    );
    assert!(
        cp > 0.0 && cf >= 0.97 * cp,
        "planned {cp} sr, flown {cf} sr: {r}"
    );
}

/// How many tests fly at once by default. Each plans its mission at its start (the ramp
/// table of a shot takes 6–11 s of CPU) within the daemon's 120 s planning limit, and the
/// orbit test flies eight stacks itself: ten at once ran plans past that limit on 2 cores.
const FLIGHTS_AT_ONCE: usize = 4;

/// The trials of the test functions named, each under its own name.
macro_rules! trials {
    ($($test:ident),* $(,)?) => {
        vec![$(libtest_mimic::Trial::test(stringify!($test), || Ok($test()))),*]
    };
}

fn main() -> std::process::ExitCode {
    let mut args = libtest_mimic::Arguments::from_args();
    args.test_threads.get_or_insert(FLIGHTS_AT_ONCE);
    // The longest first (the scan flies ≈ 4 min, the tracking eight stacks), so that they
    // do not start last and run alone.
    let trials = trials![
        the_example_scan_stops_within_a_quarter_of_the_shortest_and_then_captures_every_image,
        the_example_orbit_and_horus_shots_are_tracked_in_calm_air_and_in_wind,
        a_framing_warning_is_refused_at_preflight_unless_accepted,
        a_pause_rests_on_the_path_holds_and_resume_finishes_the_shot,
        a_signed_full_stop_rests_on_the_path_holds_through_api_resume_and_resume_finishes,
        a_full_stop_on_the_orbit_is_within_a_quarter_of_the_shortest_along_its_path,
        a_pilot_mode_change_mid_flight_aborts_the_flight,
        a_low_battery_stops_along_the_path_and_returns_to_launch,
        a_lost_autopilot_link_ends_the_flight_in_the_links_brake,
        preflight_refusals_are_named_and_nothing_moves,
        a_killed_daemon_leaves_the_link_holding_and_a_restart_moves_nothing,
    ];
    libtest_mimic::run(&args, trials).exit_code()
}

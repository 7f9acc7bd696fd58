//! `flightd link` against the real `flightd sim` over UDP on localhost: stale setpoints,
//! pilot override, link loss, the daemon disappearing, SIGTERM while flying (link
//! commands refused from the signal on, a second signal), and the vehicle-state rate.
//! Every wait polls with a generous deadline; nothing asserts on wall-clock durations
//! (the 250 ms / 1 s / 2 s thresholds are checked with a fake clock in hal's unit tests).

mod link_support;

use hal::frames::CopterMode;
use hal::msg::{
    CommandKind, CommandOutcome, LinkCommand, LinkStatus, RefusalReason, RejectReason, SafetyState,
    landed_state,
};
use link_support::*;
use std::process::Stdio;
use std::time::{Duration, Instant};

struct Flight {
    sim: Sim,
    link: Guard,
    watcher: Watcher,
    inst: String,
}

/// Sim + link, GUIDED, armed, hovering 10 m above home, session [`SESSION`] engaged.
/// The link accepts a first setpoint up to 50 m away (these tests fly to targets).
fn airborne(name: &str) -> Flight {
    airborne_with(name, &[])
}

/// [`airborne`] with extra `flightd sim` arguments.
fn airborne_with(name: &str, sim_args: &[&str]) -> Flight {
    let mut f = taken_off(name, sim_args, &["--engage-max-distance-m", "50"]);
    f.watcher.engage(SESSION);
    f
}

/// Sim + link, GUIDED, armed, take-off to 10 m complete, nothing engaged.
fn taken_off(name: &str, sim_args: &[&str], link_args: &[&str]) -> Flight {
    let port = free_udp_port();
    let sim = spawn_sim_with(port, sim_args);
    let inst = instance(name);
    let link = spawn_link(&format!("udpout:127.0.0.1:{port}"), &inst, link_args);
    let mut watcher = Watcher::new(&inst);
    watcher.wait_for("link connected with home and position", |s| {
        s.link() == Some(LinkStatus::Connected)
            && s.home_age_s.is_finite()
            && s.local_position_age_s.is_finite()
    });
    let mut mode = LinkCommand::new(0, CommandKind::SetMode);
    mode.custom_mode = CopterMode::Guided.custom_mode();
    assert_eq!(watcher.command(mode), CommandOutcome::Accepted, "GUIDED");
    // Arming checks may need a moment after boot (GPS, EKF): retry until accepted.
    let start = Instant::now();
    while watcher.command(LinkCommand::new(0, CommandKind::Arm)) != CommandOutcome::Accepted {
        assert!(start.elapsed() < DEADLINE, "sim never accepted arming");
        std::thread::sleep(Duration::from_millis(500));
    }
    let mut takeoff = LinkCommand::new(0, CommandKind::Takeoff);
    takeoff.altitude_m = 10.0;
    assert_eq!(
        watcher.command(takeoff),
        CommandOutcome::Accepted,
        "takeoff"
    );
    watcher.wait_for("take-off complete", |s| s.takeoff_complete == 1);
    Flight {
        sim,
        link,
        watcher,
        inst,
    }
}

/// Polls the sim until the vehicle is within `tolerance_m` of `target` (ENU about HOME).
fn wait_near(sim: &mut Sim, target: [f64; 3], tolerance_m: f64, what: &str) -> [f64; 3] {
    let start = Instant::now();
    loop {
        let status = sim.status();
        let p = geo_about_home(&status["pos_geo"]);
        if distance(&p, &target) < tolerance_m {
            return p;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "{what}: vehicle at {p:?} (about home), {:.2} m from {target:?}; sim {status}",
            distance(&p, &target)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A truth-log path for one test (the sim writes its true state and mode every 20 ms).
fn truth_path(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("{}-truth.jsonl", instance(name)))
}

/// The autopilot's modes in the order the sim's truth log recorded them, each run of
/// equal lines once: the sim's own record, independent of the link's counters and of
/// which 1 Hz heartbeats the test happened to see.
/// The modes in the sim's truth log, in order, once the log reaches sim time `until_s`
/// (s): the sim writes a line every 20 ms of sim time, so a mode the console already shows
/// may not be in the file yet.
fn truth_modes(path: &std::path::Path, until_s: f64) -> Vec<String> {
    let start = Instant::now();
    loop {
        let text = std::fs::read_to_string(path).expect("truth log");
        let mut modes: Vec<String> = vec![];
        let mut last_t = f64::NEG_INFINITY;
        for line in text.lines().filter(|l| l.ends_with('}')) {
            let v: serde_json::Value = serde_json::from_str(line).expect("truth line");
            if let Some(m) = v["mode"].as_str() {
                last_t = v["t"].as_f64().expect("truth line t");
                if modes.last().map(String::as_str) != Some(m) {
                    modes.push(m.to_string());
                }
            }
        }
        if last_t >= until_s {
            return modes;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "truth log {} ends at t = {last_t} s, the sim was at {until_s} s",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn flies_to_the_planned_point_with_home_50_m_from_the_ekf_origin() {
    // Powered up 30 m east and 40 m south of the launch point, carried there and armed:
    // ArduCopter's EKF origin (the origin of LOCAL_NED) is 50 m from home.
    // The altitude floor is above home, and home moves to the vehicle below (12 m up): with
    // the default 2 m floor the plan's setpoints would then be rejected and the link hold,
    // brake and loiter. A floor of 0 keeps them flying, to see the target not jump.
    let mut f = taken_off(
        "origin",
        &["--power-up-offset", "30,-40"],
        &["--engage-max-distance-m", "50", "--min-altitude-m", "0"],
    );
    f.watcher.engage(SESSION);
    let s = f
        .watcher
        .wait_for("EKF origin known", |s| s.ekf_origin_age_s.is_finite());
    let origin = planner_core::geo::Geodetic::new(
        s.ekf_origin.lat_deg,
        s.ekf_origin.lon_deg,
        s.ekf_origin.alt_amsl_m,
    );
    let o = geo_about_home(&serde_json::json!([
        origin.lat_deg,
        origin.lon_deg,
        origin.alt_m
    ]));
    assert!(
        (distance(&o, &[30.0, -40.0, 0.0])) < 0.05,
        "published EKF origin {o:?} about home"
    );
    // The plan's origin is home: the vehicle must reach the planned point, not one 50 m
    // off.
    let target = [5.0, 3.0, 12.0];
    let _publisher = Publisher::start(&f.inst, setpoint_at(target, 0.0));
    wait_near(&mut f.sim, target, 0.3, "planned point");
    // Home moves under the vehicle (a GCS's "set home here" in flight): the target about
    // the EKF origin does not jump.
    f.sim.command("sethome");
    let moved = f.watcher.wait_for("home moved", |s| {
        (s.home.alt_amsl_m - HOME.alt_amsl_m).abs() > 5.0
    });
    assert_eq!(moved.ekf_origin, s.ekf_origin, "the EKF origin stays");
    std::thread::sleep(Duration::from_millis(1500));
    wait_near(&mut f.sim, target, 0.3, "planned point after sethome");
    f.watcher.drain();
    let now = f.watcher.last.unwrap();
    assert_eq!(now.safety(), Some(SafetyState::Streaming), "{now:?}");
}

#[test]
fn stale_setpoints_become_a_position_hold_then_brake_then_loiter() {
    let truth = truth_path("stale");
    let mut f = airborne_with("stale", &["--truth-log", truth.to_str().unwrap()]);
    let mut publisher = Publisher::start(&f.inst, setpoint_at([2.0, 0.0, 10.0], 0.0));
    f.watcher.wait_for("streaming", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > 10
    });
    publisher.stop();
    let s = f.watcher.wait_for("hold published", |s| s.stale_holds >= 1);
    assert!(matches!(
        s.safety(),
        Some(SafetyState::HoldStale | SafetyState::Brake | SafetyState::Loiter)
    ));
    // The autopilot got a position-only target (type_mask 2552) at where the vehicle was,
    // not a repeated setpoint.
    let status = f.sim.status();
    let target = &status["last_target"];
    assert_eq!(
        target["type_mask"].as_u64(),
        Some(2552),
        "last target the sim saw: {status}"
    );
    let held: Vec<f64> = serde_json::from_value(target["pos_enu"].clone()).unwrap();
    let now: Vec<f64> = serde_json::from_value(status["pos_enu"].clone()).unwrap();
    let d = ((held[0] - now[0]).powi(2) + (held[1] - now[1]).powi(2) + (held[2] - now[2]).powi(2))
        .sqrt();
    assert!(
        d < 2.0,
        "hold {held:?} is {d:.2} m from the vehicle at {now:?}"
    );
    // No setpoint for 1 s: BRAKE, then LOITER, seen in the autopilot's own heartbeat
    // (the link sends LOITER only after a BRAKE heartbeat, so BRAKE must show in one;
    // the watcher sees every state the link published).
    f.watcher.wait_for("BRAKE in the heartbeat", |s| {
        s.custom_mode == CopterMode::Brake.custom_mode()
    });
    let loiter = f.watcher.wait_for("LOITER in the heartbeat", |s| {
        s.custom_mode == CopterMode::Loiter.custom_mode()
    });
    assert_eq!(loiter.brakes, 1);
    // And in the sim's own record: GUIDED, then BRAKE, then LOITER, nothing between.
    let now_s = f.sim.status()["t"].as_f64().expect("sim time");
    let modes = truth_modes(&truth, now_s);
    assert!(
        modes.ends_with(&["GUIDED".into(), "BRAKE".into(), "LOITER".into()]),
        "modes the sim flew: {modes:?}"
    );
    drop(f);
    let _ = std::fs::remove_file(&truth);
}

#[test]
fn pilot_mode_change_stops_setpoints_at_once() {
    let mut f = airborne("override");
    let _publisher = Publisher::start(&f.inst, setpoint_at([0.0, 2.0, 10.0], 0.0));
    f.watcher.wait_for("streaming", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > 10
    });
    f.sim.command("mode LOITER");
    let s = f.watcher.wait_for("pilot override", |s| {
        s.safety() == Some(SafetyState::PilotOverride)
    });
    assert!(s.pilot_overrides >= 1);
    let sent = s.setpoints_sent;
    // The publisher keeps going; over the next 50 state messages (≈ 2 s) nothing is sent.
    let until = f.watcher.received + 50;
    while f.watcher.received < until {
        f.watcher.drain();
        std::thread::sleep(Duration::from_millis(10));
    }
    let s = f.watcher.last.unwrap();
    assert_eq!(
        s.setpoints_sent, sent,
        "setpoints sent after the pilot took over"
    );
    assert_eq!(s.custom_mode, CopterMode::Loiter.custom_mode());
    assert_eq!(s.brakes, 0, "the link does not fight the pilot");
}

#[test]
fn link_loss_is_published_and_recovers() {
    let mut f = airborne("linkloss");
    let _publisher = Publisher::start(&f.inst, setpoint_at([0.0, 0.0, 10.0], 0.0));
    f.watcher
        .wait_for("streaming", |s| s.safety() == Some(SafetyState::Streaming));
    f.sim.command("freeze 3");
    let s = f
        .watcher
        .wait_for("link lost", |s| s.link() == Some(LinkStatus::LinkLost));
    assert!(s.link_losses >= 1);
    assert!(s.heartbeat_age_s > 2.0);
    f.watcher.wait_for("link recovered", |s| {
        s.link() == Some(LinkStatus::Connected)
    });
}

/// Not a test: the setpoint publisher process that `daemon_gone` kills (-9).
#[test]
#[ignore = "helper process for daemon_gone_brakes_then_loiters"]
fn helper_setpoint_publisher_process() {
    let inst = std::env::var("FLIGHTD_TEST_INSTANCE").expect("run by daemon_gone only");
    let _p = Publisher::start(&inst, setpoint_at([1.0, 1.0, 10.0], 0.0));
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}

#[test]
fn daemon_gone_brakes_then_loiters() {
    let mut f = airborne("gone");
    let child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "helper_setpoint_publisher_process",
            "--ignored",
            "--nocapture",
        ])
        .env("FLIGHTD_TEST_INSTANCE", &f.inst)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut daemon = Guard(child);
    f.watcher.wait_for("streaming from the other process", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > 10
    });
    daemon.0.kill().unwrap();
    daemon.0.wait().unwrap();
    let mut modes = vec![];
    f.watcher.wait_for("BRAKE then LOITER", |s| {
        if modes.last() != Some(&s.custom_mode) {
            modes.push(s.custom_mode);
        }
        s.custom_mode == CopterMode::Loiter.custom_mode()
    });
    let brake = modes
        .iter()
        .position(|m| *m == CopterMode::Brake.custom_mode());
    let loiter = modes
        .iter()
        .position(|m| *m == CopterMode::Loiter.custom_mode());
    assert!(brake.is_some() && brake < loiter, "modes seen: {modes:?}");
    assert_eq!(f.watcher.last.unwrap().safety(), Some(SafetyState::Loiter));
}

/// Sends SIGTERM to `child` and waits (polling, up to DEADLINE) for it to exit.
fn terminate(child: &mut std::process::Child) -> std::process::ExitStatus {
    let pid = child.id().to_string();
    let sent = std::process::Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .expect("run kill");
    assert!(sent.success(), "kill -TERM {pid}");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "flightd link still running after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn norm(v: &serde_json::Value) -> f64 {
    let v: Vec<f64> = serde_json::from_value(v.clone()).unwrap();
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[test]
fn sigterm_while_flying_holds_brakes_loiters_then_exits() {
    let truth = truth_path("sigterm");
    let mut f = airborne_with("sigterm", &["--truth-log", truth.to_str().unwrap()]);
    // A target 40 m east with 4 m/s feed-forward: the vehicle is moving at the stop.
    let mut sp = setpoint_at([40.0, 0.0, 10.0], 0.0);
    sp.velocity_enu_mps = [4.0, 0.0, 0.0];
    let _publisher = Publisher::start(&f.inst, sp);
    let at_stop = f.watcher.wait_for("moving east at > 1.5 m/s", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.velocity_enu_mps[0] > 1.5
    });
    let status = terminate(&mut f.link.0);
    assert!(status.success(), "flightd link exit: {status}");
    // The publisher kept going; the link stopped streaming, braked and handed over to
    // LOITER (once slower than 0.3 m/s) before it exited.
    let sim = f.sim.status();
    assert_eq!(sim["mode"], "LOITER", "sim after the link exited: {sim}");
    assert!(
        norm(&sim["vel_enu"]) < 0.5,
        "still moving after the stop: {sim}"
    );
    // Its last target was the position-only hold where the vehicle was at the stop, not
    // the 40 m target.
    let target = &sim["last_target"];
    assert_eq!(target["type_mask"].as_u64(), Some(2552), "{sim}");
    let held: Vec<f64> = serde_json::from_value(target["pos_enu"].clone()).unwrap();
    assert!(
        held[0] < 30.0 && held[0] >= at_stop.position_enu_m[0] - 0.5,
        "hold at {held:?}, vehicle at {:?} when the stop was sent",
        at_stop.position_enu_m
    );
    // It braked: the sim's own record of its modes ends GUIDED, BRAKE, LOITER (a link
    // that went straight to LOITER would leave the vehicle in LOITER too).
    let modes = truth_modes(&truth, sim["t"].as_f64().expect("sim time"));
    assert!(
        modes.ends_with(&["GUIDED".into(), "BRAKE".into(), "LOITER".into()]),
        "modes the sim flew: {modes:?}"
    );
    drop(f);
    let _ = std::fs::remove_file(&truth);
}

#[test]
fn vehicle_state_is_published_at_20_hz_or_more() {
    // No autopilot needed: the state (with infinite ages) is published regardless.
    let port = free_udp_port();
    let inst = instance("rate");
    let mut link = spawn_link(&format!("udpout:127.0.0.1:{port}"), &inst, &[]);
    let mut w = Watcher::new(&inst);
    w.wait_for("first state", |_| true);
    // Judged by the publisher's own stamps (CLOCK_MONOTONIC), not by how fast we poll, and
    // by the median interval between consecutive states: a scheduler stall of the link
    // (or of this test: the watcher sees every queued state) stretches a few intervals,
    // not the median; a link publishing below 20 Hz has a median above 50 ms.
    let mut prev = w.last.unwrap();
    let mut intervals_ms: Vec<f64> = vec![];
    let s = w.wait_for("100 consecutive states", |s| {
        if s.seq == prev.seq + 1 {
            intervals_ms.push((s.stamp_ns - prev.stamp_ns) as f64 * 1e-6);
        }
        prev = *s;
        intervals_ms.len() >= 100
    });
    intervals_ms.sort_by(f64::total_cmp);
    let median = intervals_ms[intervals_ms.len() / 2];
    assert!(
        median <= 50.0,
        "vehicle-state every {median:.1} ms (median of 100): below 20 Hz"
    );
    assert_eq!(s.link(), Some(LinkStatus::Connecting));
    assert!(s.heartbeat_age_s.is_infinite());
    // Flying nothing, the link exits cleanly on SIGTERM.
    let status = terminate(&mut link.0);
    assert!(status.success(), "flightd link exit: {status}");
}

#[test]
fn nothing_is_forwarded_before_engage_during_takeoff_or_after_an_override() {
    let port = free_udp_port();
    let mut sim = spawn_sim(port);
    let inst = instance("engage");
    // Default limits: a first setpoint must lie within 2 m of the vehicle.
    let _link = spawn_link(&format!("udpout:127.0.0.1:{port}"), &inst, &[]);
    let mut w = Watcher::new(&inst);
    w.wait_for("link connected with the EKF origin", |s| {
        s.link() == Some(LinkStatus::Connected) && s.ekf_origin_age_s.is_finite()
    });
    // The follower publishes from the start, 10 m above the take-off point.
    let publisher = Publisher::start(&inst, setpoint_at([0.0, 0.0, 10.0], 0.0));
    let mut mode = LinkCommand::new(0, CommandKind::SetMode);
    mode.custom_mode = CopterMode::Guided.custom_mode();
    assert_eq!(w.command(mode), CommandOutcome::Accepted);
    let start = Instant::now();
    while w.command(LinkCommand::new(0, CommandKind::Arm)) != CommandOutcome::Accepted {
        assert!(start.elapsed() < DEADLINE, "sim never accepted arming");
        std::thread::sleep(Duration::from_millis(500));
    }
    let mut takeoff = LinkCommand::new(0, CommandKind::Takeoff);
    takeoff.altitude_m = 10.0;
    assert_eq!(w.command(takeoff), CommandOutcome::Accepted);
    // Climbing in NAV_TAKEOFF (a position target would abort it): engage is refused.
    // (The heartbeat, at 1 Hz, must show GUIDED and armed first.)
    w.wait_for("GUIDED, armed, EXTENDED_SYS_STATE TAKEOFF", |s| {
        s.landed_state == landed_state::TAKEOFF
            && s.custom_mode == CopterMode::Guided.custom_mode()
            && s.armed == 1
    });
    let mut engage = LinkCommand::new(0, CommandKind::Engage);
    engage.session_id = SESSION;
    let r = w.command_report(engage);
    assert_eq!(r.outcome, CommandOutcome::Refused as u32, "{r:?}");
    assert_eq!(r.refusal, RefusalReason::NotAirborne as u32, "{r:?}");
    let s = w.wait_for("take-off complete", |s| s.takeoff_complete == 1);
    // Before engage nothing was forwarded: the autopilot saw no target at all.
    assert_eq!(s.setpoints_sent, 0);
    assert!(s.setpoints_rejected > 0);
    assert_eq!(s.last_reject_reason, RejectReason::NotEngaged as u32);
    assert_eq!(sim.status()["targets_received"], 0, "targets before engage");

    // A first setpoint 30 m away is refused.
    publisher.target.lock().unwrap().position_enu_m = [30.0, 0.0, 10.0];
    std::thread::sleep(Duration::from_millis(100));
    w.engage(SESSION);
    let far = w.wait_for("far first setpoint rejected", |s| {
        s.last_reject_reason == RejectReason::FarFirstSetpoint as u32
    });
    let later = w.wait_for("more rejections", |s| {
        s.setpoints_rejected >= far.setpoints_rejected + 20
    });
    assert_eq!(
        later.setpoints_sent, 0,
        "a far first setpoint was forwarded"
    );
    assert_eq!(later.safety(), Some(SafetyState::Engaged));
    // One near the vehicle starts the session; the plan may then move away.
    publisher.target.lock().unwrap().position_enu_m = [1.0, 0.0, 10.0];
    w.wait_for("streaming", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > 10
    });

    // The pilot takes over and flips back to GUIDED: nothing until the daemon engages
    // again.
    sim.command("mode LOITER");
    w.wait_for("pilot override", |s| {
        s.safety() == Some(SafetyState::PilotOverride) && s.session_id == 0
    });
    sim.command("mode GUIDED");
    let back = w.wait_for("GUIDED again", |s| {
        s.custom_mode == CopterMode::Guided.custom_mode()
    });
    let until = w.received + 50;
    while w.received < until {
        w.drain();
        std::thread::sleep(Duration::from_millis(10));
    }
    let s = w.last.unwrap();
    assert_eq!(
        s.setpoints_sent, back.setpoints_sent,
        "setpoints forwarded after the override without a new engage"
    );
    assert_eq!(s.safety(), Some(SafetyState::PilotOverride));
    publisher.target.lock().unwrap().session_id = SESSION + 1;
    w.engage(SESSION + 1);
    w.wait_for("streaming again", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > back.setpoints_sent
    });
}

#[test]
fn setpoints_stamped_in_the_future_are_rejected_and_go_stale() {
    let mut f = airborne("future");
    let publisher = Publisher::start(&f.inst, setpoint_at([0.0, 0.0, 10.0], 0.0));
    f.watcher.wait_for("streaming", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > 10
    });
    // The publisher switches to a clock 10 s ahead (CLOCK_REALTIME would be decades).
    publisher
        .stamp_offset_ns
        .store(10_000_000_000, std::sync::atomic::Ordering::Relaxed);
    let s = f
        .watcher
        .wait_for("hold after future stamps", |s| s.stale_holds >= 1);
    assert!(s.future_stamps > 0);
    assert_eq!(s.last_reject_reason, RejectReason::FutureStamp as u32);
    let sent = s.setpoints_sent;
    f.watcher
        .wait_for("BRAKE", |s| s.brakes >= 1 && s.future_stamps > 50);
    assert_eq!(f.watcher.last.unwrap().setpoints_sent, sent);
}

#[test]
fn setpoints_stamped_in_the_past_go_stale_though_they_keep_arriving() {
    // A setpoint published 1 s before the link reads it (a stalled publisher queue, a
    // follower replaying old samples) is 1 s old, whenever it arrives.
    let mut f = airborne("past");
    let publisher = Publisher::start(&f.inst, setpoint_at([0.0, 0.0, 10.0], 0.0));
    f.watcher.wait_for("streaming", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > 10
    });
    let holds = f.watcher.last.unwrap().stale_holds;
    publisher.stamp_offset_ns.store(
        0u64.wrapping_sub(1_000_000_000),
        std::sync::atomic::Ordering::Relaxed,
    );
    let s = f
        .watcher
        .wait_for("a hold on 1 s old setpoints", |s| s.stale_holds > holds);
    assert!(
        s.setpoint_age_s >= 0.9,
        "the published age counts from the stamp: {s:?}"
    );
    assert_eq!(s.future_stamps, 0, "{s:?}");
}

#[test]
fn the_watcher_sees_a_state_that_was_never_the_newest_when_it_polled() {
    // A test thread starved for a second finds ~25 states queued; a BRAKE that showed in
    // one 1 Hz heartbeat may be in none but the middle ones. Publish 40 states before the
    // watcher looks, BRAKE in the 20th only.
    let inst = instance("watcher");
    let node = hal::link::bus::node().unwrap();
    let publisher = hal::link::bus::vehicle_state_service(&node, &inst)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let mut w = Watcher::new(&inst);
    let brake = CopterMode::Brake.custom_mode();
    for seq in 1..=40 {
        let mut m = hal::msg::VehicleStateMsg::unknown();
        m.seq = seq;
        m.custom_mode = if seq == 20 {
            brake
        } else {
            CopterMode::Guided.custom_mode()
        };
        publisher.send_copy(m).unwrap();
    }
    let s = w.wait_for_within("the one BRAKE state", Duration::from_secs(5), |s| {
        s.custom_mode == brake
    });
    assert_eq!(s.seq, 20);
    // The states after it stay queued for the next wait, none lost.
    let next = w.wait_for_within("the state after it", Duration::from_secs(5), |s| s.seq > 20);
    assert_eq!(next.seq, 21);
    w.drain();
    assert_eq!((w.last.unwrap().seq, w.received, w.lost), (40, 40, 0));
}

#[test]
fn with_a_key_an_unsigned_autopilot_is_heard_only_with_accept_unsigned() {
    // The sim does not sign its frames.
    let port = free_udp_port();
    let mut sim = spawn_sim(port);
    let key = std::env::temp_dir().join(format!("{}.key", instance("unsignedkey")));
    std::fs::write(
        &key,
        "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff",
    )
    .unwrap();
    let key_arg = key.to_str().unwrap();
    let mavlink = format!("udpout:127.0.0.1:{port}");

    // Without --accept-unsigned: the sim answers the link (it is the sim's peer) and its
    // frames are dropped by the receive path for 3 s of the sim's own time.
    let inst = instance("nounsigned");
    let link = spawn_link(&mavlink, &inst, &["--signing-key", key_arg]);
    let mut w = Watcher::new(&inst);
    w.wait_for("a first state", |_| true);
    let start = Instant::now();
    let since = loop {
        let s = sim.status();
        if !s["peer"].is_null() {
            break s["t"].as_f64().unwrap();
        }
        assert!(
            start.elapsed() < DEADLINE,
            "the sim never heard the link: {s}"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    while sim.status()["t"].as_f64().unwrap() < since + 3.0 {
        assert!(start.elapsed() < DEADLINE, "the sim's clock stands still");
        std::thread::sleep(Duration::from_millis(100));
    }
    w.drain();
    let s = w.last.unwrap();
    assert!(
        s.heartbeat_age_s.is_infinite(),
        "unsigned heartbeat taken: {s:?}"
    );
    assert_eq!(s.link(), Some(LinkStatus::Connecting));
    assert_eq!(s.rx_frames, 0, "unsigned frames decoded");
    drop(link);

    // With it, the same sim is heard.
    let inst = instance("acceptunsigned");
    let _link = spawn_link(
        &mavlink,
        &inst,
        &["--signing-key", key_arg, "--accept-unsigned"],
    );
    let mut w = Watcher::new(&inst);
    w.wait_for("connected to the unsigned sim", |s| {
        s.link() == Some(LinkStatus::Connected) && s.heartbeat_age_s.is_finite()
    });
    let _ = std::fs::remove_file(&key);
}

#[test]
fn a_second_signal_while_stopping_exits_at_once_with_status_1() {
    let mut f = airborne("twosignals");
    // Moving east at 4 m/s: the stop (hold, BRAKE until slow, LOITER) takes a while.
    let mut sp = setpoint_at([40.0, 0.0, 10.0], 0.0);
    sp.velocity_enu_mps = [4.0, 0.0, 0.0];
    let _publisher = Publisher::start(&f.inst, sp);
    f.watcher.wait_for("moving east at > 1.5 m/s", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.velocity_enu_mps[0] > 1.5
    });
    // The sim stops answering: the stop the first signal starts can then end only by
    // its BRAKE and LOITER commands failing (4 sends 1 s apart each) or by the 10 s
    // limit, seconds away, so the second signal lands while stopping even when this
    // thread is stalled between the two (unfrozen, the whole stop takes ≈ 2 s here).
    // The console answers in order: once `status` says frozen, the freeze is in force.
    f.sim.command("freeze 60");
    let sim = f.sim.status();
    assert_eq!(sim["frozen"], true, "{sim}");
    let pid = f.link.0.id().to_string();
    let kill = |pid: &str| {
        let sent = std::process::Command::new("kill")
            .args(["-TERM", pid])
            .status()
            .expect("run kill");
        assert!(sent.success(), "kill -TERM {pid}");
    };
    kill(&pid);
    // The first signal was handled: the link is stopping (it no longer streams).
    f.watcher.wait_for("the stop under way", |s| {
        s.safety() != Some(SafetyState::Streaming)
    });
    let second = Instant::now();
    kill(&pid);
    let status = loop {
        if let Some(status) = f.link.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            second.elapsed() < DEADLINE,
            "flightd link still running after two signals"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(1), "flightd link exit: {status}");
    // At once, not at the end of the stop: with the sim frozen the first signal's stop
    // lasts until its 10 s limit (link_commands_are_refused_from_the_first_signal_on
    // exits so, status 0), a link that ignored the second signal would exit ≈ 10 s
    // after it. 5 s leaves room for a stalled scheduler either way.
    assert!(
        second.elapsed() < Duration::from_secs(5),
        "exited {:?} after the second signal",
        second.elapsed()
    );
}

#[test]
fn link_commands_are_refused_from_the_first_signal_on() {
    // docs/link.md: "Link commands from the daemon are refused from the signal on" (a
    // mode command would replace the stop's BRAKE or LOITER). End to end: SIGTERM to the
    // `flightd link` process, not a stop requested inside the loop.
    let mut f = airborne("refusedstop");
    let _publisher = Publisher::start(&f.inst, setpoint_at([0.0, 0.0, 10.0], 0.0));
    f.watcher.wait_for("streaming", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > 10
    });
    let guided = || {
        let mut c = LinkCommand::new(0, CommandKind::SetMode);
        c.custom_mode = CopterMode::Guided.custom_mode();
        c
    };
    // Control: before the signal the same command goes to the autopilot and is accepted.
    let before = f.watcher.command_report(guided());
    assert_eq!(
        before.outcome,
        CommandOutcome::Accepted as u32,
        "{before:?}"
    );
    // The sim stops answering, so the stop cannot end for seconds (BRAKE and LOITER
    // must fail first, 4 sends 1 s apart each, or the 10 s limit pass): the commands
    // below reach a link that is still stopping even if this thread stalls. The console
    // answers in order: once `status` says frozen, the freeze is in force.
    f.sim.command("freeze 60");
    let sim = f.sim.status();
    assert_eq!(sim["frozen"], true, "{sim}");
    let pid = f.link.0.id().to_string();
    let sent = std::process::Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .expect("run kill");
    assert!(sent.success(), "kill -TERM {pid}");
    f.watcher.wait_for("the stop under way", |s| {
        s.safety() != Some(SafetyState::Streaming)
    });
    let mode = f.watcher.command_report(guided());
    let mut engage = LinkCommand::new(0, CommandKind::Engage);
    engage.session_id = SESSION + 1;
    let session = f.watcher.command_report(engage);
    for r in [mode, session] {
        assert_eq!(r.outcome, CommandOutcome::Refused as u32, "{r:?}");
        assert_eq!(r.refusal, RefusalReason::Stopping as u32, "{r:?}");
        assert_eq!(r.mav_result, hal::msg::NO_MAV_RESULT, "nothing sent: {r:?}");
    }
    // The stop still ends by itself (its commands failed or its limit passed): status 0.
    let start = Instant::now();
    let status = loop {
        if let Some(status) = f.link.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "flightd link still running {DEADLINE:?} after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "flightd link exit: {status}");
}

#[test]
fn frames_from_another_system_are_dropped_and_counted() {
    // docs/link.md, `--target-sysid`: frames from other systems are counted in
    // `rx_errors` and dropped. A second vehicle (system 2) heard on the link's port says
    // LOITER, armed: taken for the autopilot's it would end the session as a pilot
    // override.
    use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
    let mut f = airborne("othersystem");
    let _publisher = Publisher::start(&f.inst, setpoint_at([0.0, 0.0, 10.0], 0.0));
    let before = f.watcher.wait_for("streaming", |s| {
        s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > 10
    });
    let status = f.sim.status();
    let link: std::net::SocketAddr = status["peer"]
        .as_str()
        .unwrap_or_else(|| panic!("the sim knows the link's address: {status}"))
        .parse()
        .unwrap();
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let loiter = MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode: CopterMode::Loiter.custom_mode(),
        mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        system_status: apm::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let send = |system_id: u8, count: u8| {
        for sequence in 0..count {
            let mut raw = mavlink::MAVLinkV2MessageRaw::new();
            raw.serialize_message(
                mavlink::MavHeader {
                    system_id: system_id.into(),
                    component_id: 1,
                    sequence,
                },
                &loiter,
            );
            socket.send_to(raw.raw_bytes(), link).unwrap();
        }
    };
    send(2, 5);
    let counted = f
        .watcher
        .wait_for("system 2's five frames in rx_errors", |s| {
            s.rx_errors >= before.rx_errors + 5
        });
    // Dropped: the session streams on in GUIDED, no override (a state published once
    // all five were handled, and one 10 setpoints later).
    let later = f.watcher.wait_for("10 more setpoints", |s| {
        s.setpoints_sent >= counted.setpoints_sent + 10
    });
    for s in [counted, later] {
        assert_eq!(s.safety(), Some(SafetyState::Streaming), "{s:?}");
        assert_eq!(s.pilot_overrides, 0, "{s:?}");
        assert_eq!(s.custom_mode, CopterMode::Guided.custom_mode(), "{s:?}");
        assert_eq!(s.session_id, SESSION, "{s:?}");
    }
    // Control: the same frame from system 1 reaches the link and is the autopilot's.
    send(1, 1);
    let s = f
        .watcher
        .wait_for("system 1's LOITER heartbeat taken", |s| {
            s.pilot_overrides >= 1
        });
    assert_eq!(s.safety(), Some(SafetyState::PilotOverride), "{s:?}");
}

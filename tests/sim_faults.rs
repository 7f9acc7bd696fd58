//! `flightd sim` end to end over real UDP on localhost: run-time fault injection through
//! stdin (freeze, pilot mode change, GPS loss, battery), bad input on the wire, and the
//! truth log. Timing is judged in sim time (time_boot_ms), never by the wall clock; every
//! wait polls with a generous deadline.

mod sim_support;

use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use sim_support::*;
use std::time::{Duration, Instant};

#[test]
fn freeze_silences_the_link_for_its_duration_then_telemetry_resumes() {
    let mut sim = Sim::spawn(&[]);
    sim.wait_for("telemetry", time_boot_ms);
    // Sim time moves only as the test advances it (0.1 s at a time, saying hello before
    // each): the freeze's window is exact whatever the scheduler does.
    sim.console("clock manual");
    let before = sim
        .advance(0.1)
        .iter()
        .filter_map(time_boot_ms)
        .max()
        .expect("telemetry before the freeze");
    sim.console("freeze 2");
    let mut after = vec![];
    for _ in 0..30 {
        after.push(
            sim.advance(0.1)
                .iter()
                .filter_map(time_boot_ms)
                .collect::<Vec<_>>(),
        );
    }
    // Nothing for 2 s, then telemetry again at its next tick: the timestamped streams run
    // at their 4 Hz default, in phase through the freeze, so the gap is 2 s or 2.25 s
    // (± one 2.5 ms step).
    let first = after
        .iter()
        .flatten()
        .min()
        .expect("telemetry after the freeze");
    let gap = first - before;
    assert!(
        (1997..=2003).contains(&gap) || (2247..=2253).contains(&gap),
        "first telemetry {gap} ms after the last one before the 2 s freeze"
    );
    assert!(
        after[..19].iter().all(Vec::is_empty),
        "telemetry during the freeze"
    );
    // And it keeps flowing: 4 Hz over the last second.
    let mut last_second: Vec<u32> = after[20..].iter().flatten().copied().collect();
    last_second.sort_unstable();
    last_second.dedup();
    assert!(
        last_second.len() >= 4,
        "telemetry after the freeze: {last_second:?}"
    );
    let status = sim.status();
    assert_eq!(status["frozen"], false, "{status}");
    assert!(
        status["inbound"]["dropped_by_faults"].as_u64().unwrap() >= 1,
        "hellos during the freeze dropped: {status}"
    );
}

#[test]
fn pilot_mode_change_shows_in_the_heartbeat() {
    let mut sim = Sim::spawn(&[]);
    sim.wait_for("STABILIZE at boot", |m| match m {
        MavMessage::HEARTBEAT(h) => (h.custom_mode == 0).then_some(()),
        _ => None,
    });
    sim.console("mode LOITER");
    let h = sim.wait_for("LOITER (5) in the heartbeat", |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == 5 => Some(h.clone()),
        _ => None,
    });
    assert_eq!(h.mavtype, apm::MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(sim.status()["mode"], "LOITER");
}

/// COMPONENT_ARM_DISARM (param1 1 arm, 0 disarm); the result its COMMAND_ACK carries.
fn arm(sim: &mut Sim, on: bool) -> apm::MavResult {
    sim.command(command_long(
        apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [f32::from(u8::from(on)), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ))
}

#[test]
fn gps_loss_blocks_arming_in_guided_not_stabilize_and_low_battery_blocks_arming() {
    // AP_Arming_Copter::mandatory_position_checks: a mode that requires a position
    // (GUIDED, LOITER …) needs a position estimate to arm, forced or not; STABILIZE does
    // not.
    let mut sim = Sim::spawn(&["--battery-pct", "80"]);
    sim.wait_for("a 3D fix", |m| match m {
        MavMessage::GPS_RAW_INT(g) => {
            (g.fix_type == apm::GpsFixType::GPS_FIX_TYPE_3D_FIX).then_some(())
        }
        _ => None,
    });
    sim.console("mode GUIDED");
    assert_eq!(sim.status()["mode"], "GUIDED");
    sim.console("gps off");
    sim.wait_for("no fix", |m| match m {
        MavMessage::GPS_RAW_INT(g) => {
            (g.fix_type == apm::GpsFixType::GPS_FIX_TYPE_NO_FIX).then_some(())
        }
        _ => None,
    });
    // LOITER needs GPS too: the pilot's switch is refused.
    sim.console("mode LOITER");
    assert_eq!(sim.status()["mode"], "GUIDED");
    assert_eq!(
        arm(&mut sim, true),
        apm::MavResult::MAV_RESULT_FAILED,
        "armed in GUIDED without GPS"
    );
    assert_eq!(sim.status()["armed"], false);
    // Forced (param2 = 2989) too: ArduCopter's forced arm still runs its mandatory
    // checks (AP_Arming_Copter::mandatory_checks → mandatory_position_checks).
    assert_eq!(
        sim.command(command_long(
            apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 2989.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )),
        apm::MavResult::MAV_RESULT_FAILED,
        "force-armed in GUIDED without GPS"
    );
    assert_eq!(sim.status()["armed"], false);
    // The refusal is the mode's need of a position: in STABILIZE the same vehicle,
    // still without GPS, arms.
    sim.console("mode STABILIZE");
    assert_eq!(sim.status()["mode"], "STABILIZE");
    assert_eq!(arm(&mut sim, true), apm::MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(sim.status()["armed"], true);
    assert_eq!(arm(&mut sim, false), apm::MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(sim.status()["armed"], false);

    // A low battery refuses arming, in STABILIZE too (which armed above at 80 %).
    sim.console("gps on");
    sim.console("battery 10");
    sim.wait_for("10 % in SYS_STATUS", |m| match m {
        MavMessage::SYS_STATUS(s) => (s.battery_remaining == 10).then_some(()),
        _ => None,
    });
    assert_eq!(
        arm(&mut sim, true),
        apm::MavResult::MAV_RESULT_FAILED,
        "low battery refuses arming"
    );
    assert_eq!(sim.status()["armed"], false);
}

#[test]
fn bad_input_is_counted_and_the_sim_keeps_answering() {
    let mut sim = Sim::spawn(&[]);
    sim.wait_for("telemetry", time_boot_ms);
    sim.send_raw(b"definitely not mavlink");
    sim.send_raw(&[0xFD; 9]);
    sim.send_raw(&vec![0x55; 5000]);
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        },
        &MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA::DEFAULT),
    );
    let mut corrupt = raw.raw_bytes().to_vec();
    let n = corrupt.len();
    corrupt[n - 1] ^= 0xA5;
    sim.send_raw(&corrupt);
    // A command for another system is ignored (no ACK) and counted.
    sim.send(&MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1: 1.0,
        command: apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: 42,
        target_component: 1,
        ..apm::COMMAND_LONG_DATA::DEFAULT
    }));
    sim.wait_for("telemetry after the garbage", time_boot_ms);
    let start = Instant::now();
    loop {
        let s = sim.status();
        let i = &s["inbound"];
        let ok = i["garbage_bytes"].as_u64().unwrap() >= 22
            && i["truncated"].as_u64().unwrap() >= 1
            && i["oversize"].as_u64().unwrap() >= 1
            && i["crc_errors"].as_u64().unwrap() >= 1
            && i["wrong_target"].as_u64().unwrap() >= 1;
        if ok {
            assert_eq!(s["armed"], false);
            break;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "counters never showed the bad input: {s}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn truth_log_has_a_line_per_20_ms_of_sim_time() {
    let dir = std::env::temp_dir().join(format!("flightd-sim-truth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("truth.jsonl");
    let mut sim = Sim::spawn(&["--truth-log", path.to_str().unwrap()]);
    sim.wait_for("telemetry", time_boot_ms);
    let start = Instant::now();
    let lines: Vec<serde_json::Value> = loop {
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        let complete: Vec<&str> = text.lines().filter(|l| l.ends_with('}')).collect();
        if complete.len() >= 60 {
            break complete
                .iter()
                .map(|l| serde_json::from_str(l).expect("JSON line"))
                .collect();
        }
        assert!(
            start.elapsed() < DEADLINE,
            "truth log stays short: {} lines",
            complete.len()
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    for pair in lines.windows(2) {
        let dt = pair[1]["t"].as_f64().unwrap() - pair[0]["t"].as_f64().unwrap();
        assert!((dt - 0.02).abs() < 1e-3, "spacing {dt}");
    }
    let l = &lines[10];
    assert_eq!(l["mode"], "STABILIZE");
    assert_eq!(l["armed"], false);
    assert_eq!(l["pos_enu"], serde_json::json!([0.0, 0.0, 0.0]));
    assert_eq!(l["att_q_wxyz"].as_array().unwrap().len(), 4);
    drop(sim);
    std::fs::remove_dir_all(&dir).unwrap();
}

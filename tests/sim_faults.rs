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
    let before = sim.wait_for("telemetry", time_boot_ms);
    sim.console("freeze 2");
    // The next sample after the freeze is ≥ 2 s of sim time after the last one before it.
    let mut last = before;
    let after = sim.wait_for("telemetry after the freeze", |m| {
        let t = time_boot_ms(m)?;
        let gap = t.saturating_sub(last);
        last = t;
        (gap >= 1900).then_some((t, gap))
    });
    assert!(
        after.1 < 4000,
        "telemetry resumed right after the 2 s freeze, gap {} ms",
        after.1
    );
    let status = sim.status();
    assert_eq!(status["frozen"], false, "{status}");
    assert!(
        status["inbound"]["dropped_by_faults"].as_u64().unwrap() >= 1,
        "hellos during the freeze dropped: {status}"
    );
    // And it keeps flowing.
    sim.wait_for("more telemetry", time_boot_ms);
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

#[test]
fn gps_loss_and_low_battery_are_published_and_block_arming() {
    let mut sim = Sim::spawn(&["--battery-pct", "80"]);
    sim.wait_for("a 3D fix", |m| match m {
        MavMessage::GPS_RAW_INT(g) => {
            (g.fix_type == apm::GpsFixType::GPS_FIX_TYPE_3D_FIX).then_some(())
        }
        _ => None,
    });
    sim.console("gps off");
    sim.wait_for("no fix", |m| match m {
        MavMessage::GPS_RAW_INT(g) => {
            (g.fix_type == apm::GpsFixType::GPS_FIX_TYPE_NO_FIX).then_some(())
        }
        _ => None,
    });
    // LOITER needs GPS: the pilot's switch is refused.
    sim.console("mode LOITER");
    assert_eq!(sim.status()["mode"], "STABILIZE");
    sim.console("gps on");
    sim.console("battery 10");
    sim.wait_for("10 % in SYS_STATUS", |m| match m {
        MavMessage::SYS_STATUS(s) => (s.battery_remaining == 10).then_some(()),
        _ => None,
    });
    let arm = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1: 1.0,
        command: apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: 1,
        target_component: 1,
        ..apm::COMMAND_LONG_DATA::DEFAULT
    });
    sim.send(&arm);
    let ack = sim.wait_for("arming ACK", |m| match m {
        MavMessage::COMMAND_ACK(a) if a.command == apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
            Some(a.result)
        }
        _ => None,
    });
    assert_eq!(
        ack,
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

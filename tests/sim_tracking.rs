//! `flightd sim` tracks a feasible trajectory streamed over UDP like the link streams it:
//! GUIDED, arm, takeoff, then SET_POSITION_TARGET_LOCAL_NED with position, velocity and
//! acceleration (type_mask 3072) along a circle at 50 Hz of sim time. The circle is flown
//! with the sim's clock in manual mode, one target per 20 ms advanced by the test, so a
//! scheduler stall of either process changes nothing; the truth log measures the error as
//! the distance to the circle.

mod sim_support;

use hal::frames::{enu_to_ned, type_mask};
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use nalgebra::Vector3;
use sim_support::*;

#[test]
fn streamed_circle_is_tracked_within_30_cm() {
    let dir = std::env::temp_dir().join(format!("flightd-sim-track-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("truth.jsonl");
    let mut sim = Sim::spawn(&["--truth-log", log.to_str().unwrap()]);
    sim.wait_for("telemetry", time_boot_ms);
    let guided = command_long(
        apm::MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(sim.command(guided), apm::MavResult::MAV_RESULT_ACCEPTED);
    let arm = command_long(
        apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(sim.command(arm), apm::MavResult::MAV_RESULT_ACCEPTED);
    let takeoff = command_long(
        apm::MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 10.0],
    );
    assert_eq!(sim.command(takeoff), apm::MavResult::MAV_RESULT_ACCEPTED);
    sim.wait_for("10 m", |m| match m {
        MavMessage::LOCAL_POSITION_NED(l) => ((l.z + 10.0).abs() < 0.1).then_some(()),
        _ => None,
    });

    // Circle of radius 8 m at 3 m/s through the hover point, centre 8 m west of it.
    let (r, speed, h) = (8.0, 3.0, 10.0);
    let w = speed / r;
    let centre = Vector3::new(-r, 0.0, h);
    // From here sim time moves only when the test advances it.
    sim.console("clock manual");
    let t_start = sim.console.advance(0.0);
    let lap = std::f64::consts::TAU / w;
    // One and a half laps of plan time, a target per 20 ms of sim time.
    let targets = (1.5 * lap / 0.02).ceil() as usize;
    for i in 0..targets {
        let t = i as f64 * 0.02;
        let (s, c) = (w * t).sin_cos();
        let p = centre + Vector3::new(r * c, r * s, 0.0);
        let v = Vector3::new(-r * w * s, r * w * c, 0.0);
        let a = Vector3::new(-r * w * w * c, -r * w * w * s, 0.0);
        let (p, v, a) = (enu_to_ned(&p), enu_to_ned(&v), enu_to_ned(&a));
        sim.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: 0,
                x: p.x as f32,
                y: p.y as f32,
                z: p.z as f32,
                vx: v.x as f32,
                vy: v.y as f32,
                vz: v.z as f32,
                afx: a.x as f32,
                afy: a.y as f32,
                afz: a.z as f32,
                yaw: 0.0,
                yaw_rate: 0.0,
                type_mask: apm::PositionTargetTypemask::from_bits_truncate(type_mask::POS_VEL_ACC),
                target_system: 1,
                target_component: 1,
                coordinate_frame: apm::MavFrame::MAV_FRAME_LOCAL_NED,
            },
        ));
        sim.console.advance(0.02);
    }
    let status = sim.status();
    assert_eq!(status["last_target"]["type_mask"], 3072, "{status}");
    assert_eq!(status["last_target"]["outcome"], "Accepted", "{status}");
    let t_end = status["t"].as_f64().unwrap();
    drop(sim);

    let text = std::fs::read_to_string(&log).unwrap();
    let mut worst: f64 = 0.0;
    let mut samples = 0;
    let mut moved: f64 = 0.0;
    for line in text.lines().filter(|l| l.ends_with('}')) {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let t = v["t"].as_f64().unwrap();
        // Skip the transient from hover into the circle (4 s) and the end of the stream.
        if t < t_start + 4.0 || t > t_end - 0.5 {
            continue;
        }
        let p: Vec<f64> = v["pos_enu"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let d = Vector3::new(p[0], p[1], p[2]) - centre;
        let radial = (d.x.hypot(d.y) - r).abs();
        worst = worst.max(radial.hypot(d.z));
        moved = moved.max(p[0].abs());
        samples += 1;
    }
    eprintln!(
        "circle r = {r} m at {speed} m/s: worst distance to the circle {worst:.3} m over {samples} truth samples"
    );
    assert!(samples > 300, "only {samples} truth samples on the circle");
    assert!(moved > 1.8 * r, "went round the circle: max |east| {moved}");
    assert!(worst < 0.3, "tracking error {worst} m");
    std::fs::remove_dir_all(&dir).unwrap();
}

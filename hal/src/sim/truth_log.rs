//! The truth log: one JSON line per 20 ms of sim time with the true state, so tests and the
//! demo can measure tracking error against what the vehicle really did.
//!
//! `{"t":12.34,"mono_ns":…,"pos_enu":[e,n,u],"vel_enu":[e,n,u],"att_q_wxyz":[w,x,y,z],"mode":"GUIDED","armed":true}`
//! — t in s of sim time, `mono_ns` the CLOCK_MONOTONIC instant of that sim time (the sim
//! runs in step with the wall clock, so other processes' monotonic stamps compare with it),
//! positions in m ENU about the EKF origin (home unless `--power-up-offset`), velocity in
//! m/s, attitude the rotation body FLU → ENU.
//!
//! Each camera trigger adds a line `{"capture":n,"t":…,"mono_ns":…,"pos_enu":[…],"att_q_wxyz":[…],"gimbal_pitch_rad":p}`
//! with the camera's pose when the trigger was handled (within one sim step).

use super::world::World;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Sim-time spacing of truth-log lines, s.
pub const TRUTH_LOG_PERIOD_S: f64 = 0.02;

/// A truth-log writer.
#[derive(Debug)]
pub struct TruthLog {
    out: BufWriter<File>,
    next_s: f64,
    /// CLOCK_MONOTONIC ns at sim time 0.
    mono_at_zero_ns: u64,
    captures: u32,
}

impl TruthLog {
    /// Creates (truncates) the log at `path`.
    pub fn create(path: &Path) -> io::Result<Self> {
        Ok(TruthLog {
            out: BufWriter::new(File::create(path)?),
            next_s: TRUTH_LOG_PERIOD_S,
            mono_at_zero_ns: crate::msg::monotonic_now_ns(),
            captures: 0,
        })
    }

    /// Sets the CLOCK_MONOTONIC instant of sim time 0, ns (the real-time loop's start).
    pub fn set_clock(&mut self, mono_at_zero_ns: u64) {
        self.mono_at_zero_ns = mono_at_zero_ns;
    }

    fn mono_ns(&self, t_s: f64) -> u64 {
        self.mono_at_zero_ns + (t_s * 1e9) as u64
    }

    /// Writes a line if the world's time has reached the next 20 ms mark.
    pub fn record(&mut self, world: &World) -> io::Result<()> {
        let triggers = world.autopilot.triggers();
        let captured = self.captures < triggers;
        while self.captures < triggers {
            self.captures += 1;
            let s = world.body.state();
            let (p, q) = (s.position_enu_m, s.attitude.into_inner());
            writeln!(
                self.out,
                "{{\"capture\":{},\"t\":{:.4},\"mono_ns\":{},\"pos_enu\":[{:.5},{:.5},{:.5}],\"att_q_wxyz\":[{:.6},{:.6},{:.6},{:.6}],\"gimbal_pitch_rad\":{:.6}}}",
                self.captures,
                world.time_s,
                self.mono_ns(world.time_s),
                p.x,
                p.y,
                p.z,
                q.w,
                q.i,
                q.j,
                q.k,
                world.autopilot.gimbal().pitch_rad()
            )?;
        }
        if world.time_s + 1e-9 < self.next_s {
            if captured {
                self.out.flush()?;
            }
            return Ok(());
        }
        self.next_s += TRUTH_LOG_PERIOD_S;
        let s = world.body.state();
        let (p, v, q) = (
            s.position_enu_m,
            s.velocity_enu_mps,
            s.attitude.into_inner(),
        );
        writeln!(
            self.out,
            "{{\"t\":{:.4},\"mono_ns\":{},\"pos_enu\":[{:.5},{:.5},{:.5}],\"vel_enu\":[{:.5},{:.5},{:.5}],\"att_q_wxyz\":[{:.6},{:.6},{:.6},{:.6}],\"mode\":\"{}\",\"armed\":{}}}",
            world.time_s,
            self.mono_ns(world.time_s),
            p.x,
            p.y,
            p.z,
            v.x,
            v.y,
            v.z,
            q.w,
            q.i,
            q.j,
            q.k,
            world.autopilot.mode().name(),
            world.autopilot.armed()
        )?;
        // Readers follow the file while the sim runs.
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner_core::geo::Geodetic;
    use planner_core::vehicle::Vehicle;

    #[test]
    fn writes_one_parseable_line_per_20_ms() {
        let dir = std::env::temp_dir().join(format!("flightd-truth-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("truth.jsonl");
        let mut log = TruthLog::create(&path).unwrap();
        let mut w = World::new(
            &Vehicle::iris_plus(),
            Geodetic::new(37.4, -122.1, 10.0),
            100.0,
            [0.0, 0.0],
        )
        .unwrap();
        for _ in 0..400 {
            w.step(1.0 / 400.0);
            log.record(&w).unwrap();
        }
        drop(log);
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert!(
            (50..=51).contains(&lines.len()),
            "{} lines in 1 s",
            lines.len()
        );
        for pair in lines.windows(2) {
            let dt = pair[1]["t"].as_f64().unwrap() - pair[0]["t"].as_f64().unwrap();
            assert!((dt - 0.02).abs() < 1e-3, "spacing {dt}");
        }
        let last = &lines[lines.len() - 1];
        assert_eq!(last["mode"], "STABILIZE");
        assert_eq!(last["armed"], false);
        assert_eq!(last["pos_enu"].as_array().unwrap().len(), 3);
        assert_eq!(last["att_q_wxyz"].as_array().unwrap().len(), 4);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

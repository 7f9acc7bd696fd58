//! Retimes every Horus shot in `shared/data/horus-shots/` and the four generated aggressive
//! shots, and prints per-shot status, durations and solve time, then the median and maximum.
//!
//! `cargo run --release -p planner-core --example retime_shot -- [N] [--fastest] [--only NAME]`
//!
//! N is the optimisation grid (default 100); `--fastest` also solves for the fastest duration;
//! `--only` keeps the shots whose name contains NAME.
//! Peak memory: `/usr/bin/time -v target/release/examples/retime_shot 100`.

#[path = "../tests/horus_files/mod.rs"]
mod horus_files;
#[path = "../tests/retime_support/mod.rs"]
mod retime_support;

use planner_core::mission::{Mission, RetimeMode, VehiclePresets, parse_mission};
use planner_core::retime::{RetimeSettings, RetimeStatus, retime};
use planner_core::shot::ShotTrajectory;
use planner_core::trajectory::Trajectory;
use planner_core::vehicle::Vehicle;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(100);
    let fastest = args.iter().any(|a| a == "--fastest");
    let settings = RetimeSettings::default()
        .with_samples(n)
        .with_report_fastest(fastest);

    let mut shots: Vec<(String, Box<dyn Trajectory>, Vehicle)> = Vec::new();
    let files = horus_files::horus_files();
    for p in files {
        let name = p.file_stem().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&p).expect("readable shot");
        if let Ok(Mission::Shot(m)) = parse_mission(&text, &VehiclePresets::builtin())
            && let Ok(t) = ShotTrajectory::from_mission(&m)
        {
            shots.push((name, Box::new(t), m.vehicle.clone()));
        }
    }
    for a in retime_support::aggressive() {
        shots.push((
            format!("generated:{}", a.name),
            Box::new(a),
            Vehicle::iris_plus(),
        ));
    }

    let mut times = Vec::new();
    let only = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1).cloned());
    for (name, traj, vehicle) in &shots {
        if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
            continue;
        }
        let out =
            retime(traj.as_ref(), vehicle, RetimeMode::Auto, &settings).expect("valid inputs");
        let i = &out.info;
        println!(
            "{name:40} {:>14} {:7.2} s → {:7.2} s  {:3} QPs {:8.2} ms  feasible {}",
            i.method, i.original_duration_s, i.duration_s, i.iterations, i.solve_ms, i.feasible
        );
        if let RetimeStatus::Stretched { why } = out.status {
            println!("    stretched because {why:?}");
        }
        times.push(i.solve_ms);
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    println!(
        "N = {n}: {} shots, median {median:.2} ms, max {:.2} ms",
        times.len(),
        times.last().copied().unwrap_or(0.0)
    );
}

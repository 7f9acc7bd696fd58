//! Plans the scan of a generated test scene and reports how flyable its trajectory is: the
//! designed trajectory's worst value of every limit, its violations, and the retime's result.
//!
//! `cargo run --release -p planner-core --example scan_flight -- [SCENE] [BUDGET_M]`
//!
//! SCENE is barn (default), office, industrial or grass_lands; BUDGET_M defaults to 480.

#[path = "../tests/scan_scenes/mod.rs"]
mod scan_scenes;

use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{FeasibilitySettings, check};
use planner_core::scan::{ScanContext, ScanSettings};
use planner_core::trajectory::Trajectory;

fn main() {
    let s = scan_scenes::from_args();
    let (scene, budget) = (s.name, s.problem.budget_m);
    let ctx = ScanContext::prepare(&s.problem, &s.scene, &ScanSettings::default())
        .expect("scene prepares");
    let out = ctx.plan();
    let f = out
        .flyable
        .as_ref()
        .unwrap_or_else(|| panic!("{:?}", out.flight));
    let traj = &f.trajectory;
    println!("timing {:?}, {} stops", f.timing, traj.stops());
    println!(
        "{scene} {budget} m: path {:.0} m, {} keyframes ({} inserted, {} looks turned), designed {:.1} s, built in {:.0} ms",
        out.length_m,
        traj.knots_m().len(),
        f.inserted_keyframes,
        f.turned_looks,
        traj.duration(),
        out.stage_ms["trajectory"]
    );
    let dynamics = Dynamics::new(&s.problem.vehicle).expect("vehicle");
    let report = check(&dynamics, traj, &FeasibilitySettings::default()).expect("check");
    for e in &report.extremes {
        println!(
            "  {:<18} worst {:>10.3} at {:>7.2} s (limit {:.3}, margin {:.3})",
            e.quantity.to_string(),
            e.value,
            e.t,
            e.limit,
            e.margin
        );
    }
    let broken: f64 = report.violations.iter().map(|v| v.t_end - v.t_start).sum();
    println!(
        "  {} violation intervals, {:.1} s of {:.1} s",
        report.violations.len(),
        broken,
        traj.duration()
    );
    println!(
        "  retime: {:?}, flown {:?} s, {:.0} ms",
        f.retime.as_ref().map(|r| r.0),
        out.flight.duration_s,
        out.stage_ms["retime"]
    );
}

//! Coverage of images along the path (sr) of our plan and of NEXT-BEST-VIEW on a generated
//! test scene, with NEXT-BEST-VIEW's images both as the baseline takes them (looks
//! interpolated between its views) and aimed like ours: how much of our margin is the walk
//! and how much is the aiming.
//!
//! `cargo run --release -p planner-core --example scan_coverage -- [SCENE] [BUDGET_M]`
//!
//! SCENE is barn (default), office, industrial or grass_lands; BUDGET_M defaults to 480.

#[path = "../tests/scan_scenes/mod.rs"]
mod scan_scenes;

use planner_core::scan::{ScanContext, ScanSettings};

fn main() {
    let s = scan_scenes::from_args();
    let (scene, budget) = (s.name, s.problem.budget_m);
    // As in the scan_compare test.
    let settings = ScanSettings {
        milp_time_limit_s: 0.0,
        retime_trajectory: false,
        ..ScanSettings::default()
    };
    let ctx = ScanContext::prepare(&s.problem, &s.scene, &settings).expect("scene prepares");
    let plan = ctx.plan();
    let nbv = ctx.next_best_view();
    let nbv_baseline = ctx.coverage_along(&nbv);
    let (_, _, nbv_aimed) = ctx.aim_images(&nbv);
    let ours = plan.coverage_along_path;
    println!(
        "{scene} {budget} m: ours {ours:.1} sr ({:.0} m; walk cameras {:.1} sr) | NBV {nbv_baseline:.1} sr, aimed like ours {nbv_aimed:.1} sr ({:.0} m) | ours/NBV {:.3}, ours/NBV aimed {:.3}",
        plan.length_m,
        plan.coverage,
        nbv.length_m(),
        ours / nbv_baseline,
        ours / nbv_aimed
    );
}

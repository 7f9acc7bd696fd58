//! Ours ÷ NEXT-BEST-VIEW (coverage along the path) over several seeds (surface samples and
//! local search), on one generated scene: how far a margin moves with the sampling alone.
//!
//! `cargo run --release -p planner-core --example scan_seeds -- [SCENE] [BUDGET_M] [SEEDS]`

#[path = "../tests/scan_scenes/mod.rs"]
mod scan_scenes;

use planner_core::scan::{ScanContext, ScanSettings};

fn main() {
    let s = scan_scenes::from_args();
    let seeds: u64 = std::env::args()
        .nth(3)
        .and_then(|a| a.parse().ok())
        .unwrap_or(6);
    let mut ratios = Vec::new();
    for k in 0..seeds {
        let settings = ScanSettings {
            milp_time_limit_s: 0.0,
            retime_trajectory: false,
            seed: ScanSettings::default().seed.wrapping_add(k * 7919),
            ..ScanSettings::default()
        };
        let ctx = ScanContext::prepare(&s.problem, &s.scene, &settings).expect("scene prepares");
        let plan = ctx.plan();
        let nbv = ctx.coverage_along(&ctx.next_best_view());
        let r = plan.coverage_along_path / nbv;
        println!(
            "{} {} m seed +{k}: ours {:.1} sr, NBV {nbv:.1} sr, ours/NBV {r:.3}",
            s.name, s.problem.budget_m, plan.coverage_along_path
        );
        ratios.push(r);
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    let (lo, hi) = ratios
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &r| {
            (a.min(r), b.max(r))
        });
    println!("ours/NBV over {seeds} seeds: mean {mean:.3}, min {lo:.3}, max {hi:.3}");
}

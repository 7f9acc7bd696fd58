//! Wall time of one scan plan (and, with `--compare`, the three baselines) on a given number
//! of planner threads, with the time of every stage; the figures of docs/PERFORMANCE.md
//! ("Scan plan on several threads").
//!
//! `target/debug/examples/scan_threads [SCENE] [BUDGET_M] [THREADS] [--compare]`
//!
//! SCENE is barn (default), office, industrial or grass_lands; BUDGET_M defaults to 480,
//! THREADS to 1 (0: every available core). Prints the plan's coverage and walk too, so runs
//! on different thread counts can be compared by eye (the test
//! `scan_threads::plans_on_one_and_four_threads_are_identical` compares them in full).

#[path = "../tests/scan_scenes/mod.rs"]
mod scan_scenes;

use std::time::Instant;

use planner_core::scan::{ScanSettings, compare_scan, plan_scan};

fn main() {
    let s = scan_scenes::from_args();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let threads: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(1);
    let compare = args.iter().any(|a| a == "--compare");
    let settings = ScanSettings {
        threads,
        ..ScanSettings::default()
    };
    let t = Instant::now();
    let (out, baselines) = if compare {
        let (out, report) = compare_scan(&s.problem, &s.scene, &settings).expect("plans");
        (out, Some(report.baselines))
    } else {
        (
            plan_scan(&s.problem, &s.scene, &settings).expect("plans"),
            None,
        )
    };
    let wall = t.elapsed().as_secs_f64();
    println!(
        "{} {} m, {} thread(s){}: {:.2} s wall",
        s.name,
        s.problem.budget_m,
        settings.worker_threads(),
        if compare { ", with the baselines" } else { "" },
        wall
    );
    let staged: f64 = out.stage_ms.values().sum();
    for (stage, ms) in &out.stage_ms {
        println!("  {stage:<20} {ms:>8.0} ms");
    }
    println!("  {:<20} {:>8.0} ms", "(sum of stages)", staged);
    println!(
        "  coverage along the path {:.6} sr, {} walk nodes, length {:.3} m, flight {:?}",
        out.coverage_along_path,
        out.walk.len(),
        out.length_m,
        out.flight.status
    );
    if let Some(b) = baselines {
        println!(
            "  baselines along the path: overhead {:.3}, random {:.3}, next-best-view {:.3} sr",
            b.overhead.coverage_along_path,
            b.random.coverage_along_path,
            b.next_best_view.coverage_along_path
        );
    }
}

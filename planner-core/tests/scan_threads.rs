//! The scan planner's thread pool (`ScanSettings::threads`) changes how fast a plan is made,
//! never the plan: the barn test scene planned with the baselines on 1 and on 4 threads gives
//! the same report — every figure, keyframe, trajectory sample, image, grid node and surface
//! sample, and the three baselines' paths and images — bit for bit, and the same walk,
//! poses and evaluation count. Only the stage times and the retime's solve time (wall clock)
//! differ, and they are left out of the comparison.
//!
//! The MILP is skipped (`milp_time_limit_s = 0`) here: it runs to a time limit, so the tour
//! it returns depends on the clock (and the machine's load), not on the thread count.

mod scan_scenes;

use planner_core::planning::SCAN_STAGES;
use planner_core::scan::{PlanReport, ScanOutcome, ScanSettings, compare_scan};
use serde_json::Value;

/// The report of the barn at 480 m on `threads` threads, timings removed, with the
/// outcome's own figures that the report does not carry.
fn planned(threads: usize) -> (Value, String) {
    let b = scan_scenes::barn(480.0);
    let settings = ScanSettings {
        threads,
        milp_time_limit_s: 0.0,
        ..ScanSettings::default()
    };
    let mut stages = Vec::new();
    let (plan, report) = planner_core::scan::compare_scan_with_progress(
        &b.problem,
        &b.scene,
        &settings,
        &mut |stage, fraction| stages.push((stage, fraction)),
    )
    .expect("the barn plans");
    // The progress names every stage in order, whatever the thread count (fractions of
    // parallel parts arrive as they end: their count, not their order, is fixed).
    let mut names: Vec<&str> = stages.iter().map(|s| s.0).collect();
    names.dedup();
    // Every stage of a scan with the baselines; `path` is the daemon's, not the planner's.
    assert_eq!(
        names,
        SCAN_STAGES[..SCAN_STAGES.len() - 1],
        "{threads} threads: {stages:?}"
    );
    let mut plan_report =
        PlanReport::from_outcome(&plan, b.problem.budget_m).with_trajectory_samples(&plan);
    plan_report.stage_ms.clear();
    if let Some(r) = plan_report.flight.retime.as_mut() {
        r.solve_ms = 0.0;
    }
    let mut json = serde_json::json!({
        "plan": plan_report,
        "baselines": report.baselines,
    });
    // The outcome's figures outside the report (f64 as bits: JSON equality of floats is
    // exact too, but the bits say so plainly).
    let extra = outcome_figures(&plan);
    json["outcome"] = Value::String(extra.clone());
    (json, extra)
}

fn outcome_figures(o: &ScanOutcome) -> String {
    format!(
        "walk {:?}\nposes {:?}\ncoverage {:#x} along {:#x} reward {:#x}\nevaluations {}\nstatus {:?}\nflyable keyframes {:?}",
        o.walk,
        o.poses,
        o.coverage.to_bits(),
        o.coverage_along_path.to_bits(),
        o.reward.to_bits(),
        o.greedy_evaluations,
        o.status,
        o.flyable.as_ref().map(|f| f.trajectory.knots_m().to_vec()),
    )
}

#[test]
fn plans_on_one_and_four_threads_are_identical() {
    let (one, one_extra) = planned(1);
    let (four, four_extra) = planned(4);
    // The plan is a real one: a flyable trajectory with images and baselines.
    assert_eq!(one["plan"]["flight"]["status"], "feasible");
    assert!(one["plan"]["images"].as_array().unwrap().len() > 50);
    assert!(
        one["baselines"]["next_best_view"]["images"]
            .as_array()
            .unwrap()
            .len()
            > 50
    );
    assert_eq!(one_extra, four_extra, "the outcome differs");
    if one != four {
        // Name the first differing field rather than printing two large reports.
        panic!(
            "1 and 4 threads differ at {}",
            first_difference(&one, &four, String::new())
        );
    }
}

/// Path (JSON pointer) and values of the first difference between `a` and `b`.
fn first_difference(a: &Value, b: &Value, at: String) -> String {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, v) in x {
                match y.get(k) {
                    Some(w) if v == w => {}
                    Some(w) => return first_difference(v, w, format!("{at}/{k}")),
                    None => return format!("{at}/{k}: missing on 4 threads"),
                }
            }
            format!(
                "{at}: keys {:?} vs {:?}",
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>()
            )
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (v, w)) in x.iter().zip(y).enumerate() {
                if v != w {
                    return first_difference(v, w, format!("{at}/{i}"));
                }
            }
            unreachable!("equal arrays")
        }
        _ => format!("{at}: {a} vs {b}"),
    }
}

#[test]
fn a_thread_count_past_the_limit_is_refused() {
    let b = scan_scenes::barn(480.0);
    let settings = ScanSettings {
        threads: planner_core::scan::settings::MAX_THREADS + 1,
        ..ScanSettings::default()
    };
    let e = compare_scan(&b.problem, &b.scene, &settings)
        .err()
        .expect("refused");
    assert!(e.to_string().contains("`threads` = 257"), "{e}");
}

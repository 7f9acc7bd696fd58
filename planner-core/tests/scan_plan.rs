//! The whole scan pipeline on a procedural barn, with small settings so it stays fast.

mod scan_scenes;

use planner_core::scan::{ScanContext, ScanSettings, ScanStatus, compare_scan, plan_scan};
use scan_scenes::barn;

fn small() -> ScanSettings {
    ScanSettings {
        surface_samples: 600,
        orientations: 16,
        local_search_iterations: 150,
        milp_time_limit_s: 1.0,
        ..ScanSettings::default()
    }
}

#[test]
fn tours_are_closed_start_at_the_root_respect_the_budget_and_stay_free() {
    for budget in [120.0, 480.0] {
        let b = barn(budget);
        let ctx = ScanContext::prepare(&b.problem, &b.scene, &small()).unwrap();
        let out = ctx.plan();
        assert_ne!(out.status, ScanStatus::NothingVisible);
        assert_eq!(out.path.points.first(), Some(&b.problem.root));
        assert!(out.path.is_closed());
        assert_eq!(out.walk.first(), out.walk.last());
        assert!(
            out.length_m <= budget + 1e-6,
            "length {} > budget {budget}",
            out.length_m
        );
        assert!(
            out.length_m > 0.5 * budget,
            "uses the budget: {} of {budget}",
            out.length_m
        );
        for w in out.path.points.windows(2) {
            assert!(
                ctx.occupancy.segment_free(&w[0], &w[1]),
                "segment {:?} → {:?} leaves free space",
                w[0],
                w[1]
            );
        }
        assert!(out.coverage > 0.0 && out.coverage <= out.coverage_max);
        assert!(out.coverage_along_path > 0.0 && out.coverage_along_path <= out.coverage_max);
        assert!(out.greedy_evaluations >= ctx.model.cameras() as u64);
        if let Some(g) = out.mip_gap {
            assert!(g >= 0.0);
        }
        for stage in [
            "occupancy",
            "ground_set",
            "samples",
            "visibility_coverage",
            "greedy",
            "local_search",
            "orienteering_milp",
            "trajectory",
        ] {
            assert!(out.stage_ms.contains_key(stage), "stage {stage} timed");
        }
    }
}

#[test]
fn the_plan_equals_plan_scan_and_the_report_has_the_issue_fields() {
    let b = barn(240.0);
    let settings = ScanSettings {
        milp_time_limit_s: 0.0,
        ..small()
    };
    let direct = plan_scan(&b.problem, &b.scene, &settings).unwrap();
    let (plan, report) = compare_scan(&b.problem, &b.scene, &settings).unwrap();
    assert_eq!(direct.walk, plan.walk, "deterministic for a seed");
    assert_eq!(plan.status, ScanStatus::NoBound, "solver skipped");
    let json = serde_json::to_value(&report).unwrap();
    for f in [
        "coverage",
        "coverage_along_path",
        "coverage_max",
        "length_m",
        "budget_m",
        "closed",
        "stage_ms",
        "mip_gap",
    ] {
        assert!(json["plan"].get(f).is_some(), "plan.{f}");
    }
    assert_eq!(json["plan"]["closed"], true);
    for b in ["overhead", "random", "next_best_view"] {
        for f in ["coverage_along_path", "length_m"] {
            assert!(json["baselines"][b][f].is_number(), "baselines.{b}.{f}");
        }
        assert!(json["baselines"][b]["length_m"].as_f64().unwrap() <= 240.0 + 1e-6);
    }
}

//! The whole scan pipeline on a procedural barn, with small settings so it stays fast.

mod scan_scenes;

use planner_core::scan::{
    FlightStatus, ScanContext, ScanSettings, ScanStatus, compare_scan, plan_scan,
};
use scan_scenes::barn;
use scan_scenes::by_differences::assert_within_limits;

fn small() -> ScanSettings {
    ScanSettings {
        surface_samples: 600,
        orientations: 16,
        local_search_iterations: 150,
        milp_time_limit_s: 1.0,
        // Retime is tested once, below (it is the slow part of a long scan trajectory).
        retime_trajectory: false,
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
        // The reported coverage along the path is that of the path's own images.
        let again = ctx.coverage_along(&out.path);
        assert!(
            (again - out.coverage_along_path).abs() <= 1e-9 * again.max(1.0),
            "{again} vs {}",
            out.coverage_along_path
        );
        assert!(out.greedy_evaluations >= ctx.model.cameras() as u64);
        assert_eq!(
            out.flight.status,
            FlightStatus::NotRetimed,
            "{:?}",
            out.flight
        );
        // The MILP's bound holds for every walk within the budget, so for the one kept: a
        // bound below its additive reward is a wrong model or solve, not a gap of zero.
        match (out.milp.bound, out.mip_gap) {
            (Some(bound), Some(g)) => {
                assert!(
                    bound >= out.reward * (1.0 - 1e-9),
                    "MILP bound {bound} below the walk's reward {}",
                    out.reward
                );
                assert!(
                    (g - (bound - out.reward) / out.reward).abs() <= 1e-12 * (1.0 + g.abs()),
                    "gap {g} is (bound − reward) / reward"
                );
            }
            (None, None) => {}
            other => panic!("a gap exactly when there is a bound: {other:?}"),
        }
        for stage in [
            "occupancy",
            "ground_set",
            "samples",
            "visibility_coverage",
            "greedy",
            "local_search",
            "orienteering_milp",
            "tour_search",
            "images",
            "trajectory",
            "retime",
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

#[test]
fn the_flyable_trajectory_stays_in_free_space_and_triggers_along_the_path() {
    use planner_core::retime::RetimedTrajectory;
    use planner_core::trajectory::Trajectory;
    let b = barn(240.0);
    let settings = ScanSettings {
        retime_trajectory: true,
        ..small()
    };
    let ctx = ScanContext::prepare(&b.problem, &b.scene, &settings).unwrap();
    let out = ctx.plan();
    let f = out.flyable.as_ref().expect("a flyable trajectory");
    assert_eq!(
        out.flight.status,
        FlightStatus::Feasible,
        "{:?}",
        out.flight
    );
    let info = out.flight.retime.as_ref().expect("retimed");
    assert!(info.feasible && info.duration_s >= 0.999 * info.original_duration_s - 1e-9);
    // The timing is made for the vehicle: checked by finite differences of the positions
    // every 5 ms (not by the flatness and the 0.02 s grid the timing and the retime loop
    // on), on the timed trajectory and on the retime that is flown.
    assert!(f.timing.feasible, "{:?}", f.timing);
    let flown: Box<dyn Trajectory> = match f.progress.clone() {
        Some(p) => Box::new(RetimedTrajectory::new(&f.trajectory, p)),
        None => Box::new(f.trajectory.clone()),
    };
    assert_within_limits("barn 240 m, timed", &f.trajectory, &b.problem.vehicle);
    assert_within_limits("barn 240 m, flown", &*flown, &b.problem.vehicle);
    assert!((flown.duration() - info.duration_s).abs() < 1e-6 * info.duration_s);
    assert!(
        (flown.state(flown.duration()).from[0] - b.problem.root).norm() < 1e-6,
        "the flown plan ends at the root"
    );
    assert_eq!(f.flown_triggers_s.len(), f.triggers_s.len());
    assert!(f.flown_triggers_s.windows(2).all(|w| w[1] >= w[0]));
    let traj = &f.trajectory;
    // Sampled independently of the builder's own check, at 5 cm of path.
    let dt = 0.05 / b.problem.speed_mps;
    let n = (traj.duration() / dt).ceil() as usize;
    for k in 0..=n {
        let p = traj.state((k as f64 * dt).min(traj.duration())).from[0];
        assert!(
            ctx.occupancy.is_free_within_tolerance(&p),
            "t = {:.2} s at {p:?} leaves free space",
            k as f64 * dt
        );
    }
    let start = traj.state(0.0).from[0];
    let end = traj.state(traj.duration()).from[0];
    assert!(
        (start - b.problem.root).norm() < 1e-6 && (end - b.problem.root).norm() < 1e-6,
        "closed at the root"
    );
    // Never faster than the cruise speed on average (it stops at sharp turns).
    assert!(traj.duration() >= 0.95 * out.length_m / b.problem.speed_mps);
    // One trigger per image interval of flown length.
    let flown: f64 = (1..=n)
        .map(|k| {
            (traj.state((k as f64 * dt).min(traj.duration())).from[0]
                - traj.state(((k - 1) as f64 * dt).min(traj.duration())).from[0])
                .norm()
        })
        .sum();
    let expected = (flown / b.problem.image_interval_m).floor() as usize + 1;
    assert!(
        f.triggers_s.len().abs_diff(expected) <= 1,
        "{} triggers for {flown:.1} m",
        f.triggers_s.len()
    );
    assert!(f.triggers_s.windows(2).all(|w| w[1] > w[0]));
}

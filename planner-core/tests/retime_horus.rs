//! Every Horus shot in `shared/data/horus-shots/` is feasible as designed, retimed (or
//! stretched) to feasible, or gets a clear reason why timing cannot fix it. The outcome of
//! each shot is pinned (so a retime that gave up on everything, or fixed nothing, fails
//! here); the plan that would be flown is checked by the independent feasibility checker
//! (0.02 s grid), and so is every "cannot be fixed by timing" verdict: the checker finds the
//! same gimbal limit broken at that time on the designed shot, and again, unchanged, on
//! the shot slowed down twice (timing does not move where the camera points).

mod horus_files;

use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{FeasibilityReport, Quantity};
use planner_core::feasibility::{FeasibilitySettings, check};
use planner_core::mission::{Mission, RetimeMode, VehiclePresets, parse_mission};
use planner_core::retime::{
    ProgressCurve, RetimeSettings, RetimeStatus, RetimedTrajectory, retime,
};
use planner_core::shot::ShotTrajectory;
use planner_core::trajectory::Trajectory;

/// The shots feasible as designed (the same twelve as `feasibility_horus.rs`'s FEASIBLE).
const FEASIBLE_AS_DESIGNED: [&str; 12] = [
    "ANH3",
    "DEBUG_EasingMINSNAP",
    "DEBUG_IdenticalLookAts",
    "DEBUG_NeedsNEDNonUniformSpace",
    "DEBUG_StraightLineEasing",
    "HYPER_2",
    "INFEASIBLY_FLY_Idea1",
    "JH_hvac",
    "MISSIONPLANNER_Shot1",
    "NJ_Hoover_Awesome",
    "rd_ap",
    "trent",
];

/// The shots no timing can fix, with the limit they break: each points the camera above
/// the gimbal's upper stop (measured 2026-12-22, by the retime's fine check: 7.6°, 63.1°, 0.045° and 0.001°).
/// Every other shot is fixed by timing (retimed or stretched).
const NOT_FIXABLE: [(&str, Quantity); 4] = [
    ("JH_bridge", Quantity::GimbalPitchMax),
    ("PT_third", Quantity::GimbalPitchMax),
    ("RD_towertilt", Quantity::GimbalPitchMax),
    ("sab_towerCircle", Quantity::GimbalPitchMax),
];

/// The independent checker's violation of `quantity` around designed time `t` (within
/// one 0.02 s grid step of the interval it reports).
fn broken_near(report: &FeasibilityReport, quantity: Quantity, t: f64) -> Option<f64> {
    report
        .violations_of(quantity)
        .find(|v| v.t_start - 0.021 <= t && t <= v.t_end + 0.021)
        .map(|v| v.worst - v.limit)
}

#[test]
fn every_horus_shot_is_feasible_retimed_or_explained() {
    let mut listed = Vec::new();
    for path in horus_files::horus_files() {
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&path).unwrap();
        let mission = match parse_mission(&text, &VehiclePresets::builtin()) {
            Ok(Mission::Shot(s)) => s,
            Ok(Mission::Scan(_)) => panic!("{name}: a Horus file must import as a shot"),
            // Every shot imports and designs: a failure is a failure, not a listed outcome.
            Err(e) => panic!("{name}: not importable ({e})"),
        };
        let designed = ShotTrajectory::from_mission(&mission)
            .unwrap_or_else(|e| panic!("{name}: no designed trajectory ({e})"));
        let out = retime(
            &designed,
            &mission.vehicle,
            RetimeMode::Auto,
            &RetimeSettings::default(),
        )
        .unwrap();
        let i = &out.info;
        let not_fixable = NOT_FIXABLE.iter().find(|(n, _)| *n == name).map(|e| e.1);
        let expected = if FEASIBLE_AS_DESIGNED.contains(&name.as_str()) {
            "FeasibleAsDesigned"
        } else if not_fixable.is_some() {
            "NotFixableByTiming"
        } else {
            "Retimed or Stretched"
        };
        let got = match out.status {
            RetimeStatus::FeasibleAsDesigned => "FeasibleAsDesigned",
            RetimeStatus::Retimed | RetimeStatus::Stretched { .. } => "Retimed or Stretched",
            RetimeStatus::NotFixableByTiming { .. } => "NotFixableByTiming",
            RetimeStatus::InfeasibleRetimeOff { .. } => "InfeasibleRetimeOff",
        };
        assert_eq!(got, expected, "{name}: {:?} ({:?})", out.status, i.reason);
        match out.status {
            RetimeStatus::FeasibleAsDesigned
            | RetimeStatus::Retimed
            | RetimeStatus::Stretched { .. } => {
                assert!(i.feasible, "{name}: {:?}", out.status);
                let flown: &dyn Trajectory = match &out.trajectory {
                    Some(t) => t,
                    None => &designed,
                };
                assert!((flown.duration() - i.duration_s).abs() < 1e-9, "{name}");
                let fastest = i
                    .fastest_duration_s
                    .expect("a feasible plan has a fastest duration");
                assert!(
                    fastest <= i.duration_s + 1e-9,
                    "{name}: fastest {fastest} s is slower than the plan flown ({} s)",
                    i.duration_s
                );
                let dynamics = Dynamics::new(&mission.vehicle).unwrap();
                let report = check(&dynamics, flown, &FeasibilitySettings::default()).unwrap();
                assert!(
                    report.feasible,
                    "{name}: the feasibility checker disagrees: {:?}",
                    report.violations
                );
            }
            RetimeStatus::NotFixableByTiming { quantity, at } => {
                assert!(!i.feasible);
                assert!(out.trajectory.is_none(), "{name}: nothing to fly");
                assert_eq!(Some(quantity), not_fixable, "{name}");
                assert!(
                    i.reason.as_ref().is_some_and(|r| !r.is_empty()),
                    "{name}: no reason"
                );
                // The independent checker sees the same limit broken there on the design…
                let dynamics = Dynamics::new(&mission.vehicle).unwrap();
                let settings = FeasibilitySettings::default();
                let report = check(&dynamics, &designed, &settings).unwrap();
                let excess = broken_near(&report, quantity, at.t_designed_s).unwrap_or_else(|| {
                    panic!(
                        "{name}: the feasibility checker finds no {quantity} violation at designed t = {:.2} s: {:?}",
                        at.t_designed_s, report.violations
                    )
                });
                assert!(excess > 0.0, "{name}: {excess}");
                // …and on the shot flown twice as slowly, by about as much (its grid samples
                // the path twice as finely): timing does not fix it.
                let slow = RetimedTrajectory::new(
                    &designed,
                    ProgressCurve::uniform(2.0 * designed.duration()).unwrap(),
                );
                let report = check(&dynamics, &slow, &settings).unwrap();
                let slow_excess = broken_near(&report, quantity, 2.0 * at.t_designed_s)
                    .unwrap_or_else(|| {
                        panic!("{name}: slowed down twice, {quantity} is no longer broken")
                    });
                assert!(
                    (0.5 * excess..=2.0 * excess).contains(&slow_excess),
                    "{name}: {quantity} exceeded by {excess} rad as designed, {slow_excess} rad twice as slow"
                );
            }
            RetimeStatus::InfeasibleRetimeOff { .. } => panic!("{name}: mode was auto"),
        }
        listed.push(format!(
            "{name}: {:?} — {} {:.2} s → {:.2} s (stretch {:?}, fastest {:?}), {} QPs, {:.1} ms{}",
            out.status,
            i.method,
            i.original_duration_s,
            i.duration_s,
            i.stretch_duration_s.map(|d| (d * 100.0).round() / 100.0),
            i.fastest_duration_s.map(|d| (d * 100.0).round() / 100.0),
            i.iterations,
            i.solve_ms,
            i.reason
                .as_ref()
                .map(|r| format!(" — {r}"))
                .unwrap_or_default()
        ));
    }
    for l in &listed {
        println!("{l}");
    }
    assert_eq!(listed.len(), 45, "the Horus shot files");
}

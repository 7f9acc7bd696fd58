//! Every Horus shot in `shared/data/horus-shots/` is feasible as designed or retimed (or
//! stretched) to feasible for the vehicle. The outcome of each shot is pinned (so a retime
//! that gave up on everything, or fixed nothing, fails here); the plan that would be flown is
//! checked by the independent feasibility checker (0.02 s grid): every vehicle limit holds,
//! and the framing (the gimbal pitch range) is off exactly on the shots listed in
//! [`FRAMING`], by their listed stop only — flyable with the gimbal held at its stop. For
//! those the checker finds the look off by about as much on the design and on the design
//! slowed down twice (timing does not move where the camera points), and a design whose only
//! broken limits are the gimbal's is not retimed at all.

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

/// The shots feasible as designed for the vehicle: the twelve of `feasibility_horus.rs`'s
/// FEASIBLE, and `JH_bridge`, whose only broken limit is the gimbal's (its FRAMING_ONLY).
const FEASIBLE_AS_DESIGNED: [&str; 13] = [
    "ANH3",
    "DEBUG_EasingMINSNAP",
    "DEBUG_IdenticalLookAts",
    "DEBUG_NeedsNEDNonUniformSpace",
    "DEBUG_StraightLineEasing",
    "HYPER_2",
    "INFEASIBLY_FLY_Idea1",
    "JH_bridge",
    "JH_hvac",
    "MISSIONPLANNER_Shot1",
    "NJ_Hoover_Awesome",
    "rd_ap",
    "trent",
];

/// The shots whose plan holds the gimbal at its stop somewhere, with the stop: each points
/// the camera above the gimbal's upper stop, which depends on the path's geometry only.
/// Until the gimbal was taken for framing, not flight, these four ended "not fixable by
/// timing" (measured 2026-12-22 by the retime's fine check: 7.6°, 63.1°, 0.045° and 0.001°
/// over); the vehicle can fly every one, and each is now flown (retimed for the vehicle's
/// limits where it must be) with a framing warning. Every other shot's framing holds.
const FRAMING: [(&str, Quantity); 4] = [
    ("JH_bridge", Quantity::GimbalPitchMax),
    ("PT_third", Quantity::GimbalPitchMax),
    ("RD_towertilt", Quantity::GimbalPitchMax),
    ("sab_towerCircle", Quantity::GimbalPitchMax),
];

/// The largest angle (rad) by which the look is off, over every framing interval of `report`
/// (0 when the framing holds).
fn worst_off(report: &FeasibilityReport) -> f64 {
    report
        .framing
        .iter()
        .map(|f| f.off_max_rad)
        .fold(0.0, f64::max)
}

#[test]
fn every_horus_shot_is_feasible_retimed_or_explained() {
    let mut listed = Vec::new();
    let mut framing_figures = Vec::new();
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
        let framing = FRAMING.iter().find(|(n, _)| *n == name).map(|e| e.1);
        let expected = if FEASIBLE_AS_DESIGNED.contains(&name.as_str()) {
            "FeasibleAsDesigned"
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
        let settings = FeasibilitySettings::default();
        let report = check(&dynamics, flown, &settings).unwrap();
        // The independent checker: every vehicle limit holds on the plan flown…
        assert!(
            report.feasible && report.violations.is_empty(),
            "{name}: the feasibility checker disagrees: {:?}",
            report.violations
        );
        // …and the framing is off exactly on the listed shots, by their listed stop only.
        let stops: Vec<Quantity> = report.framing.iter().map(|f| f.interval.quantity).collect();
        match framing {
            None => assert!(stops.is_empty(), "{name}: framing off {:?}", report.framing),
            Some(quantity) => {
                assert!(
                    !stops.is_empty() && stops.iter().all(|&q| q == quantity),
                    "{name}: framing {:?}, expected {quantity} only",
                    report.framing
                );
                let worst = worst_off(&report);
                framing_figures.push(format!(
                    "{name}: {quantity} held {:.2} s over {} interval(s), the look off by up to {:.3}°",
                    report.framing.iter().map(|f| f.held_s).sum::<f64>(),
                    report.framing.len(),
                    worst.to_degrees()
                ));
                // Timing does not move where the camera points: the design and the design
                // slowed twice are off by about as much as the plan flown (each grid samples
                // the path at its own places).
                for (what, traj) in [
                    ("as designed", &designed as &dyn Trajectory),
                    (
                        "twice as slow",
                        &RetimedTrajectory::new(
                            &designed,
                            ProgressCurve::uniform(2.0 * designed.duration()).unwrap(),
                        ),
                    ),
                ] {
                    let r = check(&dynamics, traj, &settings).unwrap();
                    let off = worst_off(&r);
                    assert!(
                        r.framing.iter().all(|f| f.interval.quantity == quantity)
                            && (0.5 * worst..=2.0 * worst).contains(&off),
                        "{name}: {quantity} off by {worst} rad as flown, {off} rad {what}"
                    );
                }
                // A design whose only broken limits are the gimbal's is not retimed at all.
                let design = check(&dynamics, &designed, &settings).unwrap();
                if design.feasible {
                    assert_eq!(out.status, RetimeStatus::FeasibleAsDesigned, "{name}");
                    assert_eq!(i.iterations, 0, "{name}");
                }
            }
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
    for l in listed.iter().chain(&framing_figures) {
        println!("{l}");
    }
    assert_eq!(
        framing_figures.len(),
        FRAMING.len(),
        "every listed shot was seen"
    );
    assert_eq!(listed.len(), 45, "the Horus shot files");
}

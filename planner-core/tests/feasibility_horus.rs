//! Every real Horus shot through flatness and the feasibility check: every shot designs, the
//! dynamics stay finite on real inputs, the verdict of each shot is the one measured (pinned
//! below), and the shots their authors named infeasible break the limits they were built
//! to break (all but `INFEASIBLY_FLY_Idea1`, which is feasible as designed).

mod horus_files;

use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{FeasibilitySettings, LimitKind, Quantity, check};
use planner_core::mission::{Mission, ShotMission, VehiclePresets, parse_mission};
use planner_core::shot::ShotTrajectory;
use std::collections::{BTreeMap, BTreeSet};

fn shots() -> Vec<(String, ShotMission)> {
    horus_files::horus_files()
        .into_iter()
        .map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            let text =
                std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            match parse_mission(&text, &VehiclePresets::builtin()) {
                Ok(Mission::Shot(s)) => (name, s),
                Ok(Mission::Scan(_)) => panic!("{name}: a Horus file must import as a shot"),
                Err(e) => panic!("{name}: {e}"),
            }
        })
        .collect()
}

/// The shots feasible as designed for their vehicle (the IRIS+ preset); every other shot
/// breaks at least one limit. Pinned, so that a check that flags everything, or nothing, or
/// one limit less, fails here. Measured again when shots began to start and end in a hover
/// (progress derivatives 1–3 zero at both ends): 18 → 12, as the rate now swings further
/// from its average between keyframes (`easing`); `ANH_NightTe1` (thrust_min[2]),
/// `Kats_Test` (tilt), `NJ_BioXEpic` (climb, descent, tilt), `sab_simpleDown` (climb,
/// speed), `test2` (descent, speed) and `trent_shot3` (speed) left the list.
const FEASIBLE: [&str; 12] = [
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

/// The shots whose only broken limits as designed are the gimbal's (framing): the vehicle
/// flies them as designed, the gimbal held at its stop where the look leaves its range.
const FRAMING_ONLY: [&str; 1] = ["JH_bridge"];

/// Every shot whose author put "infeasib" in its name, with the limits it breaks as
/// designed. `INFEASIBLY_FLY_Idea1` breaks none: two keyframes 108 m apart, 30.6 s
/// between them, so its peak speed stays under the IRIS+'s 10 m/s (checked below from
/// the report's extreme); it is listed so that a change to that verdict is seen.
const NAMED_INFEASIBLE: [(&str, &[&str]); 5] = [
    ("INFEASIBLY_FLY_Idea1", &[]),
    // Tilt was broken too before the shots started and ended in a hover.
    ("SIGASIA_ShotInfeasible_Template1", &["speed_horizontal"]),
    (
        "SIGASIA_ShotInfeasible_Template2",
        &[
            "thrust_max[0]",
            "thrust_max[1]",
            "thrust_max[2]",
            "thrust_max[3]",
            "thrust_min[0]",
            "thrust_min[1]",
            "thrust_min[2]",
            "thrust_min[3]",
            "tilt",
        ],
    ),
    (
        "VIS_InfeasibleFromGeometry",
        &[
            "thrust_max[0]",
            "thrust_max[1]",
            "thrust_max[2]",
            "thrust_max[3]",
            "thrust_min[0]",
            "thrust_min[1]",
            "thrust_min[2]",
            "thrust_min[3]",
            "tilt",
        ],
    ),
    // Tilt since the hover ends (a faster peak rate between keyframes).
    ("VIS_SimpleInfeasible", &["speed_horizontal", "tilt"]),
];

#[test]
fn every_horus_shot_has_finite_dynamics_and_a_consistent_report() {
    let shots = shots();
    assert_eq!(shots.len(), 45, "the Horus shot files");
    let mut feasible = BTreeSet::new();
    let mut framing_only = BTreeSet::new();
    let mut broken_by: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (name, mission) in &shots {
        // Every shot designs: a design error is a failure, not a skip.
        let traj = ShotTrajectory::from_mission(mission)
            .unwrap_or_else(|e| panic!("{name}: no designed trajectory ({e})"));
        let dynamics = Dynamics::new(&mission.vehicle).unwrap();
        let report = check(&dynamics, &traj, &FeasibilitySettings::default()).unwrap();
        // Vehicle limits in `violations`, the gimbal's (framing) in `framing`, never mixed.
        for v in &report.violations {
            assert_eq!(v.quantity.kind(), LimitKind::Vehicle, "{name}: {v:?}");
        }
        for f in &report.framing {
            assert_eq!(
                f.interval.quantity.kind(),
                LimitKind::Framing,
                "{name}: {f:?}"
            );
            let held = f.interval.t_end - f.interval.t_start;
            assert!(
                f.held_s > 0.0 && f.held_s <= held + 1e-9 && f.off_max_rad > 0.0,
                "{name}: {f:?}"
            );
        }
        let broken: BTreeSet<String> = report
            .violations
            .iter()
            .chain(report.framing.iter().map(|f| &f.interval))
            .map(|v| v.quantity.to_string())
            .collect();
        eprintln!(
            "{name}: {} samples, feasible {}, broken {broken:?}",
            report.samples.len(),
            report.feasible,
        );
        for s in &report.samples {
            let finite = s.thrusts_n.iter().all(|f| f.is_finite())
                && s.body_rates_radps.iter().all(|x| x.is_finite())
                && s.body_ang_acc_radps2.iter().all(|x| x.is_finite())
                && s.tilt_rad.is_finite()
                && s.gimbal_pitch_rad.is_finite()
                && s.yaw_rad.is_finite();
            assert!(finite, "{name}: non-finite dynamics at t = {}: {s:?}", s.t);
        }
        assert_eq!(report.feasible, report.violations.is_empty(), "{name}");
        assert_eq!(
            report.samples.last().unwrap().t,
            mission.duration_s(),
            "{name}"
        );
        // Each extreme is consistent with the violations: broken exactly when its margin
        // is below the slack.
        for e in &report.extremes {
            assert_eq!(
                e.margin < -FeasibilitySettings::default().slack,
                broken.contains(&e.quantity.to_string()),
                "{name}: {e:?}"
            );
        }
        if name == "INFEASIBLY_FLY_Idea1" {
            let v = report.extreme(Quantity::SpeedHorizontal);
            assert!(v.value < v.limit, "{name}: {v:?}");
        }
        if report.within_every_limit() {
            feasible.insert(name.as_str());
        }
        if report.feasible && !report.framing.is_empty() {
            framing_only.insert(name.as_str());
        }
        broken_by.insert(name.clone(), broken);
    }
    assert_eq!(
        feasible,
        BTreeSet::from(FEASIBLE),
        "the shots feasible as designed"
    );
    assert_eq!(
        framing_only,
        BTreeSet::from(FRAMING_ONLY),
        "the shots whose only broken limits as designed are the gimbal's"
    );
    let named: Vec<&str> = shots
        .iter()
        .map(|(n, _)| n.as_str())
        .filter(|n| n.to_lowercase().contains("infeasib"))
        .collect();
    assert_eq!(
        named,
        NAMED_INFEASIBLE.map(|(n, _)| n),
        "every shot named infeasible is listed"
    );
    for (name, limits) in NAMED_INFEASIBLE {
        let expected: BTreeSet<String> = limits.iter().map(|l| l.to_string()).collect();
        assert_eq!(broken_by[name], expected, "{name}: the limits it breaks");
    }
}

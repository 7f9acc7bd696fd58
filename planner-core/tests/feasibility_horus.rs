//! Every real Horus shot through flatness and the feasibility check: the dynamics stay finite
//! on real inputs, and the shots their authors named infeasible are reported infeasible.

mod horus_files;

use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{FeasibilitySettings, check};
use planner_core::mission::{Mission, ShotMission, VehiclePresets, parse_mission};
use planner_core::shot::ShotTrajectory;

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

#[test]
fn every_horus_shot_has_finite_dynamics_and_a_consistent_report() {
    let mut checked = 0;
    let mut infeasible = Vec::new();
    for (name, mission) in shots() {
        let traj = match ShotTrajectory::from_mission(&mission) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("{name}: no designed trajectory ({e})");
                continue;
            }
        };
        checked += 1;
        let dynamics = Dynamics::new(&mission.vehicle).unwrap();
        let report = check(&dynamics, &traj, &FeasibilitySettings::default()).unwrap();
        eprintln!(
            "{name}: {} samples, feasible {}, broken {:?}",
            report.samples.len(),
            report.feasible,
            report
                .violations
                .iter()
                .map(|v| v.quantity.to_string())
                .collect::<std::collections::BTreeSet<_>>()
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
        if !report.feasible {
            infeasible.push(name.clone());
        }
        assert_eq!(report.feasible, report.violations.is_empty(), "{name}");
        assert_eq!(
            report.samples.last().unwrap().t,
            mission.duration_s(),
            "{name}"
        );
    }
    assert!(
        checked > 20,
        "only {checked} shots had a designed trajectory"
    );
    // The shots their authors built to be infeasible.
    for name in [
        "VIS_SimpleInfeasible",
        "VIS_InfeasibleFromGeometry",
        "SIGASIA_ShotInfeasible_Template2",
    ] {
        assert!(
            infeasible.iter().any(|n| n == name),
            "{name} should be infeasible; infeasible: {infeasible:?}"
        );
    }
    assert!(
        infeasible.len() < checked,
        "some Horus shots are feasible as designed"
    );
}

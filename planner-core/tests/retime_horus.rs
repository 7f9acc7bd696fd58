//! Every Horus shot in `shared/data/horus-shots/` is feasible as designed, retimed (or
//! stretched) to feasible, or gets a clear reason why timing cannot fix it. The plan that would
//! be flown is also checked by the independent feasibility checker (0.02 s grid).

mod horus_files;

use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{FeasibilitySettings, check};
use planner_core::mission::{Mission, RetimeMode, VehiclePresets, parse_mission};
use planner_core::retime::{RetimeSettings, RetimeStatus, retime};
use planner_core::shot::ShotTrajectory;
use planner_core::trajectory::Trajectory;

#[test]
fn every_horus_shot_is_feasible_retimed_or_explained() {
    let mut listed = Vec::new();
    for path in horus_files::horus_files() {
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&path).unwrap();
        let mission = match parse_mission(&text, &VehiclePresets::builtin()) {
            Ok(Mission::Shot(s)) => s,
            Ok(Mission::Scan(_)) => panic!("{name}: a Horus file must import as a shot"),
            Err(e) => {
                listed.push(format!("{name}: not importable ({e})"));
                continue;
            }
        };
        let designed = match ShotTrajectory::from_mission(&mission) {
            Ok(t) => t,
            Err(e) => {
                listed.push(format!("{name}: no designed trajectory ({e})"));
                continue;
            }
        };
        let out = retime(
            &designed,
            &mission.vehicle,
            RetimeMode::Auto,
            &RetimeSettings::default(),
        )
        .unwrap();
        let i = &out.info;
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
            RetimeStatus::NotFixableByTiming { .. } => {
                assert!(!i.feasible);
                assert!(
                    i.reason.as_ref().is_some_and(|r| !r.is_empty()),
                    "{name}: no reason"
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
    assert!(
        listed.len() >= 40,
        "expected the whole folder, got {}",
        listed.len()
    );
}

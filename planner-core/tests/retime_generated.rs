//! Retime of generated aggressive shots.

mod retime_support;

use planner_core::mission::RetimeMode;
use planner_core::retime::{RetimeSettings, RetimeStatus, retime};
use planner_core::trajectory::Trajectory;
use planner_core::vehicle::Vehicle;

#[test]
fn aggressive_shots_are_retimed_to_feasible() {
    let v = Vehicle::iris_plus();
    for shot in retime_support::aggressive() {
        let out = retime(&shot, &v, RetimeMode::Auto, &RetimeSettings::default()).unwrap();
        println!("{}: {:?}\n  {:?}", shot.name, out.status, out.info);
        assert!(out.info.feasible, "{}", shot.name);
        if let Some(t) = &out.trajectory {
            assert!((t.duration() - out.info.duration_s).abs() < 1e-9);
        }
        assert!(
            matches!(
                out.status,
                RetimeStatus::Retimed | RetimeStatus::FeasibleAsDesigned
            ),
            "{}: {:?}",
            shot.name,
            out.status
        );
    }
}

#[test]
fn modes_off_and_stretch_are_honoured() {
    let v = Vehicle::iris_plus();
    let shot = retime_support::fast_line(120.0, 8.0);
    let settings = RetimeSettings::default().with_report_fastest(false);
    let off = retime(&shot, &v, RetimeMode::Off, &settings).unwrap();
    assert!(
        matches!(off.status, RetimeStatus::InfeasibleRetimeOff { .. }),
        "{:?}",
        off.status
    );
    assert!(!off.info.feasible && off.trajectory.is_none() && off.info.reason.is_some());
    let stretch = retime(&shot, &v, RetimeMode::Stretch, &settings).unwrap();
    assert!(matches!(
        stretch.status,
        RetimeStatus::Stretched {
            why: planner_core::retime::StretchReason::Requested
        }
    ));
    assert_eq!(stretch.info.method, "stretch");
    assert_eq!(
        Some(stretch.info.duration_s),
        stretch.info.stretch_duration_s
    );
    let auto = retime(&shot, &v, RetimeMode::Auto, &settings).unwrap();
    assert_eq!(auto.info.method, "progress-curve");
    // The retimed shot is closer to the designed timing than the stretch, and faster.
    assert!(auto.info.objective < stretch.info.objective);
    assert!(auto.info.duration_s < stretch.info.duration_s && auto.info.duration_s > 8.0);
}

#[test]
fn a_slow_shot_is_feasible_as_designed_and_reports_how_much_faster_it_could_be() {
    let v = Vehicle::iris_plus();
    let shot = retime_support::fast_line(20.0, 20.0);
    let out = retime(&shot, &v, RetimeMode::Auto, &RetimeSettings::default()).unwrap();
    assert_eq!(out.status, RetimeStatus::FeasibleAsDesigned);
    assert!(out.trajectory.is_none() && out.info.feasible && out.info.method == "none");
    let stretch = out.info.stretch_duration_s.unwrap();
    let fastest = out.info.fastest_duration_s.unwrap();
    assert!(
        stretch < 20.0 && fastest <= stretch,
        "stretch {stretch}, fastest {fastest}"
    );
}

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

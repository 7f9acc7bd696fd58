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
fn trace_fast_line() {
    let v = Vehicle::iris_plus();
    let shot = retime_support::fast_line(120.0, 8.0);
    let out = retime(
        &shot,
        &v,
        RetimeMode::Auto,
        &RetimeSettings::default().with_report_fastest(false),
    )
    .unwrap();
    println!("{:?}\n{:?}", out.status, out.info);
}

#[test]
fn trace_reconstruction() {
    use planner_core::retime::sqp::{Objective, Sqp};
    use planner_core::retime::{RetimeProblem, progress_of};
    let v = Vehicle::iris_plus();
    let shot = retime_support::fast_line(120.0, 8.0);
    let mut settings = RetimeSettings::default();
    let problem = RetimeProblem::new(&shot, &v, &settings).unwrap();
    let mut sqp = Sqp::new(&problem);
    let x0 = vec![[0.27, 0.0, 0.0, 0.0, 0.0]; problem.len()];
    let r = sqp.solve(&x0, 0.0, Objective::Track);
    println!("{:?} {}", r.status, r.iterations);
    let p = progress_of(&problem, &r.x).unwrap();
    let traj = planner_core::retime::RetimedTrajectory::new(&shot, p.clone());
    println!(
        "fine {:?} dur {}",
        planner_core::retime::check::check_trajectory(&problem, &traj, Some(&p)),
        p.duration()
    );
    let sc = problem.duration_s() * problem.dt_ref().powi(4);
    let mut worst = (0.0, 0);
    for k in 0..2000 {
        let t = p.duration() * k as f64 / 1999.0;
        let a = p.at_time(t);
        if a[5].abs() * sc > worst.0 {
            worst = (a[5].abs() * sc, k);
        }
    }
    println!(
        "worst fifth {:?} at s {}",
        worst,
        p.at_time(p.duration() * worst.1 as f64 / 1999.0)[0]
    );
    for i in (0..100).step_by(3) {
        let s = problem.samples()[i].s;
        let t = p.time_at(s);
        let a = p.at_time(t);
        let d = problem.physical(&r.x[i]);
        let g = problem
            .values(i, &r.x[i])
            .iter()
            .cloned()
            .fold(f64::MIN, f64::max);
        println!(
            "i {i} s {s:.4} x1 {:.4} x5 {:.3e} rec5 {:.3e} g {g:.3e}",
            r.x[i][0],
            r.x[i][4],
            a[5] * sc
        );
        let _ = d;
    }
}

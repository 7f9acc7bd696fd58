//! The shots of issue 14 (`tests/retime_shots/`), flown by the vehicle of the thesis'
//! examples (1 kg, arm 1 m, inertia I₃, α = β = 45°, γ = 1, 0–5 N per propeller, 10 m/s
//! horizontal, 3 m/s vertical, tilt 85°, gimbal ±90°): every plan is feasible on the 4× finer
//! grid and by the independent 0.02 s checker and never slower than the fastest uniform
//! stretch; the fly-past and the vertical reveal are retimed strictly faster than it; the
//! feasible dolly is answered without a QP. The line and the orbit at N = 100 are not yet
//! retimed faster than the stretch (the ignored tests say why).

use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{FeasibilitySettings, check};
use planner_core::mission::RetimeMode;
use planner_core::retime::check::check_trajectory;
use planner_core::retime::{RetimeProblem, RetimeSettings, RetimeStatus, retime};
use planner_core::shot::ShotTrajectory;
use planner_core::trajectory::Trajectory;

mod retime_support;

use retime_support::thesis_shot as shot;

/// Retimes `name` with N samples and checks what every plan must satisfy: feasible on the
/// fine grid and by the independent checker, never slower than the stretch, the fastest
/// duration no slower than the plan. Returns the outcome's status, (designed duration, flown
/// duration, stretch duration).
fn retimed(name: &str, n: usize) -> (RetimeStatus, f64, f64, f64) {
    let mission = shot(name);
    let designed = ShotTrajectory::from_mission(&mission).unwrap();
    let settings = RetimeSettings::default().with_samples(n);
    let out = retime(&designed, &mission.vehicle, RetimeMode::Auto, &settings).unwrap();
    let i = &out.info;
    println!("{name} N = {n}: {:?} {i:?}", out.status);
    assert!(
        matches!(
            out.status,
            RetimeStatus::Retimed | RetimeStatus::Stretched { .. }
        ),
        "{name} N = {n}: {:?}",
        out.status
    );
    assert!(i.feasible);
    let traj = out.trajectory.as_ref().unwrap();
    assert!((traj.duration() - i.duration_s).abs() < 1e-9);
    let stretch = i.stretch_duration_s.unwrap();
    assert!(
        i.duration_s <= stretch * (1.0 + 1e-9),
        "{name}: flown {} s is slower than the stretch {stretch} s",
        i.duration_s
    );
    let fastest = i.fastest_duration_s.unwrap();
    assert!(fastest <= i.duration_s + 1e-9, "{name}: fastest {fastest}");
    let problem = RetimeProblem::new(&designed, &mission.vehicle, &settings).unwrap();
    let fine = check_trajectory(&problem, traj, Some(traj.progress()));
    assert!(fine.feasible(), "{name}: fine grid {fine:?}");
    let dynamics = Dynamics::new(&mission.vehicle).unwrap();
    let report = check(&dynamics, traj, &FeasibilitySettings::default()).unwrap();
    assert!(report.feasible, "{name}: {:?}", report.violations);
    (out.status, i.original_duration_s, i.duration_s, stretch)
}

/// [`retimed`], and the plan is a progress curve strictly faster than the stretch.
fn faster_than_the_stretch(name: &str, n: usize) -> f64 {
    let (status, _, flown, stretch) = retimed(name, n);
    assert_eq!(status, RetimeStatus::Retimed, "{name} N = {n}");
    assert!(
        flown < stretch * (1.0 - 1e-3),
        "{name}: retimed {flown} s is not faster than the stretch {stretch} s"
    );
    flown
}

#[test]
fn the_thesis_vehicle_is_the_one_of_the_fixtures() {
    let v = shot("line").vehicle;
    assert_eq!((v.mass_kg, v.arm_m, v.inertia_kgm2), (1.0, 1.0, [1.0; 3]));
    assert_eq!((v.thrust_min_n, v.thrust_max_n), (0.0, 5.0));
    assert_eq!(v.yaw_torque_per_thrust_m, 1.0);
    assert!((v.alpha_rad - 45f64.to_radians()).abs() < 1e-12);
    assert!((v.beta_rad - 45f64.to_radians()).abs() < 1e-12);
    assert!((v.tilt_max_rad - 85f64.to_radians()).abs() < 1e-12);
    assert_eq!(
        (
            v.speed_max_horizontal_mps,
            v.climb_max_mps,
            v.descent_max_mps
        ),
        (10.0, 3.0, 3.0)
    );
}

#[test]
fn line_and_orbit_are_feasible_and_never_slower_than_the_stretch() {
    for name in ["line", "orbit"] {
        let (_, t, flown, _) = retimed(name, 100);
        assert!(flown > t);
    }
    // 188.5 m of orbit at no more than 10 m/s.
    let (_, _, flown, _) = retimed("orbit", 100);
    assert!(flown > 2.0 * std::f64::consts::PI * 30.0 / 10.0);
}

#[test]
#[ignore = "issue 14 not done: the tracking optimum on the optimisation grid (5.27 s) breaks \
            the minimum thrust by 24 % of its range between samples on the rebuilt curve, \
            more than the margins absorb; the feasible iterates stop at 6.12 s, slower than \
            the 6.00 s stretch"]
fn line_is_retimed_faster_than_the_stretch() {
    faster_than_the_stretch("line", 100);
}

#[test]
#[ignore = "issue 14 not done: 27.92 s against the 27.95 s stretch and a 19.8 s optimum on the \
            optimisation grid, whose rebuilt curve exceeds the maximum thrust by 26 % between \
            samples"]
fn orbit_is_retimed_to_the_reference() {
    let flown = faster_than_the_stretch("orbit", 100);
    assert!(flown < 20.2, "{flown} s against the reference 20.0 s");
}

#[test]
fn flypast_with_a_climb_is_retimed_faster_than_the_stretch() {
    faster_than_the_stretch("flypast-climb", 100);
    faster_than_the_stretch("flypast-climb", 1000);
}

#[test]
fn vertical_reveal_is_retimed_faster_than_the_stretch() {
    let flown = faster_than_the_stretch("vertical-reveal", 100);
    // 22 m of climb at no more than 3 m/s.
    assert!(flown > 22.0 / 3.0);
    faster_than_the_stretch("vertical-reveal", 1000);
}

#[test]
fn the_gentle_dolly_is_feasible_as_designed() {
    let mission = shot("dolly");
    let designed = ShotTrajectory::from_mission(&mission).unwrap();
    for n in [100, 1000] {
        let settings = RetimeSettings::default().with_samples(n);
        let out = retime(&designed, &mission.vehicle, RetimeMode::Auto, &settings).unwrap();
        assert_eq!(out.status, RetimeStatus::FeasibleAsDesigned);
        assert!(out.trajectory.is_none() && out.info.feasible);
        assert_eq!(out.info.iterations, 0, "no QP for a feasible design");
        assert_eq!(out.info.duration_s, 10.0);
        let fastest = out.info.fastest_duration_s.unwrap();
        assert!(
            fastest < 10.0,
            "20 m in 10 s can be flown faster: {fastest}"
        );
    }
}

//! A scan trajectory's timing against the vehicle, checked by finite differences of its
//! positions (`scan_scenes::by_differences`) rather than by the flatness and the 0.02 s grid
//! check that [`ScanTrajectory::fit_to_vehicle`] itself loops on.

mod scan_scenes;

use nalgebra::Vector3;
use planner_core::dynamics::Dynamics;
use planner_core::scan::scan_trajectory::ScanTrajectory;
use planner_core::trajectory::Trajectory;
use planner_core::vehicle::Vehicle;
use scan_scenes::by_differences::{SLACK, STEP_S, assert_within_limits, broken, samples};
use scan_scenes::v;

/// Gentle turns (29°, under the stop rule's 30°) every 5 m, twelve left then twelve right
/// (a figure of eight of radius ≈ 10 m), climbing and descending, the look's heading swinging 40° per keyframe: at
/// 8 m/s the spline's curvature asks for more tilt and thrust than the vehicle has unless
/// the timing slows it.
fn weave() -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let (mut p, mut heading) = (v(0.0, 0.0, 10.0), 0.0f64);
    let mut pts = vec![p];
    for k in 0..36 {
        let turn = if (k / 12) % 2 == 0 { 29f64 } else { -29f64 };
        heading += turn.to_radians();
        let climb = if (k / 9) % 2 == 0 { 0.5 } else { -0.5 };
        p += v(5.0 * heading.cos(), 5.0 * heading.sin(), climb);
        pts.push(p);
    }
    let looks = (0..pts.len())
        .map(|k| {
            let h = (40.0 * k as f64).to_radians();
            v(h.cos(), h.sin(), -0.8).normalize()
        })
        .collect();
    (pts, looks)
}

/// The IRIS+ with a smaller margin over hover (5 N a propeller, hover 3.1 N) and 22° of
/// tilt: a vehicle whose limits a scan's timing must respect by slowing down.
fn weak() -> Vehicle {
    Vehicle {
        thrust_max_n: 5.0,
        tilt_max_rad: 22f64.to_radians(),
        ..Vehicle::iris_plus()
    }
}

/// An L: 12 m east, a 90° corner (a stop), 12 m north, looking down-north.
fn ell() -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let pts: Vec<_> = (0..=4)
        .map(|k| v(3.0 * k as f64, 0.0, 5.0))
        .chain((1..=4).map(|k| v(12.0, 3.0 * k as f64, 5.0)))
        .collect();
    let looks = vec![v(0.0, 1.0, -1.0).normalize(); pts.len()];
    (pts, looks)
}

#[test]
fn finite_differences_agree_with_flatness_on_a_fitted_scan_trajectory() {
    // The two implementations must agree where both are right, or the check below would
    // prove nothing (or fail on its own error).
    let vehicle = weak();
    let (pts, looks) = weave();
    let mut t = ScanTrajectory::new(&pts, &looks, 8.0, &vehicle).unwrap();
    t.fit_to_vehicle().unwrap();
    let dynamics = Dynamics::new(&vehicle).unwrap();
    let fd = samples(&t, &vehicle, STEP_S);
    let mut worst = 0.0f64;
    for s in fd.iter().step_by(7) {
        let f = dynamics.sample(&t.state(s.t));
        for p in 0..4 {
            worst = worst.max((f.thrusts_n[p] - s.thrusts_n[p]).abs());
        }
        assert!((f.tilt_rad - s.tilt_rad).abs() < 1e-4, "tilt at {}", s.t);
        assert!(
            (f.thrust_total_n - s.thrust_total_n).abs() < 1e-3,
            "thrust at {}",
            s.t
        );
        let vh = f.velocity.x.hypot(f.velocity.y);
        assert!(
            (vh - s.speed_horizontal_mps).abs() < 1e-3,
            "speed at {}",
            s.t
        );
    }
    assert!(
        worst < 0.5 * SLACK,
        "propeller thrusts differ by {worst} N from flatness"
    );
}

#[test]
fn the_unfitted_timing_breaks_the_limits_and_the_fitted_one_keeps_them() {
    for (name, (pts, looks), cruise, vehicle) in [
        ("weave", weave(), 8.0, weak()),
        ("ell", ell(), 4.0, Vehicle::iris_plus()),
    ] {
        let mut t = ScanTrajectory::new(&pts, &looks, cruise, &vehicle).unwrap();
        // The check is not vacuous: the profile alone, made for the speed limits only,
        // breaks the thrust or tilt limits of the weak vehicle on the weave.
        let unfitted = samples(&t, &vehicle, STEP_S);
        let before = broken(&unfitted, &vehicle, SLACK);
        if name == "weave" {
            assert!(
                before
                    .iter()
                    .any(|b| b.what.starts_with("thrust") || b.what == "tilt"),
                "{name}: the unfitted weave at {cruise} m/s keeps the limits: tilt {:.1}°, thrusts {:.2}–{:.2} N",
                unfitted
                    .iter()
                    .map(|s| s.tilt_rad)
                    .fold(0.0, f64::max)
                    .to_degrees(),
                unfitted
                    .iter()
                    .flat_map(|s| s.thrusts_n)
                    .fold(f64::INFINITY, f64::min),
                unfitted
                    .iter()
                    .flat_map(|s| s.thrusts_n)
                    .fold(0.0, f64::max)
            );
        }
        let duration_before = t.duration();
        let report = t.fit_to_vehicle().unwrap();
        assert!(report.feasible, "{name}: {report:?}");
        assert_within_limits(name, &t, &vehicle);
        if name == "weave" {
            assert!(report.slowdown_rounds > 0 && t.duration() > duration_before);
        }
        // Still ends at rest where the path ends.
        let end = t.state(t.duration());
        assert!((end.from[0] - pts[pts.len() - 1]).norm() < 1e-9 && end.from[1].norm() < 1e-9);
    }
}

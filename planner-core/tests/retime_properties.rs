//! Property tests of the retime on generated shots (lines, orbits, fly-overs with a climb,
//! dives of random size and duration).

mod retime_support;

use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{FeasibilitySettings, check};
use planner_core::mission::RetimeMode;
use planner_core::retime::check::check_trajectory;
use planner_core::retime::{
    FIFTH_RECONSTRUCTION, RetimeProblem, RetimeSettings, RetimeStatus, retime,
};
use planner_core::trajectory::Trajectory;
use planner_core::vehicle::Vehicle;
use proptest::prelude::*;
use retime_support::Analytic;

fn shot(kind: usize, size: f64, duration_s: f64) -> Analytic {
    match kind {
        0 => retime_support::fast_line(40.0 + 100.0 * size, duration_s),
        1 => retime_support::tight_orbit(4.0 + 10.0 * size, 0.5 + size, duration_s),
        2 => retime_support::flyover_climb(40.0 + 60.0 * size, 5.0 + 20.0 * size, duration_s),
        _ => retime_support::dive(10.0 + 20.0 * size, 10.0 + 20.0 * size, duration_s),
    }
}

/// Distance from `p` to the designed look-from path, m: dense sampling, then a ternary search
/// on the best interval.
fn distance_to_path(designed: &dyn Trajectory, p: &nalgebra::Vector3<f64>) -> f64 {
    let n = 4000;
    let big_t = designed.duration();
    let d = |t: f64| (designed.state(t).from[0] - p).norm();
    let best = (0..=n)
        .map(|k| big_t * k as f64 / n as f64)
        .min_by(|a, b| d(*a).total_cmp(&d(*b)))
        .unwrap();
    let (mut lo, mut hi) = (
        (best - big_t / n as f64).max(0.0),
        (best + big_t / n as f64).min(big_t),
    );
    for _ in 0..100 {
        let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if d(m1) < d(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    d(0.5 * (lo + hi)).min(d(best))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn retimed_generated_shots_obey_the_laws(kind in 0usize..4, size in 0.0f64..1.0, duration_s in 4.0f64..12.0) {
        let designed = shot(kind, size, duration_s);
        let vehicle = Vehicle::iris_plus();
        let settings = RetimeSettings::default().with_samples(60).with_report_fastest(false);
        let out = retime(&designed, &vehicle, RetimeMode::Auto, &settings).unwrap();
        let info = &out.info;
        prop_assert!(info.feasible, "{}: {:?}", designed.name, out.status);
        let fixed = !matches!(out.status, RetimeStatus::NotFixableByTiming { .. } | RetimeStatus::InfeasibleRetimeOff { .. });
        prop_assert!(fixed, "{:?}", out.status);
        let Some(traj) = &out.trajectory else {
            prop_assert_eq!(out.status, RetimeStatus::FeasibleAsDesigned);
            return Ok(());
        };
        // Feasible on the fine grid, and by the independent checker.
        let problem = RetimeProblem::new(&designed, &vehicle, &settings).unwrap();
        let fine = check_trajectory(&problem, traj, Some(traj.progress()));
        prop_assert!(fine.feasible(), "{:?}", fine);
        let dynamics = Dynamics::new(&vehicle).unwrap();
        let report = check(&dynamics, traj, &FeasibilitySettings::default()).unwrap();
        prop_assert!(report.feasible, "{:?}", report.violations);
        // On the original path.
        for k in 0..=40 {
            let t = traj.duration() * k as f64 / 40.0;
            let p = traj.state(t).from[0];
            let dist = distance_to_path(&designed, &p);
            prop_assert!(dist < 1e-3, "t = {t}: {dist} m off the path");
        }
        // Keyframes (designed times k·T/4) keep their order and positions.
        let mut last = -1.0;
        for k in 0..=4 {
            let td = duration_s * k as f64 / 4.0;
            let t = traj.time_of_designed(td);
            prop_assert!(t > last, "keyframe {k} at {t} after {last}");
            last = t;
            let err = (traj.state(t).from[0] - designed.state(td).from[0]).norm();
            prop_assert!(err < 1e-3, "keyframe {k}: {err} m");
        }
        // Progress is C4: derivatives 0..=4 continuous across every knot; the 5th derivative
        // stays within the documented reconstruction factor of the QP bound.
        let p = traj.progress();
        for i in 1..59 {
            let tk = p.time_at(i as f64 / 59.0);
            let (a, b) = (p.at_time(tk - 1e-7), p.at_time(tk + 1e-7));
            for d in 0..5 {
                // Over the 2·10⁻⁷ s between the two reads a continuous derivative moves by
                // at most the next derivative times that.
                let scale = 1.0 / traj.duration().powi(d as i32);
                let tol = 4e-7 * (a[d + 1].abs() + b[d + 1].abs()) + 1e-9 * scale;
                prop_assert!((a[d] - b[d]).abs() <= tol, "knot {i} derivative {d}: {} vs {}", a[d], b[d]);
            }
        }
        let fifth = fine.max_fifth_scaled.unwrap();
        // The QP bounds the Euler-discrete 5th derivative; the C5 reconstruction's own 5th
        // derivative was measured at 2–6.5× that bound over 100 generated shots (the spline
        // through the rates overshoots where the discrete 5th derivative switches sign):
        // asserted with that factor (10), which the retime also requires of every step.
        prop_assert!(fifth.is_finite() && fifth <= FIFTH_RECONSTRUCTION * settings.fifth_bound_scaled(), "5th derivative {fifth}");
        // Never slower than the feasible uniform stretch.
        let stretch = info.stretch_duration_s.unwrap();
        prop_assert!(info.duration_s <= stretch * (1.0 + 1e-9), "{} > {}", info.duration_s, stretch);
    }
}

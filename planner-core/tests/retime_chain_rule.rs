//! The chain rule through the progress curve, checked with an s(t) whose 3rd and 4th
//! derivatives are not zero (so every term of `retime::progress::compose` is exercised):
//! against the independent generic Faà di Bruno of `planner_core::chain::compose`, and by
//! finite differences of the state of a [`RetimedTrajectory`] flying an analytic path with
//! a non-uniform progress curve — derivatives of what is flown, not of the formula itself.

use nalgebra::Vector3;
use planner_core::retime::progress::compose;
use planner_core::retime::{ProgressCurve, RetimedTrajectory};
use planner_core::trajectory::{CameraState, Trajectory};

/// s(t) = t + 0.1 t² + 0.05 t³ + 0.02 t⁴ + 0.3 sin t and its derivatives 1..=5: none
/// vanishes on the times used.
fn progress(t: f64) -> [f64; 6] {
    let (s, c) = t.sin_cos();
    [
        t + 0.1 * t * t + 0.05 * t.powi(3) + 0.02 * t.powi(4) + 0.3 * s,
        1.0 + 0.2 * t + 0.15 * t * t + 0.08 * t.powi(3) + 0.3 * c,
        0.2 + 0.3 * t + 0.24 * t * t - 0.3 * s,
        0.3 + 0.48 * t - 0.3 * c,
        0.48 + 0.3 * s,
        0.3 * c,
    ]
}

/// c(s) = (sin 2s, s³ − s, e^{s/2}) and its s-derivatives 0..=4.
fn path(s: f64) -> [Vector3<f64>; 5] {
    let (sn, cs) = (2.0 * s).sin_cos();
    let e = (0.5 * s).exp();
    [
        Vector3::new(sn, s.powi(3) - s, e),
        Vector3::new(2.0 * cs, 3.0 * s * s - 1.0, 0.5 * e),
        Vector3::new(-4.0 * sn, 6.0 * s, 0.25 * e),
        Vector3::new(-8.0 * cs, 6.0, 0.125 * e),
        Vector3::new(16.0 * sn, 0.0, 0.0625 * e),
    ]
}

#[test]
fn compose_agrees_with_the_generic_chain_rule_when_every_progress_derivative_is_non_zero() {
    for &t in &[0.15, 0.6, 1.1, 1.7, 2.4] {
        let p = progress(t);
        assert!(
            p[3].abs() > 0.05 && p[4].abs() > 0.05,
            "s⃛ and s⁗ must not vanish at t = {t}: {p:?}"
        );
        let c = path(p[0]);
        let got = compose(&c, &[p[1], p[2], p[3], p[4]]);
        let want = planner_core::chain::compose(&c, &[p[0], p[1], p[2], p[3], p[4]]);
        for k in 0..5 {
            assert!(
                (got[k] - want[k]).norm() < 1e-12 * (1.0 + want[k].norm()),
                "t = {t}, derivative {k}: compose {:?}, chain::compose {:?}",
                got[k],
                want[k]
            );
        }
    }
}

#[test]
fn compose_matches_finite_differences_of_its_own_lower_derivatives() {
    // d/dt of the k-th time derivative of c(s(t)) is the (k+1)-th: the 4th uses s⁗,
    // which the 3rd's difference quotient brings in.
    let eval = |t: f64| {
        let p = progress(t);
        compose(&path(p[0]), &[p[1], p[2], p[3], p[4]])
    };
    let h = 1e-4;
    for &t in &[0.15, 0.6, 1.1, 1.7, 2.4] {
        let (x, xp, xm) = (eval(t), eval(t + h), eval(t - h));
        for k in 0..4 {
            let fd = (xp[k] - xm[k]) / (2.0 * h);
            assert!(
                (fd - x[k + 1]).norm() < 1e-6 * (1.0 + x[k + 1].norm()),
                "t = {t}, derivative {}: finite difference {fd:?}, compose {:?}",
                k + 1,
                x[k + 1]
            );
        }
    }
}

/// A designed shot with an analytic path: look-from c(τ/T), look-at a second curve.
struct Analytic {
    duration_s: f64,
}

impl Trajectory for Analytic {
    fn duration(&self) -> f64 {
        self.duration_s
    }

    fn state(&self, t: f64) -> CameraState {
        let big_t = self.duration_s;
        let t = t.clamp(0.0, big_t);
        // d^k/dt^k of c(t/T) = c⁽ᵏ⁾(t/T) / T^k.
        let scaled = |c: [Vector3<f64>; 5]| {
            let mut out = c;
            let mut f = 1.0;
            for d in out.iter_mut() {
                *d /= f;
                f *= big_t;
            }
            out
        };
        let s = t / big_t;
        let at = path(s + 1.0).map(|v| Vector3::new(v.y, -v.x, 0.5 * v.z));
        CameraState {
            t,
            from: scaled(path(s)),
            at: scaled(at),
        }
    }
}

#[test]
fn a_retimed_trajectory_is_differentiable_as_it_claims() {
    // A non-uniform progress curve: q(s) = ṡ = 0.25 (1 + 0.6 sin(5 s + 0.3)); its 3rd and
    // 4th time derivatives are far from zero inside the shot.
    let q = |s: f64| 0.25 * (1.0 + 0.6 * (5.0 * s + 0.3).sin());
    let dq = |s: f64| 0.75 * (5.0 * s + 0.3).cos();
    let n = 61;
    let rates: Vec<f64> = (0..n).map(|i| q(i as f64 / (n - 1) as f64)).collect();
    let curve = ProgressCurve::from_rates(&rates, dq(0.0), dq(1.0)).unwrap();
    let designed = Analytic { duration_s: 12.0 };
    let retimed = RetimedTrajectory::new(&designed, curve);
    let duration = retimed.duration();
    let h = 1e-3;
    let mut large_higher = 0;
    for i in 1..20 {
        let t = duration * i as f64 / 20.0;
        let p = retimed.progress().at_time(t);
        if p[3].abs() > 1e-2 && p[4].abs() > 1e-2 {
            large_higher += 1;
        }
        let (x, xp, xm) = (retimed.state(t), retimed.state(t + h), retimed.state(t - h));
        for (name, now, plus, minus) in [
            ("from", &x.from, &xp.from, &xm.from),
            ("at", &x.at, &xp.at, &xm.at),
        ] {
            for k in 0..4 {
                let fd = (plus[k] - minus[k]) / (2.0 * h);
                assert!(
                    (fd - now[k + 1]).norm() < 1e-4 * (1.0 + now[k + 1].norm()),
                    "t = {t:.3}, {name} derivative {}: finite difference {fd:?}, state {:?}",
                    k + 1,
                    now[k + 1]
                );
            }
        }
        // The position is the designed one at the designed time the progress reached
        // (independent of `compose`: the designed trajectory's own state).
        let on_path = designed.state(p[0] * designed.duration_s);
        assert!((x.from[0] - on_path.from[0]).norm() < 1e-12, "t = {t}");
    }
    assert!(
        large_higher >= 15,
        "the progress curve's s⃛ and s⁗ are too small to test their terms ({large_higher} of 19)"
    );
}

//! Exact Jacobians of the limits with respect to the progress derivatives, by forward-mode
//! dual numbers through the flatness map ([`crate::dynamics::Dynamics::sample_generic`]).

use super::limits::{LIMIT_COUNT, Limits};
use super::progress::compose;
use crate::dynamics::Dynamics;
use nalgebra::Vector3;
use num_dual::{Derivative, DualSVec64};

/// The path at one sample of s: look-from and look-at with their s-derivatives 0..=4.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSample {
    /// Path parameter s ∈ [0, 1].
    pub s: f64,
    /// Look-from and d^k/ds^k, m.
    pub from: [Vector3<f64>; 5],
    /// Look-at and d^k/ds^k, m.
    pub at: [Vector3<f64>; 5],
}

/// Limit values at `path` flown with progress derivatives `d = [ṡ, s̈, s⃛, s⁗]` (1/s … 1/s⁴).
pub fn limit_values(
    dynamics: &Dynamics,
    limits: &Limits,
    path: &PathSample,
    d: &[f64; 4],
) -> [f64; LIMIT_COUNT] {
    let from = compose(&path.from, d);
    let at = compose(&path.at, d);
    limits.values(&dynamics.sample_generic(0.0, &from, &at))
}

/// Limit values and their exact Jacobian with respect to `d` (row j: ∂gⱼ/∂d).
pub fn limit_jacobian(
    dynamics: &Dynamics,
    limits: &Limits,
    path: &PathSample,
    d: &[f64; 4],
) -> ([f64; LIMIT_COUNT], [[f64; 4]; LIMIT_COUNT]) {
    let dual: [DualSVec64<4>; 4] = std::array::from_fn(|k| {
        DualSVec64::new(
            d[k],
            Derivative::derivative_generic(nalgebra::Const::<4>, nalgebra::Const::<1>, k),
        )
    });
    let from = compose(&path.from, &dual);
    let at = compose(&path.at, &dual);
    let g = limits.values(&dynamics.sample_generic(0.0, &from, &at));
    let mut values = [0.0; LIMIT_COUNT];
    let mut jac = [[0.0; 4]; LIMIT_COUNT];
    for j in 0..LIMIT_COUNT {
        values[j] = g[j].re;
        let e = g[j]
            .eps
            .unwrap_generic(nalgebra::Const::<4>, nalgebra::Const::<1>);
        for k in 0..4 {
            jac[j][k] = e[k];
        }
    }
    (values, jac)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::Vehicle;

    fn sample() -> PathSample {
        PathSample {
            s: 0.4,
            from: [
                Vector3::new(1.0, 2.0, 10.0),
                Vector3::new(30.0, -10.0, 5.0),
                Vector3::new(-40.0, 60.0, 20.0),
                Vector3::new(100.0, 50.0, -80.0),
                Vector3::new(-300.0, 200.0, 150.0),
            ],
            at: [
                Vector3::new(20.0, 15.0, 0.0),
                Vector3::new(-5.0, 8.0, 0.0),
                Vector3::new(10.0, 3.0, 0.0),
                Vector3::zeros(),
                Vector3::zeros(),
            ],
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let v = Vehicle::iris_plus();
        let dynamics = Dynamics::new(&v).unwrap();
        let limits = Limits::of(&v);
        let p = sample();
        let d = [0.08, 0.004, -0.0003, 0.00002];
        let (g, jac) = limit_jacobian(&dynamics, &limits, &p, &d);
        assert_eq!(g, limit_values(&dynamics, &limits, &p, &d));
        for k in 0..4 {
            let h = 1e-4 * d[k].abs();
            let (mut dp, mut dm) = (d, d);
            dp[k] += h;
            dm[k] -= h;
            let (gp, gm) = (
                limit_values(&dynamics, &limits, &p, &dp),
                limit_values(&dynamics, &limits, &p, &dm),
            );
            for j in 0..LIMIT_COUNT {
                let fd = (gp[j] - gm[j]) / (2.0 * h);
                let scale = jac[j]
                    .iter()
                    .map(|x| x.abs() * d[k].abs())
                    .fold(1e-8, f64::max)
                    / d[k].abs();
                assert!(
                    (fd - jac[j][k]).abs() <= 1e-5 * scale.max(jac[j][k].abs()),
                    "g{j} d{k}: fd {fd} vs {}",
                    jac[j][k]
                );
            }
        }
    }
}

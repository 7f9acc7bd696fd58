//! Arc-length reparameterisation of a spline curve.
//!
//! [`ArcLengthCurve`] evaluates a [`SplineCurve`] by distance travelled along it (m) instead
//! of by its knot parameter, with the first four derivatives with respect to distance.
//!
//! The one numerical step is the length integral `ℓ(u) = ∫ |p'(u)| du`, computed by
//! composite 8-point Gauss–Legendre quadrature on [`SUBDIVISIONS`] sub-intervals per
//! segment (the test against a parabola's closed-form length shows an error below 1e-9
//! relative); its inverse `u(ℓ)` is found by safeguarded Newton iteration. Derivatives of
//! `u(ℓ)` are analytic: `du/dℓ = 1/|p'|` and its derivatives by the inverse-function rule
//! ([`crate::chain::inverse`]).

use crate::chain;
use crate::spline::SplineCurve;
use nalgebra::Vector3;

/// Sub-intervals per spline segment for the length quadrature.
pub const SUBDIVISIONS: usize = 8;

/// Nodes and weights of 8-point Gauss–Legendre quadrature on [−1, 1] (tabulated values,
/// quoted to more digits than an f64 holds).
#[allow(clippy::excessive_precision)]
const GL8: [(f64, f64); 8] = [
    (-0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (-0.525_532_409_916_329_0, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362_0),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362_0),
    (0.525_532_409_916_329_0, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
];

/// A spline curve parameterised by arc length.
#[derive(Clone, Debug, PartialEq)]
pub struct ArcLengthCurve {
    curve: SplineCurve,
    /// Parameter values of the quadrature breakpoints (knots and sub-interval ends).
    break_u: Vec<f64>,
    /// Arc length from the start at each breakpoint, m.
    break_len: Vec<f64>,
    /// Speed |p'| at each breakpoint, m per unit of the knot parameter.
    break_speed: Vec<f64>,
}

impl ArcLengthCurve {
    /// Tabulates the arc length of `curve`.
    pub fn new(curve: SplineCurve) -> Self {
        let knots = curve.knots().to_vec();
        let mut break_u = vec![knots[0]];
        let mut break_len = vec![0.0];
        for (seg, w) in knots.windows(2).enumerate() {
            for j in 0..SUBDIVISIONS {
                let a = w[0] + (w[1] - w[0]) * j as f64 / SUBDIVISIONS as f64;
                let b = if j + 1 == SUBDIVISIONS {
                    w[1]
                } else {
                    w[0] + (w[1] - w[0]) * (j + 1) as f64 / SUBDIVISIONS as f64
                };
                let l =
                    break_len.last().copied().unwrap_or(0.0) + speed_integral(&curve, seg, a, b);
                break_u.push(b);
                break_len.push(l);
            }
        }
        let break_speed = break_u
            .iter()
            .enumerate()
            .map(|(b, &u)| {
                let seg = (b.saturating_sub(1) / SUBDIVISIONS).min(knots.len() - 2);
                curve.derivative_in(seg, u).norm()
            })
            .collect();
        ArcLengthCurve {
            curve,
            break_u,
            break_len,
            break_speed,
        }
    }

    /// The underlying spline curve.
    pub fn curve(&self) -> &SplineCurve {
        &self.curve
    }

    /// Total length, m.
    pub fn total_length(&self) -> f64 {
        *self.break_len.last().expect("at least one breakpoint")
    }

    /// Arc length from the start to parameter `u`, m.
    pub fn length_at(&self, u: f64) -> f64 {
        let u = u.clamp(self.break_u[0], *self.break_u.last().expect("non-empty"));
        let b = self
            .break_u
            .partition_point(|&x| x <= u)
            .saturating_sub(1)
            .min(self.break_u.len() - 2);
        let seg = self.curve_segment(b);
        self.break_len[b] + speed_integral(&self.curve, seg, self.break_u[b], u)
    }

    /// The knot parameter at arc length `len` (m, clamped to the curve).
    pub fn param_at(&self, len: f64) -> f64 {
        let total = self.total_length();
        let len = len.clamp(0.0, total);
        let b = self
            .break_len
            .partition_point(|&x| x <= len)
            .saturating_sub(1)
            .min(self.break_len.len() - 2);
        let (ua, ub) = (self.break_u[b], self.break_u[b + 1]);
        let (la, lb) = (self.break_len[b], self.break_len[b + 1]);
        if lb - la <= 0.0 {
            return ua;
        }
        let seg = self.curve_segment(b);
        let (mut lo, mut hi) = (ua, ub);
        // Start from the cubic Hermite interpolant of the inverse u(ℓ) on the sub-interval
        // (du/dℓ = 1/|p'| at both ends), linear where an end is at rest.
        let (wa, wb) = (self.break_speed[b], self.break_speed[b + 1]);
        let tau = (len - la) / (lb - la);
        let linear = ua + (ub - ua) * tau;
        let mut u = if wa > 1e-9 && wb > 1e-9 {
            let dl = lb - la;
            let (t2, t3) = (tau * tau, tau * tau * tau);
            let hermite = (2.0 * t3 - 3.0 * t2 + 1.0) * ua
                + (t3 - 2.0 * t2 + tau) * dl / wa
                + (-2.0 * t3 + 3.0 * t2) * ub
                + (t3 - t2) * dl / wb;
            if hermite > ua && hermite < ub {
                hermite
            } else {
                linear
            }
        } else {
            linear
        };
        for _ in 0..50 {
            let f = la + speed_integral(&self.curve, seg, ua, u) - len;
            if f > 0.0 {
                hi = u;
            } else {
                lo = u;
            }
            if f.abs() <= 1e-13 * total.max(1.0) {
                break;
            }
            let speed = self.curve.derivative_in(seg, u).norm();
            let newton = u - f / speed;
            // Newton when it stays inside the bracket, bisection otherwise.
            u = if speed > 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
        }
        u
    }

    /// Point and derivatives 1..=4 with respect to arc length at distance `len` (m from the
    /// start). Where the curve has zero speed (a degenerate curve) the derivatives are zero.
    pub fn eval(&self, len: f64) -> [Vector3<f64>; 5] {
        let u = self.param_at(len);
        let p = self.curve.eval(u);
        let w = speed_derivatives(&p);
        if w[1] <= 1e-12 {
            let z = Vector3::zeros();
            return [p[0], z, z, z, z];
        }
        let g = chain::inverse(u, &w);
        chain::compose(&p, &g)
    }

    /// Spline segment of quadrature interval `b`.
    fn curve_segment(&self, b: usize) -> usize {
        (b / SUBDIVISIONS).min(self.curve.knots().len() - 2)
    }
}

/// `[ℓ, ℓ', ℓ'', ℓ''', ℓ'''']` with respect to the parameter from the curve derivatives:
/// `ℓ' = w = |p'|`, `w w' = p'·p''`, `w'² + w w'' = p''·p'' + p'·p'''`,
/// `3 w' w'' + w w''' = 3 p''·p''' + p'·p''''` (ℓ itself is not needed and left 0).
fn speed_derivatives(p: &[Vector3<f64>; 5]) -> [f64; 5] {
    let w = p[1].norm();
    if w <= 0.0 {
        return [0.0; 5];
    }
    let w1 = p[1].dot(&p[2]) / w;
    let w2 = (p[2].dot(&p[2]) + p[1].dot(&p[3]) - w1 * w1) / w;
    let w3 = (3.0 * p[2].dot(&p[3]) + p[1].dot(&p[4]) - 3.0 * w1 * w2) / w;
    [0.0, w, w1, w2, w3]
}

/// `∫ₐᵇ |p'(u)| du` within spline segment `seg`, by 8-point Gauss–Legendre.
fn speed_integral(curve: &SplineCurve, seg: usize, a: f64, b: f64) -> f64 {
    let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
    GL8.iter()
        .map(|&(x, w)| w * curve.derivative_in(seg, mid + half * x).norm())
        .sum::<f64>()
        * half
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spline::EndConditions;

    /// The parabola (u, u², 0), which the spline reproduces exactly, and its closed-form
    /// arc length ∫₀ᵘ √(1 + 4x²) dx = u√(1+4u²)/2 + asinh(2u)/4.
    fn parabola() -> ArcLengthCurve {
        let knots: Vec<f64> = vec![0.0, 0.4, 1.1, 1.5, 2.0];
        let pts: Vec<Vector3<f64>> = knots.iter().map(|&u| Vector3::new(u, u * u, 0.0)).collect();
        let ends = EndConditions::natural(knots.len());
        ArcLengthCurve::new(
            SplineCurve::fit(&knots, &pts, 7, &[ends.clone(), ends.clone(), ends]).unwrap(),
        )
    }

    fn exact_len(u: f64) -> f64 {
        u * (1.0 + 4.0 * u * u).sqrt() / 2.0 + (2.0 * u).asinh() / 4.0
    }

    #[test]
    fn quadrature_error_against_closed_form() {
        let c = parabola();
        let total = exact_len(2.0);
        assert!(
            (c.total_length() - total).abs() < 1e-9 * total,
            "{} vs {}",
            c.total_length(),
            total
        );
        for u in [0.1, 0.4, 0.77, 1.3, 1.99] {
            assert!((c.length_at(u) - exact_len(u)).abs() < 1e-9 * total);
            assert!((c.param_at(exact_len(u)) - u).abs() < 1e-9);
        }
    }

    #[test]
    fn unit_speed_and_analytic_derivatives_match_finite_differences() {
        let c = parabola();
        let total = c.total_length();
        for frac in [0.2, 0.5, 0.8] {
            let l = frac * total;
            let d = c.eval(l);
            assert!((d[1].norm() - 1.0).abs() < 1e-9, "unit tangent");
            let h = 1e-3;
            let (up, down) = (c.eval(l + h), c.eval(l - h));
            for (k, dk) in d.iter().enumerate().take(4).skip(1) {
                let fd = (up[k - 1] - down[k - 1]) / (2.0 * h);
                assert!(
                    (fd - dk).norm() < 1e-4 * (1.0 + dk.norm()),
                    "k={k}: fd {fd} vs {dk}"
                );
            }
            let fd4 = (c.eval(l + h)[3] - c.eval(l - h)[3]) / (2.0 * h);
            assert!((fd4 - d[4]).norm() < 1e-3 * (1.0 + d[4].norm()));
        }
    }

    #[test]
    fn curvature_of_parabola_at_vertex() {
        // |d²p/dℓ²| is the curvature: 2 at the vertex of y = x².
        let c = parabola();
        assert!((c.eval(0.0)[2].norm() - 2.0).abs() < 1e-7);
    }
}

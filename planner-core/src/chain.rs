//! Derivatives of compositions and inverses up to the 4th order (Faà di Bruno).
//!
//! Used wherever a curve is re-parameterised: arc length, easing curves and retimed
//! progress curves all compose a path with a scalar function of time.

use std::ops::{Add, Mul};

/// Derivatives 0..=4 of `f(h(x))` from the derivatives of the outer function at `h(x)`,
/// `outer = [f, f', f'', f''', f'''']`, and of the inner function, `inner = [h, h', …]`
/// (`inner[0]` is not used).
pub fn compose<V>(outer: &[V; 5], inner: &[f64; 5]) -> [V; 5]
where
    V: Copy + Add<Output = V> + Mul<f64, Output = V>,
{
    let [_, h1, h2, h3, h4] = *inner;
    let [f0, f1, f2, f3, f4] = *outer;
    [
        f0,
        f1 * h1,
        f2 * (h1 * h1) + f1 * h2,
        f3 * (h1 * h1 * h1) + f2 * (3.0 * h1 * h2) + f1 * h3,
        f4 * (h1 * h1 * h1 * h1)
            + f3 * (6.0 * h1 * h1 * h2)
            + f2 * (3.0 * h2 * h2 + 4.0 * h1 * h3)
            + f1 * h4,
    ]
}

/// Derivatives 1..=4 of the inverse function `g = f⁻¹` at `y = f(x)`, from the derivatives
/// `f = [f(x), f'(x), …, f''''(x)]`; `f'(x)` must be non-zero. Returns `[x, g', g'', g''', g'''']`
/// with `x` taken from the caller (`at`).
pub fn inverse(at: f64, f: &[f64; 5]) -> [f64; 5] {
    let [_, f1, f2, f3, f4] = *f;
    let g1 = 1.0 / f1;
    let g2 = -f2 * g1 * g1 * g1;
    let g3 = (3.0 * f2 * f2 - f1 * f3) * g1.powi(5);
    let g4 = (-15.0 * f2 * f2 * f2 + 10.0 * f1 * f2 * f3 - f1 * f1 * f4) * g1.powi(7);
    [at, g1, g2, g3, g4]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// d^k/dx^k of sin(x²) at x, analytically.
    fn sin_sq(x: f64) -> [f64; 5] {
        let (s, c) = (x * x).sin_cos();
        [
            s,
            2.0 * x * c,
            2.0 * c - 4.0 * x * x * s,
            -12.0 * x * s - 8.0 * x.powi(3) * c,
            -12.0 * s - 48.0 * x * x * c + 16.0 * x.powi(4) * s,
        ]
    }

    #[test]
    fn composition_matches_analytic_sin_of_square() {
        for &x in &[0.3f64, 1.1, -0.7, 2.0] {
            let (s, c) = (x * x).sin_cos();
            let outer = [s, c, -s, -c, s];
            let inner = [x * x, 2.0 * x, 2.0, 0.0, 0.0];
            let got = compose(&outer, &inner);
            let want = sin_sq(x);
            for k in 0..5 {
                assert!(
                    (got[k] - want[k]).abs() < 1e-12,
                    "k={k} x={x}: {} vs {}",
                    got[k],
                    want[k]
                );
            }
        }
    }

    #[test]
    fn inverse_of_exp_is_log() {
        // f = exp, g = ln: g^(k)(y) = (-1)^(k-1) (k-1)! / y^k.
        for &x in &[-1.0f64, 0.0, 0.5, 2.0] {
            let y = f64::exp(x);
            let got = inverse(x, &[y, y, y, y, y]);
            let want = [
                x,
                1.0 / y,
                -1.0 / (y * y),
                2.0 / y.powi(3),
                -6.0 / y.powi(4),
            ];
            for k in 0..5 {
                assert!(
                    (got[k] - want[k]).abs() < 1e-12 * want[k].abs().max(1.0),
                    "k={k}"
                );
            }
        }
    }
}

//! The jerk-limited S-curve: the shape of the time-optimal stop, on unit time and unit step.
//!
//! The shortest stop from a speed `v` that keeps a deceleration limit `a` and a jerk limit
//! `j` is three phases: the jerk at −j until the deceleration reaches `a` (`a / j` s), the
//! deceleration held at `a`, the jerk at +j until at rest (`a / j` s). Its velocity is an S.
//! [`SCurve`] is that velocity profile normalised: `S(u)` rises from 0 at `u = 0` to 1 at
//! `u = 1` with
//!
//! * `S″ = J` on `[0, h]` (the jerk phase in),
//! * `S′ = A` on `[h, 1 − h]` (the plateau),
//! * `S″ = −J` on `[1 − h, 1]` (the jerk phase out),
//!
//! where `h = f / 2` and `f` ∈ (0, 1] is the **jerk fraction**, the share of the whole time
//! spent in the two jerk phases (`f = 1`: no plateau, a triangle). `S(1) = 1` and
//! `S′(h) = A` fix `A = 1 / (1 − h)` and `J = A / h`. The curve is point-symmetric about
//! (½, ½), so `∫₀¹ S = ½`.
//!
//! `S` is C1: `S″` jumps at the joins `0`, `h`, `1 − h`, `1` (`S‴` is zero between them).
//! A time scale `λ = 1 − S(t / L)` therefore keeps a trajectory's position, velocity and
//! acceleration continuous and its jerk bounded; the jerk steps at the joins, as in the
//! time-optimal stop itself (and as in ArduCopter's own jerk-limited shaping,
//! `shape_accel` in AP_Math/control.cpp, which moves the acceleration at ±jerk_max).

/// The normalised S-curve of one jerk fraction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SCurve {
    /// Length of each jerk phase, `h = f / 2` (unit time).
    h: f64,
    /// Slope of the plateau, `A = 1 / (1 − h)`.
    slope: f64,
    /// `|S″|` in the jerk phases, `J = A / h`.
    curvature: f64,
}

/// The smallest jerk fraction [`SCurve::new`] accepts (below it the jerk phases are so
/// short that `J = 1 / (h (1 − h))` is over 200).
pub const MIN_JERK_FRACTION: f64 = 0.01;

impl SCurve {
    /// The S-curve whose two jerk phases take `jerk_fraction` of its time, in
    /// [[`MIN_JERK_FRACTION`], 1]; `None` outside.
    pub fn new(jerk_fraction: f64) -> Option<SCurve> {
        if !(MIN_JERK_FRACTION..=1.0).contains(&jerk_fraction) {
            return None;
        }
        let h = 0.5 * jerk_fraction;
        let slope = 1.0 / (1.0 - h);
        Some(SCurve {
            h,
            slope,
            curvature: slope / h,
        })
    }

    /// `[S, S′, S″, S‴, S⁗]` at `u`, clamped to [0, 1]. At a join `S″` is the value of the
    /// phase that starts there (`S″(0) = J`, `S″(h) = 0`, `S″(1 − h) = −J`); `S″(1) = 0`.
    pub fn at(&self, u: f64) -> [f64; 5] {
        let u = u.clamp(0.0, 1.0);
        let (h, a, j) = (self.h, self.slope, self.curvature);
        if u >= 1.0 {
            [1.0, 0.0, 0.0, 0.0, 0.0]
        } else if u < h {
            [0.5 * j * u * u, j * u, j, 0.0, 0.0]
        } else if u < 1.0 - h {
            [0.5 * a * h + a * (u - h), a, 0.0, 0.0, 0.0]
        } else {
            // Point symmetry: S(u) = 1 − S(1 − u).
            let w = 1.0 - u;
            [1.0 - 0.5 * j * w * w, j * w, -j, 0.0, 0.0]
        }
    }

    /// `∫₀ᵘ S(w) dw`, for `u` clamped to [0, 1] (½ at `u = 1`).
    pub fn integral(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        let (h, a, j) = (self.h, self.slope, self.curvature);
        let first = |u: f64| j * u * u * u / 6.0;
        if u <= h {
            first(u)
        } else if u <= 1.0 - h {
            let d = u - h;
            first(h) + 0.5 * a * h * d + 0.5 * a * d * d
        } else {
            // ∫₀ᵘ S = u − ½ + ∫₀^(1−u) S, by the point symmetry.
            u - 0.5 + self.integral(1.0 - u)
        }
    }

    /// The joins inside (0, 1) where `S″` jumps: the ends of the jerk phases, `h` and
    /// `1 − h` (equal when the jerk fraction is 1).
    pub fn joins(&self) -> [f64; 2] {
        [self.h, 1.0 - self.h]
    }

    /// The plateau's slope `A` (the peak of `S′`).
    pub fn peak_slope(&self) -> f64 {
        self.slope
    }

    /// `|S″|` in the jerk phases, `J`.
    pub fn peak_curvature(&self) -> f64 {
        self.curvature
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_rises_from_rest_to_rest_and_its_derivatives_match_finite_differences() {
        for f in [0.2, 0.6, 0.8, 1.0] {
            let s = SCurve::new(f).unwrap();
            assert_eq!(s.at(0.0)[..2], [0.0, 0.0]);
            assert_eq!(s.at(1.0)[..2], [1.0, 0.0]);
            assert!((s.integral(1.0) - 0.5).abs() < 1e-12, "f {f}");
            let e = 1e-6;
            for k in 1..200 {
                let u = k as f64 / 200.0;
                // Skip the joins, where S″ jumps.
                if s.joins().iter().any(|&j| (u - j).abs() < 2.0 * e) {
                    continue;
                }
                let (lo, mid, hi) = (s.at(u - e), s.at(u), s.at(u + e));
                for d in 0..2 {
                    let fd = (hi[d] - lo[d]) / (2.0 * e);
                    assert!(
                        (fd - mid[d + 1]).abs() < 1e-5 * (1.0 + mid[d + 1].abs()),
                        "f {f} u {u} d {d}: {fd} vs {}",
                        mid[d + 1]
                    );
                }
                let fi = (s.integral(u + e) - s.integral(u - e)) / (2.0 * e);
                assert!((fi - mid[0]).abs() < 1e-6, "f {f} u {u}");
            }
        }
    }

    #[test]
    fn it_is_continuous_to_the_slope_at_its_joins_and_its_curvature_steps() {
        let s = SCurve::new(0.7).unwrap();
        for join in s.joins() {
            let (a, b) = (s.at(join - 1e-12), s.at(join + 1e-12));
            assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9);
            assert!((a[2] - b[2]).abs() > 1.0, "S″ steps at {join}");
        }
        assert_eq!(s.at(0.5)[1], s.peak_slope());
        assert_eq!(s.at(0.01)[2], s.peak_curvature());
        // A triangle: no plateau, the peak slope 2 at u = ½, J = 4.
        let t = SCurve::new(1.0).unwrap();
        assert_eq!((t.peak_slope(), t.peak_curvature()), (2.0, 4.0));
        assert!(SCurve::new(0.0).is_none() && SCurve::new(1.1).is_none());
    }
}

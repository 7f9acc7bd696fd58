//! The progress curve s(t) of a retimed shot and the retimed [`Trajectory`].
//!
//! The optimisation gives the progress rate ṡ at N samples sᵢ = i/(N − 1) of the path
//! parameter. The continuous curve is reconstructed *as a function of s*: q(s) = ṡ is the
//! minimum-snap C4 spline of degree 7 ([`crate::spline`]) through the samples, with its
//! slope dṡ/ds at both ends taken from the solution (so s̈ matches there). Prescribing the
//! 2nd s-derivative too made the last interval ring: over 40 generated shots the rebuilt
//! s⁽⁵⁾ reached 25× the QP's bound there (105× when the 3rd was also prescribed), against
//! ≤ 6.5× over 100 shots with the slope alone. Then
//! t(s) = ∫₀ˢ dσ / q(σ) and s(t) is its inverse, so s(t) is C5 whenever q > 0, and
//!
//! * ṡ = q, s̈ = q q′, s⃛ = q (q q″ + q′²),
//! * s⁗ = q³ q‴ + 4 q² q′ q″ + q q′³,
//! * s⁽⁵⁾ = q⁴ q⁗ + 7 q³ q′ q‴ + 4 q³ q″² + 11 q² q′² q″ + q q′⁴
//!
//! (primes: d/ds). Positions lie exactly on the designed path, and keyframes keep their order
//! because s(t) is strictly increasing.

use crate::spline::{EndConditions, Spline, SplineError};
use crate::trajectory::{CameraState, Trajectory};
use nalgebra::{RealField, Vector3};

/// Nodes (on [0, 1]) and weights of 6-point Gauss–Legendre quadrature.
const GAUSS6: [(f64, f64); 6] = [
    (0.033_765_242_898_423_98, 0.085_662_246_189_585_17),
    (0.169_395_306_766_867_75, 0.180_380_786_524_069_3),
    (0.380_690_406_958_401_5, 0.233_956_967_286_345_5),
    (0.619_309_593_041_598_5, 0.233_956_967_286_345_5),
    (0.830_604_693_233_132_3, 0.180_380_786_524_069_3),
    (0.966_234_757_101_576, 0.085_662_246_189_585_17),
];

/// Why a progress curve could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ProgressError {
    /// Fewer than two rate samples.
    #[error("a progress curve needs at least 2 rate samples, got {0}")]
    TooFewSamples(usize),
    /// A rate sample is not a finite positive number.
    #[error("progress rate sample {index} must be finite and > 0 (1/s), got {value}")]
    NonPositiveRate { index: usize, value: f64 },
    /// The reconstructed rate q(s) is not positive everywhere (the samples oscillate too much).
    #[error("the reconstructed progress rate dips to {value} (1/s) at s = {s}; use more samples")]
    RateNotPositive { s: f64, value: f64 },
    /// The rate spline could not be fitted.
    #[error("progress-rate spline: {0}")]
    Spline(#[from] SplineError),
}

/// A strictly increasing progress curve s(t): [0, duration] → [0, 1], C5.
#[derive(Clone, Debug, PartialEq)]
pub struct ProgressCurve {
    /// q(s) = ṡ as a function of s, 1/s.
    rate: Spline,
    /// t at each knot of `rate`, s.
    knot_times: Vec<f64>,
}

impl ProgressCurve {
    /// The uniform progress s = t / duration (a uniform time stretch of the designed shot).
    pub fn uniform(duration_s: f64) -> Result<Self, ProgressError> {
        let r = 1.0 / duration_s;
        Self::from_rates(&[r, r], 0.0, 0.0)
    }

    /// The curve through progress rates `rates[i]` = ṡ (1/s) at sᵢ = i/(n − 1), with the
    /// slopes dṡ/ds (1/s) `start_slope` at s = 0 and `end_slope` at s = 1.
    pub fn from_rates(
        rates: &[f64],
        start_slope: f64,
        end_slope: f64,
    ) -> Result<Self, ProgressError> {
        let n = rates.len();
        if n < 2 {
            return Err(ProgressError::TooFewSamples(n));
        }
        if let Some((index, &value)) = rates
            .iter()
            .enumerate()
            .find(|(_, r)| !r.is_finite() || **r <= 0.0)
        {
            return Err(ProgressError::NonPositiveRate { index, value });
        }
        let knots: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
        let ends = EndConditions {
            start: vec![(1, start_slope)],
            end: vec![(1, end_slope)],
        };
        let rate = Spline::fit(&knots, rates, 7, &ends)?;
        let mut knot_times = Vec::with_capacity(n);
        knot_times.push(0.0);
        let mut t = 0.0;
        for i in 0..n - 1 {
            let h = knots[i + 1] - knots[i];
            let mut acc = 0.0;
            for &(u, w) in &GAUSS6 {
                let q = rate.value_in(i, knots[i] + u * h);
                if q <= 0.0 || !q.is_finite() {
                    return Err(ProgressError::RateNotPositive {
                        s: knots[i] + u * h,
                        value: q,
                    });
                }
                acc += w / q;
            }
            t += acc * h;
            knot_times.push(t);
        }
        // The rate must also stay positive between the quadrature nodes.
        for i in 0..n - 1 {
            for k in 0..=8 {
                let s = knots[i] + (knots[i + 1] - knots[i]) * k as f64 / 8.0;
                let q = rate.value_in(i, s);
                if q <= 0.0 {
                    return Err(ProgressError::RateNotPositive { s, value: q });
                }
            }
        }
        Ok(ProgressCurve { rate, knot_times })
    }

    /// Total time to traverse s from 0 to 1, s.
    pub fn duration(&self) -> f64 {
        *self.knot_times.last().expect("at least two knots")
    }

    /// Time at which the progress reaches `s` ∈ [0, 1] (clamped), s.
    pub fn time_at(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, 1.0);
        let i = self.rate.segment_of(s);
        self.knot_times[i] + self.partial_time(i, s)
    }

    /// ∫ from knot i to s of dσ / q(σ), s.
    fn partial_time(&self, i: usize, s: f64) -> f64 {
        let s0 = self.rate.knots()[i];
        let h = s - s0;
        GAUSS6
            .iter()
            .map(|&(u, w)| w / self.rate.value_in(i, s0 + u * h))
            .sum::<f64>()
            * h
    }

    /// s and its time derivatives 1..=5 at time `t` (clamped to [0, duration]):
    /// `[s, ṡ, s̈, s⃛, s⁗, s⁽⁵⁾]` in 1, 1/s, 1/s², … 1/s⁵.
    pub fn at_time(&self, t: f64) -> [f64; 6] {
        let t = t.clamp(0.0, self.duration());
        let i = match self.knot_times.partition_point(|&k| k <= t) {
            0 => 0,
            j => (j - 1).min(self.knot_times.len() - 2),
        };
        let knots = self.rate.knots();
        let (s0, s1) = (knots[i], knots[i + 1]);
        let (t0, t1) = (self.knot_times[i], self.knot_times[i + 1]);
        // Newton on F(s) = t0 + ∫ dσ/q − t, F′ = 1/q, safeguarded by the bracket [s0, s1].
        let (mut lo, mut hi) = (s0, s1);
        let mut s = s0 + (s1 - s0) * ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        for _ in 0..60 {
            let f = t0 + self.partial_time(i, s) - t;
            if f.abs() <= 1e-14 * (1.0 + t.abs()) {
                break;
            }
            if f > 0.0 {
                hi = s;
            } else {
                lo = s;
            }
            let q = self.rate.value_in(i, s);
            let mut next = s - f * q;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            let step = (next - s).abs();
            s = next;
            if step <= 1e-15 * (1.0 + s.abs()) {
                break;
            }
        }
        let q = self.rate.eval_in(i, s);
        let d = time_derivatives(&q);
        [s, d[0], d[1], d[2], d[3], d[4]]
    }

    /// The rate spline q(s) = ṡ.
    pub fn rate(&self) -> &Spline {
        &self.rate
    }
}

/// Time derivatives 1..=5 of s from q(s) = ṡ and its s-derivatives `[q, q′, q″, q‴, q⁗]`.
pub fn time_derivatives(q: &[f64; 5]) -> [f64; 5] {
    let [q0, q1, q2, q3, q4] = *q;
    [
        q0,
        q0 * q1,
        q0 * (q0 * q2 + q1 * q1),
        q0 * q0 * q0 * q3 + 4.0 * q0 * q0 * q1 * q2 + q0 * q1 * q1 * q1,
        q0.powi(4) * q4
            + 7.0 * q0.powi(3) * q1 * q3
            + 4.0 * q0.powi(3) * q2 * q2
            + 11.0 * q0 * q0 * q1 * q1 * q2
            + q0 * q1.powi(4),
    ]
}

/// Time derivatives 0..=4 of c(s(t)) (Faà di Bruno) from the path's s-derivatives
/// `c = [c, c′, c″, c‴, c⁗]` and the progress derivatives `d = [ṡ, s̈, s⃛, s⁗]`; generic so
/// the retime can differentiate it with dual numbers.
pub fn compose<S: RealField + Copy>(c: &[Vector3<f64>; 5], d: &[S; 4]) -> [Vector3<S>; 5] {
    let [s1, s2, s3, s4] = *d;
    let v = |k: usize| -> Vector3<S> { c[k].cast::<S>() };
    let three: S = nalgebra::convert(3.0);
    let four: S = nalgebra::convert(4.0);
    let six: S = nalgebra::convert(6.0);
    [
        v(0),
        v(1) * s1,
        v(2) * (s1 * s1) + v(1) * s2,
        v(3) * (s1 * s1 * s1) + v(2) * (three * s1 * s2) + v(1) * s3,
        v(4) * (s1 * s1 * s1 * s1)
            + v(3) * (six * s1 * s1 * s2)
            + v(2) * (three * s2 * s2 + four * s1 * s3)
            + v(1) * s4,
    ]
}

/// Derivatives 0..=4 of a designed trajectory with respect to its normalised time
/// s = t/T at s (the path of the retime): `T^k · d^k/dt^k` of the designed state at t = s·T.
pub fn path_derivatives(
    designed: &dyn Trajectory,
    s: f64,
) -> ([Vector3<f64>; 5], [Vector3<f64>; 5]) {
    let big_t = designed.duration();
    let st = designed.state(s * big_t);
    let mut from = st.from;
    let mut at = st.at;
    let mut scale = 1.0;
    for k in 0..5 {
        from[k] *= scale;
        at[k] *= scale;
        scale *= big_t;
    }
    (from, at)
}

/// A designed shot flown along its own path with a new progress curve.
#[derive(Clone)]
pub struct RetimedTrajectory<'a> {
    designed: &'a dyn Trajectory,
    progress: ProgressCurve,
}

impl std::fmt::Debug for RetimedTrajectory<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RetimedTrajectory")
            .field("designed_duration_s", &self.designed.duration())
            .field("progress", &self.progress)
            .finish()
    }
}

impl<'a> RetimedTrajectory<'a> {
    /// The designed shot flown with `progress` (s = designed time / designed duration).
    pub fn new(designed: &'a dyn Trajectory, progress: ProgressCurve) -> Self {
        RetimedTrajectory { designed, progress }
    }

    /// The progress curve s(t).
    pub fn progress(&self) -> &ProgressCurve {
        &self.progress
    }

    /// The designed shot.
    pub fn designed(&self) -> &'a dyn Trajectory {
        self.designed
    }

    /// Time at which the retimed shot reaches designed time `t_designed` (e.g. a keyframe), s.
    pub fn time_of_designed(&self, t_designed: f64) -> f64 {
        self.progress.time_at(t_designed / self.designed.duration())
    }
}

impl Trajectory for RetimedTrajectory<'_> {
    fn duration(&self) -> f64 {
        self.progress.duration()
    }

    fn state(&self, t: f64) -> CameraState {
        let p = self.progress.at_time(t);
        let (cf, ca) = path_derivatives(self.designed, p[0]);
        let d = [p[1], p[2], p[3], p[4]];
        CameraState {
            t: t.clamp(0.0, self.duration()),
            from: compose(&cf, &d),
            at: compose(&ca, &d),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_progress_is_linear() {
        let p = ProgressCurve::uniform(8.0).unwrap();
        assert!((p.duration() - 8.0).abs() < 1e-12);
        let a = p.at_time(2.0);
        assert!(
            (a[0] - 0.25).abs() < 1e-12 && (a[1] - 0.125).abs() < 1e-12,
            "{a:?}"
        );
        for v in &a[2..] {
            assert!(v.abs() < 1e-12);
        }
        assert!((p.time_at(0.5) - 4.0).abs() < 1e-12);
    }

    #[test]
    fn time_derivatives_match_finite_differences() {
        // A smooth non-uniform rate: q(s) = 0.2 (1 + 0.5 sin(3 s)).
        let q = |s: f64| 0.2 * (1.0 + 0.5 * (3.0 * s).sin());
        let n = 41;
        let rates: Vec<f64> = (0..n).map(|i| q(i as f64 / (n - 1) as f64)).collect();
        let dq = |s: f64| 0.3 * (3.0 * s).cos();
        let p = ProgressCurve::from_rates(&rates, dq(0.0), dq(1.0)).unwrap();
        let h = 1e-3;
        for k in 1..10 {
            let t = p.duration() * k as f64 / 10.0;
            let a = p.at_time(t);
            let (ap, am) = (p.at_time(t + h), p.at_time(t - h));
            for d in 0..5 {
                let fd = (ap[d] - am[d]) / (2.0 * h);
                let tol = 1e-5 * (1.0 + a[d + 1].abs());
                assert!(
                    (fd - a[d + 1]).abs() < tol,
                    "t={t} d={d}: fd {fd} vs {}",
                    a[d + 1]
                );
            }
            assert!((p.time_at(a[0]) - t).abs() < 1e-10);
        }
    }

    #[test]
    fn compose_matches_finite_differences() {
        // c(s) = (sin s, s³, e^s), s(t) = t + 0.1 t².
        let c = |s: f64| -> [Vector3<f64>; 5] {
            [
                Vector3::new(s.sin(), s.powi(3), s.exp()),
                Vector3::new(s.cos(), 3.0 * s * s, s.exp()),
                Vector3::new(-s.sin(), 6.0 * s, s.exp()),
                Vector3::new(-s.cos(), 6.0, s.exp()),
                Vector3::new(s.sin(), 0.0, s.exp()),
            ]
        };
        let st = |t: f64| (t + 0.1 * t * t, [1.0 + 0.2 * t, 0.2, 0.0, 0.0]);
        let eval = |t: f64| {
            let (s, d) = st(t);
            compose(&c(s), &d)
        };
        let h = 1e-4;
        for &t in &[0.2, 0.7, 1.3] {
            let (x, xp, xm) = (eval(t), eval(t + h), eval(t - h));
            for k in 0..4 {
                let fd = (xp[k] - xm[k]) / (2.0 * h);
                assert!(
                    (fd - x[k + 1]).norm() < 1e-6 * (1.0 + x[k + 1].norm()),
                    "t={t} k={k}"
                );
            }
        }
    }
}

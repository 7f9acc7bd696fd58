//! Slowing a trajectory down to a stop along its own path, and speeding it up again.
//!
//! The follower flies a trajectory `p(τ)` at plan time `τ(t)`. Flying at full speed,
//! `τ̇ = 1`; to pause or stop it ramps the time scale `λ = τ̇` from 1 to 0 over a ramp of
//! length `L` seconds, and to resume from 0 back to 1. The path flown is `p(τ(t))`: the
//! planned path, never a shortcut, only its timing changes.
//!
//! The ramp is `λ(u) = 1 − S(u)` (stop) or `λ(u) = S(u)` (resume) with `u = t / L` and
//! `S(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷`, the septic smoothstep: `S'`, `S''`, `S'''` vanish at
//! both ends, so λ is C3 and the scaled trajectory keeps the velocity, acceleration, jerk
//! and snap continuity of the trajectory itself (thrust and body rates do not jump). A stop
//! ramp covers `L / 2` seconds of plan time.
//!
//! How short a ramp may be is not assumed: [`shortest_ramp`] checks the scaled trajectory
//! with the planner's own feasibility check ([`crate::feasibility::check`]) for ramp
//! lengths from [`RAMP_LENGTHS_S`] and returns the first that keeps every limit.

use crate::chain;
use crate::dynamics::Dynamics;
use crate::feasibility::{self, FeasibilityError, FeasibilitySettings};
use crate::trajectory::{CameraState, Trajectory};

/// Times the gap between the longest ramp of [`RAMP_LENGTHS_S`] that fails and the first
/// that keeps the limits is halved ([`shortest_ramp`]): the length found is within 1/8 of
/// that gap of the shortest.
pub const BISECTIONS: usize = 3;

/// The ramp lengths tried, s, shortest first (refined by [`BISECTIONS`]).
pub const RAMP_LENGTHS_S: [f64; 12] = [
    0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0,
];

/// `S(u)`, the septic smoothstep, and its derivatives 1..=4 in `u`, for `u` clamped to [0, 1].
pub fn smoothstep(u: f64) -> [f64; 5] {
    let u = u.clamp(0.0, 1.0);
    let (u2, u3) = (u * u, u * u * u);
    let v = 1.0 - u;
    let s = u2 * u2 * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3);
    // S' = 140 u³ (1 − u)³
    let s1 = 140.0 * u3 * v * v * v;
    // S'' = 420 u² (1 − u)² (1 − 2u)
    let s2 = 420.0 * u2 * v * v * (1.0 - 2.0 * u);
    // S''' = 840 u (1 − u)(5u² − 5u + 1)
    let s3 = 840.0 * u * v * (5.0 * u2 - 5.0 * u + 1.0);
    // S'''' = 840 (1 − 12u + 30u² − 20u³)
    let s4 = 840.0 * (1.0 - 12.0 * u + 30.0 * u2 - 20.0 * u3);
    [s, s1, s2, s3, s4]
}

/// `∫₀ᵘ S(v) dv = 7u⁵ − 14u⁶ + 10u⁷ − 2.5u⁸`, for `u` clamped to [0, 1] (½ at `u = 1`).
pub fn smoothstep_integral(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    let u5 = u.powi(5);
    u5 * (7.0 - 14.0 * u + 10.0 * u * u - 2.5 * u * u * u)
}

/// Which way a ramp changes the time scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RampKind {
    /// λ from 1 to 0 (pause, stop).
    Stop,
    /// λ from 0 to 1 (resume).
    Resume,
}

/// Plan time and its derivatives 1..=4 in wall time, `[τ, τ̇, τ̈, τ⃛, τ⁗]`, at `t` seconds
/// into a ramp of `kind` and length `length_s` that starts at plan time `start_s`. Before
/// the ramp (`t < 0`) and after it (`t > length_s`) the scale is constant.
pub fn ramp_plan_time(kind: RampKind, start_s: f64, length_s: f64, t: f64) -> [f64; 5] {
    let l = length_s;
    let u = t / l;
    let [s, s1, s2, s3, _] = smoothstep(u);
    let i = smoothstep_integral(u);
    // Past the end the scale stays at its final value.
    let extra = (t - l).max(0.0);
    match kind {
        RampKind::Stop => {
            let covered = l * (u.clamp(0.0, 1.0) - i) + t.min(0.0);
            [
                start_s + covered,
                1.0 - s,
                -s1 / l,
                -s2 / (l * l),
                -s3 / (l * l * l),
            ]
        }
        RampKind::Resume => {
            let covered = l * i + extra;
            [start_s + covered, s, s1 / l, s2 / (l * l), s3 / (l * l * l)]
        }
    }
}

/// A trajectory flown through a ramp: `p(τ(t))` for `t` in `[0, length_s]`, where `τ` is
/// [`ramp_plan_time`]. Its derivatives come from the chain rule (Faà di Bruno, up to the
/// 4th), so the dynamics and the feasibility check see the scaled motion exactly.
pub struct Ramped<'a> {
    inner: &'a dyn Trajectory,
    kind: RampKind,
    start_s: f64,
    length_s: f64,
}

impl<'a> Ramped<'a> {
    /// `inner` flown through a ramp of `kind` and `length_s` (s, > 0) from plan time `start_s`.
    pub fn new(inner: &'a dyn Trajectory, kind: RampKind, start_s: f64, length_s: f64) -> Self {
        Ramped {
            inner,
            kind,
            start_s,
            length_s,
        }
    }
}

impl Trajectory for Ramped<'_> {
    fn duration(&self) -> f64 {
        self.length_s
    }

    fn state(&self, t: f64) -> CameraState {
        let t = t.clamp(0.0, self.length_s);
        let tau = ramp_plan_time(self.kind, self.start_s, self.length_s, t);
        let inner_t = tau[0].clamp(0.0, self.inner.duration());
        let s = self.inner.state(inner_t);
        // Outside the inner trajectory's span the camera is at rest there.
        let tau = if inner_t == tau[0] {
            tau
        } else {
            [tau[0], 0.0, 0.0, 0.0, 0.0]
        };
        CameraState {
            t,
            from: chain::compose(&s.from, &tau),
            at: chain::compose(&s.at, &tau),
        }
    }
}

/// Why no ramp length could be checked.
#[derive(Debug, thiserror::Error)]
pub enum RampError {
    /// The feasibility check refused its inputs.
    #[error("ramp check: {0}")]
    Check(#[from] FeasibilityError),
}

/// The shortest ramp found for one start time.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RampChoice {
    /// Ramp length, s (the longest of [`RAMP_LENGTHS_S`] when none keeps every limit).
    pub length_s: f64,
    /// Whether the scaled trajectory keeps every limit over the ramp.
    pub feasible: bool,
}

/// The jerk ArduPilot Copter's position controller shapes its targets to, m/s³ (PSC_JERK_XY
/// and PSC_JERK_Z default 5, `POSCONTROL_JERK_XY` / `POSCONTROL_JERK_Z` in
/// AC_PosControl.cpp): a ramp that asks for more is smoothed by the autopilot and leaves the
/// path.
pub const AUTOPILOT_JERK_MPS3: f64 = 5.0;

/// Largest horizontal and vertical jerk of `trajectory` on `[t0, t1]` sampled every `step_s`,
/// m/s³.
fn peak_jerk(trajectory: &dyn Trajectory, t0: f64, t1: f64, step_s: f64) -> (f64, f64) {
    let n = ((t1 - t0) / step_s).ceil().max(1.0) as usize;
    (0..=n).fold((0.0f64, 0.0f64), |(h, v), k| {
        let j = trajectory.state(t0 + (t1 - t0) * k as f64 / n as f64).from[3];
        (h.max(j.xy().norm()), v.max(j.z.abs()))
    })
}

/// How much above the plan's own peak jerk a ramp may reach where that peak is above
/// [`AUTOPILOT_JERK_MPS3`] (a factor): such a plan is already shaped by the autopilot, and
/// the ramp must not make it materially worse (the plan's `p‴ λ³` term alone reaches the
/// peak at the ramp's start, where the ramp's own terms are still small but not zero).
pub const OWN_JERK_MARGIN: f64 = 1.05;

/// The shortest ramp of [`RAMP_LENGTHS_S`] from plan time `start_s` whose scaled trajectory
/// keeps every limit of `dynamics`' vehicle, checked every `step_s` seconds, and whose
/// total jerk (`p‴ λ³ + 3 p″ λ λ̇ + p′ λ̈`, what ArduCopter's position controller limits)
/// stays within [`AUTOPILOT_JERK_MPS3`] horizontally and vertically — or, where the plan's
/// own peak over the span the ramp covers is higher, within [`OWN_JERK_MARGIN`] of it.
pub fn shortest_ramp(
    dynamics: &Dynamics,
    trajectory: &dyn Trajectory,
    kind: RampKind,
    start_s: f64,
    step_s: f64,
) -> Result<RampChoice, RampError> {
    let settings = FeasibilitySettings {
        step_s,
        ..Default::default()
    };
    let keeps_limits = |length_s: f64| -> Result<bool, RampError> {
        let ramped = Ramped::new(trajectory, kind, start_s, length_s);
        let (own_h, own_v) = peak_jerk(
            trajectory,
            start_s,
            (start_s + 0.5 * length_s).min(trajectory.duration()),
            step_s,
        );
        let (h, v) = peak_jerk(&ramped, 0.0, length_s, step_s);
        let bound = |own: f64| AUTOPILOT_JERK_MPS3.max(OWN_JERK_MARGIN * own) + 1e-9;
        let smooth = h <= bound(own_h) && v <= bound(own_v);
        Ok(smooth && feasibility::check(dynamics, &ramped, &settings)?.feasible)
    };
    for (i, &length_s) in RAMP_LENGTHS_S.iter().enumerate() {
        if !keeps_limits(length_s)? {
            continue;
        }
        // Between the longest that failed and this one, halve the gap BISECTIONS times
        // (a shorter ramp stops sooner: a stop covers L / 2 s of plan time).
        let mut ok = length_s;
        if i > 0 {
            let mut failed = RAMP_LENGTHS_S[i - 1];
            for _ in 0..BISECTIONS {
                let mid = 0.5 * (failed + ok);
                if keeps_limits(mid)? {
                    ok = mid;
                } else {
                    failed = mid;
                }
            }
        }
        return Ok(RampChoice {
            length_s: ok,
            feasible: true,
        });
    }
    Ok(RampChoice {
        length_s: RAMP_LENGTHS_S[RAMP_LENGTHS_S.len() - 1],
        feasible: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::Vehicle;
    use nalgebra::Vector3;

    #[test]
    fn smoothstep_is_flat_to_the_third_derivative_at_both_ends() {
        for u in [0.0, 1.0] {
            let [s, s1, s2, s3, _] = smoothstep(u);
            assert_eq!(s, u);
            assert_eq!([s1, s2, s3], [0.0, 0.0, 0.0], "u = {u}");
        }
        // Derivatives against central differences.
        let h = 1e-5;
        for u in [0.1, 0.3, 0.5, 0.77] {
            let d = |k: usize| (smoothstep(u + h)[k] - smoothstep(u - h)[k]) / (2.0 * h);
            for k in 0..4 {
                let want = smoothstep(u)[k + 1];
                assert!(
                    (d(k) - want).abs() < 1e-6 * (1.0 + want.abs()),
                    "k {k} u {u}"
                );
            }
            let di = (smoothstep_integral(u + h) - smoothstep_integral(u - h)) / (2.0 * h);
            assert!((di - smoothstep(u)[0]).abs() < 1e-8);
        }
        assert!((smoothstep_integral(1.0) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn a_stop_ramp_covers_half_its_length_and_ends_at_rest() {
        let [tau, l1, l2, l3, l4] = ramp_plan_time(RampKind::Stop, 10.0, 4.0, 4.0);
        assert!((tau - 12.0).abs() < 1e-12);
        assert_eq!([l1, l2, l3, l4], [0.0, 0.0, 0.0, 0.0]);
        // After the end, still at rest.
        assert!((ramp_plan_time(RampKind::Stop, 10.0, 4.0, 9.0)[0] - 12.0).abs() < 1e-12);
        let start = ramp_plan_time(RampKind::Stop, 10.0, 4.0, 0.0);
        assert_eq!(start, [10.0, 1.0, 0.0, 0.0, 0.0]);
        // Resume: from rest to full speed; then plan time runs at 1.
        let r = ramp_plan_time(RampKind::Resume, 12.0, 4.0, 4.0);
        assert!((r[0] - 14.0).abs() < 1e-12 && r[1] == 1.0);
        assert!((ramp_plan_time(RampKind::Resume, 12.0, 4.0, 6.0)[0] - 16.0).abs() < 1e-12);
    }

    /// A uniform circle of radius `r` (m) at speed `v` (m/s), 20 m up, looking at its centre.
    struct Circle {
        r: f64,
        w: f64,
        duration: f64,
    }

    fn circle(r: f64, v: f64, duration: f64) -> Circle {
        Circle {
            r,
            w: v / r,
            duration,
        }
    }

    impl Trajectory for Circle {
        fn duration(&self) -> f64 {
            self.duration
        }
        fn state(&self, t: f64) -> CameraState {
            let (r, w) = (self.r, self.w);
            let t = t.clamp(0.0, self.duration);
            let (s, c) = (w * t).sin_cos();
            let from = [
                Vector3::new(r * c, r * s, 20.0),
                Vector3::new(-r * w * s, r * w * c, 0.0),
                Vector3::new(-r * w * w * c, -r * w * w * s, 0.0),
                Vector3::new(r * w.powi(3) * s, -r * w.powi(3) * c, 0.0),
                Vector3::new(r * w.powi(4) * c, r * w.powi(4) * s, 0.0),
            ];
            let z = Vector3::zeros();
            CameraState {
                t,
                from,
                at: [z, z, z, z, z],
            }
        }
    }

    #[test]
    fn the_ramped_path_is_the_planned_path_and_its_speed_is_scaled() {
        let c = circle(30.0, 8.0, 60.0);
        let ramped = Ramped::new(&c, RampKind::Stop, 5.0, 3.0);
        for k in 0..=30 {
            let t = k as f64 * 0.1;
            let tau = ramp_plan_time(RampKind::Stop, 5.0, 3.0, t);
            let s = ramped.state(t);
            let p = c.state(tau[0]);
            assert!(
                (s.from[0] - p.from[0]).norm() < 1e-12,
                "on the path at t {t}"
            );
            assert!((s.from[1] - p.from[1] * tau[1]).norm() < 1e-9, "v = p'·λ");
            // Speed along the circle: 8 m/s · λ.
            assert!((s.from[1].norm() - 8.0 * tau[1]).abs() < 1e-9);
        }
        // The end of a stop ramp is at rest.
        let end = ramped.state(3.0);
        for k in 1..5 {
            assert!(end.from[k].norm() < 1e-9, "derivative {k}");
        }
    }

    #[test]
    fn the_ramped_derivatives_match_finite_differences() {
        let c = circle(30.0, 8.0, 60.0);
        let ramped = Ramped::new(&c, RampKind::Resume, 2.0, 2.0);
        let h = 1e-4;
        for t in [0.3, 0.9, 1.4] {
            let (a, b, m) = (ramped.state(t - h), ramped.state(t + h), ramped.state(t));
            for k in 0..4 {
                let fd = (b.from[k] - a.from[k]) / (2.0 * h);
                let err = (fd - m.from[k + 1]).norm();
                assert!(
                    err < 1e-5 * (1.0 + m.from[k + 1].norm()),
                    "k {k} t {t}: {err}"
                );
            }
        }
    }

    #[test]
    fn a_fast_circle_needs_a_longer_ramp_than_a_slow_one() {
        let vehicle = Vehicle::preset("iris-plus").unwrap();
        let dynamics = Dynamics::new(&vehicle).unwrap();
        let slow = circle(30.0, 2.0, 60.0);
        let fast = circle(30.0, 9.5, 60.0);
        let a = shortest_ramp(&dynamics, &slow, RampKind::Stop, 10.0, 0.02).unwrap();
        let b = shortest_ramp(&dynamics, &fast, RampKind::Stop, 10.0, 0.02).unwrap();
        assert!(a.feasible && b.feasible, "{a:?} {b:?}");
        assert!(b.length_s > a.length_s, "{a:?} {b:?}");
        // Braking from v along the path peaks at a jerk of v·max|S''|/L² = 7.51 v/L²: from
        // 2 m/s a ramp needs L ≥ sqrt(15.03 / 5) = 1.73 s for ArduPilot's 5 m/s³ (the tilt
        // alone would allow 1 s). 1.5 s fails, 2 s passes; bisected: 1.75 passes, 1.625 and
        // 1.6875 fail.
        assert_eq!(a.length_s, 1.75, "{a:?}");
        // The chosen ramps really keep every limit, and the next shorter ones do not.
        let settings = FeasibilitySettings::default();
        for (traj, choice) in [(&slow, a), (&fast, b)] {
            let ok = Ramped::new(traj, RampKind::Stop, 10.0, choice.length_s);
            assert!(
                feasibility::check(&dynamics, &ok, &settings)
                    .unwrap()
                    .feasible
            );
            // The circles' own jerk (v³/r², under 1 m/s³) is below ArduPilot's: the whole
            // ramped jerk stays within 5 m/s³.
            let (h, _) = peak_jerk(&ok, 0.0, choice.length_s, 0.02);
            assert!(h <= AUTOPILOT_JERK_MPS3, "{h}");
            // A ramp shorter by the last bisection step (1/8 of the gap of the lengths
            // tried around it) breaks a limit or ArduPilot's jerk.
            let i = RAMP_LENGTHS_S
                .iter()
                .position(|&l| l >= choice.length_s)
                .unwrap();
            let step = (RAMP_LENGTHS_S[i] - RAMP_LENGTHS_S[i - 1]) / 8.0;
            let shorter = choice.length_s - step;
            let short = Ramped::new(traj, RampKind::Stop, 10.0, shorter);
            let (h, _) = peak_jerk(&short, 0.0, shorter, 0.02);
            let infeasible = !feasibility::check(&dynamics, &short, &settings)
                .unwrap()
                .feasible;
            assert!(h > AUTOPILOT_JERK_MPS3 || infeasible, "{h}");
        }
    }
}

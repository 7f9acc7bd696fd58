//! The shortest stops a vehicle's limits allow: the yardsticks `flightd demo --stop-at`
//! measures a full stop against.
//!
//! Three bounds, from the weakest to the one a stop on the path can actually reach:
//! - [`shortest_stop_m`]: on a straight line from speed `v`, the acceleration at most `a`
//!   and the jerk at most `j` (jerk −j, −a held, jerk +j);
//! - [`shortest_stop_from_m`]: the same from a state that already accelerates;
//! - [`shortest_stop_along`]: **along the path** from where the stop starts, with the same
//!   limits on the *total* horizontal acceleration (tilt) and the total jerk — on a curve
//!   the centripetal acceleration takes part of the tilt and the centripetal terms add to
//!   the jerk, so a vehicle that stays on its path cannot reach the straight-line bound.
//!
//! Measurement code for the demo, not the flight path: it allocates and takes milliseconds.
//! It shares with the flown stop (`planner_core::path_stop`) only the root-finding of
//! [`interval`]: its rule (full limits, 1 ms steps, the release found by bisection) is its own,
//! so that the yardstick is not the thing it measures.

pub use planner_core::path_stop::PathDerivatives;
use planner_core::path_stop::interval;

/// The shortest distance a vehicle moving at `v` (m/s) needs to stop with its
/// acceleration at most `a` (m/s²) and its jerk at most `j` (m/s³): the jerk-limited
/// time-optimal stop (jerk −j, hold −a, jerk +j; or a triangle when `a` is not reached,
/// `v < a²/j`), m.
pub fn shortest_stop_m(v: f64, a: f64, j: f64) -> f64 {
    if v <= a * a / j {
        v * (v / j).sqrt()
    } else {
        v * v / (2.0 * a) + v * a / (2.0 * j)
    }
}

/// The shortest distance (m) a vehicle moving at `v` (m/s) and accelerating at `a0` (m/s²,
/// along its motion: positive speeding up) needs to stop with its acceleration at most `a`
/// (m/s²) and its jerk at most `j` (m/s³), on a straight line: the jerk at −j until the
/// deceleration reaches its peak `p` ≤ `a`, `−p` held, the jerk at +j to rest. The peak is
/// `a` when the hold is not negative, else bisected so that the hold is zero. With `a0 = 0`
/// it is [`shortest_stop_m`]. A stop that starts while the vehicle accelerates (`a0 > 0`)
/// first swings its acceleration round, `(a0 + p) / j` s, and flies on meanwhile.
pub fn shortest_stop_from_m(v: f64, a0: f64, a: f64, j: f64) -> f64 {
    let a0 = a0.clamp(-a, a);
    // Speed left after the jerk-in (a0 → −p) and the jerk-out (−p → 0) phases, m/s.
    let left = |p: f64| {
        let t1 = (a0 + p) / j;
        v + a0 * t1 - 0.5 * j * t1 * t1 - 0.5 * p * p / j
    };
    let peak = if left(a) >= 0.0 {
        a
    } else {
        // left(p) decreases with p from left(max(−a0, 0)); the peak where it is zero.
        let (mut lo, mut hi) = ((-a0).max(0.0), a);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if left(mid) >= 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    let t1 = (a0 + peak) / j;
    let hold = if peak > 0.0 {
        left(peak).max(0.0) / peak
    } else {
        0.0
    };
    let t3 = peak / j;
    // Distance of each phase from its start speed and acceleration under constant jerk.
    let phase =
        |v: f64, acc: f64, jerk: f64, t: f64| v * t + 0.5 * acc * t * t + jerk * t * t * t / 6.0;
    let v1 = v + a0 * t1 - 0.5 * j * t1 * t1;
    let v2 = v1 - peak * hold;
    (phase(v, a0, -j, t1) + phase(v1, -peak, 0.0, hold) + phase(v2, -peak, j, t3)).max(0.0)
}

/// The limits of [`shortest_stop_along`].
#[derive(Clone, Copy, Debug)]
pub struct StopLimits {
    /// Horizontal acceleration, total (centripetal included), m/s²: g·tan(tilt limit).
    pub accel_xy_mps2: f64,
    /// Jerk, total, horizontally and vertically apart (ArduCopter shapes the two apart), m/s³.
    pub jerk_mps3: f64,
}

/// A stop along the path, from [`shortest_stop_along`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathStop {
    /// Arc length flown from the start to rest, m.
    pub distance_m: f64,
    /// Time to rest, s.
    pub duration_s: f64,
    /// Plan time covered, s.
    pub covered_s: f64,
    /// Time (s) during which no jerk kept the limits (the path's own jerk at that speed
    /// is above them): the jerk that breaks them least was taken, so the bound is, if
    /// anything, short there.
    pub unmet_s: f64,
}

/// Step of the integration, s.
const DT_S: f64 = 1e-3;
/// Longest stop integrated, s.
const MAX_STOP_S: f64 = 30.0;

/// Where the time scale is at one step: plan time τ (s), λ = dτ/dt and λ̇ (1/s).
#[derive(Clone, Copy, Debug)]
struct Scale {
    tau: f64,
    l: f64,
    ld: f64,
}

/// The shortest stop along a path from plan time `tau0` (s), the vehicle moving along it
/// at `lambda0` × the plan's speed there with no change of that scale (λ̇ = 0: the
/// acceleration is the plan's own, `p″λ0²`), keeping `limits` on the total acceleration
/// `p″λ² + p′λ̇` and jerk `p‴λ³ + 3p″λλ̇ + p′λ̈`. `path(τ)` gives the derivatives at τ.
///
/// The time-optimal rule of a jerk-limited stop, applied per step (1 ms): brake with the
/// most negative λ̈ the jerk limit allows until λ̇ reaches the acceleration limit, then
/// follow that limit (as the curvature lets the tangential part grow), and release with
/// the most positive λ̈ from the last step at which the release still ends at rest with
/// λ ≥ 0 (found by bisection over the braking steps). On a straight line this is the
/// jerk-limited stop of [`shortest_stop_m`]; on a curve the greedy rule is compared with
/// other strategies in the tests (no gentler braking is shorter). `None` when the
/// speed or the limits are not positive or the stop does not end within 30 s.
pub fn shortest_stop_along(
    path: impl Fn(f64) -> PathDerivatives,
    tau0: f64,
    lambda0: f64,
    limits: StopLimits,
) -> Option<PathStop> {
    shortest_stop_braking_at(path, tau0, lambda0, limits, HARDEST)
}

/// How hard a stop brakes: the shares of the limits it uses while braking (1, 1: the
/// bound; below: gentler stops, for the tests).
#[derive(Clone, Copy, Debug)]
struct Braking {
    /// Share of the most negative λ̇ the acceleration limit allows.
    accel: f64,
    /// Share of the jerk limit while braking (the release takes all of it).
    jerk: f64,
}

/// The hardest braking: the bound.
const HARDEST: Braking = Braking {
    accel: 1.0,
    jerk: 1.0,
};

/// [`shortest_stop_along`] braking as `braking` says.
fn shortest_stop_braking_at(
    path: impl Fn(f64) -> PathDerivatives,
    tau0: f64,
    lambda0: f64,
    limits: StopLimits,
    braking: Braking,
) -> Option<PathStop> {
    let (profile, unmet) = stop_profile(&path, tau0, lambda0, limits, braking)?;
    let end = profile[profile.len() - 1].0;
    // Whatever λ is left after the release is below one step's change of λ̇: stopped.
    let covered = end.tau - tau0;
    let n = (covered / DT_S).ceil().max(1.0) as usize;
    let distance = (0..n)
        .map(|i| {
            let tau = tau0 + covered * (i as f64 + 0.5) / n as f64;
            path(tau)[0].norm() * covered / n as f64
        })
        .sum();
    Some(PathStop {
        distance_m: distance,
        duration_s: (profile.len() - 1) as f64 * DT_S,
        covered_s: covered,
        unmet_s: unmet,
    })
}

/// The stop of [`shortest_stop_braking_at`] braking as `hard` says, one state per step with the λ̈ (1/s²) held
/// over the step after it, and the time (s) no jerk kept the limits.
fn stop_profile(
    path: &impl Fn(f64) -> PathDerivatives,
    tau0: f64,
    lambda0: f64,
    limits: StopLimits,
    hard: Braking,
) -> Option<(Vec<(Scale, f64)>, f64)> {
    if !(lambda0 > 0.0 && limits.accel_xy_mps2 > 0.0 && limits.jerk_mps3 > 0.0) {
        return None;
    }
    let steps = (MAX_STOP_S / DT_S) as usize;
    let start = Scale {
        tau: tau0,
        l: lambda0,
        ld: 0.0,
    };
    // The braking phase: (state, λ̈ after it, whether that λ̈ kept the jerk limit).
    let mut braking: Vec<(Scale, f64, bool)> = Vec::new();
    let mut s = start;
    while braking.len() < steps && s.l > 0.0 {
        let d = path(s.tau);
        let (lo, hi, met) = lambda_dd_range(&d, s, hard.jerk * limits.jerk_mps3);
        let floor = hard.accel * lowest_lambda_d(&d, s.l, limits.accel_xy_mps2).unwrap_or(f64::MIN);
        let u = ((floor - s.ld) / DT_S).clamp(lo, hi);
        braking.push((s, u, met));
        s = step(s, u);
    }
    braking.push((s, 0.0, true));
    // The release from braking state k: the most positive λ̈ until λ̇ is back to 0 (or λ
    // to 0: too late), each state with its λ̈ and whether it kept the jerk limit.
    let release = |k: usize| {
        let mut out = Vec::new();
        let mut s = braking[k].0;
        while s.ld < 0.0 && s.l > 0.0 && k + out.len() < steps {
            let d = path(s.tau);
            let (_, hi, met) = lambda_dd_range(&d, s, limits.jerk_mps3);
            let u = hi.min(-s.ld / DT_S);
            out.push((s, u, met));
            s = step(s, u);
        }
        out.push((s, 0.0, true));
        out
    };
    let ends_at_rest = |k: usize| release(k).last().is_some_and(|e| e.0.l >= 0.0);
    // The latest braking step whose release still ends with λ ≥ 0.
    let (mut good, mut bad) = (0usize, braking.len() - 1);
    if ends_at_rest(bad) || !ends_at_rest(good) {
        return None;
    }
    while bad - good > 1 {
        let mid = (good + bad) / 2;
        if ends_at_rest(mid) {
            good = mid;
        } else {
            bad = mid;
        }
    }
    let profile: Vec<(Scale, f64, bool)> = braking[..good]
        .iter()
        .copied()
        .chain(release(good))
        .collect();
    let unmet = profile.iter().filter(|p| !p.2).count() as f64 * DT_S;
    Some((profile.iter().map(|p| (p.0, p.1)).collect(), unmet))
}

/// One step of the time scale with λ̈ = `u` (1/s²) held over it.
fn step(s: Scale, u: f64) -> Scale {
    Scale {
        tau: s.tau + s.l * DT_S + 0.5 * s.ld * DT_S * DT_S,
        l: s.l + s.ld * DT_S + 0.5 * u * DT_S * DT_S,
        ld: s.ld + u * DT_S,
    }
}

/// The λ̈ (1/s²) that keep the total jerk `c + p′λ̈` (c = p‴λ³ + 3p″λλ̇) within `jerk`
/// horizontally and vertically: `(lowest, highest, true)`; when none does, the one with
/// the smallest total jerk, twice, and `false`.
fn lambda_dd_range(d: &PathDerivatives, s: Scale, jerk: f64) -> (f64, f64, bool) {
    let [p1, p2, p3] = d;
    let c = p3 * s.l.powi(3) + p2 * (3.0 * s.l * s.ld);
    let xy = interval(
        p1.xy().norm_squared(),
        c.xy().dot(&p1.xy()),
        c.xy().norm_squared(),
        jerk,
    );
    let z = interval(p1.z * p1.z, c.z * p1.z, c.z * c.z, jerk);
    match (xy, z) {
        (Some((a, b)), Some((e, f))) if a.max(e) <= b.min(f) => (a.max(e), b.min(f), true),
        _ => {
            let u = if p1.norm_squared() > 0.0 {
                -c.dot(p1) / p1.norm_squared()
            } else {
                0.0
            };
            (u, u, false)
        }
    }
}

/// The lowest λ̇ (1/s) at which the horizontal acceleration `p″λ² + p′λ̇` stays within
/// `accel` (m/s²), if any.
fn lowest_lambda_d(d: &PathDerivatives, l: f64, accel: f64) -> Option<f64> {
    let [p1, p2, _] = d;
    let own = p2.xy() * (l * l);
    interval(
        p1.xy().norm_squared(),
        own.dot(&p1.xy()),
        own.norm_squared(),
        accel,
    )
    .map(|r| r.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn the_shortest_stop_is_the_jerk_limited_time_optimal_one() {
        // Reaching the acceleration limit: v²/2a + v·a/2j.
        let (v, a, j) = (9.0, 5.0, 5.0);
        let d = shortest_stop_m(v, a, j);
        assert!((d - (8.1 + 4.5)).abs() < 1e-12, "{d}");
        // Integrated the other way: jerk −j for a/j s, −a held, jerk +j for a/j s.
        let dt = 1e-5;
        let (mut vel, mut acc, mut x, mut t) = (v, 0.0f64, 0.0, 0.0);
        let hold = (v - a * a / j) / a;
        let total = v / a + a / j;
        while t < total {
            let jerk = if t < a / j {
                -j
            } else if t < a / j + hold {
                0.0
            } else {
                j
            };
            acc = (acc + jerk * dt).clamp(-a, 0.0);
            x += vel * dt;
            vel += acc * dt;
            t += dt;
        }
        assert!(vel.abs() < 1e-3, "at rest at the end: {vel}");
        assert!((x - d).abs() < 1e-3, "{x} {d}");
        // Too slow to reach it: a triangle, v·sqrt(v/j).
        assert!((shortest_stop_m(1.0, 5.0, 5.0) - 0.2f64.sqrt()).abs() < 1e-12);
        // The two agree where they meet, v = a²/j.
        let v = a * a / j;
        assert!((shortest_stop_m(v, a, j) - (v * v / (2.0 * a) + v * a / (2.0 * j))).abs() < 1e-9);
    }

    /// Stops by integration: the jerk at −j while the stop from the state reached cannot
    /// be finished by a jerk of +j alone, released at +j otherwise (the time-optimal rule
    /// of a jerk-limited stop), the acceleration clamped to [−a, a].
    fn integrated_stop(v: f64, a0: f64, a: f64, j: f64) -> f64 {
        let dt = 1e-5;
        let (mut vel, mut acc, mut x) = (v, a0, 0.0f64);
        while vel > 1e-9 || acc < 0.0 {
            // Speed lost releasing −acc to 0 at +j: acc²/2j (when decelerating).
            let release = if acc < 0.0 {
                acc * acc / (2.0 * j)
            } else {
                0.0
            };
            let jerk = if acc >= 0.0 || vel > release { -j } else { j };
            acc = (acc + jerk * dt).clamp(-a, a);
            x += vel * dt;
            vel += acc * dt;
            if vel < 0.0 {
                break;
            }
        }
        x
    }

    #[test]
    fn the_shortest_stop_from_a_state_matches_an_integration() {
        let (a, j) = (5.66, 5.0);
        for (v, a0) in [
            (9.76, 0.0),
            (7.13, 4.0),
            (9.4, -0.5),
            (2.0, 3.0),
            (4.0, -3.0),
            (1.0, 0.0),
        ] {
            let d = shortest_stop_from_m(v, a0, a, j);
            let x = integrated_stop(v, a0, a, j);
            assert!(
                (d - x).abs() < 2e-3 * (1.0 + x),
                "v {v} a0 {a0}: {d} vs {x}"
            );
        }
        // No acceleration: the bound of shortest_stop_m.
        for v in [1.0, 6.0, 9.76] {
            assert!((shortest_stop_from_m(v, 0.0, a, j) - shortest_stop_m(v, a, j)).abs() < 1e-9);
        }
    }

    const LIMITS: StopLimits = StopLimits {
        accel_xy_mps2: 5.66,
        jerk_mps3: 5.0,
    };

    /// A horizontal line at `v` m/s, heading north-east.
    fn line(v: f64) -> impl Fn(f64) -> PathDerivatives {
        move |_| {
            [
                Vector3::new(v, v, 0.0) / 2f64.sqrt(),
                Vector3::zeros(),
                Vector3::zeros(),
            ]
        }
    }

    /// A horizontal circle of radius `r` m flown at `v` m/s.
    fn circle(r: f64, v: f64) -> impl Fn(f64) -> PathDerivatives {
        move |t| {
            let w = v / r;
            let (s, c) = (w * t).sin_cos();
            [
                Vector3::new(-s, c, 0.0) * (r * w),
                Vector3::new(-c, -s, 0.0) * (r * w * w),
                Vector3::new(s, -c, 0.0) * (r * w * w * w),
            ]
        }
    }

    #[test]
    fn along_a_line_it_is_the_straight_line_bound() {
        for v in [0.8, 3.0, 6.0, 9.76] {
            let stop = shortest_stop_along(line(v), 2.0, 1.0, LIMITS).unwrap();
            let bound = shortest_stop_m(v, LIMITS.accel_xy_mps2, LIMITS.jerk_mps3);
            assert!(
                (stop.distance_m - bound).abs() < 2e-3 * (1.0 + bound),
                "{v}: {stop:?} vs {bound}"
            );
            assert_eq!(stop.unmet_s, 0.0);
            // Half speed on a path twice as fast: the same stop.
            let half = shortest_stop_along(line(2.0 * v), 2.0, 0.5, LIMITS).unwrap();
            assert!((half.distance_m - stop.distance_m).abs() < 1e-3 * (1.0 + bound));
            assert!((half.covered_s - stop.covered_s / 2.0).abs() < 1e-3);
        }
    }

    /// The stop on the circle, integrated in the circle's own terms (arc speed v,
    /// tangential acceleration a_t, tangential jerk u), checked against the limits: the
    /// acceleration (a_t, v²/r) and the jerk (u − v³/r², 3v·a_t/r) — the same limits in
    /// another parameterisation, no λ.
    #[test]
    fn on_a_circle_the_stop_keeps_the_total_limits_and_is_longer_than_on_a_line() {
        for (r, v) in [(30.0, 9.76), (20.5, 9.4), (60.0, 9.0), (10.0, 4.0)] {
            let stop = shortest_stop_along(circle(r, v), 0.0, 1.0, LIMITS).unwrap();
            let bound = shortest_stop_m(v, LIMITS.accel_xy_mps2, LIMITS.jerk_mps3);
            assert!(stop.distance_m > bound, "{r} {v}: {stop:?} {bound}");
            assert_eq!(stop.unmet_s, 0.0, "{r} {v}");
            // λ covered × v is the arc length.
            assert!((stop.covered_s * v - stop.distance_m).abs() < 1e-6 * stop.distance_m);
            // Speed ṡ = λv, tangential acceleration s̈ = λ̇v, its rate s⃛ = λ̈v: the total
            // acceleration (s̈, ṡ²/r) and jerk (s⃛ − ṡ³/r², 3ṡs̈/r) within the limits.
            let (profile, _) = stop_profile(&circle(r, v), 0.0, 1.0, LIMITS, HARDEST).unwrap();
            for (s, u) in &profile {
                let (sd, sdd, sddd) = (s.l * v, s.ld * v, u * v);
                let acc = sdd.hypot(sd * sd / r);
                let jerk = (sddd - sd.powi(3) / (r * r)).hypot(3.0 * sd * sdd / r);
                assert!(
                    acc <= LIMITS.accel_xy_mps2 + 1e-6,
                    "{r} {v}: {acc} at {s:?}"
                );
                assert!(jerk <= LIMITS.jerk_mps3 + 1e-6, "{r} {v}: {jerk} at {s:?}");
            }
            let last = profile[profile.len() - 1].0;
            assert!(
                last.l >= 0.0 && last.l * v < 0.01 && last.ld.abs() < 1e-9,
                "{last:?}"
            );
        }
        // The centripetal terms' share: on the orbit's tighter part far longer.
        let tight = shortest_stop_along(circle(20.5, 9.4), 0.0, 1.0, LIMITS).unwrap();
        let gentle = shortest_stop_along(circle(60.0, 9.4), 0.0, 1.0, LIMITS).unwrap();
        assert!(
            tight.distance_m > 1.1 * gentle.distance_m,
            "{tight:?} {gentle:?}"
        );
    }

    #[test]
    fn on_a_circle_no_gentler_braking_is_shorter() {
        for (r, v) in [(30.0, 9.76), (20.5, 9.4), (60.0, 9.0)] {
            let best = shortest_stop_along(circle(r, v), 0.0, 1.0, LIMITS).unwrap();
            for accel in [0.5, 0.7, 0.8, 0.9, 0.95, 0.98, 1.0] {
                for jerk in [0.6, 0.8, 0.9, 0.95, 1.0] {
                    let gentler = Braking { accel, jerk };
                    let other =
                        shortest_stop_braking_at(circle(r, v), 0.0, 1.0, LIMITS, gentler).unwrap();
                    assert!(
                        other.distance_m >= best.distance_m - 1e-3,
                        "{r} {v} with {gentler:?}: {other:?} shorter than {best:?}"
                    );
                }
            }
        }
    }
}

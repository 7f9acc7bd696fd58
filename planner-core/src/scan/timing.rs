//! The timing of a scan path: distance flown along it against time, `s(t)`, made for the
//! vehicle.
//!
//! A scan path is a grid walk: straight runs joined by corners of 45° to 180°. The look-from
//! spline turns within decimetres at such a corner, so taking it at cruise speed asks for
//! kilonewtons of thrust, and a retime sampled seconds apart cannot slow just the corners.
//! The timing is therefore a speed profile along the path's keyframes:
//!
//! 1. **Speed at each keyframe.** Zero at the ends and wherever the path turns by more than
//!    [`STOP_TURN_RAD`] (the camera stops there); elsewhere the lower cap of the two
//!    segments beside it. A segment's cap is the cruise speed, lowered so that its climb,
//!    descent and horizontal speed stay within [`LIMIT_FRACTION`] of the vehicle's.
//! 2. **Reachable speeds.** A forward and a backward pass lower the keyframe speeds until each
//!    change of speed fits its segment at the profile's acceleration.
//! 3. **Phases.** Each segment is flown as: a ramp from its start speed up to its peak, a
//!    cruise at the peak, a ramp down to its end speed (the peak is the cap, or lower when
//!    the segment is too short). A ramp changes the speed by the degree-9 smoothstep `h(τ)`
//!    ([`smoothstep`]): its derivatives 1–4 vanish at both ends, so `s(t)` is C5 everywhere,
//!    and its peak acceleration is at most the profile's `accel_mps2` (a ramp of Δv lasts
//!    `RAMP_SHAPE · |Δv| / accel_mps2`, at least [`RAMP_MIN_S`], covering the mean of its
//!    end speeds times that).
//!
//! [`SpeedProfile`] holds the result; [`super::scan_trajectory`] flies the path with it,
//! and slows the segments where the vehicle's limits are still broken.

use nalgebra::Vector3;

/// Turns sharper than this (rad, 30°) are taken from rest.
pub const STOP_TURN_RAD: f64 = std::f64::consts::FRAC_PI_6;

/// Fraction of the vehicle's speed limits a segment's cap keeps to.
pub const LIMIT_FRACTION: f64 = 0.85;

/// Peak of the smoothstep's slope, h′(½) = 315/128: a ramp of Δv over T peaks at this ×
/// Δv/T in acceleration.
pub const RAMP_SHAPE: f64 = 315.0 / 128.0;

/// Shortest ramp, s: a small change of speed is spread over this long, which bounds the jerk
/// and snap (they grow as Δv/T² and Δv/T³).
pub const RAMP_MIN_S: f64 = 1.0;

/// The degree-9 smoothstep at `tau` ∈ [0, 1]: `[H, h, h′, h″, h‴]`, where
/// `h(τ) = 126τ⁵ − 420τ⁶ + 540τ⁷ − 315τ⁸ + 70τ⁹` rises from 0 to 1 with derivatives 1–4
/// zero at both ends, and `H = ∫₀^τ h` (so `H(1) = ½`).
pub fn smoothstep(tau: f64) -> [f64; 5] {
    let t = tau.clamp(0.0, 1.0);
    let u = 1.0 - t;
    let (t2, t3, t4, t5, t6) = (t * t, t * t * t, t.powi(4), t.powi(5), t.powi(6));
    let big_h = t6 * (21.0 - 60.0 * t + 67.5 * t2 - 35.0 * t3 + 7.0 * t4);
    let h = t5 * (126.0 - 420.0 * t + 540.0 * t2 - 315.0 * t3 + 70.0 * t4);
    let h1 = 630.0 * t4 * u.powi(4);
    let h2 = 2520.0 * t3 * u.powi(3) * (1.0 - 2.0 * t);
    let h3 = 2520.0 * t2 * u * u * (3.0 * (1.0 - 2.0 * t).powi(2) - 2.0 * t * u);
    [big_h, h, h1, h2, h3]
}

/// One phase of a profile: from time `t0` (s) and distance `s0` (m) at speed `v0` (m/s),
/// for `duration` s, the speed changing by `dv` (m/s) along the smoothstep (0: cruise).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Phase {
    t0: f64,
    duration: f64,
    s0: f64,
    v0: f64,
    dv: f64,
}

/// Distance along a path against time (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct SpeedProfile {
    phases: Vec<Phase>,
    duration_s: f64,
    length_m: f64,
}

/// The turn (rad) of the polyline at each of `points` (0 at the ends).
pub fn turns(points: &[Vector3<f64>]) -> Vec<f64> {
    let mut out = vec![0.0; points.len()];
    for k in 1..points.len().saturating_sub(1) {
        let (a, b) = (points[k] - points[k - 1], points[k + 1] - points[k]);
        let c = a.dot(&b) / (a.norm() * b.norm());
        out[k] = c.clamp(-1.0, 1.0).acos();
    }
    out
}

/// Whether the camera stops at each of `points`: at the ends and where the polyline turns
/// by more than [`STOP_TURN_RAD`]. The one rule for both the speed profile (zero speed
/// there) and the look-from curve (which may turn there without rounding the corner).
pub fn stops(points: &[Vector3<f64>]) -> Vec<bool> {
    let n = points.len();
    turns(points)
        .iter()
        .enumerate()
        .map(|(k, &t)| k == 0 || k + 1 == n || t > STOP_TURN_RAD)
        .collect()
}

/// Highest speed (m/s) along a segment of direction `d` (any length) within `cruise_mps` and
/// [`LIMIT_FRACTION`] of the climb, descent and horizontal speed limits (m/s).
pub fn segment_cap(
    d: &Vector3<f64>,
    cruise_mps: f64,
    climb: f64,
    descent: f64,
    horizontal: f64,
) -> f64 {
    let rise = d.z / d.norm();
    let vertical = if rise > 0.0 {
        climb * LIMIT_FRACTION / rise
    } else if rise < 0.0 {
        descent * LIMIT_FRACTION / -rise
    } else {
        f64::INFINITY
    };
    let level = (1.0 - rise * rise).sqrt();
    let flat = if level > 1e-9 {
        horizontal * LIMIT_FRACTION / level
    } else {
        f64::INFINITY
    };
    cruise_mps.min(vertical).min(flat)
}

/// The largest value in [`lo`, `hi`] for which `fits` holds (to 60 bisections), `fits`
/// holding at `lo` and turning false once above some value.
fn largest_fitting(mut lo: f64, mut hi: f64, fits: impl Fn(f64) -> bool) -> f64 {
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

impl SpeedProfile {
    /// The profile through keyframes at distances `knots_m` (m, strictly increasing from 0):
    /// at rest at keyframe k where `stop[k]` (the first and last are stops whatever is
    /// given), at most `cap_mps[k]` on segment k (m/s, > 0), accelerating at `accel_mps2`
    /// (m/s², > 0). Steps 2 and 3 of the module doc.
    ///
    /// # Panics
    /// When the lengths disagree or a cap or the acceleration is not a finite number > 0
    /// (the scan problem's validation guarantees them).
    pub fn new(knots_m: &[f64], stop: &[bool], cap_mps: &[f64], accel_mps2: f64) -> Self {
        let n = knots_m.len();
        assert!(n >= 2 && stop.len() == n && cap_mps.len() == n - 1);
        // A zero cap would leave a segment without a phase (the camera would jump).
        assert!(
            cap_mps.iter().all(|c| c.is_finite() && *c > 0.0) && accel_mps2 > 0.0,
            "speed caps and the acceleration must be finite and > 0"
        );
        let c = RAMP_SHAPE / accel_mps2;
        let ramp_time = |dv: f64| {
            if dv == 0.0 {
                0.0
            } else {
                (c * dv.abs()).max(RAMP_MIN_S)
            }
        };
        let ramp_len = |a: f64, b: f64| 0.5 * (a + b) * ramp_time(b - a);
        // The highest speed in [from, to] whose ramp from `from` fits in `l` m (`from` if
        // none does: keeping the speed needs no ramp).
        let reachable = |from: f64, to: f64, l: f64| {
            if to <= from || ramp_len(from, to) <= l {
                return to.max(0.0);
            }
            largest_fitting(from, to, |v| ramp_len(from, v) <= l)
        };
        let len: Vec<f64> = knots_m.windows(2).map(|w| w[1] - w[0]).collect();
        let mut v: Vec<f64> = (0..n)
            .map(|k| {
                if k == 0 || k + 1 == n || stop[k] {
                    0.0
                } else {
                    cap_mps[k - 1].min(cap_mps[k])
                }
            })
            .collect();
        for k in 1..n {
            v[k] = reachable(v[k - 1], v[k], len[k - 1]);
        }
        for k in (0..n - 1).rev() {
            v[k] = reachable(v[k + 1], v[k], len[k]);
        }
        let mut phases = Vec::with_capacity(3 * n);
        let (mut t, mut s) = (0.0, knots_m[0]);
        let push =
            |phases: &mut Vec<Phase>, v0: f64, v1: f64, dist: f64, t: &mut f64, s: &mut f64| {
                let duration = if v1 != v0 {
                    ramp_time(v1 - v0)
                } else if v0 > 0.0 {
                    dist / v0
                } else {
                    0.0
                };
                if duration > 0.0 {
                    phases.push(Phase {
                        t0: *t,
                        duration,
                        s0: *s,
                        v0,
                        dv: v1 - v0,
                    });
                    *t += duration;
                    *s += dist;
                }
            };
        for k in 0..n - 1 {
            let (va, vb, l) = (v[k], v[k + 1], len[k]);
            // The highest peak whose two ramps fit the segment.
            let fits = |p: f64| ramp_len(va, p) + ramp_len(p, vb) <= l;
            let floor = va.max(vb);
            let top = cap_mps[k].max(floor);
            let peak = if fits(top) {
                top
            } else {
                largest_fitting(floor, top, fits)
            };
            let up = ramp_len(va, peak);
            let down = ramp_len(peak, vb);
            let cruise = (l - up - down).max(0.0);
            push(&mut phases, va, peak, up, &mut t, &mut s);
            push(&mut phases, peak, peak, cruise, &mut t, &mut s);
            push(&mut phases, peak, vb, down, &mut t, &mut s);
            // Land exactly on the keyframe (the ramps' rounding is below 1e-9 m).
            s = knots_m[k + 1];
        }
        SpeedProfile {
            phases,
            duration_s: t,
            length_m: knots_m[n - 1],
        }
    }

    /// Total time, s.
    pub fn duration(&self) -> f64 {
        self.duration_s
    }

    /// Distance (m) and its time derivatives 1..=4 at `t` (s), clamped to the profile.
    pub fn eval(&self, t: f64) -> [f64; 5] {
        let t = t.clamp(0.0, self.duration_s);
        let i = self.phases.partition_point(|p| p.t0 <= t).saturating_sub(1);
        let Some(p) = self.phases.get(i) else {
            return [self.length_m, 0.0, 0.0, 0.0, 0.0];
        };
        let dt = (t - p.t0).min(p.duration);
        if p.dv == 0.0 {
            return [p.s0 + p.v0 * dt, p.v0, 0.0, 0.0, 0.0];
        }
        let big_t = p.duration;
        let h = smoothstep(dt / big_t);
        [
            p.s0 + p.v0 * dt + p.dv * big_t * h[0],
            p.v0 + p.dv * h[1],
            p.dv * h[2] / big_t,
            p.dv * h[3] / (big_t * big_t),
            p.dv * h[4] / (big_t * big_t * big_t),
        ]
    }

    /// Time (s) at which distance `s_m` is reached (the first such time; 0 before the start,
    /// the duration past the end).
    pub fn time_at(&self, s_m: f64) -> f64 {
        if s_m <= 0.0 {
            return 0.0;
        }
        if s_m >= self.length_m {
            return self.duration_s;
        }
        let (mut lo, mut hi) = (0.0, self.duration_s);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.eval(mid)[0] < s_m {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    #[test]
    fn smoothstep_derivatives_match_finite_differences_and_vanish_at_the_ends() {
        let e = 1e-6;
        for k in 1..20 {
            let t = k as f64 / 20.0;
            let (a, b) = (smoothstep(t - e), smoothstep(t + e));
            let s = smoothstep(t);
            for d in 0..4 {
                let fd = (b[d] - a[d]) / (2.0 * e);
                assert!(
                    (fd - s[d + 1]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "t {t} d {d}: {fd} vs {}",
                    s[d + 1]
                );
            }
        }
        assert_eq!(smoothstep(0.0), [0.0; 5]);
        let one = smoothstep(1.0);
        assert!((one[0] - 0.5).abs() < 1e-12 && (one[1] - 1.0).abs() < 1e-12);
        assert!(one[2..].iter().all(|x| x.abs() < 1e-9));
        assert!((smoothstep(0.5)[2] - RAMP_SHAPE).abs() < 1e-12);
    }

    #[test]
    fn a_long_straight_run_cruises_between_two_ramps() {
        // 100 m at 2 m/s, 1 m/s²: ramps of 2·2.46 s covering 4.92 m each, cruise 90.16 m.
        let p = SpeedProfile::new(&[0.0, 100.0], &[true, true], &[2.0], 1.0);
        let ramp = RAMP_SHAPE * 2.0;
        let cruise = (100.0 - 2.0 * ramp) / 2.0;
        assert!(
            (p.duration() - (2.0 * ramp + cruise)).abs() < 1e-9,
            "{}",
            p.duration()
        );
        assert!((p.eval(p.duration())[0] - 100.0).abs() < 1e-9);
        assert_eq!(p.eval(0.0)[1], 0.0);
        let mid = p.eval(p.duration() / 2.0);
        assert!((mid[1] - 2.0).abs() < 1e-12 && mid[2] == 0.0);
        // The acceleration peaks at the profile's.
        let peak = (0..=1000)
            .map(|k| p.eval(k as f64 * p.duration() / 1000.0)[2].abs())
            .fold(0.0, f64::max);
        assert!((peak - 1.0).abs() < 1e-3, "{peak}");
    }

    #[test]
    fn the_profile_is_continuous_in_all_four_derivatives() {
        // Short and long segments, a stop in the middle, different caps.
        let p = SpeedProfile::new(
            &[0.0, 0.7, 4.0, 9.0, 9.5, 20.0],
            &[true, false, true, false, false, true],
            &[2.0, 1.5, 2.0, 1.0, 2.5],
            1.3,
        );
        let (e, mut t) = (1e-7, 0.0);
        let step = p.duration() / 4000.0;
        while t + step < p.duration() {
            let (a, b) = (p.eval(t), p.eval(t + e));
            for d in 0..5 {
                assert!(
                    (a[d] - b[d]).abs() < 1e-4,
                    "t {t} derivative {d}: {} vs {}",
                    a[d],
                    b[d]
                );
            }
            assert!(a[1] >= -1e-12, "never backwards");
            t += step;
        }
        for (k, s) in [0.7, 4.0, 9.0, 9.5].iter().enumerate() {
            let tk = p.time_at(*s);
            assert!((p.eval(tk)[0] - s).abs() < 1e-6, "keyframe {k}");
        }
        assert!(p.eval(p.time_at(4.0))[1].abs() < 1e-6, "stops at the stop");
    }

    #[test]
    fn climbs_and_descents_are_capped_by_the_vertical_limits() {
        let up = segment_cap(&v(0.0, 0.0, 3.0), 5.0, 2.5, 2.0, 10.0);
        assert!((up - 2.5 * LIMIT_FRACTION).abs() < 1e-12);
        let down45 = segment_cap(&v(1.0, 0.0, -1.0), 5.0, 2.5, 2.0, 10.0);
        assert!((down45 * 0.5f64.sqrt() - 2.0 * LIMIT_FRACTION).abs() < 1e-12);
        assert_eq!(segment_cap(&v(1.0, 0.0, 0.0), 2.0, 2.5, 2.0, 10.0), 2.0);
    }

    #[test]
    fn turns_are_the_angles_between_segments() {
        let t = turns(&[
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(1.0, 1.0, 0.0),
            v(2.0, 2.0, 0.0),
        ]);
        assert!((t[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((t[2] - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert_eq!((t[0], t[3]), (0.0, 0.0));
    }
}

//! The stop that follows the path's limits: the jerk-limited stop of the time scale λ,
//! decided step by step from the path's curvature instead of a fixed shape.
//!
//! A stop ramp of fixed shape (`time_scale::RampShape`) holds one λ̇ plateau and one λ̈ for
//! the whole stop, chosen so that its worst sample keeps the limits. On a curve that worst
//! sample is at the start: the centripetal acceleration `p″λ²` takes most of the tilt while
//! λ is near 1, and the centripetal jerk `3p″λλ̇` most of the jerk. As λ falls both shrink,
//! and a stop that follows them can brake harder — on the tight part of the example orbit
//! (9.4 m/s on 20.5 m) the time-optimal stop is ~40 % shorter than the best S-curve.
//!
//! [`PathStop`] is that stop, integrated in fixed steps of [`PATH_STOP_STEP_S`] from its
//! start so that it is a function of its start alone (the planner checks it from the same
//! starts the follower can fly it from), with λ̈ held over each step:
//!
//! - **braking**: the most negative λ̈ that keeps the total jerk `p‴λ³ + 3p″λλ̇ + p′λ̈`
//!   within `jerk` (or [`OWN_SHARE`] × the plan's own `p‴λ³` where higher) horizontally and
//!   vertically, until λ̇ reaches the lowest value that keeps the total acceleration
//!   `p″λ² + p′λ̇` within `accel_xy` horizontally and `accel_z` vertically (or the plan's
//!   own part likewise), then following that value as it moves; λ̇ never above 0 (λ never
//!   above where it started);
//! - **release**: from the step at which landing on rest takes [`RELEASE_SHARE`] of the
//!   largest λ̈ the jerk limit allows (never while that is not positive), the landing that
//!   brings the speed along the path and its rate to 0 together at a constant jerk along
//!   the path (the time-optimal switching rule of a jerk-limited stop, in the path's own
//!   terms, so that the plan's own braking or speeding up is landed too; with room left
//!   for the limit's change during the release), its last step bringing λ and λ̇ to 0
//!   together — or at once when another step of braking would take λ through 0, or past
//!   [`MAX_PATH_STOP_S`].
//!
//! Continuous λ and λ̇ (so velocity and acceleration), λ̈ stepping between steps (as
//! ArduCopter's own jerk-limited shaping steps its jerk, `shape_accel_xy`). No allocation.

use nalgebra::Vector3;

/// The path's derivatives with respect to plan time at one plan time: `[p′, p″, p‴]`
/// (m/s, m/s², m/s³).
pub type PathDerivatives = [Vector3<f64>; 3];

/// Step of the integration, s: λ̈ is held over each.
pub const PATH_STOP_STEP_S: f64 = 2e-3;

/// Share of the largest jerk along the path the jerk limit allows at which the release
/// starts: the rest is room for that limit to change while the release lands at the
/// constant jerk along the path it started with.
pub const RELEASE_SHARE: f64 = 0.9;

/// Share of the jerk limit below which the release does not take what the limit allows
/// for its capacity: it is due at the latest when it needs this share of the limit along
/// the path ([`PathStop`]'s release rule).
pub const RELEASE_FLOOR: f64 = 0.5;

/// Longest stop integrated, s: past it the stop releases at once (a stop this long means
/// the limits leave almost no room to brake; the planner never takes such a stop).
pub const MAX_PATH_STOP_S: f64 = 30.0;

/// Largest |λ̈| a step takes, 1/s²: where the path barely moves (`p′` ≈ 0) the jerk bounds
/// nothing, and λ̈ is held to this instead of ±∞ (a full stop from λ = 1 in 2 × 0.1 s).
pub const MAX_LAMBDA_DD: f64 = 100.0;

/// The limits a [`PathStop`] keeps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathStopLimits {
    /// Total horizontal acceleration (centripetal included), m/s².
    pub accel_xy_mps2: f64,
    /// Total vertical acceleration, m/s².
    pub accel_z_mps2: f64,
    /// Total jerk, horizontally and vertically apart, m/s³.
    pub jerk_mps3: f64,
}

/// A stop of the time scale along a path, from plan time `tau0` (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathStop {
    limits: PathStopLimits,
    tau0: f64,
    /// Steps done.
    steps: u32,
    /// Plan time, λ and λ̇ at the start of the current step.
    tau: f64,
    l: f64,
    ld: f64,
    /// λ̈ over the current step, 1/s².
    u: f64,
    releasing: bool,
    /// Time into the stop (s) of rest, once the current step reaches it.
    rest_s: Option<f64>,
}

impl PathStop {
    /// The stop from plan time `tau0` (s) at time scale `lambda0` changing at `rate0` (1/s),
    /// the path's derivatives at `tau0` being `d`. From `rate0 > 0` λ̇ is first turned round
    /// at the jerk limit (λ rises above `lambda0` meanwhile); the follower starts it from
    /// full speed, λ = 1, λ̇ = 0.
    pub fn new(
        tau0: f64,
        lambda0: f64,
        rate0: f64,
        limits: PathStopLimits,
        d: &PathDerivatives,
    ) -> PathStop {
        let mut stop = PathStop {
            limits,
            tau0,
            steps: 0,
            tau: tau0,
            l: lambda0.max(0.0),
            ld: rate0,
            u: 0.0,
            releasing: false,
            rest_s: None,
        };
        stop.decide(d);
        stop
    }

    /// Integrates whole steps up to `t` s into the stop (or to rest), `path` giving the
    /// derivatives at a plan time. At most `t / PATH_STOP_STEP_S` steps; no allocation.
    pub fn advance(&mut self, t: f64, path: impl Fn(f64) -> PathDerivatives) {
        while self.rest_s.is_none() && f64::from(self.steps + 1) * PATH_STOP_STEP_S <= t {
            let [tau, l, ld] = self.after(PATH_STOP_STEP_S);
            (self.tau, self.l, self.ld) = (tau, l, ld);
            self.steps += 1;
            self.decide(&path(self.tau));
        }
    }

    /// `[plan time covered (s), λ, λ̇ (1/s), λ̈ (1/s²)]` at `t` s into the stop, within the
    /// step reached by [`PathStop::advance`] (clamped to it); at rest past the end.
    pub fn at(&self, t: f64) -> [f64; 4] {
        let start = self.step_start_s();
        let end = self.rest_s.unwrap_or(start + PATH_STOP_STEP_S);
        let h = (t.min(end) - start).max(0.0);
        let [tau, l, ld] = self.after(h);
        if self.rest_s.is_some_and(|r| t >= r) {
            return [tau - self.tau0, 0.0, 0.0, 0.0];
        }
        [tau - self.tau0, l, ld, self.u]
    }

    /// Time into the stop (s) at which it is at rest, once the step reached contains it.
    pub fn rest_s(&self) -> Option<f64> {
        self.rest_s
    }

    /// Plan time the stop started at, s.
    pub fn start_tau(&self) -> f64 {
        self.tau0
    }

    /// Time into the stop (s) at the start of the current step.
    fn step_start_s(&self) -> f64 {
        f64::from(self.steps) * PATH_STOP_STEP_S
    }

    /// `[τ, λ, λ̇]` `h` s into the current step (λ̈ = u held).
    fn after(&self, h: f64) -> [f64; 3] {
        let (l, ld, u) = (self.l, self.ld, self.u);
        [
            self.tau + l * h + 0.5 * ld * h * h + u * h * h * h / 6.0,
            l + ld * h + 0.5 * u * h * h,
            ld + u * h,
        ]
    }

    /// λ̈ for the step starting now (the derivatives here are `d`), and whether the stop
    /// rests within it.
    fn decide(&mut self, d: &PathDerivatives) {
        let start = self.step_start_s();
        if self.l <= 1e-12 && self.ld >= 0.0 {
            self.u = 0.0;
            self.rest_s = Some(start);
            return;
        }
        let (lo, hi) = lambda_dd_range(d, self.l, self.ld, self.limits.jerk_mps3);
        let landing = landing(d, self.l, self.ld, hi, self.limits.jerk_mps3);
        // Forced: one more step of braking would take λ through 0, or the stop is too long.
        let forced = self.l + self.ld * PATH_STOP_STEP_S <= 0.0 || start >= MAX_PATH_STOP_S;
        let release = landing.is_some_and(|(due, _)| due) || forced;
        if !self.releasing && self.ld < 0.0 && release {
            self.releasing = true;
        }
        if self.releasing {
            if self.ld < 0.0 {
                let h = PATH_STOP_STEP_S;
                // The last step lands λ itself: λ and λ̇ reach 0 together at constant
                // λ̈ = λ̇²/2λ, after 2λ/(−λ̇) s (near rest the two landings agree).
                let left = 2.0 * self.l / -self.ld;
                if left <= h {
                    self.u = lambda_landing(self.l, self.ld);
                    self.rest_s = Some(start + left);
                    return;
                }
                // Within the step λ stays ≥ 0 and λ̇ ≤ 0 (where the plan's own braking would
                // land the speed sooner than λ, λ̇ would turn positive: it stops at 0 and the
                // stop brakes again at its next step). The bounds are ordered: left > h.
                let (most_negative, most) = (-2.0 * (self.l + self.ld * h) / (h * h), -self.ld / h);
                match landing {
                    Some((_, u)) => {
                        self.u = u.max(most_negative).min(most);
                        return;
                    }
                    None if forced => {
                        self.u = lambda_landing(self.l, self.ld);
                        return;
                    }
                    None => {}
                }
            }
            // λ̇ turned, or the speed along the path no longer falls: brake again.
            self.releasing = false;
        }
        let floor = lowest_rate(d, self.l, &self.limits);
        let u = ((floor - self.ld) / PATH_STOP_STEP_S).clamp(lo, hi);
        // Never λ̇ > 0 while braking: from λ̇ ≤ 0 never faster than where it started, from
        // λ̇ > 0 turned round at the jerk limit.
        self.u = if self.ld + u * PATH_STOP_STEP_S > 0.0 {
            (-self.ld / PATH_STOP_STEP_S).max(lo)
        } else {
            u
        };
    }
}

/// Speed along the path (m/s) below which the path stop lands λ itself instead of the
/// speed along the path: the path barely moves there, its direction means little, and the
/// landing's λ̈ (divided by that speed) would swing at its bounds.
pub const LANDING_MIN_SPEED_MPS: f64 = 0.05;

/// The landing on rest from λ, λ̇ where the path's derivatives are `d`, `hi` being the
/// largest λ̈ (1/s²) the jerk limit `jerk` (m/s³) allows: (whether it is due, its λ̈).
///
/// It lands the speed along the path ṡ = |p′|λ and its rate s̈ = (p″·T)λ² + |p′|λ̇
/// (T = p′/|p′|) together at the constant s⃛ = s̈²/2ṡ — the time-optimal switching rule of
/// a jerk-limited stop in the path's own terms — and s⃛ = (p‴·T + |p″ × T|²/|p′|)λ³ +
/// 3(p″·T)λλ̇ + |p′|λ̈ gives its λ̈. It is due when that s⃛ reaches [`RELEASE_SHARE`] of
/// the largest the jerk limit allows (at λ̈ = `hi`), or of [`RELEASE_FLOOR`] × `jerk` where
/// the plan's own jerk or the centripetal terms take more of it for the moment: a landing
/// started at about no jerk would creep on for a minute instead of stopping (it may then
/// ask a little more jerk than allowed; the planner's check sees it).
///
/// Where the plan itself brakes or speeds up (p″·T ≠ 0, p‴ ≠ 0) a landing of λ alone
/// (λ̈ = λ̇²/2λ, λ and λ̇ to 0 together) lands the wrong motion: the plan's own jerk adds
/// to its λ̈'s (the example scan slowing from 2 to 1.5 m/s at 30 s: 5.9 m/s³ where the
/// check allows 4.8). Where
/// the path barely moves (below [`LANDING_MIN_SPEED_MPS`]) it is that landing of λ, due
/// at [`RELEASE_SHARE`] of `hi` or of [`MAX_LAMBDA_DD`]. `None` while λ̇ ≥ 0 or the speed
/// along the path is not falling: no landing starts there.
fn landing(d: &PathDerivatives, l: f64, ld: f64, hi: f64, jerk: f64) -> Option<(bool, f64)> {
    if l <= 0.0 || ld >= 0.0 {
        return None;
    }
    let [p1, p2, p3] = d;
    let v = p1.norm();
    if v < LANDING_MIN_SPEED_MPS {
        let u = lambda_landing(l, ld);
        return Some((
            u >= RELEASE_SHARE * hi.max(RELEASE_FLOOR * MAX_LAMBDA_DD),
            u,
        ));
    }
    let t = p1 / v;
    let a_t = p2.dot(&t);
    let across = (p2.norm_squared() - a_t * a_t).max(0.0);
    let (sd, sdd) = (v * l, a_t * l * l + v * ld);
    if sdd >= 0.0 {
        return None;
    }
    let needed = sdd * sdd / (2.0 * sd);
    // s⃛ = own + |p′|λ̈.
    let own = (p3.dot(&t) + across / v) * (l * l * l) + 3.0 * a_t * l * ld;
    let most = own + v * hi;
    let due = needed >= RELEASE_SHARE * most.max(RELEASE_FLOOR * jerk);
    Some((
        due,
        ((needed - own) / v).clamp(-MAX_LAMBDA_DD, MAX_LAMBDA_DD),
    ))
}

/// The λ̈ (1/s²) that brings λ and λ̇ to 0 together at a constant λ̈: λ̇²/2λ.
fn lambda_landing(l: f64, ld: f64) -> f64 {
    if l > 0.0 { ld * ld / (2.0 * l) } else { 0.0 }
}

/// How far above its own part (`p‴λ³` for the jerk, `p″λ²` for the acceleration) a stop
/// may take the total where that part alone is above the limit (a factor; the planner's
/// check allows 1.05 × the plan's own peak): without it a plan whose own jerk or
/// acceleration is above the limits could not be braked at all.
pub const OWN_SHARE: f64 = 1.03;

/// The λ̈ (1/s²) that keep the total jerk `c + p′λ̈` (c = p‴λ³ + 3p″λλ̇) within `jerk`
/// — or within [`OWN_SHARE`] × the plan's own part `p‴λ³` where that is higher, as the
/// planner's check allows — horizontally and vertically, as (lowest, highest), both within
/// ±[`MAX_LAMBDA_DD`]; when none does, the one of the smallest total jerk, twice.
fn lambda_dd_range(d: &PathDerivatives, l: f64, ld: f64, jerk: f64) -> (f64, f64) {
    let [p1, p2, p3] = d;
    let own = p3 * (l * l * l);
    let c = own + p2 * (3.0 * l * ld);
    let xy = interval(
        p1.xy().norm_squared(),
        c.xy().dot(&p1.xy()),
        c.xy().norm_squared(),
        jerk.max(OWN_SHARE * own.xy().norm()),
    );
    let z = interval(
        p1.z * p1.z,
        c.z * p1.z,
        c.z * c.z,
        jerk.max(OWN_SHARE * own.z.abs()),
    );
    let m = MAX_LAMBDA_DD;
    match (xy, z) {
        (Some((a, b)), Some((e, f))) if a.max(e) <= b.min(f) => {
            (a.max(e).clamp(-m, m), b.min(f).clamp(-m, m))
        }
        _ => {
            let u = if p1.norm_squared() > 1e-12 {
                (-c.dot(p1) / p1.norm_squared()).clamp(-m, m)
            } else {
                0.0
            };
            (u, u)
        }
    }
}

/// The lowest λ̇ (1/s) at which the acceleration `p″λ² + p′λ̇` stays within the limits
/// (or [`OWN_SHARE`] × the plan's own part `p″λ²` where that is higher) horizontally and
/// vertically. A limit that λ̇ does not move (the path does not move that way) bounds nothing: −∞ when
/// neither bounds it, and the stop brakes at its jerk limit.
fn lowest_rate(d: &PathDerivatives, l: f64, limits: &PathStopLimits) -> f64 {
    let [p1, p2, _] = d;
    let own = p2 * (l * l);
    let xy = interval(
        p1.xy().norm_squared(),
        own.xy().dot(&p1.xy()),
        own.xy().norm_squared(),
        limits.accel_xy_mps2,
    );
    let z = interval(
        p1.z * p1.z,
        own.z * p1.z,
        own.z * own.z,
        limits.accel_z_mps2,
    );
    [xy, z]
        .into_iter()
        .flatten()
        .map(|r| r.0)
        .filter(|r| r.is_finite())
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The x with |c + x·p| ≤ `bound`, given |p|² = `pp`, c·p = `cp`, |c|² = `cc`: between the
/// roots of pp·x² + 2cp·x + cc − bound². All x (±∞) when p vanishes and |c| ≤ bound;
/// `None` when no x keeps it.
pub fn interval(pp: f64, cp: f64, cc: f64, bound: f64) -> Option<(f64, f64)> {
    let rest = cc - bound * bound;
    if pp < 1e-12 {
        return (rest <= 0.0).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let disc = cp * cp - pp * rest;
    if disc < 0.0 {
        return None;
    }
    let r = disc.sqrt();
    Some(((-cp - r) / pp, (-cp + r) / pp))
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: PathStopLimits = PathStopLimits {
        accel_xy_mps2: 5.0,
        accel_z_mps2: 2.0,
        jerk_mps3: 4.5,
    };

    /// A horizontal line at `v` m/s.
    fn line(v: f64) -> impl Fn(f64) -> PathDerivatives {
        move |_| {
            [
                Vector3::new(v, 0.0, 0.0),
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

    /// Flies the stop to rest sampling every 1 ms: (time of rest, samples of
    /// `[t, covered, λ, λ̇, λ̈]`).
    fn fly(path: impl Fn(f64) -> PathDerivatives, tau0: f64) -> (f64, Vec<[f64; 5]>) {
        let mut stop = PathStop::new(tau0, 1.0, 0.0, LIMITS, &path(tau0));
        let mut out = Vec::new();
        for k in 0..=40_000 {
            let t = k as f64 * 1e-3;
            stop.advance(t, &path);
            let [c, l, ld, ldd] = stop.at(t);
            out.push([t, c, l, ld, ldd]);
            if let Some(r) = stop.rest_s().filter(|&r| t >= r) {
                return (r, out);
            }
        }
        panic!("no rest in 40 s");
    }

    #[test]
    fn on_a_line_it_is_the_jerk_limited_time_optimal_stop() {
        let (a, j) = (LIMITS.accel_xy_mps2, LIMITS.jerk_mps3);
        for v in [2.0, 5.0, 9.8] {
            let (rest, samples) = fly(line(v), 3.0);
            let distance = samples[samples.len() - 1][1] * v;
            // v²/2a + va/2j when the plateau is reached, v·sqrt(v/j) otherwise.
            let best = if v > a * a / j {
                v * v / (2.0 * a) + v * a / (2.0 * j)
            } else {
                v * (v / j).sqrt()
            };
            // The release starts at 90 % of the jerk: a little longer than the optimum.
            assert!(distance >= best - 1e-6, "{v}: {distance} < {best}");
            assert!(distance <= 1.04 * best, "{v}: {distance} vs {best}");
            for s in &samples {
                assert!(
                    s[3] * v >= -a - 1e-6,
                    "{v}: decel {} at {}",
                    -s[3] * v,
                    s[0]
                );
                assert!(
                    (s[4] * v).abs() <= j + 1e-6,
                    "{v}: jerk {} at {}",
                    s[4] * v,
                    s[0]
                );
                assert!(s[2] >= -1e-12 && s[2] <= 1.0 + 1e-12);
            }
            assert!(rest > 0.0);
        }
    }

    /// λ and λ̇ are continuous (finite differences of the samples agree with λ̇ and λ̈), the
    /// stop keeps the total acceleration and jerk on a circle (in the circle's own terms:
    /// speed ṡ = λv, acceleration (s̈, ṡ²/r), jerk (s⃛ − ṡ³/r², 3ṡs̈/r)), and ends at rest.
    #[test]
    fn on_a_circle_it_keeps_the_total_limits_and_is_continuous() {
        for (r, v) in [(20.5, 9.4), (30.0, 9.76), (60.0, 6.0)] {
            let (_, samples) = fly(circle(r, v), 0.0);
            for w in samples.windows(2) {
                let ([t0, c0, l0, ld0, _], [t1, c1, l1, ld1, _]) = (w[0], w[1]);
                let h = t1 - t0;
                assert!(
                    ((c1 - c0) / h - 0.5 * (l0 + l1)).abs() < 1e-3,
                    "{r} {v} at {t0}"
                );
                assert!(
                    ((l1 - l0) / h - 0.5 * (ld0 + ld1)).abs() < 1e-3,
                    "{r} {v} at {t0}"
                );
            }
            for &[t, _, l, ld, ldd] in &samples[..samples.len() - 1] {
                let (sd, sdd, sddd) = (l * v, ld * v, ldd * v);
                let acc = sdd.hypot(sd * sd / r);
                let jerk = (sddd - sd.powi(3) / (r * r)).hypot(3.0 * sd * sdd / r);
                assert!(acc <= LIMITS.accel_xy_mps2 + 0.02, "{r} {v}: {acc} at {t}");
                // The landing holds its λ̈ while the limit moves a little: within the share
                // left for it.
                assert!(jerk <= LIMITS.jerk_mps3 * 1.02, "{r} {v}: {jerk} at {t}");
            }
            let last = samples[samples.len() - 1];
            assert_eq!((last[2], last[3], last[4]), (0.0, 0.0, 0.0));
        }
    }

    #[test]
    fn it_brakes_harder_as_the_centripetal_part_falls() {
        // On the tight circle λ̇'s floor falls as λ does: the braking is not a plateau.
        let (r, v) = (20.5, 9.4);
        let (_, samples) = fly(circle(r, v), 0.0);
        let decel_at = |lambda: f64| {
            samples
                .iter()
                .find(|s| s[2] <= lambda)
                .map(|s| -s[3] * v)
                .unwrap()
        };
        assert!(
            decel_at(0.5) > 1.2 * decel_at(0.9),
            "{} {}",
            decel_at(0.5),
            decel_at(0.9)
        );
    }

    #[test]
    fn it_is_a_function_of_its_start_whatever_the_caller_steps() {
        let path = circle(30.0, 9.76);
        let mut coarse = PathStop::new(1.0, 1.0, 0.0, LIMITS, &path(1.0));
        let mut fine = coarse;
        for k in 0..=300 {
            let t = k as f64 * 0.02 + 0.0037;
            for i in 0..20 {
                fine.advance(t - 0.02 + i as f64 * 1e-3, &path);
            }
            fine.advance(t, &path);
            coarse.advance(t, &path);
            assert_eq!(coarse.at(t), fine.at(t), "at {t}");
        }
        assert!(coarse.rest_s().is_some());
    }

    #[test]
    fn a_climb_brakes_within_the_vertical_limit() {
        let climb = |_: f64| {
            [
                Vector3::new(0.0, 0.0, 3.0),
                Vector3::zeros(),
                Vector3::zeros(),
            ]
        };
        let (_, samples) = fly(climb, 0.0);
        let peak = samples.iter().map(|s| -s[3] * 3.0).fold(0.0, f64::max);
        assert!((peak - LIMITS.accel_z_mps2).abs() < 0.01, "{peak}");
    }

    /// Time into the stop at which λ first falls below `lambda`, s.
    fn below(samples: &[[f64; 5]], lambda: f64) -> f64 {
        samples
            .iter()
            .find(|s| s[2] < lambda)
            .map_or(f64::INFINITY, |s| s[0])
    }

    /// Plans whose own jerk is above the limit (5 and 8 m/s³ against the 4.5 allowed), along
    /// the motion and against it: the stop brakes at once, never runs faster than the plan,
    /// and rests soon. (Before the release needed a positive λ̈, a plan coming to rest at
    /// 5 m/s³ "released" at its first step and crept on at 98 % of its speed for a minute.)
    #[test]
    fn a_plan_whose_own_jerk_is_above_the_limit_is_stopped_soon_and_never_outrun() {
        // Coming to rest at 5 m/s³: 0.6 s of plan left, then at rest.
        let left = 0.6;
        let to_rest = move |t: f64| {
            let r = (left - t).max(0.0);
            [
                Vector3::new(2.5 * r * r, 0.0, 0.0),
                Vector3::new(-5.0 * r, 0.0, 0.0),
                Vector3::new(if r > 0.0 { 5.0 } else { 0.0 }, 0.0, 0.0),
            ]
        };
        // Speeding up at 5 m/s³ from 3 m/s (the jerk along the motion).
        let speeding_up = |t: f64| {
            [
                Vector3::new(3.0 + 2.5 * t * t, 0.0, 0.0),
                Vector3::new(5.0 * t, 0.0, 0.0),
                Vector3::new(5.0, 0.0, 0.0),
            ]
        };
        // The speed swinging 6 ± 0.5 m/s at 0.64 Hz: accelerating at 2 m/s², that falling at
        // up to 8 m/s³ (the jerk against the motion).
        let easing_off = |t: f64| {
            let (s, c) = (4.0 * t).sin_cos();
            [
                Vector3::new(6.0 + 0.5 * s, 0.0, 0.0),
                Vector3::new(2.0 * c, 0.0, 0.0),
                Vector3::new(-8.0 * s, 0.0, 0.0),
            ]
        };
        // (name, path, braking below 0.99 of the plan's speed by (s), at rest by (s)). Easing
        // off, the plan's own 8 m/s³ against the motion leaves the braking 3 % of it: a
        // slow start, as the ramp's check allows too.
        let cases: [(&str, &dyn Fn(f64) -> PathDerivatives, f64, f64); 3] = [
            ("to rest", &to_rest, 0.3, 1.0),
            ("speeding up", &speeding_up, 0.3, 3.0),
            ("easing off", &easing_off, 0.7, 4.0),
        ];
        for (name, path, brakes_s, most_s) in cases {
            let (rest, samples) = fly(path, 0.0);
            assert!(samples.iter().all(|s| s[2] <= 1.0 && s[3] <= 0.0), "{name}");
            let braking = below(&samples, 0.99);
            assert!(braking < brakes_s, "{name}: braking only after {braking} s");
            assert!(rest < most_s, "{name}: at rest after {rest} s");
        }
    }

    /// A plan slowing from 2 to 1.5 m/s over 1 s of plan time on a line (a quintic
    /// smoothstep: its own braking up to 0.94 m/s², its own jerk up to ±2.9 m/s³),
    /// stopped from before, inside and after its braking: the total jerk
    /// `p‴λ³ + 3p″λλ̇ + p′λ̈` and acceleration stay within the limits (the landing of λ
    /// alone, λ̈ = λ̇²/2λ, takes it past them where the plan's own jerk eases its braking:
    /// the example scan's refusal).
    #[test]
    fn a_plan_braking_on_its_own_is_landed_within_the_jerk() {
        // 1.5 m/s plus a braking of 0.5 m/s over 1 s.
        let slowing = |t: f64| {
            let (v, a, j) = braking(0.5, 1.0, t);
            [
                Vector3::new(1.5 + v, 0.0, 0.0),
                Vector3::new(a, 0.0, 0.0),
                Vector3::new(j, 0.0, 0.0),
            ]
        };
        for k in 0..=12 {
            let tau0 = -0.2 + 0.1 * k as f64;
            let (_, samples) = fly(slowing, tau0);
            for &[t, c, l, ld, ldd] in &samples[..samples.len() - 1] {
                let [p1, p2, p3] = slowing(tau0 + c);
                let jerk = p3.x * l * l * l + 3.0 * p2.x * l * ld + p1.x * ldd;
                let acc = p2.x * l * l + p1.x * ld;
                assert!(
                    jerk.abs() <= LIMITS.jerk_mps3 * 1.02,
                    "from {tau0}: jerk {jerk} at {t}"
                );
                assert!(
                    acc.abs() <= LIMITS.accel_xy_mps2 + 0.02,
                    "from {tau0}: acceleration {acc} at {t}"
                );
            }
        }
    }

    /// The speed `v0 (1 − S(τ/D))` of a plan braking from `v0` m/s to rest over `D` s with
    /// the quintic smoothstep S, and its first two derivatives: (v, v′, v″).
    fn braking(v0: f64, dur: f64, t: f64) -> (f64, f64, f64) {
        let u = (t / dur).clamp(0.0, 1.0);
        let w = u * (1.0 - u);
        (
            v0 * (1.0 - u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)),
            -v0 * 30.0 * w * w / dur,
            -v0 * 60.0 * w * (1.0 - 2.0 * u) / (dur * dur),
        )
    }

    /// Plans braking to rest on their own — on a line from 1.9 m/s over 1.5 s (the example
    /// scan's), from 3 m/s over 2 s, and on a 5 m arc from 3 m/s over 2 s — stopped from
    /// 200 starts before, inside and after their braking: λ stays within [0, 1], λ̇ never
    /// rises above 0, and the stop is at rest only where the vehicle is (its speed just
    /// before under 1 mm/s). (Landing the speed along the path, λ̇ first turned positive
    /// where the plan's own braking landed it sooner, and the stop was taken for at rest at
    /// up to 1.7 m/s: found by the review of that change.)
    #[test]
    fn a_plan_braking_to_rest_is_stopped_with_lambda_falling_and_at_rest_for_real() {
        let line = |v0: f64, dur: f64| {
            move |t: f64| {
                let (v, a, j) = braking(v0, dur, t);
                [
                    Vector3::new(v, 0.0, 0.0),
                    Vector3::new(a, 0.0, 0.0),
                    Vector3::new(j, 0.0, 0.0),
                ]
            }
        };
        // On a circle of radius r the direction turns by s/r; s is the integral of v.
        let arc = |r: f64, v0: f64, dur: f64| {
            move |t: f64| {
                let u = (t / dur).clamp(0.0, 1.0);
                let s = v0 * (t.min(dur) - dur * u.powi(4) * (2.5 - 3.0 * u + u * u));
                let (v, a, j) = braking(v0, dur, t);
                let (sin, cos) = (s / r).sin_cos();
                let (tangent, normal) =
                    (Vector3::new(-sin, cos, 0.0), Vector3::new(-cos, -sin, 0.0));
                [
                    tangent * v,
                    tangent * a + normal * (v * v / r),
                    tangent * (j - v * v * v / (r * r)) + normal * (3.0 * v * a / r),
                ]
            }
        };
        let cases: [(&str, Box<dyn Fn(f64) -> PathDerivatives>, f64); 3] = [
            ("line 1.9 m/s, 1.5 s", Box::new(line(1.9, 1.5)), 1.5),
            ("line 3 m/s, 2 s", Box::new(line(3.0, 2.0)), 2.0),
            ("arc 5 m, 3 m/s, 2 s", Box::new(arc(5.0, 3.0, 2.0)), 2.0),
        ];
        for (name, path, dur) in &cases {
            for k in 0..200 {
                let tau0 = -0.2 + (dur + 0.2) * k as f64 / 199.0;
                let (rest, samples) = fly(path, tau0);
                for &[t, _, l, ld, _] in &samples {
                    assert!((0.0..=1.0).contains(&l), "{name} from {tau0}: λ {l} at {t}");
                    assert!(ld <= 1e-12, "{name} from {tau0}: λ̇ {ld} at {t}");
                }
                let [t, c, l, _, _] = samples[samples.len() - 2];
                let speed = path(tau0 + c)[0].norm() * l;
                assert!(
                    speed < 1e-3,
                    "{name} from {tau0}: at rest at {rest} s, but at {speed} m/s at {t} s"
                );
                assert!(rest < 5.0, "{name} from {tau0}: at rest after {rest} s");
            }
        }
    }

    /// From λ̇ > 0 (not how the follower starts it) λ̇ is turned round at the jerk limit, not
    /// in one step.
    #[test]
    fn a_rising_scale_is_turned_round_at_the_jerk_limit() {
        let path = line(8.0);
        let mut stop = PathStop::new(0.0, 0.8, 0.5, LIMITS, &path(0.0));
        let mut last = stop.at(0.0);
        for k in 1..=8000 {
            let t = k as f64 * 1e-3;
            stop.advance(t, &path);
            let now = stop.at(t);
            if stop.rest_s().is_some_and(|r| t >= r) {
                break;
            }
            assert!(
                (now[3] * 8.0).abs() <= LIMITS.jerk_mps3 + 1e-6,
                "jerk {} at {t}",
                now[3] * 8.0
            );
            last = now;
        }
        assert!(stop.rest_s().is_some(), "{last:?}");
    }

    #[test]
    fn a_path_that_barely_moves_stops_at_once_without_infinities() {
        let still = |_: f64| [Vector3::zeros(), Vector3::zeros(), Vector3::zeros()];
        let mut stop = PathStop::new(0.0, 1.0, 0.0, LIMITS, &still(0.0));
        stop.advance(1.0, still);
        let rest = stop.rest_s().expect("at rest within 1 s");
        assert!(rest <= 0.5, "{rest}");
        assert!(stop.at(0.1).iter().all(|x| x.is_finite()));
    }
}

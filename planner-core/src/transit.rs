//! A transit: from where the vehicle hovers to the first pose of a plan, rest to rest.
//!
//! Climb straight up to the cruise height, cruise in a straight line, descend straight down
//! to the pose; each leg starts and ends at rest, so velocity, acceleration and jerk are zero
//! at every corner and the transit joins a plan that starts in a hover without a step. A leg
//! long enough speeds up with its velocity along the septic smoothstep
//! ([`crate::time_scale::smoothstep`]), holds the peak speed, and slows down the same way
//! (its position is C4: the smoothstep's first three derivatives vanish at both ends); a
//! shorter one moves along the smoothstep itself, rest to rest. The look
//! turns from ahead of the vehicle to the plan's first look-at point over the whole transit:
//! its heading, its horizontal distance and its height relative to the camera each move
//! along the smoothstep, so the heading never passes through the vertical (a look-at point
//! moved in a straight line could pass over the vehicle and flip the yaw), and the transit
//! lasts long enough for the turn at [`TransitSettings::yaw_rate_radps`]. It is a
//! [`Trajectory`] like any plan: the daemon checks it with the planner's feasibility check
//! before it flies it.

use crate::chain;
use crate::time_scale::smoothstep;
use crate::trajectory::{CameraState, Trajectory};
use nalgebra::Vector3;

/// Peak of `S'` (at `u = ½`): a leg of length L in T seconds peaks at 2.1875 L / T.
const PEAK_RATE: f64 = crate::time_scale::SEPTIC_PEAK_SLOPE;
/// Peak of `|S''|`: a leg peaks at 7.5132 L / T² of acceleration.
const PEAK_ACCELERATION: f64 = crate::time_scale::SEPTIC_PEAK_CURVATURE;
/// Peak of `|S‴|` (at `u = ½`): a leg peaks at 52.5 L / T³ of jerk.
const PEAK_JERK: f64 = 52.5;
/// Legs shorter than this are left out, m.
const MIN_LEG_M: f64 = 0.01;

/// How fast a transit flies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransitSettings {
    /// Peak horizontal speed, m/s (default 5).
    pub horizontal_speed_mps: f64,
    /// Peak vertical speed, m/s (default 2).
    pub vertical_speed_mps: f64,
    /// Peak acceleration along a leg, m/s² (default 1.5).
    pub acceleration_mps2: f64,
    /// Peak jerk along a leg, m/s³ (default 4.5: [`crate::time_scale::AUTOPILOT_HEADROOM`]
    /// of ArduPilot's 5, [`crate::time_scale::AUTOPILOT_JERK_MPS3`], leaving the position
    /// controller room for its corrections as the ramps do).
    pub jerk_mps3: f64,
    /// Shortest leg, s (default 1).
    pub min_leg_s: f64,
    /// Peak heading rate of the turn, rad/s (default 0.5, about 29°/s).
    pub yaw_rate_radps: f64,
}

impl Default for TransitSettings {
    fn default() -> Self {
        TransitSettings {
            horizontal_speed_mps: 5.0,
            vertical_speed_mps: 2.0,
            acceleration_mps2: 1.5,
            jerk_mps3: crate::time_scale::AUTOPILOT_HEADROOM
                * crate::time_scale::AUTOPILOT_JERK_MPS3,
            min_leg_s: 1.0,
            yaw_rate_radps: 0.5,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Leg {
    t0: f64,
    duration: f64,
    from: Vector3<f64>,
    to: Vector3<f64>,
    profile: Profile,
}

/// How a leg moves along its line.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Profile {
    /// Position along the septic smoothstep over the whole leg.
    Septic,
    /// Speed along the smoothstep, `V·S(t / ramp_s)`, up to `speed_mps` (V) over `ramp_s`
    /// s, held, and down the same way over the last `ramp_s` s.
    Cruise { ramp_s: f64, speed_mps: f64 },
}

/// The leg of `length` m at a peak of `speed` m/s: the cruise when the two ramps that keep
/// `acceleration` (m/s²) and `jerk` (m/s³) fit in it and the leg then lasts at least
/// `min_s`, else the smoothstep over the shortest duration that keeps all four. (duration
/// s, profile).
fn leg_profile(
    length: f64,
    speed: f64,
    acceleration: f64,
    jerk: f64,
    min_s: f64,
) -> (f64, Profile) {
    // The ramp's acceleration peaks at V·max S′ / ramp, its jerk at V·max |S″| / ramp².
    let ramp_s = (PEAK_RATE * speed / acceleration).max((PEAK_ACCELERATION * speed / jerk).sqrt());
    let cruise = length - speed * ramp_s;
    let duration = ramp_s + length / speed;
    if cruise > 0.0 && duration >= min_s {
        return (
            duration,
            Profile::Cruise {
                ramp_s,
                speed_mps: speed,
            },
        );
    }
    let duration = (PEAK_RATE * length / speed)
        .max((PEAK_ACCELERATION * length / acceleration).sqrt())
        .max((PEAK_JERK * length / jerk).cbrt())
        .max(min_s);
    (duration, Profile::Septic)
}

/// A planned transit (ENU, m, about the plan's origin).
#[derive(Clone, Debug, PartialEq)]
pub struct Transit {
    legs: Vec<Leg>,
    /// The look relative to the camera at the start and the end: heading (rad, CCW from
    /// east), horizontal distance (m), height (m).
    look_start: [f64; 3],
    look_end: [f64; 3],
    duration: f64,
}

/// (heading, horizontal distance, height) of the look vector `v`; a vertical look keeps
/// `heading` (rad).
fn polar(v: &Vector3<f64>, heading: f64) -> [f64; 3] {
    let r = v.xy().norm();
    let h = if r > 1e-6 { v.y.atan2(v.x) } else { heading };
    [h, r, v.z]
}

impl Transit {
    /// The transit from `start` (the vehicle, hovering, m) looking at `start_look` to `goal`
    /// looking at `goal_look`, cruising at the height `cruise_z_m` (ENU z, m; raised to the
    /// higher of the two ends when below them).
    pub fn plan(
        start: Vector3<f64>,
        start_look: Vector3<f64>,
        goal: Vector3<f64>,
        goal_look: Vector3<f64>,
        cruise_z_m: f64,
        settings: &TransitSettings,
    ) -> Transit {
        let cz = cruise_z_m.max(start.z).max(goal.z);
        let corners = [
            start,
            Vector3::new(start.x, start.y, cz),
            Vector3::new(goal.x, goal.y, cz),
            goal,
        ];
        let mut legs = Vec::new();
        let mut t0 = 0.0;
        for w in corners.windows(2) {
            let (from, to) = (w[0], w[1]);
            let d = to - from;
            let length = d.norm();
            if length < MIN_LEG_M {
                continue;
            }
            let horizontal = (d.x * d.x + d.y * d.y).sqrt();
            let speed = if horizontal > d.z.abs() {
                settings.horizontal_speed_mps
            } else {
                settings.vertical_speed_mps
            };
            let (duration, profile) = leg_profile(
                length,
                speed,
                settings.acceleration_mps2,
                settings.jerk_mps3,
                settings.min_leg_s,
            );
            legs.push(Leg {
                t0,
                duration,
                from,
                to,
                profile,
            });
            t0 += duration;
        }
        if legs.is_empty() {
            // Already there: hold for the shortest leg while the heading turns.
            legs.push(Leg {
                t0: 0.0,
                duration: settings.min_leg_s.max(1.0),
                from: start,
                to: start,
                profile: Profile::Septic,
            });
            t0 = legs[0].duration;
        }
        let look_start = polar(&(start_look - start), 0.0);
        let mut look_end = polar(&(goal_look - goal), look_start[0]);
        // Turn the short way round.
        look_end[0] = look_start[0] + crate::flight_path::wrap(look_end[0] - look_start[0]);
        let turn = (look_end[0] - look_start[0]).abs();
        let turn_s = PEAK_RATE * turn / settings.yaw_rate_radps;
        let transit = Transit {
            legs,
            look_start,
            look_end,
            duration: t0,
        };
        if turn_s > t0 {
            transit.slowed(turn_s / t0)
        } else {
            transit
        }
    }

    /// The same transit with every leg `factor` (> 1) times longer.
    pub fn slowed(&self, factor: f64) -> Transit {
        let mut t0 = 0.0;
        let legs = self
            .legs
            .iter()
            .map(|l| {
                let profile = match l.profile {
                    Profile::Septic => Profile::Septic,
                    Profile::Cruise { ramp_s, speed_mps } => Profile::Cruise {
                        ramp_s: ramp_s * factor,
                        speed_mps: speed_mps / factor,
                    },
                };
                let leg = Leg {
                    t0,
                    duration: l.duration * factor,
                    profile,
                    ..*l
                };
                t0 += leg.duration;
                leg
            })
            .collect();
        Transit {
            legs,
            look_start: self.look_start,
            look_end: self.look_end,
            duration: t0,
        }
    }

    /// Distance flown, m.
    pub fn length_m(&self) -> f64 {
        self.legs.iter().map(|l| (l.to - l.from).norm()).sum()
    }
}

impl Trajectory for Transit {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn state(&self, t: f64) -> CameraState {
        let t = t.clamp(0.0, self.duration);
        let leg = self
            .legs
            .iter()
            .find(|l| t <= l.t0 + l.duration)
            .unwrap_or(&self.legs[self.legs.len() - 1]);
        let from = along(leg, t - leg.t0);
        let u = t / self.duration;
        let [heading, r, z] =
            [0, 1, 2].map(|i| scalar_along(self.look_start[i], self.look_end[i], u, self.duration));
        let h = heading[0];
        let cos = chain::compose(&[h.cos(), -h.sin(), -h.cos(), h.sin(), h.cos()], &heading);
        let sin = chain::compose(&[h.sin(), h.cos(), -h.sin(), -h.cos(), h.sin()], &heading);
        let (x, y) = (product(&r, &cos), product(&r, &sin));
        let at = std::array::from_fn(|k| from[k] + Vector3::new(x[k], y[k], z[k]));
        CameraState { t, from, at }
    }
}

/// `a + (b − a)·S(u)` and its time derivatives 1..=4 for a span of `duration` s (scalar).
fn scalar_along(a: f64, b: f64, u: f64, duration: f64) -> [f64; 5] {
    let s = smoothstep(u);
    let d = b - a;
    [
        a + d * s[0],
        d * s[1] / duration,
        d * s[2] / duration.powi(2),
        d * s[3] / duration.powi(3),
        d * s[4] / duration.powi(4),
    ]
}

/// Derivatives 0..=4 of the product f·g (Leibniz).
fn product(f: &[f64; 5], g: &[f64; 5]) -> [f64; 5] {
    const BINOMIAL: [[f64; 5]; 5] = [
        [1.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0, 0.0],
        [1.0, 2.0, 1.0, 0.0, 0.0],
        [1.0, 3.0, 3.0, 1.0, 0.0],
        [1.0, 4.0, 6.0, 4.0, 1.0],
    ];
    std::array::from_fn(|n| (0..=n).map(|k| BINOMIAL[n][k] * f[k] * g[n - k]).sum())
}

/// The position on `leg` at `t` s into it, and its time derivatives 1..=4.
fn along(leg: &Leg, t: f64) -> [Vector3<f64>; 5] {
    let d = leg.to - leg.from;
    let length = d.norm();
    let dist = match leg.profile {
        Profile::Septic => {
            let s = smoothstep(t / leg.duration);
            std::array::from_fn(|k| length * s[k] / leg.duration.powi(k as i32))
        }
        Profile::Cruise { ramp_s, speed_mps } => cruise_distance(
            t.clamp(0.0, leg.duration),
            leg.duration,
            length,
            ramp_s,
            speed_mps,
        ),
    };
    let dir = if length > 0.0 { d / length } else { d };
    std::array::from_fn(|k| {
        if k == 0 {
            leg.from + dir * dist[0]
        } else {
            dir * dist[k]
        }
    })
}

/// Distance (m) along a cruise leg of `length` m and `duration` s at `t` s, and its time
/// derivatives 1..=4: ramps of `ramp` s at each end, `speed` m/s between.
fn cruise_distance(t: f64, duration: f64, length: f64, ramp: f64, speed: f64) -> [f64; 5] {
    // Speeding up: v = V·S(t / ramp), d = V·ramp·∫S.
    let up = |t: f64| {
        let u = t / ramp;
        let s = smoothstep(u);
        [
            speed * ramp * crate::time_scale::smoothstep_integral(u),
            speed * s[0],
            speed * s[1] / ramp,
            speed * s[2] / (ramp * ramp),
            speed * s[3] / (ramp * ramp * ramp),
        ]
    };
    if t <= ramp {
        up(t)
    } else if t < duration - ramp {
        [
            0.5 * speed * ramp + speed * (t - ramp),
            speed,
            0.0,
            0.0,
            0.0,
        ]
    } else {
        // Slowing down mirrors speeding up in time: d(t) = L − d_up(T − t).
        let m = up(duration - t);
        [length - m[0], m[1], -m[2], m[3], -m[4]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Dynamics;
    use crate::feasibility::{self, FeasibilitySettings};
    use crate::vehicle::Vehicle;

    fn transit() -> Transit {
        Transit::plan(
            Vector3::new(0.0, 0.0, 5.0),
            Vector3::new(20.0, 0.0, 5.0),
            Vector3::new(60.0, 80.0, 12.0),
            Vector3::new(60.0, 120.0, 0.0),
            30.0,
            &TransitSettings::default(),
        )
    }

    #[test]
    fn climbs_cruises_and_descends_at_rest_at_every_corner() {
        let t = transit();
        assert_eq!(t.legs.len(), 3);
        assert!((t.length_m() - (25.0 + 100.0 + 18.0)).abs() < 1e-9);
        let s0 = t.state(0.0);
        assert_eq!(s0.from[0], Vector3::new(0.0, 0.0, 5.0));
        for leg in &t.legs {
            let s = t.state(leg.t0 + leg.duration);
            assert!((s.from[0] - leg.to).norm() < 1e-9);
            for k in 1..4 {
                assert!(s.from[k].norm() < 1e-9, "derivative {k} at a corner");
            }
        }
        let end = t.state(t.duration());
        assert_eq!(end.from[0], Vector3::new(60.0, 80.0, 12.0));
        assert!((end.at[0] - Vector3::new(60.0, 120.0, 0.0)).norm() < 1e-9);
        // The cruise leg is straight and level at 30 m.
        let cruise = t.legs[1];
        for k in 1..10 {
            let p = t.state(cruise.t0 + cruise.duration * k as f64 / 10.0).from[0];
            assert!((p.z - 30.0).abs() < 1e-9);
            assert!((p.x * 80.0 - p.y * 60.0).abs() < 1e-6, "on the line");
        }
    }

    #[test]
    fn speed_and_acceleration_stay_within_the_settings() {
        let t = transit();
        let s = TransitSettings::default();
        let (mut vh, mut vz, mut a, mut j) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for k in 0..=10_000 {
            let st = t.state(t.duration() * k as f64 / 10_000.0);
            vh = vh.max(st.from[1].xy().norm());
            vz = vz.max(st.from[1].z.abs());
            a = a.max(st.from[2].norm());
            j = j.max(st.from[3].norm());
        }
        assert!(j <= s.jerk_mps3 + 1e-9, "{j}");
        assert!(
            vh <= s.horizontal_speed_mps + 1e-9 && vh > 0.9 * s.horizontal_speed_mps,
            "{vh}"
        );
        assert!(vz <= s.vertical_speed_mps + 1e-9, "{vz}");
        assert!(a <= s.acceleration_mps2 + 1e-9, "{a}");
    }

    #[test]
    fn the_derivatives_match_finite_differences() {
        let t = transit();
        let h = 1e-5;
        for time in [1.0, 7.3, 20.0, t.duration() - 2.0] {
            let (a, b, m) = (t.state(time - h), t.state(time + h), t.state(time));
            for k in 0..4 {
                for (x, y, z) in [(a.from, b.from, m.from), (a.at, b.at, m.at)] {
                    let fd = (y[k] - x[k]) / (2.0 * h);
                    assert!((fd - z[k + 1]).norm() < 1e-4 * (1.0 + z[k + 1].norm()));
                }
            }
        }
    }

    #[test]
    fn a_default_transit_is_feasible_for_the_iris() {
        let d = Dynamics::new(&Vehicle::preset("iris-plus").unwrap()).unwrap();
        let r = feasibility::check(&d, &transit(), &FeasibilitySettings::default()).unwrap();
        assert!(r.feasible, "{:?}", r.violations);
    }

    #[test]
    fn a_half_turn_on_the_spot_is_slowed_to_the_yaw_rate_and_stays_feasible() {
        let d = Dynamics::new(&Vehicle::preset("iris-plus").unwrap()).unwrap();
        let s = TransitSettings::default();
        // 2 m up, looking east at the start and west (and down) at the end.
        let start = Vector3::new(0.0, 0.0, 5.0);
        let goal = Vector3::new(0.0, 0.0, 7.0);
        let t = Transit::plan(
            start,
            start + Vector3::new(20.0, 0.0, 0.0),
            goal,
            goal + Vector3::new(-30.0, 0.0, -7.0),
            0.0,
            &s,
        );
        // A turn of π at a peak of 0.5 rad/s: 2.1875 π / 0.5 s.
        let want = 2.1875 * std::f64::consts::PI / 0.5;
        assert!(
            (t.duration() - want).abs() < 1e-9,
            "{} vs {want}",
            t.duration()
        );
        let r = feasibility::check(&d, &t, &FeasibilitySettings::default()).unwrap();
        assert!(r.feasible, "{:?}", r.violations);
        let mut peak: f64 = 0.0;
        for k in 0..=1000 {
            let smp = d.sample_at(&t, t.duration() * k as f64 / 1000.0);
            peak = peak.max(smp.yaw_rate_radps.abs());
        }
        assert!(peak <= 0.5 + 1e-6 && peak > 0.45, "peak yaw rate {peak}");
        let end = t.state(t.duration());
        assert!((end.at[0] - (goal + Vector3::new(-30.0, 0.0, -7.0))).norm() < 1e-9);
    }

    #[test]
    fn no_distance_is_a_short_hold() {
        let p = Vector3::new(1.0, 2.0, 10.0);
        let t = Transit::plan(
            p,
            p + Vector3::x(),
            p,
            p + Vector3::x(),
            0.0,
            &TransitSettings::default(),
        );
        assert_eq!(t.duration(), 1.0);
        assert_eq!(t.state(0.5).from[0], p);
        // Turning a quarter on the spot takes 2.1875 (π/2) / 0.5 s.
        let t = Transit::plan(
            p,
            p + Vector3::x(),
            p,
            p + Vector3::y(),
            0.0,
            &TransitSettings::default(),
        );
        assert!((t.duration() - 2.1875 * std::f64::consts::FRAC_PI_2 / 0.5).abs() < 1e-9);
    }

    #[test]
    fn a_long_climb_cruises_at_the_peak_speed_and_is_continuous_to_the_snap() {
        let s = TransitSettings::default();
        let (start, top) = (Vector3::new(0.0, 0.0, 5.0), Vector3::new(0.0, 0.0, 45.0));
        let look = Vector3::new(20.0, 0.0, 0.0);
        let t = Transit::plan(start, start + look, top, top + look, 0.0, &s);
        assert_eq!(t.legs.len(), 1);
        let Profile::Cruise { ramp_s, speed_mps } = t.legs[0].profile else {
            panic!("{:?}", t.legs[0]);
        };
        // 40 m at 2 m/s: the ramps keep 1.5 m/s² (2.1875 × 2 / 1.5 s each), then the cruise.
        let ramp = 2.1875 * 2.0 / 1.5;
        assert!((ramp_s - ramp).abs() < 1e-12 && speed_mps == 2.0);
        assert!(
            (t.duration() - (ramp + 40.0 / 2.0)).abs() < 1e-9,
            "{}",
            t.duration()
        );
        // Against the smoothstep over the whole leg, 2.1875 × 40 / 2 s.
        assert!(t.duration() < 0.6 * 2.1875 * 40.0 / 2.0);
        // At the peak speed between the ramps; within the speed, acceleration and jerk.
        let mid = t.state(t.duration() / 2.0);
        assert!((mid.from[1].z - 2.0).abs() < 1e-12);
        let (mut v, mut a, mut j) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..=20_000 {
            let st = t.state(t.duration() * k as f64 / 20_000.0);
            v = v.max(st.from[1].norm());
            a = a.max(st.from[2].norm());
            j = j.max(st.from[3].norm());
        }
        assert!(
            v <= 2.0 + 1e-12 && a <= 1.5 + 1e-9 && j <= s.jerk_mps3 + 1e-9,
            "{v} {a} {j}"
        );
        // Every derivative up to the 4th is continuous where the ramps meet the cruise and
        // matches the finite differences of the one below it.
        for join in [ramp_s, t.duration() - ramp_s] {
            let (before, after) = (t.state(join - 1e-9), t.state(join + 1e-9));
            for k in 0..5 {
                assert!(
                    (before.from[k] - after.from[k]).norm() < 1e-6,
                    "derivative {k} at {join}"
                );
            }
            for time in [join - 0.3, join + 0.3] {
                let h = 1e-5;
                let (x, y, m) = (t.state(time - h), t.state(time + h), t.state(time));
                for k in 0..4 {
                    let fd = (y.from[k] - x.from[k]) / (2.0 * h);
                    assert!(
                        (fd - m.from[k + 1]).norm() < 1e-4 * (1.0 + m.from[k + 1].norm()),
                        "{k} at {time}"
                    );
                }
            }
        }
        let end = t.state(t.duration());
        assert!((end.from[0] - top).norm() < 1e-9);
        for k in 1..5 {
            assert!(end.from[k].norm() < 1e-9, "derivative {k} at the end");
        }
        // Slowed, the same path at a lower speed.
        let slow = t.slowed(2.0);
        assert!((slow.duration() - 2.0 * t.duration()).abs() < 1e-9);
        let (p, q) = (
            slow.state(slow.duration() * 0.3),
            t.state(t.duration() * 0.3),
        );
        assert!(
            (p.from[0] - q.from[0]).norm() < 1e-9 && (p.from[1] * 2.0 - q.from[1]).norm() < 1e-9
        );
        let d = Dynamics::new(&Vehicle::preset("iris-plus").unwrap()).unwrap();
        let r = feasibility::check(&d, &t, &FeasibilitySettings::default()).unwrap();
        assert!(r.feasible, "{:?}", r.violations);
    }
}

//! A transit: from where the vehicle hovers to the first pose of a plan, rest to rest.
//!
//! Climb straight up to the cruise height, cruise in a straight line, descend straight down
//! to the pose; each leg starts and ends at rest along the septic smoothstep
//! ([`crate::time_scale::smoothstep`]), so velocity, acceleration and jerk are zero at every
//! corner and the transit joins a plan that starts in a hover without a step. The look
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
const PEAK_RATE: f64 = 2.1875;
/// Peak of `|S''|`: a leg peaks at 7.5132 L / T² of acceleration.
const PEAK_ACCELERATION: f64 = 7.513_188_5;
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
    /// Peak jerk along a leg, m/s³ (default ArduPilot's 5,
    /// [`crate::time_scale::AUTOPILOT_JERK_MPS3`]).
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
            jerk_mps3: crate::time_scale::AUTOPILOT_JERK_MPS3,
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
            let duration = (PEAK_RATE * length / speed)
                .max((PEAK_ACCELERATION * length / settings.acceleration_mps2).sqrt())
                .max((PEAK_JERK * length / settings.jerk_mps3).cbrt())
                .max(settings.min_leg_s);
            legs.push(Leg {
                t0,
                duration,
                from,
                to,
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
                let leg = Leg {
                    t0,
                    duration: l.duration * factor,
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
        let from = along(leg.from, leg.to, (t - leg.t0) / leg.duration, leg.duration);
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

/// `a + (b − a)·S(u)` and its time derivatives for a span of `duration` s.
fn along(a: Vector3<f64>, b: Vector3<f64>, u: f64, duration: f64) -> [Vector3<f64>; 5] {
    let s = smoothstep(u);
    let d = b - a;
    [
        a + d * s[0],
        d * (s[1] / duration),
        d * (s[2] / duration.powi(2)),
        d * (s[3] / duration.powi(3)),
        d * (s[4] / duration.powi(4)),
    ]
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
}

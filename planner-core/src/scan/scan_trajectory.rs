//! A scan's camera trajectory: the look-from curve through the path's keyframes, the look as
//! a function of the distance flown, and a [`SpeedProfile`] in time.
//!
//! Geometry, fixed once built:
//! - the look-from curve: between consecutive stops (the ends and the turns sharper than
//!   [`super::timing::STOP_TURN_RAD`], where the timing brings the camera to rest), the minimum-snap
//!   degree-7 spline through the keyframe points with chordal knots and natural ends (as a
//!   shot's, [`crate::shot`]), by arc length. At a stop the curve may turn without rounding
//!   the corner, as every time derivative of the position is zero there: the trajectory stays
//!   C4 in time, and a straight run between two stops is a straight line;
//! - the look offset `d(s)` (m, look-at − look-from): the same kind of spline through each
//!   keyframe's look × [`LOOK_AT_DISTANCE_M`], with the keyframes' arc lengths as knots, and
//!   knots between two keyframes whose headings differ by more than [`MAX_HEADING_STEP_RAD`].
//!   The look belongs to the place, not to the time: where the camera stops, it keeps
//!   looking the same way.
//!
//! Timing: `s(t)` from [`SpeedProfile`], so look-from(t) = c(s(t)) and look-at(t) =
//! c(s(t)) + d(s(t)), derivatives by the chain rule ([`crate::chain::compose`]).
//! [`ScanTrajectory::fit_to_vehicle`] slows the segments where the vehicle's limits are
//! broken until none is (the local slowdown).

use std::f64::consts::{PI, TAU};

use nalgebra::Vector3;

use super::timing::{SpeedProfile, segment_cap, stops};
use crate::arclength::ArcLengthCurve;
use crate::chain;
use crate::dynamics::gimbal::gimbal_pitch;
use crate::dynamics::{Dynamics, DynamicsError};
use crate::feasibility::{FeasibilitySettings, check};
use crate::spline::{SplineCurve, SplineError};
use crate::trajectory::{CameraState, Trajectory};
use crate::vehicle::Vehicle;

/// Distance (m) from the camera to its look-at point.
pub const LOOK_AT_DISTANCE_M: f64 = 10.0;

/// Degree of the look-from and look splines.
pub const DEGREE: usize = 7;

/// Acceleration along the path of the speed profile, m/s².
pub const ACCEL_MPS2: f64 = 2.5;

/// Fraction of the vehicle's thrust range (about its middle) and tilt the local slowdown
/// keeps to (the rest is margin for the retime's own check).
pub const THRUST_TILT_FRACTION: f64 = 0.85;

/// Step of the local slowdown's check, s (the retime's fine-grid step).
pub const CHECK_STEP_S: f64 = 0.02;

/// Factor by which a segment holding a broken limit is slowed per round.
pub const SLOWDOWN: f64 = 1.3;

/// Most rounds of local slowdown.
pub const MAX_SLOWDOWN_ROUNDS: usize = 12;

/// Largest heading change (rad, 45°) between consecutive knots of the look spline; a
/// larger one between two keyframes gets look knots between, turning the short way round.
/// (The look spline through two looks of opposite headings would swing under the camera,
/// where the heading is undefined and the vehicle would have to spin.)
pub const MAX_HEADING_STEP_RAD: f64 = std::f64::consts::FRAC_PI_4;

/// Heading (rad, ENU) and pitch (rad, [`gimbal_pitch`]) of a look.
pub fn heading_pitch(look: &Vector3<f64>) -> (f64, f64) {
    (look.y.atan2(look.x), gimbal_pitch(look))
}

/// The unit look of `heading` and `pitch` (rad).
pub fn look_of(heading: f64, pitch: f64) -> Vector3<f64> {
    Vector3::new(
        heading.cos() * pitch.cos(),
        heading.sin() * pitch.cos(),
        pitch.sin(),
    )
}

/// The look a fraction `u` of the way from `a` to `b` (unit): heading turned the short way
/// round, pitch interpolated.
pub fn look_between(a: &Vector3<f64>, b: &Vector3<f64>, u: f64) -> Vector3<f64> {
    let (ha, pa) = heading_pitch(a);
    let (hb, pb) = heading_pitch(b);
    let dh = (hb - ha + PI).rem_euclid(TAU) - PI;
    look_of(ha + u * dh, pa + u * (pb - pa))
}

/// A scan's camera trajectory (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct ScanTrajectory {
    /// The look-from curve of each run between stops, with its start's distance (m).
    path: Vec<(f64, ArcLengthCurve)>,
    look: SplineCurve,
    knots_m: Vec<f64>,
    points: Vec<Vector3<f64>>,
    /// Whether the camera stops at each point ([`stops`]).
    stop: Vec<bool>,
    cruise_mps: f64,
    /// Per-segment speed factor of the local slowdown (1 = not slowed).
    slow: Vec<f64>,
    timing: SpeedProfile,
    vehicle: Vehicle,
}

/// How the timing was fitted to the vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimingReport {
    /// Rounds of local slowdown run.
    pub slowdown_rounds: usize,
    /// Whether the trajectory met the tightened limits after the last round.
    pub feasible: bool,
}

/// Why the trajectory could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ScanTrajectoryError {
    /// A spline could not be fitted.
    #[error("scan trajectory spline: {0}")]
    Spline(#[from] SplineError),
    /// The vehicle is unusable.
    #[error("scan trajectory: {0}")]
    Vehicle(#[from] DynamicsError),
    /// The cruise speed is not a finite number > 0.
    #[error("scan cruise speed must be a finite number > 0 m/s, got {0}")]
    Cruise(f64),
    /// Fewer than two distinct points.
    #[error("scan trajectory needs two distinct points")]
    TooShort,
}

impl ScanTrajectory {
    /// The trajectory through `points` (m, consecutive ones distinct) with unit `looks`, at
    /// up to `cruise_mps` for `vehicle`, before any slowdown.
    pub fn new(
        points: &[Vector3<f64>],
        looks: &[Vector3<f64>],
        cruise_mps: f64,
        vehicle: &Vehicle,
    ) -> Result<Self, ScanTrajectoryError> {
        if points.len() < 2 || points.windows(2).any(|w| (w[1] - w[0]).norm() < 1e-6) {
            return Err(ScanTrajectoryError::TooShort);
        }
        // The speed caps come from its limits: they must be usable.
        vehicle.validate().map_err(DynamicsError::from)?;
        if !(cruise_mps.is_finite() && cruise_mps > 0.0) {
            return Err(ScanTrajectoryError::Cruise(cruise_mps));
        }
        // One curve per run between stops: the camera is at rest at a stop, so the path may
        // turn there without rounding the corner (no overshoot out of free space).
        let stop = stops(points);
        let at: Vec<usize> = (0..points.len()).filter(|&k| stop[k]).collect();
        let mut path = Vec::with_capacity(at.len() - 1);
        let mut knots_m = vec![0.0];
        for w in at.windows(2) {
            let run = &points[w[0]..=w[1]];
            let mut u = vec![0.0];
            for p in run.windows(2) {
                u.push(u.last().expect("non-empty") + (p[1] - p[0]).norm());
            }
            let curve = SplineCurve::fit_natural(&u, run, DEGREE)?;
            let arc = ArcLengthCurve::new(curve);
            let start = *knots_m.last().expect("non-empty");
            knots_m.extend(u[1..].iter().map(|&x| start + arc.length_at(x)));
            path.push((start, arc));
        }
        // Look knots: every keyframe's, and between two whose headings differ by more than
        // MAX_HEADING_STEP_RAD, evenly spaced ones turning the short way round.
        let (mut look_s, mut offsets) = (Vec::new(), Vec::new());
        for k in 0..points.len() {
            if k > 0 {
                let (ha, _) = heading_pitch(&looks[k - 1]);
                let (hb, _) = heading_pitch(&looks[k]);
                let dh = (hb - ha + PI).rem_euclid(TAU) - PI;
                let steps = (dh.abs() / MAX_HEADING_STEP_RAD).ceil() as usize;
                for j in 1..steps {
                    let u = j as f64 / steps as f64;
                    look_s.push(knots_m[k - 1] + u * (knots_m[k] - knots_m[k - 1]));
                    offsets.push(look_between(&looks[k - 1], &looks[k], u) * LOOK_AT_DISTANCE_M);
                }
            }
            look_s.push(knots_m[k]);
            offsets.push(looks[k] * LOOK_AT_DISTANCE_M);
        }
        let look = SplineCurve::fit_natural(&look_s, &offsets, DEGREE)?;
        let slow = vec![1.0; points.len() - 1];
        let timing = profile(&knots_m, points, &stop, cruise_mps, vehicle, &slow);
        Ok(ScanTrajectory {
            path,
            look,
            knots_m,
            points: points.to_vec(),
            stop,
            cruise_mps,
            slow,
            timing,
            vehicle: vehicle.clone(),
        })
    }

    /// Length of the look-from curve, m.
    pub fn length_m(&self) -> f64 {
        *self.knots_m.last().expect("two knots")
    }

    /// Arc length of each keyframe along the look-from curve, m.
    pub fn knots_m(&self) -> &[f64] {
        &self.knots_m
    }

    /// Look-from point and look offset (look-at − look-from, m) at distance `s_m` along the
    /// curve.
    pub fn at_length(&self, s_m: f64) -> (Vector3<f64>, Vector3<f64>) {
        let s = s_m.clamp(0.0, self.length_m());
        (self.path_at(s)[0], self.look.eval(s)[0])
    }

    /// Look-from point and derivatives 1..=4 with respect to distance at `s_m` (m).
    fn path_at(&self, s_m: f64) -> [Vector3<f64>; 5] {
        let i = self
            .path
            .partition_point(|(start, _)| *start <= s_m)
            .saturating_sub(1);
        let (start, arc) = &self.path[i];
        arc.eval((s_m - start).clamp(0.0, arc.total_length()))
    }

    /// The speed profile.
    pub fn timing(&self) -> &SpeedProfile {
        &self.timing
    }

    /// Keyframes the camera stops at (not counting the ends).
    pub fn stops(&self) -> usize {
        self.stop.iter().filter(|&&s| s).count() - 2
    }

    /// Slows the segments holding a broken limit of the vehicle (thrust and tilt kept to
    /// [`THRUST_TILT_FRACTION`], speeds as the profile's caps) by [`SLOWDOWN`], with their
    /// neighbours, until none is broken or [`MAX_SLOWDOWN_ROUNDS`] have run. The gimbal pitch
    /// is not checked: it depends on the geometry only.
    pub fn fit_to_vehicle(&mut self) -> Result<TimingReport, ScanTrajectoryError> {
        let dynamics = Dynamics::new(&tightened(&self.vehicle))?;
        let settings = FeasibilitySettings {
            step_s: CHECK_STEP_S,
            ..FeasibilitySettings::default()
        };
        let segments = self.points.len() - 1;
        for round in 0..=MAX_SLOWDOWN_ROUNDS {
            let report = check(&dynamics, &*self, &settings).expect("a scan lasts under an hour");
            let mut slowed = vec![false; segments];
            let mut any = false;
            // The vehicle's limits only: the gimbal's are framing (`report.framing`).
            for v in &report.violations {
                any = true;
                let first = self.segment_at(self.timing.eval(v.t_start)[0]);
                let last = self.segment_at(self.timing.eval(v.t_end)[0]);
                slowed[first.saturating_sub(1)..=(last + 1).min(segments - 1)].fill(true);
            }
            if !any {
                return Ok(TimingReport {
                    slowdown_rounds: round,
                    feasible: true,
                });
            }
            if round == MAX_SLOWDOWN_ROUNDS {
                break;
            }
            for (f, &s) in self.slow.iter_mut().zip(&slowed) {
                if s {
                    *f /= SLOWDOWN;
                }
            }
            self.timing = profile(
                &self.knots_m,
                &self.points,
                &self.stop,
                self.cruise_mps,
                &self.vehicle,
                &self.slow,
            );
        }
        Ok(TimingReport {
            slowdown_rounds: MAX_SLOWDOWN_ROUNDS,
            feasible: false,
        })
    }

    /// The segment (keyframe interval) holding distance `s_m`.
    pub fn segment_at(&self, s_m: f64) -> usize {
        self.knots_m
            .partition_point(|&k| k <= s_m)
            .saturating_sub(1)
            .min(self.points.len() - 2)
    }
}

/// `vehicle` with the thrust range shrunk about its middle and the tilt scaled to
/// [`THRUST_TILT_FRACTION`] (its speed limits are the profile's caps already).
fn tightened(vehicle: &Vehicle) -> Vehicle {
    let mid = 0.5 * (vehicle.thrust_min_n + vehicle.thrust_max_n);
    let half = 0.5 * (vehicle.thrust_max_n - vehicle.thrust_min_n) * THRUST_TILT_FRACTION;
    Vehicle {
        thrust_min_n: mid - half,
        thrust_max_n: mid + half,
        tilt_max_rad: vehicle.tilt_max_rad * THRUST_TILT_FRACTION,
        ..vehicle.clone()
    }
}

/// The speed profile over `knots_m` of `points` (stopping where `stop`) at up to
/// `cruise_mps` for `vehicle`, each segment's speeds scaled by `slow`.
fn profile(
    knots_m: &[f64],
    points: &[Vector3<f64>],
    stop: &[bool],
    cruise_mps: f64,
    vehicle: &Vehicle,
    slow: &[f64],
) -> SpeedProfile {
    let cap: Vec<f64> = points
        .windows(2)
        .zip(slow)
        .map(|(w, &f)| {
            f * segment_cap(
                &(w[1] - w[0]),
                cruise_mps,
                vehicle.climb_max_mps,
                vehicle.descent_max_mps,
                vehicle.speed_max_horizontal_mps,
            )
        })
        .collect();
    SpeedProfile::new(knots_m, stop, &cap, ACCEL_MPS2)
}

impl Trajectory for ScanTrajectory {
    fn duration(&self) -> f64 {
        self.timing.duration()
    }

    fn state(&self, t: f64) -> CameraState {
        let t = t.clamp(0.0, self.timing.duration());
        let s = self.timing.eval(t);
        let from = chain::compose(&self.path_at(s[0]), &s);
        let d = chain::compose(&self.look.eval(s[0].clamp(0.0, self.length_m())), &s);
        let at = [0, 1, 2, 3, 4].map(|k| from[k] + d[k]);
        CameraState { t, from, at }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    /// An L: 12 m east, a 90° corner, 12 m north, 5 m up; looking down-north.
    fn ell() -> ScanTrajectory {
        let pts: Vec<_> = (0..=4)
            .map(|k| v(3.0 * k as f64, 0.0, 5.0))
            .chain((1..=4).map(|k| v(12.0, 3.0 * k as f64, 5.0)))
            .collect();
        let looks = vec![v(0.0, 1.0, -1.0).normalize(); pts.len()];
        ScanTrajectory::new(&pts, &looks, 2.0, &Vehicle::iris_plus()).unwrap()
    }

    #[test]
    fn the_camera_passes_every_keyframe_and_stops_at_the_corner() {
        let t = ell();
        for (k, &s) in t.knots_m().iter().enumerate() {
            let st = t.state(t.timing().time_at(s));
            assert!((st.from[0] - t.points[k]).norm() < 1e-6, "keyframe {k}");
            let look = st.at[0] - st.from[0];
            assert!((look - v(0.0, 1.0, -1.0).normalize() * LOOK_AT_DISTANCE_M).norm() < 1e-6);
        }
        assert_eq!(t.stops(), 1);
        let corner = t.state(t.timing().time_at(t.knots_m()[4]));
        assert!(
            corner.from[1].norm() < 1e-6,
            "at rest at the corner: {:?}",
            corner.from[1]
        );
        let end = t.state(t.duration());
        assert!(end.from[1].norm() < 1e-9 && (end.from[0] - v(12.0, 12.0, 5.0)).norm() < 1e-9);
    }

    #[test]
    fn runs_between_stops_are_straight_and_the_corner_is_not_rounded() {
        let t = ell();
        let corner = t.knots_m()[4];
        for k in 0..=240 {
            let s = k as f64 * 0.1;
            let (p, _) = t.at_length(s);
            let off = if s <= corner {
                p.y.abs().max((p.z - 5.0).abs())
            } else {
                (p.x - 12.0).abs().max((p.z - 5.0).abs())
            };
            assert!(off < 1e-9, "s = {s}: {p:?} is off the polyline");
        }
    }

    #[test]
    fn opposite_looks_turn_round_instead_of_swinging_under_the_camera() {
        // Looks 80° down, the heading flipping north / south at every keyframe.
        let pts: Vec<_> = (0..6).map(|k| v(3.0 * k as f64, 0.0, 5.0)).collect();
        let (c, s) = (80f64.to_radians().cos(), 80f64.to_radians().sin());
        let looks: Vec<_> = (0..6)
            .map(|k| v(0.0, if k % 2 == 0 { c } else { -c }, -s))
            .collect();
        let t = ScanTrajectory::new(&pts, &looks, 2.0, &Vehicle::iris_plus()).unwrap();
        let lowest = (0..=150)
            .map(|k| {
                let d = t.at_length(k as f64 * 0.1).1;
                d.x.hypot(d.y)
            })
            .fold(f64::INFINITY, f64::min);
        // 10 m · cos 80° = 1.74 m at the keyframes; the heading steps keep it well clear of
        // straight down (1 m is the heading rule's band).
        assert!(lowest > 1.2, "look-at {lowest:.2} m from below the camera");
    }

    #[test]
    fn the_fitted_timing_is_feasible_for_the_vehicle() {
        let mut t = ell();
        let report = t.fit_to_vehicle().unwrap();
        assert!(report.feasible, "{report:?}");
        let d = Dynamics::new(&Vehicle::iris_plus()).unwrap();
        let r = check(&d, &t, &FeasibilitySettings::default()).unwrap();
        assert!(r.feasible, "{:?}", r.violations.first());
    }
}

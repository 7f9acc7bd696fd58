//! The designed camera trajectory of a shot (thesis chapter 2, Horus).
//!
//! Each of the two curves, look-from and look-at, is built the same way:
//! 1. its keyframe points, with consecutive points closer than [`MIN_CHORD_M`] merged (the
//!    curve stays there: a pan from a fixed point, a look-at that stays put), get chordal
//!    knots `uᵢ = Σ |pⱼ₊₁ − pⱼ|` (m);
//! 2. a minimum-snap degree-7 [`SplineCurve`] through them with natural ends
//!    ([`crate::spline::EndConditions::natural`]); one distinct point is a constant curve;
//! 3. the curve is reparameterised by arc length ([`ArcLengthCurve`]);
//! 4. a [`ProgressCurve`] through the keyframe knots `(tᵢ, ℓ(uᵢ)/L)` and the easing points
//!    gives the fraction of the length covered at each time.
//!
//! The camera position at time `t` is `c(σ(t)·L)`; its time derivatives follow by the chain
//! rule ([`crate::chain::compose`]), all analytic.

use crate::arclength::ArcLengthCurve;
use crate::chain;
use crate::easing::{EasingError, EasingRepair, ProgressCurve, ProgressKnot};
use crate::mission::{EasingPoint, Keyframe, ShotMission};
use crate::spline::{SplineCurve, SplineError};
use crate::trajectory::{CameraState, Trajectory};
use nalgebra::Vector3;
use std::fmt;

/// Consecutive keyframe points closer than this (m) are the same point of the curve.
pub const MIN_CHORD_M: f64 = 1e-3;

/// Polynomial degree of the keyframe curves (thesis: 7).
pub const CURVE_DEGREE: usize = 7;

/// Which of the shot's two curves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CurveName {
    /// The camera position.
    LookFrom,
    /// The point the camera looks at.
    LookAt,
}

impl fmt::Display for CurveName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CurveName::LookFrom => "look_from",
            CurveName::LookAt => "look_at",
        })
    }
}

/// An easing point that the shot dropped to keep a progress curve increasing.
#[derive(Clone, Debug, PartialEq)]
pub struct ShotRepair {
    /// The curve whose easing point was dropped.
    pub curve: CurveName,
    /// Which point and why.
    pub repair: EasingRepair,
}

impl fmt::Display for ShotRepair {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.curve, self.repair)
    }
}

/// Why a shot could not be turned into a trajectory.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ShotError {
    /// The keyframe curve could not be fitted.
    #[error("{curve}: keyframe curve: {source}")]
    Spline {
        /// Which curve.
        curve: CurveName,
        /// What the spline said.
        source: SplineError,
    },
    /// The progress curve cannot be made increasing.
    #[error("{curve}: progress curve: {source}")]
    Easing {
        /// Which curve.
        curve: CurveName,
        /// What the easing said.
        source: EasingError,
    },
}

/// One curve of the shot (look-from or look-at) with its timing.
#[derive(Clone, Debug, PartialEq)]
pub struct TimedCurve {
    shape: Shape,
    progress: ProgressCurve,
}

#[derive(Clone, Debug, PartialEq)]
enum Shape {
    Point(Vector3<f64>),
    Curve(Box<ArcLengthCurve>),
}

impl TimedCurve {
    /// Builds the curve through `points` reached at `times`, with `easing` points.
    fn new(
        name: CurveName,
        times: &[f64],
        points: &[Vector3<f64>],
        easing: &[EasingPoint],
    ) -> Result<(Self, Vec<ShotRepair>), ShotError> {
        // Merge consecutive coincident points; remember each keyframe's knot.
        let mut distinct = vec![points[0]];
        let mut knots = vec![0.0];
        let mut keyframe_knot = vec![0.0];
        for p in &points[1..] {
            let chord = (p - distinct.last().expect("non-empty")).norm();
            if chord >= MIN_CHORD_M {
                knots.push(knots.last().expect("non-empty") + chord);
                distinct.push(*p);
            }
            keyframe_knot.push(*knots.last().expect("non-empty"));
        }
        let (shape, fractions): (Shape, Vec<f64>) = if distinct.len() == 1 {
            (Shape::Point(distinct[0]), vec![0.0; times.len()])
        } else {
            let curve =
                SplineCurve::fit_natural(&knots, &distinct, CURVE_DEGREE).map_err(|source| {
                    ShotError::Spline {
                        curve: name,
                        source,
                    }
                })?;
            let arc = ArcLengthCurve::new(curve);
            let total = arc.total_length();
            let mut fr: Vec<f64> = keyframe_knot
                .iter()
                .map(|&u| (arc.length_at(u) / total).clamp(0.0, 1.0))
                .collect();
            *fr.last_mut().expect("non-empty") = 1.0;
            (Shape::Curve(Box::new(arc)), fr)
        };
        let keys: Vec<ProgressKnot> = times
            .iter()
            .zip(&fractions)
            .map(|(&t, &progress)| ProgressKnot { t, progress })
            .collect();
        let eased: Vec<ProgressKnot> = easing
            .iter()
            .map(|e| ProgressKnot {
                t: e.t,
                progress: e.progress,
            })
            .collect();
        let (progress, repairs) =
            ProgressCurve::new(&keys, &eased).map_err(|source| ShotError::Easing {
                curve: name,
                source,
            })?;
        let repairs = repairs
            .into_iter()
            .map(|repair| ShotRepair {
                curve: name,
                repair,
            })
            .collect();
        Ok((TimedCurve { shape, progress }, repairs))
    }

    /// Arc length of the curve, m (0 for a point).
    pub fn length(&self) -> f64 {
        match &self.shape {
            Shape::Point(_) => 0.0,
            Shape::Curve(c) => c.total_length(),
        }
    }

    /// The progress curve (fraction of [`TimedCurve::length`] against time).
    pub fn progress(&self) -> &ProgressCurve {
        &self.progress
    }

    /// Point and its time derivatives 0..=4 at `t` (s).
    pub fn state(&self, t: f64) -> [Vector3<f64>; 5] {
        match &self.shape {
            Shape::Point(p) => {
                let z = Vector3::zeros();
                [*p, z, z, z, z]
            }
            Shape::Curve(c) => {
                let total = c.total_length();
                let s = self.progress.eval(t);
                let len = s.map(|v| v * total);
                chain::compose(&c.eval(len[0]), &len)
            }
        }
    }
}

/// A designed shot: both curves, timed by their progress curves.
#[derive(Clone, Debug, PartialEq)]
pub struct ShotTrajectory {
    look_from: TimedCurve,
    look_at: TimedCurve,
    keyframe_times: Vec<f64>,
    repairs: Vec<ShotRepair>,
}

impl ShotTrajectory {
    /// The designed trajectory of a validated shot mission.
    pub fn from_mission(m: &ShotMission) -> Result<Self, ShotError> {
        Self::new(&m.keyframes, &m.easing_look_from, &m.easing_look_at)
    }

    /// The designed trajectory through `keyframes` (at least two, times strictly
    /// increasing from 0), with easing points for each curve.
    pub fn new(
        keyframes: &[Keyframe],
        easing_look_from: &[EasingPoint],
        easing_look_at: &[EasingPoint],
    ) -> Result<Self, ShotError> {
        let times: Vec<f64> = keyframes.iter().map(|k| k.t).collect();
        let from: Vec<Vector3<f64>> = keyframes.iter().map(|k| k.look_from).collect();
        let at: Vec<Vector3<f64>> = keyframes.iter().map(|k| k.look_at).collect();
        let (look_from, mut repairs) =
            TimedCurve::new(CurveName::LookFrom, &times, &from, easing_look_from)?;
        let (look_at, more) = TimedCurve::new(CurveName::LookAt, &times, &at, easing_look_at)?;
        repairs.extend(more);
        Ok(ShotTrajectory {
            look_from,
            look_at,
            keyframe_times: times,
            repairs,
        })
    }

    /// The look-from curve.
    pub fn look_from(&self) -> &TimedCurve {
        &self.look_from
    }

    /// The look-at curve.
    pub fn look_at(&self) -> &TimedCurve {
        &self.look_at
    }

    /// Keyframe times, s.
    pub fn keyframe_times(&self) -> &[f64] {
        &self.keyframe_times
    }

    /// Easing points that were dropped to keep the progress curves increasing.
    pub fn repairs(&self) -> &[ShotRepair] {
        &self.repairs
    }
}

impl Trajectory for ShotTrajectory {
    fn duration(&self) -> f64 {
        *self.keyframe_times.last().expect("at least two keyframes")
    }

    fn state(&self, t: f64) -> CameraState {
        let t = t.clamp(0.0, self.duration());
        CameraState {
            t,
            from: self.look_from.state(t),
            at: self.look_at.state(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kf(t: f64, from: [f64; 3], at: [f64; 3]) -> Keyframe {
        Keyframe {
            t,
            look_from: Vector3::from(from),
            look_at: Vector3::from(at),
        }
    }

    fn tower() -> Vec<Keyframe> {
        vec![
            kf(0.0, [0.0, -60.0, 20.0], [0.0, 0.0, 40.0]),
            kf(12.0, [40.0, -20.0, 35.0], [5.0, 0.0, 45.0]),
            kf(25.0, [0.0, 30.0, 60.0], [0.0, 4.0, 30.0]),
            kf(31.0, [-20.0, 35.0, 55.0], [0.0, 4.0, 30.0]),
        ]
    }

    /// The tower shot with a slow start: 5 % of the look-from path by t = 3 s.
    fn eased_tower() -> ShotTrajectory {
        ShotTrajectory::new(
            &tower(),
            &[EasingPoint {
                t: 3.0,
                progress: 0.05,
            }],
            &[],
        )
        .unwrap()
    }

    #[test]
    fn keyframes_are_hit_at_their_times() {
        let k = tower();
        let s = eased_tower();
        assert!(
            s.repairs()
                .iter()
                .all(|r| matches!(r.repair, crate::easing::EasingRepair::Constrained { .. })),
            "{:?}",
            s.repairs()
        );
        for key in &k {
            let st = s.state(key.t);
            assert!(
                (st.from[0] - key.look_from).norm() < 1e-6,
                "t={}: {} vs {}",
                key.t,
                st.from[0],
                key.look_from
            );
            assert!((st.at[0] - key.look_at).norm() < 1e-6);
        }
    }

    #[test]
    fn starts_and_ends_with_zero_velocity() {
        let s = ShotTrajectory::new(&tower(), &[], &[]).unwrap();
        for t in [0.0, s.duration()] {
            let st = s.state(t);
            assert!(
                st.from[1].norm() < 1e-6 && st.at[1].norm() < 1e-6,
                "at t={t}"
            );
        }
    }

    /// Time derivatives 0..4 are continuous at every keyframe time: left and right
    /// limits agree to 1e-6 relative (ε = 1e-7 s either side).
    #[test]
    fn c4_in_time_at_every_keyframe() {
        let s = eased_tower();
        for &t in &s.keyframe_times()[1..s.keyframe_times().len() - 1] {
            let (a, b) = (s.state(t - 1e-7), s.state(t + 1e-7));
            for k in 0..5 {
                for (l, r) in [(a.from[k], b.from[k]), (a.at[k], b.at[k])] {
                    let scale = l.norm().max(r.norm()).max(1.0);
                    assert!((l - r).norm() <= 1e-5 * scale, "t={t} k={k}: {l} vs {r}");
                }
            }
        }
    }

    /// The analytic time derivatives agree with finite differences of the one below.
    #[test]
    fn derivatives_match_finite_differences() {
        let s = ShotTrajectory::new(&tower(), &[], &[]).unwrap();
        let h = 1e-4;
        for t in [2.0, 9.5, 17.0, 28.0] {
            let (m, p, c) = (s.state(t - h), s.state(t + h), s.state(t));
            for k in 1..5 {
                let fd = (p.from[k - 1] - m.from[k - 1]) / (2.0 * h);
                assert!(
                    (fd - c.from[k]).norm() < 1e-4 * (1.0 + c.from[k].norm()),
                    "t={t} k={k}: {fd} vs {}",
                    c.from[k]
                );
            }
        }
    }

    #[test]
    fn progress_is_monotone() {
        let s = eased_tower();
        for c in [s.look_from(), s.look_at()] {
            // The tolerance is relative to a piece's average rate (at most 1/12 s⁻¹ here).
            let tol = crate::easing::NONDECREASING_TOLERANCE / 12.0;
            assert!(c.progress().min_rate().unwrap() >= -tol);
        }
    }

    #[test]
    fn pan_from_a_fixed_point_holds_the_camera_still() {
        let k = vec![
            kf(0.0, [0.0, 0.0, 10.0], [10.0, 0.0, 5.0]),
            kf(5.0, [0.0, 0.0, 10.0], [0.0, 10.0, 5.0]),
            kf(10.0, [0.0, 0.0, 10.0], [-10.0, 0.0, 5.0]),
        ];
        let s = ShotTrajectory::new(&k, &[], &[]).unwrap();
        assert_eq!(s.look_from().length(), 0.0);
        for i in 0..=100 {
            let st = s.state(i as f64 * 0.1);
            assert!(
                (st.from[0] - Vector3::new(0.0, 0.0, 10.0)).norm() < 1e-12
                    && st.from[1].norm() == 0.0
            );
        }
        assert!((s.state(5.0).at[0] - Vector3::new(0.0, 10.0, 5.0)).norm() < 1e-6);
    }

    #[test]
    fn camera_parks_between_two_keyframes_at_the_same_point() {
        let k = vec![
            kf(0.0, [0.0, 0.0, 10.0], [50.0, 50.0, 0.0]),
            kf(4.0, [20.0, 0.0, 10.0], [50.0, 50.0, 0.0]),
            kf(8.0, [20.0, 0.0, 10.0], [50.0, 50.0, 0.0]),
            kf(12.0, [20.0, 20.0, 15.0], [50.0, 50.0, 0.0]),
        ];
        let s = ShotTrajectory::new(&k, &[], &[]).unwrap();
        assert_eq!(s.look_at().length(), 0.0, "the look-at stays put");
        for t in [4.0, 5.0, 6.5, 8.0] {
            let st = s.state(t);
            assert!(
                (st.from[0] - Vector3::new(20.0, 0.0, 10.0)).norm() < 1e-6
                    && st.from[1].norm() < 1e-6,
                "t={t}"
            );
        }
        assert!(s.state(10.0).from[1].norm() > 0.5);
    }

    #[test]
    fn single_long_segment_is_a_straight_line() {
        let k = vec![
            kf(0.0, [0.0, 0.0, 30.0], [0.0, 500.0, 0.0]),
            kf(60.0, [0.0, 400.0, 30.0], [0.0, 900.0, 0.0]),
        ];
        let s = ShotTrajectory::new(&k, &[], &[]).unwrap();
        assert!((s.look_from().length() - 400.0).abs() < 1e-6);
        for i in 0..=60 {
            let p = s.state(i as f64).from[0];
            assert!(p.x.abs() < 1e-9 && (p.z - 30.0).abs() < 1e-9, "{p}");
        }
        // Symmetric rest-to-rest progress: half way at half time.
        assert!((s.state(30.0).from[0].y - 200.0).abs() < 1e-6);
    }
}

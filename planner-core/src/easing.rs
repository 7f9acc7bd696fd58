//! Progress (easing) curves: how far along its path a curve is at each time.
//!
//! A [`ProgressCurve`] maps time `t` (s) to progress `σ(t) ∈ [0, 1]`, the fraction of the
//! path's arc length covered. It passes through the keyframe knots (keyframe `i` is reached
//! at its time `tᵢ`, at the arc-length fraction of its point) and through the operator's
//! easing points, and is C4 in time.
//!
//! Construction, and every choice made:
//! - The curve is split into **pieces** at keyframes where the path does not move (two
//!   consecutive keyframes at the same point, e.g. a pan from a fixed look-from): there the
//!   progress is held constant. Each moving piece is a minimum-snap spline of degree 9
//!   ([`crate::spline`]) in time through its knots. At the start and the end of the shot
//!   its derivatives 1 to 3 ([`HOVER_ORDER`]) are zero: the camera's velocity,
//!   acceleration and jerk vanish there, so the shot begins and ends in a hover and a
//!   vehicle hovering at the first pose starts it without a step in attitude (mission
//!   format, "Timing conventions"; the 4th derivative stays free). Where a piece meets a
//!   hold, derivatives 1 to 4 are zero, so it joins the hold C4. Degree 9 rather than 7
//!   because a single segment between two holds has ten end conditions.
//!   The price of resting ends with the keyframes' times fixed: the curve must catch up
//!   with the average rate inside the first interval and give it back in the last, and
//!   the minimum-snap spline spreads that swing over the shot. On evenly spaced knots the
//!   rate peaks at about 2.1× the average (1.36× with the rate alone zero at the ends)
//!   and falls to zero at the middle knot of four intervals (the unconstrained curve dips
//!   1.4 % backwards there and is refitted, below). Zeroing the 4th derivative too, tried
//!   before, swings further still.
//! - The curve must increase inside each moving piece. Easing points that cannot lie on an
//!   increasing curve (progress not strictly between the neighbouring knots, or inside a
//!   hold) are **dropped** ([`EasingRepair::Dropped`]). When the minimum-snap spline through
//!   the remaining knots would go backwards somewhere (typically just after a rest end, or
//!   between knots with very different rates), the piece is **repaired**: refitted as the
//!   minimum-snap spline with `σ' ≥ 0` at [`MONOTONE_CONSTRAINTS`] points per segment and the sign of the first free derivative at each end that keeps the curve increasing next to it, a QP
//!   solved with Clarabel ([`EasingRepair::Constrained`]). Such a curve may touch zero rate
//!   (the camera pauses) but never reverses. If even that fails, the piece moves rest to
//!   rest between its knots ([`Spline::rest_to_rest`], [`EasingRepair::StopAtKnots`]):
//!   always increasing and C4, at the price of stopping at every knot.

use crate::spline::{EndConditions, Spline, SplineError};

/// Degree of the progress splines.
pub const PROGRESS_DEGREE: usize = 9;

/// Highest derivative of a progress curve that is zero at the start and the end of a shot:
/// rate, acceleration and jerk, so the camera starts and ends in a hover (mission format,
/// "Timing conventions").
pub const HOVER_ORDER: usize = 3;

/// The end conditions of a moving piece at the start or the end of the shot: derivatives
/// 1..=[`HOVER_ORDER`] zero.
pub fn hover_end() -> Vec<(usize, f64)> {
    (1..=HOVER_ORDER).map(|k| (k, 0.0)).collect()
}

/// Progress differences at or below this count as "no movement" (a hold).
pub const HOLD_EPSILON: f64 = 1e-9;

/// A point the progress curve passes through: progress `progress` (fraction) at `t` (s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProgressKnot {
    /// Time from the start of the shot, s.
    pub t: f64,
    /// Fraction of the path's arc length, in [0, 1].
    pub progress: f64,
}

/// Inequality points per segment of the monotone refit, tried in turn until the QP solves
/// and the result passes the dense check (the interior-point solver occasionally stops on
/// a numerical error for one grid and not for the next).
pub const MONOTONE_CONSTRAINTS: [usize; 4] = [48, 64, 96, 128];

/// What was changed to keep a progress curve increasing.
#[derive(Clone, Debug, PartialEq)]
pub enum EasingRepair {
    /// An easing point was dropped.
    Dropped {
        /// Index of the easing point in the list the curve was built from.
        index: usize,
        /// The dropped point.
        knot: ProgressKnot,
        /// Why it was dropped.
        reason: String,
    },
    /// The minimum-snap curve of a piece went backwards and was refitted with σ' ≥ 0.
    Constrained {
        /// Start of the piece, s.
        t_start: f64,
        /// End of the piece, s.
        t_end: f64,
        /// Where the unconstrained curve went backwards most, s.
        t_backwards: f64,
    },
    /// Neither the minimum-snap curve nor its constrained refit could be made increasing:
    /// the piece stops (C4, at rest) at every knot and moves rest to rest between them.
    StopAtKnots {
        /// Start of the piece, s.
        t_start: f64,
        /// End of the piece, s.
        t_end: f64,
        /// Where the unconstrained curve went backwards most, s.
        t_backwards: f64,
    },
}

impl std::fmt::Display for EasingRepair {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EasingRepair::Dropped {
                index,
                knot,
                reason,
            } => {
                write!(
                    f,
                    "easing point {index} (t = {} s, progress = {}) dropped: {reason}",
                    knot.t, knot.progress
                )
            }
            EasingRepair::Constrained {
                t_start,
                t_end,
                t_backwards,
            } => write!(
                f,
                "progress between t = {t_start:.2} s and {t_end:.2} s would have gone backwards near t = {t_backwards:.2} s; \
                 refitted as the smoothest non-decreasing curve"
            ),
            EasingRepair::StopAtKnots {
                t_start,
                t_end,
                t_backwards,
            } => write!(
                f,
                "progress between t = {t_start:.2} s and {t_end:.2} s would have gone backwards near t = {t_backwards:.2} s \
                 and no smooth increasing curve was found; the camera now comes to rest at every keyframe and easing point \
                 of that stretch — space keyframe times in proportion to the distances to fly smoothly"
            ),
        }
    }
}

/// A progress curve that cannot be made increasing.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EasingError {
    /// The knots themselves are malformed (times not increasing, progress not in order).
    #[error("progress knots are malformed: {0}")]
    Knots(String),
    /// The spline could not be built.
    #[error(transparent)]
    Spline(#[from] SplineError),
}

#[derive(Clone, Debug, PartialEq)]
enum Piece {
    Hold { t0: f64, t1: f64, value: f64 },
    Moving(Spline),
}

impl Piece {
    fn end(&self) -> f64 {
        match self {
            Piece::Hold { t1, .. } => *t1,
            Piece::Moving(s) => *s.knots().last().expect("spline has knots"),
        }
    }
}

/// A C4 progress curve on `[0, duration]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ProgressCurve {
    pieces: Vec<Piece>,
}

impl ProgressCurve {
    /// Builds the curve through `keyframes` (time-ordered, progress non-decreasing from 0 to
    /// 1, or all 0 for a path that never moves) and `easing` (any order). Returns the curve
    /// and the easing points it had to drop.
    pub fn new(
        keyframes: &[ProgressKnot],
        easing: &[ProgressKnot],
    ) -> Result<(Self, Vec<EasingRepair>), EasingError> {
        if keyframes.len() < 2 {
            return Err(EasingError::Knots(format!(
                "need at least 2 keyframe knots, got {}",
                keyframes.len()
            )));
        }
        for (i, w) in keyframes.windows(2).enumerate() {
            if w[1].t.partial_cmp(&w[0].t) != Some(std::cmp::Ordering::Greater) {
                return Err(EasingError::Knots(format!(
                    "keyframe {} time {} is not after {}",
                    i + 1,
                    w[1].t,
                    w[0].t
                )));
            }
            if w[1].progress < w[0].progress - HOLD_EPSILON {
                return Err(EasingError::Knots(format!(
                    "keyframe {} progress decreases",
                    i + 1
                )));
            }
        }
        let mut repairs = Vec::new();
        // Assign each easing point to the keyframe interval it falls in; drop the ones that
        // cannot be on an increasing curve.
        let mut per_interval: Vec<Vec<(usize, ProgressKnot)>> =
            vec![Vec::new(); keyframes.len() - 1];
        let mut order: Vec<usize> = (0..easing.len()).collect();
        order.sort_by(|&a, &b| easing[a].t.total_cmp(&easing[b].t));
        for idx in order {
            let e = easing[idx];
            let interval = keyframes
                .windows(2)
                .position(|w| e.t > w[0].t && e.t < w[1].t);
            let Some(k) = interval else {
                repairs.push(EasingRepair::Dropped {
                    index: idx,
                    knot: e,
                    reason: "its time is not strictly between two keyframe times".into(),
                });
                continue;
            };
            let (a, b) = (keyframes[k], keyframes[k + 1]);
            let prev = per_interval[k]
                .last()
                .map_or(a.progress, |p: &(usize, ProgressKnot)| p.1.progress);
            if b.progress - a.progress <= HOLD_EPSILON {
                repairs.push(EasingRepair::Dropped {
                    index: idx,
                    knot: e,
                    reason: "the path does not move between the keyframes around it".into(),
                });
            } else if !(e.progress > prev && e.progress < b.progress) {
                repairs.push(EasingRepair::Dropped {
                    index: idx,
                    knot: e,
                    reason: format!(
                        "its progress {:.4} is not strictly between {:.4} and the next keyframe's {:.4}",
                        e.progress, prev, b.progress
                    ),
                });
            } else {
                per_interval[k].push((idx, e));
            }
        }
        let mut pieces = Vec::new();
        let mut i = 0;
        while i + 1 < keyframes.len() {
            if keyframes[i + 1].progress - keyframes[i].progress <= HOLD_EPSILON {
                pieces.push(Piece::Hold {
                    t0: keyframes[i].t,
                    t1: keyframes[i + 1].t,
                    value: keyframes[i].progress,
                });
                i += 1;
                continue;
            }
            let mut j = i + 1;
            while j + 1 < keyframes.len()
                && keyframes[j + 1].progress - keyframes[j].progress > HOLD_EPSILON
            {
                j += 1;
            }
            let eased: Vec<ProgressKnot> =
                per_interval[i..j].iter().flatten().map(|e| e.1).collect();
            let end_condition = |shot_end: bool| {
                if shot_end {
                    hover_end()
                } else {
                    EndConditions::rest().start
                }
            };
            let ends = EndConditions {
                start: end_condition(i == 0),
                end: end_condition(j + 1 == keyframes.len()),
            };
            pieces.push(Piece::Moving(fit_monotone(
                &keyframes[i..=j],
                &eased,
                &ends,
                &mut repairs,
            )?));
            i = j;
        }
        Ok((ProgressCurve { pieces }, repairs))
    }

    /// Duration covered, s.
    pub fn duration(&self) -> f64 {
        self.pieces.last().map_or(0.0, Piece::end)
    }

    /// Progress and its time derivatives 1..=4 at `t` (s; 1/s, 1/s², …), clamped to the
    /// curve's time range.
    pub fn eval(&self, t: f64) -> [f64; 5] {
        let t = t.clamp(0.0, self.duration());
        let piece = self
            .pieces
            .iter()
            .find(|p| t <= p.end())
            .unwrap_or_else(|| self.pieces.last().expect("non-empty"));
        match piece {
            Piece::Hold { value, .. } => [*value, 0.0, 0.0, 0.0, 0.0],
            Piece::Moving(s) => s.eval(t),
        }
    }

    /// The smallest first derivative found inside any moving piece (1/s), sampled densely;
    /// positive for a strictly increasing curve. `None` when the curve never moves.
    pub fn min_rate(&self) -> Option<f64> {
        self.pieces
            .iter()
            .filter_map(|p| match p {
                Piece::Moving(s) => Some(min_interior_rate(s).0),
                Piece::Hold { .. } => None,
            })
            .reduce(f64::min)
    }
}

/// Samples per segment when checking monotonicity.
const MONOTONE_SAMPLES: usize = 64;

/// The smallest σ' strictly inside the spline's range (excluding the rest ends, where σ' is
/// zero by construction) and where it happens.
fn min_interior_rate(s: &Spline) -> (f64, f64) {
    let knots = s.knots();
    let mut worst = (f64::INFINITY, knots[0]);
    for seg in 0..knots.len() - 1 {
        let (a, b) = (knots[seg], knots[seg + 1]);
        for k in 0..=MONOTONE_SAMPLES {
            let first = seg == 0 && k == 0;
            let last = seg + 2 == knots.len() && k == MONOTONE_SAMPLES;
            if first || last {
                continue;
            }
            let t = a + (b - a) * k as f64 / MONOTONE_SAMPLES as f64;
            let d = s.eval_in(seg, t)[1];
            if d < worst.0 {
                worst = (d, t);
            }
        }
    }
    worst
}

/// Fits one moving piece through its keyframe and easing knots; refits it with σ' ≥ 0 when
/// the minimum-snap curve goes backwards.
fn fit_monotone(
    keys: &[ProgressKnot],
    eased: &[ProgressKnot],
    ends: &EndConditions,
    repairs: &mut Vec<EasingRepair>,
) -> Result<Spline, EasingError> {
    let (t_start, t_end) = (keys[0].t, keys[keys.len() - 1].t);
    let mut all: Vec<ProgressKnot> = keys.iter().chain(eased).copied().collect();
    all.sort_by(|a, b| a.t.total_cmp(&b.t));
    let ts: Vec<f64> = all.iter().map(|k| k.t).collect();
    let ys: Vec<f64> = all.iter().map(|k| k.progress).collect();
    let scale = (ys[ys.len() - 1] - ys[0]) / (t_end - t_start);
    let s = Spline::fit(&ts, &ys, PROGRESS_DEGREE, ends)?;
    let (rate, t_backwards) = min_interior_rate(&s);
    // A rate that only touches zero to round-off is still increasing.
    if rate > -1e-9 * scale {
        return Ok(s);
    }
    for samples in MONOTONE_CONSTRAINTS {
        let Ok(constrained) = Spline::fit_nondecreasing(&ts, &ys, PROGRESS_DEGREE, ends, samples)
        else {
            continue;
        };
        if min_interior_rate(&constrained).0 >= -NONDECREASING_TOLERANCE * scale {
            repairs.push(EasingRepair::Constrained {
                t_start,
                t_end,
                t_backwards,
            });
            return Ok(constrained);
        }
    }
    // Last resort, always monotone: stop at every knot.
    let stop_and_go = Spline::rest_to_rest(&ts, &ys)?;
    repairs.push(EasingRepair::StopAtKnots {
        t_start,
        t_end,
        t_backwards,
    });
    Ok(stop_and_go)
}

/// Largest backwards rate accepted from the constrained refit between its constraint
/// points, relative to the piece's average rate.
pub const NONDECREASING_TOLERANCE: f64 = 1e-5;

#[cfg(test)]
mod tests {
    use super::*;

    fn k(t: f64, progress: f64) -> ProgressKnot {
        ProgressKnot { t, progress }
    }

    #[test]
    fn passes_through_knots_starts_and_ends_at_rest() {
        let keys = [k(0.0, 0.0), k(4.0, 0.3), k(10.0, 1.0)];
        let (c, rep) = ProgressCurve::new(&keys, &[k(2.0, 0.1)]).unwrap();
        assert!(
            rep.iter()
                .all(|r| matches!(r, EasingRepair::Constrained { .. })),
            "{rep:?}"
        );
        for kn in keys.iter().chain([k(2.0, 0.1)].iter()) {
            assert!((c.eval(kn.t)[0] - kn.progress).abs() < 1e-9);
        }
        for t in [0.0, 10.0] {
            for d in 1..=HOVER_ORDER {
                assert!(c.eval(t)[d].abs() < 1e-9, "derivative {d} at t = {t}");
            }
        }
        assert!(c.min_rate().unwrap() > -NONDECREASING_TOLERANCE * 0.1);
    }

    /// With the keyframe times fixed, a curve at rest at both ends must catch up with the
    /// average rate inside the first interval and slow down in the last: on evenly spaced
    /// knots the minimum-snap rate swings between about 2.1× the average and (refitted
    /// non-decreasing) zero at the middle knot. Pinned so that a change to the swing shows.
    #[test]
    fn evenly_spaced_knots_swing_about_the_average_rate() {
        let keys: Vec<ProgressKnot> = (0..=4).map(|i| k(i as f64 * 5.0, i as f64 / 4.0)).collect();
        let (c, rep) = ProgressCurve::new(&keys, &[]).unwrap();
        // The unconstrained curve dips to −1.4 % of the average rate at t = 10 s.
        assert!(
            matches!(rep[..], [EasingRepair::Constrained { t_backwards, .. }] if t_backwards == 10.0),
            "{rep:?}"
        );
        let avg = 0.05;
        let rates: Vec<f64> = (0..=2000).map(|i| c.eval(i as f64 * 0.01)[1]).collect();
        let peak = rates.iter().copied().fold(0.0, f64::max);
        assert!(peak > 2.0 * avg && peak < 2.2 * avg, "peak rate {peak}");
        assert!(rates.iter().all(|&r| r >= -NONDECREASING_TOLERANCE * avg));
        for kn in &keys {
            assert!((c.eval(kn.t)[0] - kn.progress).abs() < 1e-6);
        }
    }

    #[test]
    fn the_shot_starts_and_ends_at_rest_to_the_third_derivative() {
        for (keys, easing) in [
            (vec![k(0.0, 0.0), k(10.0, 1.0)], vec![]),
            (
                vec![k(0.0, 0.0), k(4.0, 0.3), k(10.0, 1.0)],
                vec![k(2.0, 0.1)],
            ),
            // Starting and ending with a hold: the moving piece is at rest where it joins it.
            (
                vec![k(0.0, 0.0), k(2.0, 0.0), k(6.0, 1.0), k(8.0, 1.0)],
                vec![],
            ),
        ] {
            let (c, _) = ProgressCurve::new(&keys, &easing).unwrap();
            for t in [0.0, c.duration()] {
                let e = c.eval(t);
                for (d, v) in e.iter().enumerate().skip(1).take(HOVER_ORDER) {
                    assert!(v.abs() < 1e-9, "{keys:?}: derivative {d} at t = {t} is {v}");
                }
            }
            // The 4th derivative is free at a shot's end (zero only next to a hold).
            if keys[1].progress > 0.0 {
                assert!(c.eval(0.0)[4].abs() > 1e-6, "{keys:?}");
            }
        }
    }

    #[test]
    fn monotone_on_even_knots() {
        let keys: Vec<ProgressKnot> = (0..=6).map(|i| k(i as f64 * 3.0, i as f64 / 6.0)).collect();
        let (c, _) = ProgressCurve::new(&keys, &[]).unwrap();
        for i in 1..1800 {
            assert!(c.eval(i as f64 * 0.01)[1] > 0.0);
        }
    }

    #[test]
    fn hold_where_the_path_stays_put_is_c4() {
        // Keyframes 1 and 2 at the same point: a pan from a fixed position.
        let keys = [k(0.0, 0.0), k(3.0, 0.5), k(6.0, 0.5), k(9.0, 1.0)];
        let (c, _) = ProgressCurve::new(&keys, &[]).unwrap();
        for t in [3.0, 4.5, 6.0] {
            let e = c.eval(t);
            assert!((e[0] - 0.5).abs() < 1e-9);
            for d in &e[1..] {
                assert!(d.abs() < 1e-7, "{e:?} at {t}");
            }
        }
        // Continuity of all derivatives across the hold's ends.
        for t in [3.0, 6.0] {
            let (a, b) = (c.eval(t - 1e-7), c.eval(t + 1e-7));
            for i in 0..5 {
                assert!((a[i] - b[i]).abs() < 1e-5, "t={t} i={i}");
            }
        }
    }

    #[test]
    fn path_that_never_moves_holds_zero() {
        let (c, _) = ProgressCurve::new(&[k(0.0, 0.0), k(5.0, 0.0)], &[]).unwrap();
        assert_eq!(c.eval(2.0), [0.0; 5]);
        assert_eq!(c.min_rate(), None);
        assert_eq!(c.duration(), 5.0);
    }

    #[test]
    fn inconsistent_easing_points_are_dropped_and_named() {
        let keys = [k(0.0, 0.0), k(4.0, 0.3), k(10.0, 1.0)];
        // Progress 0.5 before a keyframe at 0.3: cannot be increasing.
        let (c, rep) = ProgressCurve::new(&keys, &[k(3.0, 0.5), k(7.0, 0.6)]).unwrap();
        assert_eq!(rep.len(), 1, "{rep:?}");
        let EasingRepair::Dropped { index, reason, .. } = &rep[0] else {
            panic!("{rep:?}")
        };
        assert_eq!(*index, 0);
        assert!(reason.contains("not strictly between"), "{reason}");
        assert!((c.eval(7.0)[0] - 0.6).abs() < 1e-9);
    }

    #[test]
    fn overshooting_curve_is_refitted_non_decreasing() {
        // Nearly all the distance in a short first interval, then a crawl: the minimum-snap
        // spline overshoots and comes back; the refit never goes backwards.
        let keys = [k(0.0, 0.0), k(0.5, 0.999), k(30.0, 1.0)];
        let ends = EndConditions {
            start: hover_end(),
            end: hover_end(),
        };
        let free = Spline::fit(
            &[0.0, 0.5, 30.0],
            &[0.0, 0.999, 1.0],
            PROGRESS_DEGREE,
            &ends,
        )
        .unwrap();
        assert!(
            min_interior_rate(&free).0 < 0.0,
            "the test needs a curve that overshoots"
        );
        let (c, rep) = ProgressCurve::new(&keys, &[]).unwrap();
        assert!(
            matches!(rep[..], [EasingRepair::Constrained { .. }]),
            "{rep:?}"
        );
        for kn in keys {
            assert!((c.eval(kn.t)[0] - kn.progress).abs() < 1e-6);
        }
        let avg = 1.0 / 30.0;
        for i in 1..30_000 {
            assert!(c.eval(i as f64 * 1e-3)[1] >= -NONDECREASING_TOLERANCE * avg);
        }
    }
}

//! The fine-grid check: the exact non-linear dynamics of a trajectory evaluated at
//! `fine_factor · (N − 1) + 1` instants (or more, for a step ≤ `fine_max_step_s`), uniformly
//! in time, against every limit. A plan slowed down more than [`MAX_SLOWDOWN_DENSITY`]× is
//! checked at the density of the design slowed that much: a shot stretched 37× is not
//! checked 37× more often than the design, only 4×.

use super::limits::{LIMIT_COUNT, Quantity, quantity_of};
use super::problem::RetimeProblem;
use super::progress::ProgressCurve;
use crate::dynamics::flatness::ThrustAxisStatus;
use crate::trajectory::Trajectory;
use serde::Serialize;

/// Where and by how much a limit is exceeded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Violation {
    /// The quantity over its limit.
    pub quantity: Quantity,
    /// Time in the checked trajectory, s.
    pub t_s: f64,
    /// Time in the designed shot (= s·T), s.
    pub t_designed_s: f64,
    /// Normalised excess (fraction of the limit's range, [`super::limits`]).
    pub excess: f64,
}

/// Result of a fine-grid check.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FineCheck {
    /// Instants evaluated.
    pub points: usize,
    /// Largest normalised limit value (≤ 0 when feasible).
    pub worst: f64,
    /// The worst violation, if any limit is exceeded.
    pub violation: Option<Violation>,
    /// Largest |s⁽⁵⁾| over the grid in the scaled unit of the bound (`None` for a
    /// trajectory without a progress curve).
    pub max_fifth_scaled: Option<f64>,
}

impl FineCheck {
    /// No limit exceeded.
    pub fn feasible(&self) -> bool {
        self.violation.is_none()
    }
}

/// How much slower than the design a plan may be before its fine grid stops growing.
pub const MAX_SLOWDOWN_DENSITY: f64 = 4.0;

/// Instants of the fine grid for a plan of `duration_s`: `fine_factor·(N − 1) + 1`, or more
/// so that the step is at most `fine_max_step_s` (for at most [`MAX_SLOWDOWN_DENSITY`] times
/// the designed duration).
pub fn fine_points(problem: &RetimeProblem, duration_s: f64) -> usize {
    let s = problem.settings();
    let span = duration_s.min(MAX_SLOWDOWN_DENSITY * problem.duration_s());
    let by_step = (span / s.fine_max_step_s).ceil() as usize + 1;
    (s.fine_factor * (problem.len() - 1) + 1).max(by_step)
}

/// Checks `trajectory` (the designed shot retimed by `progress`, or the designed shot itself
/// when `progress` is `None`) on the fine grid of `problem`, against the vehicle's limits
/// ([`super::limits`]). The gimbal pitch range is not checked here: it is framing, not
/// flight, and depends on the path's geometry only, so no timing changes it (the plan's
/// feasibility check reports it, [`crate::feasibility::FeasibilityReport::framing`]).
pub fn check_trajectory(
    problem: &RetimeProblem,
    trajectory: &dyn Trajectory,
    progress: Option<&ProgressCurve>,
) -> FineCheck {
    check_core(problem, trajectory, progress, None)
}

/// [`check_trajectory`] that also writes, per optimisation interval [sᵢ, sᵢ₊₁] (i < N − 1),
/// the largest normalised excess of any limit on the fine grid inside it (0 where none) into
/// `excess` (N − 1 entries).
pub fn check_by_interval(
    problem: &RetimeProblem,
    trajectory: &dyn Trajectory,
    progress: Option<&ProgressCurve>,
    excess: &mut [f64],
) -> FineCheck {
    assert_eq!(excess.len(), problem.len() - 1, "one excess per interval");
    check_core(problem, trajectory, progress, Some(excess))
}

/// The fine-grid loop.
fn check_core(
    problem: &RetimeProblem,
    trajectory: &dyn Trajectory,
    progress: Option<&ProgressCurve>,
    mut excess: Option<&mut [f64]>,
) -> FineCheck {
    let intervals = problem.len() - 1;
    if let Some(e) = excess.as_deref_mut() {
        e.fill(0.0);
    }
    let duration = trajectory.duration();
    let points = fine_points(problem, duration);
    let designed_t = problem.duration_s();
    let fifth_scale = problem.duration_s() * problem.dt_ref().powi(4);
    let mut worst = f64::NEG_INFINITY;
    let mut violation: Option<Violation> = None;
    let mut max_fifth: Option<f64> = progress.map(|_| 0.0);
    for k in 0..points {
        let t = duration * k as f64 / (points - 1) as f64;
        let state = trajectory.state(t);
        let s = match progress {
            Some(p) => {
                let a = p.at_time(t);
                if let Some(m) = max_fifth.as_mut() {
                    *m = m.max(a[5].abs() * fifth_scale);
                }
                a[0]
            }
            None => t / duration,
        };
        let flat = problem.dynamics().sample(&state);
        let mut g = problem.limits().values(&flat);
        let quantities: [Quantity; LIMIT_COUNT] = std::array::from_fn(quantity_of);
        if flat.thrust_axis == ThrustAxisStatus::FreeFall {
            // The demanded thrust vanishes (free fall): no attitude flies it; counted as
            // thrust under the minimum, whatever the clamped flatness values say.
            g[0] = f64::INFINITY;
        }
        for j in 0..LIMIT_COUNT {
            let gj = if g[j].is_nan() { f64::INFINITY } else { g[j] };
            if let Some(e) = excess.as_deref_mut()
                && gj > 0.0
            {
                let i = ((s * intervals as f64) as usize).min(intervals - 1);
                e[i] = e[i].max(gj);
            }
            if gj > worst {
                worst = gj;
                if gj > 0.0 {
                    violation = Some(Violation {
                        quantity: quantities[j],
                        t_s: t,
                        t_designed_s: s * designed_t,
                        excess: gj,
                    });
                }
            }
        }
    }
    FineCheck {
        points,
        worst,
        violation,
        max_fifth_scaled: max_fifth,
    }
}

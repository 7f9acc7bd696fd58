//! Uniform time stretch: the designed timing slowed (or sped up) by one factor, s = t/(αT).
//!
//! The smallest feasible factor α is found by bisection on the optimisation grid and then
//! confirmed on the fine grid (α grows by the bisection tolerance until it passes).

use super::check::{FineCheck, Violation, check_trajectory};
use super::limits::quantity_of;
use super::problem::RetimeProblem;
use super::progress::{ProgressCurve, RetimedTrajectory};

/// How a stretch search ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StretchStatus {
    /// `factor` is the smallest feasible one (within the tolerance), confirmed on the fine grid.
    Found,
    /// Even `max_stretch` is infeasible: `violation` says what and where.
    Infeasible {
        /// The worst violation at the largest factor.
        violation: Violation,
    },
}

/// The result of [`fastest_uniform`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stretch {
    /// α: the stretched duration is α·T.
    pub factor: f64,
    /// α·T, s.
    pub duration_s: f64,
    /// How the search ended.
    pub status: StretchStatus,
    /// The fine-grid check of the result.
    pub check: FineCheck,
}

/// The fine-grid check of the uniform stretch by `factor`.
pub fn check_uniform(problem: &RetimeProblem, factor: f64) -> (ProgressCurve, FineCheck) {
    let progress =
        ProgressCurve::uniform(factor * problem.duration_s()).expect("positive duration");
    let traj = RetimedTrajectory::new(problem.designed(), progress.clone());
    let check = check_trajectory(problem, &traj, None);
    (progress, check)
}

/// The smallest uniform stretch factor α ∈ [1/max_rate_multiple, max_stretch] whose timing is
/// feasible: α < 1 when the design could be flown faster.
pub fn fastest_uniform(problem: &RetimeProblem) -> Stretch {
    let settings = problem.settings();
    let tol = settings.stretch_tolerance;
    let feasible = |a: f64| problem.uniform_worst(a).0 <= 0.0;
    let (mut lo, mut hi) = if feasible(1.0) {
        let lo = 1.0 / settings.max_rate_multiple;
        if feasible(lo) { (lo, lo) } else { (lo, 1.0) }
    } else if feasible(settings.max_stretch) {
        (1.0, settings.max_stretch)
    } else {
        let (_, check) = check_uniform(problem, settings.max_stretch);
        let violation = check.violation.unwrap_or_else(|| {
            let (g, i, j) = problem.uniform_worst(settings.max_stretch);
            let t = problem.samples()[i].s * problem.duration_s();
            Violation {
                quantity: quantity_of(j),
                t_s: t * settings.max_stretch,
                t_designed_s: t,
                excess: g,
            }
        });
        return Stretch {
            factor: settings.max_stretch,
            duration_s: settings.max_stretch * problem.duration_s(),
            status: StretchStatus::Infeasible { violation },
            check,
        };
    };
    // Invariant: hi is feasible on the optimisation grid.
    while hi - lo > tol * hi {
        let mid = 0.5 * (lo + hi);
        if feasible(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let mut factor = hi;
    let mut check = check_uniform(problem, factor).1;
    let mut bumps = 0;
    while !check.feasible() && factor < settings.max_stretch {
        factor =
            (factor * (1.0 + 2.0 * tol * (1 << bumps.min(10)) as f64)).min(settings.max_stretch);
        check = check_uniform(problem, factor).1;
        bumps += 1;
    }
    let status = match check.violation {
        None => StretchStatus::Found,
        Some(violation) => StretchStatus::Infeasible { violation },
    };
    Stretch {
        factor,
        duration_s: factor * problem.duration_s(),
        status,
        check,
    }
}

//! Retime: make an infeasible shot feasible by changing only its timing (Roberts & Hanrahan
//! 2016; Roberts 2019 ch. 3), keeping the path and what the camera sees exactly.
//!
//! The path parameter is the designed time normalised to [0, 1]; the decision is the
//! progress curve s(t). [`retime`] is the single entry point:
//!
//! 1. the designed shot is checked on the fine grid ([`check`]); gimbal-pitch violations
//!    depend only on geometry and are reported as [`RetimeStatus::NotFixableByTiming`];
//! 2. the fastest feasible uniform stretch is found by bisection ([`stretch`]);
//! 3. from it, the progress-curve problem (eq. 3.14) is solved as a sequence of Clarabel QPs
//!    ([`sqp`]) with exact Jacobians ([`jacobian`]) of the limits ([`limits`]);
//! 4. the result is rebuilt as a C4 (in fact C5) progress curve ([`progress`]) and checked
//!    again on a grid `fine_factor` times finer; a failure tightens the limits and
//!    re-solves, and after `max_tightenings` the uniform stretch is used instead and the
//!    status says so. A plan is never reported feasible unless the fine grid says it is.

pub mod check;
pub mod jacobian;
pub mod limits;
pub mod problem;
pub mod progress;
pub mod settings;
pub mod sqp;
pub mod stretch;

pub use check::{FineCheck, Violation};
pub use limits::Quantity;
pub use problem::RetimeProblem;
pub use progress::{ProgressCurve, RetimedTrajectory};
pub use settings::{RetimeSettings, SettingsError};
pub use sqp::{Objective, SqpStatus};

use crate::dynamics::DynamicsError;
use crate::mission::RetimeMode;
use crate::trajectory::Trajectory;
use crate::vehicle::Vehicle;
use problem::Scaled;
use serde::Serialize;
use sqp::{Sqp, SqpResult};
use std::time::Instant;
use stretch::{StretchStatus, fastest_uniform};

/// Why the inputs of a retime are unusable.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RetimeError {
    /// A retime setting is out of range.
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// The vehicle or dynamics model is invalid.
    #[error(transparent)]
    Dynamics(#[from] DynamicsError),
    /// The designed shot has no positive finite duration.
    #[error("the designed shot's duration must be a finite number > 0 s, got {0}")]
    Duration(f64),
}

/// Why the plan uses the uniform stretch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "why")]
pub enum StretchReason {
    /// The mission asked for `retime: stretch`.
    Requested,
    /// The QP sequence ended without a feasible iterate.
    NotConverged {
        /// How it ended.
        #[serde(skip)]
        status: SqpStatus,
    },
    /// The retimed curve kept failing the fine-grid check after every tightening.
    FineGridViolation {
        /// The last violation seen.
        violation: Violation,
    },
    /// The retimed timing would take longer than the stretch.
    RetimedSlower {
        /// Duration of the retimed timing, s.
        retimed_duration_s: f64,
    },
}

/// How a retime ended: one variant per outcome.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum RetimeStatus {
    /// The designed timing is feasible: fly it unchanged.
    FeasibleAsDesigned,
    /// The progress-curve solution is feasible on the fine grid.
    Retimed,
    /// The uniform stretch is used.
    Stretched {
        /// Why.
        why: StretchReason,
    },
    /// No timing can make the shot feasible (e.g. the gimbal pitch range, which depends only on
    /// geometry, or a limit still exceeded at the largest stretch).
    NotFixableByTiming {
        /// The quantity over its limit.
        quantity: Quantity,
        /// Where (times in the designed shot) and by how much.
        at: Violation,
    },
    /// The design is infeasible and the mission said `retime: off`.
    InfeasibleRetimeOff {
        /// The worst violation of the design.
        at: Violation,
    },
}

/// The numbers a retime reports (the `retime` object of the JSON report).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RetimeInfo {
    /// `none` (design feasible or not fixable), `progress-curve` or `stretch`.
    pub method: &'static str,
    /// Designed duration T, s.
    pub original_duration_s: f64,
    /// Duration of the plan that would be flown, s (T when nothing flyable was found).
    pub duration_s: f64,
    /// Shortest feasible uniform stretch of the design, s (may be below T when the design
    /// could be flown faster); `None` when no stretch up to `max_stretch` is feasible.
    pub stretch_duration_s: Option<f64>,
    /// Shortest feasible duration along the path found, s: the shortest of the min-time QP
    /// sequence (when `report_fastest`), the stretch and the plan flown; `None` when nothing
    /// feasible was found.
    pub fastest_duration_s: Option<f64>,
    /// Σᵢ(ṡᵢ − ṡ_ref)² over the optimisation samples for the plan flown, 1/s².
    pub objective: f64,
    /// max |ṡ − ṡ_ref| / ṡ_ref over the samples of the plan flown (fraction).
    pub max_sdot_deviation: f64,
    /// QPs solved (all sequences, including the fastest-duration one).
    pub iterations: usize,
    /// Wall-clock time of the whole retime, ms (a measurement for the user, not a contract).
    pub solve_ms: f64,
    /// Whether the plan that would be flown passed the fine-grid check.
    pub feasible: bool,
    /// Why timing cannot fix the shot, when it cannot.
    pub reason: Option<String>,
}

/// The result of [`retime`].
#[derive(Clone, Debug)]
pub struct RetimeOutcome<'a> {
    /// How it ended.
    pub status: RetimeStatus,
    /// The plan to fly when it differs from the design (retimed or stretched).
    pub trajectory: Option<RetimedTrajectory<'a>>,
    /// The report.
    pub info: RetimeInfo,
}

/// A feasible timing found by a QP sequence and confirmed on the fine grid.
struct Confirmed {
    x: Vec<Scaled>,
    progress: ProgressCurve,
}

/// Rebuilds the progress curve of a scaled solution.
pub fn progress_of(
    problem: &RetimeProblem,
    x: &[Scaled],
) -> Result<ProgressCurve, progress::ProgressError> {
    let rates: Vec<f64> = x.iter().map(|xi| problem.physical(xi)[0]).collect();
    // dṡ/ds = s̈/ṡ.
    let slope = |xi: &Scaled| {
        let [s1, s2, _, _] = problem.physical(xi);
        s2 / s1
    };
    ProgressCurve::from_rates(&rates, slope(&x[0]), slope(&x[x.len() - 1]))
}

/// Runs the QP sequence with `objective` from `x0` and confirms it on the fine grid. Where
/// the fine grid finds a limit exceeded between two optimisation samples, the margin of
/// those two samples grows by max(1.5 × the excess, `tighten_step`) (every margin by half a
/// step, none above `max_margin`) and the sequence
/// re-solves from its last iterate (at most `max_tightenings` times). Counts QPs in
/// `iterations`.
fn solve_confirmed(
    problem: &RetimeProblem,
    sqp: &mut Sqp,
    x0: &[Scaled],
    objective: Objective,
    iterations: &mut usize,
) -> Result<Confirmed, StretchReason> {
    let settings = problem.settings();
    let n = problem.len();
    let mut margins = vec![0.0; n];
    let mut excess = vec![0.0; n - 1];
    let mut start = x0.to_vec();
    let mut last = None;
    for _ in 0..=settings.max_tightenings {
        let SqpResult {
            x,
            status,
            iterations: its,
            ..
        } = sqp.solve(&start, &margins, objective);
        *iterations += its;
        if !status.usable() {
            return Err(StretchReason::NotConverged { status });
        }
        match progress_of(problem, &x) {
            Ok(progress) => {
                let traj = RetimedTrajectory::new(problem.designed(), progress.clone());
                let check = check::check_by_interval(problem, &traj, Some(&progress), &mut excess);
                match check.violation {
                    None => return Ok(Confirmed { x, progress }),
                    Some(v) => last = Some(v),
                }
                let global = 0.5 * settings.tighten_step;
                margins.iter_mut().for_each(|m| *m += global);
                for (i, &e) in excess.iter().enumerate() {
                    if e > 0.0 {
                        let raise = (1.5 * e).max(settings.tighten_step) - global;
                        margins[i] += raise;
                        margins[i + 1] += raise;
                    }
                }
                margins
                    .iter_mut()
                    .for_each(|m| *m = m.min(settings.max_margin));
            }
            // The rates do not rebuild into a positive progress curve: tighten everywhere.
            Err(_) => margins
                .iter_mut()
                .for_each(|m| *m = (*m + settings.tighten_step).min(settings.max_margin)),
        }
        start = x;
    }
    Err(match last {
        Some(violation) => StretchReason::FineGridViolation { violation },
        None => StretchReason::NotConverged {
            status: SqpStatus::IterationLimit,
        },
    })
}

fn deviation(x: &[Scaled], big_t: f64) -> (f64, f64) {
    let objective = x.iter().map(|xi| (xi[0] - 1.0).powi(2)).sum::<f64>() / (big_t * big_t);
    let max = x.iter().map(|xi| (xi[0] - 1.0).abs()).fold(0.0, f64::max);
    (objective, max)
}

/// Makes `designed` feasible for `vehicle` by changing only its timing, as `mode` allows.
///
/// Returns an error only for unusable inputs (settings, vehicle, duration); every way the
/// retime itself can end is a [`RetimeStatus`].
pub fn retime<'a>(
    designed: &'a dyn Trajectory,
    vehicle: &Vehicle,
    mode: RetimeMode,
    settings: &RetimeSettings,
) -> Result<RetimeOutcome<'a>, RetimeError> {
    let started = Instant::now();
    let problem = RetimeProblem::new(designed, vehicle, settings)?;
    let big_t = problem.duration_s();
    let n = problem.len();
    let mut info = RetimeInfo {
        method: "none",
        original_duration_s: big_t,
        duration_s: big_t,
        stretch_duration_s: None,
        fastest_duration_s: None,
        objective: 0.0,
        max_sdot_deviation: 0.0,
        iterations: 0,
        solve_ms: 0.0,
        feasible: false,
        reason: None,
    };
    let finish = |mut info: RetimeInfo, status, trajectory| {
        info.solve_ms = started.elapsed().as_secs_f64() * 1e3;
        Ok(RetimeOutcome {
            status,
            trajectory,
            info,
        })
    };

    let (design, gimbal) = check::check_design(&problem);
    if let Some(v) = gimbal {
        info.reason = Some(format!(
            "gimbal pitch outside its range by {:.3}° at designed t = {:.2} s: the path's geometry, not its timing, \
             decides where the camera points; move the look-at or look-from keyframes",
            v.excess.to_degrees(),
            v.t_designed_s
        ));
        return finish(
            info,
            RetimeStatus::NotFixableByTiming {
                quantity: v.quantity,
                at: v,
            },
            None,
        );
    }
    let stretch = fastest_uniform(&problem);
    if let StretchStatus::Found = stretch.status {
        info.stretch_duration_s = Some(stretch.duration_s);
    }
    let mut sqp = Sqp::new(&problem);
    let stretch_x = vec![[1.0 / stretch.factor, 0.0, 0.0, 0.0, 0.0]; n];

    // The fastest duration found: the min-time sequence from `from`, or any feasible timing
    // already known (the stretch, and `known`, the retimed plan) when that is shorter.
    let fastest = |sqp: &mut Sqp, info: &mut RetimeInfo, from: &[Scaled], known: Option<f64>| {
        let shortest_known = match (known, info.stretch_duration_s) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        if !settings.report_fastest {
            info.fastest_duration_s = shortest_known;
            return;
        }
        let found = solve_confirmed(
            &problem,
            sqp,
            from,
            Objective::MinTime,
            &mut info.iterations,
        )
        .ok()
        .map(|c| c.progress.duration());
        info.fastest_duration_s = match (found, shortest_known) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
    };

    if design.feasible() {
        info.feasible = true;
        info.method = "none";
        if stretch.status == StretchStatus::Found {
            fastest(&mut sqp, &mut info, &stretch_x, Some(big_t));
        } else {
            info.fastest_duration_s = Some(big_t);
        }
        return finish(info, RetimeStatus::FeasibleAsDesigned, None);
    }
    let design_violation = design.violation.expect("infeasible design has a violation");
    if mode == RetimeMode::Off {
        info.reason = Some(format!(
            "{} exceeded by {:.1} % at t = {:.2} s and retime is off",
            design_violation.quantity,
            100.0 * design_violation.excess,
            design_violation.t_s
        ));
        return finish(
            info,
            RetimeStatus::InfeasibleRetimeOff {
                at: design_violation,
            },
            None,
        );
    }
    if let StretchStatus::Infeasible { violation } = stretch.status {
        info.reason = Some(format!(
            "{} still exceeded by {:.1} % at designed t = {:.2} s when the shot is slowed {}×: \
             no timing can fix it; change the path",
            violation.quantity,
            100.0 * violation.excess,
            violation.t_designed_s,
            settings.max_stretch
        ));
        return finish(
            info,
            RetimeStatus::NotFixableByTiming {
                quantity: violation.quantity,
                at: violation,
            },
            None,
        );
    }
    let stretch_progress = ProgressCurve::uniform(stretch.duration_s).expect("positive duration");
    let stretched = |mut info: RetimeInfo, why: StretchReason| {
        info.method = "stretch";
        info.duration_s = stretch.duration_s;
        info.feasible = true;
        let (objective, max_dev) = deviation(&stretch_x, big_t);
        info.objective = objective;
        info.max_sdot_deviation = max_dev;
        let traj = RetimedTrajectory::new(designed, stretch_progress.clone());
        finish(info, RetimeStatus::Stretched { why }, Some(traj))
    };
    if mode == RetimeMode::Stretch {
        fastest(&mut sqp, &mut info, &stretch_x, None);
        return stretched(info, StretchReason::Requested);
    }
    let solved = solve_confirmed(
        &problem,
        &mut sqp,
        &stretch_x,
        Objective::Track,
        &mut info.iterations,
    );
    match solved {
        Ok(c) if c.progress.duration() <= stretch.duration_s * (1.0 + 1e-9) => {
            fastest(&mut sqp, &mut info, &c.x, Some(c.progress.duration()));
            let (objective, max_dev) = deviation(&c.x, big_t);
            info.method = "progress-curve";
            info.duration_s = c.progress.duration();
            info.feasible = true;
            info.objective = objective;
            info.max_sdot_deviation = max_dev;
            let traj = RetimedTrajectory::new(designed, c.progress);
            finish(info, RetimeStatus::Retimed, Some(traj))
        }
        Ok(c) => {
            fastest(&mut sqp, &mut info, &c.x, Some(c.progress.duration()));
            stretched(
                info,
                StretchReason::RetimedSlower {
                    retimed_duration_s: c.progress.duration(),
                },
            )
        }
        Err(why) => {
            fastest(&mut sqp, &mut info, &stretch_x, None);
            stretched(info, why)
        }
    }
}

//! Retime: make an infeasible shot feasible by changing only its timing (Roberts & Hanrahan
//! 2016; Roberts 2019 ch. 3), keeping the path and what the camera sees exactly.
//!
//! The path parameter is the designed time normalised to [0, 1]; the decision is the
//! progress curve s(t). [`retime`] is the single entry point:
//!
//! 1. the designed shot is checked on the fine grid ([`check`]) against the vehicle's
//!    limits; a feasible design is answered by this check alone (no QP). The gimbal pitch
//!    range is not a limit here: it is framing, not flight (past it the gimbal is held at its
//!    stop and the vehicle flies on), and it depends only on the path's geometry, so timing
//!    cannot fix it and does not try; the plan's check reports it apart
//!    ([`crate::feasibility::FeasibilityReport::framing`]);
//! 2. the fastest feasible uniform stretch is found by bisection ([`stretch`]) and confirmed
//!    on the fine grid: the start, feasible by construction;
//! 3. from it, the progress-curve problem (eq. 3.14) is solved as a sequence of Clarabel QPs
//!    ([`sqp`]) with exact Jacobians ([`jacobian`]) of the limits ([`limits`]), **feasible
//!    throughout**: a step is taken only when the curve rebuilt from it ([`progress`], C4, in
//!    fact C5) passes the check on a grid `fine_factor` times finer; a refused step raises
//!    the margins where the fine grid failed and shrinks the trust region. Every iterate is
//!    a flyable plan, so the answer is never worse than the stretch, and stopping early (the
//!    iteration budget) only leaves it further from the optimum. On a grid of more than
//!    [`COARSE_SAMPLES`] samples the sequence first runs on that coarse grid, and starts here
//!    from its curve when that passes this grid's check;
//! 4. the fastest duration (`report_fastest`) is the min-time sequence from the plan, with as
//!    many QPs as the plan took (also feasible throughout).
//!
//! The uniform stretch is flown only when no step improved on it
//! ([`StretchReason::NoImprovement`]) or the tracking optimum came out slower than it.
//! A plan is never reported feasible unless the fine grid says it is.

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
use sqp::Sqp;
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
    /// No step of the QP sequence from the stretch improved on it while passing the fine-grid
    /// check.
    NoImprovement,
    /// The retimed timing would take longer than the stretch.
    RetimedSlower {
        /// Duration of the retimed timing, s.
        retimed_duration_s: f64,
    },
}

/// How a retime ended: one variant per outcome. Every outcome is about the vehicle's limits
/// ([`limits`]); the framing (the gimbal pitch range) is not the retime's, since no timing
/// moves where the camera points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum RetimeStatus {
    /// The designed timing keeps the vehicle's limits: fly it unchanged.
    FeasibleAsDesigned,
    /// The progress-curve solution is feasible on the fine grid.
    Retimed,
    /// The uniform stretch is used.
    Stretched {
        /// Why.
        why: StretchReason,
    },
    /// No timing can make the shot feasible: a vehicle limit is still exceeded at the largest
    /// stretch (`max_stretch`).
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
    /// Why timing cannot fix the shot (a vehicle limit still exceeded at the largest
    /// stretch, or the path leaving the airspace), or why it was not retimed (`retime: off`).
    pub reason: Option<String>,
}

impl RetimeInfo {
    /// The report of a retime not attempted because no timing can fix the plan for a reason
    /// outside the retime's limits (a path that leaves the airspace: timing cannot move it):
    /// method `none`, the designed duration `original_duration_s` (s), `feasible` false and
    /// `reason`.
    pub fn not_attempted(original_duration_s: f64, reason: String) -> Self {
        RetimeInfo {
            method: "none",
            original_duration_s,
            duration_s: original_duration_s,
            stretch_duration_s: None,
            fastest_duration_s: None,
            objective: 0.0,
            max_sdot_deviation: 0.0,
            iterations: 0,
            solve_ms: 0.0,
            feasible: false,
            reason: Some(reason),
        }
    }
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

/// A timing confirmed on the fine grid: the scaled samples the QP sequence works on and the
/// progress curve that was checked.
#[derive(Clone)]
struct Confirmed {
    x: Vec<Scaled>,
    progress: ProgressCurve,
}

impl Confirmed {
    /// The uniform stretch by `factor` (feasible when [`fastest_uniform`] found it).
    fn uniform(problem: &RetimeProblem, factor: f64) -> Self {
        Confirmed {
            x: vec![[1.0 / factor, 0.0, 0.0, 0.0, 0.0]; problem.len()],
            progress: ProgressCurve::uniform(factor * problem.duration_s())
                .expect("positive duration"),
        }
    }

    /// `progress` (a curve found on another grid) slowed uniformly by `slow` (≥ 1: its
    /// k-th derivative divided by slowᵏ), sampled at the samples of `problem` and rebuilt from
    /// them (the curve returned is the rebuilt one, to be checked).
    fn lifted(
        problem: &RetimeProblem,
        progress: &ProgressCurve,
        slow: f64,
    ) -> Result<Self, progress::ProgressError> {
        let (big_t, dt) = (problem.duration_s(), problem.dt_ref());
        let x: Vec<Scaled> = problem
            .samples()
            .iter()
            .map(|p| {
                let d = progress.at_time(progress.time_at(p.s));
                let mut xi = [0.0; 5];
                let mut scale = big_t / slow;
                for k in 0..5 {
                    xi[k] = d[k + 1] * scale;
                    scale *= dt / slow;
                }
                xi
            })
            .collect();
        let progress = progress_of(problem, &x)?;
        Ok(Confirmed { x, progress })
    }

    fn duration(&self) -> f64 {
        self.progress.duration()
    }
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

/// Improves the confirmed timing `start` with the QP sequence minimising `objective`, for at
/// most `budget` QPs, taking only steps whose rebuilt progress curve passes the fine-grid
/// check and keeps its 5th derivative within [`FIFTH_RECONSTRUCTION`] × the bound
/// ([`Sqp::solve_accepting`]): the result is `start` or a better timing, always
/// confirmed. Where the fine grid refuses a step because a limit is exceeded between two
/// optimisation samples, the margin of those two samples grows by max(1.5 × the excess,
/// `tighten_step`) (none above `max_margin`), so the next QPs keep away from it. Counts QPs in `iterations`.
fn improve(
    problem: &RetimeProblem,
    sqp: &mut Sqp,
    start: Confirmed,
    objective: Objective,
    budget: usize,
    iterations: &mut usize,
) -> Confirmed {
    let settings = problem.settings();
    let n = problem.len();
    let mut margins = vec![0.0; n];
    let mut excess = vec![0.0; n - 1];
    let mut accepted: Option<ProgressCurve> = None;
    let mut accept = |x: &[Scaled], margins: &mut [f64]| {
        // Rates that do not rebuild into a positive curve: refused, the trust region shrinks.
        let Ok(progress) = progress_of(problem, x) else {
            return false;
        };
        let traj = RetimedTrajectory::new(problem.designed(), progress);
        let check = check::check_by_interval(problem, &traj, Some(traj.progress()), &mut excess);
        let fifth = check.max_fifth_scaled.unwrap_or(0.0);
        if check.feasible() && fifth <= FIFTH_RECONSTRUCTION * settings.fifth_bound_scaled() {
            accepted = Some(traj.progress().clone());
            return true;
        }
        // Only where it failed: a margin raised everywhere on each refusal would pile up over
        // a sequence and leave the optimum well inside every limit (measured: the line
        // shot's tracking optimum 6.14 s, slower than its 6.00 s stretch).
        for (i, &e) in excess.iter().enumerate() {
            if e > 0.0 {
                let raise = (1.5 * e).max(settings.tighten_step);
                margins[i] = (margins[i] + raise).min(settings.max_margin);
                margins[i + 1] = (margins[i + 1] + raise).min(settings.max_margin);
            }
        }
        false
    };
    let r = sqp.solve_accepting(&start.x, &mut margins, objective, budget, &mut accept);
    *iterations += r.iterations;
    match accepted {
        // The last accepted step is the final iterate.
        Some(progress) => Confirmed { x: r.x, progress },
        None => start,
    }
}

/// A step is accepted only when the rebuilt curve's 5th derivative stays within this factor
/// of the QP's bound on the Euler-discrete one (the C5 reconstruction overshoots where the
/// discrete 5th derivative switches sign: 2–6.5× over 100 generated shots at convergence;
/// an iterate short of convergence can be rougher).
pub const FIFTH_RECONSTRUCTION: f64 = 10.0;

/// The grid on which a retime at more than this many samples first solves, to start the fine
/// grid's QP sequence near its optimum.
pub const COARSE_SAMPLES: usize = 100;

/// The best confirmed tracking timing from the stretch `stretch` (factor), and the QPs spent at
/// the grid of `problem`. Above [`COARSE_SAMPLES`] samples, the problem is first solved on
/// that coarser grid; its curve, when it passes this grid's fine check, is the start here
/// (better than the stretch, and a few QPs from this grid's optimum).
fn track(
    problem: &RetimeProblem,
    vehicle: &Vehicle,
    sqp: &mut Sqp,
    factor: f64,
    iterations: &mut usize,
) -> (Confirmed, usize) {
    let settings = problem.settings();
    let stretch = Confirmed::uniform(problem, factor);
    let mut start = stretch.clone();
    if problem.len() > COARSE_SAMPLES {
        let coarse_settings = settings.clone().with_samples(COARSE_SAMPLES);
        let coarse = RetimeProblem::new(problem.designed(), vehicle, &coarse_settings)
            .expect("the settings and vehicle were validated");
        let mut coarse_sqp = Sqp::new(&coarse);
        let found = improve(
            &coarse,
            &mut coarse_sqp,
            Confirmed::uniform(&coarse, factor),
            Objective::Track,
            settings.max_iterations,
            iterations,
        );
        // The coarse curve passed the coarse grid's fine check; this grid's is finer. Slowed
        // by up to 2 % if it must be (each try is one fine check, no QP).
        for slow in [1.0, 1.002, 1.005, 1.01, 1.02] {
            let Ok(lifted) = Confirmed::lifted(problem, &found.progress, slow) else {
                break;
            };
            if lifted.duration() >= stretch.duration() {
                break;
            }
            let traj = RetimedTrajectory::new(problem.designed(), lifted.progress.clone());
            if check::check_trajectory(problem, &traj, Some(traj.progress())).feasible() {
                start = lifted;
                break;
            }
        }
    }
    let before = *iterations;
    let found = improve(
        problem,
        sqp,
        start,
        Objective::Track,
        settings.max_iterations,
        iterations,
    );
    (found, *iterations - before)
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

    let design = check::check_trajectory(&problem, designed, None);
    if design.feasible() {
        // Answered by the check alone; the fastest duration, when asked for, is the fastest
        // uniform stretch (a bisection: no QP).
        info.feasible = true;
        info.fastest_duration_s = Some(big_t);
        if settings.report_fastest {
            let stretch = fastest_uniform(&problem);
            if stretch.status == StretchStatus::Found {
                info.stretch_duration_s = Some(stretch.duration_s);
                info.fastest_duration_s = Some(stretch.duration_s.min(big_t));
            }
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
    let stretch = fastest_uniform(&problem);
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
    info.stretch_duration_s = Some(stretch.duration_s);
    let stretched = Confirmed::uniform(&problem, stretch.factor);
    let flown = |mut info: RetimeInfo, plan: Confirmed, status, method| {
        let (objective, max_dev) = deviation(&plan.x, big_t);
        info.method = method;
        info.duration_s = plan.duration();
        info.feasible = true;
        info.objective = objective;
        info.max_sdot_deviation = max_dev;
        info.fastest_duration_s = Some(
            info.fastest_duration_s
                .unwrap_or(f64::INFINITY)
                .min(plan.duration())
                .min(stretch.duration_s),
        );
        let traj = RetimedTrajectory::new(designed, plan.progress);
        finish(info, status, Some(traj))
    };
    if mode == RetimeMode::Stretch {
        // The stretch is the shortest feasible duration found (no QP sequence is run).
        let why = StretchReason::Requested;
        return flown(info, stretched, RetimeStatus::Stretched { why }, "stretch");
    }
    let mut sqp = Sqp::new(&problem);
    let (plan, qps) = track(
        &problem,
        vehicle,
        &mut sqp,
        stretch.factor,
        &mut info.iterations,
    );
    if settings.report_fastest {
        // The min-time sequence from the plan, stopped after as many QPs as the plan took on
        // this grid: each accepted iterate is confirmed, so stopping early is still a
        // feasible duration, at no more than the retime's cost.
        let fastest = improve(
            &problem,
            &mut sqp,
            plan.clone(),
            Objective::MinTime,
            qps.max(1),
            &mut info.iterations,
        );
        info.fastest_duration_s = Some(fastest.duration());
    }
    if plan.duration() <= stretch.duration_s * (1.0 + 1e-9) && plan.x != stretched.x {
        flown(info, plan, RetimeStatus::Retimed, "progress-curve")
    } else if plan.x == stretched.x {
        let why = StretchReason::NoImprovement;
        flown(info, stretched, RetimeStatus::Stretched { why }, "stretch")
    } else {
        let why = StretchReason::RetimedSlower {
            retimed_duration_s: plan.duration(),
        };
        flown(info, stretched, RetimeStatus::Stretched { why }, "stretch")
    }
}

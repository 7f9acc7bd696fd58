//! The progress-curve problem (eq. 3.14) solved as a sequence of convex QPs with Clarabel.
//!
//! Variables per sample i (scaled, see [`super::problem`]): x₁..x₄ = ṡ, s̈, s⃛, s⁗, x₅ = v
//! (the 5th derivative), and an elastic slack tᵢ ≥ 0 that keeps every QP feasible. Each QP:
//!
//! * objective: the tracking term (1/N)·Σ(x₁ − 1)² (= Σ(ṡ − ṡ_ref)² up to the constant
//!   T²/N) or, for the fastest timing, the second-order model of the duration (1/N)·Σ 1/x₁;
//!   plus the proximal trust-region term (w/N)·Σ((x₁ − x̄₁)/x̄₁)² and the exact penalty
//!   (μ/N)·Σ tᵢ;
//! * C4 continuity, eq. 3.12, xₖ,ᵢ₊₁ − xₖ,ᵢ − xₖ₊₁,ᵢ / x₁,ᵢ = 0 (k = 1..4), with the
//!   factor 1/x₁ quasi-linearised about the current iterate x̄:
//!   xₖ₊₁/x₁ ≈ xₖ₊₁/x̄₁ − x̄ₖ₊₁ (x₁ − x̄₁)/x̄₁². (Dropping the second term gives the paper's
//!   frozen 1/ṡ̄; keeping it makes the continuity error after a step second order, which
//!   the merit function below needs to accept long steps.)
//! * the limits linearised with their exact Jacobian: gⱼ(x̄ᵢ) + ∇gⱼ·(xᵢ − x̄ᵢ) + marginᵢ ≤ tᵢ
//!   (marginᵢ ≥ 0 per sample, raised where the fine-grid check failed);
//! * the progress starts and ends with s̈ = s⃛ = s⁗ = 0 (so does the uniform stretch);
//! * |x₅| ≤ (λ_prop + λ_fixed)·(Δt_ref/τ)⁴ (the eq. 3.18 replacement, [`super::settings`]);
//!   x₁ ∈ [min_rate_fraction, max_rate_multiple].
//!
//! Steps are accepted by the ratio of actual to predicted reduction of the ℓ1 merit
//! f + (μ/N)·(Σᵢ maxⱼ(gⱼ + marginᵢ)⁺ + Σ|continuity residual|); the proximal weight w grows
//! on poor steps and shrinks on good ones; μ grows tenfold (at most three times) when the
//! sequence stalls at a point that still breaks a limit. The sequence stops when an accepted step changes
//! no x₁ by more than `step_tolerance` (relative) and the iterate is feasible.
//! [`Sqp::solve_accepting`] also asks the caller about every step before taking it (the
//! retime: the fine-grid check of the rebuilt curve), so from an acceptable start every
//! iterate is acceptable.
//!
//! Only the limits within `screen_distance` of their bound at an iterate or a trial step are
//! rows of the QP (the merit function always evaluates all of them). The matrices and the
//! Clarabel workspace are rebuilt when that set grows; otherwise later QPs only overwrite
//! values (`update_*`, presolve and zero-dropping disabled).

// Rows and columns are addressed by sample index throughout; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use super::limits::LIMIT_COUNT;
use super::problem::{RetimeProblem, Scaled};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// What the QP sequence minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Objective {
    /// Σ(ṡ − ṡ_ref)²: stay close to the designed timing (eq. 3.14).
    Track,
    /// The duration Σ Δs/ṡ: the fastest timing along the path.
    MinTime,
}

/// How a QP sequence ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SqpStatus {
    /// Small step and feasible on the optimisation grid.
    Converged,
    /// No further decrease of the merit is possible; the iterate is feasible.
    Stationary,
    /// No further decrease is possible but a limit is still exceeded on the grid (a local
    /// minimiser of the violation).
    StationaryInfeasible {
        /// Largest normalised violation.
        violation: f64,
    },
    /// `max_iterations` QPs did not converge.
    IterationLimit,
    /// A QP could not be solved even with a tiny step.
    QpFailure(SolverStatus),
}

impl SqpStatus {
    /// Whether the final iterate is usable (feasible on the optimisation grid).
    pub fn usable(&self) -> bool {
        matches!(self, SqpStatus::Converged | SqpStatus::Stationary)
    }
}

/// The result of one QP sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct SqpResult {
    /// Scaled progress derivatives per sample.
    pub x: Vec<Scaled>,
    /// How it ended.
    pub status: SqpStatus,
    /// QPs solved.
    pub iterations: usize,
    /// Largest normalised limit value (plus margin) on the optimisation grid at `x`.
    pub max_violation: f64,
}

const VARS: usize = 6;
const FIFTH_REG: f64 = 1e-6;
/// Times a solve may multiply the penalty weight by 10 when it stalls at an infeasible point.
const PENALTY_RAISES: usize = 3;

/// The QP-sequence solver of one problem; its workspace is reused by every solve.
pub struct Sqp<'p, 'a> {
    problem: &'p RetimeProblem<'a>,
    n: usize,
    rows: usize,
    rows_eq: usize,
    tri_vals: Vec<f64>,
    tri_to_nz: Vec<usize>,
    a: CscMatrix<f64>,
    p: CscMatrix<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    solver: Option<DefaultSolver<f64>>,
    g: Vec<[f64; LIMIT_COUNT]>,
    jac: Vec<[[f64; 4]; LIMIT_COUNT]>,
    candidate: Vec<Scaled>,
    /// Elastic slacks of the last QP.
    slack: Vec<f64>,
    /// The limits (sample, limit) written into the QP, in row order: those within
    /// `screen_distance` of their bound at an iterate or a candidate of this solve.
    limit_rows: Vec<(usize, usize)>,
    /// `in_qp[i][j]`: limit j of sample i is in `limit_rows`.
    in_qp: Vec<[bool; LIMIT_COUNT]>,
    /// Limit values at the last point the merit function was evaluated at.
    merit_g: Vec<[f64; LIMIT_COUNT]>,
    /// The exact-penalty weight of the current solve, μ/N (raised when the sequence stalls
    /// at an infeasible point).
    mu: f64,
}

fn col(i: usize, k: usize) -> usize {
    VARS * i + k
}

impl<'p, 'a> Sqp<'p, 'a> {
    /// Allocates the workspace for `problem`.
    pub fn new(problem: &'p RetimeProblem<'a>) -> Self {
        let n = problem.len();
        let nv = VARS * n;
        let p = CscMatrix::new(nv, nv, (0..=nv).collect(), (0..nv).collect(), vec![0.0; nv]);
        let mut sqp = Sqp {
            problem,
            n,
            rows: 0,
            rows_eq: 4 * (n - 1) + 6,
            tri_vals: Vec::new(),
            tri_to_nz: Vec::new(),
            a: CscMatrix::zeros((0, nv)),
            p,
            q: vec![0.0; nv],
            b: Vec::new(),
            cones: Vec::new(),
            solver: None,
            g: vec![[0.0; LIMIT_COUNT]; n],
            jac: vec![[[0.0; 4]; LIMIT_COUNT]; n],
            candidate: vec![[0.0; 5]; n],
            slack: vec![0.0; n],
            limit_rows: Vec::new(),
            in_qp: vec![[false; LIMIT_COUNT]; n],
            merit_g: vec![[0.0; LIMIT_COUNT]; n],
            mu: problem.settings().penalty / n as f64,
        };
        sqp.rebuild();
        sqp
    }

    /// Rebuilds the constraint matrix's pattern for the current `limit_rows` (the Clarabel
    /// workspace is then set up again by the next QP).
    fn rebuild(&mut self) {
        let n = self.n;
        self.rows = self.rows_eq + self.limit_rows.len() + n + 2 * n + 2 * n;
        let (ri, ci) = Self::pattern(n, &self.limit_rows);
        let count = ri.len();
        // Values = triplet index + 1, so the CSC order tells where each triplet lands.
        let tag: Vec<f64> = (0..count).map(|t| (t + 1) as f64).collect();
        self.a = CscMatrix::new_from_triplets(self.rows, VARS * n, ri, ci, tag);
        self.tri_to_nz = vec![0; count];
        for (nz, v) in self.a.nzval.iter().enumerate() {
            self.tri_to_nz[*v as usize - 1] = nz;
        }
        self.tri_vals = vec![0.0; count];
        self.b = vec![0.0; self.rows];
        self.cones = vec![
            SupportedConeT::ZeroConeT(self.rows_eq),
            SupportedConeT::NonnegativeConeT(self.rows - self.rows_eq),
        ];
        self.solver = None;
    }

    /// Adds to the QP every limit whose value at `x` (values in `g`) plus its sample's margin
    /// is within `screen_distance` of the bound; returns whether any was added. (The merit
    /// function counts g + margin for every limit, so a left-out limit must never reach it.)
    fn screen(&mut self, g: &[[f64; LIMIT_COUNT]], margins: &[f64]) -> bool {
        let d = self.problem.settings().screen_distance;
        let mut added = false;
        for (i, gi) in g.iter().enumerate() {
            for (j, &v) in gi.iter().enumerate() {
                // NaN (a broken evaluation) counts as near.
                if !self.in_qp[i][j] && (v.is_nan() || v + margins[i] > -d) {
                    self.in_qp[i][j] = true;
                    added = true;
                }
            }
        }
        if added {
            self.limit_rows = (0..self.n)
                .flat_map(|i| (0..LIMIT_COUNT).map(move |j| (i, j)))
                .filter(|&(i, j)| self.in_qp[i][j])
                .collect();
            self.rebuild();
        }
        added
    }

    /// Row and column of every triplet, in the order [`Sqp::fill`] writes the values.
    fn pattern(n: usize, limit_rows: &[(usize, usize)]) -> (Vec<usize>, Vec<usize>) {
        let (mut r, mut c) = (Vec::new(), Vec::new());
        let mut push = |row: usize, column: usize| {
            r.push(row);
            c.push(column);
        };
        for i in 0..n - 1 {
            for k in 0..4 {
                let row = 4 * i + k;
                push(row, col(i + 1, k));
                push(row, col(i, k));
                push(row, col(i, k + 1));
                if k > 0 {
                    push(row, col(i, 0));
                }
            }
        }
        for (e, k) in (1..4).enumerate() {
            push(4 * (n - 1) + e, col(0, k));
            push(4 * (n - 1) + 3 + e, col(n - 1, k));
        }
        let r_nl = 4 * (n - 1) + 6;
        for (row, &(i, _)) in limit_rows.iter().enumerate() {
            for k in 0..4 {
                push(r_nl + row, col(i, k));
            }
            push(r_nl + row, col(i, 5));
        }
        let r_t = r_nl + limit_rows.len();
        for i in 0..n {
            push(r_t + i, col(i, 5));
        }
        let r_v = r_t + n;
        for i in 0..n {
            push(r_v + 2 * i, col(i, 4));
            push(r_v + 2 * i + 1, col(i, 4));
        }
        let r_x = r_v + 2 * n;
        for i in 0..n {
            push(r_x + 2 * i, col(i, 0));
            push(r_x + 2 * i + 1, col(i, 0));
        }
        (r, c)
    }

    fn clarabel_settings(&self) -> DefaultSettings<f64> {
        let tol = self.problem.settings().qp_tolerance;
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .max_iter(self.problem.settings().qp_max_iter)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            // Iterative refinement off: over the Horus shots it changes no outcome (durations
            // agree to 0.01 s) and costs ≈ 25 % of the retime time.
            .iterative_refinement_enable(false)
            .build()
            .expect("valid Clarabel settings")
    }

    /// Writes the QP at iterate `x` (with limit values and Jacobians in `self.g`/`self.jac`).
    fn fill(&mut self, x: &[Scaled], margins: &[f64], w: f64, objective: Objective) {
        let n = self.n;
        let s = self.problem.settings();
        let inv_n = 1.0 / n as f64;
        let mu = self.mu;
        let mut t = 0;
        let mut put = |v: f64| {
            self.tri_vals[t] = v;
            t += 1;
        };
        for i in 0..n - 1 {
            let inv = 1.0 / x[i][0];
            for k in 0..4 {
                // h = xₖ,ᵢ₊₁ − xₖ,ᵢ − xₖ₊₁,ᵢ/x₁,ᵢ linearised at x̄: ∇h·x = x̄ₖ₊₁,ᵢ/x̄₁,ᵢ.
                let d1 = x[i][k + 1] * inv * inv;
                put(1.0);
                put(if k == 0 { -1.0 + d1 } else { -1.0 });
                put(-inv);
                if k > 0 {
                    put(d1);
                }
                self.b[4 * i + k] = x[i][k + 1] * inv;
            }
        }
        for e in 0..6 {
            put(1.0);
            self.b[4 * (n - 1) + e] = 0.0;
        }
        let r_nl = self.rows_eq;
        for (row, &(i, j)) in self.limit_rows.iter().enumerate() {
            let jr = &self.jac[i][j];
            let mut lin = 0.0;
            for k in 0..4 {
                put(jr[k]);
                lin += jr[k] * x[i][k];
            }
            put(-1.0);
            self.b[r_nl + row] = lin - self.g[i][j] - margins[i];
        }
        let r_t = r_nl + self.limit_rows.len();
        let r_v = r_t + n;
        let r_x = r_v + 2 * n;
        let vb = s.fifth_bound_scaled();
        for i in 0..n {
            put(-1.0);
            self.b[r_t + i] = 0.0;
        }
        for i in 0..n {
            put(1.0);
            put(-1.0);
            self.b[r_v + 2 * i] = vb;
            self.b[r_v + 2 * i + 1] = vb;
        }
        for i in 0..n {
            put(1.0);
            put(-1.0);
            self.b[r_x + 2 * i] = s.max_rate_multiple;
            self.b[r_x + 2 * i + 1] = -s.min_rate_fraction;
        }
        for (tri, &nz) in self.tri_to_nz.iter().enumerate() {
            self.a.nzval[nz] = self.tri_vals[tri];
        }
        // Objective: diagonal P, linear q.
        for i in 0..n {
            let xb = x[i][0];
            let (pa, qa) = match objective {
                Objective::Track => (2.0 * inv_n, -2.0 * inv_n),
                Objective::MinTime => (2.0 * inv_n / (xb * xb * xb), -3.0 * inv_n / (xb * xb)),
            };
            let prox = 2.0 * w * inv_n / (xb * xb);
            self.p.nzval[col(i, 0)] = pa + prox;
            self.q[col(i, 0)] = qa - prox * xb;
            for k in 1..4 {
                self.p.nzval[col(i, k)] = 0.0;
                self.q[col(i, k)] = 0.0;
            }
            self.p.nzval[col(i, 4)] = 2.0 * FIFTH_REG * inv_n;
            self.q[col(i, 4)] = 0.0;
            self.p.nzval[col(i, 5)] = 0.0;
            self.q[col(i, 5)] = mu;
        }
    }

    /// Solves the QP written by `fill`; the solution goes to `self.candidate`/`self.slack`.
    fn solve_qp(&mut self) -> SolverStatus {
        match self.solver.as_mut() {
            None => {
                let settings = self.clarabel_settings();
                let solver =
                    DefaultSolver::new(&self.p, &self.q, &self.a, &self.b, &self.cones, settings);
                match solver {
                    Ok(sv) => self.solver = Some(sv),
                    Err(_) => return SolverStatus::NumericalError,
                }
            }
            Some(sv) => {
                let ok = sv.update_P(&self.p.nzval).is_ok()
                    && sv.update_q(&self.q).is_ok()
                    && sv.update_A(&self.a.nzval).is_ok()
                    && sv.update_b(&self.b).is_ok();
                if !ok {
                    return SolverStatus::NumericalError;
                }
            }
        }
        let sv = self.solver.as_mut().expect("solver set above");
        sv.solve();
        let status = sv.solution.status;
        if matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            for i in 0..self.n {
                for k in 0..5 {
                    self.candidate[i][k] = sv.solution.x[col(i, k)];
                }
                self.slack[i] = sv.solution.x[col(i, 5)].max(0.0);
            }
        }
        debug_assert_eq!(self.rows, self.b.len());
        status
    }

    fn objective_value(x: &[Scaled], objective: Objective) -> f64 {
        let inv_n = 1.0 / x.len() as f64;
        match objective {
            Objective::Track => x.iter().map(|xi| (xi[0] - 1.0).powi(2)).sum::<f64>() * inv_n,
            Objective::MinTime => x.iter().map(|xi| 1.0 / xi[0]).sum::<f64>() * inv_n,
        }
    }

    fn model_value(x: &[Scaled], xbar: &[Scaled], objective: Objective) -> f64 {
        match objective {
            Objective::Track => Self::objective_value(x, objective),
            Objective::MinTime => {
                let inv_n = 1.0 / x.len() as f64;
                x.iter()
                    .zip(xbar)
                    .map(|(xi, xb)| {
                        let (d, b) = (xi[0] - xb[0], xb[0]);
                        1.0 / b - d / (b * b) + d * d / (b * b * b)
                    })
                    .sum::<f64>()
                    * inv_n
            }
        }
    }

    /// Σ of per-sample worst (g + margin)⁺ and the largest one, at `x` (every limit, in the
    /// QP or not); the values go to `merit_g`.
    fn violation(&mut self, x: &[Scaled], margins: &[f64]) -> (f64, f64) {
        let mut sum = 0.0;
        let mut max = 0.0f64;
        for (i, xi) in x.iter().enumerate() {
            let g = self.problem.values(i, xi);
            self.merit_g[i] = g;
            let worst = g.iter().fold(f64::NEG_INFINITY, |a, &b| {
                a.max(if b.is_nan() { f64::INFINITY } else { b })
            });
            let v = (worst + margins[i]).max(0.0);
            sum += v;
            max = max.max(v);
        }
        (sum, max)
    }

    fn continuity_residual(x: &[Scaled]) -> f64 {
        let mut r = 0.0;
        for i in 0..x.len() - 1 {
            for k in 0..4 {
                r += (x[i + 1][k] - x[i][k] - x[i][k + 1] / x[i][0]).abs();
            }
        }
        r
    }

    fn merit(&mut self, x: &[Scaled], margins: &[f64], objective: Objective) -> (f64, f64) {
        let mu = self.mu;
        let (sum, max) = self.violation(x, margins);
        (
            Self::objective_value(x, objective) + mu * (sum + Self::continuity_residual(x)),
            max,
        )
    }

    /// Runs the QP sequence from `x0` (which should satisfy the continuity equalities, e.g. a
    /// uniform stretch), keeping every limit at sample i `margins[i]` (normalised) inside its
    /// bound on the optimisation grid, for at most `max_iterations` QPs.
    pub fn solve(&mut self, x0: &[Scaled], margins: &[f64], objective: Objective) -> SqpResult {
        let mut margins = margins.to_vec();
        let budget = self.problem.settings().max_iterations;
        self.solve_accepting(x0, &mut margins, objective, budget, &mut |_, _| true)
    }

    /// [`Sqp::solve`] in which a step the merit function would accept is taken only if
    /// `accept(candidate, margins)` also says yes (for the retime: the rebuilt curve passes
    /// the fine-grid check). A refusal may raise `margins` (where the fine grid failed); the
    /// step is then rejected, the trust region shrinks and the QP is solved again from the
    /// same iterate. So when `x0` is acceptable every iterate is, and the result (the last
    /// accepted iterate, whatever the status) is too: stopping early, by `budget` QPs or
    /// otherwise, only leaves the timing further from the optimum.
    pub fn solve_accepting(
        &mut self,
        x0: &[Scaled],
        margins: &mut [f64],
        objective: Objective,
        budget: usize,
        accept: &mut dyn FnMut(&[Scaled], &mut [f64]) -> bool,
    ) -> SqpResult {
        assert_eq!(margins.len(), self.n, "one margin per sample");
        let s = self.problem.settings().clone();
        self.mu = s.penalty / self.n as f64;
        let mut raises = 0;
        let mut x = x0.to_vec();
        let mut w = s.initial_trust_weight;
        let (mut phi, mut vmax) = self.merit(&x, margins, objective);
        let mut iterations = 0;
        let mut recompute = true;
        while iterations < budget {
            if recompute {
                for i in 0..self.n {
                    let (g, j) = self.problem.jacobian(i, &x[i]);
                    self.g[i] = g;
                    self.jac[i] = j;
                }
            }
            let g = std::mem::take(&mut self.g);
            self.screen(&g, margins);
            self.g = g;
            self.fill(&x, margins, w, objective);
            let status = self.solve_qp();
            iterations += 1;
            if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                if w < 1e8 {
                    w *= 10.0;
                    recompute = false;
                    continue;
                }
                return SqpResult {
                    x,
                    status: SqpStatus::QpFailure(status),
                    iterations,
                    max_violation: vmax,
                };
            }
            let model = Self::model_value(&self.candidate, &x, objective)
                + self.mu * self.slack.iter().sum::<f64>();
            let pred = phi - model;
            let candidate = std::mem::take(&mut self.candidate);
            let (phi_new, vmax_new) = self.merit(&candidate, margins, objective);
            let ared = phi - phi_new;
            let step = candidate
                .iter()
                .zip(&x)
                .map(|(c, o)| ((c[0] - o[0]) / o[0]).abs())
                .fold(0.0, f64::max);
            if pred <= 1e-12 * phi.abs().max(1e-3) {
                self.candidate = candidate;
                if vmax > s.feasibility_tolerance && raises < PENALTY_RAISES {
                    // Stalled at an infeasible point: the penalty is too weak against the
                    // objective here; raise it and go on from the same iterate.
                    raises += 1;
                    self.mu *= 10.0;
                    (phi, vmax) = self.merit(&x, margins, objective);
                    recompute = false;
                    continue;
                }
                let status = if vmax <= s.feasibility_tolerance {
                    SqpStatus::Stationary
                } else {
                    SqpStatus::StationaryInfeasible { violation: vmax }
                };
                return SqpResult {
                    x,
                    status,
                    iterations,
                    max_violation: vmax,
                };
            }
            let ratio = ared / pred;
            let margin_sum: f64 = margins.iter().sum();
            if ratio >= 0.1 && accept(&candidate, margins) {
                let old = std::mem::replace(&mut x, candidate);
                self.candidate = old;
                phi = phi_new;
                vmax = vmax_new;
                recompute = true;
                if ratio > 0.5 {
                    w = (w / 3.0).max(1e-6);
                } else if ratio < 0.25 {
                    w *= 2.0;
                }
                if step <= s.step_tolerance && vmax <= s.feasibility_tolerance {
                    return SqpResult {
                        x,
                        status: SqpStatus::Converged,
                        iterations,
                        max_violation: vmax,
                    };
                }
            } else if ratio >= 0.1 {
                // The merit function took the step but `accept` did not: the same iterate,
                // with the raised margins (the next QP keeps away from where it failed) or,
                // when none was raised, a smaller step.
                self.candidate = candidate;
                recompute = false;
                (phi, vmax) = self.merit(&x, margins, objective);
                if margins.iter().sum::<f64>() == margin_sum {
                    w *= 4.0;
                }
            } else {
                self.candidate = candidate;
                recompute = false;
                // A limit left out of the QP may be why the step failed: add those near
                // their bound at the candidate and retry with the same trust region.
                let g = std::mem::take(&mut self.merit_g);
                let added = self.screen(&g, margins);
                self.merit_g = g;
                if !added {
                    w *= 4.0;
                }
            }
        }
        SqpResult {
            x,
            status: SqpStatus::IterationLimit,
            iterations,
            max_violation: vmax,
        }
    }
}

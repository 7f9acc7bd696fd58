//! The orienteering problem as the single-commodity-flow integer program of eq. 4.11, on the
//! directed grid graph, solved by HiGHS under a time limit (feature `milp`).
//!
//! Variables: xₐ ∈ {0, 1} per arc (used by the tour), yᵢ ∈ {0, 1} per node (visited; the
//! root's fixed to 1), fₐ ≥ 0 per arc (commodity flow). Maximise Σ rᵢ yᵢ subject to
//! in-degree = out-degree = yᵢ, Σ cₐ xₐ ≤ B, flow conservation Σ_in f − Σ_out f = yᵢ at every
//! node but the root (the root ships one unit to every visited node, which rules out
//! subtours), and fₐ ≤ M xₐ with the tight M = ⌊B / shortest arc⌋ (no tour has more arcs).

use super::grid_graph::GridGraph;

/// How a MILP solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MilpStatus {
    /// Proven optimal (gap within HiGHS' tolerance).
    Optimal,
    /// Stopped at the time limit with an incumbent and a bound.
    TimeLimit,
    /// Stopped at the time limit before any integer solution was found.
    TimeLimitNoSolution,
    /// No tour from the root fits the budget.
    Infeasible,
    /// The solver reported another outcome (numerical trouble, load error).
    SolverError,
    /// Skipped: the `milp` feature is off or the time limit is zero.
    Skipped,
}

/// The result of the orienteering MILP.
#[derive(Clone, Debug, PartialEq)]
pub struct MilpOutcome {
    /// How the solve ended.
    pub status: MilpStatus,
    /// The incumbent as a closed walk of graph nodes (first = last = root), if any.
    pub walk: Option<Vec<usize>>,
    /// Objective of the incumbent, sr.
    pub objective: Option<f64>,
    /// Proven upper bound on the objective, sr.
    pub bound: Option<f64>,
}

impl MilpOutcome {
    /// An outcome for a skipped solve.
    pub fn skipped() -> Self {
        MilpOutcome {
            status: MilpStatus::Skipped,
            walk: None,
            objective: None,
            bound: None,
        }
    }
}

/// The tight big-M: the most arcs any tour within `budget_m` can use.
pub fn big_m(graph: &GridGraph, budget_m: f64) -> f64 {
    let shortest = graph
        .arcs()
        .map(|(_, _, c)| c)
        .fold(f64::INFINITY, f64::min);
    if shortest.is_finite() && shortest > 0.0 {
        (budget_m / shortest).floor().max(1.0)
    } else {
        1.0
    }
}

/// Solves eq. 4.11 on `graph` with node rewards `reward` (sr), from `root`, within
/// `budget_m` (m), for at most `time_limit_s` seconds. `start` is an optional closed walk
/// (simple cycle through the root, first = last) handed to the solver as incumbent.
#[cfg(feature = "milp")]
pub fn solve(
    graph: &GridGraph,
    reward: &[f64],
    root: usize,
    budget_m: f64,
    time_limit_s: f64,
    start: Option<&[usize]>,
) -> MilpOutcome {
    use highs::{ColProblem, HighsModelStatus, Sense};
    let n = graph.nodes();
    let arcs: Vec<(usize, usize, f64)> = graph.arcs().collect();
    let m = big_m(graph, budget_m);
    let mut pb = ColProblem::new();
    let out_rows: Vec<_> = (0..n).map(|_| pb.add_row(0.0..=0.0)).collect();
    let in_rows: Vec<_> = (0..n).map(|_| pb.add_row(0.0..=0.0)).collect();
    let flow_rows: Vec<_> = (0..n)
        .map(|i| (i != root).then(|| pb.add_row(0.0..=0.0)))
        .collect();
    let budget_row = pb.add_row(..=budget_m);
    let link_rows: Vec<_> = arcs.iter().map(|_| pb.add_row(..=0.0)).collect();
    // x columns.
    for (a, &(i, j, c)) in arcs.iter().enumerate() {
        pb.add_integer_column(
            0.0,
            0.0..=1.0,
            [
                (out_rows[i], 1.0),
                (in_rows[j], 1.0),
                (budget_row, c),
                (link_rows[a], -m),
            ],
        );
    }
    // y columns.
    for i in 0..n {
        let mut f = vec![(out_rows[i], -1.0), (in_rows[i], -1.0)];
        if let Some(r) = flow_rows[i] {
            f.push((r, -1.0));
        }
        let lo = if i == root { 1.0 } else { 0.0 };
        pb.add_integer_column(reward[i], lo..=1.0, f);
    }
    // f columns: flow in minus flow out at node j.
    for (a, &(i, j, _)) in arcs.iter().enumerate() {
        let mut f = vec![(link_rows[a], 1.0)];
        if let Some(r) = flow_rows[j] {
            f.push((r, 1.0));
        }
        if let Some(r) = flow_rows[i] {
            f.push((r, -1.0));
        }
        pb.add_column(0.0, 0.0..=m, f);
    }
    let mut model = pb.optimise(Sense::Maximise);
    model.make_quiet();
    model.set_option("time_limit", time_limit_s);
    model.set_option("threads", 1);
    if let Some(walk) = start.and_then(|w| start_vector(&arcs, n, root, w)) {
        model.set_solution(Some(&walk), None, None, None);
    }
    let solved = model.solve();
    let status = solved.status();
    let has_solution = matches!(
        solved.primal_solution_status(),
        highs::HighsSolutionStatus::Feasible
    );
    let bound = solved
        .double_info_value(c"mip_dual_bound")
        .ok()
        .filter(|b| b.is_finite());
    let (walk, objective) = if has_solution {
        let x = solved.get_solution();
        let cols = x.columns();
        let mut succ = vec![usize::MAX; n];
        for (a, &(i, j, _)) in arcs.iter().enumerate() {
            if cols[a] > 0.5 {
                succ[i] = j;
            }
        }
        let mut walk = vec![root];
        let mut v = root;
        while succ[v] != usize::MAX && walk.len() <= n {
            v = succ[v];
            walk.push(v);
            if v == root {
                break;
            }
        }
        if walk.len() == 1 {
            walk.push(root);
        }
        (Some(walk), Some(solved.objective_value()))
    } else {
        (None, None)
    };
    let status = match status {
        HighsModelStatus::Optimal => MilpStatus::Optimal,
        HighsModelStatus::ReachedTimeLimit if has_solution => MilpStatus::TimeLimit,
        HighsModelStatus::ReachedTimeLimit => MilpStatus::TimeLimitNoSolution,
        HighsModelStatus::Infeasible => MilpStatus::Infeasible,
        _ => MilpStatus::SolverError,
    };
    MilpOutcome {
        status,
        walk,
        objective,
        bound,
    }
}

/// Without the `milp` feature the solver is skipped.
#[cfg(not(feature = "milp"))]
pub fn solve(
    _graph: &GridGraph,
    _reward: &[f64],
    _root: usize,
    _budget_m: f64,
    _time_limit_s: f64,
    _start: Option<&[usize]>,
) -> MilpOutcome {
    MilpOutcome::skipped()
}

/// The column vector (x, y, f) of a simple closed walk, or `None` when the walk repeats a
/// node or uses a missing arc.
#[cfg(feature = "milp")]
fn start_vector(
    arcs: &[(usize, usize, f64)],
    n: usize,
    root: usize,
    walk: &[usize],
) -> Option<Vec<f64>> {
    if walk.first() != Some(&root) || walk.last() != Some(&root) || walk.len() < 3 {
        return None;
    }
    let inner = &walk[..walk.len() - 1];
    let mut seen = vec![false; n];
    if inner.iter().any(|&v| std::mem::replace(&mut seen[v], true)) {
        return None;
    }
    let na = arcs.len();
    let mut cols = vec![0.0; 2 * na + n];
    let index: std::collections::HashMap<(usize, usize), usize> = arcs
        .iter()
        .enumerate()
        .map(|(a, &(i, j, _))| ((i, j), a))
        .collect();
    let visits = inner.len() as f64;
    for (s, w) in walk.windows(2).enumerate() {
        let a = *index.get(&(w[0], w[1]))?;
        cols[a] = 1.0;
        // Flow leaving the s-th node: the nodes still to be visited after it.
        cols[na + n + a] = visits - 1.0 - s as f64;
    }
    for &v in inner {
        cols[na + v] = 1.0;
    }
    Some(cols)
}

//! The serialisable comparison report of `flightd plan SCAN --compare --json`.

use serde::Serialize;

use super::{ScanOutcome, ScanStatus, StageTimes};

/// Our plan's figures. Coverages in sr (cosine-weighted hemisphere measure, summed over
/// samples); lengths in m; stage times in ms.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanReport {
    /// How planning ended.
    pub status: ScanStatus,
    /// Coverage of the selected poses, sr.
    pub coverage: f64,
    /// Coverage of images every `image_interval_m` along the path, sr.
    pub coverage_along_path: f64,
    /// Coverage with every hemisphere direction of every sample covered, sr.
    pub coverage_max: f64,
    /// Path length, m.
    pub length_m: f64,
    /// Budget, m.
    pub budget_m: f64,
    /// Whether the path ends at its start.
    pub closed: bool,
    /// Time per stage, ms.
    pub stage_ms: StageTimes,
    /// Relative MILP gap of the tour's additive reward, if the solver gave a bound.
    pub mip_gap: Option<f64>,
}

impl PlanReport {
    /// The report of `plan` for budget `budget_m` (m).
    pub fn from_outcome(plan: &ScanOutcome, budget_m: f64) -> Self {
        PlanReport {
            status: plan.status,
            coverage: plan.coverage,
            coverage_along_path: plan.coverage_along_path,
            coverage_max: plan.coverage_max,
            length_m: plan.length_m,
            budget_m,
            closed: plan.path.is_closed(),
            stage_ms: plan.stage_ms.clone(),
            mip_gap: plan.mip_gap,
        }
    }
}

/// A baseline's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BaselineReport {
    /// Coverage of images every `image_interval_m` along its path, sr.
    pub coverage_along_path: f64,
    /// Path length, m.
    pub length_m: f64,
}

/// The three baselines.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BaselineReports {
    /// Orbit then lawnmower at a safe height.
    pub overhead: BaselineReport,
    /// Random poses.
    pub random: BaselineReport,
    /// Greedy views joined by cheapest insertion and 2-opt.
    pub next_best_view: BaselineReport,
}

/// The whole comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScanReport {
    /// Our plan.
    pub plan: PlanReport,
    /// The baselines.
    pub baselines: BaselineReports,
}

//! The report of planning a mission: a shot's [`PlanReport`] or a scan's
//! [`ScanPlanReport`], one JSON document either way (`docs/plan-report.md`).

use serde::Serialize;

use crate::airspace::AirspaceReport;
use crate::plan_report::{AirspaceOut, PlanReport};
use crate::scan::{self, BaselineReports, FlightStatus, ScanStatus};

/// The report of one planned mission: what `flightd plan --json` prints and the API
/// returns ([`MissionPlan::to_json`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum MissionPlan {
    /// A shot (`"kind": "shot"`).
    Shot(PlanReport),
    /// A scan (`"kind": "scan"`).
    Scan(ScanPlanReport),
}

impl MissionPlan {
    /// Mission name.
    pub fn name(&self) -> &str {
        match self {
            MissionPlan::Shot(r) => &r.name,
            MissionPlan::Scan(r) => &r.name,
        }
    }

    /// Whether the plan that would be flown is feasible (exit status 0 of `flightd plan`).
    pub fn feasible(&self) -> bool {
        match self {
            MissionPlan::Shot(r) => r.feasible,
            MissionPlan::Scan(r) => r.feasible,
        }
    }

    /// The report as the JSON document of `docs/plan-report.md`: pretty-printed, with a
    /// final newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("a plan report serialises");
        s.push('\n');
        s
    }
}

/// The report of one planned scan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScanPlanReport {
    /// Mission name.
    pub name: String,
    /// `"scan"`.
    pub kind: &'static str,
    /// A path was found (`report.plan.status` is not `nothing_visible`), its trajectory
    /// is in free space and feasible for the vehicle (`report.plan.flight.status` is
    /// `feasible`) and inside the airspace (`airspace.feasible`).
    pub feasible: bool,
    /// The airspace check of the trajectory flown (`None` when no trajectory was built).
    pub airspace: Option<AirspaceOut>,
    /// The plan and, with `--compare`, the baselines.
    pub report: ScanReportBody,
}

/// The figures of a scan plan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScanReportBody {
    /// Our plan.
    pub plan: scan::PlanReport,
    /// The OVERHEAD, RANDOM and NEXT-BEST-VIEW baselines on the same budget (`--compare`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baselines: Option<BaselineReports>,
}

impl ScanPlanReport {
    /// The report of scan `name`'s `plan`, with the `baselines` when they were planned.
    pub fn new(name: &str, plan: scan::PlanReport, baselines: Option<BaselineReports>) -> Self {
        let feasible = plan.status != ScanStatus::NothingVisible
            && plan.flight.status == FlightStatus::Feasible;
        ScanPlanReport {
            name: name.to_string(),
            kind: "scan",
            feasible,
            airspace: None,
            report: ScanReportBody { plan, baselines },
        }
    }

    /// Adds the airspace check of the trajectory flown; a broken airspace limit makes the
    /// plan infeasible.
    pub fn with_airspace(mut self, check: &AirspaceReport) -> Self {
        self.feasible &= check.feasible;
        self.airspace = Some(AirspaceOut::of(check));
        self
    }
}

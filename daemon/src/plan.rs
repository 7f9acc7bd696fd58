//! `flightd plan`: plan a mission file and report whether the vehicle can fly it.
//!
//! Exit status: 0 feasible, 3 infeasible, 2 bad input (unreadable file, invalid mission,
//! bad arguments). The report is documented in `docs/plan-report.md`.

use crate::config::Config;
use clap::{Args, ValueEnum};
use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{self, FeasibilitySettings};
use planner_core::mission::{Mission, MissionSource, RetimeMode, ShotMission, parse_mission};
use planner_core::plan_report::PlanReport;
use planner_core::retime::{self, RetimeSettings};
use planner_core::shot::ShotTrajectory;
use planner_core::trajectory::Trajectory;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Exit status of a feasible plan.
pub const EXIT_FEASIBLE: u8 = 0;
/// Exit status of bad input.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit status of an infeasible plan.
pub const EXIT_INFEASIBLE: u8 = 3;

/// `--retime` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum RetimeArg {
    /// Fly as designed; report infeasibility.
    Off,
    /// Retime to the closest feasible timing when the design is infeasible.
    Auto,
    /// Uniform time stretch only.
    Stretch,
}

impl From<RetimeArg> for RetimeMode {
    fn from(a: RetimeArg) -> Self {
        match a {
            RetimeArg::Off => RetimeMode::Off,
            RetimeArg::Auto => RetimeMode::Auto,
            RetimeArg::Stretch => RetimeMode::Stretch,
        }
    }
}

/// Arguments of `flightd plan`.
#[derive(Args, Debug)]
pub struct PlanArgs {
    /// Mission file: a flightd/mission@1 JSON document or a Horus shot file.
    pub mission: PathBuf,
    /// Print the report as JSON instead of the human summary.
    #[arg(long)]
    pub json: bool,
    /// Include every sample of the check grid in the JSON report.
    #[arg(long)]
    pub samples: bool,
    /// Time step of the feasibility check, s.
    #[arg(long, default_value_t = 0.02, value_name = "S")]
    pub dt: f64,
    /// Retime mode; overrides the mission's `retime` field.
    #[arg(long, value_enum)]
    pub retime: Option<RetimeArg>,
    /// Samples of the retime optimisation grid (default: the retime settings' 100).
    #[arg(long, value_name = "N")]
    pub retime_samples: Option<usize>,
    /// Configuration file with extra vehicle presets (see config/flightd.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// A failure that is the input's fault: message and exit status 2.
struct BadInput(String);

pub fn run(args: PlanArgs) -> ExitCode {
    match plan(&args) {
        Ok((text, feasible)) => {
            print!("{text}");
            ExitCode::from(if feasible {
                EXIT_FEASIBLE
            } else {
                EXIT_INFEASIBLE
            })
        }
        Err(BadInput(msg)) => {
            eprintln!("flightd plan: {msg}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

fn plan(args: &PlanArgs) -> Result<(String, bool), BadInput> {
    if !args.dt.is_finite() || args.dt <= 0.0 || args.dt > 1.0 {
        return Err(BadInput(format!(
            "--dt must be a time step in (0, 1] s, got {}",
            args.dt
        )));
    }
    let presets = match &args.config {
        Some(path) => Config::load(path)
            .map_err(|e| BadInput(e.to_string()))?
            .presets(),
        None => planner_core::mission::VehiclePresets::builtin(),
    };
    let text = std::fs::read_to_string(&args.mission)
        .map_err(|e| BadInput(format!("cannot read {}: {e}", args.mission.display())))?;
    let mission = parse_mission(&text, &presets)
        .map_err(|e| BadInput(format!("{}: {e}", args.mission.display())))?;
    match mission {
        Mission::Shot(shot) => plan_shot(args, &shot),
        Mission::Scan(scan) => Err(BadInput(format!(
            "{}: scan mission {:?}: scan planning from the command line is not available yet (needs --scene)",
            args.mission.display(),
            scan.name
        ))),
    }
}

fn plan_shot(args: &PlanArgs, shot: &ShotMission) -> Result<(String, bool), BadInput> {
    let designed = ShotTrajectory::from_mission(shot)
        .map_err(|e| BadInput(format!("{}: {e}", args.mission.display())))?;
    let mut warnings: Vec<String> = match &shot.source {
        MissionSource::Horus { warnings } => warnings.clone(),
        MissionSource::Flightd => vec![],
    };
    warnings.extend(designed.repairs().iter().map(ToString::to_string));

    let mode: RetimeMode = args.retime.map_or(shot.retime, Into::into);
    let mut settings = RetimeSettings::default();
    if let Some(n) = args.retime_samples {
        settings.samples = n;
    }
    let outcome = retime::retime(&designed, &shot.vehicle, mode, &settings)
        .map_err(|e| BadInput(e.to_string()))?;
    let flown: &dyn Trajectory = match &outcome.trajectory {
        Some(t) => t,
        None => &designed,
    };
    let dynamics = Dynamics::new(&shot.vehicle).map_err(|e| BadInput(e.to_string()))?;
    let check = feasibility::check(
        &dynamics,
        flown,
        &FeasibilitySettings {
            step_s: args.dt,
            ..Default::default()
        },
    )
    .map_err(|e| BadInput(e.to_string()))?;
    let mut report = PlanReport::new(&shot.name, &shot.vehicle, flown.duration(), args.dt, &check);
    report.warnings = warnings;
    report.retime = Some(outcome.info);
    if args.samples {
        report = report.with_samples(&check);
    }
    let feasible = report.feasible;
    let text = if args.json {
        let mut s = serde_json::to_string_pretty(&report).expect("the report serialises");
        s.push('\n');
        s
    } else {
        summary(&report)
    };
    Ok((text, feasible))
}

/// The human summary of a report.
fn summary(r: &PlanReport) -> String {
    let mut s = String::new();
    let verdict = if r.feasible { "FEASIBLE" } else { "INFEASIBLE" };
    let _ = writeln!(
        s,
        "shot {:?} on {}: {verdict}, {:.2} s",
        r.name, r.vehicle, r.duration_s
    );
    if let Some(rt) = &r.retime {
        match rt.method {
            "none" if rt.feasible => {
                let _ = writeln!(s, "timing: as designed");
            }
            "none" => {
                let _ = writeln!(
                    s,
                    "timing: as designed ({})",
                    rt.reason.as_deref().unwrap_or("not retimed")
                );
            }
            m => {
                let _ = writeln!(
                    s,
                    "timing: {m}, {:.2} s instead of the designed {:.2} s (max rate change {:.0} %)",
                    rt.duration_s,
                    rt.original_duration_s,
                    rt.max_sdot_deviation * 100.0
                );
            }
        }
        if let Some(f) = rt.fastest_duration_s {
            let _ = writeln!(s, "fastest feasible along this path: {f:.2} s");
        }
    }
    let _ = writeln!(
        s,
        "{:<20} {:>10} {:>10} {:>9}  {}",
        "quantity", "extreme", "limit", "at (s)", ""
    );
    for (name, e) in &r.max {
        let flag = if e.within { "" } else { "  << over the limit" };
        let _ = writeln!(
            s,
            "{name:<20} {:>10.2} {:>10.2} {:>9.2}  {}{flag}",
            e.value, e.limit, e.t, e.unit
        );
    }
    if r.violations.is_empty() {
        let _ = writeln!(s, "no limit is broken");
    } else {
        let _ = writeln!(s, "violations:");
        for v in &r.violations {
            let _ = writeln!(
                s,
                "  {:<18} {:>7.2} – {:<7.2} s  worst {:.2} {} at {:.2} s (limit {:.2})",
                v.quantity, v.t_start, v.t_end, v.worst, v.unit, v.t_worst, v.limit
            );
        }
    }
    for w in &r.warnings {
        let _ = writeln!(s, "note: {w}");
    }
    s
}

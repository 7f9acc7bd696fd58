//! `flightd plan`: plan a mission file and report whether the vehicle can fly it.
//!
//! Exit status: 0 feasible, 3 infeasible, 2 bad input (unreadable file, invalid mission,
//! bad arguments). The report is documented in `docs/plan-report.md`.

use crate::config::Config;
use clap::{Args, ValueEnum};
use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{self, FeasibilitySettings};
use planner_core::mission::{
    Mission, MissionSource, RetimeMode, ScanMission, ShotMission, parse_mission,
};
use planner_core::plan_report::PlanReport;
use planner_core::retime::{self, RetimeSettings};
use planner_core::scan::{
    PlanReport as ScanPlanReport, ScanProblem, ScanSettings, ScanStatus, Scene, SceneLimits,
    compare_scan, plan_scan as plan_scan_core,
};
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
    /// Scene of a scan mission: a coarse triangle mesh (PLY or OBJ) in the mission's local
    /// frame.
    #[arg(long, value_name = "FILE")]
    pub scene: Option<PathBuf>,
    /// For a scan: also plan the OVERHEAD, RANDOM and NEXT-BEST-VIEW baselines on the same
    /// budget and report their coverage.
    #[arg(long)]
    pub compare: bool,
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
        Mission::Scan(scan) => plan_scan(args, &scan),
    }
}

fn plan_scan(args: &PlanArgs, m: &ScanMission) -> Result<(String, bool), BadInput> {
    let Some(scene_path) = &args.scene else {
        return Err(BadInput(format!(
            "{}: scan mission {:?} names scene {:?}; give its mesh with --scene FILE (PLY or OBJ)",
            args.mission.display(),
            m.name,
            m.scene
        )));
    };
    let bytes = std::fs::read(scene_path)
        .map_err(|e| BadInput(format!("cannot read scene {}: {e}", scene_path.display())))?;
    let scene = Scene::from_bytes(&bytes, &SceneLimits::default())
        .map_err(|e| BadInput(format!("scene {}: {e}", scene_path.display())))?;
    let problem = ScanProblem::from_mission(m);
    let settings = ScanSettings::default();
    let scan_error =
        |e: planner_core::scan::ScanError| BadInput(format!("{}: {e}", args.mission.display()));
    let (plan, report) = if args.compare {
        let (plan, report) = compare_scan(&problem, &scene, &settings).map_err(scan_error)?;
        (
            plan,
            serde_json::to_value(&report).expect("the report serialises"),
        )
    } else {
        let plan = plan_scan_core(&problem, &scene, &settings).map_err(scan_error)?;
        let r = ScanPlanReport::from_outcome(&plan, problem.budget_m);
        (plan, serde_json::json!({ "plan": r }))
    };
    let ok = plan.status != ScanStatus::NothingVisible;
    let mut text = if args.json {
        serde_json::to_string_pretty(
            &serde_json::json!({ "name": m.name, "kind": "scan", "report": report }),
        )
        .expect("the report serialises")
    } else {
        scan_summary(&m.name, &report)
    };
    text.push('\n');
    Ok((text, ok))
}

/// The human summary of a scan report (`plan` and, with `--compare`, `baselines`).
fn scan_summary(name: &str, r: &serde_json::Value) -> String {
    let mut s = String::new();
    let p = &r["plan"];
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let _ = writeln!(
        s,
        "scan {name:?}: {}, path {:.0} m of {:.0} m budget, closed: {}",
        p["status"].as_str().unwrap_or("?"),
        f(&p["length_m"]),
        f(&p["budget_m"]),
        p["closed"]
    );
    let max = f(&p["coverage_max"]);
    let _ = writeln!(
        s,
        "coverage at the chosen poses {:.3} sr, with images along the path {:.3} sr ({:.1} % of {:.3} sr)",
        f(&p["coverage"]),
        f(&p["coverage_along_path"]),
        100.0 * f(&p["coverage_along_path"]) / max,
        max
    );
    let fl = &p["flight"];
    let _ = writeln!(
        s,
        "trajectory: {}, designed {:.0} s, flown {:.0} s, {} stops at sharp turns, {} triggers{}",
        fl["status"].as_str().unwrap_or("?"),
        f(&fl["designed_duration_s"]),
        f(&fl["duration_s"]),
        fl["stops"],
        fl["triggers"],
        fl["message"]
            .as_str()
            .map_or(String::new(), |m| format!(" ({m})"))
    );
    if let Some(b) = r.get("baselines") {
        for key in ["overhead", "random", "next_best_view"] {
            let _ = writeln!(
                s,
                "  {key:<15} coverage along path {:.3} sr, length {:.0} m",
                f(&b[key]["coverage_along_path"]),
                f(&b[key]["length_m"])
            );
        }
    }
    if let Some(stages) = p["stage_ms"].as_object() {
        let parts: Vec<String> = stages
            .iter()
            .map(|(k, v)| format!("{k} {:.0} ms", f(v)))
            .collect();
        let _ = writeln!(s, "stages: {}", parts.join(", "));
    }
    s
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
        "{:<20} {:>10} {:>10} {:>9}",
        "quantity", "extreme", "limit", "at (s)"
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

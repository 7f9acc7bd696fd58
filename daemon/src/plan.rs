//! `flightd plan`: plan a mission file and report whether the vehicle can fly it.
//!
//! This is argument parsing, file reading, [`planning::plan`] and formatting. Exit status:
//! 0 the vehicle can fly the plan (feasible, or flyable with a framing warning: the gimbal
//! held at its stop somewhere), 3 a vehicle or airspace limit is broken, 2 bad input
//! (unreadable file, invalid mission, bad arguments).
//! The report is documented in `docs/plan-report.md`; `--progress-json` writes the planner's
//! progress to stderr, one JSON object a line.

use crate::config::{Config, ConfigError};
use clap::{Args, ValueEnum};
use planner_core::feasibility::{LimitKind, Quantity};
use planner_core::mission::{Mission, MissionError, RetimeMode, parse_mission};
use planner_core::plan_report::{PlanReport, Verdict};
use planner_core::planning::{
    self, MissionPlan, PlanError, PlanOptions, PlanRequest, Progress, ScanPlanReport,
};
use planner_core::scan::{Scene, SceneError, SceneLimits};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit status of a plan the vehicle can fly: every vehicle and airspace limit holds (the
/// framing may be off: the report's `verdict` and `framing` say).
pub const EXIT_FEASIBLE: u8 = 0;
/// Exit status of bad input.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit status of an infeasible plan: a vehicle or airspace limit is broken.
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
    /// For a scan: worker threads of the planner (0, the default: every available core;
    /// the daemon passes its `planner.threads`). The plan is the same for every count.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub threads: usize,
    /// Write the planner's progress to stderr, one JSON object a line
    /// (`{"stage":"coverage","fraction":0.42}`); an error is then the line `{"error": …}`.
    #[arg(long)]
    pub progress_json: bool,
    /// Also write the flight path of the plan flown (`docs/plan-report.md`, "The flight
    /// path": the trajectory sampled for the follower, its checked stop and resume ramps and
    /// the image times) to FILE; a scan without a flyable trajectory writes none.
    #[arg(long, value_name = "FILE")]
    pub path_out: Option<PathBuf>,
}

/// Why `flightd plan` could not plan: the input's fault, exit status 2.
#[derive(Debug, thiserror::Error)]
enum CliError {
    /// An option is out of range (before any file is read).
    #[error(transparent)]
    BadOption(PlanError),
    /// The configuration file.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The mission file cannot be read.
    #[error("cannot read {}: {source}", path.display())]
    ReadMission {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The mission is not a valid mission document.
    #[error("{}: {source}", path.display())]
    Mission { path: PathBuf, source: MissionError },
    /// The scene file cannot be read.
    #[error("cannot read scene {}: {source}", path.display())]
    ReadScene {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The scene is not a usable mesh.
    #[error("scene {}: {source}", path.display())]
    Scene { path: PathBuf, source: SceneError },
    /// The planner refused the mission.
    #[error("{}: {source}", path.display())]
    Plan { path: PathBuf, source: PlanError },
    #[error("cannot write the flight path {}: {source}", path.display())]
    WritePath {
        path: PathBuf,
        source: std::io::Error,
    },
}

pub fn run(args: PlanArgs) -> ExitCode {
    let progress_json = args.progress_json;
    let mut report_progress = |p: Progress| {
        if progress_json {
            let line = serde_json::to_string(&p).expect("progress serialises");
            // A closed stderr must not stop the plan.
            let _ = writeln!(std::io::stderr().lock(), "{line}");
        }
    };
    match plan(&args, &mut report_progress) {
        Ok(plan) => {
            let text = if args.json {
                plan.to_json()
            } else {
                summary(&plan)
            };
            print!("{text}");
            ExitCode::from(if plan.feasible() {
                EXIT_FEASIBLE
            } else {
                EXIT_INFEASIBLE
            })
        }
        Err(e) => {
            if progress_json {
                let line = serde_json::json!({ "error": e.to_string() });
                let _ = writeln!(std::io::stderr().lock(), "{line}");
            } else {
                eprintln!("flightd plan: {e}");
            }
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

/// The options of `args`.
fn options(args: &PlanArgs) -> PlanOptions {
    PlanOptions {
        dt_s: args.dt,
        retime: args.retime.map(Into::into),
        retime_samples: args.retime_samples,
        samples: args.samples,
        compare: args.compare,
        threads: args.threads,
    }
}

fn plan(args: &PlanArgs, progress: &mut dyn FnMut(Progress)) -> Result<MissionPlan, CliError> {
    let options = options(args);
    options.validate().map_err(CliError::BadOption)?;
    let presets = match &args.config {
        Some(path) => Config::load(path)?.presets(),
        None => planner_core::mission::VehiclePresets::builtin(),
    };
    let path = &args.mission;
    let text = std::fs::read_to_string(path).map_err(|source| CliError::ReadMission {
        path: path.clone(),
        source,
    })?;
    let mission = parse_mission(&text, &presets).map_err(|source| CliError::Mission {
        path: path.clone(),
        source,
    })?;
    let scene = match (&mission, &args.scene) {
        (Mission::Scan(_), Some(scene_path)) => Some(read_scene(scene_path)?),
        _ => None,
    };
    let request = PlanRequest {
        mission,
        scene,
        options,
    };
    let planned =
        planning::plan_to_fly(&request, args.path_out.is_some(), progress).map_err(|source| {
            CliError::Plan {
                path: path.clone(),
                source,
            }
        })?;
    if let (Some(out), Some(flight_path)) = (&args.path_out, &planned.path) {
        std::fs::write(out, flight_path.to_json()).map_err(|source| CliError::WritePath {
            path: out.clone(),
            source,
        })?;
    }
    Ok(planned.report)
}

fn read_scene(path: &Path) -> Result<Scene, CliError> {
    let bytes = std::fs::read(path).map_err(|source| CliError::ReadScene {
        path: path.into(),
        source,
    })?;
    Scene::from_bytes(&bytes, &SceneLimits::default()).map_err(|source| CliError::Scene {
        path: path.into(),
        source,
    })
}

/// The human summary of a plan.
fn summary(plan: &MissionPlan) -> String {
    match plan {
        MissionPlan::Shot(r) => shot_summary(r),
        MissionPlan::Scan(r) => scan_summary(r),
    }
}

/// The human summary of a scan report (`plan` and, with `--compare`, `baselines`).
fn scan_summary(r: &ScanPlanReport) -> String {
    let mut s = String::new();
    let p = &r.report.plan;
    let verdict = if r.feasible { "FEASIBLE" } else { "INFEASIBLE" };
    let _ = writeln!(
        s,
        "scan {:?}: {verdict}, {}, path {:.0} m of {:.0} m budget, closed: {}",
        r.name,
        serde_name(&p.status),
        p.length_m,
        p.budget_m,
        p.closed
    );
    let _ = writeln!(
        s,
        "coverage at the chosen poses {:.3} sr, with images along the path {:.3} sr ({:.1} % of {:.3} sr)",
        p.coverage,
        p.coverage_along_path,
        100.0 * p.coverage_along_path / p.coverage_max,
        p.coverage_max
    );
    let fl = &p.flight;
    let secs = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0} s"));
    let _ = writeln!(
        s,
        "trajectory: {}, designed {}, flown {}, {} stops at sharp turns, {} triggers{}",
        serde_name(&fl.status),
        secs(fl.designed_duration_s),
        secs(fl.duration_s),
        fl.stops,
        fl.triggers,
        fl.message
            .as_deref()
            .map_or(String::new(), |m| format!(" ({m})"))
    );
    if let Some(b) = &r.report.baselines {
        for (key, b) in [
            ("overhead", &b.overhead),
            ("random", &b.random),
            ("next_best_view", &b.next_best_view),
        ] {
            let _ = writeln!(
                s,
                "  {key:<15} coverage along path {:.3} sr, length {:.0} m",
                b.coverage_along_path, b.length_m
            );
        }
    }
    let parts: Vec<String> = p
        .stage_ms
        .iter()
        .map(|(k, v)| format!("{k} {v:.0} ms"))
        .collect();
    let _ = writeln!(s, "stages: {}", parts.join(", "));
    s
}

/// The JSON name of a unit enum variant (`"within_gap"`, `"leaves_free_space"`).
fn serde_name<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        _ => "?".to_string(),
    }
}

/// The human summary of a shot report.
fn shot_summary(r: &PlanReport) -> String {
    let mut s = String::new();
    let verdict = match r.verdict {
        Verdict::Feasible => "FEASIBLE",
        Verdict::FlyableWithFramingWarning => "FLYABLE WITH A FRAMING WARNING",
        Verdict::Infeasible => "INFEASIBLE",
    };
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
        let framing = name
            .parse::<Quantity>()
            .is_ok_and(|q| q.kind() == LimitKind::Framing);
        let flag = match (e.within, framing) {
            (true, _) => "",
            (false, false) => "  << over the limit",
            (false, true) => "  << past the gimbal's range (framing)",
        };
        let _ = writeln!(
            s,
            "{name:<20} {:>10.2} {:>10.2} {:>9.2}  {}{flag}",
            e.value, e.limit, e.t, e.unit
        );
    }
    if r.violations.is_empty() && r.framing.is_empty() {
        let _ = writeln!(s, "no limit is broken");
    } else if r.violations.is_empty() {
        let _ = writeln!(s, "no limit of the vehicle or the airspace is broken");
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
    if !r.framing.is_empty() {
        let _ = writeln!(
            s,
            "framing: the camera would look past the gimbal's range; flown with the gimbal held at its stop:"
        );
        for f in &r.framing {
            let _ = writeln!(
                s,
                "  {:<18} {:>7.2} – {:<7.2} s  held {:.2} s, look off by up to {:.2} deg at {:.2} s (stop {:.2})",
                f.quantity, f.t_start, f.t_end, f.held_s, f.off_max_deg, f.t_worst, f.limit
            );
        }
    }
    for w in &r.warnings {
        let _ = writeln!(s, "note: {w}");
    }
    s
}

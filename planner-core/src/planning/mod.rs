//! The one planning entry point for shots and scans: [`plan`] turns a validated mission
//! (and, for a scan, its scene) into a typed [`MissionPlan`], reporting [`Progress`] as it
//! goes.
//!
//! A shot is designed ([`ShotTrajectory`]), retimed when its design is infeasible
//! ([`crate::retime`]) and checked on a uniform grid ([`crate::feasibility`]); a scan is
//! planned by [`crate::scan`] (with the baselines when [`PlanOptions::compare`] is set).
//! `flightd plan` and the daemon's plan jobs both call [`plan`] and print
//! [`MissionPlan::to_json`], so the CLI's `--json` and the API's report are one document.
//! The input bounds are in [`limits`].
//!
//! Every plan is also checked against the mission's airspace ([`crate::airspace`]) on the
//! same grid, with the mission's origin standing in for home ([`planning_home`]): a plan
//! is made before home is known, and the daemon checks again against home before it flies.
//! A Horus file is the exception: its origin is its first camera pose in the air, so its
//! airspace is not checked at planning (a warning says so; [`shot_home`]).
//! A shot whose design leaves the airspace is not retimed (timing cannot move the path; its
//! `retime.reason` says so).
//!
//! A shot's limits are reported in two kinds ([`crate::feasibility::LimitKind`]): the
//! vehicle's and the airspace's decide whether it can be flown (`feasible`, the exit status
//! of `flightd plan`); the gimbal pitch range is framing, not flight — the retime does not
//! try to fix it (no timing moves where the camera points), and a plan whose only broken
//! limits are the gimbal's is [`crate::plan_report::Verdict::FlyableWithFramingWarning`],
//! with how long and how far the look is off in `framing`.

pub mod limits;
mod report;

use crate::airspace::{self, AirspaceViolation};
use crate::dynamics::{Dynamics, DynamicsError};
use crate::feasibility::{self, FeasibilityError, FeasibilitySettings};
use crate::flight_path::{FlightPath, FlightPathError};
use crate::mission::{Mission, MissionError, MissionSource, RetimeMode, ScanMission, ShotMission};
use crate::plan_report::PlanReport;
use crate::retime::{self, RetimeError, RetimeInfo, RetimeSettings, RetimedTrajectory};
use crate::scan::{self, ScanError, ScanProblem, ScanSettings, Scene};
use crate::shot::{ShotError, ShotTrajectory};
use crate::trajectory::Trajectory;
use nalgebra::Vector3;

pub use report::{MissionPlan, ScanPlanReport, ScanReportBody};

/// The stages of a shot, in the order [`plan`] reports them (`path` only from
/// [`plan_to_fly`] with the path asked for).
pub const SHOT_STAGES: [&str; 4] = ["design", "retime", "check", "path"];

/// The stages of a scan, in the order [`plan`] reports them (the names of the scan report's
/// `stage_ms`; `trajectory` includes the trajectory's `retime`, `baselines` comes with
/// [`PlanOptions::compare`] only, `path` from [`plan_to_fly`] with the path asked for).
pub const SCAN_STAGES: [&str; 12] = [
    "occupancy",
    "ground_set",
    "samples",
    "visibility_coverage",
    "greedy",
    "local_search",
    "orienteering_milp",
    "tour_search",
    "images",
    "trajectory",
    "baselines",
    "path",
];

/// How far planning has got: `fraction` (0 to 1) of `stage` is done. Every stage reports
/// 0 when it starts and 1 when it ends, and fractions in between where its loop allows;
/// stages come in the order of [`SHOT_STAGES`] or [`SCAN_STAGES`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Progress {
    /// One of [`SHOT_STAGES`] or [`SCAN_STAGES`].
    pub stage: &'static str,
    /// Fraction of the stage done, in [0, 1].
    pub fraction: f64,
}

/// The options of a plan (those of `flightd plan`; errors name them by their flag).
#[derive(Clone, Debug, PartialEq)]
pub struct PlanOptions {
    /// Time step of the feasibility check of a shot and of the airspace check of a shot or
    /// a scan's flown trajectory, s, in (0, [`limits::MAX_DT_S`]] (`--dt`, default 0.02).
    pub dt_s: f64,
    /// Shot: retime mode overriding the mission's `retime` (`--retime`).
    pub retime: Option<RetimeMode>,
    /// Shot: samples of the retime's optimisation grid (`--retime-samples`; default the
    /// retime settings' 100), in [[`limits::MIN_RETIME_SAMPLES`],
    /// [`limits::MAX_RETIME_SAMPLES`]].
    pub retime_samples: Option<usize>,
    /// Shot: put every sample of the check grid in the report; scan: the flown trajectory
    /// sampled at a step of at most 0.1 s (`report.plan.path.samples`) (`--samples`).
    pub samples: bool,
    /// Scan: also plan the OVERHEAD, RANDOM and NEXT-BEST-VIEW baselines (`--compare`).
    pub compare: bool,
    /// Scan: worker threads of the planner ([`ScanSettings::threads`]: 0 = every available
    /// core, the default; at most [`scan::settings::MAX_THREADS`]) (`--threads`). The plan
    /// is the same for every count.
    pub threads: usize,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            dt_s: 0.02,
            retime: None,
            retime_samples: None,
            samples: false,
            compare: false,
            threads: 0,
        }
    }
}

impl PlanOptions {
    /// Checks the options against [`limits`].
    pub fn validate(&self) -> Result<(), PlanError> {
        let dt = self.dt_s;
        if !(dt.is_finite() && dt > 0.0 && dt <= limits::MAX_DT_S) {
            return Err(PlanError::BadOption {
                option: "--dt",
                reason: format!(
                    "must be a time step in (0, {}] s, got {dt}",
                    limits::MAX_DT_S
                ),
            });
        }
        if self.threads > scan::settings::MAX_THREADS {
            return Err(PlanError::BadOption {
                option: "--threads",
                reason: format!(
                    "must be a number of threads in [0, {}] (0 = every available core), got {}",
                    scan::settings::MAX_THREADS,
                    self.threads
                ),
            });
        }
        if let Some(n) = self.retime_samples
            && !(limits::MIN_RETIME_SAMPLES..=limits::MAX_RETIME_SAMPLES).contains(&n)
        {
            return Err(PlanError::BadOption {
                option: "--retime-samples",
                reason: format!(
                    "must be a number of samples in [{}, {}] (default 100), got {n}",
                    limits::MIN_RETIME_SAMPLES,
                    limits::MAX_RETIME_SAMPLES
                ),
            });
        }
        Ok(())
    }
}

/// What to plan.
#[derive(Clone, Debug)]
pub struct PlanRequest {
    /// The validated mission.
    pub mission: Mission,
    /// The scene of a scan mission (ignored for a shot).
    pub scene: Option<Scene>,
    /// The options.
    pub options: PlanOptions,
}

/// Why a mission could not be planned: bad input, never an infeasible plan (that is a
/// report with `feasible: false`).
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// An option is out of range.
    #[error("{option} {reason}")]
    BadOption {
        /// The option's flag, e.g. `--dt`.
        option: &'static str,
        /// What is wrong and what is accepted.
        reason: String,
    },
    /// The mission breaks one of the planner's [`limits`] (the JSON path names where).
    #[error(transparent)]
    Mission(#[from] MissionError),
    /// A scan mission without its scene.
    #[error(
        "scan mission {name:?} names scene {scene:?}, but no scene mesh was given (PLY or OBJ; flightd plan: --scene FILE)"
    )]
    NoScene {
        /// Mission name.
        name: String,
        /// The scene id the mission names.
        scene: String,
    },
    /// The shot's keyframe or progress curves could not be designed.
    #[error("design: {0}")]
    Design(#[from] ShotError),
    /// The retime's inputs are unusable.
    #[error("retime: {0}")]
    Retime(#[from] RetimeError),
    /// The vehicle model is unusable.
    #[error("vehicle: {0}")]
    Vehicle(#[from] DynamicsError),
    /// The check of the plan flown would need more samples than [`limits::MAX_CHECK_SAMPLES`].
    #[error(
        "the plan lasts {duration_s} s: checking it every {dt_s} s (--dt) needs {samples} samples, more than the limit of {}; use a larger --dt",
        limits::MAX_CHECK_SAMPLES
    )]
    CheckSamples {
        /// Samples the check would need.
        samples: f64,
        /// Duration of the plan flown, s.
        duration_s: f64,
        /// The step asked for, s.
        dt_s: f64,
    },
    /// The feasibility check's inputs are unusable.
    #[error("check: {0}")]
    Check(FeasibilityError),
    /// The scan planner refused the problem.
    #[error(transparent)]
    Scan(#[from] ScanError),
    /// The plan could not be sampled into a flight path.
    #[error("flight path: {0}")]
    Path(#[from] FlightPathError),
}

/// A plan and, when asked for and the plan has a trajectory, the path to fly it.
#[derive(Clone, Debug)]
pub struct Planned {
    /// The report.
    pub report: MissionPlan,
    /// The sampled trajectory with its ramp table and image times
    /// ([`crate::flight_path`]); `None` when not asked for or when a scan has no flyable
    /// trajectory.
    pub path: Option<FlightPath>,
}

/// Plans `request`'s mission, calling `progress` at every stage boundary and inside long
/// stages (from this thread only; keep it cheap). Pass `&mut |_| {}` for no reports.
pub fn plan(
    request: &PlanRequest,
    progress: &mut dyn FnMut(Progress),
) -> Result<MissionPlan, PlanError> {
    plan_to_fly(request, false, progress).map(|p| p.report)
}

/// [`plan`], and with `with_path` the [`FlightPath`] of the plan flown (the `path` stage:
/// the trajectory sampled, its stop and resume ramps checked).
pub fn plan_to_fly(
    request: &PlanRequest,
    with_path: bool,
    progress: &mut dyn FnMut(Progress),
) -> Result<Planned, PlanError> {
    request.options.validate()?;
    match &request.mission {
        Mission::Shot(shot) => {
            let (report, path) = plan_shot(shot, &request.options, with_path, progress)?;
            Ok(Planned {
                report: MissionPlan::Shot(report),
                path,
            })
        }
        Mission::Scan(m) => {
            let Some(scene) = &request.scene else {
                return Err(PlanError::NoScene {
                    name: m.name.clone(),
                    scene: m.scene.clone(),
                });
            };
            let (report, path) = plan_scan(m, scene, &request.options, with_path, progress)?;
            Ok(Planned {
                report: MissionPlan::Scan(report),
                path,
            })
        }
    }
}

/// Checks a shot against the mission [`limits`] (the same rules as validation, with the
/// JSON paths of the shot's format).
pub fn check_shot_limits(shot: &ShotMission) -> Result<(), MissionError> {
    let horus = matches!(shot.source, MissionSource::Horus { .. });
    let name_path = if horus { "shotName" } else { "name" };
    let chars = shot.name.chars().count();
    if chars > limits::MAX_NAME_CHARS {
        return Err(MissionError::new(
            name_path,
            format!(
                "is {chars} characters long; a name has at most {} characters",
                limits::MAX_NAME_CHARS
            ),
        ));
    }
    let n = shot.keyframes.len();
    if n > limits::MAX_KEYFRAMES {
        let path = if horus { "keyFrameList" } else { "keyframes" };
        return Err(MissionError::new(
            path,
            format!(
                "has {n} keyframes; a shot has at most {}",
                limits::MAX_KEYFRAMES
            ),
        ));
    }
    let duration = shot.duration_s();
    if duration.is_nan() || duration > limits::MAX_SHOT_DURATION_S {
        let path = if horus {
            format!("keyframeTimes[{}]", n.saturating_sub(1))
        } else {
            format!("keyframes[{}].t", n.saturating_sub(1))
        };
        return Err(MissionError::new(
            path,
            format!(
                "the shot lasts {duration} s; a shot lasts at most {} s",
                limits::MAX_SHOT_DURATION_S
            ),
        ));
    }
    for (curve, points) in [
        ("look_from", &shot.easing_look_from),
        ("look_at", &shot.easing_look_at),
    ] {
        if points.len() > limits::MAX_EASING_POINTS {
            let path = if horus {
                format!(
                    "{}Curve.easingKnots",
                    if curve == "look_from" {
                        "lookFrom"
                    } else {
                        "lookAt"
                    }
                )
            } else {
                format!("easing.{curve}")
            };
            return Err(MissionError::new(
                path,
                format!(
                    "has {} easing points; a progress curve has at most {}",
                    points.len(),
                    limits::MAX_EASING_POINTS
                ),
            ));
        }
    }
    Ok(())
}

fn plan_shot(
    shot: &ShotMission,
    options: &PlanOptions,
    with_path: bool,
    progress: &mut dyn FnMut(Progress),
) -> Result<(PlanReport, Option<FlightPath>), PlanError> {
    check_shot_limits(shot)?;
    let mut stage = |s, f| {
        progress(Progress {
            stage: s,
            fraction: f,
        })
    };
    stage("design", 0.0);
    let designed = ShotTrajectory::from_mission(shot)?;
    stage("design", 1.0);
    let mut warnings: Vec<String> = match &shot.source {
        MissionSource::Horus { warnings } => warnings.clone(),
        MissionSource::Flightd => vec![],
    };
    warnings.extend(designed.repairs().iter().map(ToString::to_string));

    // The design's check grid is refused before the retime runs (the plan flown is
    // checked again below: a retime may lengthen it).
    let dt_s = options.dt_s;
    too_many_samples(feasibility::grid(designed.duration(), dt_s))?;

    // Where the path goes does not depend on its timing: a design that leaves the airspace
    // is not retimed.
    let home = shot_home(shot);
    if home.is_none() {
        warnings.push(HORUS_AIRSPACE_WARNING.to_string());
    }
    let design_airspace = match &home {
        Some(home) => Some(too_many_samples(airspace::check_trajectory(
            &shot.airspace,
            &designed,
            home,
            dt_s,
        ))?),
        None => None,
    };

    stage("retime", 0.0);
    let (retimed, retime_info) = match design_airspace.as_ref().and_then(|a| a.worst_violation()) {
        Some(v) => (
            None,
            RetimeInfo::not_attempted(designed.duration(), airspace_reason(v)),
        ),
        None => {
            let mode = options.retime.unwrap_or(shot.retime);
            let mut settings = RetimeSettings::default();
            if let Some(n) = options.retime_samples {
                settings.samples = n;
            }
            let outcome = retime::retime(&designed, &shot.vehicle, mode, &settings)?;
            (outcome.trajectory, outcome.info)
        }
    };
    stage("retime", 1.0);
    let flown: &dyn Trajectory = match &retimed {
        Some(t) => t,
        None => &designed,
    };

    let dynamics = Dynamics::new(&shot.vehicle)?;
    let duration_s = flown.duration();
    let check_settings = FeasibilitySettings {
        step_s: dt_s,
        ..Default::default()
    };
    stage("check", 0.0);
    let check = too_many_samples(feasibility::check(&dynamics, flown, &check_settings))?;
    let airspace_check = match &home {
        Some(home) => Some(too_many_samples(airspace::check_positions(
            &shot.airspace,
            check.samples.iter().map(|s| (s.t, s.position)),
            home,
        ))?),
        None => None,
    };
    stage("check", 1.0);
    let mut report = PlanReport::new(&shot.name, &shot.vehicle, duration_s, dt_s, &check);
    if let Some(a) = &airspace_check {
        report = report.with_airspace(a);
    }
    report.warnings = warnings;
    report.retime = Some(retime_info);
    if options.samples {
        report = report.with_samples(&check);
    }
    let path = if with_path {
        stage("path", 0.0);
        let path = FlightPath::plan(&dynamics, flown, shot.origin, &[])?;
        stage("path", 1.0);
        Some(path)
    } else {
        None
    };
    Ok((report, path))
}

/// Home in the planning frame (ENU m): a plan is made before home is known, so the
/// mission's origin stands in for it (for a mission without an origin the frame is about
/// home already). The daemon checks the airspace again against home before it flies.
pub fn planning_home() -> Vector3<f64> {
    Vector3::zeros()
}

/// Home in a shot's planning frame (ENU m): [`planning_home`] for a `flightd/mission@1`
/// shot; `None` for a Horus file, whose origin (`refLLH`) is the first camera pose in the
/// air rather than a place on the ground (the Horus shots' look-at points lie tens of
/// metres below it), so its height above home is not known before home is: its airspace is
/// not checked at planning ([`HORUS_AIRSPACE_WARNING`]).
pub fn shot_home(shot: &ShotMission) -> Option<Vector3<f64>> {
    match shot.source {
        MissionSource::Flightd => Some(planning_home()),
        MissionSource::Horus { .. } => None,
    }
}

/// The warning of a Horus shot's plan: its airspace is not checked.
pub const HORUS_AIRSPACE_WARNING: &str = "airspace: not checked: a Horus file's origin (refLLH) is its first camera pose, not the ground, \
     so heights above home are unknown until home is; the daemon checks the 2 m floor against home before it flies";

/// Why a design that leaves the airspace is not retimed (its `retime.reason`).
fn airspace_reason(v: &AirspaceViolation) -> String {
    format!(
        "the path goes {} ({} {:.2} m against the limit of {} m) between designed t = {:.2} s and {:.2} s: \
         the path's geometry, not its timing, decides where the vehicle is; move the keyframes or change the airspace",
        v.quantity.breach(),
        v.quantity,
        v.worst,
        v.limit,
        v.t_start,
        v.t_end
    )
}

/// The check's errors, [`FeasibilityError::TooManySamples`] worded for `--dt`.
fn too_many_samples<T>(r: Result<T, FeasibilityError>) -> Result<T, PlanError> {
    r.map_err(|e| match e {
        FeasibilityError::TooManySamples {
            samples,
            duration_s,
            step_s,
        } => PlanError::CheckSamples {
            samples,
            duration_s,
            dt_s: step_s,
        },
        e => PlanError::Check(e),
    })
}

fn plan_scan(
    m: &ScanMission,
    scene: &Scene,
    options: &PlanOptions,
    with_path: bool,
    progress: &mut dyn FnMut(Progress),
) -> Result<(ScanPlanReport, Option<FlightPath>), PlanError> {
    let problem = ScanProblem::from_mission(m);
    let settings = ScanSettings {
        threads: options.threads,
        ..ScanSettings::default()
    };
    let mut stage = |s, f| {
        progress(Progress {
            stage: s,
            fraction: f,
        })
    };
    let (plan, baselines) = if options.compare {
        let (plan, report) =
            scan::compare_scan_with_progress(&problem, scene, &settings, &mut stage)?;
        (plan, Some(report.baselines))
    } else {
        let plan = scan::plan_scan_with_progress(&problem, scene, &settings, &mut stage)?;
        (plan, None)
    };
    let mut report = scan::PlanReport::from_outcome(&plan, problem.budget_m);
    if options.samples {
        report = report.with_trajectory_samples(&plan);
    }
    let mut out = ScanPlanReport::new(&m.name, report, baselines);
    let mut path = None;
    if let Some(f) = &plan.flyable {
        // The timing flown (the retimed one when there is one): the same positions either
        // way, at the times they are flown.
        let dynamics = Dynamics::new(&m.vehicle)?;
        let retimed = f
            .progress
            .as_ref()
            .map(|p| RetimedTrajectory::new(&f.trajectory, p.clone()));
        let flown: &dyn Trajectory = match &retimed {
            Some(r) => r,
            None => &f.trajectory,
        };
        let home = planning_home();
        let check = airspace::check_trajectory(&m.airspace, flown, &home, options.dt_s);
        out = out.with_airspace(&too_many_samples(check)?);
        if with_path {
            stage("path", 0.0);
            path = Some(FlightPath::plan(
                &dynamics,
                flown,
                m.origin,
                &f.flown_triggers_s,
            )?);
            stage("path", 1.0);
        }
    }
    Ok((out, path))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{VehiclePresets, parse_mission};

    /// A two-keyframe shot: 20 m east in 10 s, looking at a point 30 m north.
    fn shot() -> Mission {
        let text = r#"{"format": "flightd/mission@1", "kind": "shot", "name": "line",
            "keyframes": [
                {"t": 0, "look_from": [0, 0, 20], "look_at": [0, 30, 0]},
                {"t": 10, "look_from": [20, 0, 20], "look_at": [20, 30, 0]}]}"#;
        parse_mission(text, &VehiclePresets::builtin()).unwrap()
    }

    fn request(mission: Mission, options: PlanOptions) -> PlanRequest {
        PlanRequest {
            mission,
            scene: None,
            options,
        }
    }

    #[test]
    fn a_shot_reports_its_three_stages_in_order() {
        let mut seen = Vec::new();
        let plan = plan(&request(shot(), PlanOptions::default()), &mut |p| {
            seen.push((p.stage, p.fraction))
        })
        .unwrap();
        let want: Vec<(&str, f64)> = SHOT_STAGES[..3]
            .iter()
            .flat_map(|&s| [(s, 0.0), (s, 1.0)])
            .collect();
        assert_eq!(seen, want);
        let MissionPlan::Shot(r) = &plan else {
            panic!("a shot's plan is a shot report")
        };
        // A slow straight line is feasible as designed.
        assert!(plan.feasible() && r.feasible, "{r:?}");
        assert_eq!(plan.name(), "line");
        assert_eq!(r.duration_s, 10.0);
        assert_eq!(r.dt_s, 0.02);
        let json: serde_json::Value = serde_json::from_str(&plan.to_json()).unwrap();
        assert_eq!(json["kind"], "shot");
        assert_eq!(json["feasible"], true);
    }

    #[test]
    fn options_out_of_range_are_refused_by_their_flag() {
        for dt in [0.0, -0.02, 1.5, f64::NAN, f64::INFINITY] {
            let o = PlanOptions {
                dt_s: dt,
                ..Default::default()
            };
            let e = o.validate().unwrap_err();
            assert!(e.to_string().starts_with("--dt must be"), "{e}");
            let e = plan(&request(shot(), o), &mut |_| {}).unwrap_err();
            assert!(
                matches!(e, PlanError::BadOption { option: "--dt", .. }),
                "{e}"
            );
        }
        for n in [0, 3, limits::MAX_RETIME_SAMPLES + 1, usize::MAX] {
            let o = PlanOptions {
                retime_samples: Some(n),
                ..Default::default()
            };
            let e = o.validate().unwrap_err();
            assert!(e.to_string().starts_with("--retime-samples must be"), "{e}");
        }
        for n in [limits::MIN_RETIME_SAMPLES, limits::MAX_RETIME_SAMPLES] {
            let o = PlanOptions {
                retime_samples: Some(n),
                dt_s: limits::MAX_DT_S,
                ..Default::default()
            };
            assert!(o.validate().is_ok());
        }
    }

    #[test]
    fn a_check_grid_over_the_limit_names_dt() {
        // 10 s every 0.05 ms: 200 001 samples.
        let o = PlanOptions {
            dt_s: 5e-5,
            ..Default::default()
        };
        let mut stages = Vec::new();
        let e = plan(&request(shot(), o), &mut |p| stages.push(p.stage)).unwrap_err();
        let PlanError::CheckSamples { samples, .. } = e else {
            panic!("{e}")
        };
        assert_eq!(samples, 200_001.0);
        let text = e.to_string();
        assert!(
            text.contains("use a larger --dt") && !text.contains("step_s"),
            "{text}"
        );
        // Refused before the retime runs.
        assert_eq!(stages, ["design", "design"]);
    }

    #[test]
    fn shots_built_in_code_are_held_to_the_mission_limits() {
        let Mission::Shot(mut s) = shot() else {
            unreachable!()
        };
        assert_eq!(check_shot_limits(&s), Ok(()));
        let mut long = s.clone();
        long.keyframes[1].t = 1e7;
        let e = plan(
            &request(Mission::Shot(long), PlanOptions::default()),
            &mut |_| {},
        )
        .unwrap_err();
        let e = match e {
            PlanError::Mission(e) => e,
            e => panic!("{e}"),
        };
        assert_eq!(e.path, "keyframes[1].t");
        let mut named = s.clone();
        named.name = "x".repeat(limits::MAX_NAME_CHARS + 1);
        assert_eq!(check_shot_limits(&named).unwrap_err().path, "name");
        named.source = MissionSource::Horus { warnings: vec![] };
        assert_eq!(check_shot_limits(&named).unwrap_err().path, "shotName");
        let k = s.keyframes[1];
        s.keyframes = (0..=limits::MAX_KEYFRAMES)
            .map(|i| crate::mission::Keyframe {
                t: i as f64 * 0.1,
                ..k
            })
            .collect();
        assert_eq!(check_shot_limits(&s).unwrap_err().path, "keyframes");
    }

    /// A dash east at 10 m, dipping to a keyframe 1 m above the origin half way: 60 m in
    /// 6 s, with `airspace` as given.
    fn dash(airspace: &str) -> Mission {
        let text = format!(
            r#"{{"format": "flightd/mission@1", "kind": "shot", "name": "dash",
            "keyframes": [
                {{"t": 0, "look_from": [0, 0, 10], "look_at": [0, 40, 0]}},
                {{"t": 3, "look_from": [30, 0, 1], "look_at": [30, 40, 0]}},
                {{"t": 6, "look_from": [60, 0, 10], "look_at": [60, 40, 0]}}]{airspace}}}"#
        );
        parse_mission(&text, &VehiclePresets::builtin()).unwrap()
    }

    fn shot_report(m: Mission) -> PlanReport {
        match plan(&request(m, PlanOptions::default()), &mut |_| {}).unwrap() {
            MissionPlan::Shot(r) => r,
            MissionPlan::Scan(_) => panic!("a shot"),
        }
    }

    /// A 20 m line east in `t` s at 20 m, looking at points 30 m north and 25 m up: the
    /// look is atan(5/30) = 9.46° above the IRIS+'s 0° stop all along.
    fn looking_up(t: f64) -> Mission {
        let text = format!(
            r#"{{"format": "flightd/mission@1", "kind": "shot", "name": "up",
            "keyframes": [
                {{"t": 0, "look_from": [0, 0, 20], "look_at": [0, 30, 25]}},
                {{"t": {t}, "look_from": [20, 0, 20], "look_at": [20, 30, 25]}}]}}"#
        );
        parse_mission(&text, &VehiclePresets::builtin()).unwrap()
    }

    #[test]
    fn a_look_above_the_gimbal_is_a_framing_warning_not_a_broken_limit() {
        let r = shot_report(looking_up(10.0));
        // The vehicle flies it as designed (no retime: timing cannot move the look)…
        assert!(r.feasible && r.violations.is_empty(), "{:?}", r.violations);
        assert_eq!(
            r.verdict,
            crate::plan_report::Verdict::FlyableWithFramingWarning
        );
        let rt = r.retime.as_ref().unwrap();
        assert_eq!((rt.method, rt.feasible, rt.iterations), ("none", true, 0));
        assert_eq!(r.duration_s, 10.0);
        // …with the gimbal at its 0° stop the whole 10 s, the look 9.46° off.
        assert_eq!(r.framing.len(), 1, "{:?}", r.framing);
        let f = &r.framing[0];
        assert_eq!(f.quantity, "gimbal_pitch_max");
        assert!((f.held_s - 10.0).abs() < 1e-9, "{f:?}");
        let off = (5.0f64 / 30.0).atan().to_degrees();
        assert!((f.off_max_deg - off).abs() < 1e-6, "{f:?}");
        assert_eq!((f.limit, f.unit), (0.0, "deg"));
        let json: serde_json::Value =
            serde_json::from_str(&MissionPlan::Shot(r).to_json()).unwrap();
        assert_eq!(json["verdict"], "flyable_with_framing_warning");
        assert_eq!(json["feasible"], true);
        assert!((json["framing"][0]["off_max_deg"].as_f64().unwrap() - off).abs() < 1e-6);
    }

    #[test]
    fn a_framing_warning_does_not_hide_a_broken_vehicle_limit() {
        // The same look, 20 m in 1.5 s with the retime off: too fast for the IRIS+.
        let o = PlanOptions {
            retime: Some(RetimeMode::Off),
            ..Default::default()
        };
        let MissionPlan::Shot(r) = plan(&request(looking_up(1.5), o), &mut |_| {}).unwrap() else {
            panic!("a shot")
        };
        assert!(!r.feasible && !r.violations.is_empty());
        assert_eq!(r.verdict, crate::plan_report::Verdict::Infeasible);
        assert!(
            r.violations
                .iter()
                .all(|v| !v.quantity.starts_with("gimbal"))
        );
        assert_eq!(r.framing.len(), 1, "{:?}", r.framing);
    }

    #[test]
    fn a_dash_below_the_floor_is_infeasible_with_the_interval() {
        let r = shot_report(dash(""));
        assert!(!r.feasible);
        let below: Vec<_> = r
            .violations
            .iter()
            .filter(|v| v.quantity == "height_min")
            .collect();
        assert_eq!(below.len(), 1, "{:?}", r.violations);
        let v = below[0];
        // Through the 1 m keyframe at t = 3 s, below the default 2 m floor.
        assert!(
            v.t_start < 3.0 && v.t_end > 3.0 && v.t_worst > v.t_start,
            "{v:?}"
        );
        assert!(
            v.worst <= 1.0 + 1e-9 && v.limit == 2.0 && v.unit == "m",
            "{v:?}"
        );
        // On the grid: the samples either side of the interval are at or above the floor,
        // those inside below it.
        let designed = ShotTrajectory::from_mission(match &dash("") {
            Mission::Shot(s) => s,
            _ => unreachable!(),
        })
        .unwrap();
        for (t, inside) in [
            (v.t_start, false),
            (v.t_start + 0.02, true),
            (v.t_end - 0.02, true),
            (v.t_end, false),
        ] {
            let z = designed.state(t).from[0].z;
            assert_eq!(z < 2.0, inside, "t = {t}: z = {z}");
        }
        let e = &r.max["height_min"];
        assert!(!e.within && e.value == v.worst && e.limit == 2.0);
        assert_eq!(r.limits["height_min"].kind, "min");
        assert!(!r.limits.contains_key("fence_outside"), "no fence");
        // The retime was not asked: timing cannot lift the path.
        let rt = r.retime.as_ref().unwrap();
        assert_eq!((rt.method, rt.feasible, rt.iterations), ("none", false, 0));
        assert_eq!(r.duration_s, 6.0);
        let reason = rt.reason.as_deref().unwrap();
        assert!(
            reason.contains("below the floor") && reason.contains("move the keyframes"),
            "{reason}"
        );
        let json: serde_json::Value =
            serde_json::from_str(&MissionPlan::Shot(r).to_json()).unwrap();
        assert_eq!(json["max"]["height_min"]["unit"], "m");
        assert!(
            json["violations"]
                .as_array()
                .unwrap()
                .iter()
                .any(|v| v["quantity"] == "height_min")
        );
    }

    #[test]
    fn a_lower_floor_lets_the_dash_be_retimed() {
        let r = shot_report(dash(r#", "airspace": {"floor_m": 0.5}"#));
        assert!(r.violations.iter().all(|v| v.quantity != "height_min"));
        assert!(r.max["height_min"].within && r.limits["height_min"].value == 0.5);
        // 60 m in 6 s is too fast for the IRIS+: the retime ran and made it feasible.
        let rt = r.retime.as_ref().unwrap();
        assert!(rt.method != "none" && rt.reason.is_none(), "{rt:?}");
        assert!(r.feasible && r.duration_s > 6.0, "{:?}", r.violations);
    }

    #[test]
    fn a_fence_is_checked_like_any_other_limit() {
        // A cylinder of 45 m about the origin: the dash leaves it near x = 45 m.
        let r = shot_report(dash(
            r#", "airspace": {"floor_m": 0.5, "fence": {"radius_m": 45, "ceiling_m": 9}}"#,
        ));
        assert!(!r.feasible);
        let quantities: Vec<&str> = r.violations.iter().map(|v| v.quantity.as_str()).collect();
        assert!(
            quantities.contains(&"fence_outside") && quantities.contains(&"height_max"),
            "{quantities:?}"
        );
        let out = r
            .violations
            .iter()
            .find(|v| v.quantity == "fence_outside")
            .unwrap();
        assert!(
            (out.worst - 15.0).abs() < 1e-6 && out.t_end == 6.0,
            "{out:?}"
        );
        assert_eq!(r.limits["fence_outside"].kind, "max");
        assert_eq!(r.limits["height_max"].value, 9.0);
        assert!(
            r.violations
                .windows(2)
                .all(|w| w[0].t_start <= w[1].t_start),
            "in time order"
        );
        assert!(
            r.retime
                .unwrap()
                .reason
                .unwrap()
                .contains("outside the fence")
        );
    }

    #[test]
    fn a_horus_shot_is_not_checked_against_an_airspace_it_cannot_know() {
        // Horus's refLLH is the first camera pose: the shot descends 10 m below its origin,
        // which would be 10 m under a floor about that origin.
        let text = r#"{"shotName": "down", "totalTimeMs": 20000, "lensProps": "MEDIUM",
            "keyFrameList": [
                {"cameraPose": {"lat": 37.427, "lng": -122.167, "altitude": 100.0, "altitudeMode": 2},
                 "lookAt": {"lat": 37.4275, "lng": -122.167, "altitude": 60.0}},
                {"cameraPose": {"lat": 37.4272, "lng": -122.167, "altitude": 90.0},
                 "lookAt": {"lat": 37.4275, "lng": -122.167, "altitude": 60.0}}],
            "keyframeTimes": [0, 20],
            "refLLH": {"lat": 37.427, "lng": -122.167, "altitude": 100.0}}"#;
        let m = parse_mission(text, &VehiclePresets::builtin()).unwrap();
        let Mission::Shot(s) = &m else {
            panic!("a shot")
        };
        assert_eq!(shot_home(s), None);
        let r = shot_report(m);
        assert!(r.feasible, "{:?}", r.violations);
        assert!(!r.max.contains_key("height_min") && !r.limits.contains_key("height_min"));
        assert!(
            r.warnings.iter().any(|w| w == HORUS_AIRSPACE_WARNING),
            "{:?}",
            r.warnings
        );
        // The same path as a flightd mission about the same origin is below the floor.
        let Mission::Shot(s) = dash("") else {
            unreachable!()
        };
        assert_eq!(shot_home(&s), Some(Vector3::zeros()));
    }

    #[test]
    fn a_scan_without_its_scene_is_refused() {
        let text = r#"{"format": "flightd/mission@1", "kind": "scan", "name": "box",
            "scene": "box-coarse",
            "scan_region": {"min": [-4, -4, 0], "max": [4, 4, 8]},
            "flight_region": {"min": [-12, -12, 0], "max": [12, 12, 16]},
            "grid_spacing_m": 4.0, "budget": {"distance_m": 120}, "speed_mps": 2.0,
            "image_interval_m": 3.5, "root": [-12, -12, 16], "safety_margin_m": 2.0}"#;
        let m = parse_mission(text, &VehiclePresets::builtin()).unwrap();
        let e = plan(&request(m, PlanOptions::default()), &mut |_| {}).unwrap_err();
        assert!(
            matches!(&e, PlanError::NoScene { name, scene } if name == "box" && scene == "box-coarse"),
            "{e}"
        );
    }
}

//! The serialisable comparison report of `flightd plan SCAN --compare --json`.

use serde::Serialize;

use super::camera_path::CameraPath;
use super::flyable::{FlyableError, FlyableScan};
use super::image_coverage::ImageCoverage;
use super::report_geometry::{CoverageModelOut, GridNodeOut, ImageOut, PathOut, SurfaceSampleOut};
use super::{ScanOutcome, ScanStatus, StageTimes};
use crate::retime::{RetimeInfo, RetimeStatus};
use crate::trajectory::Trajectory;

/// What the flyable stage achieved: one variant per outcome.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightStatus {
    /// In free space on the sampled check and feasible for the vehicle (as designed,
    /// retimed, or uniformly stretched: see `retime`).
    Feasible,
    /// In free space, but no timing is feasible for the vehicle (see `retime.reason`).
    InfeasibleForVehicle,
    /// In free space and timed for the vehicle by the planner's own check
    /// ([`super::scan_trajectory::ScanTrajectory::fit_to_vehicle`]), but not confirmed by the
    /// retime (`retime_trajectory` off).
    NotRetimed,
    /// The spline could not be kept in free space (see `message`).
    LeavesFreeSpace,
    /// No trajectory: the path is too short or the spline or retime inputs failed (see
    /// `message`).
    NotBuilt,
}

/// The flyable trajectory's figures (times in s).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FlightReport {
    /// The outcome.
    pub status: FlightStatus,
    /// Why it failed, when it did.
    pub message: Option<String>,
    /// Duration of the trajectory as timed for the vehicle, before the retime, s.
    pub designed_duration_s: Option<f64>,
    /// Duration of the timing that is flown, s.
    pub duration_s: Option<f64>,
    /// Camera triggers (every `image_interval_m` of flown path).
    pub triggers: usize,
    /// Keyframes inserted to keep the spline in free space.
    pub inserted_keyframes: usize,
    /// Keyframe looks turned to keep the look in the gimbal's range (coverages are of the
    /// looks before these turns).
    pub turned_looks: usize,
    /// Sharp turns the camera stops at.
    pub stops: usize,
    /// How the retime ended.
    pub retime_status: Option<RetimeStatus>,
    /// The retime's report.
    pub retime: Option<RetimeInfo>,
}

impl FlightReport {
    /// The report of a flyable stage's result.
    pub fn of(built: &Result<FlyableScan, FlyableError>) -> Self {
        let failed = |status, e: &FlyableError| FlightReport {
            status,
            message: Some(e.to_string()),
            designed_duration_s: None,
            duration_s: None,
            triggers: 0,
            inserted_keyframes: 0,
            turned_looks: 0,
            stops: 0,
            retime_status: None,
            retime: None,
        };
        match built {
            Err(e @ FlyableError::LeavesFreeSpace { .. }) => {
                failed(FlightStatus::LeavesFreeSpace, e)
            }
            Err(e) => failed(FlightStatus::NotBuilt, e),
            Ok(f) => {
                let designed = f.trajectory.duration();
                let (status, duration) = match &f.retime {
                    None => (FlightStatus::NotRetimed, designed),
                    Some((_, info)) if info.feasible => (FlightStatus::Feasible, info.duration_s),
                    Some((_, info)) => (FlightStatus::InfeasibleForVehicle, info.duration_s),
                };
                FlightReport {
                    status,
                    message: None,
                    designed_duration_s: Some(designed),
                    duration_s: Some(duration),
                    triggers: f.triggers_s.len(),
                    inserted_keyframes: f.inserted_keyframes,
                    turned_looks: f.turned_looks,
                    stops: f.trajectory.stops(),
                    retime_status: f.retime.as_ref().map(|r| r.0),
                    retime: f.retime.as_ref().map(|r| r.1.clone()),
                }
            }
        }
    }
}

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
    /// The flyable trajectory.
    pub flight: FlightReport,
    /// Coverage of the reported `images` (as flown), sr: the sum of the surface samples'
    /// `coverage_sr` and of the images' `gain_sr`.
    pub coverage_of_images: f64,
    /// The constants of the coverage model the figures are scored with.
    pub coverage_model: CoverageModelOut,
    /// The path flown: the trajectory's keyframes (its samples with `--samples`), or the
    /// camera path's vertices when no trajectory was built.
    pub path: PathOut,
    /// Every image, in the order taken.
    pub images: Vec<ImageOut>,
    /// The grid nodes the walk visits, in walk order.
    pub grid_nodes: Vec<GridNodeOut>,
    /// Every surface sample with its coverage by `images`.
    pub surface_samples: Vec<SurfaceSampleOut>,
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
            flight: plan.flight.clone(),
            coverage_of_images: plan.images.total_sr,
            coverage_model: plan.coverage_model,
            path: match &plan.flyable {
                Some(f) => PathOut::of_flyable(f),
                None => PathOut::of_camera_path(&plan.path),
            },
            images: ImageOut::all(&plan.images),
            grid_nodes: plan
                .grid_nodes
                .iter()
                .map(|(i, p)| GridNodeOut::new(*i, p))
                .collect(),
            surface_samples: SurfaceSampleOut::all(&plan.samples, &plan.images.per_sample_sr),
        }
    }

    /// Adds the samples of the flown trajectory to `path` (`--samples`; nothing without a
    /// trajectory).
    pub fn with_trajectory_samples(mut self, plan: &ScanOutcome) -> Self {
        if let Some(f) = &plan.flyable {
            self.path = self.path.with_samples(f);
        }
        self
    }
}

/// A baseline's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BaselineReport {
    /// Coverage of images every `image_interval_m` along its path, sr.
    pub coverage_along_path: f64,
    /// Path length, m.
    pub length_m: f64,
    /// Its camera path's vertices (none when the baseline found no path).
    pub path: PathOut,
    /// Its images every `image_interval_m` along the path, with their gains.
    pub images: Vec<ImageOut>,
}

impl BaselineReport {
    /// The report of a baseline's `path` (`None`: it found none) whose `images` are scored.
    pub fn of(path: Option<&CameraPath>, coverage_along_path: f64, images: &ImageCoverage) -> Self {
        BaselineReport {
            coverage_along_path,
            length_m: path.map_or(0.0, CameraPath::length_m),
            path: PathOut::of_camera_path(path.unwrap_or(&CameraPath::default())),
            images: ImageOut::all(images),
        }
    }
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

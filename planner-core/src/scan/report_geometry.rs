//! The geometry of a scan plan in its report: the path flown, the images, the selected grid
//! nodes, the surface samples with their coverage, and the coverage model's constants, so
//! that a plan can be previewed (a heat map) and re-scored with another coverage model
//! (`docs/plan-report.md`, "Scan missions"). Every position is in the local ENU frame about
//! the mission origin, m; every look a unit ENU vector; times are plan times of the timing
//! flown, s.

use nalgebra::Vector3;
use serde::Serialize;

use super::camera_path::CameraPath;
use super::flyable::FlyableScan;
use super::image_coverage::{ImageCoverage, flown_time};
use super::settings::{HEMISPHERE_DIRECTIONS, ScanSettings};
use super::surface_samples::SurfaceSamples;
use crate::dynamics::gimbal::gimbal_pitch;
use crate::retime::RetimedTrajectory;
use crate::trajectory::Trajectory;

/// Step of the sampled trajectory (`--samples`), s.
pub const TRAJECTORY_SAMPLE_STEP_S: f64 = 0.1;

/// Most samples of the sampled trajectory (`--samples`): beyond
/// `TRAJECTORY_SAMPLE_STEP_S × (this − 1)` of flight the step widens to fit.
pub const MAX_TRAJECTORY_SAMPLES: usize = 10_000;

fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn pitch_deg(look: &Vector3<f64>) -> f64 {
    gimbal_pitch(look).to_degrees()
}

/// What a path in the report was taken from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PathSource {
    /// The flown trajectory: keyframes of its look-from spline, with times.
    Trajectory,
    /// The camera path's polyline (no trajectory: a baseline, or a plan whose trajectory
    /// was not built): its vertices, without times.
    CameraPath,
}

/// A keyframe of a path.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct KeyframeOut {
    /// Plan time the camera passes it in the timing flown, s (`null` for a camera path).
    pub t_s: Option<f64>,
    /// Distance along the path, m.
    pub s_m: f64,
    /// Camera position, local ENU, m.
    pub p: [f64; 3],
    /// Unit look direction, ENU.
    pub look: [f64; 3],
}

/// A sample of the flown trajectory (`--samples`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TrajectorySampleOut {
    /// Plan time, s.
    pub t_s: f64,
    /// Camera position, local ENU, m.
    pub p: [f64; 3],
    /// Camera velocity, ENU, m/s.
    pub v: [f64; 3],
    /// Unit look direction, ENU.
    pub look: [f64; 3],
    /// Gimbal pitch of the look, deg (0 level, −90 straight down).
    pub gimbal_pitch_deg: f64,
}

/// A path: its keyframes and, for a trajectory with `--samples`, its samples.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PathOut {
    /// What the keyframes are.
    pub source: PathSource,
    /// The keyframes, in path order.
    pub keyframes: Vec<KeyframeOut>,
    /// The flown trajectory on a uniform grid from 0 to its duration (both ends), of step
    /// duration / ⌈duration / [`TRAJECTORY_SAMPLE_STEP_S`]⌉, at most
    /// [`MAX_TRAJECTORY_SAMPLES`] samples; with `--samples` only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples: Option<Vec<TrajectorySampleOut>>,
}

impl PathOut {
    /// The keyframes of the flown trajectory of `f` (no samples).
    pub fn of_flyable(f: &FlyableScan) -> Self {
        let traj = &f.trajectory;
        let keyframes = traj
            .knots_m()
            .iter()
            .map(|&s| {
                let (p, offset) = traj.at_length(s);
                KeyframeOut {
                    t_s: Some(flown_time(f, traj.timing().time_at(s))),
                    s_m: s,
                    p: arr(&p),
                    look: arr(&offset.normalize()),
                }
            })
            .collect();
        PathOut {
            source: PathSource::Trajectory,
            keyframes,
            samples: None,
        }
    }

    /// The vertices of a camera path.
    pub fn of_camera_path(path: &CameraPath) -> Self {
        let mut s = 0.0;
        let keyframes = path
            .points
            .iter()
            .zip(&path.looks)
            .enumerate()
            .map(|(i, (p, l))| {
                if i > 0 {
                    s += (p - path.points[i - 1]).norm();
                }
                KeyframeOut {
                    t_s: None,
                    s_m: s,
                    p: arr(p),
                    look: arr(l),
                }
            })
            .collect();
        PathOut {
            source: PathSource::CameraPath,
            keyframes,
            samples: None,
        }
    }

    /// Adds the samples of the timing flown of `f`.
    pub fn with_samples(mut self, f: &FlyableScan) -> Self {
        let retimed = f
            .progress
            .as_ref()
            .map(|p| RetimedTrajectory::new(&f.trajectory, p.clone()));
        let flown: &dyn Trajectory = match &retimed {
            Some(r) => r,
            None => &f.trajectory,
        };
        let duration = flown.duration();
        let steps = ((duration / TRAJECTORY_SAMPLE_STEP_S).ceil() as usize)
            .clamp(1, MAX_TRAJECTORY_SAMPLES - 1);
        let samples = (0..=steps)
            .map(|k| {
                let t = duration * k as f64 / steps as f64;
                let st = flown.state(t);
                let d = st.at[0] - st.from[0];
                let look = if d.norm() > 1e-9 {
                    d.normalize()
                } else {
                    Vector3::new(0.0, 0.0, -1.0)
                };
                TrajectorySampleOut {
                    t_s: t,
                    p: arr(&st.from[0]),
                    v: arr(&st.from[1]),
                    look: arr(&look),
                    gimbal_pitch_deg: pitch_deg(&look),
                }
            })
            .collect();
        self.samples = Some(samples);
        self
    }
}

/// An image: where and when it is taken, and what it adds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImageOut {
    /// Plan time of the trigger in the timing flown, s (`null` for a camera path).
    pub t_s: Option<f64>,
    /// Distance along the path, m.
    pub s_m: f64,
    /// Camera position, local ENU, m.
    pub p: [f64; 3],
    /// Unit look direction, ENU.
    pub look: [f64; 3],
    /// Gimbal pitch of the look, deg (0 level, −90 straight down).
    pub gimbal_pitch_deg: f64,
    /// Coverage the image adds to the images before it, sr.
    pub gain_sr: f64,
}

impl ImageOut {
    /// Every image of `c` with its gain.
    pub fn all(c: &ImageCoverage) -> Vec<ImageOut> {
        c.images
            .iter()
            .zip(&c.gains_sr)
            .map(|(img, &g)| ImageOut {
                t_s: img.t_s,
                s_m: img.s_m,
                p: arr(&img.pose.position),
                look: arr(&img.pose.look),
                gimbal_pitch_deg: pitch_deg(&img.pose.look),
                gain_sr: g,
            })
            .collect()
    }
}

/// A grid node of the plan's walk.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GridNodeOut {
    /// Index of the node in the candidate grid (the ground set's free nodes).
    pub index: usize,
    /// Position, local ENU, m.
    pub p: [f64; 3],
}

impl GridNodeOut {
    /// The node `index` at `p` (m).
    pub fn new(index: usize, p: &Vector3<f64>) -> Self {
        GridNodeOut { index, p: arr(p) }
    }
}

/// A surface sample with its coverage by the plan's images.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SurfaceSampleOut {
    /// Position on the mesh, local ENU, m.
    pub p: [f64; 3],
    /// Unit outward normal, ENU.
    pub normal: [f64; 3],
    /// Coverage by the plan's images, sr, in [0, `coverage_model.sample_max_sr`].
    pub coverage_sr: f64,
}

impl SurfaceSampleOut {
    /// Every sample of `samples` with its coverage `per_sample_sr` (sr, one per sample).
    pub fn all(samples: &SurfaceSamples, per_sample_sr: &[f64]) -> Vec<SurfaceSampleOut> {
        samples
            .points
            .iter()
            .zip(&samples.normals)
            .zip(per_sample_sr)
            .map(|((p, n), &c)| SurfaceSampleOut {
                p: arr(p),
                normal: arr(n),
                coverage_sr: c,
            })
            .collect()
    }
}

/// The constants of the coverage model the plan was scored with (`docs/plan-report.md`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CoverageModelOut {
    /// Hemisphere directions per sample, K.
    pub hemisphere_directions: usize,
    /// θ_max, the largest angular radius of the covered disk, deg.
    pub theta_max_deg: f64,
    /// t₀, the distance up to which the disk has radius θ_max, m.
    pub t0_m: f64,
    /// t_half, the distance over which the radius halves beyond t₀, m.
    pub t_half_m: f64,
    /// Horizontal field of view, deg.
    pub fov_horizontal_deg: f64,
    /// Vertical field of view, deg.
    pub fov_vertical_deg: f64,
    /// Occlusion rays start this far off the surface along its normal, m.
    pub ray_offset_m: f64,
    /// Coverage of a sample with every direction covered (Σₖ wₖ), sr.
    pub sample_max_sr: f64,
}

impl CoverageModelOut {
    /// The constants of `settings`.
    pub fn of(settings: &ScanSettings) -> Self {
        CoverageModelOut {
            hemisphere_directions: HEMISPHERE_DIRECTIONS,
            theta_max_deg: settings.theta_max_rad.to_degrees(),
            t0_m: settings.t0_m,
            t_half_m: settings.t_half_m,
            fov_horizontal_deg: settings.fov_horizontal_rad.to_degrees(),
            fov_vertical_deg: settings.fov_vertical_rad.to_degrees(),
            ray_offset_m: super::coverage::SURFACE_OFFSET_M,
            sample_max_sr: super::image_coverage::max_per_sample_sr(),
        }
    }
}

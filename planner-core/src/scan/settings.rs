//! Every tunable of scan planning, with defaults from chapter 4 of Roberts' thesis.

use serde::{Deserialize, Serialize};

/// Number of hemisphere directions per surface sample (K = 256, §4.6.3). Fixed: the
/// coverage masks are 256-bit words.
pub const HEMISPHERE_DIRECTIONS: usize = 256;

/// Most worker threads [`ScanSettings::threads`] accepts.
pub const MAX_THREADS: usize = 256;

/// Stack of each planner worker thread, bytes (the main thread's usual 8 MiB: the whole
/// plan, the MILP solver included, runs on the pool).
const WORKER_STACK_BYTES: usize = 8 << 20;

/// Settings of the scan planner. Construct with [`ScanSettings::default`] and override
/// fields (or use the `with_*` helpers); every field documents its unit and the thesis value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScanSettings {
    /// θ_max, the largest angular radius (rad) of the hemisphere disk a camera covers
    /// (§4.3: 22.5°).
    pub theta_max_rad: f64,
    /// t₀, the distance (m) up to which a camera covers the full θ_max disk (§4.6.3: 4 m).
    pub t0_m: f64,
    /// t_half, the distance (m) over which the disk radius halves beyond t₀ (§4.6.3: 12 m).
    pub t_half_m: f64,
    /// Look-at directions per grid node, uniform on the downward hemisphere (§4.6.1: 50).
    pub orientations: usize,
    /// Target number of surface samples, Poisson-disk spread on the mesh inside
    /// `scan_region` (§4.6.2: ~1 500–2 000).
    pub surface_samples: usize,
    /// Horizontal field of view of the camera, rad (default 94.4°, the GoPro MEDIUM lens of
    /// the Horus tool).
    pub fov_horizontal_rad: f64,
    /// Vertical field of view of the camera, rad (default 4:3 aspect of the horizontal one,
    /// ≈ 78.9°).
    pub fov_vertical_rad: f64,
    /// Edge of an occupancy voxel, m.
    pub voxel_m: f64,
    /// Iterations of the orienteering local search (remove a block, repair, refill).
    pub local_search_iterations: usize,
    /// Rounds of re-solving the orienteering on the modular lower bound of the coverage
    /// that is tight at the current tour (greedy order seeded with the tour's nodes); stops
    /// early when a round does not raise the coverage.
    pub refine_rounds: usize,
    /// Rounds of the local search on the true coverage of the walk
    /// ([`super::tour_search`]); zero skips it.
    pub tour_search_rounds: usize,
    /// Look directions on the downward hemisphere each image along the path may take
    /// (besides the look interpolated between the path's vertices).
    pub image_orientations: usize,
    /// Most coordinate-ascent passes when aiming cameras (each pass gives every camera the
    /// orientation of largest marginal gain given the others).
    pub aim_passes: usize,
    /// Whether the flyable trajectory, already timed for the vehicle by its own check, is
    /// confirmed (and if need be fixed) by the retime (`crate::retime`).
    pub retime_trajectory: bool,
    /// Time limit of the orienteering MILP (it mostly supplies the upper bound), s. Zero
    /// skips the solver. Default 1 s: on the barn at 960 m the bound (gap 0.16 %) is the
    /// same at 0.5, 1 and 2 s.
    pub milp_time_limit_s: f64,
    /// Seed of every random choice (surface samples, local search, RANDOM baseline).
    pub seed: u64,
    /// Worker threads of the planner's own thread pool (a local rayon pool, never the
    /// global one), count; 0 = every available core. Default 0. Every stage that runs in
    /// parallel (visibility and coverage masks, the greedy's first gains, shortest paths,
    /// the tour search's two starts and its removal and bound evaluations, the candidate
    /// walks' aiming, image scoring, the baselines) splits its work by index and joins it in
    /// index order, so the plan is the same for every count; 1 runs everything on one
    /// thread. At most [`MAX_THREADS`].
    pub threads: usize,
}

/// 4:3 vertical field of view for a horizontal one (rad).
fn vertical_fov(horizontal_rad: f64) -> f64 {
    2.0 * ((horizontal_rad / 2.0).tan() * 0.75).atan()
}

impl Default for ScanSettings {
    fn default() -> Self {
        let h = 94.4_f64.to_radians();
        ScanSettings {
            theta_max_rad: 22.5_f64.to_radians(),
            t0_m: 4.0,
            t_half_m: 12.0,
            orientations: 50,
            surface_samples: 2000,
            fov_horizontal_rad: h,
            fov_vertical_rad: vertical_fov(h),
            voxel_m: 1.0,
            local_search_iterations: 400,
            refine_rounds: 1,
            tour_search_rounds: 4,
            image_orientations: 100,
            aim_passes: 4,
            retime_trajectory: true,
            milp_time_limit_s: 1.0,
            seed: 0x5ca7_0001,
            threads: 0,
        }
    }
}

impl ScanSettings {
    /// θᵢⱼ = θ_max·2^(−max(t − t₀, 0)/t_half), the disk radius (rad) at distance `t_m` (m).
    pub fn disk_radius_rad(&self, t_m: f64) -> f64 {
        self.theta_max_rad * (-(t_m - self.t0_m).max(0.0) / self.t_half_m).exp2()
    }

    /// The bounds of the true-coverage tour search.
    pub fn tour_search(&self) -> super::tour_search::TourSearchSettings {
        super::tour_search::TourSearchSettings {
            rounds: self.tour_search_rounds,
            ..Default::default()
        }
    }

    /// The number of worker threads to use (at least 1): `threads`, or every available
    /// core when it is 0.
    pub fn worker_threads(&self) -> usize {
        if self.threads > 0 {
            self.threads
        } else {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        }
    }

    /// The planner's thread pool: [`Self::worker_threads`] workers named `scan-N`.
    pub fn thread_pool(&self) -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
        rayon::ThreadPoolBuilder::new()
            .num_threads(self.worker_threads())
            .thread_name(|i| format!("scan-{i}"))
            .stack_size(WORKER_STACK_BYTES)
            .build()
    }

    /// Checks every field; the error names the field, the value and the accepted range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SettingsError {
                    field,
                    value: v,
                    expected: "a finite value > 0",
                })
            }
        };
        positive("theta_max_rad", self.theta_max_rad)?;
        positive("t_half_m", self.t_half_m)?;
        positive("voxel_m", self.voxel_m)?;
        if !(self.t0_m.is_finite() && self.t0_m >= 0.0) {
            return Err(SettingsError {
                field: "t0_m",
                value: self.t0_m,
                expected: "a finite value >= 0",
            });
        }
        for (field, v) in [
            ("fov_horizontal_rad", self.fov_horizontal_rad),
            ("fov_vertical_rad", self.fov_vertical_rad),
        ] {
            if !(v > 0.0 && v < std::f64::consts::PI) {
                return Err(SettingsError {
                    field,
                    value: v,
                    expected: "an angle in (0, π) rad",
                });
            }
        }
        for (field, n) in [
            ("orientations", self.orientations),
            ("image_orientations", self.image_orientations),
            ("surface_samples", self.surface_samples),
        ] {
            if n == 0 {
                return Err(SettingsError {
                    field,
                    value: 0.0,
                    expected: "at least 1",
                });
            }
        }
        if self.threads > MAX_THREADS {
            return Err(SettingsError {
                field: "threads",
                value: self.threads as f64,
                expected: "at most 256 (0 = every available core)",
            });
        }
        if !(self.milp_time_limit_s.is_finite() && self.milp_time_limit_s >= 0.0) {
            return Err(SettingsError {
                field: "milp_time_limit_s",
                value: self.milp_time_limit_s,
                expected: "a finite value >= 0 (0 skips the solver)",
            });
        }
        Ok(())
    }
}

/// A [`ScanSettings`] field out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scan setting `{field}` = {value} is out of range: expected {expected}")]
pub struct SettingsError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What is accepted.
    pub expected: &'static str,
}

//! Scan planning (chapter 4 of Roberts' thesis; Roberts et al., ICCV 2017): from coarse scene
//! geometry, a closed camera path within a travel budget that maximises a submodular
//! coverage model.
//!
//! Pipeline ([`plan_scan`]): occupancy grid → ground set → surface samples → visibility and
//! coverage model → lazy greedy (additive rewards) → orienteering (local search, then the
//! MILP of eq. 4.11 for the bound) → local search on the true coverage of the walk →
//! camera path with images every `image_interval_m`, each aimed (orientation chosen for the
//! coverage of all images together) → the flyable trajectory → its images as flown, scored
//! image by image and sample by sample ([`image_coverage`]) for the report's geometry
//! ([`report_geometry`]: path, images, grid nodes, per-sample coverage).
//! [`compare_scan`] also runs the OVERHEAD, RANDOM and NEXT-BEST-VIEW baselines.
//!
//! The scan region (what to cover) may reach past the flight region (where to fly): the
//! samples come from the scan region, the grid, the free space and every pose from the
//! flight region, and the scene outside the flight region still keeps its margin
//! ([`occupancy`]).

pub mod aiming;
pub mod baselines;
pub mod bvh;
pub mod camera_path;
pub mod coverage;
pub mod coverage_counts;
pub mod flyable;
pub mod greedy;
pub mod grid_graph;
pub mod ground_set;
pub mod image_coverage;
pub mod local_search;
pub mod occupancy;
pub mod orienteering;
pub mod report;
pub mod report_geometry;
pub mod scan_trajectory;
pub mod scene;
pub mod settings;
pub mod surface_samples;
pub mod timing;
pub mod tour_search;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use nalgebra::Vector3;
use rayon::prelude::*;

pub use crate::mission::Aabb;
use crate::mission::ScanMission;
pub use camera_path::CameraPath;
pub use report::{
    BaselineReport, BaselineReports, FlightReport, FlightStatus, PlanReport, ScanReport,
};
pub use scene::{Scene, SceneError, SceneLimits};
pub use settings::{ScanSettings, SettingsError};

use bvh::RayCaster;
use coverage::{CameraPose, CoverageModel, Visibility};
use greedy::{GreedyResult, lazy_greedy, lazy_greedy_seeded};
use grid_graph::{GridGraph, TerminalPaths};
use ground_set::GroundSet;
use image_coverage::ImageCoverage;
use local_search::{LocalSearchSettings, OrienteeringInstance, local_search, local_search_from};
use occupancy::Occupancy;
use orienteering::{MilpOutcome, MilpStatus};
use surface_samples::{SurfaceSamples, sample_surface};

/// What the scan planner needs from a scan mission (all m, local ENU).
#[derive(Clone, Debug, PartialEq)]
pub struct ScanProblem {
    /// Region whose surfaces are to be covered, m.
    pub scan_region: Aabb,
    /// Region the camera may fly in; its ceiling is obstacle-free, m.
    pub flight_region: Aabb,
    /// Grid spacing of candidate positions, m (adjusted per axis to meet the borders).
    pub grid_spacing_m: f64,
    /// Largest path length, m.
    pub budget_m: f64,
    /// Cruise speed, m/s.
    pub speed_mps: f64,
    /// Distance between images along the path, m.
    pub image_interval_m: f64,
    /// Start and end of the closed path, m.
    pub root: Vector3<f64>,
    /// Clearance from the scene, m.
    pub safety_margin_m: f64,
    /// The vehicle that flies the scan (limits for the trajectory's timing and the retime).
    pub vehicle: crate::vehicle::Vehicle,
}

/// Why a scan cannot be planned.
#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    /// A field of the problem is out of range.
    #[error("scan problem field `{field}` is invalid: {reason}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is wrong and what is expected.
        reason: String,
    },
    /// A settings field is out of range.
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// The root is not in free space.
    #[error(
        "root ({x:.2}, {y:.2}, {z:.2}) m is not in free space (inside the scene or within safety_margin_m of it, or outside flight_region): move it"
    )]
    RootNotFree {
        /// m.
        x: f64,
        /// m.
        y: f64,
        /// m.
        z: f64,
    },
    /// No grid node is free (or reachable from the root).
    #[error(
        "no free grid node is reachable from the root: enlarge flight_region, reduce safety_margin_m or grid_spacing_m"
    )]
    NoFreeNodes,
    /// No surface of the scene lies inside the scan region.
    #[error("no scene surface inside scan_region: check the region and the scene's frame")]
    NoSurface,
    /// The planner's thread pool could not be started.
    #[error("could not start the planner's {threads} worker threads: {reason}")]
    ThreadPool {
        /// Threads asked for.
        threads: usize,
        /// The system's reason.
        reason: String,
    },
}

/// How a scan plan ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScanStatus {
    /// The tour is proven optimal for the additive rewards (MILP gap closed).
    Optimal,
    /// A tour with a proven bound on the additive objective (see `mip_gap`).
    WithinGap,
    /// A local-search tour without a bound (solver skipped, or no bound in its time).
    NoBound,
    /// No camera position sees any surface sample: the path is the root alone.
    NothingVisible,
}

/// Wall-clock time of each stage, ms.
pub type StageTimes = BTreeMap<String, f64>;

/// A progress report: `(stage, fraction)`, with the stage named as in [`StageTimes`]
/// (`trajectory` includes its `retime`; `baselines` for [`compare_scan_with_progress`]),
/// fraction 0 when the stage starts, 1 when it ends, values between where its loop allows.
pub type ProgressFn<'a> = &'a mut dyn FnMut(&'static str, f64);

/// A [`ProgressFn`] that the planner's worker threads may call.
type SendProgress<'a> = &'a mut (dyn FnMut(&'static str, f64) + Send);

/// Runs `f` on `pool` (the whole of it: every parallel iterator inside runs on the pool's
/// workers, never on rayon's global pool) while this thread relays `f`'s progress reports to
/// `progress` as they come; `progress` need not be `Send`. Called from one of `pool`'s own
/// workers, `f` runs in place and its reports follow when it ends.
fn on_pool<R: Send>(
    pool: &rayon::ThreadPool,
    progress: ProgressFn<'_>,
    f: impl FnOnce(SendProgress<'_>) -> R + Send,
) -> R {
    if pool.current_thread_index().is_some() {
        let mut reports = Vec::new();
        let out = f(&mut |stage, fraction| reports.push((stage, fraction)));
        for (stage, fraction) in reports {
            progress(stage, fraction);
        }
        return out;
    }
    let (tx, rx) = std::sync::mpsc::channel();
    let mut out = None;
    pool.in_place_scope(|scope| {
        let out = &mut out;
        scope.spawn(move |_| {
            let mut relay = |stage: &'static str, fraction: f64| {
                // The receiver outlives the job (it waits for the sender's drop).
                let _ = tx.send((stage, fraction));
            };
            *out = Some(f(&mut relay));
        });
        // Ends when the job drops its sender (also when it panics; the scope then
        // re-raises the panic).
        for (stage, fraction) in rx {
            progress(stage, fraction);
        }
    });
    out.expect("the planning job ended")
}

/// Progress of a stage whose `steps` parts run in parallel: each part that ends reports
/// `ended / steps` (while below 1), from whichever thread ends it, so the fractions rise.
struct PartsDone<'a, 'p> {
    stage: &'static str,
    steps: usize,
    state: Mutex<(usize, &'a mut (dyn FnMut(&'static str, f64) + Send + 'p))>,
}

impl<'a, 'p> PartsDone<'a, 'p> {
    fn new(
        progress: &'a mut (dyn FnMut(&'static str, f64) + Send + 'p),
        stage: &'static str,
        steps: usize,
    ) -> Self {
        PartsDone {
            stage,
            steps,
            state: Mutex::new((0, progress)),
        }
    }

    /// One part ended.
    fn ended(&self) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.0 += 1;
        if s.0 < self.steps {
            let fraction = s.0 as f64 / self.steps as f64;
            (s.1)(self.stage, fraction);
        }
    }
}

/// Everything derived from the scene once and shared by the planner and the baselines.
pub struct ScanContext {
    /// The problem.
    pub problem: ScanProblem,
    /// Settings.
    pub settings: ScanSettings,
    /// Occupancy of the flight region.
    pub occupancy: Occupancy,
    /// Candidate poses.
    pub ground: GroundSet,
    /// Surface samples.
    pub samples: SurfaceSamples,
    /// Ray caster.
    pub caster: RayCaster,
    /// Coverage model.
    pub model: CoverageModel,
    /// Lazy greedy on the model.
    pub greedy: GreedyResult,
    /// Grid graph over the free nodes.
    pub graph: GridGraph,
    /// Node closest to the root.
    pub root_node: usize,
    /// Budget left for the grid walk after root ↔ root node, m.
    pub walk_budget_m: f64,
    /// Highest scene point inside the scan region, m.
    pub scene_top_m: f64,
    /// Stage times so far, ms.
    pub stage_ms: StageTimes,
    /// The planner's thread pool ([`ScanSettings::threads`] workers): every stage of this
    /// context runs on it.
    pool: Arc<rayon::ThreadPool>,
}

/// The scan plan.
#[derive(Clone, Debug)]
pub struct ScanOutcome {
    /// How planning ended.
    pub status: ScanStatus,
    /// The closed grid walk (graph node ids, first = last = root node).
    pub walk: Vec<usize>,
    /// The camera path: root, the walk, root.
    pub path: CameraPath,
    /// Selected poses: the walk's cameras (after the tour search, one per image the path
    /// takes near each walk node, see [`tour_search::ImageSpacing`]; otherwise the tour's
    /// nodes with their greedy orientation).
    pub poses: Vec<CameraPose>,
    /// Coverage of the selected poses, sr.
    pub coverage: f64,
    /// Coverage of images every `image_interval_m` along the path, sr.
    pub coverage_along_path: f64,
    /// Coverage if every hemisphere direction of every sample were covered, sr.
    pub coverage_max: f64,
    /// Path length, m.
    pub length_m: f64,
    /// Additive reward of the walk, sr.
    pub reward: f64,
    /// The MILP's result.
    pub milp: MilpOutcome,
    /// Relative gap (bound − reward) / reward, if the solver gave a bound; not clamped, so a
    /// negative gap (a bound below the reward achieved: a wrong model or solve) shows.
    pub mip_gap: Option<f64>,
    /// Marginal-gain evaluations of the lazy greedy.
    pub greedy_evaluations: u64,
    /// Wall-clock time per stage, ms.
    pub stage_ms: StageTimes,
    /// The flyable trajectory (`None` when it could not be built: see `flight`).
    pub flyable: Option<flyable::FlyableScan>,
    /// What the flyable stage achieved.
    pub flight: FlightReport,
    /// The images of the flown trajectory (of `path` when there is none), scored image by
    /// image and sample by sample.
    pub images: ImageCoverage,
    /// The distinct grid nodes of `walk` in walk order: (index in the ground set,
    /// position in m).
    pub grid_nodes: Vec<(usize, Vector3<f64>)>,
    /// The surface samples scored.
    pub samples: SurfaceSamples,
    /// The constants of the coverage model.
    pub coverage_model: report_geometry::CoverageModelOut,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn invalid(field: &'static str, reason: impl Into<String>) -> ScanError {
    ScanError::Invalid {
        field,
        reason: reason.into(),
    }
}

fn box_is_valid(b: &Aabb) -> bool {
    (0..3).all(|a| b.min[a].is_finite() && b.max[a].is_finite() && b.min[a] <= b.max[a])
}

impl ScanProblem {
    /// The planner's view of a validated scan mission (budget converted at its speed). It
    /// flies where the mission's `flight_region` and its `airspace` agree: the region's
    /// bottom is raised to the airspace floor and its top lowered to the fence's ceiling
    /// (heights above the origin, which stands in for home at planning), while the scan
    /// region keeps what lies below or above them (the ground, a tall tower).
    pub fn from_mission(m: &ScanMission) -> Self {
        let mut flight_region = m.flight_region;
        flight_region.min.z = flight_region.min.z.max(m.airspace.floor_m);
        if let Some(fence) = &m.airspace.fence {
            flight_region.max.z = flight_region.max.z.min(fence.ceiling_m());
        }
        ScanProblem {
            scan_region: m.scan_region,
            flight_region,
            grid_spacing_m: m.grid_spacing_m,
            budget_m: m.budget.distance_m(m.speed_mps),
            speed_mps: m.speed_mps,
            image_interval_m: m.image_interval_m,
            root: m.root,
            safety_margin_m: m.safety_margin_m,
            vehicle: m.vehicle.clone(),
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), ScanError> {
        if !box_is_valid(&self.scan_region) {
            return Err(invalid(
                "scan_region",
                "corners must be finite with min <= max",
            ));
        }
        if !box_is_valid(&self.flight_region) {
            return Err(invalid(
                "flight_region",
                "corners must be finite with min <= max, once its bottom is raised to airspace.floor_m and its top lowered to the fence's ceiling_m",
            ));
        }
        for (f, v) in [
            ("grid_spacing_m", self.grid_spacing_m),
            ("budget_m", self.budget_m),
            ("speed_mps", self.speed_mps),
            ("image_interval_m", self.image_interval_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(f, format!("{v} must be finite and > 0")));
            }
        }
        if !(self.safety_margin_m.is_finite() && self.safety_margin_m >= 0.0) {
            return Err(invalid(
                "safety_margin_m",
                format!("{} must be finite and >= 0", self.safety_margin_m),
            ));
        }
        if !self.flight_region.contains(&self.root) {
            return Err(invalid("root", "must lie inside flight_region"));
        }
        Ok(())
    }
}

impl ScanContext {
    /// Runs every scene-dependent stage: occupancy, ground set, samples, visibility and
    /// coverage, lazy greedy, grid graph.
    pub fn prepare(
        problem: &ScanProblem,
        scene: &Scene,
        settings: &ScanSettings,
    ) -> Result<ScanContext, ScanError> {
        Self::prepare_with_progress(problem, scene, settings, &mut |_, _| {})
    }

    /// [`Self::prepare`], reporting each stage to `progress`.
    pub fn prepare_with_progress(
        problem: &ScanProblem,
        scene: &Scene,
        settings: &ScanSettings,
        progress: ProgressFn<'_>,
    ) -> Result<ScanContext, ScanError> {
        let pool = Self::pool(settings)?;
        on_pool(&pool.clone(), progress, move |p| {
            Self::prepare_on_pool(problem, scene, settings, pool, p)
        })
    }

    /// The thread pool of `settings` (validated first).
    fn pool(settings: &ScanSettings) -> Result<Arc<rayon::ThreadPool>, ScanError> {
        settings.validate()?;
        settings
            .thread_pool()
            .map(Arc::new)
            .map_err(|e| ScanError::ThreadPool {
                threads: settings.worker_threads(),
                reason: e.to_string(),
            })
    }

    /// [`Self::prepare_with_progress`] on `pool` (the caller runs it there).
    fn prepare_on_pool(
        problem: &ScanProblem,
        scene: &Scene,
        settings: &ScanSettings,
        pool: Arc<rayon::ThreadPool>,
        progress: SendProgress<'_>,
    ) -> Result<ScanContext, ScanError> {
        problem.validate()?;
        settings.validate()?;
        if settings.surface_samples > u16::MAX as usize {
            return Err(ScanError::Settings(SettingsError {
                field: "surface_samples",
                value: settings.surface_samples as f64,
                expected: "at most 65535",
            }));
        }
        let mut stage_ms = StageTimes::new();
        progress("occupancy", 0.0);
        let t = Instant::now();
        let occupancy = Occupancy::build(
            scene,
            &problem.flight_region,
            settings.voxel_m,
            problem.safety_margin_m,
        );
        stage_ms.insert("occupancy".into(), ms(t));
        progress("occupancy", 1.0);
        if !occupancy.is_free(&problem.root) {
            let r = problem.root;
            return Err(ScanError::RootNotFree {
                x: r.x,
                y: r.y,
                z: r.z,
            });
        }
        progress("ground_set", 0.0);
        let t = Instant::now();
        let ground = GroundSet::build(
            &problem.flight_region,
            problem.grid_spacing_m,
            settings.orientations,
            &occupancy,
        );
        let graph = GridGraph::build(&ground, &occupancy);
        let root_node = (0..ground.nodes.len())
            .filter(|&i| occupancy.segment_free(&problem.root, &ground.nodes[i]))
            .min_by(|&a, &b| {
                (ground.nodes[a] - problem.root)
                    .norm()
                    .total_cmp(&(ground.nodes[b] - problem.root).norm())
            })
            .ok_or(ScanError::NoFreeNodes)?;
        let walk_budget_m =
            problem.budget_m - 2.0 * (ground.nodes[root_node] - problem.root).norm();
        stage_ms.insert("ground_set".into(), ms(t));
        progress("ground_set", 1.0);
        progress("samples", 0.0);
        let t = Instant::now();
        let samples = sample_surface(
            scene,
            &problem.scan_region,
            settings.surface_samples,
            settings.seed,
        );
        if samples.is_empty() {
            return Err(ScanError::NoSurface);
        }
        let scene_top_m = samples
            .points
            .iter()
            .map(|p| p.z)
            .fold(f64::NEG_INFINITY, f64::max);
        let caster = RayCaster::new(scene);
        stage_ms.insert("samples".into(), ms(t));
        progress("samples", 1.0);
        progress("visibility_coverage", 0.0);
        let t = Instant::now();
        let model = {
            let vis = Visibility::new(&samples, &caster, settings);
            CoverageModel::build(&ground, &vis)
        };
        stage_ms.insert("visibility_coverage".into(), ms(t));
        progress("visibility_coverage", 1.0);
        progress("greedy", 0.0);
        let t = Instant::now();
        let greedy = lazy_greedy(&model);
        stage_ms.insert("greedy".into(), ms(t));
        progress("greedy", 1.0);
        Ok(ScanContext {
            problem: problem.clone(),
            settings: settings.clone(),
            occupancy,
            ground,
            samples,
            caster,
            model,
            greedy,
            graph,
            root_node,
            walk_budget_m,
            scene_top_m,
            stage_ms,
            pool,
        })
    }

    /// The visibility evaluator over this context's samples.
    pub fn visibility(&self) -> Visibility<'_> {
        Visibility::new(&self.samples, &self.caster, &self.settings)
    }

    /// Terminals for tours: the root node, then the nodes in greedy order.
    fn greedy_terminals(&self) -> Vec<usize> {
        let mut t = vec![self.root_node];
        for &(c, _) in &self.greedy.order {
            let n = c / self.model.orientations();
            if n != self.root_node {
                t.push(n);
            }
        }
        t
    }

    /// An orienteering instance over `terminals` (first = root) with `rewards` per graph node.
    fn instance(&self, paths: &TerminalPaths, rewards: &[f64]) -> OrienteeringInstance {
        let n = paths.len();
        let mut dist = vec![0.0; n * n];
        for a in 0..n {
            for b in 0..n {
                dist[a * n + b] = paths.d(a, b);
            }
        }
        OrienteeringInstance {
            n,
            dist,
            reward: paths.terminals.iter().map(|&v| rewards[v]).collect(),
            root: 0,
            budget_m: self.walk_budget_m,
        }
    }

    /// The camera path of a closed walk: root, walk nodes with their look directions
    /// (`looks[node]`, else the nearest walk node's, else straight down), root.
    pub fn walk_path(&self, walk: &[usize], looks: &[Option<Vector3<f64>>]) -> CameraPath {
        let down = Vector3::new(0.0, 0.0, -1.0);
        let own: Vec<Option<Vector3<f64>>> = walk.iter().map(|&v| looks[v]).collect();
        let mut path = CameraPath::default();
        let fill = |i: usize| -> Vector3<f64> {
            (0..walk.len())
                .filter_map(|k| own[k].map(|l| (k.abs_diff(i), l)))
                .min_by_key(|(d, _)| *d)
                .map(|(_, l)| l)
                .unwrap_or(down)
        };
        let first = if walk.is_empty() { down } else { fill(0) };
        path.push(self.problem.root, first);
        for (i, &v) in walk.iter().enumerate() {
            path.push(self.ground.nodes[v], own[i].unwrap_or_else(|| fill(i)));
        }
        path.push(self.problem.root, first);
        path
    }

    /// Coverage (sr) of images every `image_interval_m` along `path`.
    pub fn coverage_along(&self, path: &CameraPath) -> f64 {
        self.coverage_of_poses(&path.images(self.problem.image_interval_m))
    }

    /// Coverage (sr) of arbitrary camera poses ([`camera_path::coverage_of_poses`] on this
    /// context's pool).
    pub fn coverage_of_poses(&self, poses: &[CameraPose]) -> f64 {
        self.pool
            .install(|| camera_path::coverage_of_poses(&self.visibility(), poses))
    }

    /// Chooses the look direction of every image along `path`: among
    /// `image_orientations` directions on the downward hemisphere and the look interpolated
    /// along the path, by [`aiming::aim`] (the better of the interpolated looks and lazy
    /// greedy, then coordinate ascent). Returns the path with a vertex at each image
    /// carrying its look, the images, and their coverage (sr; what
    /// [`camera_path::coverage_of_poses`] gives for them).
    pub fn aim_images(&self, path: &CameraPath) -> (CameraPath, Vec<CameraPose>, f64) {
        self.pool.install(|| {
            self.aim_images_with(
                path,
                self.settings.image_orientations,
                self.settings.aim_passes,
            )
        })
    }

    /// [`Self::aim_images`] with `orientations` hemisphere directions and at most `passes`
    /// coordinate-ascent passes.
    fn aim_images_with(
        &self,
        path: &CameraPath,
        orientations: usize,
        passes: usize,
    ) -> (CameraPath, Vec<CameraPose>, f64) {
        let mut images = path.images(self.problem.image_interval_m);
        let dirs = ground_set::downward_hemisphere(orientations.max(1));
        let nd = dirs.len();
        let positions: Vec<Vector3<f64>> = images.iter().map(|p| p.position).collect();
        let vis = self.visibility();
        let m = CoverageModel::build_with_looks(
            &positions,
            nd + 1,
            |i, o| if o < nd { dirs[o] } else { images[i].look },
            &vis,
        );
        let a = aiming::aim(&m, &vec![Some(nd); images.len()], passes);
        for (img, o) in images.iter_mut().zip(a.orientation) {
            if let Some(o) = o
                && o < nd
            {
                img.look = dirs[o];
            }
        }
        let looks: Vec<Vector3<f64>> = images.iter().map(|p| p.look).collect();
        (
            path.with_image_looks(self.problem.image_interval_m, &looks),
            images,
            a.value,
        )
    }

    /// Greedy look direction per graph node (None for nodes the greedy never picked).
    pub fn greedy_looks(&self) -> Vec<Option<Vector3<f64>>> {
        self.greedy
            .node_orientations(&self.model)
            .into_iter()
            .map(|o| o.map(|o| self.ground.orientations[o]))
            .collect()
    }

    /// Terminals for our tours: the root node, then every node that sees some sample.
    fn seeing_terminals(&self) -> Vec<usize> {
        let mut t = vec![self.root_node];
        t.extend(
            (0..self.model.nodes())
                .filter(|&n| n != self.root_node && self.model.node_pairs(n) > 0),
        );
        t
    }

    /// The distinct nodes of a walk, in order.
    fn distinct(walk: &[usize], nodes: usize) -> Vec<usize> {
        let mut seen = vec![false; nodes];
        walk.iter()
            .copied()
            .filter(|&v| !std::mem::replace(&mut seen[v], true))
            .collect()
    }

    /// Plans the scan: local search on the greedy's additive rewards, re-solved on the
    /// modular lower bound tight at the current tour (`rounds` times, keeping the best true
    /// coverage), the MILP for the bound (and its tour when better), the local search on
    /// the true coverage of the walk ([`tour_search`]) from that tour and from the
    /// greedy-order tour, then, of the additive walk and the two searched ones, the walk
    /// whose aimed images cover the most along the path (compared with a lighter aiming,
    /// the winner aimed in full by [`Self::aim_images`]); finally its flyable trajectory
    /// ([`flyable`]).
    pub fn plan(&self) -> ScanOutcome {
        self.plan_with_progress(&mut |_, _| {})
    }

    /// [`Self::plan`], reporting each stage to `progress`.
    pub fn plan_with_progress(&self, progress: ProgressFn<'_>) -> ScanOutcome {
        on_pool(&self.pool, progress, |p| self.plan_on_pool(p))
    }

    /// [`Self::plan_with_progress`] on this context's pool (the caller runs it there).
    fn plan_on_pool(&self, progress: SendProgress<'_>) -> ScanOutcome {
        let mut stage_ms = self.stage_ms.clone();
        let nodes = self.model.nodes();
        progress("local_search", 0.0);
        let t = Instant::now();
        let paths = TerminalPaths::build(&self.graph, self.seeing_terminals());
        let ls = |round: usize| LocalSearchSettings {
            iterations: self.settings.local_search_iterations,
            seed: self.settings.seed.wrapping_add(round as u64),
        };
        let mut rewards = self.greedy.node_rewards(&self.model);
        let mut tour = local_search(&self.instance(&paths, &rewards), &ls(0));
        // The true coverage of a walk: greedy orientations for its nodes only.
        let seeded = |walk: &[usize]| {
            let w = Self::distinct(walk, nodes);
            let (g, k) = lazy_greedy_seeded(&self.model, &w);
            let f: f64 = g.order[..k].iter().map(|x| x.1).sum();
            (g, k, f)
        };
        let mut walk = paths.expand(&tour.nodes);
        let (mut g_best, mut k_best, mut f_best) = seeded(&walk);
        let mut best_walk = walk.clone();
        let mut evaluations = self.greedy.evaluations + g_best.evaluations;
        // Terminal index of each graph node (usize::MAX when not a terminal).
        let mut term_of = vec![usize::MAX; nodes];
        for (i, &v) in paths.terminals.iter().enumerate() {
            term_of[v] = i;
        }
        // A walk's distinct nodes that are terminals, as a tour (terminal indices).
        let tour_of = |walk: &[usize]| -> Vec<usize> {
            Self::distinct(walk, nodes)
                .into_iter()
                .filter_map(|v| (term_of[v] != usize::MAX).then_some(term_of[v]))
                .collect()
        };
        let rounds = self.settings.refine_rounds;
        for round in 1..=rounds {
            progress("local_search", round as f64 / (rounds + 1) as f64);
            rewards = g_best.node_rewards(&self.model);
            // Start from the best walk with every node on it as a visit, so the start's
            // additive reward equals its coverage (the bound is tight there).
            let start = tour_of(&best_walk);
            tour = local_search_from(&self.instance(&paths, &rewards), Some(&start), &ls(round));
            walk = paths.expand(&tour.nodes);
            let (g, k, f) = seeded(&walk);
            evaluations += g.evaluations;
            if f > f_best + 1e-12 {
                (g_best, k_best, f_best, best_walk) = (g, k, f, walk.clone());
            }
        }
        let mut walk = best_walk;
        let rewards = g_best.node_rewards(&self.model);
        stage_ms.insert("local_search".into(), ms(t));
        progress("local_search", 1.0);
        let walk_reward = |w: &[usize]| {
            Self::distinct(w, nodes)
                .iter()
                .map(|&v| rewards[v])
                .sum::<f64>()
        };
        progress("orienteering_milp", 0.0);
        let t = Instant::now();
        let milp = if self.settings.milp_time_limit_s > 0.0 && !self.greedy.order.is_empty() {
            orienteering::solve(
                &self.graph,
                &rewards,
                self.root_node,
                self.walk_budget_m,
                self.settings.milp_time_limit_s,
                Some(&walk),
            )
        } else {
            MilpOutcome::skipped()
        };
        stage_ms.insert("orienteering_milp".into(), ms(t));
        progress("orienteering_milp", 1.0);
        if let Some(w) = &milp.walk
            && walk_reward(w) > walk_reward(&walk) + 1e-12
        {
            walk = w.clone();
            let (g, k, f) = seeded(&walk);
            (g_best, k_best, f_best) = (g, k, f);
        }
        progress("tour_search", 0.0);
        let t = Instant::now();
        // Local search on the true coverage of the walk, from the additive-reward tour.
        let start = tour_of(&walk);
        let inst = self.instance(&paths, &rewards);
        let spacing = tour_search::ImageSpacing {
            positions: &self.ground.nodes,
            interval_m: self.problem.image_interval_m,
        };
        // Second start: the greedy-order tour (views in greedy order by cheapest insertion).
        let greedy_start = baselines::insert_in_order(
            &inst,
            self.greedy
                .order
                .iter()
                .map(|&(c, _)| term_of[c / self.model.orientations()])
                .filter(|&t| t != usize::MAX),
        );
        // The two searches are independent: in parallel, in start order.
        let candidates: Vec<tour_search::TourCoverage> = {
            let done = PartsDone::new(&mut *progress, "tour_search", 2);
            [&start, &greedy_start]
                .into_par_iter()
                .map(|st| {
                    let ts = tour_search::tour_search(
                        &self.model,
                        spacing,
                        &inst,
                        &paths,
                        st,
                        &self.settings.tour_search(),
                    );
                    done.ended();
                    ts
                })
                .collect()
        };
        evaluations += candidates.iter().map(|ts| ts.evaluations).sum::<u64>();
        stage_ms.insert("tour_search".into(), ms(t));
        progress("tour_search", 1.0);
        progress("images", 0.0);
        let t = Instant::now();
        // The additive-reward walk, and each search's walk: keep the one whose aimed images
        // along the path cover the most.
        // (coverage along the path, walk, poses, their coverage, path before aiming)
        type Candidate = (f64, Vec<usize>, Vec<CameraPose>, f64, CameraPath);
        let mut best: Option<Candidate> = None;
        // Each node's look (its first camera's) and the cameras' poses, of (node, orientation)
        // pairs.
        let cameras = |cams: &mut dyn Iterator<Item = (usize, usize)>| {
            let mut looks = vec![None; nodes];
            let mut poses = Vec::new();
            for (n, o) in cams {
                let look = self.ground.orientations[o];
                looks[n].get_or_insert(look);
                poses.push(CameraPose {
                    position: self.ground.nodes[n],
                    look,
                });
            }
            (looks, poses)
        };
        let per = self.model.orientations();
        let additive = {
            let (looks, poses) = cameras(
                &mut g_best.order[..k_best]
                    .iter()
                    .map(|&(c, _)| (c / per, c % per)),
            );
            (walk.clone(), looks, poses, f_best)
        };
        let searched = candidates.into_iter().map(|ts| {
            let (looks, poses) = cameras(
                &mut ts
                    .orientations
                    .iter()
                    .enumerate()
                    .flat_map(|(n, os)| os.iter().map(move |&o| (n, o))),
            );
            (ts.walk, looks, poses, ts.value)
        });
        // Candidates are compared with a lighter aiming (half the directions, one pass),
        // in parallel; the winner (the first of the largest, in candidate order) is aimed in
        // full. Three candidates, then the winner's full aiming: four steps of the stage.
        let walks: Vec<_> = std::iter::once(additive).chain(searched).collect();
        let aimed: Vec<(f64, CameraPath)> = {
            let done = PartsDone::new(&mut *progress, "images", 4);
            walks
                .par_iter()
                .map(|(w, looks, _, _)| {
                    let path = self.walk_path(w, looks);
                    let (_, _, along) =
                        self.aim_images_with(&path, self.settings.image_orientations / 2, 1);
                    done.ended();
                    (along, path)
                })
                .collect()
        };
        for ((w, _, poses, cov), (along, path)) in walks.into_iter().zip(aimed) {
            if best.as_ref().is_none_or(|b| along > b.0 + 1e-9) {
                best = Some((along, w, poses, cov, path));
            }
        }
        let (_, walk, poses, coverage, path) = best.expect("at least one candidate walk");
        let (path, _, coverage_along_path) = self.aim_images(&path);
        let reward = walk_reward(&walk);
        stage_ms.insert("images".into(), ms(t));
        progress("images", 1.0);
        progress("trajectory", 0.0);
        let t = Instant::now();
        let retime_settings = crate::retime::RetimeSettings::default().with_report_fastest(false);
        let built = flyable::flyable(
            &path,
            self.problem.speed_mps,
            self.problem.image_interval_m,
            &self.occupancy,
            &self.problem.vehicle,
            self.settings.retime_trajectory.then_some(&retime_settings),
        );
        let flight = FlightReport::of(&built);
        let interval = self.problem.image_interval_m;
        let images = image_coverage::score(
            &self.visibility(),
            match &built {
                Ok(f) => image_coverage::flown_images(f, interval),
                Err(_) => image_coverage::path_images(&path, interval),
            },
        );
        let retime_ms = flight.retime.as_ref().map_or(0.0, |r| r.solve_ms);
        stage_ms.insert("trajectory".into(), (ms(t) - retime_ms).max(0.0));
        stage_ms.insert("retime".into(), retime_ms);
        progress("trajectory", 1.0);
        let mip_gap = milp.bound.map(|b| {
            if reward > 0.0 {
                (b - reward) / reward
            } else {
                0.0
            }
        });
        let status = if self.greedy.order.is_empty() {
            ScanStatus::NothingVisible
        } else {
            match (milp.status, mip_gap) {
                (MilpStatus::Optimal, Some(g)) if g <= 1e-6 => ScanStatus::Optimal,
                (_, Some(_)) => ScanStatus::WithinGap,
                _ => ScanStatus::NoBound,
            }
        };
        let grid_nodes = Self::distinct(&walk, nodes)
            .into_iter()
            .map(|v| (v, self.ground.nodes[v]))
            .collect();
        ScanOutcome {
            status,
            images,
            grid_nodes,
            samples: self.samples.clone(),
            coverage_model: report_geometry::CoverageModelOut::of(&self.settings),
            length_m: path.length_m(),
            walk,
            path,
            poses,
            coverage,
            coverage_along_path,
            coverage_max: self.model.max_value(),
            reward,
            milp,
            mip_gap,
            greedy_evaluations: evaluations,
            stage_ms,
            flyable: built.ok(),
            flight,
        }
    }

    /// NEXT-BEST-VIEW: views in greedy order joined by cheapest insertion and 2-opt until
    /// the next view does not fit.
    pub fn next_best_view(&self) -> CameraPath {
        self.pool.install(|| {
            let paths = TerminalPaths::build(&self.graph, self.greedy_terminals());
            let inst = self.instance(&paths, &self.greedy.node_rewards(&self.model));
            let tour = baselines::insert_in_order(&inst, 1..inst.n);
            self.walk_path(&paths.expand(&tour), &self.greedy_looks())
        })
    }

    /// RANDOM: random grid nodes with random orientations joined by cheapest insertion
    /// until the next does not fit.
    pub fn random(&self) -> CameraPath {
        let n = self.ground.nodes.len();
        let order = baselines::random_order(n, self.settings.seed);
        // Enough random nodes to exhaust any budget: budget / shortest spacing, twice.
        let take =
            ((2.0 * self.walk_budget_m / self.ground.spacing_m.min()).ceil() as usize).min(n);
        let mut terminals = vec![self.root_node];
        terminals.extend(
            order
                .into_iter()
                .filter(|&v| v != self.root_node)
                .take(take),
        );
        let paths = self
            .pool
            .install(|| TerminalPaths::build(&self.graph, terminals));
        let inst = self.instance(&paths, &vec![1.0; n]);
        let tour = baselines::insert_in_order(&inst, 1..inst.n);
        let orient =
            baselines::random_orientations(n, self.ground.orientations.len(), self.settings.seed);
        let walk = paths.expand(&tour);
        let mut looks = vec![None; n];
        for &t in &tour {
            let v = paths.terminals[t];
            looks[v] = Some(self.ground.orientations[orient[v]]);
        }
        self.walk_path(&walk, &looks)
    }

    /// OVERHEAD: orbit, then lawnmower, at a safe height.
    pub fn overhead(&self) -> Option<CameraPath> {
        baselines::overhead(
            &self.problem.scan_region,
            &self.problem.flight_region,
            self.scene_top_m,
            self.problem.safety_margin_m,
            &self.problem.root,
            self.problem.budget_m,
            &self.occupancy,
        )
    }
}

/// Plans a scan of `scene` for `problem`.
pub fn plan_scan(
    problem: &ScanProblem,
    scene: &Scene,
    settings: &ScanSettings,
) -> Result<ScanOutcome, ScanError> {
    plan_scan_with_progress(problem, scene, settings, &mut |_, _| {})
}

/// [`plan_scan`], reporting each stage to `progress`. Runs on the planner's own thread pool
/// ([`ScanSettings::threads`]); `progress` is called on this thread.
pub fn plan_scan_with_progress(
    problem: &ScanProblem,
    scene: &Scene,
    settings: &ScanSettings,
    progress: ProgressFn<'_>,
) -> Result<ScanOutcome, ScanError> {
    let pool = ScanContext::pool(settings)?;
    on_pool(&pool.clone(), progress, move |p| {
        Ok(ScanContext::prepare_on_pool(problem, scene, settings, pool, p)?.plan_on_pool(p))
    })
}

/// Plans a scan and the three baselines on the same samples and budget.
pub fn compare_scan(
    problem: &ScanProblem,
    scene: &Scene,
    settings: &ScanSettings,
) -> Result<(ScanOutcome, ScanReport), ScanError> {
    compare_scan_with_progress(problem, scene, settings, &mut |_, _| {})
}

/// [`compare_scan`], reporting each stage to `progress` (the baselines as `baselines`). The
/// three baselines run in parallel after the plan, on the same pool.
pub fn compare_scan_with_progress(
    problem: &ScanProblem,
    scene: &Scene,
    settings: &ScanSettings,
    progress: ProgressFn<'_>,
) -> Result<(ScanOutcome, ScanReport), ScanError> {
    let pool = ScanContext::pool(settings)?;
    on_pool(&pool.clone(), progress, move |progress| {
        let ctx = ScanContext::prepare_on_pool(problem, scene, settings, pool, progress)?;
        let plan = ctx.plan_on_pool(progress);
        progress("baselines", 0.0);
        let eval = |p: Option<CameraPath>| {
            let images = image_coverage::score(
                &ctx.visibility(),
                p.as_ref().map_or_else(Vec::new, |p| {
                    image_coverage::path_images(p, problem.image_interval_m)
                }),
            );
            let along = p.as_ref().map_or(0.0, |p| ctx.coverage_along(p));
            BaselineReport::of(p.as_ref(), along, &images)
        };
        let (overhead, (random, next_best_view)) = {
            let done = PartsDone::new(&mut *progress, "baselines", 3);
            let part = |f: &(dyn Fn() -> Option<CameraPath> + Sync)| {
                let report = eval(f());
                done.ended();
                report
            };
            rayon::join(
                || part(&|| ctx.overhead()),
                || {
                    rayon::join(
                        || part(&|| Some(ctx.random())),
                        || part(&|| Some(ctx.next_best_view())),
                    )
                },
            )
        };
        progress("baselines", 1.0);
        let baselines = BaselineReports {
            overhead,
            random,
            next_best_view,
        };
        let report = ScanReport {
            plan: PlanReport::from_outcome(&plan, problem.budget_m),
            baselines,
        };
        Ok((plan, report))
    })
}

//! Scan planning (chapter 4 of Roberts' thesis; Roberts et al., ICCV 2017): from coarse scene
//! geometry, a closed camera path within a travel budget that maximises a submodular
//! coverage model.
//!
//! Pipeline ([`plan_scan`]): occupancy grid → ground set → surface samples → visibility and
//! coverage model → lazy greedy (additive rewards) → orienteering (local search, then the
//! MILP of eq. 4.11 for the bound) → camera path with images every `image_interval_m`.
//! [`compare_scan`] also runs the OVERHEAD, RANDOM and NEXT-BEST-VIEW baselines.

pub mod aabb;
pub mod baselines;
pub mod bvh;
pub mod camera_path;
pub mod coverage;
pub mod greedy;
pub mod grid_graph;
pub mod ground_set;
pub mod local_search;
pub mod occupancy;
pub mod orienteering;
pub mod report;
pub mod scene;
pub mod settings;
pub mod surface_samples;

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::Vector3;

pub use aabb::Aabb;
pub use camera_path::CameraPath;
pub use report::{BaselineReport, BaselineReports, PlanReport, ScanReport};
pub use scene::{Scene, SceneError, SceneLimits};
pub use settings::{ScanSettings, SettingsError};

use bvh::RayCaster;
use coverage::{CameraPose, CoverageModel, Visibility};
use greedy::{GreedyResult, lazy_greedy};
use grid_graph::{GridGraph, TerminalPaths};
use ground_set::GroundSet;
use local_search::{LocalSearchSettings, OrienteeringInstance, local_search};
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
    /// Selected poses (tour nodes with their greedy orientation).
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
    /// Relative gap (bound − reward) / reward, if the solver gave a bound.
    pub mip_gap: Option<f64>,
    /// Marginal-gain evaluations of the lazy greedy.
    pub greedy_evaluations: u64,
    /// Wall-clock time per stage, ms.
    pub stage_ms: StageTimes,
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

impl ScanProblem {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ScanError> {
        if !self.scan_region.is_valid() {
            return Err(invalid(
                "scan_region",
                "corners must be finite with min <= max",
            ));
        }
        if !self.flight_region.is_valid() {
            return Err(invalid(
                "flight_region",
                "corners must be finite with min <= max",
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
        problem.validate()?;
        settings.validate()?;
        if settings.surface_samples > u16::MAX as usize {
            return Err(ScanError::Settings(SettingsError {
                field: "surface_samples",
                value: settings.surface_samples as f64,
                expected: "at most 65535",
            }));
        }
        let threads = settings.worker_threads();
        let mut stage_ms = StageTimes::new();
        let t = Instant::now();
        let occupancy = Occupancy::build(
            scene,
            &problem.flight_region,
            settings.voxel_m,
            problem.safety_margin_m,
        );
        stage_ms.insert("occupancy".into(), ms(t));
        if !occupancy.is_free(&problem.root) {
            let r = problem.root;
            return Err(ScanError::RootNotFree {
                x: r.x,
                y: r.y,
                z: r.z,
            });
        }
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
        let t = Instant::now();
        let model = {
            let vis = Visibility::new(&samples, &caster, settings);
            CoverageModel::build(&ground, &vis, threads)
        };
        stage_ms.insert("visibility_coverage".into(), ms(t));
        let t = Instant::now();
        let greedy = lazy_greedy(&model);
        stage_ms.insert("greedy".into(), ms(t));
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
        let vis = self.visibility();
        camera_path::coverage_of_poses(
            &vis,
            &path.images(self.problem.image_interval_m),
            self.settings.worker_threads(),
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

    /// Plans the scan: local search on the greedy's additive rewards, the MILP for the bound
    /// (and its tour when better), the camera path and its coverage.
    pub fn plan(&self) -> ScanOutcome {
        let mut stage_ms = self.stage_ms.clone();
        let rewards = self.greedy.node_rewards(&self.model);
        let t = Instant::now();
        let terminals = self.greedy_terminals();
        let paths = TerminalPaths::build(&self.graph, terminals, self.settings.worker_threads());
        let inst = self.instance(&paths, &rewards);
        let tour = local_search(
            &inst,
            &LocalSearchSettings {
                iterations: self.settings.local_search_iterations,
                seed: self.settings.seed,
            },
        );
        let mut walk = paths.expand(&tour.nodes);
        stage_ms.insert("local_search".into(), ms(t));
        let walk_reward = |w: &[usize]| {
            let mut seen = vec![false; rewards.len()];
            w.iter()
                .filter(|&&v| !std::mem::replace(&mut seen[v], true))
                .map(|&v| rewards[v])
                .sum::<f64>()
        };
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
        if let Some(w) = &milp.walk {
            if walk_reward(w) > walk_reward(&walk) + 1e-12 {
                walk = w.clone();
            }
        }
        let reward = walk_reward(&walk);
        let t = Instant::now();
        let looks = self.greedy_looks();
        let path = self.walk_path(&walk, &looks);
        let mut seen = vec![false; rewards.len()];
        let poses: Vec<CameraPose> = walk
            .iter()
            .filter(|&&v| !std::mem::replace(&mut seen[v], true))
            .filter_map(|&v| {
                looks[v].map(|l| CameraPose {
                    position: self.ground.nodes[v],
                    look: l,
                })
            })
            .collect();
        let orients = self.greedy.node_orientations(&self.model);
        let mut seen = vec![false; rewards.len()];
        let cams: Vec<usize> = walk
            .iter()
            .filter(|&&v| !std::mem::replace(&mut seen[v], true))
            .filter_map(|&v| orients[v].map(|o| v * self.model.orientations() + o))
            .collect();
        let coverage = self.model.value(&cams);
        let coverage_along_path = self.coverage_along(&path);
        stage_ms.insert("trajectory".into(), ms(t));
        let mip_gap = milp.bound.map(|b| {
            if reward > 0.0 {
                ((b - reward) / reward).max(0.0)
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
        ScanOutcome {
            status,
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
            greedy_evaluations: self.greedy.evaluations,
            stage_ms,
        }
    }

    /// NEXT-BEST-VIEW: views in greedy order joined by cheapest insertion and 2-opt until
    /// the next view does not fit.
    pub fn next_best_view(&self) -> CameraPath {
        let paths = TerminalPaths::build(
            &self.graph,
            self.greedy_terminals(),
            self.settings.worker_threads(),
        );
        let inst = self.instance(&paths, &self.greedy.node_rewards(&self.model));
        let tour = baselines::insert_in_order(&inst, 1..inst.n);
        self.walk_path(&paths.expand(&tour), &self.greedy_looks())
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
        let paths = TerminalPaths::build(&self.graph, terminals, self.settings.worker_threads());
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
    Ok(ScanContext::prepare(problem, scene, settings)?.plan())
}

/// Plans a scan and the three baselines on the same samples and budget.
pub fn compare_scan(
    problem: &ScanProblem,
    scene: &Scene,
    settings: &ScanSettings,
) -> Result<(ScanOutcome, ScanReport), ScanError> {
    let ctx = ScanContext::prepare(problem, scene, settings)?;
    let plan = ctx.plan();
    let eval = |p: Option<CameraPath>| match p {
        Some(p) => BaselineReport {
            coverage_along_path: ctx.coverage_along(&p),
            length_m: p.length_m(),
        },
        None => BaselineReport {
            coverage_along_path: 0.0,
            length_m: 0.0,
        },
    };
    let baselines = BaselineReports {
        overhead: eval(ctx.overhead()),
        random: eval(Some(ctx.random())),
        next_best_view: eval(Some(ctx.next_best_view())),
    };
    let report = ScanReport {
        plan: PlanReport::from_outcome(&plan, problem.budget_m),
        baselines,
    };
    Ok((plan, report))
}

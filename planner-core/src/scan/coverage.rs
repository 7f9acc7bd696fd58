//! The submodular coverage model of §4.3 / §4.6.3.
//!
//! Every surface sample j carries K = 256 hemisphere directions hₖ around its normal with
//! weights wₖ = cos αₖ · 2π/K (αₖ the angle between hₖ and the normal). Camera i covers
//! (j, k) when j is inside i's frustum, the segment from j to i is unoccluded, and the angle
//! between hₖ and the direction from j to the camera is at most
//! θᵢⱼ = θ_max·2^(−max(tᵢⱼ − t₀, 0)/t_half), tᵢⱼ the distance (m). The coverage of a set of
//! cameras is the total weight of the (j, k) covered by at least one of them (steradians,
//! cosine weighted): monotone and submodular.
//!
//! Storage is sparse and bit-packed: per grid node the samples it sees unoccluded with a
//! 256-bit mask each (the mask depends on the position only), and per camera (node,
//! orientation) the indices of those samples inside its frustum. The dense cameras × samples
//! × K matrix never exists. The build runs on `std::thread::scope` workers.

use nalgebra::Vector3;

use super::bvh::RayCaster;
use super::ground_set::GroundSet;
use super::settings::{HEMISPHERE_DIRECTIONS as K, ScanSettings};
use super::surface_samples::SurfaceSamples;

/// 256 bits, one per hemisphere direction.
pub type Mask = [u64; 4];

/// A camera position (m) and unit look direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraPose {
    /// Look-from, m.
    pub position: Vector3<f64>,
    /// Unit look direction.
    pub look: Vector3<f64>,
}

/// K directions uniform on the upper unit hemisphere (local frame, normal = +z), sorted by
/// decreasing z, with their weights cos α · 2π/K.
pub fn hemisphere() -> (Vec<Vector3<f64>>, [f64; K]) {
    let golden = std::f64::consts::PI * (3.0 - 5.0_f64.sqrt());
    let mut w = [0.0; K];
    let dirs = (0..K)
        .map(|i| {
            let z = 1.0 - (i as f64 + 0.5) / K as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            w[i] = z * 2.0 * std::f64::consts::PI / K as f64;
            Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect();
    (dirs, w)
}

/// Geometry shared by the coverage build and the evaluation of arbitrary poses: surface
/// samples with tangent frames, hemisphere directions, the ray caster and the camera model.
pub struct Visibility<'a> {
    samples: &'a SurfaceSamples,
    caster: &'a RayCaster,
    settings: &'a ScanSettings,
    frames: Vec<[Vector3<f64>; 3]>,
    dirs: Vec<Vector3<f64>>,
    tan_half_h: f64,
    tan_half_v: f64,
}

/// Start rays this far (m) off the surface along the normal.
pub const SURFACE_OFFSET_M: f64 = 0.01;

impl<'a> Visibility<'a> {
    /// Prepares frames and directions for `samples`.
    pub fn new(
        samples: &'a SurfaceSamples,
        caster: &'a RayCaster,
        settings: &'a ScanSettings,
    ) -> Self {
        let frames = samples
            .normals
            .iter()
            .map(|n| {
                let a = if n.x.abs() < 0.9 {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                let t1 = n.cross(&a).normalize();
                let t2 = n.cross(&t1);
                [t1, t2, *n]
            })
            .collect();
        Visibility {
            samples,
            caster,
            settings,
            frames,
            dirs: hemisphere().0,
            tan_half_h: (settings.fov_horizontal_rad / 2.0).tan(),
            tan_half_v: (settings.fov_vertical_rad / 2.0).tan(),
        }
    }

    /// Number of surface samples.
    pub fn samples(&self) -> usize {
        self.samples.len()
    }

    /// Coverage (sr) of `state`: the weights of its covered directions.
    pub fn state_value(&self, state: &CoverageState) -> f64 {
        let w = hemisphere().1;
        state
            .covered
            .iter()
            .map(|m| {
                (0..K)
                    .filter(|&k| m[k >> 6] & (1 << (k & 63)) != 0)
                    .map(|k| w[k])
                    .sum::<f64>()
            })
            .sum()
    }

    /// The hemisphere directions of sample `j` a camera at `p` (m) covers, ignoring the
    /// frustum; `None` when `p` is behind the surface, occluded, or covers nothing.
    pub fn pair_mask(&self, p: &Vector3<f64>, j: usize) -> Option<Mask> {
        let x = self.samples.points[j];
        let f = &self.frames[j];
        let d = p - x;
        let t = d.norm();
        if t < 1e-9 || d.dot(&f[2]) <= 0.0 {
            return None;
        }
        let v = d / t;
        let local = Vector3::new(v.dot(&f[0]), v.dot(&f[1]), v.dot(&f[2]));
        let cos_theta = self.settings.disk_radius_rad(t).cos();
        let mut mask = [0u64; 4];
        let mut any = false;
        for (k, h) in self.dirs.iter().enumerate() {
            if h.dot(&local) >= cos_theta {
                mask[k >> 6] |= 1 << (k & 63);
                any = true;
            }
        }
        if !any || !self.caster.visible(&(x + f[2] * SURFACE_OFFSET_M), p) {
            return None;
        }
        Some(mask)
    }

    /// The frustum of `pose` (camera roll zero: image x axis horizontal).
    pub fn frustum(&self, pose: &CameraPose) -> Frustum {
        let (right, up) = camera_axes(&pose.look);
        Frustum {
            position: pose.position,
            look: pose.look,
            right,
            up,
            tan_half_h: self.tan_half_h,
            tan_half_v: self.tan_half_v,
        }
    }

    /// Every (sample, mask) an arbitrary pose covers.
    pub fn pose_pairs(&self, pose: &CameraPose) -> Vec<(u32, Mask)> {
        let frustum = self.frustum(pose);
        (0..self.samples.len())
            .filter(|&j| frustum.contains(&self.samples.points[j]))
            .filter_map(|j| self.pair_mask(&pose.position, j).map(|m| (j as u32, m)))
            .collect()
    }
}

/// A camera's field of view, its axes computed once for many points.
#[derive(Clone, Copy, Debug)]
pub struct Frustum {
    position: Vector3<f64>,
    look: Vector3<f64>,
    right: Vector3<f64>,
    up: Vector3<f64>,
    tan_half_h: f64,
    tan_half_v: f64,
}

impl Frustum {
    /// Whether the point `x` (m) is inside.
    #[inline]
    pub fn contains(&self, x: &Vector3<f64>) -> bool {
        let v = x - self.position;
        let z = v.dot(&self.look);
        z > 0.0
            && v.dot(&self.right).abs() <= z * self.tan_half_h
            && v.dot(&self.up).abs() <= z * self.tan_half_v
    }
}

/// Image right and up axes for a look direction (roll zero; straight down uses east as right).
pub fn camera_axes(look: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let r = look.cross(&Vector3::z());
    let right = if r.norm() < 1e-6 {
        Vector3::x()
    } else {
        r.normalize()
    };
    (right, right.cross(look))
}

/// The coverage model over a ground set: sparse, bit-packed, immutable once built.
#[derive(Clone, Debug)]
pub struct CoverageModel {
    nodes: usize,
    orientations: usize,
    samples: usize,
    weights: [f64; K],
    tables: Vec<[f64; 256]>,
    pair_sample: Vec<u32>,
    pair_mask: Vec<Mask>,
    node_offsets: Vec<usize>,
    cam_pairs: Vec<u16>,
    cam_offsets: Vec<usize>,
}

/// Per-sample covered directions of a growing camera set.
#[derive(Clone, Debug, PartialEq)]
pub struct CoverageState {
    covered: Vec<Mask>,
}

impl CoverageState {
    /// Nothing covered, for `samples` samples.
    pub fn new(samples: usize) -> Self {
        CoverageState {
            covered: vec![[0; 4]; samples],
        }
    }

    /// Adds everything `other` covers.
    pub fn merge(&mut self, other: &CoverageState) {
        for (c, o) in self.covered.iter_mut().zip(&other.covered) {
            for w in 0..4 {
                c[w] |= o[w];
            }
        }
    }

    /// Sets or clears direction `k` of sample `j`.
    pub fn set(&mut self, j: usize, k: usize, on: bool) {
        let bit = 1u64 << (k & 63);
        if on {
            self.covered[j][k >> 6] |= bit;
        } else {
            self.covered[j][k >> 6] &= !bit;
        }
    }

    /// The covered directions of sample `j`.
    pub fn mask(&self, j: usize) -> Mask {
        self.covered[j]
    }

    /// Marks the (sample, mask) pairs covered.
    pub fn add_pairs(&mut self, pairs: &[(u32, Mask)]) {
        for (j, m) in pairs {
            let c = &mut self.covered[*j as usize];
            for w in 0..4 {
                c[w] |= m[w];
            }
        }
    }
}

impl CoverageModel {
    /// Builds the model for every camera of `ground`, one node per task on the current
    /// rayon pool (the planner's, inside [`super::ScanContext`]); the same model on any
    /// number of threads.
    pub fn build(ground: &GroundSet, vis: &Visibility) -> CoverageModel {
        let looks = &ground.orientations;
        CoverageModel::build_with_looks(&ground.nodes, looks.len(), |_, o| looks[o], vis)
    }

    /// Builds the model for cameras at `positions` (m), `per_node` look directions each:
    /// camera `i·per_node + o` is at `positions[i]` looking along `look(i, o)` (unit). One
    /// node per task on the current rayon pool, joined in node order.
    pub fn build_with_looks(
        positions: &[Vector3<f64>],
        per_node: usize,
        look: impl Fn(usize, usize) -> Vector3<f64> + Sync,
        vis: &Visibility,
    ) -> CoverageModel {
        use rayon::prelude::*;
        let n_nodes = positions.len();
        let n_or = per_node;
        let look = &look;
        // A node's (sample, mask) pairs and, per orientation, the indices of its pairs in
        // the frustum.
        type Part = (Vec<u32>, Vec<Mask>, Vec<u16>, Vec<usize>);
        let parts: Vec<Part> = positions
            .par_iter()
            .enumerate()
            .map(|(i, &p)| {
                let mut part: Part = Default::default();
                for j in 0..vis.samples() {
                    if let Some(m) = vis.pair_mask(&p, j) {
                        part.0.push(j as u32);
                        part.1.push(m);
                    }
                }
                for o in 0..n_or {
                    let frustum = vis.frustum(&CameraPose {
                        position: p,
                        look: look(i, o),
                    });
                    let before = part.2.len();
                    for (local, &j) in part.0.iter().enumerate() {
                        if frustum.contains(&vis.samples.points[j as usize]) {
                            part.2.push(local as u16);
                        }
                    }
                    part.3.push(part.2.len() - before);
                }
                part
            })
            .collect();
        let mut pair_sample = Vec::new();
        let mut pair_mask = Vec::new();
        let mut node_counts = Vec::new();
        let mut cam_pairs = Vec::new();
        let mut cam_counts = Vec::new();
        for p in parts {
            node_counts.push(p.0.len());
            pair_sample.extend(p.0);
            pair_mask.extend(p.1);
            cam_pairs.extend(p.2);
            cam_counts.extend(p.3);
        }
        CoverageModel::from_counts(
            n_nodes,
            n_or,
            vis.samples(),
            pair_sample,
            pair_mask,
            &node_counts,
            cam_pairs,
            &cam_counts,
        )
    }

    /// A model from raw parts: for every node the (sample, mask) pairs it sees, and for every
    /// camera (node-major, `orientations` per node) the indices into its node's pair list.
    /// Panics when the parts are inconsistent (a programming error).
    pub fn from_parts(
        samples: usize,
        node_pairs: Vec<Vec<(u32, Mask)>>,
        camera_pairs: Vec<Vec<u16>>,
    ) -> CoverageModel {
        let nodes = node_pairs.len();
        assert!(
            nodes > 0 && camera_pairs.len().is_multiple_of(nodes),
            "cameras must be a multiple of nodes"
        );
        let orientations = camera_pairs.len() / nodes;
        let node_counts: Vec<usize> = node_pairs.iter().map(Vec::len).collect();
        let cam_counts: Vec<usize> = camera_pairs.iter().map(Vec::len).collect();
        for (c, list) in camera_pairs.iter().enumerate() {
            assert!(
                list.iter()
                    .all(|&l| (l as usize) < node_counts[c / orientations]),
                "camera pair index out of range"
            );
        }
        let (ps, pm): (Vec<u32>, Vec<Mask>) = node_pairs.into_iter().flatten().unzip();
        assert!(
            ps.iter().all(|&j| (j as usize) < samples),
            "sample index out of range"
        );
        CoverageModel::from_counts(
            nodes,
            orientations,
            samples,
            ps,
            pm,
            &node_counts,
            camera_pairs.into_iter().flatten().collect(),
            &cam_counts,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn from_counts(
        nodes: usize,
        orientations: usize,
        samples: usize,
        pair_sample: Vec<u32>,
        pair_mask: Vec<Mask>,
        node_counts: &[usize],
        cam_pairs: Vec<u16>,
        cam_counts: &[usize],
    ) -> CoverageModel {
        let offsets = |counts: &[usize]| {
            let mut o = Vec::with_capacity(counts.len() + 1);
            o.push(0);
            for c in counts {
                o.push(o.last().copied().unwrap_or(0) + c);
            }
            o
        };
        let weights = hemisphere().1;
        let tables = (0..K / 8)
            .map(|b| {
                let mut t = [0.0; 256];
                for (byte, v) in t.iter_mut().enumerate() {
                    *v = (0..8)
                        .filter(|i| byte & (1 << i) != 0)
                        .map(|i| weights[8 * b + i])
                        .sum();
                }
                t
            })
            .collect();
        CoverageModel {
            nodes,
            orientations,
            samples,
            weights,
            tables,
            pair_sample,
            pair_mask,
            node_offsets: offsets(node_counts),
            cam_pairs,
            cam_offsets: offsets(cam_counts),
        }
    }

    /// Grid nodes.
    pub fn nodes(&self) -> usize {
        self.nodes
    }

    /// Orientations per node.
    pub fn orientations(&self) -> usize {
        self.orientations
    }

    /// Cameras (nodes × orientations); camera `c` is node `c / orientations()`.
    pub fn cameras(&self) -> usize {
        self.nodes * self.orientations
    }

    /// Surface samples.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Number of samples node `n` sees unoccluded (with a non-empty mask).
    pub fn node_pairs(&self, n: usize) -> usize {
        self.node_offsets[n + 1] - self.node_offsets[n]
    }

    /// Stored (node, sample) pairs and (camera, sample) references: the model's size.
    pub fn stored(&self) -> (usize, usize) {
        (self.pair_sample.len(), self.cam_pairs.len())
    }

    /// Weight of the set bits of `m`.
    #[inline]
    pub fn mask_weight(&self, m: &Mask) -> f64 {
        let mut s = 0.0;
        for (w, word) in m.iter().enumerate() {
            // Only the non-zero bytes, in ascending order (a zero byte weighs 0.0, so the
            // sum is the same as over every byte).
            let mut x = *word;
            while x != 0 {
                let byte = x.trailing_zeros() / 8;
                let shift = 8 * byte;
                s += self.tables[8 * w + byte as usize][((x >> shift) & 0xff) as usize];
                x &= !(0xff << shift);
            }
        }
        s
    }

    /// Hemisphere weights wₖ = cos αₖ · 2π/K.
    pub fn weights(&self) -> &[f64; K] {
        &self.weights
    }

    /// The coverage if every direction of every sample were covered, sr.
    pub fn max_value(&self) -> f64 {
        self.samples as f64 * self.weights.iter().sum::<f64>()
    }

    /// The (sample, covered directions) pairs of camera `cam`.
    pub fn camera_pairs(&self, cam: usize) -> impl Iterator<Item = (usize, &Mask)> + '_ {
        let base = self.node_offsets[cam / self.orientations];
        self.cam_pairs[self.cam_offsets[cam]..self.cam_offsets[cam + 1]]
            .iter()
            .map(move |&l| {
                let p = base + l as usize;
                (self.pair_sample[p] as usize, &self.pair_mask[p])
            })
    }

    /// Marginal gain (sr) of camera `cam` given `state`.
    pub fn gain(&self, cam: usize, state: &CoverageState) -> f64 {
        let mut g = 0.0;
        for (j, m) in self.camera_pairs(cam) {
            let c = &state.covered[j];
            g += self.mask_weight(&[m[0] & !c[0], m[1] & !c[1], m[2] & !c[2], m[3] & !c[3]]);
        }
        g
    }

    /// Marginal gain (sr) of every orientation of `node` given `state`, into `out` (one entry
    /// per orientation). Each of the node's (sample, mask) pairs is weighed once and each
    /// camera sums the weights of its pairs, so an entry is bitwise what [`Self::gain`]
    /// gives for that camera (same terms, same order) at a fraction of the cost: a camera
    /// sees a subset of its node's pairs, and the orientations share them.
    pub fn node_gains(&self, node: usize, state: &CoverageState, out: &mut [f64]) {
        assert_eq!(out.len(), self.orientations, "one entry per orientation");
        let pairs = self.node_offsets[node]..self.node_offsets[node + 1];
        let residual: Vec<f64> = pairs
            .map(|p| {
                let (m, c) = (
                    &self.pair_mask[p],
                    &state.covered[self.pair_sample[p] as usize],
                );
                self.mask_weight(&[m[0] & !c[0], m[1] & !c[1], m[2] & !c[2], m[3] & !c[3]])
            })
            .collect();
        for (o, g) in out.iter_mut().enumerate() {
            let cam = node * self.orientations + o;
            *g = 0.0;
            for &l in &self.cam_pairs[self.cam_offsets[cam]..self.cam_offsets[cam + 1]] {
                *g += residual[l as usize];
            }
        }
    }

    /// Adds camera `cam` to `state`.
    pub fn add(&self, cam: usize, state: &mut CoverageState) {
        for (j, m) in self.camera_pairs(cam) {
            let c = &mut state.covered[j];
            for w in 0..4 {
                c[w] |= m[w];
            }
        }
    }

    /// Coverage of `state`, sr.
    pub fn state_value(&self, state: &CoverageState) -> f64 {
        state.covered.iter().map(|m| self.mask_weight(m)).sum()
    }

    /// Coverage of a set of cameras, sr.
    pub fn value(&self, cams: &[usize]) -> f64 {
        let mut s = CoverageState::new(self.samples);
        for &c in cams {
            self.add(c, &mut s);
        }
        self.state_value(&s)
    }
}

//! Occupancy grid of the flight region: voxels are solid where the mesh passes and where the
//! space cannot be reached from the (obstacle-free) ceiling, then the solid set is dilated
//! by `safety_margin_m`.
//!
//! The surface voxelisation is conservative: every voxel the mesh touches is solid (each
//! triangle is sampled at half-voxel spacing, so every mesh point is within half a voxel of
//! a sample, and every voxel meeting the cube of half a voxel around a sample is marked).
//! A voxel is *free* when its box is at least the margin away from the box of every solid
//! voxel (box-to-box distance, not centre-to-centre), so every point of a free voxel is at
//! least `safety_margin_m` from the mesh. Points outside the flight region are never free.
//!
//! The voxels cover the flight region padded on every side by the margin and a voxel
//! ([`Occupancy::padding_m`]), so that the scene just outside the flight region keeps the
//! camera at the margin too: the scan region may reach past the flight region (the ground
//! below the airspace floor, a tower above the ceiling), and the surfaces there are
//! obstacles as much as those inside. Only the padding's surface voxels are solid (the
//! flood fill stays in the region, so the inside of a mesh open below the floor is still
//! enclosed). The padding is a whole number of voxels, so the voxel faces stay aligned with
//! the flight region's corner (and its grid nodes).

use std::collections::VecDeque;

use nalgebra::Vector3;

use super::scene::Scene;
use crate::mission::Aabb;

/// Points this close (m) outside the flight region count as on its border (splines along
/// the border overshoot it by millimetres; the border is a geofence, not an obstacle).
pub const BORDER_TOLERANCE_M: f64 = 0.05;

/// Trajectory samples this close (m) to a free voxel count as free (see
/// [`Occupancy::is_free_within_tolerance`]).
pub const FACE_TOLERANCE_M: f64 = 1e-3;

/// State of one voxel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Voxel {
    /// Mesh surface or enclosed space (not reachable from the ceiling).
    Solid = 0,
    /// Outside the solid set but within the safety margin of it.
    Margin = 1,
    /// Free to fly.
    Free = 2,
}

/// A voxel grid over the flight region (and its padding).
#[derive(Clone, Debug)]
pub struct Occupancy {
    /// The flight region: only points inside it can be free, m.
    region: Aabb,
    /// Voxels of padding on each side of the region.
    pad_voxels: usize,
    /// Voxels of the region per axis: the grid's [pad_voxels, pad_voxels + inner).
    inner: [usize; 3],
    voxel_m: f64,
    dims: [usize; 3],
    cells: Vec<Voxel>,
}

impl Occupancy {
    /// Voxelises `scene` inside `flight_region` at `voxel_m` (m) and dilates the solid set by
    /// `safety_margin_m` (m).
    pub fn build(
        scene: &Scene,
        flight_region: &Aabb,
        voxel_m: f64,
        safety_margin_m: f64,
    ) -> Occupancy {
        let pad = Self::padding_m(voxel_m, safety_margin_m);
        // Voxels of padding on each side, and the region's voxels [np, np + inner[a]).
        let np = (pad / voxel_m).round() as usize;
        let ext = flight_region.size();
        let inner = [0, 1, 2].map(|a| ((ext[a] / voxel_m).ceil() as usize).max(1));
        let dims = inner.map(|d| d + 2 * np);
        let in_region = |v: [usize; 3]| (0..3).all(|a| v[a] >= np && v[a] < np + inner[a]);
        let n = dims[0] * dims[1] * dims[2];
        let mut surface = vec![false; n];
        let mut occ = Occupancy {
            region: *flight_region,
            pad_voxels: np,
            inner,
            voxel_m,
            dims,
            cells: vec![Voxel::Solid; n],
        };
        // 1. Surface voxels: sample each triangle at half-voxel spacing.
        let step = voxel_m * 0.5;
        for t in &scene.triangles {
            let e1 = t[1] - t[0];
            let e2 = t[2] - t[0];
            let m = ((e1.norm().max(e2.norm()).max((t[2] - t[1]).norm()) / step).ceil() as usize)
                .max(1);
            for i in 0..=m {
                for j in 0..=(m - i) {
                    let p = t[0] + e1 * (i as f64 / m as f64) + e2 * (j as f64 / m as f64);
                    // Every voxel meeting the cube of half-size `step` around the sample.
                    for dz in [-step, step] {
                        for dy in [-step, step] {
                            for dx in [-step, step] {
                                if let Some(c) = occ.cell_of(&(p + Vector3::new(dx, dy, dz))) {
                                    surface[c] = true;
                                }
                            }
                        }
                    }
                }
            }
        }
        // 2. Flood fill from the region's ceiling layer through its non-surface voxels (not
        // through the padding: space reached only from below the floor or beside the region
        // is not flyable, and the inside of a mesh open below the floor stays enclosed).
        let mut reached = vec![false; n];
        let mut queue = VecDeque::new();
        let top = np + inner[2] - 1;
        for y in np..np + inner[1] {
            for x in np..np + inner[0] {
                let c = occ.index([x, y, top]);
                if !surface[c] {
                    reached[c] = true;
                    queue.push_back([x, y, top]);
                }
            }
        }
        while let Some(v) = queue.pop_front() {
            for (a, d) in [(0, -1i64), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)] {
                let mut w = v;
                let k = w[a] as i64 + d;
                if k < 0 || k >= dims[a] as i64 {
                    continue;
                }
                w[a] = k as usize;
                let c = occ.index(w);
                if in_region(w) && !reached[c] && !surface[c] {
                    reached[c] = true;
                    queue.push_back(w);
                }
            }
        }
        // The padding is never free to fly (it is outside the region), but only its
        // surface voxels are obstacles: the rest is marked free so that it does not dilate.
        for (c, cell) in occ.cells.iter_mut().enumerate() {
            let v = [
                c % dims[0],
                (c / dims[0]) % dims[1],
                c / (dims[0] * dims[1]),
            ];
            if reached[c] || (!in_region(v) && !surface[c]) {
                *cell = Voxel::Free;
            }
        }
        // 3. Dilation: every voxel whose box is closer than `safety_margin_m` to the box of a
        // solid voxel that touches free space (box distance Σ max(|dᵢ| − 1, 0)² voxels²).
        let r = (safety_margin_m / voxel_m).ceil() as i64 + 1;
        let r2 = (safety_margin_m / voxel_m).powi(2);
        let gap = |d: i64| (d.abs() - 1).max(0) as f64;
        let mut stencil = Vec::new();
        for dz in -r..=r {
            for dy in -r..=r {
                for dx in -r..=r {
                    if gap(dx).powi(2) + gap(dy).powi(2) + gap(dz).powi(2) < r2 - 1e-9 {
                        stencil.push([dx, dy, dz]);
                    }
                }
            }
        }
        let solid_boundary: Vec<[usize; 3]> = (0..n)
            .filter(|&c| occ.cells[c] == Voxel::Solid)
            .map(|c| occ.coords(c))
            .filter(|v| {
                occ.neighbours6(*v)
                    .any(|w| occ.cells[occ.index(w)] != Voxel::Solid)
            })
            .collect();
        for v in solid_boundary {
            for s in &stencil {
                let w = [v[0] as i64 + s[0], v[1] as i64 + s[1], v[2] as i64 + s[2]];
                if (0..3).all(|a| w[a] >= 0 && w[a] < dims[a] as i64) {
                    let c = occ.index([w[0] as usize, w[1] as usize, w[2] as usize]);
                    if occ.cells[c] == Voxel::Free {
                        occ.cells[c] = Voxel::Margin;
                    }
                }
            }
        }
        occ
    }

    /// Padding of the voxel grid beyond the flight region on every side, m: the margin
    /// rounded up to whole voxels, plus one voxel (so a surface just outside the padding
    /// is farther than the margin from the region).
    pub fn padding_m(voxel_m: f64, safety_margin_m: f64) -> f64 {
        ((safety_margin_m / voxel_m).ceil() + 1.0) * voxel_m
    }

    fn index(&self, v: [usize; 3]) -> usize {
        (v[2] * self.dims[1] + v[1]) * self.dims[0] + v[0]
    }

    fn coords(&self, c: usize) -> [usize; 3] {
        [
            c % self.dims[0],
            (c / self.dims[0]) % self.dims[1],
            c / (self.dims[0] * self.dims[1]),
        ]
    }

    fn neighbours6(&self, v: [usize; 3]) -> impl Iterator<Item = [usize; 3]> + '_ {
        [(0, -1i64), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)]
            .into_iter()
            .filter_map(move |(a, d)| {
                let k = v[a] as i64 + d;
                (k >= 0 && k < self.dims[a] as i64).then(|| {
                    let mut w = v;
                    w[a] = k as usize;
                    w
                })
            })
    }

    /// The grid voxel holding `p` (m), its indices clamped to `[lo[a], hi[a]]`; `None`
    /// beyond the grid. Indices count from the region's corner (as without padding, so
    /// that a point on a voxel face falls in the same voxel) and are shifted by the padding.
    fn cell_clamped(&self, p: &Vector3<f64>, lo: [usize; 3], hi: [usize; 3]) -> Option<usize> {
        let np = self.pad_voxels as f64;
        let mut v = [0usize; 3];
        for a in 0..3 {
            let f = (p[a] - self.region.min[a]) / self.voxel_m;
            if f.is_nan() || f < -np - 1e-9 || f > self.dims[a] as f64 - np + 1e-9 {
                return None;
            }
            let k = f.floor() as i64 + self.pad_voxels as i64;
            v[a] = k.clamp(lo[a] as i64, hi[a] as i64) as usize;
        }
        Some(self.index(v))
    }

    /// The grid voxel holding `p` (m), padding included.
    fn cell_of(&self, p: &Vector3<f64>) -> Option<usize> {
        self.cell_clamped(p, [0; 3], self.dims.map(|d| d - 1))
    }

    /// The state of the voxel holding `p` (m); `None` outside the flight region (with a
    /// [`BORDER_TOLERANCE_M`] slack for round-off of paths along its border).
    pub fn voxel(&self, p: &Vector3<f64>) -> Option<Voxel> {
        if (0..3).any(|a| {
            p[a] < self.region.min[a] - BORDER_TOLERANCE_M
                || p[a] > self.region.max[a] + BORDER_TOLERANCE_M
        }) {
            return None;
        }
        let p = &p.sup(&self.region.min).inf(&self.region.max);
        // A point on the region's far faces is in the region's last voxel, not the padding's.
        let lo = [self.pad_voxels; 3];
        let hi = [0, 1, 2].map(|a| self.pad_voxels + self.inner[a] - 1);
        self.cell_clamped(p, lo, hi).map(|c| self.cells[c])
    }

    /// Whether `p` (m) is in free space inside the flight region: in a free voxel.
    pub fn is_free(&self, p: &Vector3<f64>) -> bool {
        self.voxel(p) == Some(Voxel::Free)
    }

    /// Whether `p` (m) is free or within [`FACE_TOLERANCE_M`] of a free voxel: the test for
    /// a sampled trajectory. Grid nodes lie on voxel faces, and a point on the face between
    /// a free voxel and a margin voxel belongs to both; round-off and a spline's wander by
    /// micrometres along a row of such nodes must not decide which. The clearance from the
    /// mesh of such a point is at least `safety_margin_m − FACE_TOLERANCE_M`. Candidate
    /// positions (the ground set, the grid graph) use the strict [`Self::is_free`].
    pub fn is_free_within_tolerance(&self, p: &Vector3<f64>) -> bool {
        match self.voxel(p) {
            None => false,
            Some(Voxel::Free) => true,
            // The tolerance is far below a voxel, so the voxels within it of p are those
            // of the corners of the cube of that half-width around p.
            Some(_) => (0..8).any(|c| {
                let corner = Vector3::from_fn(|a, _| {
                    let sign = if c >> a & 1 == 1 { 1.0 } else { -1.0 };
                    p[a] + sign * FACE_TOLERANCE_M
                });
                self.voxel(&corner) == Some(Voxel::Free)
            }),
        }
    }

    /// Whether every point of the segment `a`–`b` (m) is free, checked every quarter voxel.
    pub fn segment_free(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        let n = (((b - a).norm() / (self.voxel_m * 0.25)).ceil() as usize).max(1);
        (0..=n).all(|i| self.is_free(&(a + (b - a) * (i as f64 / n as f64))))
    }

    /// The flight region the grid covers, m.
    pub fn region(&self) -> &Aabb {
        &self.region
    }

    /// Voxel edge, m.
    pub fn voxel_m(&self) -> f64 {
        self.voxel_m
    }

    /// Voxels per axis (of the padded grid).
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Number of voxels in each state: (solid, margin, free).
    pub fn counts(&self) -> (usize, usize, usize) {
        let mut c = (0, 0, 0);
        for v in &self.cells {
            match v {
                Voxel::Solid => c.0 += 1,
                Voxel::Margin => c.1 += 1,
                Voxel::Free => c.2 += 1,
            }
        }
        c
    }
}

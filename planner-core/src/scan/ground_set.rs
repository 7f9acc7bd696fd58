//! The ground set of candidate camera poses (§4.6.1): grid positions in the flight region
//! with the spacing adjusted per axis to meet both borders, pruned to free space, each with
//! the same look-at directions spread uniformly over the downward hemisphere.

use nalgebra::Vector3;

use super::occupancy::Occupancy;
use crate::mission::Aabb;

/// Grid positions and orientations. Camera `c` is node `c / orientations.len()` looking
/// along `orientations[c % orientations.len()]`.
#[derive(Clone, Debug)]
pub struct GroundSet {
    /// Free grid positions, m.
    pub nodes: Vec<Vector3<f64>>,
    /// Grid coordinates (i, j, k) of each node.
    pub cells: Vec<[usize; 3]>,
    /// Grid points per axis before pruning.
    pub dims: [usize; 3],
    /// Adjusted spacing per axis, m.
    pub spacing_m: Vector3<f64>,
    /// Unit look directions (z ≤ 0).
    pub orientations: Vec<Vector3<f64>>,
}

/// Points per axis and adjusted spacing: `extent / round(extent / spacing)` intervals, both
/// borders included (§4.6.1).
pub fn axis_grid(extent_m: f64, spacing_m: f64) -> (usize, f64) {
    let intervals = (extent_m / spacing_m).round().max(1.0);
    (intervals as usize + 1, extent_m / intervals)
}

/// `n` unit directions uniform on the downward hemisphere (Fibonacci spiral, equal-area in z).
pub fn downward_hemisphere(n: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5.0_f64.sqrt());
    (0..n)
        .map(|i| {
            let z = -((i as f64 + 0.5) / n as f64);
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

impl GroundSet {
    /// Grid over `flight_region` at about `spacing_m` (m), keeping the free nodes, with
    /// `orientations` look directions.
    pub fn build(
        flight_region: &Aabb,
        spacing_m: f64,
        orientations: usize,
        occupancy: &Occupancy,
    ) -> GroundSet {
        let ext = flight_region.size();
        let ax = [0, 1, 2].map(|a| axis_grid(ext[a], spacing_m));
        let dims = ax.map(|(n, _)| n);
        let spacing = Vector3::new(ax[0].1, ax[1].1, ax[2].1);
        let mut nodes = Vec::new();
        let mut cells = Vec::new();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let p = flight_region.min
                        + Vector3::new(
                            i as f64 * spacing.x,
                            j as f64 * spacing.y,
                            k as f64 * spacing.z,
                        );
                    // Snap the far border exactly (rounding could leave it a hair outside).
                    let p = p.inf(&flight_region.max);
                    if occupancy.is_free(&p) {
                        nodes.push(p);
                        cells.push([i, j, k]);
                    }
                }
            }
        }
        GroundSet {
            nodes,
            cells,
            dims,
            spacing_m: spacing,
            orientations: downward_hemisphere(orientations),
        }
    }

    /// Number of cameras (nodes × orientations).
    pub fn cameras(&self) -> usize {
        self.nodes.len() * self.orientations.len()
    }

    /// The node closest to `p` (m).
    pub fn nearest_node(&self, p: &Vector3<f64>) -> Option<usize> {
        (0..self.nodes.len()).min_by(|&a, &b| {
            (self.nodes[a] - p)
                .norm()
                .total_cmp(&(self.nodes[b] - p).norm())
        })
    }
}

//! The comparison planners of §4.7, on the same budget, samples and coverage evaluation:
//! OVERHEAD (orbit at a safe height looking at the scene centre, then a lawnmower looking
//! straight down with its line spacing chosen to use the budget), RANDOM (random grid poses
//! joined by cheapest insertion until the next does not fit) and NEXT-BEST-VIEW (views in
//! greedy order joined by cheapest insertion and 2-opt until the next view does not fit).

use nalgebra::Vector3;
use rand::{Rng, SeedableRng, rngs::SmallRng, seq::SliceRandom};

use super::camera_path::CameraPath;
use super::local_search::{OrienteeringInstance, best_insertion, two_opt};
use super::occupancy::Occupancy;
use crate::mission::Aabb;

/// Inserts views (instance nodes, in the given order) by cheapest insertion, 2-opt after
/// each, until the next one does not fit the budget. Returns the tour (root first).
pub fn insert_in_order(
    inst: &OrienteeringInstance,
    order: impl IntoIterator<Item = usize>,
) -> Vec<usize> {
    let mut tour = vec![inst.root];
    let mut length = 0.0;
    for v in order {
        if tour.contains(&v) {
            continue;
        }
        let (d, i) = best_insertion(inst, &tour, v);
        if length + d > inst.budget_m + 1e-9 {
            break;
        }
        tour.insert(i + 1, v);
        two_opt(inst, &mut tour);
        length = inst.length(&tour);
    }
    tour
}

/// A random visiting order of `candidates` (seeded).
pub fn random_order(candidates: usize, seed: u64) -> Vec<usize> {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut v: Vec<usize> = (0..candidates).collect();
    v.shuffle(&mut rng);
    v
}

/// A random orientation index per node (seeded).
pub fn random_orientations(nodes: usize, orientations: usize, seed: u64) -> Vec<usize> {
    let mut rng = SmallRng::seed_from_u64(seed ^ 0x9e37_79b9);
    (0..nodes)
        .map(|_| rng.random_range(0..orientations))
        .collect()
}

/// The OVERHEAD path from `root` within `budget_m` (m): an orbit around the scan region's
/// centre and a lawnmower over it at the lowest height (≥ the scene top plus the margin)
/// where both are in free space, then back to the root. `None` when no free height exists
/// or the scan region does not overlap the flight region horizontally.
pub fn overhead(
    scan_region: &Aabb,
    flight_region: &Aabb,
    scene_top_m: f64,
    margin_m: f64,
    root: &Vector3<f64>,
    budget_m: f64,
    occupancy: &Occupancy,
) -> Option<CameraPath> {
    // The lawnmower sweeps the part of the scan region the camera may fly over (the scan
    // region may reach past the flight region).
    let mut swept = *scan_region;
    for a in 0..2 {
        swept.min[a] = swept.min[a].max(flight_region.min[a]);
        swept.max[a] = swept.max[a].min(flight_region.max[a]);
        if swept.min[a] > swept.max[a] {
            return None;
        }
    }
    let scan_region = &swept;
    let centre = scan_region.center();
    let half = scan_region.size() * 0.5;
    let fl_half = flight_region.size() * 0.5;
    let fc = flight_region.center();
    let radius = (half.x.hypot(half.y))
        .min(fl_half.x - (centre.x - fc.x).abs() - 1e-3)
        .min(fl_half.y - (centre.y - fc.y).abs() - 1e-3)
        .max(0.0);
    let down = Vector3::new(0.0, 0.0, -1.0);
    let mut h = (scene_top_m + margin_m).max(flight_region.min.z);
    while h <= flight_region.max.z + 1e-9 {
        let build = |spacing: f64, with_orbit: bool| -> CameraPath {
            let mut p = CameraPath::default();
            let look_centre = |q: &Vector3<f64>| {
                let d = centre - q;
                if d.norm() > 1e-6 { d.normalize() } else { down }
            };
            p.push(*root, look_centre(root));
            if with_orbit {
                for s in 0..=72 {
                    let a = std::f64::consts::TAU * s as f64 / 72.0;
                    let q =
                        Vector3::new(centre.x + radius * a.cos(), centre.y + radius * a.sin(), h);
                    p.push(q, look_centre(&q));
                }
            }
            let lines = ((2.0 * half.y / spacing).floor() as usize + 1).max(1);
            for l in 0..lines {
                let y = scan_region.min.y + (l as f64 * spacing).min(2.0 * half.y);
                let (x0, x1) = if l % 2 == 0 {
                    (scan_region.min.x, scan_region.max.x)
                } else {
                    (scan_region.max.x, scan_region.min.x)
                };
                p.push(Vector3::new(x0, y, h), down);
                p.push(Vector3::new(x1, y, h), down);
            }
            p.push(*root, down);
            p
        };
        let free = |p: &CameraPath| {
            p.points
                .windows(2)
                .all(|w| occupancy.segment_free(&w[0], &w[1]))
        };
        // The height must keep the orbit and a dense lawnmower (1 m lines) free.
        if !free(&build(1.0, true)) {
            h += 1.0;
            continue;
        }
        // Widest spacing (one line) first; shrink by bisection while it fits the budget.
        let widest = 2.0 * half.y + 1.0;
        for with_orbit in [true, false] {
            let first = build(widest, with_orbit);
            if first.length_m() > budget_m {
                continue;
            }
            let (mut lo, mut hi) = (0.25, widest);
            let mut best = first;
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                let p = build(mid, with_orbit);
                if p.length_m() <= budget_m && free(&p) {
                    best = p;
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Some(best);
        }
        h += 1.0;
    }
    None
}

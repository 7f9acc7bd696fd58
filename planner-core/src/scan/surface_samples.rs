//! Surface samples (§4.6.2): points with normals spread evenly over the mesh inside the
//! scan region, by dart throwing (Poisson-disk) on a dense area-weighted candidate set, the
//! disk radius found by bisection so the count lands near the target.

use std::collections::HashMap;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng, rngs::SmallRng};

use super::scene::{Scene, triangle_area};
use crate::mission::Aabb;

/// Surface points with unit normals (m, local ENU).
#[derive(Clone, Debug, Default)]
pub struct SurfaceSamples {
    /// Positions, m.
    pub points: Vec<Vector3<f64>>,
    /// Unit normals (from the triangle winding, counter-clockwise = outward).
    pub normals: Vec<Vector3<f64>>,
    /// The Poisson-disk radius used, m (no two samples closer).
    pub radius_m: f64,
}

impl SurfaceSamples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// Candidates generated per requested sample.
const CANDIDATES_PER_SAMPLE: usize = 12;

/// About `target` samples on the triangles of `scene` inside `region`, seeded by `seed`.
pub fn sample_surface(scene: &Scene, region: &Aabb, target: usize, seed: u64) -> SurfaceSamples {
    let mut rng = SmallRng::seed_from_u64(seed);
    // Triangles touching the region, with cumulative areas for area-weighted picks.
    let tris: Vec<&[Vector3<f64>; 3]> = scene
        .triangles
        .iter()
        .filter(|t| {
            (0..3).all(|a| {
                t.iter().map(|v| v[a]).fold(f64::INFINITY, f64::min) <= region.max[a]
                    && t.iter().map(|v| v[a]).fold(f64::NEG_INFINITY, f64::max) >= region.min[a]
            })
        })
        .collect();
    if tris.is_empty() || target == 0 {
        return SurfaceSamples::default();
    }
    let mut cum = Vec::with_capacity(tris.len());
    let mut total = 0.0;
    for t in &tris {
        total += triangle_area(t);
        cum.push(total);
    }
    let wanted = target * CANDIDATES_PER_SAMPLE;
    let mut cand: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::with_capacity(wanted);
    let mut draws = 0usize;
    while cand.len() < wanted && draws < wanted * 50 {
        draws += 1;
        let u = rng.random::<f64>() * total;
        let ti = cum.partition_point(|&c| c < u).min(tris.len() - 1);
        let t = tris[ti];
        let (mut a, mut b) = (rng.random::<f64>(), rng.random::<f64>());
        if a + b > 1.0 {
            a = 1.0 - a;
            b = 1.0 - b;
        }
        let p = t[0] + (t[1] - t[0]) * a + (t[2] - t[0]) * b;
        if region.contains(&p) {
            let n = (t[1] - t[0]).cross(&(t[2] - t[0])).normalize();
            cand.push((p, n));
        }
    }
    if cand.is_empty() {
        return SurfaceSamples::default();
    }
    // Area inside the region, estimated from the acceptance rate; the radius of a
    // maximal Poisson-disk set of `target` points is about sqrt(area / (0.7 · target)).
    let area = total * cand.len() as f64 / draws as f64;
    let mut lo = 0.0;
    let mut hi = 2.0 * (area / (0.7 * target as f64)).sqrt();
    let mut best = dart_throw(&cand, hi);
    for _ in 0..14 {
        let mid = 0.5 * (lo + hi);
        let chosen = dart_throw(&cand, mid);
        if chosen.len() > target {
            lo = mid;
        } else {
            hi = mid;
            best = chosen;
        }
        if best.len() == target {
            break;
        }
    }
    SurfaceSamples {
        points: best.iter().map(|&i| cand[i].0).collect(),
        normals: best.iter().map(|&i| cand[i].1).collect(),
        radius_m: hi,
    }
}

/// Indices of candidates kept by dart throwing in order at disk radius `r` (m).
fn dart_throw(cand: &[(Vector3<f64>, Vector3<f64>)], r: f64) -> Vec<usize> {
    let key = |p: &Vector3<f64>| [0, 1, 2].map(|a| (p[a] / r).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    let mut kept = Vec::new();
    let r2 = r * r;
    for (i, (p, _)) in cand.iter().enumerate() {
        let k = key(p);
        let mut ok = true;
        'search: for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(list) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz])
                        && list.iter().any(|&j| (cand[j].0 - p).norm_squared() < r2)
                    {
                        ok = false;
                        break 'search;
                    }
                }
            }
        }
        if ok {
            grid.entry(k).or_default().push(i);
            kept.push(i);
        }
    }
    kept
}

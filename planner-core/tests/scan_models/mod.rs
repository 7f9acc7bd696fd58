//! Small synthetic inputs for the scan tests: random coverage models and planar grids.
#![allow(dead_code)]

use nalgebra::Vector3;
use planner_core::scan::coverage::{CoverageModel, Mask};
use planner_core::scan::grid_graph::GridGraph;

/// A random sparse model: `nodes` × `orients` cameras over `samples` samples.
pub fn random_model(nodes: usize, orients: usize, samples: usize, bits: &[u64]) -> CoverageModel {
    let mut it = bits.iter().cycle().copied();
    let mut node_pairs = Vec::new();
    let mut cams = Vec::new();
    for _ in 0..nodes {
        let mut pairs: Vec<(u32, Mask)> = Vec::new();
        for j in 0..samples {
            if it.next().unwrap() % 3 != 0 {
                let mask = [
                    it.next().unwrap(),
                    it.next().unwrap() & it.next().unwrap(),
                    0,
                    it.next().unwrap() >> 7,
                ];
                pairs.push((j as u32, mask));
            }
        }
        for _ in 0..orients {
            let list: Vec<u16> = (0..pairs.len() as u16)
                .filter(|_| it.next().unwrap() % 2 == 0)
                .collect();
            cams.push(list);
        }
        node_pairs.push(pairs);
    }
    CoverageModel::from_parts(samples, node_pairs, cams)
}

/// A w × h planar grid (unit spacing, 8-neighbour arcs both ways) and its node positions.
pub fn grid(w: usize, h: usize) -> (GridGraph, Vec<Vector3<f64>>) {
    let mut arcs = Vec::new();
    for y in 0..h {
        for x in 0..w {
            for (dx, dy) in [(1i64, 0i64), (0, 1), (1, 1), (1, -1)] {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                    let (a, b) = (y * w + x, ny as usize * w + nx as usize);
                    let c = ((dx * dx + dy * dy) as f64).sqrt();
                    arcs.push((a, b, c));
                    arcs.push((b, a, c));
                }
            }
        }
    }
    let pos = (0..w * h)
        .map(|i| Vector3::new((i % w) as f64, (i / w) as f64, 0.0))
        .collect();
    (GridGraph::from_arcs(w * h, &arcs), pos)
}

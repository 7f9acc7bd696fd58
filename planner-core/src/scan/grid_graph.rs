//! The directed grid graph over the ground set's free nodes (26-neighbourhood, arcs only
//! where the straight segment stays in free space, cost = length in m) and shortest paths
//! between a set of terminal nodes.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::ground_set::GroundSet;
use super::occupancy::Occupancy;

/// Adjacency lists: `adj[i]` holds `(j, cost_m)` for every arc i → j.
#[derive(Clone, Debug)]
pub struct GridGraph {
    adj: Vec<Vec<(u32, f64)>>,
}

/// No predecessor.
const NONE: u32 = u32::MAX;

impl GridGraph {
    /// Arcs between grid neighbours (26-neighbourhood) whose segment is free.
    pub fn build(ground: &GroundSet, occupancy: &Occupancy) -> GridGraph {
        let d = ground.dims;
        let mut index = vec![NONE; d[0] * d[1] * d[2]];
        for (n, c) in ground.cells.iter().enumerate() {
            index[(c[2] * d[1] + c[1]) * d[0] + c[0]] = n as u32;
        }
        let adj = ground
            .cells
            .iter()
            .enumerate()
            .map(|(n, c)| {
                let mut out = Vec::new();
                for dz in -1i64..=1 {
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            if dx == 0 && dy == 0 && dz == 0 {
                                continue;
                            }
                            let w = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                            if (0..3).any(|a| w[a] < 0 || w[a] >= d[a] as i64) {
                                continue;
                            }
                            let m = index
                                [((w[2] as usize) * d[1] + w[1] as usize) * d[0] + w[0] as usize];
                            if m == NONE {
                                continue;
                            }
                            let (a, b) = (ground.nodes[n], ground.nodes[m as usize]);
                            if occupancy.segment_free(&a, &b) {
                                out.push((m, (b - a).norm()));
                            }
                        }
                    }
                }
                out
            })
            .collect();
        GridGraph { adj }
    }

    /// A graph from explicit arcs `(from, to, cost_m)` on `nodes` nodes.
    pub fn from_arcs(nodes: usize, arcs: &[(usize, usize, f64)]) -> GridGraph {
        let mut adj = vec![Vec::new(); nodes];
        for &(a, b, c) in arcs {
            adj[a].push((b as u32, c));
        }
        GridGraph { adj }
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.adj.len()
    }

    /// Arcs out of node `i`: `(to, cost_m)`.
    pub fn out_arcs(&self, i: usize) -> &[(u32, f64)] {
        &self.adj[i]
    }

    /// Every arc `(from, to, cost_m)`.
    pub fn arcs(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        self.adj
            .iter()
            .enumerate()
            .flat_map(|(i, l)| l.iter().map(move |&(j, c)| (i, j as usize, c)))
    }

    /// Shortest distances (m) from `src` and predecessors (`u32::MAX` = none).
    pub fn dijkstra(&self, src: usize) -> (Vec<f64>, Vec<u32>) {
        let n = self.adj.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut pred = vec![NONE; n];
        let mut heap = BinaryHeap::new();
        dist[src] = 0.0;
        heap.push(Reverse((0u64, src as u32)));
        while let Some(Reverse((dk, u))) = heap.pop() {
            let du = f64::from_bits(dk);
            if du > dist[u as usize] {
                continue;
            }
            for &(v, c) in &self.adj[u as usize] {
                let nd = du + c;
                if nd < dist[v as usize] {
                    dist[v as usize] = nd;
                    pred[v as usize] = u;
                    // Non-negative f64 bit patterns order like the values.
                    heap.push(Reverse((nd.to_bits(), v)));
                }
            }
        }
        (dist, pred)
    }
}

/// Shortest paths between terminal nodes: a dense distance matrix (m) and, per terminal,
/// its shortest-path tree to expand paths.
#[derive(Clone, Debug)]
pub struct TerminalPaths {
    /// Terminal node ids (graph nodes).
    pub terminals: Vec<usize>,
    dist: Vec<f64>,
    pred: Vec<Vec<u32>>,
}

impl TerminalPaths {
    /// Runs one Dijkstra per terminal, one terminal per task on the current rayon pool
    /// (joined in terminal order).
    pub fn build(graph: &GridGraph, terminals: Vec<usize>) -> TerminalPaths {
        use rayon::prelude::*;
        let t = terminals.len();
        let trees: Vec<(Vec<f64>, Vec<u32>)> = terminals
            .par_iter()
            .map(|&src| graph.dijkstra(src))
            .collect();
        let mut dist = vec![0.0; t * t];
        for (a, (d, _)) in trees.iter().enumerate() {
            for (b, &nb) in terminals.iter().enumerate() {
                dist[a * t + b] = d[nb];
            }
        }
        TerminalPaths {
            terminals,
            dist,
            pred: trees.into_iter().map(|(_, p)| p).collect(),
        }
    }

    /// Number of terminals.
    pub fn len(&self) -> usize {
        self.terminals.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.terminals.is_empty()
    }

    /// Distance (m) from terminal `a` to terminal `b` (indices into `terminals`).
    #[inline]
    pub fn d(&self, a: usize, b: usize) -> f64 {
        self.dist[a * self.terminals.len() + b]
    }

    /// The graph nodes of the shortest path from terminal `a` to terminal `b`, both ends
    /// included.
    pub fn path(&self, a: usize, b: usize) -> Vec<usize> {
        let target = self.terminals[b];
        let src = self.terminals[a];
        let mut p = vec![target];
        let mut v = target;
        while v != src {
            let u = self.pred[a][v];
            if u == NONE {
                return Vec::new();
            }
            v = u as usize;
            p.push(v);
        }
        p.reverse();
        p
    }

    /// The closed walk (graph nodes, first = last = the first terminal of `tour`) through a
    /// tour of terminal indices.
    pub fn expand(&self, tour: &[usize]) -> Vec<usize> {
        let mut walk = vec![self.terminals[tour[0]]];
        for w in 0..tour.len() {
            let (a, b) = (tour[w], tour[(w + 1) % tour.len()]);
            if a != b {
                walk.extend(self.path(a, b).into_iter().skip(1));
            }
        }
        walk
    }
}

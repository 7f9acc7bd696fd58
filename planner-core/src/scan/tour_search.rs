//! Local search on the TRUE coverage of a tour (not the additive rewards): the walk through
//! the tour's terminals (shortest grid paths between them) takes as many cameras at each
//! node it passes as the path takes images near it ([`ImageSpacing`]), each with its own
//! orientation, and the objective is the submodular coverage of all of them together. Counts per (sample, direction) ([`CoverageCounts`])
//! make the exact change of coverage of a move cheap.
//!
//! Moves, in rounds: fill (insert the outside terminal of best exact coverage gain per added
//! length at its cheapest position, 2-opt and Or-opt after each, lazily: stale gains are
//! re-evaluated before a pick), swap (drop the tour terminals that cost the most length per
//! coverage they alone give, alone or with their successor, shorten, refill; kept only when
//! the coverage rises) and re-orientation (coordinate ascent over the walk's cameras). The
//! best walk seen is returned, so the result is never below the start. Deterministic; every
//! loop is bounded by counts, never by the clock.

use std::collections::BinaryHeap;

use rayon::prelude::*;

use super::coverage::CoverageModel;
use super::coverage_counts::CoverageCounts;
use super::greedy::Entry;
use super::grid_graph::TerminalPaths;
use super::local_search::{OrienteeringInstance, best_insertion, improve_tour_around};

/// Bounds of [`tour_search`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TourSearchSettings {
    /// Most rounds (fill, swap, re-orient); stops early when a round improves nothing.
    pub rounds: usize,
    /// Tour terminals tried for removal per round (the cheapest to lose per saved length).
    /// Default 60: on the eight test plans, 12 gave 1.5–2.8 % less coverage along the path
    /// on barn and office at 480 m, 100 or every terminal gave nothing more.
    pub swap_candidates: usize,
    /// Most exact gain evaluations per fill.
    pub fill_evaluations: usize,
}

impl Default for TourSearchSettings {
    fn default() -> Self {
        TourSearchSettings {
            rounds: 4,
            swap_candidates: 60,
            fill_evaluations: 60,
        }
    }
}

/// The result of [`tour_search`].
#[derive(Clone, Debug, PartialEq)]
pub struct TourCoverage {
    /// Terminal indices, root first (closed: the walk returns to it).
    pub tour: Vec<usize>,
    /// The closed walk (graph nodes, first = last = root node).
    pub walk: Vec<usize>,
    /// Orientations of the cameras at each graph node (one per image near it).
    pub orientations: Vec<Vec<usize>>,
    /// Coverage of the walk's cameras, sr.
    pub value: f64,
    /// Length of the tour, m.
    pub length_m: f64,
    /// Accepted improving moves.
    pub moves: usize,
    /// Exact coverage evaluations of candidate walks.
    pub evaluations: u64,
}

/// How many images the camera path takes near each walk node: half the length of every
/// walk arc is attributed to each of its ends, and a node gets `round(length / interval)`
/// images (at least one, at most [`MAX_IMAGES_PER_NODE`]), each with its own orientation.
/// This is the walk's proxy for the images every `image_interval_m` along the flown path
/// (one camera per node would undercount long arcs and revisits). It is local — a node's
/// count depends on its own arcs only, so a move re-aims few cameras — and biased by the
/// rounding: a 6 m arc at 3.5 m counts 2 images where the path takes 1.7. Counting the
/// path's images exactly (each at its arc's nearer node) was measured: coverage along the
/// path within +1.2 % on the eight test plans, but the tour search 5× slower (a change
/// early in the walk shifts every later image).
#[derive(Clone, Copy, Debug)]
pub struct ImageSpacing<'a> {
    /// Position of every graph node, m.
    pub positions: &'a [nalgebra::Vector3<f64>],
    /// Distance between images along the path, m.
    pub interval_m: f64,
}

impl ImageSpacing<'_> {
    fn multiplicities(&self, walk: &[usize], out: &mut [u8]) {
        let mut len = vec![0.0f64; out.len()];
        for w in walk.windows(2) {
            let d = (self.positions[w[1]] - self.positions[w[0]]).norm() * 0.5;
            len[w[0]] += d;
            len[w[1]] += d;
        }
        for &v in walk {
            out[v] = ((len[v] / self.interval_m).round() as u8).clamp(1, MAX_IMAGES_PER_NODE);
        }
    }
}

/// Most cameras counted at one node.
pub const MAX_IMAGES_PER_NODE: u8 = 8;

/// Cameras of a walk: the images near each node ([`ImageSpacing`]), with counts.
#[derive(Clone)]
struct WalkState {
    counts: CoverageCounts,
    mult: Vec<u8>,
    on_walk: Vec<bool>,
    cams: Vec<Vec<usize>>,
    walk: Vec<usize>,
}

impl WalkState {
    fn new(model: &CoverageModel) -> Self {
        WalkState {
            counts: CoverageCounts::new(model),
            mult: vec![0; model.nodes()],
            on_walk: vec![false; model.nodes()],
            cams: vec![Vec::new(); model.nodes()],
            walk: Vec::new(),
        }
    }

    fn value(&self) -> f64 {
        self.counts.value()
    }

    /// Whether node `v` is on the walk (it may carry no image).
    fn present(&self, v: usize) -> bool {
        self.on_walk[v]
    }

    /// Best orientation of one more camera at node `v` given the others: (gain sr, it).
    fn best_orientation(&self, model: &CoverageModel, v: usize) -> (f64, Option<usize>) {
        self.counts.best_orientation(model, v, (0.0, None))
    }

    /// Makes the cameras those of `walk`: nodes whose image count changes lose their
    /// cameras and get that many again, each in its best orientation given the others.
    fn set_walk(&mut self, model: &CoverageModel, spacing: &ImageSpacing, walk: &[usize]) {
        let per = model.orientations();
        let mut next = vec![0u8; model.nodes()];
        spacing.multiplicities(walk, &mut next);
        for &v in self.walk.iter().chain(walk) {
            if self.mult[v] != next[v] && !self.cams[v].is_empty() {
                for o in std::mem::take(&mut self.cams[v]) {
                    self.counts.remove(model, v * per + o);
                }
            }
        }
        for &v in walk {
            if self.mult[v] != next[v] {
                // Set here, so that a node the walk passes twice gets its cameras once.
                self.mult[v] = next[v];
                for _ in 0..next[v] {
                    match self.best_orientation(model, v) {
                        (_, Some(o)) => {
                            self.counts.add(model, v * per + o);
                            self.cams[v].push(o);
                        }
                        _ => break,
                    }
                }
            }
        }
        for &v in &self.walk {
            if next[v] == 0 {
                self.mult[v] = 0;
            }
        }
        for &v in &self.walk {
            self.on_walk[v] = false;
        }
        for &v in walk {
            self.mult[v] = next[v];
            self.on_walk[v] = true;
        }
        self.walk = walk.to_vec();
    }

    /// One coordinate-ascent pass over the walk's cameras; whether any changed.
    fn reorient(&mut self, model: &CoverageModel) -> bool {
        let per = model.orientations();
        let mut changed = false;
        let mut seen = vec![false; model.nodes()];
        for i in 0..self.walk.len() {
            let v = self.walk[i];
            if std::mem::replace(&mut seen[v], true) {
                continue;
            }
            for c in 0..self.cams[v].len() {
                let cur = self.cams[v][c];
                self.counts.remove(model, v * per + cur);
                let keep = self.counts.gain(model, v * per + cur);
                let (g, o) = self.best_orientation(model, v);
                let pick = match o {
                    Some(o) if g > keep + 1e-12 => o,
                    _ => cur,
                };
                changed |= pick != cur;
                self.counts.add(model, v * per + pick);
                self.cams[v][c] = pick;
            }
        }
        changed
    }
}

struct Search<'a> {
    model: &'a CoverageModel,
    spacing: ImageSpacing<'a>,
    inst: &'a OrienteeringInstance,
    paths: &'a TerminalPaths,
    settings: TourSearchSettings,
    /// Upper estimate of each terminal's coverage gain (sr), refreshed every round.
    ub: Vec<f64>,
    evaluations: u64,
    moves: usize,
}

const EPS_M: f64 = 1e-9;

impl Search<'_> {
    fn walk_of(&self, tour: &[usize]) -> Vec<usize> {
        self.paths.expand(tour)
    }

    fn state_of(&mut self, tour: &[usize], from: &WalkState) -> WalkState {
        self.evaluations += 1;
        self.evaluate(tour, from)
    }

    /// The cameras of `tour`'s walk, from those of `from` (not counted: see `state_of`).
    fn evaluate(&self, tour: &[usize], from: &WalkState) -> WalkState {
        let mut s = from.clone();
        s.set_walk(self.model, &self.spacing, &self.walk_of(tour));
        s
    }

    /// One terminal per task on the current rayon pool.
    fn refresh_bounds(&mut self, state: &WalkState) {
        let (model, terminals) = (self.model, &self.paths.terminals);
        self.ub = (0..self.inst.n)
            .into_par_iter()
            .map(|t| {
                let v = terminals[t];
                if state.present(v) {
                    0.0
                } else {
                    state.best_orientation(model, v).0
                }
            })
            .collect();
    }

    /// Inserts outside terminals by exact gain per added length while the budget allows.
    fn fill(&mut self, tour: &mut Vec<usize>, state: &mut WalkState) {
        let mut in_tour = vec![false; self.inst.n];
        for &t in tour.iter() {
            in_tour[t] = true;
        }
        let mut heap: BinaryHeap<Entry> = (0..self.inst.n)
            .filter(|&t| !in_tour[t] && self.ub[t] > 0.0)
            .map(|t| {
                let (d, _) = best_insertion(self.inst, tour, t);
                Entry {
                    value: self.ub[t] / d.max(1e-3),
                    index: t,
                }
            })
            .collect();
        let mut length = self.inst.length(tour);
        let mut checks = 0;
        while let Some(top) = heap.pop() {
            if checks >= self.settings.fill_evaluations {
                break;
            }
            let t = top.index;
            if in_tour[t] {
                continue;
            }
            let (d, pos) = best_insertion(self.inst, tour, t);
            if length + d > self.inst.budget_m + EPS_M {
                continue;
            }
            let mut cand = tour.clone();
            cand.insert(pos + 1, t);
            let touched = [cand[pos], t, cand[(pos + 2) % cand.len()]];
            checks += 1;
            let s = self.state_of(&cand, state);
            let gain = s.value() - state.value();
            self.ub[t] = gain.max(0.0);
            if gain <= 1e-9 {
                continue;
            }
            let ratio = gain / d.max(1e-3);
            if heap.peek().is_some_and(|n| n.value > ratio) {
                heap.push(Entry {
                    value: ratio,
                    index: t,
                });
                continue;
            }
            // Accept; shorten the tour, keep the shorter order only if it keeps the gain.
            in_tour[t] = true;
            let mut short = cand.clone();
            improve_tour_around(self.inst, &mut short, &touched);
            let s2 = self.state_of(&short, &s);
            if s2.value() >= s.value() - 1e-9 {
                *tour = short;
                *state = s2;
            } else {
                *tour = cand;
                *state = s;
            }
            length = self.inst.length(tour);
        }
    }

    /// Tour positions (≥ 1) ordered by coverage lost per length saved when dropped (one
    /// position per task on the current rayon pool; ties by position).
    fn removal_order(&mut self, tour: &[usize], state: &WalkState) -> Vec<usize> {
        let len = self.inst.length(tour);
        let this = &*self;
        let mut scored: Vec<(f64, usize)> = (1..tour.len())
            .into_par_iter()
            .map(|i| {
                let mut t = tour.to_vec();
                t.remove(i);
                let saved = (len - this.inst.length(&t)).max(1e-3);
                let s = this.evaluate(&t, state);
                ((state.value() - s.value()) / saved, i)
            })
            .collect();
        self.evaluations += scored.len() as u64;
        scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        scored.into_iter().map(|(_, i)| i).collect()
    }

    /// One swap attempt: drop `count` terminals from position `i`, shorten, refill.
    fn try_swap(
        &mut self,
        tour: &[usize],
        state: &WalkState,
        i: usize,
        count: usize,
    ) -> Option<(Vec<usize>, WalkState)> {
        if i + count > tour.len() {
            return None;
        }
        let mut t = tour.to_vec();
        t.drain(i..i + count);
        let touched = [t[i - 1], t[i % t.len()]];
        improve_tour_around(self.inst, &mut t, &touched);
        let mut s = self.state_of(&t, state);
        self.fill(&mut t, &mut s);
        (s.value() > state.value() + 1e-9).then_some((t, s))
    }
}

/// Improves the closed tour `start` (terminal indices into `paths`, root first, within
/// `inst.budget_m`) on the true coverage of its walk's cameras.
pub fn tour_search(
    model: &CoverageModel,
    spacing: ImageSpacing,
    inst: &OrienteeringInstance,
    paths: &TerminalPaths,
    start: &[usize],
    settings: &TourSearchSettings,
) -> TourCoverage {
    let mut search = Search {
        model,
        spacing,
        inst,
        paths,
        settings: *settings,
        ub: vec![0.0; inst.n],
        evaluations: 0,
        moves: 0,
    };
    let mut tour = start.to_vec();
    let mut state = search.state_of(&tour, &WalkState::new(model));
    let mut best = (tour.clone(), state.clone());
    for _ in 0..settings.rounds {
        let before = state.value();
        search.refresh_bounds(&state);
        search.fill(&mut tour, &mut state);
        let order = search.removal_order(&tour, &state);
        let dropped: Vec<usize> = order
            .iter()
            .take(settings.swap_candidates)
            .map(|&i| tour[i])
            .collect();
        for v in dropped {
            let Some(i) = tour.iter().position(|&x| x == v) else {
                continue;
            };
            for count in [1, 2] {
                if let Some((t, s)) = search.try_swap(&tour, &state, i, count) {
                    (tour, state) = (t, s);
                    search.moves += 1;
                    break;
                }
            }
        }
        for _ in 0..settings.rounds.max(1) {
            if !state.reorient(model) {
                break;
            }
        }
        if state.value() > best.1.value() + 1e-12 {
            best = (tour.clone(), state.clone());
        }
        if state.value() <= before + 1e-9 {
            break;
        }
        search.moves += 1;
    }
    let (tour, state) = best;
    TourCoverage {
        length_m: inst.length(&tour),
        walk: state.walk.clone(),
        orientations: state.cams.clone(),
        value: state.value(),
        tour,
        moves: search.moves,
        evaluations: search.evaluations,
    }
}

/// Coverage (sr) of `walk`'s cameras as [`tour_search`] counts them before any move: the
/// images near each node ([`ImageSpacing`]), each in its best orientation given the
/// previous ones, in walk order. The search's result is never below this for its start.
pub fn walk_value(model: &CoverageModel, spacing: ImageSpacing, walk: &[usize]) -> f64 {
    let mut s = WalkState::new(model);
    s.set_walk(model, &spacing, walk);
    s.value()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn each_node_counts_the_images_of_half_its_arcs() {
        // Nodes 4 m apart on a line; images every 3.5 m.
        let positions: Vec<Vector3<f64>> = (0..4)
            .map(|k| Vector3::new(4.0 * k as f64, 0.0, 5.0))
            .collect();
        let spacing = ImageSpacing {
            positions: &positions,
            interval_m: 3.5,
        };
        let mut out = vec![0u8; 4];
        spacing.multiplicities(&[0, 1, 2, 3], &mut out);
        // Ends: 2 m → at least 1; inner nodes: 4 m → round(1.14) = 1.
        assert_eq!(out, [1, 1, 1, 1]);
        // Out and back: the inner nodes have 8 m of arcs (2 images), the far end 4 m (1).
        let mut out = vec![0u8; 4];
        spacing.multiplicities(&[0, 1, 2, 3, 2, 1, 0], &mut out);
        assert_eq!(out, [1, 2, 2, 1]);
    }
}

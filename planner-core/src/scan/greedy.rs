//! Lazy greedy maximisation of the coverage model under the partition matroid "one
//! orientation per grid node" (Listing 4 of the thesis), and the additive node rewards that
//! the greedy order defines (§4.4.2): a node's reward is the marginal gain of its camera when
//! the greedy picked it.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use rayon::prelude::*;

use super::coverage::{CoverageModel, CoverageState};

/// The result of a greedy run.
#[derive(Clone, Debug, PartialEq)]
pub struct GreedyResult {
    /// Picked cameras in greedy order with their marginal gains (sr).
    pub order: Vec<(usize, f64)>,
    /// Coverage of the picked set, sr.
    pub value: f64,
    /// Marginal-gain evaluations performed.
    pub evaluations: u64,
}

impl GreedyResult {
    /// Additive rewards per node (sr): the gain of the node's camera in greedy order, zero
    /// for nodes never picked.
    pub fn node_rewards(&self, model: &CoverageModel) -> Vec<f64> {
        let mut r = vec![0.0; model.nodes()];
        for &(c, g) in &self.order {
            r[c / model.orientations()] = g;
        }
        r
    }

    /// The orientation picked for each node, if any.
    pub fn node_orientations(&self, model: &CoverageModel) -> Vec<Option<usize>> {
        let mut o = vec![None; model.nodes()];
        for &(c, _) in &self.order {
            o[c / model.orientations()] = Some(c % model.orientations());
        }
        o
    }
}

/// Max-heap entry: a `value` (a camera's gain here; a terminal's gain per metre in
/// [`super::tour_search`]) and its `index`, ordered by value, then by the smaller index (the
/// tie-break every greedy choice shares).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Entry {
    pub(super) value: f64,
    pub(super) index: usize,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        self.value
            .total_cmp(&o.value)
            .then_with(|| o.index.cmp(&self.index))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Lazy greedy: stale gains are upper bounds (submodularity), so a re-evaluated camera that
/// still tops the heap is the true argmax. Stops when no camera adds coverage or every node
/// has an orientation.
pub fn lazy_greedy(model: &CoverageModel) -> GreedyResult {
    let mut state = CoverageState::new(model.samples());
    let mut node_used = vec![false; model.nodes()];
    let mut order = Vec::new();
    let evaluations = lazy_phase(
        model,
        &vec![true; model.nodes()],
        &mut state,
        &mut node_used,
        &mut order,
    );
    let value = model.state_value(&state);
    GreedyResult {
        order,
        value,
        evaluations,
    }
}

/// Lazy greedy that first picks orientations for the nodes of `first` only, then goes on
/// over all other nodes from the coverage reached. The order defines a modular lower bound
/// of the coverage that is tight on `first` (Iyer & Bilmes' chain bound), so re-solving the
/// orienteering on these rewards from a tour over `first` can only raise its coverage.
/// Returns the result and how many picks belong to the first phase.
pub fn lazy_greedy_seeded(model: &CoverageModel, first: &[usize]) -> (GreedyResult, usize) {
    let mut state = CoverageState::new(model.samples());
    let mut node_used = vec![false; model.nodes()];
    let mut order = Vec::new();
    let mut allowed = vec![false; model.nodes()];
    for &n in first {
        allowed[n] = true;
    }
    let mut evaluations = lazy_phase(model, &allowed, &mut state, &mut node_used, &mut order);
    let first_picks = order.len();
    for a in allowed.iter_mut() {
        *a = !*a;
    }
    evaluations += lazy_phase(model, &allowed, &mut state, &mut node_used, &mut order);
    let value = model.state_value(&state);
    (
        GreedyResult {
            order,
            value,
            evaluations,
        },
        first_picks,
    )
}

/// One lazy-greedy run over the cameras of the allowed nodes, from `state`.
fn lazy_phase(
    model: &CoverageModel,
    allowed: &[bool],
    state: &mut CoverageState,
    node_used: &mut [bool],
    order: &mut Vec<(usize, f64)>,
) -> u64 {
    let per = model.orientations();
    let mut evaluations = 0u64;
    let mut heap = BinaryHeap::new();
    // Every allowed node's gains from `state`, one node per task on the current rayon pool,
    // pushed in node order (each gain is computed alone, as on one thread).
    let nodes: Vec<usize> = (0..model.nodes())
        .filter(|&n| allowed[n] && !node_used[n])
        .collect();
    let first_gains: Vec<Vec<f64>> = {
        let state = &*state;
        nodes
            .par_iter()
            .map(|&node| {
                let mut gains = vec![0.0; per];
                model.node_gains(node, state, &mut gains);
                gains
            })
            .collect()
    };
    for (&node, gains) in nodes.iter().zip(&first_gains) {
        evaluations += per as u64;
        for (o, &value) in gains.iter().enumerate() {
            if value > 0.0 {
                heap.push(Entry {
                    value,
                    index: node * per + o,
                });
            }
        }
    }
    let mut fresh = vec![0u32; model.cameras()];
    let mut round = 0u32;
    while let Some(top) = heap.pop() {
        let cam = top.index;
        let node = cam / model.orientations();
        if node_used[node] {
            continue;
        }
        if fresh[cam] == round {
            model.add(cam, state);
            node_used[node] = true;
            order.push((cam, top.value));
            round += 1;
            continue;
        }
        evaluations += 1;
        let gain = model.gain(cam, state);
        fresh[cam] = round;
        if gain > 0.0 {
            heap.push(Entry {
                value: gain,
                index: cam,
            });
        }
    }
    evaluations
}

/// Naive greedy: every remaining camera evaluated every round. The reference for tests.
pub fn naive_greedy(model: &CoverageModel) -> GreedyResult {
    let mut state = CoverageState::new(model.samples());
    let mut evaluations = 0u64;
    let mut node_used = vec![false; model.nodes()];
    let mut order = Vec::new();
    loop {
        let mut best: Option<Entry> = None;
        for cam in 0..model.cameras() {
            if node_used[cam / model.orientations()] {
                continue;
            }
            evaluations += 1;
            let e = Entry {
                value: model.gain(cam, &state),
                index: cam,
            };
            if e.value > 0.0 && best.is_none_or(|b| e > b) {
                best = Some(e);
            }
        }
        let Some(b) = best else { break };
        model.add(b.index, &mut state);
        node_used[b.index / model.orientations()] = true;
        order.push((b.index, b.value));
    }
    let value = model.state_value(&state);
    GreedyResult {
        order,
        value,
        evaluations,
    }
}

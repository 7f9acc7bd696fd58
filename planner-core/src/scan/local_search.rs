//! Orienteering on additive rewards by local search: start from ratio-greedy cheapest
//! insertion, then repeatedly remove a block of the tour (or scattered nodes), repair with
//! 2-opt, and refill by reward per added length, keeping the best tour. Deterministic for a
//! given seed; the work is bounded by an iteration count, never by the clock.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng, rngs::SmallRng};

/// An orienteering instance on a complete graph with a symmetric metric.
#[derive(Clone, Debug)]
pub struct OrienteeringInstance {
    /// Number of nodes.
    pub n: usize,
    /// Row-major n × n distances, m.
    pub dist: Vec<f64>,
    /// Reward per node (sr); the root's is counted too.
    pub reward: Vec<f64>,
    /// Start and end node.
    pub root: usize,
    /// Largest tour length, m.
    pub budget_m: f64,
}

impl OrienteeringInstance {
    /// Distance a → b, m.
    #[inline]
    pub fn d(&self, a: usize, b: usize) -> f64 {
        self.dist[a * self.n + b]
    }

    /// Length (m) of the closed tour.
    pub fn length(&self, tour: &[usize]) -> f64 {
        (0..tour.len())
            .map(|i| self.d(tour[i], tour[(i + 1) % tour.len()]))
            .sum()
    }

    /// Reward (sr) of the tour's distinct nodes.
    pub fn reward_of(&self, tour: &[usize]) -> f64 {
        let mut seen = vec![false; self.n];
        tour.iter()
            .filter(|&&v| !std::mem::replace(&mut seen[v], true))
            .map(|&v| self.reward[v])
            .sum()
    }
}

/// A closed tour: `nodes[0]` is the root; the tour returns to it after the last node.
#[derive(Clone, Debug, PartialEq)]
pub struct Tour {
    /// Visit order, starting at the root.
    pub nodes: Vec<usize>,
    /// Total reward, sr.
    pub reward: f64,
    /// Length, m.
    pub length_m: f64,
}

/// Tolerance on lengths, m.
const EPS: f64 = 1e-9;

/// Improves `tour` by 2-opt moves until none shortens it; the root stays first.
pub fn two_opt(inst: &OrienteeringInstance, tour: &mut [usize]) {
    let n = tour.len();
    if n < 4 {
        return;
    }
    let mut improved = true;
    while improved {
        improved = false;
        for i in 0..n - 2 {
            for j in i + 2..n {
                let (a, b, c, d) = (tour[i], tour[i + 1], tour[j], tour[(j + 1) % n]);
                if a == d {
                    continue;
                }
                let delta = inst.d(a, b) + inst.d(c, d) - inst.d(a, c) - inst.d(b, d);
                if delta > 1e-7 {
                    tour[i + 1..=j].reverse();
                    improved = true;
                }
            }
        }
    }
}

/// Improves `tour` by 2-opt and Or-opt moves (a segment of 1–3 nodes moved elsewhere,
/// possibly reversed) until neither shortens it; the root stays first.
pub fn improve_tour(inst: &OrienteeringInstance, tour: &mut [usize]) {
    loop {
        two_opt(inst, tour);
        if !or_opt_pass(inst, tour) {
            return;
        }
    }
}

/// One Or-opt move, the first that shortens the tour by more than 1e-7 m (segments by
/// length, then start; edges in tour order); false if none. The segments are examined in
/// parallel on the current rayon pool, and the first in that order with a move is the one
/// applied, as when they are examined one after the other.
fn or_opt_pass(inst: &OrienteeringInstance, tour: &mut [usize]) -> bool {
    use rayon::prelude::*;
    let n = tour.len();
    if n < 4 {
        return false;
    }
    let max_len = 3usize.min(n - 2);
    // (length, start) in the order the serial pass examines them.
    let segments: Vec<(usize, usize)> = (1..=max_len)
        .flat_map(|len| (1..=n - len).map(move |i| (len, i)))
        .collect();
    let shared: &[usize] = tour;
    let found = segments
        .par_iter()
        .with_min_len(16)
        .find_first(|&&(len, i)| or_opt_move(inst, shared, i, len, None).is_some());
    match found {
        Some(&(len, i)) => {
            let mut scratch = Vec::with_capacity(n);
            or_opt_segment(inst, tour, i, len, None, &mut scratch).is_some()
        }
        None => false,
    }
}

/// [`improve_tour`] after a local change to a tour that was 2-opt and Or-opt optimal:
/// `touched` are the ends of the edges that changed. Only moves that remove an edge at a
/// touched node are examined, and the ends of every new edge are touched in turn
/// (don't-look bits). A move that removes no changed edge shortened nothing before the
/// change and still does not, so the result is as optimal as [`improve_tour`]'s, at
/// O(n) per touched node instead of O(n²) per pass. When the tour was not optimal before
/// the change, it is improved around the change only. Every node appears at most once.
pub fn improve_tour_around(inst: &OrienteeringInstance, tour: &mut [usize], touched: &[usize]) {
    let n = tour.len();
    if n < 4 {
        return;
    }
    let mut pos = vec![usize::MAX; inst.n];
    let index = |tour: &[usize], pos: &mut [usize]| {
        for (i, &v) in tour.iter().enumerate() {
            pos[v] = i;
        }
    };
    index(tour, &mut pos);
    debug_assert!(
        tour.iter().enumerate().all(|(i, &v)| pos[v] == i),
        "a node appears twice"
    );
    let mut queued = vec![false; inst.n];
    let mut queue = VecDeque::new();
    for &v in touched {
        if !std::mem::replace(&mut queued[v], true) {
            queue.push_back(v);
        }
    }
    let mut scratch = Vec::with_capacity(n);
    while let Some(a) = queue.pop_front() {
        queued[a] = false;
        let i = pos[a];
        if i == usize::MAX {
            continue; // not on the tour
        }
        let ends = two_opt_at(inst, tour, i).or_else(|| or_opt_at(inst, tour, i, &mut scratch));
        if let Some(ends) = ends {
            index(tour, &mut pos);
            for v in ends {
                if !std::mem::replace(&mut queued[v], true) {
                    queue.push_back(v);
                }
            }
        }
    }
}

/// The first 2-opt move removing the edge (tour[i], tour[i + 1]) that shortens the tour by
/// more than 1e-7 m, applied; the ends of its new edges.
fn two_opt_at(inst: &OrienteeringInstance, tour: &mut [usize], i: usize) -> Option<Vec<usize>> {
    let n = tour.len();
    for f in 0..n {
        let (lo, hi) = (i.min(f), i.max(f));
        if hi < lo + 2 {
            continue;
        }
        let (a, b, c, d) = (tour[lo], tour[lo + 1], tour[hi], tour[(hi + 1) % n]);
        if a == d {
            continue;
        }
        if inst.d(a, b) + inst.d(c, d) - inst.d(a, c) - inst.d(b, d) > 1e-7 {
            tour[lo + 1..=hi].reverse();
            return Some(vec![a, b, c, d]);
        }
    }
    None
}

/// The first Or-opt move that removes an edge at `tour[i]` (a segment starting or ending
/// there, or any segment inserted after it) and shortens the tour by more than 1e-7 m,
/// applied; the ends of its new edges.
fn or_opt_at(
    inst: &OrienteeringInstance,
    tour: &mut [usize],
    i: usize,
    scratch: &mut Vec<usize>,
) -> Option<Vec<usize>> {
    let n = tour.len();
    let max_len = 3usize.min(n - 2);
    let valid = |s: usize, len: usize| s >= 1 && s + len <= n;
    for len in 1..=max_len {
        // The segments starting and ending at i (one when len is 1).
        let ending = (len > 1).then(|| (i + 1).checked_sub(len)).flatten();
        for s in std::iter::once(i).chain(ending) {
            if valid(s, len)
                && let Some(ends) = or_opt_segment(inst, tour, s, len, None, scratch)
            {
                return Some(ends);
            }
        }
    }
    for len in 1..=max_len {
        for s in 1..=n - len {
            if let Some(ends) = or_opt_segment(inst, tour, s, len, Some(i), scratch) {
                return Some(ends);
            }
        }
    }
    None
}

/// Moves the segment `tour[s..s + len]` (s ≥ 1) after the first tour edge (`only`: just
/// the edge starting at that position) where that shortens the tour by more than 1e-7 m,
/// reversed if that is shorter; the ends of the new edges.
fn or_opt_segment(
    inst: &OrienteeringInstance,
    tour: &mut [usize],
    s: usize,
    len: usize,
    only: Option<usize>,
    scratch: &mut Vec<usize>,
) -> Option<Vec<usize>> {
    let n = tour.len();
    let (s0, s1) = (tour[s], tour[s + len - 1]);
    let prev = tour[s - 1];
    let next = tour[(s + len) % n];
    let (j, reversed) = or_opt_move(inst, tour, s, len, only)?;
    let (p, q) = (tour[j], tour[(j + 1) % n]);
    scratch.clear();
    for (k, &v) in tour.iter().enumerate() {
        if (s..s + len).contains(&k) {
            continue;
        }
        scratch.push(v);
        if k == j {
            if reversed {
                scratch.extend(tour[s..s + len].iter().rev());
            } else {
                scratch.extend(&tour[s..s + len]);
            }
        }
    }
    tour.copy_from_slice(scratch);
    Some(vec![prev, next, p, q, s0, s1])
}

/// The move of [`or_opt_segment`], not applied: the edge's first position and whether the
/// segment goes in reversed.
fn or_opt_move(
    inst: &OrienteeringInstance,
    tour: &[usize],
    s: usize,
    len: usize,
    only: Option<usize>,
) -> Option<(usize, bool)> {
    let n = tour.len();
    let (s0, s1) = (tour[s], tour[s + len - 1]);
    let prev = tour[s - 1];
    let next = tour[(s + len) % n];
    let removed = inst.d(prev, s0) + inst.d(s1, next) - inst.d(prev, next);
    let edges = match only {
        Some(j) => j..j + 1,
        None => 0..n,
    };
    for j in edges {
        if j + 1 >= s && j < s + len {
            continue; // edge touches the segment or is (prev, s0)
        }
        let (p, q) = (tour[j], tour[(j + 1) % n]);
        let fwd = inst.d(p, s0) + inst.d(s1, q) - inst.d(p, q);
        let rev = inst.d(p, s1) + inst.d(s0, q) - inst.d(p, q);
        let (added, reversed) = if rev < fwd { (rev, true) } else { (fwd, false) };
        if removed - added > 1e-7 {
            return Some((j, reversed));
        }
    }
    None
}

/// Cheapest insertion of `v`: (added length m, index of the edge's first node).
pub fn best_insertion(inst: &OrienteeringInstance, tour: &[usize], v: usize) -> (f64, usize) {
    let n = tour.len();
    let mut best = (f64::INFINITY, 0);
    for i in 0..n {
        let (a, b) = (tour[i], tour[(i + 1) % n]);
        let delta = if n == 1 {
            2.0 * inst.d(a, v)
        } else {
            inst.d(a, v) + inst.d(v, b) - inst.d(a, b)
        };
        if delta < best.0 {
            best = (delta, i);
        }
    }
    best
}

/// Fills `tour` with nodes not in it (and allowed) by best reward per added length while
/// the budget allows. Returns the new length.
/// The ratio is reward / (added length)^`alpha`.
pub fn refill(
    inst: &OrienteeringInstance,
    tour: &mut Vec<usize>,
    in_tour: &mut [bool],
    allowed: &[bool],
    mut length: f64,
    alpha: f64,
) -> f64 {
    // Cached best insertion per candidate, as (delta, edge start node, edge end node).
    let mut cache: Vec<Option<(f64, usize, usize)>> = (0..inst.n)
        .map(|v| {
            (!in_tour[v] && allowed[v] && inst.reward[v] > 0.0).then(|| {
                let (d, i) = best_insertion(inst, tour, v);
                (d, tour[i], tour[(i + 1) % tour.len()])
            })
        })
        .collect();
    loop {
        let remaining = inst.budget_m - length;
        let mut pick: Option<(f64, usize)> = None;
        for (v, c) in cache.iter().enumerate() {
            if let Some((d, _, _)) = c
                && *d <= remaining + EPS
            {
                let ratio = inst.reward[v] / d.max(1e-6).powf(alpha);
                if pick.is_none_or(|(r, _)| ratio > r) {
                    pick = Some((ratio, v));
                }
            }
        }
        let Some((_, v)) = pick else { break };
        let (d, a, b) = cache[v].take().expect("picked candidate is cached");
        let pos = (0..tour.len())
            .find(|&i| tour[i] == a && tour[(i + 1) % tour.len()] == b)
            .expect("cached edge exists");
        tour.insert(pos + 1, v);
        in_tour[v] = true;
        length += d;
        let single = tour.len() == 2;
        for (u, c) in cache.iter_mut().enumerate() {
            let Some((du, ea, eb)) = *c else { continue };
            if single || (ea == a && eb == b) {
                let (d2, i) = best_insertion(inst, tour, u);
                *c = Some((d2, tour[i], tour[(i + 1) % tour.len()]));
            } else {
                let d1 = inst.d(a, u) + inst.d(u, v) - inst.d(a, v);
                let d2 = inst.d(v, u) + inst.d(u, b) - inst.d(v, b);
                if d1 < du && d1 <= d2 {
                    *c = Some((d1, a, v));
                } else if d2 < du {
                    *c = Some((d2, v, b));
                }
            }
        }
    }
    length
}

/// Settings of [`local_search`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalSearchSettings {
    /// Perturbation rounds.
    pub iterations: usize,
    /// Seed of the random choices.
    pub seed: u64,
}

/// The best tour found from the root within the budget.
pub fn local_search(inst: &OrienteeringInstance, settings: &LocalSearchSettings) -> Tour {
    local_search_from(inst, None, settings)
}

/// [`local_search`] that also considers `start` (a tour, root first, within the budget) as
/// a starting point: the result is never worse than it.
pub fn local_search_from(
    inst: &OrienteeringInstance,
    start: Option<&[usize]>,
    settings: &LocalSearchSettings,
) -> Tour {
    let allowed = vec![true; inst.n];
    let mut rng = SmallRng::seed_from_u64(settings.seed);
    let mut in_tour = vec![false; inst.n];
    in_tour[inst.root] = true;
    let mut tour = vec![inst.root];
    refill(inst, &mut tour, &mut in_tour, &allowed, 0.0, 1.0);
    improve_tour(inst, &mut tour);
    let start_len = inst.length(&tour);
    let length = refill(inst, &mut tour, &mut in_tour, &allowed, start_len, 1.0);
    let mut cur = (tour.clone(), inst.reward_of(&tour), length);
    if let Some(st) = start {
        let l = inst.length(st);
        let r = inst.reward_of(st);
        if st.first() == Some(&inst.root) && l <= inst.budget_m + EPS && r > cur.1 {
            cur = (st.to_vec(), r, l);
        }
    }
    let mut best = cur.clone();
    for it in 0..settings.iterations {
        let (mut t, _, _) = if it % 50 == 49 {
            best.clone()
        } else {
            cur.clone()
        };
        let n = t.len();
        if n > 1 {
            if rng.random::<bool>() {
                let max_block = (n / 4).max(2).min(n - 1);
                let len = rng.random_range(1..=max_block);
                let start = rng.random_range(1..=n - len);
                t.drain(start..start + len);
            } else {
                let k = rng.random_range(1..=((n - 1) / 6).max(1));
                for _ in 0..k {
                    if t.len() > 1 {
                        let i = rng.random_range(1..t.len());
                        t.remove(i);
                    }
                }
            }
        }
        if it % 10 == 9 {
            // Restart from the root alone (the forced node below seeds the new tour).
            t.truncate(1);
        }
        let mut in_t = vec![false; inst.n];
        for &v in &t {
            in_t[v] = true;
        }
        improve_tour(inst, &mut t);
        // Diversify: every other round, force a random outside node in first (if it fits).
        if it % 2 == 1 || it % 10 == 9 {
            let outside: Vec<usize> = (0..inst.n)
                .filter(|&v| !in_t[v] && inst.reward[v] > 0.0)
                .collect();
            if !outside.is_empty() {
                let v = outside[rng.random_range(0..outside.len())];
                let (d, pos) = best_insertion(inst, &t, v);
                if inst.length(&t) + d <= inst.budget_m + EPS {
                    t.insert(pos + 1, v);
                    in_t[v] = true;
                    improve_tour(inst, &mut t);
                }
            }
        }
        let alpha = [1.0, 0.5, 1.5, 2.0, 0.0, 0.75][it % 6];
        let l0 = inst.length(&t);
        refill(inst, &mut t, &mut in_t, &allowed, l0, alpha);
        improve_tour(inst, &mut t);
        let l1 = inst.length(&t);
        let l = refill(inst, &mut t, &mut in_t, &allowed, l1, 1.0);
        let r = inst.reward_of(&t);
        // Threshold acceptance: a slightly worse tour is taken early on, never at the end.
        let tau = 0.01 * (1.0 - it as f64 / settings.iterations as f64);
        if r >= best.1 * (1.0 - tau) - 1e-12 && (r > cur.1 - 1e-12 || rng.random::<f64>() < 0.3) {
            cur = (t, r, l);
            if cur.1 > best.1 + 1e-12 || (cur.1 >= best.1 - 1e-12 && cur.2 < best.2 - EPS) {
                best = cur.clone();
            }
        }
    }
    let mut t = best.0;
    swap_pass(inst, &mut t);
    let length_m = inst.length(&t);
    Tour {
        reward: inst.reward_of(&t),
        nodes: t,
        length_m,
    }
}

/// Replaces a tour node by an outside node (cheapest insertion, then 2-opt) while that
/// raises the reward within the budget; at most a few passes.
fn swap_pass(inst: &OrienteeringInstance, tour: &mut Vec<usize>) {
    let allowed = vec![true; inst.n];
    for _ in 0..4 {
        let mut improved = false;
        let mut in_t = vec![false; inst.n];
        for &v in tour.iter() {
            in_t[v] = true;
        }
        let mut outside: Vec<usize> = (0..inst.n)
            .filter(|&v| !in_t[v] && inst.reward[v] > 0.0)
            .collect();
        outside.sort_by(|&a, &b| inst.reward[b].total_cmp(&inst.reward[a]));
        'search: for &v in &outside {
            for i in 1..tour.len() {
                let u = tour[i];
                if inst.reward[v] <= inst.reward[u] {
                    continue;
                }
                let mut t = tour.clone();
                t.remove(i);
                let (d, pos) = best_insertion(inst, &t, v);
                if inst.length(&t) + d <= inst.budget_m + EPS {
                    t.insert(pos + 1, v);
                    improve_tour(inst, &mut t);
                    let mut in2 = vec![false; inst.n];
                    for &w in &t {
                        in2[w] = true;
                    }
                    let l = inst.length(&t);
                    refill(inst, &mut t, &mut in2, &allowed, l, 1.0);
                    *tour = t;
                    improved = true;
                    break 'search;
                }
            }
        }
        if !improved {
            break;
        }
    }
}

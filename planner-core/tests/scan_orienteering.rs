//! Orienteering: the MILP of eq. 4.11 and the local search against brute force.

use planner_core::scan::grid_graph::{GridGraph, TerminalPaths};
use planner_core::scan::local_search::{
    LocalSearchSettings, OrienteeringInstance, best_insertion, improve_tour, improve_tour_around,
    local_search,
};
#[cfg(feature = "milp")]
use planner_core::scan::orienteering::{MilpStatus, big_m, solve};
use proptest::prelude::*;
use rand::{Rng, SeedableRng, rngs::SmallRng};

mod scan_models;
use scan_models::grid;

#[cfg(feature = "milp")]
/// Best reward of a simple cycle through `root` (≥ 2 arcs) within `budget` (m).
fn brute_force_cycles(g: &GridGraph, reward: &[f64], root: usize, budget: f64) -> Option<f64> {
    #[allow(clippy::too_many_arguments)]
    fn dfs(
        g: &GridGraph,
        reward: &[f64],
        root: usize,
        budget: f64,
        v: usize,
        len: f64,
        rew: f64,
        on: &mut Vec<bool>,
        depth: usize,
        best: &mut Option<f64>,
    ) {
        for &(u, c) in g.out_arcs(v) {
            let u = u as usize;
            let l = len + c;
            if l > budget + 1e-9 {
                continue;
            }
            if u == root && depth >= 1 {
                if best.is_none_or(|b| rew > b) {
                    *best = Some(rew);
                }
            } else if u != root && !on[u] {
                on[u] = true;
                dfs(
                    g,
                    reward,
                    root,
                    budget,
                    u,
                    l,
                    rew + reward[u],
                    on,
                    depth + 1,
                    best,
                );
                on[u] = false;
            }
        }
    }
    let mut on = vec![false; g.nodes()];
    on[root] = true;
    let mut best = None;
    dfs(
        g,
        reward,
        root,
        budget,
        root,
        0.0,
        reward[root],
        &mut on,
        0,
        &mut best,
    );
    best
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    #[cfg(feature = "milp")]
    #[test]
    fn milp_equals_brute_force_on_a_tiny_grid(rewards in proptest::collection::vec(0.0f64..10.0, 9), root in 0usize..9, budget in 2.0f64..9.0) {
        let (g, _) = grid(3, 3);
        let best = brute_force_cycles(&g, &rewards, root, budget);
        let out = solve(&g, &rewards, root, budget, 30.0, None);
        match best {
            None => prop_assert_eq!(out.status, MilpStatus::Infeasible),
            Some(b) => {
                prop_assert_eq!(out.status, MilpStatus::Optimal);
                prop_assert!((out.objective.unwrap() - b).abs() < 1e-6, "milp {:?} brute {}", out.objective, b);
                let walk = out.walk.unwrap();
                prop_assert_eq!(walk[0], root);
                prop_assert_eq!(*walk.last().unwrap(), root);
                let len: f64 = walk.windows(2).map(|w| g.out_arcs(w[0]).iter().find(|a| a.0 as usize == w[1]).unwrap().1).sum();
                prop_assert!(len <= budget + 1e-6);
                let mut seen = [false; 9];
                let r: f64 = walk.iter().filter(|&&v| !std::mem::replace(&mut seen[v], true)).map(|&v| rewards[v]).sum();
                prop_assert!((r - b).abs() < 1e-6);
            }
        }
    }
}

#[cfg(feature = "milp")]
#[test]
fn the_start_tour_is_accepted_and_big_m_is_tight() {
    let (g, _) = grid(4, 3);
    let rewards: Vec<f64> = (0..12).map(|i| (i * 7 % 5) as f64 + 1.0).collect();
    assert_eq!(big_m(&g, 7.5), 7.0);
    // 0 → 1 → 2 → 6 → 5 → 4 → 0 (a simple cycle of length 6).
    let start = [0, 1, 2, 6, 5, 4, 0];
    let out = solve(&g, &rewards, 0, 7.5, 30.0, Some(&start));
    let best = brute_force_cycles(&g, &rewards, 0, 7.5).unwrap();
    assert_eq!(out.status, MilpStatus::Optimal);
    assert!((out.objective.unwrap() - best).abs() < 1e-6);
    assert!(out.bound.unwrap() >= best - 1e-6);
}

/// Best reward over subsets containing the root whose optimal TSP fits the budget.
fn brute_force_orienteering(inst: &OrienteeringInstance) -> f64 {
    fn tsp(inst: &OrienteeringInstance, nodes: &[usize]) -> f64 {
        fn perm(
            inst: &OrienteeringInstance,
            cur: usize,
            rest: &mut Vec<usize>,
            len: f64,
            root: usize,
            best: &mut f64,
        ) {
            if rest.is_empty() {
                *best = best.min(len + inst.d(cur, root));
                return;
            }
            for i in 0..rest.len() {
                let v = rest.remove(i);
                perm(inst, v, rest, len + inst.d(cur, v), root, best);
                rest.insert(i, v);
            }
        }
        let mut best = f64::INFINITY;
        perm(
            inst,
            inst.root,
            &mut nodes.to_vec(),
            0.0,
            inst.root,
            &mut best,
        );
        best
    }
    let others: Vec<usize> = (0..inst.n).filter(|&v| v != inst.root).collect();
    let mut best = inst.reward[inst.root];
    for mask in 0u32..(1 << others.len()) {
        let subset: Vec<usize> = (0..others.len())
            .filter(|i| mask & (1 << i) != 0)
            .map(|i| others[i])
            .collect();
        let r = inst.reward[inst.root] + subset.iter().map(|&v| inst.reward[v]).sum::<f64>();
        if r > best && tsp(inst, &subset) <= inst.budget_m + 1e-9 {
            best = r;
        }
    }
    best
}

/// A random instance of 7 nodes in a 20 m square (the root is node 0).
fn random_instance(rng: &mut SmallRng) -> OrienteeringInstance {
    let n = 7;
    let pts: Vec<(f64, f64)> = (0..n)
        .map(|_| (rng.random_range(0.0..20.0), rng.random_range(0.0..20.0)))
        .collect();
    let reward: Vec<f64> = (0..n).map(|_| rng.random_range(0.1..10.0)).collect();
    let budget_m = rng.random_range(5.0..60.0);
    let dist = (0..n * n)
        .map(|k| {
            let (a, b) = (pts[k / n], pts[k % n]);
            (a.0 - b.0).hypot(a.1 - b.1)
        })
        .collect();
    OrienteeringInstance {
        n,
        dist,
        reward,
        root: 0,
        budget_m,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The laws: the tour starts at the root, fits the budget, its length is what it
    /// says, and it never claims more than the optimum.
    #[test]
    fn local_search_tours_are_valid_and_never_beat_brute_force(
        instance_seed in any::<u64>(),
        seed in any::<u64>(),
    ) {
        let inst = random_instance(&mut SmallRng::seed_from_u64(instance_seed));
        let tour = local_search(&inst, &LocalSearchSettings { iterations: 300, seed });
        prop_assert_eq!(tour.nodes[0], 0);
        prop_assert!(tour.length_m <= inst.budget_m + 1e-9);
        prop_assert!((inst.length(&tour.nodes) - tour.length_m).abs() < 1e-9);
        prop_assert!((inst.reward_of(&tour.nodes) - tour.reward).abs() < 1e-9);
        prop_assert!(tour.reward <= brute_force_orienteering(&inst) + 1e-9);
    }
}

/// `n` random points in a 100 m square as a complete instance (the root is node 0).
fn euclidean_instance(rng: &mut SmallRng, n: usize) -> OrienteeringInstance {
    let pts: Vec<(f64, f64)> = (0..n)
        .map(|_| (rng.random_range(0.0..100.0), rng.random_range(0.0..100.0)))
        .collect();
    OrienteeringInstance {
        n,
        dist: (0..n * n)
            .map(|k| {
                let (a, b) = (pts[k / n], pts[k % n]);
                (a.0 - b.0).hypot(a.1 - b.1)
            })
            .collect(),
        reward: vec![1.0; n],
        root: 0,
        budget_m: f64::INFINITY,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// After one node is removed from or inserted into a 2-opt and Or-opt optimal tour,
    /// improving around the change alone gives a tour the full improvement cannot shorten,
    /// with the same nodes and the root first.
    #[test]
    fn improving_around_a_change_is_as_optimal_as_a_full_pass(
        seed in any::<u64>(),
        n in 6usize..40,
        insert in any::<bool>(),
    ) {
        let mut rng = SmallRng::seed_from_u64(seed);
        let inst = euclidean_instance(&mut rng, n);
        // Every other node on the tour, improved in full.
        let mut tour: Vec<usize> = (0..n).filter(|v| v % 2 == 0).collect();
        improve_tour(&inst, &mut tour);
        let touched = if insert {
            let v = 2 * rng.random_range(0..n / 2) + 1;
            let (_, i) = best_insertion(&inst, &tour, v);
            tour.insert(i + 1, v);
            vec![tour[i], v, tour[(i + 2) % tour.len()]]
        } else {
            let i = rng.random_range(1..tour.len());
            tour.remove(i);
            vec![tour[i - 1], tour[i % tour.len()]]
        };
        let mut nodes = tour.clone();
        improve_tour_around(&inst, &mut tour, &touched);
        prop_assert_eq!(tour[0], 0);
        let mut after = tour.clone();
        nodes.sort_unstable();
        after.sort_unstable();
        prop_assert_eq!(nodes, after);
        let mut full = tour.clone();
        improve_tour(&inst, &mut full);
        prop_assert_eq!(full, tour, "a full pass still found a shorter tour");
    }
}

/// Quality, measured on 500 seeded instances (deterministic): the local search is a
/// heuristic, so it may miss the optimum where reaching it needs a longer intermediate
/// tour (e.g. a 4-node tour whose shortest order leaves no room for a 5th node that a
/// longer order admits). Measured with 2 000 instances: 1 997 optimal, worst 92.6 %.
#[test]
fn local_search_is_optimal_on_almost_all_small_instances() {
    let mut rng = SmallRng::seed_from_u64(1);
    let (cases, mut optimal, mut worst) = (500, 0, 1.0f64);
    for _ in 0..cases {
        let inst = random_instance(&mut rng);
        let tour = local_search(
            &inst,
            &LocalSearchSettings {
                iterations: 300,
                seed: 0,
            },
        );
        let best = brute_force_orienteering(&inst);
        if (tour.reward - best).abs() < 1e-9 {
            optimal += 1;
        }
        worst = worst.min(tour.reward / best);
    }
    assert!(optimal >= cases * 99 / 100, "{optimal} of {cases} optimal");
    assert!(
        worst >= 0.9,
        "worst instance reaches {worst} of the optimum"
    );
}

#[test]
fn terminal_paths_expand_to_closed_walks_on_arcs() {
    let (g, _) = grid(5, 4);
    let tp = TerminalPaths::build(&g, vec![0, 19, 4, 15]);
    assert!((tp.d(0, 1) - (3.0 * 2f64.sqrt() + 1.0)).abs() < 1e-12);
    let walk = tp.expand(&[0, 2, 1, 3]);
    assert_eq!(walk.first(), Some(&0));
    assert_eq!(walk.last(), Some(&0));
    let len: f64 = walk
        .windows(2)
        .map(|w| {
            g.out_arcs(w[0])
                .iter()
                .find(|a| a.0 as usize == w[1])
                .expect("walk uses arcs")
                .1
        })
        .sum();
    let tour_len = tp.d(0, 2) + tp.d(2, 1) + tp.d(1, 3) + tp.d(3, 0);
    assert!((len - tour_len).abs() < 1e-9);
}

//! Local search on the true coverage: removable coverage counts, image aiming and the tour
//! search, tested for their laws on random models and small grids.

use planner_core::scan::aiming::aim;

use planner_core::scan::coverage_counts::CoverageCounts;
use planner_core::scan::greedy::lazy_greedy;
use planner_core::scan::grid_graph::TerminalPaths;
use planner_core::scan::local_search::OrienteeringInstance;
use planner_core::scan::tour_search::{ImageSpacing, TourSearchSettings, tour_search, walk_value};
use proptest::prelude::*;

mod scan_models;
use scan_models::{grid, random_model};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Counts agree with the model on every multiset; a removal's loss is what `loss`
    /// predicts and gives back the coverage without that copy.
    #[test]
    fn coverage_counts_add_and_remove_exactly(
        bits in proptest::collection::vec(any::<u64>(), 64..256),
        cams in proptest::collection::vec(0usize..20, 1..12),
        drop in proptest::collection::vec(any::<prop::sample::Index>(), 0..6),
    ) {
        let m = random_model(5, 4, 9, &bits);
        let mut c = CoverageCounts::new(&m);
        let mut set = Vec::new();
        for &cam in &cams {
            let g = c.gain(&m, cam);
            let before = c.value();
            prop_assert!((c.add(&m, cam) - g).abs() < 1e-9);
            set.push(cam);
            prop_assert!((c.value() - before - g).abs() < 1e-9);
            prop_assert!((c.value() - m.value(&set)).abs() < 1e-9);
        }
        for d in drop {
            if set.is_empty() {
                break;
            }
            let cam = set.remove(d.index(set.len()));
            let predicted = c.loss(&m, cam);
            prop_assert!((c.remove(&m, cam) - predicted).abs() < 1e-9);
            prop_assert!((c.value() - m.value(&set)).abs() < 1e-9);
            prop_assert!(predicted >= -1e-12);
        }
    }

    /// Aiming picks at most one orientation per position and is never below its start nor
    /// below lazy greedy.
    #[test]
    fn aiming_is_never_below_its_start_or_the_greedy(
        bits in proptest::collection::vec(any::<u64>(), 64..256),
        nodes in 1usize..7,
        orients in 1usize..5,
        start in proptest::collection::vec(proptest::option::of(0usize..4), 7),
    ) {
        let m = random_model(nodes, orients, 10, &bits);
        let start: Vec<Option<usize>> = start[..nodes].iter().map(|o| o.map(|o| o % orients)).collect();
        let cams = |o: &[Option<usize>]| -> Vec<usize> {
            o.iter().enumerate().filter_map(|(i, x)| x.map(|x| i * orients + x)).collect()
        };
        let a = aim(&m, &start, 6);
        prop_assert_eq!(a.orientation.len(), nodes);
        prop_assert!((a.value - m.value(&cams(&a.orientation))).abs() < 1e-9);
        prop_assert!(a.value >= m.value(&cams(&start)) - 1e-9);
        prop_assert!(a.value >= lazy_greedy(&m).value - 1e-9);
        prop_assert!(a.passes <= 6);
    }

    /// The tour search returns a closed walk from the root on the graph's arcs, within the
    /// budget, whose coverage is never below its start's.
    #[test]
    fn tour_search_is_valid_within_budget_and_never_below_its_start(
        bits in proptest::collection::vec(any::<u64>(), 64..256),
        budget in 4.0f64..14.0,
        interval in 0.5f64..2.0,
    ) {
        let (g, pos) = grid(5, 4);
        let m = random_model(20, 3, 12, &bits);
        let terminals: Vec<usize> = (0..20).collect();
        let paths = TerminalPaths::build(&g, terminals.clone());
        let n = terminals.len();
        let mut dist = vec![0.0; n * n];
        for a in 0..n {
            for b in 0..n {
                dist[a * n + b] = paths.d(a, b);
            }
        }
        let inst = OrienteeringInstance { n, dist, reward: vec![1.0; n], root: 0, budget_m: budget };
        // Start: root → 1 → 6 → root (length 2 + √2 ≤ 4 m).
        let start = vec![0, 1, 6];
        let spacing = ImageSpacing { positions: &pos, interval_m: interval };
        let v0 = walk_value(&m, spacing, &paths.expand(&start));
        let r = tour_search(&m, spacing, &inst, &paths, &start, &TourSearchSettings::default());
        prop_assert_eq!(r.tour[0], 0);
        prop_assert_eq!(r.walk.first(), Some(&0));
        prop_assert_eq!(r.walk.last(), Some(&0));
        prop_assert!(r.length_m <= budget + 1e-9);
        prop_assert!((r.length_m - inst.length(&r.tour)).abs() < 1e-9);
        for w in r.walk.windows(2) {
            prop_assert!(g.out_arcs(w[0]).iter().any(|a| a.0 as usize == w[1]), "walk uses arcs");
        }
        prop_assert!(r.value >= v0 - 1e-9);
        let cams: Vec<usize> = r.orientations.iter().enumerate()
            .flat_map(|(v, os)| os.iter().map(move |&o| v * 3 + o)).collect();
        prop_assert!((r.value - m.value(&cams)).abs() < 1e-6, "value is the coverage of its cameras");
        prop_assert!(r.value <= m.max_value() + 1e-9);
    }
}

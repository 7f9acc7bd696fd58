//! The coverage model (§4.3 / §4.6.3) and the lazy greedy (Listing 4).

mod scan_scenes;

use planner_core::scan::bvh::RayCaster;
use planner_core::scan::coverage::{
    CameraPose, CoverageModel, CoverageState, Mask, Visibility, hemisphere,
};
use planner_core::scan::greedy::{lazy_greedy, naive_greedy};
use planner_core::scan::ground_set::GroundSet;
use planner_core::scan::occupancy::Occupancy;
use planner_core::scan::scene::Scene;
use planner_core::scan::surface_samples::{SurfaceSamples, sample_surface};
use planner_core::scan::{Aabb, ScanSettings};
use proptest::prelude::*;
use scan_scenes::{barn, cuboid, v};

mod scan_models;
use scan_models::random_model;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// f(A ∪ {e}) ≥ f(A) and f(A ∪ {e}) − f(A) ≥ f(B ∪ {e}) − f(B) for A ⊆ B.
    #[test]
    fn coverage_is_monotone_with_diminishing_returns(
        bits in proptest::collection::vec(any::<u64>(), 64..256),
        a in proptest::collection::vec(0usize..24, 0..6),
        extra in proptest::collection::vec(0usize..24, 0..6),
        e in 0usize..24,
    ) {
        let m = random_model(6, 4, 9, &bits);
        let set_a: Vec<usize> = a.clone();
        let mut set_b = a.clone();
        set_b.extend(extra);
        let f = |s: &[usize]| m.value(s);
        let with = |s: &[usize]| { let mut t = s.to_vec(); t.push(e); f(&t) };
        let (fa, fb) = (f(&set_a), f(&set_b));
        prop_assert!(fb >= fa - 1e-12);
        prop_assert!(with(&set_a) >= fa - 1e-12);
        prop_assert!(with(&set_a) - fa >= with(&set_b) - fb - 1e-12);
        prop_assert!(fb <= m.max_value() + 1e-9);
    }

    /// A node's orientation gains, computed together, are bitwise each camera's own gain.
    #[test]
    fn node_gains_are_each_cameras_gain(
        bits in proptest::collection::vec(any::<u64>(), 64..256),
        placed in proptest::collection::vec(0usize..24, 0..6),
    ) {
        let m = random_model(6, 4, 9, &bits);
        let mut state = CoverageState::new(m.samples());
        for &c in &placed {
            m.add(c, &mut state);
        }
        let mut gains = vec![0.0; m.orientations()];
        for node in 0..m.nodes() {
            m.node_gains(node, &state, &mut gains);
            for (o, &g) in gains.iter().enumerate() {
                prop_assert_eq!(g.to_bits(), m.gain(node * m.orientations() + o, &state).to_bits());
            }
        }
    }

    /// Lazy greedy picks exactly what naive greedy picks, with fewer evaluations.
    #[test]
    fn lazy_greedy_equals_naive_greedy(bits in proptest::collection::vec(any::<u64>(), 64..256), nodes in 2usize..8, orients in 1usize..5) {
        let m = random_model(nodes, orients, 11, &bits);
        let lazy = lazy_greedy(&m);
        let naive = naive_greedy(&m);
        prop_assert_eq!(&lazy.order, &naive.order);
        prop_assert_eq!(lazy.value, naive.value);
        prop_assert!(lazy.evaluations <= naive.evaluations + m.cameras() as u64);
        // Partition matroid: at most one orientation per node.
        let mut nodes_seen: Vec<usize> = lazy.order.iter().map(|(c, _)| c / orients).collect();
        nodes_seen.sort();
        let before = nodes_seen.len();
        nodes_seen.dedup();
        prop_assert_eq!(before, nodes_seen.len());
        // Additive rewards from the greedy order sum to the greedy value.
        let total: f64 = lazy.node_rewards(&m).iter().sum();
        prop_assert!((total - lazy.value).abs() < 1e-9 * (1.0 + lazy.value));
    }
}

#[test]
fn weights_integrate_cosine_over_the_hemisphere() {
    let (dirs, w) = hemisphere();
    assert_eq!(dirs.len(), 256);
    // ∫ cos α dω over the hemisphere = π.
    assert!((w.iter().sum::<f64>() - std::f64::consts::PI).abs() < 1e-2);
    assert!(
        dirs.iter()
            .all(|d| d.z > 0.0 && (d.norm() - 1.0).abs() < 1e-12)
    );
}

/// One sample on a wall facing +x, seen head-on.
fn single_sample() -> (Scene, SurfaceSamples) {
    let mut t = Vec::new();
    cuboid(&mut t, v(-10.0, -10.0, 0.0), v(0.0, 10.0, 20.0), true);
    let scene = Scene::from_triangles(t).unwrap();
    let s = SurfaceSamples {
        points: vec![v(0.0, 0.0, 10.0)],
        normals: vec![v(1.0, 0.0, 0.0)],
        radius_m: 1.0,
    };
    (scene, s)
}

#[test]
fn a_head_on_camera_covers_the_theta_disk_and_it_shrinks_with_distance() {
    let (scene, s) = single_sample();
    let rc = RayCaster::new(&scene);
    let settings = ScanSettings::default();
    let vis = Visibility::new(&s, &rc, &settings);
    let (_, w) = hemisphere();
    let weight = |m: &Mask| {
        (0..256)
            .filter(|&k| m[k >> 6] & (1 << (k & 63)) != 0)
            .map(|k| w[k])
            .sum::<f64>()
    };
    // Within t0 = 4 m the disk has radius θ_max = 22.5°: cosine-weighted cap π sin²θ.
    let near = vis.pair_mask(&v(3.0, 0.0, 10.0), 0).expect("visible");
    let cap = |theta: f64| std::f64::consts::PI * theta.sin().powi(2);
    let theta = 22.5_f64.to_radians();
    assert!(
        (weight(&near) - cap(theta)).abs() < 0.25 * cap(theta),
        "{} vs {}",
        weight(&near),
        cap(theta)
    );
    // At t = t0 + t_half = 16 m it halves: θ = 11.25°.
    let far = vis.pair_mask(&v(16.0, 0.0, 10.0), 0).expect("visible");
    assert!(
        (weight(&far) - cap(theta / 2.0)).abs() < 0.35 * cap(theta / 2.0),
        "{} vs {}",
        weight(&far),
        cap(theta / 2.0)
    );
    assert!((settings.disk_radius_rad(16.0) - theta / 2.0).abs() < 1e-12);
    assert!(
        (settings.disk_radius_rad(3.0) - theta).abs() < 1e-12,
        "θ_max within t0"
    );
    // Behind the wall or occluded: nothing.
    assert!(vis.pair_mask(&v(-3.0, 0.0, 10.0), 0).is_none());
    // The frustum: looking at the sample versus away from it.
    let at = CameraPose {
        position: v(8.0, 0.0, 10.0),
        look: v(-1.0, 0.0, 0.0),
    };
    let away = CameraPose {
        position: v(8.0, 0.0, 10.0),
        look: v(1.0, 0.0, 0.0),
    };
    assert_eq!(vis.pose_pairs(&at).len(), 1);
    assert!(vis.pose_pairs(&away).is_empty());
}

#[test]
fn the_model_on_a_real_scene_is_monotone_submodular_and_greedy_is_lazy() {
    let b = barn(480.0);
    let settings = ScanSettings {
        surface_samples: 300,
        orientations: 8,
        ..ScanSettings::default()
    };
    let flight = Aabb::new(b.problem.flight_region.min, v(22.0, 14.5, 30.0));
    let occ = Occupancy::build(&b.scene, &flight, 1.0, 4.0);
    let g = GroundSet::build(&flight, 6.0, settings.orientations, &occ);
    let s = sample_surface(
        &b.scene,
        &b.problem.scan_region,
        settings.surface_samples,
        3,
    );
    let rc = RayCaster::new(&b.scene);
    let vis = Visibility::new(&s, &rc, &settings);
    let on = |threads| {
        let pool = ScanSettings {
            threads,
            ..ScanSettings::default()
        }
        .thread_pool()
        .unwrap();
        pool.install(|| CoverageModel::build(&g, &vis))
    };
    let m = on(2);
    let single = on(1);
    assert_eq!(m.stored(), single.stored(), "parallel build = serial build");
    let lazy = lazy_greedy(&m);
    let naive = naive_greedy(&m);
    assert_eq!(lazy.order, naive.order);
    assert!(
        lazy.evaluations < naive.evaluations / 4,
        "lazy {} vs naive {}",
        lazy.evaluations,
        naive.evaluations
    );
    let gains: Vec<f64> = lazy.order.iter().map(|x| x.1).collect();
    assert!(
        gains.windows(2).all(|w| w[1] <= w[0] + 1e-12),
        "greedy gains never grow"
    );
    let cams: Vec<usize> = lazy.order.iter().map(|x| x.0).collect();
    for k in [1, 5, 20] {
        let (a, b) = (&cams[..k.min(cams.len())], &cams[..(2 * k).min(cams.len())]);
        for e in (0..m.cameras()).step_by(37) {
            let ga = m.value(&[a, &[e]].concat()) - m.value(a);
            let gb = m.value(&[b, &[e]].concat()) - m.value(b);
            assert!(ga >= -1e-12 && ga >= gb - 1e-12);
        }
    }
    assert!(lazy.value > 0.2 * m.max_value() && lazy.value <= m.max_value());
}

//! Spline build time for 10 / 50 / 200 keyframes (issue target: 50 keyframes < 1 ms), and
//! the full designed shot (curves, arc length, progress) for the same counts.
//!
//! `taskset -c 0 cargo bench -p planner-core --bench spline`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use planner_core::mission::Keyframe;
use planner_core::shot::ShotTrajectory;
use planner_core::spline::{EndConditions, SplineCurve};
use std::hint::black_box;

/// Keyframes on a wandering orbit, 8–14 m apart, 4 s apart.
fn keyframes(n: usize) -> Vec<Keyframe> {
    (0..n)
        .map(|i| {
            let a = i as f64 * 0.4;
            let r = 60.0 + 10.0 * (i as f64 * 0.7).sin();
            Keyframe {
                t: i as f64 * 4.0,
                look_from: Vector3::new(r * a.cos(), r * a.sin(), 30.0 + 5.0 * (a * 0.5).sin()),
                look_at: Vector3::new(0.0, 0.0, 10.0 + 2.0 * a.cos()),
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("spline_build");
    for n in [10usize, 50, 200] {
        let k = keyframes(n);
        let pts: Vec<Vector3<f64>> = k.iter().map(|k| k.look_from).collect();
        let mut knots = vec![0.0];
        for w in pts.windows(2) {
            knots.push(knots.last().unwrap() + (w[1] - w[0]).norm());
        }
        let e = EndConditions::natural(n);
        let ends = [e.clone(), e.clone(), e];
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| SplineCurve::fit(black_box(&knots), black_box(&pts), 7, &ends).unwrap())
        });
    }
    g.finish();
    let mut g = c.benchmark_group("shot_build");
    for n in [10usize, 50, 200] {
        let k = keyframes(n);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| ShotTrajectory::new(black_box(&k), &[], &[]).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

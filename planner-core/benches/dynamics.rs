//! Flatness and feasibility of a 1 000-sample analytic trajectory.
//!
//! `cargo bench -p planner-core --bench dynamics`

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use planner_core::dynamics::Dynamics;
use planner_core::feasibility::{FeasibilitySettings, check};
use planner_core::trajectory::{CameraState, Trajectory};
use planner_core::vehicle::Vehicle;
use std::f64::consts::FRAC_PI_2;
use std::hint::black_box;

/// A climbing ellipse with a wobble, looking at a moving point on the ground: every
/// derivative up to snap varies in every axis.
struct Orbit;

impl Trajectory for Orbit {
    fn duration(&self) -> f64 {
        19.98 // 1 000 samples at 0.02 s
    }

    fn state(&self, t: f64) -> CameraState {
        let t = t.clamp(0.0, self.duration());
        let d = |k: i32, a: f64, w: f64, phase: f64| {
            a * w.powi(k) * (w * t + phase + k as f64 * FRAC_PI_2).sin()
        };
        let from = std::array::from_fn(|k| {
            let k = k as i32;
            let lin = match k {
                0 => Vector3::new(0.0, 0.0, 30.0 + 0.5 * t),
                1 => Vector3::new(0.0, 0.0, 0.5),
                _ => Vector3::zeros(),
            };
            lin + Vector3::new(
                d(k, 25.0, 0.3, FRAC_PI_2) + d(k, 1.0, 1.7, 0.0),
                d(k, 15.0, 0.3, 0.0) + d(k, 0.8, 1.3, 0.4),
                d(k, 2.0, 0.6, 0.2),
            )
        });
        let at = std::array::from_fn(|k| {
            let k = k as i32;
            Vector3::new(d(k, 5.0, 0.2, 0.0), d(k, 5.0, 0.2, FRAC_PI_2), 0.0)
        });
        CameraState { t, from, at }
    }
}

fn bench(c: &mut Criterion) {
    let dynamics = Dynamics::new(&Vehicle::iris_plus()).unwrap();
    let settings = FeasibilitySettings::default();
    let report = check(&dynamics, &Orbit, &settings).unwrap();
    assert_eq!(report.samples.len(), 1000);
    c.bench_function("flatness+feasibility, 1000 samples", |b| {
        b.iter(|| {
            check(
                black_box(&dynamics),
                black_box(&Orbit),
                black_box(&settings),
            )
            .unwrap()
        })
    });
    let state = Orbit.state(7.3);
    c.bench_function("flatness, 1 sample", |b| {
        b.iter(|| dynamics.sample(black_box(&state)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

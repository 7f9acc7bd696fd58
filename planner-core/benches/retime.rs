//! Retime solve time: the four generated aggressive shots at N = 100, 200, 1 000, and all
//! Horus shots at N = 100 (one iteration = every shot once).
//!
//! `taskset -c 0 cargo bench -p planner-core --bench retime`

#[path = "../tests/horus_files/mod.rs"]
mod horus_files;
#[path = "../tests/retime_support/mod.rs"]
mod retime_support;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use planner_core::mission::{Mission, RetimeMode, VehiclePresets, parse_mission};
use planner_core::retime::{RetimeSettings, retime};
use planner_core::shot::ShotTrajectory;
use planner_core::vehicle::Vehicle;
use std::hint::black_box;
use std::time::Duration;

fn generated(c: &mut Criterion) {
    let vehicle = Vehicle::iris_plus();
    let mut group = c.benchmark_group("retime_generated");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_millis(500));
    for n in [100usize, 200, 1000] {
        let settings = RetimeSettings::default()
            .with_samples(n)
            .with_report_fastest(false);
        for shot in retime_support::aggressive() {
            group.bench_with_input(BenchmarkId::new(shot.name, n), &n, |b, _| {
                b.iter(|| {
                    retime(black_box(&shot), &vehicle, RetimeMode::Auto, &settings)
                        .unwrap()
                        .info
                        .duration_s
                })
            });
        }
    }
    group.finish();
}

fn horus(c: &mut Criterion) {
    let files = horus_files::horus_files();
    let shots: Vec<(ShotTrajectory, Vehicle)> = files
        .iter()
        .filter_map(|p| {
            match parse_mission(
                &std::fs::read_to_string(p).ok()?,
                &VehiclePresets::builtin(),
            ) {
                Ok(Mission::Shot(m)) => ShotTrajectory::from_mission(&m)
                    .ok()
                    .map(|t| (t, m.vehicle.clone())),
                _ => None,
            }
        })
        .collect();
    let settings = RetimeSettings::default().with_report_fastest(false);
    let mut group = c.benchmark_group("retime_horus");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10))
        .warm_up_time(Duration::from_millis(500));
    group.bench_function(
        BenchmarkId::new(format!("all_{}_shots", shots.len()), 100),
        |b| {
            b.iter(|| {
                shots
                    .iter()
                    .map(|(t, v)| {
                        retime(black_box(t), v, RetimeMode::Auto, &settings)
                            .unwrap()
                            .info
                            .duration_s
                    })
                    .sum::<f64>()
            })
        },
    );
    group.finish();
}

criterion_group!(benches, generated, horus);
criterion_main!(benches);

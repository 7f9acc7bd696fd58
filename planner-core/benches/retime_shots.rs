//! Retime solve time of each shot of issue 14 (`tests/retime_shots/`, the thesis vehicle) at
//! N = 100 and N = 1 000, with the settings of `flightd plan` (the fastest duration too) and
//! without the fastest duration. Every shot is its own benchmark: the targets are per shot.
//!
//! `taskset -c 0 cargo bench -p planner-core --no-default-features --bench retime_shots`

#[path = "../tests/retime_support/mod.rs"]
mod retime_support;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use planner_core::mission::RetimeMode;
use planner_core::retime::{RetimeSettings, retime};
use planner_core::shot::ShotTrajectory;
use std::hint::black_box;
use std::time::Duration;

const SHOTS: [&str; 5] = ["line", "orbit", "flypast-climb", "vertical-reveal", "dolly"];

fn shots(c: &mut Criterion) {
    let mut group = c.benchmark_group("retime_shots");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(300));
    for name in SHOTS {
        let mission = retime_support::thesis_shot(name);
        let designed = ShotTrajectory::from_mission(&mission).unwrap();
        for n in [100usize, 1000] {
            for fastest in [true, false] {
                let settings = RetimeSettings::default()
                    .with_samples(n)
                    .with_report_fastest(fastest);
                let id = format!("{name}{}", if fastest { "+fastest" } else { "" });
                group.bench_with_input(BenchmarkId::new(id, n), &n, |b, _| {
                    b.iter(|| {
                        retime(
                            black_box(&designed),
                            &mission.vehicle,
                            RetimeMode::Auto,
                            &settings,
                        )
                        .unwrap()
                        .info
                        .duration_s
                    })
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, shots);
criterion_main!(benches);

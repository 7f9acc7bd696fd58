//! Scan planning benches: the whole barn plan (scene bytes → flyable trajectory) on one core
//! at the default settings without the retime, and how the time grows with the grid size.
//! Before the benches, one plan with the retime is run and its per-stage times printed
//! (the retime of a long scan trajectory is the slow stage; run with `taskset -c 0`).

#[path = "../tests/scan_scenes/mod.rs"]
mod scan_scenes;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use planner_core::scan::{ScanSettings, Scene, SceneLimits, plan_scan};

/// The scene as an ASCII PLY upload, so the bench includes parsing.
fn ply_bytes(scene: &Scene) -> Vec<u8> {
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        3 * scene.triangles.len(),
        scene.triangles.len()
    );
    for t in &scene.triangles {
        for v in t {
            s += &format!("{} {} {}\n", v.x, v.y, v.z);
        }
    }
    for i in 0..scene.triangles.len() {
        s += &format!("3 {} {} {}\n", 3 * i, 3 * i + 1, 3 * i + 2);
    }
    s.into_bytes()
}

fn whole_plan(c: &mut Criterion) {
    let b = scan_scenes::barn(960.0);
    let bytes = ply_bytes(&b.scene);
    let with_retime = ScanSettings {
        threads: 1,
        ..ScanSettings::default()
    };
    let t = std::time::Instant::now();
    let out = plan_scan(&b.problem, &b.scene, &with_retime).unwrap();
    eprintln!(
        "barn 960 m, one core, with retime: {:.2} s; stages (ms) {:?}; flight {:?} designed {:?} s flown {:?} s, retime {:?}",
        t.elapsed().as_secs_f64(),
        out.stage_ms,
        out.flight.status,
        out.flight.designed_duration_s,
        out.flight.duration_s,
        out.flight.retime_status
    );
    let settings = ScanSettings {
        retime_trajectory: false,
        ..with_retime
    };
    let mut g = c.benchmark_group("scan");
    g.sample_size(10);
    g.bench_function("barn_960m_one_core", |bench| {
        bench.iter(|| {
            let scene = Scene::from_bytes(black_box(&bytes), &SceneLimits::default()).unwrap();
            plan_scan(&b.problem, &scene, &settings).unwrap()
        })
    });
    for spacing in [8.0, 6.0, 5.0, 4.0] {
        let mut p = b.problem.clone();
        p.grid_spacing_m = spacing;
        let out = plan_scan(&p, &b.scene, &settings).unwrap();
        eprintln!("spacing {spacing} m: stages (ms) {:?}", out.stage_ms);
        g.bench_function(format!("barn_960m_spacing_{spacing}m_one_core"), |bench| {
            bench.iter(|| plan_scan(&p, &b.scene, &settings).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, whole_plan);
criterion_main!(benches);

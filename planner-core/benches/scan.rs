//! Scan planning benches: the whole barn plan (scene bytes → path with images) on one core
//! at the default settings, and how the time grows with the grid size.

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
    let settings = ScanSettings {
        threads: 1,
        ..ScanSettings::default()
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
        g.bench_function(format!("barn_960m_spacing_{spacing}m_one_core"), |bench| {
            bench.iter(|| plan_scan(&p, &b.scene, &settings).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, whole_plan);
criterion_main!(benches);

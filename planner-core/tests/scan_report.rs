//! The scan plan report (`docs/plan-report.md`, "Scan missions"), read as JSON the way an
//! operator's tool reads it: a scan whose `scan_region` reaches 1 m below the ground and
//! 3 m below the airspace floor plans, flies above the floor and covers the ground; its
//! path passes through its images at their times; its per-sample coverage adds up to its
//! summary figure; and an independent implementation of the coverage model, written here
//! from the document (not calling the planner), re-scores its images within 0.5 %.

mod scan_scenes;

use std::sync::OnceLock;

use nalgebra::Vector3;
use planner_core::mission::{VehiclePresets, parse_mission};
use planner_core::planning::{MissionPlan, PlanOptions, PlanRequest, plan};
use planner_core::scan::Scene;
use scan_scenes::{Tri, cuboid, quad, v};
use serde_json::Value;

/// Airspace floor of the mission (the default), m.
const FLOOR_M: f64 = 2.0;
/// Safety margin of the mission, m (above the floor: the ground keeps the camera higher).
const MARGIN_M: f64 = 3.0;

/// A 6 m box on a 40 m ground square (both with outward, upward normals).
fn triangles() -> Vec<Tri> {
    let mut t = Vec::new();
    quad(
        &mut t,
        v(-20.0, -20.0, 0.0),
        v(20.0, -20.0, 0.0),
        v(20.0, 20.0, 0.0),
        v(-20.0, 20.0, 0.0),
    );
    cuboid(&mut t, v(-3.0, -3.0, 0.0), v(3.0, 3.0, 6.0), false);
    t
}

/// The scan: the region to cover starts 1 m below the ground, the flight region at the
/// ground (raised to the 2 m airspace floor by the planner).
const MISSION: &str = r#"{
  "format": "flightd/mission@1", "kind": "scan", "name": "ground",
  "scene": "box-on-ground",
  "scan_region": {"min": [-8, -8, -1], "max": [8, 8, 8]},
  "flight_region": {"min": [-12, -12, 0], "max": [12, 12, 16]},
  "grid_spacing_m": 4.0, "budget": {"distance_m": 140}, "speed_mps": 2.0,
  "image_interval_m": 3.5, "root": [-12, -12, 16], "safety_margin_m": 3.0
}"#;

/// The report of the scan with `--samples`, planned once for every test here.
fn report() -> &'static Value {
    static REPORT: OnceLock<Value> = OnceLock::new();
    REPORT.get_or_init(|| {
        let mission = parse_mission(MISSION, &VehiclePresets::builtin()).unwrap();
        let request = PlanRequest {
            mission,
            scene: Some(Scene::from_triangles(triangles()).unwrap()),
            options: PlanOptions {
                samples: true,
                ..PlanOptions::default()
            },
        };
        let MissionPlan::Scan(r) = plan(&request, &mut |_| {}).unwrap() else {
            panic!("a scan")
        };
        serde_json::to_value(&r).unwrap()
    })
}

fn vec3(v: &Value) -> Vector3<f64> {
    let a = v.as_array().expect("[x, y, z]");
    Vector3::new(
        a[0].as_f64().unwrap(),
        a[1].as_f64().unwrap(),
        a[2].as_f64().unwrap(),
    )
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("a number, got {v}"))
}

fn arr(v: &Value) -> &Vec<Value> {
    v.as_array().unwrap_or_else(|| panic!("an array, got {v}"))
}

#[test]
fn a_scan_region_below_the_floor_plans_flies_above_it_and_covers_the_ground() {
    let r = report();
    let p = &r["report"]["plan"];
    assert_ne!(p["status"], "nothing_visible");
    assert_eq!(p["path"]["source"], "trajectory", "{}", p["flight"]);
    assert_eq!(r["airspace"]["feasible"], true, "{}", r["airspace"]);
    // No pose below the floor, and the ground kept at the margin: every keyframe, image,
    // grid node and trajectory sample (the free-space check allows 0.1 m between samples).
    let lowest = MARGIN_M.max(FLOOR_M) - 0.1;
    let mut poses = 0;
    for (what, list) in [
        ("keyframe", &p["path"]["keyframes"]),
        ("image", &p["images"]),
        ("grid node", &p["grid_nodes"]),
        ("trajectory sample", &p["path"]["samples"]),
    ] {
        assert!(!arr(list).is_empty(), "no {what}");
        for x in arr(list) {
            let z = vec3(&x["p"]).z;
            assert!(z >= lowest, "{what} at z = {z} m: {x}");
            poses += 1;
        }
    }
    assert!(poses > 100, "{poses} poses checked");
    // The ground is sampled (normal up, at z = 0, outside the box) and covered.
    let ground: Vec<&Value> = arr(&p["surface_samples"])
        .iter()
        .filter(|s| {
            let (q, n) = (vec3(&s["p"]), vec3(&s["normal"]));
            q.z.abs() < 1e-9 && n.z > 0.999 && (q.x.abs() > 3.0 || q.y.abs() > 3.0)
        })
        .collect();
    assert!(ground.len() > 200, "{} ground samples", ground.len());
    let covered = ground.iter().filter(|s| f(&s["coverage_sr"]) > 0.0).count();
    assert!(
        covered * 2 > ground.len(),
        "{covered} of {} ground samples covered",
        ground.len()
    );
    let ground_sr: f64 = ground.iter().map(|s| f(&s["coverage_sr"])).sum();
    assert!(
        ground_sr > 0.05 * f(&p["coverage_of_images"]),
        "{ground_sr} sr"
    );
}

/// The position of the sampled trajectory at `t` (s), linear between its samples.
fn trajectory_at(samples: &[Value], t: f64) -> Vector3<f64> {
    let k = samples.partition_point(|s| f(&s["t_s"]) <= t);
    let (a, b) = (
        &samples[k.saturating_sub(1)],
        &samples[k.min(samples.len() - 1)],
    );
    let (ta, tb) = (f(&a["t_s"]), f(&b["t_s"]));
    let u = if tb > ta { (t - ta) / (tb - ta) } else { 0.0 };
    vec3(&a["p"]) * (1.0 - u) + vec3(&b["p"]) * u
}

#[test]
fn the_path_passes_through_the_images_and_keyframes_at_their_times() {
    let p = &report()["report"]["plan"];
    let samples = arr(&p["path"]["samples"]);
    let duration = f(&p["flight"]["duration_s"]);
    assert_eq!(f(&samples[0]["t_s"]), 0.0);
    assert!((f(&samples[samples.len() - 1]["t_s"]) - duration).abs() < 1e-9);
    let step = f(&samples[1]["t_s"]);
    assert!((step - 0.1).abs() < 0.01, "0.1 s step, got {step}");
    let images = arr(&p["images"]);
    assert_eq!(
        images.len() as u64,
        p["flight"]["triggers"].as_u64().unwrap()
    );
    // 2 m/s, 0.1 s between samples: a chord is within millimetres of the curve.
    for (what, list) in [
        ("image", images),
        ("keyframe", arr(&p["path"]["keyframes"])),
    ] {
        let mut last_t = -1.0;
        for x in list {
            let t = f(&x["t_s"]);
            assert!(t >= last_t && t <= duration + 1e-9, "{what} times increase");
            last_t = t;
            let off = (trajectory_at(samples, t) - vec3(&x["p"])).norm();
            assert!(off < 0.02, "{what} {x} is {off} m off the path");
            let look = vec3(&x["look"]);
            assert!((look.norm() - 1.0).abs() < 1e-9, "unit look");
        }
    }
    for img in images {
        let look = vec3(&img["look"]);
        let pitch = look.z.atan2(look.x.hypot(look.y)).to_degrees();
        assert!((pitch - f(&img["gimbal_pitch_deg"])).abs() < 1e-9);
    }
}

#[test]
fn per_sample_coverage_adds_up_to_the_summary_figure() {
    let p = &report()["report"]["plan"];
    let total = f(&p["coverage_of_images"]);
    let max = f(&p["coverage_model"]["sample_max_sr"]);
    let samples = arr(&p["surface_samples"]);
    let by_sample: f64 = samples.iter().map(|s| f(&s["coverage_sr"])).sum();
    let by_image: f64 = arr(&p["images"]).iter().map(|i| f(&i["gain_sr"])).sum();
    assert!(total > 0.0);
    assert!(
        (by_sample - total).abs() <= 1e-9 * total,
        "{by_sample} vs {total}"
    );
    assert!(
        (by_image - total).abs() <= 1e-9 * total,
        "{by_image} vs {total}"
    );
    for s in samples {
        let c = f(&s["coverage_sr"]);
        assert!((0.0..=max * (1.0 + 1e-12)).contains(&c), "{c} of {max} sr");
    }
    assert!(
        (f(&p["coverage_max"]) - max * samples.len() as f64).abs() <= 1e-9 * f(&p["coverage_max"])
    );
}

// ---------------------------------------------------------------------------------------
// An independent coverage model, from `docs/plan-report.md` ("The coverage model").

/// Whether the open segment a → b crosses a triangle (Möller–Trumbore), ignoring hits
/// within 1 mm of either end.
fn blocked(tris: &[Tri], a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    let d = b - a;
    let len = d.norm();
    let dir = d / len;
    tris.iter().any(|t| {
        let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
        let h = dir.cross(&e2);
        let det = e1.dot(&h);
        if det.abs() < 1e-12 {
            return false;
        }
        let s = a - t[0];
        let u = s.dot(&h) / det;
        let q = s.cross(&e1);
        let w = dir.dot(&q) / det;
        let dist = e2.dot(&q) / det;
        (0.0..=1.0).contains(&u) && w >= 0.0 && u + w <= 1.0 && dist > 1e-3 && dist < len - 1e-3
    })
}

/// Coverage (sr) of the images `poses` (position, unit look) of the samples, per the
/// document: K golden-spiral directions in each sample's tangent frame, covered by a camera
/// that sees the sample in its frustum, unoccluded, within the disk radius at its distance.
fn rescore(
    model: &Value,
    samples: &[(Vector3<f64>, Vector3<f64>)],
    poses: &[(Vector3<f64>, Vector3<f64>)],
    tris: &[Tri],
) -> f64 {
    let k = model["hemisphere_directions"].as_u64().unwrap() as usize;
    let theta_max = f(&model["theta_max_deg"]).to_radians();
    let (t0, t_half) = (f(&model["t0_m"]), f(&model["t_half_m"]));
    let tan_h = (f(&model["fov_horizontal_deg"]).to_radians() / 2.0).tan();
    let tan_v = (f(&model["fov_vertical_deg"]).to_radians() / 2.0).tan();
    let offset = f(&model["ray_offset_m"]);
    let golden = std::f64::consts::PI * (3.0 - 5.0_f64.sqrt());
    let dirs: Vec<(Vector3<f64>, f64)> = (0..k)
        .map(|i| {
            let z = 1.0 - (i as f64 + 0.5) / k as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            (
                Vector3::new(r * phi.cos(), r * phi.sin(), z),
                z * 2.0 * std::f64::consts::PI / k as f64,
            )
        })
        .collect();
    let mut total = 0.0;
    for (x, n) in samples {
        let a = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let t1 = n.cross(&a).normalize();
        let t2 = n.cross(&t1);
        let mut covered = vec![false; k];
        for (c, look) in poses {
            let d = c - x;
            let dist = d.norm();
            if d.dot(n) <= 0.0 {
                continue;
            }
            // Frustum: image right horizontal (east when looking straight down).
            let r = look.cross(&Vector3::z());
            let right = if r.norm() < 1e-6 {
                Vector3::x()
            } else {
                r.normalize()
            };
            let up = right.cross(look);
            let q = x - c;
            let depth = q.dot(look);
            if !(depth > 0.0
                && q.dot(&right).abs() <= depth * tan_h
                && q.dot(&up).abs() <= depth * tan_v)
            {
                continue;
            }
            let theta = theta_max * (-(dist - t0).max(0.0) / t_half).exp2();
            let u = d / dist;
            let local = Vector3::new(u.dot(&t1), u.dot(&t2), u.dot(n));
            let hits: Vec<usize> = (0..k)
                .filter(|&i| dirs[i].0.dot(&local) >= theta.cos())
                .collect();
            if hits.is_empty() || blocked(tris, &(x + n * offset), c) {
                continue;
            }
            for i in hits {
                covered[i] = true;
            }
        }
        total += (0..k)
            .filter(|&i| covered[i])
            .map(|i| dirs[i].1)
            .sum::<f64>();
    }
    total
}

#[test]
fn an_independent_coverage_model_rescores_the_images_within_half_a_percent() {
    let p = &report()["report"]["plan"];
    let samples: Vec<(Vector3<f64>, Vector3<f64>)> = arr(&p["surface_samples"])
        .iter()
        .map(|s| (vec3(&s["p"]), vec3(&s["normal"])))
        .collect();
    let poses: Vec<(Vector3<f64>, Vector3<f64>)> = arr(&p["images"])
        .iter()
        .map(|i| (vec3(&i["p"]), vec3(&i["look"])))
        .collect();
    let ours = rescore(&p["coverage_model"], &samples, &poses, &triangles());
    let reported = f(&p["coverage_of_images"]);
    assert!(
        (ours - reported).abs() <= 0.005 * reported,
        "re-scored {ours} sr, reported {reported} sr"
    );
}

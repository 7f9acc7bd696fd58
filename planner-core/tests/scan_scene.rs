//! Scene loading, BVH, occupancy, ground set and surface samples.

mod scan_scenes;

use nalgebra::Vector3;
use planner_core::scan::Aabb;
use planner_core::scan::bvh::RayCaster;
use planner_core::scan::ground_set::{GroundSet, axis_grid, downward_hemisphere};
use planner_core::scan::occupancy::{FACE_TOLERANCE_M, Occupancy, Voxel};
use planner_core::scan::scene::{Scene, SceneError, SceneLimits};
use planner_core::scan::surface_samples::sample_surface;
use scan_scenes::{barn, cuboid, quad, v};

/// A unit-ish cube as vertices + quads, plus one degenerate face (repeated vertex).
fn cube_mesh() -> (Vec<[f64; 3]>, Vec<Vec<u32>>) {
    let verts = vec![
        [0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [2.0, 2.0, 0.0],
        [0.0, 2.0, 0.0],
        [0.0, 0.0, 2.0],
        [2.0, 0.0, 2.0],
        [2.0, 2.0, 2.0],
        [0.0, 2.0, 2.0],
    ];
    let faces = vec![
        vec![0, 3, 2, 1],
        vec![4, 5, 6, 7],
        vec![0, 1, 5, 4],
        vec![2, 3, 7, 6],
        vec![1, 2, 6, 5],
        vec![3, 0, 4, 7],
        vec![0, 0, 1],
    ];
    (verts, faces)
}

fn ply_ascii(verts: &[[f64; 3]], faces: &[Vec<u32>]) -> Vec<u8> {
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        verts.len(),
        faces.len()
    );
    for p in verts {
        s += &format!("{} {} {}\n", p[0], p[1], p[2]);
    }
    for f in faces {
        s += &format!(
            "{} {}\n",
            f.len(),
            f.iter()
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    s.into_bytes()
}

fn ply_binary_le(verts: &[[f64; 3]], faces: &[Vec<u32>]) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        verts.len(),
        faces.len()
    )
    .into_bytes();
    for p in verts {
        for c in p {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    for f in faces {
        b.push(f.len() as u8);
        for i in f {
            b.extend_from_slice(&i.to_le_bytes());
        }
    }
    b
}

fn obj(verts: &[[f64; 3]], faces: &[Vec<u32>]) -> Vec<u8> {
    let mut s = String::from("# cube\no cube\n");
    for p in verts {
        s += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    for f in faces {
        s += &format!(
            "f {}\n",
            f.iter()
                .map(|i| (i + 1).to_string())
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    s.into_bytes()
}

fn check_cube(scene: &Scene) {
    // 6 quads → 12 triangles; the face with a repeated vertex is dropped and counted.
    assert_eq!(scene.triangles.len(), 12);
    assert_eq!(scene.dropped_degenerate, 1);
    assert!((scene.area_m2() - 24.0).abs() < 1e-9);
    assert_eq!(scene.bounds, Aabb::new(Vector3::zeros(), v(2.0, 2.0, 2.0)));
}

#[test]
fn loads_ply_ascii_binary_and_obj_alike() {
    let (verts, faces) = cube_mesh();
    let limits = SceneLimits::default();
    check_cube(&Scene::from_bytes(&ply_ascii(&verts, &faces), &limits).unwrap());
    check_cube(&Scene::from_bytes(&ply_binary_le(&verts, &faces), &limits).unwrap());
    // tobj drops the degenerate face itself or hands it through; either way 12 remain.
    let s = Scene::from_bytes(&obj(&verts, &faces), &limits).unwrap();
    assert_eq!(s.triangles.len(), 12);
    assert!((s.area_m2() - 24.0).abs() < 1e-5);
}

#[test]
fn refuses_bad_scene_data_with_clear_errors() {
    let (mut verts, faces) = cube_mesh();
    let limits = SceneLimits::default();
    let big = SceneLimits {
        max_bytes: 100,
        ..limits
    };
    assert!(matches!(
        Scene::from_bytes(&ply_ascii(&verts, &faces), &big),
        Err(SceneError::TooLarge { limit: 100, .. })
    ));
    let few = SceneLimits {
        max_triangles: 5,
        ..limits
    };
    assert!(matches!(
        Scene::from_bytes(&ply_ascii(&verts, &faces), &few),
        Err(SceneError::TooManyTriangles { limit: 5, .. })
    ));
    let mut bad_faces = faces.clone();
    bad_faces.push(vec![0, 1, 99]);
    let e = Scene::from_bytes(&ply_ascii(&verts, &bad_faces), &limits).unwrap_err();
    assert!(
        matches!(
            e,
            SceneError::BadIndex {
                index: 99,
                vertices: 8,
                ..
            }
        ),
        "{e}"
    );
    verts[3][1] = f64::NAN;
    let e = Scene::from_bytes(&ply_binary_le(&verts, &faces), &limits).unwrap_err();
    assert!(matches!(e, SceneError::NonFinite { index: 3, .. }), "{e}");
    assert!(matches!(
        Scene::from_bytes(b"ply\nformat ascii 1.0\nend_header\n", &limits),
        Err(SceneError::MissingPly { .. })
    ));
    let flat = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
    assert!(matches!(
        Scene::from_bytes(&ply_ascii(&flat, &[vec![0, 1, 2]]), &limits),
        Err(SceneError::Empty { dropped: 1 })
    ));
}

#[test]
fn ray_casts_hit_the_cube() {
    let mut t = Vec::new();
    cuboid(&mut t, v(0.0, 0.0, 0.0), v(2.0, 2.0, 2.0), true);
    let scene = Scene::from_triangles(t).unwrap();
    let rc = RayCaster::new(&scene);
    assert!(!rc.visible(&v(-5.0, 1.0, 1.0), &v(5.0, 1.0, 1.0)));
    assert!(rc.visible(&v(-5.0, 1.0, 3.0), &v(5.0, 1.0, 3.0)));
    let d = rc
        .first_hit(&v(-5.0, 1.0, 1.0), &v(1.0, 0.0, 0.0), 100.0)
        .unwrap();
    assert!((d - 5.0).abs() < 1e-4, "{d}");
    assert!(
        rc.first_hit(&v(-5.0, 1.0, 1.0), &v(-1.0, 0.0, 0.0), 100.0)
            .is_none()
    );
}

#[test]
fn occupancy_fills_enclosed_space_dilates_and_keeps_the_ceiling_free() {
    let mut t = Vec::new();
    cuboid(&mut t, v(-5.0, -5.0, 0.0), v(5.0, 5.0, 10.0), true);
    let scene = Scene::from_triangles(t).unwrap();
    let region = Aabb::new(v(-20.0, -20.0, 0.0), v(20.0, 20.0, 30.0));
    let occ = Occupancy::build(&scene, &region, 1.0, 3.0);
    assert_eq!(
        occ.voxel(&v(0.0, 0.0, 5.0)),
        Some(Voxel::Solid),
        "inside the closed box"
    );
    assert_eq!(
        occ.voxel(&v(6.5, 0.5, 5.5)),
        Some(Voxel::Margin),
        "1.5 m from the wall"
    );
    assert!(occ.is_free(&v(9.5, 0.5, 5.5)), "4.5 m from the wall");
    assert!(occ.is_free(&v(0.5, 0.5, 29.9)), "ceiling");
    assert!(!occ.is_free(&v(0.0, 0.0, 31.0)), "outside the region");
    assert!(!occ.segment_free(&v(-10.0, 0.5, 5.5), &v(10.0, 0.5, 5.5)));
    assert!(occ.segment_free(&v(-10.0, 0.5, 15.5), &v(10.0, 0.5, 15.5)));
    // The margin holds for every free point, not only for voxel centres: distance to the
    // box [-5, 5]² × [0, 10] on a 0.1 m lattice around it.
    let dist = |p: Vector3<f64>| {
        let lo = v(-5.0, -5.0, 0.0);
        let hi = v(5.0, 5.0, 10.0);
        (p - p.sup(&lo).inf(&hi)).norm()
    };
    let mut free = 0;
    for i in 0..=240 {
        for k in 0..=160 {
            let p = v(-12.0 + 0.1 * i as f64, 0.37, 0.05 + 0.1 * k as f64);
            if occ.is_free(&p) {
                free += 1;
                assert!(
                    dist(p) >= 3.0 - 1e-9,
                    "{p:?} is free {} m from the box",
                    dist(p)
                );
            }
        }
    }
    assert!(free > 0, "the lattice reaches free space");
    // The face between the last margin voxel and the first free one along +x belongs to
    // both: for a trajectory's samples, round-off or a spline's wander below it does not
    // make a point unfree, a centimetre does; candidate positions stay strict.
    let face = (6..15)
        .map(|x| x as f64)
        .find(|&x| occ.voxel(&v(x + 0.5, 0.5, 5.5)) == Some(Voxel::Free))
        .expect("free space beside the box");
    for below in [1e-12, 1e-5] {
        let p = v(face - below, 0.5, 5.5);
        assert_eq!(occ.voxel(&p), Some(Voxel::Margin));
        assert!(!occ.is_free(&p));
        assert!(occ.is_free_within_tolerance(&p), "{below} m below the face");
        assert!(dist(p) >= 3.0 - FACE_TOLERANCE_M);
    }
    assert!(
        !occ.is_free_within_tolerance(&v(face - 1e-2, 0.5, 5.5)),
        "inside the margin voxel"
    );
    assert!(dist(v(face, 0.5, 5.5)) >= 3.0);
}

/// The scan region may reach past the flight region: the scene outside it (here the ground
/// 2 m below the airspace floor) keeps the camera at the margin, and the inside of a mesh
/// open below the floor is still enclosed (the flood fill does not go round through the
/// space below the floor).
#[test]
fn the_scene_below_the_flight_region_keeps_its_margin_and_open_meshes_stay_enclosed() {
    let mut t = Vec::new();
    quad(
        &mut t,
        v(-30.0, -30.0, 0.0),
        v(30.0, -30.0, 0.0),
        v(30.0, 30.0, 0.0),
        v(-30.0, 30.0, 0.0),
    );
    let ground = Scene::from_triangles(t).unwrap();
    let region = Aabb::new(v(-10.0, -10.0, 2.0), v(10.0, 10.0, 20.0));
    let occ = Occupancy::build(&ground, &region, 1.0, 3.0);
    assert!(!occ.is_free(&v(0.5, 0.5, 2.5)), "2.5 m above the ground");
    assert!(occ.is_free(&v(0.5, 0.5, 4.5)), "4.5 m above the ground");
    let mut free = 0;
    for i in 0..=200 {
        for k in 0..=180 {
            let p = v(-10.0 + 0.1 * i as f64, 0.37, 2.0 + 0.1 * k as f64);
            if occ.is_free(&p) {
                free += 1;
                assert!(p.z >= 3.0, "{p:?} is free {} m above the ground", p.z);
            }
        }
    }
    assert!(free > 0);
    // A box from the ground up, without a bottom face and without a ground: its inside
    // from the floor up is enclosed, beside it is free.
    let mut t = Vec::new();
    cuboid(&mut t, v(-5.0, -5.0, 0.0), v(5.0, 5.0, 10.0), false);
    let open = Scene::from_triangles(t).unwrap();
    let region = Aabb::new(v(-20.0, -20.0, 2.0), v(20.0, 20.0, 30.0));
    let occ = Occupancy::build(&open, &region, 1.0, 2.0);
    assert_eq!(occ.voxel(&v(0.5, 0.5, 3.5)), Some(Voxel::Solid), "inside");
    assert!(occ.is_free(&v(9.5, 0.5, 3.5)), "beside the box");
}

#[test]
fn ground_set_aligns_with_the_borders_and_prunes_to_free_space() {
    // §4.6.1: spacing adjusted per axis so the grid meets both borders.
    assert_eq!(axis_grid(44.0, 4.0), (12, 4.0));
    let (n, s) = axis_grid(29.0, 4.0);
    assert_eq!(n, 8);
    assert!((s * 7.0 - 29.0).abs() < 1e-12);
    let b = barn(480.0);
    let occ = Occupancy::build(
        &b.scene,
        &b.problem.flight_region,
        1.0,
        b.problem.safety_margin_m,
    );
    let g = GroundSet::build(&b.problem.flight_region, b.problem.grid_spacing_m, 50, &occ);
    assert_eq!(g.dims, [12, 8, 16]);
    assert!(
        g.nodes.len() > 1000 && g.nodes.len() < 12 * 8 * 16,
        "{} nodes",
        g.nodes.len()
    );
    assert!(g.nodes.iter().all(|p| occ.is_free(p)));
    assert!(
        g.nodes.contains(&b.problem.root),
        "the root corner is a grid node"
    );
    let dirs = downward_hemisphere(50);
    assert!(
        dirs.iter()
            .all(|d| (d.norm() - 1.0).abs() < 1e-12 && d.z < 0.0)
    );
    // Uniform: the mean of uniform hemisphere directions is (0, 0, -1/2).
    let mean: Vector3<f64> = dirs.iter().sum::<Vector3<f64>>() / 50.0;
    assert!((mean - v(0.0, 0.0, -0.5)).norm() < 0.05, "{mean}");
}

#[test]
fn surface_samples_are_even_inside_the_region() {
    let b = barn(480.0);
    let s = sample_surface(&b.scene, &b.problem.scan_region, 2000, 7);
    assert!(s.len() >= 1500 && s.len() <= 2000, "{} samples", s.len());
    assert!(s.points.iter().all(|p| b.problem.scan_region.contains(p)));
    assert!(s.normals.iter().all(|n| (n.norm() - 1.0).abs() < 1e-9));
    // Poisson-disk: no two samples closer than the radius.
    for i in 0..s.len() {
        for j in i + 1..s.len() {
            assert!((s.points[i] - s.points[j]).norm() >= s.radius_m * 0.999);
        }
    }
    // Evenly spread: the fraction on the roof planes matches their share of the area.
    let roof = s
        .points
        .iter()
        .filter(|p| p.z > 6.01 && p.x.abs() < 15.0)
        .count() as f64
        / s.len() as f64;
    let roof_area = 2.0 * 30.0 * (10.0_f64 * 10.0 + 4.0 * 4.0).sqrt();
    let total = b
        .scene
        .triangles
        .iter()
        .map(planner_core::scan::scene::triangle_area)
        .sum::<f64>()
        - (44.0 * 29.0 - 34.0 * 24.0);
    let share = roof_area / total;
    assert!(
        (roof - share).abs() < 0.05,
        "roof share {roof} vs area share {share}"
    );
}

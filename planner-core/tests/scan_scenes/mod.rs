//! Procedural test scenes for the scan planner (generated in code; no binary files).
//!
//! Regions and spacings follow the scenes of Table 4.2 where the issue gives them (barn
//! 30×20×10 m with a gabled roof; Grass Lands extents 78×45×71 m); the others are sized
//! alike.
#![allow(dead_code)]

/// The vehicle's limits on a trajectory by finite differences of its positions.
pub mod by_differences;

use nalgebra::Vector3;
use planner_core::scan::{Aabb, ScanProblem, Scene};

pub type Tri = [Vector3<f64>; 3];

pub fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// Two triangles of the quad a-b-c-d (counter-clockwise seen from outside).
pub fn quad(
    out: &mut Vec<Tri>,
    a: Vector3<f64>,
    b: Vector3<f64>,
    c: Vector3<f64>,
    d: Vector3<f64>,
) {
    out.push([a, b, c]);
    out.push([a, c, d]);
}

/// A closed box with outward normals (no bottom face when `bottom` is false).
pub fn cuboid(out: &mut Vec<Tri>, min: Vector3<f64>, max: Vector3<f64>, bottom: bool) {
    let (x0, y0, z0, x1, y1, z1) = (min.x, min.y, min.z, max.x, max.y, max.z);
    quad(
        out,
        v(x0, y0, z1),
        v(x1, y0, z1),
        v(x1, y1, z1),
        v(x0, y1, z1),
    ); // top
    if bottom {
        quad(
            out,
            v(x0, y0, z0),
            v(x0, y1, z0),
            v(x1, y1, z0),
            v(x1, y0, z0),
        );
    }
    quad(
        out,
        v(x0, y0, z0),
        v(x1, y0, z0),
        v(x1, y0, z1),
        v(x0, y0, z1),
    ); // -y
    quad(
        out,
        v(x1, y1, z0),
        v(x0, y1, z0),
        v(x0, y1, z1),
        v(x1, y1, z1),
    ); // +y
    quad(
        out,
        v(x0, y1, z0),
        v(x0, y0, z0),
        v(x0, y0, z1),
        v(x0, y1, z1),
    ); // -x
    quad(
        out,
        v(x1, y0, z0),
        v(x1, y1, z0),
        v(x1, y1, z1),
        v(x1, y0, z1),
    ); // +x
}

/// Ground quad over `region`'s footprint at z = 0, normal up.
pub fn ground(out: &mut Vec<Tri>, min: Vector3<f64>, max: Vector3<f64>) {
    quad(
        out,
        v(min.x, min.y, 0.0),
        v(max.x, min.y, 0.0),
        v(max.x, max.y, 0.0),
        v(min.x, max.y, 0.0),
    );
}

/// A gabled building: walls up to `eave` m, ridge along x at `ridge` m.
pub fn gabled(out: &mut Vec<Tri>, c: Vector3<f64>, lx: f64, ly: f64, eave: f64, ridge: f64) {
    let (x0, x1, y0, y1) = (
        c.x - lx / 2.0,
        c.x + lx / 2.0,
        c.y - ly / 2.0,
        c.y + ly / 2.0,
    );
    let z = c.z;
    quad(
        out,
        v(x0, y0, z),
        v(x1, y0, z),
        v(x1, y0, z + eave),
        v(x0, y0, z + eave),
    );
    quad(
        out,
        v(x1, y1, z),
        v(x0, y1, z),
        v(x0, y1, z + eave),
        v(x1, y1, z + eave),
    );
    quad(
        out,
        v(x0, y1, z),
        v(x0, y0, z),
        v(x0, y0, z + eave),
        v(x0, y1, z + eave),
    );
    quad(
        out,
        v(x1, y0, z),
        v(x1, y1, z),
        v(x1, y1, z + eave),
        v(x1, y0, z + eave),
    );
    let ym = c.y;
    // Gable triangles.
    out.push([
        v(x0, y1, z + eave),
        v(x0, y0, z + eave),
        v(x0, ym, z + ridge),
    ]);
    out.push([
        v(x1, y0, z + eave),
        v(x1, y1, z + eave),
        v(x1, ym, z + ridge),
    ]);
    // Roof planes.
    quad(
        out,
        v(x0, y0, z + eave),
        v(x1, y0, z + eave),
        v(x1, ym, z + ridge),
        v(x0, ym, z + ridge),
    );
    quad(
        out,
        v(x1, y1, z + eave),
        v(x0, y1, z + eave),
        v(x0, ym, z + ridge),
        v(x1, ym, z + ridge),
    );
}

/// A closed vertical cylinder (n sides) from z0 to z1.
pub fn cylinder(out: &mut Vec<Tri>, c: Vector3<f64>, r: f64, z0: f64, z1: f64, n: usize) {
    let p = |i: usize, z: f64| {
        let a = std::f64::consts::TAU * (i % n) as f64 / n as f64;
        v(c.x + r * a.cos(), c.y + r * a.sin(), z)
    };
    for i in 0..n {
        quad(out, p(i, z0), p(i + 1, z0), p(i + 1, z1), p(i, z1));
        out.push([v(c.x, c.y, z1), p(i, z1), p(i + 1, z1)]);
    }
}

/// A cone (n sides) from radius r at z0 to a tip at z1.
pub fn cone(out: &mut Vec<Tri>, c: Vector3<f64>, r: f64, z0: f64, z1: f64, n: usize) {
    let p = |i: usize| {
        let a = std::f64::consts::TAU * (i % n) as f64 / n as f64;
        v(c.x + r * a.cos(), c.y + r * a.sin(), z0)
    };
    for i in 0..n {
        out.push([p(i), p(i + 1), v(c.x, c.y, z1)]);
        out.push([v(c.x, c.y, z0), p(i + 1), p(i)]);
    }
}

pub struct TestScene {
    pub name: &'static str,
    pub scene: Scene,
    pub problem: ScanProblem,
}

fn problem(scan: Aabb, flight: Aabb, spacing: f64, budget: f64) -> ScanProblem {
    ScanProblem {
        scan_region: scan,
        flight_region: flight,
        grid_spacing_m: spacing,
        budget_m: budget,
        speed_mps: 2.0,
        image_interval_m: 3.5,
        root: v(flight.min.x, flight.min.y, flight.max.z),
        safety_margin_m: 4.0,
        vehicle: planner_core::vehicle::Vehicle::iris_plus(),
    }
}

/// The barn of the mission-format example: 30×20 m, eaves 6 m, ridge 10 m.
pub fn barn(budget: f64) -> TestScene {
    let flight = Aabb::new(v(-22.0, -14.5, 0.0), v(22.0, 14.5, 58.0));
    let mut t = Vec::new();
    ground(&mut t, flight.min, flight.max);
    gabled(&mut t, v(0.0, 0.0, 0.0), 30.0, 20.0, 6.0, 10.0);
    TestScene {
        name: "barn",
        scene: Scene::from_triangles(t).expect("barn mesh"),
        problem: problem(
            Aabb::new(v(-17.0, -12.0, 0.0), v(17.0, 12.0, 28.0)),
            flight,
            4.0,
            budget,
        ),
    }
}

/// An L-shaped office block (arms 12 m wide, 30 m long, 12 m high) with a 4 m upper-floor
/// overhang (z 8–12 m) along the inner side of one arm.
pub fn office(budget: f64) -> TestScene {
    let flight = Aabb::new(v(-24.0, -24.0, 0.0), v(24.0, 24.0, 40.0));
    let mut t = Vec::new();
    ground(&mut t, flight.min, flight.max);
    cuboid(&mut t, v(-15.0, -15.0, 0.0), v(15.0, -3.0, 12.0), false);
    cuboid(&mut t, v(-15.0, -3.0, 0.0), v(-3.0, 15.0, 12.0), false);
    cuboid(&mut t, v(-3.0, -3.0, 8.0), v(1.0, 15.0, 12.0), true);
    TestScene {
        name: "office",
        scene: Scene::from_triangles(t).expect("office mesh"),
        problem: problem(
            Aabb::new(v(-19.0, -19.0, 0.0), v(19.0, 19.0, 24.0)),
            flight,
            4.5,
            budget,
        ),
    }
}

/// An industrial site: three tanks (r 4 m, 9 m high), a 25 m chimney (r 1.5 m) and a shed.
pub fn industrial(budget: f64) -> TestScene {
    let flight = Aabb::new(v(-28.0, -22.0, 0.0), v(28.0, 22.0, 45.0));
    let mut t = Vec::new();
    ground(&mut t, flight.min, flight.max);
    for x in [-14.0, -4.0, 6.0] {
        cylinder(&mut t, v(x, 8.0, 0.0), 4.0, 0.0, 9.0, 24);
    }
    cylinder(&mut t, v(14.0, 9.0, 0.0), 1.5, 0.0, 25.0, 16);
    cuboid(&mut t, v(-16.0, -14.0, 0.0), v(10.0, -2.0, 7.0), false);
    TestScene {
        name: "industrial",
        scene: Scene::from_triangles(t).expect("industrial mesh"),
        problem: problem(
            Aabb::new(v(-22.0, -17.0, 0.0), v(22.0, 17.0, 30.0)),
            flight,
            4.5,
            budget,
        ),
    }
}

/// A Grass Lands-size scene (78×45×71 m): a house and a row of trees.
pub fn grass_lands(budget: f64) -> TestScene {
    let flight = Aabb::new(v(-39.0, -22.5, 0.0), v(39.0, 22.5, 71.0));
    let mut t = Vec::new();
    ground(&mut t, flight.min, flight.max);
    gabled(&mut t, v(-8.0, 0.0, 0.0), 14.0, 9.0, 5.0, 8.0);
    for (i, x) in [-30.0, -22.0, 6.0, 14.0, 22.0, 30.0].iter().enumerate() {
        let y = if i % 2 == 0 { 10.0 } else { -10.0 };
        cylinder(&mut t, v(*x, y, 0.0), 0.5, 0.0, 4.0, 8);
        cone(&mut t, v(*x, y, 0.0), 3.5, 3.0, 12.0, 12);
    }
    TestScene {
        name: "grass_lands",
        scene: Scene::from_triangles(t).expect("grass lands mesh"),
        problem: problem(
            Aabb::new(v(-35.0, -19.0, 0.0), v(35.0, 19.0, 30.0)),
            flight,
            6.0,
            budget,
        ),
    }
}

/// The scene named `name` (barn, office, industrial, grass_lands) at `budget` m, from the
/// command line of an example: `[SCENE] [BUDGET_M]`, defaults barn and 480 m.
pub fn from_args() -> TestScene {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let budget: f64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(480.0);
    match args.first().map_or("barn", String::as_str) {
        "barn" => barn(budget),
        "office" => office(budget),
        "industrial" => industrial(budget),
        "grass_lands" => grass_lands(budget),
        other => panic!("unknown scene {other}: barn, office, industrial or grass_lands"),
    }
}

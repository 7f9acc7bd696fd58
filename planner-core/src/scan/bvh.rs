//! Ray casts against the scene mesh through a compressed wide BVH (`obvhs`).
//!
//! Geometry is stored in f32 (the crate's precision); callers pass f64 metres. Rays stop a
//! little short of their end point so that a surface sample does not occlude itself.

use std::time::Duration;

use glam::Vec3A;
use nalgebra::Vector3;
use obvhs::{
    BvhBuildParams,
    cwbvh::{CwBvh, builder::build_cwbvh_from_tris},
    ray::{Ray, RayHit},
    triangle::Triangle,
};

use super::scene::Scene;

/// Rays end this far (m) before their target, and start this far past their origin.
pub const RAY_EPSILON_M: f64 = 1e-3;

/// A BVH over the scene's triangles, answering visibility and first-hit queries.
pub struct RayCaster {
    bvh: CwBvh,
    triangles: Vec<Triangle>,
}

fn v3(p: &Vector3<f64>) -> Vec3A {
    Vec3A::new(p.x as f32, p.y as f32, p.z as f32)
}

impl RayCaster {
    /// Builds the BVH over `scene`.
    pub fn new(scene: &Scene) -> RayCaster {
        let tris: Vec<Triangle> = scene
            .triangles
            .iter()
            .map(|t| Triangle {
                v0: v3(&t[0]),
                v1: v3(&t[1]),
                v2: v3(&t[2]),
            })
            .collect();
        let bvh = build_cwbvh_from_tris(
            &tris,
            BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        // Reorder the triangles into the BVH's primitive order to skip an indirection.
        let triangles = bvh
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        RayCaster { bvh, triangles }
    }

    /// Whether the open segment from `a` to `b` (m) crosses no triangle.
    pub fn visible(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        let d = b - a;
        let len = d.norm();
        if len <= 2.0 * RAY_EPSILON_M {
            return true;
        }
        let dir = d / len;
        let ray = Ray::new(
            v3(a),
            v3(&dir),
            RAY_EPSILON_M as f32,
            (len - RAY_EPSILON_M) as f32,
        );
        self.bvh
            .ray_traverse_miss(ray, |r, id| self.triangles[id].intersect(r))
    }

    /// Distance (m) along the unit direction `dir` from `origin` to the first triangle
    /// within `max_m`, if any.
    pub fn first_hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>, max_m: f64) -> Option<f64> {
        let ray = Ray::new(v3(origin), v3(dir), RAY_EPSILON_M as f32, max_m as f32);
        let mut hit = RayHit::none();
        if self
            .bvh
            .ray_traverse(ray, &mut hit, |r, id| self.triangles[id].intersect(r))
        {
            Some(f64::from(hit.t))
        } else {
            None
        }
    }

    /// Number of triangles in the BVH.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// Whether the BVH is empty.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }
}

//! A camera path as a polyline of look-from points with a look direction at each vertex,
//! and the images taken every `image_interval_m` along it.

use nalgebra::Vector3;

use super::coverage::{CameraPose, CoverageState, Visibility};

/// Polyline (m) with unit look directions per vertex.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CameraPath {
    /// Vertices, m.
    pub points: Vec<Vector3<f64>>,
    /// Unit look direction at each vertex.
    pub looks: Vec<Vector3<f64>>,
}

impl CameraPath {
    /// Appends a vertex.
    pub fn push(&mut self, p: Vector3<f64>, look: Vector3<f64>) {
        self.points.push(p);
        self.looks.push(look);
    }

    /// Length, m.
    pub fn length_m(&self) -> f64 {
        self.points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }

    /// Whether the path ends where it starts (within 1 mm).
    pub fn is_closed(&self) -> bool {
        match (self.points.first(), self.points.last()) {
            (Some(a), Some(b)) => (a - b).norm() < 1e-3,
            _ => false,
        }
    }

    /// Camera poses every `interval_m` (m) of arc length from the start (the start
    /// included), the look direction interpolated between the vertices.
    pub fn images(&self, interval_m: f64) -> Vec<CameraPose> {
        let mut out = Vec::new();
        if self.points.is_empty() {
            return out;
        }
        let mut next = 0.0;
        let mut s0 = 0.0;
        for w in 0..self.points.len().saturating_sub(1) {
            let (a, b) = (self.points[w], self.points[w + 1]);
            let len = (b - a).norm();
            while next <= s0 + len + 1e-9 {
                let u = if len > 0.0 {
                    ((next - s0) / len).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let l = self.looks[w] * (1.0 - u) + self.looks[w + 1] * u;
                let look = if l.norm() > 1e-6 {
                    l.normalize()
                } else {
                    self.looks[w]
                };
                out.push(CameraPose {
                    position: a + (b - a) * u,
                    look,
                });
                next += interval_m;
            }
            s0 += len;
        }
        if out.is_empty() {
            out.push(CameraPose {
                position: self.points[0],
                look: self.looks[0],
            });
        }
        out
    }
}

impl CameraPath {
    /// The same polyline with a vertex at every image of `images(interval_m)`, its look
    /// replaced by `looks[i]` (one per image), so the camera points that way when it
    /// triggers.
    pub fn with_image_looks(&self, interval_m: f64, looks: &[Vector3<f64>]) -> CameraPath {
        let mut out = CameraPath::default();
        if self.points.is_empty() {
            return out;
        }
        let mut next = 0.0;
        let mut s0 = 0.0;
        let mut k = 0;
        for w in 0..self.points.len() - 1 {
            let (a, b) = (self.points[w], self.points[w + 1]);
            let len = (b - a).norm();
            let mut pushed_start = false;
            while next <= s0 + len + 1e-9 && k < looks.len() {
                let u = if len > 0.0 {
                    ((next - s0) / len).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                if u > 1e-9 && !pushed_start {
                    out.push(a, self.looks[w]);
                }
                pushed_start = true;
                out.push(a + (b - a) * u, looks[k]);
                k += 1;
                next += interval_m;
            }
            if !pushed_start {
                out.push(a, self.looks[w]);
            }
            s0 += len;
        }
        let last = self.points.len() - 1;
        if out
            .points
            .last()
            .is_none_or(|p| (p - self.points[last]).norm() > 1e-9)
        {
            out.push(self.points[last], self.looks[last]);
        }
        out
    }
}

/// Coverage (sr) of arbitrary camera poses, evaluated with fresh ray casts, one pose per
/// task on the current rayon pool (the covered directions are united in pose order: a
/// union of bit masks, the same on any number of threads).
pub fn coverage_of_poses(vis: &Visibility, poses: &[CameraPose]) -> f64 {
    use rayon::prelude::*;
    let pairs: Vec<Vec<(u32, super::coverage::Mask)>> =
        poses.par_iter().map(|p| vis.pose_pairs(p)).collect();
    let mut total = CoverageState::new(vis.samples());
    for ps in &pairs {
        total.add_pairs(ps);
    }
    vis.state_value(&total)
}

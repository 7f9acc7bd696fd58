//! Axis-aligned boxes in the mission's local ENU frame (scan and flight regions).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// An axis-aligned box, local ENU, m. A validated box has `min < max` on every axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    /// Lowest corner (west, south, bottom), m.
    pub min: Vector3<f64>,
    /// Highest corner (east, north, top), m.
    pub max: Vector3<f64>,
}

impl Aabb {
    /// The box between two corners (not validated).
    pub fn new(min: Vector3<f64>, max: Vector3<f64>) -> Self {
        Aabb { min, max }
    }

    /// Whether `p` lies inside or on the boundary.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| self.min[i] <= p[i] && p[i] <= self.max[i])
    }

    /// Whether `other` lies entirely inside this box (touching the boundary counts as inside).
    pub fn contains_box(&self, other: &Aabb) -> bool {
        self.contains(&other.min) && self.contains(&other.max)
    }

    /// Edge lengths, m.
    pub fn size(&self) -> Vector3<f64> {
        self.max - self.min
    }

    /// Centre, m.
    pub fn center(&self) -> Vector3<f64> {
        (self.min + self.max) / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn containment() {
        let b = Aabb::new(Vector3::new(-1.0, -2.0, 0.0), Vector3::new(1.0, 2.0, 3.0));
        assert!(b.contains(&Vector3::new(0.0, 0.0, 0.0)));
        assert!(b.contains(&Vector3::new(1.0, 2.0, 3.0)));
        assert!(!b.contains(&Vector3::new(0.0, 0.0, 3.01)));
        let inner = Aabb::new(Vector3::new(-0.5, -1.0, 0.0), Vector3::new(0.5, 1.0, 1.0));
        assert!(b.contains_box(&inner) && !inner.contains_box(&b));
        assert_eq!(b.size(), Vector3::new(2.0, 4.0, 3.0));
        assert_eq!(b.center(), Vector3::new(0.0, 0.0, 1.5));
    }
}

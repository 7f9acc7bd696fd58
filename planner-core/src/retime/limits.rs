//! The limits a retimed shot must respect, as normalised constraint values g ≤ 0.
//!
//! Each value is (quantity − limit) / scale, so 0 is the limit and 0.01 is 1 % of the
//! limit's range over it. Computed from a [`FlatSample`] in any scalar type, so the solve
//! can differentiate them exactly ([`super::jacobian`]).

use crate::dynamics::FlatSample;
use crate::vehicle::Vehicle;
use nalgebra::RealField;

pub use crate::feasibility::Quantity;

/// Number of timing-dependent limits per sample: the first entries of [`Quantity::ALL`]
/// (thrust min and max of each propeller, horizontal speed, climb, descent, tilt): the
/// vehicle's limits ([`crate::feasibility::LimitKind::Vehicle`]). The gimbal pitch range is
/// framing, not flight, and depends only on the path's geometry: not a limit of the retime.
pub const LIMIT_COUNT: usize = 12;

/// The quantity of timing-dependent limit `j` (0..[`LIMIT_COUNT`]).
pub fn quantity_of(j: usize) -> Quantity {
    assert!(j < LIMIT_COUNT, "limit index {j} out of 0..{LIMIT_COUNT}");
    Quantity::ALL[j]
}

/// The limits of one vehicle as the constraint functions use them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    thrust_min_n: f64,
    thrust_max_n: f64,
    speed_max_mps: f64,
    climb_max_mps: f64,
    descent_max_mps: f64,
    tilt_max_rad: f64,
}

impl Limits {
    /// The limits of `vehicle`.
    pub fn of(vehicle: &Vehicle) -> Self {
        Limits {
            thrust_min_n: vehicle.thrust_min_n,
            thrust_max_n: vehicle.thrust_max_n,
            speed_max_mps: vehicle.speed_max_horizontal_mps,
            climb_max_mps: vehicle.climb_max_mps,
            descent_max_mps: vehicle.descent_max_mps,
            tilt_max_rad: vehicle.tilt_max_rad,
        }
    }

    /// Normalised constraint values g (≤ 0 when within the limit), in the order of
    /// [`quantity_of`]: thrust under min (÷ thrust range), thrust over max, horizontal
    /// speed ((v² − v²max) ÷ v²max, smooth at rest), climb and descent (÷ the limit), tilt
    /// (÷ tilt_max).
    pub fn values<S: RealField + Copy>(&self, f: &FlatSample<S>) -> [S; LIMIT_COUNT] {
        let c = |x: f64| -> S { nalgebra::convert(x) };
        let range = c(self.thrust_max_n - self.thrust_min_n);
        let mut g = [S::zero(); LIMIT_COUNT];
        for p in 0..4 {
            g[p] = (c(self.thrust_min_n) - f.thrusts_n[p]) / range;
            g[4 + p] = (f.thrusts_n[p] - c(self.thrust_max_n)) / range;
        }
        let v = &f.velocity;
        let vmax2 = c(self.speed_max_mps * self.speed_max_mps);
        g[8] = (v.x * v.x + v.y * v.y - vmax2) / vmax2;
        g[9] = (v.z - c(self.climb_max_mps)) / c(self.climb_max_mps);
        g[10] = (-v.z - c(self.descent_max_mps)) / c(self.descent_max_mps);
        g[11] = (f.tilt_rad - c(self.tilt_max_rad)) / c(self.tilt_max_rad);
        g
    }
}

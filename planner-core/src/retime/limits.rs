//! The limits a retimed shot must respect, as normalised constraint values g ≤ 0.
//!
//! Each value is (quantity − limit) / scale, so 0 is the limit and 0.01 is 1 % of the
//! limit's range over it. Computed from a [`FlatSample`] in any scalar type, so the solve
//! can differentiate them exactly ([`super::jacobian`]).

use crate::dynamics::FlatSample;
use crate::vehicle::Vehicle;
use nalgebra::RealField;
use serde::Serialize;

/// Number of timing-dependent limits per sample.
pub const LIMIT_COUNT: usize = 12;

/// A limit of the vehicle that a plan can exceed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case", tag = "quantity")]
pub enum Quantity {
    /// Thrust of one propeller above `thrust_max_n`.
    ThrustMax {
        /// Propeller index (motor order of [`crate::vehicle`]).
        propeller: usize,
    },
    /// Thrust of one propeller below `thrust_min_n`.
    ThrustMin {
        /// Propeller index.
        propeller: usize,
    },
    /// Horizontal speed above `speed_max_horizontal_mps`.
    HorizontalSpeed,
    /// Climb rate above `climb_max_mps`.
    Climb,
    /// Descent rate above `descent_max_mps`.
    Descent,
    /// Tilt above `tilt_max_rad`.
    Tilt,
    /// Gimbal pitch outside `gimbal_pitch_rad`: depends only on the geometry of the path.
    GimbalPitch,
    /// Free fall (no thrust axis): the thrust vector vanishes.
    FreeFall,
}

impl Quantity {
    /// The quantity of timing-dependent limit `j` (0..[`LIMIT_COUNT`]).
    pub fn of_index(j: usize) -> Quantity {
        match j {
            0..=3 => Quantity::ThrustMax { propeller: j },
            4..=7 => Quantity::ThrustMin { propeller: j - 4 },
            8 => Quantity::HorizontalSpeed,
            9 => Quantity::Climb,
            10 => Quantity::Descent,
            _ => Quantity::Tilt,
        }
    }

    /// Whether a change of timing can bring this quantity within its limit.
    pub fn fixable_by_timing(&self) -> bool {
        !matches!(self, Quantity::GimbalPitch)
    }

    /// A short name for reports.
    pub fn name(&self) -> String {
        match self {
            Quantity::ThrustMax { propeller } => format!("thrust_max[{propeller}]"),
            Quantity::ThrustMin { propeller } => format!("thrust_min[{propeller}]"),
            Quantity::HorizontalSpeed => "horizontal_speed".into(),
            Quantity::Climb => "climb_rate".into(),
            Quantity::Descent => "descent_rate".into(),
            Quantity::Tilt => "tilt".into(),
            Quantity::GimbalPitch => "gimbal_pitch".into(),
            Quantity::FreeFall => "free_fall".into(),
        }
    }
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
    gimbal_pitch_rad: [f64; 2],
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
            gimbal_pitch_rad: vehicle.gimbal_pitch_rad,
        }
    }

    /// Normalised constraint values g (≤ 0 when within the limit), in the order of
    /// [`Quantity::of_index`]: thrust over max (÷ thrust range), thrust under min, horizontal
    /// speed ((v² − v²max) ÷ v²max, smooth at rest), climb and descent (÷ the limit), tilt
    /// (÷ tilt_max).
    pub fn values<S: RealField + Copy>(&self, f: &FlatSample<S>) -> [S; LIMIT_COUNT] {
        let c = |x: f64| -> S { nalgebra::convert(x) };
        let range = c(self.thrust_max_n - self.thrust_min_n);
        let mut g = [S::zero(); LIMIT_COUNT];
        for p in 0..4 {
            g[p] = (f.thrusts_n[p] - c(self.thrust_max_n)) / range;
            g[4 + p] = (c(self.thrust_min_n) - f.thrusts_n[p]) / range;
        }
        let v = &f.velocity;
        let vmax2 = c(self.speed_max_mps * self.speed_max_mps);
        g[8] = (v.x * v.x + v.y * v.y - vmax2) / vmax2;
        g[9] = (v.z - c(self.climb_max_mps)) / c(self.climb_max_mps);
        g[10] = (-v.z - c(self.descent_max_mps)) / c(self.descent_max_mps);
        g[11] = (f.tilt_rad - c(self.tilt_max_rad)) / c(self.tilt_max_rad);
        g
    }

    /// How far the gimbal pitch is outside its range, rad (0 inside); depends on geometry only.
    pub fn gimbal_excess(&self, pitch_rad: f64) -> f64 {
        let [lo, hi] = self.gimbal_pitch_rad;
        (lo - pitch_rad).max(pitch_rad - hi).max(0.0)
    }
}

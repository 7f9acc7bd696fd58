//! The quadrotor model: mass, inertia, propeller layout and the limits a plan must respect.
//!
//! Body axes are x forward, y left, z up (FLU). Propellers are numbered as ArduPilot's
//! quad-X motor order, which the simulated autopilot also uses:
//!
//! | index | position | spin (seen from above) | yaw torque |
//! | --- | --- | --- | --- |
//! | 0 | front right, angle α from +x | counter-clockwise | −γ·f (reaction turns the body clockwise) |
//! | 1 | rear left, angle β from −x | counter-clockwise | −γ·f |
//! | 2 | front left, angle α from +x | clockwise | +γ·f |
//! | 3 | rear right, angle β from −x | clockwise | +γ·f |
//!
//! A propeller spinning counter-clockwise drags the air with it and pushes the body the
//! other way, so its reaction torque about +z is negative.

use nalgebra::{Matrix4, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Standard gravity, m/s².
pub const GRAVITY_MPS2: f64 = 9.80665;

/// Physical parameters and flight limits of one quadrotor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vehicle {
    /// Preset this model was built from (informational).
    pub name: String,
    /// Take-off mass including gimbal and camera, kg.
    pub mass_kg: f64,
    /// Diagonal of the inertia tensor about the body axes (x forward, y left, z up), kg·m².
    pub inertia_kgm2: [f64; 3],
    /// Distance from the centre of mass to each propeller axis, m.
    pub arm_m: f64,
    /// Angle of the front propellers from +x, rad.
    pub alpha_rad: f64,
    /// Angle of the rear propellers from −x, rad.
    pub beta_rad: f64,
    /// γ: reaction torque about the propeller axis per newton of thrust, m.
    pub yaw_torque_per_thrust_m: f64,
    /// Smallest thrust one propeller can produce, N.
    pub thrust_min_n: f64,
    /// Largest thrust one propeller can produce, N.
    pub thrust_max_n: f64,
    /// Largest horizontal speed, m/s.
    pub speed_max_horizontal_mps: f64,
    /// Largest climb rate, m/s.
    pub climb_max_mps: f64,
    /// Largest descent rate (positive number), m/s.
    pub descent_max_mps: f64,
    /// Largest tilt of the thrust axis from vertical, rad.
    pub tilt_max_rad: f64,
    /// Gimbal pitch range `[min, max]`, rad; 0 = level, −π/2 = straight down.
    pub gimbal_pitch_rad: [f64; 2],
}

impl Vehicle {
    /// The 3DR IRIS+ with a 2-axis gimbal, as flown in the thesis.
    ///
    /// Mass, arm, thrust limits and the speed limits are the vehicle's published figures and
    /// the limits Horus plotted. α and β (V-frame geometry) and the inertia (from mass and
    /// shape) are **estimated**; γ = 0.016 m is a typical value for 10-inch propellers.
    /// Tilt 30° is ArduPilot's `ANGLE_MAX` on that vehicle.
    pub fn iris_plus() -> Self {
        Vehicle {
            name: "iris-plus".to_string(),
            mass_kg: 1.282,
            inertia_kgm2: [0.021, 0.021, 0.037],
            arm_m: 0.275,
            alpha_rad: 35f64.to_radians(),
            beta_rad: 55f64.to_radians(),
            yaw_torque_per_thrust_m: 0.016,
            thrust_min_n: 0.0,
            thrust_max_n: 7.5,
            speed_max_horizontal_mps: 10.0,
            climb_max_mps: 2.5,
            descent_max_mps: 2.0,
            tilt_max_rad: 30f64.to_radians(),
            gimbal_pitch_rad: [-90f64.to_radians(), 0.0],
        }
    }

    /// A built-in preset by name, or `None` when the name is unknown.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "iris-plus" => Some(Self::iris_plus()),
            _ => None,
        }
    }

    /// Names of the built-in presets.
    pub const PRESETS: &'static [&'static str] = &["iris-plus"];

    /// Propeller positions in the body frame (FLU), m, in the motor order of the module doc.
    pub fn propeller_positions(&self) -> [Vector2<f64>; 4] {
        let d = self.arm_m;
        let (sa, ca) = self.alpha_rad.sin_cos();
        let (sb, cb) = self.beta_rad.sin_cos();
        [
            Vector2::new(d * ca, -d * sa),  // front right
            Vector2::new(-d * cb, d * sb),  // rear left
            Vector2::new(d * ca, d * sa),   // front left
            Vector2::new(-d * cb, -d * sb), // rear right
        ]
    }

    /// Yaw reaction sign of each propeller (+1: torque +γ·f about body z).
    pub const SPIN_SIGN: [f64; 4] = [-1.0, -1.0, 1.0, 1.0];

    /// The control-allocation matrix B: `[F, τx, τy, τz]ᵀ = B · [f0, f1, f2, f3]ᵀ`, where F is
    /// the total thrust along body z (N) and τ the body torque (N·m).
    pub fn allocation(&self) -> Matrix4<f64> {
        let pos = self.propeller_positions();
        let g = self.yaw_torque_per_thrust_m;
        let mut b = Matrix4::zeros();
        for (i, p) in pos.iter().enumerate() {
            // Force f·ẑ at (x, y, 0): torque r × f = (y·f, −x·f, 0).
            b[(0, i)] = 1.0;
            b[(1, i)] = p.y;
            b[(2, i)] = -p.x;
            b[(3, i)] = Self::SPIN_SIGN[i] * g;
        }
        b
    }

    /// The Moore–Penrose pseudo-inverse B⁺ of [`Vehicle::allocation`]; it maps a wanted
    /// total thrust and torque to per-propeller thrusts (least-squares when B is singular).
    pub fn allocation_pinv(&self) -> Matrix4<f64> {
        self.allocation()
            .pseudo_inverse(1e-12)
            .expect("SVD of a finite 4×4 matrix converges")
    }

    /// Inertia tensor as a vector of its diagonal, kg·m².
    pub fn inertia(&self) -> Vector3<f64> {
        Vector3::from(self.inertia_kgm2)
    }

    /// Hover thrust of one propeller, N (m·g/4).
    pub fn hover_thrust_per_propeller_n(&self) -> f64 {
        self.mass_kg * GRAVITY_MPS2 / 4.0
    }

    /// Checks that every parameter is finite and physically meaningful; the error names the
    /// field and why.
    pub fn validate(&self) -> Result<(), VehicleError> {
        let positive = [
            ("mass_kg", self.mass_kg),
            ("arm_m", self.arm_m),
            ("thrust_max_n", self.thrust_max_n),
            ("speed_max_horizontal_mps", self.speed_max_horizontal_mps),
            ("climb_max_mps", self.climb_max_mps),
            ("descent_max_mps", self.descent_max_mps),
            ("tilt_max_deg", self.tilt_max_rad),
            ("inertia_kgm2[0]", self.inertia_kgm2[0]),
            ("inertia_kgm2[1]", self.inertia_kgm2[1]),
            ("inertia_kgm2[2]", self.inertia_kgm2[2]),
        ];
        for (field, v) in positive {
            if !v.is_finite() || v <= 0.0 {
                return Err(VehicleError {
                    field,
                    reason: format!("must be a finite number > 0, got {v}"),
                });
            }
        }
        let finite = [
            ("alpha_rad", self.alpha_rad),
            ("beta_rad", self.beta_rad),
            ("yaw_torque_per_thrust_m", self.yaw_torque_per_thrust_m),
            ("thrust_min_n", self.thrust_min_n),
            ("gimbal_pitch_deg[0]", self.gimbal_pitch_rad[0]),
            ("gimbal_pitch_deg[1]", self.gimbal_pitch_rad[1]),
        ];
        for (field, v) in finite {
            if !v.is_finite() {
                return Err(VehicleError {
                    field,
                    reason: format!("must be finite, got {v}"),
                });
            }
        }
        if self.thrust_min_n < 0.0 || self.thrust_min_n >= self.thrust_max_n {
            return Err(VehicleError {
                field: "thrust_min_n",
                reason: format!(
                    "must be in [0, thrust_max_n = {}), got {}",
                    self.thrust_max_n, self.thrust_min_n
                ),
            });
        }
        if 4.0 * self.thrust_max_n <= self.mass_kg * GRAVITY_MPS2 {
            return Err(VehicleError {
                field: "thrust_max_n",
                reason: format!(
                    "four propellers at {} N cannot lift {} kg (need > {:.3} N each)",
                    self.thrust_max_n,
                    self.mass_kg,
                    self.hover_thrust_per_propeller_n()
                ),
            });
        }
        if self.tilt_max_rad >= std::f64::consts::FRAC_PI_2 {
            return Err(VehicleError {
                field: "tilt_max_deg",
                reason: "must be below 90°".into(),
            });
        }
        let [lo, hi] = self.gimbal_pitch_rad;
        if lo >= hi || lo < -std::f64::consts::PI || hi > std::f64::consts::PI {
            return Err(VehicleError {
                field: "gimbal_pitch_deg",
                reason: format!(
                    "must be [min, max] with min < max within ±180°, got [{:.1}, {:.1}]",
                    lo.to_degrees(),
                    hi.to_degrees()
                ),
            });
        }
        if self.allocation().determinant().abs() < 1e-12 {
            return Err(VehicleError {
                field: "alpha_rad",
                reason:
                    "the propeller layout cannot produce independent roll, pitch and yaw torques"
                        .into(),
            });
        }
        Ok(())
    }
}

/// A vehicle parameter that is out of range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("vehicle.{field}: {reason}")]
pub struct VehicleError {
    /// The parameter's name as written in mission files.
    pub field: &'static str,
    /// What is wrong with it.
    pub reason: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iris_plus_is_valid() {
        Vehicle::iris_plus().validate().unwrap();
    }

    /// A symmetric quad (α = β = 45°) hovers on m·g/4 per propeller.
    #[test]
    fn symmetric_quad_hovers_on_equal_thrust() {
        let mut v = Vehicle::iris_plus();
        v.alpha_rad = 45f64.to_radians();
        v.beta_rad = 45f64.to_radians();
        let f =
            v.allocation_pinv() * nalgebra::Vector4::new(v.mass_kg * GRAVITY_MPS2, 0.0, 0.0, 0.0);
        for i in 0..4 {
            assert!(
                (f[i] - v.hover_thrust_per_propeller_n()).abs() < 1e-9,
                "{f}"
            );
        }
    }

    /// The IRIS+ preset (α = 35°, β = 55°, one arm length) has its front propellers
    /// further from the centre of mass than the rear ones, so hover balances pitch with
    /// front thrust m·g/2 · x_r/(x_f + x_r) per front propeller and the rest at the back.
    #[test]
    fn iris_plus_hover_balances_pitch() {
        let v = Vehicle::iris_plus();
        let (xf, xr) = (v.arm_m * v.alpha_rad.cos(), v.arm_m * v.beta_rad.cos());
        let w = v.mass_kg * GRAVITY_MPS2;
        let f = v.allocation_pinv() * nalgebra::Vector4::new(w, 0.0, 0.0, 0.0);
        let front = w / 2.0 * xr / (xf + xr);
        let rear = w / 2.0 * xf / (xf + xr);
        for (i, want) in [(0, front), (2, front), (1, rear), (3, rear)] {
            assert!(
                (f[i] - want).abs() < 1e-9,
                "propeller {i}: {} vs {want}",
                f[i]
            );
        }
    }

    #[test]
    fn pure_yaw_torque_uses_spin_pairs() {
        let v = Vehicle::iris_plus();
        let f = v.allocation_pinv() * nalgebra::Vector4::new(0.0, 0.0, 0.0, 0.01);
        // Clockwise propellers (2, 3) push +yaw; the others pull back.
        assert!(f[2] > 0.0 && f[3] > 0.0 && f[0] < 0.0 && f[1] < 0.0, "{f}");
        let back = v.allocation() * f;
        assert!((back - nalgebra::Vector4::new(0.0, 0.0, 0.0, 0.01)).norm() < 1e-12);
    }

    #[test]
    fn rejects_a_vehicle_that_cannot_hover() {
        let mut v = Vehicle::iris_plus();
        v.thrust_max_n = 3.0;
        let e = v.validate().unwrap_err();
        assert_eq!(e.field, "thrust_max_n");
    }
}

//! Differential flatness of the quadrotor: from acceleration, jerk, snap and heading to
//! attitude, body rates, angular acceleration, torque and per-propeller thrusts.
//!
//! World frame ENU (z up), body frame FLU (x forward, y left, z up, thrust along +z).
//! R = (x_b y_b z_b) maps body to world, Ṙ = R·(ω×), ω = (p, q, r) in the body frame.
//!
//! * Thrust vector F⃗ = m·a − f_ext + m·g·ẑ, F = ‖F⃗‖, z_b = F⃗ / F.
//! * Mellinger–Kumar attitude: x_c = (cos ψ, sin ψ, 0), y_b = (z_b × x_c)/‖z_b × x_c‖,
//!   x_b = y_b × z_b.
//! * m·j = Ḟ·z_b + F·ż_b with ż_b = q·x_b − p·y_b, so Ḟ = m·z_b·j and
//!   h_ω = ż_b = (m/F)(j − (z_b·j) z_b): p = −h_ω·y_b, q = h_ω·x_b.
//! * r, **exactly**: differentiating y_b·x_c = 0 gives r·(x_b·x_c) = p·(z_b·x_c) + ψ̇·(y_b·y_c)
//!   with y_c = (−sin ψ, cos ψ, 0), and x_b·x_c = ‖z_b × x_c‖ > 0 below 90° of tilt.
//!   (Mellinger's r = ψ̇·ẑ·z_b drops the term φ̇·sin θ of the Z-X-Y Euler angles this
//!   construction corresponds to; it is exact only while the vehicle is not both pitched and
//!   rolling.)
//! * Snap: m·s = F̈·z_b + 2Ḟ·ż_b + F·z̈_b with F̈ = m(ż_b·j + z_b·s); then
//!   ṗ = q·r − z̈_b·y_b, q̇ = z̈_b·x_b − p·r, and ṙ by differentiating the r relation again.
//!   Because ω_world = R·ω, the body-frame ω̇ is the plain time derivative of (p, q, r).
//! * Torque τ = I·ω̇ + ω × (I·ω); propeller thrusts f = B⁺·[F, τx, τy, τz].
//!
//! f_ext is taken as constant over time (its derivatives do not enter the rates).

use super::heading::Heading;
use nalgebra::{Matrix3, Matrix4, RealField, Vector3, Vector4};
use serde::{Deserialize, Serialize};

/// Whether the thrust axis was defined by the thrust vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThrustAxisStatus {
    /// ‖F⃗‖ > 10⁻⁹·m·g: z_b = F⃗/‖F⃗‖.
    Defined,
    /// Free fall (‖F⃗‖ ≤ 10⁻⁹·m·g): z_b is taken as world up and the rates are computed with
    /// ‖F⃗‖ clamped to 10⁻⁹·m·g, so they are finite but huge — the sample cannot be flown.
    FreeFall,
}

/// Mass properties and allocation in the scalar type `T`.
#[derive(Clone, Copy, Debug)]
pub struct RigidBody<T> {
    /// m, kg.
    pub mass: T,
    /// Diagonal of the inertia tensor (body FLU), kg·m².
    pub inertia: Vector3<T>,
    /// B⁺, maps [F (N), τ (N·m)] to the four propeller thrusts (N).
    pub allocation_pinv: Matrix4<T>,
    /// Constant external force on the vehicle (drag, wind), N, ENU.
    pub external_force: Vector3<T>,
    /// g, m/s².
    pub gravity: T,
}

/// Everything flatness gives for one instant.
#[derive(Clone, Copy, Debug)]
pub struct FlatOutputs<T> {
    /// F⃗, N, ENU.
    pub thrust_vector: Vector3<T>,
    /// ‖F⃗‖, N.
    pub thrust_total: T,
    /// R = [x_b y_b z_b], body FLU → ENU.
    pub rotation: Matrix3<T>,
    /// Angle between z_b and world up, rad.
    pub tilt: T,
    /// ω = (p, q, r), body FLU, rad/s.
    pub body_rates: Vector3<T>,
    /// ω̇, body FLU, rad/s².
    pub body_ang_acc: Vector3<T>,
    /// τ, body FLU, N·m.
    pub torque: Vector3<T>,
    /// Per-propeller thrust, N, motor order of [`crate::vehicle`].
    pub thrusts: [T; 4],
    /// Whether z_b was defined.
    pub axis: ThrustAxisStatus,
}

/// Flat outputs from acceleration `acc` (m/s²), jerk (m/s³), snap (m/s⁴) and heading.
pub fn flat_outputs<T: RealField + Copy>(
    body: &RigidBody<T>,
    acc: &Vector3<T>,
    jerk: &Vector3<T>,
    snap: &Vector3<T>,
    heading: &Heading<T>,
) -> FlatOutputs<T> {
    let m = body.mass;
    let two: T = nalgebra::convert(2.0);
    let up = Vector3::z();

    let thrust_vector = acc * m - body.external_force + up * (m * body.gravity);
    let norm = thrust_vector.norm();
    let f_min = m * body.gravity * nalgebra::convert(1e-9);
    let (z, f, axis) = if norm > f_min {
        (thrust_vector / norm, norm, ThrustAxisStatus::Defined)
    } else {
        (up, f_min, ThrustAxisStatus::FreeFall)
    };

    let (s, c) = heading.yaw.sin_cos();
    let xc = Vector3::new(c, s, T::zero());
    let yc = Vector3::new(-s, c, T::zero());
    let zxc = z.cross(&xc);
    let n = zxc.norm();
    // n = ‖z_b × x_c‖ = x_b·x_c vanishes only at 90° tilt towards the heading; then fall back
    // to y_c projected off z_b, which is still perpendicular to z_b.
    let y = if n > nalgebra::convert(1e-9) {
        zxc / n
    } else {
        (yc - z * z.dot(&yc)).normalize()
    };
    let x = y.cross(&z);
    let rotation = Matrix3::from_columns(&[x, y, z]);

    // First derivatives.
    let f_dot = m * z.dot(jerk);
    let z_dot = (jerk * m - z * f_dot) / f;
    let p = -z_dot.dot(&y);
    let q = z_dot.dot(&x);
    let d = x.dot(&xc);
    let z_xc = z.dot(&xc);
    let y_yc = y.dot(&yc);
    let r = (p * z_xc + heading.rate * y_yc) / d;

    // Second derivatives.
    let f_ddot = m * (z_dot.dot(jerk) + z.dot(snap));
    let z_ddot = (snap * m - z * f_ddot - z_dot * (two * f_dot)) / f;
    let x_dot = y * r - z * q;
    let y_dot = x * (-r) + z * p;
    let p_dot = q * r - z_ddot.dot(&y);
    let q_dot = z_ddot.dot(&x) - p * r;
    let d_dot = x_dot.dot(&xc) + heading.rate * x.dot(&yc);
    let n_dot = p_dot * z_xc
        + p * (z_dot.dot(&xc) + heading.rate * z.dot(&yc))
        + heading.acc * y_yc
        + heading.rate * y_dot.dot(&yc);
    let r_dot = (n_dot - r * d_dot) / d;

    let body_rates = Vector3::new(p, q, r);
    let body_ang_acc = Vector3::new(p_dot, q_dot, r_dot);
    let i_omega = body.inertia.component_mul(&body_rates);
    let torque = body.inertia.component_mul(&body_ang_acc) + body_rates.cross(&i_omega);
    let wrench = Vector4::new(norm, torque.x, torque.y, torque.z);
    let u = body.allocation_pinv * wrench;

    let horizontal2 = z.x * z.x + z.y * z.y;
    // At exactly level attitude the tilt is 0 with a zero derivative (its subgradient), so
    // dual numbers stay finite there.
    let tilt = if horizontal2 > nalgebra::convert(1e-30) {
        horizontal2.sqrt().atan2(z.z)
    } else {
        T::zero()
    };

    FlatOutputs {
        thrust_vector,
        thrust_total: norm,
        rotation,
        tilt,
        body_rates,
        body_ang_acc,
        torque,
        thrusts: [u[0], u[1], u[2], u[3]],
        axis,
    }
}

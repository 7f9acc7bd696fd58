//! Gimbal angles that point the camera at the look-at point.
//!
//! The camera sits on the body x axis on a gimbal that stabilises roll and pitch, so its pitch
//! is relative to the horizon: 0 = level, −π/2 = straight down, positive = up. The vehicle yaws
//! to the look-at point ([`super::heading`]), so the gimbal yaw relative to the body is 0 by
//! construction and is not reported.

use nalgebra::{RealField, Vector3};

/// Gimbal pitch pointing the camera along Δ = look_at − look_from (m, ENU):
/// atan2(Δz, ‖Δxy‖), rad, in [−π/2, π/2]; 0 when Δ = 0.
pub fn gimbal_pitch<T: RealField + Copy>(delta: &Vector3<T>) -> T {
    let rho2 = delta.x * delta.x + delta.y * delta.y;
    if rho2 > T::zero() {
        delta.z.atan2(rho2.sqrt())
    } else if delta.z == T::zero() {
        T::zero()
    } else {
        // Straight up or down; keeps dual parts finite (no √0).
        delta.z.atan2(T::zero())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    #[test]
    fn pitch_angles() {
        assert_eq!(gimbal_pitch(&Vector3::new(10.0, 0.0, 0.0)), 0.0);
        assert!((gimbal_pitch(&Vector3::new(0.0, -3.0, -3.0)) + FRAC_PI_4).abs() < 1e-15);
        assert!((gimbal_pitch(&Vector3::new(0.0, 0.0, -3.0)) + FRAC_PI_2).abs() < 1e-15);
        assert!((gimbal_pitch(&Vector3::new(0.0, 0.0, 2.0)) - FRAC_PI_2).abs() < 1e-15);
        assert_eq!(gimbal_pitch(&Vector3::new(0.0, 0.0, 0.0)), 0.0);
        let up = gimbal_pitch(&Vector3::new(3.0, 4.0, 5.0));
        assert!((up - 1f64.atan()).abs() < 1e-15);
    }
}

//! Heading (yaw) from the look-at vector, with its first two time derivatives.
//!
//! The camera is mounted on the body x axis and the vehicle yaws so that body x points at the
//! look-at point horizontally: with Δ = look_at − look_from (ENU, m),
//! ψ = atan2(Δy, Δx) (ENU yaw: angle of body x from east, counter-clockwise, rad).
//! With ρ² = Δx² + Δy², c = Δx·Δ̇y − Δy·Δ̇x and d = Δx·Δ̇x + Δy·Δ̇y:
//!
//! * ψ̇ = c / ρ²
//! * ψ̈ = ċ / ρ² − 2·c·d / ρ⁴, with ċ = Δx·Δ̈y − Δy·Δ̈x.
//!
//! **Degenerate rule** (look-at nearly straight below or above the camera, ρ → 0): ψ̇ grows
//! like 1/ρ there and is meaningless for the picture (the camera looks down the vertical). Below
//! the horizontal distance ρ₀ = [`HeadingSettings::min_horizontal_distance_m`] the rates are
//! multiplied by the smoothstep weight w(ρ) = 3u² − 2u³, u = ρ/ρ₀, and ψ̈ is the exact time
//! derivative of that attenuated ψ̇ (so ψ̇ and ψ̈ stay mutually consistent and the body rates
//! and torques stay bounded: |ψ̇| ≤ 3·|Δ̇|/ρ₀). The heading ψ itself is still atan2(Δy, Δx)
//! there, so inside the band ψ̇ is *not* the derivative of ψ; such samples say
//! [`HeadingStatus::NearVertical`]. When ρ is below 1 nm the heading is held at ψ = 0 (east)
//! with zero rates ([`HeadingStatus::Vertical`]). A pure per-sample function cannot hold the
//! heading of a neighbouring sample; a caller that can should do so for `Vertical` samples.

use nalgebra::{RealField, Vector3};
use serde::{Deserialize, Serialize};

/// Horizontal distance below which the heading is treated as exactly vertical, m.
const VERTICAL_EPS_M: f64 = 1e-9;

/// Tunables of the heading rule.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HeadingSettings {
    /// ρ₀: below this horizontal distance between look-from and look-at the yaw rate and
    /// acceleration are attenuated smoothly to zero, m. Default 1 m.
    pub min_horizontal_distance_m: f64,
}

impl Default for HeadingSettings {
    fn default() -> Self {
        HeadingSettings {
            min_horizontal_distance_m: 1.0,
        }
    }
}

/// How the heading of a sample was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingStatus {
    /// ρ ≥ ρ₀: heading and its rates are exactly those of the look-at vector.
    LookAt,
    /// 1 nm ≤ ρ < ρ₀: heading from the look-at vector, rates attenuated (see module doc).
    NearVertical,
    /// ρ < 1 nm: the look-at point is straight below/above (or equal to) the camera;
    /// heading held at 0 (east) with zero rates.
    Vertical,
}

/// Yaw and its time derivatives (ENU convention).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heading<T> {
    /// ψ, angle of body x from east, counter-clockwise, rad, in (−π, π].
    pub yaw: T,
    /// ψ̇, rad/s.
    pub rate: T,
    /// ψ̈, rad/s².
    pub acc: T,
    /// Which branch of the rule produced it.
    pub status: HeadingStatus,
}

/// The heading that points body x at the look-at point.
///
/// `delta` is Δ = look_at − look_from and its first two time derivatives (m, m/s, m/s²,
/// ENU); only their x and y components are used.
pub fn heading_from_look<T: RealField + Copy>(
    delta: &[Vector3<T>; 3],
    settings: &HeadingSettings,
) -> Heading<T> {
    let [d0, d1, d2] = delta;
    let rho2 = d0.x * d0.x + d0.y * d0.y;
    let eps: T = nalgebra::convert(VERTICAL_EPS_M * VERTICAL_EPS_M);
    if rho2 < eps {
        return Heading {
            yaw: T::zero(),
            rate: T::zero(),
            acc: T::zero(),
            status: HeadingStatus::Vertical,
        };
    }
    let yaw = d0.y.atan2(d0.x);
    let c = d0.x * d1.y - d0.y * d1.x;
    let d = d0.x * d1.x + d0.y * d1.y;
    let c_dot = d0.x * d2.y - d0.y * d2.x;
    let two: T = nalgebra::convert(2.0);
    let rho0: T = nalgebra::convert(settings.min_horizontal_distance_m);
    if rho2 >= rho0 * rho0 {
        let rate = c / rho2;
        let acc = c_dot / rho2 - two * c * d / (rho2 * rho2);
        return Heading {
            yaw,
            rate,
            acc,
            status: HeadingStatus::LookAt,
        };
    }
    // w = 3u² − 2u³ with u = ρ/ρ₀; w·c/ρ² = (3 − 2u)·c/ρ₀², ẇ = 6(1 − u)·d/ρ₀².
    let three: T = nalgebra::convert(3.0);
    let six: T = nalgebra::convert(6.0);
    let rho = rho2.sqrt();
    let u = rho / rho0;
    let rho0_2 = rho0 * rho0;
    let rate = (three - two * u) * c / rho0_2;
    let acc = (three - two * u) / rho0_2 * (c_dot - two * c * d / rho2)
        + six * (T::one() - u) * d * c / (rho0_2 * rho2);
    Heading {
        yaw,
        rate,
        acc,
        status: HeadingStatus::NearVertical,
    }
}

/// Converts an ENU yaw (body x from east, counter-clockwise) to the NED / compass yaw MAVLink
/// and ArduPilot use (body x from north, clockwise), rad, wrapped to (−π, π].
pub fn yaw_ned_from_enu(yaw_enu_rad: f64) -> f64 {
    wrap_pi(std::f64::consts::FRAC_PI_2 - yaw_enu_rad)
}

/// Converts an ENU yaw rate (counter-clockwise positive) to a NED yaw rate (clockwise
/// positive), rad/s.
pub fn yaw_rate_ned_from_enu(yaw_rate_enu_radps: f64) -> f64 {
    -yaw_rate_enu_radps
}

/// Wraps an angle to (−π, π], rad.
pub fn wrap_pi(angle_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let a = (angle_rad + PI).rem_euclid(TAU) - PI;
    if a <= -PI { a + TAU } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn delta_at(t: f64) -> [Vector3<f64>; 3] {
        // Δ(t) = (3 cos t + 1, 2 sin 2t + 0.5, −1): never crosses ρ₀ = 1 in t ∈ [0, 0.6].
        [
            Vector3::new(3.0 * t.cos() + 1.0, 2.0 * (2.0 * t).sin() + 0.5, -1.0),
            Vector3::new(-3.0 * t.sin(), 4.0 * (2.0 * t).cos(), 0.0),
            Vector3::new(-3.0 * t.cos(), -8.0 * (2.0 * t).sin(), 0.0),
        ]
    }

    #[test]
    fn yaw_points_at_the_look_at() {
        let s = HeadingSettings::default();
        let z = Vector3::zeros();
        let h = heading_from_look(&[Vector3::new(0.0, 5.0, -3.0), z, z], &s);
        assert!((h.yaw - FRAC_PI_2).abs() < 1e-15);
        assert_eq!(h.status, HeadingStatus::LookAt);
        let h = heading_from_look(&[Vector3::new(-5.0, 0.0, 0.0), z, z], &s);
        assert!((h.yaw - PI).abs() < 1e-15);
        assert_eq!((h.rate, h.acc), (0.0, 0.0));
    }

    #[test]
    fn rates_match_finite_differences() {
        let s = HeadingSettings::default();
        let step = 1e-5;
        for k in 0..7 {
            let t = 0.1 * k as f64;
            let h = heading_from_look(&delta_at(t), &s);
            assert_eq!(h.status, HeadingStatus::LookAt);
            let hp = heading_from_look(&delta_at(t + step), &s);
            let hm = heading_from_look(&delta_at(t - step), &s);
            let fd_rate = wrap_pi(hp.yaw - hm.yaw) / (2.0 * step);
            let fd_acc = (hp.rate - hm.rate) / (2.0 * step);
            assert!(
                (fd_rate - h.rate).abs() < 1e-6 * (1.0 + h.rate.abs()),
                "t={t} {fd_rate} vs {}",
                h.rate
            );
            assert!(
                (fd_acc - h.acc).abs() < 1e-5 * (1.0 + h.acc.abs()),
                "t={t} {fd_acc} vs {}",
                h.acc
            );
        }
    }

    #[test]
    fn near_vertical_rates_are_bounded_and_consistent() {
        // The look-at passes `offset` beside the nadir at 10 m/s horizontal relative speed:
        // the exact yaw rate would peak at v/offset (10⁴ rad/s for 1 mm).
        let s = HeadingSettings::default();
        for offset in [1e-3, 0.3] {
            let delta = |t: f64| {
                [
                    Vector3::new(10.0 * t, offset, -20.0),
                    Vector3::new(10.0, 0.0, 0.0),
                    Vector3::zeros(),
                ]
            };
            let mut near = 0;
            for k in -200..=200 {
                let t = k as f64 * 1e-3;
                let h = heading_from_look(&delta(t), &s);
                assert!(h.rate.is_finite() && h.acc.is_finite());
                // Bound of the module doc: 3·|Δ̇|/ρ₀.
                assert!(
                    h.rate.abs() <= 3.0 * 10.0 / s.min_horizontal_distance_m + 1e-9,
                    "{}",
                    h.rate
                );
                if h.status == HeadingStatus::NearVertical {
                    near += 1;
                    let step = 1e-6;
                    let fd = (heading_from_look(&delta(t + step), &s).rate
                        - heading_from_look(&delta(t - step), &s).rate)
                        / (2.0 * step);
                    assert!(
                        (fd - h.acc).abs() < 1e-4 * (1.0 + h.acc.abs()),
                        "t={t}: {fd} vs {}",
                        h.acc
                    );
                }
            }
            assert!(near > 100, "{near}");
        }
        // Continuous across ρ₀: just outside and inside the band agree.
        let at = |x: f64| {
            heading_from_look(
                &[
                    Vector3::new(0.0, x, -5.0),
                    Vector3::new(2.0, 0.0, 0.0),
                    Vector3::zeros(),
                ],
                &s,
            )
        };
        let (out, inn) = (at(1.0 + 1e-9), at(1.0 - 1e-9));
        assert_eq!(
            (out.status, inn.status),
            (HeadingStatus::LookAt, HeadingStatus::NearVertical)
        );
        assert!((out.rate - inn.rate).abs() < 1e-6 && (out.acc - inn.acc).abs() < 1e-6);
        assert!(out.rate.abs() > 1.0);
    }

    #[test]
    fn straight_down_is_held_east_with_zero_rates() {
        let s = HeadingSettings::default();
        let v = Vector3::new(3.0, -1.0, 0.0);
        let h = heading_from_look(&[Vector3::new(0.0, -0.0, -30.0), v, v], &s);
        assert_eq!(
            h,
            Heading {
                yaw: 0.0,
                rate: 0.0,
                acc: 0.0,
                status: HeadingStatus::Vertical
            }
        );
    }

    #[test]
    fn ned_yaw_is_compass_heading() {
        assert!((yaw_ned_from_enu(0.0) - FRAC_PI_2).abs() < 1e-15); // facing east
        assert!(yaw_ned_from_enu(FRAC_PI_2).abs() < 1e-15); // facing north
        assert!((yaw_ned_from_enu(PI) + FRAC_PI_2).abs() < 1e-15); // facing west
        assert!((yaw_ned_from_enu(-FRAC_PI_2) - PI).abs() < 1e-15); // facing south
        assert_eq!(yaw_rate_ned_from_enu(0.3), -0.3);
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12 && (wrap_pi(-PI) - PI).abs() < 1e-12);
    }
}

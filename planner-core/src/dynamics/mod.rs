//! Quadrotor dynamics by differential flatness: what the vehicle must do to fly a camera
//! trajectory.
//!
//! A quadrotor is differentially flat in (position, yaw) (Roberts 2019, ch. 3, eq. 3.4): from
//! the look-from position and its derivatives up to snap, and the heading that points the
//! camera at the look-at point, follow the attitude, body rates and angular acceleration, the
//! torque, and through the pseudo-inverse of the allocation matrix the thrust of each
//! propeller. [`Dynamics`] holds the vehicle-derived data once; [`Dynamics::sample`] turns a
//! [`CameraState`] into a [`FlatSample`].
//!
//! The core is generic over the scalar `T: RealField + Copy`, so it can be differentiated
//! exactly with forward-mode dual numbers (`num_dual::Dual64`) through
//! [`Dynamics::sample_generic`].
//!
//! * [`heading`]: yaw and its derivatives from the look-at vector, the near-vertical rule,
//!   the NED (compass) yaw helpers for hal.
//! * [`flatness`]: thrust, attitude, rates, angular acceleration, torque, propeller thrusts.
//! * [`gimbal`]: gimbal pitch.

pub mod flatness;
pub mod gimbal;
pub mod heading;

use crate::trajectory::{CameraState, Trajectory};
use crate::vehicle::{GRAVITY_MPS2, Vehicle, VehicleError};
use flatness::{RigidBody, ThrustAxisStatus, flat_outputs};
use heading::{HeadingSettings, HeadingStatus, heading_from_look};
use nalgebra::{RealField, Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;

/// The vehicle state flatness gives for one instant of a camera trajectory. All vectors are
/// ENU (world) unless they say body (FLU: x forward, y left, z up).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FlatSample<T: RealField + Copy = f64> {
    /// Time from the start of the trajectory, s.
    pub t: f64,
    /// Look-from (vehicle and camera) position, m.
    pub position: Vector3<T>,
    /// Velocity, m/s.
    pub velocity: Vector3<T>,
    /// Acceleration, m/s².
    pub acceleration: Vector3<T>,
    /// Look-at point, m.
    pub look_at: Vector3<T>,
    /// ψ: ENU yaw, angle of body x from east, counter-clockwise, rad, in (−π, π]. For
    /// MAVLink use [`heading::yaw_ned_from_enu`].
    pub yaw_rad: T,
    /// ψ̇, rad/s (counter-clockwise positive).
    pub yaw_rate_radps: T,
    /// ψ̈, rad/s².
    pub yaw_acc_radps2: T,
    /// Which branch of the heading rule produced the yaw (see [`heading`]).
    pub heading: HeadingStatus,
    /// Attitude, rotation body FLU → ENU.
    pub attitude: UnitQuaternion<T>,
    /// ω = (p, q, r), body FLU, rad/s.
    pub body_rates_radps: Vector3<T>,
    /// ω̇, body FLU, rad/s².
    pub body_ang_acc_radps2: Vector3<T>,
    /// τ = I·ω̇ + ω × I·ω, body FLU, N·m.
    pub torque_nm: Vector3<T>,
    /// F⃗ = m·a − f_ext + m·g·ẑ, N.
    pub thrust_vector_n: Vector3<T>,
    /// ‖F⃗‖, total thrust along body z, N.
    pub thrust_total_n: T,
    /// Per-propeller thrust f = B⁺·[F, τ], N, motor order of [`crate::vehicle`].
    pub thrusts_n: [T; 4],
    /// Angle between body z and world up, rad.
    pub tilt_rad: T,
    /// Whether the thrust axis was defined (not free fall).
    pub thrust_axis: ThrustAxisStatus,
    /// Gimbal pitch relative to the horizon, rad: 0 level, −π/2 straight down.
    pub gimbal_pitch_rad: T,
}

/// A setting of the dynamics model that is out of range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// The vehicle model is invalid.
    #[error(transparent)]
    Vehicle(#[from] VehicleError),
    /// `heading.min_horizontal_distance_m` is not a finite positive number.
    #[error("heading.min_horizontal_distance_m must be a finite number > 0 (e.g. 1.0), got {0}")]
    HeadingDistance(f64),
    /// The external force has a non-finite component.
    #[error("external force must be finite (N, ENU), got {0:?}")]
    ExternalForce([f64; 3]),
}

/// The flatness model of one vehicle: mass properties, B⁺ (computed once), a constant
/// external force and the heading rule.
#[derive(Clone, Debug)]
pub struct Dynamics {
    vehicle: Vehicle,
    body: RigidBody<f64>,
    heading: HeadingSettings,
}

impl Dynamics {
    /// The model of a validated vehicle, with no external force and the default heading rule.
    pub fn new(vehicle: &Vehicle) -> Result<Self, DynamicsError> {
        vehicle.validate()?;
        Ok(Dynamics {
            vehicle: vehicle.clone(),
            body: RigidBody {
                mass: vehicle.mass_kg,
                inertia: vehicle.inertia(),
                allocation_pinv: vehicle.allocation_pinv(),
                external_force: Vector3::zeros(),
                gravity: GRAVITY_MPS2,
            },
            heading: HeadingSettings::default(),
        })
    }

    /// Sets a constant external force (drag, wind) acting on the vehicle, N, ENU.
    pub fn with_external_force(mut self, force_n: Vector3<f64>) -> Result<Self, DynamicsError> {
        if !force_n.iter().all(|c| c.is_finite()) {
            return Err(DynamicsError::ExternalForce(force_n.into()));
        }
        self.body.external_force = force_n;
        Ok(self)
    }

    /// Sets the heading rule.
    pub fn with_heading(mut self, settings: HeadingSettings) -> Result<Self, DynamicsError> {
        let d = settings.min_horizontal_distance_m;
        if !d.is_finite() || d <= 0.0 {
            return Err(DynamicsError::HeadingDistance(d));
        }
        self.heading = settings;
        Ok(self)
    }

    /// The vehicle this model was built from.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The constant external force, N, ENU.
    pub fn external_force_n(&self) -> Vector3<f64> {
        self.body.external_force
    }

    /// The heading rule in use.
    pub fn heading_settings(&self) -> &HeadingSettings {
        &self.heading
    }

    /// The flat sample of one camera state.
    pub fn sample(&self, state: &CameraState) -> FlatSample {
        self.sample_generic(state.t, &state.from, &state.at)
    }

    /// The flat sample of a trajectory at time `t`, s.
    pub fn sample_at(&self, trajectory: &dyn Trajectory, t: f64) -> FlatSample {
        self.sample(&trajectory.state(t))
    }

    /// The flat sample in any real scalar type (e.g. `num_dual::Dual64` for exact
    /// derivatives). `from` and `at` are the look-from and look-at points with their time
    /// derivatives 0..=4 (m, m/s, m/s², m/s³, m/s⁴, ENU); only derivatives 0..=2 of `at` are
    /// used. Allocation-free.
    pub fn sample_generic<T: RealField + Copy>(
        &self,
        t: f64,
        from: &[Vector3<T>; 5],
        at: &[Vector3<T>; 5],
    ) -> FlatSample<T> {
        let b = &self.body;
        let body = RigidBody {
            mass: nalgebra::convert(b.mass),
            inertia: b.inertia.cast(),
            allocation_pinv: b.allocation_pinv.cast(),
            external_force: b.external_force.cast(),
            gravity: nalgebra::convert(b.gravity),
        };
        let delta = [at[0] - from[0], at[1] - from[1], at[2] - from[2]];
        let heading = heading_from_look(&delta, &self.heading);
        let out = flat_outputs(&body, &from[2], &from[3], &from[4], &heading);
        FlatSample {
            t,
            position: from[0],
            velocity: from[1],
            acceleration: from[2],
            look_at: at[0],
            yaw_rad: heading.yaw,
            yaw_rate_radps: heading.rate,
            yaw_acc_radps2: heading.acc,
            heading: heading.status,
            attitude: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                out.rotation,
            )),
            body_rates_radps: out.body_rates,
            body_ang_acc_radps2: out.body_ang_acc,
            torque_nm: out.torque,
            thrust_vector_n: out.thrust_vector,
            thrust_total_n: out.thrust_total,
            thrusts_n: out.thrusts,
            tilt_rad: out.tilt,
            thrust_axis: out.axis,
            gimbal_pitch_rad: gimbal::gimbal_pitch(&delta[0]),
        }
    }
}

#[cfg(test)]
pub(crate) mod testing;

#[cfg(test)]
mod tests;

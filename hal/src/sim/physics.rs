//! Rigid-body quadrotor dynamics: the truth the simulated autopilot flies.
//!
//! World frame ENU about home (x east, y north, z up; the ground is the plane z = 0), body
//! frame FLU (x forward, y left, z up) as in [`planner_core::vehicle`]. The state is
//! integrated with classical RK4 at a fixed step; propeller thrusts follow their commands
//! through an optional first-order lag and are saturated at the vehicle's limits.
//!
//! Forces: gravity, the total propeller thrust along body +z, and aerodynamic drag on the
//! velocity relative to the air (wind), linear plus quadratic. Torques: the allocation
//! matrix B of the vehicle model and the gyroscopic term ω × Jω.
//!
//! Ground contact is a unilateral constraint at z = 0: the body never goes below the
//! ground, and while the propellers cannot lift it, it rests level (its yaw kept) with
//! zero velocity and rates.

use nalgebra::{Matrix4, UnitQuaternion, Vector3, Vector4};
use planner_core::vehicle::{GRAVITY_MPS2, Vehicle};

/// Tunables of the physical model that are not part of the vehicle's published figures.
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicsSettings {
    /// Time constant of each propeller's thrust response, s; 0 = thrust follows the
    /// command instantly. Default 0.015 s (a 10-inch propeller on a small ESC).
    pub motor_time_constant_s: f64,
    /// Linear drag coefficient on the air-relative velocity, N/(m/s). Default 0.05.
    pub drag_linear_nspm: f64,
    /// Quadratic drag coefficient, N/(m/s)². Default 0.01 (≈ 1.5 N at 10 m/s in total).
    pub drag_quadratic_ns2pm2: f64,
}

impl Default for PhysicsSettings {
    fn default() -> Self {
        PhysicsSettings {
            motor_time_constant_s: 0.015,
            drag_linear_nspm: 0.05,
            drag_quadratic_ns2pm2: 0.01,
        }
    }
}

/// The environment the body flies in.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Environment {
    /// Wind (velocity of the air) in ENU, m/s.
    pub wind_enu_mps: Vector3<f64>,
}

/// The true state of the vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyState {
    /// Position of the centre of mass, ENU about home, m.
    pub position_enu_m: Vector3<f64>,
    /// Velocity, ENU, m/s.
    pub velocity_enu_mps: Vector3<f64>,
    /// Attitude: rotation from body FLU to world ENU.
    pub attitude: UnitQuaternion<f64>,
    /// Angular velocity in body axes (FLU), rad/s.
    pub rate_body_radps: Vector3<f64>,
    /// Thrust each propeller is producing now (motor order of the vehicle model), N.
    pub motor_thrust_n: Vector4<f64>,
}

impl BodyState {
    /// At rest on the ground at `position_enu_m` (z is clamped to ≥ 0), facing `yaw_rad`
    /// (ENU, counter-clockwise from east).
    pub fn at_rest(position_enu_m: Vector3<f64>, yaw_rad: f64) -> Self {
        BodyState {
            position_enu_m: Vector3::new(
                position_enu_m.x,
                position_enu_m.y,
                position_enu_m.z.max(0.0),
            ),
            velocity_enu_mps: Vector3::zeros(),
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
            rate_body_radps: Vector3::zeros(),
            motor_thrust_n: Vector4::zeros(),
        }
    }

    /// Heading, rad, ENU (counter-clockwise from east), of the body x axis projected on
    /// the horizontal plane.
    pub fn yaw_rad(&self) -> f64 {
        let x = self.attitude * Vector3::x();
        x.y.atan2(x.x)
    }
}

/// Time derivative of the integrated part of [`BodyState`].
#[derive(Clone, Copy, Debug)]
struct Derivative {
    velocity: Vector3<f64>,
    acceleration: Vector3<f64>,
    quaternion_dot: nalgebra::Quaternion<f64>,
    angular_acceleration: Vector3<f64>,
    thrust_dot: Vector4<f64>,
}

/// A simulated quadrotor: vehicle parameters, physical settings and the true state.
#[derive(Clone, Debug)]
pub struct RigidBody {
    mass_kg: f64,
    inertia_kgm2: Vector3<f64>,
    allocation: Matrix4<f64>,
    thrust_min_n: f64,
    thrust_max_n: f64,
    settings: PhysicsSettings,
    state: BodyState,
    on_ground: bool,
}

impl RigidBody {
    /// A body of `vehicle` resting on the ground at `state`'s position.
    pub fn new(vehicle: &Vehicle, settings: PhysicsSettings, state: BodyState) -> Self {
        let on_ground = state.position_enu_m.z <= 0.0;
        RigidBody {
            mass_kg: vehicle.mass_kg,
            inertia_kgm2: vehicle.inertia(),
            allocation: vehicle.allocation(),
            thrust_min_n: vehicle.thrust_min_n,
            thrust_max_n: vehicle.thrust_max_n,
            settings,
            state,
            on_ground,
        }
    }

    /// The true state now.
    pub fn state(&self) -> &BodyState {
        &self.state
    }

    /// True while the body rests on the ground (the propellers cannot lift it).
    pub fn on_ground(&self) -> bool {
        self.on_ground
    }

    /// Replaces the state (tests and resets); the ground constraint is applied.
    pub fn set_state(&mut self, state: BodyState) {
        self.state = state;
        self.apply_ground_contact();
    }

    /// Specific force the propellers produce now (total thrust / mass along body z), m/s².
    pub fn thrust_acceleration_mps2(&self) -> f64 {
        self.state.motor_thrust_n.sum() / self.mass_kg
    }

    /// Advances the state by `dt_s` seconds (RK4) with each propeller commanded to
    /// `thrust_command_n` (N, clamped to the vehicle's thrust range).
    pub fn step(&mut self, dt_s: f64, thrust_command_n: &Vector4<f64>, env: &Environment) {
        let cmd = thrust_command_n.map(|f| {
            if f.is_finite() {
                f.clamp(self.thrust_min_n, self.thrust_max_n)
            } else {
                self.thrust_min_n
            }
        });
        let lagged = self.settings.motor_time_constant_s > 0.0;
        if !lagged {
            self.state.motor_thrust_n = cmd;
        }
        let s0 = self.state;
        let k1 = self.derivative(&s0, &cmd, env, lagged);
        let k2 = self.derivative(&add(&s0, &k1, 0.5 * dt_s), &cmd, env, lagged);
        let k3 = self.derivative(&add(&s0, &k2, 0.5 * dt_s), &cmd, env, lagged);
        let k4 = self.derivative(&add(&s0, &k3, dt_s), &cmd, env, lagged);
        let mut s = s0;
        let w = dt_s / 6.0;
        s.position_enu_m += (k1.velocity + 2.0 * k2.velocity + 2.0 * k3.velocity + k4.velocity) * w;
        s.velocity_enu_mps +=
            (k1.acceleration + 2.0 * k2.acceleration + 2.0 * k3.acceleration + k4.acceleration) * w;
        let q = s0.attitude.into_inner()
            + (k1.quaternion_dot
                + k2.quaternion_dot * 2.0
                + k3.quaternion_dot * 2.0
                + k4.quaternion_dot)
                * w;
        s.attitude = UnitQuaternion::new_normalize(q);
        s.rate_body_radps += (k1.angular_acceleration
            + 2.0 * k2.angular_acceleration
            + 2.0 * k3.angular_acceleration
            + k4.angular_acceleration)
            * w;
        if lagged {
            s.motor_thrust_n +=
                (k1.thrust_dot + 2.0 * k2.thrust_dot + 2.0 * k3.thrust_dot + k4.thrust_dot) * w;
            s.motor_thrust_n = s
                .motor_thrust_n
                .map(|f| f.clamp(self.thrust_min_n, self.thrust_max_n));
        }
        let previous = self.state.position_enu_m;
        self.state = s;
        if self.apply_ground_contact() {
            // Resting bodies do not slide: undo the horizontal motion of this step.
            self.state.position_enu_m.x = previous.x;
            self.state.position_enu_m.y = previous.y;
        }
    }

    /// Per-propeller thrusts that hover `vehicle` level (B⁻¹ · [m·g, 0, 0, 0]), N. Equal
    /// shares only when the propellers are symmetric about the centre of mass.
    pub fn hover_thrusts(vehicle: &Vehicle) -> Vector4<f64> {
        vehicle.allocation_pinv() * Vector4::new(vehicle.mass_kg * GRAVITY_MPS2, 0.0, 0.0, 0.0)
    }

    fn derivative(
        &self,
        s: &BodyState,
        cmd: &Vector4<f64>,
        env: &Environment,
        lagged: bool,
    ) -> Derivative {
        let wrench = self.allocation * s.motor_thrust_n;
        let thrust_world = s.attitude * Vector3::new(0.0, 0.0, wrench[0]);
        let air = s.velocity_enu_mps - env.wind_enu_mps;
        let drag = -air
            * (self.settings.drag_linear_nspm + self.settings.drag_quadratic_ns2pm2 * air.norm());
        let acceleration =
            (thrust_world + drag) / self.mass_kg - Vector3::new(0.0, 0.0, GRAVITY_MPS2);
        let w = s.rate_body_radps;
        let j = self.inertia_kgm2;
        let torque = Vector3::new(wrench[1], wrench[2], wrench[3]);
        let jw = j.component_mul(&w);
        let angular_acceleration = (torque - w.cross(&jw)).component_div(&j);
        let omega_q = nalgebra::Quaternion::new(0.0, w.x, w.y, w.z);
        let quaternion_dot = s.attitude.into_inner() * omega_q * 0.5;
        let thrust_dot = if lagged {
            (cmd - s.motor_thrust_n) / self.settings.motor_time_constant_s
        } else {
            Vector4::zeros()
        };
        Derivative {
            velocity: s.velocity_enu_mps,
            acceleration,
            quaternion_dot,
            angular_acceleration,
            thrust_dot,
        }
    }

    /// Enforces z ≥ 0; returns whether the body is resting on the ground.
    fn apply_ground_contact(&mut self) -> bool {
        let s = &mut self.state;
        if s.position_enu_m.z > 0.0 {
            self.on_ground = false;
            return false;
        }
        s.position_enu_m.z = 0.0;
        let lift = (s.attitude * Vector3::z()).z * s.motor_thrust_n.sum();
        if lift <= self.mass_kg * GRAVITY_MPS2 {
            // Resting: the ground carries the weight, friction stops sliding, the legs
            // level the body.
            let yaw = s.yaw_rad();
            s.velocity_enu_mps = Vector3::zeros();
            s.rate_body_radps = Vector3::zeros();
            s.attitude = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            self.on_ground = true;
        } else {
            if s.velocity_enu_mps.z < 0.0 {
                s.velocity_enu_mps.z = 0.0;
            }
            self.on_ground = false;
        }
        self.on_ground
    }
}

fn add(s: &BodyState, d: &Derivative, h: f64) -> BodyState {
    BodyState {
        position_enu_m: s.position_enu_m + d.velocity * h,
        velocity_enu_mps: s.velocity_enu_mps + d.acceleration * h,
        attitude: UnitQuaternion::new_normalize(s.attitude.into_inner() + d.quaternion_dot * h),
        rate_body_radps: s.rate_body_radps + d.angular_acceleration * h,
        motor_thrust_n: s.motor_thrust_n + d.thrust_dot * h,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 400.0;

    fn body(z: f64) -> RigidBody {
        let v = Vehicle::iris_plus();
        RigidBody::new(
            &v,
            PhysicsSettings::default(),
            BodyState::at_rest(Vector3::new(0.0, 0.0, z), 0.3),
        )
    }

    #[test]
    fn free_fall_matches_the_analytic_parabola() {
        let v = Vehicle::iris_plus();
        let settings = PhysicsSettings {
            motor_time_constant_s: 0.0,
            drag_linear_nspm: 0.0,
            drag_quadratic_ns2pm2: 0.0,
        };
        let mut b = RigidBody::new(
            &v,
            settings,
            BodyState::at_rest(Vector3::new(0.0, 0.0, 100.0), 0.0),
        );
        for _ in 0..400 {
            b.step(DT, &Vector4::zeros(), &Environment::default());
        }
        let z = b.state().position_enu_m.z;
        assert!((z - (100.0 - 0.5 * GRAVITY_MPS2)).abs() < 1e-9, "z = {z}");
        assert!((b.state().velocity_enu_mps.z + GRAVITY_MPS2).abs() < 1e-9);
    }

    #[test]
    fn hover_thrust_holds_altitude_exactly() {
        let v = Vehicle::iris_plus();
        let mut b = body(10.0);
        let cmd = RigidBody::hover_thrusts(&v);
        assert!((cmd.sum() - v.mass_kg * GRAVITY_MPS2).abs() < 1e-9);
        let mut s = *b.state();
        s.motor_thrust_n = cmd;
        b.set_state(s);
        for _ in 0..4000 {
            b.step(DT, &cmd, &Environment::default());
        }
        let st = b.state();
        assert!(
            (st.position_enu_m - Vector3::new(0.0, 0.0, 10.0)).norm() < 1e-9,
            "{:?}",
            st.position_enu_m
        );
        assert!(st.rate_body_radps.norm() < 1e-12);
    }

    #[test]
    fn a_torque_free_spin_keeps_its_rate_and_the_quaternion_stays_unit() {
        let mut b = body(50.0);
        let mut s = *b.state();
        s.rate_body_radps = Vector3::new(0.0, 0.0, 2.0);
        b.set_state(s);
        for _ in 0..400 {
            b.step(DT, &Vector4::zeros(), &Environment::default());
        }
        // Spinning about a principal axis: rate constant, yaw advances 2 rad in 1 s.
        let st = b.state();
        assert!((st.rate_body_radps - Vector3::new(0.0, 0.0, 2.0)).norm() < 1e-9);
        let expected = planner_wrap(0.3 + 2.0);
        assert!(
            (planner_wrap(st.yaw_rad() - expected)).abs() < 1e-6,
            "yaw {}",
            st.yaw_rad()
        );
        assert!((st.attitude.into_inner().norm() - 1.0).abs() < 1e-12);
    }

    fn planner_wrap(a: f64) -> f64 {
        crate::frames::wrap_pi(a)
    }

    #[test]
    fn motor_lag_is_first_order() {
        let v = Vehicle::iris_plus();
        let mut b = body(50.0);
        let cmd = Vector4::repeat(4.0);
        let tau = PhysicsSettings::default().motor_time_constant_s;
        let steps = (tau / DT).round() as usize;
        for _ in 0..steps {
            b.step(DT, &cmd, &Environment::default());
        }
        let f = b.state().motor_thrust_n[0];
        let expected = 4.0 * (1.0 - (-(steps as f64) * DT / tau).exp());
        assert!((f - expected).abs() < 1e-4, "{f} vs {expected}");
        let _ = v;
    }

    #[test]
    fn a_disarmed_vehicle_rests_on_the_ground_without_sinking() {
        let mut b = body(0.0);
        for _ in 0..4000 {
            b.step(
                DT,
                &Vector4::zeros(),
                &Environment {
                    wind_enu_mps: Vector3::new(5.0, 0.0, 0.0),
                },
            );
            assert_eq!(b.state().position_enu_m.z, 0.0);
        }
        let st = b.state();
        assert!(b.on_ground());
        assert_eq!(st.velocity_enu_mps, Vector3::zeros());
        assert_eq!(st.position_enu_m, Vector3::zeros());
        assert!((st.yaw_rad() - 0.3).abs() < 1e-12);
    }

    #[test]
    fn a_falling_body_stops_at_the_ground() {
        let mut b = body(2.0);
        for _ in 0..2000 {
            b.step(DT, &Vector4::zeros(), &Environment::default());
            assert!(b.state().position_enu_m.z >= 0.0);
        }
        assert!(b.on_ground());
        assert_eq!(b.state().velocity_enu_mps, Vector3::zeros());
    }

    #[test]
    fn full_thrust_lifts_off() {
        let v = Vehicle::iris_plus();
        let mut b = body(0.0);
        for _ in 0..400 {
            let f = RigidBody::hover_thrusts(&v);
            b.step(
                DT,
                &(f * (v.thrust_max_n / f.max())),
                &Environment::default(),
            );
        }
        assert!(!b.on_ground());
        assert!(b.state().position_enu_m.z > 1.0);
    }

    #[test]
    fn drag_gives_the_terminal_velocity_in_wind() {
        // Weightless check: hover thrust, wind 4 m/s east → the body drifts to the wind speed.
        let v = Vehicle::iris_plus();
        let settings = PhysicsSettings {
            motor_time_constant_s: 0.0,
            ..PhysicsSettings::default()
        };
        let mut b = RigidBody::new(
            &v,
            settings,
            BodyState::at_rest(Vector3::new(0.0, 0.0, 50.0), 0.0),
        );
        let cmd = RigidBody::hover_thrusts(&v);
        let env = Environment {
            wind_enu_mps: Vector3::new(4.0, 0.0, 0.0),
        };
        for _ in 0..400 * 120 {
            b.step(DT, &cmd, &env);
        }
        assert!(
            (b.state().velocity_enu_mps.x - 4.0).abs() < 0.05,
            "{}",
            b.state().velocity_enu_mps
        );
    }
}

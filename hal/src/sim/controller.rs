//! The cascaded multicopter controller of the simulated autopilot, modelled on ArduPilot's
//! AC_PosControl and AC_AttitudeControl:
//!
//! position (square-root shaping, P) → velocity (PI, plus velocity feed-forward) →
//! acceleration (plus acceleration feed-forward) → thrust vector (tilt limited) and
//! attitude → body rates (P plus rate feed-forward) → torques (P on rate error, gyroscopic
//! compensation) → per-propeller thrusts (B⁺ with saturation: roll/pitch first, then
//! collective, then yaw).
//!
//! A plain struct with `step(dt, state, command) -> output`: no threads, no I/O.

use super::physics::BodyState;
use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector2, Vector3, Vector4};
use planner_core::vehicle::{GRAVITY_MPS2, Vehicle};

/// What the autopilot asks the controller to do for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControlCommand {
    /// Disarmed: every propeller stopped.
    MotorsOff,
    /// Armed on the ground: propellers at idle spin, too little thrust to lift.
    Idle,
    /// Track a position / velocity / acceleration target.
    Track(TrackTarget),
    /// No horizontal position or velocity feedback (no GPS, or STABILIZE with centred
    /// sticks): keep the body level and hold a climb rate.
    Level {
        /// Climb rate, m/s (negative descends).
        climb_rate_mps: f64,
        /// Heading to hold, rad, ENU.
        yaw_rad: f64,
    },
}

/// A target for the translational loops, ENU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackTarget {
    /// Position to hold or track, m. `None`: the velocity loop alone.
    pub position_enu_m: Option<Vector3<f64>>,
    /// Velocity (feed-forward when a position is given), m/s. `None` with no position:
    /// acceleration only.
    pub velocity_enu_mps: Option<Vector3<f64>>,
    /// Acceleration feed-forward, m/s².
    pub acceleration_enu_mps2: Vector3<f64>,
    /// Heading, rad, ENU (counter-clockwise from east).
    pub yaw_rad: f64,
    /// Heading rate feed-forward, rad/s (counter-clockwise positive).
    pub yaw_rate_radps: f64,
}

impl TrackTarget {
    /// Hold `position_enu_m` facing `yaw_rad`.
    pub fn hold(position_enu_m: Vector3<f64>, yaw_rad: f64) -> Self {
        TrackTarget {
            position_enu_m: Some(position_enu_m),
            velocity_enu_mps: Some(Vector3::zeros()),
            acceleration_enu_mps2: Vector3::zeros(),
            yaw_rad,
            yaw_rate_radps: 0.0,
        }
    }
}

/// Gains and limits, with ArduPilot-like defaults for a 1.3 kg quadrotor.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerGains {
    /// Horizontal position P, 1/s (PSC_POSXY_P). Default 1.2.
    pub position_xy_p: f64,
    /// Vertical position P, 1/s (PSC_POSZ_P). Default 1.0.
    pub position_z_p: f64,
    /// Horizontal deceleration the position shaping plans with, m/s². Default 3.0.
    pub position_xy_accel_mps2: f64,
    /// Vertical deceleration the position shaping plans with, m/s². Default 2.5.
    pub position_z_accel_mps2: f64,
    /// Horizontal velocity P, 1/s (PSC_VELXY_P). Default 2.5.
    pub velocity_xy_p: f64,
    /// Horizontal velocity I, 1/s² (PSC_VELXY_I). Default 0.5.
    pub velocity_xy_i: f64,
    /// Vertical velocity P, 1/s. Default 4.0.
    pub velocity_z_p: f64,
    /// Vertical velocity I, 1/s². Default 1.0.
    pub velocity_z_i: f64,
    /// Magnitude limit of each velocity integrator, m/s². Default 2.0.
    pub velocity_i_max_mps2: f64,
    /// Roll/pitch angle P, 1/s (ATC_ANG_RLL_P). Default 8.
    pub angle_rp_p: f64,
    /// Yaw angle P, 1/s (ATC_ANG_YAW_P). Default 3.
    pub angle_yaw_p: f64,
    /// Roll/pitch rate limit, rad/s. Default 3.5.
    pub rate_rp_max_radps: f64,
    /// Yaw rate limit, rad/s. Default 1.5.
    pub rate_yaw_max_radps: f64,
    /// Roll/pitch rate P, 1/s (closed-loop rate bandwidth). Default 40.
    pub rate_rp_p: f64,
    /// Yaw rate P, 1/s. Default 10.
    pub rate_yaw_p: f64,
    /// Idle thrust of each propeller when armed on the ground, as a fraction of hover
    /// thrust (MOT_SPIN_ARM). Default 0.1.
    pub idle_fraction_of_hover: f64,
}

impl Default for ControllerGains {
    fn default() -> Self {
        ControllerGains {
            position_xy_p: 1.2,
            position_z_p: 1.0,
            position_xy_accel_mps2: 3.0,
            position_z_accel_mps2: 2.5,
            velocity_xy_p: 2.5,
            velocity_xy_i: 0.5,
            velocity_z_p: 4.0,
            velocity_z_i: 1.0,
            velocity_i_max_mps2: 2.0,
            angle_rp_p: 8.0,
            angle_yaw_p: 3.0,
            rate_rp_max_radps: 3.5,
            rate_yaw_max_radps: 1.5,
            rate_rp_p: 40.0,
            rate_yaw_p: 10.0,
            idle_fraction_of_hover: 0.1,
        }
    }
}

/// What one controller step produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlOutput {
    /// Thrust command of each propeller (vehicle motor order), N.
    pub motor_thrust_n: Vector4<f64>,
    /// Attitude the attitude loop aimed for (body FLU → ENU).
    pub attitude_target: UnitQuaternion<f64>,
    /// Acceleration the translational loops asked for, ENU, m/s² (after the tilt limit).
    pub acceleration_command_enu_mps2: Vector3<f64>,
    /// How the mixer met the demand.
    pub mixer: MixerStatus,
}

/// How the motor mixer met the wanted thrust and torques.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MixerStatus {
    /// Every propeller within its range: thrust and torques exactly as asked.
    Exact,
    /// Yaw torque reduced to keep roll, pitch and thrust.
    YawLimited,
    /// Collective thrust moved to make room for roll/pitch torque (yaw then reduced).
    ThrustLimited,
    /// Even roll/pitch torque had to be scaled down.
    RollPitchLimited,
    /// Motors commanded off or idle.
    Off,
}

/// The controller: vehicle limits, gains and the integrator state.
#[derive(Clone, Debug)]
pub struct Controller {
    gains: ControllerGains,
    mass_kg: f64,
    inertia_kgm2: Vector3<f64>,
    allocation_pinv: Matrix4<f64>,
    thrust_min_n: f64,
    thrust_max_n: f64,
    speed_max_xy_mps: f64,
    climb_max_mps: f64,
    descent_max_mps: f64,
    tilt_max_rad: f64,
    velocity_integrator: Vector3<f64>,
}

impl Controller {
    /// A controller for `vehicle`.
    pub fn new(vehicle: &Vehicle, gains: ControllerGains) -> Self {
        Controller {
            gains,
            mass_kg: vehicle.mass_kg,
            inertia_kgm2: vehicle.inertia(),
            allocation_pinv: vehicle.allocation_pinv(),
            thrust_min_n: vehicle.thrust_min_n,
            thrust_max_n: vehicle.thrust_max_n,
            speed_max_xy_mps: vehicle.speed_max_horizontal_mps,
            climb_max_mps: vehicle.climb_max_mps,
            descent_max_mps: vehicle.descent_max_mps,
            tilt_max_rad: vehicle.tilt_max_rad,
            velocity_integrator: Vector3::zeros(),
        }
    }

    /// The gains in use.
    pub fn gains(&self) -> &ControllerGains {
        &self.gains
    }

    /// Clears the integrators (on arming and on landing).
    pub fn reset(&mut self) {
        self.velocity_integrator = Vector3::zeros();
    }

    /// One control step of `dt_s` seconds from the true `state`.
    pub fn step(
        &mut self,
        dt_s: f64,
        state: &BodyState,
        command: &ControlCommand,
    ) -> ControlOutput {
        match command {
            ControlCommand::MotorsOff => {
                self.reset();
                ControlOutput {
                    motor_thrust_n: Vector4::repeat(self.thrust_min_n),
                    attitude_target: state.attitude,
                    acceleration_command_enu_mps2: Vector3::zeros(),
                    mixer: MixerStatus::Off,
                }
            }
            ControlCommand::Idle => {
                self.reset();
                let idle = (self.gains.idle_fraction_of_hover * self.mass_kg * GRAVITY_MPS2 / 4.0)
                    .clamp(self.thrust_min_n, self.thrust_max_n);
                ControlOutput {
                    motor_thrust_n: Vector4::repeat(idle),
                    attitude_target: state.attitude,
                    acceleration_command_enu_mps2: Vector3::zeros(),
                    mixer: MixerStatus::Off,
                }
            }
            ControlCommand::Track(t) => {
                let accel = self.translational(dt_s, state, t);
                self.attitude_and_mix(state, accel, t.yaw_rad, t.yaw_rate_radps)
            }
            ControlCommand::Level {
                climb_rate_mps,
                yaw_rad,
            } => {
                let vz = climb_rate_mps.clamp(-self.descent_max_mps, self.climb_max_mps);
                let err = vz - state.velocity_enu_mps.z;
                let az = self.gains.velocity_z_p * err + self.integrate_z(dt_s, err);
                self.attitude_and_mix(state, Vector3::new(0.0, 0.0, az), *yaw_rad, 0.0)
            }
        }
    }

    fn integrate_z(&mut self, dt_s: f64, err: f64) -> f64 {
        let lim = self.gains.velocity_i_max_mps2;
        self.velocity_integrator.z =
            (self.velocity_integrator.z + self.gains.velocity_z_i * err * dt_s).clamp(-lim, lim);
        self.velocity_integrator.z
    }

    /// Position and velocity loops: the acceleration wanted, ENU, m/s².
    fn translational(&mut self, dt_s: f64, s: &BodyState, t: &TrackTarget) -> Vector3<f64> {
        let g = &self.gains;
        let p = s.position_enu_m;
        let v = s.velocity_enu_mps;
        let velocity = match (t.position_enu_m, t.velocity_enu_mps) {
            (Some(target), ff) => {
                let ff = ff.unwrap_or_else(Vector3::zeros);
                let e = target - p;
                let exy = sqrt_controller_2d(
                    Vector2::new(e.x, e.y),
                    g.position_xy_p,
                    g.position_xy_accel_mps2,
                );
                let ez = sqrt_controller(e.z, g.position_z_p, g.position_z_accel_mps2);
                Some(ff + Vector3::new(exy.x, exy.y, ez))
            }
            (None, Some(vel)) => Some(vel),
            (None, None) => None,
        };
        let Some(mut vc) = velocity else {
            self.velocity_integrator = Vector3::zeros();
            return t.acceleration_enu_mps2;
        };
        let hxy = Vector2::new(vc.x, vc.y);
        let n = hxy.norm();
        if n > self.speed_max_xy_mps {
            let k = self.speed_max_xy_mps / n;
            vc.x *= k;
            vc.y *= k;
        }
        vc.z = vc.z.clamp(-self.descent_max_mps, self.climb_max_mps);
        let e = vc - v;
        let lim = g.velocity_i_max_mps2;
        let i_gain = Vector3::new(g.velocity_xy_i, g.velocity_xy_i, g.velocity_z_i);
        let p_gain = Vector3::new(g.velocity_xy_p, g.velocity_xy_p, g.velocity_z_p);
        let before = self.velocity_integrator;
        self.velocity_integrator += i_gain.component_mul(&e) * dt_s;
        // Anti-windup: no horizontal integration while the tilt limit clips the demand.
        let demand = t.acceleration_enu_mps2 + p_gain.component_mul(&e) + self.velocity_integrator;
        if demand.x.hypot(demand.y) > GRAVITY_MPS2 * self.tilt_max_rad.tan() {
            self.velocity_integrator.x = before.x;
            self.velocity_integrator.y = before.y;
        }
        let ixy = Vector2::new(self.velocity_integrator.x, self.velocity_integrator.y);
        if ixy.norm() > lim {
            let k = lim / ixy.norm();
            self.velocity_integrator.x *= k;
            self.velocity_integrator.y *= k;
        }
        self.velocity_integrator.z = self.velocity_integrator.z.clamp(-lim, lim);
        t.acceleration_enu_mps2 + p_gain.component_mul(&e) + self.velocity_integrator
    }

    /// Thrust vector, attitude, rate loops and the mixer.
    fn attitude_and_mix(
        &self,
        s: &BodyState,
        accel: Vector3<f64>,
        yaw_rad: f64,
        yaw_rate_radps: f64,
    ) -> ControlOutput {
        let g = &self.gains;
        // Thrust vector per unit mass; vertical first, then tilt-limited horizontal.
        let mut f = accel + Vector3::new(0.0, 0.0, GRAVITY_MPS2);
        f.z = f.z.max(0.1 * GRAVITY_MPS2);
        let hmax = f.z * self.tilt_max_rad.tan();
        let h = Vector2::new(f.x, f.y);
        if h.norm() > hmax {
            let k = hmax / h.norm();
            f.x *= k;
            f.y *= k;
        }
        let z_des = f.normalize();
        let x_c = Vector3::new(yaw_rad.cos(), yaw_rad.sin(), 0.0);
        let y_des = z_des.cross(&x_c).normalize();
        let x_des = y_des.cross(&z_des);
        let r_des = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x_des, y_des, z_des]));
        let q_des = UnitQuaternion::from_rotation_matrix(&r_des);

        // Attitude error in body axes, the shortest way round.
        let q_err = s.attitude.inverse() * q_des;
        let e = q_err.scaled_axis();
        let rate_ff = s.attitude.inverse() * Vector3::new(0.0, 0.0, yaw_rate_radps);
        let mut w_cmd =
            Vector3::new(g.angle_rp_p * e.x, g.angle_rp_p * e.y, g.angle_yaw_p * e.z) + rate_ff;
        w_cmd.x = w_cmd.x.clamp(-g.rate_rp_max_radps, g.rate_rp_max_radps);
        w_cmd.y = w_cmd.y.clamp(-g.rate_rp_max_radps, g.rate_rp_max_radps);
        w_cmd.z = w_cmd.z.clamp(-g.rate_yaw_max_radps, g.rate_yaw_max_radps);

        let w = s.rate_body_radps;
        let j = self.inertia_kgm2;
        let k_rate = Vector3::new(g.rate_rp_p, g.rate_rp_p, g.rate_yaw_p);
        let torque =
            j.component_mul(&k_rate.component_mul(&(w_cmd - w))) + w.cross(&j.component_mul(&w));

        // Collective along the current body z.
        let body_z = s.attitude * Vector3::z();
        let thrust = (self.mass_kg * f.dot(&body_z)).max(0.0);
        let (motor_thrust_n, mixer) = self.mix(thrust, torque);
        let accel_cmd = f - Vector3::new(0.0, 0.0, GRAVITY_MPS2);
        ControlOutput {
            motor_thrust_n,
            attitude_target: q_des,
            acceleration_command_enu_mps2: accel_cmd,
            mixer,
        }
    }

    /// Per-propeller thrusts for a total thrust (N) and body torque (N·m), saturated with
    /// ArduPilot's priorities: roll/pitch, then collective, then yaw.
    pub fn mix(&self, thrust_n: f64, torque_nm: Vector3<f64>) -> (Vector4<f64>, MixerStatus) {
        let (lo, hi) = (self.thrust_min_n, self.thrust_max_n);
        let b = &self.allocation_pinv;
        // Thrust shares of each propeller per newton of collective (equal only for a
        // layout symmetric about the centre of mass).
        let per_newton = b * Vector4::new(1.0, 0.0, 0.0, 0.0);
        let mut rp = b * Vector4::new(0.0, torque_nm.x, torque_nm.y, 0.0);
        let yaw = b * Vector4::new(0.0, 0.0, 0.0, torque_nm.z);
        let mut status = MixerStatus::Exact;
        // Room for roll/pitch: with the collective at its best, every propeller must fit.
        let span = rp.max() - rp.min();
        if span > hi - lo {
            rp *= (hi - lo) / span;
            status = MixerStatus::RollPitchLimited;
        }
        // Collective: the range of total thrust that keeps every propeller in range.
        let (mut c_lo, mut c_hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..4 {
            let u = per_newton[i];
            if u > 1e-12 {
                c_lo = c_lo.max((lo - rp[i]) / u);
                c_hi = c_hi.min((hi - rp[i]) / u);
            }
        }
        let c = if c_lo <= c_hi {
            thrust_n.clamp(c_lo, c_hi)
        } else {
            0.5 * (c_lo + c_hi)
        };
        if (c - thrust_n).abs() > 1e-9 && status == MixerStatus::Exact {
            status = MixerStatus::ThrustLimited;
        }
        let with_rp = per_newton * c + rp;
        // Yaw: the largest share s ∈ [0, 1] that keeps every propeller in range.
        let mut share: f64 = 1.0;
        for i in 0..4 {
            let y = yaw[i];
            if y > 0.0 {
                share = share.min(((hi - with_rp[i]) / y).max(0.0));
            } else if y < 0.0 {
                share = share.min(((lo - with_rp[i]) / y).max(0.0));
            }
        }
        if share < 1.0 && status == MixerStatus::Exact {
            status = MixerStatus::YawLimited;
        }
        let f = (with_rp + yaw * share).map(|x| x.clamp(lo, hi));
        (f, status)
    }
}

/// ArduPilot's square-root controller: P near the target, and far from it the speed from
/// which `accel_max` (m/s²) brakes exactly to the target. Returns a velocity, m/s.
pub fn sqrt_controller(error: f64, p: f64, accel_max: f64) -> f64 {
    if accel_max <= 0.0 || p <= 0.0 {
        return error * p;
    }
    let linear = accel_max / (p * p);
    if error.abs() <= linear {
        error * p
    } else {
        error.signum() * (2.0 * accel_max * (error.abs() - 0.5 * linear)).sqrt()
    }
}

/// [`sqrt_controller`] on the magnitude of a horizontal error vector.
pub fn sqrt_controller_2d(error: Vector2<f64>, p: f64, accel_max: f64) -> Vector2<f64> {
    let n = error.norm();
    if n < 1e-12 {
        return Vector2::zeros();
    }
    error * (sqrt_controller(n, p, accel_max) / n)
}

#[cfg(test)]
mod tests {
    use super::super::physics::{Environment, PhysicsSettings, RigidBody};
    use super::*;
    use std::f64::consts::TAU;

    const DT: f64 = 1.0 / 400.0;

    struct Rig {
        body: RigidBody,
        ctl: Controller,
        env: Environment,
    }

    impl Rig {
        fn hovering_at(p: Vector3<f64>) -> Rig {
            let v = Vehicle::iris_plus();
            let mut s = BodyState::at_rest(p, 0.0);
            s.motor_thrust_n = RigidBody::hover_thrusts(&v);
            Rig {
                body: RigidBody::new(&v, PhysicsSettings::default(), s),
                ctl: Controller::new(&v, ControllerGains::default()),
                env: Environment::default(),
            }
        }
        fn step(&mut self, cmd: &ControlCommand) -> ControlOutput {
            let out = self.ctl.step(DT, self.body.state(), cmd);
            self.body.step(DT, &out.motor_thrust_n, &self.env);
            out
        }
    }

    #[test]
    fn hover_holds_position_with_equal_thrust_of_mg_over_4() {
        let v = Vehicle::iris_plus();
        let p = Vector3::new(3.0, -2.0, 10.0);
        let mut rig = Rig::hovering_at(p);
        let cmd = ControlCommand::Track(TrackTarget::hold(p, 0.0));
        let mut out = rig.step(&cmd);
        for _ in 0..400 * 10 {
            out = rig.step(&cmd);
        }
        let s = rig.body.state();
        assert!((s.position_enu_m - p).norm() < 1e-3, "{}", s.position_enu_m);
        // Steady thrust: B⁻¹·[m·g, 0, 0, 0] per propeller, m·g in total (m·g/4 each when the
        // layout is symmetric about the centre of mass).
        let hover = RigidBody::hover_thrusts(&v);
        for i in 0..4 {
            assert!(
                (out.motor_thrust_n[i] - hover[i]).abs() < 1e-3,
                "{} vs {hover}",
                out.motor_thrust_n
            );
        }
        assert!((out.motor_thrust_n.sum() - v.mass_kg * GRAVITY_MPS2).abs() < 1e-3);
        assert_eq!(out.mixer, MixerStatus::Exact);
    }

    #[test]
    fn a_5_m_step_settles_with_bounded_overshoot() {
        let start = Vector3::new(0.0, 0.0, 10.0);
        let goal = Vector3::new(5.0, 0.0, 10.0);
        let mut rig = Rig::hovering_at(start);
        let cmd = ControlCommand::Track(TrackTarget::hold(goal, 0.0));
        let mut max_x: f64 = 0.0;
        let mut max_dz: f64 = 0.0;
        let mut settled_at = None;
        for k in 0..400 * 10 {
            rig.step(&cmd);
            let p = rig.body.state().position_enu_m;
            max_x = max_x.max(p.x);
            max_dz = max_dz.max((p.z - 10.0).abs());
            if (p - goal).norm() > 0.1 {
                settled_at = None;
            } else if settled_at.is_none() {
                settled_at = Some(k as f64 * DT);
            }
        }
        let overshoot = max_x - 5.0;
        let settled = settled_at.expect("never settled within 0.1 m");
        eprintln!(
            "5 m step: overshoot {:.3} m, settled within 0.1 m after {settled:.2} s",
            max_x - 5.0
        );
        assert!(overshoot < 0.25, "overshoot {overshoot} m");
        assert!(settled < 6.0, "settled after {settled} s");
        assert!(max_dz < 0.3, "altitude disturbed by {max_dz} m");
    }

    #[test]
    fn a_vertical_step_respects_the_climb_limit() {
        let v = Vehicle::iris_plus();
        let mut rig = Rig::hovering_at(Vector3::new(0.0, 0.0, 5.0));
        let cmd = ControlCommand::Track(TrackTarget::hold(Vector3::new(0.0, 0.0, 25.0), 0.0));
        let mut vz_max: f64 = 0.0;
        for _ in 0..400 * 15 {
            rig.step(&cmd);
            vz_max = vz_max.max(rig.body.state().velocity_enu_mps.z);
        }
        assert!(vz_max <= v.climb_max_mps + 0.2, "climbed at {vz_max} m/s");
        assert!((rig.body.state().position_enu_m.z - 25.0).abs() < 0.1);
    }

    #[test]
    fn tracks_a_feasible_circle_with_feed_forward_within_30_cm() {
        // Radius 10 m at 4 m/s: centripetal 1.6 m/s², well inside the 30° tilt limit.
        let (r, speed, h) = (10.0, 4.0, 15.0);
        let w = speed / r;
        let at = |t: f64| {
            let (s, c) = (w * t).sin_cos();
            let p = Vector3::new(r * c, r * s, h);
            let v = Vector3::new(-r * w * s, r * w * c, 0.0);
            let a = Vector3::new(-r * w * w * c, -r * w * w * s, 0.0);
            let yaw = w * t + std::f64::consts::FRAC_PI_2;
            (p, v, a, yaw)
        };
        let (p0, ..) = at(0.0);
        let mut rig = Rig::hovering_at(p0);
        rig.body.set_state({
            let mut s = *rig.body.state();
            s.attitude = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
            s
        });
        let period = TAU / w;
        let steps = (2.0 * period / DT) as usize;
        let mut worst: f64 = 0.0;
        for k in 0..steps {
            let t = k as f64 * DT;
            let (p, v, a, yaw) = at(t);
            let cmd = ControlCommand::Track(TrackTarget {
                position_enu_m: Some(p),
                velocity_enu_mps: Some(v),
                acceleration_enu_mps2: a,
                yaw_rad: yaw,
                yaw_rate_radps: w,
            });
            rig.step(&cmd);
            if t > 5.0 {
                worst = worst.max((rig.body.state().position_enu_m - p).norm());
            }
        }
        eprintln!("circle r = {r} m at {speed} m/s: worst tracking error {worst:.4} m after 5 s");
        assert!(worst < 0.3, "tracking error {worst} m");
    }

    #[test]
    fn holds_position_in_wind_through_the_integrator() {
        let p = Vector3::new(0.0, 0.0, 10.0);
        let mut rig = Rig::hovering_at(p);
        rig.env.wind_enu_mps = Vector3::new(6.0, -3.0, 0.0);
        let cmd = ControlCommand::Track(TrackTarget::hold(p, 1.0));
        for _ in 0..400 * 40 {
            rig.step(&cmd);
        }
        let s = rig.body.state();
        assert!((s.position_enu_m - p).norm() < 0.05, "{}", s.position_enu_m);
        assert!((crate::frames::wrap_pi(s.yaw_rad() - 1.0)).abs() < 0.01);
    }

    #[test]
    fn mixer_gives_up_yaw_before_roll_and_pitch() {
        let v = Vehicle::iris_plus();
        let ctl = Controller::new(&v, ControllerGains::default());
        let hover = v.mass_kg * GRAVITY_MPS2;
        let (f, status) = ctl.mix(hover, Vector3::new(0.2, 0.0, 1.0));
        assert_eq!(status, MixerStatus::YawLimited);
        for x in f.iter() {
            assert!(*x >= v.thrust_min_n - 1e-12 && *x <= v.thrust_max_n + 1e-12);
        }
        let wrench = v.allocation() * f;
        assert!(
            (wrench[0] - hover).abs() < 1e-9,
            "collective kept: {wrench}"
        );
        assert!((wrench[1] - 0.2).abs() < 1e-9, "roll kept: {wrench}");
        assert!(wrench[3] > 0.0 && wrench[3] < 1.0);
        let (_, exact) = ctl.mix(hover, Vector3::new(0.01, -0.01, 0.005));
        assert_eq!(exact, MixerStatus::Exact);
    }

    #[test]
    fn sqrt_controller_is_continuous_and_brakes_kinematically() {
        let (p, a) = (1.2, 3.0);
        let lin = a / (p * p);
        let below = sqrt_controller(lin - 1e-9, p, a);
        let above = sqrt_controller(lin + 1e-9, p, a);
        assert!((below - above).abs() < 1e-6);
        // Far away, v² = 2·a·(d − lin/2).
        let v = sqrt_controller(20.0, p, a);
        assert!((v * v - 2.0 * a * (20.0 - 0.5 * lin)).abs() < 1e-9);
        assert_eq!(sqrt_controller(-20.0, p, a), -v);
    }
}

//! The vehicle's limits on a camera trajectory, evaluated without the library's flatness
//! (`planner_core::dynamics`) or its grid check (`planner_core::feasibility`), for the tests
//! that must not take a trajectory's feasibility from the code that made it.
//!
//! Only positions are read: the look-from and look-at points of `state(t)` (derivatives 0),
//! on a uniform grid of step `h`. Velocity and acceleration are central differences of the
//! look-from position; the attitude at each instant is rebuilt from the thrust direction
//! and the heading towards the look-at point (body z along m·(a + g·ẑ), body x as close to
//! the heading as that allows); the body rates are the skew part of Rᵀ·Ṙ and the angular
//! acceleration their central difference, both with Ṙ and ω̇ differenced on the grid. The
//! torque I·ω̇ + ω × I·ω and the total thrust then give each propeller's thrust through the
//! allocation matrix written here from the motor table of `planner_core::vehicle` (inverted,
//! not pseudo-inverted). Truncation errors are O(h²); h = 5 ms keeps them below a millinewton
//! on the scan trajectories (see `scan_trajectory.rs`, which compares them with flatness).

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};
use planner_core::trajectory::Trajectory;
use planner_core::vehicle::{GRAVITY_MPS2, Vehicle};

/// Default grid step, s: a quarter of the 0.02 s the scan timing and the feasibility check
/// sample at.
pub const STEP_S: f64 = 0.005;

/// What the finite differences give at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// s.
    pub t: f64,
    /// ‖v_xy‖, m/s.
    pub speed_horizontal_mps: f64,
    /// v_z, m/s (negative descending).
    pub vertical_mps: f64,
    /// Angle of body z from world up, rad.
    pub tilt_rad: f64,
    /// Total thrust, N.
    pub thrust_total_n: f64,
    /// Thrust of each propeller, N, motor order of `planner_core::vehicle`.
    pub thrusts_n: [f64; 4],
    /// Pitch of the look (look-at − look-from) above the horizon, rad.
    pub look_pitch_rad: f64,
}

/// A limit broken at a sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Broken {
    /// Which limit: "thrust_min[i]", "thrust_max[i]", "speed_horizontal", "climb",
    /// "descent", "tilt", "gimbal_pitch".
    pub what: String,
    /// s.
    pub t: f64,
    /// The value (SI).
    pub value: f64,
    /// The limit (SI).
    pub limit: f64,
}

/// Every sample of `trajectory` on the grid of step ≤ `h` s over [0, duration], for
/// `vehicle` (no external force).
pub fn samples(trajectory: &dyn Trajectory, vehicle: &Vehicle, h: f64) -> Vec<Sample> {
    let duration = trajectory.duration();
    let n = ((duration / h).ceil() as usize).max(1);
    let h = duration / n as f64;
    // Positions at k = −3 ..= n + 3 (index k + 3); the camera is at rest outside [0, T].
    let (from, look): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = (0..n + 7)
        .map(|i| {
            let t = ((i as f64 - 3.0) * h).clamp(0.0, duration);
            let s = trajectory.state(t);
            (s.from[0], s.at[0] - s.from[0])
        })
        .unzip();
    let m = vehicle.mass_kg;
    let up = Vector3::z();
    // Accelerations and attitudes at k = −2 ..= n + 2 (index k + 3, so 1 ..= n + 5).
    let acc = |i: usize| (from[i + 1] - 2.0 * from[i] + from[i - 1]) / (h * h);
    let attitude = |i: usize| {
        let z = (acc(i) + up * GRAVITY_MPS2).normalize();
        let psi = look[i].y.atan2(look[i].x);
        let xc = Vector3::new(psi.cos(), psi.sin(), 0.0);
        let y = z.cross(&xc).normalize();
        let x = y.cross(&z);
        Matrix3::from_columns(&[x, y, z])
    };
    let r: Vec<Matrix3<f64>> = (0..n + 7)
        .map(|i| {
            if (1..=n + 5).contains(&i) {
                attitude(i)
            } else {
                Matrix3::identity()
            }
        })
        .collect();
    // Body rates at k = −1 ..= n + 1: the skew part of Rᵀ·Ṙ.
    let rate = |i: usize| {
        let w = r[i].transpose() * (r[i + 1] - r[i - 1]) / (2.0 * h);
        Vector3::new(
            w[(2, 1)] - w[(1, 2)],
            w[(0, 2)] - w[(2, 0)],
            w[(1, 0)] - w[(0, 1)],
        ) / 2.0
    };
    let b_inv = allocation(vehicle)
        .try_inverse()
        .expect("the quad-X allocation matrix is invertible");
    let inertia = Vector3::from(vehicle.inertia_kgm2);
    (0..=n)
        .map(|k| {
            let i = k + 3;
            let v = (from[i + 1] - from[i - 1]) / (2.0 * h);
            let f = (acc(i) + up * GRAVITY_MPS2) * m;
            let z = f / f.norm();
            let omega = rate(i);
            let omega_dot = (rate(i + 1) - rate(i - 1)) / (2.0 * h);
            let torque =
                inertia.component_mul(&omega_dot) + omega.cross(&inertia.component_mul(&omega));
            let u = b_inv * Vector4::new(f.norm(), torque.x, torque.y, torque.z);
            let l = look[i];
            Sample {
                t: k as f64 * h,
                speed_horizontal_mps: v.x.hypot(v.y),
                vertical_mps: v.z,
                tilt_rad: z.x.hypot(z.y).atan2(z.z),
                thrust_total_n: f.norm(),
                thrusts_n: [u[0], u[1], u[2], u[3]],
                look_pitch_rad: l.z.atan2(l.x.hypot(l.y)),
            }
        })
        .collect()
}

/// `[F, τx, τy, τz]ᵀ = B·f` for the four propellers of the motor table: front right at α
/// from +x and front left at α, rear left and rear right at β from −x, all at the arm
/// length; thrust along body z, so a propeller at (x, y) gives torque (y·f, −x·f); yaw
/// reaction −γ·f for the counter-clockwise ones (0 and 1), +γ·f for the others.
pub fn allocation(vehicle: &Vehicle) -> Matrix4<f64> {
    let d = vehicle.arm_m;
    let (sa, ca) = vehicle.alpha_rad.sin_cos();
    let (sb, cb) = vehicle.beta_rad.sin_cos();
    let at = [
        (d * ca, -d * sa),
        (-d * cb, d * sb),
        (d * ca, d * sa),
        (-d * cb, -d * sb),
    ];
    let spin = [-1.0, -1.0, 1.0, 1.0];
    let g = vehicle.yaw_torque_per_thrust_m;
    Matrix4::from_fn(|row, p| match row {
        0 => 1.0,
        1 => at[p].1,
        2 => -at[p].0,
        _ => spin[p] * g,
    })
}

/// Every limit of `vehicle` broken by more than `slack` (SI: N, m/s, rad) at `samples`,
/// the gimbal's pitch range included.
pub fn broken(samples: &[Sample], vehicle: &Vehicle, slack: f64) -> Vec<Broken> {
    let mut out = Vec::new();
    let mut over = |what: String, t: f64, value: f64, limit: f64, upper: bool| {
        let excess = if upper { value - limit } else { limit - value };
        if excess > slack {
            out.push(Broken {
                what,
                t,
                value,
                limit,
            });
        }
    };
    for s in samples {
        for (p, &f) in s.thrusts_n.iter().enumerate() {
            over(
                format!("thrust_min[{p}]"),
                s.t,
                f,
                vehicle.thrust_min_n,
                false,
            );
            over(
                format!("thrust_max[{p}]"),
                s.t,
                f,
                vehicle.thrust_max_n,
                true,
            );
        }
        let v = vehicle;
        over(
            "speed_horizontal".into(),
            s.t,
            s.speed_horizontal_mps,
            v.speed_max_horizontal_mps,
            true,
        );
        over("climb".into(), s.t, s.vertical_mps, v.climb_max_mps, true);
        over(
            "descent".into(),
            s.t,
            -s.vertical_mps,
            v.descent_max_mps,
            true,
        );
        over("tilt".into(), s.t, s.tilt_rad, v.tilt_max_rad, true);
        over(
            "gimbal_pitch".into(),
            s.t,
            s.look_pitch_rad,
            v.gimbal_pitch_rad[0],
            false,
        );
        over(
            "gimbal_pitch".into(),
            s.t,
            s.look_pitch_rad,
            v.gimbal_pitch_rad[1],
            true,
        );
    }
    out
}

/// Slack of [`assert_within_limits`], SI: above the differences' error (a millinewton) and
/// far below what a timing made for another vehicle breaks the limits by.
pub const SLACK: f64 = 1e-2;

/// Panics, naming the first broken limit and counting the rest, unless `trajectory` keeps
/// every limit of `vehicle` (within [`SLACK`]) at every [`STEP_S`] sample. Returns the samples.
pub fn assert_within_limits(
    what: &str,
    trajectory: &dyn Trajectory,
    vehicle: &Vehicle,
) -> Vec<Sample> {
    let s = samples(trajectory, vehicle, STEP_S);
    let b = broken(&s, vehicle, SLACK);
    assert!(
        b.is_empty(),
        "{what}: {} samples of {} break a limit by finite differences; first {:?}",
        b.len(),
        s.len(),
        b.first()
    );
    s
}

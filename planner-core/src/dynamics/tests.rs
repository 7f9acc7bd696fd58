//! Analytic, finite-difference and property tests of the flatness model.

use super::testing::{Analytic, Path, Wave, wiggle};
use super::*;
use crate::dynamics::heading::wrap_pi;
use nalgebra::{Matrix3, Vector4};
use num_dual::Dual64;
use proptest::prelude::*;

const G: f64 = GRAVITY_MPS2;

fn iris() -> Dynamics {
    Dynamics::new(&Vehicle::iris_plus()).unwrap()
}

/// A symmetric X quad (all arms at 45°): its centre of mass is centred between the
/// propellers, so hover takes m·g/4 on each. (The IRIS+ preset's V geometry, α = 35° and
/// β = 55° at one arm length, puts the front propellers further from the centre of mass than
/// the rear ones, so its hover thrusts differ front to rear.)
fn x_quad() -> Dynamics {
    let mut v = Vehicle::iris_plus();
    v.name = "x-quad".into();
    v.alpha_rad = 45f64.to_radians();
    v.beta_rad = 45f64.to_radians();
    Dynamics::new(&v).unwrap()
}

fn rotation(s: &FlatSample) -> Matrix3<f64> {
    s.attitude.to_rotation_matrix().into_inner()
}

/// ω from R(t ± h): vee(Rᵀ·Ṙ).
fn fd_body_rates(d: &Dynamics, traj: &dyn Trajectory, t: f64, h: f64) -> Vector3<f64> {
    let r = rotation(&d.sample_at(traj, t));
    let r_dot =
        (rotation(&d.sample_at(traj, t + h)) - rotation(&d.sample_at(traj, t - h))) / (2.0 * h);
    let w = r.transpose() * r_dot;
    Vector3::new(
        w[(2, 1)] - w[(1, 2)],
        w[(0, 2)] - w[(2, 0)],
        w[(1, 0)] - w[(0, 1)],
    ) / 2.0
}

fn fd_ang_acc(d: &Dynamics, traj: &dyn Trajectory, t: f64, h: f64) -> Vector3<f64> {
    (d.sample_at(traj, t + h).body_rates_radps - d.sample_at(traj, t - h).body_rates_radps)
        / (2.0 * h)
}

fn assert_wrench_consistent(d: &Dynamics, s: &FlatSample) {
    let f = Vector4::from(s.thrusts_n);
    let wrench = d.vehicle().allocation() * f;
    let want = Vector4::new(
        s.thrust_total_n,
        s.torque_nm.x,
        s.torque_nm.y,
        s.torque_nm.z,
    );
    assert!(
        (wrench - want).norm() < 1e-9 * (1.0 + want.norm()),
        "B·f = {wrench}, want {want}"
    );
}

#[test]
fn hover_is_equal_thrust_level_and_still() {
    let d = x_quad();
    let v = d.vehicle().clone();
    let s = d.sample(&CameraState::at_rest(
        2.0,
        Vector3::new(1.0, 2.0, 10.0),
        Vector3::new(1.0, 12.0, 0.0),
    ));
    assert_eq!(s.t, 2.0);
    for f in s.thrusts_n {
        assert!((f - v.mass_kg * G / 4.0).abs() < 1e-12, "{f}");
    }
    assert!((s.thrust_total_n - v.mass_kg * G).abs() < 1e-12);
    assert_eq!(s.tilt_rad, 0.0);
    assert_eq!(s.body_rates_radps, Vector3::zeros());
    assert_eq!(s.body_ang_acc_radps2, Vector3::zeros());
    assert_eq!(s.torque_nm, Vector3::zeros());
    // Facing north (look-at 10 m north), camera 45° down.
    assert!((s.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert!((s.gimbal_pitch_rad + std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    assert!((s.attitude * Vector3::x() - Vector3::y()).norm() < 1e-15);
    assert_eq!(
        (s.heading, s.thrust_axis),
        (HeadingStatus::LookAt, ThrustAxisStatus::Defined)
    );

    // Any layout: the thrusts carry the weight with zero torque.
    let iris = iris();
    let s = iris.sample(&CameraState::at_rest(
        0.0,
        Vector3::new(0.0, 0.0, 5.0),
        Vector3::new(9.0, 0.0, 0.0),
    ));
    assert_eq!(s.torque_nm, Vector3::zeros());
    assert_wrench_consistent(&iris, &s);
    assert!((s.thrusts_n.iter().sum::<f64>() - iris.vehicle().mass_kg * G).abs() < 1e-12);
    assert!(
        (s.thrusts_n[0] - s.thrusts_n[2]).abs() < 1e-12
            && (s.thrusts_n[1] - s.thrusts_n[3]).abs() < 1e-12
    );
}

#[test]
fn constant_velocity_line_is_hover_thrust_at_constant_yaw() {
    let d = x_quad();
    let vel = Vector3::new(4.0, -3.0, 1.0);
    let traj = Analytic {
        from: Path::line(Vector3::new(0.0, 0.0, 15.0), vel),
        at: Path::line(Vector3::new(-20.0, 5.0, 0.0), vel),
        duration: 8.0,
    };
    let yaw0 = (5.0f64).atan2(-20.0);
    for k in 0..=8 {
        let s = d.sample_at(&traj, k as f64);
        assert_eq!(s.velocity, vel);
        assert!(s.tilt_rad.abs() < 1e-15);
        for f in s.thrusts_n {
            assert!((f - d.vehicle().hover_thrust_per_propeller_n()).abs() < 1e-12);
        }
        assert!((s.yaw_rad - yaw0).abs() < 1e-12);
        assert_eq!(s.yaw_rate_radps, 0.0);
        assert!(s.body_rates_radps.norm() < 1e-15 && s.body_ang_acc_radps2.norm() < 1e-15);
    }
}

#[test]
fn uniform_circle_looking_at_the_centre() {
    let d = iris();
    let v = d.vehicle().clone();
    let (radius, speed, height) = (10.0, 5.0, 30.0);
    let omega = speed / radius;
    let traj = Analytic {
        from: Path::circle(Vector3::new(0.0, 0.0, height), radius, omega),
        at: Path::fixed(Vector3::zeros()),
        duration: 20.0,
    };
    let tilt = (speed * speed / (radius * G)).atan();
    let (st, ct) = tilt.sin_cos();
    let total = v.mass_kg * (G * G + (speed * speed / radius).powi(2)).sqrt();
    let [ix, _, iz] = v.inertia_kgm2;
    for k in 0..20 {
        let t = 0.73 * k as f64;
        let s = d.sample_at(&traj, t);
        assert!(
            (s.tilt_rad - tilt).abs() < 1e-12,
            "{} vs {tilt}",
            s.tilt_rad
        );
        assert!((s.thrust_total_n - total).abs() < 1e-10);
        assert!((s.yaw_rate_radps - omega).abs() < 1e-12);
        assert!(wrap_pi(s.yaw_rad - (omega * t + std::f64::consts::PI)).abs() < 1e-12);
        assert!((s.gimbal_pitch_rad - (-height).atan2(radius)).abs() < 1e-12);
        // The body turns at Ω about world up while pitched forward by the tilt towards the
        // centre: ω_body = Rᵀ·Ω·ẑ = (−Ω sin θ, 0, Ω cos θ), constant.
        let want = Vector3::new(-omega * st, 0.0, omega * ct);
        assert!(
            (s.body_rates_radps - want).norm() < 1e-12,
            "{} vs {want}",
            s.body_rates_radps
        );
        assert!((s.attitude.inverse() * Vector3::z() * omega - want).norm() < 1e-12);
        assert!(
            s.body_ang_acc_radps2.norm() < 1e-12,
            "{}",
            s.body_ang_acc_radps2
        );
        // Gyroscopic torque only: ω × I·ω = (0, Ω² sin θ cos θ (Iz − Ix), 0).
        let tau = Vector3::new(0.0, omega * omega * st * ct * (iz - ix), 0.0);
        assert!(
            (s.torque_nm - tau).norm() < 1e-12,
            "{} vs {tau}",
            s.torque_nm
        );
        assert_wrench_consistent(&d, &s);
        // Body x points horizontally at the centre.
        let nose = s.attitude * Vector3::x();
        let to_centre = -s.position.xy().normalize();
        assert!((nose.xy().normalize() - to_centre).norm() < 1e-12);
    }
}

#[test]
fn rates_and_angular_acceleration_match_finite_differences() {
    let d = iris();
    let traj = wiggle();
    for k in 1..40 {
        let t = 0.25 * k as f64;
        let s = d.sample_at(&traj, t);
        assert_eq!(s.heading, HeadingStatus::LookAt);
        let w_fd = fd_body_rates(&d, &traj, t, 1e-5);
        assert!(
            (w_fd - s.body_rates_radps).norm() < 1e-7 * (1.0 + s.body_rates_radps.norm()),
            "t={t}: {w_fd} vs {}",
            s.body_rates_radps
        );
        let a_fd = fd_ang_acc(&d, &traj, t, 1e-5);
        assert!(
            (a_fd - s.body_ang_acc_radps2).norm() < 1e-6 * (1.0 + s.body_ang_acc_radps2.norm()),
            "t={t}: {a_fd} vs {}",
            s.body_ang_acc_radps2
        );
        assert!(s.body_rates_radps.norm() > 1e-2 && s.body_ang_acc_radps2.norm() > 1e-2);
        assert_wrench_consistent(&d, &s);
    }
}

#[test]
fn external_force_tilts_into_the_wind() {
    // 2 N pushing east at hover: the vehicle must lean west, tilt = atan(2 / (m g)).
    let d = iris()
        .with_external_force(Vector3::new(2.0, 0.0, 0.0))
        .unwrap();
    let s = d.sample(&CameraState::at_rest(
        0.0,
        Vector3::new(0.0, 0.0, 10.0),
        Vector3::new(0.0, 10.0, 0.0),
    ));
    let m = d.vehicle().mass_kg;
    assert!((s.tilt_rad - (2.0 / (m * G)).atan()).abs() < 1e-12);
    assert!((s.thrust_total_n - (4.0 + (m * G).powi(2)).sqrt()).abs() < 1e-12);
    assert!((s.attitude * Vector3::z()).x < 0.0);
    assert!(
        d.clone()
            .with_external_force(Vector3::new(f64::NAN, 0.0, 0.0))
            .is_err()
    );
}

#[test]
fn free_fall_is_reported_and_finite() {
    let d = iris();
    let mut state = CameraState::at_rest(
        0.0,
        Vector3::new(0.0, 0.0, 50.0),
        Vector3::new(10.0, 0.0, 0.0),
    );
    state.from[2] = Vector3::new(0.0, 0.0, -G);
    state.from[3] = Vector3::new(1.0, 0.0, 0.0);
    let s = d.sample(&state);
    assert_eq!(s.thrust_axis, ThrustAxisStatus::FreeFall);
    assert!(s.thrust_total_n < 1e-9);
    assert!(
        s.body_rates_radps.iter().all(|x| x.is_finite())
            && s.thrusts_n.iter().all(|x| x.is_finite())
    );
}

#[test]
fn look_at_straight_below_stays_defined() {
    let d = iris();
    let traj = Analytic {
        // Flying east over the look-at point at 5 m/s, 20 m above it.
        from: Path::line(Vector3::new(-10.0, 0.0, 20.0), Vector3::new(5.0, 0.0, 0.0)),
        at: Path::fixed(Vector3::zeros()),
        duration: 4.0,
    };
    let s = d.sample_at(&traj, 2.0);
    assert_eq!(s.heading, HeadingStatus::Vertical);
    assert!((s.gimbal_pitch_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    for k in 0..=400 {
        let s = d.sample_at(&traj, k as f64 * 0.01);
        assert!(s.yaw_rate_radps.abs() <= 3.0 * 5.0 / 1.0 + 1e-9);
        assert!(s.body_rates_radps.iter().all(|x| x.is_finite()));
        assert!(s.thrusts_n.iter().all(|f| f.is_finite()));
    }
    assert!(
        Dynamics::new(&Vehicle::iris_plus())
            .unwrap()
            .with_heading(HeadingSettings {
                min_horizontal_distance_m: 0.0
            })
            .is_err()
    );
}

#[test]
fn dual_numbers_give_exact_sensitivities() {
    // d/dλ of the flat sample when every wave amplitude of the look-from path is scaled by λ.
    let d = iris();
    let traj = wiggle();
    let waves = traj.from.waves_only();
    let t = 3.7;
    let state = traj.state(t);
    let dir = waves.eval(t);
    let from: [Vector3<Dual64>; 5] =
        std::array::from_fn(|k| state.from[k].zip_map(&dir[k], Dual64::new));
    let at: [Vector3<Dual64>; 5] = std::array::from_fn(|k| state.at[k].map(Dual64::from));
    let s = d.sample_generic(t, &from, &at);

    let scaled = |lambda: f64| {
        let mut st = state;
        for (f, w) in st.from.iter_mut().zip(&dir) {
            *f += w * (lambda - 1.0);
        }
        d.sample(&st)
    };
    let h = 1e-6;
    let (p, m) = (scaled(1.0 + h), scaled(1.0 - h));
    let fd = |a: f64, b: f64| (a - b) / (2.0 * h);
    assert!((s.thrust_total_n.re - scaled(1.0).thrust_total_n).abs() < 1e-12);
    assert!((s.thrust_total_n.eps - fd(p.thrust_total_n, m.thrust_total_n)).abs() < 1e-6);
    for i in 0..4 {
        assert!(
            (s.thrusts_n[i].eps - fd(p.thrusts_n[i], m.thrusts_n[i])).abs() < 1e-6,
            "propeller {i}"
        );
    }
    assert!((s.tilt_rad.eps - fd(p.tilt_rad, m.tilt_rad)).abs() < 1e-6);
    for i in 0..3 {
        assert!(
            (s.body_ang_acc_radps2[i].eps - fd(p.body_ang_acc_radps2[i], m.body_ang_acc_radps2[i]))
                .abs()
                < 1e-5
        );
    }
    assert!(s.thrust_total_n.eps.abs() > 1e-3);

    // Hover in dual numbers: finite derivatives at exactly level attitude.
    let z = Vector3::<Dual64>::zeros();
    let x = Vector3::new(
        Dual64::from(0.0).derivative(),
        Dual64::from(0.0),
        Dual64::from(10.0),
    );
    let s = d.sample_generic(
        0.0,
        &[x, z, z, z, z],
        &[Vector3::new(Dual64::from(10.0), z.x, z.x), z, z, z, z],
    );
    assert!(s.tilt_rad.eps.is_finite() && s.thrusts_n.iter().all(|f| f.eps.is_finite()));
}

fn arb_wave() -> impl Strategy<Value = Wave> {
    (
        prop::array::uniform3(-3.0..3.0f64),
        0.2..2.0f64,
        -3.0..3.0f64,
    )
        .prop_map(|(a, omega, phase)| Wave {
            amplitude: Vector3::from(a),
            omega,
            phase,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn flatness_laws_hold_on_random_smooth_trajectories(
        waves in prop::collection::vec(arb_wave(), 1..4),
        at in prop::array::uniform3(-50.0..50.0f64),
        t in 0.5..9.5f64,
    ) {
        let d = iris();
        let traj = Analytic {
            from: Path { origin: Vector3::new(0.0, 0.0, 30.0), velocity: Vector3::zeros(), waves },
            at: Path::fixed(Vector3::new(at[0], at[1], 0.0)),
            duration: 10.0,
        };
        let s = d.sample_at(&traj, t);
        prop_assume!(s.heading == HeadingStatus::LookAt && s.tilt_rad < 1.2);
        assert_wrench_consistent(&d, &s);
        // Body z is the thrust direction; the heading x_c towards the look-at lies in the
        // body x–z plane (y_b ⟂ x_c), ahead of the nose.
        let z_b = s.attitude * Vector3::z();
        prop_assert!((z_b * s.thrust_total_n - s.thrust_vector_n).norm() < 1e-9 * s.thrust_total_n);
        let look = s.look_at - s.position;
        let look_h = Vector3::new(look.x, look.y, 0.0);
        prop_assert!((s.attitude * Vector3::y()).dot(&look_h).abs() < 1e-9 * look_h.norm());
        prop_assert!((s.attitude * Vector3::x()).dot(&look_h) > 0.0);
        let w_fd = fd_body_rates(&d, &traj, t, 1e-5);
        prop_assert!((w_fd - s.body_rates_radps).norm() < 1e-6 * (1.0 + s.body_rates_radps.norm()),
            "{} vs {}", w_fd, s.body_rates_radps);
        let a_fd = fd_ang_acc(&d, &traj, t, 1e-5);
        prop_assert!((a_fd - s.body_ang_acc_radps2).norm() < 1e-5 * (1.0 + s.body_ang_acc_radps2.norm()),
            "{} vs {}", a_fd, s.body_ang_acc_radps2);
    }

    #[test]
    fn dual_sensitivities_match_finite_differences(
        waves in prop::collection::vec(arb_wave(), 1..4),
        at in prop::array::uniform3(-50.0..50.0f64),
        t in 0.5..9.5f64,
    ) {
        // λ scales every wave of the look-from path; the dual part is ∂/∂λ at λ = 1.
        let d = iris();
        let path = Path { origin: Vector3::new(0.0, 0.0, 30.0), velocity: Vector3::zeros(), waves };
        let look_at = Vector3::new(at[0], at[1], 0.0);
        let dir = path.waves_only().eval(t);
        let base = path.eval(t);
        let z = Vector3::zeros();
        let at_f = [look_at, z, z, z, z];
        let from: [Vector3<Dual64>; 5] = std::array::from_fn(|k| base[k].zip_map(&dir[k], Dual64::new));
        let at_d: [Vector3<Dual64>; 5] = std::array::from_fn(|k| at_f[k].map(Dual64::from));
        let s = d.sample_generic(t, &from, &at_d);
        let at_lambda = |lambda: f64| {
            let from: [Vector3<f64>; 5] = std::array::from_fn(|k| base[k] + dir[k] * (lambda - 1.0));
            d.sample_generic(t, &from, &at_f)
        };
        let h = 1e-6;
        let (p, m) = (at_lambda(1.0 + h), at_lambda(1.0 - h));
        prop_assume!(p.heading == HeadingStatus::LookAt && m.heading == HeadingStatus::LookAt);
        prop_assume!(p.tilt_rad > 1e-3 && p.tilt_rad < 1.2);
        let close = |dual: f64, hi: f64, lo: f64, scale: f64| {
            let fd = (hi - lo) / (2.0 * h);
            (dual - fd).abs() <= 1e-5 * (1.0 + scale.abs() + fd.abs())
        };
        for i in 0..4 {
            prop_assert!(close(s.thrusts_n[i].eps, p.thrusts_n[i], m.thrusts_n[i], s.thrusts_n[i].re));
        }
        for i in 0..3 {
            prop_assert!(close(s.body_rates_radps[i].eps, p.body_rates_radps[i], m.body_rates_radps[i], 1.0));
            prop_assert!(close(s.body_ang_acc_radps2[i].eps, p.body_ang_acc_radps2[i], m.body_ang_acc_radps2[i], 1.0));
        }
        prop_assert!(close(s.tilt_rad.eps, p.tilt_rad, m.tilt_rad, 1.0));
        prop_assert!(close(s.yaw_rate_radps.eps, p.yaw_rate_radps, m.yaw_rate_radps, 1.0));
        prop_assert!(close(s.gimbal_pitch_rad.eps, p.gimbal_pitch_rad, m.gimbal_pitch_rad, 1.0));
        prop_assert!((s.thrust_total_n.re - at_lambda(1.0).thrust_total_n).abs() < 1e-12);
    }
}

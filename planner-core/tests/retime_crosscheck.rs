//! The QP sequence reaches the optimum of a general NLP solver on a small case (N = 20):
//! a dense augmented-Lagrangian method with BFGS and finite-difference gradients, written
//! here, on the same problem (eq. 3.14 with the Euler continuity eliminated by forward
//! simulation of the chain of integrators). Objectives agree within 1 %, and on the issue's
//! shots durations do.

mod retime_support;

use planner_core::mission::RetimeMode;
use planner_core::retime::limits::LIMIT_COUNT;
use planner_core::retime::sqp::{Objective, Sqp};
use planner_core::retime::{RetimeProblem, RetimeSettings, progress_of, retime};
use planner_core::shot::ShotTrajectory;
use planner_core::vehicle::Vehicle;

type Scaled = [f64; 5];

/// z = (x₁ at sample 0, v₀/b … v_{N−2}/b) → the samples (x₂..x₄ start at zero, as in the
/// QP; b is the bound on v, so the variables are of order one).
fn simulate(z: &[f64], n: usize, b: f64) -> Vec<Scaled> {
    let mut x = vec![[0.0; 5]; n];
    x[0][0] = z[0];
    for i in 0..n - 1 {
        x[i][4] = z[1 + i] * b;
        for k in 0..4 {
            x[i + 1][k] = x[i][k] + x[i][k + 1] / x[i][0];
        }
    }
    x
}

struct Nlp<'p, 'a> {
    problem: &'p RetimeProblem<'a>,
    n: usize,
    bound: f64,
    min_rate: f64,
}

impl Nlp<'_, '_> {
    fn objective(&self, x: &[Scaled]) -> f64 {
        x.iter().map(|xi| (xi[0] - 1.0).powi(2)).sum::<f64>() / self.n as f64
    }

    /// Inequalities c ≤ 0 and equalities h = 0 at z.
    fn constraints(&self, z: &[f64]) -> (Vec<f64>, Vec<f64>, f64) {
        let x = simulate(z, self.n, self.bound);
        let mut c = Vec::with_capacity(self.n * (LIMIT_COUNT + 3));
        for (i, xi) in x.iter().enumerate() {
            if xi[0] <= self.min_rate {
                c.push(self.min_rate - xi[0] + 1.0);
                continue;
            }
            c.extend(self.problem.values(i, xi));
            c.push(self.min_rate - xi[0]);
        }
        for w in &z[1..] {
            c.push(w - 1.0);
            c.push(-w - 1.0);
        }
        let last = x[self.n - 1];
        let h = vec![last[1], last[2], last[3]];
        (c, h, self.objective(&x))
    }

    fn lagrangian(&self, z: &[f64], lam: &[f64], nu: &[f64], rho: f64) -> f64 {
        let (c, h, f) = self.constraints(z);
        let mut l = f;
        for (ci, li) in c.iter().zip(lam) {
            let t = (li + rho * ci).max(0.0);
            l += (t * t - li * li) / (2.0 * rho);
        }
        for (hi, ni) in h.iter().zip(nu) {
            l += ni * hi + 0.5 * rho * hi * hi;
        }
        if l.is_nan() { f64::INFINITY } else { l }
    }
}

fn gradient(f: &dyn Fn(&[f64]) -> f64, z: &[f64]) -> Vec<f64> {
    let mut g = vec![0.0; z.len()];
    let mut zp = z.to_vec();
    for k in 0..z.len() {
        let h = 1e-7 * (1.0 + z[k].abs());
        zp[k] = z[k] + h;
        let fp = f(&zp);
        zp[k] = z[k] - h;
        let fm = f(&zp);
        zp[k] = z[k];
        g[k] = (fp - fm) / (2.0 * h);
    }
    g
}

/// BFGS with a backtracking line search.
fn bfgs(f: &dyn Fn(&[f64]) -> f64, z0: &[f64], iters: usize) -> Vec<f64> {
    let m = z0.len();
    let mut z = z0.to_vec();
    let mut hinv = nalgebra::DMatrix::<f64>::identity(m, m);
    let mut g = nalgebra::DVector::from_vec(gradient(f, &z));
    let mut fz = f(&z);
    for _ in 0..iters {
        let p = -(&hinv * &g);
        let mut a = 1.0;
        let slope = g.dot(&p);
        if slope >= 0.0 {
            hinv = nalgebra::DMatrix::identity(m, m);
            continue;
        }
        let mut znew;
        loop {
            znew = z
                .iter()
                .zip(p.iter())
                .map(|(zi, pi)| zi + a * pi)
                .collect::<Vec<_>>();
            let fnew = f(&znew);
            if fnew <= fz + 1e-4 * a * slope {
                fz = fnew;
                break;
            }
            a *= 0.5;
            if a < 1e-14 {
                return z;
            }
        }
        let gnew = nalgebra::DVector::from_vec(gradient(f, &znew));
        let s = nalgebra::DVector::from_iterator(m, znew.iter().zip(&z).map(|(a, b)| a - b));
        let y = &gnew - &g;
        let sy = s.dot(&y);
        if sy > 1e-16 {
            let r = 1.0 / sy;
            let i = nalgebra::DMatrix::<f64>::identity(m, m);
            hinv = (&i - r * &s * y.transpose()) * &hinv * (&i - r * &y * s.transpose())
                + r * &s * s.transpose();
        }
        z = znew;
        g = gnew;
        if g.norm() < 1e-10 {
            break;
        }
    }
    z
}

/// The reference optimum of `problem` from the uniform stretch by `factor`: the scaled samples
/// and the largest constraint violation left.
fn reference(problem: &RetimeProblem, factor: f64) -> (Vec<Scaled>, f64) {
    let n = problem.len();
    let settings = problem.settings();
    let nlp = Nlp {
        problem,
        n,
        bound: settings.fifth_bound_scaled(),
        min_rate: settings.min_rate_fraction,
    };
    let mut z = vec![1.0 / factor];
    z.extend(std::iter::repeat_n(0.0, n - 1));
    let (c0, h0, _) = nlp.constraints(&z);
    let mut lam = vec![0.0; c0.len()];
    let mut nu = vec![0.0; h0.len()];
    let mut rho = 10.0;
    let violation = |c: &[f64], h: &[f64]| {
        c.iter()
            .cloned()
            .fold(0.0, f64::max)
            .max(h.iter().map(|v| v.abs()).fold(0.0, f64::max))
    };
    for _ in 0..30 {
        let l = |zz: &[f64]| nlp.lagrangian(zz, &lam, &nu, rho);
        z = bfgs(&l, &z, 300);
        let (c, h, _) = nlp.constraints(&z);
        for (li, ci) in lam.iter_mut().zip(&c) {
            *li = (*li + rho * ci).max(0.0);
        }
        for (ni, hi) in nu.iter_mut().zip(&h) {
            *ni += rho * hi;
        }
        if violation(&c, &h) < 1e-7 {
            break;
        }
        rho = (rho * 3.0).min(1e7);
    }
    let (c, h, _) = nlp.constraints(&z);
    (simulate(&z, n, nlp.bound), violation(&c, &h))
}

fn objective(x: &[Scaled]) -> f64 {
    x.iter().map(|xi| (xi[0] - 1.0).powi(2)).sum::<f64>() / x.len() as f64
}

/// Duration of the progress curve rebuilt from scaled samples, s.
fn duration(problem: &RetimeProblem, x: &[Scaled]) -> f64 {
    progress_of(problem, x).unwrap().duration()
}

/// N = 20 with five samples per transition, as the default grid has (τ = T/20 would be one
/// sample here).
fn small_grid() -> RetimeSettings {
    let n = 20;
    let mut settings = RetimeSettings::default()
        .with_samples(n)
        .with_report_fastest(false);
    settings.transition_fraction = 5.0 / (n - 1) as f64;
    settings
}

#[test]
fn qp_sequence_matches_a_dense_augmented_lagrangian_reference() {
    let designed = retime_support::fast_line(60.0, 8.0);
    let vehicle = Vehicle::iris_plus();
    let settings = small_grid();
    let n = settings.samples;
    let problem = RetimeProblem::new(&designed, &vehicle, &settings).unwrap();
    let stretch = planner_core::retime::stretch::fastest_uniform(&problem);
    let x0 = vec![[1.0 / stretch.factor, 0.0, 0.0, 0.0, 0.0]; n];

    let mut sqp = Sqp::new(&problem);
    let r = sqp.solve(&x0, &vec![0.0; x0.len()], Objective::Track);
    assert!(r.status.usable(), "{:?}", r.status);
    let f_qp = objective(&r.x);
    let (x_ref, viol) = reference(&problem, stretch.factor);
    let f_ref = objective(&x_ref);
    println!(
        "QP sequence {f_qp:.6e} ({} QPs), reference {f_ref:.6e}, reference violation {viol:.2e}",
        r.iterations
    );
    assert!(
        viol < 1e-5,
        "the reference did not converge: violation {viol}"
    );
    assert!(
        (f_qp - f_ref).abs() <= 0.01 * f_ref.abs().max(1e-12),
        "QP sequence {f_qp} vs reference {f_ref}"
    );
    // And the optimum is a real retime: slower than designed, faster than the stretch.
    assert!(f_qp > 1e-3 && f_qp < (1.0 / stretch.factor - 1.0).powi(2));
}

/// On the shots (thesis vehicle), the QP sequence on the optimisation grid reaches the
/// reference's duration within 1 %; the retime (every step confirmed on the fine grid) flies
/// a plan between that optimum and the stretch.
#[test]
fn thesis_shots_reach_the_reference_duration() {
    let settings = small_grid();
    for (name, _) in retime_support::THESIS_INFEASIBLE {
        let mission = retime_support::thesis_shot(name);
        let designed = ShotTrajectory::from_mission(&mission).unwrap();
        let problem = RetimeProblem::new(&designed, &mission.vehicle, &settings).unwrap();
        let stretch = planner_core::retime::stretch::fastest_uniform(&problem);
        let n = problem.len();
        let x0 = vec![[1.0 / stretch.factor, 0.0, 0.0, 0.0, 0.0]; n];
        let mut sqp = Sqp::new(&problem);
        let r = sqp.solve(&x0, &vec![0.0; n], Objective::Track);
        let (x_ref, viol) = reference(&problem, stretch.factor);
        let (d_qp, d_ref) = (duration(&problem, &r.x), duration(&problem, &x_ref));
        let flown = retime(&designed, &mission.vehicle, RetimeMode::Auto, &settings).unwrap();
        println!(
            "{name}: stretch {:.3} s, QP sequence {d_qp:.3} s ({} QPs, {:?}), reference {d_ref:.3} s \
             (violation {viol:.1e}), retime {:.3} s ({:?})",
            stretch.duration_s, r.iterations, r.status, flown.info.duration_s, flown.status
        );
        assert!(
            viol < 1e-5,
            "{name}: the reference did not converge: {viol}"
        );
        assert!(r.status.usable(), "{name}: {:?}", r.status);
        assert!(
            (d_qp - d_ref).abs() <= 0.01 * d_ref,
            "{name}: QP sequence {d_qp} s vs reference {d_ref} s"
        );
        // The retime flies a plan confirmed on the fine grid, whose samples also meet the
        // limits: it cannot beat the grid's optimum (beyond the QP tolerances), nor be slower
        // than the stretch. (Measured: line 5.836 s against 5.786 s, +0.9 %; orbit 22.74 s
        // against 22.36 s, +1.7 %: the margins the fine grid asks for.)
        let d = flown.info.duration_s;
        assert!(
            d >= d_ref * (1.0 - 1e-3) && d <= stretch.duration_s * (1.0 + 1e-9),
            "{name}: retime {d} s vs reference {d_ref} s and stretch {} s",
            stretch.duration_s
        );
    }
}

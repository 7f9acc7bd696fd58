//! Analytic camera trajectories for the retime tests and benches ("generated shots"): a
//! geometric curve g(τ) flown with the rest-to-rest easing τ = e(t/T), e the degree-9
//! polynomial with derivatives 1..=4 zero at both ends. Their derivatives come from the
//! generic Faà di Bruno of `planner_core::chain`, not from the retime's own
//! `retime::progress::compose` (which the retime tests exercise).
#![allow(dead_code)]

use nalgebra::Vector3;
use planner_core::chain::compose;
use planner_core::trajectory::{CameraState, Trajectory};

/// A curve and its derivatives 0..=4 with respect to τ ∈ [0, 1].
pub type Curve = Box<dyn Fn(f64) -> [Vector3<f64>; 5] + Send + Sync>;

/// A generated shot.
pub struct Analytic {
    pub name: &'static str,
    pub duration_s: f64,
    pub from: Curve,
    pub at: Curve,
}

/// e(u) = 126u⁵ − 420u⁶ + 540u⁷ − 315u⁸ + 70u⁹ and its derivatives 1..=4 with respect to u.
pub fn easing(u: f64) -> [f64; 5] {
    let c = [0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0];
    let mut out = [0.0; 5];
    for (k, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for j in (k..10).rev() {
            let mut f = 1.0;
            for m in 0..k {
                f *= (j - m) as f64;
            }
            acc = acc * u + c[j] * f;
        }
        *o = acc;
    }
    out
}

impl Trajectory for Analytic {
    fn duration(&self) -> f64 {
        self.duration_s
    }

    fn state(&self, t: f64) -> CameraState {
        let t = t.clamp(0.0, self.duration_s);
        let u = t / self.duration_s;
        let e = easing(u);
        // τ(t) = e(t/T) and its time derivatives 1..=4.
        let mut d = [e[0], 0.0, 0.0, 0.0, 0.0];
        let mut scale = 1.0 / self.duration_s;
        for k in 1..5 {
            d[k] = e[k] * scale;
            scale /= self.duration_s;
        }
        let (f, a) = ((self.from)(e[0]), (self.at)(e[0]));
        CameraState {
            t,
            from: compose(&f, &d),
            at: compose(&a, &d),
        }
    }
}

fn line(a: Vector3<f64>, b: Vector3<f64>) -> Curve {
    Box::new(move |tau| {
        [
            a + (b - a) * tau,
            b - a,
            Vector3::zeros(),
            Vector3::zeros(),
            Vector3::zeros(),
        ]
    })
}

fn fixed(p: Vector3<f64>) -> Curve {
    let z = Vector3::zeros();
    Box::new(move |_| [p, z, z, z, z])
}

/// Circle of radius r about `c` at height h, angle θ0 + Θτ.
fn arc(c: Vector3<f64>, r: f64, theta0: f64, sweep: f64) -> Curve {
    Box::new(move |tau| {
        let th = theta0 + sweep * tau;
        let (s, co) = th.sin_cos();
        let mut out = [Vector3::zeros(); 5];
        out[0] = c + Vector3::new(r * co, r * s, 0.0);
        let mut w = 1.0;
        // d^k/dτ^k (cos, sin) = Θ^k (cos(θ + kπ/2), sin(θ + kπ/2)).
        for (k, o) in out.iter_mut().enumerate().skip(1) {
            w *= sweep;
            let (sk, ck) = (th + k as f64 * std::f64::consts::FRAC_PI_2).sin_cos();
            *o = Vector3::new(r * w * ck, r * w * sk, 0.0);
        }
        out
    })
}

/// A straight line of `length_m` flown in `duration_s`, looking at a point ahead and aside.
pub fn fast_line(length_m: f64, duration_s: f64) -> Analytic {
    Analytic {
        name: "fast-line",
        duration_s,
        from: line(
            Vector3::new(0.0, 0.0, 10.0),
            Vector3::new(length_m, 0.0, 10.0),
        ),
        at: fixed(Vector3::new(length_m * 0.5, 30.0, 0.0)),
    }
}

/// An orbit of radius `r` about a point on the ground, `turns` full turns in `duration_s`.
pub fn tight_orbit(r: f64, turns: f64, duration_s: f64) -> Analytic {
    Analytic {
        name: "tight-orbit",
        duration_s,
        from: arc(
            Vector3::new(0.0, 0.0, 8.0),
            r,
            0.0,
            turns * std::f64::consts::TAU,
        ),
        at: fixed(Vector3::zeros()),
    }
}

/// A fly-over: a line over a point with a climb of `climb_m` in `duration_s`, looking at the point.
pub fn flyover_climb(length_m: f64, climb_m: f64, duration_s: f64) -> Analytic {
    Analytic {
        name: "flyover-climb",
        duration_s,
        from: line(
            Vector3::new(-length_m / 2.0, 5.0, 10.0),
            Vector3::new(length_m / 2.0, 5.0, 10.0 + climb_m),
        ),
        at: fixed(Vector3::zeros()),
    }
}

/// A dive of `drop_m` while moving `forward_m`, looking ahead at the ground.
pub fn dive(drop_m: f64, forward_m: f64, duration_s: f64) -> Analytic {
    Analytic {
        name: "dive",
        duration_s,
        from: line(
            Vector3::new(0.0, 0.0, 5.0 + drop_m),
            Vector3::new(forward_m, 0.0, 5.0),
        ),
        at: line(
            Vector3::new(forward_m + 20.0, 0.0, 0.0),
            Vector3::new(forward_m + 30.0, 0.0, 0.0),
        ),
    }
}

/// The four aggressive generated shots of the performance targets.
pub fn aggressive() -> Vec<Analytic> {
    vec![
        fast_line(120.0, 8.0),
        tight_orbit(6.0, 1.0, 6.0),
        flyover_climb(80.0, 25.0, 9.0),
        dive(30.0, 25.0, 5.0),
    ]
}

/// The shots of issue 14 in `tests/retime_shots/` (the thesis vehicle), infeasible as
/// designed, with their designed durations, s.
pub const THESIS_INFEASIBLE: [(&str, f64); 4] = [
    ("line", 5.0),
    ("orbit", 10.0),
    ("flypast-climb", 12.0),
    ("vertical-reveal", 8.0),
];

/// The shot fixture `name` of `tests/retime_shots/`, parsed and validated.
pub fn thesis_shot(name: &str) -> planner_core::mission::ShotMission {
    use planner_core::mission::{Mission, VehiclePresets, parse_mission};
    let path = format!(
        "{}/tests/retime_shots/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    match parse_mission(&text, &VehiclePresets::builtin()) {
        Ok(Mission::Shot(s)) => s,
        Ok(Mission::Scan(_)) => panic!("{path} is a scan"),
        Err(e) => panic!("{path}: {e}"),
    }
}

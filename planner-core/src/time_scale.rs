//! Slowing a trajectory down to a stop along its own path, and speeding it up again.
//!
//! The follower flies a trajectory `p(τ)` at plan time `τ(t)`. Flying at full speed,
//! `τ̇ = 1`; to pause or stop it ramps the time scale `λ = τ̇` from 1 to 0 over a ramp of
//! length `L` seconds, and to resume from 0 back to 1. The path flown is `p(τ(t))`: the
//! planned path, never a shortcut, only its timing changes.
//!
//! The ramp is `λ(u) = 1 − S(u)` (stop) or `λ(u) = S(u)` (resume) with `u = t / L` and a
//! [`RampShape`] `S` rising from 0 to 1:
//!
//! * a **resume** takes the septic smoothstep `S(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷`: `S'`,
//!   `S''`, `S'''` vanish at both ends, so λ is C3 and the scaled trajectory keeps the
//!   velocity, acceleration, jerk and snap continuity of the trajectory itself (thrust and
//!   body rates do not jump);
//! * a **stop** takes the jerk-limited S-curve ([`crate::s_curve`]) of the jerk fraction
//!   that stops soonest — the time-optimal stop's own shape: λ̈ held at its bound, then λ̇
//!   held, then λ̈ back to 0. λ is C1: the acceleration stays continuous, the jerk steps at
//!   the S-curve's joins and stays bounded. The septic is the stop's fallback where no
//!   S-curve keeps the limits.
//!
//! Both shapes are point-symmetric, so a stop ramp of length `L` covers `L / 2` seconds of
//! plan time.
//!
//! How short a ramp may be is not assumed: [`shortest_ramp`] checks the scaled trajectory
//! with the planner's own feasibility check ([`crate::feasibility::check`]) and the
//! autopilot's jerk ([`AUTOPILOT_JERK_MPS3`]) for ramp lengths from [`RAMP_LENGTHS_S`]
//! (refined by [`BISECTIONS`] halvings), for each shape of [`STOP_SHAPES`] (a stop) or the
//! septic (a resume), and returns the shortest that keeps every limit.

use crate::chain;
use crate::dynamics::Dynamics;
use crate::feasibility::{self, FeasibilityError, FeasibilitySettings};
use crate::path_stop::{
    MAX_PATH_STOP_S, PATH_STOP_STEP_S, PathDerivatives, PathStop, PathStopLimits,
};
use crate::s_curve::SCurve;
use crate::trajectory::{CameraState, Trajectory};
use crate::vehicle::GRAVITY_MPS2;

/// Times the gap between the longest ramp of [`RAMP_LENGTHS_S`] that fails and the first
/// that keeps the limits is halved ([`shortest_ramp`]): the length found is within 1/32 of
/// that gap of the shortest (0.03 s between 3 and 4 s, 1 % of a 3.3 s stop).
pub const BISECTIONS: usize = 5;

/// The ramp lengths tried, s, shortest first (refined by [`BISECTIONS`]).
pub const RAMP_LENGTHS_S: [f64; 12] = [
    0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0,
];

/// `S(u)`, the septic smoothstep, and its derivatives 1..=4 in `u`, for `u` clamped to [0, 1].
pub fn smoothstep(u: f64) -> [f64; 5] {
    let u = u.clamp(0.0, 1.0);
    let (u2, u3) = (u * u, u * u * u);
    let v = 1.0 - u;
    let s = u2 * u2 * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3);
    // S' = 140 u³ (1 − u)³
    let s1 = 140.0 * u3 * v * v * v;
    // S'' = 420 u² (1 − u)² (1 − 2u)
    let s2 = 420.0 * u2 * v * v * (1.0 - 2.0 * u);
    // S''' = 840 u (1 − u)(5u² − 5u + 1)
    let s3 = 840.0 * u * v * (5.0 * u2 - 5.0 * u + 1.0);
    // S'''' = 840 (1 − 12u + 30u² − 20u³)
    let s4 = 840.0 * (1.0 - 12.0 * u + 30.0 * u2 - 20.0 * u3);
    [s, s1, s2, s3, s4]
}

/// `∫₀ᵘ S(v) dv = 7u⁵ − 14u⁶ + 10u⁷ − 2.5u⁸`, for `u` clamped to [0, 1] (½ at `u = 1`).
pub fn smoothstep_integral(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    let u5 = u.powi(5);
    u5 * (7.0 - 14.0 * u + 10.0 * u * u - 2.5 * u * u * u)
}

/// How a ramp's `S(u)` rises from 0 to 1 (`u` = time into the ramp / its length).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RampShape {
    /// The septic smoothstep ([`smoothstep`]), C3: the resume's shape, the stop's fallback,
    /// and the shape of the stops of a path file written before the S-curve.
    #[default]
    Septic,
    /// The jerk-limited S-curve whose two jerk phases take `jerk_fraction` ∈ (0, 1] of the
    /// ramp's time ([`crate::s_curve`]), C1.
    SCurve {
        /// Share of the ramp's time in its jerk phases.
        jerk_fraction: f64,
    },
}

/// The shapes a stop ramp is searched over, in this order ([`shortest_ramp`]): S-curves
/// from the triangle (the time-optimal shape below `v = a² / j`, 6.4 m/s for the IRIS+) to a
/// long plateau (the time-optimal stop on a straight line spends `(2a/j) / (v/a + a/j)` of
/// its time in its jerk phases: 0.79 from 9.8 m/s, 0.62 from 14 m/s; on a curve the
/// centripetal terms bind the jerk phases and nearly triangular shapes win), then the septic
/// (the fallback).
pub const STOP_SHAPES: [RampShape; 5] = [
    RampShape::SCurve { jerk_fraction: 1.0 },
    RampShape::SCurve { jerk_fraction: 0.9 },
    RampShape::SCurve { jerk_fraction: 0.8 },
    RampShape::SCurve { jerk_fraction: 0.6 },
    RampShape::Septic,
];

impl RampShape {
    /// The S-curve of this shape (`None`: the septic, and a jerk fraction out of range,
    /// which is flown as the septic).
    fn s_curve(self) -> Option<SCurve> {
        match self {
            RampShape::Septic => None,
            RampShape::SCurve { jerk_fraction } => SCurve::new(jerk_fraction),
        }
    }

    /// `[S, S′, S″, S‴, S⁗]` at `u` (clamped to [0, 1]).
    pub fn at(self, u: f64) -> [f64; 5] {
        self.s_curve().map_or_else(|| smoothstep(u), |c| c.at(u))
    }

    /// `∫₀ᵘ S`, for `u` clamped to [0, 1] (½ at `u = 1`).
    pub fn integral(self, u: f64) -> f64 {
        self.s_curve()
            .map_or_else(|| smoothstep_integral(u), |c| c.integral(u))
    }

    /// Where inside (0, 1) `S″` steps (the septic: nowhere).
    pub fn joins(self) -> Option<[f64; 2]> {
        self.s_curve().map(|c| c.joins())
    }
}

impl RampShape {
    /// `[max S′, max |S″|]` over [0, 1]: a ramp of length `L` moves λ at most `max S′ / L`
    /// per second and `λ̇` at most `max |S″| / L²` per second.
    pub fn peaks(self) -> [f64; 2] {
        match self.s_curve() {
            Some(c) => [c.peak_slope(), c.peak_curvature()],
            None => [SEPTIC_PEAK_SLOPE, SEPTIC_PEAK_CURVATURE],
        }
    }
}

/// The septic smoothstep's largest `S′`, at `u = ½`: 140 / 64.
pub const SEPTIC_PEAK_SLOPE: f64 = 2.1875;

/// The septic smoothstep's largest `|S″|`, at `u = ½ ± √5 / 10`: `84 √5 / 25`.
pub const SEPTIC_PEAK_CURVATURE: f64 = 7.513_188_404_399_293;

/// A stop of the time scale from a state `(λ₀, λ̇₀)` with `λ̇₀ ≥ 0`: what a pause or stop
/// asked for during a resume ramp flies. λ̈ is held at `−jerk` until λ̇ reaches `−peak`,
/// λ̇ is held at `−peak`, then λ̈ is held at `+jerk` until λ and λ̇ are 0 — the jerk-limited
/// time-optimal stop of λ with `|λ̇| ≤ rate_max` (a triangle, `peak < rate_max`, when λ₀ is
/// small). λ and λ̇ are continuous with the resume at its start, so the vehicle's velocity
/// and acceleration do not jump and it starts slowing at once; λ̈ steps there, as at an
/// S-curve's joins. From `(1, 0)` with the S-curve's own rates it is that S-curve's stop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleStop {
    lambda0: f64,
    rate0: f64,
    jerk: f64,
    peak: f64,
    /// The ends of the three phases, s from the start.
    ends: [f64; 3],
}

impl ScaleStop {
    /// The stop from `lambda0` (in [0, 1]) and `rate0` (λ̇, 1/s, negative taken as 0) with
    /// `|λ̇| ≤ rate_max` (1/s) and `|λ̈| ≤ jerk` (1/s²), both > 0.
    pub fn new(lambda0: f64, rate0: f64, rate_max: f64, jerk: f64) -> ScaleStop {
        let (l0, r0, j) = (lambda0.clamp(0.0, 1.0), rate0.max(0.0), jerk);
        // With no plateau, λ₀ = (2 peak² − r₀²) / 2j.
        let triangle = (0.5 * (2.0 * j * l0 + r0 * r0)).sqrt();
        let peak = triangle.min(rate_max);
        let t1 = (r0 + peak) / j;
        let t2 = if triangle > rate_max {
            (l0 - (2.0 * peak * peak - r0 * r0) / (2.0 * j)) / peak
        } else {
            0.0
        };
        let t3 = peak / j;
        ScaleStop {
            lambda0: l0,
            rate0: r0,
            jerk: j,
            peak,
            ends: [t1, t1 + t2, t1 + t2 + t3],
        }
    }

    /// How long it takes, s.
    pub fn duration_s(&self) -> f64 {
        self.ends[2]
    }

    /// The ends of its three phases (λ̈ at −J, λ̇ held, λ̈ at +J), s from its start: λ̈ steps
    /// at the first two.
    pub fn phase_ends(&self) -> [f64; 3] {
        self.ends
    }

    /// `[∫₀ᵗ λ, λ, λ̇, λ̈]` at `t` s from its start (plan time covered, s; the time scale;
    /// its rate, 1/s; the rate's rate, 1/s²); before the start the start, past the end at
    /// rest.
    pub fn at(&self, t: f64) -> [f64; 4] {
        let (j, p) = (self.jerk, self.peak);
        let [e1, e2, e3] = self.ends;
        // Past its end it rests where it ended (λ̈ no longer +J).
        let ended = t >= e3;
        let t = t.clamp(0.0, e3);
        // Phase 1: λ̇ from r₀ down to −peak.
        let phase1 = |x: f64| {
            let (l0, r0) = (self.lambda0, self.rate0);
            [
                l0 * x + r0 * x * x / 2.0 - j * x * x * x / 6.0,
                l0 + r0 * x - j * x * x / 2.0,
                r0 - j * x,
                -j,
            ]
        };
        if t < e1 {
            return phase1(t);
        }
        let [i1, l1, _, _] = phase1(e1);
        if t < e2 {
            let x = t - e1;
            return [i1 + l1 * x - p * x * x / 2.0, l1 - p * x, -p, 0.0];
        }
        let (w, x) = (e2 - e1, t - e2);
        let (i2, l2) = (i1 + l1 * w - p * w * w / 2.0, l1 - p * w);
        [
            i2 + l2 * x - p * x * x / 2.0 + j * x * x * x / 6.0,
            (l2 - p * x + j * x * x / 2.0).max(0.0),
            -p + j * x,
            if ended { 0.0 } else { j },
        ]
    }

    /// The largest λ it reaches (λ₀, or more while λ̇ is still positive).
    pub fn peak_lambda(&self) -> f64 {
        self.lambda0 + self.rate0 * self.rate0 / (2.0 * self.jerk)
    }
}

/// The limits a ramp keeps where the plan itself stays below them ([`ramp_keeps_limits`]),
/// for a time scale the planner did not check itself: a stop asked for during a resume
/// ([`ScaleStop`], `FlightPath::scale_stop_keeps_limits`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RampLimits {
    /// Horizontal acceleration, m/s²: [`AUTOPILOT_HEADROOM`] × g·tan(tilt limit).
    pub accel_xy_mps2: f64,
    /// Vertical acceleration, m/s²: [`AUTOPILOT_HEADROOM`] × 2.5, our own conservative
    /// stand-in for the thrust margins the planner's check holds and this one does not see.
    /// Not an ArduCopter limit: GUIDED's pos+vel+accel mode passes our feed-forward with
    /// `limit_output = false` (`ModeGuided::posvelaccel_control_run` →
    /// `input_pos_vel_accel_D_m`), so WPNAV_ACCEL_Z (1 m/s² by default) limits only the
    /// position controller's corrections.
    pub accel_z_mps2: f64,
    /// Jerk, horizontal and vertical, m/s³: [`AUTOPILOT_HEADROOM`] × [`AUTOPILOT_JERK_MPS3`].
    pub jerk_mps3: f64,
    /// The vehicle's tilt limit, rad: never passed.
    pub tilt_max_rad: f64,
}

impl RampLimits {
    /// The limits for `vehicle`.
    pub fn for_vehicle(vehicle: &crate::vehicle::Vehicle) -> RampLimits {
        RampLimits {
            accel_xy_mps2: AUTOPILOT_HEADROOM * GRAVITY_MPS2 * vehicle.tilt_max_rad.tan(),
            accel_z_mps2: AUTOPILOT_HEADROOM * 2.5,
            jerk_mps3: AUTOPILOT_HEADROOM * AUTOPILOT_JERK_MPS3,
            tilt_max_rad: vehicle.tilt_max_rad,
        }
    }

    /// The limits a [`PathStop`] keeps: [`PATH_STOP_SHARE`] of these.
    pub fn path_stop(&self) -> PathStopLimits {
        PathStopLimits {
            accel_xy_mps2: PATH_STOP_SHARE * self.accel_xy_mps2,
            accel_z_mps2: PATH_STOP_SHARE * self.accel_z_mps2,
            jerk_mps3: PATH_STOP_SHARE * self.jerk_mps3,
        }
    }
}

/// Which way a ramp changes the time scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RampKind {
    /// λ from 1 to 0 (pause, stop).
    Stop,
    /// λ from 0 to 1 (resume).
    Resume,
}

/// Plan time and its derivatives 1..=4 in wall time, `[τ, τ̇, τ̈, τ⃛, τ⁗]`, at `t` seconds
/// into a ramp of `kind`, `shape` and length `length_s` that starts at plan time `start_s`.
/// Before the ramp (`t < 0`) and after it (`t > length_s`) the scale is constant. No
/// allocation.
pub fn ramp_plan_time(
    kind: RampKind,
    shape: RampShape,
    start_s: f64,
    length_s: f64,
    t: f64,
) -> [f64; 5] {
    let l = length_s;
    let u = t / l;
    let [s, s1, s2, s3, _] = shape.at(u);
    let i = shape.integral(u);
    // Past the end the scale stays at its final value.
    let extra = (t - l).max(0.0);
    match kind {
        RampKind::Stop => {
            let covered = l * (u.clamp(0.0, 1.0) - i) + t.min(0.0);
            [
                start_s + covered,
                1.0 - s,
                -s1 / l,
                -s2 / (l * l),
                -s3 / (l * l * l),
            ]
        }
        RampKind::Resume => {
            let covered = l * i + extra;
            [start_s + covered, s, s1 / l, s2 / (l * l), s3 / (l * l * l)]
        }
    }
}

/// A trajectory flown through a ramp: `p(τ(t))` for `t` in `[0, length_s]`, where `τ` is
/// [`ramp_plan_time`]. Its derivatives come from the chain rule (Faà di Bruno, up to the
/// 4th), so the dynamics and the feasibility check see the scaled motion exactly.
pub struct Ramped<'a> {
    inner: &'a dyn Trajectory,
    kind: RampKind,
    shape: RampShape,
    start_s: f64,
    length_s: f64,
}

impl<'a> Ramped<'a> {
    /// `inner` flown through a ramp of `kind`, `shape` and `length_s` (s, > 0) from plan
    /// time `start_s`.
    pub fn new(
        inner: &'a dyn Trajectory,
        kind: RampKind,
        shape: RampShape,
        start_s: f64,
        length_s: f64,
    ) -> Self {
        Ramped {
            inner,
            kind,
            shape,
            start_s,
            length_s,
        }
    }

    /// Times into the ramp (s) where its jerk steps: the S-curve's joins (the septic: none).
    pub fn joins_s(&self) -> Option<[f64; 2]> {
        self.shape
            .joins()
            .map(|[a, b]| [a * self.length_s, b * self.length_s])
    }
}

impl Trajectory for Ramped<'_> {
    fn duration(&self) -> f64 {
        self.length_s
    }

    fn state(&self, t: f64) -> CameraState {
        let t = t.clamp(0.0, self.length_s);
        let tau = ramp_plan_time(self.kind, self.shape, self.start_s, self.length_s, t);
        scaled_state(self.inner, t, tau)
    }
}

/// The camera at time `t` (s) of `inner` flown through a time scale at plan time and
/// derivatives `tau` (`[τ, τ̇, τ̈, τ⃛, τ⁗]`), by the chain rule; outside the inner
/// trajectory's span the camera is at rest at its end.
fn scaled_state(inner: &dyn Trajectory, t: f64, tau: [f64; 5]) -> CameraState {
    let inner_t = tau[0].clamp(0.0, inner.duration());
    let s = inner.state(inner_t);
    let tau = if inner_t == tau[0] {
        tau
    } else {
        [tau[0], 0.0, 0.0, 0.0, 0.0]
    };
    CameraState {
        t,
        from: chain::compose(&s.from, &tau),
        at: chain::compose(&s.at, &tau),
    }
}

/// Why no ramp length could be checked.
#[derive(Debug, thiserror::Error)]
pub enum RampError {
    /// The feasibility check refused its inputs.
    #[error("ramp check: {0}")]
    Check(#[from] FeasibilityError),
}

/// The shortest ramp found for one start time.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RampChoice {
    /// Its shape (the septic when none keeps every limit).
    pub shape: RampShape,
    /// Ramp length, s (the longest of [`RAMP_LENGTHS_S`] when none keeps every limit).
    pub length_s: f64,
    /// Whether the scaled trajectory keeps every limit over the ramp.
    pub feasible: bool,
}

/// The jerk ArduPilot Copter's position controller shapes its targets to, m/s³ (PSC_JERK_XY
/// and PSC_JERK_Z default 5, `POSCONTROL_JERK_XY` / `POSCONTROL_JERK_Z` in
/// AC_PosControl.cpp): a ramp that asks for more is smoothed by the autopilot and leaves the
/// path.
pub const AUTOPILOT_JERK_MPS3: f64 = 5.0;

/// Largest horizontal and vertical jerk of `trajectory` on `[t0, t1]` sampled every `step_s`,
/// m/s³.
fn peak_jerk(trajectory: &dyn Trajectory, t0: f64, t1: f64, step_s: f64) -> (f64, f64) {
    peak_jerk_at(trajectory, times(t0, t1, step_s))
}

/// Largest horizontal and vertical jerk of `trajectory` at `times` (s), m/s³.
fn peak_jerk_at(trajectory: &dyn Trajectory, times: impl Iterator<Item = f64>) -> (f64, f64) {
    times.fold((0.0f64, 0.0f64), |(h, v), t| {
        let j = trajectory.state(t).from[3];
        (h.max(j.xy().norm()), v.max(j.z.abs()))
    })
}

/// Largest horizontal and vertical jerk of a ramp, m/s³: sampled every `step_s`, on both
/// sides of each join, and just inside both ends, where the jerk steps and a grid would
/// miss its extremes (the S-curve's `S″` is ±J up to its last instant, 0 at it).
fn peak_ramp_jerk(ramped: &Ramped, step_s: f64) -> (f64, f64) {
    let (h, v) = peak_jerk(ramped, 0.0, ramped.length_s, step_s);
    let e = 1e-9 * ramped.length_s.max(1.0);
    let ends = [e, ramped.length_s - e];
    let joins = ramped
        .joins_s()
        .into_iter()
        .flatten()
        .flat_map(|t| [t - e, t + e]);
    let (jh, jv) = peak_jerk_at(ramped, joins.chain(ends));
    (h.max(jh), v.max(jv))
}

/// How much above the plan's own peak jerk a ramp may reach where that peak is above
/// [`AUTOPILOT_JERK_MPS3`] (a factor): such a plan is already shaped by the autopilot, and
/// the ramp must not make it materially worse (the plan's `p‴ λ³` term alone reaches the
/// peak at the ramp's start, where the ramp's own terms are still small but not zero).
pub const OWN_JERK_MARGIN: f64 = 1.05;

/// Share of ArduCopter's jerk and tilt limits a ramp may use where the plan itself stays
/// below them (a factor): the rest is left to the position controller's corrections (wind,
/// drag, the 20 ms lag of 50 Hz setpoints), which `limit_accel_xy` in AC_PosControl.cpp
/// would otherwise clip along the path first, lengthening the stop.
pub const AUTOPILOT_HEADROOM: f64 = 0.9;

/// Largest horizontal acceleration of `trajectory` at `times` (s), m/s².
fn peak_accel_xy_at(trajectory: &dyn Trajectory, times: impl Iterator<Item = f64>) -> f64 {
    times.fold(0.0f64, |m, t| {
        m.max(trajectory.state(t).from[2].xy().norm())
    })
}

/// `n + 1` times evenly from `t0` to `t1` (s), `n` the steps of at most `step_s`.
fn times(t0: f64, t1: f64, step_s: f64) -> impl Iterator<Item = f64> {
    let n = ((t1 - t0) / step_s).ceil().max(1.0) as usize;
    (0..=n).map(move |k| t0 + (t1 - t0) * k as f64 / n as f64)
}

/// Whether the ramp of `kind` and `shape`, `length_s` long from plan time `start_s`, keeps
/// every limit of `dynamics`' vehicle (checked every `step_s`), a total jerk within
/// [`AUTOPILOT_HEADROOM`] × [`AUTOPILOT_JERK_MPS3`] (or [`OWN_JERK_MARGIN`] × the plan's own
/// peak over the span, where that is higher) horizontally and vertically, and a horizontal
/// acceleration within [`AUTOPILOT_HEADROOM`] × g·tan(tilt limit) (ArduCopter's own bound on
/// it, `limit_accel_xy`; or [`OWN_JERK_MARGIN`] × the plan's own peak over the span, where
/// that is higher, up to the tilt limit the feasibility check holds).
pub fn ramp_keeps_limits(
    dynamics: &Dynamics,
    trajectory: &dyn Trajectory,
    kind: RampKind,
    shape: RampShape,
    start_s: f64,
    length_s: f64,
    step_s: f64,
) -> Result<bool, RampError> {
    let ramped = Ramped::new(trajectory, kind, shape, start_s, length_s);
    let (h, v) = peak_ramp_jerk(&ramped, step_s);
    scaled_keeps_limits(
        dynamics,
        trajectory,
        &ramped,
        start_s,
        0.5 * length_s,
        (h, v),
        step_s,
    )
}

/// Whether `scaled`, `trajectory` flown through a stop or a resume from plan time
/// `start_s` that covers `covered_s` of plan time, with the peak horizontal and vertical
/// jerk `jerk` (m/s³, sampled by the caller where its jerk steps), keeps the bounds of
/// [`ramp_keeps_limits`] and every limit of `dynamics`' vehicle (checked every `step_s`).
fn scaled_keeps_limits(
    dynamics: &Dynamics,
    trajectory: &dyn Trajectory,
    scaled: &dyn Trajectory,
    start_s: f64,
    covered_s: f64,
    (h, v): (f64, f64),
    step_s: f64,
) -> Result<bool, RampError> {
    let span_end = (start_s + covered_s).min(trajectory.duration());
    let (own_h, own_v) = peak_jerk(trajectory, start_s, span_end, step_s);
    let jerk_bound =
        |own: f64| (AUTOPILOT_HEADROOM * AUTOPILOT_JERK_MPS3).max(OWN_JERK_MARGIN * own) + 1e-9;
    if h > jerk_bound(own_h) || v > jerk_bound(own_v) {
        return Ok(false);
    }
    let vehicle = dynamics.vehicle();
    let own_a = peak_accel_xy_at(trajectory, times(start_s, span_end, step_s));
    // Where the plan itself is near the tilt limit (braking into a curve), as much as its
    // own peak and 5 % more: the feasibility check below still holds the limit itself.
    let a_bound = (AUTOPILOT_HEADROOM * GRAVITY_MPS2 * vehicle.tilt_max_rad.tan())
        .max(OWN_JERK_MARGIN * own_a)
        + 1e-9;
    if peak_accel_xy_at(scaled, times(0.0, scaled.duration(), step_s)) > a_bound {
        return Ok(false);
    }
    let settings = FeasibilitySettings {
        step_s,
        ..Default::default()
    };
    Ok(feasibility::check(dynamics, scaled, &settings)?.feasible)
}

/// Share of the ramps' limits ([`RampLimits`]) a [`PathStop`] aims at: it rides them, and
/// the rest covers their change within one of its steps and during the landing, which keeps
/// the jerk along the path it started with.
pub const PATH_STOP_SHARE: f64 = 0.97;

/// Speed (m/s) and acceleration (m/s²) below which a [`PathStop`] is at rest for real just
/// before its rest: above them [`PathStopped::new`] refuses it.
pub const PATH_STOP_REST_SPEED_MPS: f64 = 1e-3;
/// See [`PATH_STOP_REST_SPEED_MPS`].
pub const PATH_STOP_REST_ACCEL_MPS2: f64 = 1e-2;

/// A trajectory flown through a [`PathStop`] from plan time `start_s`: `p(τ(t))` from the
/// stop's start to its rest, the derivatives by the chain rule as in [`Ramped`].
pub struct PathStopped<'a> {
    inner: &'a dyn Trajectory,
    /// The stop at the start of each of its steps.
    steps: Vec<PathStop>,
    rest_s: f64,
}

impl<'a> PathStopped<'a> {
    /// `inner` flown through the [`PathStop`] from plan time `start_s` at full speed, decided
    /// on `path` (the derivatives of the path the follower flies, which it decides on) with
    /// `limits`. `None` when it does not rest within [`MAX_PATH_STOP_S`], when λ leaves
    /// [0, 1] or rises at a step's start, or when it is not at rest for real just before its
    /// rest ([`PATH_STOP_REST_SPEED_MPS`], [`PATH_STOP_REST_ACCEL_MPS2`]).
    pub fn new(
        inner: &'a dyn Trajectory,
        path: impl Fn(f64) -> PathDerivatives,
        start_s: f64,
        limits: PathStopLimits,
    ) -> Option<Self> {
        let mut stop = PathStop::new(start_s, 1.0, 0.0, limits, &path(start_s));
        let mut steps = vec![stop];
        let most = (MAX_PATH_STOP_S / PATH_STOP_STEP_S) as usize + 2;
        while stop.rest_s().is_none() {
            if steps.len() > most {
                return None;
            }
            stop.advance(steps.len() as f64 * PATH_STOP_STEP_S, &path);
            steps.push(stop);
        }
        let rest_s = stop.rest_s()?;
        // Fail closed on what sampling the derivatives cannot see: λ out of [0, 1] or rising
        // at a step's start, or a rest declared while the vehicle still moves (a step of the
        // setpoints' velocity to 0).
        let sound = steps.iter().enumerate().all(|(k, s)| {
            let [_, l, ld, _] = s.at(k as f64 * PATH_STOP_STEP_S);
            (0.0..=1.0).contains(&l) && ld <= 1e-12
        });
        let [c, l, ld, _] = stop.at(rest_s - 1e-9 * rest_s.max(1.0));
        let d = path(start_s + c);
        let speed = (d[0] * l).norm();
        let accel = (d[1] * (l * l) + d[0] * ld).norm();
        (sound && speed < PATH_STOP_REST_SPEED_MPS && accel < PATH_STOP_REST_ACCEL_MPS2).then_some(
            PathStopped {
                inner,
                steps,
                rest_s,
            },
        )
    }

    /// Plan time covered to rest, s.
    pub fn covered_s(&self) -> f64 {
        self.steps[self.steps.len() - 1].at(self.rest_s)[0]
    }

    /// The stop's `[covered, λ, λ̇, λ̈]` at `t` s into it.
    fn scale_at(&self, t: f64) -> [f64; 4] {
        let k = ((t / PATH_STOP_STEP_S).max(0.0) as usize).min(self.steps.len() - 1);
        self.steps[k].at(t)
    }
}

impl Trajectory for PathStopped<'_> {
    fn duration(&self) -> f64 {
        self.rest_s
    }

    fn state(&self, t: f64) -> CameraState {
        let t = t.clamp(0.0, self.rest_s);
        let [covered, l, ld, ldd] = self.scale_at(t);
        let start = self.steps[0].start_tau();
        scaled_state(self.inner, t, [start + covered, l, ld, ldd, 0.0])
    }
}

/// The plan time (s) the [`PathStop`] from `start_s` covers, when `trajectory` flown through
/// it keeps the bounds of [`ramp_keeps_limits`] and every limit of `dynamics`' vehicle
/// (checked every `step_s`, the jerk also inside each of the stop's steps and just inside
/// its end); `None` when it does not (or does not
/// rest within [`MAX_PATH_STOP_S`]). `path` gives the derivatives of the path the follower
/// flies, on which the stop decides.
pub fn path_stop_keeps_limits(
    dynamics: &Dynamics,
    trajectory: &dyn Trajectory,
    path: impl Fn(f64) -> PathDerivatives,
    start_s: f64,
    step_s: f64,
) -> Result<Option<f64>, RampError> {
    let limits = RampLimits::for_vehicle(dynamics.vehicle()).path_stop();
    let Some(stopped) = PathStopped::new(trajectory, path, start_s, limits) else {
        return Ok(None);
    };
    let rest = stopped.duration();
    let e = 1e-9 * rest.max(1.0);
    // The jerk inside every step of the stop too (λ̈ steps between them), not only every
    // `step_s`.
    let steps = (rest / PATH_STOP_STEP_S).ceil() as usize;
    let inside = (0..steps).map(|k| ((k as f64 + 0.5) * PATH_STOP_STEP_S).min(rest));
    let (h, v) = peak_jerk_at(
        &stopped,
        times(0.0, rest, step_s)
            .chain(inside)
            .chain([(rest - e).max(0.0)]),
    );
    let covered = stopped.covered_s();
    let keeps = scaled_keeps_limits(
        dynamics,
        trajectory,
        &stopped,
        start_s,
        covered,
        (h, v),
        step_s,
    )?;
    Ok(keeps.then_some(covered))
}

/// The shortest ramp from plan time `start_s` whose scaled trajectory keeps every limit
/// of `dynamics`' vehicle, checked every `step_s` seconds, and whose total jerk
/// (`p‴ λ³ + 3 p″ λ λ̇ + p′ λ̈`, what ArduCopter's position controller limits) stays within
/// [`AUTOPILOT_JERK_MPS3`] horizontally and vertically — or, where the plan's own peak over
/// the span the ramp covers is higher, within [`OWN_JERK_MARGIN`] of it.
///
/// A resume takes the septic, a stop the shortest over [`STOP_SHAPES`]. For each shape the
/// lengths of [`RAMP_LENGTHS_S`] are tried shortest first and the gap between the longest
/// that fails and the first that passes is halved [`BISECTIONS`] times; a shape after the
/// first is only tried below the shortest length found so far. When no shape passes at any
/// length the choice is the septic at the longest length, not feasible (the preflight
/// refuses such a path).
pub fn shortest_ramp(
    dynamics: &Dynamics,
    trajectory: &dyn Trajectory,
    kind: RampKind,
    start_s: f64,
    step_s: f64,
) -> Result<RampChoice, RampError> {
    let keeps_limits = |shape: RampShape, length_s: f64| {
        ramp_keeps_limits(dynamics, trajectory, kind, shape, start_s, length_s, step_s)
    };
    let shapes: &[RampShape] = match kind {
        RampKind::Stop => &STOP_SHAPES,
        RampKind::Resume => &[RampShape::Septic],
    };
    let mut best: Option<(RampShape, f64)> = None;
    for &shape in shapes {
        let below = best.map_or(f64::INFINITY, |(_, l)| l);
        if let Some(length_s) = shortest_length(|l| keeps_limits(shape, l), below)? {
            best = Some((shape, length_s));
        }
    }
    Ok(match best {
        Some((shape, length_s)) => RampChoice {
            shape,
            length_s,
            feasible: true,
        },
        None => RampChoice {
            shape: RampShape::Septic,
            length_s: RAMP_LENGTHS_S[RAMP_LENGTHS_S.len() - 1],
            feasible: false,
        },
    })
}

/// The shortest length (s) under `below` that `keeps_limits`: the first of
/// [`RAMP_LENGTHS_S`] under `below` that passes (or `below` itself, when it passes and no
/// shorter one of the list does), refined by [`BISECTIONS`] halvings of the gap to the
/// longest that failed. `None` when none passes.
fn shortest_length(
    mut keeps_limits: impl FnMut(f64) -> Result<bool, RampError>,
    below: f64,
) -> Result<Option<f64>, RampError> {
    let mut failed = None;
    let mut ok = None;
    for &length_s in RAMP_LENGTHS_S.iter().take_while(|&&l| l < below) {
        if keeps_limits(length_s)? {
            ok = Some(length_s);
            break;
        }
        failed = Some(length_s);
    }
    if ok.is_none() && below.is_finite() && keeps_limits(below)? {
        ok = Some(below);
    }
    let Some(mut ok) = ok else {
        return Ok(None);
    };
    // Halve the gap to the longest that failed (a shorter ramp stops sooner: a stop covers
    // L / 2 s of plan time).
    if let Some(mut failed) = failed {
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (failed + ok);
            if keeps_limits(mid)? {
                ok = mid;
            } else {
                failed = mid;
            }
        }
    }
    Ok(Some(ok))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::Vehicle;
    use nalgebra::Vector3;

    #[test]
    fn smoothstep_is_flat_to_the_third_derivative_at_both_ends() {
        for u in [0.0, 1.0] {
            let [s, s1, s2, s3, _] = smoothstep(u);
            assert_eq!(s, u);
            assert_eq!([s1, s2, s3], [0.0, 0.0, 0.0], "u = {u}");
        }
        // Derivatives against central differences.
        let h = 1e-5;
        for u in [0.1, 0.3, 0.5, 0.77] {
            let d = |k: usize| (smoothstep(u + h)[k] - smoothstep(u - h)[k]) / (2.0 * h);
            for k in 0..4 {
                let want = smoothstep(u)[k + 1];
                assert!(
                    (d(k) - want).abs() < 1e-6 * (1.0 + want.abs()),
                    "k {k} u {u}"
                );
            }
            let di = (smoothstep_integral(u + h) - smoothstep_integral(u - h)) / (2.0 * h);
            assert!((di - smoothstep(u)[0]).abs() < 1e-8);
        }
        assert!((smoothstep_integral(1.0) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn a_stop_ramp_covers_half_its_length_and_ends_at_rest() {
        let [tau, l1, l2, l3, l4] =
            ramp_plan_time(RampKind::Stop, RampShape::Septic, 10.0, 4.0, 4.0);
        assert!((tau - 12.0).abs() < 1e-12);
        assert_eq!([l1, l2, l3, l4], [0.0, 0.0, 0.0, 0.0]);
        // After the end, still at rest.
        assert!(
            (ramp_plan_time(RampKind::Stop, RampShape::Septic, 10.0, 4.0, 9.0)[0] - 12.0).abs()
                < 1e-12
        );
        let start = ramp_plan_time(RampKind::Stop, RampShape::Septic, 10.0, 4.0, 0.0);
        assert_eq!(start, [10.0, 1.0, 0.0, 0.0, 0.0]);
        // Resume: from rest to full speed; then plan time runs at 1.
        let r = ramp_plan_time(RampKind::Resume, RampShape::Septic, 12.0, 4.0, 4.0);
        assert!((r[0] - 14.0).abs() < 1e-12 && r[1] == 1.0);
        assert!(
            (ramp_plan_time(RampKind::Resume, RampShape::Septic, 12.0, 4.0, 6.0)[0] - 16.0).abs()
                < 1e-12
        );
    }

    /// A uniform circle of radius `r` (m) at speed `v` (m/s), 20 m up, looking at its centre.
    struct Circle {
        r: f64,
        w: f64,
        duration: f64,
    }

    fn circle(r: f64, v: f64, duration: f64) -> Circle {
        Circle {
            r,
            w: v / r,
            duration,
        }
    }

    impl Trajectory for Circle {
        fn duration(&self) -> f64 {
            self.duration
        }
        fn state(&self, t: f64) -> CameraState {
            let (r, w) = (self.r, self.w);
            let t = t.clamp(0.0, self.duration);
            let (s, c) = (w * t).sin_cos();
            let from = [
                Vector3::new(r * c, r * s, 20.0),
                Vector3::new(-r * w * s, r * w * c, 0.0),
                Vector3::new(-r * w * w * c, -r * w * w * s, 0.0),
                Vector3::new(r * w.powi(3) * s, -r * w.powi(3) * c, 0.0),
                Vector3::new(r * w.powi(4) * c, r * w.powi(4) * s, 0.0),
            ];
            let z = Vector3::zeros();
            CameraState {
                t,
                from,
                at: [z, z, z, z, z],
            }
        }
    }

    #[test]
    fn the_ramped_path_is_the_planned_path_and_its_speed_is_scaled() {
        let c = circle(30.0, 8.0, 60.0);
        let ramped = Ramped::new(&c, RampKind::Stop, RampShape::Septic, 5.0, 3.0);
        for k in 0..=30 {
            let t = k as f64 * 0.1;
            let tau = ramp_plan_time(RampKind::Stop, RampShape::Septic, 5.0, 3.0, t);
            let s = ramped.state(t);
            let p = c.state(tau[0]);
            assert!(
                (s.from[0] - p.from[0]).norm() < 1e-12,
                "on the path at t {t}"
            );
            assert!((s.from[1] - p.from[1] * tau[1]).norm() < 1e-9, "v = p'·λ");
            // Speed along the circle: 8 m/s · λ.
            assert!((s.from[1].norm() - 8.0 * tau[1]).abs() < 1e-9);
        }
        // The end of a stop ramp is at rest.
        let end = ramped.state(3.0);
        for k in 1..5 {
            assert!(end.from[k].norm() < 1e-9, "derivative {k}");
        }
    }

    #[test]
    fn the_ramped_derivatives_match_finite_differences() {
        let c = circle(30.0, 8.0, 60.0);
        let ramped = Ramped::new(&c, RampKind::Resume, RampShape::Septic, 2.0, 2.0);
        let h = 1e-4;
        for t in [0.3, 0.9, 1.4] {
            let (a, b, m) = (ramped.state(t - h), ramped.state(t + h), ramped.state(t));
            for k in 0..4 {
                let fd = (b.from[k] - a.from[k]) / (2.0 * h);
                let err = (fd - m.from[k + 1]).norm();
                assert!(
                    err < 1e-5 * (1.0 + m.from[k + 1].norm()),
                    "k {k} t {t}: {err}"
                );
            }
        }
    }

    /// A straight line east at `v` m/s, 20 m up, looking at a point 100 m to its north.
    struct Line {
        v: f64,
        duration: f64,
    }

    impl Trajectory for Line {
        fn duration(&self) -> f64 {
            self.duration
        }
        fn state(&self, t: f64) -> CameraState {
            let t = t.clamp(0.0, self.duration);
            let z = Vector3::zeros();
            CameraState {
                t,
                from: [
                    Vector3::new(self.v * t, 0.0, 20.0),
                    Vector3::new(self.v, 0.0, 0.0),
                    z,
                    z,
                    z,
                ],
                at: [
                    Vector3::new(self.v * t, 100.0, 0.0),
                    Vector3::new(self.v, 0.0, 0.0),
                    z,
                    z,
                    z,
                ],
            }
        }
    }

    fn iris() -> Dynamics {
        Dynamics::new(&Vehicle::preset("iris-plus").unwrap()).unwrap()
    }

    /// The jerk-limited time-optimal stop from `v` (m/s) with the deceleration at most `a`
    /// (m/s²) and the jerk at most `j` (m/s³), m: jerk −j for a/j s, −a held, jerk +j for
    /// a/j s (point-symmetric, so the distance is v·T/2 with T = v/a + a/j); a triangle
    /// (T = 2·sqrt(v/j)) when `a` is not reached, v < a²/j.
    fn time_optimal_stop_m(v: f64, a: f64, j: f64) -> f64 {
        let t = if v < a * a / j {
            2.0 * (v / j).sqrt()
        } else {
            v / a + a / j
        };
        0.5 * v * t
    }

    /// The tilt limit's deceleration on level flight, g·tan(tilt_max), m/s².
    fn tilt_deceleration() -> f64 {
        crate::vehicle::GRAVITY_MPS2 * Vehicle::preset("iris-plus").unwrap().tilt_max_rad.tan()
    }

    /// What a ramp may use of the deceleration and of the jerk: [`AUTOPILOT_HEADROOM`] of
    /// g·tan(tilt_max) (m/s²) and of [`AUTOPILOT_JERK_MPS3`] (m/s³).
    fn ramp_limits() -> (f64, f64) {
        (
            AUTOPILOT_HEADROOM * tilt_deceleration(),
            AUTOPILOT_HEADROOM * AUTOPILOT_JERK_MPS3,
        )
    }

    #[test]
    fn a_stop_on_a_straight_line_is_close_to_the_time_optimal_one() {
        let dynamics = iris();
        let (a, j) = ramp_limits();
        for v in [1.0, 2.0, 5.0, 8.0, 9.5] {
            let line = Line { v, duration: 60.0 };
            let c = shortest_ramp(&dynamics, &line, RampKind::Stop, 10.0, 0.02).unwrap();
            assert!(c.feasible, "{v}: {c:?}");
            assert!(matches!(c.shape, RampShape::SCurve { .. }), "{v}: {c:?}");
            // A stop covers L/2 s of plan time at v.
            let d = 0.5 * c.length_s * v;
            let best = time_optimal_stop_m(v, a, j);
            let ratio = d / best;
            // Never shorter than the optimum within the ramp's share of the limits (they
            // are really kept), within 5 % of it (the jerk fractions tried and the last
            // bisection step).
            eprintln!("line {v} m/s: stop {d:.3} m, optimum {best:.3} m, ratio {ratio:.4}, {c:?}");
            assert!(
                (0.995..=1.05).contains(&ratio),
                "{v} m/s: {d} m, optimum {best} m, {c:?}"
            );
        }
    }

    /// Position of the ramp of `choice` on `traj` from plan time `start` at `t` s, from the
    /// plan time alone (no derivative of the code under test).
    fn flown(traj: &dyn Trajectory, choice: RampChoice, start: f64, t: f64) -> Vector3<f64> {
        let tau = ramp_plan_time(RampKind::Stop, choice.shape, start, choice.length_s, t)[0];
        traj.state(tau).from[0]
    }

    #[test]
    fn a_stop_on_a_circle_keeps_the_tilt_and_the_jerk_at_every_fine_sample() {
        let dynamics = iris();
        let tilt_max = Vehicle::preset("iris-plus").unwrap().tilt_max_rad;
        // 9.5 m/s on 30 m: 3.0 m/s² of centripetal acceleration before the stop starts.
        let c = circle(30.0, 9.5, 60.0);
        let choice = shortest_ramp(&dynamics, &c, RampKind::Stop, 10.0, 0.02).unwrap();
        assert!(
            choice.feasible && matches!(choice.shape, RampShape::SCurve { .. }),
            "{choice:?}"
        );
        // Finite differences of the flown position every millisecond (3rd differences for
        // the jerk, over ±2 ms), the tilt from the acceleration and gravity.
        let h = 1e-3;
        let x = |t: f64| flown(&c, choice, 10.0, t);
        let (mut tilt_peak, mut jerk_peak) = (0.0f64, 0.0f64);
        let n = (choice.length_s / h).round() as usize;
        for k in 0..=n {
            let t = k as f64 * h;
            let acc = (x(t + h) - 2.0 * x(t) + x(t - h)) / (h * h);
            let jerk = (x(t + 2.0 * h) - 2.0 * x(t + h) + 2.0 * x(t - h) - x(t - 2.0 * h))
                / (2.0 * h * h * h);
            let tilt = acc.xy().norm().atan2(crate::vehicle::GRAVITY_MPS2 + acc.z);
            tilt_peak = tilt_peak.max(tilt);
            jerk_peak = jerk_peak.max(jerk.xy().norm());
        }
        eprintln!(
            "circle: tilt peak {:.3} deg (limit {:.1}), jerk peak {jerk_peak:.4} m/s³, {choice:?}",
            tilt_peak.to_degrees(),
            tilt_max.to_degrees()
        );
        // Within the ramp's share of the limits (the search samples every 20 ms; the fine
        // samples find at most a hair more), and close to them: the ramp is as short as
        // they allow. Level flight: the horizontal acceleration is g·tan(tilt).
        let (a_max, j_max) = ramp_limits();
        let a_peak = crate::vehicle::GRAVITY_MPS2 * tilt_peak.tan();
        assert!(tilt_peak <= tilt_max, "tilt {} deg", tilt_peak.to_degrees());
        assert!(
            a_peak <= a_max * 1.002,
            "horizontal acceleration {a_peak} m/s²"
        );
        assert!(jerk_peak <= j_max * 1.002, "jerk {jerk_peak}");
        assert!(
            jerk_peak > 0.95 * j_max || a_peak > 0.95 * a_max,
            "neither limit binds: tilt {} deg, jerk {jerk_peak}, {choice:?}",
            tilt_peak.to_degrees()
        );
        // Within 25 % of the straight-line time-optimal stop from 9.5 m/s, though the
        // circle's own acceleration takes part of the tilt and its terms add to the jerk.
        let ratio = 0.5 * choice.length_s * 9.5 / time_optimal_stop_m(9.5, a_max, j_max);
        eprintln!("circle: {ratio:.4} × the straight-line time-optimal stop");
        assert!(ratio <= 1.25, "{ratio} {choice:?}");
    }

    #[test]
    fn an_s_curve_stop_is_continuous_to_the_acceleration_at_its_ends_and_joins() {
        let c = circle(30.0, 9.5, 60.0);
        let shape = RampShape::SCurve { jerk_fraction: 0.8 };
        let ramped = Ramped::new(&c, RampKind::Stop, shape, 10.0, 3.5);
        // At its start it flies on as the plan does (λ = 1, λ̇ = 0); the jerk starts.
        let (start, plan) = (ramped.state(0.0), c.state(10.0));
        for k in 0..3 {
            assert!(
                (start.from[k] - plan.from[k]).norm() < 1e-12,
                "derivative {k}"
            );
        }
        // At its end it is at rest: no speed, no acceleration.
        let end = ramped.state(3.5);
        assert!(end.from[1].norm() < 1e-12 && end.from[2].norm() < 1e-12);
        // At the joins position, velocity, acceleration are continuous; the jerk steps.
        let e = 1e-9;
        for t in ramped.joins_s().unwrap() {
            let (a, b) = (ramped.state(t - e), ramped.state(t + e));
            for k in 0..3 {
                assert!(
                    (a.from[k] - b.from[k]).norm() < 1e-6,
                    "derivative {k} at {t}"
                );
            }
            assert!(
                (a.from[3] - b.from[3]).norm() > 0.5,
                "the jerk steps at {t}"
            );
        }
        // And the derivatives are those of the position (finite differences), off the joins.
        let h = 1e-5;
        for t in [0.3, 1.0, 1.75, 3.2] {
            let (a, b, m) = (ramped.state(t - h), ramped.state(t + h), ramped.state(t));
            for k in 0..3 {
                let fd = (b.from[k] - a.from[k]) / (2.0 * h);
                assert!(
                    (fd - m.from[k + 1]).norm() < 1e-4 * (1.0 + m.from[k + 1].norm()),
                    "k {k} t {t}"
                );
            }
        }
        // The plan time covered is half the length (point symmetry), as for the septic.
        assert!((ramp_plan_time(RampKind::Stop, shape, 10.0, 3.5, 3.5)[0] - 11.75).abs() < 1e-12);
    }

    #[test]
    fn a_fast_circle_needs_a_longer_stop_than_a_slow_one() {
        let dynamics = iris();
        let slow = circle(30.0, 2.0, 60.0);
        let fast = circle(30.0, 9.5, 60.0);
        let a = shortest_ramp(&dynamics, &slow, RampKind::Stop, 10.0, 0.02).unwrap();
        let b = shortest_ramp(&dynamics, &fast, RampKind::Stop, 10.0, 0.02).unwrap();
        assert!(a.feasible && b.feasible, "{a:?} {b:?}");
        assert!(b.length_s > a.length_s, "{a:?} {b:?}");
        // From 2 m/s the triangle (jerk fraction 1) is the time-optimal shape: its λ̈ peaks
        // at 4/L², so 0.9 × ArduPilot's 5 m/s³ asks L ≥ sqrt(4·2/4.5) = 1.333 s (the septic
        // needs more); the jerk fraction 0.9 asks 1.340 s, within the last bisection step,
        // and may win by that step.
        assert!(
            matches!(a.shape, RampShape::SCurve { jerk_fraction } if jerk_fraction >= 0.9),
            "{a:?}"
        );
        assert!((1.33..1.39).contains(&a.length_s), "{a:?}");
        // The chosen ramps really keep every limit, and a ramp of the same shape shorter by
        // the last bisection step (1/32 of the gap of the lengths tried around it) does not.
        let settings = FeasibilitySettings::default();
        for (traj, choice) in [(&slow, a), (&fast, b)] {
            let ok = Ramped::new(traj, RampKind::Stop, choice.shape, 10.0, choice.length_s);
            assert!(
                feasibility::check(&dynamics, &ok, &settings)
                    .unwrap()
                    .feasible
            );
            let (h, _) = peak_ramp_jerk(&ok, 0.02);
            assert!(h <= AUTOPILOT_HEADROOM * AUTOPILOT_JERK_MPS3 + 1e-9, "{h}");
            let i = RAMP_LENGTHS_S
                .iter()
                .position(|&l| l >= choice.length_s)
                .unwrap();
            let step = (RAMP_LENGTHS_S[i] - RAMP_LENGTHS_S[i - 1]) / 32.0;
            let shorter = choice.length_s - step;
            let keeps = ramp_keeps_limits(
                &dynamics,
                traj,
                RampKind::Stop,
                choice.shape,
                10.0,
                shorter,
                0.02,
            )
            .unwrap();
            assert!(!keeps, "{shorter} s keeps the limits too: {choice:?}");
        }
        // A resume is still the septic.
        let r = shortest_ramp(&dynamics, &slow, RampKind::Resume, 10.0, 0.02).unwrap();
        assert_eq!(r.shape, RampShape::Septic);
    }

    #[test]
    fn the_septic_peaks_are_its_largest_slope_and_curvature() {
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        for k in 0..=100_000 {
            let [_, a, b, _, _] = smoothstep(k as f64 / 100_000.0);
            s1 = s1.max(a);
            s2 = s2.max(b.abs());
        }
        assert!((s1 - SEPTIC_PEAK_SLOPE).abs() < 1e-9, "{s1}");
        assert!((s2 - SEPTIC_PEAK_CURVATURE).abs() < 1e-8, "{s2}");
        assert_eq!(
            RampShape::Septic.peaks(),
            [SEPTIC_PEAK_SLOPE, SEPTIC_PEAK_CURVATURE]
        );
    }

    #[test]
    fn a_scale_stop_from_full_speed_is_the_s_curve_stop() {
        for f in [1.0, 0.8, 0.6] {
            let shape = RampShape::SCurve { jerk_fraction: f };
            let l = 3.2;
            let [a, j] = shape.peaks();
            let stop = ScaleStop::new(1.0, 0.0, a / l, j / (l * l));
            assert!(
                (stop.duration_s() - l).abs() < 1e-12,
                "{f}: {}",
                stop.duration_s()
            );
            for k in 0..=64 {
                let t = l * k as f64 / 64.0;
                let [tau, lambda, rate, _, _] = ramp_plan_time(RampKind::Stop, shape, 0.0, l, t);
                let [i, sl, sr, _] = stop.at(t);
                assert!(
                    (i - tau).abs() < 1e-12 && (sl - lambda).abs() < 1e-12,
                    "{f} {t}"
                );
                assert!((sr - rate).abs() < 1e-9, "{f} {t}: {sr} {rate}");
            }
        }
    }

    #[test]
    fn a_scale_stop_from_a_rising_scale_is_continuous_bounded_and_ends_at_rest() {
        let (rate_max, jerk) = (0.5, 0.4);
        for (l0, r0) in [(0.1, 0.3), (0.5, 0.9), (0.9, 0.2), (0.02, 0.05), (1.0, 0.0)] {
            let stop = ScaleStop::new(l0, r0, rate_max, jerk);
            let [i, l, r, _] = stop.at(0.0);
            assert_eq!((i, l, r), (0.0, l0, r0), "starts where the resume is");
            let end = stop.at(stop.duration_s());
            assert!(
                end[1].abs() < 1e-12 && end[2].abs() < 1e-12,
                "{l0} {r0}: {end:?}"
            );
            // λ̇ is the derivative of λ and λ of the integral; λ̈ within the jerk, λ̇ within
            // its bound, λ at most its peak.
            let (n, d) = (4000, stop.duration_s());
            let h = d / n as f64;
            for k in 1..n {
                let t = k as f64 * h;
                let (a, b) = (stop.at(t - 1e-6), stop.at(t + 1e-6));
                let here = stop.at(t);
                assert!(
                    ((b[0] - a[0]) / 2e-6 - here[1]).abs() < 1e-6,
                    "{l0} {r0} {t}"
                );
                assert!(
                    ((b[1] - a[1]) / 2e-6 - here[2]).abs() < 1e-5,
                    "{l0} {r0} {t}"
                );
                assert!(((b[2] - a[2]) / 2e-6).abs() <= jerk + 1e-6);
                // λ̈ is the derivative of λ̇ (except across a phase's end, where it steps).
                let same_phase = a[3] == b[3];
                assert!(
                    !same_phase || ((b[2] - a[2]) / 2e-6 - here[3]).abs() < 1e-4,
                    "λ̈ at {t}"
                );
                assert!(here[2] >= -rate_max - 1e-12);
                assert!(here[1] <= stop.peak_lambda() + 1e-12 && here[1] >= 0.0);
            }
        }
        // From a high state it reaches the rate bound and holds it: a plateau.
        let long = ScaleStop::new(1.0, 0.0, 0.2, 1.0);
        assert!((long.at(2.0)[2] + 0.2).abs() < 1e-12);
        assert!((long.duration_s() - (1.0 / 0.2 + 0.2 / 1.0)).abs() < 1e-12);
    }

    #[test]
    fn keeping_a_septic_resume_below_one_never_needs_more_than_its_own_peak_curvature() {
        // Turning λ̇ round from a resume's state at |λ̈| = c reaches λ + λ̇²/2c; with the
        // septic's own peak curvature that stays at or below 1 from every point of the ramp
        // (length 1: rates scale with it).
        for k in 0..=10_000 {
            let [s, s1, _, _, _] = smoothstep(k as f64 / 10_000.0);
            let reach = s + s1 * s1 / (2.0 * SEPTIC_PEAK_CURVATURE);
            assert!(reach <= 1.0 + 1e-12, "u {}: {reach}", k as f64 / 10_000.0);
        }
    }
}

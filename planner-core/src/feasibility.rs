//! Feasibility: does a camera trajectory respect every limit of the vehicle?
//!
//! Each [`Quantity`] is one limit of [`Vehicle`]: each propeller's thrust minimum and maximum,
//! horizontal speed, climb rate, descent rate, tilt, and the gimbal pitch range. Values and
//! limits are in SI units (N, m/s, rad); [`Quantity::display`] converts angles to degrees for
//! people.
//!
//! The limits are of two kinds ([`LimitKind`]): the **vehicle**'s (thrust, speed, climb,
//! descent, tilt), which decide whether the vehicle can fly the trajectory, and the
//! **framing**'s (the gimbal pitch range), which decide only whether the camera can look
//! where the shot wants: past its range the gimbal is held at its stop and the look is off
//! by the difference. They are reported apart ([`FeasibilityReport::violations`] and
//! [`FeasibilityReport::framing`]).
//!
//! * [`margins`]: the signed margin of every limit at one [`FlatSample`] (negative = broken),
//!   allocation-free and generic over the scalar, for optimisers calling it in a loop.
//! * [`check`]: samples a whole [`Trajectory`] on a uniform time grid and reports, per
//!   quantity, its extreme value and every interval where the limit is broken.

use crate::dynamics::{Dynamics, FlatSample};
use crate::trajectory::Trajectory;
use crate::vehicle::Vehicle;
use nalgebra::RealField;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::str::FromStr;

/// One limit of the vehicle.
///
/// Serialises as its display name: `thrust_min[i]`, `thrust_max[i]`, `speed_horizontal`,
/// `climb`, `descent`, `tilt`, `gimbal_pitch_min`, `gimbal_pitch_max`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Quantity {
    /// Thrust of propeller `propeller` (motor order of [`crate::vehicle`]) ≥ `thrust_min_n`, N.
    ThrustMin {
        /// Propeller index 0..4.
        propeller: usize,
    },
    /// Thrust of propeller `propeller` ≤ `thrust_max_n`, N.
    ThrustMax {
        /// Propeller index 0..4.
        propeller: usize,
    },
    /// ‖v_xy‖ ≤ `speed_max_horizontal_mps`, m/s.
    SpeedHorizontal,
    /// v_z ≤ `climb_max_mps`, m/s.
    Climb,
    /// −v_z ≤ `descent_max_mps`, m/s (the value is the descent rate, positive going down).
    Descent,
    /// Tilt of the thrust axis ≤ `tilt_max_rad`, rad.
    Tilt,
    /// Gimbal pitch ≥ `gimbal_pitch_rad[0]`, rad.
    GimbalPitchMin,
    /// Gimbal pitch ≤ `gimbal_pitch_rad[1]`, rad.
    GimbalPitchMax,
}

/// What breaking a limit costs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitKind {
    /// A limit of the vehicle's flight (thrust, speed, climb, descent, tilt): broken, the
    /// vehicle cannot fly the trajectory as planned.
    Vehicle,
    /// A limit of the framing (the gimbal pitch range): broken, the vehicle still flies the
    /// trajectory, with the gimbal held at its stop and the look off by the excess.
    Framing,
}

/// Which side of its limit a quantity must stay.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Bound {
    /// value ≥ limit.
    Lower,
    /// value ≤ limit.
    Upper,
}

impl Quantity {
    /// Number of quantities.
    pub const COUNT: usize = 14;

    /// Every quantity, in the order of [`Quantity::index`].
    pub const ALL: [Quantity; Self::COUNT] = [
        Quantity::ThrustMin { propeller: 0 },
        Quantity::ThrustMin { propeller: 1 },
        Quantity::ThrustMin { propeller: 2 },
        Quantity::ThrustMin { propeller: 3 },
        Quantity::ThrustMax { propeller: 0 },
        Quantity::ThrustMax { propeller: 1 },
        Quantity::ThrustMax { propeller: 2 },
        Quantity::ThrustMax { propeller: 3 },
        Quantity::SpeedHorizontal,
        Quantity::Climb,
        Quantity::Descent,
        Quantity::Tilt,
        Quantity::GimbalPitchMin,
        Quantity::GimbalPitchMax,
    ];

    /// Position in [`Quantity::ALL`]. Panics on a propeller index ≥ 4.
    pub fn index(self) -> usize {
        match self {
            Quantity::ThrustMin { propeller } => {
                assert!(propeller < 4, "propeller index {propeller} out of 0..4");
                propeller
            }
            Quantity::ThrustMax { propeller } => {
                assert!(propeller < 4, "propeller index {propeller} out of 0..4");
                4 + propeller
            }
            Quantity::SpeedHorizontal => 8,
            Quantity::Climb => 9,
            Quantity::Descent => 10,
            Quantity::Tilt => 11,
            Quantity::GimbalPitchMin => 12,
            Quantity::GimbalPitchMax => 13,
        }
    }

    /// Whether the limit is the vehicle's or the framing's.
    pub fn kind(self) -> LimitKind {
        match self {
            Quantity::GimbalPitchMin | Quantity::GimbalPitchMax => LimitKind::Framing,
            _ => LimitKind::Vehicle,
        }
    }

    /// Which side of the limit is allowed.
    pub fn bound(self) -> Bound {
        match self {
            Quantity::ThrustMin { .. } | Quantity::GimbalPitchMin => Bound::Lower,
            _ => Bound::Upper,
        }
    }

    /// The SI unit of [`Quantity::value`] and [`Quantity::limit`].
    pub fn unit(self) -> &'static str {
        match self {
            Quantity::ThrustMin { .. } | Quantity::ThrustMax { .. } => "N",
            Quantity::SpeedHorizontal | Quantity::Climb | Quantity::Descent => "m/s",
            Quantity::Tilt | Quantity::GimbalPitchMin | Quantity::GimbalPitchMax => "rad",
        }
    }

    /// A value of this quantity for people: angles in degrees, the rest unchanged, with the
    /// unit.
    pub fn display(self, value_si: f64) -> (f64, &'static str) {
        match self.unit() {
            "rad" => (value_si.to_degrees(), "deg"),
            unit => (value_si, unit),
        }
    }

    /// The limit of this quantity on `vehicle`, SI.
    pub fn limit(self, vehicle: &Vehicle) -> f64 {
        match self {
            Quantity::ThrustMin { .. } => vehicle.thrust_min_n,
            Quantity::ThrustMax { .. } => vehicle.thrust_max_n,
            Quantity::SpeedHorizontal => vehicle.speed_max_horizontal_mps,
            Quantity::Climb => vehicle.climb_max_mps,
            Quantity::Descent => vehicle.descent_max_mps,
            Quantity::Tilt => vehicle.tilt_max_rad,
            Quantity::GimbalPitchMin => vehicle.gimbal_pitch_rad[0],
            Quantity::GimbalPitchMax => vehicle.gimbal_pitch_rad[1],
        }
    }

    /// The value of this quantity at a sample, SI.
    pub fn value<T: RealField + Copy>(self, s: &FlatSample<T>) -> T {
        match self {
            Quantity::ThrustMin { propeller } | Quantity::ThrustMax { propeller } => {
                s.thrusts_n[propeller]
            }
            Quantity::SpeedHorizontal => {
                let v2 = s.velocity.x * s.velocity.x + s.velocity.y * s.velocity.y;
                // √ at 0 has no derivative; keep dual parts finite at rest.
                if v2 > T::zero() { v2.sqrt() } else { T::zero() }
            }
            Quantity::Climb => s.velocity.z,
            Quantity::Descent => -s.velocity.z,
            Quantity::Tilt => s.tilt_rad,
            Quantity::GimbalPitchMin | Quantity::GimbalPitchMax => s.gimbal_pitch_rad,
        }
    }

    /// Signed margin of `value` to the limit: limit − value for an upper bound, value − limit
    /// for a lower one; negative = broken. SI.
    pub fn margin<T: RealField + Copy>(self, value: T, vehicle: &Vehicle) -> T {
        let limit: T = nalgebra::convert(self.limit(vehicle));
        match self.bound() {
            Bound::Upper => limit - value,
            Bound::Lower => value - limit,
        }
    }
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Quantity::ThrustMin { propeller } => write!(f, "thrust_min[{propeller}]"),
            Quantity::ThrustMax { propeller } => write!(f, "thrust_max[{propeller}]"),
            Quantity::SpeedHorizontal => f.write_str("speed_horizontal"),
            Quantity::Climb => f.write_str("climb"),
            Quantity::Descent => f.write_str("descent"),
            Quantity::Tilt => f.write_str("tilt"),
            Quantity::GimbalPitchMin => f.write_str("gimbal_pitch_min"),
            Quantity::GimbalPitchMax => f.write_str("gimbal_pitch_max"),
        }
    }
}

/// A name that is not a [`Quantity`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown feasibility quantity {0:?}; expected thrust_min[0..3], thrust_max[0..3], speed_horizontal, climb, descent, tilt, gimbal_pitch_min or gimbal_pitch_max"
)]
pub struct UnknownQuantity(pub String);

impl FromStr for Quantity {
    type Err = UnknownQuantity;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Quantity::ALL
            .into_iter()
            .find(|q| q.to_string() == s)
            .ok_or_else(|| UnknownQuantity(s.to_string()))
    }
}

impl Serialize for Quantity {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Quantity {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let s = String::deserialize(deserializer)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// Signed margin of every limit at one sample, SI (N, m/s, rad); negative = broken.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins<T = f64> {
    /// f_i − thrust_min_n per propeller, N.
    pub thrust_min_n: [T; 4],
    /// thrust_max_n − f_i per propeller, N.
    pub thrust_max_n: [T; 4],
    /// speed_max_horizontal_mps − ‖v_xy‖, m/s.
    pub speed_horizontal_mps: T,
    /// climb_max_mps − v_z, m/s.
    pub climb_mps: T,
    /// descent_max_mps + v_z, m/s.
    pub descent_mps: T,
    /// tilt_max_rad − tilt, rad.
    pub tilt_rad: T,
    /// pitch − `gimbal_pitch_rad[0]`, rad.
    pub gimbal_pitch_min_rad: T,
    /// `gimbal_pitch_rad[1]` − pitch, rad.
    pub gimbal_pitch_max_rad: T,
}

impl<T: RealField + Copy> Margins<T> {
    /// The margin of one quantity.
    pub fn get(&self, q: Quantity) -> T {
        match q {
            Quantity::ThrustMin { propeller } => self.thrust_min_n[propeller],
            Quantity::ThrustMax { propeller } => self.thrust_max_n[propeller],
            Quantity::SpeedHorizontal => self.speed_horizontal_mps,
            Quantity::Climb => self.climb_mps,
            Quantity::Descent => self.descent_mps,
            Quantity::Tilt => self.tilt_rad,
            Quantity::GimbalPitchMin => self.gimbal_pitch_min_rad,
            Quantity::GimbalPitchMax => self.gimbal_pitch_max_rad,
        }
    }

    /// The smallest margin and its quantity (first in [`Quantity::ALL`] order on ties). The
    /// margins have different units, so this is only meaningful for its sign.
    pub fn worst(&self) -> (Quantity, T) {
        let mut worst = (Quantity::ALL[0], self.get(Quantity::ALL[0]));
        for q in Quantity::ALL.into_iter().skip(1) {
            let m = self.get(q);
            if m < worst.1 {
                worst = (q, m);
            }
        }
        worst
    }

    /// True when no margin is below −`slack` (SI units of each quantity).
    pub fn all_within(&self, slack: f64) -> bool {
        let slack: T = nalgebra::convert(slack);
        Quantity::ALL.into_iter().all(|q| self.get(q) >= -slack)
    }
}

/// The signed margins of every limit of `vehicle` at sample `s`. Allocation-free.
pub fn margins<T: RealField + Copy>(vehicle: &Vehicle, s: &FlatSample<T>) -> Margins<T> {
    let m = |q: Quantity| q.margin(q.value(s), vehicle);
    Margins {
        thrust_min_n: std::array::from_fn(|i| m(Quantity::ThrustMin { propeller: i })),
        thrust_max_n: std::array::from_fn(|i| m(Quantity::ThrustMax { propeller: i })),
        speed_horizontal_mps: m(Quantity::SpeedHorizontal),
        climb_mps: m(Quantity::Climb),
        descent_mps: m(Quantity::Descent),
        tilt_rad: m(Quantity::Tilt),
        gimbal_pitch_min_rad: m(Quantity::GimbalPitchMin),
        gimbal_pitch_max_rad: m(Quantity::GimbalPitchMax),
    }
}

/// Tunables of [`check`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FeasibilitySettings {
    /// Largest step of the time grid, s. The grid is uniform with step
    /// duration / ⌈duration / step_s⌉ ≤ step_s and always contains both ends. Default 0.02 s.
    pub step_s: f64,
    /// A limit counts as broken only when its margin is below −slack (SI units of each
    /// quantity), so that a value exactly at its limit (e.g. a gimbal at −90° against a
    /// −90° stop, after a degree-to-radian round trip) is not reported. Default 1e-9.
    pub slack: f64,
}

impl Default for FeasibilitySettings {
    fn default() -> Self {
        FeasibilitySettings {
            step_s: 0.02,
            slack: 1e-9,
        }
    }
}

/// The extreme of one quantity over a trajectory: the sample with the smallest margin (the
/// maximum for an upper bound, the minimum for a lower bound).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Extreme {
    /// The quantity.
    pub quantity: Quantity,
    /// Its value at the extreme, SI ([`Quantity::unit`]).
    pub value: f64,
    /// Time of the extreme, s (the first one on ties).
    pub t: f64,
    /// The limit, SI.
    pub limit: f64,
    /// Signed margin at the extreme, SI; negative = broken.
    pub margin: f64,
}

/// An interval where one limit is broken.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    /// The quantity.
    pub quantity: Quantity,
    /// Start, s: the grid point before the first violating sample (the limit is first broken
    /// somewhere in between), or the trajectory's start.
    pub t_start: f64,
    /// End, s: the grid point after the last violating sample, or the trajectory's end.
    pub t_end: f64,
    /// The value at the worst sample of the interval, SI ([`Quantity::unit`]).
    pub worst: f64,
    /// Time of the worst sample, s.
    pub t_worst: f64,
    /// The limit, SI.
    pub limit: f64,
}

/// An interval where the camera would look past the gimbal's pitch range: the vehicle
/// flies it, with the gimbal held at its stop and the look off by up to `off_max_rad`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FramingViolation {
    /// The broken interval ([`Quantity::GimbalPitchMin`] or [`Quantity::GimbalPitchMax`];
    /// its ends are grid points, as for every [`Violation`]).
    pub interval: Violation,
    /// How long the gimbal is held at its stop, s: the time between the crossings of the
    /// limit, each interpolated linearly between the two grid points around it (the
    /// interval's start or end when the trajectory starts or ends past the limit).
    pub held_s: f64,
    /// The largest angle between the look the shot wants and the look the gimbal held at its
    /// stop gives, rad: |worst pitch − limit| (the heading is the vehicle's, so both looks
    /// lie in one vertical plane and differ by their pitch only).
    pub off_max_rad: f64,
}

/// Feasibility of a whole trajectory.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FeasibilityReport {
    /// The flat samples on the time grid, in time order.
    pub samples: Vec<FlatSample>,
    /// One extreme per quantity, in [`Quantity::ALL`] order.
    pub extremes: Vec<Extreme>,
    /// Every broken interval of a vehicle limit ([`LimitKind::Vehicle`]), ordered by start
    /// time, then by quantity.
    pub violations: Vec<Violation>,
    /// Every broken interval of a framing limit ([`LimitKind::Framing`]: the gimbal pitch
    /// range), in the same order, with how long and how far the look is off.
    pub framing: Vec<FramingViolation>,
    /// True exactly when `violations` is empty: the vehicle can fly the trajectory (the
    /// framing may still be off: `framing`).
    pub feasible: bool,
}

impl FeasibilityReport {
    /// The extreme of one quantity.
    pub fn extreme(&self, q: Quantity) -> &Extreme {
        &self.extremes[q.index()]
    }

    /// The broken intervals of one quantity (vehicle or framing), in time order.
    pub fn violations_of(&self, q: Quantity) -> impl Iterator<Item = &Violation> {
        // Each quantity is in one of the two lists only.
        self.violations
            .iter()
            .chain(self.framing.iter().map(|f| &f.interval))
            .filter(move |v| v.quantity == q)
    }

    /// Every limit holds, the vehicle's and the framing's.
    pub fn within_every_limit(&self) -> bool {
        self.violations.is_empty() && self.framing.is_empty()
    }
}

/// Why a trajectory could not be checked.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FeasibilityError {
    /// `step_s` is not a finite number > 0.
    #[error("feasibility step_s must be a finite number > 0 (e.g. 0.02 s), got {0}")]
    Step(f64),
    /// `slack` is not a finite number ≥ 0.
    #[error("feasibility slack must be a finite number >= 0 (e.g. 1e-9), got {0}")]
    Slack(f64),
    /// The trajectory's duration is negative or not finite.
    #[error("trajectory duration must be a finite number >= 0 s, got {0}")]
    Duration(f64),
    /// The grid would have more than [`MAX_SAMPLES`] samples.
    #[error(
        "{samples} samples needed for duration {duration_s} s at step {step_s} s exceed the limit of {MAX_SAMPLES}; use a larger step_s"
    )]
    TooManySamples {
        /// Samples the grid would need.
        samples: f64,
        /// The trajectory's duration, s.
        duration_s: f64,
        /// The step asked for, s.
        step_s: f64,
    },
    /// No samples were given to [`check_samples`].
    #[error("no samples to check")]
    NoSamples,
}

/// Largest number of grid samples [`check`] accepts (an hour at 0.02 s).
pub const MAX_SAMPLES: usize = 180_001;

/// The uniform grid of [`FeasibilitySettings::step_s`] over `[0, duration_s]`: the number of
/// samples and the step, s.
pub fn grid(duration_s: f64, step_s: f64) -> Result<(usize, f64), FeasibilityError> {
    if !step_s.is_finite() || step_s <= 0.0 {
        return Err(FeasibilityError::Step(step_s));
    }
    if !duration_s.is_finite() || duration_s < 0.0 {
        return Err(FeasibilityError::Duration(duration_s));
    }
    if duration_s == 0.0 {
        return Ok((1, 0.0));
    }
    // 1e-9 keeps a duration that is a whole number of steps from getting an extra one.
    let intervals = (duration_s / step_s - 1e-9).ceil().max(1.0);
    if intervals + 1.0 > MAX_SAMPLES as f64 {
        return Err(FeasibilityError::TooManySamples {
            samples: intervals + 1.0,
            duration_s,
            step_s,
        });
    }
    let n = intervals as usize;
    Ok((n + 1, duration_s / n as f64))
}

/// Samples `trajectory` on the uniform grid of `settings` and checks every limit of the
/// vehicle of `dynamics`.
pub fn check(
    dynamics: &Dynamics,
    trajectory: &dyn Trajectory,
    settings: &FeasibilitySettings,
) -> Result<FeasibilityReport, FeasibilityError> {
    let duration = trajectory.duration();
    let (n, h) = grid(duration, settings.step_s)?;
    let samples = (0..n)
        .map(|i| {
            let t = if i + 1 == n { duration } else { i as f64 * h };
            dynamics.sample_at(trajectory, t)
        })
        .collect();
    check_samples(dynamics.vehicle(), samples, settings.slack)
}

/// Checks samples already computed (in time order) against every limit of `vehicle`;
/// violation intervals are bounded by the neighbouring samples' times.
pub fn check_samples(
    vehicle: &Vehicle,
    samples: Vec<FlatSample>,
    slack: f64,
) -> Result<FeasibilityReport, FeasibilityError> {
    if !slack.is_finite() || slack < 0.0 {
        return Err(FeasibilityError::Slack(slack));
    }
    let (first, last) = match (samples.first(), samples.last()) {
        (Some(f), Some(l)) => (f.t, l.t),
        _ => return Err(FeasibilityError::NoSamples),
    };
    let mut extremes: Vec<Extreme> = Quantity::ALL
        .iter()
        .map(|&q| Extreme {
            quantity: q,
            value: f64::NAN,
            t: first,
            limit: q.limit(vehicle),
            margin: f64::INFINITY,
        })
        .collect();
    // Per quantity: the open violating run (start index, worst margin, worst value, its time).
    let mut open: [Option<(usize, f64, f64, f64)>; Quantity::COUNT] = [None; Quantity::COUNT];
    let mut violations = Vec::new();
    for (i, s) in samples.iter().enumerate() {
        for (k, &q) in Quantity::ALL.iter().enumerate() {
            let value = q.value(s);
            let margin = q.margin(value, vehicle);
            let e = &mut extremes[k];
            // A NaN (a broken sample) is the worst of all and stays so.
            if i == 0 || (!e.margin.is_nan() && (margin.is_nan() || margin < e.margin)) {
                (e.value, e.t, e.margin) = (value, s.t, margin);
            }
            if margin.is_nan() || margin < -slack {
                match &mut open[k] {
                    Some((_, worst_margin, worst, t_worst)) => {
                        if !worst_margin.is_nan() && (margin.is_nan() || margin < *worst_margin) {
                            (*worst_margin, *worst, *t_worst) = (margin, value, s.t);
                        }
                    }
                    None => open[k] = Some((i, margin, value, s.t)),
                }
            } else if let Some((start, _, worst, t_worst)) = open[k].take() {
                violations.push(Violation {
                    quantity: q,
                    t_start: samples[start.saturating_sub(1)].t,
                    t_end: s.t,
                    worst,
                    t_worst,
                    limit: e.limit,
                });
            }
        }
    }
    for (k, run) in open.iter().enumerate() {
        if let Some((start, _, worst, t_worst)) = *run {
            violations.push(Violation {
                quantity: Quantity::ALL[k],
                t_start: samples[start.saturating_sub(1)].t,
                t_end: last,
                worst,
                t_worst,
                limit: extremes[k].limit,
            });
        }
    }
    violations.sort_by(|a, b| {
        a.t_start
            .total_cmp(&b.t_start)
            .then(a.quantity.cmp(&b.quantity))
    });
    let (framing, violations): (Vec<Violation>, Vec<Violation>) = violations
        .into_iter()
        .partition(|v| v.quantity.kind() == LimitKind::Framing);
    let framing = framing
        .into_iter()
        .map(|v| framing_of(v, &samples, vehicle, slack))
        .collect();
    let feasible = violations.is_empty();
    Ok(FeasibilityReport {
        samples,
        extremes,
        violations,
        framing,
        feasible,
    })
}

/// The framing figures of the broken interval `v` of a gimbal limit: how long the gimbal is
/// held at its stop (the crossings of margin −`slack` interpolated between the grid points
/// around them) and how far the look is off at worst.
fn framing_of(
    v: Violation,
    samples: &[FlatSample],
    vehicle: &Vehicle,
    slack: f64,
) -> FramingViolation {
    let q = v.quantity;
    let margin = |s: &FlatSample| q.margin(q.value(s), vehicle) + slack;
    let index = |t: f64| samples.partition_point(|s| s.t < t).min(samples.len() - 1);
    let (first, last) = (index(v.t_start), index(v.t_end));
    // Where the shifted margin, ≥ 0 at `a` and < 0 at `b`, crosses 0 (linearly between them).
    let crossing = |a: &FlatSample, b: &FlatSample| {
        let (ma, mb) = (margin(a), margin(b));
        a.t + (b.t - a.t) * (ma / (ma - mb)).clamp(0.0, 1.0)
    };
    let start = if margin(&samples[first]) < 0.0 {
        // Broken from the trajectory's first sample.
        samples[first].t
    } else {
        crossing(&samples[first], &samples[first + 1])
    };
    let end = if margin(&samples[last]) < 0.0 {
        samples[last].t
    } else {
        crossing(&samples[last], &samples[last - 1])
    };
    FramingViolation {
        interval: v,
        held_s: (end - start).max(0.0),
        off_max_rad: (v.worst - v.limit).abs(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::testing::{Analytic, Path, Wave};
    use crate::trajectory::CameraState;
    use nalgebra::Vector3;

    fn iris() -> Dynamics {
        Dynamics::new(&Vehicle::iris_plus()).unwrap()
    }

    /// Flying east with x(t) = 12t − (t − 5)³/6, so v = 12 − (t − 5)²/2 m/s: above the
    /// 10 m/s limit exactly on (3, 7), peak 12 m/s at t = 5.
    struct SpeedBump;

    impl Trajectory for SpeedBump {
        fn duration(&self) -> f64 {
            10.0
        }
        fn state(&self, t: f64) -> CameraState {
            let t = t.clamp(0.0, 10.0);
            let u = t - 5.0;
            let x = |k: usize| match k {
                0 => 12.0 * t - u.powi(3) / 6.0,
                1 => 12.0 - u * u / 2.0,
                2 => -u,
                3 => -1.0,
                _ => 0.0,
            };
            let from =
                std::array::from_fn(|k| Vector3::new(x(k), 0.0, if k == 0 { 20.0 } else { 0.0 }));
            // Look-at 40 m ahead on the ground, moving with the camera.
            let at = std::array::from_fn(|k| {
                Vector3::new(x(k) + if k == 0 { 40.0 } else { 0.0 }, 0.0, 0.0)
            });
            CameraState { t, from, at }
        }
    }

    #[test]
    fn speed_violation_interval_and_worst_value() {
        let d = iris();
        let r = check(&d, &SpeedBump, &FeasibilitySettings::default()).unwrap();
        assert_eq!(r.samples.len(), 501);
        assert_eq!(r.samples.last().unwrap().t, 10.0);
        assert!(!r.feasible);
        let v: Vec<_> = r.violations_of(Quantity::SpeedHorizontal).collect();
        assert_eq!(v.len(), 1, "{:?}", r.violations);
        let v = v[0];
        // Broken on (3, 7) exactly; grid points 3.00 and 7.00 are at the limit (margin 0, not
        // broken), so the interval runs from the last good point 3.00 to the next good 7.00.
        assert!(
            (v.t_start - 3.0).abs() < 1e-9 && (v.t_end - 7.0).abs() < 1e-9,
            "{v:?}"
        );
        assert!((v.worst - 12.0).abs() < 1e-12 && (v.t_worst - 5.0).abs() < 1e-9);
        assert_eq!(v.limit, 10.0);
        let e = r.extreme(Quantity::SpeedHorizontal);
        assert!((e.value - 12.0).abs() < 1e-12 && (e.margin + 2.0).abs() < 1e-12);
        // Only speed is broken: tilt atan(1/g) stays below 30°, thrusts stay in range.
        assert!(
            r.violations
                .iter()
                .all(|v| v.quantity == Quantity::SpeedHorizontal)
        );
        assert_eq!(Quantity::SpeedHorizontal.to_string(), "speed_horizontal");
    }

    #[test]
    fn interval_ends_extend_to_bounding_grid_points() {
        // Same bump shifted so the crossings fall between grid points: broken on (3.01, 7.01).
        struct Shifted;
        impl Trajectory for Shifted {
            fn duration(&self) -> f64 {
                10.0
            }
            fn state(&self, t: f64) -> CameraState {
                let mut s = SpeedBump.state((t - 0.01).max(0.0));
                s.t = t;
                s
            }
        }
        let r = check(
            &iris(),
            &Shifted,
            &FeasibilitySettings {
                step_s: 0.02,
                slack: 1e-9,
            },
        )
        .unwrap();
        let v = r.violations_of(Quantity::SpeedHorizontal).next().unwrap();
        assert!(
            (v.t_start - 3.0).abs() < 1e-9 && (v.t_end - 7.02).abs() < 1e-9,
            "{v:?}"
        );
    }

    #[test]
    fn feasible_circle_has_no_violations() {
        let traj = Analytic {
            from: Path::circle(Vector3::new(0.0, 0.0, 30.0), 20.0, 0.25),
            at: Path::fixed(Vector3::zeros()),
            duration: 30.0,
        };
        let r = check(&iris(), &traj, &FeasibilitySettings::default()).unwrap();
        assert!(r.feasible && r.violations.is_empty());
        assert_eq!(r.samples.len(), 1501);
        let speed = r.extreme(Quantity::SpeedHorizontal);
        assert!((speed.value - 5.0).abs() < 1e-12 && speed.margin > 0.0);
        let pitch = r.extreme(Quantity::GimbalPitchMin);
        assert!((pitch.value - (-30.0f64).atan2(20.0)).abs() < 1e-12);
        for e in &r.extremes {
            assert!(e.margin >= 0.0, "{e:?}");
        }
    }

    #[test]
    fn look_at_above_breaks_the_gimbal_maximum() {
        // Hover at 10 m looking at a point 10 m up and 10 m north: pitch +45° > 0° stop.
        struct Still;
        impl Trajectory for Still {
            fn duration(&self) -> f64 {
                4.0
            }
            fn state(&self, t: f64) -> CameraState {
                CameraState::at_rest(
                    t,
                    Vector3::new(0.0, 0.0, 10.0),
                    Vector3::new(0.0, 10.0, 20.0),
                )
            }
        }
        let r = check(&iris(), &Still, &FeasibilitySettings::default()).unwrap();
        // A framing limit: the vehicle can fly it, the gimbal is held at its stop.
        assert!(r.violations.is_empty() && r.feasible, "{:?}", r.violations);
        assert!(!r.within_every_limit());
        assert_eq!(r.framing.len(), 1, "{:?}", r.framing);
        let f = r.framing[0];
        let v = f.interval;
        assert_eq!(v.quantity, Quantity::GimbalPitchMax);
        assert_eq!((v.t_start, v.t_end), (0.0, 4.0));
        assert!((v.worst - std::f64::consts::FRAC_PI_4).abs() < 1e-12 && v.limit == 0.0);
        assert!((Quantity::GimbalPitchMax.display(v.worst).0 - 45.0).abs() < 1e-9);
        // Broken from the first sample to the last: held the whole 4 s, 45° off.
        assert!((f.held_s - 4.0).abs() < 1e-12, "{f:?}");
        assert!((f.off_max_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert_eq!(r.violations_of(Quantity::GimbalPitchMax).count(), 1);
    }

    #[test]
    fn a_look_rising_past_the_stop_is_held_from_the_crossing() {
        // Hover at 10 m; the look-at point, 10 m north, rises 5 m/s through the camera's
        // height at t = 2.011 s (between the grid points 2.00 and 2.02): pitch
        // atan(0.5 (t − 2.011)) is above the 0° stop from there to the end at 4 s.
        let traj = Analytic {
            from: Path::fixed(Vector3::new(0.0, 0.0, 10.0)),
            at: Path {
                origin: Vector3::new(0.0, 10.0, 10.0 - 5.0 * 2.011),
                velocity: Vector3::new(0.0, 0.0, 5.0),
                waves: vec![],
            },
            duration: 4.0,
        };
        let r = check(&iris(), &traj, &FeasibilitySettings::default()).unwrap();
        assert!(r.feasible && r.violations.is_empty(), "{:?}", r.violations);
        assert_eq!(r.framing.len(), 1, "{:?}", r.framing);
        let f = r.framing[0];
        assert_eq!(f.interval.quantity, Quantity::GimbalPitchMax);
        // The interval's ends are grid points; the time held is from the crossing.
        assert!((f.interval.t_start - 2.0).abs() < 1e-9, "{f:?}");
        assert_eq!(f.interval.t_end, 4.0);
        assert!((f.held_s - (4.0 - 2.011)).abs() < 1e-5, "{f:?}");
        let off = (0.5f64 * (4.0 - 2.011)).atan();
        assert!((f.off_max_rad - off).abs() < 1e-9, "{f:?}");
    }

    #[test]
    fn straight_down_is_at_the_gimbal_stop_not_beyond() {
        let s = iris().sample(&CameraState::at_rest(
            0.0,
            Vector3::new(0.0, 0.0, 10.0),
            Vector3::zeros(),
        ));
        let m = margins(&Vehicle::iris_plus(), &s);
        assert!(m.gimbal_pitch_min_rad.abs() < 1e-12);
        assert!(m.all_within(FeasibilitySettings::default().slack));
    }

    #[test]
    fn aggressive_wiggle_breaks_thrust_and_tilt() {
        // 6 m at 2 rad/s laterally: 24 m/s² peak, tilt ≈ 68°, total thrust ≈ 33 N > 4 × 7.5 N.
        let traj = Analytic {
            from: Path {
                origin: Vector3::new(0.0, 0.0, 20.0),
                velocity: Vector3::zeros(),
                waves: vec![Wave {
                    amplitude: Vector3::new(6.0, 0.0, 0.0),
                    omega: 2.0,
                    phase: 0.0,
                }],
            },
            at: Path::fixed(Vector3::new(0.0, 50.0, 0.0)),
            duration: 6.0,
        };
        let r = check(&iris(), &traj, &FeasibilitySettings::default()).unwrap();
        assert!(!r.feasible);
        assert!(r.violations_of(Quantity::Tilt).count() >= 3);
        let tilt = r.extreme(Quantity::Tilt);
        assert!(
            (tilt.value - (24.0 / crate::vehicle::GRAVITY_MPS2).atan()).abs() < 1e-3,
            "{tilt:?}"
        );
        let thrust_broken = Quantity::ALL.iter().any(|&q| {
            matches!(q, Quantity::ThrustMax { .. } | Quantity::ThrustMin { .. })
                && r.violations_of(q).count() > 0
        });
        assert!(thrust_broken, "{:?}", r.violations);
        for v in &r.violations {
            assert!(v.t_start <= v.t_worst && v.t_worst <= v.t_end && v.t_start < v.t_end);
            let m = v.quantity.margin(v.worst, &Vehicle::iris_plus());
            assert!(m < -1e-9 && m >= r.extreme(v.quantity).margin, "{v:?}");
        }
    }

    #[test]
    fn margins_agree_with_the_report() {
        let vehicle = Vehicle::iris_plus();
        let r = check(
            &iris(),
            &SpeedBump,
            &FeasibilitySettings {
                step_s: 0.1,
                slack: 0.0,
            },
        )
        .unwrap();
        for s in &r.samples {
            let m = margins(&vehicle, s);
            for q in Quantity::ALL {
                assert!(m.get(q) >= r.extreme(q).margin);
            }
            let (q, worst) = m.worst();
            assert_eq!(m.get(q), worst);
        }
        let at_peak = margins(&vehicle, &r.samples[50]);
        assert!((at_peak.speed_horizontal_mps + 2.0).abs() < 1e-12);
        assert_eq!(at_peak.worst().0, Quantity::SpeedHorizontal);
        assert!(!at_peak.all_within(0.0));
    }

    #[test]
    fn quantity_names_round_trip() {
        for q in Quantity::ALL {
            let json = serde_json::to_string(&q).unwrap();
            assert_eq!(serde_json::from_str::<Quantity>(&json).unwrap(), q);
            assert_eq!(q.to_string().parse::<Quantity>().unwrap(), q);
            assert_eq!(Quantity::ALL[q.index()], q);
        }
        assert_eq!(
            serde_json::to_string(&Quantity::ThrustMax { propeller: 2 }).unwrap(),
            "\"thrust_max[2]\""
        );
        assert!("thrust_max[4]".parse::<Quantity>().is_err());
    }

    #[test]
    fn grid_includes_both_ends_and_rejects_bad_steps() {
        assert_eq!(grid(1.0, 0.02).unwrap().0, 51);
        let (n, h) = grid(1.01, 0.02).unwrap();
        assert_eq!(n, 52);
        assert!(h <= 0.02 && ((n - 1) as f64 * h - 1.01).abs() < 1e-12);
        assert_eq!(grid(0.0, 0.02).unwrap(), (1, 0.0));
        assert_eq!(grid(1.0, 0.0), Err(FeasibilityError::Step(0.0)));
        assert!(matches!(
            grid(f64::INFINITY, 0.02),
            Err(FeasibilityError::Duration(_))
        ));
        assert!(matches!(
            grid(1e6, 0.001),
            Err(FeasibilityError::TooManySamples { .. })
        ));
        assert_eq!(
            check_samples(&Vehicle::iris_plus(), vec![], 0.0),
            Err(FeasibilityError::NoSamples)
        );
    }
}

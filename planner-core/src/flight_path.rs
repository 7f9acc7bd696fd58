//! The path a flight flies: a planned trajectory sampled for the follower.
//!
//! The follower runs in the daemon, the planner in a child process, so the trajectory
//! crosses as samples: every [`PATH_STEP_S`] (or a little less, so both ends are samples)
//! the camera position, velocity and acceleration (ENU about the mission origin, m, m/s,
//! m/s²), the look-at point, the yaw and yaw rate of the heading rule, and the gimbal pitch.
//! [`FlightPath::at`] interpolates them with quintic Hermite polynomials (position,
//! velocity and acceleration continuous; exact for polynomials up to degree 5), in O(1) and
//! without allocating, so the follower can call it every tick.
//!
//! It also carries the shortest checked stop and resume ramps ([`crate::time_scale`]) on a
//! grid of start times every [`RAMP_GRID_S`], and the planned image times. The file form is
//! [`FlightPath::to_json`] (`docs/plan-report.md`, "The flight path").

use crate::dynamics::Dynamics;
use crate::feasibility;
use crate::geo::Geodetic;
use crate::path_stop::{PathDerivatives, PathStop};
use crate::time_scale::{self, RampChoice, RampError, RampKind, RampShape, ScaleStop};
use crate::trajectory::Trajectory;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// `format` of the file form. `@2`: ramp entries carry their stop's shape and hold the
/// ramps flown from anywhere in their gap of the grid (a flightd that reads `@1` refuses
/// it, rather than flying an S-curve's length with its septic).
pub const FLIGHT_PATH_FORMAT: &str = "flightd/flight-path@3";
/// Largest step between samples, s.
pub const PATH_STEP_S: f64 = 0.05;
/// Step of the ramp table's start times, s.
pub const RAMP_GRID_S: f64 = 0.5;
/// Step of the ramps' feasibility check, s.
pub const RAMP_CHECK_STEP_S: f64 = 0.02;
/// Most samples a path may have (1 800 s at 0.05 s, and some).
pub const MAX_PATH_SAMPLES: usize = 40_000;
/// Starts a ramp entry is checked from, evenly over its gap of the grid, both ends
/// included (every 0.1 s).
pub const GAP_CHECKS: usize = 6;

/// The longest stop of the time scale [`FlightPath::scale_stop_keeps_limits`] checks, s: at
/// most about 1 200 path evaluations per check.
pub const MAX_CHECKED_SCALE_STOP_S: f64 = 8.0;
/// Most images a path may trigger.
pub const MAX_TRIGGERS: usize = 20_000;

/// The camera at one instant of the path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPoint {
    /// Plan time, s.
    pub t_s: f64,
    /// Camera position, m, ENU about the origin.
    pub position_m: [f64; 3],
    /// Velocity, m/s.
    pub velocity_mps: [f64; 3],
    /// Acceleration, m/s².
    pub acceleration_mps2: [f64; 3],
    /// Look-at point, m, ENU about the origin.
    pub look_at_m: [f64; 3],
    /// Yaw, rad, counter-clockwise from east, in (−π, π].
    pub yaw_rad: f64,
    /// Yaw rate, rad/s, counter-clockwise seen from above.
    pub yaw_rate_radps: f64,
    /// Gimbal pitch, rad: 0 level, negative down; within the vehicle's gimbal range
    /// (`gimbal_pitch_rad` of [`crate::vehicle::Vehicle`]): where the shot would look past
    /// it, the gimbal is commanded to its stop (the plan report's `framing`).
    pub gimbal_pitch_rad: f64,
}

/// The ramps flown from any start in one gap of the grid, `[t_s, t_s + RAMP_GRID_S)` (the
/// last entry: at the end), each checked from [`GAP_CHECKS`] starts over the gap.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RampEntry {
    /// Plan time the gap starts at, s.
    pub t_s: f64,
    /// Length of the stop ramp, s.
    pub stop_s: f64,
    /// Shape of the stop ramp: one of [`time_scale::STOP_SHAPES`].
    pub stop_shape: RampShape,
    /// Length of the resume ramp, s.
    pub resume_s: f64,
    /// Whether a stop from the gap is the [`PathStop`] instead of the stop ramp: it keeps
    /// every limit from each of the [`GAP_CHECKS`] starts and covers less plan time than
    /// the stop ramp (which stays the fallback of a stop asked for during a resume).
    pub path_stop: bool,
    /// Whether both keep every limit of the vehicle (checked every [`RAMP_CHECK_STEP_S`]).
    pub feasible: bool,
}

/// A sampled path, ready to fly.
#[derive(Clone, Debug, PartialEq)]
pub struct FlightPath {
    /// The origin of every position (the mission's); `None`: the vehicle's home.
    pub origin: Option<Geodetic>,
    /// Samples on a uniform grid from 0 to the duration, both ends included.
    pub samples: Vec<PathPoint>,
    /// Plan times of the planned images, s, increasing.
    pub triggers_s: Vec<f64>,
    /// Ramp table, start times every [`RAMP_GRID_S`] from 0 (and the end).
    pub ramps: Vec<RampEntry>,
}

/// Why a path could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum FlightPathError {
    /// The ramp check failed.
    #[error(transparent)]
    Ramp(#[from] RampError),
    /// The trajectory is too long to sample.
    #[error("the path lasts {duration_s} s: more than {MAX_PATH_SAMPLES} samples")]
    TooLong {
        /// Duration, s.
        duration_s: f64,
    },
    /// The file is not a flight path.
    #[error("flight path: {0}")]
    Invalid(String),
}

fn invalid(reason: impl Into<String>) -> FlightPathError {
    FlightPathError::Invalid(reason.into())
}

impl FlightPath {
    /// Samples `trajectory` (s, m; flown by `dynamics`' vehicle) and checks its ramps.
    /// `triggers_s` are the image times (s), `origin` the origin of its positions.
    pub fn plan(
        dynamics: &Dynamics,
        trajectory: &dyn Trajectory,
        origin: Option<Geodetic>,
        triggers_s: &[f64],
    ) -> Result<FlightPath, FlightPathError> {
        let duration = trajectory.duration();
        let (n, h) =
            feasibility::grid(duration, PATH_STEP_S).map_err(|_| FlightPathError::TooLong {
                duration_s: duration,
            })?;
        if n > MAX_PATH_SAMPLES {
            return Err(FlightPathError::TooLong {
                duration_s: duration,
            });
        }
        let [pitch_min, pitch_max] = dynamics.vehicle().gimbal_pitch_rad;
        let samples: Vec<PathPoint> = (0..n)
            .map(|i| {
                let t = if i + 1 == n { duration } else { i as f64 * h };
                let s = dynamics.sample_at(trajectory, t);
                PathPoint {
                    t_s: t,
                    position_m: s.position.into(),
                    velocity_mps: s.velocity.into(),
                    acceleration_mps2: s.acceleration.into(),
                    look_at_m: s.look_at.into(),
                    yaw_rad: s.yaw_rad,
                    yaw_rate_radps: s.yaw_rate_radps,
                    // Held at its stop past the range (framing, not flight).
                    gimbal_pitch_rad: s.gimbal_pitch_rad.clamp(pitch_min, pitch_max),
                }
            })
            .collect();
        let mut starts: Vec<f64> = (0..)
            .map(|k| k as f64 * RAMP_GRID_S)
            .take_while(|&t| t < duration)
            .collect();
        starts.push(duration);
        // The shortest checked ramps from each grid point, then for each gap the ramps that
        // keep the limits from anywhere in it.
        let shortest = |kind: RampKind, t_s: f64| {
            time_scale::shortest_ramp(dynamics, trajectory, kind, t_s, RAMP_CHECK_STEP_S)
        };
        let mut points = Vec::with_capacity(starts.len());
        for &t_s in &starts {
            points.push((
                shortest(RampKind::Stop, t_s)?,
                shortest(RampKind::Resume, t_s)?,
            ));
        }
        // The path the follower flies, for the path stop to decide on.
        let sampled = FlightPath {
            origin,
            samples,
            triggers_s: Vec::new(),
            ramps: Vec::new(),
        };
        let mut ramps = Vec::with_capacity(starts.len());
        for k in 0..starts.len() {
            let next = (k + 1).min(starts.len() - 1);
            let gap = (starts[k], starts[next]);
            let stop = gap_ramp(
                dynamics,
                trajectory,
                RampKind::Stop,
                gap,
                points[k].0,
                points[next].0,
            )?;
            let resume = gap_ramp(
                dynamics,
                trajectory,
                RampKind::Resume,
                gap,
                points[k].1,
                points[next].1,
            )?;
            let path_stop = stop.feasible
                && gap_path_stop(dynamics, trajectory, &sampled, gap)?
                    .is_some_and(|covered| covered < 0.5 * stop.length_s);
            ramps.push(RampEntry {
                t_s: starts[k],
                stop_s: stop.length_s,
                stop_shape: stop.shape,
                resume_s: resume.length_s,
                path_stop,
                feasible: stop.feasible && resume.feasible,
            });
        }
        let mut triggers: Vec<f64> = triggers_s.iter().map(|t| t.clamp(0.0, duration)).collect();
        triggers.sort_by(f64::total_cmp);
        Ok(FlightPath {
            triggers_s: triggers,
            ramps,
            ..sampled
        })
    }

    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t_s)
    }

    /// The first sample (the path starts at rest there).
    pub fn start(&self) -> &PathPoint {
        &self.samples[0]
    }

    /// The last sample.
    pub fn end(&self) -> &PathPoint {
        &self.samples[self.samples.len() - 1]
    }

    /// Whether every ramp of the table keeps every limit.
    pub fn ramps_feasible(&self) -> bool {
        self.ramps.iter().all(|r| r.feasible)
    }

    /// The camera at plan time `t` (s, clamped to the path). No allocation.
    pub fn at(&self, t: f64) -> PathPoint {
        let n = self.samples.len();
        let end = self.duration_s();
        if n < 2 || t <= 0.0 {
            return self.samples[0];
        }
        if t >= end {
            return self.samples[n - 1];
        }
        let h = self.samples[1].t_s - self.samples[0].t_s;
        let k = ((t / h) as usize).min(n - 2);
        let (a, b) = (&self.samples[k], &self.samples[k + 1]);
        let h = b.t_s - a.t_s;
        let u = ((t - a.t_s) / h).clamp(0.0, 1.0);
        let q = Quintic::at(u);
        let mut out = PathPoint { t_s: t, ..*a };
        for i in 0..3 {
            let (p0, v0, a0) = (a.position_m[i], a.velocity_mps[i], a.acceleration_mps2[i]);
            let (p1, v1, a1) = (b.position_m[i], b.velocity_mps[i], b.acceleration_mps2[i]);
            let c = [p0, h * v0, h * h * a0, h * h * a1, h * v1, p1];
            out.position_m[i] = dot(&q.h, &c);
            out.velocity_mps[i] = dot(&q.dh, &c) / h;
            out.acceleration_mps2[i] = dot(&q.ddh, &c) / (h * h);
            out.look_at_m[i] = a.look_at_m[i] + u * (b.look_at_m[i] - a.look_at_m[i]);
        }
        // Yaw: cubic Hermite on the unwrapped difference, with the rates.
        let dyaw = wrap(b.yaw_rad - a.yaw_rad);
        let (m0, m1) = (h * a.yaw_rate_radps, h * b.yaw_rate_radps);
        let (u2, u3) = (u * u, u * u * u);
        let yaw = (u3 - 2.0 * u2 + u) * m0 + (-2.0 * u3 + 3.0 * u2) * dyaw + (u3 - u2) * m1;
        let dyaw_du = (3.0 * u2 - 4.0 * u + 1.0) * m0
            + (-6.0 * u2 + 6.0 * u) * dyaw
            + (3.0 * u2 - 2.0 * u) * m1;
        out.yaw_rad = wrap(a.yaw_rad + yaw);
        out.yaw_rate_radps = dyaw_du / h;
        out.gimbal_pitch_rad = a.gimbal_pitch_rad + u * (b.gimbal_pitch_rad - a.gimbal_pitch_rad);
        out
    }

    /// The ramp length (s) to use for a ramp of `kind` starting at plan time `t` (s).
    pub fn ramp_length_s(&self, kind: RampKind, t: f64) -> f64 {
        self.ramp(kind, t).1
    }

    /// The shape and length (s) of the ramp of `kind` to start at plan time `t` (s): those
    /// of the table entry of the gap holding `t` (a resume is always the septic). No
    /// allocation.
    pub fn ramp(&self, kind: RampKind, t: f64) -> (RampShape, f64) {
        let Some(r) = self.entry(t) else {
            let longest = time_scale::RAMP_LENGTHS_S[time_scale::RAMP_LENGTHS_S.len() - 1];
            return (RampShape::Septic, longest);
        };
        match kind {
            RampKind::Stop => (r.stop_shape, r.stop_s),
            RampKind::Resume => (RampShape::Septic, r.resume_s),
        }
    }

    /// The [`PathStop`] to take for a stop from plan time `tau` (s) at full speed, when the
    /// table's entry for it says so (`None`: take the stop ramp), keeping `limits`'
    /// [`RampLimits::path_stop`] share. No allocation.
    pub fn path_stop(&self, tau: f64, limits: &time_scale::RampLimits) -> Option<PathStop> {
        self.entry(tau)?
            .path_stop
            .then(|| PathStop::new(tau, 1.0, 0.0, limits.path_stop(), &self.derivatives(tau)))
    }

    /// The ramp table's entry of the gap holding plan time `t` (s; the last past the end),
    /// `None` for an empty table.
    fn entry(&self, t: f64) -> Option<&RampEntry> {
        let last = self.ramps.len().checked_sub(1)?;
        self.ramps
            .get(((t.max(0.0) / RAMP_GRID_S) as usize).min(last))
    }

    /// `[p′, p″, p‴]` at plan time `t` (s): the velocity and acceleration of [`FlightPath::at`],
    /// the jerk by central differences of the acceleration (±5 ms, inside the path). No
    /// allocation.
    pub fn derivatives(&self, t: f64) -> PathDerivatives {
        const H: f64 = 5e-3;
        let v3 = |a: [f64; 3]| Vector3::from(a);
        let p = self.at(t);
        let (lo, hi) = ((t - H).max(0.0), (t + H).min(self.duration_s()));
        let p3 = if hi > lo {
            (v3(self.at(hi).acceleration_mps2) - v3(self.at(lo).acceleration_mps2)) / (hi - lo)
        } else {
            Vector3::zeros()
        };
        [v3(p.velocity_mps), v3(p.acceleration_mps2), p3]
    }

    /// Whether the stop of the time scale `stop` ([`ScaleStop`], at most
    /// [`MAX_CHECKED_SCALE_STOP_S`] long) from plan time `tau0` (s)
    /// keeps `limits` at every sample (every [`RAMP_CHECK_STEP_S`], on both sides of its
    /// phase ends, and at its end): the horizontal and vertical acceleration `p″λ² + p′λ̇`
    /// and jerk `p‴λ³ + 3p″λλ̇ + p′λ̈` within `limits`, or within [`time_scale::OWN_JERK_MARGIN`]
    /// × the plan's own part at that λ (`p″λ²`, `p‴λ³`) where that is higher, as
    /// [`time_scale::ramp_keeps_limits`] allows — the jerk never above
    /// [`time_scale::AUTOPILOT_JERK_MPS3`] and the tilt never above `limits.tilt_max_rad`.
    /// `p‴` by central differences of the path's acceleration (±5 ms, over the span inside
    /// the path). Stops at the first sample that breaks one. For a time scale the planner did
    /// not check (a stop asked for during a resume ramp). No allocation.
    pub fn scale_stop_keeps_limits(
        &self,
        tau0: f64,
        stop: &ScaleStop,
        limits: &time_scale::RampLimits,
    ) -> bool {
        let duration = stop.duration_s();
        // A longer stop is not checked here (its cost grows with it, ~3 path evaluations per
        // 20 ms, at every step a stop waits): the caller falls back to the checked ramps.
        if !(duration.is_finite() && duration <= MAX_CHECKED_SCALE_STOP_S) || self.samples.len() < 2
        {
            return false;
        }
        let keeps = |t: f64| {
            let [covered, l, ld, ldd] = stop.at(t);
            let [p1, p2, p3] = self.derivatives(tau0 + covered);
            let (own_a, own_j) = (p2 * (l * l), p3 * (l * l * l));
            let acc = own_a + p1 * ld;
            let jerk = own_j + p2 * (3.0 * l * ld) + p1 * ldd;
            let allowed = |base: f64, own: f64| base.max(time_scale::OWN_JERK_MARGIN * own) + 1e-9;
            let jerk_bound =
                |own: f64| allowed(limits.jerk_mps3, own).min(time_scale::AUTOPILOT_JERK_MPS3);
            let tilt = acc.xy().norm().atan2(crate::vehicle::GRAVITY_MPS2 + acc.z);
            acc.xy().norm() <= allowed(limits.accel_xy_mps2, own_a.xy().norm())
                && acc.z.abs() <= allowed(limits.accel_z_mps2, own_a.z.abs())
                && tilt <= limits.tilt_max_rad
                && jerk.xy().norm() <= jerk_bound(own_j.xy().norm())
                && jerk.z.abs() <= jerk_bound(own_j.z.abs())
        };
        let n = (duration / RAMP_CHECK_STEP_S).ceil().max(1.0) as usize;
        let e = 1e-9 * duration.max(1.0);
        let [e1, e2, _] = stop.phase_ends();
        (0..=n).all(|k| keeps(duration * k as f64 / n as f64))
            && [e1 - e, e1 + e, e2 - e, e2 + e]
                .into_iter()
                .filter(|t| (0.0..=duration).contains(t))
                .all(keeps)
    }

    /// Number of planned images at or before plan time `t`, s.
    pub fn triggers_until(&self, t: f64) -> usize {
        self.triggers_s.partition_point(|&x| x <= t)
    }

    /// The file form (compact JSON, one row of numbers per sample).
    pub fn to_json(&self) -> String {
        let file = FlightPathFile {
            format: FLIGHT_PATH_FORMAT.to_string(),
            origin: self.origin,
            columns: COLUMNS.iter().map(|c| c.to_string()).collect(),
            samples: self.samples.iter().map(row_of).collect(),
            triggers_s: self.triggers_s.clone(),
            ramps: self.ramps.clone(),
        };
        serde_json::to_string(&file).expect("a flight path serialises")
    }

    /// Reads and checks the file form.
    pub fn from_json(text: &str) -> Result<FlightPath, FlightPathError> {
        /// The format alone, read first: a file of another format need not parse as ours.
        #[derive(Deserialize)]
        struct Format {
            format: String,
        }
        let f: Format =
            serde_json::from_str(text).map_err(|e| invalid(format!("not a flight path: {e}")))?;
        if f.format != FLIGHT_PATH_FORMAT {
            return Err(invalid(format!(
                "format is {:?}, expected {FLIGHT_PATH_FORMAT:?} (written by another flightd: plan the mission again)",
                f.format
            )));
        }
        let file: FlightPathFile =
            serde_json::from_str(text).map_err(|e| invalid(format!("not a flight path: {e}")))?;
        if file.columns != COLUMNS {
            return Err(invalid(format!(
                "columns are {:?}, expected {COLUMNS:?}",
                file.columns
            )));
        }
        let path = FlightPath {
            origin: file.origin,
            samples: file.samples.iter().map(point_of).collect(),
            triggers_s: file.triggers_s,
            ramps: file.ramps,
        };
        path.validate()?;
        Ok(path)
    }

    /// Checks the invariants [`FlightPath::at`] relies on: at least two samples, at most
    /// [`MAX_PATH_SAMPLES`], a uniform grid from 0, finite numbers, image times in the path,
    /// increasing, and a ramp table on its grid with positive lengths.
    pub fn validate(&self) -> Result<(), FlightPathError> {
        let n = self.samples.len();
        if !(2..=MAX_PATH_SAMPLES).contains(&n) {
            return Err(invalid(format!(
                "has {n} samples; a path has 2 to {MAX_PATH_SAMPLES}"
            )));
        }
        if let Some(o) = &self.origin {
            o.validate().map_err(|e| invalid(format!("origin: {e}")))?;
        }
        let h = self.samples[1].t_s;
        if !(h > 0.0 && h <= PATH_STEP_S * (1.0 + 1e-9)) {
            return Err(invalid(format!(
                "sample step {h} s is not in (0, {PATH_STEP_S}]"
            )));
        }
        for (i, s) in self.samples.iter().enumerate() {
            let numbers = row_of(s);
            if numbers.iter().any(|v| !v.is_finite()) {
                return Err(invalid(format!(
                    "samples[{i}] has a number that is not finite"
                )));
            }
            let want = i as f64 * h;
            if (s.t_s - want).abs() > 1e-6 * (1.0 + want) {
                return Err(invalid(format!(
                    "samples[{i}].t is {} s, the uniform grid needs {want} s",
                    s.t_s
                )));
            }
        }
        let end = self.duration_s();
        if self.triggers_s.len() > MAX_TRIGGERS {
            return Err(invalid(format!(
                "has {} images; a path has at most {MAX_TRIGGERS}",
                self.triggers_s.len()
            )));
        }
        let mut last = 0.0;
        for (i, &t) in self.triggers_s.iter().enumerate() {
            if !(t.is_finite() && t >= last && t <= end) {
                return Err(invalid(format!(
                    "triggers_s[{i}] = {t} is not in [{last}, {end}] s"
                )));
            }
            last = t;
        }
        for (i, r) in self.ramps.iter().enumerate() {
            let want = (i as f64 * RAMP_GRID_S).min(end);
            let ok_len = |l: f64| l.is_finite() && l > 0.0 && l <= 60.0;
            if (r.t_s - want).abs() > 1e-6 * (1.0 + want)
                || !ok_len(r.stop_s)
                || !ok_len(r.resume_s)
            {
                return Err(invalid(format!(
                    "ramps[{i}] must start at {want} s with lengths in (0, 60] s"
                )));
            }
            if !time_scale::STOP_SHAPES.contains(&r.stop_shape) {
                return Err(invalid(format!(
                    "ramps[{i}].stop_shape is {:?}, not one of the searched shapes {:?}",
                    r.stop_shape,
                    time_scale::STOP_SHAPES
                )));
            }
        }
        if self.ramps.is_empty() {
            return Err(invalid("has no ramp table"));
        }
        Ok(())
    }
}

/// The columns of a sample row in the file form.
pub const COLUMNS: [&str; 16] = [
    "t",
    "px",
    "py",
    "pz",
    "vx",
    "vy",
    "vz",
    "ax",
    "ay",
    "az",
    "look_at_x",
    "look_at_y",
    "look_at_z",
    "yaw_rad",
    "yaw_rate_radps",
    "gimbal_pitch_rad",
];

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FlightPathFile {
    format: String,
    origin: Option<Geodetic>,
    columns: Vec<String>,
    samples: Vec<[f64; 16]>,
    triggers_s: Vec<f64>,
    ramps: Vec<RampEntry>,
}

fn row_of(s: &PathPoint) -> [f64; 16] {
    let [px, py, pz] = s.position_m;
    let [vx, vy, vz] = s.velocity_mps;
    let [ax, ay, az] = s.acceleration_mps2;
    let [lx, ly, lz] = s.look_at_m;
    [
        s.t_s,
        px,
        py,
        pz,
        vx,
        vy,
        vz,
        ax,
        ay,
        az,
        lx,
        ly,
        lz,
        s.yaw_rad,
        s.yaw_rate_radps,
        s.gimbal_pitch_rad,
    ]
}

fn point_of(r: &[f64; 16]) -> PathPoint {
    PathPoint {
        t_s: r[0],
        position_m: [r[1], r[2], r[3]],
        velocity_mps: [r[4], r[5], r[6]],
        acceleration_mps2: [r[7], r[8], r[9]],
        look_at_m: [r[10], r[11], r[12]],
        yaw_rad: r[13],
        yaw_rate_radps: r[14],
        gimbal_pitch_rad: r[15],
    }
}

fn dot(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// An angle wrapped to (−π, π].
pub fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

/// The quintic Hermite basis at `u` and its first two derivatives in `u`, for the
/// coefficients `[p0, h·v0, h²·a0, h²·a1, h·v1, p1]`.
struct Quintic {
    h: [f64; 6],
    dh: [f64; 6],
    ddh: [f64; 6],
}

impl Quintic {
    fn at(u: f64) -> Quintic {
        let (u2, u3, u4, u5) = (u * u, u.powi(3), u.powi(4), u.powi(5));
        Quintic {
            h: [
                1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5,
                u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5,
                0.5 * u2 - 1.5 * u3 + 1.5 * u4 - 0.5 * u5,
                0.5 * u3 - u4 + 0.5 * u5,
                -4.0 * u3 + 7.0 * u4 - 3.0 * u5,
                10.0 * u3 - 15.0 * u4 + 6.0 * u5,
            ],
            dh: [
                -30.0 * u2 + 60.0 * u3 - 30.0 * u4,
                1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4,
                u - 4.5 * u2 + 6.0 * u3 - 2.5 * u4,
                1.5 * u2 - 4.0 * u3 + 2.5 * u4,
                -12.0 * u2 + 28.0 * u3 - 15.0 * u4,
                30.0 * u2 - 60.0 * u3 + 30.0 * u4,
            ],
            ddh: [
                -60.0 * u + 180.0 * u2 - 120.0 * u3,
                -36.0 * u + 96.0 * u2 - 60.0 * u3,
                1.0 - 9.0 * u + 18.0 * u2 - 10.0 * u3,
                3.0 * u - 12.0 * u2 + 10.0 * u3,
                -24.0 * u + 84.0 * u2 - 60.0 * u3,
                60.0 * u - 180.0 * u2 + 120.0 * u3,
            ],
        }
    }
}

/// The ramp of `kind` to fly from any start in `gap` (s, its start and end plan times),
/// given the shortest checked ramps from its two ends (`at_start`, `at_end`): the longer of
/// the two, else the other, else the shapes of the search at the lengths of
/// [`time_scale::RAMP_LENGTHS_S`] above the longer, whichever first keeps the limits from
/// [`GAP_CHECKS`] starts evenly over the gap, both ends included; not feasible when none
/// does.
fn gap_ramp(
    dynamics: &Dynamics,
    trajectory: &dyn Trajectory,
    kind: RampKind,
    gap: (f64, f64),
    at_start: RampChoice,
    at_end: RampChoice,
) -> Result<RampChoice, FlightPathError> {
    let (longer, shorter) = if at_end.length_s > at_start.length_s {
        (at_end, at_start)
    } else {
        (at_start, at_end)
    };
    if !(longer.feasible && shorter.feasible) {
        return Ok(RampChoice {
            feasible: false,
            ..longer
        });
    }
    let shapes: &[RampShape] = match kind {
        RampKind::Stop => &time_scale::STOP_SHAPES,
        RampKind::Resume => &[RampShape::Septic],
    };
    let candidates = [
        (longer.shape, longer.length_s),
        (shorter.shape, shorter.length_s),
    ]
    .into_iter()
    .chain(
        time_scale::RAMP_LENGTHS_S
            .iter()
            .filter(|&&l| l > longer.length_s)
            .flat_map(|&l| shapes.iter().map(move |&shape| (shape, l))),
    );
    let starts =
        (0..GAP_CHECKS).map(|i| gap.0 + (gap.1 - gap.0) * i as f64 / (GAP_CHECKS - 1) as f64);
    for (shape, length_s) in candidates {
        let mut keeps = true;
        for t in starts.clone() {
            if !time_scale::ramp_keeps_limits(
                dynamics,
                trajectory,
                kind,
                shape,
                t,
                length_s,
                RAMP_CHECK_STEP_S,
            )? {
                keeps = false;
                break;
            }
        }
        if keeps {
            return Ok(RampChoice {
                shape,
                length_s,
                feasible: true,
            });
        }
    }
    Ok(RampChoice {
        feasible: false,
        ..longer
    })
}

/// The most plan time (s) the [`PathStop`] covers from [`GAP_CHECKS`] starts evenly over
/// `gap` (both ends included), when from each `trajectory` flown through it keeps every
/// limit ([`time_scale::path_stop_keeps_limits`]); `None` when from one it does not. The
/// stop decides on `sampled`, the path the follower flies.
fn gap_path_stop(
    dynamics: &Dynamics,
    trajectory: &dyn Trajectory,
    sampled: &FlightPath,
    gap: (f64, f64),
) -> Result<Option<f64>, FlightPathError> {
    let mut most = 0.0f64;
    for i in 0..GAP_CHECKS {
        let t = gap.0 + (gap.1 - gap.0) * i as f64 / (GAP_CHECKS - 1) as f64;
        match time_scale::path_stop_keeps_limits(
            dynamics,
            trajectory,
            |tau| sampled.derivatives(tau),
            t,
            RAMP_CHECK_STEP_S,
        )? {
            Some(covered) => most = most.max(covered),
            None => return Ok(None),
        }
    }
    Ok(Some(most))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::CameraState;
    use crate::vehicle::Vehicle;
    use nalgebra::Vector3;

    /// A quintic polynomial in each axis, looking at a fixed point 40 m north.
    struct Poly {
        duration: f64,
    }

    fn poly(t: f64) -> [Vector3<f64>; 5] {
        // x = t + 0.3 t² − 0.02 t³ + 0.001 t⁴ − 0.00003 t⁵ (and scaled copies in y, z).
        let c = [0.0, 1.0, 0.3, -0.02, 0.001, -0.00003];
        let mut d = [0.0; 5];
        for (k, dk) in d.iter_mut().enumerate() {
            for (j, &cj) in c.iter().enumerate().skip(k) {
                let f: f64 = (j - k + 1..=j).map(|x| x as f64).product();
                *dk += cj * f * t.powi((j - k) as i32);
            }
        }
        let v = |x: f64| Vector3::new(x, 0.5 * x, 0.1 * x);
        [
            v(d[0]) + Vector3::new(0.0, 0.0, 20.0),
            v(d[1]),
            v(d[2]),
            v(d[3]),
            v(d[4]),
        ]
    }

    impl Trajectory for Poly {
        fn duration(&self) -> f64 {
            self.duration
        }
        fn state(&self, t: f64) -> CameraState {
            let t = t.clamp(0.0, self.duration);
            let z = Vector3::zeros();
            CameraState {
                t,
                from: poly(t),
                at: [Vector3::new(0.0, 40.0, 0.0), z, z, z, z],
            }
        }
    }

    fn dynamics() -> Dynamics {
        Dynamics::new(&Vehicle::preset("iris-plus").unwrap()).unwrap()
    }

    #[test]
    fn interpolation_is_exact_for_a_quintic() {
        let traj = Poly { duration: 4.0 };
        let path = FlightPath::plan(&dynamics(), &traj, None, &[1.0, 3.0]).unwrap();
        assert_eq!(path.samples.len(), 81);
        assert_eq!(path.duration_s(), 4.0);
        for k in 0..=397 {
            let t = k as f64 * 0.01007;
            let p = path.at(t);
            let want = poly(t);
            for i in 0..3 {
                assert!((p.position_m[i] - want[0][i]).abs() < 1e-9, "p t {t}");
                assert!((p.velocity_mps[i] - want[1][i]).abs() < 1e-8, "v t {t}");
                assert!(
                    (p.acceleration_mps2[i] - want[2][i]).abs() < 1e-6,
                    "a t {t}"
                );
            }
        }
        assert_eq!(path.triggers_until(0.5), 0);
        assert_eq!(path.triggers_until(1.0), 1);
        assert_eq!(path.triggers_until(9.0), 2);
    }

    #[test]
    fn a_look_past_the_gimbal_range_commands_the_stop() {
        // Hovering at 10 m, looking at a point 10 m north and 10 m up: the shot wants +45°,
        // the IRIS+'s gimbal stops at 0° (and −90°).
        struct LookUp;
        impl Trajectory for LookUp {
            fn duration(&self) -> f64 {
                2.0
            }
            fn state(&self, t: f64) -> CameraState {
                CameraState::at_rest(
                    t,
                    Vector3::new(0.0, 0.0, 10.0),
                    Vector3::new(0.0, 10.0, 20.0),
                )
            }
        }
        let d = dynamics();
        assert!((d.sample_at(&LookUp, 1.0).gimbal_pitch_rad - 0.25 * PI).abs() < 1e-12);
        let [_, stop] = d.vehicle().gimbal_pitch_rad;
        let path = FlightPath::plan(&d, &LookUp, None, &[]).unwrap();
        for s in &path.samples {
            assert_eq!(s.gimbal_pitch_rad, stop, "t {}", s.t_s);
        }
        assert_eq!(path.at(0.73).gimbal_pitch_rad, stop);
        // The look is framing, not flight: the stop and resume ramps keep the vehicle's
        // limits, so the plan can be paused anywhere.
        assert!(path.ramps_feasible(), "{:?}", path.ramps);
        // Within the range the pitch is the shot's.
        let traj = Poly { duration: 1.0 };
        let path = FlightPath::plan(&d, &traj, None, &[]).unwrap();
        for s in &path.samples {
            let want = d.sample_at(&traj, s.t_s).gimbal_pitch_rad;
            assert_eq!(s.gimbal_pitch_rad, want, "t {}", s.t_s);
        }
    }

    #[test]
    fn yaw_interpolation_crosses_the_wrap_without_a_jump() {
        let mut path = FlightPath::plan(&dynamics(), &Poly { duration: 1.0 }, None, &[]).unwrap();
        for s in path.samples.iter_mut() {
            // Turning at 1 rad/s through ±π.
            s.yaw_rad = wrap(3.0 + s.t_s);
            s.yaw_rate_radps = 1.0;
        }
        let mut prev = path.at(0.0).yaw_rad;
        for k in 1..=100 {
            let p = path.at(k as f64 * 0.01);
            assert!(wrap(p.yaw_rad - prev).abs() < 0.011, "t {}", p.t_s);
            assert!((p.yaw_rate_radps - 1.0).abs() < 1e-9);
            prev = p.yaw_rad;
        }
    }

    #[test]
    fn the_file_form_round_trips_and_bad_files_are_named() {
        let traj = Poly { duration: 2.0 };
        let origin = Some(Geodetic::new(47.0, 8.0, 400.0));
        let path = FlightPath::plan(&dynamics(), &traj, origin, &[0.5]).unwrap();
        assert!(path.ramps_feasible(), "{:?}", path.ramps);
        assert_eq!(path.ramps.len(), 5, "0, 0.5, 1, 1.5 and the end");
        let back = FlightPath::from_json(&path.to_json()).unwrap();
        assert_eq!(back, path);
        let mut bad = path.clone();
        bad.samples[3].t_s += 0.01;
        let e = FlightPath::from_json(&bad.to_json())
            .unwrap_err()
            .to_string();
        assert!(e.contains("samples[3].t"), "{e}");
        let mut bad = path.clone();
        bad.triggers_s = vec![5.0];
        let e = FlightPath::from_json(&bad.to_json())
            .unwrap_err()
            .to_string();
        assert!(e.contains("triggers_s[0]"), "{e}");
        let e = FlightPath::from_json("{\"format\": \"x\"}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("format is \"x\""), "{e}");
        let e = FlightPath::from_json("{\"formats\": 2}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a flight path"), "{e}");
    }

    #[test]
    fn an_older_format_and_a_shape_the_search_never_makes_are_refused_by_name() {
        let traj = Poly { duration: 2.0 };
        let path = FlightPath::plan(&dynamics(), &traj, None, &[]).unwrap();
        // `@1` files held per-point ramps without their shape: flying one as `@2` would fly
        // an S-curve's length with the septic.
        let mut v: serde_json::Value = serde_json::from_str(&path.to_json()).unwrap();
        v["format"] = "flightd/flight-path@1".into();
        for r in v["ramps"].as_array_mut().unwrap() {
            r.as_object_mut().unwrap().remove("stop_shape");
        }
        let e = FlightPath::from_json(&v.to_string())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("flight-path@1") && e.contains("plan the mission again"),
            "{e}"
        );
        // Only the shapes the search tries: a jerk fraction it never makes is refused.
        for f in [1.5, 0.7, 0.01] {
            let mut bad = path.clone();
            bad.ramps[2].stop_shape = RampShape::SCurve { jerk_fraction: f };
            let e = FlightPath::from_json(&bad.to_json())
                .unwrap_err()
                .to_string();
            assert!(e.contains("ramps[2].stop_shape"), "{f}: {e}");
        }
        let mut unknown: serde_json::Value = serde_json::from_str(&path.to_json()).unwrap();
        unknown["ramps"][0]["stop_shap"] = 1.into();
        assert!(FlightPath::from_json(&unknown.to_string()).is_err());
    }

    #[test]
    fn a_ramp_is_the_entry_of_its_gap_checked_from_both_ends_and_the_middle() {
        let traj = Poly { duration: 2.0 };
        let d = dynamics();
        let path = FlightPath::plan(&d, &traj, None, &[]).unwrap();
        let mut p = path.clone();
        p.ramps[1].stop_s = 3.0;
        p.ramps[1].stop_shape = RampShape::SCurve { jerk_fraction: 0.8 };
        p.ramps[2].stop_s = 1.0;
        assert_eq!(
            p.ramp(RampKind::Stop, 0.7),
            (RampShape::SCurve { jerk_fraction: 0.8 }, 3.0)
        );
        assert_eq!(p.ramp(RampKind::Stop, 1.2).1, 1.0);
        assert_eq!(p.ramp(RampKind::Resume, 0.7).0, RampShape::Septic);
        // Every entry of the planned table keeps the limits from anywhere in its gap, not
        // only from where it was searched (here every 0.05 s of each gap).
        for (k, r) in path.ramps.iter().enumerate() {
            let t1 = path.ramps.get(k + 1).map_or(r.t_s, |n| n.t_s);
            for i in 0..=10 {
                let t = r.t_s + (t1 - r.t_s) * i as f64 / 10.0;
                for (kind, shape, len) in [
                    (RampKind::Stop, r.stop_shape, r.stop_s),
                    (RampKind::Resume, RampShape::Septic, r.resume_s),
                ] {
                    assert!(
                        time_scale::ramp_keeps_limits(
                            &d,
                            &traj,
                            kind,
                            shape,
                            t,
                            len,
                            RAMP_CHECK_STEP_S
                        )
                        .unwrap(),
                        "{kind:?} of gap {k} from {t} s"
                    );
                }
            }
        }
    }

    /// A straight line east at `v` m/s, 20 m up, looking ahead.
    struct Line {
        v: f64,
    }

    impl Trajectory for Line {
        fn duration(&self) -> f64 {
            20.0
        }
        fn state(&self, t: f64) -> CameraState {
            let t = t.clamp(0.0, 20.0);
            let z = Vector3::zeros();
            let x = Vector3::new(self.v, 0.0, 0.0);
            CameraState {
                t,
                from: [Vector3::new(self.v * t, 0.0, 20.0), x, z, z, z],
                at: [Vector3::new(self.v * t + 50.0, 0.0, 0.0), x, z, z, z],
            }
        }
    }

    /// A horizontal circle of radius `r` m flown at `v` m/s for 20 s, 20 m up, looking at
    /// its centre on the ground.
    struct Circle {
        r: f64,
        v: f64,
    }

    impl Trajectory for Circle {
        fn duration(&self) -> f64 {
            20.0
        }
        fn state(&self, t: f64) -> CameraState {
            let t = t.clamp(0.0, 20.0);
            let (r, w) = (self.r, self.v / self.r);
            let (s, c) = (w * t).sin_cos();
            let z = Vector3::zeros();
            CameraState {
                t,
                from: [
                    Vector3::new(r * c, r * s, 20.0),
                    Vector3::new(-s, c, 0.0) * (r * w),
                    Vector3::new(-c, -s, 0.0) * (r * w * w),
                    Vector3::new(s, -c, 0.0) * (r * w.powi(3)),
                    Vector3::new(c, s, 0.0) * (r * w.powi(4)),
                ],
                at: [z, z, z, z, z],
            }
        }
    }

    #[test]
    fn on_a_curve_the_path_stop_is_taken_and_keeps_the_limits_from_anywhere_in_its_gap() {
        let traj = Circle { r: 18.0, v: 9.0 };
        let d = dynamics();
        let path = FlightPath::plan(&d, &traj, None, &[]).unwrap();
        let taken: Vec<&RampEntry> = path.ramps.iter().filter(|r| r.path_stop).collect();
        // Every gap but those whose stop would run past the end of the circle.
        assert!(
            taken.len() >= path.ramps.len() - 8,
            "{} of {}",
            taken.len(),
            path.ramps.len()
        );
        let mut shares = Vec::new();
        for r in taken {
            // From 11 starts over the gap (the plan checked 6): within every limit, and
            // covering less plan time than the stop ramp of the entry.
            for i in 0..=10 {
                let t = r.t_s + RAMP_GRID_S * i as f64 / 10.0;
                let covered = time_scale::path_stop_keeps_limits(
                    &d,
                    &traj,
                    |tau| path.derivatives(tau),
                    t,
                    RAMP_CHECK_STEP_S,
                )
                .unwrap();
                let covered = covered.unwrap_or_else(|| panic!("the path stop from {t} s"));
                assert!(
                    covered < 0.5 * r.stop_s,
                    "from {t}: {covered} vs {}",
                    r.stop_s
                );
                shares.push(covered / (0.5 * r.stop_s));
            }
        }
        // Below the S-curve on average too (measured 0.966 on this uniform circle, a_n = 4.5
        // of the 5.1 m/s² allowed; the gain is larger where the curvature changes, as on
        // the example orbit, and the path stop gives 3 % of the limits away to its steps).
        let mean = shares.iter().sum::<f64>() / shares.len() as f64;
        assert!(mean < 0.98, "{mean}");
        // And the follower's stop is the entry's: a PathStop from there.
        let stop = path.path_stop(5.2, &time_scale::RampLimits::for_vehicle(d.vehicle()));
        assert_eq!(stop.map(|s| s.start_tau()), Some(5.2));
    }

    /// A line east, 20 m up, whose speed swings between 3 and 9 m/s with a 4 s period (own
    /// acceleration up to 4.7 m/s², own jerk up to 7.4 m/s³, above the ramps' 4.5), looking
    /// at a point 40 m north, for 8 s.
    struct Wave;

    impl Trajectory for Wave {
        fn duration(&self) -> f64 {
            8.0
        }
        fn state(&self, t: f64) -> CameraState {
            let t = t.clamp(0.0, 8.0);
            let w = std::f64::consts::PI / 2.0;
            let (s, c) = (w * t).sin_cos();
            let x = |v: f64| Vector3::new(v, 0.0, 0.0);
            let z = Vector3::zeros();
            CameraState {
                t,
                from: [
                    Vector3::new(6.0 * t + 3.0 / w * s, 0.0, 20.0),
                    x(6.0 + 3.0 * c),
                    x(-3.0 * w * s),
                    x(-3.0 * w * w * c),
                    x(3.0 * w.powi(3) * s),
                ],
                at: [Vector3::new(0.0, 40.0, 0.0), z, z, z, z],
            }
        }
    }

    #[test]
    fn where_the_plan_speeds_up_and_slows_down_the_path_stop_still_stops_and_is_checked() {
        let d = dynamics();
        let path = FlightPath::plan(&d, &Wave, None, &[]).unwrap();
        let limits = time_scale::RampLimits::for_vehicle(d.vehicle());
        // From 400 starts over the path, whether the table takes it there or not: at rest
        // within 5 s, having covered at most 4 s of plan time, never faster than the plan.
        for k in 0..400 {
            let t0 = 7.5 * k as f64 / 400.0;
            let mut stop = PathStop::new(t0, 1.0, 0.0, limits.path_stop(), &path.derivatives(t0));
            for i in 1..=250 {
                let t = i as f64 * 0.02;
                stop.advance(t, |tau| path.derivatives(tau));
                assert!(
                    stop.at(t)[1] <= 1.0,
                    "from {t0}: λ {} at {t}",
                    stop.at(t)[1]
                );
            }
            let rest = stop
                .rest_s()
                .unwrap_or_else(|| panic!("from {t0}: not at rest in 5 s"));
            assert!(
                stop.at(rest)[0] <= 4.0,
                "from {t0}: {} s of plan",
                stop.at(rest)[0]
            );
        }
        // Every entry that takes it, from 11 starts over its gap: within every limit and
        // covering less plan time than the entry's stop ramp.
        let mut taken = 0;
        for r in path.ramps.iter().filter(|r| r.path_stop) {
            taken += 1;
            for i in 0..=10 {
                let t = (r.t_s + RAMP_GRID_S * i as f64 / 10.0).min(path.duration_s());
                let covered = time_scale::path_stop_keeps_limits(
                    &d,
                    &Wave,
                    |tau| path.derivatives(tau),
                    t,
                    RAMP_CHECK_STEP_S,
                )
                .unwrap()
                .unwrap_or_else(|| panic!("the path stop of gap {} from {t} s", r.t_s));
                assert!(
                    covered < 0.5 * r.stop_s,
                    "from {t}: {covered} vs {}",
                    r.stop_s
                );
            }
        }
        assert!(taken > 0, "no gap takes the path stop");
    }

    #[test]
    fn a_scale_stop_is_held_to_the_acceleration_and_jerk_of_the_limits() {
        // On a line at constant speed v the scaled acceleration is v·λ̇ and the jerk v·λ̈:
        // a stop from full speed whose λ̇ plateau and λ̈ give 4 m/s² and 4 m/s³ keeps the
        // IRIS+'s limits (0.9 × g·tan 30° = 5.10 m/s², 0.9 × 5 m/s³), one at 5 m/s³ or at
        // 5.5 m/s² does not.
        let v = 8.0;
        let d = dynamics();
        let path = FlightPath::plan(&d, &Line { v }, None, &[]).unwrap();
        let limits = time_scale::RampLimits::for_vehicle(d.vehicle());
        let stop = |accel: f64, jerk: f64| ScaleStop::new(1.0, 0.0, accel / v, jerk / v);
        assert!(path.scale_stop_keeps_limits(5.0, &stop(4.0, 4.0), &limits));
        assert!(!path.scale_stop_keeps_limits(5.0, &stop(4.0, 5.0), &limits));
        assert!(!path.scale_stop_keeps_limits(5.0, &stop(5.5, 4.0), &limits));
        // Starting from a partial resume (λ = 0.6, λ̇ = 0.3/s) the same rates keep them.
        let partial = ScaleStop::new(0.6, 0.3, 4.0 / v, 4.0 / v);
        assert!(path.scale_stop_keeps_limits(5.0, &partial, &limits));
        // A stop longer than the check's bound is refused (the caller waits for the ramps).
        let long = ScaleStop::new(1.0, 0.0, 0.1 / v, 4.0 / v);
        assert!(long.duration_s() > MAX_CHECKED_SCALE_STOP_S);
        assert!(!path.scale_stop_keeps_limits(5.0, &long, &limits));
    }
}

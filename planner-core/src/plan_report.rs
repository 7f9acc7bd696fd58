//! The report of planning a shot: what `flightd plan` prints and the API returns.
//!
//! Field by field documentation, with an example, is in `docs/plan-report.md`. Values are
//! SI except angles, which are in degrees and say so in their unit (`"deg"`).

use crate::airspace::{AirspaceExtreme, AirspaceReport, AirspaceViolation};
use crate::dynamics::FlatSample;
use crate::feasibility::{
    Bound, Extreme, FeasibilityReport, FramingViolation, Quantity, Violation,
};
use crate::retime::RetimeInfo;
use crate::vehicle::Vehicle;
use serde::Serialize;
use std::collections::BTreeMap;

/// What a shot's plan comes to: one variant per outcome.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Every limit holds: the vehicle's, the airspace's and the framing's.
    Feasible,
    /// The vehicle's and the airspace's limits hold, but the camera would look past the
    /// gimbal's pitch range somewhere (`framing`): flyable with the gimbal held at its stop
    /// there, the look off by up to `framing[].off_max_deg`. The daemon flies it only when
    /// the operator accepts the framing warning.
    FlyableWithFramingWarning,
    /// A limit of the vehicle or of the airspace is broken (`violations`): not flyable.
    Infeasible,
}

impl Verdict {
    /// The verdict of a plan whose vehicle and airspace limits hold (`flyable`) and whose
    /// framing is off somewhere (`framing_off`) or not.
    pub fn of(flyable: bool, framing_off: bool) -> Self {
        match (flyable, framing_off) {
            (false, _) => Verdict::Infeasible,
            (true, true) => Verdict::FlyableWithFramingWarning,
            (true, false) => Verdict::Feasible,
        }
    }
}

/// The whole report of one planned shot.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanReport {
    /// Mission name.
    pub name: String,
    /// `"shot"`.
    pub kind: &'static str,
    /// Vehicle preset the limits come from.
    pub vehicle: String,
    /// Duration of the plan that would be flown, s.
    pub duration_s: f64,
    /// Whether the vehicle can fly the plan: every limit of the vehicle and of the airspace
    /// holds (`violations` is empty; exit status 0 of `flightd plan`). The framing (the
    /// gimbal pitch range) does not count here: see `verdict` and `framing`.
    pub feasible: bool,
    /// What the plan comes to: `feasible`, `flyable_with_framing_warning` or `infeasible`.
    pub verdict: Verdict,
    /// Per quantity, its extreme over the plan: the maximum for an upper limit, the minimum
    /// for a lower one (`thrust_min[i]`, `gimbal_pitch_min`, `height_min`). The airspace's
    /// quantities (`height_min`, and with a fence `height_max` and `fence_outside`) are
    /// here with the vehicle's.
    pub max: BTreeMap<String, ExtremeOut>,
    /// Per quantity, its limit.
    pub limits: BTreeMap<String, LimitOut>,
    /// Every interval where a limit of the vehicle or of the airspace is broken, in time
    /// order.
    pub violations: Vec<ViolationOut>,
    /// Every interval where the camera would look past the gimbal's pitch range, in time
    /// order: the vehicle flies it with the gimbal held at its stop.
    pub framing: Vec<FramingOut>,
    /// What the planner changed or ignored in the input (dropped easing points, Horus
    /// import notes).
    pub warnings: Vec<String>,
    /// Time step of the check, s.
    pub dt_s: f64,
    /// The retime, when one was considered.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub retime: Option<RetimeInfo>,
    /// The samples of the check grid (`--samples`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples: Option<Vec<SampleOut>>,
}

/// The extreme of one quantity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ExtremeOut {
    /// Value at the extreme, in `unit`.
    pub value: f64,
    /// `"N"`, `"m/s"`, `"deg"` or `"m"`.
    pub unit: &'static str,
    /// Time of the extreme, s.
    pub t: f64,
    /// The limit, in `unit`.
    pub limit: f64,
    /// Whether the limit holds at the extreme.
    pub within: bool,
}

/// One limit of the vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LimitOut {
    /// The limit, in `unit`.
    pub value: f64,
    /// `"N"`, `"m/s"`, `"deg"` or `"m"`.
    pub unit: &'static str,
    /// `"max"` (value must stay at or below) or `"min"` (at or above).
    pub kind: &'static str,
}

/// An interval where one limit is broken.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViolationOut {
    /// Quantity name, e.g. `thrust_max[2]`, `speed_horizontal`, `tilt`, `height_min`.
    pub quantity: String,
    /// Start of the interval, s.
    pub t_start: f64,
    /// End of the interval, s.
    pub t_end: f64,
    /// Worst value in the interval, in `unit`.
    pub worst: f64,
    /// Time of the worst value, s.
    pub t_worst: f64,
    /// The limit, in `unit`.
    pub limit: f64,
    /// `"N"`, `"m/s"`, `"deg"` or `"m"`.
    pub unit: &'static str,
}

/// An interval where the camera would look past the gimbal's pitch range: flown with the
/// gimbal held at its stop.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FramingOut {
    /// `gimbal_pitch_max` (the look would rise above the range) or `gimbal_pitch_min`
    /// (fall below it).
    pub quantity: String,
    /// Start of the interval, s (a grid point: the last one within the range, or 0).
    pub t_start: f64,
    /// End of the interval, s (a grid point: the first one back within the range, or the
    /// end).
    pub t_end: f64,
    /// How long the gimbal is held at its stop, s (the crossings of the limit interpolated
    /// between grid points).
    pub held_s: f64,
    /// How far the look is off at worst, deg: the angle between the look the shot wants and
    /// the look of the gimbal held at its stop.
    pub off_max_deg: f64,
    /// The pitch the shot wants at its worst, deg (0 level, −90 straight down).
    pub worst: f64,
    /// Time of the worst, s.
    pub t_worst: f64,
    /// The stop the gimbal is held at, deg.
    pub limit: f64,
    /// `"deg"`.
    pub unit: &'static str,
}

impl FramingOut {
    /// The report form of a framing violation.
    pub fn from_framing(f: &FramingViolation) -> Self {
        let v = &f.interval;
        let q = v.quantity;
        FramingOut {
            quantity: q.to_string(),
            t_start: v.t_start,
            t_end: v.t_end,
            held_s: f.held_s,
            off_max_deg: f.off_max_rad.to_degrees(),
            worst: display(q, v.worst),
            t_worst: v.t_worst,
            limit: display(q, v.limit),
            unit: q.display(0.0).1,
        }
    }
}

/// The airspace check of a plan in report form: the quantities of the airspace, with the
/// shapes of a shot report's `max`, `limits` and `violations`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AirspaceOut {
    /// No airspace limit is broken.
    pub feasible: bool,
    /// Per quantity, its extreme (the lowest height for `height_min`).
    pub max: BTreeMap<String, ExtremeOut>,
    /// Per quantity, its limit.
    pub limits: BTreeMap<String, LimitOut>,
    /// Every interval where an airspace limit is broken, in time order.
    pub violations: Vec<ViolationOut>,
}

impl AirspaceOut {
    /// The report form of an airspace check.
    pub fn of(check: &AirspaceReport) -> Self {
        let kind = |b: Bound| match b {
            Bound::Upper => "max",
            Bound::Lower => "min",
        };
        AirspaceOut {
            feasible: check.feasible,
            max: check
                .extremes
                .iter()
                .map(|e| (e.quantity.to_string(), ExtremeOut::from_airspace(e)))
                .collect(),
            limits: check
                .extremes
                .iter()
                .map(|e| {
                    (
                        e.quantity.to_string(),
                        LimitOut {
                            value: e.limit,
                            unit: e.quantity.unit(),
                            kind: kind(e.quantity.bound()),
                        },
                    )
                })
                .collect(),
            violations: check
                .violations
                .iter()
                .map(ViolationOut::from_airspace)
                .collect(),
        }
    }
}

/// One sample of the plan.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SampleOut {
    /// Time, s.
    pub t: f64,
    /// Camera (vehicle) position, ENU, m.
    pub p: [f64; 3],
    /// Velocity, ENU, m/s.
    pub v: [f64; 3],
    /// Acceleration, ENU, m/s².
    pub a: [f64; 3],
    /// Look-at point, ENU, m.
    pub look_at: [f64; 3],
    /// Yaw, ENU (counter-clockwise from east), rad.
    pub yaw_rad: f64,
    /// Thrust of each propeller, N (motor order of the vehicle model).
    pub thrust_n: [f64; 4],
    /// Tilt of the thrust axis, deg.
    pub tilt_deg: f64,
    /// Gimbal pitch, deg (0 level, −90 straight down).
    pub gimbal_pitch_deg: f64,
}

fn display(q: Quantity, v: f64) -> f64 {
    q.display(v).0
}

impl ExtremeOut {
    fn from_extreme(e: &Extreme) -> Self {
        let q = e.quantity;
        ExtremeOut {
            value: display(q, e.value),
            unit: q.display(0.0).1,
            t: e.t,
            limit: display(q, e.limit),
            within: e.margin >= 0.0,
        }
    }

    fn from_airspace(e: &AirspaceExtreme) -> Self {
        ExtremeOut {
            value: e.value,
            unit: e.quantity.unit(),
            t: e.t,
            limit: e.limit,
            within: e.margin >= 0.0,
        }
    }
}

impl ViolationOut {
    /// The report form of a violation.
    pub fn from_violation(v: &Violation) -> Self {
        let q = v.quantity;
        ViolationOut {
            quantity: q.to_string(),
            t_start: v.t_start,
            t_end: v.t_end,
            worst: display(q, v.worst),
            t_worst: v.t_worst,
            limit: display(q, v.limit),
            unit: q.display(0.0).1,
        }
    }

    /// The report form of an airspace violation.
    pub fn from_airspace(v: &AirspaceViolation) -> Self {
        ViolationOut {
            quantity: v.quantity.to_string(),
            t_start: v.t_start,
            t_end: v.t_end,
            worst: v.worst,
            t_worst: v.t_worst,
            limit: v.limit,
            unit: v.quantity.unit(),
        }
    }
}

impl SampleOut {
    /// The report form of a flat sample.
    pub fn from_sample(s: &FlatSample) -> Self {
        SampleOut {
            t: s.t,
            p: s.position.into(),
            v: s.velocity.into(),
            a: s.acceleration.into(),
            look_at: s.look_at.into(),
            yaw_rad: s.yaw_rad,
            thrust_n: s.thrusts_n,
            tilt_deg: s.tilt_rad.to_degrees(),
            gimbal_pitch_deg: s.gimbal_pitch_rad.to_degrees(),
        }
    }
}

impl PlanReport {
    /// The report of a plan of `duration_s` (s) checked on a grid of step `dt_s` (s), with
    /// no warnings, retime or samples; set those fields or call
    /// [`PlanReport::with_samples`] afterwards.
    pub fn new(
        name: &str,
        vehicle: &Vehicle,
        duration_s: f64,
        dt_s: f64,
        check: &FeasibilityReport,
    ) -> Self {
        let max = check
            .extremes
            .iter()
            .map(|e| (e.quantity.to_string(), ExtremeOut::from_extreme(e)))
            .collect();
        let limits = Quantity::ALL
            .iter()
            .map(|&q| {
                let kind = match q.bound() {
                    crate::feasibility::Bound::Upper => "max",
                    crate::feasibility::Bound::Lower => "min",
                };
                (
                    q.to_string(),
                    LimitOut {
                        value: display(q, q.limit(vehicle)),
                        unit: q.display(0.0).1,
                        kind,
                    },
                )
            })
            .collect();
        PlanReport {
            name: name.to_string(),
            kind: "shot",
            vehicle: vehicle.name.clone(),
            duration_s,
            feasible: check.feasible,
            verdict: Verdict::of(check.feasible, !check.framing.is_empty()),
            max,
            limits,
            violations: check
                .violations
                .iter()
                .map(ViolationOut::from_violation)
                .collect(),
            framing: check.framing.iter().map(FramingOut::from_framing).collect(),
            warnings: Vec::new(),
            dt_s,
            retime: None,
            samples: None,
        }
    }

    /// Adds the airspace check of the plan flown: its quantities join `max` and `limits`, its
    /// violations join `violations` (in time order) and make the plan infeasible.
    pub fn with_airspace(mut self, check: &AirspaceReport) -> Self {
        let out = AirspaceOut::of(check);
        self.max.extend(out.max);
        self.limits.extend(out.limits);
        self.violations.extend(out.violations);
        // Stable: at equal start times the vehicle's limits stay first.
        self.violations
            .sort_by(|a, b| a.t_start.total_cmp(&b.t_start));
        self.feasible &= out.feasible;
        self.verdict = Verdict::of(self.feasible, !self.framing.is_empty());
        self
    }

    /// Adds every sample of `check` (the same check the report was made from).
    pub fn with_samples(mut self, check: &FeasibilityReport) -> Self {
        self.samples = Some(check.samples.iter().map(SampleOut::from_sample).collect());
        self
    }
}

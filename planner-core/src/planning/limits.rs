//! The planner's input bounds: what a mission and the options of a plan may ask for, so
//! that every count the planner derives from them (samples of the feasibility check, of the
//! retime's fine grid, spline pieces, progress-curve knots) is bounded and a bad input is
//! refused at once instead of planning for minutes.
//!
//! Mission validation ([`crate::mission::parse_mission`]) enforces the mission bounds with
//! the JSON path of the offending value; [`super::plan`] checks them again (a
//! [`crate::mission::ShotMission`] can be built in code) together with the options' bounds.
//! `docs/limits.md` lists them with their reasons.

/// Longest mission `name` (and scan `scene` id), in characters (Unicode scalar values).
pub const MAX_NAME_CHARS: usize = 256;

/// Most keyframes of one shot. Each keyframe adds a piece to both keyframe curves and a
/// knot to both progress curves; the Horus shots have at most 11.
pub const MAX_KEYFRAMES: usize = 1_000;

/// Most easing points of one progress curve (`easing.look_from` or `easing.look_at`).
pub const MAX_EASING_POINTS: usize = 1_000;

/// Longest shot: the last keyframe's time, s (30 min, longer than the endurance of the
/// vehicles flightd plans for). The check and the retime sample the plan every 0.02 s or
/// closer, so the duration bounds their grids.
pub const MAX_SHOT_DURATION_S: f64 = 1_800.0;

/// Largest time step of the feasibility check (`--dt`), s.
pub const MAX_DT_S: f64 = 1.0;

/// Most samples of the feasibility check of the plan flown: its duration / `--dt` + 1
/// ([`crate::feasibility::MAX_SAMPLES`], an hour at 0.02 s).
pub const MAX_CHECK_SAMPLES: usize = crate::feasibility::MAX_SAMPLES;

/// Fewest samples of the retime's optimisation grid (`--retime-samples`).
pub const MIN_RETIME_SAMPLES: usize = 4;

/// Most samples of the retime's optimisation grid (`--retime-samples`; default 100, the
/// thesis' value). Each sample is a variable block and twelve limit rows of every QP.
pub const MAX_RETIME_SAMPLES: usize = 1_000;

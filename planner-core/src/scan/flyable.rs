//! The scan path as a flyable camera trajectory: keyframes at the path's vertices (look-from
//! through the nodes and images, look-at 10 m along each look direction), timed at the
//! cruise speed, through [`ShotTrajectory`]. The sampled trajectory is checked against the
//! occupancy grid; where the spline cuts a corner into dilated occupied space, a keyframe is
//! inserted halfway along that path segment and the spline rebuilt. Camera triggers every
//! `image_interval_m` of flown arc length.
//!
//! Status (work in progress): feasibility retiming (`crate::retime`) is not applied yet, and
//! on the barn test the spline overshoots the flight-region border by ~6 cm at a sharp turn
//! on the border that keyframe insertion does not remove, so [`flyable`] returns
//! [`FlyableError::LeavesFreeSpace`] there (see the ignored test in `tests/scan_plan.rs`).

use nalgebra::Vector3;

use super::camera_path::CameraPath;
use super::occupancy::Occupancy;
use crate::mission::{EasingPoint, Keyframe};
use crate::shot::{ShotError, ShotTrajectory};
use crate::trajectory::Trajectory;

/// Distance (m) from the camera to its look-at point.
pub const LOOK_AT_DISTANCE_M: f64 = 10.0;

/// Keyframes closer than this (m) to the previous one are merged.
const MIN_KEYFRAME_SPACING_M: f64 = 0.5;

/// Sampling step of the free-space check, m of path.
const CHECK_STEP_M: f64 = 0.25;

/// Most corner-fixing rounds before giving up.
const MAX_FIX_ROUNDS: usize = 30;

/// A scan trajectory ready to fly.
pub struct FlyableScan {
    /// The camera trajectory.
    pub trajectory: ShotTrajectory,
    /// Its keyframes.
    pub keyframes: Vec<Keyframe>,
    /// Times (s) at which the camera triggers.
    pub triggers_s: Vec<f64>,
    /// Keyframes inserted to keep the spline in free space.
    pub inserted_keyframes: usize,
}

/// Why the path cannot be turned into a flyable trajectory.
#[derive(Debug, thiserror::Error)]
pub enum FlyableError {
    /// The spline could not be built.
    #[error("scan trajectory: {0}")]
    Shot(#[from] ShotError),
    /// The path has fewer than two distinct points.
    #[error("scan path has fewer than two points {MIN_KEYFRAME_SPACING_M} m apart: nothing to fly")]
    TooShort,
    /// After every fixing round the trajectory still leaves free space.
    #[error(
        "scan trajectory leaves free space at t = {t_s:.2} s, ({x:.2}, {y:.2}, {z:.2}) m, after {rounds} keyframe insertions: lower speed or the safety margin"
    )]
    LeavesFreeSpace {
        /// Time, s.
        t_s: f64,
        /// m.
        x: f64,
        /// m.
        y: f64,
        /// m.
        z: f64,
        /// Insertions tried.
        rounds: usize,
    },
}

/// Builds the trajectory of `path` at `speed_mps` (m/s), keeping it in `occupancy`'s free
/// space, with triggers every `image_interval_m` (m).
pub fn flyable(
    path: &CameraPath,
    speed_mps: f64,
    image_interval_m: f64,
    occupancy: &Occupancy,
) -> Result<FlyableScan, FlyableError> {
    let mut pts: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::new();
    for (p, l) in path.points.iter().zip(&path.looks) {
        if pts
            .last()
            .is_none_or(|(q, _)| (p - q).norm() >= MIN_KEYFRAME_SPACING_M)
        {
            pts.push((*p, *l));
        }
    }
    if pts.len() < 2 {
        return Err(FlyableError::TooShort);
    }
    let mut inserted = 0;
    loop {
        let mut t = 0.0;
        let keyframes: Vec<Keyframe> = pts
            .iter()
            .enumerate()
            .map(|(i, (p, l))| {
                if i > 0 {
                    t += (p - pts[i - 1].0).norm() / speed_mps;
                }
                Keyframe {
                    t,
                    look_from: *p,
                    look_at: p + l * LOOK_AT_DISTANCE_M,
                }
            })
            .collect();
        let none: [EasingPoint; 0] = [];
        let traj = ShotTrajectory::new(&keyframes, &none, &none)?;
        let dt = CHECK_STEP_M / speed_mps;
        let n = (traj.duration() / dt).ceil() as usize;
        let bad = (0..=n)
            .map(|k| (k as f64 * dt).min(traj.duration()))
            .find(|&t| !occupancy.is_free(&traj.state(t).from[0]));
        match bad {
            None => {
                let triggers_s = triggers(&traj, image_interval_m, dt);
                return Ok(FlyableScan {
                    trajectory: traj,
                    keyframes,
                    triggers_s,
                    inserted_keyframes: inserted,
                });
            }
            Some(tb) => {
                let p = traj.state(tb).from[0];
                if inserted >= MAX_FIX_ROUNDS {
                    return Err(FlyableError::LeavesFreeSpace {
                        t_s: tb,
                        x: p.x,
                        y: p.y,
                        z: p.z,
                        rounds: inserted,
                    });
                }
                // Split the longest of the keyframe segment holding tb and its neighbours.
                let k0 = keyframes
                    .iter()
                    .rposition(|kf| kf.t <= tb)
                    .unwrap_or(0)
                    .min(pts.len() - 2);
                let seg = |k: usize| (pts[k + 1].0 - pts[k].0).norm();
                let k = [k0.saturating_sub(1), k0, (k0 + 1).min(pts.len() - 2)]
                    .into_iter()
                    .max_by(|&x, &y| seg(x).total_cmp(&seg(y)))
                    .unwrap_or(k0);
                if seg(k) < 2.0 * MIN_KEYFRAME_SPACING_M {
                    return Err(FlyableError::LeavesFreeSpace {
                        t_s: tb,
                        x: p.x,
                        y: p.y,
                        z: p.z,
                        rounds: inserted,
                    });
                }
                let (a, b) = (pts[k], pts[k + 1]);
                let l = a.1 + b.1;
                let look = if l.norm() > 1e-6 { l.normalize() } else { a.1 };
                pts.insert(k + 1, ((a.0 + b.0) * 0.5, look));
                inserted += 1;
            }
        }
    }
}

/// Times (s) at every `interval_m` of arc length along the look-from curve, sampled at `dt`.
fn triggers(traj: &ShotTrajectory, interval_m: f64, dt: f64) -> Vec<f64> {
    let mut out = vec![0.0];
    let mut s = 0.0;
    let mut next = interval_m;
    let mut prev = traj.state(0.0).from[0];
    let n = (traj.duration() / dt).ceil() as usize;
    for k in 1..=n {
        let t = (k as f64 * dt).min(traj.duration());
        let p = traj.state(t).from[0];
        s += (p - prev).norm();
        prev = p;
        while s >= next {
            out.push(t);
            next += interval_m;
        }
    }
    out
}
